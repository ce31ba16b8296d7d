"""Three dimensions with a curved (level-set) interface: ``cjg-wavy-cubes``.

The interface of ``cjg-two-cubes`` bent into the surface ``Y = L + (L/10) sin(pi X/L)
cos(pi Z/L)``; the stacked-boxes mesh is bent onto it
(:func:`skporo.fem.geometry.bend_interfaces_3d`), with isoparametric quadratic
tetrahedra (``MeshTet2``) by default.

* bending: the P2 interface nodes (vertices and mid-edge nodes) lie on the surface for
  order 2 (only the vertices for order 1), tags, subdomains and the outer faces are kept,
  and a surface leaving its strip is refused (by the mesh and by the case's level set);
* the discretization on ``MeshTet2``: both sides of every interface facet are evaluated
  at the same physical quadrature points, the isoparametric normal converges to the
  level set's at O(h^2), the interface area at O(h^3+);
* convergence of the solver on n = 2, 4 (3 steps of 1e-3 s, as ``tests/test_3d.py``).
"""

from __future__ import annotations

import warnings
from types import SimpleNamespace

import numpy as np
import pytest

from skporo.fem.geometry import bend_interfaces_3d, check_mesh, stacked_boxes

L = 1e-2
A_S = 1e-3                     # amplitude of the case's surface (L/10)
Y3 = (0.0, L, 2 * L)


def surface(X, Z):
    """The interface of ``cjg-wavy-cubes``, ``Y = f(X, Z)`` [m]."""
    return L + A_S * np.sin(np.pi * X / L) * np.cos(np.pi * Z / L)


def surface_normal(X, Z):
    """Unit normal of the surface, pointing up (from A into B)."""
    c = np.pi * A_S / L
    g = np.array([-c * np.cos(np.pi * X / L) * np.cos(np.pi * Z / L), np.ones_like(X),
                  c * np.sin(np.pi * X / L) * np.sin(np.pi * Z / L)])
    return g / np.linalg.norm(g, axis=0)


def _fit(levels, values):
    return -np.polyfit(np.log(levels), np.log(values), 1)[0]


# -- the bent mesh -----------------------------------------------------------------------

@pytest.mark.parametrize("order", [1, 2])
def test_bend_puts_the_interface_on_the_surface(order):
    """Order 2: every P2 node of the interface (vertices and mid-edge nodes) lies exactly on
    the surface (a ``MeshTet2``); order 1: the vertices do, the mid-edge points of the flat
    facets do not (a ``MeshTet``). X and Z never move; tags, subdomains and the planar
    outer faces are kept; nodes of the faces Z = 0, L move with the surface."""
    from skfem import Basis, ElementTetP2, MeshTet, MeshTet2

    flat = stacked_boxes(n=4)
    m = bend_interfaces_3d(flat, Y3, [surface], order=order)
    assert type(m) is (MeshTet2 if order == 2 else MeshTet)
    check_mesh(m)
    assert set(m.boundaries) == set(flat.boundaries)
    for k, v in flat.boundaries.items():
        assert np.array_equal(m.boundaries[k], v), k
    for k, v in flat.subdomains.items():
        assert np.array_equal(m.subdomains[k], v), k
    assert np.array_equal(m.t, flat.t)
    basis = Basis(m, ElementTetP2())
    ref = Basis(flat, ElementTetP2())
    x, x0 = basis.doflocs, ref.doflocs
    assert np.array_equal(x[[0, 2]], x0[[0, 2]])                 # X, Z unchanged
    on = basis.get_dofs(m.boundaries["S"]).all()
    gap = np.abs(x[1, on] - surface(x[0, on], x[2, on]))
    verts = on[on < m.nvertices]
    assert np.abs(m.p[1, verts] - surface(m.p[0, verts], m.p[2, verts])).max() < 1e-17
    if order == 2:
        assert gap.max() < 1e-17
    else:
        assert gap.max() > 1e-5                                   # chords of the surface
    for tag, y in (("bottom", 0.0), ("top", 2 * L)):
        d = basis.get_dofs(m.boundaries[tag]).all()
        assert np.all(x[1, d] == y), tag
    front = basis.get_dofs(m.boundaries["front"]).all()
    assert np.abs(x[1, front] - x0[1, front]).max() > 0.5 * A_S   # Z = L: the arch moves


