"""``KrylovOptions(matrix="single")`` (issue #23): the Jacobian kept for GMRES's products in
float32, the products summed in double; the preconditioner built from the double
matrix; Newton's residual in double, so a run equals the double one to Newton's
tolerance."""

from __future__ import annotations

import os
import sys
import tracemalloc

import numpy as np
import pytest
import scipy.sparse as sps

from skporo.fem.krylov import Krylov, KrylovOptions, matvec, to_single


@pytest.fixture(scope="module")
def cubes_system(two_cubes):
    """``(solver, K, b)`` of the two cubes at n = 2 after one BDF1 step of 1e-3 s."""
    from skporo.solver import Solver, SolverOptions
    from skporo.studies.verification import problem

    solver = Solver(problem(two_cubes, 2))
    res = solver.run(SolverOptions(dt=1e-3, t_end=1e-3, linear_solver="superlu"))
    R, K = solver.jacobian(res.states[-1], constrained=True)
    b = -R
    b[solver.fixed] = 0.0
    return solver, K, b


def _csr(n, per_row, seed=1):
    """A random CSR matrix of ``n`` rows, ``per_row`` entries each (int32 indices)."""
    rng = np.random.default_rng(seed)
    cols = rng.integers(0, n, (n, per_row))
    M = sps.csr_matrix((rng.standard_normal(n * per_row), (np.repeat(np.arange(n), per_row),
                                                            cols.ravel())), shape=(n, n))
    M.indices, M.indptr = M.indices.astype(np.int32), M.indptr.astype(np.int32)
    return M


@pytest.mark.parametrize("compiled", [True, False])
def test_single_products_sum_in_double_without_a_copy(compiled, monkeypatch):
    """``matvec`` of a float32 CSR matrix (``to_single``: rounded in place, its index
    arrays kept) is the float64 product of the rounded values, to the bit, compiled and
    without numba; it allocates no float64 copy of the values (scipy's ``@`` does;
    without numba a chunk of rows is upcast at a time); a float64 matrix's product is
    scipy's own."""
    import skporo.fem.blocks as blocks

    if not compiled:
        monkeypatch.setattr(blocks, "numba_available", lambda: False)
    M = _csr(50_000, 6)                            # 3 chunks of rows (CHUNK_ROWS)
    x = np.random.default_rng(0).standard_normal(M.shape[0])
    assert np.array_equal(matvec(M, x), M @ x)
    indices, ref = M.indices, M.copy()
    S = to_single(M)
    assert S is M and M.dtype == np.float32 and M.indices is indices
    assert np.array_equal(M.data, ref.data.astype(np.float32))
    y = matvec(M, x)
    assert y.dtype == np.float64
    assert np.array_equal(y, M.astype(np.float64) @ x)
    assert np.abs(y - ref @ x).max() < 1e-6 * np.abs(ref @ x).max()
    matvec(M, x)                                   # compiled before the count
    tracemalloc.start()
    matvec(M, x)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    # a float64 copy is 8 B per entry; the compiled product holds only y (8 B per row)
    assert peak < (4 if compiled else 6) * M.nnz, (peak, 8 * M.nnz)


def _resident_mib():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="madvise: Linux")
def test_to_single_releases_the_double_values_in_place():
    """``to_single(M, release=True)`` on a matrix whose values nothing else holds (a view
    of the start of a larger array, as the assembler's): the float32 values are written
    over the float64 array's first half (the same address, no second array) and its
    second half's pages are given back (the resident set falls by half the float64
    bytes, 16 of 32 MB); with another holder of the values, a new array, and the
    holder's values untouched."""
    to_single(_csr(300, 5), release=True)    # the first call's one-time costs (libc)
    n, per = 40_000, 100
    buf = np.random.default_rng(2).standard_normal(n * per + 1)
    M = sps.csr_matrix((n, n))
    M.data, M.indptr = buf[:n * per], np.arange(0, n * per + 1, per, dtype=np.int32)
    M.indices = np.tile(np.arange(per, dtype=np.int32), n)
    want = buf[:n * per].astype(np.float32)
    del buf
    addr, before = M.data.ctypes.data, _resident_mib()
    to_single(M, release=True)
    assert M.data.ctypes.data == addr and np.array_equal(M.data, want)
    assert before - _resident_mib() > 12, (before, _resident_mib())
    H = M.astype(np.float64)
    held = H.data
    to_single(H, release=True)
    assert H.data.ctypes.data != held.ctypes.data and held.dtype == np.float64
    assert np.array_equal(held, want.astype(np.float64))
    assert np.array_equal(H.data, want)


