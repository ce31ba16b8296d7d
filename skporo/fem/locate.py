"""Point location in a mesh and the crossings of segments with its interfaces: mesh
geometry, shared by the probes of results (:mod:`skporo.post.probe`) and the checks of
run files. Points are reference-configuration coordinates ``(dim, n)`` [m], ``dim`` the
mesh's dimension: 2 (triangles, affine or isoparametric P2) or 3 (tetrahedra); one code
path serves both.

Conventions
-----------
* :func:`locate` gives each point the first element (of those searched) that contains it
  within :data:`TOL` in reference coordinates, and its reference coordinates there
  (``-1`` and NaN for a point outside).
* :func:`on_facets`: a point lies on a facet of its element when the barycentric
  coordinate of the vertex opposite that facet is <= :data:`TOL`.
* :func:`interface_crossings`: in 2D the facets are quadratic curves through their P2
  mid-side node (curved interfaces exact), in 3D plane triangles (the 3D meshes are
  affine).

What a discretization ``disc`` must offer here: ``disc.mesh``, ``disc.u_basis`` (the
displacement basis, whose mapping is the element map) and, for the crossings' sides,
``disc.subdomains`` and ``disc.owner`` (:class:`skporo.fem.discretization.Discretization`
has them).
"""

from __future__ import annotations

import weakref
from typing import TYPE_CHECKING

import numpy as np
from skfem import Basis
from skfem.mapping import MappingAffine

from .discretization import elements

if TYPE_CHECKING:
    from collections.abc import Iterable

    from numpy.typing import ArrayLike
    from skfem import Mesh
    from skfem.mapping import Mapping

    from ..typing import Array, BoolArray, IntArray
    from .discretization import Discretization

#: Reference coordinate tolerance of "inside an element" (relative to the element).
TOL = 1e-10

_BASES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def mesh_dim(disc: Discretization) -> int:
    """The dimension of ``disc``'s mesh (2 or 3)."""
    return int(disc.mesh.dim())


def bases(disc: Discretization) -> dict[str, Basis]:
    """Full-mesh bases of ``disc`` by name, built once: ``P2V`` (the displacement basis),
    ``P2`` (scalar P2: node numbering and coordinates of quadratic cells), ``P1``; on
    the mesh's cells (:func:`skporo.fem.discretization.elements`: triangles in 2D,
    tetrahedra in 3D)."""
    if disc not in _BASES:
        p2v, p1 = elements(disc.mesh)
        _BASES[disc] = {"P2V": disc.u_basis,
                        "P2": Basis(disc.mesh, p2v.elem, intorder=1),
                        "P1": Basis(disc.mesh, p1, intorder=1)}
    return _BASES[disc]


def reference_coordinates(mapping: Mapping, points: ArrayLike, cells: IntArray) -> Array:
    """Reference coordinates ``(dim, n)`` of ``points (dim, n)`` [m] in elements
    ``cells (n,)``: the inverse affine map, or (isoparametric elements) Newton's method
    clipped to a box around the reference simplex (a point far outside never raises;
    check the result with :func:`inside`)."""
    x = np.asarray(points, dtype=float)[:, :, None]
    if isinstance(mapping, MappingAffine):
        return mapping.invF(x, tind=cells)[:, :, 0]
    X = np.full(x.shape, 1.0 / (x.shape[0] + 1))
    todo = np.arange(cells.size)
    for _ in range(40):
        c, xt, Xt = cells[todo], x[:, todo], X[:, todo]
        dX = np.einsum("ijkl,jkl->ikl", mapping.invDF(Xt, tind=c), xt - mapping.F(Xt, tind=c))
        X[:, todo] = np.clip(Xt + dX, -1.0, 2.0)
        todo = todo[np.abs(dX).max(axis=(0, 2)) >= 1e-13]
        if todo.size == 0:
            break
    return X[:, :, 0]


def barycentric(X: Array) -> Array:
    """Barycentric coordinates ``(dim + 1, n)`` of reference coordinates ``X (dim, n)``:
    ``1 - sum X``, then ``X`` (vertex 0 at the origin, vertex ``i`` on axis ``i``)."""
    return np.vstack([1.0 - X.sum(axis=0), X])