def test_interface_area_converges_faster_on_quadratic_tetrahedra():
    """The area of the discrete interface (sum of the facet measures) against the exact
    area of the surface: order 2 (curved facets) is orders of magnitude closer than
    order 1 (flat facets) and converges at least like h^3 (h^4 measured)."""
    from scipy.integrate import dblquad
    from skfem import ElementTetP1, InteriorFacetBasis

    c = np.pi * A_S / L
    exact = dblquad(lambda z, x: np.sqrt(1 + c**2 * (np.cos(np.pi * x / L)
                                                     * np.cos(np.pi * z / L)) ** 2
                                         + c**2 * (np.sin(np.pi * x / L)
                                                   * np.sin(np.pi * z / L)) ** 2),
                    0, L, 0, L, epsabs=0, epsrel=1e-13)[0]
    err = {}
    for order in (1, 2):
        for n in (2, 4):
            m = bend_interfaces_3d(stacked_boxes(n=n), Y3, [surface], order=order)
            fb = InteriorFacetBasis(m, ElementTetP1(), facets=m.boundaries["S"], intorder=6)
            err[order, n] = abs(fb.dx.sum() - exact) / exact
    assert err[2, 4] < 1e-2 * err[1, 4], err
    assert _fit((2, 4), [err[2, 2], err[2, 4]]) >= 3.0, err


def test_surface_leaving_its_strip_is_refused():
    """A surface that is not strictly inside its strip (or not finite) is refused by the
    mesh; a level set that does not change sign between the planes below and above its
    interface is refused by ``mms_problem`` (through the bisection of
    :func:`interface_curves`), before anything is solved."""
    import sympy as sp

    from mms.derive import X, Y, Z
    from skporo.studies.mms_problem import interface_curves, mms_problem

    flat = stacked_boxes(n=2)
    for f in (lambda X, Z: 2.5 * L + 0 * X,                       # above the top
              lambda X, Z: -0.5 * L + 0 * X,                      # below the bottom
              lambda X, Z: L + 1.2 * L * np.sin(np.pi * X / L) * np.cos(np.pi * Z / L),
              lambda X, Z: np.where(X > 0.5 * L, np.nan, L)):
        with pytest.raises(ValueError, match="leaves the strip"):
            bend_interfaces_3d(flat, Y3, [f], order=2)
    with pytest.raises(ValueError, match="0 surfaces for 1 interfaces"):
        bend_interfaces_3d(flat, Y3, [], order=2)
    with pytest.raises(ValueError, match="order"):
        bend_interfaces_3d(flat, Y3, [surface], order=3)
    with pytest.raises(ValueError, match="tetrahedral"):
        from skporo.fem.geometry import stacked_rectangles
        bend_interfaces_3d(stacked_rectangles(n=2), Y3, [surface])
    # a three-layer stack: the upper surface may not dip into the lower one's strip
    three = stacked_boxes(y=(0.0, L, 2 * L, 3 * L), n=2, names=("A", "B", "C"))
    with pytest.raises(ValueError, match="interface 1 leaves the strip"):
        bend_interfaces_3d(three, (0.0, L, 2 * L, 3 * L),
                           [surface, lambda X, Z: 0.9 * L + 0 * X])
    with pytest.raises(ValueError, match="interfaces 0 and 1 cross"):
        bend_interfaces_3d(three, (0.0, L, 2 * L, 3 * L),
                           [surface, lambda X, Z: 1.05 * L + 0 * X])

    case = SimpleNamespace(
        name="too-wavy", dim=3,
        spec=SimpleNamespace(geometry={"x": [0.0, L], "y": list(Y3), "z": [0.0, L],
                                       "subdomains": ["A", "B"]}),
        interfaces={"S": SimpleNamespace(
            level_set=Y - L - 1.2 * L * sp.sin(sp.pi * X / L) * sp.cos(sp.pi * Z / L))})
    curves, planar = interface_curves(case)
    assert not planar
    with pytest.raises(ValueError, match="does not change sign"):
        curves[0](np.array([0.5 * L]), np.array([0.0]))
    with pytest.raises(ValueError, match="does not change sign"):
        mms_problem(case, 2)


