"""Newton–BDF driver for `eq: Abstract FEM mixture`.

The global residual collects the terms of :mod:`skporo.model.weakform` over the volumes,
interfaces and natural boundaries; Dirichlet data (and the multiplier dofs at interface
ends on a ``v``-Dirichlet boundary) are condensed by identity rows. Time derivatives are
BDF (one table, :data:`BDF`), applied twice for the solid acceleration: ``v_s`` is kept as
a nodal history computed from ``u``.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import numbers
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..fem.assembly import Assembler, Term
from ..fem.discretization import Discretization
from ..fem.linsolve import make_solver
from ..model import weakform as physics
from ..model.problem import Dirichlet

#: BDF coefficients ``a`` with ``dq/dt ~ (a[0] q^{n+1} + a[1] q^n + a[2] q^{n-1}) / dt``.
BDF = {1: (1.0, -1.0, 0.0), 2: (1.5, -2.0, 0.5)}

#: Format version of the checkpoint files written by :meth:`Solver.run`.
CHECKPOINT_VERSION = 1

#: Relative tolerance for ``t_end / dt`` (and output times) to be a whole number of steps.
STEP_TOL = 1e-9


def bdf2_variable(omega: float):
    """Variable-step BDF2 coefficients for a step ``h`` after a step ``h / omega``:
    ``dq/dt ~ (a[0] q^{n+1} + a[1] q^n + a[2] q^{n-1}) / h`` (``omega = 1``: ``BDF[2]``;
    zero-stable for ``omega < 1 + sqrt(2)``; the cut-back uses 1/2 and 2)."""
    return ((1 + 2 * omega) / (1 + omega), -(1 + omega), omega**2 / (1 + omega))


class NewtonError(RuntimeError):
    """Newton did not converge (message gives time, step and residual history)."""


class DataError(NewtonError):
    """Problem data (Dirichlet values, body forces, tractions, sources, initial data)
    evaluated to non-finite values during a solve; never retried with smaller steps."""


def steps_of(dt, t_end, names=("dt", "t_end")) -> int:
    """Number of steps ``t_end / dt``; ``ValueError`` naming the options unless both are
    finite and positive and ``t_end`` is a whole number of steps (within
    :data:`STEP_TOL` relative)."""
    for name, v in zip(names, (dt, t_end), strict=True):
        if isinstance(v, bool) or not isinstance(v, numbers.Real):
            raise ValueError(f"{name} = {v!r} is not a number")
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} = {v} must be finite and > 0")
    r = t_end / dt
    n = int(round(r))
    if n < 1:
        raise ValueError(f"{names[1]} = {t_end:g} is shorter than one step ({names[0]} = "
                         f"{dt:g})")
    if abs(r - n) > STEP_TOL * n:
        lo = max(math.floor(r), 1)
        raise ValueError(f"{names[1]} = {t_end:g} is not a whole number of steps of "
                         f"{names[0]} = {dt:g} ({r:.6g} steps); use {names[1]} = "
                         f"{lo * dt:g} or {(lo + 1) * dt:g}")
    return n


@dataclass
class SolverOptions:
    """Time and Newton settings.

    dt [s], t_end [s] (a whole number of steps), order (BDF 1 or 2; the first step is
    BDF1 unless the problem gives an exact history), rtol (per-block scaled residual),
    xtol (per-block relative increment), max_iter, linear solver name (``auto``,
    ``superlu``, ``pardiso``), progress (a progress line per step), output_times (store
    the solution there, each on the step grid; the final time always), lag (keep the
    Jacobian's factorization while Newton contracts by at least ``refresh_ratio`` per
    iteration), floor_tol (a scaled residual below it that stops decreasing with a fresh
    Jacobian is the round-off floor: accepted).

    Cut-back (``retry``): a step whose Newton fails is redone with half the step, and
    halved again on every further failure down to ``dt_min`` (default ``dt / 64``,
    rounded up to ``dt / 2**k``); after ``grow_after`` consecutive converged sub-steps
    the step doubles again (only where that lands on the grid of the smaller step, up to
    ``dt``), so every step of ``dt`` ends exactly on ``n dt``. Sub-steps are BDF2 with
    the variable-step coefficients (:func:`bdf2_variable`; BDF1 if ``order = 1`` or
    there is no second history level). If ``dt_min`` fails too, :class:`NewtonError`
    lists every try. ``retry=False``: the first failure stops the run.

    Checkpoints: with ``checkpoint`` (a file path) the state needed to continue the run
    bitwise (both BDF history levels, time and step, Newton residual scales, the
    lagged-Jacobian linearisation point, the snapshots so far, options, a hash of the
    problem) is written atomically every ``checkpoint_every`` steps and after the last;
    :meth:`Solver.run` with ``resume=path`` continues from such a file.
    """

    dt: float = 1e-3
    t_end: float = 0.1
    order: int = 2
    rtol: float = 1e-9
    xtol: float = 1e-10
    max_iter: int = 12
    linear_solver: str = "auto"
    progress: bool = False
    output_times: tuple = ()
    lag: bool = True
    refresh_ratio: float = 0.1
    floor_tol: float = 1e-6
    retry: bool = True
    dt_min: float | None = None
    grow_after: int = 2
    checkpoint: str | None = None
    checkpoint_every: int = 10

    def min_level(self) -> int:
        """Largest number of halvings of ``dt`` allowed by ``dt_min``."""
        dt_min = self.dt / 64 if self.dt_min is None else self.dt_min
        return max(0, int(math.floor(math.log2(self.dt / dt_min) + 1e-9)))

    def validate(self) -> int:
        """Raise ``ValueError`` naming the option if one is unusable; returns the number
        of steps."""
        n = steps_of(self.dt, self.t_end)

        def real(name, lo=None, hi=None, lo_open=False, allow_none=False):
            v = getattr(self, name)
            if v is None and allow_none:
                return
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
                raise ValueError(f"SolverOptions.{name} = {v!r} must be a finite number")
            if lo is not None and (v <= lo if lo_open else v < lo):
                raise ValueError(f"SolverOptions.{name} = {v} must be "
                                 f"{'>' if lo_open else '>='} {lo}")
            if hi is not None and v > hi:
                raise ValueError(f"SolverOptions.{name} = {v} must be <= {hi}")

        def integer(name, lo):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < lo:
                raise ValueError(f"SolverOptions.{name} = {v!r} must be an integer >= {lo}")

        if self.order not in BDF or isinstance(self.order, bool):
            raise ValueError(f"SolverOptions.order = {self.order!r}: BDF order must be 1 or 2")
        real("rtol", 0.0)
        real("xtol", 0.0)
        real("refresh_ratio", 0.0, 1.0, lo_open=True)
        real("floor_tol", 0.0)
        real("dt_min", 0.0, self.dt, lo_open=True, allow_none=True)
        integer("max_iter", 1)
        integer("grow_after", 1)
        integer("checkpoint_every", 1)
        if self.linear_solver not in ("auto", "superlu", "pardiso"):
            raise ValueError(f"SolverOptions.linear_solver = {self.linear_solver!r}: use "
                             "auto, superlu or pardiso")
        for tt in self.output_times:
            if isinstance(tt, bool) or not isinstance(tt, numbers.Real) \
                    or not (math.isfinite(tt) and 0 <= tt <= self.t_end * (1 + STEP_TOL)):
                raise ValueError(f"SolverOptions.output_times: {tt!r} is not a time in "
                                 f"[0, t_end = {self.t_end:g}]")
            if tt > 0:
                steps_of(self.dt, tt, ("dt", f"output time {tt:g}"))
        return n


@dataclass
class Stats:
    steps: int = 0
    newton_iterations: list = field(default_factory=list)
    assembly_s: float = 0.0
    factor_s: float = 0.0
    solve_s: float = 0.0
    factorizations: int = 0
    retries: int = 0
    substeps: int = 0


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


def _finite_or_raise(val, what, t, X=None, Y=None):
    """Raise :class:`DataError` naming ``what`` unless ``val`` is finite everywhere."""
    val = np.asarray(val)
    if val.dtype.kind not in "fc" or np.isfinite(val).all():
        return
    bad = ~np.isfinite(val)
    word = "NaN" if np.isnan(val).any() else "infinite"
    where = ""
    if X is not None:
        i = np.unravel_index(np.argmax(bad), val.shape)[-1] if val.ndim else 0
        Xf, Yf = np.ravel(X), np.ravel(Y)
        if val.ndim and val.shape[-1] == Xf.size:
            where = f", e.g. at X = {Xf[i]:.6g}, Y = {Yf[i]:.6g}"
    raise DataError(f"{what} is {word} at t = {t:.6g} s ({int(bad.sum())} of {val.size} "
                    f"values{where})")


class Solver:
    """Builds the discretization of a :class:`skporo.model.problem.Problem` and time-steps it.

    ``intorder`` is the volume quadrature order. The multiplier dofs at interface end
    points on a ``v``-Dirichlet wall are unknowns; ``pin_multiplier_ends=True`` condenses
    them to ``Problem.iota_value`` instead (it removes their hat functions from the test
    space of ``[[v_flt]]·m`` and cost the paper case a factor 1.8 in the ``u_s`` error at
    n = 16). When both components of ``v`` are prescribed on the whole outer boundary
    nothing fixes the pressure level, and ``p`` is set to 0 at one node of the first
    subdomain (``self.gauge``, its global dof)."""

    def __init__(self, problem, intorder: int = 4, pin_multiplier_ends: bool = False):
        problem.check()
        self.problem = problem
        self.pin_multiplier_ends = pin_multiplier_ends
        itf = {s: (i.minus, i.plus) for s, i in problem.interfaces.items()}
        self.disc = d = Discretization(problem.mesh, itf, intorder=intorder)
        self.layout = d.layout
        self._state = {}
        self._cache = {}
        self.terms = self._terms()
        self.assembler = Assembler(self.terms, self.layout.size)
        self._dirichlet_setup()
        self.stats = Stats()

    # -- terms --------------------------------------------------------------------------
    def _sources(self, dom, where, t, keys):
        """Residual sources ``{key: array (..., ne, nq)}`` on a domain (zero without a
        source object); uses the grouped ``sources`` of an :class:`mms.Case` when present."""
        src = self.problem.sources
        if src is None:
            return dict.fromkeys(keys, 0.0)
        X = dom.x
        if hasattr(src, "sources"):
            vals = src.sources(X[0].ravel(), X[1].ravel(), t, where)
        else:
            vals = {k: src.source(k, X[0].ravel(), X[1].ravel(), t, where) for k in keys}
        shape = dom.dx.shape
        out = {}
        for k in keys:
            _finite_or_raise(vals[k], f"source {k!r} of {getattr(src, 'name', 'the sources')!r}"
                             f" on {where!r}", t, X[0], X[1])
            out[k] = np.asarray(vals[k]).reshape(np.shape(vals[k])[:-1] + shape)
        return out

    def _body(self, dom, k, t):
        pb = self.problem
        X = dom.x
        out = {}
        for name, fun, label in (("b_s", pb.body_force_solid, "body_force_solid"),
                                 ("b_f", pb.body_force_fluid, "body_force_fluid")):
            if fun is None:
                out[name] = 0.0
                continue
            val = np.asarray(fun(X[0].ravel(), X[1].ravel(), t, k))
            _finite_or_raise(val, f"{label} in subdomain {k!r}", t, X[0], X[1])
            out[name] = val.reshape((2,) + X.shape[1:])
        return out

    def _history(self, dom, C, roles=("u", "v")):
        st = self._state
        tu = dom.traces[roles[0]]
        C["h_vs"], C["h_Gvs"] = tu.evaluate(st["h_vs"])
        C["h_as"] = tu.evaluate(st["h_as"])[0]
        if roles[1] is not None:
            C["h_v"] = dom.traces[roles[1]].evaluate(st["h_v"])[0]
        return C

    def _cached(self, key, fun):
        """Per-step data (sources, boundary data, BDF histories at the quadrature points):
        computed once per time level, reused by every Newton iteration."""
        k = (key, self._state["t"])
        if k not in self._cache:
            self._cache[k] = fun()
        return self._cache[k]

    def _terms(self):
        pb, d = self.problem, self.disc
        terms = []
        for dom in d.domains:
            if dom.kind == "volume":
                k = dom.name
                mat = pb.materials[k]

                def coeffs(state, dom=dom, k=k):
                    t = state["t"]

                    def src():
                        b = self._body(dom, k, t)
                        g = self._sources(dom, k, t, ("mixture_momentum", "fluid_momentum",
                                                      "mass"))
                        return {"s_mix": g["mixture_momentum"] + b["b_s"] + b["b_f"],
                                "s_fluid": g["fluid_momentum"] + b["b_f"],
                                "s_mass": g["mass"]}
                    return self._cached(("vol", k), lambda: self._history(dom, src()))

                def integrand(U, C, mat=mat):
                    return physics.bulk(U, C, mat, self._state["c"])

                terms.append(Term(dom, integrand, coeffs, ["u", "v", "p"], ["u", "v", "p"]))
            else:
                s = dom.name
                a, b = dom.data["minus"], dom.data["plus"]
                ma, mb = pb.materials[a], pb.materials[b]
                mu_S = pb.interfaces[s].mu_S

                def coeffs(state, dom=dom, s=s):
                    t = state["t"]

                    def src():
                        keys = {"g_mix": "interface_mixture", "g_minus": "interface_fluid_minus",
                                "g_plus": "interface_fluid_plus", "g_mass": "interface_mass"}
                        g = self._sources(dom, s, t, tuple(keys.values()))
                        return {c: g[k] for c, k in keys.items()}
                    return self._cached(("itf", id(dom)), lambda: self._history(
                        dom, dict(src(), m_s=dom.data["m_s"]), roles=("u-", None)))

                def integrand(U, C, ma=ma, mb=mb, mu_S=mu_S):
                    return physics.interface(U, C, ma, mb, mu_S, self._state["c"])

                roles = ["u-", "u+", "v-", "v+", "p-", "p+", "iota"]
                terms.append(Term(dom, integrand, coeffs, roles, ["u-", "v-", "v+", "p-",
                                                                  "p+", "iota"]))
        terms.extend(self._boundary_terms())
        return terms

    def _boundary_terms(self):
        """Outer-boundary terms: the mass flux and the natural terms of both momentum
        equations on every outer facet (zero traction unless a :class:`Traction` gives
        data; on Dirichlet parts the rows are condensed away)."""
        pb, d, mesh = self.problem, self.disc, self.problem.mesh
        ext = mesh.boundary_facets()
        groups = []   # (facets, fluid bc or None, mixture bc or None)
        for kind in ("fluid", "mixture"):
            for bc in (b for b in pb.tractions if b.kind == kind):
                for tag in bc.tags:
                    f = np.asarray(mesh.boundaries[tag])
                    if np.any(mesh.f2t[1, f] >= 0):
                        raise ValueError(f"Traction on {tag!r}: tag contains interior facets")
        # split the outer boundary by the (fluid, mixture) traction data that applies
        key = {f: [None, None] for f in ext.tolist()}
        for slot, kind in enumerate(("fluid", "mixture")):
            for bc in (b for b in pb.tractions if b.kind == kind):
                for tag in bc.tags:
                    for f in np.asarray(mesh.boundaries[tag]).tolist():
                        if key[f][slot] is not None and key[f][slot] is not bc:
                            raise ValueError(f"two {kind} tractions on the facets of {tag!r}")
                        key[f][slot] = bc
        combos = {}
        for f, (a, b) in key.items():
            combos.setdefault((id(a), id(b)), (a, b, []))[2].append(f)
        for a, b, facets in combos.values():
            groups.append((np.array(sorted(facets)), a, b))
        terms = []
        for facets, fluid, mix in groups:
            for k in d.subdomains:
                dom = d.boundary_domain(facets, k)
                if dom is None:
                    continue
                mat = pb.materials[k]

                def coeffs(state, dom=dom, k=k, fluid=fluid, mix=mix):
                    t = state["t"]

                    def data():
                        C = {"n_s": dom.data["n_s"]}
                        for name, bc in (("t_f", fluid), ("t", mix)):
                            if bc is not None and bc.value is not None:
                                X = dom.x
                                val = np.asarray(bc.value(X[0].ravel(), X[1].ravel(), t, k))
                                _finite_or_raise(val, f"{bc.kind} traction on "
                                                 f"{', '.join(map(repr, bc.tags))} (subdomain "
                                                 f"{k!r})", t, X[0], X[1])
                                C[name] = val.reshape(val.shape[:-1] + X.shape[1:])
                            else:
                                C[name] = np.zeros((2,) + dom.dx.shape)
                        return C
                    return self._cached(("bnd", id(dom)), lambda: self._history(
                        dom, data(), roles=("u", None)))

                def integrand(U, C, mat=mat):
                    return physics.boundary(U, C, mat, self._state["c"], fluid_traction=True,
                                            mixture_traction=True)

                terms.append(Term(dom, integrand, coeffs, ["u", "v", "p"], ["p", "v", "u"]))
        return terms

    # -- Dirichlet ----------------------------------------------------------------------
    def _dirichlet_setup(self):
        pb, d, mesh, L = self.problem, self.disc, self.problem.mesh, self.layout
        self._bcs = []  # (global dofs, locations, components, bc, subdomain)
        v_dirichlet_facets = []
        for bc in pb.dirichlet:
            facets = np.concatenate([mesh.boundaries[t] for t in bc.tags])
            if bc.field == "u":
                targets = [("u", None)]
            else:
                subs = bc.subdomains or d.subdomains
                targets = [(f"v:{k}", k) for k in subs]
                v_dirichlet_facets.append(facets)
            for fname, k in targets:
                fac = facets if k is None else facets[d.owner[mesh.f2t[0, facets]]
                                                      == d.subdomains.index(k)]
                if fac.size == 0:
                    continue
                dofs = d.dirichlet_dofs(fname, fac, bc.component)
                gd, locs, comps = d.doflocs(fname)
                lookup = dict(zip(gd.tolist(), range(gd.size), strict=True))
                idx = np.array([lookup[g] for g in dofs.tolist()], dtype=int)
                self._bcs.append((dofs, locs[:, idx], comps[idx], bc, k))
        # multiplier dofs at interface ends on a v-Dirichlet boundary: free unless pinned
        self._iota_fixed = []
        if v_dirichlet_facets and self.pin_multiplier_ends:
            vf = np.concatenate(v_dirichlet_facets)
            vnodes = np.unique(mesh.facets[:, vf])
            for s in pb.interfaces:
                f = L.fields[f"iota:{s}"]
                nodes = vnodes[f.compact[vnodes] >= 0]
                if nodes.size:
                    self._iota_fixed.append((f.offset + f.compact[nodes], mesh.p[:, nodes], s))
        # pressure gauge: with both components of v prescribed on the whole outer boundary
        # nothing fixes the pressure level (a constant added to every p and iota changes
        # no equation); then p = 0 at one node of the first subdomain
        full = [np.concatenate([mesh.boundaries[t] for t in bc.tags])
                for bc in pb.dirichlet
                if bc.field == "v" and bc.component is None and bc.subdomains is None]
        self.gauge = None
        if (full and not self.pin_multiplier_ends and not pb.rigid_skeleton
                and np.isin(mesh.boundary_facets(), np.concatenate(full)).all()):
            name = f"p:{d.subdomains[0]}"
            g, locs, comps = d.doflocs(name)
            self.gauge = int(g[0])
            self._bcs.append((g[:1], locs[:, :1], comps[:1], Dirichlet("v", (), 0.0), None))
        if pb.rigid_skeleton:
            g, locs, comps = d.doflocs("u")
            self._bcs.append((g, locs, comps, Dirichlet("u", (), 0.0), None))
        alld = [b[0] for b in self._bcs] + [i[0] for i in self._iota_fixed]
        self.fixed = np.unique(np.concatenate(alld)) if alld else np.zeros(0, dtype=int)

    def dirichlet_values(self, x, t):
        """Write the Dirichlet data at time ``t`` into ``x`` (in place); a non-finite
        value raises :class:`DataError` naming the condition and its tag."""
        for dofs, locs, comps, bc, k in self._bcs:
            if callable(bc.value):
                val = np.asarray(bc.value(locs[0], locs[1], t, k), dtype=float)
                if val.ndim == 2:
                    val = val[comps, np.arange(comps.size)]
            else:
                val = np.full(dofs.size, float(bc.value))
            if not np.isfinite(val).all():
                self._dirichlet_error(val, dofs, locs, bc, k, t)
            x[dofs] = val
        for dofs, p, s in self._iota_fixed:
            fun = self.problem.iota_value
            if fun is None:
                x[dofs] = 0.0
                continue
            val = np.asarray(fun(p[0], p[1], t, s), dtype=float)
            _finite_or_raise(val, f"iota_value on interface {s!r}", t, p[0], p[1])
            x[dofs] = val
        return x

    def _dirichlet_error(self, val, dofs, locs, bc, k, t):
        val = np.broadcast_to(val, dofs.shape)
        bad = ~np.isfinite(val)
        i = int(np.argmax(bad))
        mesh, d = self.problem.mesh, self.disc
        fname = "u" if k is None else f"v:{k}"
        tag = bc.tags[0] if len(bc.tags) == 1 else None
        for tg in bc.tags if tag is None else ():
            fac = np.asarray(mesh.boundaries[tg])
            if k is not None:
                fac = fac[d.owner[mesh.f2t[0, fac]] == d.subdomains.index(k)]
            if fac.size and np.isin(dofs[i], d.dirichlet_dofs(fname, fac, bc.component)):
                tag = tg
                break
        word = "NaN" if np.isnan(val[i]) else "infinite"
        raise DataError(f"Dirichlet value of {bc.field!r} on {tag!r}"
                        + ("" if k is None else f" (subdomain {k!r})")
                        + f" is {word} at t = {t:.6g} s ({int(bad.sum())} of {val.size} dofs, "
                        f"e.g. at X = {locs[0][i]:.6g}, Y = {locs[1][i]:.6g})")

    def _condense(self, K):
        if not hasattr(self, "_mask"):
            rows = np.repeat(np.arange(K.shape[0]), np.diff(K.indptr))
            isfix = np.zeros(K.shape[0], dtype=bool)
            isfix[self.fixed] = True
            self._mask = ~(isfix[rows] | isfix[K.indices])
            self._diag_fixed = np.nonzero(isfix[rows] & (rows == K.indices))[0]
        K.data *= self._mask
        K.data[self._diag_fixed] = 1.0
        return K

    # -- initial state ------------------------------------------------------------------
    def initial_state(self, t=0.0):
        """Global vector from ``problem.initial`` (t = 0) or ``problem.history`` (t <= 0)."""
        x = np.zeros(self.layout.size)
        if self.problem.history is not None:
            def init(key, X, Y, where):
                return self.problem.history(key, X, Y, where, t)
        else:
            init = self.problem.initial
        if init is None:
            return x
        d = self.disc
        for name in self.layout.fields:
            base, _, where = name.partition(":")
            key = {"u": "u_s", "v": "v_f", "p": "p", "iota": "iota"}[base]
            g, locs, comps = d.doflocs(name)
            val = np.asarray(init(key, locs[0], locs[1], where or None), dtype=float)
            x[g] = val[comps, np.arange(comps.size)] if val.ndim == 2 else val
            _finite_or_raise(x[g], f"{'history' if self.problem.history else 'initial'} "
                             f"value of {key!r} for block {name!r}", t, locs[0], locs[1])
        return x

    # -- time stepping ------------------------------------------------------------------
    def _set_step(self, t, dt, a, hist):
        """Histories at time ``t`` for the BDF coefficients ``a`` (``BDF[order]`` or
        :func:`bdf2_variable`; an int is the order of a constant step) from
        ``hist = [(x, vs), ...]`` (newest first)."""
        if isinstance(a, numbers.Integral):
            a = BDF[int(a)]
        order = 1 if len(a) < 3 or a[2] == 0.0 else 2
        L = self.layout
        c = a[0] / dt
        h_vs = np.zeros(L.size)
        h_as = np.zeros(L.size)
        h_v = np.zeros(L.size)
        us = L.slice("u")
        for j in range(1, order + 1):
            xj, vsj = hist[j - 1]
            h_vs[us] += a[j] * xj[us] / dt
            h_as[us] += a[j] * vsj[us] / dt
            h_v += a[j] * xj / dt
        self._state = {"t": t, "c": c, "h_vs": h_vs, "h_as": h_as, "h_v": h_v}

    def _block_norms(self, r):
        return {n: np.abs(r[self.layout.slice(n)]).max(initial=0.0) for n in self.layout.fields}

    def newton(self, x, t, opts, solver):
        """Solve the nonlinear system at time ``t``; returns ``(x, linear solves)``.

        Newton with a consistent Jacobian whose factorization is kept across iterations
        and steps while the iteration contracts fast (``opts.lag``); it is rebuilt when the
        scaled residual falls by less than ``opts.refresh_ratio`` per iteration. Converged
        when every block's residual is below ``rtol`` times that block's reference
        magnitude (its largest predictor residual so far in the run) or every block's
        increment is below ``xtol`` relative to the block's size.
        """
        x = self.dirichlet_values(x.copy(), t)
        fixed = self.fixed
        history, ref = [], None
        fresh = not opts.lag or getattr(self, "_factored", False) is False
        nsolve, inc = 0, np.inf
        just_fresh = False
        for it in range(opts.max_iter + 1):
            t0 = time.perf_counter()
            # non-finite values are detected below and reported as NewtonError
            with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
                if fresh:
                    R, K = self.assembler.jacobian(x, self._state)
                    K = self._condense(K)
                else:
                    R = self.assembler.residual(x, self._state)
            R[fixed] = 0.0
            t1 = time.perf_counter()
            self.stats.assembly_s += t1 - t0
            norms = self._block_norms(R)
            bad = [n for n, v in norms.items() if not np.isfinite(v)]
            if bad:
                raise NewtonError(f"residual of block {bad[0]!r} is not finite at t = {t:.6g} s "
                                  f"(Newton iteration {it}"
                                  + ("; scaled residual history: "
                                     + ", ".join(f"{h:.2e}" for h in history) if history else "")
                                  + ")")
            if ref is None:
                for n, v in norms.items():
                    self._rscale[n] = max(self._rscale.get(n, 0.0), v)
                ref = dict(self._rscale)
            history.append(max(norms[n] / ref[n] for n in norms if ref[n] > 0)
                           if any(ref.values()) else 0.0)
            if history[-1] <= opts.rtol or inc <= opts.xtol:
                return x, nsolve
            if (len(history) > 2 and history[-1] <= opts.floor_tol
                    and history[-1] > 0.5 * min(history[-3:-1]) and just_fresh):
                return x, nsolve      # round-off floor reached with a fresh Jacobian
            if it == opts.max_iter:
                break
            if not fresh and len(history) > 1 and history[-1] > opts.refresh_ratio * history[-2]:
                fresh = True          # contraction too slow: rebuild the Jacobian, redo
                continue
            just_fresh = fresh
            if fresh:
                self._factor(solver, K, x, t)
                self._factored = True
                self.stats.factorizations += 1
                self.stats.factor_s += time.perf_counter() - t1
                fresh = False
            t2 = time.perf_counter()
            dx = solver.solve(-R)
            self.stats.solve_s += time.perf_counter() - t2
            nsolve += 1
            if not np.isfinite(dx).all():
                name = self._block_of(int(np.argmax(~np.isfinite(dx))))
                raise NewtonError(f"Newton increment of block {name!r} is not finite at t = "
                                  f"{t:.6g} s (iteration {it}; singular or non-finite Jacobian)")
            x = x + dx
            self._check_J(x, t)
            L = self.layout
            inc = max(np.abs(dx[L.slice(n)]).max(initial=0.0)
                      / max(np.abs(x[L.slice(n)]).max(initial=0.0), 1e-300)
                      for n in L.fields if L.fields[n].n)
        raise NewtonError(f"Newton did not converge at t = {t:.6g} s after {opts.max_iter} "
                          f"iterations; scaled residual history: "
                          + ", ".join(f"{h:.2e}" for h in history))

    def _block_of(self, i):
        for name, f in self.layout.fields.items():
            if f.offset <= i < f.offset + f.n:
                return name
        return "?"

    def _factor(self, solver, K, x, t):
        """Factorize ``K`` (assembled at ``x`` and the current step state), remembering
        that linearisation point (a checkpoint stores it: a resumed run rebuilds the same
        matrix)."""
        if not np.isfinite(K.data).all():
            row = int(np.searchsorted(K.indptr, np.argmax(~np.isfinite(K.data)), "right") - 1)
            raise NewtonError(f"Jacobian rows of block {self._block_of(row)!r} are not finite "
                              f"at t = {t:.6g} s")
        try:
            solver.factor(K)
        except (RuntimeError, ValueError) as exc:   # SuperLU: "Factor is exactly singular"
            raise NewtonError(f"factorization of the Jacobian failed at t = {t:.6g} s: "
                              f"{exc}") from None
        self._jac_point = (x.copy(), dict(self._state))

    def _check_J(self, x, t):
        for term in self.terms:
            if term.domain.kind != "volume":
                continue
            _, Gu = term.domain.traces["u"].evaluate(x)
            J = (1 + Gu[0, 0]) * (1 + Gu[1, 1]) - Gu[0, 1] * Gu[1, 0]
            if J.min() <= 0:
                e = np.unravel_index(np.argmin(J), J.shape)[0]
                raise NewtonError(f"J = {J.min():.3g} <= 0 in subdomain {term.domain.name!r} "
                                  f"at t = {t:.6g} s (element {e} of the subdomain): the "
                                  "solid motion is no longer invertible")

    def _step(self, t, dt, a, hist, opts, solver):
        """One BDF step of size ``dt`` to ``t`` with coefficients ``a``; returns the state,
        the nodal solid velocity and the number of linear solves."""
        order = 1 if a[2] == 0.0 else 2
        self._set_step(t, dt, a, hist)
        self._cache.clear()
        x, its = self.newton(hist[0][0], t, opts, solver)
        us = self.layout.slice("u")
        vs = np.zeros_like(x)
        vs[us] = (a[0] * x[us] + sum(a[j] * hist[j - 1][0][us]
                                     for j in range(1, order + 1))) / dt
        return x, vs, its

    @staticmethod
    def _coefficients(order, level, prev):
        """BDF coefficients for a step ``dt / 2**level`` after one of ``dt / 2**prev``."""
        if order == 1 or prev is None or prev == level:
            return BDF[order]
        return bdf2_variable(2.0 ** (prev - level))

    def run(self, opts: SolverOptions, callback=None, resume=None):
        """Time-step from 0 to ``opts.t_end``; returns a :class:`skporo.post.results.Result`.

        ``callback(n, t, x, vs)`` is called after every step of ``dt`` with the state and
        the nodal solid velocity (``vs``, u block). ``resume``: a checkpoint file written
        by a run of the same problem with the same options (``t_end`` may be larger);
        the run continues after its last step (see :class:`SolverOptions`). The options
        are validated first (``ValueError`` naming the option), the checkpoint path too
        (``OSError``)."""
        from ..io import check_output_file
        from ..post.results import Result

        nsteps = opts.validate()
        if opts.checkpoint is None and resume is None and _AUTO_CHECKPOINT is not None:
            auto = _AUTO_CHECKPOINT
            path = auto["dir"] / f"run-{self.problem_hash(opts.dt)[:16]}.npz"
            opts = replace(opts, checkpoint=str(path), checkpoint_every=auto["every"])
            if auto["resume"] and path.exists():
                resume = path
        if opts.checkpoint is not None:
            check_output_file(opts.checkpoint, what="checkpoint")
        solver = make_solver(opts.linear_solver)
        self._factored = False
        J = opts.min_level()
        out_steps = {int(round(tt / opts.dt)) for tt in opts.output_times}
        result = Result(self)
        if resume is not None:
            ck = self._load_checkpoint(resume, opts, nsteps, solver, result)
            n0, hist, prev, level, successes = (ck["n"], ck["hist"], ck["prev"], ck["level"],
                                                ck["successes"])
        else:
            self._rscale = {}
            hist = []
            for tj in ((0.0, -opts.dt) if self.problem.history is not None else (0.0,)):
                x = self.dirichlet_values(self.initial_state(tj), tj)
                hist.append((x, self._initial_vs(tj)))
            n0, level, successes = 0, 0, 0
            prev = 0 if len(hist) > 1 else None   # level of the step between hist[1] and [0]
            if 0 in out_steps:
                result.add(0.0, *hist[0])
        wall0 = time.perf_counter()
        full = 1 << J
        for n in range(n0 + 1, nsteps + 1):
            t_n = n * opts.dt
            t_start = (n - 1) * opts.dt
            pos, its, tries = 0, 0, []
            while pos < full:
                units = 1 << (J - level)
                h = opts.dt / (1 << level)
                end = pos + units
                t = t_n if end == full else t_start + end * (opts.dt / full)
                order = min(opts.order, len(hist))
                a = self._coefficients(order, level, prev)
                try:
                    xnew, vsnew, k = self._step(t, h, a, hist, opts, solver)
                except DataError:
                    raise
                except NewtonError as exc:
                    if not opts.retry:
                        raise
                    tries.append(f"[{len(tries) + 1}] t = {t:.6g} s, dt = {h:.4g} s: {exc}")
                    if level >= J:
                        raise NewtonError(
                            f"step {n} (t = {t_n:.6g} s) failed with every step size down to "
                            f"dt_min = {opts.dt / full:.4g} s; tries: " + "; ".join(tries)
                        ) from None
                    level += 1
                    successes = 0
                    self._factored = False
                    self.stats.retries += 1
                    if opts.progress:
                        print(f"\n  step {n}: Newton failed at t = {t:.6g} s with dt = {h:.4g} s;"
                              f" cutting the step to {h / 2:.4g} s", flush=True)
                    continue
                its += k
                if tries:
                    tries.append(f"[{len(tries) + 1}] t = {t:.6g} s, dt = {h:.4g} s: converged "
                                 f"({k} solves)")
                hist = [(xnew, vsnew)] + hist[:1]
                prev = level
                pos = end
                if level > 0:
                    self.stats.substeps += 1
                    successes += 1
                    if successes >= opts.grow_after and pos % (2 * units) == 0:
                        level -= 1          # grow back (lands on the coarser grid)
                        successes = 0
                        self._factored = False
            xnew, vsnew = hist[0]
            self.stats.steps += 1
            self.stats.newton_iterations.append(its)
            if n in out_steps or n == nsteps:
                result.add(t_n, xnew, vsnew)
            if opts.progress:
                el = time.perf_counter() - wall0
                bar = "#" * int(30 * n / nsteps)
                print(f"\r  [{bar:<30s}] step {n}/{nsteps} t = {t_n:.4g} s, Newton {its}, "
                      f"{el:.0f} s", end="" if n < nsteps else "\n", flush=True)
            if opts.checkpoint is not None and (n % opts.checkpoint_every == 0 or n == nsteps):
                self._write_checkpoint(opts, n, nsteps, hist, prev, level, successes, result)
            if callback is not None:
                callback(n, t_n, xnew, vsnew)
        result.stats = self.stats
        return result

    # -- checkpoints --------------------------------------------------------------------
    #: Options that must agree between a checkpoint and the run resuming from it.
    RESUME_OPTIONS = ("dt", "order", "rtol", "xtol", "max_iter", "lag", "refresh_ratio",
                      "floor_tol", "retry", "dt_min", "grow_after")

    def problem_hash(self, dt=1e-3) -> str:
        cache = self.__dict__.setdefault("_hashes", {})
        if dt not in cache:
            cache[dt] = self._problem_hash(dt)
        return cache[dt]

    def _problem_hash(self, dt) -> str:
        """sha256 (hex) identifying the discrete problem: mesh arrays and tags, materials
        (numbers and their viscosity laws at a few fluid fractions), interfaces, boundary
        condition specs, the block layout, and the data at a few points: Dirichlet values
        at ``t = dt``, initial (or history) state, body forces, tractions and sources at
        ``t = dt``. Callables are identified by their values there, not their code."""
        from ..model.materials import NUMBERS
        from ..model.problem import _element_points, _facet_points

        h = hashlib.sha256()

        def add(*items):
            for it in items:
                if isinstance(it, np.ndarray):
                    h.update(f"{it.dtype}{it.shape}".encode())
                    h.update(np.ascontiguousarray(it).tobytes())
                else:
                    h.update(repr(it).encode())
                h.update(b"\0")

        pb, mesh = self.problem, self.problem.mesh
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
            pb.iota_value is None, self.pin_multiplier_ends, self.disc.intorder,
            [(n, f.n) for n, f in self.layout.fields.items()])
        t = float(dt)
        add("dirichlet data", self.dirichlet_values(np.zeros(self.layout.size), t))
        add("initial", self.initial_state(0.0), self._initial_vs(0.0))
        for k, els in mesh.subdomains.items():
            X, Y = _element_points(mesh, els)
            for fun in (pb.body_force_solid, pb.body_force_fluid):
                if fun is not None:
                    add("body force", k, np.asarray(fun(X, Y, t, k), dtype=float))
            src = pb.sources
            if src is not None:
                keys = ("mixture_momentum", "fluid_momentum", "mass")
                vals = src.sources(X, Y, t, k) if hasattr(src, "sources") else {
                    q: src.source(q, X, Y, t, k) for q in keys}
                for q in keys:
                    add("source", k, q, np.asarray(vals[q], dtype=float))
        for bc in pb.tractions:
            if bc.value is None:
                continue
            for tag in bc.tags:
                f = np.asarray(mesh.boundaries[tag])
                for k in np.unique(self.disc.owner[mesh.f2t[0, f]]):
                    sub = self.disc.subdomains[k]
                    X, Y = _facet_points(mesh, f[self.disc.owner[mesh.f2t[0, f]] == k])
                    add("traction data", tag, sub, np.asarray(bc.value(X, Y, t, sub), dtype=float))
        return h.hexdigest()

    def _write_checkpoint(self, opts, n, nsteps, hist, prev, level, successes, result):
        """Everything :meth:`run` needs to continue after step ``n`` (atomic write)."""
        from ..io import atomic_write

        st = self.stats
        meta = {
            "format": "skporo-checkpoint", "version": CHECKPOINT_VERSION,
            "problem_hash": self.problem_hash(opts.dt), "dofs": int(self.layout.size),
            "options": {k: getattr(opts, k) for k in self.RESUME_OPTIONS},
            "t_end": opts.t_end, "linear_solver": opts.linear_solver,
            "n": int(n), "nsteps": int(nsteps), "t": n * opts.dt, "complete": n == nsteps,
            "hist": len(hist), "prev": prev, "level": level, "successes": successes,
            "rscale": {k: float(v) for k, v in self._rscale.items()},
            "factored": bool(getattr(self, "_factored", False) and opts.lag),
            "stats": {"steps": st.steps, "newton_iterations": list(map(int, st.newton_iterations)),
                      "assembly_s": st.assembly_s, "factor_s": st.factor_s,
                      "solve_s": st.solve_s, "factorizations": st.factorizations,
                      "retries": st.retries, "substeps": st.substeps},
            "times": list(result.times),
        }
        arrays = {}
        for j, (x, vs) in enumerate(hist):
            arrays[f"x{j}"], arrays[f"vs{j}"] = x, vs
        if meta["factored"]:
            xj, sj = self._jac_point
            arrays["jac_x"] = xj
            for key in ("h_vs", "h_as", "h_v"):
                arrays[f"jac_{key}"] = sj[key]
            meta["jac_t"], meta["jac_c"] = float(sj["t"]), float(sj["c"])
        arrays["out_x"] = np.array(result.states).reshape(-1, self.layout.size)
        arrays["out_vs"] = np.array(result.solid_velocities).reshape(-1, self.layout.size)
        arrays["meta"] = np.array(json.dumps(meta))
        atomic_write(opts.checkpoint, lambda f: np.savez(f, **arrays))

    def _load_checkpoint(self, path, opts, nsteps, solver, result):
        """Restore the state of a checkpoint (see :meth:`_write_checkpoint`); refactorize
        the lagged Jacobian at its recorded linearisation point."""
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
        if meta["dofs"] != self.layout.size:
            raise ValueError(f"resume: {str(path)!r} belongs to a different problem "
                             f"({meta['dofs']} dofs, this one has {self.layout.size})")
        if meta["problem_hash"] != self.problem_hash(opts.dt):
            raise ValueError(f"resume: {str(path)!r} belongs to a different problem (the "
                             "mesh, materials, interfaces, boundary or initial data differ)")
        for k in self.RESUME_OPTIONS:
            if meta["options"][k] != getattr(opts, k):
                raise ValueError(f"resume: {str(path)!r} was written with {k} = "
                                 f"{meta['options'][k]!r}, not {getattr(opts, k)!r}")
        if meta["n"] > nsteps:
            raise ValueError(f"resume: {str(path)!r} is at t = {meta['t']:g} s, beyond "
                             f"t_end = {opts.t_end:g} s")
        hist = [(data[f"x{j}"].copy(), data[f"vs{j}"].copy()) for j in range(meta["hist"])]
        self._rscale = dict(meta["rscale"])
        st = self.stats
        for k, v in meta["stats"].items():
            setattr(st, k, list(v) if isinstance(v, list) else v)
        for t, x, vs in zip(meta["times"], data["out_x"], data["out_vs"], strict=True):
            result.add(t, x, vs)
        if meta["factored"]:
            state = {"t": meta["jac_t"], "c": meta["jac_c"],
                     **{k: data[f"jac_{k}"] for k in ("h_vs", "h_as", "h_v")}}
            saved = self._state
            self._state = state
            self._cache.clear()
            t0 = time.perf_counter()
            _, K = self.assembler.jacobian(data["jac_x"], state)
            K = self._condense(K)
            self._factor(solver, K, data["jac_x"], state["t"])
            self.stats.assembly_s += time.perf_counter() - t0
            self._factored = True
            self._cache.clear()
            self._state = saved
        return {"n": meta["n"], "hist": hist, "prev": meta["prev"], "level": meta["level"],
                "successes": meta["successes"]}

    def _initial_vs(self, t=0.0):
        """Nodal ``v_s`` at ``t <= 0`` from the history (or initial) data; zero if absent."""
        vs = np.zeros(self.layout.size)
        pb = self.problem
        g, locs, comps = self.disc.doflocs("u")
        if pb.history is not None:
            val = pb.history("v_s", locs[0], locs[1], None, t)
        elif pb.initial is not None:
            val = pb.initial("v_s", locs[0], locs[1], None)
        else:
            return vs
        vs[g] = np.asarray(val, dtype=float)[comps, np.arange(comps.size)]
        _finite_or_raise(vs[g], f"{'history' if pb.history else 'initial'} value of 'v_s'",
                         t, locs[0], locs[1])
        return vs
