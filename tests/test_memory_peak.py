"""The 3D Krylov run's memory peak, cut without changing a number (issue #23, item 3):
the setup's P2 vector bases evaluated one local function at a time, Newton's round-off
level ``|K| |x|`` and the preconditioner's row scans by chunks of rows, the residual's
integrand, its inputs and its projection by chunks of elements. Each is checked against
the whole-array computation it replaces (bit for bit; the residual's projection summed
chunk by chunk to round-off), and the setup's peak against the arrays it keeps."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest
import scipy.sparse as sps
from residuals import block_error, perturbed_state, whole_domain_residual

from skporo.fem.krylov import sparse as SP
from skporo.solver import constraints


def _matrix(n=300, seed=3):
    """A CSR matrix with explicit zeros, empty rows, identity rows and non-finite
    entries: what the chunked scans must see as the whole-matrix ones do."""
    rng = np.random.default_rng(seed)
    K = sps.random(n, n, density=0.05, format="csr", random_state=seed) + sps.eye(n)
    K = sps.csr_matrix(K)
    K.data[rng.random(K.nnz) < 0.1] = 0.0               # explicit zeros in the pattern
    K.data[rng.random(K.nnz) < 0.3] *= -1.0
    for i in (7, 8, 150):                               # identity rows
        K.data[K.indptr[i]:K.indptr[i + 1]] = 0.0
        K[i, i] = 2.0
    K = sps.csr_matrix(K)
    K.data[K.indptr[40]:K.indptr[41]] = 0.0             # a row of explicit zeros only
    K.data[5] = np.inf
    K.data[11] = np.nan
    return K


def test_abs_product_by_chunks_is_the_whole_product_bit_for_bit(monkeypatch):
    K = _matrix()
    v = np.abs(np.random.default_rng(1).standard_normal(K.shape[0]))
    with np.errstate(invalid="ignore", over="ignore"):
        whole = sps.csr_matrix((np.abs(K.data), K.indices, K.indptr), shape=K.shape) @ v
    for step in (1, 7, 64, 10_000):
        monkeypatch.setattr(SP, "CHUNK_ROWS", step)
        assert SP.abs_product(K, v).tobytes() == whole.tobytes(), step


def test_decoupled_rows_by_chunks_are_the_identity_rows(monkeypatch):
    K = _matrix()
    n = K.shape[0]
    rows = np.repeat(np.arange(n, dtype=K.indices.dtype), np.diff(K.indptr))
    off = (K.data != 0) & (rows != K.indices)
    anyoff = np.logical_or.reduceat(np.append(off, False), K.indptr[:-1])
    want = np.nonzero(~anyoff & (K.diagonal() != 0))[0]
    assert {7, 8, 150} <= set(want.tolist())
    for step in (1, 13, 10_000):
        monkeypatch.setattr(SP, "CHUNK_ROWS", step)
        assert np.array_equal(SP.decoupled_rows(K), want), step


def _solver(case, n):
    from skporo.solver import Solver
    from skporo.studies.verification import problem

    return Solver(problem(case, n))


@pytest.mark.parametrize("kind", ["2d", "3d"])
def test_residual_by_chunks_of_elements_is_the_whole_domain_residual(two_cubes, paper_case,
                                                                     kind, monkeypatch):
    """The residual with each term's inputs, integrand and projection on chunks of a few
    elements, summed into ``R`` (no input or output of every element alive), is the
    residual of the whole domain at once: bit for bit on one chunk, to 1e-14 relative to
    each field's largest entry on several (pointwise inputs and integrand, the same
    numbers; the projection's sums in chunk order: measured 8e-16)."""
    from skporo.fem import assembly

    s = _solver(two_cubes, 3) if kind == "3d" else _solver(paper_case, 8)
    x, level = perturbed_state(s)
    whole = whole_domain_residual(s, x, level)
    monkeypatch.setattr(assembly, "RESIDUAL_CHUNK_POINTS", 10**9)
    assert s.assembler.residual(x, level).tobytes() == whole.tobytes()
    shape = max(t.domain.dx.shape for t in s.terms)
    for points in (1, 17, 97):
        monkeypatch.setattr(assembly, "RESIDUAL_CHUNK_POINTS", points)
        assert shape[0] * shape[1] > 2 * points            # several chunks
        err = block_error(s.layout, s.assembler.residual(x, level), whole)
        assert err <= 1e-14, (points, err)


def test_mass_fraction_by_chunks_of_rows_is_bit_for_bit(two_cubes, monkeypatch):
    from skporo.fem.krylov import MassMoments, mass_fraction

    s = _solver(two_cubes, 3)
    x, level = perturbed_state(s)
    _, K = s.jacobian(x, level, constrained=True)
    L = s.disc.layout
    mass = MassMoments.of_discretization(s.disc)
    fixed = np.asarray(s.constraints.fixed)
    for nm in ("u", "v:A"):
        sl = L.slice(nm)
        dec = np.nonzero(np.isin(np.arange(sl.start, sl.stop), fixed))[0]
        monkeypatch.setattr(SP, "CHUNK_ROWS", 10**9)
        want = mass_fraction(K[sl, sl], mass[nm], dec)
        for step in (1, 50):
            monkeypatch.setattr(SP, "CHUNK_ROWS", step)
            got = mass_fraction(K[sl, sl], mass[nm], dec)
            assert got[0].tobytes() == want[0].tobytes() and np.array_equal(got[1], want[1])


