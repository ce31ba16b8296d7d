"""Geometries and meshes with tagged subdomains, boundaries and interfaces.

Convention used everywhere in skporo: a mesh is a :class:`skfem.MeshTri` (or ``MeshTri2``)
whose ``mesh.subdomains`` maps a subdomain name to element indices and whose
``mesh.boundaries`` maps a tag to facet indices. Interfaces are facet tags too (facets
shared by two subdomains). Lengths in [m].
"""

from __future__ import annotations

import numpy as np
from skfem import MeshTri

#: Diagonal directions of :func:`stacked_rectangles`: ``"sw-ne"`` splits every cell along
#: (1, 1) (lower left to upper right; scikit-fem's ``init_tensor``), ``"nw-se"`` along (1, -1).
DIAGONALS = ("sw-ne", "nw-se")


def graded_spacing(a, b, k, h_min=None, toward=(True, True)):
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

    def total(r):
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


def stacked_rectangles(x=(0.0, 1e-2), y=(0.0, 1e-2, 2e-2), n=8, names=("A", "B"),
                       interface_names=None, diagonal="sw-ne", h_interface=None,
                       ny=None, grade_walls=()) -> MeshTri:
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
    ys = [y[:1]]
    nsub = len(names)
    for j, (a, b) in enumerate(zip(y[:-1], y[1:], strict=False)):
        k = max(1, int(round(n * (b - a) / L))) if ny is None else int(ny[j])
        toward = (j > 0 or "bottom" in grade_walls,        # interface or graded wall below
                  j < nsub - 1 or "top" in grade_walls)    # ... and above
        ys.append(graded_spacing(a, b, k, h_interface, toward)[1:])
    ys = np.concatenate(ys)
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
    bnd = {
        "left": lambda p: np.abs(p[0] - x[0]) < tol,
        "right": lambda p: np.abs(p[0] - x[1]) < tol,
        "bottom": lambda p: np.abs(p[1] - y[0]) < tol,
        "top": lambda p: np.abs(p[1] - y[-1]) < tol,
    }
    for iname, yi in zip(interface_names, y[1:-1], strict=False):
        bnd[iname] = lambda p, yi=yi: np.abs(p[1] - yi) < tol
    mesh = mesh.with_subdomains(sub)
    return mesh.with_boundaries(bnd, boundaries_only=False)


def bend_interfaces(mesh, y, curves, order=2):
    """Move the interfaces ``Y = y[j]`` of a :func:`stacked_rectangles` mesh onto curves.

    Every node of subdomain ``j`` (between ``y[j]`` and ``y[j+1]``) moves vertically by the
    blend ``Y -> lo(X) + (Y - y[j]) / (y[j+1] - y[j]) (hi(X) - lo(X))``, where ``lo`` and
    ``hi`` are the curves of the interfaces below and above (or the straight outer
    boundary): the interface nodes land on ``Y = curves[j-1](X)``, the outer boundary
    stays put, tags and element numbering are unchanged.

    Parameters
    ----------
    mesh : MeshTri
        From :func:`stacked_rectangles` with the same ``y``.
    y : sequence of float
        Subdomain bounds bottom to top [m].
    curves : sequence of callables
        ``f_j(X) -> Y`` [m] for the interfaces ``y[1], ..., y[k-1]``, vectorised; each must
        stay strictly between its neighbours' lines.
    order : {1, 2}
        1: straight-sided triangles through the moved vertices (the interface is the
        polygon through its nodes; geometric error ``O(h^2)``); 2: isoparametric quadratic
        triangles (:class:`skfem.MeshTri2`, mid-edge nodes moved too, so the interface is
        the piecewise quadratic interpolant of the curve; error ``O(h^3)``).

    Returns
    -------
    MeshTri or MeshTri2
    """
    from skfem import MeshTri2

    y = np.asarray(y, dtype=float)
    if len(curves) != len(y) - 2:
        raise ValueError(f"bend_interfaces: {len(curves)} curves for {len(y) - 2} interfaces")
    if order not in (1, 2):
        raise ValueError(f"bend_interfaces: order = {order} must be 1 or 2")
    pts = np.array(MeshTri2.from_mesh(mesh).doflocs if order == 2 else mesh.p, dtype=float)
    tol = 1e-9 * (y[-1] - y[0])
    X, Y = pts
    out = Y.copy()
    for j in range(len(y) - 1):
        sel = (Y >= y[j] - tol) & (Y <= y[j + 1] + tol)
        lo = curves[j - 1](X[sel]) if j > 0 else np.full(sel.sum(), y[0])
        hi = curves[j](X[sel]) if j < len(y) - 2 else np.full(sel.sum(), y[-1])
        if np.any(lo >= hi) or (j > 0 and np.any(lo <= y[j - 1])) or (
                j < len(y) - 2 and np.any(hi >= y[j + 2])):
            raise ValueError(f"bend_interfaces: the curve of interface {j} leaves the strip "
                             f"between its neighbouring lines")
        out[sel] = lo + (Y[sel] - y[j]) / (y[j + 1] - y[j]) * (hi - lo)
    pts[1] = out
    if order == 1:
        return MeshTri(pts, mesh.t, _boundaries=mesh.boundaries,
                       _subdomains=mesh.subdomains, sort_t=False)
    return MeshTri2(pts, mesh.t, _boundaries=mesh.boundaries, _subdomains=mesh.subdomains,
                    sort_t=False)


