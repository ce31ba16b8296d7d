"""The run loop: a :class:`Solver` wires the layers and time-steps a problem.

* the weak form (:class:`skporo.model.weakform.WeakForm`): which terms on which domains;
* the assembler (:class:`skporo.fem.assembly.Assembler`): residual and complex-step
  Jacobian;
* the constraints (:class:`skporo.solver.constraints.Constraints`): Dirichlet data and
  condensation;
* Newton (:class:`skporo.solver.newton.Newton`) on the system of one time level
  (:class:`LevelSystem`);
* BDF (:mod:`skporo.solver.bdf`): the history and the time level;
* checkpoints (:mod:`skporo.solver.checkpoint`).
"""

from __future__ import annotations

import numpy as np

from ..errors import DataError, NewtonError, check_finite
from ..fem.assembly import Assembler
from ..fem.discretization import MMS_KEYS, Discretization
from ..fem.linsolve import make_solver
from ..fem.tensors import det
from ..memory import trim_heap
from ..model.kinematics import deformation_gradient
from ..model.weakform import WeakForm
from ..parallel.mpi import resolve_backend
from ..progress import Progress
from . import adaptive, bdf, checkpoint
from .constraints import Constraints
from .newton import Newton
from .options import SolverOptions, Stats


def given_step_times(opts: SolverOptions):
    """The end times [s] of the steps ``opts.time_steps`` (their running sums; the last is
    ``t_end`` exactly)."""
    ts = np.cumsum(np.asarray(opts.time_steps, dtype=float))
    ts[-1] = opts.t_end
    return [float(t) for t in ts]


class LevelSystem:
    """The nonlinear system of one time level, in the shape :class:`Newton` takes
    (:class:`skporo.solver.newton.NonlinearSystem`)."""

    def __init__(self, solver: Solver, level: bdf.TimeLevel):
        self.solver, self.level, self.t = solver, level, level.t
        L = solver.layout
        self.blocks = {n: L.slice(n) for n in L.fields}
        self.fixed = solver.constraints.fixed

    def residual(self, x):
        return self.solver.residual(x, self.level)

    def jacobian(self, x):
        return self.solver.jacobian(x, self.level, constrained=True)

    def check(self, x):
        self.solver.check_admissible(x, self.t)


