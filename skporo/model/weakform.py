"""Pointwise physics of `eq: Abstract FEM mixture`, in numpy.

Every function here works on arrays of quadrature-point values (trailing axes
``(..., ne, nq)``) and is written so that complex inputs propagate derivatives exactly
(complex-step differentiation builds the consistent Jacobian, see
:mod:`skporo.fem.assembly`): no ``abs``, no ``conj``, no branches on values.

An integrand receives the traces of the unknowns, ``U[name] = (value, grad)`` with
``value`` of shape ``(ncomp, ne, nq)`` and ``grad`` ``(ncomp, 2, ne, nq)`` (reference
gradients, ``Grad = d/dX``), and returns, per test field, the coefficients of the test
function's value and reference gradient: ``R = sum_q dx (c_val . phi + c_grad : Grad phi)``.
All integrals are over the reference configuration ``B_s`` (Nanson and ``dv = J dV``).

Notation: ``F = I + Grad u``, ``J = det F``, ``N = J F^{-T} n_s`` (area vector per unit
reference area), ``w = v - v_s``, ``v_flt = phi_f w``.
"""

from __future__ import annotations

import numpy as np


# -- tensor helpers on arrays shaped (2, 2, ...) ----------------------------------------
def det2(A):
    return A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]


def adj2(A):
    """Adjugate: ``adj(A) = det(A) A^{-1}``."""
    return np.array([[A[1, 1], -A[0, 1]], [-A[1, 0], A[0, 0]]])


def mm(A, B):
    return np.einsum("ik...,kj...->ij...", A, B)


def mv(A, b):
    return np.einsum("ik...,k...->i...", A, b)


def tr(A):
    return A[0, 0] + A[1, 1]


def sym(A):
    return 0.5 * (A + np.swapaxes(A, 0, 1))


def T_(A):
    return np.swapaxes(A, 0, 1)


def dot(a, b):
    return np.einsum("i...,i...->...", a, b)


def eye_like(x):
    one, zero = np.ones_like(x), np.zeros_like(x)
    return np.array([[one, zero], [zero, one]])


# -- kinematics and constitutive laws (`sec: Basics`, `sec: CRF`) ------------------------
class Kinematics:
    """``F, J, F^{-1}`` and the solid velocity at quadrature points.

    ``v_s = c u + h_vs`` and ``Grad v_s = c Grad u + h_Gvs`` (BDF with leading
    coefficient ``c`` [1/s] and history ``h``), ``a_s = c v_s + h_as``.
    """

    def __init__(self, u, Gu, c, h_vs, h_Gvs, h_as=None):
        self.F = eye_like(Gu[0, 0]) + Gu
        self.J = det2(self.F)
        self.Finv = adj2(self.F) / self.J
        self.v_s = c * u + h_vs
        self.Gv_s = c * Gu + h_Gvs
        self.a_s = None if h_as is None else c * self.v_s + h_as

    def grad_x(self, Gq):
        """Current gradient of a scalar from its reference gradient: ``F^{-T} Grad q``."""
        return mv(T_(self.Finv), Gq)

    def grad_x_vec(self, Gq):
        """Current gradient of a vector: ``Grad q F^{-1}``."""
        return mm(Gq, self.Finv)

    def piola(self, T):
        """``J T F^{-T}``: first Piola transform of a Cauchy-type stress."""
        return self.J * mm(T, T_(self.Finv))


def nanson(F, n_s):
    """``J F^{-T} n_s = cof(F) n_s`` (Nanson's formula, per unit reference area)."""
    return mv(T_(adj2(F)), n_s)


def neo_hookean_stress(F, J, phi_Rs, mu_Re):
    r"""Elastic Cauchy stress, plane strain (`eq: 1PK and Cauchy stress`):

    .. math:: T_s^e = \phi_{Rs} \mu_{Re} J^{-5/3} \bigl(B - \tfrac13 (\operatorname{tr} B + 1) I\bigr),
              \quad B = F F^T.
    """
    B = mm(F, T_(F))
    return phi_Rs * mu_Re * J ** (-5.0 / 3.0) * (B - (tr(B) + 1.0) / 3.0 * eye_like(J))


