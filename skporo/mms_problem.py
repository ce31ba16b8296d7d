"""The manufactured-solution problem of `subsec: Verification` for any :mod:`mms` case."""

from __future__ import annotations

import numpy as np

from .geometry import stacked_rectangles
from .materials import Material
from .problem import Dirichlet, InterfaceSpec, Problem, Traction


def mms_problem(case, n: int, diagonal: str = "sw-ne") -> Problem:
    """Problem for an :class:`mms.Case` on stacked rectangles with ``n`` divisions per L,
    cell diagonals along ``diagonal`` (:func:`skporo.geometry.stacked_rectangles`).

    Boundary conditions as in the paper: ``u_s`` prescribed on the whole outer boundary;
    ``v_f`` prescribed on the lateral sides; the fluid's partial traction ``T_f n`` on
    the bottom and top; the exact history at t = 0 and -dt (BDF2 from the first step); all residual sources
    from the case. The multiplier is free at the interface ends (``iota_value`` gives the
    exact data only for a solver built with ``pin_multiplier_ends=True``).
    """
    g = case.spec.geometry
    subs = g["subdomains"]
    mesh = stacked_rectangles(x=g["x"], y=g["y"], n=n, names=subs,
                              interface_names=list(case.interfaces), diagonal=diagonal)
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
                sel = (Y >= y[j]) & (Y <= y[j + 1])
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
