"""Closed-form Poiseuille flow over a rigid porous layer (skporo.studies.channel_analytic)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from skporo.studies import channel_analytic as ch

CASES = list(itertools.product((1.0, 0.25, 3.0), (1.0, 2.0, 0.5), (0.01, 0.1, 0.5, 2.0),
                               (1.0, 1e3)))


def d1(f, x, h):
    return (f(x - 2 * h) - 8 * f(x - h) + 8 * f(x + h) - f(x + 2 * h)) / (12 * h)


def d2(f, x, h):
    return (f(x - h) - 2 * f(x) + f(x + h)) / h**2


def profiles(H, eta, delta, gamma):
    return [ch.paper_profile(H, eta, delta, gamma), ch.hou_profile(H, eta, delta)]


@pytest.mark.parametrize("H,eta,delta,gamma", CASES)
def test_odes_walls_interface(H, eta, delta, gamma):
    for prof in profiles(H, eta, delta, gamma):
        Zu = np.linspace(0.0, H, 41)[1:-1]
        Zl = np.linspace(-1.0, 0.0, 41)[1:-1]
        hu, hl = 1e-2 * H, 1e-3 * min(delta, 1.0)  # FD steps per layer
        # V_u'' + 1 = 0 ; delta^2 V_l'' - V_l + eta delta^2 = 0 (relative to the largest term)
        assert np.allclose(d2(prof.upper, Zu, hu) + 1.0, 0.0, atol=1e-6)
        terms = [delta**2 * d2(prof.lower, Zl, hl), -prof.lower(Zl), eta * delta**2]
        assert np.max(np.abs(sum(terms))) < 1e-6 * max(np.max(np.abs(t)) for t in terms)
        # derivative callables agree with finite differences
        assert np.allclose(prof.dupper(Zu), d1(prof.upper, Zu, hu), rtol=1e-8, atol=1e-10)
        scale = np.max(np.abs(prof.dlower(Zl)))
        assert np.max(np.abs(prof.dlower(Zl) - d1(prof.lower, Zl, hl))) < 1e-7 * scale
        # walls
        assert abs(prof.upper(H)) < 1e-13 and abs(prof.lower(-1.0)) < 1e-13
        # interface, derivatives from the closed forms extended across Z = 0
        Vu, Vl = prof.upper(0.0), prof.lower(0.0)
        dVu, dVl = d1(prof.upper, 0.0, hu), d1(prof.lower, 0.0, hl)
        s = max(abs(Vu), abs(dVu), abs(dVl))
        if np.isinf(prof.gamma):
            assert abs(Vu - Vl) < 1e-12 * s and abs(dVl - eta * dVu) < 1e-7 * s
        else:
            g = prof.gamma
            assert abs(dVu - 0.5 * g * (Vu - Vl)) < 1e-7 * s * max(1.0, g)
            assert abs(dVl - 0.5 * g * eta * (Vu - Vl)) < 1e-7 * s * max(1.0, g)
        # constants are those of the stated closed form (whose naive evaluation cancels
        # catastrophically for small delta, hence the module's rescaled form)
        if delta >= 0.1:
            Z = np.linspace(-1, 0, 7)
            ref = eta * delta**2 + prof.c * np.cosh(Z / delta) + prof.d * np.sinh(Z / delta)
            assert np.allclose(prof.lower(Z), ref, rtol=1e-9, atol=1e-10 * abs(ref).max())


@pytest.mark.parametrize("H,eta,delta,gamma", CASES[::5])
def test_constants_match_4x4_solve(H, eta, delta, gamma):
    C, S = np.cosh(1 / delta), np.sinh(1 / delta)
    # unknowns (a, b, c, d); rows: V_u(H)=0, V_l(-1)=0, two interface conditions
    A = np.array([[H, 1, 0, 0], [0, 0, C, -S],
                  [1, -gamma / 2, gamma / 2, 0],
                  [0, -gamma * eta / 2, gamma * eta / 2, 1 / delta]])
    rhs = np.array([H**2 / 2, -eta * delta**2, -gamma / 2 * eta * delta**2,
                    -gamma * eta**2 * delta**2 / 2])
    x = np.linalg.solve(A, rhs)
    p = ch.paper_profile(H, eta, delta, gamma)
    assert np.allclose([p.a, p.b, p.c, p.d], x, rtol=1e-8, atol=1e-12)


@pytest.mark.parametrize("H,eta,delta", [(1.0, 1.0, 0.1), (0.25, 2.0, 0.01), (1.0, 2.0, 0.5),
                                         (0.25, 1.0, 0.1)])
def test_gamma_rate(H, eta, delta):
    gam = np.logspace(1, 5, 9)
    Zl, Zu = np.linspace(-1, 0, 2001), np.linspace(0, H, 2001)
    hou = ch.hou_profile(H, eta, delta)
    err = []
    for g in gam:
        p = ch.paper_profile(H, eta, delta, g)
        err.append(max(np.abs(p.lower(Zl) - hou.lower(Zl)).max(),
                       np.abs(p.upper(Zu) - hou.upper(Zu)).max()))
    err = np.array(err)
    assert np.allclose(err, [ch.max_difference(H, eta, delta, g) for g in gam], rtol=1e-10)
    slope = np.polyfit(np.log(gam), np.log(err), 1)[0]
    # prediction: err = A (2/g)/(D + 2/g), D = H + eta delta tanh(1/delta), so the local
    # log-log slope is -D/(D + 2/g) -> -1; fit the predicted curve over the same gammas
    D = H + eta * delta * np.tanh(1 / delta)
    pred = np.polyfit(np.log(gam), np.log((2 / gam) / (D + 2 / gam)), 1)[0]
    assert abs(slope - pred) < 0.15
    assert abs(pred + 1) < 0.15 and abs(slope + 1) < 0.15


KW = dict(h2=2e-3, mu_f_hat=1e-3, phi_f=0.8, G=50.0)


@pytest.mark.parametrize("groups,extra", [((1.0, 1.0, 0.1, 1e3), {}),
                                          ((0.25, 2.0, 0.5, 10.0), {"mu_B": 1e-4}),
                                          ((3.0, 0.5, 0.01, 1e5), {"mu_D": 3e-3})])
def test_round_trip(groups, extra):
    p = ch.dimensional_parameters(*groups, **KW, **extra)
    assert np.allclose(ch.dimensionless_groups(**p), groups, rtol=1e-12)
    q = ch.dimensional_parameters(*ch.dimensionless_groups(**p), h2=p["h2"],
                                  mu_f_hat=p["mu_f_hat"], phi_f=p["phi_f"], G=p["G"],
                                  mu_B=p["mu_B"], mu_D=p["mu_D"])
    assert all(np.isclose(q[k], p[k], rtol=1e-12) for k in p)


@pytest.mark.parametrize("groups,extra", [((1.0, 1.0, 0.1, 1e3), {}),
                                          ((0.25, 2.0, 0.5, 10.0), {"mu_B": 1e-4}),
                                          ((2.0, 0.5, 0.05, 3.0), {"mu_D": 3e-3})])
@pytest.mark.parametrize("model", ["paper", "hou"])
def test_dimensional_profile(groups, extra, model):
    p = ch.dimensional_parameters(*groups, **KW, **extra)
    prof = ch.dimensional_profile(model=model, **p)
    h1, h2, mhat, phi, G, muS = (p[k] for k in ("h1", "h2", "mu_f_hat", "phi_f", "G", "mu_S"))
    mu_a, K = p["mu_f"] + p["mu_B"], p["mu_D"] * phi**2 / p["kappa_s"]
    hu, hl = 1e-2 * h1, 1e-3 * h2 * min(groups[2], 1.0)
    zu, zl = np.linspace(0, h1, 31)[1:-1], np.linspace(-h2, 0, 31)[1:-1]
    # mu_f_hat v'' - dp/dx = 0 and mu_a v'' - K v - phi_f dp/dx = 0, dp/dx = -G
    assert np.max(np.abs(mhat * d2(prof.upper, zu, hu) + G)) < 1e-6 * G
    vl = prof.lower(zl)
    terms = [mu_a * d2(prof.lower, zl, hl), -K * vl, phi * G]
    assert np.max(np.abs(sum(terms))) < 1e-6 * max(np.max(np.abs(t)) for t in terms)
    assert abs(prof.upper(h1)) < 1e-13 * prof.U and abs(prof.lower(-h2)) < 1e-13 * prof.U
    assert np.allclose(prof.lower_flux(zl), phi * vl)
    # tangential fluid jump condition on each side (DESIGN.md):
    # tau.T_f m - 1/2 phi_f mu_S [[v_flt]].tau = 0, [[v_flt]] = v_u - phi_f v_l
    vu0, vl0 = prof.upper(0.0), prof.lower(0.0)
    tu, tl = mhat * d1(prof.upper, 0.0, hu), mu_a * d1(prof.lower, 0.0, hl)
    s = max(abs(tu), abs(tl))
    if model == "paper":
        assert abs(tu - 0.5 * muS * (vu0 - phi * vl0)) < 1e-7 * s
        assert abs(tl - 0.5 * phi * muS * (vu0 - phi * vl0)) < 1e-7 * s
    else:
        assert abs(vu0 - phi * vl0) < 1e-12 * prof.U and abs(tl - phi * tu) < 1e-7 * s


def test_bad_split_and_figure(tmp_path):
    with pytest.raises(ValueError):
        ch.dimensional_parameters(1, 1, 0.1, 10, **KW, mu_B=1.0)
    out = tmp_path / "fig.png"
    ch.channel_figure([1.0, 0.25], [1.0, 2.0], [0.01, 0.1, 0.5], 1e3, out)
    assert out.stat().st_size > 1000
    fp = ch.flux_profile(1.0, 1.0, 0.1, 1e3, n=11)
    assert fp["Z_lower"][0] == -1 and fp["Z_upper"][-1] == 1 and fp["V_upper"].shape == (11,)
