"""The manufactured-solution problem of `subsec: Verification` for any :mod:`mms` case."""

from __future__ import annotations

import numpy as np

from ..fem.geometry import bend_interfaces, stacked_rectangles
from ..model.materials import Material
from ..model.problem import Dirichlet, InterfaceSpec, Problem, Traction


def interface_curves(case):
    """The interfaces of a stacked-rectangles :class:`mms.Case` as graphs ``Y = f(X)``.

    Returns ``(curves, straight)``: one vectorised callable per interface (bottom to
    top) that finds the zero of the case's level set in ``Y`` between the neighbouring
    lines by bisection (the level set is negative below, on the minus side), and whether
    every level set is a horizontal line ``Y = y[j]``."""
    import sympy as sp

    from mms.derive import X as SX
    from mms.derive import Y as SY

    y = case.spec.geometry["y"]
    curves, straight = [], True
    for j, itf in enumerate(case.interfaces.values()):
        ls = itf.level_set
        if sp.diff(ls, SX) != 0 or sp.diff(ls, SY, 2) != 0:
            straight = False
        fun = sp.lambdify((SX, SY), ls, "numpy")

        def f(X, fun=fun, lo=y[j], hi=y[j + 2]):
            X = np.asarray(X, dtype=float)
            a, b = np.full(X.shape, float(lo)), np.full(X.shape, float(hi))
            if np.any(np.asarray(fun(X, a)) >= 0) or np.any(np.asarray(fun(X, b)) <= 0):
                raise ValueError(f"mms case {case.name!r}: the level set of an interface "
                                 "does not change sign between its neighbouring lines")
            for _ in range(80):
                mid = 0.5 * (a + b)
                neg = np.asarray(fun(X, mid)) < 0
                a, b = np.where(neg, mid, a), np.where(neg, b, mid)
            return 0.5 * (a + b)
        curves.append(f)
    return curves, straight


def mms_problem(case, n: int, diagonal: str = "sw-ne", geometry_order: int = 2) -> Problem:
    """Problem for an :class:`mms.Case` on stacked rectangles with ``n`` divisions per L,
    cell diagonals along ``diagonal`` (:func:`skporo.fem.geometry.stacked_rectangles`).

    Interfaces whose level set is not a horizontal line are meshed by moving the rows
    onto the curve (:func:`skporo.fem.geometry.bend_interfaces`): ``geometry_order = 2`` gives
    isoparametric quadratic triangles (the default), ``1`` straight-sided ones (a
    polygonal interface).

    Boundary conditions as in the paper: ``u_s`` prescribed on the whole outer boundary;
    ``v_f`` prescribed on the lateral sides; the fluid's partial traction ``T_f n`` on
    the bottom and top; the exact history at t = 0 and -dt (BDF2 from the first step);
    all residual sources from the case. The multiplier is free at the interface ends
    (``iota_value`` gives the exact data only for a solver built with
    ``pin_multiplier_ends=True``).
    """
    g = case.spec.geometry
    subs = g["subdomains"]
    mesh = stacked_rectangles(x=g["x"], y=g["y"], n=n, names=subs,
                              interface_names=list(case.interfaces), diagonal=diagonal)
    curves, straight = interface_curves(case) if case.interfaces else ([], True)
    if not straight:
        mesh = bend_interfaces(mesh, g["y"], curves, order=geometry_order)
    materials = {k: Material.from_mms(case.materials[k]) for k in subs}
    interfaces = {s: InterfaceSpec(i.minus, i.plus, i.mu_S) for s, i in case.interfaces.items()}

    def exact(key):
        return lambda X, Y, t, k: case.exact(key, X, Y, t, k)

    def global_exact(key):
        def f(X, Y, t, k):
            # u_s and v_s are global; evaluate each point with the subdomain containing it
            out = np.empty((2, np.size(X)))
            y = g["y"]
            for j, name in enumerate(subs):
                lo = y[j] if j == 0 else curves[j - 1](X)
                hi = y[j + 1] if j == len(subs) - 1 else curves[j](X)
                sel = (Y >= lo) & (Y <= hi)
                if sel.any():
                    out[:, sel] = case.exact(key, X[sel], Y[sel], t, name)
            return out
        return f

    u_exact = global_exact("u_s")

    def history(key, X, Y, where, t):
        if key in ("u_s", "v_s"):
            return global_exact(key)(X, Y, t, None)
        return case.exact(key, X, Y, t, where)

    return Problem(
        mesh=mesh, materials=materials, interfaces=interfaces,
        dirichlet=[Dirichlet("u", ("left", "right", "bottom", "top"), u_exact),
                   Dirichlet("v", ("left", "right"), exact("v_f"))],
        tractions=[Traction("fluid", ("bottom", "top"), exact("T_f"))],
        sources=case, history=history,
        iota_value=lambda X, Y, t, s: case.exact("iota", X, Y, t, s),
    )