def _near(mesh: Mesh, points: Array, cells: IntArray, reach: float = 0.5) -> BoolArray:
    """Whether each point is near its element: barycentric coordinates of the straight
    simplex through its vertices >= ``-reach`` (a cheap filter before Newton's method
    on curved elements)."""
    dim = points.shape[0]
    v = mesh.p[:, mesh.t[:dim + 1, cells]]                 # (dim, dim + 1, n)
    E = np.moveaxis(v[:, 1:] - v[:, :1], -1, 0)            # (n, dim, dim): edge columns
    d = (points - v[:, 0]).T[:, :, None]                   # (n, dim, 1)
    lam = np.linalg.solve(E, d)[:, :, 0].T                 # (dim, n)
    return barycentric(lam).min(axis=0) >= -reach


def inside(mapping: Mapping, points: Array, cells: IntArray, X: Array,
           tol: float = TOL) -> BoolArray:
    """Whether each point lies in its element: barycentric coordinates >= ``-tol`` and the
    element map sends ``X`` to the point (to ``tol`` of the element's size, the
    ``dim``-th root of its Jacobian determinant [m])."""
    ok = np.all(barycentric(X) >= -tol, axis=0)
    if isinstance(mapping, MappingAffine) or not ok.any():
        return ok
    dim = X.shape[0]
    back = mapping.F(X[:, :, None], tind=cells)[:, :, 0]
    centre = np.full((dim, cells.size, 1), 1.0 / (dim + 1))
    size = np.abs(mapping.detDF(centre, tind=cells)) ** (1.0 / dim)
    return ok & (np.linalg.norm(back - points, axis=0) <= tol * size[:, 0])


