"""The finite element solution of the classic problem matches the analytic profile of the
paper's interface law, with the error shrinking under refinement (P2 velocity: at least
third order at the nodes); on the default mesh, graded towards the interface and the wall
of the layer, every case of the paper's table (delta down to 0.01) is within 1e-5."""

import numpy as np
import pytest

from skporo.studies.channel import (
    GRADING_RATIO,
    H_INTERFACE_FRACTION,
    brinkman_length,
    channel_grading,
    channel_problem,
    parse_h_interface,
    solve_channel,
)


def _rel_error(r, flux=False):
    """max |FE - paper| / max |paper| over the mid line: velocity, or the paper's flux V."""
    w = np.where(r["z"] < 0, r["params"]["phi_f"], 1.0) if flux else 1.0
    exact = w * r["v_exact"]
    return np.abs((r["flux"] if flux else r["v"]) - exact).max() / np.abs(exact).max()


@pytest.mark.parametrize("H,eta,delta,gamma", [(1.0, 1.0, 0.5, 1e3), (0.25, 2.0, 0.2, 10.0)])
def test_fem_matches_analytic_under_refinement(H, eta, delta, gamma):
    """Uniform rows (``h_interface=None``), n = 2, 4, 8."""
    ns = (2, 4, 8)
    err, h = [], []
    for n in ns:
        r = solve_channel(H, eta, delta, gamma, n=n, h_interface=None)
        assert r["h_interface"] is None and r["rows"][0] == 4 * n
        err.append(_rel_error(r))
        h.append(1.0 / n)
    rate = np.polyfit(np.log(h), np.log(err), 1)[0]
    print(f"H={H} eta={eta} delta={delta} gamma={gamma}: errors {err}, rate {rate:.2f}")
    assert err[-1] < 1e-5
    assert rate >= 3.0 - 0.2


def test_graded_mesh_refinement():
    """A family of graded meshes (every row about halved from one to the next: first row
    ``delta h2 / (2n)``, ratio ``1.1**(8/n)``, n = 2, 4, 8) at delta = 0.1, where the
    default grading is active: the P2 rate holds on graded meshes too."""
    H, eta, delta, gamma = 0.25, 2.0, 0.1, 1e3
    ns = (2, 4, 8)
    err, h = [], []
    for n in ns:
        r = solve_channel(H, eta, delta, gamma, n=n, h_interface=delta * 1e-2 / (2 * n),
                          grading_ratio=GRADING_RATIO ** (8 / n))
        assert r["h_interface"] is not None
        err.append(_rel_error(r))
        h.append(1.0 / n)
    rate = np.polyfit(np.log(h), np.log(err), 1)[0]
    print(f"H={H} eta={eta} delta={delta}: errors {err}, rate {rate:.2f}")
    assert err[-1] < 1e-5
    assert rate >= 3.0 - 0.2


@pytest.mark.parametrize("delta", [0.01, 0.1, 0.5])
@pytest.mark.parametrize("eta", [1.0, 2.0])
@pytest.mark.parametrize("H", [1.0, 0.25])
def test_paper_table_on_default_mesh(H, eta, delta):
    """Every (H, eta, delta) of the table at gamma = 1000 with the defaults (n = 8,
    ``h_interface="auto"``): max |FE - paper| / max <= 1e-5 for the paper's flux V and
    for the velocity, sampled at every P2 node of the mid line."""
    r = solve_channel(H, eta, delta, 1e3)
    z, rows = r["z"], r["rows"]
    # the mid-line sampling on graded rows: row lines and mid-heights, each once
    assert np.all(np.diff(z) > 0)
    assert len(z) == 2 * (rows[0] + rows[1]) + 1
    assert z[0] == -1e-2 and z[-1] == pytest.approx(H * 1e-2, rel=1e-12)
    assert np.count_nonzero(z == 0.0) == 1
    if delta < 0.5:
        ell = brinkman_length(r["params"])
        assert ell == pytest.approx(delta * 1e-2, rel=1e-12)
        assert r["h_interface"] == pytest.approx(H_INTERFACE_FRACTION * ell, rel=1e-12)
        # first rows at the interface (both sides) and at the wall (row line, mid-height,
        # row line)
        k = np.flatnonzero(z == 0.0)[0]
        assert z[k] - z[k - 2] == pytest.approx(r["h_interface"], rel=1e-9)
        assert z[k + 2] - z[k] == pytest.approx(r["h_interface"], rel=1e-9)
        assert z[2] - z[0] == pytest.approx(r["h_interface"], rel=1e-9)
    else:
        assert r["h_interface"] is None   # delta h2 / 16 is not below h2 / 32: uniform
    e_flux, e_v = _rel_error(r, flux=True), _rel_error(r)
    print(f"H={H} eta={eta} delta={delta}: flux {e_flux:.2e}, velocity {e_v:.2e}, "
          f"{r['dofs']} dofs, rows {rows}")
    assert e_flux <= 1e-5
    assert e_v <= 1e-5


