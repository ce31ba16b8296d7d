"""ParaView time series (issue #14, part 2): PVD + VTU with P2 data on quadratic cells,
read back with meshio."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import meshio
import numpy as np
import pytest
from scipy.spatial import cKDTree

from skporo.post import series
from skporo.post.series import write_series

ALL = ["u_s", "v_s", "v_f", "p", "J", "phi_f", "v_flt"]


@pytest.fixture(scope="module")
def run(paper_case):
    """The paper's case, n = 4, three stored steps."""
    from skporo.solver import Solver, SolverOptions
    from skporo.studies.verification import problem

    solver = Solver(problem(paper_case, 4))
    res = solver.run(SolverOptions(dt=1e-3, t_end=3e-3, output_times=(1e-3, 2e-3),
                                   progress=False))
    return solver, res


@pytest.fixture(scope="module")
def written(run, paper_case, tmp_path_factory):
    solver, res = run
    pvd = write_series(res, tmp_path_factory.mktemp("series") / "paper", exact=paper_case)
    return pvd


def curved_solver():
    """Two subdomains under a sine-shaped interface on isoparametric P2 triangles."""
    from skporo.fem.geometry import bend_interfaces, stacked_rectangles
    from skporo.model.materials import Material
    from skporo.model.problem import InterfaceSpec, Problem
    from skporo.solver import Solver

    y = (0.0, 1e-2, 2e-2)
    mesh = bend_interfaces(stacked_rectangles(y=y, n=4), y,
                           [lambda X: 1e-2 + 1.5e-3 * np.sin(np.pi * X / 1e-2)], order=2)
    mat = dict(rho_s=1e3, rho_f=1e3, kappa_s=1e-12, mu_Re=1e3, mu_D=1e-3, mu_B_bar=1e-3,
               mu_f_bar=1e-3)
    materials = {"A": Material(phi_Rs=0.3, **mat), "B": Material(phi_Rs=0.6, **mat)}
    return Solver(Problem(mesh, materials, {"S": InterfaceSpec("A", "B", 0.0)}))


def _collection(pvd):
    return [d.attrib for d in ET.parse(pvd).getroot().iter("DataSet")]


def _subdomain_points(m, meta, name):
    """Point indices of subdomain ``name`` in a volume frame read by meshio."""
    conn = np.vstack([c.data for c in m.cells])
    sub = np.concatenate(m.cell_data["subdomain"])
    return np.unique(conn[sub == meta["subdomains"][name]])


def _match(points, locs):
    """Index into ``locs (2, n)`` of every point ``(m, 3)``; asserts they coincide."""
    dist, idx = cKDTree(locs.T).query(points[:, :2])
    assert dist.max() < 1e-14
    return idx


def _check_p2_values(solver, x, m, meta):
    """Every node of every subdomain block holds the P2 dofs of ``u_s`` and ``v_f`` of
    that subdomain, the P1 dofs of ``p`` at vertices; mid-side nodes included."""
    L, disc = solver.layout, solver.disc
    nmid = 0
    for k in disc.subdomains:
        pts = _subdomain_points(m, meta, k)
        for block, key in ((L.DISPLACEMENT, "u_s"), (L.velocity(k), "v_f")):
            g, locs, comp = disc.doflocs(block)
            for c in range(2):
                sel = comp == c
                idx = _match(m.points[pts], locs[:, sel])
                assert np.abs(m.point_data[key][pts, c] - x[g[sel][idx]]).max() \
                    <= 1e-14 * np.abs(x[g]).max()
        g, locs, _ = disc.doflocs(L.pressure(k))
        on_vertex = cKDTree(locs.T).query(m.points[pts, :2])[0] < 1e-14
        idx = _match(m.points[pts][on_vertex], locs)
        assert np.abs(m.point_data["p"][pts[on_vertex]] - x[g[idx]]).max() \
            <= 1e-14 * np.abs(x[g]).max()
        nmid += np.sum(~on_vertex)
        assert np.all(m.point_data["v_f"][pts, 2] == 0.0)
    assert nmid > 0


