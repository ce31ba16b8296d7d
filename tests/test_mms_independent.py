"""Independent check of the manufactured sources: finite differences, numpy only.

Nothing from the symbolic pipeline is reused except the *exact fields* ``u_s``, ``v_f``,
``p`` and ``iota`` (the manufactured solution itself) and the case's parameters. From
those, this module rebuilds every strong-form operator of ``DESIGN.md`` §1 with its own
numpy kinematics and constitutive laws, taking all derivatives by 4th-order central
differences in X, Y and t, and computing divergences in the current configuration
through the Piola identity ``div_x T = J^-1 Div(J T F^-T)`` (the derivation uses the chain
rule ``dT_ij/dX_K Finv_Kj`` instead, so the two routes differ). The sources of the case
must agree to a small fraction of the largest term of each equation.
"""

from __future__ import annotations

import numpy as np
import pytest

import mms

# --------------------------------------------------------------------------------------
# finite differences (4th order, central)


def _shift(args, var, s):
    a = list(args)
    a[var] = a[var] + s
    return a


def d(f, var, h):
    """``df/d(var)`` (var = 0: X, 1: Y, 2: t) of an array-valued f(X, Y, t)."""
    def g(*args):
        return (f(*_shift(args, var, -2 * h)) - 8 * f(*_shift(args, var, -h))
                + 8 * f(*_shift(args, var, h)) - f(*_shift(args, var, 2 * h))) / (12 * h)
    return g


def d2(f, var, h):
    """``d^2 f / d(var)^2``."""
    def g(*args):
        return (-f(*_shift(args, var, -2 * h)) + 16 * f(*_shift(args, var, -h)) - 30 * f(*args)
                + 16 * f(*_shift(args, var, h)) - f(*_shift(args, var, 2 * h))) / (12 * h * h)
    return g


def grad(f, h):
    """Reference gradient: for f of shape (..., n) returns (..., 2, n), last-but-one index K."""
    fx, fy = d(f, 0, h), d(f, 1, h)
    return lambda *a: np.stack([fx(*a), fy(*a)], axis=-2)


# --------------------------------------------------------------------------------------
# small tensor helpers on (2, 2, n) arrays

def mat(A, B):
    return np.einsum("ikn,kjn->ijn", A, B)


def matvec(A, v):
    return np.einsum("ikn,kn->in", A, v)


def tr(A):
    return A[0, 0] + A[1, 1]


def T_(A):
    return np.swapaxes(A, 0, 1)


def det(A):
    return A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]


def inv(A):
    return np.array([[A[1, 1], -A[0, 1]], [-A[1, 0], A[0, 0]]]) / det(A)


def eye(n):
    return np.eye(2)[:, :, None] * np.ones(n)


# --------------------------------------------------------------------------------------
# the model, written again from DESIGN.md §1


