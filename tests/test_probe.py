"""Fields at points and along lines (issue #14, part 2): ``skporo.post.probe``."""

from __future__ import annotations

import numpy as np
import pytest

from skporo.post.probe import evaluate, interface_crossings, line


@pytest.fixture(scope="module")
def run(paper_case):
    """The paper's case (interface Y = 0.01 between A below and B above), n = 4, two
    stored steps."""
    from skporo.solver import Solver, SolverOptions
    from skporo.studies.verification import problem

    solver = Solver(problem(paper_case, 4))
    res = solver.run(SolverOptions(dt=1e-3, t_end=2e-3, output_times=(1e-3,), progress=False))
    return solver, res


def _values_at_dofs(vals, comp):
    return vals[comp, np.arange(comp.size)] if vals.ndim == 2 else vals


def test_evaluate_at_the_nodes_equals_the_dofs(run):
    """At every dof location of every block (mid-side nodes, interface nodes, corners),
    ``evaluate`` of its field gives the dof of the stored state at the requested time, to
    1e-14 relative; a generic name with ``subdomain=`` picks that side."""
    solver, res = run
    L, disc = solver.layout, solver.disc
    for i, t in enumerate(res.times):
        x = res.states[i]
        for block in L.fields:
            g, locs, comp = disc.doflocs(block)
            for name in (L.label(block), block):
                got = _values_at_dofs(evaluate(res, name, locs, t=t), comp)
                assert np.abs(got - x[g]).max() <= 1e-14 * np.abs(x[g]).max(), (t, name)
        for k in disc.subdomains:
            g, locs, comp = disc.doflocs(L.pressure(k))
            got = evaluate(res, "p", locs, t=t, subdomain=k)
            assert np.abs(got - x[g]).max() <= 1e-14 * np.abs(x[g]).max(), (t, k)


def test_evaluate_agrees_with_scikit_fem_probes(run):
    """Inside the elements (random points) the values are those of scikit-fem's
    ``Basis.probes`` on the full-mesh displacement basis and on the P1 basis."""
    from skfem import Basis, ElementTriP1

    solver, res = run
    L, disc = solver.layout, solver.disc
    x = res.states[-1]
    rng = np.random.default_rng(2)
    P = np.array([rng.uniform(0, 1e-2, 40), rng.uniform(1e-2 + 1e-4, 2e-2, 40)])   # in B
    want = disc.u_basis.probes(P) @ x[L.slice("u")]   # rows: component-major
    got = evaluate(res, "u_s", P)
    assert np.abs(got.ravel() - want).max() <= 1e-14 * np.abs(want).max()
    f = L.fields["p:B"]
    full = np.zeros(f.compact.size)
    full[f.compact >= 0] = x[L.slice("p:B")][f.compact[f.compact >= 0]]
    want = Basis(disc.mesh, ElementTriP1()).probes(P) @ full
    assert np.abs(evaluate(res, "p", P) - want).max() <= 1e-14 * np.abs(want).max()


def test_line_across_the_interface_jumps_in_p_and_v_f_only(run):
    """A vertical line through the interface Y = 0.01: the crossing is in ``s`` twice,
    with the A-side then the B-side value. ``p`` and ``v_f`` jump there (by the
    difference of the two subdomains' fields at the point, and each copy equals the
    limit from its side); ``u_s`` is continuous (both copies equal)."""
    solver, res = run
    p0, p1 = (3e-3, 2e-3), (3e-3, 1.8e-2)   # the interface is at s = 8e-3, a grid point
    jumps = {}
    for f in ("p", "v_f", "u_s", "v_flt"):
        s, v = line(res, f, p0, p1, 9)
        v = np.atleast_2d(v)
        (j,) = np.nonzero(np.diff(s) == 0)[0]
        assert s.size == 10 and abs(s[j] - 8e-3) < 1e-15 and np.all(np.diff(s) >= 0)
        pc = np.array([3e-3, 1e-2])
        for side, k, dy in ((0, "A", -1e-10), (1, "B", 1e-10)):
            own = np.atleast_1d(evaluate(res, f"{f}_{k}", pc))
            assert np.allclose(v[:, j + side], own, rtol=0, atol=1e-14 * np.abs(v).max())
            limit = np.atleast_1d(evaluate(res, f, pc + [0.0, dy]))
            assert np.allclose(v[:, j + side], limit, rtol=0, atol=1e-6 * np.abs(v).max())
        jumps[f] = np.abs(v[:, j + 1] - v[:, j]).max() / np.abs(v).max()
    assert jumps["p"] > 0.05 and jumps["v_f"] > 0.05 and jumps["v_flt"] > 0.05, jumps
    assert jumps["u_s"] == 0.0


