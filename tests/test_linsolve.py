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


@pytest.mark.parametrize("name", ["superlu", "pardiso", "pardiso-mixed"])
def test_overwrite_keeps_the_pattern_and_frees(name):
    """``factor(K, overwrite=True)`` (what Newton does) scales ``K`` in place but never
    changes its pattern, which is the assembler's fixed one, even with explicit zeros;
    the solution is the same as without overwrite; ``release_factor`` frees the
    factors (a solve then raises or needs a new factor)."""
    if name.startswith("pardiso"):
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
    assert np.allclose(x, x_ref, rtol=1e-12, atol=1e-13 * np.abs(x_ref).max())
    assert np.abs(K0 @ x - b).max() <= 1e-10 * np.abs(b).max()
    lin.release_factor()
    with pytest.raises((RuntimeError, AttributeError)):
        lin.solve(b)


def _mixed(**kw):
    pytest.importorskip("pypardiso")
    from skporo.fem.linsolve import MixedPardiso

    return MixedPardiso(**kw)


def test_mixed_precision_saddle_point():
    """Single-precision factors refined in double: the saddle point that needs pivoting
    is solved to a double-precision residual, equal to the double factorization's
    solution; the refinement did work (a single-precision solve alone is not that
    accurate), and a refactorization with new values reuses the analysis."""
    K = _saddle()
    b = np.arange(K.shape[0], dtype=float)
    lin = _mixed(debug=True)
    lin.factor(K)
    x = lin.solve(b)
    assert lin.data.dtype == np.float32 and lin.refinements >= 1 and lin.fallbacks == 0
    # The solver's guarantee (class docstring): normwise backward error <= tol on its
    # equilibrated system. Not a bound on |K x - b| at a fixed 1e-13 |b|: that was tighter
    # than tol and passed or failed with the number of refinement steps (threads, SIMD).
    assert _backward_error(lin, x, b) <= lin.tol
    # Equal to the double factorization's solution to what that tolerance and the
    # conditioning allow (two solutions of backward error <= tol, each within
    # 2 kappa tol / (1 - kappa tol) of the exact one, infinity norms; Higham, Thm 7.2)
    ref = _pardiso()
    ref.factor(K)
    A, y = lin.A, x / lin.c
    kappa = np.abs(A).sum(axis=1).max() * np.abs(np.linalg.inv(A.toarray())).sum(axis=1).max()
    bound = 4 * kappa * lin.tol / (1 - kappa * lin.tol)
    assert np.abs(y - ref.solve(b) / lin.c).max() <= bound * np.abs(y).max()
    K2 = _saddle(scale=3.0)
    lin.factor(K2)
    assert lin.analyses == 1 and lin.factorizations == 2
    assert _backward_error(lin, lin.solve(b), b) <= lin.tol


def _backward_error(lin, x, b):
    """Normwise backward error (infinity norms) of ``x`` on the equilibrated system
    ``A = diag(r) K diag(c)`` of the factorization ``lin``, ``y = x / c``."""
    A, y, rhs = lin.A, x / lin.c, lin.r * b
    norm_A = np.abs(A).sum(axis=1).max()
    return np.abs(rhs - A @ y).max() / (norm_A * np.abs(y).max() + np.abs(rhs).max())


def _ill_conditioned(n=300, cond=1e9, seed=0):
    """A dense matrix (as CSR) with singular values from 1 to 1/cond: beyond single
    precision (cond x 6e-8 > 1), no equilibration helps."""
    rng = np.random.default_rng(seed)
    Q1 = np.linalg.qr(rng.standard_normal((n, n)))[0]
    Q2 = np.linalg.qr(rng.standard_normal((n, n)))[0]
    return sps.csr_matrix(Q1 @ np.diag(np.logspace(0, -np.log10(cond), n)) @ Q2.T), rng


def test_mixed_precision_falls_back_to_double_when_single_is_too_coarse():
    """cond = 1e9: refinement and GMRES fail on single-precision factors, so the solver
    warns, factorizes in double and stays there; its solution is the double solver's. At
    cond = 1e6 the refinement alone suffices (no fallback)."""
    A, rng = _ill_conditioned(cond=1e6)
    b = rng.standard_normal(A.shape[0])
    lin = _mixed()
    lin.factor(A)
    x = lin.solve(b)
    assert lin.fallbacks == 0 and lin.refinements >= 2
    ref = _pardiso()
    ref.factor(A)
    assert np.abs(x - ref.solve(b)).max() <= 1e-9 * np.abs(x).max()     # cond 1e6 x eps

    A, rng = _ill_conditioned(cond=1e9)
    b = rng.standard_normal(A.shape[0])
    lin = _mixed()
    lin.factor(A)
    with pytest.warns(RuntimeWarning, match="too ill-conditioned for single-precision"):
        x = lin.solve(b)
    assert lin.fallbacks == 1 and not lin.single and lin.data.dtype == np.float64
    ref = _pardiso()
    ref.factor(A)
    assert np.array_equal(x, ref.solve(b))
    lin.factor(A * 2.0)                                # stays in double
    assert lin.data.dtype == np.float64 and lin.fallbacks == 1
    assert np.allclose(lin.solve(b), ref.solve(b) / 2.0, rtol=1e-6)