def locate(disc: Discretization, points: ArrayLike, elements: ArrayLike | None = None,
           tol: float = TOL) -> tuple[IntArray, Array]:
    """Element containing each point and the point's reference coordinates there.

    Parameters
    ----------
    disc : Discretization
    points : ndarray (dim, n)
        Reference-configuration points [m] (``dim`` the mesh's dimension).
    elements : array of int, optional
        Elements to search (default: all), e.g. one subdomain's.

    Returns
    -------
    cells : ndarray (n,)
        Element index, ``-1`` where no element of ``elements`` contains the point.
    X : ndarray (dim, n)
        Reference coordinates (clipped onto the reference triangle or tetrahedron; NaN
        outside).
    """
    from scipy.spatial import cKDTree

    mesh = disc.mesh
    P = np.asarray(points, dtype=float)
    els = np.arange(mesh.nelements) if elements is None else np.asarray(elements, dtype=int)
    n = P.shape[1]
    cells = -np.ones(n, dtype=int)
    X = np.full((P.shape[0], n), np.nan)
    if els.size == 0 or n == 0:
        return cells, X
    centroids = mesh.p[:, mesh.t[:, els]].mean(axis=1)
    k = min(16, els.size)
    nearest = cKDTree(centroids.T).query(P.T, k)[1].reshape(n, k)
    for j in range(k):
        todo = np.nonzero(cells < 0)[0]
        if todo.size == 0:
            break
        _accept(disc, P, els[nearest[todo, j]], todo, cells, X, tol)
    todo = np.nonzero(cells < 0)[0]
    if todo.size:   # far from every centroid searched: all elements whose box holds it
        lo, hi = _boxes(disc, els, tol)
        for chunk in np.array_split(todo, max(1, todo.size * els.size // 2_000_000 + 1)):
            hit = np.all((P[:, chunk, None] >= lo[:, None, :])
                         & (P[:, chunk, None] <= hi[:, None, :]), axis=0)
            ip, ie = np.nonzero(hit)
            if ip.size:
                _accept(disc, P, els[ie], chunk[ip], cells, X, tol)
    return cells, X


def _accept(disc: Discretization, P: Array, cand: IntArray, idx: IntArray, cells: IntArray,
            X: Array, tol: float) -> None:
    """Give the points ``idx`` their candidate elements ``cand`` where they lie inside
    (a point listed with several candidates gets the first that holds it)."""
    mapping = bases(disc)["P2V"].mapping
    if not isinstance(mapping, MappingAffine):
        near = _near(disc.mesh, P[:, idx], cand)
        idx, cand = idx[near], cand[near]
        if idx.size == 0:
            return
    Xc = reference_coordinates(mapping, P[:, idx], cand)
    ok = np.nonzero(inside(mapping, P[:, idx], cand, Xc, tol))[0]
    pts, first = np.unique(idx[ok], return_index=True)
    cells[pts] = cand[ok[first]]
    X[:, pts] = _clip_to_simplex(Xc[:, ok[first]])


def _clip_to_simplex(X: Array) -> Array:
    """Reference coordinates ``(dim, n)`` moved onto the reference simplex (a point found
    within the tolerance just outside its element)."""
    X = np.clip(X, 0.0, 1.0)
    s = X.sum(axis=0)
    return np.where(s > 1.0, X / np.maximum(s, 1.0), X)


def _boxes(disc: Discretization, els: IntArray, tol: float) -> tuple[Array, Array]:
    """Bounding boxes ``(dim, ne)`` of elements (their P2 nodes: six on a triangle, ten on
    a tetrahedron), widened by ``tol`` times their size."""
    b2 = bases(disc)["P2"]
    nodes = b2.doflocs[:, b2.element_dofs[:, els]]   # (dim, nloc, ne)
    lo, hi = nodes.min(axis=1), nodes.max(axis=1)
    pad = tol * (hi - lo).max(axis=0)
    return lo - pad, hi + pad


def opposite_vertices(mesh: Mesh, cells: IntArray) -> IntArray:
    """Local vertex ``(nfacets, n)`` of each element ``cells (n,)`` opposite each of its
    facets ``mesh.t2f[:, cells]`` (row ``r``: the vertex not on facet ``t2f[r]``), found
    by comparing the vertex sets, so it holds for any ``t2f`` ordering (triangles: edges
    0-1, 1-2, 0-2 give 2, 0, 1; tetrahedra: faces 012, 013, 023, 123 give 3, 2, 1, 0)."""
    nv = mesh.facets.shape[0] + 1
    verts = mesh.t[:nv, cells]                                  # (nv, n)
    fverts = mesh.facets[:, mesh.t2f[:, cells]]                 # (nv - 1, nfacets, n)
    on = (verts[None, :, None, :] == fverts[:, None]).any(axis=0)   # (nv, nfacets, n)
    return np.argmin(on, axis=0)


def on_facets(mesh: Mesh, cells: IntArray, X: Array, facets: IntArray) -> BoolArray:
    """Whether each point, at reference coordinates ``X (dim, n)`` in element ``cells
    (n,)``, lies on one of ``facets`` (facet indices): on facet ``t2f[r]`` of its element
    when the barycentric coordinate of the vertex opposite it is <= :data:`TOL`."""
    tagged = np.zeros(mesh.facets.shape[1], dtype=bool)
    tagged[facets] = True
    lam = barycentric(X)
    on = lam[opposite_vertices(mesh, cells), np.arange(cells.size)] <= TOL   # (nfacets, n)
    return np.any(tagged[mesh.t2f[:, cells]] & on, axis=0)


def interface_crossings(disc: Discretization, a: ArrayLike, b: ArrayLike) -> Array:
    """Distances from ``a`` [m] at which the segment ``a``-``b`` crosses an interface facet,
    sorted and without repeats. In 2D the facets are quadratic curves through their P2
    mid-side node (curved interfaces are exact), in 3D plane triangles (the 3D meshes are
    affine). A segment running along a facet (in 3D: lying in its plane) has no crossing
    there."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    length = float(np.linalg.norm(b - a))
    crossings = _triangle_crossings if mesh_dim(disc) == 3 else _curve_crossings
    found: list[float] = []
    for s in disc.interfaces:
        found.extend(crossings(disc, np.asarray(disc.mesh.boundaries[s], dtype=int), a, b))
    out = np.sort(np.array(found))
    if out.size:
        out = out[np.concatenate([[True], np.diff(out) > 1e-9 * length])]
    return out


def _curve_crossings(disc: Discretization, f: IntArray, a: Array, b: Array) -> list[float]:
    """Distances from ``a`` [m] at which the 2D segment ``a``-``b`` crosses the quadratic
    curves of facets ``f`` (with repeats)."""
    mesh = disc.mesh
    b2 = bases(disc)["P2"]
    d = b - a
    length = float(np.linalg.norm(d))
    nu = np.array([-d[1], d[0]]) / length
    out = []
    A, B = mesh.p[:, mesh.facets[0, f]], mesh.p[:, mesh.facets[1, f]]
    M = b2.doflocs[:, b2.facet_dofs[0, f]]
    # c(xi) = A + xi (4M - 3A - B) + xi^2 (2A + 2B - 4M); nu . (c - a) = 0
    c2, c1, c0 = (nu @ (2 * A + 2 * B - 4 * M), nu @ (4 * M - 3 * A - B), nu @ (A - a[:, None]))
    for q2, q1, q0, j in zip(c2, c1, c0, range(f.size), strict=True):
        for xi in _roots(q2, q1, q0, length):
            pt = A[:, j] + xi * (4 * M[:, j] - 3 * A[:, j] - B[:, j]) \
                + xi**2 * (2 * A[:, j] + 2 * B[:, j] - 4 * M[:, j])
            sc = float(d @ (pt - a)) / length
            if -1e-12 * length <= sc <= length * (1 + 1e-12):
                out.append(min(max(sc, 0.0), length))
    return out


def _triangle_crossings(disc: Discretization, f: IntArray, a: Array, b: Array,
                        tol: float = 1e-9) -> list[float]:
    """Distances from ``a`` [m] at which the 3D segment ``a``-``b`` meets the plane
    triangles of facets ``f`` (with repeats: a crossing on a shared edge or vertex is
    found in every facet there). Moeller-Trumbore, all facets at once. A facet parallel
    to the segment (``|cos| <= tol`` between the segment and the facet's normal), in
    particular one whose plane holds the segment, has no crossing; barycentric
    coordinates within ``tol`` of the triangle's bounds count."""
    mesh = disc.mesh
    A, B, C = (mesh.p[:, mesh.facets[i, f]] for i in range(3))      # (3, nf) [m]
    d = b - a
    length = float(np.linalg.norm(d))
    e1, e2 = B - A, C - A
    h = np.cross(d[:, None], e2, axis=0)
    det_ = np.einsum("ij,ij->j", e1, h)                                 # = -d . (e1 x e2)
    normal = np.linalg.norm(np.cross(e1, e2, axis=0), axis=0)
    ok = np.abs(det_) > tol * length * normal
    inv = np.where(ok, 1.0 / np.where(ok, det_, 1.0), 0.0)
    r = a[:, None] - A
    u = np.einsum("ij,ij->j", r, h) * inv
    qv = np.cross(r, e1, axis=0)
    v = (d @ qv) * inv
    w = np.einsum("ij,ij->j", e2, qv) * inv                             # along a-b, in [0, 1]
    hit = ok & (u >= -tol) & (v >= -tol) & (u + v <= 1 + tol) & (w >= -1e-12) \
        & (w <= 1 + 1e-12)
    return list(np.clip(w[hit], 0.0, 1.0) * length)


def _roots(q2: float, q1: float, q0: float, scale: float) -> list[float]:
    """Roots in [0, 1] of ``q2 xi^2 + q1 xi + q0`` (coefficients in m; a facet along the
    segment, all coefficients ~0, has none)."""
    tiny = 1e-12 * scale
    if max(abs(q2), abs(q1), abs(q0)) <= tiny:
        return []
    if abs(q2) <= tiny:
        r = [-q0 / q1] if abs(q1) > tiny else []
    else:
        disc = q1 * q1 - 4 * q2 * q0
        if disc < 0:
            return []
        sq = np.sqrt(disc)
        r = [(-q1 - sq) / (2 * q2), (-q1 + sq) / (2 * q2)]
    return [min(max(x, 0.0), 1.0) for x in r if -1e-9 <= x <= 1 + 1e-9]


def crossing_sides(disc: Discretization, a: Array, b: Array, length: float,
                   cross: Iterable[float]) -> list[tuple[float, str, str]]:
    """``(s, subdomain before, subdomain after)`` of the crossings ``cross`` (distances
    from ``a`` [m], :func:`interface_crossings`) of the segment ``a``-``b`` of length
    ``length`` [m] that separate two subdomains (the ends excluded)."""
    d = (b - a) / length
    eps = 1e-7 * length
    out = []
    for sc in cross:
        if sc <= eps or sc >= length - eps:
            continue
        pts = np.array([a + d * (sc - eps), a + d * (sc + eps)]).T
        before, after = (subdomain_at(disc, pts[:, j]) for j in range(2))
        if before is not None and after is not None and before != after:
            out.append((float(sc), before, after))
    return out


def subdomain_at(disc: Discretization, point: Array) -> str | None:
    """The name of the subdomain holding ``point (dim,)`` [m], or None outside the mesh."""
    cells, _ = locate(disc, point[:, None])
    return None if cells[0] < 0 else disc.subdomains[disc.owner[cells[0]]]