class MixturePoint:
    """Constitutive state of one subdomain at quadrature points (`sec: CRF`)."""

    def __init__(self, kin: Kinematics, mat, v, Gv, c, h_v):
        self.kin, self.mat = kin, mat
        J = kin.J
        self.phi_s = mat.phi_Rs / J
        self.phi_f = 1.0 - self.phi_s
        self.rho_s = mat.rho_s * self.phi_s
        self.rho_f = mat.rho_f * self.phi_f
        self.v = v
        self.w = v - kin.v_s
        self.v_flt = self.phi_f * self.w
        Lf = kin.grad_x_vec(Gv)
        Ls = kin.grad_x_vec(kin.Gv_s)
        Df, Ds = sym(Lf), sym(Ls)
        mu_f, mu_B = mat.mu_f_law(self.phi_f), mat.mu_B_law(self.phi_f)
        # `eq: solid viscous Cauchy stress`, `eq: viscous Cauchy stress of fluid in mixture`
        self.T_sv = 2.0 * mu_B * (Ds - Df)
        self.T_fv = 2.0 * mu_f * Df + 2.0 * mu_B * (Df - Ds)
        self.T_e = (neo_hookean_stress(kin.F, J, mat.phi_Rs, mat.mu_Re)
                    if mat.phi_Rs > 0 else 0.0 * Df)
        # Darcy drag f_f = -(mu_D phi_f^2 / kappa_s) w  (`eq: pf and ff full form`)
        self.f_f = -mat.drag * self.phi_f**2 * self.w
        # ALE fluid acceleration a_f = d_t v|_X + (Grad v F^{-1}) (v - v_s)
        self.a_f = (c * v + h_v) + mv(Lf, self.w)


# -- integrands ---------------------------------------------------------------------------
def bulk(U, C, mat, c):
    """Volume integrand of one subdomain (`eq: Abstract FEM mixture`, lines 1-3 and 7).

    Mixture momentum (test ``u``):
    ``J (rho_s a_s + rho_f a_f + grad_x p - s_mix) . u~ + J (T_e + T_sv + T_fv) F^{-T} : Grad u~``;
    fluid momentum (test ``v``):
    ``J (rho_f a_f + phi_f grad_x p - f_f - s_fluid) . v~ + J T_fv F^{-T} : Grad v~``;
    mass (test ``p``): ``-J (v_s + v_flt) . F^{-T} Grad p~ - J s_mass p~``.

    ``C`` holds the histories (``h_vs``, ``h_Gvs``, ``h_as``, ``h_v``) and the sources
    (``s_mix``, ``s_fluid``, ``s_mass``; per unit current volume, zero if absent).
    """
    u, Gu = U["u"]
    v, Gv = U["v"]
    _, Gp = U["p"]
    kin = Kinematics(u, Gu, c, C["h_vs"], C["h_Gvs"], C["h_as"])
    s = MixturePoint(kin, mat, v, Gv, c, C["h_v"])
    J = kin.J
    gp = kin.grad_x(Gp[0])
    r_u = J * (s.rho_s * kin.a_s + s.rho_f * s.a_f + gp - C.get("s_mix", 0.0))
    r_v = J * (s.rho_f * s.a_f + s.phi_f * gp - s.f_f - C.get("s_fluid", 0.0))
    P_u = kin.piola(s.T_e + s.T_sv + s.T_fv)
    P_v = kin.piola(s.T_fv)
    q = kin.v_s + s.v_flt
    r_p = -J * C.get("s_mass", 0.0) + 0.0 * J
    G_p = -J * mv(kin.Finv, q)
    return {"u": (r_u, P_u), "v": (r_v, P_v), "p": (r_p[None], G_p[None])}


