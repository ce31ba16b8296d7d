"""An iterative linear solver: GMRES with a block preconditioner built from the
Jacobian's blocks (:class:`Krylov`, ``linear_solver="krylov"``).

The unknowns split into *momentum* blocks (``u``, ``v:<subdomain>``) and *constraint*
blocks (``p:<subdomain>``, ``iota:<interface>``, whose diagonal block is zero), so the
Jacobian is a saddle point ``K = [[A, B^T], [C, 0]]``. The preconditioner is block upper
triangular (Elman, Silvester, Wathen), applied on the right,

    P^{-1} r: z_c = S^{-1} r_c,  z_m = A^{-1} (r_m - B^T z_c),

with

* ``A^{-1}``: one block Gauss-Seidel sweep over the momentum blocks, ``u`` first, then
  each ``v:<subdomain>`` with ``u``'s update moved to its right-hand side. The ``u`` rows
  (mixture momentum) couple to ``v`` only through the fluid's inertia and viscosity, while
  the ``v`` rows couple strongly to ``u`` (drag and the solid velocity ``(u - u_n) / dt``):
  the block lower triangle of ``A`` is nearly all of it. Each block is one V-cycle of
  pyamg smoothed aggregation (``momentum="amg"``; near-nullspace: the rigid-body modes
  for ``u``, the constant vectors for ``v``) or an exact sparse LU (``momentum="lu"``,
  a reference).
* ``S``: an approximation of the Schur complement ``S = -C A^{-1} B^T`` of the pressures
  and multipliers (one unknown per P1 pressure node and interface node, and one more
  per pressure node in the default form), factorized exactly (SuperLU) or, in 3D from
  :data:`SCHUR_AMG_MIN` unknowns (``schur_solver``), solved by one V-cycle of smoothed
  aggregation (:class:`_SchurAMG`): in 3D the LU's factors grow as ``N^(4/3)`` (347 MB
  of 2 GB at n = 12 on the two cubes), the hierarchy as ``N`` (7.6 MB). All three forms
  start from the same block triangle with ``A``'s diagonal ``D``; the solid part's row
  is ``X = C_u - C_v D_v^{-1} A_vu`` (the fluid dragged along with the solid).

  - ``schur="harmonic"`` (the default) is robust in the step, the mesh and the
    materials. The solid block is ``A_uu = alpha M + K_s`` (inertia ``alpha = rho c^2``
    with the BDF coefficient ``c`` ~ ``1/dt``; stiffness and viscosity ``K_s``), and on a
    pressure mode of wavenumber ``k`` its Schur part is ``1 / (alpha / k^2 + mu)``: a
    Laplacian where inertia dominates (``alpha >> mu k^2``), a mass matrix where the
    stiffness does. Its inverse is the sum of the two inverses (Cahouet and Chabard's
    preconditioner for unsteady Stokes), so the form is the harmonic sum
    ``H = (S_m^{-1} + E_k^{-1})^{-1}`` of the solid part built with the mass part of the
    diagonal only, ``S_m = X (theta D_u)^{-1} B_u^T``, and the lumped diagonal of the
    one with the rest, ``E_k = diag(X ((1 - theta) D_u)^{-1} B_u^T)``. ``theta``, the
    mass fraction of each diagonal entry, is found from the matrix (:func:`mass_fraction`:
    the stiffness annihilates translations, the mass does not). ``H`` is not sparse, but
    ``S`` is the Schur complement of a sparse matrix of twice the size, which is what is
    factorized (:class:`_Schur`). The fluid (Darcy) part ``C_v D_v^{-1} B_v^T`` is a
    mixed-Darcy pressure Laplacian; where the fluid's viscosity is not small against its
    drag and inertia at the element scale it takes the harmonic form too
    (:data:`FLUID_PLAIN_THETA`).
  - ``schur="lumped"``: the solid part lumped to its diagonal (``E`` with the whole
    ``D_u``), spectrally equivalent to the pressure mass matrix weighted by
    ``1 / (dt mu)`` as in the parameter-robust Biot and Stokes preconditioners, with a
    rank-one deflation of the constant pressure, and the fluid part whole. Good where
    the stiffness dominates the solid block at the element scale, weak at small steps.
  - ``schur="selfp"``: PETSc's ``C D^{-1} B^T``. Good where inertia dominates; where
    the stiffness does, ``B D^{-1} B^T`` is an ``h^2``-scaled Laplacian that
    underestimates the mass matrix on smooth modes and the iterations grow with ``1/h``.

  Measured on the paper's case (Newton's first right-hand side after one BDF1 step,
  GMRES to 1e-6; ``benchmarks/bench_krylov.py --sweep`` has whole runs), iterations
  lumped / selfp / harmonic:

  ==========  ==============  ==============  ==============  ==============
  n           dt = 1e-5 s     1e-4 s          1e-3 s          1e-2 s
  ==========  ==============  ==============  ==============  ==============
  8           54 / 18 / 22    54 / 18 / 21    29 / 32 / 25    18 / 22 / 18
  16          91 / 19 / 22    83 / 28 / 23    29 / 39 / 25    17 / 23 / 17
  32          158 / 18 / 20   91 / 43 / 26    25 / 43 / 22    16 / 23 / 17
  ==========  ==============  ==============  ==============  ==============

  and the eigenvalues of ``S~^{-1} S`` (exact ``S`` from the whole momentum block) at
  n = 16 have moduli in [0.006, 2.2] lumped at dt = 1e-5 s, [0.81, 72] selfp at
  1e-3 s, and in [0.29, 7.3] harmonic at every step from 1e-5 to 1e-2 s.

Dofs whose row has only a diagonal entry (the constraints' identity rows) are solved
exactly (``z = r / K_ii``) and left out of the blocks' work.

The outer iteration is GMRES (:func:`fgmres`, right-preconditioned; the preconditioner
is a fixed linear map, so the preconditioned vectors are not kept) on the
row-equilibrated system: a solve with ``rtol`` stops at ``|D_r (b - K x)|_2 <= rtol
|D_r b|_2`` (``D_r``: each row scaled by its largest entry, as the direct solvers
equilibrate, so the unknowns' units do not weight the norm), and with ``rtol=None`` at
:attr:`KrylovOptions.rtol` (tight: a solution as good as a direct solve's for Newton). A
solve that does not get there raises :class:`~skporo.errors.LinearSolverError` naming
the iterations and the residual reached: never an inexact increment in silence.

Like the direct solvers' factors, the preconditioner is built by :meth:`Krylov.factor`
and kept until the next one, so Newton's lag policy (:class:`skporo.solver.newton.Newton`)
decides when the AMG hierarchies and the Schur factorization are rebuilt; between builds
every solve is with the matrix of the last build, as a lagged factorization's is. The
preconditioner keeps no copy of the matrix's blocks besides the AMG hierarchies (its
products use views of the matrix's rows). With ``KrylovOptions(matrix="single")`` the
matrix kept for the products is rounded to float32 once the preconditioner is built
from the double one (:func:`to_single`), and every product sums in float64
(:func:`matvec`): half the values' memory, Newton's residual still exact.

The modules, one job each (every public name is importable from this package):
:mod:`~skporo.fem.krylov.options` (:class:`KrylovOptions`), :mod:`~skporo.fem.krylov.gmres`
(:func:`fgmres`), :mod:`~skporo.fem.krylov.modes` (near-nullspaces and mass moments),
:mod:`~skporo.fem.krylov.amg` (the momentum blocks' V-cycles),
:mod:`~skporo.fem.krylov.schur` (the Schur approximations and their solvers),
:mod:`~skporo.fem.krylov.block` (:class:`BlockPreconditioner`),
:mod:`~skporo.fem.krylov.solver` (:class:`Krylov`) and :mod:`~skporo.fem.krylov.sparse`
(row views and other sparse helpers).
"""

from __future__ import annotations

from .amg import AMG_THETA
from .block import BlockPreconditioner
from .gmres import fgmres
from .modes import MassMoments, constant_modes, mass_fraction, momentum_modes, rigid_body_modes
from .options import MATRIX, MOMENTUM, SCHUR, SCHUR_SOLVERS, KrylovOptions
from .schur import (
    FLUID_PLAIN_THETA,
    SCHUR_AMG_COARSE,
    SCHUR_AMG_MIN,
    SCHUR_AMG_THETA,
    THETA_MIN,
    schur_method,
)
from .solver import Krylov
from .sparse import matvec, row_view, to_single

__all__ = ["AMG_THETA", "FLUID_PLAIN_THETA", "MATRIX", "MOMENTUM", "SCHUR", "SCHUR_AMG_COARSE",
           "SCHUR_AMG_MIN", "SCHUR_AMG_THETA", "SCHUR_SOLVERS", "THETA_MIN",
           "BlockPreconditioner", "Krylov", "KrylovOptions", "MassMoments", "constant_modes",
           "fgmres", "mass_fraction", "matvec", "momentum_modes", "rigid_body_modes",
           "row_view", "schur_method", "to_single"]