# ---------------------------------------------------------------------------------------
# Unstructured meshes: gmsh inclusion geometry, file reader, validation
# ---------------------------------------------------------------------------------------

def _build_tagged_mesh(points, tri, subdomains, lines, source):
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


def _progression(thickness, first, ratio=1.25):
    """Cell boundaries ``0 = q_0 < ... < q_n = thickness`` [m] of a geometric grading whose
    first cell is ``first`` and whose ratio is at most ``ratio`` (the fewest cells; the
    ratio is then adjusted so they fill the thickness exactly, :func:`graded_spacing`)."""
    n = max(1, int(np.ceil(np.log1p(thickness * (ratio - 1) / first) / np.log(ratio))))
    return graded_spacing(0.0, thickness, n, first, toward=(True, False))


def inclusion_mesh(L=1e-2, radius=None, h=None, order=1, quiet=True, *, h_circle=None,
                   save=None, msh_version=4.1, layer=None):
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

        def circle_arcs(r):
            pts = [geo.addPoint(c + r * np.cos(a), c + r * np.sin(a), 0.0, hc)
                   for a in 0.5 * np.pi * np.arange(4)]
            return pts, [geo.addCircleArc(pts[i], center, pts[(i + 1) % 4]) for i in range(4)]

        cp, arcs = circle_arcs(R)
        outer = geo.addCurveLoop([bottom, right, top, left])
        ring = {"A": [], "B": []}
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
            conn = []
            for e in ents:
                nodes = gmsh.model.mesh.getElementsByType(etype, e)[1]
                conn.append(index[np.asarray(nodes, dtype=np.int64)])
            conn = np.concatenate(conn)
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
    mesh = _build_tagged_mesh(points, np.concatenate(tris), sub, lines, "inclusion_mesh")
    check_mesh(mesh, require_ccw=True)
    return mesh


def read_mesh(path):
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

    def tag_name(tag, dim):
        return names.get((tag, dim), f"tag{tag}")

    tris, tri_tags, lines = [], [], {}
    for i, blk in enumerate(m.cells):
        tags = (np.asarray(m.cell_data[tag_key][i], dtype=np.int64).ravel()
                if tag_key is not None else np.zeros(len(blk.data), dtype=np.int64))
        if blk.type == tri_type:
            tris.append(np.asarray(blk.data, dtype=np.int64))
            tri_tags.append(tags)
        elif blk.type in ("line", "line3"):
            seg = np.asarray(blk.data, dtype=np.int64)[:, :2]
            for tag in np.unique(tags[tags != 0]):
                name = tag_name(int(tag), 1)
                lines[name] = np.concatenate([lines.get(name, np.zeros((0, 2), np.int64)),
                                              seg[tags == tag]])
    tri = np.concatenate(tris)
    tri_tags = np.concatenate(tri_tags)
    sub = {}
    for tag in np.unique(tri_tags[tri_tags != 0]):
        name = tag_name(int(tag), 2)
        sub[name] = np.concatenate([sub.get(name, np.zeros(0, np.int64)),
                                    np.nonzero(tri_tags == tag)[0]])
    return _build_tagged_mesh(points, tri, sub, lines, f"read_mesh({path!r})")


