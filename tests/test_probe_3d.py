"""Point probes, line probes and the ParaView series on tetrahedra (3D): the same code path
as in 2D (``skporo.post.probe``, ``skporo.post.series``).

Two stacked boxes (A: 0 < Y < 0.01, B: 0.01 < Y < 0.02, interface S at Y = 0.01), n = 2;
the state is set directly: quadratic P2 fields (``u_s``, ``v_s``, ``v_f``, reproduced
exactly by P2), affine P1 pressures that differ between A and B (they jump at S) and an
affine multiplier, so every evaluated value is known in closed form.
"""

from __future__ import annotations

import meshio
import numpy as np
import pytest

from skporo.post.probe import evaluate, interface_crossings, line
from skporo.post.series import write_series

Y1 = 1e-2   # the interface plane
PHI_RS = {"A": 0.4, "B": 0.8}


def u_field(X, Y, Z):
    """Quadratic solid displacement [m] (coordinates in m, coefficients 1/m)."""
    return np.array([X * X + Y * Z, X * Y - Z * Z, X * Z + Y * Y])


def grad_u(X, Y, Z):
    """``Grad u_field``, ``(3, 3, n)``."""
    one = np.ones_like(X)
    return np.array([[2 * X, Z, Y], [Y, X, -2 * Z], [Z, 2 * Y, X]]) * one


def vs_field(X, Y, Z):
    return np.array([3 * X * Y - Z, Y * Y + X, 2 * Z * X - Y]) * 1e-2


def vf_field(k, X, Y, Z):
    c = 1.0 if k == "A" else -2.0
    return c * np.array([X * Z + Y, Y * Z - X * X, Z * Z + 0.5 * X]) * 1e-2


def p_field(k, X, Y, Z):
    """Affine pore pressures [Pa], different on the two sides of S."""
    return 1e3 + 2e5 * X - 3e5 * Y + 1e5 * Z if k == "A" else -5e2 + 1e5 * X + 4e5 * Z


def iota_field(X, Y, Z):
    return 7e2 - 3e4 * X + 5e4 * Z + 0.0 * Y


def J_field(X, Y, Z, scale=1.0):
    F = np.eye(3)[:, :, None] + scale * grad_u(X, Y, Z)
    return np.linalg.det(np.moveaxis(F, -1, 0))


def exact(key, k, X, Y, Z, scale=1.0):
    """The field ``key`` of subdomain (interface) ``k`` at points, of the state whose
    primary fields are ``scale`` times those above."""
    primary = {"u_s": u_field, "v_s": vs_field, "iota": iota_field,
               "v_f": lambda *P: vf_field(k, *P), "p": lambda *P: p_field(k, *P)}
    if key in primary:
        return scale * primary[key](X, Y, Z)
    J = J_field(X, Y, Z, scale)
    if key == "J":
        return J
    phi_f = 1.0 - PHI_RS[k] / J
    if key == "phi_f":
        return phi_f
    assert key == "v_flt"
    return phi_f * scale * (vf_field(k, X, Y, Z) - vs_field(X, Y, Z))


def _set(solver, block, fn):
    """A state vector's block ``block`` set to the nodal values of ``fn(X, Y, Z)``."""
    x = np.zeros(solver.layout.size)
    g, locs, comp = solver.disc.doflocs(block)
    val = np.atleast_2d(fn(*locs))
    x[g] = val[comp, np.arange(comp.size)] if val.shape[0] > 1 else val[0]
    return x


@pytest.fixture(scope="module")
def res():
    """Two stored states (t = 1 s, 2 s; the second twice the first) of the fields above."""
    from skporo.fem.geometry import stacked_boxes
    from skporo.model.materials import Material
    from skporo.model.problem import InterfaceSpec, Problem
    from skporo.post.results import Result
    from skporo.solver import Solver

    mats = {k: Material(phi_Rs=PHI_RS[k], kappa_s=1e-10, mu_Re=1e3) for k in PHI_RS}
    solver = Solver(Problem(stacked_boxes(n=2), mats, {"S": InterfaceSpec("A", "B", 1e3)}))
    L = solver.layout
    x = _set(solver, L.DISPLACEMENT, u_field) + _set(solver, L.multiplier("S"), iota_field)
    for k in ("A", "B"):
        x += _set(solver, L.velocity(k), lambda X, Y, Z, k=k: vf_field(k, X, Y, Z))
        x += _set(solver, L.pressure(k), lambda X, Y, Z, k=k: p_field(k, X, Y, Z))
    vs = _set(solver, L.DISPLACEMENT, vs_field)
    r = Result(solver)
    r.add(1.0, 0.5 * x, 0.5 * vs)
    r.add(2.0, x, vs)
    return r


