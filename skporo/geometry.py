"""Geometries and meshes with tagged subdomains, boundaries and interfaces.

Convention used everywhere in skporo: a mesh is a :class:`skfem.MeshTri` (or ``MeshTri2``)
whose ``mesh.subdomains`` maps a subdomain name to element indices and whose
``mesh.boundaries`` maps a tag to facet indices. Interfaces are facet tags too (facets
shared by two subdomains). Lengths in [m].
"""

from __future__ import annotations

import numpy as np
from skfem import MeshTri


def stacked_rectangles(x=(0.0, 1e-2), y=(0.0, 1e-2, 2e-2), n=8, names=("A", "B"),
                       interface_names=None) -> MeshTri:
    """Rectangles stacked in Y, meshed with identical right triangles.

    Parameters
    ----------
    x : (x0, x1)
        Horizontal extent [m].
    y : (y0, y1, ..., yk)
        Horizontal lines bounding the k subdomains, bottom to top [m].
    n : int
        Divisions per unit of ``x1 - x0`` along each axis (the paper's "divisions per L").
    names : sequence of str
        Subdomain names, bottom to top.
    interface_names : sequence of str, optional
        Names of the interfaces Y = y[1], ..., y[k-1]; default ``"S"`` for a single one,
        else ``"S1"``, ``"S2"``, ...

    Returns
    -------
    MeshTri
        With subdomains ``names`` and boundaries ``left``, ``right``, ``bottom``, ``top``
        and the interfaces.
    """
    y = np.asarray(y, dtype=float)
    if len(names) != len(y) - 1:
        raise ValueError(f"stacked_rectangles: {len(names)} names for {len(y) - 1} subdomains")
    if np.any(np.diff(y) <= 0) or x[1] <= x[0]:
        raise ValueError("stacked_rectangles: coordinates must increase")
    if int(n) < 1:
        raise ValueError(f"stacked_rectangles: n = {n} must be a positive integer")
    L = x[1] - x[0]
    xs = np.linspace(x[0], x[1], int(n) + 1)
    ys = [y[:1]]
    for a, b in zip(y[:-1], y[1:]):
        k = max(1, int(round(n * (b - a) / L)))
        ys.append(np.linspace(a, b, k + 1)[1:])
    ys = np.concatenate(ys)
    mesh = MeshTri.init_tensor(xs, ys)
    if interface_names is None:
        interface_names = ["S"] if len(names) == 2 else [f"S{i + 1}" for i in range(len(names) - 1)]
    mid = mesh.p[:, mesh.t].mean(axis=1)
    sub = {}
    for name, a, b in zip(names, y[:-1], y[1:]):
        sub[name] = np.nonzero((mid[1] > a) & (mid[1] < b))[0]
    tol = 1e-9 * max(L, y[-1] - y[0])
    bnd = {
        "left": lambda p: np.abs(p[0] - x[0]) < tol,
        "right": lambda p: np.abs(p[0] - x[1]) < tol,
        "bottom": lambda p: np.abs(p[1] - y[0]) < tol,
        "top": lambda p: np.abs(p[1] - y[-1]) < tol,
    }
    for iname, yi in zip(interface_names, y[1:-1]):
        bnd[iname] = (lambda yi: lambda p: np.abs(p[1] - yi) < tol)(yi)
    mesh = mesh.with_subdomains(sub)
    return mesh.with_boundaries(bnd, boundaries_only=False)
