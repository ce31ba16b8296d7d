"""Element partitions for the petsc backend (issue #13), checked in one process: the parts
of every integral add up to the whole, and each dof has one owner."""

from __future__ import annotations

import numpy as np
import pytest


def _paper(paper_case, n=4):
    from skporo.studies.verification import problem

    return problem(paper_case, n)


@pytest.mark.parametrize("nparts", [1, 2, 3, 5])
def test_bisection_balances_the_elements(paper_case, nparts):
    from skporo.parallel.partition import bisection

    mesh = _paper(paper_case, 8).mesh
    counts = np.bincount(bisection(mesh, nparts), minlength=nparts)
    assert counts.size == nparts and counts.max() - counts.min() <= 1


def test_two_parts_cut_the_paper_domain_at_the_interface(paper_case):
    """[0, L] x [0, 2L]: the cut is across the longer side, at Y = L."""
    from skporo.parallel.partition import bisection, centroids

    mesh = _paper(paper_case, 8).mesh
    part = bisection(mesh, 2)
    y = centroids(mesh)[1]
    L = mesh.p[1].max() / 2
    assert np.all((y < L) == (part == 0))


def test_bad_partitions_are_refused(paper_case):
    from skporo.parallel.partition import make_partition

    mesh = _paper(paper_case).mesh
    with pytest.raises(ValueError, match="'metis'"):
        make_partition(mesh, 2, "metis")
    with pytest.raises(ValueError, match="integer array"):
        make_partition(mesh, 2, np.zeros(3, dtype=int))
    with pytest.raises(ValueError, match="ranks must lie in 0 .. 1"):
        make_partition(mesh, 2, np.full(mesh.nelements, 2))


@pytest.mark.parametrize("method", ["bisection", "x", "y", "random"])
def test_the_parts_of_every_integral_add_up(paper_case, method):
    """Three parts: the residuals and Jacobians assembled on each part's elements (with the
    interface and outer facets that go with them) sum to the whole problem's, and every
    global dof has exactly one owner, in contiguous PETSc ranges."""
    from skporo.fem.assembly import Assembler
    from skporo.fem.discretization import Discretization
    from skporo.model.weakform import WeakForm
    from skporo.parallel.partition import Numbering, dof_owners, make_partition
    from skporo.solver import Solver

    pb = _paper(paper_case)
    serial = Solver(pb, backend="serial")
    hist = serial.initial_history(1e-3)
    level = serial.time_level(1e-3, 1e-3, 1, hist)
    x = hist[0][0] * (1 + 1e-3 * np.random.default_rng(1).standard_normal(serial.layout.size))
    R0, K0 = serial.jacobian(x, level)
    if method == "random":
        method = np.random.default_rng(2).integers(0, 3, pb.mesh.nelements)
    part = make_partition(pb.mesh, 3, method)
    itf = {s: (i.minus, i.plus) for s, i in pb.interfaces.items()}
    R, K = np.zeros_like(R0), 0 * K0
    for r in range(3):
        d = Discretization(pb.mesh, itf, owned=part == r)
        asm = Assembler(WeakForm(pb, d).terms, d.layout.size, diagonal=False)
        Rr, Kr = asm.jacobian(x, level)
        R += Rr
        K = K + Kr
    assert np.abs(R - R0).max() <= 1e-12 * np.abs(R0).max()
    assert abs(K - K0).max() <= 1e-12 * abs(K0).max()
    owner = dof_owners(serial.disc, part)
    assert owner.min() >= 0 and owner.max() <= 2 and owner.size == serial.layout.size
    num = Numbering(owner, 3)
    assert np.array_equal(num.order[num.index], np.arange(owner.size))
    for r, (a, b) in enumerate(num.ranges):
        assert np.all(owner[num.order[a:b]] == r)


def test_backend_option_is_checked():
    from skporo.solver import SolverOptions

    with pytest.raises(ValueError, match="backend = 'mpi'"):
        SolverOptions(backend="mpi").validate()


def test_petsc_backend_without_mpi4py_says_what_is_missing(paper_case):
    try:
        import mpi4py  # noqa: F401
        pytest.skip("mpi4py is installed")
    except ImportError:
        pass
    from skporo.solver import Solver

    with pytest.raises(ImportError, match="mpi4py and petsc4py"):
        Solver(_paper(paper_case), backend="petsc")
