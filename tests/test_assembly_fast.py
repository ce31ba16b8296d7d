"""The assembly engines (issue #23, item 4): the numba and numpy engines of
:mod:`skporo.fem.blocks` build the same Jacobian as the reference engine (the per-slot
projections and batched products of the code before) and as the complex-step path, to
1e-12 relative to the largest entry of every (test block, trial block) of the layout, on
small 2D and 3D meshes: planar and curved (isoparametric ``MeshTet2``) interfaces, the
compiled volume tangent and complex steps, a whole mesh and one part of a partition."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from skporo.fem.assembly import ENGINES, Assembler
from skporo.solver import Solver
from skporo.studies.mms_problem import mms_problem

numba = pytest.importorskip("numba")


def _state(solver, seed=1):
    """A time level and a state near the exact solution (not on it)."""
    dt, t = 1e-3, 0.08
    hist = [(solver.initial_state(t - dt), solver.initial_solid_velocity(t - dt)),
            (solver.initial_state(t - 2 * dt), solver.initial_solid_velocity(t - 2 * dt))]
    level = solver.time_level(t, dt, 2, hist)
    rng = np.random.default_rng(seed)
    x = solver.initial_state(t)
    L = solver.layout
    for name in L.fields:
        s = L.slice(name)
        x[s] *= 1 + 0.05 * rng.standard_normal(x[s].size)
    return x, level


def _block_error(L, K, K0):
    """``max over (test, trial) blocks of max |K - K0| / max |K0|`` (blocks with entries)."""
    D = (K - K0).tocsr()
    worst, blocks = 0.0, 0
    for a in L.fields:
        Da, Ka = D[L.slice(a)], K0[L.slice(a)]
        for b in L.fields:
            ref = abs(Ka[:, L.slice(b)]).max()
            if ref == 0:
                continue
            blocks += 1
            worst = max(worst, abs(Da[:, L.slice(b)]).max() / ref)
    return worst, blocks


def _same_positions(a, b):
    """Two patterns put every local entry of every block at the same position in the
    CSR data (stored offsets or found by a search)."""
    assert a.keys == b.keys
    for key in a.keys:
        cells = slice(0, a.blocks[key][0].shape[1])
        assert np.array_equal(a.positions(key, cells), b.positions(key, cells)), key


def _compare(solver, engines=("numba", "numpy"), reference=None, diagonal=True):
    """Every engine's ``(R, K)`` against the reference one (``reference``: another
    solver whose terms give the reference Jacobian, e.g. by complex steps)."""
    x, level = _state(solver)
    L = solver.layout
    base = reference if reference is not None else solver
    A0 = Assembler(base.terms, L.size, diagonal=diagonal, engine="reference")
    R0, K0 = A0.jacobian(x, level)
    for engine in engines:
        A = Assembler(solver.terms, L.size, diagonal=diagonal, engine=engine)
        assert A.engine == engine
        R, K = A.jacobian(x, level)
        if reference is None:          # the same terms: the same pattern and positions
            assert np.array_equal(K.indptr, K0.indptr)
            assert np.array_equal(K.indices, K0.indices)
            _same_positions(A.pattern, A0.pattern)
        err, blocks = _block_error(L, K, K0)
        assert blocks >= 10 and err <= 1e-12, (engine, err)
        assert np.abs(R - R0).max() <= 1e-12 * np.abs(R0).max(), engine
        R2, K2 = A.jacobian(x, level)                      # a second one: the same data
        assert np.array_equal(K2.data, K.data) and np.array_equal(R2, R)


@pytest.fixture(scope="module")
def cases(paper_case):
    import mms

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return {"2d": paper_case, "3d": mms.load("cjg-two-cubes"),
                "3d-curved": mms.load("cjg-wavy-cubes")}


@pytest.mark.parametrize("kind, n", [("2d", 3), ("3d", 2)])
def test_engines_equal_the_reference_complex_step(cases, kind, n):
    """Complex-step volume terms (``compiled=False``)."""
    _compare(Solver(mms_problem(cases[kind], n), compiled=False))


@pytest.mark.parametrize("kind, n", [("2d", 4), pytest.param("3d", 2, marks=pytest.mark.slow)])
def test_engines_with_the_compiled_tangent_equal_complex_steps(cases, kind, n):
    """The compiled volume tangent through the fast engines against the complex-step
    Jacobian assembled the reference way (the matrix of the code before). 3D: slow (the
    suite's private cache derives and compiles the 3D kernel, 30-60 s)."""
    fast = Solver(mms_problem(cases[kind], n), compiled=True)
    assert any(t.tangent is not None for t in fast.terms)
    slow = Solver(fast.problem, compiled=False)
    _compare(fast, reference=slow)
    _compare(fast)                 # and the compiled tangent the reference way


def test_engines_on_curved_tetrahedra(cases):
    """Isoparametric ``MeshTet2`` (gradient tables not affine per element)."""
    s = Solver(mms_problem(cases["3d-curved"], 2), compiled=False)
    assert type(s.problem.mesh).__name__ == "MeshTet2"
    _compare(s)


def test_engines_on_one_part_of_a_partition(cases):
    """A distributed part (``owned`` elements, no diagonal in the pattern): the fast
    engines equal the reference one there too."""
    from skporo.fem.discretization import Discretization
    from skporo.model.weakform import WeakForm
    from skporo.parallel.partition import make_partition

    pb = mms_problem(cases["2d"], 4)
    serial = Solver(pb, backend="serial")
    part = make_partition(pb.mesh, 3, "bisection")
    itf = {s: (i.minus, i.plus) for s, i in pb.interfaces.items()}
    d = Discretization(pb.mesh, itf, owned=part == 1)
    x, level = _state(serial)
    terms = WeakForm(pb, d, compiled=True).terms
    K = {}
    for engine in ("reference", "numba", "numpy"):
        A = Assembler(terms, d.layout.size, diagonal=False, engine=engine)
        K[engine] = A.jacobian(x, level)
    R0, K0 = K["reference"]
    assert K0.nnz > 0
    for engine in ("numba", "numpy"):
        R, Ke = K[engine]
        assert np.array_equal(Ke.indptr, K0.indptr) and np.array_equal(Ke.indices, K0.indices)
        assert abs(Ke - K0).max() <= 1e-12 * abs(K0).max(), engine
        assert np.abs(R - R0).max() <= 1e-12 * np.abs(R0).max(), engine


def test_numba_and_numpy_patterns_agree_with_and_without_the_diagonal(cases):
    """The compiled pattern builder (row-by-row merge) gives the numpy one's CSR
    pattern and entry positions, with and without the diagonal."""
    s = Solver(mms_problem(cases["3d"], 2), compiled=False)
    x, level = _state(s)
    for diagonal in (True, False):
        a = Assembler(s.terms, s.layout.size, diagonal=diagonal, engine="numba")
        b = Assembler(s.terms, s.layout.size, diagonal=diagonal, engine="numpy")
        a._build_pattern(x, level)
        b._build_pattern(x, level)
        assert a.nnz == b.nnz
        assert np.array_equal(a.indptr, b.indptr) and np.array_equal(a.indices, b.indices)
        assert np.array_equal(a.pattern.starts, b.pattern.starts)
        _same_positions(a.pattern, b.pattern)
        cells = slice(1, 3)                     # a chunk that does not start at 0
        for key in a.pattern.keys:
            assert np.array_equal(a.pattern.positions(key, cells),
                                  b.pattern.positions(key, cells))


def _held_bytes(pattern):
    """Bytes of every array the pattern holds itself (its attributes, dicts of arrays
    included; not the blocks' dofs, which are the traces')."""
    total = 0
    for name, value in vars(pattern).items():
        items = value.values() if isinstance(value, dict) and name != "blocks" else [value]
        total += sum(v.nbytes for v in items if isinstance(v, np.ndarray))
    return total


def test_numba_pattern_stores_nothing_per_local_entry(cases):
    """The numba engine's pattern holds the CSR ``indices`` and ``indptr`` and the
    segments' starts, nothing per local entry of the element blocks (the code before
    kept an offset per entry, 496 bytes per unknown of the 3D two cubes: more than the
    local entries / nnz ratio allows here), and its Jacobian still equals the reference
    engine's; ``stored_bytes`` counts what each engine's pattern holds."""
    s = Solver(mms_problem(cases["3d"], 2), compiled=False)
    x, level = _state(s)
    A = Assembler(s.terms, s.layout.size, engine="numba")
    _, K = A.jacobian(x, level)
    P = A.pattern
    local = sum(dt.size * dr.shape[0] for dt, dr in P.blocks.values())
    assert local > 2 * P.nnz               # an offset per entry would be seen below
    index_bytes = 4 * (P.nnz + (P.starts.shape[0] + 1) * (P.size + 1))
    assert _held_bytes(P) <= index_bytes + 1024          # and a few small arrays
    assert P.stored_bytes() == _held_bytes(P)
    B = Assembler(s.terms, s.layout.size, engine="numpy")
    B.jacobian(x, level)
    assert B.pattern.stored_bytes() == _held_bytes(B.pattern) >= index_bytes + local
    A0 = Assembler(s.terms, s.layout.size, engine="reference")
    _, K0 = A0.jacobian(x, level)
    err, blocks = _block_error(s.layout, K, K0)
    assert blocks >= 10 and err <= 1e-12


def test_auto_engine_and_bad_engine(cases):
    """``auto``: the reference engine on a small problem (the code before, bit for bit),
    numba from NUMBA_MIN_ENTRIES local entries; an unknown engine is refused, naming
    it."""
    from skporo.fem import assembly

    s = Solver(mms_problem(cases["2d"], 2))
    assert s.assembler.engine == "reference"
    assert set(ENGINES) == {"auto", "numba", "numpy", "reference"}
    old = assembly.NUMBA_MIN_ENTRIES
    try:
        assembly.NUMBA_MIN_ENTRIES = 0
        assert Assembler(s.terms, s.layout.size).engine == "numba"
    finally:
        assembly.NUMBA_MIN_ENTRIES = old
    with pytest.raises(ValueError, match="engine = 'fast'"):
        Assembler(s.terms, s.layout.size, engine="fast")


def test_auto_takes_the_compiled_tangent_in_3d_from_n_6(cases):
    """``compiled="auto"`` (the default): in 3D the compiled volume tangent from
    ``COMPILED_MIN_POINTS[3]`` quadrature points of a subdomain on (cjg-two-cubes: n = 6
    has 14 256 per subdomain, n = 4 4224), with the numba engine; in 2D still from 40 000
    (the paper case at n = 16, 6144 per subdomain: complex steps)."""
    from skporo.model.weakform import COMPILED_MIN_POINTS

    assert COMPILED_MIN_POINTS == {2: 40_000, 3: 10_000}
    for case, n, compiled in (("3d", 6, True), ("3d", 4, False), ("2d", 16, False)):
        s = Solver(mms_problem(cases[case], n))
        vol = [t for t in s.terms if t.domain.kind == "volume"]
        assert [t.tangent is not None for t in vol] == [compiled] * 2, (case, n)
    assert s.assembler.engine == "reference"
    assert Solver(mms_problem(cases["3d"], 6)).assembler.engine == "numba"


NO_NUMBA = r'''
import sys, warnings
warnings.simplefilter("ignore")


class Block:                                  # "numba is not installed"
    def find_spec(self, name, path=None, target=None):
        if name == "numba" or name.startswith("numba."):
            raise ImportError("no numba here")


sys.meta_path.insert(0, Block())
import numpy as np
import mms
from skporo.fem import assembly
from skporo.model import weakform
from skporo.solver import Solver
from skporo.studies.mms_problem import mms_problem

assembly.NUMBA_MIN_ENTRIES = 0                # as if the problem were large
weakform.COMPILED_MIN_POINTS = {2: 0, 3: 0}
s = Solver(mms_problem(mms.load("cjg-two-squares"), 3))
A = s.assembler
tangents = [t.tangent is not None for t in s.terms]
try:
    assembly.Assembler(s.terms, s.layout.size, engine="numba")
    refused = ""
except ValueError as e:
    refused = str(e)
x = s.initial_state(0.01)
level = s.time_level(0.01, 1e-3, 1, [(s.initial_state(0.0), s.initial_solid_velocity(0.0))])
R, K = A.jacobian(x, level)
R0, K0 = assembly.Assembler(s.terms, s.layout.size, engine="reference").jacobian(x, level)
print(A.engine, any(tangents), "numba" in sys.modules, refused, sep="|")
print(abs(K - K0).max() / abs(K0).max(), np.abs(R - R0).max() / np.abs(R0).max())
'''


def test_without_numba_the_numpy_engine_and_complex_steps():
    """A machine without numba (its import fails): ``engine="auto"`` takes the numpy
    engine on a large problem, ``compiled="auto"`` complex steps, ``engine="numba"`` is
    refused, and the Jacobian equals the reference engine's to 1e-12."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=str(root))
    p = subprocess.run([sys.executable, "-c", NO_NUMBA], capture_output=True, text=True,
                       cwd=root, env=env, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    head, errs = p.stdout.strip().splitlines()[-2:]
    assert head == "numpy|False|False|engine = 'numba': numba is not installed"
    dK, dR = map(float, errs.split())
    assert dK <= 1e-12 and dR <= 1e-12