def test_interface_surfaces_of_the_case_are_found_by_bisection(wavy):
    """``interface_curves`` of the 3D case: ``Y = f(X, Z)`` from the level set, to round-off."""
    from skporo.studies.mms_problem import interface_curves

    (f,), planar = interface_curves(wavy)
    assert not planar
    rng = np.random.default_rng(3)
    X, Z = rng.uniform(0, L, (2, 200))
    assert np.abs(f(X, Z) - surface(X, Z)).max() < 1e-17


def test_interface_sources_against_the_independent_model(wavy):
    """The case's interface sources on the curved surface (normal from the gradient of
    the level set, Nanson's formula) against the independent finite-difference model of
    ``tests/test_mms_3d.py`` (its own kinematics, stresses and normal), at 20 random
    points of the surface and times in [0.05, 0.25] s: within its tolerance (1e-8 of the
    largest term of each condition); the current normal ``m`` agrees too."""
    from test_mms_3d import STEPS, TOL, Model, compare

    t_range, hX, ht = STEPS["cubes"]
    model = Model(wavy, hX * L, ht)
    rng = np.random.default_rng(23)
    X, Z = rng.uniform(0, L, (2, 20))
    pts = (X, surface(X, Z), Z, rng.uniform(*t_range, 20))
    terms, m = model.interface("S", *pts)
    np.testing.assert_allclose(wavy.exact("m", *pts, "S"), m, rtol=0, atol=1e-9)
    assert np.abs(m[0]).max() > 0.1               # the surface is genuinely tilted
    for key, tt in terms.items():
        err, _ = compare(wavy.source(key, *pts, "S"), tt)
        assert err < TOL, (key, err)


# -- the discretization on MeshTet2 -------------------------------------------------------

def test_interface_sides_share_quadrature_points_and_normals_converge():
    """On the isoparametric mesh, each side of every interface facet is evaluated at the
    physical quadrature points of the domain: a field linear in the physical coordinates
    (in the isoparametric P2 space) has the same value and gradient from both sides,
    equal to the exact ones to round-off. The facet normal (of the quadratic map, used in
    Nanson's formula) points from A into B and converges to the surface's like h^2; the
    interface measure is positive."""
    from skporo.fem.discretization import Discretization

    a, b = 0.3, np.array([2.0, -1.5, 0.7])
    err = []
    for n in (2, 4):
        m = bend_interfaces_3d(stacked_boxes(n=n), Y3, [surface], order=2)
        disc = Discretization(m, {"S": ("A", "B")})
        lay = disc.layout
        x = np.zeros(lay.size)
        g, locs, comps = disc.doflocs(lay.DISPLACEMENT)
        x[g] = a + b @ locs + comps                  # component c: a + b.x + c
        doms = [d for d in disc.domains if d.kind == "interface"]
        assert len(doms) >= 1
        worst = 0.0
        for dom in doms:
            P = dom.x
            exact = a + np.einsum("i,ieq->eq", b, P)
            for role in ("u-", "u+"):
                val, grad = dom.traces[role].evaluate(x)
                for c in range(3):
                    assert np.abs(val[c] - exact - c).max() < 1e-13, role
                # reference (= physical here: the mesh is the reference) gradient
                assert np.allclose(grad[:, :, ...], b[None, :, None, None], atol=1e-10)
            ms = dom.data["m_s"]
            assert np.all(ms[1] > 0.9)
            assert np.all(dom.dx > 0)
            worst = max(worst, np.abs(ms - surface_normal(P[0], P[2])).max())
        err.append(worst)
    assert _fit((2, 4), err) >= 1.8, err


# -- convergence --------------------------------------------------------------------------

@pytest.fixture(scope="module")
def wavy():
    import mms
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return mms.load("cjg-wavy-cubes")


LEVELS = (2, 4)


@pytest.fixture(scope="module")
def runs(wavy):
    from skfem import MeshTet2

    from skporo.solver import Solver, SolverOptions
    from skporo.studies.mms_problem import mms_problem

    errs, dofs = [], []
    for n in LEVELS:
        s = Solver(mms_problem(wavy, n))
        assert isinstance(s.problem.mesh, MeshTet2)
        errs.append(s.run(SolverOptions(dt=1e-3, t_end=3e-3)).errors(wavy))
        dofs.append(s.layout.size)
    return errs, dofs


