"""Limits of the manufactured sources that are known in closed form."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

import mms
from mms.case import parse_case
from mms.derive import Derivation, X, Y, t

MATERIAL = """
rho_s = 1e3
rho_f = 1e3
mu_D = 1e-2
mu_B_bar = 1e-2
mu_f_bar = 1e-2
phi_Rs = 0.4
kappa_s = 1e-9
mu_Re = 1e3
"""

RIGID = f"""
name = "rigid"
[parameters]
L = 1e-2
p_o = 2.5e3
[geometry]
x = ["0", "L"]
y = ["0", "L", "2*L"]
subdomains = ["A", "B"]
[materials.A]
{MATERIAL}
[materials.B]
{MATERIAL.replace("kappa_s = 1e-9", "kappa_s = 1e-11").replace("phi_Rs = 0.4", "phi_Rs = 0.8")}
[interfaces.S]
between = ["A", "B"]
level_set = "Y - L"
mu_S = 1e3
iota = "0"
[fields]
u_X = "0"
u_Y = "0"
[fields.A]
p = "p_o*(1 - cos(pi*t))*cos(pi*(x + y)/L)*sin(pi*x*y/L**2)"
v_f = "darcy"
[fields.B]
p = "p_o*t**2*exp(x/L)*sin(pi*y/L)"
v_f = "darcy"
"""


def expand_jets(der, expr):
    """``expr`` with every jet and intermediate replaced by its expression in X, Y, t."""
    expr = sp.sympify(expr)
    vals = {s: der.jets.value(s) for s in der.jets.used([expr])}
    for s in der.jets.intermediates([expr]):
        vals[s] = der.jets.definition(s).xreplace(vals)
    return expr.xreplace(vals)


@pytest.fixture(scope="module")
def rigid():
    return mms.loads(RIGID, source="rigid.toml")


@pytest.mark.parametrize("where", ["A", "B"])
def test_rigid_skeleton_mass_is_darcy_laplacian(where, rigid):
    """u = 0: phi_f is constant, v_s = 0, v_flt = -(kappa/mu_D) grad p, so the mass source
    is -div((kappa_s/mu_D) grad p)."""
    spec = parse_case(RIGID, source="rigid.toml")
    der = Derivation(spec)
    mat = spec.materials[where]
    p = spec.subdomains[where].p.subs({sp.Symbol("x", real=True): X,
                                       sp.Symbol("y", real=True): Y})
    want = -mat.kappa_s / mat.mu_D * (sp.diff(p, X, 2) + sp.diff(p, Y, 2))
    got = expand_jets(der, der.expressions("mass", where))
    # parameters are floats: compare with each float replaced by the nearest short
    # rational (the derivation divides and multiplies by phi_f = 1 - phi_Rs)
    assert sp.simplify(sp.nsimplify(got, rational=True) - sp.nsimplify(want, rational=True)) == 0
    # and numerically, through the generated code
    case = rigid
    rng = np.random.default_rng(3)
    L = 1e-2
    y0 = 0.0 if where == "A" else L
    Xs, Ys, ts = rng.uniform(0, L, 20), rng.uniform(y0, y0 + L, 20), rng.uniform(0.1, 1, 20)
    f = sp.lambdify((X, Y, t), want, "numpy")
    np.testing.assert_allclose(case.source("mass", Xs, Ys, ts, where), f(Xs, Ys, ts),
                               rtol=1e-10, atol=1e-12 * np.abs(f(Xs, Ys, ts)).max())
    # the solid does not move: J = 1, v_s = 0
    np.testing.assert_array_equal(case.exact("J", Xs, Ys, ts, where), 1.0)
    np.testing.assert_array_equal(case.exact("v_s", Xs, Ys, ts, where), 0.0)


CONTINUOUS = f"""
name = "continuous"
[parameters]
L = 1e-2
u_o = 1e-3
p_o = 2.5e3
[geometry]
x = ["0", "L"]
y = ["0", "L", "2*L"]
subdomains = ["A", "B"]
[materials.A]
{MATERIAL}
[materials.B]
{MATERIAL}
[interfaces.S]
between = ["A", "B"]
level_set = "Y - L"
mu_S = 1e3
iota = "1e3*(1 - cos(pi*t))*cos(pi*x/L)"
[fields]
u_X = "u_o*(1 - cos(pi*t))*cos(pi*(X + Y)/L)"
u_Y = "u_o*(1 - cos(pi*t))*sin(pi*(X + Y)/L)"
[fields.A]
p = "p_o*(1 - cos(pi*t))*cos(pi*(x + y)/L)"
v_f = "darcy"
[fields.B]
p = "p_o*(1 - cos(pi*t))*cos(pi*(x + y)/L)"
v_f = "darcy"
"""


def test_continuous_fields_have_no_jumps():
    """Equal parameters and the same fields on both sides: the two jump conditions
    (mass, mixture momentum) vanish; the one-sided fluid conditions do not (and agree)."""
    case = mms.loads(CONTINUOUS, source="continuous.toml")
    rng = np.random.default_rng(4)
    L = 1e-2
    Xs, Ys, ts = rng.uniform(0, L, 50), np.full(50, L), rng.uniform(0.05, 0.5, 50)
    src = case.sources(Xs, Ys, ts, "S")
    m = case.exact("m", Xs, Ys, ts, "S")
    # scales: the one-sided quantities whose jumps these are
    vflt = case.exact("v_f", Xs, Ys, ts, "A") - case.exact("v_s", Xs, Ys, ts, "A")
    flux = np.einsum("ijn,jn->in", case.exact("T_s", Xs, Ys, ts, "A")
                     + case.exact("T_f", Xs, Ys, ts, "A"), m)
    assert np.abs(src["interface_mass"]).max() <= 1e-13 * np.abs(vflt).max()
    assert np.abs(src["interface_mixture"]).max() <= 1e-13 * np.abs(flux).max()
    for key in ("interface_mass", "interface_mixture"):
        assert np.abs(case.source(key, Xs, Ys, ts, "S")).max() <= \
            1e-13 * max(np.abs(vflt).max(), np.abs(flux).max())
    minus, plus = src["interface_fluid_minus"], src["interface_fluid_plus"]
    assert np.abs(minus).max() > 1e-3 * np.abs(flux).max()
    assert np.abs(plus).max() > 1e-3 * np.abs(flux).max()
    np.testing.assert_allclose(minus, plus, rtol=0, atol=1e-13 * np.abs(minus).max())
    # while the volume fields really are continuous across S
    for f in ("p", "v_f", "T_f", "T_s"):
        np.testing.assert_allclose(case.exact(f, Xs, Ys, ts, "A"), case.exact(f, Xs, Ys, ts, "B"),
                                   rtol=1e-14, atol=0)