def test_solver_names():
    pytest.importorskip("pypardiso")
    from skporo.fem.linsolve import MIXED_MIN_DOFS, MixedPardiso, Pardiso

    assert type(make_solver("auto")) is Pardiso
    assert type(make_solver("auto", size=MIXED_MIN_DOFS - 1)) is Pardiso
    assert type(make_solver("auto", size=MIXED_MIN_DOFS)) is MixedPardiso
    assert type(make_solver("pardiso-mixed")) is MixedPardiso
    with pytest.raises(ValueError, match="pardiso-mixed"):
        make_solver("pardiso-single")


def test_mixed_precision_inexact_solves_check_their_residual():
    """``solve(b, rtol)`` (what Newton asks for) returns a solution whose relative
    residual ``|b - A x| / |b|`` (equilibrated rows, infinity norms) is at most
    ``rtol``: for a loose ``rtol`` one single-precision back-substitution, for a tight
    one the refinement steps it needs, each right-hand side checked on its own;
    ``rtol = 0`` is a full solve to the backward error ``tol``."""
    K = _saddle(seed=5)
    rng = np.random.default_rng(3)
    B = [np.linspace(1.0, 2.0, K.shape[0]), np.cos(np.arange(K.shape[0])),
         rng.standard_normal(K.shape[0])]
    ref = _pardiso()
    ref.factor(K)
    lin = _mixed()
    lin.factor(K)

    def relres(x, b):
        return np.abs(lin.r * (b - K @ x)).max() / np.abs(lin.r * b).max()

    for b in B:
        work = lin.refinements
        x = lin.solve(b, rtol=1e-2)
        assert lin.refinements == work                   # one back-substitution
        assert relres(x, b) <= 1e-2
        err = np.abs(x - ref.solve(b)).max() / np.abs(x).max()
        assert 1e-13 < err < 1e-2                        # inexact, not double
    single = max(relres(lin.c * lin._single(lin.r * b), b) for b in B)
    assert 1e-9 < single < 1e-3                          # float32 (6e-8) times growth
    tight = single / 100                                 # needs refinement for some b
    work, count = lin.refinements, lin.inexact_solves
    for b in B:
        assert relres(lin.solve(b, rtol=tight), b) <= tight
    assert lin.refinements > work and lin.inexact_solves == count + 3
    x = lin.solve(B[0], rtol=0.0)                        # full
    assert lin.inexact_solves == count + 3
    assert np.abs(x - ref.solve(B[0])).max() <= 1e-12 * np.abs(x).max()


def test_newton_with_inexact_mixed_precision_solves(paper_case):
    """Paper case, n = 8, 10 steps: Pardiso in double and mixed precision with Newton's
    default forcing (``linear_rtol = 1e-3``, most increments one single-precision
    back-substitution) give the same solution to 1e-9 relative per block and the same
    Newton iterations to within one per step; ``linear_rtol = 0`` (every solve refined
    to double precision) too."""
    pytest.importorskip("pypardiso")
    from skporo.solver import Solver, SolverOptions
    from skporo.studies.verification import problem

    runs = {}
    for name, rtol in (("pardiso", None), ("pardiso-mixed", 1e-3), ("pardiso-mixed", 0.0)):
        solver = Solver(problem(paper_case, 8))
        res = solver.run(SolverOptions(dt=1e-3, t_end=1e-2, linear_solver=name,
                                       linear_rtol=rtol))
        runs[name, rtol] = (solver.layout, res, solver.nonlinear.linear)
    L, ref, _ = runs["pardiso", None]        # exact solves: linear_rtol is not theirs
    for key in (("pardiso-mixed", 1e-3), ("pardiso-mixed", 0.0)):
        _, res, lin = runs[key]
        for n in L.fields:
            s = L.slice(n)
            assert np.abs(res.states[-1][s] - ref.states[-1][s]).max() \
                <= 1e-9 * np.abs(ref.states[-1][s]).max(), (key, n)
        assert np.abs(np.subtract(res.stats.newton_iterations,
                                  ref.stats.newton_iterations)).max() <= 1, key
        assert lin.fallbacks == 0
    _, res, lin = runs["pardiso-mixed", 1e-3]
    assert lin.inexact_solves > res.stats.factorizations     # most solves are inexact
    assert runs["pardiso-mixed", 0.0][2].inexact_solves == 0


def test_mixed_precision_non_finite_single_solve_falls_back_at_once():
    """A single-precision solve that is not finite (a zero pivot in float32) goes to the
    double-precision factorization at once: no refinement or GMRES on NaNs, and never a
    NaN returned (also not from an inexact solve)."""
    K = _saddle(seed=6)
    b = np.linspace(1.0, 2.0, K.shape[0])
    lin = _mixed()
    lin.factor(K)
    lin._single = lambda rhs: np.full_like(rhs, np.nan)
    with pytest.warns(RuntimeWarning, match="too ill-conditioned"):
        x = lin.solve(b, rtol=1e-3)
    assert lin.fallbacks == 1 and lin.gmres_solves == 0 and not lin.single
    ref = _pardiso()
    ref.factor(K)
    assert np.array_equal(x, ref.solve(b))
