"""Meshes read from files (any meshio-readable format with physical tags): triangles,
quadratic triangles and tetrahedra, with their subdomains, boundaries and interfaces."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .checks import check_mesh
from .tags import build_tagged_mesh, facets_of

if TYPE_CHECKING:
    import os

    import meshio
    from skfem import Mesh

    from ...typing import IntArray


def read_mesh(path: str | os.PathLike[str]) -> Mesh:
    """Read a triangle mesh with physical tags (any meshio-readable file).

    Triangle cells (``triangle`` or ``triangle6`` -> quadratic :class:`skfem.MeshTri2`)
    become the elements; their integer tag becomes a subdomain and line cells (``line``
    / ``line3``) with a tag become a boundary or interface (matched to the mesh facets by
    their end nodes, so interior facets can be tagged). Tags are read from the cell data
    ``gmsh:physical`` (gmsh ``.msh`` v2 and v4), else ``medit:ref``; the tag name is the
    gmsh physical name when the file has one (``$PhysicalNames``), else ``"tag<N>"``.
    Tag 0 means untagged (such cells are ignored). Points, vertex cells and untagged lines
    are ignored; all triangles are made counter-clockwise.

    A file with ``tetra`` cells is a 3D mesh (:class:`skfem.MeshTet`): tagged tetrahedra
    (gmsh physical volumes) become the subdomains and tagged triangles (physical
    surfaces) the boundaries and interfaces, matched to the mesh facets by their vertices.

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ValueError
        (message naming the file) if meshio cannot read it, it contains no triangles,
        it contains unsupported cells (quads, 3D cells, ...), it is not planar, or a
        tagged line matches no triangle edge.
    """
    import os

    import meshio

    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"read_mesh: no such file: {path!r}")
    try:
        m = meshio.read(path)
    except (Exception, SystemExit) as err:  # meshio raises many types, even SystemExit
        raise ValueError(f"read_mesh: meshio cannot read {path!r}: "
                         f"{type(err).__name__}: {err}") from err

    types = [blk.type for blk in m.cells]
    if "tetra" in types:
        return _read_tetrahedra(m, path)
    tri_types = {"triangle", "triangle6"} & set(types)
    unsupported = sorted(set(types) - {"vertex", "line", "line3", "triangle", "triangle6"})
    if not tri_types:
        raise ValueError(
            f"read_mesh: no triangle cells in {path!r} (cell types found: "
            f"{sorted(set(types)) or 'none'}; only triangle/triangle6 meshes are supported)")
    if unsupported:
        raise ValueError(f"read_mesh: unsupported cell types {unsupported} in {path!r} "
                         "(only triangle/triangle6 with line boundary cells)")
    if len(tri_types) > 1:
        raise ValueError(f"read_mesh: {path!r} mixes linear and quadratic triangles")
    tri_type = tri_types.pop()

    points = np.asarray(m.points, dtype=float)
    if points.shape[1] == 3:
        z = points[:, 2]
        scale = max(float(np.ptp(points[:, :2])), 1e-300)
        if np.ptp(z) > 1e-12 * scale:
            raise ValueError(f"read_mesh: {path!r} is not planar (z varies by {np.ptp(z)})")
    points = points[:, :2]

    tag_key = None
    for key in ("gmsh:physical", "medit:ref"):
        if key in m.cell_data:
            tag_key = key
            break
    names = {}
    for name, data in (m.field_data or {}).items():
        data = np.atleast_1d(data)
        if data.size >= 2:
            names[(int(data[0]), int(data[1]))] = name

    def tag_name(tag: int, dim: int) -> str:
        return names.get((tag, dim), f"tag{tag}")

    tris, tag_blocks = [], []
    lines: dict[str, IntArray] = {}
    for i, blk in enumerate(m.cells):
        tags = (np.asarray(m.cell_data[tag_key][i], dtype=np.int64).ravel()
                if tag_key is not None else np.zeros(len(blk.data), dtype=np.int64))
        if blk.type == tri_type:
            tris.append(np.asarray(blk.data, dtype=np.int64))
            tag_blocks.append(tags)
        elif blk.type in ("line", "line3"):
            seg = np.asarray(blk.data, dtype=np.int64)[:, :2]
            for tag in np.unique(tags[tags != 0]):
                name = tag_name(int(tag), 1)
                lines[name] = np.concatenate([lines.get(name, np.zeros((0, 2), np.int64)),
                                              seg[tags == tag]])
    tri = np.concatenate(tris)
    tri_tags = np.concatenate(tag_blocks)
    sub: dict[str, IntArray] = {}
    for tag in np.unique(tri_tags[tri_tags != 0]):
        name = tag_name(int(tag), 2)
        sub[name] = np.concatenate([sub.get(name, np.zeros(0, np.int64)),
                                    np.nonzero(tri_tags == tag)[0]])
    return build_tagged_mesh(points, tri, sub, lines, f"read_mesh({path!r})")



def _read_tetrahedra(m: meshio.Mesh, path: str) -> Mesh:
    """The 3D branch of :func:`read_mesh`: a meshio mesh with ``tetra`` cells."""
    from skfem import MeshTet

    unsupported = sorted({b.type for b in m.cells} - {"vertex", "line", "triangle", "tetra"})
    if unsupported:
        raise ValueError(f"read_mesh: unsupported cell types {unsupported} in {path!r} "
                         "(a 3D mesh: linear tetra with triangle boundary cells)")
    key = next((k for k in ("gmsh:physical", "medit:ref") if k in m.cell_data), None)
    if key is None:
        raise ValueError(f"read_mesh: {path!r} has no physical tags (gmsh:physical)")
    names = {(int(d[1]), int(d[0])): n for n, d in (m.field_data or {}).items()
             if np.size(d) >= 2}
    tets, tet_blocks = [], []
    tris: dict[str, IntArray] = {}
    for i, blk in enumerate(m.cells):
        tags = np.asarray(m.cell_data[key][i], dtype=np.int64).ravel()
        if blk.type == "tetra":
            tets.append(np.asarray(blk.data, dtype=np.int64))
            tet_blocks.append(tags)
        elif blk.type == "triangle":
            for tag in np.unique(tags[tags != 0]):
                name = names.get((2, int(tag)), f"tag{tag}")
                tris[name] = np.concatenate([tris.get(name, np.zeros((0, 3), np.int64)),
                                             np.asarray(blk.data, np.int64)[tags == tag]])
    tet, tet_tags = np.concatenate(tets), np.concatenate(tet_blocks)
    used, t = np.unique(tet, return_inverse=True)
    new = np.full(len(m.points), -1, dtype=np.int64)
    new[used] = np.arange(used.size)
    mesh = MeshTet(np.ascontiguousarray(np.asarray(m.points, float)[used].T),
                   np.ascontiguousarray(t.reshape(tet.shape).T))
    sub = {names.get((3, int(tag)), f"tag{tag}"): np.nonzero(tet_tags == tag)[0]
           for tag in np.unique(tet_tags[tet_tags != 0])}
    bnd = {}
    for name, tri in tris.items():
        if np.any(new[tri] < 0):
            raise ValueError(f"read_mesh: surface {name!r} in {path!r} has nodes on no "
                             "tetrahedron")
        bnd[name] = facets_of(mesh, new[tri].T, f"read_mesh({path!r}): surface {name!r}")
    mesh = mesh.with_subdomains(sub).with_boundaries(bnd)
    check_mesh(mesh)
    return mesh
