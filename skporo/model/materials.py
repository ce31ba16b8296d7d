"""Materials and interface parameters (`tab:mms-properties`), SI units."""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

#: The numeric parameters of :class:`Material` (checked finite and in range).
NUMBERS = ("rho_s", "rho_f", "mu_D", "mu_B_bar", "mu_f_bar", "phi_Rs", "kappa_s", "mu_Re")


def _quadratic_law(bar):
    return lambda phi_f: bar * phi_f**2


@dataclass
class Material:
    """Constituent parameters of one subdomain.

    Parameters
    ----------
    rho_s, rho_f : float
        True densities of solid and fluid [kg/m^3].
    mu_D : float
        Darcy viscosity [Pa s] (zero for a pure fluid).
    mu_B_bar, mu_f_bar : float
        Coefficients of the default laws ``mu_B = mu_B_bar phi_f^2`` and
        ``mu_f = mu_f_bar phi_f^2`` [Pa s].
    phi_Rs : float
        Referential solid volume fraction [-], in [0, 1); 0 is a pure fluid.
    kappa_s : float
        Permeability [m^2] (> 0 where there is solid).
    mu_Re : float
        Shear modulus of the neo-Hookean solid [Pa].
    mu_f_law, mu_B_law : callable, optional
        ``phi_f -> viscosity`` [Pa s]; replace the default quadratic laws. Must accept
        complex arrays (the Jacobian is built by complex-step differentiation).
    """

    rho_s: float = 1e3
    rho_f: float = 1e3
    mu_D: float = 1e-2
    mu_B_bar: float = 1e-2
    mu_f_bar: float = 1e-2
    phi_Rs: float = 0.4
    kappa_s: float = 1e-9
    mu_Re: float = 1e3
    mu_f_law: Callable | None = None
    mu_B_law: Callable | None = None

    def __post_init__(self):
        if self.mu_f_law is None:
            self.mu_f_law = _quadratic_law(self.mu_f_bar)
        if self.mu_B_law is None:
            self.mu_B_law = _quadratic_law(self.mu_B_bar)

    def check(self, where: str) -> None:
        """Raise ``ValueError`` naming ``where`` and the parameter if it is not a finite
        real number or out of range, or if a viscosity law does not return finite values
        at the referential fluid fraction."""
        for name in NUMBERS:
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, numbers.Real):
                raise ValueError(f"material {where!r}: {name} = {val!r} is not a real number")
            if not math.isfinite(val):
                raise ValueError(f"material {where!r}: {name} = {val} is not finite")
        if not 0.0 <= self.phi_Rs < 1.0:
            raise ValueError(f"material {where!r}: phi_Rs = {self.phi_Rs} must lie in [0, 1)")
        if self.phi_Rs > 0 and not self.kappa_s > 0:
            raise ValueError(f"material {where!r}: kappa_s = {self.kappa_s} must be > 0 where "
                             "there is solid (phi_Rs > 0)")
        for name in ("rho_s", "rho_f", "mu_D", "mu_B_bar", "mu_f_bar", "mu_Re"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"material {where!r}: {name} = {getattr(self, name)} "
                                 "must be >= 0")
        phi_f = np.array([1.0 - self.phi_Rs])
        for name in ("mu_f_law", "mu_B_law"):
            law = getattr(self, name)
            if not callable(law):
                raise ValueError(f"material {where!r}: {name} must be callable")
            try:
                val = np.asarray(law(phi_f), dtype=float)
            except Exception as exc:
                raise ValueError(f"material {where!r}: {name}(phi_f = {phi_f[0]:g}) raised "
                                 f"{type(exc).__name__}: {exc}") from None
            if val.shape not in ((), (1,)) or not np.all(np.isfinite(val)):
                raise ValueError(f"material {where!r}: {name}(phi_f = {phi_f[0]:g}) gave "
                                 f"{val!r}, not one finite number per point")

    @property
    def drag(self):
        """``mu_D / kappa_s`` [Pa s/m^2]; the drag coefficient is ``drag * phi_f^2``."""
        return 0.0 if self.mu_D == 0 else self.mu_D / self.kappa_s

    @classmethod
    def from_mms(cls, m) -> Material:
        """From an :class:`mms.derive.Material`."""
        return cls(**{k: getattr(m, k) for k in ("rho_s", "rho_f", "mu_D", "mu_B_bar",
                                                  "mu_f_bar", "phi_Rs", "kappa_s", "mu_Re")})
