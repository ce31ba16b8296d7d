"""Options and counters of a run, and the step-count check."""

from __future__ import annotations

import math
import numbers
from dataclasses import asdict, dataclass, field

from ..fem.krylov import KrylovOptions
from ..fem.linsolve import SOLVERS
from .bdf import BDF, MAX_ORDER

#: Relative tolerance for ``t_end / dt`` (and output times) to be a whole number of steps.
STEP_TOL = 1e-9

#: Forcing term of the inexact solves when ``SolverOptions.linear_rtol`` is not given.
LINEAR_RTOL = 1e-3

#: Largest ``newton_rtol``, ``newton_xtol`` and ``linear_rtol`` [-]: one digit. Newton's
#: reference magnitude of a block is its largest first residual, so the scaled residual
#: of a step's first iterate is at most 1: ``newton_rtol = 1`` accepts every predictor
#: without a linear solve (from rest: ``p = 0`` everywhere), ``newton_xtol = 1`` any
#: first increment; anything above a tenth is that in all but name.
MAX_TOL = 0.1

#: Linear solvers that are exact to round-off (``linear_rtol`` unused).
EXACT_SOLVERS = ("superlu", "pardiso")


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

    Attributes
    ----------
    dt : float
        Step [s].
    t_end : float
        Final time [s], a whole number of steps.
    order : int
        BDF order, 1 or 2 (the first step is BDF1 unless the problem gives an exact
        history at ``-dt``).
    newton_rtol : float
        Newton converges when every block's residual is below ``newton_rtol`` times the
        block's reference magnitude (its largest first residual so far in the run) ...
    newton_xtol : float
        ... or when the error left after an update, estimated from the increments, is
        below ``newton_xtol`` relative to each block's size (see
        :class:`~skporo.solver.newton.Newton`). Both in ``[0, MAX_TOL]`` (0: that test
        off); :data:`MAX_TOL` says why.
    max_iter : int
        Newton iterations per step before it counts as failed.
    linear_solver : str
        ``auto`` (Pardiso if installed, in mixed precision from 2e5 unknowns; else
        SuperLU), ``superlu``, ``pardiso``, ``pardiso-mixed`` (single-precision
        factors, refined in double as far as ``linear_rtol`` asks: half the factors'
        memory; :mod:`skporo.fem.linsolve`) or ``krylov`` (GMRES with a block
        preconditioner, to ``linear_rtol``: :mod:`skporo.fem.krylov`).
    linear_rtol : float or None
        Relative residual [-] a Newton increment's linear solve may leave,
        ``|R + K dx| <= linear_rtol |R|`` (inexact Newton's forcing term: it adds about
        this much to Newton's contraction), at most :data:`MAX_TOL`. Used by
        ``pardiso-mixed`` (and ``auto`` where it picks it), whose single-precision
        solves are checked against it and refined while it fails, and by ``krylov``,
        whose GMRES stops there (2-norm of the row-equilibrated residual); the direct
        double-precision solvers are exact to round-off, so giving it with ``superlu``,
        ``pardiso`` or the ``petsc`` backend is refused. ``0``: every solve refined to
        double precision (``krylov``: to a relative residual of 1e-10). None (default):
        :data:`LINEAR_RTOL` (:attr:`linear_forcing`).
    krylov : KrylovOptions or None
        Settings of ``linear_solver = "krylov"``
        (:class:`skporo.fem.krylov.KrylovOptions`: Schur-complement approximation
        ``schur``, ``momentum`` block solver, GMRES ``restart`` and ``maxiter``, and the
        tight ``rtol`` of ``linear_rtol = 0``); None: its defaults. Refused with any
        other solver or the petsc backend (never silently unused).
    backend : str
        ``serial`` (one process), ``petsc`` (the Jacobian and its solve distributed over
        the MPI ranks, :mod:`skporo.parallel`; MUMPS unless ``PETSC_OPTIONS`` says
        otherwise, and ``linear_solver`` is not used) or ``auto``: ``petsc`` when
        started by ``mpirun`` with more than one rank, else ``serial``.
    progress : bool
        A progress line per step.
    output_times : tuple of float
        Times [s] at which to store the solution, each on the step grid; the final time
        is always stored.
    lag : bool
        Keep the Jacobian's factorization from one step to the next (within a step it
        is always kept while Newton contracts fast enough; see ``refresh_ratio``).
    refresh_ratio : float
        The factorization is rebuilt when the scaled residual falls by less than this
        factor in one iteration.
    max_rate : float
        A system that converged with a contraction slower than this (the ratio of
        successive increments) leaves the factorization marked as aged: the next system
        starts with a fresh Jacobian.
    floor_tol : float
        A scaled residual below it that stops decreasing with a fresh Jacobian is the
        round-off floor: accepted.
    retry : bool
        Cut back a step whose Newton fails (below); ``False``: the first failure stops
        the run.
    dt_min : float or None
        Smallest cut-back step [s] (default ``dt / 64``, rounded up to ``dt / 2**k``).
    grow_after : int
        Converged sub-steps after which a cut-back step doubles again.
    checkpoint : str or None
        File for checkpoints (below).
    checkpoint_every : int
        Steps between checkpoints.
    check_solves : bool
        Check the residual of every linear solve (``RuntimeError`` above 1e-8 relative),
        for debugging a solver or a matrix.
    predictor : int
        Degree of the polynomial extrapolation of the history that starts Newton
        (0: the previous state; 2, the default: quadratic through three levels).

    Cut-back (``retry``): a step whose Newton fails is redone with half the step, and
    halved again on every further failure down to ``dt_min``; after ``grow_after``
    consecutive converged sub-steps the step doubles again (only where that lands on the
    grid of the smaller step, up to ``dt``), so every step of ``dt`` ends exactly on
    ``n dt``. Sub-steps are BDF2 with the variable-step coefficients
    (:func:`skporo.solver.bdf.bdf2_variable`; BDF1 if ``order = 1`` or there is no second
    history level). If ``dt_min`` fails too, :class:`NewtonError` lists every try.

    Checkpoints: with ``checkpoint`` (a file path) the state needed to continue the run
    bitwise (both BDF history levels, time and step, Newton residual scales, the
    lagged-Jacobian linearisation point, the snapshots so far, options, a hash of the
    problem) is written atomically every ``checkpoint_every`` steps and after the last;
    :meth:`Solver.run` with ``resume=path`` continues from such a file.

    Adaptive steps (``adaptive=True``, :mod:`skporo.solver.adaptive`): ``dt`` is the first
    step, ``t_end`` any time; variable-coefficient BDF of order 1, then up to
    ``max_order`` (1 to 5; with 1 or 2 the order rises to ``max_order`` as soon as the
    history holds ``max_order + 1`` levels, with 3 to 5 it is chosen after every ``k + 1``
    steps at order ``k`` among ``k - 1, k, k + 1``, the one that allows the largest step;
    see ``docs/time.md`` for what the higher orders measured); the local error of the
    differential unknowns (``u``, ``v``) in the weighted RMS norm with ``rtol`` [-] and
    ``atol`` (a number, or a dict by block kind ``"u"`` [m] / ``"v"`` [m/s] or block name;
    default ``rtol`` times each block's largest value) decides acceptance and the next
    step, within ``[dt_min, dt_max]`` (defaults ``dt * 1e-6`` and ``t_end``) and at most
    doubling per step at orders 1 and 2 (BDF2 is zero-stable for ratios below 2.414; 1.5,
    1.25 and 1.1 at orders 3, 4, 5, :data:`skporo.solver.adaptive.GROWTH_LIMIT`); a
    Newton failure shrinks the step by 4. Output times need not be on any grid: the state
    there is the interpolant (of degree ``max(2, order)``) of the accepted steps. The step
    history is ``Result.steps``. No checkpoints in this mode.
    ``error_fields``: the block kinds in the error norm, ``("u",)`` by default: the solid
    displacement is the differential unknown; where the fluid's inertia is small (Darcy
    flow) ``v`` is algebraic like ``p``, and interpolated initial data are not
    consistent with the discrete equations, so ``v`` jumps onto them in the first step
    by the spatial error, which no step size reduces (measured on the paper's case:
    with ``("u", "v")`` the first step is rejected down to any ``dt_min``). Add ``"v"``
    where fluid inertia matters. From rest or after a sudden load the solution is not smooth
    at the start (``sqrt(t)`` under a step load), and only an absolute tolerance lets the
    first steps pass: give ``atol`` in the units of the blocks for such problems.
    ``error_per``: ``"step"`` (the default: the local error of each step, as DAE codes
    do; the error at ``t_end`` falls as ``tol^{2/3}`` with BDF2) or ``"unit step"`` (the
    local error per unit step relative to ``t_end``: the error at ``t_end`` proportional
    to the tolerance, for smooth solutions; a solution with a ``sqrt(t)`` start, as under
    a step load, defeats it, since its error per unit step grows as the step shrinks).

    Given steps (``time_steps``, with ``adaptive=False``): a sequence of step sizes [s],
    positive, that sum to ``t_end`` (within :data:`STEP_TOL` relative), taken as they are
    by the same variable-coefficient BDF as the adaptive mode, with no error control and
    no cut-back (a Newton failure stops the run); for tests of the integrator on
    non-uniform step sequences. The order rises from 1 (or from 2 with a problem's exact
    history, given at ``0, -h_0, -2 h_0, ...`` with ``h_0 = time_steps[0]``) to
    ``max_order`` as history levels accumulate; ``dt`` and ``order`` are not used, output
    times need not be on the steps (interpolated as in adaptive mode), ``Result.steps``
    records every step (its ``error`` is the estimate the adaptive mode would have used,
    ``None`` while the history is too short for it). No checkpoints in this mode.
    """

    dt: float = 1e-3
    t_end: float = 0.1
    order: int = 2
    newton_rtol: float = 1e-9
    newton_xtol: float = 1e-10
    max_iter: int = 12
    linear_solver: str = "auto"
    linear_rtol: float | None = None
    krylov: KrylovOptions | None = None
    backend: str = "auto"
    progress: bool = False
    output_times: tuple = ()
    lag: bool = True
    refresh_ratio: float = 0.1
    max_rate: float = 0.1
    floor_tol: float = 1e-6
    retry: bool = True
    dt_min: float | None = None
    grow_after: int = 2
    checkpoint: str | None = None
    checkpoint_every: int = 10
    predictor: int = 2
    check_solves: bool = False
    adaptive: bool = False
    rtol: float = 1e-4
    atol: object = None
    dt_max: float | None = None
    max_order: int = 2
    error_fields: tuple = ("u",)
    error_per: str = "step"
    time_steps: tuple | None = None

    @property
    def linear_forcing(self) -> float:
        """The forcing term of the inexact linear solves: ``linear_rtol``, or
        :data:`LINEAR_RTOL` when it is not given."""
        return LINEAR_RTOL if self.linear_rtol is None else self.linear_rtol

    def min_level(self) -> int:
        """Largest number of halvings of ``dt`` allowed by ``dt_min``."""
        dt_min = self.dt / 64 if self.dt_min is None else self.dt_min
        return max(0, int(math.floor(math.log2(self.dt / dt_min) + 1e-9)))

    def _real(self, name, lo=None, hi=None, lo_open=False, allow_none=False):
        """``ValueError`` naming the option unless it is a finite number in range."""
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

    def validate(self) -> int:
        """Raise ``ValueError`` naming the option if one is unusable; returns the number
        of steps (0 in adaptive mode)."""
        from ..parallel.mpi import resolve_backend

        resolve_backend(self.backend)           # ValueError naming the option
        if self.adaptive or self.time_steps is not None:
            return self._validate_adaptive()
        n = steps_of(self.dt, self.t_end)
        real, integer = self._real, self._integer
        if self.order not in BDF or isinstance(self.order, bool):
            raise ValueError(f"SolverOptions.order = {self.order!r}: BDF order must be 1 or 2")
        self._validate_newton()
        real("dt_min", 0.0, self.dt, lo_open=True, allow_none=True)
        integer("grow_after", 1)
        integer("checkpoint_every", 1)
        for tt in self.output_times:
            if isinstance(tt, bool) or not isinstance(tt, numbers.Real) \
                    or not (math.isfinite(tt) and 0 <= tt <= self.t_end * (1 + STEP_TOL)):
                raise ValueError(f"SolverOptions.output_times: {tt!r} is not a time in "
                                 f"[0, t_end = {self.t_end:g}]")
            if tt > 0:
                steps_of(self.dt, tt, ("dt", f"output time {tt:g}"))
        return n

    def _integer(self, name, lo):
        v = getattr(self, name)
        if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < lo:
            raise ValueError(f"SolverOptions.{name} = {v!r} must be an integer >= {lo}")

    def _validate_newton(self):
        """The Newton and linear-solver options (every mode): tolerances in range, and
        ``linear_rtol`` given only where a solver uses it."""
        from ..parallel.mpi import resolve_backend

        real = self._real
        real("newton_rtol", 0.0, MAX_TOL)
        real("newton_xtol", 0.0, MAX_TOL)
        real("refresh_ratio", 0.0, 1.0, lo_open=True)
        real("max_rate", 0.0, 1.0, lo_open=True)
        real("floor_tol", 0.0)
        real("linear_rtol", 0.0, MAX_TOL, allow_none=True)
        self._integer("max_iter", 1)
        self._integer("predictor", 0)
        if self.linear_solver not in SOLVERS:
            raise ValueError(f"SolverOptions.linear_solver = {self.linear_solver!r}: use "
                             f"{', '.join(SOLVERS)}")
        self._validate_krylov()
        if self.linear_rtol is None:
            return
        if resolve_backend(self.backend) == "petsc":
            raise ValueError(f"SolverOptions.linear_rtol = {self.linear_rtol:g}: not used "
                             "by the petsc backend (its solves are exact); drop it")
        if self.linear_solver in EXACT_SOLVERS:
            raise ValueError(f"SolverOptions.linear_rtol = {self.linear_rtol:g}: not used "
                             f"by linear_solver = {self.linear_solver!r} (exact to "
                             "round-off); only 'pardiso-mixed' (or 'auto', where it picks "
                             "it) and 'krylov' use it: drop linear_rtol or change the "
                             "solver")

    def _validate_krylov(self):
        """``krylov``: None or a valid :class:`~skporo.fem.krylov.KrylovOptions`, given
        only where the Krylov solver runs."""
        from ..parallel.mpi import resolve_backend

        k = self.krylov
        if k is None:
            return
        if not isinstance(k, KrylovOptions):
            raise ValueError(f"SolverOptions.krylov = {k!r}: expected a KrylovOptions "
                             "(skporo.fem.krylov) or None")
        try:
            k.validate()
        except ValueError as exc:
            raise ValueError(f"SolverOptions.krylov: {exc}") from None
        if self.linear_solver != "krylov":
            raise ValueError(f"SolverOptions.krylov: not used by linear_solver = "
                             f"{self.linear_solver!r}; set linear_solver = 'krylov' or drop "
                             "it")
        if resolve_backend(self.backend) == "petsc":
            raise ValueError("SolverOptions.krylov: not used by the petsc backend (its "
                             "solver comes from PETSC_OPTIONS); drop it")

    def _validate_time_steps(self):
        if self.adaptive:
            raise ValueError("SolverOptions.time_steps: given steps have no error control; "
                             "use adaptive=False with time_steps (or adaptive=True without)")
        steps = self.time_steps
        if isinstance(steps, (str, bytes)) or not hasattr(steps, "__len__") \
                or len(steps) == 0:
            raise ValueError(f"SolverOptions.time_steps = {steps!r}: a non-empty sequence of "
                             "step sizes [s]")
        for i, h in enumerate(steps):
            if isinstance(h, bool) or not isinstance(h, numbers.Real) \
                    or not (math.isfinite(h) and h > 0):
                raise ValueError(f"SolverOptions.time_steps[{i}] = {h!r} must be finite and "
                                 "> 0")
        total = math.fsum(float(h) for h in steps)
        if abs(total - self.t_end) > STEP_TOL * self.t_end:
            raise ValueError(f"SolverOptions.time_steps sum to {total:.12g} s, not t_end = "
                             f"{self.t_end:.12g} s")

    def _validate_adaptive(self) -> int:
        self._validate_newton()
        for name in ("dt", "t_end", "rtol"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Real) \
                    or not (math.isfinite(v) and v > 0):
                raise ValueError(f"SolverOptions.{name} = {v!r} must be finite and > 0")
        for name in ("dt_min", "dt_max"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, numbers.Real)
                                  or not (math.isfinite(v) and v > 0)):
                raise ValueError(f"SolverOptions.{name} = {v!r} must be finite and > 0")
        if isinstance(self.max_order, bool) or not isinstance(self.max_order, numbers.Integral) \
                or not 1 <= self.max_order <= MAX_ORDER:
            raise ValueError(f"SolverOptions.max_order = {self.max_order!r}: an integer from 1 "
                             f"to {MAX_ORDER}")
        if self.time_steps is not None:
            self._validate_time_steps()
        atol = self.atol if isinstance(self.atol, dict) else {"atol": self.atol}
        for k, v in atol.items():
            if v is not None and (isinstance(v, bool) or not isinstance(v, numbers.Real)
                                  or not (math.isfinite(v) and v >= 0)):
                raise ValueError(f"SolverOptions.atol[{k!r}] = {v!r} must be finite and >= 0")
        if self.checkpoint is not None:
            raise ValueError("SolverOptions.checkpoint: not available with adaptive=True or "
                             "time_steps")
        if self.error_per not in ("step", "unit step"):
            raise ValueError(f"SolverOptions.error_per = {self.error_per!r}: 'step' or "
                             "'unit step'")
        if not self.error_fields or any(f not in ("u", "v") for f in self.error_fields):
            raise ValueError(f"SolverOptions.error_fields = {self.error_fields!r}: a non-empty "
                             "selection of 'u' and 'v'")
        for tt in self.output_times:
            if isinstance(tt, bool) or not isinstance(tt, numbers.Real) \
                    or not (math.isfinite(tt) and 0 <= tt <= self.t_end):
                raise ValueError(f"SolverOptions.output_times: {tt!r} is not a time in "
                                 f"[0, t_end = {self.t_end:g}]")
        return 0


@dataclass
class Stats:
    """Counters and timings of a run (:attr:`skporo.post.results.Result.stats`).

    Attributes
    ----------
    steps : int
        Steps of ``dt`` taken.
    newton_iterations : list of int
        Linear solves (Newton iterations) per step of ``dt``, sub-steps included.
    assembly_s, factor_s, solve_s : float
        Wall time [s] in residual/Jacobian assembly, factorizations and linear solves.
    factorizations : int
        Jacobian factorizations.
    residuals : int
        Residual evaluations (with or without the Jacobian).
    rejections : int
        Adaptive steps rejected (error estimate above the tolerance or Newton failure).
    jacobians, jacobian_s : int, float
        Jacobian assemblies and their wall time [s] (part of ``assembly_s``).
    retries : int
        Steps cut back after a Newton failure.
    substeps : int
        Sub-steps of a cut-back step taken.
    """

    steps: int = 0
    newton_iterations: list = field(default_factory=list)
    assembly_s: float = 0.0
    factor_s: float = 0.0
    solve_s: float = 0.0
    factorizations: int = 0
    residuals: int = 0
    rejections: int = 0
    jacobians: int = 0
    jacobian_s: float = 0.0
    retries: int = 0
    substeps: int = 0

    def to_dict(self) -> dict:
        """JSON-ready copy (a checkpoint stores it)."""
        d = asdict(self)
        d["newton_iterations"] = list(map(int, self.newton_iterations))
        return d

    def restore(self, d: dict):
        """Continue from the counters ``d`` (:meth:`to_dict` of an earlier run, a
        checkpoint's)."""
        for k, v in d.items():
            setattr(self, k, list(v) if isinstance(v, list) else v)

    def count(self, *names: str):
        """Add one to each counter ``names`` (``"retries"``, ``"rejections"``, ...)."""
        for k in names:
            setattr(self, k, getattr(self, k) + 1)
