"""Meshes: gmsh inclusion geometry, file reader and validation (skporo.fem.geometry)."""

import numpy as np
import pytest
from skfem import Basis, ElementTriP1, ElementTriP2, FacetBasis, Functional, MeshTri

from skporo.fem.geometry import check_mesh, inclusion_mesh, read_mesh, stacked_rectangles

gmsh = pytest.importorskip("gmsh")
meshio = pytest.importorskip("meshio")

L = 1e-2
R = L / 4
ONE = Functional(lambda w: 1.0 + 0.0 * w.x[0])


def _elem(mesh):
    return ElementTriP2() if mesh.t.max() + 1 < mesh.p.shape[1] else ElementTriP1()


def area(mesh, name):
    return ONE.assemble(Basis(mesh, _elem(mesh), elements=mesh.subdomains[name], intorder=4))


def length(mesh, name):
    return ONE.assemble(FacetBasis(mesh, _elem(mesh), facets=mesh.boundaries[name],
                                   intorder=4))


def tag_sizes(mesh):
    return ({k: len(v) for k, v in mesh.subdomains.items()},
            {k: len(v) for k, v in mesh.boundaries.items()})


@pytest.fixture(scope="module")
def meshes():
    return {(order, n): inclusion_mesh(L=L, h=L / n, order=order)
            for order in (1, 2) for n in (16, 32, 64)}


def test_inclusion_tags_and_orientation(meshes):
    for mesh in meshes.values():
        assert set(mesh.subdomains) == {"A", "B"}
        assert set(mesh.boundaries) == {"bottom", "top", "left", "right", "S"}
        assert np.all(mesh.orientation() > 0)
        check_mesh(mesh, require_ccw=True)
    m1, m2 = meshes[1, 16], meshes[2, 16]
    assert type(m1).__name__ == "MeshTri1" and type(m2).__name__ == "MeshTri2"
    assert m1.nelements == m2.nelements and m2.p.shape[1] == m1.nvertices + m1.nfacets


def test_interface_is_exactly_the_A_B_facets(meshes):
    for mesh in meshes.values():
        sub = np.full(mesh.nelements, -1)
        sub[mesh.subdomains["A"]] = 0
        sub[mesh.subdomains["B"]] = 1
        t0, t1 = mesh.f2t
        s0 = sub[t0]
        s1 = np.where(t1 >= 0, sub[np.maximum(t1, 0)], -1)
        ab = np.nonzero(((s0 == 0) & (s1 == 1)) | ((s0 == 1) & (s1 == 0)))[0]
        np.testing.assert_array_equal(np.sort(mesh.boundaries["S"]), ab)
        # and every S vertex (and quadratic mid-node) lies on the circle
        nodes = mesh.facets[:, mesh.boundaries["S"]].ravel()
        r = np.linalg.norm(mesh.p[:, nodes] - L / 2, axis=0)
        np.testing.assert_allclose(r, R, rtol=1e-12)


def test_boundary_tags_on_square_sides(meshes):
    for mesh in meshes.values():
        x = mesh.p[:, mesh.facets]  # (2, 2, nfacets)
        sides = {"bottom": (1, 0.0), "top": (1, L), "left": (0, 0.0), "right": (0, L)}
        for name, (d, val) in sides.items():
            f = mesh.boundaries[name]
            np.testing.assert_allclose(x[d][:, f], val, atol=1e-15)
            assert abs(length(mesh, name) - L) < 1e-12 * L
        union = np.concatenate([mesh.boundaries[k] for k in sides])
        np.testing.assert_array_equal(np.sort(union), np.sort(mesh.boundary_facets()))


def test_linear_circle_is_inscribed_regular_polygon(meshes):
    # gmsh distributes the circle nodes uniformly: B is a regular N-gon
    for n in (16, 32, 64):
        mesh = meshes[1, n]
        N = len(mesh.boundaries["S"])
        assert N >= 2 * np.pi * R / (L / n)
        np.testing.assert_allclose(area(mesh, "B"), N / 2 * R**2 * np.sin(2 * np.pi / N),
                                   rtol=1e-12)
        np.testing.assert_allclose(length(mesh, "S"), 2 * N * R * np.sin(np.pi / N),
                                   rtol=1e-12)
        np.testing.assert_allclose(area(mesh, "A") + area(mesh, "B"), L**2, rtol=1e-12)
        # chord error (sagitta) <= h^2 / (8 R)
        h = L / n
        assert R * (1 - np.cos(np.pi / N)) <= h**2 / (8 * R) * (1 + 1e-12)


@pytest.mark.parametrize("order, rate", [(1, 2.0), (2, 4.0)])
def test_area_and_length_converge(meshes, order, rate):
    ns = (16, 32, 64)
    ea = [abs(area(meshes[order, n], "B") / (np.pi * R**2) - 1) for n in ns]
    el = [abs(length(meshes[order, n], "S") / (2 * np.pi * R) - 1) for n in ns]
    for err in (ea, el):
        assert err[0] > err[1] > err[2]
        observed = np.log2(err[0] / err[2]) / 2
        assert observed > rate - 0.3, (err, observed)
    assert ea[-1] < (1e-3 if order == 1 else 1e-7)
    for n in ns:
        np.testing.assert_allclose(area(meshes[order, n], "A") + area(meshes[order, n], "B"),
                                   L**2, rtol=1e-12)