def test_graded_rows():
    """The mesh of the default grading: rows of ``h`` at both ends of the layer and at the
    interface in the channel, neighbour ratio <= ``grading_ratio``, tags intact."""
    pb, prm = channel_problem(0.25, 2.0, 0.01, 1e3)
    h, ny = channel_grading(prm)
    mesh = pb.mesh
    ys = np.unique(mesh.p[1])
    assert len(ys) == ny[0] + ny[1] + 1
    dy = np.diff(ys)
    k = np.flatnonzero(ys == 0.0)[0]
    assert np.allclose([dy[0], dy[k - 1], dy[k]], h, rtol=1e-9)
    ratio = np.maximum(dy[1:] / dy[:-1], dy[:-1] / dy[1:])
    assert ratio.max() <= GRADING_RATIO * (1 + 1e-9)
    for tag, y in (("bottom", -1e-2), ("S", 0.0), ("top", prm["h1"])):
        f = mesh.boundaries[tag]
        assert len(f) == 8 and np.all(mesh.p[1, mesh.facets[:, f]] == y)
    mid = mesh.p[1, mesh.t].mean(axis=0)
    assert np.all(mid[mesh.subdomains["A"]] < 0) and np.all(mid[mesh.subdomains["B"]] > 0)
    # uniform: None, or a first row not below h2 / (4n)
    assert channel_grading(prm, h_interface=None) == (None, (32, 8))
    assert channel_grading(prm, h_interface=1e-3) == (None, (32, 8))


def test_h_interface_words():
    assert parse_h_interface("auto") == "auto"
    assert parse_h_interface("None") is None and parse_h_interface("uniform") is None
    assert parse_h_interface("2.5e-5") == 2.5e-5
    for bad in ("-1e-5", "0", "nan", "fine"):
        with pytest.raises(ValueError, match="h_interface"):
            parse_h_interface(bad)
    _, prm = channel_problem(1.0, 1.0, 0.5, 1e3, n=2, h_interface=None)
    with pytest.raises(ValueError, match="grading_ratio"):
        channel_grading(prm, h_interface=1e-5, grading_ratio=1.0)


def test_cli_channel_grading(tmp_path, capsys):
    import json

    from skporo.cli import main

    out = tmp_path / "ch.json"
    assert main(["channel", "--H", "1", "--eta", "1", "--delta", "0.1", "--n", "2",
                 "--h-interface", "1e-4", "--grading-ratio", "1.3", "--json", str(out),
                 "--quiet"]) == 0
    d = json.loads(out.read_text())
    assert d["grading"] == {"h_interface": 1e-4, "h_interface_fraction": None,
                            "grading_ratio": 1.3}
    (c,) = d["cases"]
    assert c["h_interface"] == 1e-4 and c["grading_ratio"] == 1.3
    assert c["rows"][0] > 8 and c["max_fem_minus_paper_rel"] < 1e-3
    assert main(["channel", "--h-interface", "fine"]) == 2
    assert "h_interface" in capsys.readouterr().err


def test_pure_fluid_needs_rigid_skeleton():
    from skporo.solver import Solver

    pb, _ = channel_problem(1.0, 1.0, 0.5, 1e3, n=2)
    pb.rigid_skeleton = False
    with pytest.raises(ValueError, match="'B' is a pure fluid"):
        Solver(pb)