def _random_points(rng, n, ylo, yhi):
    return np.array([rng.uniform(0, 1e-2, n), rng.uniform(ylo, yhi, n), rng.uniform(0, 1e-2, n)])


def _close(got, want, rtol=1e-12):
    return np.abs(got - want).max() <= rtol * np.abs(want).max()


def test_evaluate_reproduces_the_p2_and_p1_fields_at_random_points(res):
    """At random points of A and B every quantity equals its closed form to 1e-12
    (vectors with three components; ``J``, ``phi_f``, ``v_flt`` through ``Grad u_s``);
    ``_<subdomain>`` restricts to that side (NaN on the other), ``subdomain=`` too; the
    first stored time holds half the fields."""
    rng = np.random.default_rng(3)
    for k, (lo, hi) in {"A": (0.0, Y1), "B": (Y1, 2e-2)}.items():
        P = _random_points(rng, 30, lo + 1e-5, hi - 1e-5)
        other = "B" if k == "A" else "A"
        for q in ("u_s", "v_s", "v_f", "p", "J", "phi_f", "v_flt"):
            want = exact(q, k, *P)
            got = evaluate(res, q, P)
            assert got.shape == want.shape, q
            assert _close(got, want), (q, k)
            assert _close(evaluate(res, f"{q}_{k}", P), want), (q, k)
            assert np.isnan(evaluate(res, f"{q}_{other}", P)).all(), (q, k)
        assert _close(evaluate(res, "u_s", P, t=1.0), 0.5 * u_field(*P))
        assert _close(evaluate(res, "p", P, subdomain=k), p_field(k, *P))
        assert _close(evaluate(res, "v:" + k, P), vf_field(k, *P))
    single = evaluate(res, "u_s", [1e-3, 2e-3, 3e-3])
    assert single.shape == (3,) and _close(single, u_field(1e-3, 2e-3, 3e-3))


def test_points_outside_and_wrong_shapes(res):
    """Outside the boxes: NaN, ``outside="raise"`` names the point with three
    coordinates; points with two coordinates are refused naming the shape (3, n)."""
    P = np.array([[5e-3, 5e-3, 5e-3], [5e-3, 1.5e-2, 5e-3], [5e-3, 2.5e-2, 5e-3]]).T
    v = evaluate(res, "p", P)
    assert np.isfinite(v[[0, 1]]).all() and np.isnan(v[2])
    assert np.isnan(evaluate(res, "v_f", P)[:, 2]).all()
    with pytest.raises(ValueError, match=r"1 point\(s\) outside the mesh: \(0.005, 0.025, 0.005\)"):
        evaluate(res, "p", P, outside="raise")
    with pytest.raises(ValueError, match="outside subdomain 'A'"):
        evaluate(res, "p_A", P[:, 1], outside="raise")
    for bad in ([1e-3, 2e-3], np.zeros((2, 4))):
        with pytest.raises(ValueError, match=r"expected shape \(3, n\) or \(3,\)"):
            evaluate(res, "u_s", bad)
    with pytest.raises(ValueError, match=r"expected shape \(3, n\)"):
        line(res, "p", (0.0, 0.0), (1e-2, 1e-2))


