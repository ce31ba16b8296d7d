"""The solver: a :class:`Solver` wires the layers of a problem and runs it.

* the weak form (:class:`skporo.model.weakform.WeakForm`): which terms on which domains;
* the assembler (:class:`skporo.fem.assembly.Assembler`): residual and complex-step
  Jacobian;
* the constraints (:class:`skporo.solver.constraints.Constraints`): Dirichlet data and
  condensation;
* Newton (:class:`skporo.solver.newton.Newton`) on the system of one time level
  (:class:`skporo.solver.system.LevelSystem`);
* BDF (:mod:`skporo.solver.bdf`): the history and the time level;
* the time loop (:class:`skporo.solver.loop.TimeLoop`) with its step-size policy
  (:mod:`skporo.solver.stepping`: constant, given or adaptive steps);
* checkpoints (:mod:`skporo.solver.checkpoint`, :mod:`skporo.solver.autosave`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..errors import NewtonError, check_finite
from ..fem.assembly import Assembler
from ..fem.discretization import MMS_KEYS, Discretization, Layout
from ..fem.linsolve import make_solver
from ..fem.tensors import det
from ..memory import fix_mmap_threshold, trim_heap
from ..model import callbacks
from ..model.kinematics import deformation_gradient
from ..model.weakform import WeakForm
from ..parallel.mpi import resolve_backend
from . import autosave, bdf, identity
from .constraints import Constraints
from .loop import TimeLoop
from .newton import Newton
from .options import SolverOptions, Stats
from .plates import Plates
from .stepping import step_policy
from .system import LevelSystem

if TYPE_CHECKING:
    import os
    from collections.abc import Callable
    from typing import Any

    from numpy.typing import ArrayLike

    from ..model.problem import Problem
    from ..post.results import Result
    from ..typing import Array

__all__ = ["LevelSystem", "Solver"]


class _StateAndChecks:
    """What a :class:`Solver` reads off its problem and discretization alone: the
    initial state and solid velocity, the admissibility check, the empty force record
    (a mixin; the attributes are the solver's)."""

    problem: Problem
    disc: Discretization
    layout: Layout
    plates: Plates
    terms: Any
    dist: Any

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

    def new_forces(self):
        """An empty :class:`~skporo.post.forces.Forces` for the reactions and plates of
        the problem, or None if it has neither."""
        from ..post.forces import Forces

        pb = self.problem
        if not pb.reactions and not pb.plates:
            return None
        return Forces(self.disc.dim, pb.reactions,
                      {p.plate.name: p.axis for p in self.plates.plates})

    def _initial_data(self, t):
        """``(function(key, x, where), word)`` giving the data at ``t <= 0`` at the points
        ``x`` (``(dim, n)`` [m]), or ``(None, "initial")`` without data."""
        pb = self.problem
        if pb.history is not None:
            return (lambda key, x, where: callbacks.history(pb.history, key, x, where, t)), \
                "history"
        if pb.initial is None:
            return None, "initial"
        return (lambda key, x, where: callbacks.initial(pb.initial, key, x, where)), "initial"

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
            val = np.asarray(init(key, locs, where), dtype=float)
            x[g] = val[comps, np.arange(comps.size)] if val.ndim == 2 else val
            check_finite(x[g], f"{word} value of {key!r} for block {name!r}", t, *locs)
        return self.plates.initial(x)

    def initial_solid_velocity(self, t=0.0):
        """Nodal ``v_s`` at ``t <= 0`` from the history (or initial) data; zero if absent."""
        vs = np.zeros(self.layout.size)
        init, word = self._initial_data(t)
        if init is None:
            return vs
        g, locs, comps = self.disc.doflocs(self.layout.DISPLACEMENT)
        val = init("v_s", locs, None)
        vs[g] = np.asarray(val, dtype=float)[comps, np.arange(comps.size)]
        check_finite(vs[g], f"{word} value of 'v_s'", t, *locs)
        return vs


class Solver(_StateAndChecks):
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

    def __init__(self, problem: Problem, intorder: int = 4, pin_multiplier_ends: bool = False,
                 compiled: bool | str = "auto", backend: str = "auto",
                 partition: str | ArrayLike = "bisection") -> None:
        problem.check()
        self.problem = problem
        self.pin_multiplier_ends = pin_multiplier_ends
        self.intorder, self.compiled, self.partition = intorder, compiled, partition
        self.stats = Stats()
        self.level: bdf.TimeLevel | None = None
        self.nonlinear: Newton | None = None
        fix_mmap_threshold()  # freed arrays go back to the system (skporo.memory)
        self._setup(resolve_backend(backend))
        trim_heap()           # the setup's freed temporaries (skporo.memory)

    def _setup(self, backend):
        """Discretization, weak form, assembler and constraints for ``backend``."""
        problem = self.problem
        self.backend, self.dist, owned = backend, None, None
        if backend == "petsc" and problem.plates:      # before MPI is imported or used
            raise ValueError("plates: rigid plates are not available with the petsc backend "
                             "(use backend = \"serial\")")
        if backend == "petsc":
            from ..parallel import mpi
            from ..parallel.partition import make_partition

            comm = mpi.comm()
            part = make_partition(problem.mesh, comm.size, self.partition)
            owned = part == comm.rank
        itf = {s: (i.minus, i.plus) for s, i in problem.interfaces.items()}
        self.disc = d = Discretization(problem.mesh, itf, intorder=self.intorder,
                                       owned=owned,
                                       scalars=[Layout.plate(p.name) for p in problem.plates])
        self.layout = d.layout
        self.weakform = WeakForm(problem, d, self.compiled)
        self.terms = self.weakform.terms
        self.assembler = Assembler(self.terms, self.layout.size, diagonal=owned is None)
        self.plates = Plates(problem, d)
        self.constraints = Constraints(problem, d, self.pin_multiplier_ends, self.plates)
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
        if self.plates and opts.linear_solver == "krylov":
            raise ValueError("plates: rigid plates are not available with linear_solver = "
                             "\"krylov\" (its preconditioner knows the field blocks only); "
                             "use a direct solver")
        if self.dist is not None and opts.linear_solver == "krylov":
            from ..parallel.fieldsplit import PetscKrylov

            return PetscKrylov(self.dist, self.disc, debug=opts.check_solves)
        if self.dist is not None:
            from ..parallel.petsc import PetscSolver

            return PetscSolver(self.dist, debug=opts.check_solves)
        # without the discretization "auto" stays direct: with plates, never Krylov
        return make_solver(opts.linear_solver, debug=opts.check_solves, size=self.layout.size,
                           disc=None if self.plates else self.disc, krylov=opts.krylov)

    # -- the discrete equations ---------------------------------------------------------
    def residual(self, x: Array, level: bdf.TimeLevel | None = None) -> Array:
        """Global residual ``R(x)`` at a time level (default: the last one solved);
        unconstrained (rows of fixed dofs included). Distributed: summed over the ranks,
        the same on every rank."""
        R = self.assembler.residual(x, self._level(level))
        return R if self.dist is None else self.dist.reduce(R)

    def jacobian(self, x: Array, level: bdf.TimeLevel | None = None,
                 constrained: bool = False) -> tuple[Array, Any]:
        """``(R, K)`` at ``x``: the residual and its consistent Jacobian (CSR), with
        identity rows and columns at the fixed dofs if ``constrained`` (and then, with
        rigid plates, the bordered system: ``R`` with the plate rows and ``K`` with their
        rows, columns and slave rows, :mod:`skporo.solver.plates`). Distributed:
        ``R`` summed over the ranks and ``K`` the global PETSc matrix
        (:class:`skporo.parallel.petsc.DistributedJacobian`)."""
        level = self._level(level)
        R, K = self.assembler.jacobian(x, level)
        if self.dist is None:
            if not constrained:
                return R, K
            if not self.plates:
                return R, self.constraints.condense(K)
            B = self.plates.border(K, level.c, self.fixed)
            K = self.constraints.condense(K)
            return self.plates.fold_residual(R, level.t), (K + B).tocsr()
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

    # -- forces -------------------------------------------------------------------------
    def forces(self, x: Array, level: bdf.TimeLevel | None = None):
        """``(reactions, plates)`` at the state ``x`` of a time level (default the last
        solved): the resultant force and moment of each tag of ``Problem.reactions``
        and each plate's ``(w, force)`` (:mod:`skporo.solver.plates`), from the
        unconstrained residual."""
        from .plates import reactions

        R = self.residual(x, level)
        return (reactions(self.disc, self.problem.reactions, x, R),
                self.plates.record(x, R, self._level(level).t))

    def record_forces(self, forces, t: float, x: Array) -> None:
        """Append the forces of the step just solved (at ``t``, state ``x``) to
        ``forces``."""
        forces.add(t, *self.forces(x))

    # -- initial state ------------------------------------------------------------------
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
        x = self.constraints.apply(x.copy(), t, self.level)
        return self.nonlinear.solve(LevelSystem(self, self.level), x)

    def step(self, t: float, dt: float, a: tuple[float, ...] | int, history: bdf.History,
             opts: SolverOptions, linear: Any,
             predictor: Array | None = None) -> tuple[Array, Array, int]:
        """One BDF step of size ``dt`` to ``t`` with coefficients ``a`` from ``history``,
        Newton started from ``predictor`` (default: the history's extrapolation of degree
        ``opts.predictor``); returns the state, the nodal solid velocity and the number
        of linear solves."""
        self.level = self.time_level(t, dt, a, history)
        if predictor is None:
            predictor = history.predict(t, opts.predictor)
        x, its = self.newton(predictor, t, opts, linear)
        vs = history.solid_velocity(x, self.level, self.layout.slice(self.layout.DISPLACEMENT))
        return x, vs, its

    def run(self, opts: SolverOptions,
            callback: Callable[[int, float, Array, Array], Any] | None = None,
            resume: str | os.PathLike[str] | None = None) -> Result:
        """Time-step from 0 to ``opts.t_end``; returns a :class:`skporo.post.results.Result`.

        ``callback(n, t, x, vs)`` is called after every step with the state and the nodal
        solid velocity (``vs``, u block). ``resume``: a checkpoint file written by a run
        of the same problem with the same options (``t_end`` may be larger); the run
        continues after its last step (see :class:`SolverOptions`). The steps are those
        of ``opts`` (constant, ``time_steps`` or ``adaptive``:
        :func:`skporo.solver.stepping.step_policy`), taken by one loop
        (:class:`skporo.solver.loop.TimeLoop`). The options are validated first
        (``ValueError`` naming the option), the checkpoint path too (``OSError``)."""
        policy = step_policy(opts, opts.validate(), self.layout, self.fixed)
        if policy.resumable:
            opts, resume = autosave.checkpoint_options(self, opts, resume)
        elif resume is not None:
            raise ValueError("resume: not available with time_steps")
        linear = self._linear_solver(opts)
        self.nonlinear = Newton(opts, linear, self.stats)
        result = TimeLoop(self, opts, policy, linear).run(callback, resume)
        self._release(linear)
        result.stats = self.stats
        return result

    def _release(self, linear):
        """Free the factorization at the end of a run (the largest allocation; error norms
        and outputs come after it)."""
        if hasattr(linear, "release"):
            linear.release()
        self.nonlinear.invalidate()

    def problem_hash(self, dt=1e-3) -> str:
        """sha256 (hex) identifying the discrete problem
        (:func:`skporo.solver.identity.problem_hash`)."""
        cache = self.__dict__.setdefault("_hashes", {})
        if dt not in cache:
            cache[dt] = identity.problem_hash(self, dt)
        return cache[dt]