def test_the_lazy_vector_basis_gives_the_skfem_basis_data(two_cubes):
    """A subdomain's P2 vector basis evaluated one function at a time on the P1 basis's
    points (:class:`skporo.fem.discretization.VectorOn`) gives skfem's basis data, bit
    for bit."""
    from skfem import Basis

    from skporo.fem.discretization import VectorOn
    from skporo.fem.trace import BasisData

    s = _solver(two_cubes, 2)
    d = s.disc
    els = np.asarray(d.mesh.subdomains[d.subdomains[1]])
    pb = Basis(d.mesh, d.P1, elements=els, intorder=d.intorder)
    for dense in (True, False):
        a = BasisData.of(Basis(d.mesh, d.P2V, elements=els, intorder=d.intorder), 3, dense)
        b = BasisData.of(VectorOn(d.u_basis, pb), 3, dense)
        for name in ("used", "basis_values", "basis_grads", "components", "local", "order",
                     "cstart", "val_shape", "grad_shape"):
            va, vb = getattr(a, name), getattr(b, name)
            assert (va is None and vb is None) or np.array_equal(va, vb), (name, dense)
        for op in ("value_op", "grad_op"):
            oa, ob = getattr(a, op), getattr(b, op)
            assert (oa is None) == (ob is None)
            if oa is not None:
                assert (oa != ob).nnz == 0
    assert np.array_equal(VectorOn(d.u_basis, pb).dx, pb.dx)
    a = BasisData.of(VectorOn(d.u_basis, pb), 3, True)
    assert a.basis_grads.shape[0] == 10 and a.grad_rows.shape == (30,)   # one per scalar
    # the traces expand them to every function in every component: skfem's own arrays
    tr = next(dm for dm in d.domains if dm.name == d.subdomains[1]).traces["u"]
    full = Basis(d.mesh, d.P2V, elements=els, intorder=d.intorder)
    val, grad = tr.local()
    assert np.array_equal(val, np.array([np.asarray(b[0]) for b in full.basis]))
    assert np.array_equal(grad, np.array([b[0].grad for b in full.basis]))


def test_the_setup_peak_is_the_arrays_it_keeps(two_cubes):
    """Building the 3D discretization's domains allocates little beyond what the traces
    keep: at most twice it at the peak (skfem's vector bases and the full arrays of
    every function in every component took 5.5 times it, n = 4)."""
    import gc

    s = _solver(two_cubes, 4)
    d = s.disc
    gc.collect()
    tracemalloc.start()
    try:
        domains = d._domains(None)
        kept, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert len(domains) == len(d.domains)
    assert peak <= 2.0 * kept, (peak, kept)


def test_the_condensation_mask_is_kept_a_bit_per_entry(two_cubes, monkeypatch):
    """The constraints keep their mask of the Jacobian's entries packed (a bit per
    entry, not a byte, in chunks of rows) and condense as before: identity rows and
    columns, the same matrix on one chunk as on several."""
    s = _solver(two_cubes, 2)
    x, level = perturbed_state(s)
    monkeypatch.setattr(constraints, "CONDENSE_CHUNK_ROWS", 100)   # several chunks
    _, K = s.jacobian(x, level, constrained=True)
    chunks = -(-K.shape[0] // 100)
    diag = 8 * np.asarray(s.constraints.fixed).size
    assert s.constraints.stored_bytes() <= K.nnz // 8 + chunks + diag
    fixed = np.asarray(s.constraints.fixed)
    Kd = K.toarray()
    assert np.array_equal(Kd[fixed][:, fixed], np.eye(fixed.size))
    free = np.setdiff1d(np.arange(K.shape[0]), fixed)
    assert not Kd[np.ix_(fixed, free)].any() and not Kd[np.ix_(free, fixed)].any()
    monkeypatch.setattr(constraints, "CONDENSE_CHUNK_ROWS", 1 << 14)    # one chunk
    one = _solver(two_cubes, 2)
    _, K1 = one.jacobian(x, level, constrained=True)
    assert np.array_equal(K.data, K1.data)


def test_the_first_condensation_holds_no_byte_per_entry(two_cubes, monkeypatch):
    """The first condense builds its mask a chunk of rows at a time: what it allocates
    beyond the packed mask it keeps is below a quarter byte per entry of the matrix (a
    byte per entry, and a second for the rows' repeat, over the whole matrix before)."""
    monkeypatch.setattr(constraints, "CONDENSE_CHUNK_ROWS", 16)
    s = _solver(two_cubes, 3)
    x, level = perturbed_state(s)
    _, K = s.jacobian(x, level)
    tracemalloc.start()
    try:
        s.constraints.condense(K)
        kept, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak - kept < 0.25 * K.nnz, (peak - kept, K.nnz)