def check_mesh(mesh, require_ccw=False):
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

    def side(e):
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


def _check_tags(mesh, name, nt):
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


def _check_tetrahedra(mesh, name, require_ccw=False):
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

    def side(e):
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


def stacked_boxes(x=(0.0, 1e-2), y=(0.0, 1e-2, 2e-2), z=(0.0, 1e-2), n=4, names=("A", "B"),
                  interface_names=None):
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

    def ticks(a, b):
        return np.linspace(a, b, max(1, int(round(n * (b - a) / L))) + 1)

    ys = np.unique(np.concatenate([ticks(a, b) for a, b in zip(y[:-1], y[1:], strict=True)]))
    mesh = MeshTet.init_tensor(ticks(*x), ys, ticks(*z))
    if interface_names is None:
        interface_names = ["S"] if len(names) == 2 else [f"S{i + 1}" for i in range(len(names) - 1)]
    mid = mesh.p[:, mesh.t].mean(axis=1)
    sub = {name: np.nonzero((mid[1] > a) & (mid[1] < b))[0]
           for name, a, b in zip(names, y[:-1], y[1:], strict=True)}
    tol = 1e-9 * max(L, y[-1] - y[0], z[1] - z[0])
    bnd = {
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


def bend_interfaces_3d(mesh, y, surfaces, order=2):
    """Move the interface planes ``Y = y[j]`` of a :func:`stacked_boxes` mesh onto
    surfaces ``Y = f_j(X, Z)`` (the 3D twin of :func:`bend_interfaces`).

    Every node of subdomain ``j`` (between ``y[j]`` and ``y[j+1]``) moves in ``Y`` by the
    blend ``Y -> lo + (Y - y[j]) / (y[j+1] - y[j]) (hi - lo)``, with ``lo = f_{j-1}(X, Z)``
    and ``hi = f_j(X, Z)`` the surfaces below and above (or the planar outer faces
    ``Y = y[0]``, ``y[-1]``): the interface nodes land on ``Y = surfaces[j-1](X, Z)``, the
    outer faces stay planar, ``X`` and ``Z`` are unchanged (so the lateral faces stay put
    and a surface meets them where it crosses them), tags and element numbering are
    unchanged.

    Parameters
    ----------
    mesh : MeshTet
        From :func:`stacked_boxes` with the same ``y``.
    y : sequence of float
        Subdomain bounds bottom to top [m].
    surfaces : sequence of callables
        ``f_j(X, Z) -> Y`` [m] for the interfaces ``y[1], ..., y[k-1]``, vectorised; each
        must stay strictly between its neighbours' planes (at every node).
    order : {1, 2}
        1: straight-sided tetrahedra through the moved vertices (:class:`skfem.MeshTet`;
        the interface is the piecewise planar interpolant of the surface); 2:
        isoparametric quadratic tetrahedra (:class:`skfem.MeshTet2`, mid-edge nodes moved
        too, so the interface is the piecewise quadratic interpolant of the surface).

    Returns
    -------
    MeshTet or MeshTet2

    Raises ``ValueError`` if a surface leaves its strip, or (order 2) if the Jacobian of
    the quadratic map changes sign in an element (a surface too steep for the mesh).
    """
    from skfem import MeshTet, MeshTet2
    from skfem.quadrature import get_quadrature

    y = np.asarray(y, dtype=float)
    if mesh.dim() != 3:
        raise ValueError("bend_interfaces_3d: needs a tetrahedral mesh (stacked_boxes); "
                         "use bend_interfaces for triangles")
    if len(surfaces) != len(y) - 2:
        raise ValueError(f"bend_interfaces_3d: {len(surfaces)} surfaces for {len(y) - 2} "
                         "interfaces")
    if order not in (1, 2):
        raise ValueError(f"bend_interfaces_3d: order = {order} must be 1 or 2")
    pts = np.array(MeshTet2.from_mesh(mesh).doflocs if order == 2 else mesh.p, dtype=float)
    tol = 1e-9 * (y[-1] - y[0])
    X, Y, Z = pts
    k = len(y) - 1                      # subdomains
    strip = [(Y >= y[j] - tol) & (Y <= y[j + 1] + tol) for j in range(k)]
    # each surface at the nodes of the two strips it bounds: finite, strictly between
    # the planes below and above its own
    at = []
    for i, f in enumerate(surfaces):
        sel = strip[i] | strip[i + 1]
        v = np.full(Y.shape, np.nan)
        v[sel] = np.broadcast_to(np.asarray(f(X[sel], Z[sel]), dtype=float), (int(sel.sum()),))
        w = v[sel]
        if not (np.all(np.isfinite(w)) and np.all(w > y[i]) and np.all(w < y[i + 2])):
            raise ValueError(f"bend_interfaces_3d: the surface of interface {i} leaves the "
                             f"strip between its neighbouring planes Y = {y[i]:g} and "
                             f"Y = {y[i + 2]:g} (or is not finite)")
        at.append(v)
    out = Y.copy()
    for j in range(k):
        sel = strip[j]
        lo = at[j - 1][sel] if j > 0 else np.full(int(sel.sum()), y[0])
        hi = at[j][sel] if j < k - 1 else np.full(int(sel.sum()), y[-1])
        if np.any(lo >= hi):
            raise ValueError(f"bend_interfaces_3d: the surfaces of interfaces {j - 1} and {j} "
                             "cross")
        out[sel] = lo + (Y[sel] - y[j]) / (y[j + 1] - y[j]) * (hi - lo)
    pts[1] = out
    kw = {"_boundaries": mesh.boundaries, "_subdomains": mesh.subdomains, "sort_t": False}
    if order == 1:
        return MeshTet(pts, mesh.t, **kw)
    bent = MeshTet2(pts, mesh.t, **kw)
    # the quadratic map must keep its orientation inside every element (vertices and
    # interior quadrature points)
    Xr = np.hstack([np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0],
                              [0.0, 0.0, 0.0, 1.0]]), get_quadrature(bent.refdom, 4)[0]])
    det = bent.mapping().detDF(Xr)
    folded = np.nonzero(np.any(np.sign(det) != np.sign(det[:, :1]), axis=1)
                        | np.any(np.abs(det) <= 1e-12 * np.abs(det).max(), axis=1))[0]
    if folded.size:
        raise ValueError(f"bend_interfaces_3d: {folded.size} curved element(s) fold (the "
                         "Jacobian of the quadratic map changes sign); first: "
                         f"{folded[:5].tolist()}")
    return bent


