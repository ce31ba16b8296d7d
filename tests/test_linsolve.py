"""The linear-solver wrappers (`skporo.fem.linsolve`)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sps

from skporo.fem.linsolve import SuperLU, make_solver


def _pardiso(**kw):
    pytest.importorskip("pypardiso")
    from skporo.fem.linsolve import Pardiso

    return Pardiso(**kw)


def _saddle(n=60, m=20, seed=0, scale=1.0):
    """``[[A, B^T], [B, 0]]``: a nonsymmetric saddle point whose zero block needs pivoting
    (no ordering of the diagonal alone factorizes it)."""
    rng = np.random.default_rng(seed)
    A = sps.random(n, n, density=0.1, random_state=rng) + sps.eye(n) * 4.0 * scale
    B = sps.random(m, n, density=0.2, random_state=rng) + sps.eye(m, n)
    return sps.bmat([[A, B.T], [B, None]], format="csr")


def test_pardiso_saddle_point_needs_pivoting():
    K = _saddle()
    assert np.all(K.diagonal()[60:] == 0)
    b = np.arange(K.shape[0], dtype=float)
    lin = _pardiso(debug=True)              # debug: matrix check and solution residual
    lin.factor(K)
    x = lin.solve(b)
    assert np.abs(K @ x - b).max() <= 1e-10 * np.abs(b).max()
    ref = SuperLU()
    ref.factor(K)
    assert np.allclose(x, ref.solve(b), rtol=1e-10, atol=1e-12 * np.abs(x).max())


def test_pardiso_refactor_reuses_the_analysis():
    K1, K2 = _saddle(seed=1), _saddle(seed=1, scale=3.0)   # same pattern, new values
    assert np.array_equal(K1.indptr, K2.indptr) and np.array_equal(K1.indices, K2.indices)
    b = np.ones(K1.shape[0])
    lin = _pardiso()
    lin.factor(K1)
    lin.factor(K2)
    assert lin.analyses == 1 and lin.factorizations == 2
    fresh = _pardiso()
    fresh.factor(K2)
    assert np.allclose(lin.solve(b), fresh.solve(b), rtol=1e-12, atol=0)
    # a new pattern triggers a new analysis
    K3 = _saddle(n=50, m=10, seed=2)
    lin.factor(K3)
    assert lin.analyses == 2
    assert np.abs(K3 @ lin.solve(np.ones(60)) - 1).max() < 1e-10


def test_solve_is_repeatable_without_refactorization():
    K = _saddle(seed=3)
    lin = make_solver("auto")
    lin.factor(K)
    b = np.linspace(0, 1, K.shape[0])
    x1, x2 = lin.solve(b), lin.solve(b)
    assert np.array_equal(x1, x2)
    assert np.abs(K @ x1 - b).max() < 1e-10


@pytest.mark.parametrize("name", ["superlu", "pardiso"])
def test_overwrite_keeps_the_pattern_and_frees(name):
    """``factor(K, overwrite=True)`` (what Newton does) scales ``K`` in place but never
    changes its pattern, which is the assembler's fixed one, even with explicit zeros;
    the solution is the same as without overwrite; ``release_factor`` frees the
    factors (a solve then raises or needs a new factor)."""
    if name == "pardiso":
        pytest.importorskip("pypardiso")
    K = _saddle(seed=4)
    off = np.nonzero(np.repeat(np.arange(K.shape[0]), np.diff(K.indptr)) != K.indices)[0]
    K.data[off[::7]] = 0.0                             # explicit zeros in the pattern
    indptr, indices = K.indptr.copy(), K.indices.copy()
    b = np.linspace(1.0, 2.0, K.shape[0])
    ref = make_solver(name)
    ref.factor(K)
    x_ref = ref.solve(b)
    K0 = K.copy()
    lin = make_solver(name)
    lin.factor(K, overwrite=True)
    assert np.array_equal(K.indptr, indptr) and np.array_equal(K.indices, indices)
    x = lin.solve(b)
    assert np.allclose(x, x_ref, rtol=1e-12, atol=1e-14 * np.abs(x_ref).max())
    assert np.abs(K0 @ x - b).max() <= 1e-10 * np.abs(b).max()
    lin.release_factor()
    with pytest.raises((RuntimeError, AttributeError)):
        lin.solve(b)
