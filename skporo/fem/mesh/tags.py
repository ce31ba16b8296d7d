"""Tagged meshes from raw arrays: node coordinates and cells (from gmsh or a file) with
their subdomains, and boundary cells matched to the mesh facets. Lengths in [m]."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from skfem import MeshTri

if TYPE_CHECKING:
    from collections.abc import Mapping

    from numpy.typing import ArrayLike
    from skfem import Mesh

    from ...typing import Array, IntArray


def build_tagged_mesh(points: Array, tri: IntArray, subdomains: Mapping[str, ArrayLike],
                      lines: Mapping[str, ArrayLike], source: str) -> Mesh:
    """Assemble a tagged skfem mesh from raw node/connectivity arrays.

    Parameters
    ----------
    points : (N, 2) float array
        Node coordinates (may contain nodes not used by any triangle).
    tri : (nt, 3) or (nt, 6) int array
        Triangle connectivity into ``points``; six columns = quadratic triangles in the
        gmsh/meshio order (v0, v1, v2, m01, m12, m20).
    subdomains : dict name -> element indices (rows of ``tri``)
    lines : dict name -> (nl, 2) int array of segment end nodes (indices into ``points``)
    source : str
        Used in error messages (file name or "gmsh").

    Returns
    -------
    MeshTri or MeshTri2, all elements counter-clockwise (positive Jacobian at the vertices).
    """
    from skfem import MeshTri2

    points = np.asarray(points, dtype=float)
    tri = np.asarray(tri, dtype=np.int64).copy()
    if tri.ndim != 2 or tri.shape[1] not in (3, 6) or tri.shape[0] == 0:
        raise ValueError(f"{source}: no triangles (connectivity shape {tri.shape})")
    quadratic = tri.shape[1] == 6

    # renumber: vertices first (sorted), then the mid-edge nodes; unused nodes dropped.
    # With this ordering MeshTri2.__post_init__ keeps vertex indices unchanged.
    verts = np.unique(tri[:, :3])
    mids = np.unique(tri[:, 3:]) if quadratic else np.zeros(0, dtype=np.int64)
    if quadratic and np.intersect1d(verts, mids).size:
        raise ValueError(f"{source}: a node is both a triangle vertex and a mid-edge node")
    new = np.full(points.shape[0], -1, dtype=np.int64)
    new[verts] = np.arange(verts.size)
    new[mids] = verts.size + np.arange(mids.size)
    p = np.ascontiguousarray(points[np.concatenate([verts, mids])].T)
    tri = new[tri]

    # counter-clockwise orientation (swap v0 <-> v1, and then m12 <-> m20)
    a, b, c = (p[:, tri[:, k]] for k in range(3))
    det = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    flip = det < 0
    tri[flip, 0], tri[flip, 1] = tri[flip, 1], tri[flip, 0].copy()
    if quadratic:
        tri[flip, 4], tri[flip, 5] = tri[flip, 5], tri[flip, 4].copy()

    if quadratic:
        mesh = MeshTri2(p, np.ascontiguousarray(tri.T))
        if mesh.nfacets != mids.size:
            raise ValueError(
                f"{source}: {mids.size} mid-edge nodes for {mesh.nfacets} edges; the "
                "quadratic mesh is not conforming (duplicated mid-edge nodes?)")
    else:
        mesh = MeshTri(p, np.ascontiguousarray(tri.T), sort_t=False)

    sub = {name: np.unique(np.asarray(ix, dtype=np.int64)).astype(np.int32)
           for name, ix in subdomains.items()}
    if sub:
        mesh = mesh.with_subdomains(sub)

    if lines:
        nv = mesh.t.max() + 1
        fkey = np.sort(mesh.facets, axis=0).astype(np.int64)
        fkey = fkey[0] * nv + fkey[1]
        order = np.argsort(fkey)
        fsorted = fkey[order]
        bnd = {}
        for name, seg in lines.items():
            seg = new[np.asarray(seg, dtype=np.int64).reshape(-1, 2)]
            bad = np.any(seg < 0, axis=1)
            ok = ~bad
            seg_s = np.sort(seg, axis=1)
            key = seg_s[:, 0] * nv + seg_s[:, 1]
            pos = np.minimum(np.searchsorted(fsorted, key), fsorted.size - 1)
            ok &= fsorted[pos] == key
            if not np.all(ok):
                i = np.nonzero(~ok)[0]
                raise ValueError(
                    f"{source}: {i.size} line cell(s) of tag {name!r} match no triangle "
                    f"edge (first: line {i[0]} with end points "
                    f"{points[np.asarray(lines[name]).reshape(-1, 2)[i[0]]].tolist()})")
            bnd[name] = np.unique(order[pos]).astype(np.int32)
        mesh = mesh.with_boundaries(bnd, boundaries_only=False)
    return mesh


def facets_of(mesh: Mesh, tri: IntArray, what: str = "mesh") -> IntArray:
    """Mesh facet indices of the triangles ``tri (3, n)`` (vertex indices); ``ValueError``
    naming ``what`` if one is not a facet."""
    key = np.sort(mesh.facets, axis=0)
    want = np.sort(tri, axis=0)
    n = mesh.nvertices
    k1 = (key[0].astype(np.int64) * n + key[1]) * n + key[2]
    k2 = (want[0].astype(np.int64) * n + want[1]) * n + want[2]
    order = np.argsort(k1)
    pos = np.searchsorted(k1[order], k2)
    if np.any(pos >= k1.size) or np.any(k1[order][np.minimum(pos, k1.size - 1)] != k2):
        bad = int(np.argmax((pos >= k1.size)
                            | (k1[order][np.minimum(pos, k1.size - 1)] != k2)))
        raise ValueError(f"{what}: triangle {bad} (vertices {tri[:, bad].tolist()}) is not "
                         "a facet of the tetrahedra")
    return np.sort(order[pos])
