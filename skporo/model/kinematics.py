"""Kinematics at quadrature points (`sec: Basics`): deformation gradient, Jacobian, solid
velocity and acceleration from the BDF time level, Nanson's formula, fluid fraction.

Reference gradients ``Grad = d/dX`` on arrays ``(i, j, ne, nq)``; every integral is over
the reference configuration, so current quantities enter through ``F``: ``dv = J dV``,
``n da = J F^{-T} n_s dA``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..fem.tensors import cofactor, det, eye_like, inv, matmul, matvec, transpose

if TYPE_CHECKING:
    from ..typing import Values


def deformation_gradient(Gu: Values) -> Values:
    """``F = I + Grad u``."""
    return eye_like(Gu[0, 0], Gu.shape[0]) + Gu


def fluid_fraction(phi_Rs: float, J: Values) -> Values:
    """Current fluid volume fraction ``phi_f = 1 - phi_Rs / J`` (saturation; the solid is
    incompressible, ``phi_s J = phi_Rs``)."""
    return 1.0 - phi_Rs / J


def nanson(F: Values, n_s: Values) -> Values:
    """Area vector per unit reference area, ``N = J F^{-T} n_s = cof(F) n_s`` (Nanson's
    formula; ``|N|`` is the ratio of current to reference area)."""
    return matvec(cofactor(F), n_s)


class Kinematics:
    """``F``, ``J``, ``F^{-1}`` and the solid motion at quadrature points.

    With the BDF leading coefficient ``c`` [1/s] and the history parts ``h`` of the time
    level: ``v_s = c u + h_vs``, ``Grad v_s = c Grad u + h_Gvs``, ``a_s = c v_s + h_as``
    (``h_as = None``: no acceleration needed).
    """

    def __init__(self, u: Values, Gu: Values, c: float, h_vs: Values | float,
                 h_Gvs: Values | float, h_as: Values | float | None = None) -> None:
        self.F = deformation_gradient(Gu)
        self.J = det(self.F)
        self.Finv = inv(self.F)
        self.v_s = c * u + h_vs
        self.Gv_s = c * Gu + h_Gvs
        self.a_s = None if h_as is None else c * self.v_s + h_as

    def grad_x(self, Gq: Values) -> Values:
        """Current gradient of a scalar from its reference gradient: ``F^{-T} Grad q``."""
        return matvec(transpose(self.Finv), Gq)

    def grad_x_vec(self, Gq: Values) -> Values:
        """Current gradient of a vector: ``Grad q F^{-1}``."""
        return matmul(Gq, self.Finv)

    def piola(self, T: Values) -> Values:
        """``J T F^{-T}``: first Piola transform of a Cauchy-type stress."""
        return self.J * matmul(T, transpose(self.Finv))
