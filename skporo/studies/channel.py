"""Finite element solution of the classic problem (`subsec: A classic problem`).

A streamwise-invariant strip ``0 < x < Lx`` of a pure-fluid channel B (``0 < y < h1``)
over a rigid porous layer A (``-h2 < y < 0``), solved with the full solver:

* rigid skeleton (``u_s = 0`` everywhere); channel ``phi_Rs = 0``, no drag, no Brinkman
  term; porous layer with the groups' parameters
  (:func:`skporo.studies.channel_analytic.dimensional_parameters`);
* the constant pressure gradient ``dp/dx = -G`` is replaced by the fluid body force that
  has the same effect in the fluid momentum equation, ``b_f = phi_f G e_x`` (``phi_f = 1``
  in the channel), so ``p`` carries no streamwise gradient;
* walls ``y = -h2`` and ``y = h1``: ``v = 0``; ends ``x = 0, Lx``: ``v_y = 0`` and zero
  normal fluid traction (natural), which the unidirectional solution satisfies exactly;
* inertia is irrelevant at steady state: ``rho_s = rho_f = 1e-3 kg/m^3`` so the dynamic
  pressure ``rho_f |v|^2 / 2`` stays far below ``G Lx``; one BDF1 step of ``dt = 1e3 s``
  from rest gives the steady state (``time_options``: the start-up from rest with
  adaptive steps instead, :func:`solve_channel`);
* mesh: ``n`` columns of right-triangle cells across ``Lx = h2/4``; the rows are graded
  geometrically towards the interface (both sides) and towards the wall ``y = -h2`` of
  the layer, where the porous velocity has boundary layers as thin as the Brinkman length
  ``delta h2`` (:func:`channel_grading`; default first row ``delta h2 / 16``, growth ratio
  1.1). A uniform mesh of ``4n`` rows across ``h2`` does not resolve them for small
  ``delta`` (``delta = 0.01``: 1e-4 m layers, 3e-4 m rows at ``n = 8``).

Entry points, as in every study module: :func:`problem` (= :func:`channel_problem`),
:func:`run` (= :func:`channel_study`), :func:`plot` (= :func:`plot_channel`, the paper-like
figure of a study's result).
"""

from __future__ import annotations

import time

import numpy as np

from ..fem.discretization import Layout
from ..fem.geometry import stacked_rectangles
from ..limits import check_size
from ..model.materials import Material
from ..model.problem import Dirichlet, InterfaceSpec, Problem
from ..solver import Solver, SolverOptions
from ..studies.channel_analytic import dimensional_parameters, dimensional_profile

#: Default height of the rows next to the interface and the wall, as a fraction of the
#: Brinkman length of the layer (:func:`brinkman_length`).
H_INTERFACE_FRACTION = 1 / 16

#: Largest ratio of neighbouring row heights of a graded mesh (the row counts follow).
GRADING_RATIO = 1.1

#: Largest ``grading_ratio`` accepted. Above 2 neighbouring rows are no longer comparable
#: and a geometric run from ``h_interface`` covers the layer in a handful of rows
#: (``log(L/h) / log(ratio)``: 2 rows at 1e300), so the row counts come from the uniform
#: minimum and the mesh's own ratio is far below the one asked for; the realised ratio is
#: recorded as ``grading_ratio_mesh`` (:func:`mesh_grading_ratio`).
MAX_GRADING_RATIO = 2.0


def brinkman_length(prm) -> float:
    """Brinkman length of the porous layer [m], ``sqrt(mu_a kappa_s / (mu_D phi_f**2))``
    with ``mu_a = mu_f + mu_B`` (= ``delta h2``): the thickness of the boundary layers of
    the porous velocity at the interface ``y = 0`` and at the wall ``y = -h2``."""
    mu_a = prm["mu_f"] + prm["mu_B"]
    return float(np.sqrt(mu_a * prm["kappa_s"] / (prm["mu_D"] * prm["phi_f"] ** 2)))


def _graded_rows(length, h, ratio):
    """Fewest cells of a geometric run from ``h`` with ratio at most ``ratio`` that covers
    ``length``."""
    return int(np.ceil(np.log1p((ratio - 1) * length / h) / np.log(ratio) - 1e-9))


