"""3D meshes from gmsh: a cube with a spherical inclusion (the 3D interface-viscosity
study). Stacked boxes are :func:`skporo.fem.geometry.stacked_boxes`. Lengths in [m]."""

from __future__ import annotations

import numpy as np

#: Box faces: tag -> (axis, side): the plane ``X_axis = 0`` (side 0) or ``= L`` (side 1).
FACES = {"left": (0, 0), "right": (0, 1), "bottom": (1, 0), "top": (1, 1),
         "back": (2, 0), "front": (2, 1)}


def sphere_inclusion_mesh(L=1e-2, radius=None, h=None, h_sphere=None, quiet=True):
    """The cube ``[0, L]^3`` with a spherical inclusion of radius ``radius`` (default
    ``L/4``) at its centre, meshed with tetrahedra by gmsh (OpenCASCADE kernel: the ball
    and the cube fragmented, so both volumes share the sphere's triangles).

    ``h`` [m]: mesh size away from the sphere (default ``L/8``); ``h_sphere`` [m]: size on
    the sphere (default ``h``), growing linearly to ``h`` over ``radius/2``. One thread,
    deterministic.

    Returns a :class:`skfem.MeshTet` with subdomains ``"A"`` (cube minus ball) and ``"B"``
    (ball), boundaries ``left, right`` (X), ``bottom, top`` (Y), ``back, front`` (Z) and
    the interface ``"S"`` (the sphere, interior facets)."""
    import gmsh
    from skfem import MeshTet

    L = float(L)
    R = L / 4 if radius is None else float(radius)
    h = L / 8 if h is None else float(h)
    hs = h if h_sphere is None else float(h_sphere)
    if not 0 < R < L / 2:
        raise ValueError(f"sphere_inclusion_mesh: radius = {R} must lie in (0, L/2 = {L / 2})")
    if not (h > 0 and hs > 0):
        raise ValueError(f"sphere_inclusion_mesh: mesh sizes h = {h}, h_sphere = {hs} "
                         "must be > 0")
    own = not gmsh.isInitialized()
    if own:
        gmsh.initialize(readConfigFiles=False, interruptible=False)
    try:
        gmsh.model.add("skporo_sphere")
        for key, val in {"General.Terminal": 0 if quiet else 1, "General.NumThreads": 1,
                         "Mesh.RandomFactor": 1e-9, "Mesh.MeshSizeFromCurvature": 0,
                         "Mesh.MeshSizeMin": min(h, hs), "Mesh.MeshSizeMax": max(h, hs),
                         "Mesh.ElementOrder": 1}.items():
            gmsh.option.setNumber(key, val)
        occ = gmsh.model.occ
        box = occ.addBox(0, 0, 0, L, L, L)
        ball = occ.addSphere(L / 2, L / 2, L / 2, R)
        occ.fragment([(3, box)], [(3, ball)])
        occ.synchronize()
        vols = gmsh.model.getEntities(3)
        # the ball is the volume whose centre of mass is the cube's centre and whose
        # volume is 4/3 pi R^3
        inner = min(vols, key=lambda v: abs(occ.getMass(*v) - 4 / 3 * np.pi * R**3))[1]
        sphere = [s for _, s in gmsh.model.getBoundary([(3, inner)], oriented=False)]
        if hs < h:
            f = gmsh.model.mesh.field
            fd = f.add("Distance")
            f.setNumbers(fd, "SurfacesList", sphere)
            ft = f.add("Threshold")
            f.setNumber(ft, "InField", fd)
            f.setNumber(ft, "SizeMin", hs)
            f.setNumber(ft, "SizeMax", h)
            f.setNumber(ft, "DistMin", 0.0)
            f.setNumber(ft, "DistMax", R / 2)
            f.setAsBackgroundMesh(ft)
            gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
        gmsh.model.mesh.generate(3)
        tags, coords, _ = gmsh.model.mesh.getNodes()
        tags = np.asarray(tags, dtype=np.int64)
        index = np.full(tags.max() + 1, -1, dtype=np.int64)
        index[tags] = np.arange(tags.size)
        points = np.asarray(coords, dtype=float).reshape(-1, 3).T
        tets, owner = [], []
        for _, v in vols:
            conn = index[np.asarray(gmsh.model.mesh.getElementsByType(4, v)[1],
                                    dtype=np.int64)].reshape(-1, 4)
            tets.append(conn)
            owner.append(np.full(conn.shape[0], v == inner))
        tris = [index[np.asarray(gmsh.model.mesh.getElementsByType(2, s)[1],
                                 dtype=np.int64)].reshape(-1, 3) for s in sphere]
    finally:
        if own:
            gmsh.finalize()
        else:
            gmsh.model.remove()
    t = np.concatenate(tets).T
    in_b = np.concatenate(owner)
    # drop nodes gmsh kept but no tetrahedron uses (there are none for this geometry)
    used, t = np.unique(t, return_inverse=True)
    t = t.reshape(4, -1)
    remap = np.full(points.shape[1], -1)
    remap[used] = np.arange(used.size)
    mesh = MeshTet(np.ascontiguousarray(points[:, used]), np.ascontiguousarray(t))
    # gmsh's volumes give the subdomains (skfem sorts the vertices of each element, not
    # the elements); element centroids would misplace the matrix's elements between the
    # polyhedral ball and the true sphere
    sub = {"A": np.nonzero(~in_b)[0], "B": np.nonzero(in_b)[0]}
    facets = facets_of(mesh, remap[np.concatenate(tris)].T, "sphere_inclusion_mesh")
    tol = 1e-9 * L
    bnd = {"S": facets}
    bf = mesh.boundary_facets()
    mid = mesh.p[:, mesh.facets[:, bf]].mean(axis=1)
    for name, (axis, side) in FACES.items():
        bnd[name] = bf[np.abs(mid[axis] - side * L) < tol]
    return mesh.with_subdomains(sub).with_boundaries(bnd)


def facets_of(mesh, tri, what="mesh"):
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
