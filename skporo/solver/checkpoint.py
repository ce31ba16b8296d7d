"""Checkpoints of a run: the problem's identity hash, the atomic writer and the reader,
and the automatic checkpointing of every run inside a :func:`checkpointing` block.

A checkpoint holds both BDF history levels, time and step, the cut-back state, Newton's
residual scales and the linearisation point of its lagged Jacobian, the snapshots so far,
the options and a hash of the problem: a resumed run continues bitwise.

Every file also holds a sha256 digest over all its arrays (name, dtype, shape, bytes; the
metadata is one of them), checked before anything is read from it; the metadata's keys,
types and ranges and the arrays' dtypes, shapes and finiteness are checked after. A
damaged, truncated, edited or malformed checkpoint is one ``ValueError`` naming the file
and what is wrong. The digest has no secret: it detects corruption and edits by hand,
not a forger who recomputes it (the checks after it still refuse what the run cannot
have written).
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
from .bdf import MAX_ORDER, History, TimeLevel
from .options import Stats

#: Format version of the checkpoint files (2: the lagged Jacobian's time level stored
#: whole, ``jac_level``; 3: three history levels with their times, Newton's rate; 4: the
#: digest over every array, ``digest``).
CHECKPOINT_VERSION = 4

#: Name of the array holding the digest (:func:`digest`) of all the others.
DIGEST = "digest"

#: Most history levels a checkpoint holds (:class:`~skporo.solver.bdf.History` depth).
MAX_HIST = 3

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
    arrays[DIGEST] = np.array(digest(arrays))
    atomic_write(opts.checkpoint, lambda f: np.savez(f, **arrays))


def digest(arrays) -> str:
    """sha256 (hex) over every array of a checkpoint but :data:`DIGEST`: name, dtype,
    shape and bytes, in the order of the names (the metadata is the array ``meta``)."""
    h = hashlib.sha256(b"skporo-checkpoint\0")
    for name in sorted(arrays):
        if name == DIGEST:
            continue
        a = np.asarray(arrays[name])
        h.update(f"{name}\0{a.dtype.str}\0{a.shape}\0".encode())
        h.update(np.ascontiguousarray(a).tobytes())
        h.update(b"\0")
    return h.hexdigest()


def _read(path):
    """``(arrays, meta)`` of a checkpoint file whose digest matches (no pickle); a
    ``ValueError`` naming the file for any damage (not a zip, truncated, a bad CRC, no
    or malformed metadata, another format version, a digest that does not match)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except Exception as exc:  # noqa: BLE001 - any damage: BadZipFile, EOFError, zlib.error
        raise ValueError(f"resume: {str(path)!r} is not a readable skporo checkpoint "
                         f"(damaged, truncated or not written by skporo: {type(exc).__name__}: "
                         f"{exc})") from None
    raw = data.get("meta")
    if raw is None or raw.dtype.kind != "U" or raw.ndim != 0:
        raise ValueError(f"resume: {str(path)!r} is not a skporo checkpoint (no metadata)")
    try:
        meta = json.loads(str(raw))
    except (ValueError, RecursionError) as exc:
        raise ValueError(f"resume: {str(path)!r}: its metadata is not valid JSON "
                         f"({type(exc).__name__})") from None
    if not isinstance(meta, dict) or meta.get("format") != "skporo-checkpoint":
        raise ValueError(f"resume: {str(path)!r} is not a skporo checkpoint")
    if meta.get("version") != CHECKPOINT_VERSION:
        raise ValueError(f"resume: {str(path)!r} has checkpoint format version "
                         f"{meta.get('version')!r}, this skporo reads {CHECKPOINT_VERSION}")
    stored = data.pop(DIGEST, None)
    if stored is None or stored.dtype.kind != "U" or str(stored) != digest(data):
        raise ValueError(f"resume: {str(path)!r} does not match its digest: the file was "
                         "damaged or edited after skporo wrote it; remove it to start that "
                         "run again")
    return data, meta


class _Meta:
    """Typed access to a checkpoint's metadata: every getter raises a ``ValueError``
    naming the file and the key (``options.dt``, ``jac_level.a``) if it is missing or of
    the wrong type or range."""

    def __init__(self, path, meta):
        self.path, self.meta = path, meta

    def error(self, key, what):
        return ValueError(f"resume: {str(self.path)!r}: metadata {key!r} {what}")

    def get(self, key, d=None, name=None):
        d = self.meta if d is None else d
        if key not in d:
            raise self.error(name or key, "is missing")
        return d[key]

    def integer(self, key, lo=None, hi=None, d=None, name=None):
        v = self.get(key, d, name)
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.error(name or key, f"= {_short(v)} is not an integer")
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise self.error(name or key, f"= {v} is out of range ({lo} to "
                             f"{'any' if hi is None else hi})")
        return v

    def number(self, key, lo=None, d=None, name=None):
        return self._number(self.get(key, d, name), name or key, lo)

    def _number(self, v, name, lo=None):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
            raise self.error(name, f"= {_short(v)} is not a finite number")
        if lo is not None and v < lo:
            raise self.error(name, f"= {v!r} is below {lo}")
        return float(v)

    def numbers(self, key, size=None, d=None, name=None):
        v = self.get(key, d, name)
        if not isinstance(v, list) or (size is not None and len(v) != size):
            raise self.error(name or key, f"= {_short(v)} is not a list of "
                             f"{'' if size is None else f'{size} '}numbers")
        return [self._number(e, f"{name or key}[{i}]") for i, e in enumerate(v)]

    def of_type(self, key, kind, d=None, name=None):
        v = self.get(key, d, name)
        if not isinstance(v, kind) or (kind is int and isinstance(v, bool)):
            raise self.error(name or key, f"= {_short(v)} is not a {kind.__name__}")
        return v