def channel_grading(prm, n=8, h_interface="auto", grading_ratio=GRADING_RATIO):
    """Rows of the strip mesh: ``(h, ny)``, ``h`` the height [m] of the rows next to the
    interface and the wall (None: uniform rows), ``ny`` the rows of the layer and of the
    channel.

    Uniform rows: ``4n`` across the layer and ``round(4n H)`` across the channel (square
    cells). Graded (``h`` below the uniform row height ``h2/(4n)``): as many rows as a
    geometric grading from ``h`` with ratio ``grading_ratio`` needs (towards both ends of
    the layer, towards the interface in the channel), never fewer than the uniform ones.
    ``prm`` as from :func:`skporo.studies.channel_analytic.dimensional_parameters`;
    ``h_interface`` as in :func:`channel_problem`; a height below
    :data:`skporo.limits.MIN_RELATIVE_SIZE` times ``h1 + h2`` is refused
    (:class:`skporo.limits.LimitError`)."""
    h2, h1 = prm["h2"], prm["h1"]
    ny = [4 * int(n), max(1, int(round(4 * int(n) * h1 / h2)))]
    if h_interface is None:
        return None, tuple(ny)
    if isinstance(h_interface, str):
        if h_interface != "auto":
            raise ValueError(f"h_interface = {h_interface!r}: a length [m], 'auto' or None")
        h = H_INTERFACE_FRACTION * brinkman_length(prm)
    else:
        h = float(h_interface)
        if not (np.isfinite(h) and h > 0):
            raise ValueError(f"h_interface = {h_interface} must be a positive length [m]")
        check_size(h, h1 + h2, "h_interface")
    if not (np.isfinite(grading_ratio) and 1 < grading_ratio <= MAX_GRADING_RATIO):
        raise ValueError(f"grading_ratio = {grading_ratio} must be > 1 and <= "
                         f"{MAX_GRADING_RATIO:g} (MAX_GRADING_RATIO)")
    if h >= (1 - 1e-9) * h2 / ny[0]:
        return None, tuple(ny)
    ny[0] = max(ny[0], 2 * _graded_rows(h2 / 2, h, grading_ratio))
    ny[1] = max(ny[1], _graded_rows(h1, h, grading_ratio))
    return h, tuple(ny)


def mesh_grading_ratio(mesh) -> float:
    """The largest ratio of neighbouring row heights of the strip ``mesh`` (1 on uniform
    rows): the grading it has, not the bound it was built with."""
    dy = np.diff(np.unique(mesh.p[1]))
    return float(np.maximum(dy[1:] / dy[:-1], dy[:-1] / dy[1:]).max(initial=1.0))


def study_elements(H_list, eta_list, delta_list, gamma, n=8, h_interface="auto",
                   grading_ratio=GRADING_RATIO) -> int:
    """Triangles of the largest mesh of a :func:`channel_study` (two per cell of ``n``
    columns and the rows of :func:`channel_grading`), without building any."""
    most = 0
    for H in H_list:
        for eta in eta_list:
            for delta in delta_list:
                prm = dimensional_parameters(H, eta, delta, gamma, h2=1e-2, mu_f_hat=1e-2,
                                             phi_f=0.8, G=1.0)   # channel_problem's
                ny = channel_grading(prm, n, h_interface, grading_ratio)[1]
                most = max(most, 2 * int(n) * sum(ny))
    return most


def parse_h_interface(text):
    """``h_interface`` from a command-line word: ``"auto"``, ``"none"``/``"uniform"``
    (None: uniform rows) or a length [m]."""
    word = str(text).strip().lower()
    if word == "auto":
        return "auto"
    if word in ("none", "uniform"):
        return None
    try:
        h = float(word)
    except ValueError:
        raise ValueError(f"h_interface = {text!r}: 'auto', 'none' or a length [m]") from None
    if not (np.isfinite(h) and h > 0):
        raise ValueError(f"h_interface = {text!r} must be a positive length [m]")
    return h


