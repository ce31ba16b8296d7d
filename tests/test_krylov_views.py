"""The block preconditioner's rows are views of the Jacobian (issue #23, item 3): no second
copy of the matrix is kept for the products."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sps

from skporo.fem.krylov import row_view


def test_row_views_share_the_matrix_arrays():
    """Rows of a block smaller than half the matrix share its data and indices (scipy's
    constructor would copy such views) and multiply as the rows themselves."""
    K = sps.random(60, 60, density=0.2, format="csr", random_state=1) + sps.eye(60)
    K = sps.csr_matrix(K)
    for s in (slice(0, 5), slice(20, 31), slice(40, 60)):
        M = row_view(K, s)
        assert np.shares_memory(M.data, K.data) and np.shares_memory(M.indices, K.indices)
        x = np.arange(60.0)
        assert np.array_equal(M @ x, K[s] @ x)
        assert M.shape == (s.stop - s.start, 60)


@pytest.fixture(scope="module")
def two_cubes():
    import warnings

    import mms

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return mms.load("cjg-two-cubes")


def test_block_preconditioner_keeps_the_dimension_given(paper_case, two_cubes, monkeypatch):
    """``BlockPreconditioner(dim=...)``: the spatial dimension given (or, with None, found
    from the ``u`` block's rigid-body modes) decides ``schur_solver="auto"``, whatever the
    nodal block size of the last momentum block (which used to overwrite it: ``dim=3``
    on a 2D system took the LU, and 3D modes of nodal size 1 took it too)."""
    import skporo.fem.krylov.schur as KR
    from skporo.fem.krylov import BlockPreconditioner, KrylovOptions, MassMoments, momentum_modes
    from skporo.solver import Solver, SolverOptions
    from skporo.studies.verification import problem

    monkeypatch.setattr(KR, "SCHUR_AMG_MIN", 1)
    for case, n, d in ((paper_case, 4, 2), (two_cubes, 2, 3)):
        solver = Solver(problem(case, n))
        res = solver.run(SolverOptions(dt=1e-3, t_end=1e-3, linear_solver="superlu"))
        _, K = solver.jacobian(res.states[-1], constrained=True)
        L = solver.disc.layout
        blocks = {nm: L.slice(nm) for nm in L.fields}
        modes = momentum_modes(solver.disc)
        mass = MassMoments.of_discretization(solver.disc)
        for dim in (2, 3):
            P = BlockPreconditioner(K, blocks, modes, KrylovOptions(), mass, dim=dim)
            assert P.schur.method == ("amg" if dim == 3 else "lu"), (d, dim)
        flat = {nm: (B, 1) for nm, (B, _) in modes.items()}
        P = BlockPreconditioner(K, blocks, flat, KrylovOptions(), mass)
        assert P.schur.method == ("amg" if d == 3 else "lu"), d


def _nodal_rows(dim, nodes, c0, extra, seed):
    """A nonsymmetric, diagonally dominant block of ``nodes`` nodes of ``dim`` unknowns,
    as the rows of a wider CSR matrix (its columns from ``c0`` on; ``extra`` columns
    outside the block on either side), sorted indices, and the block itself."""
    n = dim * nodes
    rng = np.random.default_rng(seed)
    A = sps.random(n, n, density=0.15, format="csr", random_state=seed)
    A = sps.csr_matrix(A + sps.kron(sps.eye(nodes), rng.random((dim, dim)))
                       + 4 * sps.eye(n) * (1 + rng.random(n)))
    A.data -= 0.3 * rng.random(A.data.size)
    left = sps.random(n, c0, density=0.2, format="csr", random_state=seed + 1)
    right = sps.random(n, extra, density=0.2, format="csr", random_state=seed + 2)
    rows = sps.csr_matrix(sps.hstack([left, A, right]))
    rows.sort_indices()
    return rows, sps.csr_matrix(rows[:, c0:c0 + n])


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_row_level_is_pyamgs_block_gauss_seidel(dim, dtype):
    """:class:`~skporo.fem.krylov.rowsmooth.RowLevel` on the rows of a wider matrix
    (values float64 or float32): its forward sweep from zero, residual and backward sweep
    equal pyamg's ``block_gauss_seidel`` (block size ``dim``) on the scaled block's BSR
    copy to 1e-12 relative; unsorted rows are refused (``of`` is None)."""
    pytest.importorskip("numba")
    from pyamg.relaxation.relaxation import block_gauss_seidel
    from pyamg.util.utils import get_block_diag

    from skporo.fem.krylov.rowsmooth import RowLevel

    c0, nodes = 7, 40
    rows, A = _nodal_rows(dim, nodes, c0, 11, seed=dim)
    rows.data = rows.data.astype(dtype)
    A = sps.csr_matrix(A.astype(dtype).astype(np.float64))
    s = 1.0 / np.sqrt(np.abs(A.diagonal()))
    As = sps.csr_matrix(sps.diags(s) @ A @ sps.diags(s)).tobsr(blocksize=(dim, dim))
    dinv = get_block_diag(As, blocksize=dim, inv_flag=True)
    level = RowLevel(rows, c0, s, dinv)
    b = np.random.default_rng(5).standard_normal(dim * nodes)
    x = np.zeros_like(b)
    block_gauss_seidel(As, x, b, sweep="forward", blocksize=dim, Dinv=dinv)
    w, res = level.forward(b)
    assert np.abs(w - s * x).max() <= 1e-12 * np.abs(s * x).max()
    ref = b - As @ x
    assert np.abs(res - ref).max() <= 1e-12 * np.abs(ref).max()
    x += np.random.default_rng(6).standard_normal(b.size)       # a coarse correction
    w = s * x
    block_gauss_seidel(As, x, b, sweep="backward", blocksize=dim, Dinv=dinv)
    level.backward(w, b)
    assert np.abs(w - s * x).max() <= 1e-12 * np.abs(s * x).max()
    assert level.stored_bytes() == 8 * dim * nodes
    shuffled = rows.copy()
    r0 = slice(shuffled.indptr[0], shuffled.indptr[1])
    shuffled.indices[r0] = shuffled.indices[r0][::-1].copy()
    assert RowLevel.of(shuffled, c0, s, dinv) is None


def test_momentum_vcycle_on_the_jacobian_rows(paper_case, two_cubes, monkeypatch):
    """The momentum blocks' V-cycles with their finest level on the Jacobian's rows
    (``amg.ROW_LEVEL``, the default) equal pyamg's own finest level on the blocks' BSR
    copies (``ROW_LEVEL = False``) to 1e-12 relative through
    ``BlockPreconditioner.apply``, 2D (n = 4) and 3D (n = 2), hierarchies of two or more
    levels (coarsest level cut to 20 unknowns); GMRES takes the same iterations; and the
    ``"amg"`` part of ``stored_bytes`` drops by the level-0 copies (the blocks' BSR
    arrays, less two int32 row positions per unknown). Without numba the V-cycle is
    pyamg's own."""
    pytest.importorskip("numba")
    import skporo.fem.krylov.amg as AM
    from skporo.fem.krylov import (
        BlockPreconditioner,
        Krylov,
        KrylovOptions,
        MassMoments,
        momentum_modes,
    )
    from skporo.solver import Solver, SolverOptions
    from skporo.studies.verification import problem

    monkeypatch.setattr(AM, "AMG_MAX_COARSE", 20, raising=False)
    for case, n in ((paper_case, 2 * 2), (two_cubes, 2)):
        solver = Solver(problem(case, n))
        res = solver.run(SolverOptions(dt=1e-3, t_end=1e-3, linear_solver="superlu"))
        R, K = solver.jacobian(res.states[-1], constrained=True)
        R[solver.fixed] = 0.0
        L = solver.disc.layout
        blocks = {nm: L.slice(nm) for nm in L.fields}
        modes = momentum_modes(solver.disc)
        mass = MassMoments.of_discretization(solver.disc)
        r = np.random.default_rng(0).standard_normal(K.shape[0])
        z, amg, its = {}, {}, {}
        for row_level in (False, True):
            monkeypatch.setattr(AM, "ROW_LEVEL", row_level, raising=False)
            np.random.seed(0)     # pyamg's spectral radius estimates start from rand
            P = BlockPreconditioner(K, blocks, modes, KrylovOptions(), mass)
            assert all(len(sv._ml.levels) >= 2 for sv in P.solvers.values())
            z[row_level], amg[row_level] = P.apply(r), P.stored_bytes()["amg"]
            np.random.seed(0)
            kr = Krylov.from_discretization(solver.disc)
            kr.factor(K.copy())
            kr.solve(-R, rtol=1e-8)
            its[row_level] = kr.last_iterations
        assert np.abs(z[True] - z[False]).max() <= 1e-12 * np.abs(z[False]).max()
        assert its[True] == its[False]
        copies = 0
        for nm in P.solvers:
            s, nodal = blocks[nm], modes[nm][1]
            Kb = sps.csr_matrix(K[s, s])
            Kb.eliminate_zeros()
            Kb.sort_indices()
            bsr = Kb.tobsr(blocksize=(nodal, nodal))
            copies += bsr.data.nbytes + bsr.indices.nbytes + bsr.indptr.nbytes
            copies -= 8 * Kb.shape[0]
        assert amg[False] - amg[True] == copies, (amg, copies)
        # without numba the V-cycle stays pyamg's own, its level-0 copy kept
        monkeypatch.setattr("skporo.fem.blocks.numba_available", lambda: False)
        np.random.seed(0)
        P = BlockPreconditioner(K, blocks, modes, KrylovOptions(), mass)
        assert P.stored_bytes()["amg"] == amg[False]
        assert np.array_equal(P.apply(r), z[False])
        monkeypatch.undo()
        monkeypatch.setattr(AM, "AMG_MAX_COARSE", 20, raising=False)


def test_row_level_follows_the_single_matrix(two_cubes, monkeypatch):
    """``KrylovOptions(matrix="single")`` with the momentum V-cycles' finest level on the
    Jacobian's rows (3D, n = 2, hierarchies of two or more levels): the rows it reads
    are dropped while the matrix is rounded, so the matrix is rounded in place (no other
    view held its double values), then taken again from the float32 matrix (sharing
    its values); the solve converges as with the double matrix (within 2 iterations). With
    exact momentum blocks (``momentum="lu"``) the single matrix works too."""
    pytest.importorskip("numba")
    import skporo.fem.krylov.amg as AM
    from skporo.fem.krylov import Krylov, KrylovOptions
    from skporo.solver import Solver, SolverOptions
    from skporo.studies.verification import problem

    monkeypatch.setattr(AM, "AMG_MAX_COARSE", 20, raising=False)
    solver = Solver(problem(two_cubes, 2))
    res = solver.run(SolverOptions(dt=1e-3, t_end=1e-3, linear_solver="superlu"))
    R, K = solver.jacobian(res.states[-1], constrained=True)
    R[solver.fixed] = 0.0
    kd = Krylov.from_discretization(solver.disc)
    kd.factor(K.copy())
    ks = Krylov.from_discretization(solver.disc, KrylovOptions(matrix="single"))
    A = K.copy()
    addr = A.data.ctypes.data
    ks.factor(A, overwrite=True)
    assert A.dtype == np.float32 and A.data.ctypes.data == addr
    for nm, sv in ks.prec.solvers.items():
        assert sv._row is not None, nm
        assert sv._row.rows.dtype == np.float32 and np.shares_memory(sv._row.rows.data, A.data)
    kd.solve(-R, rtol=1e-10)
    ks.solve(-R, rtol=1e-10)
    assert abs(ks.last_iterations - kd.last_iterations) <= 2
    kl = Krylov.from_discretization(solver.disc, KrylovOptions(momentum="lu", matrix="single"))
    kl.factor(K.copy())                     # exact momentum blocks: no rows to follow
    kl.solve(-R, rtol=1e-10)
