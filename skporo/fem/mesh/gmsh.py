"""Unstructured meshes from gmsh: the square with a circular inclusion (triangles, optionally
curved, optionally with a structured boundary-layer ring) and the cube with a spherical
inclusion (tetrahedra). Meshing is deterministic (one thread, fixed algorithm, user
configuration files not read). Lengths in [m]."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .checks import check_mesh
from .structured import graded_spacing
from .tags import build_tagged_mesh, facets_of

if TYPE_CHECKING:
    import os

    from skfem import Mesh

    from ...typing import Array

#: Box faces: tag -> (axis, side): the plane ``X_axis = 0`` (side 0) or ``= L`` (side 1).
FACES = {"left": (0, 0), "right": (0, 1), "bottom": (1, 0), "top": (1, 1),
         "back": (2, 0), "front": (2, 1)}


def _progression(thickness: float, first: float, ratio: float = 1.25) -> Array:
    """Cell boundaries ``0 = q_0 < ... < q_n = thickness`` [m] of a geometric grading whose
    first cell is ``first`` and whose ratio is at most ``ratio`` (the fewest cells; the
    ratio is then adjusted so they fill the thickness exactly, :func:`graded_spacing`)."""
    n = max(1, int(np.ceil(np.log1p(thickness * (ratio - 1) / first) / np.log(ratio))))
    return graded_spacing(0.0, thickness, n, first, toward=(True, False))


def inclusion_mesh(L: float = 1e-2, radius: float | None = None, h: float | None = None,
                   order: int = 1, quiet: bool = True, *, h_circle: float | None = None,
                   save: str | os.PathLike[str] | None = None, msh_version: float = 4.1,
                   layer: tuple[float, float] | None = None) -> Mesh:
    """Square ``[0, L]^2`` with a circular inclusion, meshed with gmsh.

    The geometry is built with gmsh's built-in kernel: four circle arcs (exact circle)
    bound both the disk surface and the hole of the matrix surface, so the two surfaces
    share their mesh along the circle (conforming interface, no duplicated nodes).
    Meshing is deterministic: one thread, Frontal-Delaunay (``Mesh.Algorithm = 6``),
    user configuration files are not read.

    Parameters
    ----------
    L : float
        Side of the square [m].
    radius : float, optional
        Radius R of the inclusion centered at (L/2, L/2) [m]; default ``L / 4``.
        Must satisfy ``0 < R < L / 2``.
    h : float, optional
        Target mesh size [m]; default ``L / 16``.
    order : {1, 2}
        1: straight triangles (:class:`skfem.MeshTri`); the circle is then a polygon
        whose chord error (sagitta) is about ``h**2 / (8 R)``, area error ~ h^2.
        2: isoparametric quadratic triangles (:class:`skfem.MeshTri2`); the mid-edge nodes
        of the facets on the circle lie on the circle (area error ~ h^4).
    quiet : bool
        Silence gmsh (``General.Terminal = 0``).
    h_circle : float, optional
        Optional local refinement: target size on the circle. If smaller than ``h`` the
        size grows linearly from ``h_circle`` on the circle to ``h`` at a distance
        ``R / 2`` from it (gmsh Distance + Threshold fields). Default: ``h`` (uniform).
    layer : (thickness, first) or None
        A structured boundary-layer ring on both sides of the circle [m]: between
        ``R - thickness`` and ``R + thickness`` the mesh is a polar grid, ``h_circle``
        along the circle and geometrically graded across it, the cells touching the
        circle ``first`` thick (gmsh transfinite quarter-annuli). For the Brinkman layers
        at the interface, which are much thinner than any affordable isotropic size.
        The unstructured parts are sized from ``h_circle`` at the ring to ``h`` at a
        distance ``R / 2`` from it. Default: no ring.
    save : str or path, optional
        Also write gmsh's mesh to this file (format from the extension, e.g. ``.msh``)
        before converting; useful to inspect it or to test :func:`read_mesh`.
    msh_version : float
        ``Mesh.MshFileVersion`` used by ``save`` for ``.msh`` files (4.1 or 2.2).

    Returns
    -------
    MeshTri or MeshTri2
        Subdomains ``"A"`` (square minus disk) and ``"B"`` (disk); boundaries
        ``"bottom"``, ``"top"``, ``"left"``, ``"right"`` and the interface ``"S"`` (circle,
        interior facets). All triangles counter-clockwise.

    Notes
    -----
    gmsh is initialized here only if it is not already; in that case it is finalized on
    exit (also on error). If the caller already initialized gmsh, its session is left
    alive: the model created here is removed and the options changed here are restored.
    """
    import gmsh

    L = float(L)
    R = L / 4 if radius is None else float(radius)
    h = L / 16 if h is None else float(h)
    hc = h if h_circle is None else float(h_circle)
    if not L > 0:
        raise ValueError(f"inclusion_mesh: L = {L} must be positive")
    if not 0 < R < L / 2:
        raise ValueError(f"inclusion_mesh: radius = {R} must lie in (0, L/2 = {L / 2})")
    if not (h > 0 and hc > 0):
        raise ValueError(f"inclusion_mesh: mesh sizes h = {h}, h_circle = {hc} must be > 0")
    if order not in (1, 2):
        raise ValueError(f"inclusion_mesh: order = {order} must be 1 or 2")
    if layer is not None:
        thick, first = (float(v) for v in layer)
        if not (0 < first < thick < min(R, L / 2 - R)):
            raise ValueError(f"inclusion_mesh: layer = {layer} needs 0 < first < thickness "
                             f"< min(R, L/2 - R) = {min(R, L / 2 - R)}")

    own = not gmsh.isInitialized()
    if own:
        gmsh.initialize(readConfigFiles=False, interruptible=False)
    options = {
        "General.Terminal": 0 if quiet else 1,
        "General.NumThreads": 1,
        "Mesh.Algorithm": 6,
        "Mesh.RandomFactor": 1e-9,
        "Mesh.MeshSizeFromCurvature": 0,
        "Mesh.MeshSizeFromPoints": 1,
        "Mesh.MeshSizeExtendFromBoundary": 1,
        "Mesh.MeshSizeMin": min(h, hc),
        "Mesh.MeshSizeMax": max(h, hc),
        "Mesh.ElementOrder": 1,
        "Mesh.SecondOrderLinear": 0,
        "Mesh.HighOrderOptimize": 0,
        "Mesh.SaveAll": 0,
        "Mesh.MshFileVersion": float(msh_version),
    }
    saved = {}
    previous_model = None
    try:
        if not own:
            try:
                previous_model = gmsh.model.getCurrent()
            except Exception:
                previous_model = None
        for key, val in options.items():
            saved[key] = gmsh.option.getNumber(key)
            gmsh.option.setNumber(key, val)
        gmsh.model.add("skporo_inclusion")
        geo = gmsh.model.geo
        c = L / 2
        sq = [geo.addPoint(x, y, 0.0, h) for x, y in ((0, 0), (L, 0), (L, L), (0, L))]
        bottom, right, top, left = (geo.addLine(sq[i], sq[(i + 1) % 4]) for i in range(4))
        center = geo.addPoint(c, c, 0.0, hc)

        def circle_arcs(r: float) -> tuple[list[int], list[int]]:
            pts = [geo.addPoint(c + r * np.cos(a), c + r * np.sin(a), 0.0, hc)
                   for a in 0.5 * np.pi * np.arange(4)]
            return pts, [geo.addCircleArc(pts[i], center, pts[(i + 1) % 4]) for i in range(4)]

        cp, arcs = circle_arcs(R)
        outer = geo.addCurveLoop([bottom, right, top, left])
        ring: dict[str, list[int]] = {"A": [], "B": []}
        if layer is None:
            hole = inner = arcs
        else:
            # polar grid: quarter-annuli on both sides of the circle, transfinite
            pin, inner = circle_arcs(R - thick)
            pout, hole = circle_arcs(R + thick)
            ntan = max(2, int(np.ceil(0.5 * np.pi * R / hc)))
            q = _progression(thick, first)
            nrad = len(q) - 1
            rin = [geo.addLine(pin[i], cp[i]) for i in range(4)]     # towards the circle
            rout = [geo.addLine(cp[i], pout[i]) for i in range(4)]   # away from it
            for k in range(4):
                for side, radial, a_in, a_out in (("B", rin, inner[k], arcs[k]),
                                                  ("A", rout, arcs[k], hole[k])):
                    loop = geo.addCurveLoop([radial[k], a_out, -radial[(k + 1) % 4], -a_in])
                    ring[side].append(geo.addPlaneSurface([loop]))
            for a in arcs + inner + hole:     # geo-kernel constraints survive synchronize
                geo.mesh.setTransfiniteCurve(a, ntan + 1)
            ratio = (q[2] - q[1]) / (q[1] - q[0]) if nrad > 1 else 1.0
            for k in range(4):
                geo.mesh.setTransfiniteCurve(rin[k], nrad + 1, "Progression", 1 / ratio)
                geo.mesh.setTransfiniteCurve(rout[k], nrad + 1, "Progression", ratio)
            for sfc in ring["A"] + ring["B"]:
                geo.mesh.setTransfiniteSurface(sfc, "Alternate")
        surf_a = geo.addPlaneSurface([outer, geo.addCurveLoop(hole)])
        surf_b = geo.addPlaneSurface([geo.addCurveLoop(inner)])
        geo.synchronize()
        # the center point is only used to define the arcs; it is not meshed (not embedded)
        groups = {
            (2, "A"): [surf_a] + ring["A"], (2, "B"): [surf_b] + ring["B"],
            (1, "bottom"): [bottom], (1, "top"): [top], (1, "left"): [left],
            (1, "right"): [right], (1, "S"): arcs,
        }
        for (dim, name), ents in groups.items():
            tag = gmsh.model.addPhysicalGroup(dim, ents)
            gmsh.model.setPhysicalName(dim, tag, name)
        if hc < h:
            f = gmsh.model.mesh.field
            fd = f.add("Distance")
            f.setNumbers(fd, "CurvesList", arcs if layer is None else inner + hole)
            f.setNumber(fd, "Sampling", max(100, int(8 * np.pi * R / hc)))
            ft = f.add("Threshold")
            f.setNumber(ft, "InField", fd)
            f.setNumber(ft, "SizeMin", hc)
            f.setNumber(ft, "SizeMax", h)
            f.setNumber(ft, "DistMin", 0.0)
            f.setNumber(ft, "DistMax", R / 2)
            f.setAsBackgroundMesh(ft)
            gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
        gmsh.model.mesh.generate(2)
        if order == 2:
            gmsh.model.mesh.setOrder(2)
        if save is not None:
            gmsh.write(str(save))

        node_tags, coords, _ = gmsh.model.mesh.getNodes()
        node_tags = np.asarray(node_tags, dtype=np.int64)
        index = np.full(node_tags.max() + 1, -1, dtype=np.int64)
        index[node_tags] = np.arange(node_tags.size)
        points = np.asarray(coords, dtype=float).reshape(-1, 3)[:, :2]
        tri_type = 2 if order == 1 else 9      # 3-node / 6-node triangle
        line_type = 1 if order == 1 else 8     # 2-node / 3-node line
        nper = 3 if order == 1 else 6

        tris, sub, lines = [], {}, {}
        ntri = 0
        for (dim, name), ents in groups.items():
            etype = tri_type if dim == 2 else line_type
            blocks = []
            for e in ents:
                nodes = gmsh.model.mesh.getElementsByType(etype, e)[1]
                blocks.append(index[np.asarray(nodes, dtype=np.int64)])
            conn = np.concatenate(blocks)
            if dim == 2:
                conn = conn.reshape(-1, nper)
                sub[name] = ntri + np.arange(conn.shape[0])
                ntri += conn.shape[0]
                tris.append(conn)
            else:
                lines[name] = conn.reshape(-1, 2 if order == 1 else 3)[:, :2]
    finally:
        try:
            if gmsh.isInitialized():
                if own:
                    gmsh.finalize()
                else:
                    try:
                        gmsh.model.setCurrent("skporo_inclusion")
                        gmsh.model.remove()
                    except Exception:
                        pass
                    for key, val in saved.items():
                        gmsh.option.setNumber(key, val)
                    if previous_model:
                        try:
                            gmsh.model.setCurrent(previous_model)
                        except Exception:
                            pass
        except Exception:
            pass
    mesh = build_tagged_mesh(points, np.concatenate(tris), sub, lines, "inclusion_mesh")
    check_mesh(mesh, require_ccw=True)
    return mesh


def sphere_inclusion_mesh(L: float = 1e-2, radius: float | None = None, h: float | None = None,
                          h_sphere: float | None = None, quiet: bool = True) -> Mesh:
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