def channel_problem(H, eta, delta, gamma, n=8, h2=1e-2, mu_f_hat=1e-2, phi_f=0.8, G=1.0,
                    h_interface="auto", grading_ratio=GRADING_RATIO):
    """The strip problem and its dimensional parameters.

    Parameters
    ----------
    H, eta, delta, gamma : float
        The dimensionless groups
        (:func:`skporo.studies.channel_analytic.dimensional_parameters`, with ``h2`` [m],
        ``mu_f_hat`` [Pa s], ``phi_f``, ``G`` [Pa/m]).
    n : int
        Cells across ``Lx = h2/4``; a uniform mesh has ``4n`` rows across the layer and
        ``round(4n H)`` across the channel.
    h_interface : float [m], ``"auto"`` or None
        Height of the rows next to the interface ``y = 0`` (on both sides) and next to the
        wall ``y = -h2`` of the layer, where the porous velocity has boundary layers of
        the Brinkman length ``delta h2`` (:func:`brinkman_length`). The rows of the layer
        are graded geometrically towards both its ends, those of the channel towards the
        interface (:func:`channel_grading`). ``"auto"`` (default):
        ``H_INTERFACE_FRACTION = 1/16`` of the Brinkman length: with ``grading_ratio =
        1.1`` and ``n = 8`` every case of the paper's table (``delta`` down to 0.01) is
        within 1e-5 of the analytic profile (max over the mid line, relative to the
        largest flux; 1.1e-6 .. 5.5e-6 at ``delta = 0.01``, about 2e4 DOFs). None, or a
        height not below the uniform row ``h2/(4n)`` (e.g. ``delta = 0.5`` with
        ``"auto"``): uniform rows.
    grading_ratio : float
        Largest ratio of neighbouring row heights on a graded mesh (> 1 and at most
        :data:`MAX_GRADING_RATIO` = 2; default :data:`GRADING_RATIO` = 1.1); the row
        counts follow from it (never fewer than the uniform ones, so the mesh's own
        ratio, :func:`mesh_grading_ratio`, may be smaller).
    """
    prm = dimensional_parameters(H, eta, delta, gamma, h2=h2, mu_f_hat=mu_f_hat,
                                 phi_f=phi_f, G=G)
    h1 = prm["h1"]
    Lx = h2 / 4
    hi, ny = channel_grading(prm, n, h_interface, grading_ratio)
    mesh = stacked_rectangles(x=(0.0, Lx), y=(-h2, 0.0, h1), n=n, names=("A", "B"),
                              h_interface=hi, ny=ny, grade_walls=("bottom",))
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


def channel_time_options(time_options, prm) -> dict:
    """The :class:`~skporo.solver.SolverOptions` of a channel run: one BDF1 step of 1e3 s
    from rest to the steady state, updated with ``time_options``. With ``adaptive=True``
    the skeleton is rigid (``u`` fixed), so the error is measured on the fluid velocity
    (``error_fields = ("v",)`` unless given), and from rest only an absolute tolerance
    lets the first steps pass: ``atol`` defaults to ``{"v": rtol U}`` with the velocity
    scale ``U = G h2^2 / mu_f_hat`` [m/s]."""
    from ..studies.channel_analytic import velocity_scale

    opts = {"dt": 1e3, "t_end": 1e3, "order": 1, **(time_options or {})}
    if opts.get("adaptive"):
        opts.setdefault("error_fields", ("v",))
        if opts.get("atol") is None:
            rtol = opts.get("rtol", SolverOptions.rtol)
            opts["atol"] = {"v": rtol * velocity_scale(prm["G"], prm["h2"], prm["mu_f_hat"])}
    return opts


def solve_channel(H, eta, delta, gamma, n=8, h_interface="auto",
                  grading_ratio=GRADING_RATIO, time_options=None, **kw):
    """Steady FE profile along the mid line ``x = Lx/2`` (``n``, ``h_interface``,
    ``grading_ratio`` and ``kw`` as in :func:`channel_problem`; ``time_options``:
    further :class:`~skporo.solver.SolverOptions`, :func:`channel_time_options`).

    Returns a dict with ``z`` [m] (the P2 velocity nodes on the mid line: the row lines
    and the row mid-heights, graded or not), ``v`` (fluid velocity v_x [m/s]) and
    ``flux`` (``phi_f v`` in the layer, ``v`` in the channel: the paper's "fluid flux"),
    the analytic paper profile ``v_exact`` at the same points, the parameters, the DOF
    count and the grading used: ``h_interface`` [m] (None: uniform rows), ``rows``
    (layer, channel), ``grading_ratio`` (the bound asked for) and ``grading_ratio_mesh``
    (the mesh's own largest ratio; both None on uniform rows); ``steps``: the step
    records of an adaptive run (else None), ``newton`` (linear solves) and ``wall_s`` [s]
    of the solve.
    """
    pb, prm = channel_problem(H, eta, delta, gamma, n=n, h_interface=h_interface,
                              grading_ratio=grading_ratio, **kw)
    hi, ny = channel_grading(prm, n, h_interface, grading_ratio)
    solver = Solver(pb)
    t0 = time.perf_counter()
    res = solver.run(SolverOptions(**channel_time_options(time_options, prm)))
    wall = time.perf_counter() - t0
    x = res.states[-1]
    Lx = pb.mesh.p[0].max()
    zs, vs, fl = [], [], []
    for k in ("A", "B"):
        g, locs, comps = solver.disc.doflocs(Layout.velocity(k))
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
            "dofs": solver.layout.size, "n": n, "h_interface": hi, "rows": ny,
            "grading_ratio": grading_ratio if hi is not None else None,
            "grading_ratio_mesh": mesh_grading_ratio(pb.mesh) if hi is not None else None,
            "steps": res.steps, "newton": int(sum(res.stats.newton_iterations)),
            "wall_s": wall}