def test_single_matrix_halves_the_kept_values(cubes_system):
    """Two cubes, n = 2: with ``matrix="single"`` the matrix the solver keeps
    (``Krylov.stored_bytes()["matrix"]``) holds 4 B less per nonzero than with the
    default, its values and every block row the preconditioner multiplies with are
    float32 and none shares memory with the double values; given ``overwrite=True`` the
    caller's matrix itself is rounded (so Newton's reference keeps no float64 values).
    The preconditioner is built in double from the rounded values (the same sizes as
    from the double matrix), and a tight solve's residual in the double matrix is at
    float32's level."""
    solver, K, b = cubes_system
    kd = Krylov.from_discretization(solver.disc)
    kd.factor(K.copy())
    ks = Krylov.from_discretization(solver.disc, KrylovOptions(matrix="single"))
    A = K.copy()
    old = A.data
    ks.factor(A, overwrite=True)
    d, s = kd.stored_bytes(), ks.stored_bytes()
    assert d["matrix"] - s["matrix"] == 4 * K.nnz and s["matrix"] > 0
    assert {k: v for k, v in d.items() if k != "matrix"} == \
        {k: v for k, v in s.items() if k != "matrix"}
    assert A.dtype == np.float32 and ks.A is A
    for nm, rows in ks.prec.rows.items():
        assert rows.dtype == np.float32, nm
        assert not np.shares_memory(rows.data, old), nm
    k2 = Krylov.from_discretization(solver.disc, KrylovOptions(matrix="single"))
    A2 = K.copy()
    addr = A2.data.ctypes.data
    k2.factor(A2, overwrite=True)          # nothing else holds its values: rounded in place
    assert A2.data.ctypes.data == addr and np.array_equal(A2.data, A.data)
    xd = kd.solve(b, rtol=1e-12)
    xs = ks.solve(b, rtol=1e-12)
    res = np.linalg.norm(kd.r * (b - K @ xs)) / np.linalg.norm(kd.r * b)
    assert res < 1e-6 and not np.array_equal(xs, xd)
    assert abs(ks.last_iterations - kd.last_iterations) <= 2


@pytest.mark.parametrize("which, n", [("paper", 4), ("cubes", 2)])
def test_single_matrix_run_equals_double_to_newton_tolerance(which, n, paper_case,
                                                             two_cubes):
    """2D paper case (n = 4) and two cubes (n = 2), 3 BDF2 steps through ``krylov``: the
    run with the float32 matrix equals the default's to 1e-9 relative per block
    (Newton's tolerance, as the Krylov-against-LU test), with the same Newton
    iterations."""
    from skporo.solver import Solver, SolverOptions
    from skporo.studies.verification import problem

    case = paper_case if which == "paper" else two_cubes
    out = {}
    for m in ("double", "single"):
        solver = Solver(problem(case, n))
        res = solver.run(SolverOptions(dt=1e-3, t_end=3e-3, linear_solver="krylov",
                                       krylov=KrylovOptions(matrix=m)))
        out[m] = (solver.layout, res.states[-1], res.stats.newton_iterations)
    L, xd, itd = out["double"]
    _, xs, its = out["single"]
    err = {nm: np.abs(xs[L.slice(nm)] - xd[L.slice(nm)]).max()
           / max(np.abs(xd[L.slice(nm)]).max(), 1e-300) for nm in L.fields}
    assert max(err.values()) < 1e-9, err
    assert its == itd


@pytest.mark.parametrize("value, exc, piece", [
    ("half", ValueError, "KrylovOptions.matrix = 'half': unknown matrix precision (use "
     "double, single)"),
    (None, ValueError, "KrylovOptions.matrix = None"),
    (32, ValueError, "KrylovOptions.matrix = 32"),
])
def test_bad_matrix_option(value, exc, piece):
    with pytest.raises(exc) as info:
        KrylovOptions(matrix=value)
    assert piece in str(info.value)


@pytest.mark.parametrize("value, piece", [
    ('"half"', "[time.krylov] matrix: 'half' is not one of"),
    ("4", "[time.krylov] matrix: expected a string"),
])
def test_run_command_bad_matrix(tmp_path, capsys, value, piece):
    """``skporo run --check`` with a bad ``[time.krylov] matrix``: one line naming the
    table and key, exit 2; a good one is accepted and reaches the options."""
    from pathlib import Path

    from skporo.cli import main
    from skporo.runfile import load_run

    example = Path(__file__).parents[1] / "skporo" / "examples" / "own_problem.toml"
    text = example.read_text().replace("[time]\n", "[time]\nlinear_solver = \"krylov\"\n", 1)
    (tmp_path / "good.toml").write_text(text + "\n[time.krylov]\nmatrix = \"single\"\n")
    run = load_run(tmp_path / "good.toml", output=tmp_path / "o", overrides={"mesh.n": 2})
    assert run.options.krylov == KrylovOptions(matrix="single")
    path = tmp_path / "bad.toml"
    path.write_text(text + f"\n[time.krylov]\nmatrix = {value}\n")
    assert main(["run", str(path), "--check"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("skporo: error: "), lines
    assert piece in lines[0], lines