def test_frames_times_and_every_field(run, written):
    """The PVD lists a volume and an interface part per stored time, with the result's
    times; every file reads back with all fields (exact and error included), the time as
    field data, the subdomain numbers mapped to names, units in the metadata."""
    solver, res = run
    sets = _collection(written)
    assert [float(d["timestep"]) for d in sets] == [t for t in res.times for _ in (0, 1)]
    assert [d["part"] for d in sets] == ["0", "1"] * len(res.times)
    meta = json.loads(written.with_suffix(".json").read_text())
    assert meta["format"] == "skporo-series" and meta["times"] == res.times
    assert meta["subdomains"] == {"A": 0, "B": 1} and meta["interfaces"] == {"S": 0}
    vol = [f + s for f in ALL for s in ("", "_exact", "_error")]
    itf = ["iota", "iota_exact", "iota_error"]
    units = {"u_s": "m", "v_s": "m/s", "v_f": "m/s", "p": "Pa", "J": "1", "phi_f": "1",
             "v_flt": "m/s", "iota": "Pa"}
    for name in vol + itf:
        assert meta["fields"][name]["unit"] == units[name.split("_e")[0]], name
    for d, t in zip(sets, [t for t in res.times for _ in (0, 1)], strict=True):
        m = meshio.read(written.parent / d["file"])
        assert float(m.field_data["TimeValue"][0]) == t
        if d["part"] == "0":
            assert sorted(m.point_data) == sorted(vol)
            assert {c.type for c in m.cells} == {"triangle6"}
            assert int(m.field_data["subdomain:A"][0]) == 0
            assert int(m.field_data["subdomain:B"][0]) == 1
            assert sum(len(c) for c in m.cells) == solver.problem.mesh.nelements
        else:
            assert sorted(m.point_data) == sorted(itf)
            assert {c.type for c in m.cells} == {"line3"}
            assert sum(len(c) for c in m.cells) == len(solver.problem.mesh.boundaries["S"])
        for k, v in m.point_data.items():
            assert np.all(np.isfinite(v)), k


def test_p2_values_at_mid_side_nodes_equal_the_dofs(run, written):
    """Every frame: at every node of each subdomain (mid-side nodes included) the written
    ``u_s`` and ``v_f`` equal the solution's P2 dofs to 1e-14, ``p`` the P1 dofs at the
    vertices and their mean at the mid-side nodes; the interface nodes are duplicated,
    and ``p`` there holds each side's own value (the jump)."""
    solver, res = run
    meta = json.loads(written.with_suffix(".json").read_text())
    L, disc = solver.layout, solver.disc
    for i, d in enumerate(d for d in _collection(written) if d["part"] == "0"):
        m = meshio.read(written.parent / d["file"])
        x = res.states[i]
        _check_p2_values(solver, x, m, meta)
        on_itf = np.isclose(m.points[:, 1], 1e-2, rtol=0, atol=1e-15)
        a, b = (np.intersect1d(_subdomain_points(m, meta, k), np.nonzero(on_itf)[0])
                for k in ("A", "B"))
        assert a.size == b.size == 2 * 4 + 1 and not np.intersect1d(a, b).size
        pa, pb = m.point_data["p"][a], m.point_data["p"][b]
        order = (np.argsort(m.points[a, 0]), np.argsort(m.points[b, 0]))
        assert np.abs(pa[order[0]] - pb[order[1]]).max() > 1e-3 * np.abs(x[L.slice("p:A")]).max()
        ua, ub = m.point_data["u_s"][a][order[0]], m.point_data["u_s"][b][order[1]]
        assert np.array_equal(ua, ub)   # continuous: the same dofs on both sides
        # mid-side p: mean of the P1 values at the ends of the edge (P1 exactly)
        conn = np.vstack([c.data for c in m.cells])
        pm = m.point_data["p"]
        for mid, (e0, e1) in ((3, (0, 1)), (4, (1, 2)), (5, (2, 0))):
            assert np.allclose(pm[conn[:, mid]], 0.5 * (pm[conn[:, e0]] + pm[conn[:, e1]]),
                               rtol=0, atol=1e-15 * np.abs(pm).max())
    assert disc.interfaces == {"S": ("A", "B")}


