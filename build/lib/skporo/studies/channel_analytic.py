"""Poiseuille flow over a rigid porous layer: the paper's "classic problem".

A pure-fluid channel ``0 < z < h1`` lies on a rigid porous layer ``-h2 < z < 0``; both walls
are fixed and a constant pressure gradient ``dp/dx = -G`` drives a steady flow along x.
With ``Z = z/h2`` and the velocity scale ``U = G h2**2 / mu_f_hat`` the fluxes obey

    V_u'' + 1 = 0                    on 0 < Z < H,
    delta**2 V_l'' - V_l + eta delta**2 = 0   on -1 < Z < 0,
    V_u(H) = 0,  V_l(-1) = 0,

closed at Z = 0 by either the paper's dissipative interface (interface viscosity ``mu_S``)

    V_u' = (gamma/2) (V_u - V_l),   V_l' = (gamma/2) eta (V_u - V_l),

or Hou et al.'s pseudo-no-slip condition ``V_u = V_l``, ``V_l' = eta V_u'`` (gamma -> inf).
``V_u = v_u/U`` is the channel velocity and ``V_l = phi_f v_l/U`` the porous layer's
*filtration* velocity (the "fluid flux" of the paper's figures): with this reading the
paper's equations follow exactly from our constitutive laws. See ``docs/channel.md`` for
the derivation and for where the paper's stated group definitions are loose.

Closed form (both interface models; ``C = cosh(1/delta)``, ``T = tanh(1/delta)``)::

    V_u = -Z**2/2 + a Z + b,   V_l = eta delta**2 + c cosh(Z/delta) + d sinh(Z/delta)
    a = (H**2/2 - eta delta**2 (1 - 1/C)) / (H + eta delta T + 2/gamma)
    b = H**2/2 - a H,   c = eta delta (a T - delta/C),   d = eta delta a

Hou et al.'s solution is the same with ``2/gamma -> 0``. The porous profile is evaluated in
an overflow-free form (ratios ``cosh(Z/delta)/C`` etc. written with decaying exponentials).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

Array = np.ndarray


# ---------------------------------------------------------------------------------------
# dimensionless closed forms
# ---------------------------------------------------------------------------------------
def _ratios(Z, delta):
    """cosh(Z/d)/C, sinh(Z/d)/C, sinh((Z+1)/d)/C, cosh((Z+1)/d)/C with C = cosh(1/d)."""
    Z = np.asarray(Z, dtype=float)
    den = 1.0 + np.exp(-2.0 / delta)
    az = np.abs(Z)
    e0 = np.exp((az - 1.0) / delta)
    e1 = np.exp(Z / delta)
    w = np.exp(-2.0 * (Z + 1.0) / delta)
    ch = e0 * (1.0 + np.exp(-2.0 * az / delta)) / den
    sh = np.sign(Z) * e0 * (1.0 - np.exp(-2.0 * az / delta)) / den
    return ch, sh, e1 * (1.0 - w) / den, e1 * (1.0 + w) / den


@dataclass(frozen=True)
class ChannelProfile:
    """Dimensionless flux profile ``V(Z)`` in the channel (upper) and porous layer (lower).

    Attributes
    ----------
    H, eta, delta, gamma : float
        Dimensionless groups (``gamma = inf`` for Hou et al.'s pseudo-no-slip condition).
    a, b, c, d : float
        Constants of ``V_u = -Z**2/2 + a Z + b`` and
        ``V_l = eta delta**2 + c cosh(Z/delta) + d sinh(Z/delta)``.
    upper, lower : callable
        ``V_u(Z)``, ``V_l(Z)`` (any array of Z; the formulas are analytic, so they may be
        evaluated slightly outside their layer, e.g. for finite differences).
    dupper, dlower : callable
        ``dV_u/dZ``, ``dV_l/dZ``.
    """

    H: float
    eta: float
    delta: float
    gamma: float
    a: float
    b: float
    c: float
    d: float
    upper: Callable[[Array], Array] = field(repr=False)
    lower: Callable[[Array], Array] = field(repr=False)
    dupper: Callable[[Array], Array] = field(repr=False)
    dlower: Callable[[Array], Array] = field(repr=False)

    @property
    def slip(self) -> float:
        """Jump of the filtration velocity at the interface, ``V_u(0) - V_l(0)``."""
        return self.b - self.eta * self.delta**2 - self.c


def _profile(H, eta, delta, gamma) -> ChannelProfile:
    H, eta, delta, gamma = float(H), float(eta), float(delta), float(gamma)
    if min(H, eta, delta, gamma) <= 0:
        raise ValueError("H, eta, delta, gamma must be positive")
    T = np.tanh(1.0 / delta)
    sech = 2.0 * np.exp(-1.0 / delta) / (1.0 + np.exp(-2.0 / delta))
    a = (0.5 * H**2 - eta * delta**2 * (1.0 - sech)) / (H + eta * delta * T + 2.0 / gamma)
    b = 0.5 * H**2 - a * H
    c = eta * delta * (a * T - delta * sech)
    d = eta * delta * a

    def upper(Z):
        Z = np.asarray(Z, dtype=float)
        return -0.5 * Z**2 + a * Z + b

    def dupper(Z):
        return -np.asarray(Z, dtype=float) + a

    def lower(Z):  # = eta d^2 (1 - cosh(Z/d)/C) + eta d a sinh((Z+1)/d)/C
        ch, _, sh1, _ = _ratios(Z, delta)
        return eta * delta**2 * (1.0 - ch) + eta * delta * a * sh1

    def dlower(Z):
        _, sh, _, ch1 = _ratios(Z, delta)
        return -eta * delta * sh + eta * a * ch1

    return ChannelProfile(H, eta, delta, gamma, a, b, c, d, upper, lower, dupper, dlower)


def paper_profile(H: float, eta: float, delta: float, gamma: float) -> ChannelProfile:
    """Closed-form solution with the paper's dissipative interface conditions.

    Parameters
    ----------
    H : float
        Channel-to-layer thickness ratio ``h1/h2`` [-].
    eta : float
        ``phi_f**2 mu_f_hat / mu_a`` [-] (see :func:`dimensionless_groups`).
    delta : float
        Brinkman length over layer thickness, ``sqrt(mu_a kappa_s/(mu_D phi_f**2))/h2`` [-].
    gamma : float
        Interface-to-fluid viscosity ratio ``mu_S h2 / mu_f_hat`` [-]; ``np.inf`` gives
        :func:`hou_profile`.

    Returns
    -------
    ChannelProfile
    """
    return _profile(H, eta, delta, gamma)


def hou_profile(H: float, eta: float, delta: float) -> ChannelProfile:
    """Closed-form solution with Hou et al.'s pseudo-no-slip condition.

    ``V_u(0) = V_l(0)`` and ``V_l'(0) = eta V_u'(0)``; the ``gamma -> inf`` limit of
    :func:`paper_profile`. Parameters as there.

    Returns
    -------
    ChannelProfile
        With ``gamma = inf`` and ``slip == 0``.
    """
    return _profile(H, eta, delta, np.inf)


def flux_profile(H: float, eta: float, delta: float, gamma: float | None = None,
                 n: int = 201) -> dict[str, Array]:
    """Sample the flux profile on both layers, as plotted in the paper's figures.

    Parameters
    ----------
    H, eta, delta : float
        Dimensionless groups [-].
    gamma : float or None
        Interface viscosity group [-]; ``None`` or ``inf`` for Hou et al.'s condition.
    n : int
        Number of samples per layer (both include Z = 0, one from each side).

    Returns
    -------
    dict
        ``Z_lower`` (-1..0), ``V_lower``, ``Z_upper`` (0..H), ``V_upper`` [-].
    """
    prof = hou_profile(H, eta, delta) if gamma is None else paper_profile(H, eta, delta, gamma)
    Zl, Zu = np.linspace(-1.0, 0.0, n), np.linspace(0.0, H, n)
    return {"Z_lower": Zl, "V_lower": prof.lower(Zl), "Z_upper": Zu, "V_upper": prof.upper(Zu)}


def max_difference(H: float, eta: float, delta: float, gamma: float) -> float:
    """``max_Z |V_paper - V_Hou|`` over both layers, in closed form [-].

    The two solutions differ only through ``a``: ``dV_u = da (Z - H)`` and
    ``dV_l = eta delta da sinh((Z+1)/delta)/cosh(1/delta)``, both largest at Z = 0, with
    ``da = -a_Hou (2/gamma)/(H + eta delta tanh(1/delta) + 2/gamma) = O(1/gamma)``.
    """
    da = paper_profile(H, eta, delta, gamma).a - hou_profile(H, eta, delta).a
    return abs(da) * max(H, eta * delta * np.tanh(1.0 / delta))


# ---------------------------------------------------------------------------------------
# dimensional <-> dimensionless
# ---------------------------------------------------------------------------------------
_KEYS = ("h1", "h2", "mu_f_hat", "mu_f", "mu_B", "mu_D", "kappa_s", "phi_f", "mu_S", "G")


def velocity_scale(G: float, h2: float, mu_f_hat: float) -> float:
    """``U = G h2**2 / mu_f_hat`` [m/s] (G = -dp/dx [Pa/m], h2 [m], mu_f_hat [Pa s])."""
    return G * h2**2 / mu_f_hat


def dimensionless_groups(*, h1: float, h2: float, mu_f_hat: float, mu_f: float, mu_B: float,
                         mu_D: float, kappa_s: float, phi_f: float, mu_S: float,
                         G: float | None = None) -> tuple[float, float, float, float]:
    """Groups ``(H, eta, delta, gamma)`` of a dimensional parameter set.

    Parameters
    ----------
    h1, h2 : float
        Channel and porous-layer thickness [m].
    mu_f_hat : float
        Viscosity of the pure fluid in the channel [Pa s].
    mu_f, mu_B : float
        Porous-layer coefficients of ``T_f^v = 2 mu_f D_f + 2 mu_B (D_f - D_s)`` [Pa s]
        (with the paper's laws, ``mu_bar_f phi_f**2`` and ``mu_bar_B phi_f**2``).
    mu_D : float
        Drag viscosity of ``f_f = -(mu_D phi_f**2/kappa_s)(v - v_s)`` [Pa s].
    kappa_s : float
        Permeability [m^2].
    phi_f : float
        Porosity of the layer [-].
    mu_S : float
        Interface viscosity [Pa s/m].
    G : float, optional
        ``-dp/dx`` [Pa/m]; not needed for the groups (accepted so that the output of
        :func:`dimensional_parameters` can be passed back as ``**kwargs``).

    Returns
    -------
    (H, eta, delta, gamma) : tuple of float
        ``H = h1/h2``, ``eta = phi_f**2 mu_f_hat/mu_a``,
        ``delta = sqrt(mu_a/(K h2**2))`` with ``K = mu_D phi_f**2/kappa_s`` and
        ``mu_a = mu_f + mu_B``, ``gamma = mu_S h2/mu_f_hat``.
    """
    mu_a = mu_f + mu_B
    K = mu_D * phi_f**2 / kappa_s
    return (h1 / h2, phi_f**2 * mu_f_hat / mu_a, float(np.sqrt(mu_a / (K * h2**2))),
            mu_S * h2 / mu_f_hat)


def dimensional_parameters(H: float, eta: float, delta: float, gamma: float, *, h2: float,
                           mu_f_hat: float, phi_f: float, G: float, mu_B: float = 0.0,
                           mu_D: float | None = None) -> dict[str, float]:
    """A dimensional parameter set with the given groups (inverse of :func:`dimensionless_groups`).

    Parameters
    ----------
    H, eta, delta, gamma : float
        Dimensionless groups [-].
    h2 : float
        Porous-layer thickness [m].
    mu_f_hat : float
        Pure-fluid viscosity [Pa s].
    phi_f : float
        Porosity [-].
    G : float
        Driving pressure gradient ``-dp/dx`` [Pa/m].
    mu_B : float
        Brinkman coefficient in the layer [Pa s]; ``mu_f = mu_a - mu_B`` must stay positive.
    mu_D : float, optional
        Drag viscosity [Pa s]; default ``mu_f_hat``. Only ``mu_D/kappa_s`` is determined.

    Returns
    -------
    dict
        Keys ``h1, h2, mu_f_hat, mu_f, mu_B, mu_D, kappa_s, phi_f, mu_S, G`` (SI units).
    """
    mu_D = mu_f_hat if mu_D is None else mu_D
    mu_a = phi_f**2 * mu_f_hat / eta
    if mu_a - mu_B <= 0:
        raise ValueError(f"mu_B = {mu_B} leaves mu_f = mu_a - mu_B <= 0 (mu_a = {mu_a})")
    K = mu_a / (delta**2 * h2**2)
    return {"h1": H * h2, "h2": h2, "mu_f_hat": mu_f_hat, "mu_f": mu_a - mu_B, "mu_B": mu_B,
            "mu_D": mu_D, "kappa_s": mu_D * phi_f**2 / K, "phi_f": phi_f,
            "mu_S": gamma * mu_f_hat / h2, "G": G}


@dataclass(frozen=True)
class DimensionalProfile:
    """Fluid velocity [m/s] in the channel (upper, ``0<z<h1``) and porous layer (lower).

    Attributes
    ----------
    params : dict
        Dimensional parameters (see :func:`dimensional_parameters`).
    U : float
        Velocity scale ``G h2**2/mu_f_hat`` [m/s].
    dimensionless : ChannelProfile
    upper, lower : callable
        ``v_u(z)``, ``v_l(z)`` [m/s]: x-velocity of the fluid (``v_l`` intrinsic, i.e. the
        fluid's own velocity, not the flux), z in [m].
    lower_flux : callable
        Filtration velocity ``phi_f v_l(z)`` [m/s].
    dupper, dlower : callable
        ``dv_u/dz``, ``dv_l/dz`` [1/s].
    """

    params: dict
    U: float
    dimensionless: ChannelProfile = field(repr=False)

    def upper(self, z):
        return self.U * self.dimensionless.upper(np.asarray(z, dtype=float) / self.params["h2"])

    def lower(self, z):
        return self.lower_flux(z) / self.params["phi_f"]

    def lower_flux(self, z):
        return self.U * self.dimensionless.lower(np.asarray(z, dtype=float) / self.params["h2"])

    def dupper(self, z):
        h2 = self.params["h2"]
        return self.U / h2 * self.dimensionless.dupper(np.asarray(z, dtype=float) / h2)

    def dlower(self, z):
        h2, phi = self.params["h2"], self.params["phi_f"]
        return self.U / (h2 * phi) * self.dimensionless.dlower(np.asarray(z, dtype=float) / h2)


def dimensional_profile(*, model: str = "paper", **params: float) -> DimensionalProfile:
    """Dimensional velocity profile for a parameter set.

    Parameters
    ----------
    model : {"paper", "hou"}
        Interface condition: the paper's dissipative one or Hou et al.'s pseudo-no-slip.
    **params : float
        ``h1, h2, mu_f_hat, mu_f, mu_B, mu_D, kappa_s, phi_f, mu_S, G`` in SI units
        (e.g. the output of :func:`dimensional_parameters`).

    Returns
    -------
    DimensionalProfile
        Satisfies ``mu_f_hat v_u'' + G = 0``, ``mu_a v_l'' - K v_l + phi_f G = 0``,
        ``v_u(h1) = v_l(-h2) = 0`` and at z = 0
        ``mu_f_hat v_u' = mu_S/2 (v_u - phi_f v_l)``,
        ``mu_a v_l' = phi_f mu_S/2 (v_u - phi_f v_l)`` (paper) or
        ``v_u = phi_f v_l``, ``mu_a v_l' = phi_f mu_f_hat v_u'`` (Hou).
    """
    missing = set(_KEYS) - set(params)
    if missing:
        raise TypeError(f"missing parameters: {sorted(missing)}")
    p = {k: float(params[k]) for k in _KEYS}
    H, eta, delta, gamma = dimensionless_groups(**p)
    if model == "paper":
        prof = paper_profile(H, eta, delta, gamma)
    elif model == "hou":
        prof = hou_profile(H, eta, delta)
    else:
        raise ValueError(f"unknown model {model!r}")
    return DimensionalProfile(p, velocity_scale(p["G"], p["h2"], p["mu_f_hat"]), prof)


# ---------------------------------------------------------------------------------------
# figure
# ---------------------------------------------------------------------------------------
def channel_figure(H_list, eta_list, delta_list, gamma: float, path, n_markers: int = 13,
                   fem=None):
    """Paper-like comparison figure: one panel per (eta, H), one colour per delta.

    Lines are the paper's formulation at ``gamma``, hollow circles Hou et al.'s solution.
    Horizontal axis: flux ``V`` [-]; vertical axis: ``Z`` [-]; the dotted line marks the
    interface Z = 0.

    Parameters
    ----------
    H_list, eta_list, delta_list : sequence of float
        Panel rows are ``eta``, columns ``H``.
    gamma : float
        Interface viscosity group [-].
    path : str or path-like
        Output file (format from the suffix).
    n_markers : int
        Hollow circles per layer.
    fem : dict, optional
        ``(H, eta, delta) -> (Z, V)`` finite element flux profiles, drawn as crosses.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    nr, nc = len(eta_list), len(H_list)
    fig, axes = plt.subplots(nr, nc, figsize=(4.2 * nc, 3.6 * nr), squeeze=False)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, eta in enumerate(eta_list):
        for j, H in enumerate(H_list):
            ax = axes[i, j]
            for k, delta in enumerate(delta_list):
                col = colors[k % len(colors)]
                P = flux_profile(H, eta, delta, gamma)
                Q = flux_profile(H, eta, delta, None, n=n_markers)
                for lay in ("lower", "upper"):
                    ax.plot(P["V_" + lay], P["Z_" + lay], "-", color=col,
                            label=rf"$\delta={delta:g}$" if lay == "upper" else None)
                    ax.plot(Q["V_" + lay], Q["Z_" + lay], "o", mfc="none", color=col, ms=5)
                if fem is not None and (H, eta, delta) in fem:
                    Zf, Vf = fem[(H, eta, delta)]
                    step = max(1, len(Zf) // 25)
                    ax.plot(Vf[::step], Zf[::step], "x", color=col, ms=4,
                            label="FE" if k == 0 else None)
            ax.axhline(0.0, color="k", lw=0.6, ls=":")
            ax.set(xlabel="$V$", ylabel="$Z$", ylim=(-1, H),
                   title=rf"$\eta={eta:g}$, $H={H:g}$, $\gamma={gamma:g}$")
            ax.set_xlim(left=0.0)
            ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    from ..io import save_figure

    save_figure(fig, path)
    plt.close(fig)
    return fig