def interface(U, C, mat_m, mat_p, mu_S, c):
    """Interface integrand on ``S_s`` (`eq: Abstract FEM mixture`, lines 4-6, 8-9).

    Minus side A, plus side B, ``m_s`` (in ``C``) from A into B, ``[[q]] = q+ - q-``:

    * mixture (test ``u``): ``[[rho_f w (w . N) + p N]] - g_mix |N|``;
    * fluid, each side (test ``v-``/``v+``):
      ``-+ (k_f N - rho_f v (w . N) + phi_f (iota - p) N - 1/2 phi_f mu_S [[v_flt]] |N|)``
      plus ``-g_minus |N|`` / ``+g_plus |N|``;
    * mass (test ``p-``/``p+``): ``-[[(v_s + v_flt) p~]] . N``;
    * multiplier (test ``iota``): ``[[v_flt]] . N - g_mass |N|``
      (`eq: mass balance jump condition`).
    """
    m_s = C["m_s"]
    side = {}
    for sgn, mat in (("-", mat_m), ("+", mat_p)):
        u, Gu = U["u" + sgn]
        kin = Kinematics(u, Gu, c, C["h_vs"], 0.0 * Gu)
        v = U["v" + sgn][0]
        p = U["p" + sgn][0][0]
        phi_f = 1.0 - mat.phi_Rs / kin.J
        N = nanson(kin.F, m_s)
        w = v - kin.v_s
        side[sgn] = dict(N=N, absN=np.sqrt(dot(N, N)), phi_f=phi_f, rho_f=mat.rho_f * phi_f,
                         v=v, w=w, v_flt=phi_f * w, p=p, v_s=kin.v_s)
    iota = U["iota"][0][0]
    a, b = side["-"], side["+"]
    jump = b["v_flt"] - a["v_flt"]

    def mixture_flux(s):
        return s["rho_f"] * s["w"] * dot(s["w"], s["N"]) + s["p"] * s["N"]

    def fluid_flux(s):
        k_f = 0.5 * s["rho_f"] * dot(s["v"], s["v"])
        return (k_f * s["N"] - s["rho_f"] * s["v"] * dot(s["w"], s["N"])
                + s["phi_f"] * (iota - s["p"]) * s["N"] - 0.5 * s["phi_f"] * mu_S * jump * s["absN"])

    zero = 0.0 * a["absN"]
    r_u = mixture_flux(b) - mixture_flux(a) - C.get("g_mix", 0.0) * a["absN"]
    r_vm = fluid_flux(a) - C.get("g_minus", 0.0) * a["absN"]
    r_vp = -fluid_flux(b) + C.get("g_plus", 0.0) * b["absN"]
    r_pm = dot(a["v_s"] + a["v_flt"], a["N"])
    r_pp = -dot(b["v_s"] + b["v_flt"], b["N"])
    r_i = dot(b["v_flt"], b["N"]) - dot(a["v_flt"], a["N"]) - C.get("g_mass", 0.0) * a["absN"]
    return {"u-": (r_u, None), "v-": (r_vm, None), "v+": (r_vp, None),
            "p-": ((r_pm + zero)[None], None), "p+": ((r_pp + zero)[None], None),
            "iota": ((r_i + zero)[None], None)}


def boundary(U, C, mat, c, fluid_traction=False, mixture_traction=False):
    """External-boundary integrand of one subdomain, outward reference normal ``n_s``.

    * mass flux (always, test ``p``): ``p~ (v_s + v_flt) . N`` (`eq: Abstract FEM mixture`,
      last term);
    * the natural term of the fluid momentum equation with the fluid's partial traction
      ``t_f = (-phi_f p I + T_f^v) n`` (test ``v``): ``-(t_f |N| + phi_f p N)``
      (``C['t_f']`` per unit current area, or a stress whose ``T N`` is taken);
    * the natural term of the mixture momentum equation with the total traction
      ``t = (T_s + T_f) n`` (test ``u``): ``-(t |N| + p N)``.

    ``t_f = 0`` / ``t = 0`` is the traction-free condition (it keeps the ``p N`` parts,
    which fix the pressure level); on Dirichlet parts the rows are condensed away.
    """
    u, Gu = U["u"]
    kin = Kinematics(u, Gu, c, C["h_vs"], 0.0 * Gu)
    v = U["v"][0]
    p = U["p"][0][0]
    phi_f = 1.0 - mat.phi_Rs / kin.J
    N = nanson(kin.F, C["n_s"])
    out = {"p": ((dot(kin.v_s + phi_f * (v - kin.v_s), N))[None], None)}
    absN = np.sqrt(dot(N, N))
    if fluid_traction:
        out["v"] = (-(_traction(C["t_f"], N, absN) + phi_f * p * N), None)
    if mixture_traction:
        out["u"] = (-(_traction(C["t"], N, absN) + p * N), None)
    return out


def _traction(data, N, absN):
    """Traction times current area per reference area: ``t |N|`` or, for a stress, ``T N``."""
    data = np.asarray(data)
    return mv(data, N) if data.ndim == N.ndim + 1 else data * absN
