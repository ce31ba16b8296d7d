"""The residual and the Jacobian assembled chunk by chunk of elements (issue #23, item
3: at 3D n = 24 the run's peak was a residual's inputs and outputs of a whole cube at
every quadrature point, +0.4 KB per unknown on the solve's plateau). The traces evaluate
and project on chunks of elements (the same values bit for bit, the projection's sums in
chunk order), and neither the residual nor the Jacobian keeps an array over every
element: their transient memory does not grow with the mesh by more than a few vectors
(tracemalloc, chunk constants lowered)."""

from __future__ import annotations

import gc
import tracemalloc

import numpy as np
import pytest
from residuals import block_error, perturbed_state, whole_domain_residual


@pytest.fixture(scope="module")
def solvers(two_cubes):
    from skporo.solver import Solver
    from skporo.studies.verification import problem

    return {n: Solver(problem(two_cubes, n)) for n in (2, 3)}


def _peak(fun):
    """The tracemalloc peak [B] of ``fun()`` (called once before, to fill caches)."""
    fun()
    gc.collect()
    tracemalloc.start()
    try:
        fun()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def _cells(ne):
    """Chunks of elements: slices and a scattered index array."""
    rng = np.random.default_rng(4)
    return [slice(0, 3), slice(3, ne - 5), slice(ne - 5, ne), rng.permutation(ne)[:7]]


def _check_data(data, xb, dense):
    """A :class:`BasisData`'s values and gradients on chunks of elements are its whole
    ones there, bit for bit; its projections summed over chunks covering every element
    are the whole ones to round-off."""
    ne = data.val_shape[-2]
    val, grad = data.value_of(xb), data.grad_of(xb)
    for cells in _cells(ne):
        assert data.value_of(xb, cells).tobytes() == \
            np.ascontiguousarray(val[..., cells, :]).tobytes(), (dense, cells)
        assert data.grad_of(xb, cells).tobytes() == \
            np.ascontiguousarray(grad[..., cells, :]).tobytes(), (dense, cells)
    rng = np.random.default_rng(5)
    wv, wg = rng.standard_normal(data.val_shape), rng.standard_normal(data.grad_shape)
    whole_v, whole_g = data.value_project(wv), data.grad_project(wg)
    sv = sg = None
    for cells in (slice(0, 3), slice(3, ne - 5), slice(ne - 5, ne)):
        sv = data.value_project(wv[..., cells, :], cells=cells, out=sv)
        sg = data.grad_project(wg[..., cells, :], cells=cells, out=sg)
    assert np.abs(sv - whole_v).max() <= 1e-14 * np.abs(whole_v).max(), dense
    assert np.abs(sg - whole_g).max() <= 1e-14 * np.abs(whole_g).max(), dense


def test_traces_evaluate_and_project_on_chunks_of_elements(solvers):
    """Compiled loops (dense traces) and sparse operators (``dense=False``), slices and
    index arrays: values bit for bit, projections to 1e-14; a term's inputs on chunks
    are its inputs on every element there, and :class:`Projection` over chunks is
    :meth:`Trace.project`."""
    from skporo.fem.discretization import VectorOn
    from skporo.fem.trace import BasisData, Projection

    s = solvers[2]
    d = s.disc
    x, _ = perturbed_state(s)
    vol = next(t for t in s.terms if t.domain.kind == "volume")
    tr = vol.domain.traces["u"]
    assert tr.data.value_op is None                    # the compiled loops
    _check_data(tr.data, tr.gather(x), True)
    dom = vol.domain
    els = np.asarray(d.mesh.subdomains[dom.name])
    from skfem import Basis

    pb = Basis(d.mesh, d.P1, elements=els, intorder=d.intorder)
    ops = BasisData.of(VectorOn(d.u_basis, pb), 3, dense=False)
    assert ops.value_op is not None                    # the sparse operators
    _check_data(ops, np.random.default_rng(6).standard_normal(ops.used.size), False)

    inputs = vol.inputs_on(x)
    whole = vol.evaluate_inputs(x)
    ne = dom.dx.shape[0]
    for cells in _cells(ne):
        for role, (v, g) in inputs(cells).items():
            assert np.array_equal(v, whole[role][0][..., cells, :]), role
            assert np.array_equal(g, whole[role][1][..., cells, :]), role
    rng = np.random.default_rng(7)
    cval, cgrad = rng.standard_normal(tr.val_shape), rng.standard_normal(tr.grad_shape)
    want = tr.project(cval, cgrad, dom.dx)
    p = Projection(tr)
    for cells in (slice(0, 5), slice(5, ne)):
        p.add(cval[..., cells, :], cgrad[..., cells, :], dom.dx[cells], cells)
    got = np.zeros(x.size)
    p.into(got)
    assert np.abs(got - want).max() <= 1e-14 * np.abs(want).max()


def test_the_residual_keeps_no_array_over_every_element(solvers, monkeypatch):
    """With chunks of 256 points the residual's tracemalloc peak grows from n = 2 to
    n = 3 by less than 100 B per added unknown (a few vectors: R, the projections' sums,
    the gathered states; measured 21); the whole cube's inputs and outputs at every
    point took 330 (5a0cd4b)."""
    from skporo.fem import assembly

    monkeypatch.setattr(assembly, "RESIDUAL_CHUNK_POINTS", 256)
    peaks, sizes = [], []
    for n in (2, 3):
        s = solvers[n]
        x, level = perturbed_state(s)
        peaks.append(_peak(lambda s=s, x=x, level=level: s.assembler.residual(x, level)))
        sizes.append(x.size)
    growth = (peaks[1] - peaks[0]) / (sizes[1] - sizes[0])
    assert growth < 100, (growth, peaks, sizes)


def test_the_jacobian_keeps_no_array_over_every_element(solvers, monkeypatch):
    """With chunks of 256 points (numba engine, complex steps) the Jacobian's tracemalloc
    peak beyond its data array grows from n = 2 to n = 3 by less than 100 B per added
    unknown (measured 40): no input of every element, no output of every chunk kept
    to be projected at once (those took 355, 5a0cd4b). Its ``R`` is the whole-domain
    residual to 1e-14 per field, its ``K`` the one of the default chunks to 1e-12."""
    pytest.importorskip("numba")
    from skporo.fem import derivatives, term
    from skporo.fem.assembly import Assembler

    default = {n: Assembler(solvers[n].terms, solvers[n].layout.size, engine="numba")
               .jacobian(*perturbed_state(solvers[n]))[1] for n in (2, 3)}
    for name in ("FAST_CHUNK_POINTS", "CS_CHUNK_POINTS"):
        monkeypatch.setattr(derivatives, name, 256)
    monkeypatch.setattr(term, "CHUNK_POINTS", 256)
    excess, sizes = [], []
    for n in (2, 3):
        s = solvers[n]
        x, level = perturbed_state(s)
        A = Assembler(s.terms, x.size, engine="numba")
        got: list = []
        excess.append(_peak(lambda A=A, x=x, level=level, got=got:
                            got.append(A.jacobian(x, level))) - 8 * (A.nnz + 1))
        sizes.append(x.size)
        R, K = got[-1]
        assert block_error(s.layout, R, whole_domain_residual(s, x, level)) <= 1e-14
        K0 = default[n]
        assert np.array_equal(K.indices, K0.indices)
        assert np.abs(K.data - K0.data).max() <= 1e-12 * np.abs(K0.data).max()
    growth = (excess[1] - excess[0]) / (sizes[1] - sizes[0])
    assert growth < 100, (growth, excess, sizes)