def test_iota_on_the_interface_triangles(res):
    """``iota`` at random points of S (inside triangles, on their edges and at the mesh
    vertices) is the affine multiplier; off S it is NaN (or an error naming S)."""
    rng = np.random.default_rng(4)
    XZ = rng.uniform(0, 1e-2, (2, 40))
    XZ[:, :5] = [[2.5e-3, 5e-3, 0.0, 1e-2, 5e-3], [5e-3, 5e-3, 1e-2, 2.5e-3, 1.7e-3]]
    P = np.array([XZ[0], np.full(XZ.shape[1], Y1), XZ[1]])
    assert _close(evaluate(res, "iota", P), iota_field(*P))
    assert _close(evaluate(res, "iota_S", P, t=1.0), 0.5 * iota_field(*P))
    off = P[:, :3] + np.array([[0.0], [1e-4], [0.0]])
    assert np.isnan(evaluate(res, "iota", off)).all()
    with pytest.raises(ValueError, match="on no interface 'S'"):
        evaluate(res, "iota_S", off, outside="raise")


def test_iota_where_the_element_found_first_touches_the_interface_at_an_edge(
        res, monkeypatch):
    """A point on an edge of S located first in a tetrahedron that meets S only along
    that edge (no facet on S) is located again among the elements with a facet on S:
    ``iota`` is still the multiplier there."""
    from skporo.post import probe

    disc = res.space.disc
    mesh = disc.mesh
    f = mesh.boundaries["S"]
    away = np.setdiff1d(np.arange(mesh.nelements), mesh.f2t[:, f])
    V = mesh.p[:, mesh.facets[:, f]]
    P = np.hstack([0.5 * (V[:, i] + V[:, j]) for i, j in ((0, 1), (1, 2), (0, 2))])
    P = P[:, probe.locate(disc, P, away)[0] >= 0]
    assert P.shape[1] > 0
    real = probe.locate

    def away_first(disc, points, elements=None, tol=probe.TOL):
        return real(disc, points, away if elements is None else elements, tol)

    monkeypatch.setattr(probe, "locate", away_first)
    assert _close(evaluate(res, "iota", P), iota_field(*P))


def test_line_across_the_interface_inserts_both_sides(res):
    """A segment through S: the crossing is in ``s`` twice, first with A's then B's
    value of ``p`` (which jumps) and ``v_f``; ``u_s`` has one value there. Elsewhere
    the values are the fields. An oblique segment crossing S at a mesh vertex has one
    crossing; one in the plane of S has none, and ``iota`` along it is the multiplier."""
    a, b = np.array([3e-3, 2e-3, 4e-3]), np.array([3e-3, 1.8e-2, 4e-3])
    pc = np.array([3e-3, Y1, 4e-3])
    for q in ("p", "v_f", "u_s"):
        s, v = line(res, q, a, b, 9)
        v = np.atleast_2d(v)
        (j,) = np.nonzero(np.diff(s) == 0)[0]
        assert s.size == 10 and abs(s[j] - 8e-3) < 1e-15 and np.all(np.diff(s) >= 0)
        A, B = (np.atleast_2d(exact(q, k, *pc[:, None])) for k in ("A", "B"))
        assert _close(v[:, j], A[:, 0]) and _close(v[:, j + 1], B[:, 0]), q
        pts = a[:, None] + (b - a)[:, None] / np.linalg.norm(b - a) * s
        rest = np.r_[0:j, j + 2:s.size]
        side = np.where(pts[1, rest] < Y1, "A", "B")
        for k in ("A", "B"):
            sel = rest[side == k]
            assert _close(v[:, sel], np.atleast_2d(exact(q, k, *pts[:, sel]))), (q, k)
    s, v = line(res, "p", a, b, 9)
    assert abs(v[4] - v[5]) > 1e2   # the pressures differ by ~1e3 Pa at pc
    s, v = line(res, "u_s", a, b, 9)   # continuous: the same value from two elements
    assert _close(v[:, 4], v[:, 5], 1e-14)

    a2, b2 = np.array([1e-3, 2e-3, 2e-3]), np.array([9e-3, 1.8e-2, 8e-3])   # S at (5, 10, 5) mm
    (sc,) = interface_crossings(res.space.disc, a2, b2)
    assert abs(sc - 0.5 * np.linalg.norm(b2 - a2)) < 1e-15
    s, v = line(res, "p", a2, b2, 6)
    (j,) = np.nonzero(np.diff(s) == 0)[0]
    pc2 = np.array([[5e-3], [Y1], [5e-3]])
    assert s[j] == sc and _close(v[j], p_field("A", *pc2)[0]) \
        and _close(v[j + 1], p_field("B", *pc2)[0])

    a3, b3 = np.array([0.0, Y1, 1e-3]), np.array([1e-2, Y1, 9e-3])
    assert interface_crossings(res.space.disc, a3, b3).size == 0
    s, v = line(res, "iota", a3, b3, 7)
    pts = a3[:, None] + (b3 - a3)[:, None] / np.linalg.norm(b3 - a3) * s
    assert s.size == 7 and _close(v, iota_field(*pts))
    assert s.size == line(res, "p", a3, b3, 7)[0].size