def test_line_without_crossings_and_along_the_interface(run):
    """``crossings=False``: the n uniform points only. A line along the interface has no
    crossing; ``iota`` along it is the P1 multiplier (its dofs at the nodes)."""
    solver, res = run
    L = solver.layout
    s, v = line(res, "p", (3e-3, 2e-3), (3e-3, 1.8e-2), 9, crossings=False)
    assert np.allclose(s, np.linspace(0, 1.6e-2, 9), rtol=0, atol=1e-18) and v.shape == (9,)
    s, v = line(res, "iota", (0.0, 1e-2), (1e-2, 1e-2), 5)
    g, locs, _ = solver.disc.doflocs(L.multiplier("S"))
    order = np.argsort(locs[0])
    assert np.allclose(s, locs[0, order], rtol=0, atol=1e-18)
    assert np.abs(v - res.states[-1][g[order]]).max() <= 1e-14 * np.abs(v).max()
    assert interface_crossings(solver.disc, np.array([0.0, 1e-2]), np.array([1e-2, 1e-2])).size \
        == 0


def test_points_outside_and_bad_names(run):
    """Outside the mesh: NaN, or with ``outside="raise"`` an error naming the point;
    ``p_A`` in B and ``iota`` off the interface: NaN; a stored time is required; unknown
    names and mismatched sides are errors naming them."""
    _, res = run
    pts = np.array([[5e-3, 2e-2 + 1e-3, 5e-3], [5e-3, 5e-3, 1.5e-2]])
    v = evaluate(res, "p", pts)
    assert np.isfinite(v[[0, 2]]).all() and np.isnan(v[1])
    assert np.isnan(evaluate(res, "u_s", pts)[:, 1]).all()
    with pytest.raises(ValueError, match=r"1 point\(s\) outside the mesh: \(0.021, 0.005\)"):
        evaluate(res, "p", pts, outside="raise")
    assert np.isnan(evaluate(res, "p_A", pts[:, 2]))
    with pytest.raises(ValueError, match="outside subdomain 'A'"):
        evaluate(res, "p_A", pts[:, 2], outside="raise")
    assert np.isnan(evaluate(res, "iota", pts[:, 0]))
    assert np.isfinite(evaluate(res, "iota", [5e-3, 1e-2]))
    assert evaluate(res, "p", pts[:, 0]).shape == () and evaluate(res, "v_f", pts[:, 0]).shape \
        == (2,)
    assert evaluate(res, "p", pts[:, 0]) == evaluate(res, "p", pts[:, 0], t=res.times[-1])
    assert evaluate(res, "p", pts[:, 0]) != evaluate(res, "p", pts[:, 0], t=res.times[0])
    for kwargs, words in [
        (dict(field="pressure"), "field 'pressure': unknown; use one of u_s"),
        (dict(field="p_C"), "field 'p_C': unknown"),
        (dict(field="p:C"), "no subdomain 'C'"),
        (dict(field="p_A", subdomain="B"), "restricted to 'A'"),
        (dict(field="iota", subdomain="A"), "subdomain= does not apply"),
        (dict(field="p", t=1.5e-3), "t = 0.0015 s is not a stored time"),
        (dict(field="p", points=[1.0, 2.0, 3.0]), "points: expected shape"),
    ]:
        args = dict(result=res, points=pts) | kwargs
        with pytest.raises(ValueError, match=words):
            evaluate(**args)


