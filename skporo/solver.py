"""Newton–BDF driver for `eq: Abstract FEM mixture`.

The global residual collects the terms of :mod:`skporo.physics` over the volumes,
interfaces and natural boundaries; Dirichlet data (and the multiplier dofs at interface
ends on a ``v``-Dirichlet boundary) are condensed by identity rows. Time derivatives are
BDF (one table, :data:`BDF`), applied twice for the solid acceleration: ``v_s`` is kept as
a nodal history computed from ``u``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from . import physics
from .assembly import Assembler, Term
from .discretization import Discretization
from .linsolve import make_solver
from .problem import Dirichlet

#: BDF coefficients ``a`` with ``dq/dt ~ (a[0] q^{n+1} + a[1] q^n + a[2] q^{n-1}) / dt``.
BDF = {1: (1.0, -1.0, 0.0), 2: (1.5, -2.0, 0.5)}


class NewtonError(RuntimeError):
    """Newton did not converge (message gives time, step and residual history)."""


@dataclass
class SolverOptions:
    """Time and Newton settings.

    dt [s], t_end [s], order (BDF 1 or 2; the first step is BDF1 unless the problem
    gives an exact history), rtol (per-block scaled residual), xtol (per-block relative
    increment), max_iter, linear solver name (``auto``, ``superlu``, ``pardiso``),
    progress (a progress line per step), output_times (store the solution there; the
    final time always), lag (keep the Jacobian's factorization while Newton contracts by
    at least ``refresh_ratio`` per iteration), retry (a failed step is retried once as
    two BDF1 half steps; if that fails too the run stops with both errors), floor_tol (a scaled residual below it that
    stops decreasing with a fresh Jacobian is the round-off floor: accepted).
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


@dataclass
class Stats:
    steps: int = 0
    newton_iterations: list = field(default_factory=list)
    assembly_s: float = 0.0
    factor_s: float = 0.0
    solve_s: float = 0.0
    factorizations: int = 0
    retries: int = 0


