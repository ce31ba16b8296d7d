"""Role of interface viscosity on a coarse mesh and a short horizon."""

import numpy as np
import pytest

from skporo.fem.discretization import Layout
from skporo.studies.inclusion import L, run_inclusion

MU = (1e0, 1e2, 1e4, 1e6)


@pytest.fixture(scope="module")
def sweep_runs():
    return {mu: run_inclusion(mu, h=L / 8, h_circle=L / 16, t_end=0.01, layer=None)
            for mu in MU}


def test_tangential_jump_vanishes_pressure_jump_does_not(sweep_runs):
    nt = [sweep_runs[mu][3]["vflt_t"] for mu in MU]
    npj = [sweep_runs[mu][3]["p"] for mu in MU]
    print("||[[v_flt.t]]||", nt, "||[[p]]||", npj)
    assert np.all(np.diff(nt) < 0), nt
    assert nt[-1] < 1e-3 * nt[0]
    assert npj[-1] > 0.1 * npj[0]          # the pressure jump tends to a non-zero limit
    assert abs(npj[-1] - npj[-2]) < 0.05 * npj[-1]


def test_normal_filtration_velocity_continuous_on_closed_curve(sweep_runs):
    """The multiplier enforces [[v_flt]].m = 0 weakly on the closed circle: its residual
    block vanishes at the solution, for every mu_S."""
    for mu, (solver, res, jumps, norms) in sweep_runs.items():
        R = solver.residual(res.states[-1])
        r_iota = np.abs(R[solver.layout.slice(Layout.multiplier("S"))]).max()
        scale = np.sqrt(np.sum(jumps["da"])) * max(norms["vflt_t"], 1e-30)
        assert r_iota < 1e-8 * max(scale, np.abs(R).max()), (mu, r_iota, scale)
        # arc length covers the whole circle once
        assert jumps["s"].max() == pytest.approx(2 * np.pi * L / 4, rel=0.02)


def test_mesh_convergence_of_norms():
    """Refining the interface region (where the Brinkman layers live), the jump norms
    converge: successive differences shrink."""
    vals = []
    for hc in (L / 16, L / 32, L / 64):     # isotropic refinement, no boundary-layer ring
        vals.append(run_inclusion(1e3, h=L / 8, h_circle=hc, t_end=0.01, layer=None)[3])
    for key in ("vflt_t", "p"):
        d1 = abs(vals[1][key] - vals[0][key])
        d2 = abs(vals[2][key] - vals[1][key])
        print(key, [v[key] for v in vals], d1, d2)
        assert d2 < d1, key


def test_mesh_from_msh_file(tmp_path):
    """A gmsh .msh file with physical names drives the same solve as the in-memory mesh."""
    from skporo.fem.geometry import inclusion_mesh, read_mesh

    path = tmp_path / "inclusion.msh"
    m0 = inclusion_mesh(L=L, h=L / 6, h_circle=L / 12, save=str(path))
    m1 = read_mesh(path)
    a = run_inclusion(1e3, mesh=m0, t_end=2e-3)[3]
    b = run_inclusion(1e3, mesh=m1, t_end=2e-3)[3]
    for k in a:
        assert b[k] == pytest.approx(a[k], rel=1e-8)


def test_boundary_layer_ring_removes_pressure_jump_wiggles():
    """The wiggles of [[p]] at large mu_S come from the unresolved Brinkman layer in B
    (3e-5 m): the structured ring along the circle (first cells 1e-5 m) makes the
    profile smooth at the same size along the circle, and its norm agrees with the
    isotropic one to a few per cent."""
    from skporo.studies.inclusion import roughness

    out = {}
    for layer in (None, (1.5e-4, 1e-5)):
        j, norms = run_inclusion(1e5, h=L / 8, h_circle=L / 48, dt=1e-2, t_end=0.05,
                                 layer=layer)[2:]
        out[layer] = (roughness(j, "p"), norms["p"])
    (r_iso, n_iso), (r_ring, n_ring) = out[None], out[(1.5e-4, 1e-5)]
    print("roughness iso / ring", r_iso, r_ring, "norms", n_iso, n_ring)
    assert r_ring < 0.5 * r_iso
    assert abs(n_ring / n_iso - 1) < 0.1