def test_exact_and_error_fields_of_the_mms_case(run, written, paper_case):
    """``p_exact`` and ``u_s_exact`` at the nodes of each subdomain are the case's exact
    fields there at the frame's time; ``*_error`` = numerical - exact."""
    solver, res = run
    meta = json.loads(written.with_suffix(".json").read_text())
    for i, d in enumerate(d for d in _collection(written) if d["part"] == "0"):
        m = meshio.read(written.parent / d["file"])
        t = res.times[i]
        for k in ("A", "B"):
            pts = _subdomain_points(m, meta, k)
            X, Y = m.points[pts, 0], m.points[pts, 1]
            assert np.allclose(m.point_data["p_exact"][pts], paper_case.exact("p", X, Y, t, k),
                               rtol=1e-14, atol=0)
            assert np.allclose(m.point_data["u_s_exact"][pts, :2].T,
                               paper_case.exact("u_s", X, Y, t, k), rtol=1e-14, atol=0)
        for f in ALL:
            assert np.array_equal(m.point_data[f + "_error"],
                                  m.point_data[f] - m.point_data[f + "_exact"])
    # the error is small where the solution is good: J within 1e-4 of the exact
    assert np.abs(m.point_data["J_error"]).max() < 1e-4


def test_curved_mid_side_nodes_and_derived_fields_of_an_affine_motion(tmp_path):
    """Isoparametric mesh with a curved interface, random state: the mid-side nodes are
    the curved ones (not chord midpoints) and carry the dofs exactly; for an affine
    displacement ``u = A X`` and constant velocities, ``J = det(I + A)``, ``phi_f =
    1 - phi_Rs/J`` and ``v_flt = phi_f (v_f - v_s)`` at every node."""
    from skporo.post.results import Result

    solver = curved_solver()
    L, disc = solver.layout, solver.disc
    rng = np.random.default_rng(7)
    res = Result(solver)
    res.add(0.5, rng.standard_normal(L.size), rng.standard_normal(L.size))
    A = np.array([[0.02, -0.01], [0.03, -0.015]])
    x = np.zeros(L.size)
    vs = np.zeros(L.size)
    g, locs, comp = disc.doflocs(L.DISPLACEMENT)
    x[g] = (A @ locs)[comp, np.arange(comp.size)]
    vs[g] = np.where(comp == 0, 1e-3, -2e-3)
    for k, c in (("A", (3e-3, 1e-3)), ("B", (-1e-3, 4e-3))):
        g, _, comp = disc.doflocs(L.velocity(k))
        x[g] = np.array(c)[comp]
    res.add(1.0, x, vs)
    pvd = write_series(res, tmp_path / "curved")
    meta = json.loads(pvd.with_suffix(".json").read_text())
    files = [d["file"] for d in _collection(pvd) if d["part"] == "0"]
    m0 = meshio.read(pvd.parent / files[0])
    _check_p2_values(solver, res.states[0], m0, meta)
    conn = np.vstack([c.data for c in m0.cells])
    chord = 0.5 * (m0.points[conn[:, 0], :2] + m0.points[conn[:, 1], :2])
    assert np.abs(m0.points[conn[:, 3], :2] - chord).max() > 1e-5   # some edges are curved
    m1 = meshio.read(pvd.parent / files[1])
    J = np.linalg.det(np.eye(2) + A)
    assert np.abs(m1.point_data["J"] - J).max() < 1e-13
    for k, c, phi_Rs in (("A", (3e-3, 1e-3), 0.3), ("B", (-1e-3, 4e-3), 0.6)):
        pts = _subdomain_points(m1, meta, k)
        phi = 1 - phi_Rs / J
        assert np.abs(m1.point_data["phi_f"][pts] - phi).max() < 1e-13
        want = phi * (np.array(c) - np.array([1e-3, -2e-3]))
        assert np.abs(m1.point_data["v_flt"][pts, :2] - want).max() < 1e-16


