"""Settings of the Krylov solver (:class:`KrylovOptions`) and the names they take."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:

    pass


#: Momentum-block solvers and Schur-complement approximations (:class:`KrylovOptions`).
MOMENTUM = ("amg", "lu")
SCHUR = ("harmonic", "lumped", "selfp")
#: Solvers of the Schur-complement approximation (:class:`KrylovOptions`).
SCHUR_SOLVERS = ("auto", "lu", "amg")
#: Precisions of the Jacobian kept for GMRES's products (:class:`KrylovOptions`).
MATRIX = ("double", "single")


@dataclass(frozen=True)
class KrylovOptions:
    """Settings of :class:`Krylov`.

    Attributes
    ----------
    rtol : float
        Relative residual [-] of a solve that is not given one (``solve(b)``): tight, so
        that the increment is as good as a direct solve's.
    restart : int
        GMRES restart length (Krylov vectors kept).
    maxiter : int
        Largest number of GMRES iterations of one solve (over all restarts); a solve
        that has not converged by then raises :class:`~skporo.errors.LinearSolverError`.
    momentum : str
        Solver of each momentum block: ``"amg"`` (one V-cycle of smoothed aggregation) or
        ``"lu"`` (exact sparse LU; a reference, for small systems).
    schur : str
        Schur-complement approximation: ``"harmonic"`` (robust in the step, the mesh
        and the materials), ``"lumped"`` or ``"selfp"`` (module docstring).
    schur_solver : str
        How the approximation is solved: ``"lu"`` (exact sparse LU), ``"amg"`` (one
        V-cycle of smoothed aggregation) or ``"auto"`` (AMG from :data:`SCHUR_AMG_MIN`
        unknowns of the approximation, LU below).
    matrix : str
        Precision of the Jacobian's values kept for the products with it (GMRES's and the
        preconditioner's block rows): ``"double"`` (float64, as assembled) or ``"single"``
        (rounded to float32 before the preconditioner is built: half the values'
        memory, and no float64 copy of them during the build, whose blocks are copied
        to float64 from the rounded values; every product accumulates in float64 with
        float64 vectors). Newton's residual is not rounded, so a converged run is right
        to the Newton tolerance either way; only the linear solves see the rounded
        matrix.
    """

    rtol: float = 1e-10
    restart: int = 100
    maxiter: int = 1000
    momentum: str = "amg"
    schur: str = "harmonic"
    schur_solver: str = "auto"
    matrix: str = "double"

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """``ValueError`` naming the option unless every setting is usable."""
        v = self.rtol
        if isinstance(v, bool) or not isinstance(v, numbers.Real) \
                or not (math.isfinite(v) and 0 < v < 1):
            raise ValueError(f"KrylovOptions.rtol = {v!r} must be a number in (0, 1)")
        for name in ("restart", "maxiter"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < 1:
                raise ValueError(f"KrylovOptions.{name} = {v!r} must be an integer >= 1")
        if self.momentum not in MOMENTUM:
            raise ValueError(f"KrylovOptions.momentum = {self.momentum!r}: unknown "
                             f"preconditioner (use {', '.join(MOMENTUM)})")
        if self.schur not in SCHUR:
            raise ValueError(f"KrylovOptions.schur = {self.schur!r}: unknown Schur "
                             f"approximation (use {', '.join(SCHUR)})")
        if self.schur_solver not in SCHUR_SOLVERS:
            raise ValueError(f"KrylovOptions.schur_solver = {self.schur_solver!r}: unknown "
                             f"Schur solver (use {', '.join(SCHUR_SOLVERS)})")
        if self.matrix not in MATRIX:
            raise ValueError(f"KrylovOptions.matrix = {self.matrix!r}: unknown matrix "
                             f"precision (use {', '.join(MATRIX)})")

