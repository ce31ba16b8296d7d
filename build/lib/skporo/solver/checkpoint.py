"""Checkpoints of a run: the problem's identity hash, the atomic writer and the reader,
and the automatic checkpointing of every run inside a :func:`checkpointing` block.

A checkpoint holds both BDF history levels, time and step, the cut-back state, Newton's
residual scales and the linearisation point of its lagged Jacobian, the snapshots so far,
the options and a hash of the problem: a resumed run continues bitwise.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..io import atomic_write
from ..model.materials import NUMBERS
from ..model.problem import _element_points, _facet_points
from .bdf import History, TimeLevel

#: Format version of the checkpoint files (2: the lagged Jacobian's time level stored
#: whole, ``jac_level``; 3: three history levels with their times, Newton's rate).
CHECKPOINT_VERSION = 3

#: Options that must agree between a checkpoint and the run resuming from it.
RESUME_OPTIONS = ("dt", "order", "newton_rtol", "newton_xtol", "max_iter", "lag", "refresh_ratio",
                  "floor_tol", "retry", "dt_min", "grow_after", "predictor",
                  "max_rate")

_F_PROBE = np.array([[1.1, 0.1], [0.05, 0.95]])[:, :, None]
_J_PROBE = np.array([1.1 * 0.95 - 0.1 * 0.05])

_AUTO_CHECKPOINT: dict | None = None


@contextlib.contextmanager
def checkpointing(directory, every: int = 10, resume: bool = False):
    """Checkpoint every :meth:`Solver.run` inside the block (that was not given its own
    ``checkpoint``) to ``directory/run-<problem hash>.npz``; with ``resume=True`` a run
    whose file exists continues from it (a finished one returns its stored result
    without solving). For studies whose code calls ``Solver.run`` itself (the inclusion
    sweep, the channel study)."""
    global _AUTO_CHECKPOINT
    old = _AUTO_CHECKPOINT
    _AUTO_CHECKPOINT = {"dir": Path(directory), "every": int(every), "resume": bool(resume)}
    try:
        yield
    finally:
        _AUTO_CHECKPOINT = old


def automatic(solver, opts, resume):
    """Inside a :func:`checkpointing` block: the options with the block's checkpoint file
    for this problem, and the file to resume from (if the block resumes and it exists)."""
    auto = _AUTO_CHECKPOINT
    if opts.checkpoint is None and resume is None and auto is not None:
        path = auto["dir"] / f"run-{solver.problem_hash(opts.dt)[:16]}.npz"
        opts = replace(opts, checkpoint=str(path), checkpoint_every=auto["every"])
        if auto["resume"] and path.exists():
            resume = path
    return opts, resume


def problem_hash(solver, dt) -> str:
    """sha256 (hex) identifying the discrete problem: mesh arrays and tags, materials
    (numbers and their viscosity laws at a few fluid fractions), interfaces, boundary
    condition specs, the block layout, and the data at a few points: Dirichlet values
    at ``t = dt``, initial (or history) state, body forces, tractions and sources at
    ``t = dt``. Callables are identified by their values there, not their code."""

    h = hashlib.sha256()

    def add(*items):
        for it in items:
            if isinstance(it, np.ndarray):
                h.update(f"{it.dtype}{it.shape}".encode())
                h.update(np.ascontiguousarray(it).tobytes())
            else:
                h.update(repr(it).encode())
            h.update(b"\0")

    pb, mesh = solver.problem, solver.problem.mesh
    add("skporo-problem", type(mesh).__name__, np.asarray(mesh.p, dtype=float),
        np.asarray(mesh.t, dtype=np.int64))
    for k, els in mesh.subdomains.items():
        add("subdomain", k, np.asarray(els, dtype=np.int64))
    for k, f in (mesh.boundaries or {}).items():
        add("boundary", k, np.asarray(f, dtype=np.int64))
    phi = np.array([0.1, 0.5, 0.9])
    for k, m in sorted(pb.materials.items()):
        add("material", k, *[float(getattr(m, q)) for q in NUMBERS],
            np.asarray(m.mu_f_law(phi), dtype=float), np.asarray(m.mu_B_law(phi), dtype=float))
    for s, i in pb.interfaces.items():
        add("interface", s, i.minus, i.plus, float(i.mu_S))
    for bc in pb.dirichlet:
        add("dirichlet", bc.field, tuple(bc.tags), bc.component, bc.subdomains,
            "callable" if callable(bc.value) else float(bc.value))
    for bc in pb.tractions:
        add("traction", bc.kind, tuple(bc.tags), bc.value is None)
    add("flags", pb.rigid_skeleton, pb.history is None, pb.initial is None,
        pb.sources is None, getattr(pb.sources, "name", None),
        pb.body_force_solid is None, pb.body_force_fluid is None,
        pb.iota_value is None, solver.pin_multiplier_ends, solver.disc.intorder,
        [(n, f.n) for n, f in solver.layout.fields.items()])
    t = float(dt)
    add("dirichlet data", solver.dirichlet_values(np.zeros(solver.layout.size), t))
    add("initial", solver.initial_state(0.0), solver.initial_solid_velocity(0.0))
    for k, els in mesh.subdomains.items():
        P = _element_points(mesh, els)
        for fun in (pb.body_force_solid, pb.body_force_fluid):
            if fun is not None:
                add("body force", k, np.asarray(fun(*P, t, k), dtype=float))
        src = pb.sources
        if src is not None:
            keys = ("mixture_momentum", "fluid_momentum", "mass")
            vals = src.sources(*P, t, k) if hasattr(src, "sources") else {
                q: src.source(q, *P, t, k) for q in keys}
            for q in keys:
                add("source", k, q, np.asarray(vals[q], dtype=float))
    for bc in pb.tractions:
        if bc.value is None:
            continue
        for tag in bc.tags:
            f = np.asarray(mesh.boundaries[tag])
            for k in np.unique(solver.disc.owner[mesh.f2t[0, f]]):
                sub = solver.disc.subdomains[k]
                P = _facet_points(mesh, f[solver.disc.owner[mesh.f2t[0, f]] == k])
                add("traction data", tag, sub, np.asarray(bc.value(*P, t, sub), dtype=float))
    return h.hexdigest()


def write(solver, opts, n, nsteps, hist, prev, level, successes, result):
    """Everything :meth:`Solver.run` needs to continue after step ``n`` (atomic write)."""
    st, newton = solver.stats, solver.nonlinear
    meta = {
        "format": "skporo-checkpoint", "version": CHECKPOINT_VERSION,
        "problem_hash": solver.problem_hash(opts.dt), "dofs": int(solver.layout.size),
        "options": {k: getattr(opts, k) for k in RESUME_OPTIONS},
        "t_end": opts.t_end, "linear_solver": opts.linear_solver,
        "n": int(n), "nsteps": int(nsteps), "t": n * opts.dt, "complete": n == nsteps,
        "hist": len(hist), "hist_times": list(hist.times), "prev": prev, "level": level,
        "successes": successes,
        "rscale": {k: float(v) for k, v in newton.rscale.items()},
        "factored": bool(newton.factored and opts.lag),
        "stats": st.to_dict(),
        "times": list(result.times),
    }
    arrays = {}
    for j, (x, vs) in enumerate(hist.states):
        arrays[f"x{j}"], arrays[f"vs{j}"] = x, vs
    if meta["factored"]:
        xj, lv = newton.jac_point
        arrays["jac_x"] = xj
        for key in ("h_vs", "h_as", "h_v"):
            arrays[f"jac_{key}"] = getattr(lv, key)
        meta["jac_level"] = {"t": float(lv.t), "dt": float(lv.dt), "a": list(map(float, lv.a)),
                             "c": float(lv.c)}
    arrays["out_x"] = np.array(result.states).reshape(-1, solver.layout.size)
    arrays["out_vs"] = np.array(result.solid_velocities).reshape(-1, solver.layout.size)
    arrays["meta"] = np.array(json.dumps(meta))
    atomic_write(opts.checkpoint, lambda f: np.savez(f, **arrays))


def load(solver, path, opts, nsteps, result):
    """Restore the state of a checkpoint (see :func:`write`) into ``solver`` and its
    Newton; refactorize the lagged Jacobian at its recorded linearisation point."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"resume: no checkpoint file {str(path)!r}")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
        meta = json.loads(str(data["meta"]))
    except (OSError, ValueError, KeyError) as exc:
        raise ValueError(f"resume: {str(path)!r} is not a readable skporo checkpoint "
                         f"({type(exc).__name__}: {exc})") from None
    if meta.get("format") != "skporo-checkpoint":
        raise ValueError(f"resume: {str(path)!r} is not a skporo checkpoint")
    if meta.get("version") != CHECKPOINT_VERSION:
        raise ValueError(f"resume: {str(path)!r} has checkpoint format version "
                         f"{meta.get('version')}, this skporo reads {CHECKPOINT_VERSION}")
    if meta["dofs"] != solver.layout.size:
        raise ValueError(f"resume: {str(path)!r} belongs to a different problem "
                         f"({meta['dofs']} dofs, this one has {solver.layout.size})")
    if meta["problem_hash"] != solver.problem_hash(opts.dt):
        raise ValueError(f"resume: {str(path)!r} belongs to a different problem (the "
                         "mesh, materials, interfaces, boundary or initial data differ)")
    for k in RESUME_OPTIONS:
        if meta["options"][k] != getattr(opts, k):
            raise ValueError(f"resume: {str(path)!r} was written with {k} = "
                             f"{meta['options'][k]!r}, not {getattr(opts, k)!r}")
    if meta["n"] > nsteps:
        raise ValueError(f"resume: {str(path)!r} is at t = {meta['t']:g} s, beyond "
                         f"t_end = {opts.t_end:g} s")
    hist = History([(data[f"x{j}"].copy(), data[f"vs{j}"].copy())
                    for j in range(meta["hist"])], meta["hist_times"])
    newton = solver.nonlinear
    newton.rscale = dict(meta["rscale"])
    st = solver.stats
    for k, v in meta["stats"].items():
        setattr(st, k, list(v) if isinstance(v, list) else v)
    for t, x, vs in zip(meta["times"], data["out_x"], data["out_vs"], strict=True):
        result.add(t, x, vs)
    if meta["factored"]:
        lv = meta["jac_level"]
        level = TimeLevel(lv["t"], lv["dt"], tuple(lv["a"]), lv["c"],
                          *(data[f"jac_{k}"] for k in ("h_vs", "h_as", "h_v")))
        t0 = time.perf_counter()
        from .runner import LevelSystem

        system = LevelSystem(solver, level)
        _, K = system.jacobian(data["jac_x"])
        newton.factor(system, K, data["jac_x"])
        solver.stats.assembly_s += time.perf_counter() - t0
    return {"n": meta["n"], "hist": hist, "prev": meta["prev"], "level": meta["level"],
            "successes": meta["successes"]}
