"""The material parameters of the model (`tab:mms-properties`) and their one check, shared by
:mod:`mms` and :mod:`skporo` (this module imports nothing of either)."""

from __future__ import annotations

import math
import numbers

#: Parameter name -> (unit, meaning), in the order of the paper's table.
MATERIAL_PARAMETERS = {
    "rho_s": ("kg/m^3", "true density of the solid"),
    "rho_f": ("kg/m^3", "true density of the fluid"),
    "mu_D": ("Pa s", "Darcy viscosity (0 for a pure fluid)"),
    "mu_B_bar": ("Pa s", "coefficient of the Brinkman viscosity mu_B = mu_B_bar phi_f^2"),
    "mu_f_bar": ("Pa s", "coefficient of the fluid viscosity mu_f = mu_f_bar phi_f^2"),
    "phi_Rs": ("-", "referential solid volume fraction, in [0, 1); 0 is a pure fluid"),
    "kappa_s": ("m^2", "permeability (> 0 where there is solid)"),
    "mu_Re": ("Pa", "shear modulus of the neo-Hookean solid"),
}

#: Parameters that must be >= 0.
NONNEGATIVE = ("rho_s", "rho_f", "mu_D", "mu_B_bar", "mu_f_bar", "mu_Re")


def check_material(mat, where: str) -> None:
    """Raise ``ValueError`` naming ``where`` and the parameter unless every entry of
    :data:`MATERIAL_PARAMETERS` (attributes of ``mat``) is a finite real number in range."""
    for name in MATERIAL_PARAMETERS:
        val = getattr(mat, name)
        if isinstance(val, bool) or not isinstance(val, numbers.Real):
            raise ValueError(f"material {where!r}: {name} = {val!r} is not a real number")
        if not math.isfinite(val):
            raise ValueError(f"material {where!r}: {name} = {val} is not finite")
    if not 0.0 <= mat.phi_Rs < 1.0:
        raise ValueError(f"material {where!r}: phi_Rs = {mat.phi_Rs} must lie in [0, 1)")
    if mat.phi_Rs > 0 and not mat.kappa_s > 0:
        raise ValueError(f"material {where!r}: kappa_s = {mat.kappa_s} must be > 0 where "
                         "there is solid (phi_Rs > 0)")
    for name in NONNEGATIVE:
        if not getattr(mat, name) >= 0:
            raise ValueError(f"material {where!r}: {name} = {getattr(mat, name)} "
                             "must be >= 0")
