"""Validation of a tagged mesh (triangles, curved triangles, tetrahedra): degenerate,
folded or inverted elements, duplicated vertices, subdomain and boundary tags."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from skfem import Mesh

    from ...typing import Array, IntArray


def check_mesh(mesh: Mesh, require_ccw: bool = False) -> Mesh:
    """Validate a tagged mesh; raise :class:`ValueError` naming the first problem found.

    Checks
    ------
    * degenerate elements: ``|det J| <= 1e-10 * (longest edge)**2`` at the vertices;
    * inverted (folded) elements: the two elements sharing an interior facet lie on the
      same side of it; for curved (quadratic) elements also a Jacobian determinant that
      changes sign inside the element;
    * with ``require_ccw=True``: any clockwise element (negative Jacobian). Off by default
      because skfem's ``MeshTri`` sorts vertex indices by default (``sort_t=True``, e.g.
      :func:`stacked_rectangles`), which gives valid but clockwise elements;
    * duplicated vertices (same coordinates: non-conforming mesh);
    * subdomains: none defined, index out of range, an element in no subdomain or in two;
    * boundaries: a tag with zero facets, or a facet index out of range.

    Returns the mesh (so ``mesh = check_mesh(make())`` works).
    """
    from skfem.quadrature import get_quadrature

    name = type(mesh).__name__
    nt = mesh.nelements
    t = mesh.t
    p = mesh.p
    if mesh.dim() == 3:
        _check_tetrahedra(mesh, name, require_ccw)
        return _check_tags(mesh, name, nt)
    # Jacobian at vertices (and, for curved elements, at interior quadrature points)
    X = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    curved = not getattr(mesh, "affine", True) or p.shape[1] > t.max() + 1
    if curved:
        X = np.hstack([X, get_quadrature(mesh.refdom, 4)[0]])
    if curved:
        with np.errstate(all="ignore"):
            det = mesh.mapping().detDF(X)  # (nt, npoints)
    else:
        a, b, c = (p[:, t[k]] for k in range(3))
        det = ((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))[:, None]
    edges = p[:, t[[1, 2, 0]]] - p[:, t]  # (2, 3, nt)
    hmax2 = np.max(np.sum(edges ** 2, axis=0), axis=0)
    degenerate = np.nonzero(np.min(np.abs(det), axis=1) <= 1e-10 * hmax2)[0]
    if degenerate.size:
        raise ValueError(f"check_mesh: {degenerate.size} degenerate element(s) (zero area) "
                         f"in {name}; first: {degenerate[:5].tolist()}")
    if curved:
        mixed = np.nonzero(np.any(np.sign(det) != np.sign(det[:, :1]), axis=1))[0]
        if mixed.size:
            raise ValueError(f"check_mesh: {mixed.size} inverted curved element(s) (Jacobian "
                             f"changes sign) in {name}; first: {mixed[:5].tolist()}")
    f2t = mesh.f2t
    interior = np.nonzero(f2t[1] >= 0)[0]
    fa, fb = mesh.facets[:, interior]
    d = p[:, fb] - p[:, fa]

    def side(e: IntArray) -> Array:
        opp = np.sum(t[:, e], axis=0) - fa - fb  # vertex of e not on the facet
        w = p[:, opp] - p[:, fa]
        return np.sign(d[0] * w[1] - d[1] * w[0])

    folded = interior[side(f2t[0, interior]) * side(f2t[1, interior]) >= 0]
    if folded.size:
        elems = np.unique(f2t[:, folded])
        raise ValueError(f"check_mesh: {elems.size} inverted (folded) element(s) in {name}: "
                         f"neighbours on the same side of {folded.size} facet(s); first "
                         f"elements: {elems[:5].tolist()}")
    if require_ccw:
        cw = np.nonzero(np.any(det < 0, axis=1))[0]
        if cw.size:
            raise ValueError(f"check_mesh: {cw.size} negatively oriented (clockwise) "
                             f"element(s) in {name}; first: {cw[:5].tolist()}")
    nv = t.max() + 1
    pv = p[:, :nv]
    scale = max(float(np.ptp(pv)), 1e-300)
    keys = np.round(pv / (1e-10 * scale)).astype(np.int64)
    _, inv, counts = np.unique(keys.T, axis=0, return_inverse=True, return_counts=True)
    dup = np.nonzero(counts[inv.ravel()] > 1)[0]
    if dup.size:
        raise ValueError(f"check_mesh: {dup.size} vertices share coordinates with another "
                         f"(non-conforming mesh); first: {dup[:5].tolist()}")
    return _check_tags(mesh, name, nt)


def _check_tags(mesh: Mesh, name: str, nt: int) -> Mesh:
    """The subdomain and boundary checks of :func:`check_mesh`."""
    subs = mesh.subdomains
    if not subs:
        raise ValueError(f"check_mesh: {name} has no subdomains")
    count = np.zeros(nt, dtype=np.int64)
    for sname, ix in subs.items():
        ix = np.asarray(ix)
        if ix.size and (ix.min() < 0 or ix.max() >= nt):
            raise ValueError(f"check_mesh: subdomain {sname!r} has element indices outside "
                             f"[0, {nt})")
        if ix.size == 0:
            raise ValueError(f"check_mesh: subdomain {sname!r} has zero elements")
        np.add.at(count, np.unique(ix), 1)
    none = np.nonzero(count == 0)[0]
    if none.size:
        raise ValueError(f"check_mesh: {none.size} element(s) belong to no subdomain; "
                         f"first: {none[:5].tolist()}")
    many = np.nonzero(count > 1)[0]
    if many.size:
        raise ValueError(f"check_mesh: {many.size} element(s) belong to two or more "
                         f"subdomains; first: {many[:5].tolist()}")
    for bname, ix in (mesh.boundaries or {}).items():
        ix = np.asarray(ix)
        if ix.size == 0:
            raise ValueError(f"check_mesh: boundary tag {bname!r} has zero facets")
        if ix.min() < 0 or ix.max() >= mesh.nfacets:
            raise ValueError(f"check_mesh: boundary tag {bname!r} has facet indices outside "
                             f"[0, {mesh.nfacets})")
    return mesh


def _check_tetrahedra(mesh: Mesh, name: str, require_ccw: bool = False) -> None:
    """The geometric checks of :func:`check_mesh` for (affine) tetrahedra: degenerate
    elements (``|det J| <= 1e-10 h^3``, ``h`` the longest edge), folded elements (the two
    elements of an interior facet on the same side of its plane) and, with
    ``require_ccw``, negatively oriented elements."""
    p, t = mesh.p, mesh.t
    a, b, c, d = (p[:, t[k]] for k in range(4))
    det = np.einsum("ie,ie->e", np.cross(b - a, c - a, axis=0), d - a)
    pairs = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
    h = np.max([np.linalg.norm(p[:, t[i]] - p[:, t[j]], axis=0) for i, j in pairs], axis=0)
    degenerate = np.nonzero(np.abs(det) <= 1e-10 * h**3)[0]
    if degenerate.size:
        raise ValueError(f"check_mesh: {degenerate.size} degenerate element(s) (zero volume) "
                         f"in {name}; first: {degenerate[:5].tolist()}")
    f2t = mesh.f2t
    interior = np.nonzero(f2t[1] >= 0)[0]
    fa, fb, fc = mesh.facets[:, interior]
    nrm = np.cross(p[:, fb] - p[:, fa], p[:, fc] - p[:, fa], axis=0)

    def side(e: IntArray) -> Array:
        opp = np.sum(t[:, e], axis=0) - fa - fb - fc  # vertex of e not on the facet
        return np.sign(np.einsum("ie,ie->e", nrm, p[:, opp] - p[:, fa]))

    folded = interior[side(f2t[0, interior]) * side(f2t[1, interior]) >= 0]
    if folded.size:
        elems = np.unique(f2t[:, folded])
        raise ValueError(f"check_mesh: {elems.size} inverted (folded) element(s) in {name}: "
                         f"neighbours on the same side of {folded.size} facet(s); first "
                         f"elements: {elems[:5].tolist()}")
    if require_ccw:
        neg = np.nonzero(det < 0)[0]
        if neg.size:
            raise ValueError(f"check_mesh: {neg.size} negatively oriented element(s) in "
                             f"{name}; first: {neg[:5].tolist()}")