def _short(v, limit=40) -> str:
    text = repr(v)
    return text if len(text) <= limit else text[:limit] + "..."


def _check_arrays(m: _Meta, data, hist, nout, factored):
    """The arrays a checkpoint of ``m`` must hold, each float64, one state (or ``nout``
    snapshots) of ``dofs`` values, all finite; no other."""
    dofs = m.meta["dofs"]
    want = {f"{k}{j}": (dofs,) for j in range(hist) for k in ("x", "vs")}
    want.update(out_x=(nout, dofs), out_vs=(nout, dofs))
    if factored:
        want.update({f"jac_{k}": (dofs,) for k in ("x", "h_vs", "h_as", "h_v")})
    extra = sorted(set(data) - set(want) - {"meta"})
    if extra:
        raise ValueError(f"resume: {str(m.path)!r}: unexpected array {extra[0]!r}")
    for name, shape in want.items():
        a = data.get(name)
        if a is None:
            raise ValueError(f"resume: {str(m.path)!r}: array {name!r} is missing")
        if a.dtype != np.float64 or a.shape != shape:
            raise ValueError(f"resume: {str(m.path)!r}: array {name!r} is {a.dtype} of shape "
                             f"{a.shape}, not float64 of shape {shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"resume: {str(m.path)!r}: array {name!r} holds non-finite "
                             "values")


def _check_meta(m: _Meta, data, solver, opts):
    """Every key :func:`load` reads, of the type and in the range :func:`write` gives it:
    the step ``n`` in ``1 .. nsteps`` with ``t = n dt`` and the history's newest time
    ``t``, the cut-back state within ``dt_min``'s levels, finite non-negative residual
    scales of the layout's blocks, known statistics; then the arrays
    (:func:`_check_arrays`)."""
    m.of_type("problem_hash", str)
    m.integer("dofs", lo=1)
    options = m.of_type("options", dict)
    for k in RESUME_OPTIONS:
        m.get(k, options, f"options.{k}")
    nsteps = m.integer("nsteps", lo=1)
    n = m.integer("n", lo=1, hi=nsteps)
    t = m.number("t")
    if t != n * opts.dt:
        raise m.error("t", f"= {t!r} disagrees with 'n' = {n} (t = n dt, dt = {opts.dt!r})")
    if m.of_type("complete", bool) != (n == nsteps):
        raise m.error("complete", f"contradicts n = {n} of nsteps = {nsteps}")
    hist = m.integer("hist", lo=1, hi=MAX_HIST)
    times = m.numbers("hist_times", hist)
    if times[0] != t or any(b >= a for a, b in zip(times, times[1:], strict=False)):
        raise m.error("hist_times", f"= {times} do not decrease from t = {t!r}")
    J = opts.min_level()
    if m.get("prev") is not None:
        m.integer("prev", lo=0, hi=J)
    m.integer("level", lo=0, hi=J)
    m.integer("successes", lo=0)
    rscale = m.of_type("rscale", dict)
    for k in rscale:
        if k not in solver.layout.fields:
            raise m.error(f"rscale.{k}", "is not a block of this problem")
        m.number(k, lo=0.0, d=rscale, name=f"rscale.{k}")
    stats, ref = m.of_type("stats", dict), Stats()
    for k, v in stats.items():
        if not hasattr(ref, k):
            raise m.error(f"stats.{k}", "is not a statistic of a run")
        if isinstance(getattr(ref, k), list):
            if not isinstance(v, list) or not all(
                    isinstance(e, int) and not isinstance(e, bool) and e >= 0 for e in v):
                raise m.error(f"stats.{k}", f"= {_short(v)} is not a list of counts")
        elif isinstance(getattr(ref, k), int):
            m.integer(k, lo=0, d=stats, name=f"stats.{k}")
        else:
            m.number(k, lo=0.0, d=stats, name=f"stats.{k}")
    out = m.numbers("times")
    if any(s > t for s in out):
        raise m.error("times", f"= {_short(out)} go beyond t = {t!r}")
    factored = m.of_type("factored", bool)
    if factored:
        lv = m.of_type("jac_level", dict)
        for k in ("t", "dt", "c"):
            m.number(k, d=lv, name=f"jac_level.{k}")
        a = m.numbers("a", d=lv, name="jac_level.a")
        if not 2 <= len(a) <= MAX_ORDER + 1:
            raise m.error("jac_level.a", f"= {a} is not a list of BDF coefficients")
    _check_arrays(m, data, hist, len(out), factored)


def load(solver, path, opts, nsteps, result):
    """Restore the state of a checkpoint (see :func:`write`) into ``solver`` and its
    Newton; refactorize the lagged Jacobian at its recorded linearisation point. The
    file is checked first (:func:`_read`: its digest; :func:`_check_meta`: every key
    and array): ``ValueError`` naming the file and what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"resume: no checkpoint file {str(path)!r}")
    data, meta = _read(path)
    _check_meta(_Meta(path, meta), data, solver, opts)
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
