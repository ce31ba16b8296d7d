"""The elements split over ranks, and each dof's owner.

A partition is an array ``part`` of the mesh's elements' ranks. Interface facets go with
their minus-side element and outer facets with their element
(:class:`skporo.fem.discretization.Discretization`, ``owned``), so each integral is
assembled on exactly one rank. A dof is owned by the lowest rank among the elements
(or, for a multiplier, the interface facets) it belongs to; the PETSc numbering puts each
rank's dofs in one contiguous range, in the global order within it.
"""

from __future__ import annotations

import numpy as np


def centroids(mesh) -> np.ndarray:
    """Element centroids ``(dim, ne)`` [m]."""
    return mesh.p[:, mesh.t].mean(axis=1)


def bisection(mesh, nparts: int) -> np.ndarray:
    """Recursive coordinate bisection of the elements into ``nparts`` parts of equal
    size (within one element): each cut is across the longest side of the part's
    bounding box, at the element count that splits the ranks in proportion."""
    if nparts < 1:
        raise ValueError(f"partition: nparts = {nparts} must be >= 1")
    c = centroids(mesh)
    part = np.zeros(mesh.nelements, dtype=np.int32)

    def split(idx, first, n):
        if n == 1:
            part[idx] = first
            return
        pts = c[:, idx]
        axis = int(np.argmax(pts.max(axis=1) - pts.min(axis=1)))
        order = idx[np.lexsort((pts[1 - axis] if c.shape[0] > 1 else pts[0], pts[axis]))]
        n1 = n // 2
        k = int(round(idx.size * n1 / n))
        split(order[:k], first, n1)
        split(order[k:], first + n1, n - n1)

    split(np.arange(mesh.nelements), 0, nparts)
    return part


def strips(mesh, nparts: int, axis: int = 0) -> np.ndarray:
    """Strips of equal element count across coordinate ``axis`` (0: cuts at constant X,
    1: constant Y)."""
    if nparts < 1:
        raise ValueError(f"partition: nparts = {nparts} must be >= 1")
    c = centroids(mesh)
    order = np.lexsort((c[1 - axis], c[axis]))
    part = np.empty(mesh.nelements, dtype=np.int32)
    part[order] = np.arange(mesh.nelements) * nparts // mesh.nelements
    return part


#: Partition methods by name (``partition=`` of the petsc backend).
METHODS = {"bisection": bisection, "x": lambda m, n: strips(m, n, 0),
           "y": lambda m, n: strips(m, n, 1)}


def make_partition(mesh, nparts: int, method="bisection") -> np.ndarray:
    """Element ranks by method name (:data:`METHODS`) or as given (an array of ranks,
    checked)."""
    if isinstance(method, str):
        if method not in METHODS:
            raise ValueError(f"partition {method!r}: use one of {', '.join(METHODS)} "
                             "or an array of element ranks")
        return METHODS[method](mesh, nparts)
    part = np.asarray(method)
    if part.shape != (mesh.nelements,) or not np.issubdtype(part.dtype, np.integer):
        raise ValueError(f"partition: an integer array of the {mesh.nelements} elements' "
                         f"ranks, not {part.dtype} of shape {part.shape}")
    if part.size and (part.min() < 0 or part.max() >= nparts):
        raise ValueError(f"partition: ranks must lie in 0 .. {nparts - 1}")
    return part.astype(np.int32)


def dof_owners(disc, part) -> np.ndarray:
    """Owning rank of every global dof of ``disc.layout``: the lowest rank among the
    elements whose integrals touch it (multipliers: the minus-side elements of the
    interface facets they lie on)."""
    mesh, L = disc.mesh, disc.layout
    owner = np.full(L.size, np.iinfo(np.int32).max, dtype=np.int64)
    ed_u = disc.u_basis.element_dofs              # P2 dofs of every element
    subs = mesh.subdomains

    def mark(name, full_dofs, ranks):
        g = L.global_dofs(name, full_dofs.ravel())
        r = np.broadcast_to(ranks, full_dofs.shape).ravel()
        ok = g >= 0
        np.minimum.at(owner, g[ok], r[ok])

    mark(L.DISPLACEMENT, ed_u, part[None, :])
    for k in disc.subdomains:
        els = np.asarray(subs[k])
        mark(L.velocity(k), ed_u[:, els], part[None, els])
        mark(L.pressure(k), mesh.t[:, els], part[None, els])
    for s, (a, _) in disc.interfaces.items():
        facets = mesh.boundaries[s]
        in_a = disc.owner[mesh.f2t[0, facets]] == disc.subdomains.index(a)
        minus = np.where(in_a, mesh.f2t[0, facets], mesh.f2t[1, facets])
        mark(L.multiplier(s), mesh.facets[:, facets], part[None, minus])
    if np.any(owner == np.iinfo(np.int32).max):
        i = int(np.argmax(owner == np.iinfo(np.int32).max))
        raise RuntimeError(f"dof {i} (block {L.block_of(i)!r}) lies on no element")
    return owner


class Numbering:
    """The PETSc numbering of the global dofs: rank by rank (:func:`dof_owners`), global
    order within a rank. ``order[j]`` is the global dof at PETSc index ``j``, ``index``
    its inverse, ``ranges[r] = (start, stop)`` rank ``r``'s rows."""

    def __init__(self, owner, nranks: int):
        self.owner = owner
        self.order = np.argsort(owner, kind="stable")
        self.index = np.empty_like(self.order)
        self.index[self.order] = np.arange(owner.size)
        counts = np.bincount(owner, minlength=nranks)
        stops = np.cumsum(counts)
        self.ranges = [(int(a - c), int(a)) for a, c in zip(stops, counts, strict=True)]
