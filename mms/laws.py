"""Constitutive laws of the mixture, written once in sympy (`sec: CRF`).

Each law is a small, replaceable function of sympy objects. They are used by
:mod:`mms.derive` to build the strong equations; the solver (:mod:`skporo`) has its own,
independent numpy implementation, so that the manufactured-solution study checks one
against the other.

Units: stresses [Pa], viscosities [Pa s], permeability [m^2].
"""

from __future__ import annotations

import sympy as sp


def neo_hookean_plane_strain(F: sp.Matrix, phi_Rs, mu_Re) -> sp.Matrix:
    r"""Elastic Cauchy stress of the solid in the mixture, plane strain (`eq: 1PK and Cauchy stress`).

    .. math::
        \hat\Psi = \tfrac12 \mu_{Re} (\bar I_1 - 3), \quad \bar I_1 = J^{-2/3} I_1,\quad
        T_s^e = 2 \phi_{Rs} J^{-1} F \frac{\partial \hat\Psi}{\partial C} F^T

    with the out-of-plane stretch equal to one (``C33 = 1``). The derivative is taken
    symbolically with respect to the entries of ``C``; no volumetric term (the mixture is
    incompressible through the pore pressure).
    """
    c = sp.Matrix(2, 2, sp.symbols("c11 c12 c21 c22"))
    I1 = c.trace() + 1
    J = sp.sqrt(c.det())
    psi = sp.Rational(1, 2) * mu_Re * (J ** sp.Rational(-2, 3) * I1 - 3)
    dpsi = sp.Matrix(2, 2, lambda i, j: sp.diff(psi, c[i, j]))
    C = F.T * F
    dpsi = dpsi.subs({c[i, j]: C[i, j] for i in range(2) for j in range(2)}, simultaneous=True)
    JF = F.det()
    return 2 * phi_Rs / JF * F * dpsi * F.T


def fluid_viscosity(phi_f, mu_f_bar):
    r"""Fluid viscosity in the mixture, :math:`\mu_f = \bar\mu_f \phi_f^2` [Pa s]."""
    return mu_f_bar * phi_f**2


def brinkman_viscosity(phi_f, mu_B_bar):
    r"""Brinkman viscosity, :math:`\mu_B = \bar\mu_B \phi_f^2` [Pa s] (zero where there is no solid)."""
    return mu_B_bar * phi_f**2


def darcy_coefficient(phi_f, mu_D, kappa_s):
    r"""Darcy drag coefficient :math:`\gamma = \mu_D \phi_f^2 / \kappa_s` [Pa s / m^2]
    (`eq: pf and ff full form`), zero for a pure fluid (``mu_D = 0``)."""
    if mu_D == 0:
        return sp.Integer(0)
    return mu_D * phi_f**2 / kappa_s
