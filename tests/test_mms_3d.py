"""The manufactured sources in three dimensions: an independent finite-difference check.

As ``tests/test_mms_independent.py`` does in 2D, nothing of the symbolic pipeline is
reused except the *exact fields* ``u_s``, ``v_f``, ``p`` and ``iota`` (the manufactured
solution itself) and the case's parameters. From those, this module rebuilds every
strong-form operator of ``DESIGN.md`` §1 in 3D with its own numpy kinematics (3x3 ``F``,
``J = det F``, Nanson ``N = J F^-T m_s``) and the 3D neo-Hookean stress of the theory,
``T_s^e = phi_Rs mu_Re J^-5/3 (B - tr(B)/3 I)`` (``I_1 = tr C``), taking all derivatives by
4th-order central differences in X, Y, Z and t, and computing divergences in the current
configuration through the Piola identity ``div_x T = J^-1 Div(J T F^-T)`` (the derivation
uses the chain rule ``dT_ij/dX_K Finv_Kj`` instead). The sources must agree to
:data:`TOL` of the largest term of each equation, the tolerance of the 2D check.

Also: the 3D API (``Case.dim``, shapes, argument checks) and a Z-independent 3D case with
``u_Z = 0`` (the paper's 2D case extruded), whose z components vanish and whose in-plane
components are those of the plane-strain case: with ``F_zz = 1``, ``tr B = tr B_2D + 1``,
so the 3D neo-Hookean stress restricted to the plane *is* the plane-strain one.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

import mms
from mms.case import CASES_DIR, CaseError, parse_case
from mms.derive import INTERFACE_FIELDS, INTERFACE_SOURCES, VOLUME_FIELDS, VOLUME_SOURCES
from mms.derive import X as SX
from mms.derive import Y as SY
from mms.derive import Z as SZ

DIM = 3
T_AXIS = DIM          # argument index of t in (X, Y, Z, t)

# --------------------------------------------------------------------------------------
# finite differences (4th order, central), on functions of (X, Y, Z, t) returning arrays
# or dicts of arrays


def _shift(args, var, s):
    a = list(args)
    a[var] = a[var] + s
    return a


def _combine(values, weights, scale):
    if isinstance(values[0], dict):
        return {k: _combine([v[k] for v in values], weights, scale) for k in values[0]}
    return sum(w * v for w, v in zip(weights, values, strict=True)) / scale


def d(f, var, h):
    """``df/d(var)`` (var = 0, 1, 2: X, Y, Z; 3: t)."""
    def g(*args):
        vals = [f(*_shift(args, var, s * h)) for s in (-2, -1, 1, 2)]
        return _combine(vals, (1, -8, 8, -1), 12 * h)
    return g


def d2(f, var, h):
    """``d^2 f / d(var)^2``."""
    def g(*args):
        vals = [f(*_shift(args, var, s * h)) for s in (-2, -1, 0, 1, 2)]
        return _combine(vals, (-1, 16, -30, 16, -1), 12 * h * h)
    return g


def grad(f, h):
    """Reference gradient: for f of shape (..., n) returns (..., 3, n), index K last but
    one (dicts of arrays: each entry)."""
    parts = [d(f, K, h) for K in range(DIM)]

    def g(*a):
        vals = [p(*a) for p in parts]
        if isinstance(vals[0], dict):
            return {k: np.stack([v[k] for v in vals], axis=-2) for k in vals[0]}
        return np.stack(vals, axis=-2)
    return g


# --------------------------------------------------------------------------------------
# small tensor helpers on (3, 3, n) arrays

def mat(A, B):
    return np.einsum("ikn,kjn->ijn", A, B)


def matvec(A, v):
    return np.einsum("ikn,kn->in", A, v)


def tr(A):
    return np.einsum("iin->n", A)


def T_(A):
    return np.swapaxes(A, 0, 1)


def det(A):
    return np.linalg.det(np.moveaxis(A, (0, 1), (-2, -1)))


def inv(A):
    return np.moveaxis(np.linalg.inv(np.moveaxis(A, (0, 1), (-2, -1))), (-2, -1), (0, 1))


def eye(n):
    return np.eye(DIM)[:, :, None] * np.ones(n)


def dot(a, b):
    return (a * b).sum(0)


# --------------------------------------------------------------------------------------
# the model, written again from DESIGN.md §1, in 3D


class Model:
    """Strong-form operators of a 3D case, from its exact u_s, v_f, p (and iota)."""

    def __init__(self, case, hX, ht):
        assert case.dim == DIM
        self.case, self.hX, self.ht = case, hX, ht

    def fields(self, where):
        c = self.case
        return (lambda X, Y, Z, t: c.exact("u_s", X, Y, Z, t, where),
                lambda X, Y, Z, t: c.exact("v_f", X, Y, Z, t, where),
                lambda X, Y, Z, t: c.exact("p", X, Y, Z, t, where))

    def local(self, where, X, Y, Z, t):
        """Pointwise quantities (no divergence) on subdomain ``where``."""
        mat_ = self.case.materials[where]
        hX, ht = self.hX, self.ht
        U, V, P = self.fields(where)
        a = (X, Y, Z, t)
        n = np.size(X)
        q = {}
        q["u"] = U(*a)
        q["v_s"] = v_s = d(U, T_AXIS, ht)(*a)
        q["a_s"] = d2(U, T_AXIS, ht)(*a)
        q["Gu"] = Gu = grad(U, hX)(*a)
        Gvs = grad(d(U, T_AXIS, ht), hX)(*a)
        q["v"] = v = V(*a)
        q["Gv"] = Gv = grad(V, hX)(*a)
        dtv = d(V, T_AXIS, ht)(*a)
        q["p"] = p = P(*a)
        q["Gp"] = Gp = grad(P, hX)(*a)
        Id = eye(n)
        q["F"] = F = Id + Gu
        q["J"] = J = det(F)
        q["Finv"] = Fi = inv(F)
        phi_s = mat_.phi_Rs / J
        q["phi_f"] = phi_f = 1 - phi_s
        q["grad_x_p"] = matvec(T_(Fi), Gp)
        w = v - v_s
        q["v_flt"] = phi_f * w
        Lf = mat(Gv, Fi)
        Ls = mat(Gvs, Fi)
        Df = (Lf + T_(Lf)) / 2
        Ds = (Ls + T_(Ls)) / 2
        mu_f = mat_.mu_f_bar * phi_f ** 2
        mu_B = mat_.mu_B_bar * phi_f ** 2
        # neo-Hookean, 3D: Psi = mu/2 (J^-2/3 tr C - 3) gives
        # T_e = 2 phi_Rs J^-1 F dPsi/dC F^T = phi_Rs mu J^-5/3 (B - tr(B)/3 I)
        B = mat(F, T_(F))
        q["T_e"] = T_e = mat_.phi_Rs * mat_.mu_Re * J ** (-5 / 3) * (B - tr(B) / 3 * Id)
        q["T_sv"] = T_sv = 2 * mu_B * (Ds - Df)
        q["T_fv"] = T_fv = 2 * mu_f * Df + 2 * mu_B * (Df - Ds)
        q["T_s"] = -phi_s * p * Id + T_e + T_sv
        q["T_f"] = -phi_f * p * Id + T_fv
        gamma = 0.0 if mat_.mu_D == 0 else mat_.mu_D * phi_f ** 2 / mat_.kappa_s
        q["f_f"] = -gamma * w
        q["a_f"] = dtv + matvec(Lf, w)
        q["rho_s"] = mat_.rho_s * phi_s
        q["rho_f"] = mat_.rho_f * phi_f
        q["w"] = w
        return q

    def divergences(self, where, X, Y, Z, t):
        """``div_x`` of T_e, T_sv, T_fv, v_s and v_flt by the Piola identity
        ``div_x T = J^-1 Div(J T F^-T)`` (FD in X, Y, Z), all from one set of shifts."""
        tensors, vectors = ("T_e", "T_sv", "T_fv"), ("v_s", "v_flt")

        def piola(X, Y, Z, t):
            q = self.local(where, X, Y, Z, t)
            out = {k: q["J"] * mat(q[k], T_(q["Finv"])) for k in tensors}
            out.update({k: q["J"] * matvec(q["Finv"], q[k]) for k in vectors})
            return out

        J = self.local(where, X, Y, Z, t)["J"]
        dP = grad(piola, self.hX)(X, Y, Z, t)       # [i, j, K, n] or [K', K, n]
        out = {k: np.einsum("ijjn->in", dP[k]) / J for k in tensors}
        out.update({k: np.einsum("jjn->n", dP[k]) / J for k in vectors})
        return out

    def volume(self, where, X, Y, Z, t):
        """Each equation as a dict of its terms (summing to the residual)."""
        q = self.local(where, X, Y, Z, t)
        div = self.divergences(where, X, Y, Z, t)
        mixture = {"rho_s a_s": q["rho_s"] * q["a_s"], "rho_f a_f": q["rho_f"] * q["a_f"],
                   "grad p": q["grad_x_p"], "-div T_e": -div["T_e"],
                   "-div T_sv": -div["T_sv"], "-div T_fv": -div["T_fv"]}
        fluid = {"rho_f a_f": q["rho_f"] * q["a_f"], "phi_f grad p": q["phi_f"] * q["grad_x_p"],
                 "-div T_fv": -div["T_fv"], "-f_f": -q["f_f"]}
        mass = {"div v_s": div["v_s"], "div v_flt": div["v_flt"]}
        return {"mixture_momentum": mixture, "fluid_momentum": fluid, "mass": mass}, q

    def interface(self, name, X, Y, Z, t):
        c = self.case
        itf = c.interfaces[name]
        qm = self.local(itf.minus, X, Y, Z, t)
        qp = self.local(itf.plus, X, Y, Z, t)
        iota = c.exact("iota", X, Y, Z, t, name)
        # reference normal from the level set (a surface), by finite differences
        ls = sp.lambdify((SX, SY, SZ), itf.level_set, "numpy")

        def lsf(X, Y, Z, t):
            return np.broadcast_to(np.asarray(ls(X, Y, Z), float), np.shape(X)) + 0 * t

        g = grad(lsf, self.hX)(X, Y, Z, t)
        m_s = g / np.sqrt((g ** 2).sum(0))
        # Nanson (F, J are continuous across S: take the minus side's)
        N = qm["J"] * matvec(T_(qm["Finv"]), m_s)
        m = N / np.sqrt((N ** 2).sum(0))
        jump_vflt = qp["v_flt"] - qm["v_flt"]

        def flux(q):
            return {"rho_f w (w.m)": q["rho_f"] * q["w"] * dot(q["w"], m),
                    "-T_s m": -matvec(q["T_s"], m), "-T_f m": -matvec(q["T_f"], m)}

        def fluid(q):
            k_f = q["rho_f"] * (q["v"] ** 2).sum(0) / 2
            dd = q["rho_f"] * dot(q["w"], m)
            return {"k_f m": k_f * m, "-d v": -dd * q["v"], "phi_f iota m": q["phi_f"] * iota * m,
                    "T_f m": matvec(q["T_f"], m),
                    "-phi_f mu_S [[v_flt]]/2": -q["phi_f"] * itf.mu_S * jump_vflt / 2}

        fm, fp = flux(qm), flux(qp)
        mixture = {**{k + "+": v for k, v in fp.items()}, **{k + "-": -v for k, v in fm.items()}}
        terms = {"interface_mass": {"v_flt+ . m": dot(qp["v_flt"], m),
                                    "-v_flt- . m": -dot(qm["v_flt"], m)},
                 "interface_mixture": mixture,
                 "interface_fluid_minus": fluid(qm), "interface_fluid_plus": fluid(qp)}
        return terms, m


def compare(source, terms):
    """Max deviation of ``source`` from the sum of ``terms``, relative to the largest term."""
    total = sum(terms.values())
    scale = max(np.abs(v).max() for v in terms.values())
    return np.abs(source - total).max() / scale, scale


# --------------------------------------------------------------------------------------
# cases

#: A 3D case in which every term of every equation has a comparable size (unit-free
#: parameters, moderate deformation), with a curved interface surface, an explicit fluid
#: velocity that also depends on the reference coordinates (B), a Darcy velocity (A) and
#: fields that depend on Z in every component.
BALANCED = """
name = "balanced-3d"
[parameters]
a = 0.05
[geometry]
x = [0, 1]
y = [0, 1, 2]
z = [0, 1]
subdomains = ["A", "B"]
[materials.A]
rho_s = 2.0
rho_f = 1.0
mu_D = 1.0
mu_B_bar = 0.5
mu_f_bar = 0.8
phi_Rs = 0.3
kappa_s = 0.5
mu_Re = 3.0
[materials.B]
rho_s = 1.5
rho_f = 0.9
mu_D = 2.0
mu_B_bar = 0.7
mu_f_bar = 0.4
phi_Rs = 0.5
kappa_s = 0.2
mu_Re = 5.0
[interfaces.S]
between = ["A", "B"]
level_set = "Y - 1 - 0.1*sin(pi*X)*cos(pi*Z)"
mu_S = 0.7
iota = "0.5*(1 + t)*cos(x)*sin(y + z)"
[fields]
u_X = "a*t*sin(X + 2*Y - Z)*(1 + X)"
u_Y = "a*t**2*cos(2*X - Y + Z)"
u_Z = "a*t*sin(Y + X*Z)"
[fields.A]
p = "(1 + t)*sin(x + z)*cos(2*y)"
v_f = "darcy"
[fields.B]
p = "cos(x - y + z)*exp(-t)"
v_f = "explicit"
v_f_x = "0.2*X*cos(y) + 0.1*t"
v_f_y = "0.1*sin(x + Y)*cos(z)"
v_f_z = "0.15*cos(Z + x)*(1 + t)"
"""


def _extruded_text() -> str:
    """``cjg-two-squares`` as a 3D case: extruded in Z, ``u_Z = 0``, fields independent
    of Z (the slab [0, L] in Z)."""
    text = (CASES_DIR / "cjg-two-squares.toml").read_text()
    pieces = [('name = "cjg-two-squares"', 'name = "cjg-two-squares-extruded"'),
              ('y = ["0", "L", "2*L"]', 'y = ["0", "L", "2*L"]\nz = ["0", "L"]'),
              ('u_Y = "u_o*(1 - cos(pi*t/t_o))*sin(pi*(X + Y)/L)"',
               'u_Y = "u_o*(1 - cos(pi*t/t_o))*sin(pi*(X + Y)/L)"\nu_Z = "0"')]
    for old, new in pieces:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    return text


#: relative to the largest term of each equation (the FD error is ~1e-10), as in 2D
TOL = 1e-8

#: time range, relative spatial step (of L), time step [s] (as in the 2D check)
STEPS = {"cubes": ((0.05, 0.25), 1e-3, 1e-3), "balanced": ((0.2, 0.8), 2e-3, 2e-3),
         "cubes_viscous": ((0.05, 0.25), 1e-3, 1e-3)}


@pytest.fixture(scope="module")
def cubes():
    return mms.load("cjg-two-cubes")


@pytest.fixture(scope="module")
def cubes_viscous():
    return mms.load("cjg-two-cubes-viscous")


@pytest.fixture(scope="module")
def balanced():
    return mms.loads(BALANCED, source="balanced-3d.toml")


@pytest.fixture(scope="module")
def extruded():
    return mms.loads(_extruded_text(), source="cjg-two-squares-extruded.toml")


def _volume_points(case, where, rng, n, t_range):
    g = case.spec.geometry
    j = g["subdomains"].index(where)
    return (rng.uniform(g["x"][0], g["x"][1], n), rng.uniform(g["y"][j], g["y"][j + 1], n),
            rng.uniform(g["z"][0], g["z"][1], n), rng.uniform(*t_range, n))


def _interface_points(case, name, rng, n, t_range):
    """Points on an interface ``Y = f(X, Z)`` (the level sets used here have that form)."""
    g = case.spec.geometry
    Xs = rng.uniform(g["x"][0], g["x"][1], n)
    Zs = rng.uniform(g["z"][0], g["z"][1], n)
    f = sp.lambdify((SX, SZ), sp.solve(case.interfaces[name].level_set, SY)[0], "numpy")
    Ys = np.broadcast_to(f(Xs, Zs), Xs.shape).astype(float)
    return Xs, Ys, Zs, rng.uniform(*t_range, n)


# --------------------------------------------------------------------------------------
# the independent check


@pytest.mark.parametrize("which", ["cubes", "balanced", "cubes_viscous"])
@pytest.mark.parametrize("where", ["A", "B"])
def test_volume_sources(which, where, request):
    case = request.getfixturevalue(which)
    t_range, hX, ht = STEPS[which]
    L = case.spec.geometry["x"][1]
    model = Model(case, hX * L, ht)
    rng = np.random.default_rng(21)
    pts = _volume_points(case, where, rng, 20, t_range)
    eqs, _ = model.volume(where, *pts)
    grouped = case.sources(*pts, where)
    for key, terms in eqs.items():
        err, scale = compare(case.source(key, *pts, where), terms)
        assert err < TOL, (key, where, err, {k: np.abs(v).max() for k, v in terms.items()})
        if which == "balanced":   # every term matters there
            for name, v in terms.items():
                assert np.abs(v).max() > 1e-3 * scale, (key, name)
        # one pass for all sources: the same numbers up to round-off of the largest term
        np.testing.assert_allclose(grouped[key], case.source(key, *pts, where), rtol=0,
                                   atol=1e-12 * scale)


@pytest.mark.parametrize("which", ["cubes", "balanced", "cubes_viscous"])
def test_interface_sources(which, request):
    case = request.getfixturevalue(which)
    t_range, hX, ht = STEPS[which]
    L = case.spec.geometry["x"][1]
    model = Model(case, hX * L, ht)
    rng = np.random.default_rng(22)
    (name,) = case.interfaces
    pts = _interface_points(case, name, rng, 20, t_range)
    terms, m = model.interface(name, *pts)
    np.testing.assert_allclose(case.exact("m", *pts, name), m, rtol=0, atol=1e-9)
    np.testing.assert_allclose((m ** 2).sum(0), 1.0, rtol=1e-14)
    for key, tt in terms.items():
        err, scale = compare(case.source(key, *pts, name), tt)
        assert err < TOL, (key, err, {k: np.abs(v).max() for k, v in tt.items()})
    grouped = case.sources(*pts, name)
    for key in terms:
        np.testing.assert_allclose(grouped[key], case.source(key, *pts, name),
                                   rtol=1e-12, atol=1e-12 * np.abs(grouped[key]).max())


@pytest.mark.parametrize("which", ["cubes", "balanced", "cubes_viscous"])
@pytest.mark.parametrize("where", ["A", "B"])
def test_exact_fields_against_kinematics(which, where, request):
    """T_f, T_s, J and the reference gradients against this module's own 3D kinematics and
    constitutive laws; the Darcy velocity against its construction."""
    case = request.getfixturevalue(which)
    t_range, hX, ht = STEPS[which]
    L = case.spec.geometry["x"][1]
    model = Model(case, hX * L, ht)
    rng = np.random.default_rng(23)
    pts = _volume_points(case, where, rng, 20, t_range)
    q = model.local(where, *pts)
    for field, key in [("T_f", "T_f"), ("T_s", "T_s"), ("J", "J"), ("v_s", "v_s"),
                       ("grad_u_s", "Gu"), ("grad_p", "Gp"), ("grad_v_f", "Gv")]:
        ex = case.exact(field, *pts, where)
        assert np.abs(ex - q[key]).max() <= 1e-8 * np.abs(ex).max(), field
    sub = case.spec.subdomains[where]
    if sub.v_f is None:     # `eq: mms vfe`: v_f = v_s - (phi_f/gamma) grad_x p
        mat_ = case.materials[where]
        kappa = sub.darcy_kappa if sub.darcy_kappa is not None else mat_.kappa_s
        v = q["v_s"] - kappa / (mat_.mu_D * q["phi_f"]) * q["grad_x_p"]
        assert np.abs(q["v"] - v).max() <= 1e-8 * np.abs(v).max()


def test_cubes_viscous_keeps_the_fields_of_cjg_two_cubes(cubes, cubes_viscous):
    """``cjg-two-cubes-viscous``: the exact fields of ``cjg-two-cubes`` (v_f built with the
    paper's permeabilities, ``darcy_kappa``) and kappa_s = 1e-2 m^2 in both cubes, so the
    fluid sources differ (the drag no longer balances the pressure gradient)."""
    rng = np.random.default_rng(26)
    for where in ("A", "B"):
        assert cubes_viscous.materials[where].kappa_s == 1e-2
        pts = _volume_points(cubes, where, rng, 20, (0.05, 0.25))
        for key in VOLUME_FIELDS:
            np.testing.assert_array_equal(cubes_viscous.exact(key, *pts, where),
                                          cubes.exact(key, *pts, where), err_msg=key)
        a = cubes.source("fluid_momentum", *pts, where)
        b = cubes_viscous.source("fluid_momentum", *pts, where)
        assert np.abs(a - b).max() > 0.5 * np.abs(a).max(), where


def test_finite_differences_converge(cubes):
    """The FD model itself: halving the steps cuts the deviation by ~2^4."""
    rng = np.random.default_rng(24)
    pts = _volume_points(cubes, "A", rng, 8, (0.05, 0.25))
    errs = []
    for h in (8e-3, 4e-3):
        eqs, _ = Model(cubes, h * 1e-2, h).volume("A", *pts)
        errs.append(compare(cubes.source("mixture_momentum", *pts, "A"),
                            eqs["mixture_momentum"])[0])
    assert 8 < errs[0] / errs[1] < 40, errs


def test_cubes_is_genuinely_3d_and_large(cubes):
    """Nonzero sources (every component) in both cubes and on S, J of order one but far
    from one, and fields that vary along Z."""
    rng = np.random.default_rng(25)
    for where in ("A", "B"):
        pts = _volume_points(cubes, where, rng, 200, (0.9, 1.0))
        J = cubes.exact("J", *pts, where)
        assert 0.1 < J.min() < 0.5 and 1.5 < J.max() < 2.0, (J.min(), J.max())
        for key, v in cubes.sources(*pts, where).items():
            assert np.all(np.abs(v).max(axis=-1) > 0), key
        X, Y, Z, t = pts
        dz = cubes.exact("u_s", X, Y, Z + 1e-3, t, where) - cubes.exact("u_s", *pts, where)
        assert np.all(np.abs(dz).max(axis=-1) > 1e-5), "u_s does not vary along Z"
    pts = _interface_points(cubes, "S", rng, 200, (0.1, 1.0))
    for key, v in cubes.sources(*pts, "S").items():
        assert np.all(np.abs(v).max(axis=-1) > 0), key


# --------------------------------------------------------------------------------------
# the 3D API


def test_dimension_and_shapes(cubes, paper_case):
    assert cubes.dim == 3 and cubes.spec.dim == 3 and cubes.coordinates == ("X", "Y", "Z")
    assert paper_case.dim == 2 and paper_case.spec.dim == 2
    assert cubes.origin == "generated"
    X0 = np.full((2, 3), 1e-3)
    shapes = {"u_s": (3,), "v_s": (3,), "v_f": (3,), "p": (), "grad_u_s": (3, 3),
              "grad_v_f": (3, 3), "grad_p": (3,), "J": (), "T_f": (3, 3), "T_s": (3, 3)}
    assert set(shapes) == set(VOLUME_FIELDS)
    for key, shape in shapes.items():
        assert cubes.exact(key, X0, 2e-3, 3e-3, 0.1, "A").shape == shape + (2, 3), key
        assert cubes.exact(key, 1e-3, 2e-3, 3e-3, 0.1, "B").shape == shape, key
    for key, shape in {"iota": (), "m": (3,)}.items():
        assert key in INTERFACE_FIELDS
        assert cubes.exact(key, X0, 1e-2, 3e-3, 0.1, "S").shape == shape + (2, 3), key
    src = {"mixture_momentum": (3,), "fluid_momentum": (3,), "mass": ()}
    for key, shape in src.items():
        assert cubes.source(key, X0, 2e-3, 3e-3, 0.1, "A").shape == shape + (2, 3), key
    for key, v in cubes.sources(X0, 1e-2, 3e-3, 0.1, "S").items():
        assert v.shape == ((2, 3) if key == "interface_mass" else (3, 2, 3)), key
    assert set(cubes.sources(X0, 1e-2, 3e-3, 0.1, "S")) == set(INTERFACE_SOURCES)


def test_wrong_number_of_coordinates(cubes, paper_case):
    with pytest.raises(TypeError, match=r"'cjg-two-cubes' is 3D and takes "
                       r"\(X, Y, Z, t, where\).*2 coordinate\(s\) given"):
        cubes.exact("p", 1e-3, 2e-3, 0.1, "A")
    with pytest.raises(TypeError, match="3D"):
        cubes.source("mass", 1e-3, 2e-3, 0.1, "A")
    with pytest.raises(TypeError, match="3D"):
        cubes.sources(1e-3, 2e-3, 0.1, "A")
    with pytest.raises(TypeError, match=r"is 2D and takes \(X, Y, t, where\)"):
        paper_case.exact("p", 1e-3, 2e-3, 3e-3, 0.1, "A")
    with pytest.raises(KeyError, match="unknown quantity"):
        cubes.exact("nope", 1e-3, 2e-3, 3e-3, 0.1, "A")
    with pytest.raises(KeyError, match="not defined on 'S'"):
        cubes.exact("p", 1e-3, 2e-3, 3e-3, 0.1, "S")


def _cubes_text():
    return (CASES_DIR / "cjg-two-cubes.toml").read_text()


@pytest.mark.parametrize("old, new, pieces", [
    ('u_Z = "-u_o*(1 - cos(pi*t/t_o))*sin(pi*(X + Y + Z)/L)/2"', "", ["fields.u_Z", "missing"]),
    ('z = ["0", "L"]', 'z = ["L", "0"]', ["geometry.z"]),
    ('z = ["0", "L"]', 'z = ["0"]', ["geometry.z", "z0, z1"]),
    ('level_set = "Y - L"', 'level_set = "Y - L - w"', ["interfaces.S.level_set", "'w'"]),
])
def test_bad_3d_case(old, new, pieces):
    text = _cubes_text()
    assert text.count(old) == 1
    with pytest.raises(CaseError) as exc:
        parse_case(text.replace(old, new), source="bad3d.toml")
    for piece in pieces:
        assert piece in str(exc.value), (piece, str(exc.value))


def test_2d_case_refuses_3d_fields():
    text = (CASES_DIR / "cjg-two-squares.toml").read_text()
    with pytest.raises(CaseError, match="fields.u_Z: given, but the case is 2D"):
        parse_case(text.replace('[fields]', '[fields]\nu_Z = "0"'), source="bad.toml")
    with pytest.raises(CaseError, match="unknown name 'Z'"):
        parse_case(text.replace('level_set = "Y - L"', 'level_set = "Y - L + Z"'),
                   source="bad.toml")
    with pytest.raises(CaseError, match="parameters.Z: reserved name"):
        parse_case(_cubes_text().replace("[parameters]", "[parameters]\nZ = 1"),
                   source="bad3d.toml")


# --------------------------------------------------------------------------------------
# a Z-independent 3D case with u_Z = 0: the paper's 2D case extruded


def test_extruded_case_has_no_z_components(extruded):
    """No z dependence and u_Z = 0: the z components of every momentum source (volume and
    interface), of u_s, v_f and m, and the xz, yz stresses vanish."""
    rng = np.random.default_rng(26)
    for where in ("A", "B"):
        pts = _volume_points(extruded, where, rng, 30, (0.05, 0.25))
        src = extruded.sources(*pts, where)
        for key in ("mixture_momentum", "fluid_momentum"):
            v = src[key]
            assert np.abs(v[2]).max() <= 1e-12 * np.abs(v[:2]).max(), key
        for key in ("u_s", "v_s", "v_f", "grad_p"):
            v = extruded.exact(key, *pts, where)
            assert np.abs(v[2]).max() <= 1e-12 * np.abs(v[:2]).max(), key
        for key in ("T_s", "T_f", "grad_u_s", "grad_v_f"):
            v = extruded.exact(key, *pts, where)
            off = np.abs(np.concatenate([v[:2, 2], v[2, :2]])).max()
            assert off <= 1e-12 * np.abs(v).max(), key
    pts = _interface_points(extruded, "S", rng, 30, (0.05, 0.25))
    for key, v in extruded.sources(*pts, "S").items():
        if key != "interface_mass":
            assert np.abs(v[2]).max() <= 1e-12 * np.abs(v[:2]).max(), key
    m = extruded.exact("m", *pts, "S")
    assert np.abs(m[2]).max() <= 1e-14


def test_extruded_case_equals_plane_strain(extruded, paper_case):
    """With F_zz = 1 the 3D invariant tr C = tr C_2D + 1 is the plane-strain one, so the
    3D neo-Hookean stress restricted to the plane is the plane-strain stress: every
    in-plane source and field of the extruded case equals that of ``cjg-two-squares``
    (different code: only round-off differs), and T_s,zz is the plane-strain out-of-plane
    stress ``phi_Rs mu_Re J^-5/3 (1 - (tr B_2D + 1)/3) - phi_s p``."""
    rng = np.random.default_rng(27)
    for where in ("A", "B"):
        X, Y, Z, t = _volume_points(extruded, where, rng, 30, (0.05, 0.25))
        s3, s2 = extruded.sources(X, Y, Z, t, where), paper_case.sources(X, Y, t, where)
        for key in VOLUME_SOURCES:
            a, b = s3[key], s2[key]
            a = a if key == "mass" else a[:2]
            assert np.abs(a - b).max() <= 1e-10 * np.abs(b).max(), (key, where)
        for key in VOLUME_FIELDS:
            a, b = extruded.exact(key, X, Y, Z, t, where), paper_case.exact(key, X, Y, t, where)
            a = a[(slice(0, 2),) * (b.ndim - 1)] if b.ndim > 1 else a
            assert np.abs(a - b).max() <= 1e-10 * np.abs(b).max(), (key, where)
        mat_ = paper_case.materials[where]
        F = np.eye(2)[:, :, None] + paper_case.exact("grad_u_s", X, Y, t, where)
        J = paper_case.exact("J", X, Y, t, where)
        trB = (F ** 2).sum((0, 1))
        Tzz = (mat_.phi_Rs * mat_.mu_Re * J ** (-5 / 3) * (1 - (trB + 1) / 3)
               - mat_.phi_Rs / J * paper_case.exact("p", X, Y, t, where))
        Ts = extruded.exact("T_s", X, Y, Z, t, where)
        assert np.abs(Ts[2, 2] - Tzz).max() <= 1e-10 * np.abs(Tzz).max()
    X, Y, Z, t = _interface_points(extruded, "S", rng, 30, (0.05, 0.25))
    s3, s2 = extruded.sources(X, Y, Z, t, "S"), paper_case.sources(X, Y, t, "S")
    for key in INTERFACE_SOURCES:
        a, b = s3[key], s2[key]
        a = a if key == "interface_mass" else a[:2]
        assert np.abs(a - b).max() <= 1e-10 * np.abs(b).max(), key