def _check_quadratic_cells(points, conn, edges):
    """Every mid-edge node of the cells is the midpoint of its vertex pair (VTK order)."""
    for m, (i, j) in enumerate(edges, start=conn.shape[1] - len(edges)):
        mid = 0.5 * (points[conn[:, i]] + points[conn[:, j]])
        assert np.abs(points[conn[:, m]] - mid).max() < 1e-15


def test_write_series_in_3d(res, tmp_path):
    """tetra10 volume cells (48 per subdomain) and triangle6 interface cells (8) in VTK's
    node order; read back with meshio, every point holds the fields at that point (u_s,
    v_f, p per subdomain, J, v_flt, iota); with an exact case of the same fields the
    errors vanish; a 2D case is refused."""
    import json

    class Case3D:
        name, dim = "set-fields", 3

        def exact(self, key, X, Y, Z, t, where):
            return exact(key, where, X, Y, Z, 0.5 if t == 1.0 else 1.0)

    pvd = write_series(res, tmp_path / "s3", exact=Case3D())
    meta = json.loads((tmp_path / "s3" / "s3.json").read_text())
    assert meta["times"] == [1.0, 2.0] and pvd.exists()
    assert meta["fields"]["u_s"]["components"] == 3
    m = meshio.read(tmp_path / "s3" / meta["frames"][-1]["volume"])   # blocks merged
    assert {c.type for c in m.cells} == {"tetra10"}
    sub = np.concatenate(m.cell_data["subdomain"])
    conn = np.vstack([c.data for c in m.cells])
    assert np.bincount(sub).tolist() == [48, 48]
    # per box of 2 x 2 x 2 cubes (6 tetrahedra each): 27 vertices, 98 edges (54 along the
    # axes, 36 face and 8 cube diagonals); the nodes on S are in both boxes
    assert m.points.shape[0] == 2 * (27 + 98)
    edges = ((0, 1), (1, 2), (2, 0), (0, 3), (1, 3), (2, 3))
    _check_quadratic_cells(m.points, conn, edges)
    for k, i in meta["subdomains"].items():
        idx = np.unique(conn[sub == i])
        X = m.points[idx].T
        assert X[1].min() >= (0.0 if k == "A" else Y1) - 1e-15
        for q in ("u_s", "v_s", "v_f", "p", "J", "phi_f", "v_flt"):
            want = np.atleast_2d(exact(q, k, *X)).T.squeeze()
            assert m.point_data[q][idx].shape == want.shape, q
            assert _close(m.point_data[q][idx], want), (q, k)
            assert np.abs(m.point_data[q + "_error"][idx]).max() <= 1e-12 * np.abs(want).max()
    mi = meshio.read(tmp_path / "s3" / meta["frames"][0]["interface"])
    assert [c.type for c in mi.cells] == ["triangle6"] and len(mi.cells[0].data) == 8
    _check_quadratic_cells(mi.points, mi.cells[0].data, edges[:3])
    assert np.abs(mi.points[:, 1] - Y1).max() < 1e-15
    assert _close(mi.point_data["iota"], 0.5 * iota_field(*mi.points.T))
    assert np.abs(mi.point_data["iota_error"]).max() <= 1e-12 * np.abs(mi.point_data["iota"]).max()

    class Case2D:
        name, dim = "flat", 2

        def exact(self, key, X, Y, t, where):
            return 0.0

    with pytest.raises(ValueError, match="is 2D, the mesh 3D"):
        write_series(res, tmp_path / "s2", exact=Case2D())
    assert not (tmp_path / "s2").exists()