def test_inclusion_options_and_determinism():
    a = inclusion_mesh(h=L / 16)
    b = inclusion_mesh(h=L / 16)
    np.testing.assert_array_equal(a.p, b.p)
    np.testing.assert_array_equal(a.t, b.t)
    assert tag_sizes(a) == tag_sizes(b)
    # default h = L/16, radius = L/4
    assert tag_sizes(inclusion_mesh()) == tag_sizes(a)
    small = inclusion_mesh(L=2.0, radius=0.3, h=0.25)
    N = len(small.boundaries["S"])
    np.testing.assert_allclose(length(small, "S"), 2 * N * 0.3 * np.sin(np.pi / N), rtol=1e-12)
    np.testing.assert_allclose(area(small, "A") + area(small, "B"), 4.0, rtol=1e-12)
    refined = inclusion_mesh(h=L / 16, h_circle=L / 64)
    assert len(refined.boundaries["S"]) >= 2 * np.pi * R / (L / 64)
    assert len(refined.boundaries["bottom"]) == 16
    check_mesh(refined, require_ccw=True)
    for bad in (dict(radius=L / 2), dict(radius=-1.0), dict(h=0.0), dict(order=3)):
        with pytest.raises(ValueError, match="inclusion_mesh"):
            inclusion_mesh(**bad)
    assert not gmsh.isInitialized()


def test_inclusion_keeps_caller_gmsh_session():
    gmsh.initialize(readConfigFiles=False, interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("caller")
        gmsh.option.setNumber("Mesh.Algorithm", 5)
        mesh = inclusion_mesh(h=L / 8)
        assert gmsh.isInitialized()
        assert gmsh.model.getCurrent() == "caller"
        assert gmsh.option.getNumber("Mesh.Algorithm") == 5
        assert mesh.nelements > 0
    finally:
        gmsh.finalize()


@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("version", [4.1, 2.2])
def test_round_trip_msh(tmp_path, order, version):
    path = tmp_path / f"inclusion_{order}_{version}.msh"
    mesh = inclusion_mesh(h=L / 16, order=order, save=path, msh_version=version)
    assert path.read_text().split("\n")[1].startswith(str(version))
    back = read_mesh(path)
    assert type(back) is type(mesh)
    assert (back.nelements, back.nvertices, back.nfacets) == (mesh.nelements, mesh.nvertices,
                                                              mesh.nfacets)
    assert tag_sizes(back) == tag_sizes(mesh)
    check_mesh(back, require_ccw=True)
    for name in ("A", "B"):
        np.testing.assert_allclose(area(back, name), area(mesh, name), rtol=1e-12)
    np.testing.assert_allclose(length(back, "S"), length(mesh, "S"), rtol=1e-12)


def test_round_trip_through_meshio_writer(tmp_path):
    src = tmp_path / "src.msh"
    mesh = inclusion_mesh(h=L / 16, save=src)
    m = meshio.read(src)
    for fmt in ("gmsh22", "gmsh"):
        out = tmp_path / f"out_{fmt}.msh"
        meshio.write(out, m, file_format=fmt, binary=False)
        back = read_mesh(out)
        assert tag_sizes(back) == tag_sizes(mesh)


def test_read_unnamed_tags_and_clockwise(tmp_path):
    p = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    tri = np.array([[0, 2, 1], [0, 2, 3]])  # first one clockwise
    lines = np.array([[0, 2], [0, 1]])
    m = meshio.Mesh(p, [("triangle", tri), ("line", lines)],
                    cell_data={"gmsh:physical": [np.array([7, 8]), np.array([3, 0])],
                               "gmsh:geometrical": [np.array([1, 2]), np.array([1, 2])]})
    path = tmp_path / "unnamed.msh"
    meshio.write(path, m, file_format="gmsh22", binary=False)
    mesh = read_mesh(path)
    assert {k: len(v) for k, v in mesh.subdomains.items()} == {"tag7": 1, "tag8": 1}
    assert list(mesh.boundaries) == ["tag3"]  # tag 0 = untagged, ignored
    f = mesh.boundaries["tag3"]
    np.testing.assert_array_equal(np.sort(mesh.facets[:, f], axis=0).ravel(), [0, 2])
    assert np.all(mesh.orientation() > 0)
    check_mesh(mesh, require_ccw=True)


def test_read_errors(tmp_path):
    missing = tmp_path / "nope.msh"
    with pytest.raises(FileNotFoundError, match="nope.msh"):
        read_mesh(missing)

    garbage = tmp_path / "garbage.msh"
    garbage.write_text("this is not a mesh\n")
    with pytest.raises(ValueError, match="garbage.msh"):
        read_mesh(garbage)

    p = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    only_lines = tmp_path / "lines.msh"
    meshio.write(only_lines, meshio.Mesh(p, [("line", np.array([[0, 1], [1, 2]]))]),
                 file_format="gmsh22", binary=False)
    with pytest.raises(ValueError, match=r"no triangle cells in .*lines\.msh"):
        read_mesh(only_lines)

    quads = tmp_path / "quads.vtk"
    meshio.write(quads, meshio.Mesh(p, [("quad", np.array([[0, 1, 2, 3]]))]))
    with pytest.raises(ValueError, match=r"no triangle cells in .*quads\.vtk.*quad"):
        read_mesh(quads)

    mixed = tmp_path / "mixed.vtk"
    p5 = np.vstack([p, [[2, 0, 0]]])
    meshio.write(mixed, meshio.Mesh(p5, [("triangle", np.array([[1, 4, 2]])),
                                         ("quad", np.array([[0, 1, 2, 3]]))]))
    with pytest.raises(ValueError, match=r"unsupported cell types \['quad'\] in .*mixed"):
        read_mesh(mixed)

    # tagged line joining two nodes that share no triangle edge
    p5 = np.vstack([p, [[0.5, 0.5, 0]]])
    tri = np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]])
    stray = tmp_path / "stray.msh"
    meshio.write(stray, meshio.Mesh(
        p5, [("triangle", tri), ("line", np.array([[0, 1], [0, 2]]))],
        cell_data={"gmsh:physical": [np.ones(4, int), np.array([2, 2])],
                   "gmsh:geometrical": [np.ones(4, int), np.ones(2, int)]}),
        file_format="gmsh22", binary=False)
    with pytest.raises(ValueError, match=r"stray\.msh.*1 line cell.*'tag2'.*no triangle edge"):
        read_mesh(stray)