class Model:
    """Strong-form operators of one case, from its exact u_s, v_f, p (and iota)."""

    def __init__(self, case, hX, ht):
        self.case, self.hX, self.ht = case, hX, ht

    def fields(self, where):
        c = self.case
        return (lambda X, Y, t: c.exact("u_s", X, Y, t, where),
                lambda X, Y, t: c.exact("v_f", X, Y, t, where),
                lambda X, Y, t: c.exact("p", X, Y, t, where))

    def local(self, where, X, Y, t):
        """Pointwise quantities (no divergence) on subdomain ``where``."""
        mat_ = self.case.materials[where]
        hX, ht = self.hX, self.ht
        U, V, P = self.fields(where)
        n = np.size(X)
        q = {}
        q["u"] = U(X, Y, t)
        q["v_s"] = v_s = d(U, 2, ht)(X, Y, t)
        q["a_s"] = d2(U, 2, ht)(X, Y, t)
        q["Gu"] = Gu = grad(U, hX)(X, Y, t)
        Gvs = grad(d(U, 2, ht), hX)(X, Y, t)
        q["v"] = v = V(X, Y, t)
        q["Gv"] = Gv = grad(V, hX)(X, Y, t)
        dtv = d(V, 2, ht)(X, Y, t)
        q["p"] = p = P(X, Y, t)
        q["Gp"] = Gp = grad(P, hX)(X, Y, t)
        I = eye(n)
        q["F"] = F = I + Gu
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
        # neo-Hookean, plane strain: Psi = mu/2 (J^-2/3 (tr C + 1) - 3) gives
        # T_e = 2 phi_Rs J^-1 F dPsi/dC F^T = phi_Rs mu J^-5/3 (B - (tr B + 1)/3 I)
        B = mat(F, T_(F))
        q["T_e"] = T_e = mat_.phi_Rs * mat_.mu_Re * J ** (-5 / 3) * (B - (tr(B) + 1) / 3 * I)
        q["T_sv"] = T_sv = 2 * mu_B * (Ds - Df)
        q["T_fv"] = T_fv = 2 * mu_f * Df + 2 * mu_B * (Df - Ds)
        q["T_s"] = -phi_s * p * I + T_e + T_sv
        q["T_f"] = -phi_f * p * I + T_fv
        gamma = 0.0 if mat_.mu_D == 0 else mat_.mu_D * phi_f ** 2 / mat_.kappa_s
        q["f_f"] = -gamma * w
        q["a_f"] = dtv + matvec(Lf, w)
        q["rho_s"] = mat_.rho_s * phi_s
        q["rho_f"] = mat_.rho_f * phi_f
        q["w"] = w
        return q

    def div_x_tensor(self, where, key, X, Y, t):
        """``div_x T`` of the local tensor ``key`` by the Piola identity (FD in X, Y)."""
        def piola(X, Y, t):
            q = self.local(where, X, Y, t)
            return q["J"] * mat(q[key], T_(q["Finv"]))
        q = self.local(where, X, Y, t)
        dP = grad(piola, self.hX)(X, Y, t)           # [i, j, K, n] = d P_ij / d X_K
        return (dP[:, 0, 0] + dP[:, 1, 1]) / q["J"]

    def div_x_vector(self, where, fn, X, Y, t):
        def piola(X, Y, t):
            q = self.local(where, X, Y, t)
            return q["J"] * matvec(q["Finv"], fn(q))
        q = self.local(where, X, Y, t)
        dP = grad(piola, self.hX)(X, Y, t)           # [K, K', n]
        return (dP[0, 0] + dP[1, 1]) / q["J"]

    def volume(self, where, X, Y, t):
        """Each equation as a dict of its terms (summing to the residual)."""
        q = self.local(where, X, Y, t)
        div = {k: self.div_x_tensor(where, k, X, Y, t) for k in ("T_e", "T_sv", "T_fv")}
        mixture = {"rho_s a_s": q["rho_s"] * q["a_s"], "rho_f a_f": q["rho_f"] * q["a_f"],
                   "grad p": q["grad_x_p"], "-div T_e": -div["T_e"],
                   "-div T_sv": -div["T_sv"], "-div T_fv": -div["T_fv"]}
        fluid = {"rho_f a_f": q["rho_f"] * q["a_f"], "phi_f grad p": q["phi_f"] * q["grad_x_p"],
                 "-div T_fv": -div["T_fv"], "-f_f": -q["f_f"]}
        mass = {"div v_s": self.div_x_vector(where, lambda q: q["v_s"], X, Y, t),
                "div v_flt": self.div_x_vector(where, lambda q: q["v_flt"], X, Y, t)}
        return {"mixture_momentum": mixture, "fluid_momentum": fluid, "mass": mass}, q

    def interface(self, name, X, Y, t):
        c = self.case
        itf = c.interfaces[name]
        qm = self.local(itf.minus, X, Y, t)
        qp = self.local(itf.plus, X, Y, t)
        iota = c.exact("iota", X, Y, t, name)
        # reference normal from the level set, by finite differences
        import sympy as sp

        from mms.derive import X as SX
        from mms.derive import Y as SY
        ls = sp.lambdify((SX, SY), itf.level_set, "numpy")
        def lsf(X, Y, t):
            return np.broadcast_to(np.asarray(ls(X, Y), float), np.shape(X)) + 0 * t

        g = grad(lsf, self.hX)(X, Y, t)
        m_s = g / np.sqrt((g ** 2).sum(0))
        # Nanson (F, J are continuous across S: take the minus side's)
        N = qm["J"] * matvec(T_(qm["Finv"]), m_s)
        m = N / np.sqrt((N ** 2).sum(0))
        jump_vflt = qp["v_flt"] - qm["v_flt"]

        def flux(q):
            return {"rho_f w (w.m)": q["rho_f"] * q["w"] * (q["w"] * m).sum(0),
                    "-T_s m": -matvec(q["T_s"], m), "-T_f m": -matvec(q["T_f"], m)}

        def fluid(q):
            k_f = q["rho_f"] * (q["v"] ** 2).sum(0) / 2
            dd = q["rho_f"] * (q["w"] * m).sum(0)
            return {"k_f m": k_f * m, "-d v": -dd * q["v"], "phi_f iota m": q["phi_f"] * iota * m,
                    "T_f m": matvec(q["T_f"], m),
                    "-phi_f mu_S [[v_flt]]/2": -q["phi_f"] * itf.mu_S * jump_vflt / 2}

        fm, fp = flux(qm), flux(qp)
        mixture = {**{k + "+": v for k, v in fp.items()}, **{k + "-": -v for k, v in fm.items()}}
        terms = {"interface_mass": {"v_flt+ . m": (qp["v_flt"] * m).sum(0),
                                    "-v_flt- . m": -(qm["v_flt"] * m).sum(0)},
                 "interface_mixture": mixture,
                 "interface_fluid_minus": fluid(qm), "interface_fluid_plus": fluid(qp)}
        return terms, m, qm, qp