def test_curved_elements_nodes_and_crossings():
    """Isoparametric P2 triangles under a sine-shaped interface, random state: at every
    dof location (curved mid-side nodes included) ``evaluate`` gives the dof; a vertical
    line crosses the curved interface where the quadratic facet is (``iota`` is defined
    there), and ``p`` takes each side's value there."""
    from skporo.fem.geometry import bend_interfaces, stacked_rectangles
    from skporo.model.materials import Material
    from skporo.model.problem import InterfaceSpec, Problem
    from skporo.post.results import Result
    from skporo.solver import Solver

    y = (0.0, 1e-2, 2e-2)
    mesh = bend_interfaces(stacked_rectangles(y=y, n=4), y,
                           [lambda X: 1e-2 + 1.5e-3 * np.sin(np.pi * X / 1e-2)], order=2)
    mat = dict(rho_s=1e3, rho_f=1e3, kappa_s=1e-12, mu_Re=1e3, mu_D=1e-3, mu_B_bar=1e-3,
               mu_f_bar=1e-3)
    solver = Solver(Problem(mesh, {"A": Material(phi_Rs=0.3, **mat),
                                   "B": Material(phi_Rs=0.6, **mat)},
                            {"S": InterfaceSpec("A", "B", 0.0)}))
    L, disc = solver.layout, solver.disc
    res = Result(solver)
    res.add(1.0, np.random.default_rng(5).standard_normal(L.size))
    x = res.states[0]
    for block in L.fields:
        g, locs, comp = disc.doflocs(block)
        got = _values_at_dofs(evaluate(res, L.label(block), locs), comp)
        assert np.abs(got - x[g]).max() <= 1e-13 * np.abs(x[g]).max(), block
    a, b = np.array([3.3e-3, 1e-3]), np.array([3.3e-3, 1.9e-2])
    (sc,) = interface_crossings(disc, a, b)
    curve = 1e-2 + 1.5e-3 * np.sin(np.pi * 3.3e-3 / 1e-2)
    assert abs(a[1] + sc - curve) < 1e-5   # the P2 interpolant of the curve, h = 2.5e-3
    pc = a + [0.0, sc]
    assert np.isfinite(evaluate(res, "iota", pc)) and np.isnan(evaluate(res, "iota", pc + 1e-6))
    s, v = line(res, "p", a, b, 7)
    (j,) = np.nonzero(np.diff(s) == 0)[0]
    assert s[j] == sc
    assert v[j] == evaluate(res, "p_A", pc) and v[j + 1] == evaluate(res, "p_B", pc)
    assert v[j] != v[j + 1]


class MeshOnly:
    """What :func:`locate` needs of a discretization: ``mesh`` and ``u_basis``."""


def test_locate_finds_a_point_whose_element_has_a_far_centroid():
    """A point near the corner of a large triangle, with twenty small triangles (their
    centroids all nearer than the large one's) just outside: found by the bounding-box
    search after the nearest-centroid candidates fail; a point outside every element is
    not found."""
    from skfem import Basis, ElementTriP2, ElementVector, MeshTri

    from skporo.post.probe import locate

    pts = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]
    tri = [[0, 1, 2]]
    for i in range(20):   # small triangles below the x-axis, around x = 0.9
        x0 = 0.8 + 0.01 * i
        n = len(pts)
        pts += [[x0, -0.02], [x0 + 0.01, -0.02], [x0, -0.01]]
        tri.append([n, n + 1, n + 2])
    mesh = MeshTri(np.array(pts).T, np.array(tri).T)
    disc = MeshOnly()
    disc.mesh, disc.u_basis = mesh, Basis(mesh, ElementVector(ElementTriP2()))
    cells, X = locate(disc, np.array([[0.9, 0.9, 0.805], [0.05, -0.005, -0.015]]))
    assert cells.tolist() == [0, -1, 1]
    assert np.allclose(X[:, 0], [0.9, 0.05]) and np.isnan(X[:, 1]).all()