def _read_tetrahedra(m, path):
    """The 3D branch of :func:`read_mesh`: a meshio mesh with ``tetra`` cells."""
    from skfem import MeshTet

    from .geometry3d import facets_of

    unsupported = sorted({b.type for b in m.cells} - {"vertex", "line", "triangle", "tetra"})
    if unsupported:
        raise ValueError(f"read_mesh: unsupported cell types {unsupported} in {path!r} "
                         "(a 3D mesh: linear tetra with triangle boundary cells)")
    key = next((k for k in ("gmsh:physical", "medit:ref") if k in m.cell_data), None)
    if key is None:
        raise ValueError(f"read_mesh: {path!r} has no physical tags (gmsh:physical)")
    names = {(int(d[1]), int(d[0])): n for n, d in (m.field_data or {}).items()
             if np.size(d) >= 2}
    tets, tet_tags, tris = [], [], {}
    for i, blk in enumerate(m.cells):
        tags = np.asarray(m.cell_data[key][i], dtype=np.int64).ravel()
        if blk.type == "tetra":
            tets.append(np.asarray(blk.data, dtype=np.int64))
            tet_tags.append(tags)
        elif blk.type == "triangle":
            for tag in np.unique(tags[tags != 0]):
                name = names.get((2, int(tag)), f"tag{tag}")
                tris[name] = np.concatenate([tris.get(name, np.zeros((0, 3), np.int64)),
                                             np.asarray(blk.data, np.int64)[tags == tag]])
    tet, tet_tags = np.concatenate(tets), np.concatenate(tet_tags)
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