def compare(source, terms):
    """Max deviation of ``source`` from the sum of ``terms``, relative to the largest term."""
    total = sum(terms.values())
    scale = max(np.abs(v).max() for v in terms.values())
    return np.abs(source - total).max() / scale, scale


# --------------------------------------------------------------------------------------
# the tests

#: A case in which every term of every equation has a comparable size (unit-free
#: parameters, moderate deformation), with a curved interface, an explicit fluid velocity
#: that also depends on the reference coordinates (B), a Darcy velocity (A) and
#: different parameters on the two sides.
BALANCED = """
name = "balanced"
[parameters]
a = 0.05
[geometry]
x = [0, 1]
y = [0, 1, 2]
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
level_set = "Y - 1 - 0.1*sin(pi*X)"
mu_S = 0.7
iota = "0.5*(1 + t)*cos(x)*sin(y)"
[fields]
u_X = "a*t*sin(X + 2*Y)*(1 + X)"
u_Y = "a*t**2*cos(2*X - Y)"
[fields.A]
p = "(1 + t)*sin(x)*cos(2*y)"
v_f = "darcy"
[fields.B]
p = "cos(x - y)*exp(-t)"
v_f = "explicit"
v_f_x = "0.2*X*cos(y) + 0.1*t"
v_f_y = "0.1*sin(x + Y)"
"""

#: relative to the largest term of each equation (the FD error is ~1e-10)
TOL = 1e-8


@pytest.fixture(scope="module")
def paper():
    return mms.load("cjg-two-squares")


@pytest.fixture(scope="module")
def balanced():
    return mms.loads(BALANCED, source="balanced.toml")


def _volume_points(case, where, rng, n, t_range):
    g = case.spec.geometry
    j = g["subdomains"].index(where)
    return (rng.uniform(g["x"][0], g["x"][1], n), rng.uniform(g["y"][j], g["y"][j + 1], n),
            rng.uniform(*t_range, n))


def _interface_points(case, name, rng, n, t_range):
    import sympy as sp

    from mms.derive import X as SX
    from mms.derive import Y as SY
    g = case.spec.geometry
    Xs = rng.uniform(g["x"][0], g["x"][1], n)
    ls = case.interfaces[name].level_set
    # the level sets used here are of the form Y - f(X)
    f = sp.lambdify(SX, sp.solve(ls, SY)[0], "numpy")
    return Xs, np.broadcast_to(f(Xs), Xs.shape).astype(float), rng.uniform(*t_range, n)


#: time range, relative spatial step (of L), time step [s]: round-off grows like h^-3
#: (derivatives nested three deep), truncation like h^4
CASES = {"paper": ((0.05, 0.25), 1e-3, 1e-3), "balanced": ((0.2, 0.8), 2e-3, 2e-3)}


