"""The petsc backend against the serial solver (issue #13). Run with two ranks:

    mpirun -n 2 python -m pytest -p no:cacheprovider tests/mpi

(skipped in the serial suite). Every rank runs the same tests; the comparisons are made
on every rank, since each holds the whole state.
"""

from __future__ import annotations

import numpy as np
import pytest

from skporo.parallel.mpi import launched_size

pytestmark = pytest.mark.skipif(launched_size() < 2, reason="run with mpirun -n 2")


def _solvers(paper_case, partition, n=8):
    from skporo.solver import Solver
    from skporo.studies.verification import problem

    return (Solver(problem(paper_case, n), backend="serial"),
            Solver(problem(paper_case, n), backend="petsc", partition=partition))


def _partition(name, mesh):
    if name == "random":            # every kind of facet on a partition boundary
        from mpi4py import MPI

        rng = np.random.default_rng(7)
        return rng.integers(0, MPI.COMM_WORLD.size, mesh.nelements).astype(np.int32)
    return name


@pytest.mark.parametrize("partition", ["bisection", "x", "y", "random"])
def test_every_dof_equals_the_serial_run(paper_case, partition):
    """Paper case, n = 8, 10 steps: every dof of every block equal to the serial run to
    1e-10 relative to the block's largest value, the same Newton iterations."""
    from skporo.solver import SolverOptions
    from skporo.studies.verification import problem

    pb = problem(paper_case, 8)
    serial, dist = _solvers(paper_case, _partition(partition, pb.mesh))
    opts = dict(dt=1e-3, t_end=1e-2, linear_solver="superlu")
    ref = serial.run(SolverOptions(backend="serial", **opts))
    res = dist.run(SolverOptions(backend="petsc", **opts))
    L = serial.layout
    x, xr = res.states[-1], ref.states[-1]
    diff = {n: np.abs(x[L.slice(n)] - xr[L.slice(n)]).max() / np.abs(xr[L.slice(n)]).max()
            for n in L.fields if np.abs(xr[L.slice(n)]).max() > 0}
    assert max(diff.values()) <= 1e-10, diff
    assert res.stats.newton_iterations == ref.stats.newton_iterations


def _global_matrix(J, dist):
    """The distributed Jacobian's rows on every rank, as a global-order dense array."""
    from mpi4py import MPI

    ai, aj, av = J.mat.getValuesCSR()
    rows = np.repeat(dist.rows, np.diff(ai))
    cols = dist.numbering.order[aj]
    A = np.zeros((dist.N, dist.N))
    A[rows, cols] = av
    MPI.COMM_WORLD.Allreduce(MPI.IN_PLACE, A, op=MPI.SUM)
    return A


@pytest.mark.parametrize("partition", ["y", "random"])
def test_residual_and_jacobian_equal_the_serial_ones(paper_case, partition):
    """At a perturbed state, the summed residual equals the serial one and the global
    PETSc matrix equals the serial constrained Jacobian (interface blocks included),
    entry by entry, to 1e-12 relative to each row's largest entry."""
    from skporo.studies.verification import problem

    pb = problem(paper_case, 4)
    serial, dist = _solvers(paper_case, _partition(partition, pb.mesh), n=4)
    hist = serial.initial_history(1e-3)
    level = serial.time_level(1e-3, 1e-3, 1, hist)
    rng = np.random.default_rng(3)
    x = hist[0][0] * (1 + 1e-3 * rng.standard_normal(serial.layout.size))
    R0, K0 = serial.jacobian(x, level, constrained=True)
    R1, J1 = dist.jacobian(x, level, constrained=True)
    assert np.abs(R1 - R0).max() <= 1e-12 * np.abs(R0).max()
    A0 = K0.toarray()
    A1 = _global_matrix(J1, dist.dist)
    scale = np.maximum(np.abs(A0).max(axis=1, keepdims=True), 1e-300)
    assert np.abs((A1 - A0) / scale).max() <= 1e-12
    assert np.allclose(J1.abs_product(np.abs(x)), np.abs(A0) @ np.abs(x), rtol=1e-12,
                       atol=0)


def test_partition_edge_cases(paper_case):
    """``y`` strips on two ranks cut along the interface: every interface facet has its
    two elements on different ranks, and rank 1 owns none of them (its part of the
    interface integrals is empty); ``x`` strips split the interface between the ranks,
    which then share the multiplier dof at the cut."""
    from mpi4py import MPI

    from skporo.parallel.partition import dof_owners, make_partition
    from skporo.studies.verification import problem

    comm = MPI.COMM_WORLD
    pb = problem(paper_case, 8)
    mesh = pb.mesh
    S = mesh.boundaries["S"]
    part = make_partition(mesh, comm.size, "y")
    assert np.all(part[mesh.f2t[0, S]] != part[mesh.f2t[1, S]])
    _, dist = _solvers(paper_case, "y")
    mine = [d for d in dist.disc.domains if d.kind == "interface"]
    nfacets = comm.allgather(sum(d.data["facets"].size for d in mine))
    assert nfacets[0] == S.size and nfacets[1] == 0
    part = make_partition(mesh, comm.size, "x")
    _, dist = _solvers(paper_case, "x")
    mine = [d for d in dist.disc.domains if d.kind == "interface"]
    nfacets = comm.allgather(sum(d.data["facets"].size for d in mine))
    assert sum(nfacets) == S.size and min(nfacets) > 0
    owner = dof_owners(dist.disc, part)
    L = dist.layout
    iota = L.slice(L.multiplier("S"))
    assert set(owner[iota]) == set(range(comm.size))


FIELDSPLIT = {"ksp_type": "fgmres", "ksp_rtol": "1e-12", "ksp_atol": "0",
              "pc_type": "fieldsplit", "pc_fieldsplit_type": "schur",
              "pc_fieldsplit_schur_fact_type": "full",
              "pc_fieldsplit_schur_precondition": "selfp",
              "fieldsplit_momentum_ksp_type": "preonly",
              "fieldsplit_momentum_pc_type": "lu",
              "fieldsplit_momentum_pc_factor_mat_solver_type": "mumps",
              "fieldsplit_constraint_ksp_type": "gmres",
              "fieldsplit_constraint_ksp_rtol": "1e-10",
              "fieldsplit_constraint_pc_type": "jacobi"}


def test_fieldsplit_schur_gives_the_lu_solution(paper_case):
    """The options database replaces MUMPS by a Schur-complement field split on the
    solver's two splits (momentum: u, v; constraint: p, iota), FGMRES to 1e-12: the
    same dofs as the LU run to 1e-9 relative per block, the same Newton iterations."""
    from petsc4py import PETSc

    from skporo.solver import SolverOptions

    serial, lu = _solvers(paper_case, "bisection")
    opts = SolverOptions(dt=1e-3, t_end=3e-3, backend="petsc")
    ref = lu.run(opts)
    db = PETSc.Options()
    for k, v in FIELDSPLIT.items():
        db.setValue(k, v)
    try:
        _, fs = _solvers(paper_case, "bisection")
        res = fs.run(opts)
        assert fs.nonlinear.linear.ksp.getPC().getType() == "fieldsplit"
    finally:
        for k in FIELDSPLIT:
            db.delValue(k)
    L = lu.layout
    x, xr = res.states[-1], ref.states[-1]
    for n in L.fields:
        s = L.slice(n)
        assert np.abs(x[s] - xr[s]).max() <= 1e-9 * np.abs(xr[s]).max(), n
    assert res.stats.newton_iterations == ref.stats.newton_iterations
