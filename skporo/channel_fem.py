"""Finite element solution of the classic problem (`subsec: A classic problem`).

A streamwise-invariant strip ``0 < x < Lx`` of a pure-fluid channel B (``0 < y < h1``)
over a rigid porous layer A (``-h2 < y < 0``), solved with the full solver:

* rigid skeleton (``u_s = 0`` everywhere); channel ``phi_Rs = 0``, no drag, no Brinkman
  term; porous layer with the groups' parameters (:func:`skporo.channel.dimensional_parameters`);
* the constant pressure gradient ``dp/dx = -G`` is replaced by the fluid body force that
  has the same effect in the fluid momentum equation, ``b_f = phi_f G e_x`` (``phi_f = 1``
  in the channel), so ``p`` carries no streamwise gradient;
* walls ``y = -h2`` and ``y = h1``: ``v = 0``; ends ``x = 0, Lx``: ``v_y = 0`` and zero
  normal fluid traction (natural), which the unidirectional solution satisfies exactly;
* inertia is irrelevant at steady state: ``rho_s = rho_f = 1e-3 kg/m^3`` so the dynamic
  pressure ``rho_f |v|^2 / 2`` stays far below ``G Lx``; one BDF1 step of ``dt = 1e3 s``
  from rest gives the steady state.
"""

from __future__ import annotations

import numpy as np

from .channel import dimensional_parameters, dimensional_profile
from .geometry import stacked_rectangles
from .materials import Material
from .problem import Dirichlet, InterfaceSpec, Problem
from .solver import Solver, SolverOptions


def channel_problem(H, eta, delta, gamma, n=8, h2=1e-2, mu_f_hat=1e-2, phi_f=0.8, G=1.0):
    """The strip problem and its dimensional parameters (``n`` cells across ``Lx = h2/4``,
    ``4n`` cells across the layer)."""
    prm = dimensional_parameters(H, eta, delta, gamma, h2=h2, mu_f_hat=mu_f_hat,
                                 phi_f=phi_f, G=G)
    h1 = prm["h1"]
    Lx = h2 / 4
    mesh = stacked_rectangles(x=(0.0, Lx), y=(-h2, 0.0, h1), n=n, names=("A", "B"))
    rho = 1e-3
    porous = Material(rho_s=rho, rho_f=rho, mu_D=prm["mu_D"], mu_B_bar=prm["mu_B"] / phi_f**2,
                      mu_f_bar=prm["mu_f"] / phi_f**2, phi_Rs=1 - phi_f,
                      kappa_s=prm["kappa_s"], mu_Re=0.0)
    fluid = Material(rho_s=rho, rho_f=rho, mu_D=0.0, mu_B_bar=0.0, mu_f_bar=mu_f_hat,
                     phi_Rs=0.0, kappa_s=1.0, mu_Re=0.0)

    def body(X, Y, t, k):
        f = G * (phi_f if k == "A" else 1.0)
        return np.array([np.full(np.size(X), f), np.zeros(np.size(X))])

    pb = Problem(mesh, {"A": porous, "B": fluid}, {"S": InterfaceSpec("A", "B", prm["mu_S"])},
                 dirichlet=[Dirichlet("v", ("bottom", "top"), 0.0),
                            Dirichlet("v", ("left", "right"), 0.0, component=1)],
                 body_force_fluid=body, rigid_skeleton=True)
    return pb, prm


def solve_channel(H, eta, delta, gamma, n=8, **kw):
    """Steady FE profile along the mid line ``x = Lx/2``.

    Returns a dict with ``z`` [m], ``v`` (fluid velocity v_x [m/s]) and ``flux``
    (``phi_f v`` in the layer, ``v`` in the channel: the paper's "fluid flux"), the
    analytic paper profile at the same points, the parameters and the DOF count.
    """
    pb, prm = channel_problem(H, eta, delta, gamma, n=n, **kw)
    solver = Solver(pb)
    res = solver.run(SolverOptions(dt=1e3, t_end=1e3, order=1))
    x = res.states[-1]
    Lx = pb.mesh.p[0].max()
    zs, vs, fl = [], [], []
    for k in ("A", "B"):
        g, locs, comps = solver.disc.doflocs(f"v:{k}")
        sel = (np.abs(locs[0] - Lx / 2) < 1e-9 * Lx) & (comps == 0)
        z = locs[1, sel]
        v = x[g[sel]]
        if k == "A":
            keep = z < 0   # the interface node belongs to the channel's list
            z, v = z[keep], v[keep]
        zs.append(z)
        vs.append(v)
        fl.append(v * (prm["phi_f"] if k == "A" else 1.0))
    z, v, flux = (np.concatenate(a) for a in (zs, vs, fl))
    o = np.argsort(z)
    z, v, flux = z[o], v[o], flux[o]
    exact = dimensional_profile(model="paper", **prm)
    v_ex = np.where(z < 0, exact.lower(np.minimum(z, 0)), exact.upper(np.maximum(z, 0)))
    return {"z": z, "v": v, "flux": flux, "v_exact": v_ex, "params": prm,
            "dofs": solver.layout.size, "n": n}


def channel_study(H_list=(1.0, 0.25), eta_list=(1.0, 2.0), delta_list=(0.1, 0.5),
                  gamma=1000.0, n=8, progress=True):
    """Analytic (paper), analytic (Hou) and FE profiles for every (H, eta, delta).

    Returns a JSON-ready dict: per case the sampled profiles (dimensionless ``Z``,
    ``V`` = flux / U) and ``max|FE - paper|`` and ``max|paper - Hou|`` relative to the
    largest flux."""
    from .channel import flux_profile, max_difference, velocity_scale

    cases = []
    for H in H_list:
        for eta in eta_list:
            for delta in delta_list:
                r = solve_channel(H, eta, delta, gamma, n=n)
                prm = r["params"]
                U = velocity_scale(prm["G"], prm["h2"], prm["mu_f_hat"])
                Z, V = r["z"] / prm["h2"], r["flux"] / U
                flux_ex = np.where(r["z"] < 0, prm["phi_f"], 1.0) * r["v_exact"] / U
                P = flux_profile(H, eta, delta, gamma, n=101)
                Q = flux_profile(H, eta, delta, None, n=101)
                vmax = np.abs(flux_ex).max()
                c = {"H": H, "eta": eta, "delta": delta, "gamma": gamma, "n": n,
                     "dofs": r["dofs"],
                     "fem": {"Z": Z.tolist(), "V": V.tolist()},
                     "paper": {k: v.tolist() for k, v in P.items()},
                     "hou": {k: v.tolist() for k, v in Q.items()},
                     "max_fem_minus_paper_rel": float(np.abs(V - flux_ex).max() / vmax),
                     "max_paper_minus_hou": float(max_difference(H, eta, delta, gamma)),
                     "max_flux": float(vmax)}
                cases.append(c)
                if progress:
                    print(f"H={H:g} eta={eta:g} delta={delta:g}: max|FE-paper|/max = "
                          f"{c['max_fem_minus_paper_rel']:.2e}, max|paper-Hou| = "
                          f"{c['max_paper_minus_hou']:.2e} ({r['dofs']} dofs)")
    return {"gamma": gamma, "n": n, "cases": cases}
