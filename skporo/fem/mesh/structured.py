"""Structured meshes: rectangles (triangles) and boxes (tetrahedra) stacked in Y, with
tagged subdomains, outer boundaries and the interfaces between them. Lengths in [m]."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from skfem import MeshTri

if TYPE_CHECKING:
    from collections.abc import Callable, Collection, Sequence

    from numpy.typing import ArrayLike
    from skfem import MeshTet

    from ...typing import Array, BoolArray

#: Diagonal directions of :func:`stacked_rectangles`: ``"sw-ne"`` splits every cell along
#: (1, 1) (lower left to upper right; scikit-fem's ``init_tensor``), ``"nw-se"`` along (1, -1).
DIAGONALS = ("sw-ne", "nw-se")


def graded_spacing(a: float, b: float, k: int, h_min: float | None = None,
                   toward: tuple[bool, bool] = (True, True)) -> Array:
    """``k + 1`` points from ``a`` to ``b`` [m], geometrically graded towards the ends
    flagged in ``toward`` (``(at a, at b)``) so that the cell next to such an end has
    size ``h_min`` [m]; uniform if ``h_min`` is None or not smaller than ``(b - a) / k``.

    The ratio of neighbouring cells is constant on each graded half (found by bisection),
    so the mesh stays smooth: a geometric grading with a documented first cell."""
    k = int(k)
    if h_min is None or h_min >= (b - a) / k or not any(toward):
        return np.linspace(a, b, k + 1)
    if not (np.isfinite(h_min) and h_min > 0):
        raise ValueError(f"graded_spacing: h_min = {h_min} must be a positive length")
    both = toward[0] and toward[1]
    m = k // 2 if both else k              # cells in one graded run
    length = (b - a) / 2 if both else (b - a)
    if both and k % 2:
        raise ValueError(f"graded_spacing: grading towards both ends needs an even number "
                         f"of cells, got {k}")

    def total(r: float) -> float:
        return h_min * m if abs(r - 1) < 1e-14 else h_min * (r**m - 1) / (r - 1)

    lo, hi = 1.0, 2.0
    while total(hi) < length:
        hi *= 2
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if total(mid) < length else (lo, mid)
    r = 0.5 * (lo + hi)
    run = np.concatenate([[0.0], np.cumsum(h_min * r ** np.arange(m))])
    run *= length / run[-1]
    if both:
        pts = np.concatenate([a + run, (b - run[::-1])[1:]])
    elif toward[0]:
        pts = a + run
    else:
        pts = b - run[::-1]
    pts[0], pts[-1] = a, b
    return pts


def stacked_rectangles(x: Sequence[float] = (0.0, 1e-2),
                       y: ArrayLike = (0.0, 1e-2, 2e-2), n: int = 8,
                       names: Sequence[str] = ("A", "B"),
                       interface_names: Sequence[str] | None = None, diagonal: str = "sw-ne",
                       h_interface: float | None = None, ny: Sequence[int] | None = None,
                       grade_walls: Collection[str] = ()) -> MeshTri:
    """Rectangles stacked in Y, meshed with right triangles (two per cell).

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
    diagonal : ``"sw-ne"`` or ``"nw-se"``
        Direction of the cell diagonals: along (1, 1) (the default, scikit-fem's
        ``init_tensor``) or along (1, -1). Errors depend on it when the solution varies
        along one diagonal (the paper's manufactured fields vary along (1, 1)).
    h_interface : float, optional
        Height [m] of the cells next to each interface: the rows of every subdomain are
        then graded geometrically towards its interfaces (:func:`graded_spacing`), for
        boundary layers at the interface (Brinkman layers). Default: uniform rows.
    ny : sequence of int, optional
        Rows per subdomain (default ``round(n * height / width)``, at least 1).
    grade_walls : subset of ``("bottom", "top")``
        Grade the first / last subdomain towards the outer wall too (wall boundary layers,
        e.g. the porous layer of the channel problem), with the same ``h_interface``.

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
    if diagonal not in DIAGONALS:
        raise ValueError(f"stacked_rectangles: diagonal = {diagonal!r} is not one of "
                         f"{', '.join(DIAGONALS)}")
    if not set(grade_walls) <= {"bottom", "top"}:
        raise ValueError(f"stacked_rectangles: grade_walls = {grade_walls!r} must name "
                         "'bottom' and/or 'top'")
    if ny is not None and len(ny) != len(names):
        raise ValueError(f"stacked_rectangles: {len(ny)} row counts for {len(names)} subdomains")
    L = x[1] - x[0]
    xs = np.linspace(x[0], x[1], int(n) + 1)
    rows = [y[:1]]
    nsub = len(names)
    for j, (a, b) in enumerate(zip(y[:-1], y[1:], strict=False)):
        k = max(1, int(round(n * (b - a) / L))) if ny is None else int(ny[j])
        toward = (j > 0 or "bottom" in grade_walls,        # interface or graded wall below
                  j < nsub - 1 or "top" in grade_walls)    # ... and above
        rows.append(graded_spacing(a, b, k, h_interface, toward)[1:])
    ys = np.concatenate(rows)
    mesh = MeshTri.init_tensor(xs, ys)
    if diagonal == "nw-se":   # mirror in x: every diagonal turns from (1, 1) to (1, -1)
        p = mesh.p.copy()
        p[0] = x[0] + x[1] - p[0]
        mesh = MeshTri(p, mesh.t)
    mesh = mesh.oriented()  # counter-clockwise triangles
    if interface_names is None:
        interface_names = ["S"] if len(names) == 2 else [f"S{i + 1}" for i in range(len(names) - 1)]
    mid = mesh.p[:, mesh.t].mean(axis=1)
    sub = {}
    for name, a, b in zip(names, y[:-1], y[1:], strict=False):
        sub[name] = np.nonzero((mid[1] > a) & (mid[1] < b))[0]
    tol = 1e-9 * max(L, y[-1] - y[0])
    bnd: dict[str, Callable[..., BoolArray]] = {
        "left": lambda p: np.abs(p[0] - x[0]) < tol,
        "right": lambda p: np.abs(p[0] - x[1]) < tol,
        "bottom": lambda p: np.abs(p[1] - y[0]) < tol,
        "top": lambda p: np.abs(p[1] - y[-1]) < tol,
    }
    for iname, yi in zip(interface_names, y[1:-1], strict=False):
        bnd[iname] = lambda p, yi=yi: np.abs(p[1] - yi) < tol
    mesh = mesh.with_subdomains(sub)
    return mesh.with_boundaries(bnd, boundaries_only=False)



def stacked_boxes(x: Sequence[float] = (0.0, 1e-2), y: ArrayLike = (0.0, 1e-2, 2e-2),
                  z: Sequence[float] = (0.0, 1e-2), n: int = 4,
                  names: Sequence[str] = ("A", "B"),
                  interface_names: Sequence[str] | None = None) -> MeshTet:
    """Boxes stacked in Y (the 3D twin of :func:`stacked_rectangles`: the same subdomains
    extruded over ``z``), meshed with tetrahedra (scikit-fem's ``MeshTet.init_tensor``,
    six per cell).

    Parameters
    ----------
    x, z : (x0, x1), (z0, z1)
        Extents [m].
    y : (y0, y1, ..., yk)
        Planes bounding the k subdomains, bottom to top [m].
    n : int
        Divisions per unit of ``x1 - x0`` along each axis.
    names, interface_names
        As :func:`stacked_rectangles`.

    Returns
    -------
    MeshTet
        With subdomains ``names`` and boundaries ``left``, ``right`` (X), ``bottom``,
        ``top`` (Y), ``back``, ``front`` (Z = z0, z1) and the interfaces ``Y = y[j]``.
    """
    from skfem import MeshTet

    y = np.asarray(y, dtype=float)
    if len(names) != len(y) - 1:
        raise ValueError(f"stacked_boxes: {len(names)} names for {len(y) - 1} subdomains")
    if np.any(np.diff(y) <= 0) or x[1] <= x[0] or z[1] <= z[0]:
        raise ValueError("stacked_boxes: coordinates must increase")
    if int(n) < 1:
        raise ValueError(f"stacked_boxes: n = {n} must be a positive integer")
    L = x[1] - x[0]

    def ticks(a: float, b: float) -> Array:
        return np.linspace(a, b, max(1, int(round(n * (b - a) / L))) + 1)

    ys = np.unique(np.concatenate([ticks(a, b) for a, b in zip(y[:-1], y[1:], strict=True)]))
    mesh = MeshTet.init_tensor(ticks(*x), ys, ticks(*z))
    if interface_names is None:
        interface_names = ["S"] if len(names) == 2 else [f"S{i + 1}" for i in range(len(names) - 1)]
    mid = mesh.p[:, mesh.t].mean(axis=1)
    sub = {name: np.nonzero((mid[1] > a) & (mid[1] < b))[0]
           for name, a, b in zip(names, y[:-1], y[1:], strict=True)}
    tol = 1e-9 * max(L, y[-1] - y[0], z[1] - z[0])
    bnd: dict[str, Callable[..., BoolArray]] = {
        "left": lambda p: np.abs(p[0] - x[0]) < tol,
        "right": lambda p: np.abs(p[0] - x[1]) < tol,
        "bottom": lambda p: np.abs(p[1] - y[0]) < tol,
        "top": lambda p: np.abs(p[1] - y[-1]) < tol,
        "back": lambda p: np.abs(p[2] - z[0]) < tol,
        "front": lambda p: np.abs(p[2] - z[1]) < tol,
    }
    for iname, yi in zip(interface_names, y[1:-1], strict=True):
        bnd[iname] = lambda p, yi=yi: np.abs(p[1] - yi) < tol
    mesh = mesh.with_subdomains(sub)
    return mesh.with_boundaries(bnd, boundaries_only=False)
