"""Terzaghi consolidation of one column (:mod:`skporo.studies.terzaghi`) at constant steps.

The reference for the adaptive BDF controller (issue #12): with BDF2 (first step BDF1)
the largest constant step of the form ``T_c / (100 k)`` (the comparison times ``t/T_c =
0.01, 0.1, 1`` on the step grid) that puts the pressure at ``z/H = 0.25, 0.5, 0.75``
within 1 % of ``p0`` and the settlement within 1 % of the final settlement ``s_inf`` at
all three times is ``dt = T_c / 200`` (200 steps); ``T_c / 100`` misses at ``t/T_c =
0.01`` (one step: settlement error 1.3 % of ``s_inf``). Errors are FE minus series,
relative to ``p0`` (pressures) and to ``s_inf`` (settlement)."""

import math

import numpy as np
import pytest

from skporo.model.constitutive import neo_hookean_plane_strain
from skporo.studies import terzaghi as tz

PRM = tz.Parameters()
TOL = 0.01          # 1 % of p0 (pressures) and of s_inf (settlement)
DT_1PCT = PRM.T_c / 200


def test_constrained_modulus_of_the_neo_hookean_solid():
    """``H_A = 4/3 phi_Rs mu_Re``: the slope of ``T_YY`` under uniaxial strain at
    ``eps = 0`` (complex step, exact to round-off), no shear stress; and the closed form
    of the docstring at a finite stretch."""
    h = 1e-30
    F = np.zeros((2, 2, 1, 1), dtype=complex)
    F[0, 0] = 1.0
    F[1, 1] = 1.0 + 1j * h
    T = neo_hookean_plane_strain(F, PRM.phi_Rs, PRM.mu_Re)
    slope = T[1, 1, 0, 0].imag / h
    assert slope == pytest.approx(PRM.H_A, rel=1e-12)
    assert slope == pytest.approx(4 / 3 * 0.5 * 1.5e7, rel=1e-12)
    assert abs(T[0, 1, 0, 0]) == 0 and abs(T[1, 1, 0, 0].real) < 1e-20 * PRM.mu_Re
    lam = 1.1
    F = np.zeros((2, 2, 1, 1))
    F[0, 0], F[1, 1] = 1.0, lam
    T = neo_hookean_plane_strain(F, PRM.phi_Rs, PRM.mu_Re)
    k = PRM.phi_Rs * PRM.mu_Re * lam ** (-5 / 3)
    assert T[1, 1, 0, 0] == pytest.approx(k * 2 / 3 * (lam**2 - 1), rel=1e-13)
    assert T[0, 0, 0, 0] == pytest.approx(k / 3 * (1 - lam**2), rel=1e-13)
    assert PRM.c == pytest.approx(PRM.kappa_s * PRM.H_A / PRM.mu_D)
    assert PRM.T_c == pytest.approx(100.0)
    assert PRM.p0 / PRM.H_A <= 1e-4


@pytest.mark.parametrize("T", [1e-4, 0.01, 0.05, 0.1, 0.2, 0.5, 1.0, 3.0])
def test_series_forms_agree_and_integrate(T):
    """The Fourier and image (erfc) series agree; the settlement is the integral of the
    strain ``(p0 - p)/H_A`` over the column; boundary values."""
    t = T * PRM.T_c
    z = np.linspace(0.0, PRM.H, 4001)
    pf = tz.series_pressure(z, t, PRM, "fourier")
    pe = tz.series_pressure(z, t, PRM, "erfc")
    assert np.abs(pf - pe).max() < 1e-12 * PRM.p0
    sf = tz.series_settlement(t, PRM, "fourier")
    se = tz.series_settlement(t, PRM, "erfc")
    assert abs(sf - se) < 1e-12 * PRM.s_inf
    p = tz.series_pressure(z, t, PRM)
    assert abs(p[0]) < 1e-12 * PRM.p0                               # drained top
    dpdz = (3 * p[-1] - 4 * p[-2] + p[-3]) / (2 * z[1])           # impermeable bottom
    assert abs(dpdz) < 1e-5 * PRM.p0 / PRM.H
    from scipy.integrate import simpson
    s_int = simpson((PRM.p0 - p) / PRM.H_A, x=z)
    assert s_int == pytest.approx(tz.series_settlement(t, PRM), rel=1e-6, abs=1e-9 * PRM.s_inf)
    if T <= 0.01:   # short times: s = 2 sqrt(c t / pi) s_inf / H
        assert se == pytest.approx(2 * math.sqrt(PRM.c * t / math.pi) / PRM.H * PRM.s_inf,
                                   rel=1e-12)