def test_stacked_rectangles_passes_check_mesh():
    mesh = stacked_rectangles()
    assert check_mesh(mesh) is mesh
    check_mesh(stacked_rectangles(y=(0, 1e-2, 2e-2, 3e-2), names=("A", "B", "C"), n=4))
    # stacked_rectangles returns counter-clockwise triangles (mesh.oriented())
    check_mesh(mesh, require_ccw=True)
    t = mesh.t.copy()
    t[[1, 2], 0] = t[[2, 1], 0]
    flipped = type(mesh)(mesh.p, t, sort_t=False)
    with pytest.raises(ValueError, match="clockwise"):
        check_mesh(flipped.with_subdomains(mesh.subdomains), require_ccw=True)


def _square(p=None):
    base = MeshTri.init_tensor(np.linspace(0, 1, 4), np.linspace(0, 1, 4))
    mesh = MeshTri(base.p if p is None else p, base.t, sort_t=False).oriented()
    return mesh.with_subdomains({"all": np.arange(mesh.nelements)})


def test_check_mesh_errors():
    mesh = _square()
    check_mesh(mesh, require_ccw=True)
    # folded element: push an interior vertex across its neighbours
    p = mesh.p.copy()
    k = np.argmin(np.linalg.norm(p - np.array([[1 / 3], [1 / 3]]), axis=0))
    p[:, k] = [0.9, 0.9]
    with pytest.raises(ValueError, match="inverted"):
        check_mesh(_square(p))
    # degenerate element: three collinear vertices
    p = mesh.p.copy()
    tri = mesh.t[:, 0]
    p[:, tri[2]] = 0.5 * (p[:, tri[0]] + p[:, tri[1]])
    with pytest.raises(ValueError, match=r"1 degenerate element\(s\).*\[0\]"):
        check_mesh(MeshTri(p, mesh.t, sort_t=False).with_subdomains({"x": np.arange(18)}))
    with pytest.raises(ValueError, match="no subdomains"):
        check_mesh(MeshTri(mesh.p, mesh.t, sort_t=False))
    with pytest.raises(ValueError, match=r"2 element\(s\) belong to no subdomain.*\[0, 1\]"):
        check_mesh(mesh.with_subdomains({"all": np.arange(2, mesh.nelements)}))
    with pytest.raises(ValueError, match=r"belong to two or more subdomains.*\[3\]"):
        check_mesh(mesh.with_subdomains({"extra": np.array([3])}))
    with pytest.raises(ValueError, match="'empty' has zero facets"):
        check_mesh(mesh.with_boundaries({"empty": np.zeros(0, dtype=np.int32)}))
    with pytest.raises(ValueError, match="'far' has facet indices outside"):
        check_mesh(mesh.with_boundaries({"far": np.array([10**6])}))
    # duplicated vertex (non-conforming)
    p = np.hstack([mesh.p, mesh.p[:, :1]])
    t = mesh.t.copy()
    t[t == 0] = p.shape[1] - 1
    t[:, -1] = np.where(t[:, -1] == p.shape[1] - 1, 0, t[:, -1])
    dup = MeshTri(p, t, sort_t=False).with_subdomains({"all": np.arange(mesh.nelements)})
    with pytest.raises(ValueError, match="share coordinates"):
        check_mesh(dup)