class Solver:
    """Builds the discretization of a :class:`skporo.problem.Problem` and time-steps it."""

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
        return {k: np.asarray(vals[k]).reshape(np.shape(vals[k])[:-1] + shape) for k in keys}

    def _body(self, dom, k, t):
        pb = self.problem
        X = dom.x
        out = {}
        for name, fun in (("b_s", pb.body_force_solid), ("b_f", pb.body_force_fluid)):
            out[name] = 0.0 if fun is None else np.asarray(
                fun(X[0].ravel(), X[1].ravel(), t, k)).reshape((2,) + X.shape[1:])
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
                lookup = dict(zip(gd.tolist(), range(gd.size)))
                idx = np.array([lookup[g] for g in dofs.tolist()], dtype=int)
                self._bcs.append((dofs, locs[:, idx], comps[idx], bc, k))
        # multiplier dofs at interface ends on a v-Dirichlet boundary: free by default
        self._iota_fixed = []
        if v_dirichlet_facets and self.pin_multiplier_ends:
            vf = np.concatenate(v_dirichlet_facets)
            vnodes = np.unique(mesh.facets[:, vf])
            for s in pb.interfaces:
                f = L.fields[f"iota:{s}"]
                nodes = vnodes[f.compact[vnodes] >= 0]
                if nodes.size:
                    self._iota_fixed.append((f.offset + f.compact[nodes], mesh.p[:, nodes], s))
        if pb.rigid_skeleton:
            g, locs, comps = d.doflocs("u")
            self._bcs.append((g, locs, comps, Dirichlet("u", (), 0.0), None))
        alld = [b[0] for b in self._bcs] + [i[0] for i in self._iota_fixed]
        self.fixed = np.unique(np.concatenate(alld)) if alld else np.zeros(0, dtype=int)

    def dirichlet_values(self, x, t):
        """Write the Dirichlet data at time ``t`` into ``x`` (in place)."""
        for dofs, locs, comps, bc, k in self._bcs:
            if callable(bc.value):
                val = np.asarray(bc.value(locs[0], locs[1], t, k), dtype=float)
                if val.ndim == 2:
                    val = val[comps, np.arange(comps.size)]
            else:
                val = np.full(dofs.size, float(bc.value))
            x[dofs] = val
        for dofs, p, s in self._iota_fixed:
            fun = self.problem.iota_value
            x[dofs] = 0.0 if fun is None else fun(p[0], p[1], t, s)
        return x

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
        return x

    # -- time stepping ------------------------------------------------------------------
    def _set_step(self, t, dt, order, hist):
        """Histories for BDF ``order`` at time ``t`` from ``hist = [(x, vs), ...]``
        (newest first)."""
        a = BDF[order]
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
            if fresh:
                R, K = self.assembler.jacobian(x, self._state)
                K = self._condense(K)
            else:
                R = self.assembler.residual(x, self._state)
            R[fixed] = 0.0
            t1 = time.perf_counter()
            self.stats.assembly_s += t1 - t0
            norms = self._block_norms(R)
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
                solver.factor(K)
                self._factored = True
                self.stats.factorizations += 1
                self.stats.factor_s += time.perf_counter() - t1
                fresh = False
            t2 = time.perf_counter()
            dx = solver.solve(-R)
            self.stats.solve_s += time.perf_counter() - t2
            nsolve += 1
            x = x + dx
            self._check_J(x, t)
            L = self.layout
            inc = max(np.abs(dx[L.slice(n)]).max(initial=0.0)
                      / max(np.abs(x[L.slice(n)]).max(initial=0.0), 1e-300)
                      for n in L.fields if L.fields[n].n)
        raise NewtonError(f"Newton did not converge at t = {t:.6g} s after {opts.max_iter} "
                          f"iterations; scaled residual history: "
                          + ", ".join(f"{h:.2e}" for h in history))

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

    def _step(self, t, dt, order, hist, opts, solver):
        """One BDF step to ``t``; returns the state, the nodal solid velocity and the
        number of linear solves."""
        self._set_step(t, dt, order, hist)
        self._cache.clear()
        x, its = self.newton(hist[0][0], t, opts, solver)
        a = BDF[order]
        us = self.layout.slice("u")
        vs = np.zeros_like(x)
        vs[us] = (a[0] * x[us] + sum(a[j] * hist[j - 1][0][us]
                                     for j in range(1, order + 1))) / dt
        return x, vs, its

    def run(self, opts: SolverOptions, callback=None):
        """Time-step from 0 to ``opts.t_end``; returns a :class:`skporo.results.Result`.

        ``callback(n, t, x, vs)`` is called after every step with the state and the nodal
        solid velocity (``vs``, u block)."""
        from .results import Result

        if opts.order not in BDF:
            raise ValueError(f"BDF order must be 1 or 2, got {opts.order}")
        if not (opts.dt > 0 and opts.t_end > 0):
            raise ValueError(f"dt = {opts.dt} and t_end = {opts.t_end} must be positive")
        solver = make_solver(opts.linear_solver)
        self._rscale = {}
        hist = []
        for tj in ((0.0, -opts.dt) if self.problem.history is not None else (0.0,)):
            x = self.dirichlet_values(self.initial_state(tj), tj)
            hist.append((x, self._initial_vs(tj)))
        nsteps = int(round(opts.t_end / opts.dt))
        out_steps = {int(round(tt / opts.dt)) for tt in opts.output_times}
        result = Result(self)
        if 0 in out_steps:
            result.add(0.0, *hist[0])
        t = 0.0
        wall0 = time.perf_counter()
        for n in range(1, nsteps + 1):
            t = n * opts.dt
            order = min(opts.order, len(hist))
            try:
                xnew, vsnew, its = self._step(t, opts.dt, order, hist, opts, solver)
            except NewtonError as first:
                if not opts.retry:
                    raise
                # retry the step as two BDF1 half steps with a fresh Jacobian
                self.stats.retries += 1
                self._factored = False
                try:
                    x1, vs1, i1 = self._step(t - opts.dt / 2, opts.dt / 2, 1, hist, opts, solver)
                    xnew, vsnew, i2 = self._step(t, opts.dt / 2, 1, [(x1, vs1)], opts, solver)
                except NewtonError as second:
                    raise NewtonError(f"step {n} (t = {t:.6g} s) failed: {first}; retried with "
                                      f"two half steps: {second}") from None
                its = i1 + i2
                self._factored = False
            hist = [(xnew, vsnew)] + hist[:1]
            self.stats.steps += 1
            self.stats.newton_iterations.append(its)
            if n in out_steps or n == nsteps:
                result.add(t, xnew, vsnew)
            if opts.progress:
                el = time.perf_counter() - wall0
                bar = "#" * int(30 * n / nsteps)
                print(f"\r  [{bar:<30s}] step {n}/{nsteps} t = {t:.4g} s, Newton {its}, "
                      f"{el:.0f} s", end="" if n < nsteps else "\n", flush=True)
            if callback is not None:
                callback(n, t, xnew, vsnew)
        result.stats = self.stats
        return result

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
        return vs