def test_series_limits():
    assert tz.series_settlement(0.0, PRM) == 0.0
    assert tz.series_settlement(50 * PRM.T_c, PRM) == pytest.approx(PRM.s_inf, rel=1e-12)
    z = np.array([0.0, 0.25, 1.0]) * PRM.H
    assert np.allclose(tz.series_pressure(z, 0.0, PRM), [0.0, PRM.p0, PRM.p0])
    assert np.allclose(tz.series_pressure(z[1:], 1e-9 * PRM.T_c, PRM), PRM.p0, rtol=1e-14)


def test_undrained_start_first_step():
    """From rest, the first (BDF1) step of a step load lands on the undrained state up to
    the boundary layer of one backward Euler step of the consolidation equation,
    ``p = p0 (1 - cosh((H - z)/l) / cosh(H/l))``, ``s = s_inf (l/H) tanh(H/l)``,
    ``l = sqrt(c dt)``."""
    dt = 1e-3 * PRM.T_c
    out = tz.run(dt, dt, n=tz.ROWS)
    assert out["steps"] == 1 and out["times"] == [pytest.approx(dt)]
    ell = math.sqrt(PRM.c * dt)
    z = np.asarray(out["depths"]) * PRM.H
    p_be = PRM.p0 * (1 - np.cosh((PRM.H - z) / ell) / np.cosh(PRM.H / ell))
    s_be = PRM.s_inf * ell / PRM.H * math.tanh(PRM.H / ell)
    p, s = np.asarray(out["p"][0]), out["s"][0]
    print(f"first step dt = {dt:g} s: p/p0 = {p / PRM.p0}, s/s_be = {s / s_be:.6f}")
    assert np.abs(p - p_be).max() < 1e-4 * PRM.p0
    assert np.abs(p - PRM.p0).max() < 1e-3 * PRM.p0      # undrained below the layer
    assert s == pytest.approx(s_be, rel=1e-2)
    assert s < 0.04 * PRM.s_inf                          # (almost) no deformation yet


@pytest.fixture(scope="module")
def one_percent_run():
    return tz.run(DT_1PCT, PRM.T_c, n=tz.ROWS)


def test_constant_step_within_one_percent(one_percent_run):
    """``dt = T_c / 200`` (200 BDF2 steps): pressures at three depths within 1 % of
    ``p0`` and the settlement within 1 % of ``s_inf`` at ``t/T_c = 0.01, 0.1, 1``."""
    out = one_percent_run
    assert out["steps"] == 200 and out["retries"] == 0
    assert out["T"] == pytest.approx(list(tz.DECADES), rel=1e-9)
    print(f"\ndt = {out['dt']:g} s, {out['steps']} steps, {out['dofs']} dofs, "
          f"{out['newton_iterations']} Newton iterations, {out['wall_s']:.1f} s")
    for T, pe, se, sp in zip(out["T"], out["p_err"], out["s_err"], out["top_spread"],
                             strict=True):
        print(f"  t/T_c = {T:.3g}: p_err/p0 = {np.round(pe, 5)}, s_err/s_inf = {se:.2e}")
        assert np.abs(pe).max() < TOL
        assert abs(se) < TOL
        assert sp < 1e-3          # the top settles uniformly (1D solution)
    errs = tz.max_errors(out)
    assert max(max(v) for v in errs.values()) < TOL
    h = out["history"]
    assert len(h["t"]) == 201 and np.all(np.diff(h["s"]) > 0)   # monotone settlement


def test_twice_the_step_misses_at_early_time():
    """``dt = T_c / 100`` reaches ``t/T_c = 0.01`` in one (BDF1) step and misses the 1 %
    on the settlement there, so ``T_c / 200`` is the largest such step that passes."""
    out = tz.run(2 * DT_1PCT, 0.01 * PRM.T_c, n=tz.ROWS)
    assert out["steps"] == 1
    print(f"dt = {out['dt']:g} s at t/T_c = 0.01: p_err/p0 = {np.round(out['p_err'][0], 5)}, "
          f"s_err/s_inf = {out['s_err'][0]:.2e}")
    assert abs(out["s_err"][0]) > TOL


def test_plot(one_percent_run, tmp_path):
    path = tmp_path / "terzaghi.png"
    tz.plot(one_percent_run, path)
    assert path.stat().st_size > 10_000