class Solver:
    """Builds the discretization of a :class:`skporo.model.problem.Problem` and time-steps it.

    ``intorder`` is the volume quadrature order. The multiplier dofs at interface end
    points on a ``v``-Dirichlet wall are unknowns; ``pin_multiplier_ends=True`` condenses
    them to ``Problem.iota_value`` instead (it removes their hat functions from the test
    space of ``[[v_flt]]·m`` and cost the paper case a factor 1.8 in the ``u_s`` error at
    n = 16). When both components of ``v`` are prescribed on the whole outer boundary
    nothing fixes the pressure level, and ``p`` is set to 0 at one node of the first
    subdomain (:attr:`gauge`, its global dof). ``compiled``: the volume Jacobian from the
    compiled kernel (:class:`skporo.model.weakform.WeakForm`; ``"auto"``: on large
    subdomains when numba is installed).

    ``backend``: ``"serial"``, ``"petsc"`` (distributed over the MPI ranks,
    :mod:`skporo.parallel`) or ``"auto"`` (petsc under ``mpirun`` with several ranks);
    ``partition``: how the petsc backend splits the elements (``"bisection"``, ``"x"``
    or ``"y"`` strips, or an array of element ranks). A run whose
    ``SolverOptions.backend`` names another backend rebuilds the discretization for it.

    Attributes
    ----------
    problem, disc, layout : Problem, Discretization, Layout
    weakform : WeakForm
    assembler : Assembler
    constraints : Constraints
    fixed : ndarray
        Constrained dofs (``constraints.fixed``).
    stats : Stats
        Counters of every run of this solver.
    level : TimeLevel or None
        The time level of the last step solved (the default of :meth:`residual`).
    nonlinear : Newton or None
        The Newton solver of the current (or last) run.
    """

    def __init__(self, problem, intorder: int = 4, pin_multiplier_ends: bool = False,
                 compiled="auto", backend: str = "auto", partition="bisection"):
        problem.check()
        self.problem = problem
        self.pin_multiplier_ends = pin_multiplier_ends
        self.intorder, self.compiled, self.partition = intorder, compiled, partition
        self.stats = Stats()
        self.level: bdf.TimeLevel | None = None
        self.nonlinear: Newton | None = None
        self._setup(resolve_backend(backend))
        trim_heap()           # the setup's freed temporaries (skporo.memory)

    def _setup(self, backend):
        """Discretization, weak form, assembler and constraints for ``backend``."""
        problem = self.problem
        self.backend, self.dist, owned = backend, None, None
        if backend == "petsc":
            from ..parallel import mpi
            from ..parallel.partition import make_partition

            comm = mpi.comm()
            part = make_partition(problem.mesh, comm.size, self.partition)
            owned = part == comm.rank
        itf = {s: (i.minus, i.plus) for s, i in problem.interfaces.items()}
        self.disc = d = Discretization(problem.mesh, itf, intorder=self.intorder,
                                       owned=owned)
        self.layout = d.layout
        self.weakform = WeakForm(problem, d, self.compiled)
        self.terms = self.weakform.terms
        self.assembler = Assembler(self.terms, self.layout.size, diagonal=owned is None)
        self.constraints = Constraints(problem, d, self.pin_multiplier_ends)
        self.fixed = self.constraints.fixed
        self.gauge = self.constraints.gauge
        if backend == "petsc":
            from ..parallel.partition import dof_owners
            from ..parallel.petsc import Distribution

            self.dist = Distribution(comm, dof_owners(d, part))
            L = self.layout
            kinds = {n: L.parse(n)[0] for n in L.fields}
            self.dist.set_splits({
                "momentum": [L.slice(n) for n, k in kinds.items() if k in ("u", "v")],
                "constraint": [L.slice(n) for n, k in kinds.items() if k in ("p", "iota")]})

    def _linear_solver(self, opts):
        """The linear solver of a run (and the discretization rebuilt if ``opts``
        names another backend)."""
        backend = resolve_backend(opts.backend)
        if backend != self.backend:
            self._setup(backend)
        if self.dist is not None:
            from ..parallel.petsc import PetscSolver

            return PetscSolver(self.dist, debug=opts.check_solves)
        return make_solver(opts.linear_solver, debug=opts.check_solves, size=self.layout.size)

    # -- the discrete equations ---------------------------------------------------------
    def residual(self, x, level: bdf.TimeLevel | None = None):
        """Global residual ``R(x)`` at a time level (default: the last one solved);
        unconstrained (rows of fixed dofs included). Distributed: summed over the ranks,
        the same on every rank."""
        R = self.assembler.residual(x, self._level(level))
        return R if self.dist is None else self.dist.reduce(R)

    def jacobian(self, x, level: bdf.TimeLevel | None = None, constrained: bool = False):
        """``(R, K)`` at ``x``: the residual and its consistent Jacobian (CSR), with
        identity rows and columns at the fixed dofs if ``constrained``. Distributed:
        ``R`` summed over the ranks and ``K`` the global PETSc matrix
        (:class:`skporo.parallel.petsc.DistributedJacobian`)."""
        R, K = self.assembler.jacobian(x, self._level(level))
        if self.dist is None:
            return (R, self.constraints.condense(K)) if constrained else (R, K)
        # distributed: this rank's part, summed into the global PETSc matrix
        if constrained:
            K = self.constraints.condense(K, diagonal=0.0)
        fixed = self.fixed if constrained else np.zeros(0, dtype=int)
        return self.dist.reduce(R), self.dist.matrix(K, fixed)

    def _level(self, level):
        level = self.level if level is None else level
        if level is None:
            raise ValueError("no time level: pass one (Solver.time_level) or run a step first")
        return level

    def time_level(self, t, dt, a, history) -> bdf.TimeLevel:
        """The :class:`~skporo.solver.bdf.TimeLevel` at ``t`` for a step ``dt`` with BDF
        coefficients ``a`` (a triple, or the order of a constant step) from ``history``
        (a :class:`~skporo.solver.bdf.History` or a list of ``(x, vs)``, newest first)."""
        if not isinstance(history, bdf.History):
            history = bdf.History(history)
        return history.level(t, dt, a, self.layout.slice(self.layout.DISPLACEMENT))

    def dirichlet_values(self, x, t):
        """Write the constraint values at time ``t`` into ``x`` (in place; see
        :meth:`Constraints.apply`)."""
        return self.constraints.apply(x, t)

    def check_admissible(self, x, t):
        """:class:`NewtonError` if ``J <= 0`` at a quadrature point of a subdomain
        (distributed: on any rank's elements, raised on every rank)."""
        msg = None
        for term in self.terms:
            if term.domain.kind != "volume":
                continue
            _, Gu = term.domain.traces["u"].evaluate(x)
            J = det(deformation_gradient(Gu))
            if J.min() <= 0:
                e = np.unravel_index(np.argmin(J), J.shape)[0]
                msg = (f"J = {J.min():.3g} <= 0 in subdomain {term.domain.name!r} at t = "
                       f"{t:.6g} s (element {e} of the subdomain): the solid motion is no "
                       "longer invertible")
                break
        if self.dist is not None:
            msg = self.dist.first(msg)
        if msg is not None:
            raise NewtonError(msg)

    # -- initial state ------------------------------------------------------------------
    def _initial_data(self, t):
        """``(function(key, X, Y[, Z], where), word)`` giving the data at ``t <= 0``."""
        pb = self.problem
        if pb.history is not None:
            return (lambda key, *args: pb.history(key, *args, t)), "history"
        return pb.initial, "initial"

    def initial_state(self, t=0.0):
        """Global vector from ``problem.initial`` (t = 0) or ``problem.history`` (t <= 0)."""
        x = np.zeros(self.layout.size)
        init, word = self._initial_data(t)
        if init is None:
            return x
        L = self.layout
        for name in L.fields:
            kind, where = L.parse(name)
            key = MMS_KEYS[kind]
            g, locs, comps = self.disc.doflocs(name)
            val = np.asarray(init(key, *locs, where), dtype=float)
            x[g] = val[comps, np.arange(comps.size)] if val.ndim == 2 else val
            check_finite(x[g], f"{word} value of {key!r} for block {name!r}", t, *locs)
        return x

    def initial_solid_velocity(self, t=0.0):
        """Nodal ``v_s`` at ``t <= 0`` from the history (or initial) data; zero if absent."""
        vs = np.zeros(self.layout.size)
        init, word = self._initial_data(t)
        if init is None:
            return vs
        g, locs, comps = self.disc.doflocs(self.layout.DISPLACEMENT)
        val = init("v_s", *locs, None)
        vs[g] = np.asarray(val, dtype=float)[comps, np.arange(comps.size)]
        check_finite(vs[g], f"{word} value of 'v_s'", t, *locs)
        return vs

    def initial_history(self, dt, levels: int = 2) -> bdf.History:
        """The BDF history at the start: the state at 0 (and at ``-dt``, ..., ``-(levels -
        1) dt`` when the problem gives a history), constraint values applied."""
        times = ((0.0,) + tuple(-j * dt for j in range(1, levels))
                 if self.problem.history is not None else (0.0,))
        return bdf.History([(self.dirichlet_values(self.initial_state(tj), tj),
                             self.initial_solid_velocity(tj)) for tj in times], times)

    # -- time stepping ------------------------------------------------------------------
    def newton(self, x, t, opts, linear):
        """Solve the system of the current time level (:attr:`level`, at ``t``) from the
        predictor ``x``; returns ``(x, linear solves)``."""
        x = self.dirichlet_values(x.copy(), t)
        return self.nonlinear.solve(LevelSystem(self, self.level), x)

    def step(self, t, dt, a, history: bdf.History, opts, linear):
        """One BDF step of size ``dt`` to ``t`` with coefficients ``a``; returns the state,
        the nodal solid velocity and the number of linear solves."""
        self.level = self.time_level(t, dt, a, history)
        x, its = self.newton(history.predict(t, opts.predictor), t, opts, linear)
        vs = history.solid_velocity(x, self.level, self.layout.slice(self.layout.DISPLACEMENT))
        return x, vs, its

    def run(self, opts: SolverOptions, callback=None, resume=None):
        """Time-step from 0 to ``opts.t_end``; returns a :class:`skporo.post.results.Result`.

        ``callback(n, t, x, vs)`` is called after every step of ``dt`` with the state and
        the nodal solid velocity (``vs``, u block). ``resume``: a checkpoint file written
        by a run of the same problem with the same options (``t_end`` may be larger);
        the run continues after its last step (see :class:`SolverOptions`). The options
        are validated first (``ValueError`` naming the option), the checkpoint path too
        (``OSError``)."""
        from ..io import check_output_file
        from ..post.results import FieldSpace, Result

        nsteps = opts.validate()
        if opts.adaptive or opts.time_steps is not None:
            if resume is not None:
                raise ValueError("resume: not available with adaptive=True or time_steps")
            return self._run_adaptive(opts, callback)
        opts, resume = checkpoint.automatic(self, opts, resume)
        if resolve_backend(opts.backend) == "petsc" and (opts.checkpoint or resume):
            raise ValueError("SolverOptions.checkpoint / resume: not available with the "
                             "petsc backend")
        if opts.checkpoint is not None:
            check_output_file(opts.checkpoint, what="checkpoint")
        linear = self._linear_solver(opts)
        self.nonlinear = Newton(opts, linear, self.stats)
        J = opts.min_level()
        out_steps = {int(round(tt / opts.dt)) for tt in opts.output_times}
        result = Result(FieldSpace.of(self))
        bar = Progress(opts.t_end, f"{self.layout.size} dofs", enabled=opts.progress)
        if resume is not None:
            ck = checkpoint.load(self, resume, opts, nsteps, result)
            n0, hist, prev, level, successes = (ck["n"], ck["hist"], ck["prev"], ck["level"],
                                                ck["successes"])
        else:
            hist = self.initial_history(opts.dt)
            n0, level, successes = 0, 0, 0
            prev = 0 if len(hist) > 1 else None   # level of the step between hist[1] and [0]
            if 0 in out_steps:
                result.add(0.0, *hist[0])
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
                a = bdf.coefficients(order, level, prev)
                try:
                    xnew, vsnew, k = self.step(t, h, a, hist, opts, linear)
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
                    self.nonlinear.invalidate()
                    self.stats.retries += 1
                    bar.note(f"step {n}: Newton failed at t = {t:.6g} s with dt = {h:.4g} s; "
                             f"cutting the step to {h / 2:.4g} s")
                    continue
                its += k
                if tries:
                    tries.append(f"[{len(tries) + 1}] t = {t:.6g} s, dt = {h:.4g} s: converged "
                                 f"({k} solves)")
                hist.push(xnew, vsnew, t)
                prev = level
                pos = end
                if level > 0:
                    self.stats.substeps += 1
                    successes += 1
                    if successes >= opts.grow_after and pos % (2 * units) == 0:
                        level -= 1          # grow back (lands on the coarser grid)
                        successes = 0
                        self.nonlinear.invalidate()
            xnew, vsnew = hist[0]
            self.stats.steps += 1
            self.stats.newton_iterations.append(its)
            if n in out_steps or n == nsteps:
                result.add(t_n, xnew, vsnew)
            bar.update(t_n, f"step {n}/{nsteps}, Newton {its}")
            if opts.checkpoint is not None and (n % opts.checkpoint_every == 0 or n == nsteps):
                checkpoint.write(self, opts, n, nsteps, hist, prev, level, successes, result)
            if callback is not None:
                callback(n, t_n, xnew, vsnew)
        bar.close()
        self._release(linear)
        result.stats = self.stats
        return result

    def _release(self, linear):
        """Free the factorization at the end of a run (the largest allocation; error norms
        and outputs come after it)."""
        if hasattr(linear, "release"):
            linear.release()
        self.nonlinear.invalidate()

    def _run_adaptive(self, opts, callback=None):
        """Variable-step BDF (see :class:`SolverOptions` and :mod:`skporo.solver.adaptive`):
        with local error control (``adaptive=True``) or on the given ``time_steps``;
        ``callback(n, t, x, vs)`` after every accepted step; ``Result.steps`` lists them
        (``t``, ``dt``, ``order``, ``newton`` linear solves, ``error`` estimate,
        ``rejected`` tries before it and their step sizes ``rejected_dt``)."""
        from ..post.results import FieldSpace, Result

        linear = self._linear_solver(opts)
        self.nonlinear = Newton(opts, linear, self.stats)
        L, st = self.layout, self.stats
        us = L.slice(L.DISPLACEMENT)
        ctl = adaptive.StepController(
            {n: L.slice(n) for n in L.fields if L.parse(n)[0] in opts.error_fields},
            opts.rtol, opts.atol)
        given = opts.time_steps is not None
        select = not given and opts.max_order > 2      # order selection
        t_end, per = opts.t_end, opts.error_per
        dt_min = opts.dt * 1e-6 if opts.dt_min is None else opts.dt_min
        dt_max = t_end if opts.dt_max is None else opts.dt_max
        grid = given_step_times(opts) if given else None
        h = grid[0] if given else min(opts.dt, dt_max)
        hist = self.initial_history(h if given else opts.dt,
                                    max(2, opts.max_order) if given or select else 2)
        hist.depth = max(3, opts.max_order + 1)
        result = Result(FieldSpace.of(self))
        result.steps = []
        bar = Progress(t_end, f"{self.layout.size} dofs", enabled=opts.progress)
        pending = sorted({float(tt) for tt in opts.output_times if tt > 0} | {t_end})
        if 0 in opts.output_times:
            result.add(0.0, *hist[0])
        t, n = 0.0, 0
        k_next, at_order, fails = 1, 0, 0   # order selection: next order, steps at it
        tries, rejected_dt = [], []
        while t < t_end and t_end - t > 1e-12 * t_end:
            if given:
                t1 = grid[n]
                h = t1 - t
                k = min(opts.max_order, len(hist))
            else:
                if t + 1.1 * h >= t_end:
                    h = t_end - t                 # land on t_end (at most 10 % longer)
                t1 = t_end if h == t_end - t else t + h
                k = max(1, min(k_next if select else opts.max_order, len(hist) - 1))
            times = [t1] + hist.times[:k + 1]
            a = adaptive.bdf_coefficients(k, times)
            x_pred = hist.predict(t1, k)
            self.level = self.time_level(t1, h, a, hist)
            try:
                x, its = self.newton(x_pred, t1, opts, linear)
            except DataError:
                raise
            except NewtonError as exc:
                if given:
                    raise NewtonError(f"given step {n + 1} (t = {t1:.6g} s, dt = {h:.4g} s): "
                                      f"{exc}") from None
                tries.append(f"t = {t1:.6g} s, dt = {h:.4g} s: {exc}")
                rejected_dt.append(h)
                st.rejections += 1
                fails += 1
                self.nonlinear.invalidate()
                h *= 0.25
                if h < dt_min:
                    raise NewtonError(f"adaptive step at t = {t:.6g} s failed down to dt_min = "
                                      f"{dt_min:.4g} s; tries: " + "; ".join(tries)) from None
                continue
            x_pred[self.fixed] = x[self.fixed]   # constraint data are not integration error
            err = None
            if not given or len(hist) > k:
                err = ctl.error(x, x_pred, adaptive.lte_factor(times, a, k))
                if per == "unit step":
                    err *= t_end / h              # error per unit step, relative to t_end
            if not given and not err <= 1.0:
                tries.append(f"t = {t1:.6g} s, dt = {h:.4g} s: error estimate {err:.3g}")
                rejected_dt.append(h)
                st.rejections += 1
                fails += 1
                h *= min(0.9, ctl.factor(err, k, per))
                if h < dt_min:
                    raise NewtonError(f"adaptive step at t = {t:.6g} s: the error estimate "
                                      f"stays above the tolerance down to dt_min = "
                                      f"{dt_min:.4g} s") from None
                if select and fails >= 2:        # repeated failures: lower the order
                    k_next, at_order = max(1, k - 1), 0
                continue
            errs = (adaptive.order_errors(ctl, x, hist, t1, k, opts.max_order, self.fixed)
                    if select else None)
            vs = hist.solid_velocity(x, self.level, us)
            hist.push(x, vs, t1)
            n += 1
            st.steps += 1
            st.newton_iterations.append(its)
            result.steps.append({"t": t1, "dt": h, "order": k, "newton": its, "error": err,
                                 "rejected": len(tries), "rejected_dt": rejected_dt})
            tries, rejected_dt, fails = [], [], 0
            while pending and pending[0] <= t1 * (1 + 1e-12):
                tt = pending.pop(0)
                result.add(tt, *(hist.interpolate(tt, max(2, k)) if tt < t1 else (x, vs)))
            bar.update(t1, f"dt = {h:.3g} s, order {k}, step {n}, Newton {its}")
            if callback is not None:
                callback(n, t1, x, vs)
            t = t1
            if given:
                continue
            k_next, at_order, h = self._next_order_and_step(ctl, opts, k, at_order, err, errs,
                                                            h, dt_max)
        bar.close()
        self._release(linear)
        result.stats = st
        return result

    @staticmethod
    def _next_order_and_step(ctl, opts, k, at_order, err, errs, h, dt_max):
        """``(order, steps at it, step [s])`` after an accepted step of order ``k`` and
        size ``h`` with error estimate ``err``: the same order and ``h`` times the
        controller's factor, or, with order selection (``errs``: the estimates by order,
        :func:`skporo.solver.adaptive.order_errors`) after ``k + 1`` steps at ``k``, the
        order that allows the largest step."""
        per = opts.error_per
        scale = opts.t_end / h if per == "unit step" else 1.0
        at_order += 1
        q, e = k, err
        if errs and at_order >= k + 1:
            scaled = {j: v * scale for j, v in errs.items()}
            q = ctl.choose_order(scaled, k, per)
            if q != k:
                e, at_order = scaled[q], 0
        return q, at_order, min(h * ctl.factor(e, q, per), dt_max)

    def problem_hash(self, dt=1e-3) -> str:
        """sha256 (hex) identifying the discrete problem (:func:`checkpoint.problem_hash`)."""
        cache = self.__dict__.setdefault("_hashes", {})
        if dt not in cache:
            cache[dt] = checkpoint.problem_hash(self, dt)
        return cache[dt]