def channel_study(H_list=(1.0, 0.25), eta_list=(1.0, 2.0), delta_list=(0.01, 0.1, 0.5),
                  gamma=1000.0, n=8, h_interface="auto", grading_ratio=GRADING_RATIO,
                  progress=True, time_options=None):
    """Analytic (paper), analytic (Hou) and FE profiles for every (H, eta, delta).

    ``n``, ``h_interface`` ([m], ``"auto"``: 1/16 of each case's Brinkman length
    ``delta h2``; None: uniform rows) and ``grading_ratio`` as in :func:`channel_problem`.
    Returns a JSON-ready dict: per case the sampled profiles (dimensionless ``Z``,
    ``V`` = flux / U), ``max|FE - paper|`` relative to the largest flux, ``max|paper -
    Hou|``, the DOFs and the grading (``h_interface`` [m] or None, ``rows`` of layer and
    channel, ``grading_ratio`` and ``grading_ratio_mesh``, ``brinkman_length`` [m]);
    with ``time_options`` (further :class:`~skporo.solver.SolverOptions`,
    :func:`channel_time_options`) of an adaptive run, each case's ``steps`` too."""
    from ..studies.channel_analytic import flux_profile, max_difference, velocity_scale

    cases = []
    for H in H_list:
        for eta in eta_list:
            for delta in delta_list:
                r = solve_channel(H, eta, delta, gamma, n=n, h_interface=h_interface,
                                  grading_ratio=grading_ratio, time_options=time_options)
                prm = r["params"]
                U = velocity_scale(prm["G"], prm["h2"], prm["mu_f_hat"])
                Z, V = r["z"] / prm["h2"], r["flux"] / U
                flux_ex = np.where(r["z"] < 0, prm["phi_f"], 1.0) * r["v_exact"] / U
                P = flux_profile(H, eta, delta, gamma, n=101)
                Q = flux_profile(H, eta, delta, None, n=101)
                vmax = np.abs(flux_ex).max()
                c = {"H": H, "eta": eta, "delta": delta, "gamma": gamma, "n": n,
                     "dofs": r["dofs"], "h_interface": r["h_interface"],
                     "grading_ratio": r["grading_ratio"],
                     "grading_ratio_mesh": r["grading_ratio_mesh"], "rows": list(r["rows"]),
                     "brinkman_length": brinkman_length(prm),
                     "fem": {"Z": Z.tolist(), "V": V.tolist()},
                     "paper": {k: v.tolist() for k, v in P.items()},
                     "hou": {k: v.tolist() for k, v in Q.items()},
                     "max_fem_minus_paper_rel": float(np.abs(V - flux_ex).max() / vmax),
                     "max_paper_minus_hou": float(max_difference(H, eta, delta, gamma)),
                     "max_flux": float(vmax), "newton": r["newton"], "wall_s": r["wall_s"]}
                if r["steps"] is not None:
                    c["steps"] = r["steps"]
                cases.append(c)
                if progress:
                    grading = ("uniform rows" if r["h_interface"] is None else
                               f"first row {r['h_interface']:.3g} m")
                    grading += f", rows {r['rows'][0]}+{r['rows'][1]}"
                    print(f"H={H:g} eta={eta:g} delta={delta:g}: max|FE-paper|/max = "
                          f"{c['max_fem_minus_paper_rel']:.2e}, max|paper-Hou| = "
                          f"{c['max_paper_minus_hou']:.2e} ({r['dofs']} dofs, {grading})")
    return {"gamma": gamma, "n": n,
            "grading": {"h_interface": h_interface, "h_interface_fraction":
                        H_INTERFACE_FRACTION if h_interface == "auto" else None,
                        "grading_ratio": grading_ratio},
            "cases": cases}


def plot_channel(out, path):
    """The paper-like figure (:func:`skporo.studies.channel_analytic.channel_figure`) of a
    :func:`channel_study` result ``out``: one panel per (eta, H) of its cases, one colour
    per delta, the analytic profiles and the FE flux profiles; written to ``path``
    (format from the suffix). Returns the figure."""
    from ..studies.channel_analytic import channel_figure

    cases = out["cases"]

    def values(key):   # in the order of the study's loops, each once
        return list(dict.fromkeys(c[key] for c in cases))

    fem = {(c["H"], c["eta"], c["delta"]): (c["fem"]["Z"], c["fem"]["V"]) for c in cases}
    return channel_figure(values("H"), values("eta"), values("delta"), out["gamma"], path,
                          fem=fem)


#: The study's uniform entry points (as in :mod:`.verification` and :mod:`.inclusion`).
problem = channel_problem
run = channel_study
plot = plot_channel