#: Optimal rates of P2/P2/P1/P1 (field, norm) -> h^k.
OPTIMAL = {("u_s", "L2"): 3, ("u_s", "H1"): 2, ("p_A", "L2"): 2, ("p_B", "L2"): 2,
           ("p_A", "H1"): 1, ("p_B", "H1"): 1, ("iota_S", "L2"): 2}

#: Rates of ``cjg-two-cubes`` (the planar interface) from n = 2 to 4, 3 steps of 1e-3 s:
#: the pair is pre-asymptotic on that case too (README, 3D).
PLANAR_2_4 = {("u_s", "L2"): 2.00, ("u_s", "H1"): 1.29, ("p_A", "L2"): 1.70,
              ("p_B", "L2"): 2.52, ("p_A", "H1"): 0.34, ("p_B", "H1"): 0.73,
              ("iota_S", "L2"): 2.90}

#: Relative errors of ``cjg-two-cubes`` at n = 4 (3 steps of 1e-3 s).
PLANAR_4 = {("u_s", "L2"): 7.285e-02, ("u_s", "H1"): 3.043e-01, ("p_A", "L2"): 1.515e-01,
            ("p_B", "L2"): 1.750e-01, ("p_A", "H1"): 7.525e-01, ("p_B", "H1"): 7.909e-01,
            ("iota_S", "L2"): 4.799e-01}


@pytest.mark.parametrize("field,norm", list(OPTIMAL))
def test_curved_3d_convergence(runs, field, norm):
    """cjg-wavy-cubes at n = 2, 4 on MeshTet2 (3 steps of 1e-3 s). The pair n = 2 -> 4 is
    pre-asymptotic, as on the planar cjg-two-cubes (which needs n = 4 -> 8 for the optimal
    rates, ``tests/test_3d.py``), so the optimal rates are not asserted here. Measured
    2 -> 4 rates (planar case in brackets): u_s L2 2.09 (2.00), H1 1.34 (1.29); p_A L2
    1.74 (1.70), H1 0.37 (0.34); p_B L2 2.46 (2.52), H1 0.77 (0.73); iota L2 2.89 (2.90).
    At n = 4 -> 8 (:func:`test_curved_3d_optimal_rates`, slow; 3 steps) they are optimal:
    u_s 3.42 / 2.27, p_A 2.16 / 0.97, p_B 2.32 / 1.03, iota 2.98 (L2 / H1).

    Asserted: the error falls, the 2 -> 4 rate is the planar case's within 0.3, and the
    error at n = 4 is within a factor 1.25 of the planar case's. This catches a wrong
    normal in the interface sources: with the sources of the planar case (normal (0, 1,
    0)) on the wavy mesh, the rates drop to iota 2.26 and p_B L2 2.13. It does not
    separate the isoparametric from the straight-sided geometry (``geometry_order = 1``
    gives the same rates to 0.04 at these levels: the geometric error, O(h^2) for the
    normal, is far below the discretization error); the geometry itself is tested above."""
    errs, _ = runs
    e = [lv[field][norm] for lv in errs]
    assert np.all(np.isfinite(e)) and e[-1] < e[0]
    rate = _fit(LEVELS, e)
    assert rate >= PLANAR_2_4[(field, norm)] - 0.3, (field, norm, e, rate)
    assert e[-1] <= 1.25 * PLANAR_4[(field, norm)], (field, norm, e)


@pytest.mark.slow
def test_curved_3d_optimal_rates(wavy):
    """The optimal rates within 0.3, fitted on n = 4, 8 (3 steps of 1e-3 s; about 2 min
    of CPU: run with ``-m slow``)."""
    from skporo.solver import Solver, SolverOptions
    from skporo.studies.mms_problem import mms_problem

    errs = [Solver(mms_problem(wavy, n)).run(SolverOptions(dt=1e-3, t_end=3e-3)).errors(wavy)
            for n in (4, 8)]
    for (field, norm), k in OPTIMAL.items():
        e = [lv[field][norm] for lv in errs]
        rate = _fit((4, 8), e)
        assert rate >= k - 0.3, (field, norm, e, rate)


def test_curved_3d_dofs(runs):
    """The same layout as the planar case (bending moves nodes, adds none)."""
    _, dofs = runs
    assert dofs == [1488, 8780]