def test_failed_write_leaves_no_file_and_keeps_the_previous_series(run, tmp_path,
                                                                  monkeypatch):
    """An exception while frames are written leaves nothing at the target (and no
    temporary directory); over an existing series it leaves that series untouched."""
    _, res = run
    real = series.write_frame
    calls = []

    def failing(*args, **kw):
        calls.append(1)
        if len(calls) == 3:
            raise RuntimeError("disk full")
        return real(*args, **kw)

    target = tmp_path / "out"
    monkeypatch.setattr(series, "write_frame", failing)
    with pytest.raises(RuntimeError, match="disk full"):
        write_series(res, target)
    assert not target.exists() and list(tmp_path.iterdir()) == []
    monkeypatch.setattr(series, "write_frame", real)
    pvd = write_series(res, target, fields=["p"])
    before = {p: p.read_bytes() for p in target.rglob("*") if p.is_file()}
    calls.clear()
    monkeypatch.setattr(series, "write_frame", failing)
    with pytest.raises(RuntimeError, match="disk full"):
        write_series(res, target)
    assert {p: p.read_bytes() for p in target.rglob("*") if p.is_file()} == before
    assert sorted(tmp_path.iterdir()) == [target]
    assert sorted(meshio.read(pvd.parent / _collection(pvd)[0]["file"]).point_data) == ["p"]
    monkeypatch.setattr(series, "write_frame", real)
    write_series(res, target, fields=["u_s"])   # a series is replaced by a new one
    assert sorted(meshio.read(pvd.parent / _collection(pvd)[0]["file"]).point_data) == ["u_s"]


class NoInterfaceCase:
    """A stand-in mms case that knows no interface."""

    name = "broken"

    def exact(self, key, X, Y, t, where):
        if where == "S":
            raise KeyError(f"{key!r} is not defined on {where!r}")
        return np.zeros((2, np.size(X))) if key in ("u_s", "v_s", "v_f") else 0 * X + 1.0


@pytest.mark.parametrize("kwargs, exc, words", [
    ({"fields": ["u_s", "pressure"]}, ValueError, ["fields", "'pressure'", "u_s, v_s"]),
    ({"fields": []}, ValueError, ["fields", "empty"]),
    ({"exact": NoInterfaceCase()}, ValueError, ["exact", "'broken'", "'iota'", "'S'"]),
    ({"exact": 3.0}, TypeError, ["exact", "mms case"]),
])
def test_bad_input_is_named_before_anything_is_written(run, tmp_path, kwargs, exc, words):
    _, res = run
    with pytest.raises(exc) as err:
        write_series(res, tmp_path / "out", **kwargs)
    for w in words:
        assert w in str(err.value), (w, str(err.value))
    assert list(tmp_path.iterdir()) == []


def test_bad_paths_are_refused(run, tmp_path):
    """A file, or a directory of other files, at the path: refused with its name."""
    _, res = run
    f = tmp_path / "afile"
    f.write_text("keep")
    with pytest.raises(NotADirectoryError, match="series directory .*afile"):
        write_series(res, f)
    d = tmp_path / "mine"
    d.mkdir()
    (d / "notes.txt").write_text("keep")
    with pytest.raises(FileExistsError, match="series directory .*mine.*: holds 'notes.txt', "
                       "which skporo did not write"):
        write_series(res, d)
    assert f.read_text() == "keep" and (d / "notes.txt").read_text() == "keep"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "mine"]


def test_write_vtu_still_writes_vertex_values(run, tmp_path):
    """The CLI's ``--vtu`` writer (vertex values per snapshot) is unchanged."""
    from skporo.post.output import write_vtu

    solver, res = run
    paths = write_vtu(solver, res, tmp_path / "vtu", prefix="x")
    assert len(paths) == len(res.states)
    m = meshio.read(paths[-1])
    assert {"u_s", "v_f_A", "p_B"} <= set(m.point_data)
    L = solver.layout
    nv = solver.problem.mesh.nvertices
    assert np.array_equal(m.point_data["u_s"][:, 0], res.states[-1][L.slice("u")][0:2 * nv:2])