@pytest.mark.parametrize("which", ["paper", "balanced"])
@pytest.mark.parametrize("where", ["A", "B"])
def test_volume_sources(which, where, request):
    case = request.getfixturevalue(which)
    t_range, hX, ht = CASES[which]
    L = case.spec.geometry["x"][1]
    model = Model(case, hX * L, ht)
    rng = np.random.default_rng(11)
    X, Y, t = _volume_points(case, where, rng, 25, t_range)
    eqs, _ = model.volume(where, X, Y, t)
    for key, terms in eqs.items():
        err, scale = compare(case.source(key, X, Y, t, where), terms)
        assert err < TOL, (key, where, err, {k: np.abs(v).max() for k, v in terms.items()})
        if which == "balanced":   # every term matters there
            for name, v in terms.items():
                assert np.abs(v).max() > 1e-3 * scale, (key, name)


@pytest.mark.parametrize("which", ["paper", "balanced"])
def test_interface_sources(which, request):
    case = request.getfixturevalue(which)
    t_range, hX, ht = CASES[which]
    L = case.spec.geometry["x"][1]
    model = Model(case, hX * L, ht)
    rng = np.random.default_rng(12)
    (name,) = case.interfaces
    X, Y, t = _interface_points(case, name, rng, 25, t_range)
    terms, m, _, _ = model.interface(name, X, Y, t)
    np.testing.assert_allclose(case.exact("m", X, Y, t, name), m, rtol=0, atol=1e-9)
    np.testing.assert_allclose((m ** 2).sum(0), 1.0, rtol=1e-14)
    for key, tt in terms.items():
        err, scale = compare(case.source(key, X, Y, t, name), tt)
        assert err < TOL, (key, err, {k: np.abs(v).max() for k, v in tt.items()})
    grouped = case.sources(X, Y, t, name)
    for key in terms:
        np.testing.assert_allclose(grouped[key], case.source(key, X, Y, t, name),
                                   rtol=1e-12, atol=1e-12 * np.abs(grouped[key]).max())


@pytest.mark.parametrize("which", ["paper", "balanced"])
@pytest.mark.parametrize("where", ["A", "B"])
def test_exact_fields_against_kinematics(which, where, request):
    """T_f, T_s, J and the reference gradients of the case against this module's own
    kinematics and constitutive laws; the Darcy velocity against its construction."""
    case = request.getfixturevalue(which)
    t_range, hX, ht = CASES[which]
    L = case.spec.geometry["x"][1]
    model = Model(case, hX * L, ht)
    rng = np.random.default_rng(13)
    X, Y, t = _volume_points(case, where, rng, 25, t_range)
    q = model.local(where, X, Y, t)
    for field, key in [("T_f", "T_f"), ("T_s", "T_s"), ("J", "J"), ("v_s", "v_s"),
                       ("grad_u_s", "Gu"), ("grad_p", "Gp"), ("grad_v_f", "Gv")]:
        ex = case.exact(field, X, Y, t, where)
        assert np.abs(ex - q[key]).max() <= 1e-8 * np.abs(ex).max(), field
    sub = case.spec.subdomains[where]
    if sub.v_f is None:     # `eq: mms vfe`: v_f = v_s - (phi_f/gamma) grad_x p
        mat_ = case.materials[where]
        kappa = sub.darcy_kappa if sub.darcy_kappa is not None else mat_.kappa_s
        v = q["v_s"] - kappa / (mat_.mu_D * q["phi_f"]) * q["grad_x_p"]
        assert np.abs(q["v"] - v).max() <= 1e-8 * np.abs(v).max()


def test_finite_differences_converge(paper):
    """The FD model itself: halving the steps cuts the deviation by ~2^4."""
    rng = np.random.default_rng(14)
    X, Y, t = _volume_points(paper, "A", rng, 10, (0.05, 0.25))
    errs = []
    for h in (8e-3, 4e-3):
        eqs, _ = Model(paper, h * 1e-2, h).volume("A", X, Y, t)
        errs.append(compare(paper.source("mixture_momentum", X, Y, t, "A"),
                            eqs["mixture_momentum"])[0])
    assert 8 < errs[0] / errs[1] < 40, errs
