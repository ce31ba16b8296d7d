"""Curved interfaces: the interfaces of a stacked mesh (:func:`~.structured.stacked_rectangles`,
:func:`~.structured.stacked_boxes`) moved onto graphs ``Y = f(X)`` (2D) or ``Y = f(X, Z)``
(3D), straight-sided or isoparametric quadratic. Lengths in [m]."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence
    from typing import Any

    from numpy.typing import ArrayLike
    from skfem import Mesh

    from ...typing import Array, BoolArray

#: The mesh classes of :func:`bend_interfaces` by (dimension, order), as skfem names.
_CLASSES = {(2, 1): "MeshTri", (2, 2): "MeshTri2", (3, 1): "MeshTet", (3, 2): "MeshTet2"}

#: What an interface is called in the messages, by dimension.
_WORDS = {2: ("curve", "lines"), 3: ("surface", "planes")}


def bend_interfaces(mesh: Mesh, y: ArrayLike, curves: Sequence[Callable[..., Any]],
                    order: int = 2) -> Mesh:
    """Move the interfaces ``Y = y[j]`` of a stacked mesh onto graphs, in 2D or 3D.

    Every node of subdomain ``j`` (between ``y[j]`` and ``y[j+1]``) moves in ``Y`` by the
    blend ``Y -> lo + (Y - y[j]) / (y[j+1] - y[j]) (hi - lo)``, where ``lo`` and ``hi``
    are the graphs of the interfaces below and above (or the straight outer boundary
    ``Y = y[0]``, ``y[-1]``): the interface nodes land on their graph, the outer boundary
    stays put, the other coordinates (``X``, and ``Z`` in 3D) are unchanged (so the lateral
    faces stay put and a graph meets them where it crosses them), tags and element
    numbering are unchanged.

    Parameters
    ----------
    mesh : MeshTri or MeshTet
        From :func:`~.structured.stacked_rectangles` (2D) or
        :func:`~.structured.stacked_boxes` (3D) with the same ``y``.
    y : sequence of float
        Subdomain bounds bottom to top [m].
    curves : sequence of callables
        The graphs of the interfaces ``y[1], ..., y[k-1]``, vectorised, called with the
        coordinates other than ``Y``: ``f_j(X) -> Y`` in 2D, ``f_j(X, Z) -> Y`` in 3D [m]
        (a graph's arguments are the coordinates it is a function of). Each must stay
        finite and strictly between its neighbours' lines (planes) at every node.
    order : {1, 2}
        1: straight-sided elements through the moved vertices (:class:`skfem.MeshTri`,
        :class:`skfem.MeshTet`; the interface is the piecewise linear interpolant of the
        graph, geometric error ``O(h^2)``); 2: isoparametric quadratic elements
        (:class:`skfem.MeshTri2`, :class:`skfem.MeshTet2`; mid-edge nodes moved too, so the
        interface is the piecewise quadratic interpolant of the graph, error ``O(h^3)``).

    Returns
    -------
    MeshTri, MeshTri2, MeshTet or MeshTet2

    Raises ``ValueError`` if a graph leaves its strip or two graphs cross, or (order 2) if
    the Jacobian of the quadratic map changes sign in an element (a graph too steep for
    the mesh).
    """
    return _bend(mesh, y, curves, order, "bend_interfaces")


def bend_interfaces_3d(mesh: Mesh, y: ArrayLike,
                       surfaces: Sequence[Callable[..., Any]], order: int = 2) -> Mesh:
    """:func:`bend_interfaces` for a tetrahedral mesh (:func:`~.structured.stacked_boxes`):
    the interface planes ``Y = y[j]`` moved onto surfaces ``Y = f_j(X, Z)``; ``ValueError``
    for a triangle mesh."""
    if mesh.dim() != 3:
        raise ValueError("bend_interfaces_3d: needs a tetrahedral mesh (stacked_boxes); "
                         "use bend_interfaces for triangles")
    return _bend(mesh, y, surfaces, order, "bend_interfaces_3d")


def _bend(mesh: Mesh, y: ArrayLike, curves: Sequence[Callable[..., Any]], order: int,
          name: str) -> Mesh:
    """:func:`bend_interfaces`, its messages naming ``name``."""
    import skfem

    dim = mesh.dim()
    word = _WORDS[dim][0]
    y = np.asarray(y, dtype=float)
    if len(curves) != len(y) - 2:
        raise ValueError(f"{name}: {len(curves)} {word}s for {len(y) - 2} interfaces")
    if order not in (1, 2):
        raise ValueError(f"{name}: order = {order} must be 1 or 2")
    cls = {o: getattr(skfem, _CLASSES[dim, o]) for o in (1, 2)}
    pts = np.array(cls[2].from_mesh(mesh).doflocs if order == 2 else mesh.p, dtype=float)
    pts[1] = _blend(pts, y, _graphs(pts, y, curves, name, dim), name)
    kw = {"_boundaries": mesh.boundaries, "_subdomains": mesh.subdomains, "sort_t": False}
    bent = cls[order](pts, mesh.t, **kw)
    if order == 2:
        _check_folds(bent, name)
    return bent


def _strips(Y: Array, y: Array) -> list[BoolArray]:
    """Which nodes (heights ``Y`` [m]) lie in each strip ``y[j] <= Y <= y[j+1]``."""
    tol = 1e-9 * (y[-1] - y[0])
    return [(Y >= y[j] - tol) & (Y <= y[j + 1] + tol) for j in range(len(y) - 1)]


def _graphs(pts: Array, y: Array, curves: Sequence[Callable[..., Any]], name: str,
            dim: int) -> list[Array]:
    """Each graph at the nodes of the two strips it bounds (NaN elsewhere), checked finite
    and strictly between the lines (planes) below and above its own interface."""
    word, lines = _WORDS[dim]
    strip = _strips(pts[1], y)
    others = [pts[i] for i in range(dim) if i != 1]       # X (and Z): the graph's arguments
    at = []
    for i, f in enumerate(curves):
        sel = strip[i] | strip[i + 1]
        v = np.full(pts.shape[1], np.nan)
        v[sel] = np.broadcast_to(np.asarray(f(*(c[sel] for c in others)), dtype=float),
                                 (int(sel.sum()),))
        w = v[sel]
        if not (np.all(np.isfinite(w)) and np.all(w > y[i]) and np.all(w < y[i + 2])):
            raise ValueError(f"{name}: the {word} of interface {i} leaves the strip between "
                             f"its neighbouring {lines} Y = {y[i]:g} and Y = {y[i + 2]:g} "
                             "(or is not finite)")
        at.append(v)
    return at


def _blend(pts: Array, y: Array, at: list[Array], name: str) -> Array:
    """The new heights ``Y`` [m]: in every strip, the linear blend between the graphs (or
    outer lines) below and above."""
    Y = pts[1]
    strip = _strips(Y, y)
    k = len(y) - 1
    out = Y.copy()
    for j in range(k):
        sel = strip[j]
        lo = at[j - 1][sel] if j > 0 else np.full(int(sel.sum()), y[0])
        hi = at[j][sel] if j < k - 1 else np.full(int(sel.sum()), y[-1])
        if np.any(lo >= hi):
            raise ValueError(f"{name}: the graphs of interfaces {j - 1} and {j} cross")
        out[sel] = lo + (Y[sel] - y[j]) / (y[j + 1] - y[j]) * (hi - lo)
    return out


def _check_folds(bent: Mesh, name: str) -> None:
    """The quadratic map of every element of ``bent`` keeps its orientation (at the
    vertices and interior quadrature points) and does not degenerate."""
    from skfem.quadrature import get_quadrature

    dim = bent.dim()
    Xr = np.hstack([np.zeros((dim, 1)), np.eye(dim), get_quadrature(bent.refdom, 4)[0]])
    with np.errstate(all="ignore"):
        det = bent.mapping().detDF(Xr)
    folded = np.nonzero(np.any(np.sign(det) != np.sign(det[:, :1]), axis=1)
                        | np.any(np.abs(det) <= 1e-12 * np.abs(det).max(), axis=1))[0]
    if folded.size:
        raise ValueError(f"{name}: {folded.size} curved element(s) fold (the Jacobian of "
                         f"the quadratic map changes sign); first: {folded[:5].tolist()}")
