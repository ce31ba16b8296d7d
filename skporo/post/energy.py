"""Energy and dissipation (`prop: formal energy estimate`, `eq: Interior rate of dissipation`,
`eq: Surface Dissipation potential`), integrated on the reference configuration.

``E = int_{B(t)} (k_s + k_f + psi_s) dv`` [J/m] (per unit depth, plane strain) with
``k_a = 1/2 rho_a |v_a|^2`` and ``int psi_s dv = int phi_Rs Psi_hat dV``;
``D = int_{B(t)} (2 mu_f |D_f|^2 + 2 mu_B |D_f - D_s|^2 + mu_D phi_f^2/kappa_s |w|^2) dv
+ int_{S(t)} 1/2 mu_S |[[v_flt]]|^2 da`` [W/m].
"""

from __future__ import annotations

import numpy as np

from ..model import weakform as physics
from ..post.results import interface_sides


def energy_and_dissipation(solver, x, vs):
    """``(E, D)`` for the global state ``x`` with nodal solid velocity ``vs``."""
    pb = solver.problem
    E = D = 0.0
    for dom in solver.disc.domains:
        if dom.kind == "volume":
            mat = pb.materials[dom.name]
            u, Gu = dom.traces["u"].evaluate(x)
            v_s, Gvs = dom.traces["u"].evaluate(vs)
            v, Gv = dom.traces["v"].evaluate(x)
            kin = physics.Kinematics(u, Gu, 0.0, v_s, Gvs)
            s = physics.MixturePoint(kin, mat, v, Gv, 0.0, 0.0 * v)
            J = kin.J
            C = physics.mm(physics.T_(kin.F), kin.F)
            psi = 0.5 * mat.mu_Re * (J ** (-2.0 / 3.0) * (physics.tr(C) + 1.0) - 3.0)
            e = (0.5 * s.rho_s * physics.dot(v_s, v_s) + 0.5 * s.rho_f * physics.dot(v, v)) * J \
                + mat.phi_Rs * psi
            Df = physics.sym(kin.grad_x_vec(Gv))
            Ds = physics.sym(kin.grad_x_vec(Gvs))
            mu_f, mu_B = mat.mu_f_law(s.phi_f), mat.mu_B_law(s.phi_f)
            d = (2 * mu_f * (Df**2).sum((0, 1)) + 2 * mu_B * ((Df - Ds) ** 2).sum((0, 1))
                 + mat.drag * s.phi_f**2 * physics.dot(s.w, s.w)) * J
            E += np.sum(e * dom.dx)
            D += np.sum(d * dom.dx)
        elif dom.kind == "interface":
            mu_S = pb.interfaces[dom.name].mu_S
            vflt, _, N = interface_sides(solver, dom, x, vs)
            jump = vflt["+"] - vflt["-"]
            D += np.sum(0.5 * mu_S * physics.dot(jump, jump) * np.sqrt(physics.dot(N, N)) * dom.dx)
    return float(E), float(D)
