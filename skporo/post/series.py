"""Time series for ParaView: a PVD collection of VTU files with P2 data on quadratic cells,
in 2D (triangles) and 3D (tetrahedra), one code path.

:func:`write_series` writes a directory ``<dir>/`` holding

* ``<name>.pvd`` (``name`` = the directory's name): the collection to open in ParaView.
  One ``DataSet`` per frame and part with the frame's time (``timestep``): part 0 the
  volume, part 1 the interfaces.
* ``frames/<name>_volume_<i>.vtu``: every subdomain as its own block of VTK quadratic
  cells, triangles in 2D (meshio ``triangle6``), tetrahedra in 3D (``tetra10``), nodes
  duplicated on the interfaces, so a field that jumps there (``p``, ``v_f``, ...) keeps
  both values and ParaView draws the jump. Point data at the P2 nodes (vertices and
  mid-edge nodes, curved ones included):

  - ``u_s``, ``v_s``, ``v_f``: the P2 dofs themselves (exactly);
  - ``p``: the P1 dofs at the vertices, their mean at the mid-edge nodes (the P1 field
    exactly, as VTK interpolates a quadratic cell);
  - ``J``, ``phi_f``, ``v_flt``: evaluated in each element at its P2 nodes (six on a
    triangle, ten on a tetrahedron) and averaged over the subdomain's elements sharing
    a node (``Grad u_s`` jumps between elements; exact where ``u_s`` is affine);
  - with ``exact=`` an mms case (of the mesh's dimension): ``<field>_exact`` and
    ``<field>_error`` (numerical minus exact) at the same nodes.

  Vectors have three components (in 2D z = 0), so ParaView's *Warp By Vector* with
  ``u_s`` shows the current configuration (points are the reference configuration).
  Cell data ``subdomain`` (integer); field data ``TimeValue`` (the frame's time [s]) and
  ``subdomain:<name>`` (the integer of each subdomain).
* ``frames/<name>_interface_<i>.vtu``: the interfaces as quadratic lines (``line3``) in
  2D, quadratic triangles (``triangle6``) in 3D, with ``iota`` (and ``iota_exact``,
  ``iota_error``), cell data ``interface``, field data ``interface:<name>``.
* ``<name>.json``: ``format = "skporo-series"``, the times, the files of every frame,
  each array's unit, description, location and part, and the subdomain and interface
  numbers. ParaView shows the plain array names (``p``, ``v_flt``); VTU has no place for
  units, so they are in this file (and in a comment of the PVD file). Under ``space``:
  the interfaces, materials and quadrature orders the result was computed with
  (:mod:`skporo.post.stored`); the step records and counters under ``steps``, ``stats``.
* ``<name>.npz`` (``data`` in the JSON file): the mesh (node coordinates, cells, tags)
  and every frame's time, state vector and solid velocity, float64, exactly.
  :func:`skporo.post.results.open_series` rebuilds the result from it in any process,
  without the problem's code or a solver: probing it (:func:`skporo.post.probe.evaluate`,
  ``line``, jumps, energy) gives the live result's values, bit for bit.

Why PVD + VTU and not XDMF: meshio's XDMF time series needs h5py (not a dependency) and
holds one mesh per file, so the interface's cells (a second point set) would
need a second series; a PVD holds both parts per time, the VTU files are plain VTK
read by ParaView, VisIt, pyvista and meshio, and quadratic cells are native to VTK.

Writing is atomic: everything goes to a temporary directory next to the target, which
then replaces it (``os.replace``); a failed or interrupted write leaves the previous
series (or nothing) at the path. The series lists its files with their SHA-256 in
``skporo-manifest.json`` (:func:`skporo.io.write_manifest`); only an absent path, an
empty directory or one holding nothing but files skporo wrote, unchanged, is replaced
(:func:`skporo.io.check_own_directory`: a user's file added to a series, or an edited
frame, is refused, naming it).
"""

from __future__ import annotations

import json
import os
import shutil
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from ..io import (
    check_output_dir,
    check_own_directory,
    is_writer,
    make_temp_dir,
    replace_directory,
    write_json,
    write_manifest,
)
from .probe import QUANTITIES, PointEvaluator, bases, mesh_dim, ncomp
from .stored import read_arrays, result_from_record, result_to_record, write_arrays

FORMAT = "skporo-series"
#: Version of the metadata: 2 adds the data file (``<name>.npz``) and ``space``.
VERSION = 2
VOLUME_FIELDS = ("u_s", "v_s", "v_f", "p", "J", "phi_f", "v_flt")
INTERFACE_FIELDS = ("iota",)

#: meshio cell types of the volume and of the interfaces by dimension.
VOLUME_CELLS = {2: "triangle6", 3: "tetra10"}
INTERFACE_CELLS = {2: "line3", 3: "triangle6"}

#: Vertex pairs of the mid-edge nodes of VTK's quadratic cells, after the vertices
#: (``VTK_QUADRATIC_TRIANGLE``: 0-1, 1-2, 2-0; ``VTK_QUADRATIC_TETRA``: 0-1, 1-2, 2-0,
#: 0-3, 1-3, 2-3), by the cell's dimension.
VTK_EDGES = {1: ((0, 1),), 2: ((0, 1), (1, 2), (2, 0)),
             3: ((0, 1), (1, 2), (2, 0), (0, 3), (1, 3), (2, 3))}


@dataclass
class SubdomainNodes:
    """The quadratic cells of one subdomain with their own node numbering.

    ``nodes``: scalar P2 dof (node) of each local node; ``conn (ne, nloc)``: local nodes
    of every element in VTK's quadratic-cell order (vertices, then the mid-edge nodes of
    :data:`VTK_EDGES`; :func:`vtk_order`); ``points (dim, nn)`` [m]; ``evaluator`` at the
    ``nloc`` nodes of every element (element by element, in the order of ``conn``)."""

    name: str
    elements: np.ndarray
    nodes: np.ndarray
    conn: np.ndarray
    points: np.ndarray
    evaluator: PointEvaluator


@dataclass
class InterfaceNodes:
    """One interface as quadratic cells (lines in 2D, triangles in 3D): ``vertices`` (mesh
    vertices), ``conn (nf, nloc)`` (the facet's vertices, then its mid-edge nodes in VTK's
    order: one on a line, three on a triangle, :data:`VTK_EDGES`), ``points (dim, nn)``
    [m] (vertices, then the mid-edge nodes), ``mid_ends (nmid, 2)``: the local vertices
    at the ends of every mid-edge node's edge."""

    name: str
    vertices: np.ndarray
    facets: np.ndarray
    conn: np.ndarray
    points: np.ndarray
    mid_ends: np.ndarray


def vtk_order(elem) -> np.ndarray:
    """Permutation ``perm`` of a scalar P2 element's local dofs into VTK's quadratic-cell
    order (``dofs[perm]``: vertices, then mid-edge nodes of :data:`VTK_EDGES`), matched on
    the reference node coordinates (scikit-fem's P2 orders are VTK's: identity); a
    ``ValueError`` if the element's nodes are not those of a P2 simplex."""
    ref = np.asarray(elem.doflocs, dtype=float)             # (nloc, dim)
    dim = ref.shape[1]
    vert = np.vstack([np.zeros(dim), np.eye(dim)])
    want = np.vstack([vert] + [0.5 * (vert[i] + vert[j]) for i, j in VTK_EDGES[dim]])
    dist = np.linalg.norm(want[:, None] - ref[None], axis=2)
    perm = np.argmin(dist, axis=1)
    if want.shape != ref.shape or dist[np.arange(perm.size), perm].max() > 1e-12 \
            or np.unique(perm).size != perm.size:
        raise ValueError(f"{type(elem).__name__}: not a P2 simplex element")
    return perm


def subdomain_nodes(space) -> list[SubdomainNodes]:
    """:class:`SubdomainNodes` of every subdomain, in ``mesh.subdomains`` order."""
    disc = space.disc
    b2 = bases(disc)["P2"]
    perm = vtk_order(b2.elem)
    ref = np.asarray(b2.elem.doflocs, dtype=float)[perm].T   # (dim, nloc), VTK order
    out = []
    for k in disc.subdomains:
        els = np.asarray(disc.mesh.subdomains[k], dtype=int)
        ed = b2.element_dofs[perm][:, els]
        nodes, inv = np.unique(ed, return_inverse=True)
        conn = inv.reshape(ed.shape).T
        ev = PointEvaluator(space, np.repeat(els, perm.size), np.tile(ref, (1, els.size)))
        out.append(SubdomainNodes(k, els, nodes, conn, b2.doflocs[:, nodes], ev))
    return out


def facet_mid_nodes(disc, f) -> tuple[np.ndarray, np.ndarray]:
    """Scalar P2 nodes ``(nedges, nf)`` on the edges of facets ``f`` and their end
    vertices ``(2, nedges, nf)``: in 2D the facet's own mid-side node, in 3D those of the
    triangle's edges in VTK's order (:data:`VTK_EDGES`) of ``mesh.facets``' vertices."""
    mesh = disc.mesh
    b2 = bases(disc)["P2"]
    fv = mesh.facets[:, f]                                   # (dim, nf)
    ends = np.array([[fv[i], fv[j]] for i, j in VTK_EDGES[fv.shape[0] - 1]])
    ends = np.moveaxis(ends, 1, 0)                           # (2, nedges, nf)
    if mesh_dim(disc) == 2:
        return b2.facet_dofs[:1, f], ends
    lo, hi = np.minimum(ends[0], ends[1]), np.maximum(ends[0], ends[1])
    nv = mesh.nvertices
    edge_keys = np.minimum(mesh.edges[0], mesh.edges[1]) * nv \
        + np.maximum(mesh.edges[0], mesh.edges[1])
    order = np.argsort(edge_keys)
    pos = np.searchsorted(edge_keys, lo * nv + hi, sorter=order)
    edges = order[np.minimum(pos, order.size - 1)]
    assert np.all(edge_keys[edges] == lo * nv + hi), "facet edge missing from mesh.edges"
    return b2.edge_dofs[0, edges], ends


def interface_nodes(space) -> list[InterfaceNodes]:
    """:class:`InterfaceNodes` of every interface, in ``disc.interfaces`` order."""
    disc, mesh = space.disc, space.disc.mesh
    b2 = bases(disc)["P2"]
    out = []
    for s in disc.interfaces:
        f = np.asarray(mesh.boundaries[s], dtype=int)
        fv = mesh.facets[:, f]
        verts, vinv = np.unique(fv, return_inverse=True)
        mids, ends = facet_mid_nodes(disc, f)
        mid_nodes, first, minv = np.unique(mids, return_index=True, return_inverse=True)
        conn = np.column_stack([vinv.reshape(fv.shape).T,
                                verts.size + minv.reshape(mids.shape).T])
        mid_ends = np.searchsorted(verts, ends.reshape(2, -1)[:, first]).T
        pts = np.hstack([mesh.p[:, verts], b2.doflocs[:, mid_nodes]])
        out.append(InterfaceNodes(s, verts, f, conn, pts, mid_ends))
    return out


# -- values at the nodes ------------------------------------------------------------------
def _p2_block(space, block, x, nodes):
    """``(dim, nn)`` values of a P2 vector block at scalar P2 nodes: its dofs (scikit-fem
    numbers the vector dofs ``dim * node + component``)."""
    L = space.layout
    dim = mesh_dim(space.disc)
    return np.array([x[L.global_dofs(block, dim * nodes + c)] for c in range(dim)])


def _element_node_mean(sub, vals):
    """Mean over the elements sharing each node of per-element node values
    ``(ncomp, nloc ne)``: ``(ncomp, nn)``."""
    idx = sub.conn.ravel()
    count = np.bincount(idx, minlength=sub.nodes.size)
    return np.array([np.bincount(idx, weights=v, minlength=sub.nodes.size) / count
                     for v in vals])


def subdomain_values(space, sub, q, x, vs):
    """Quantity ``q`` at the nodes of :class:`SubdomainNodes` ``sub``: ``(ncomp, nn)``
    (see the module docstring for how each is obtained)."""
    L = space.layout
    if q == "u_s":
        return _p2_block(space, L.DISPLACEMENT, x, sub.nodes)
    if q == "v_s":
        return _p2_block(space, L.DISPLACEMENT, vs, sub.nodes)
    if q == "v_f":
        return _p2_block(space, L.velocity(sub.name), x, sub.nodes)
    vals = sub.evaluator.quantity(q, sub.name, x, vs)
    if q == "p":   # the P1 field is single-valued at every node: no averaging
        out = np.empty((1, sub.nodes.size))
        out[:, sub.conn.ravel()] = vals
        return out
    return _element_node_mean(sub, vals)


def interface_values(space, itf, x):
    """``iota`` at the nodes of :class:`InterfaceNodes` ``itf``: the P1 dofs at the
    vertices, at a mid-edge node the mean of its edge's two vertex values; ``(1, nn)``
    [Pa]."""
    L = space.layout
    v = x[L.global_dofs(L.multiplier(itf.name), itf.vertices)]
    ends = itf.mid_ends
    return np.concatenate([v, 0.5 * (v[ends[:, 0]] + v[ends[:, 1]])])[None]


def exact_values(space, case, q, where, points, t):
    """Exact quantity ``q`` of an mms ``case`` at ``points (dim, n)`` [m] at time ``t``
    [s] on subdomain (or interface) ``where``: ``(ncomp, n)``; the case is called as
    ``case.exact(key, X, Y, t, where)`` in 2D, ``case.exact(key, X, Y, Z, t, where)`` in
    3D."""
    dim, n = points.shape

    def ex(key):
        val = np.asarray(case.exact(key, *points, t, where), dtype=float)
        return np.broadcast_to(val, (ncomp(key, dim), n)).reshape(-1, n) \
            if QUANTITIES[key].vector else np.broadcast_to(val, (n,)).reshape(-1, n)

    if q in ("u_s", "v_s", "v_f", "p", "J", "iota"):
        return ex(q)
    phi_f = 1.0 - space.problem.materials[where].phi_Rs / ex("J")
    if q == "phi_f":
        return phi_f
    assert q == "v_flt"
    return phi_f * (ex("v_f") - ex("v_s"))


def _as3(v):
    """Point data for VTK: ``(n,)`` scalars, vectors ``(n, 3)`` (in 2D z = 0)."""
    if v.shape[0] == 1:
        return np.ascontiguousarray(v[0])
    return np.ascontiguousarray(np.vstack([v, np.zeros((3 - v.shape[0], v.shape[1]))]).T)


# -- checks -------------------------------------------------------------------------------
def _check_result(result):
    space = getattr(result, "space", None)
    if space is None or not hasattr(result, "states"):
        raise TypeError(f"result: expected a skporo Result, got {type(result).__name__}")
    if not result.states:
        raise ValueError("result has no stored states: nothing to write")
    if mesh_dim(space.disc) not in VOLUME_CELLS:
        raise ValueError(f"write_series: a {mesh_dim(space.disc)}D mesh; 2D and 3D only")
    size = space.layout.size
    for i, (t, x) in enumerate(zip(result.times, result.states, strict=True)):
        if np.shape(x) != (size,):
            raise ValueError(f"result: state {i} has shape {np.shape(x)}, not ({size},)")
        if not np.isfinite(t):
            raise ValueError(f"result: the time of state {i} is {t}, not finite")


def _check_fields(space, fields):
    """The requested fields split into volume and interface fields."""
    has_itf = bool(space.disc.interfaces)
    available = VOLUME_FIELDS + (INTERFACE_FIELDS if has_itf else ())
    if fields is None:
        fields = available
    elif isinstance(fields, str):
        fields = (fields,)
    fields = list(dict.fromkeys(fields))
    for f in fields:
        if f not in VOLUME_FIELDS + INTERFACE_FIELDS:
            raise ValueError(f"fields: unknown field {f!r}; use some of {', '.join(available)}")
        if f in INTERFACE_FIELDS and not has_itf:
            raise ValueError(f"fields: {f!r} needs an interface, and the problem has none")
    if not fields:
        raise ValueError("fields: empty; use some of " + ", ".join(available))
    return [f for f in fields if f in VOLUME_FIELDS], [f for f in fields
                                                        if f in INTERFACE_FIELDS]


def _check_exact(space, case, volume, interface, t0):
    """Every exact field needed evaluates on one node of each subdomain / interface."""
    if case is None:
        return
    if not callable(getattr(case, "exact", None)):
        raise TypeError(f"exact: expected an mms case (with .exact), got "
                        f"{type(case).__name__}")
    label = getattr(case, "name", repr(case))
    disc = space.disc
    dim = getattr(case, "dim", None)
    if isinstance(dim, (int, np.integer)) and dim != mesh_dim(disc):
        raise ValueError(f"exact: mms case {label!r} is {dim}D, the mesh "
                         f"{mesh_dim(disc)}D")
    places = [(k, disc.mesh.p[:, disc.mesh.t[:1, disc.mesh.subdomains[k][0]]], volume)
              for k in disc.subdomains]
    places += [(s, disc.mesh.p[:, disc.mesh.facets[:1, disc.mesh.boundaries[s][0]]],
                interface) for s in disc.interfaces]
    for where, pt, qs in places:
        for q in qs:
            try:
                val = exact_values(space, case, q, where, pt, t0)
            except Exception as exc:   # noqa: BLE001 - any failure names the field
                raise ValueError(f"exact: mms case {label!r} cannot give {q!r} on "
                                 f"{where!r}: {type(exc).__name__}: {exc}") from None
            if val.shape != (ncomp(q, mesh_dim(disc)), 1):
                raise ValueError(f"exact: mms case {label!r} gives {q!r} on {where!r} "
                                 f"with shape {val.shape}")


def _check_target(path) -> Path:
    """The directory to write (symlinks resolved; missing parents created); refuses
    anything but an absent path, an empty directory or a directory holding nothing but
    files skporo wrote, unchanged (:func:`skporo.io.check_own_directory`)."""
    if path is None or str(path).strip() == "":
        raise ValueError("series directory: empty path")
    real = Path(os.path.realpath(path))
    try:
        real.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise type(exc)(f"series directory {str(path)!r}: cannot create its parent "
                        f"{str(real.parent)!r} ({exc.strerror or exc})") from None
    check_output_dir(path, "series directory")
    if is_writer():   # under mpirun rank 0 may be replacing it already
        check_own_directory(path, "series directory")
    return real


def is_series(directory) -> bool:
    """Whether ``directory`` holds a series written by :func:`write_series` (its
    ``<name>.json`` says ``format = "skporo-series"``)."""
    d = Path(directory)
    meta = d / f"{d.name}.json"
    try:
        return json.loads(meta.read_text()).get("format") == FORMAT
    except (OSError, ValueError, AttributeError):
        return False


# -- files --------------------------------------------------------------------------------
def write_frame(path, points, cells, point_data, cell_data, field_data):
    """One VTU file: ``points (dim, n)`` [m] (2D points get z = 0), ``cells`` a list of
    ``(meshio type, conn)``, point and cell data as for meshio, ``field_data``
    ``name -> 1-d array`` written as VTK field data (meshio's VTU writer drops field data,
    so it is added to the XML)."""
    import meshio

    pts = np.vstack([points, np.zeros((3 - points.shape[0], points.shape[1]))]).T
    meshio.write(path, meshio.Mesh(pts, cells, point_data=point_data, cell_data=cell_data),
                 file_format="vtu")
    _add_field_data(path, field_data)


def _add_field_data(path, field_data):
    tree = ET.parse(path)
    grid = tree.getroot().find("UnstructuredGrid")
    fd = ET.Element("FieldData")
    for name, data in field_data.items():
        data = np.atleast_1d(np.asarray(data))
        float_ = data.dtype.kind == "f"
        da = ET.SubElement(fd, "DataArray", type="Float64" if float_ else "Int64", Name=name,
                           NumberOfTuples=str(data.size), format="ascii")
        da.text = " ".join(repr(float(v)) if float_ else str(int(v)) for v in data)
    grid.insert(0, fd)
    tree.write(path, xml_declaration=True, encoding="utf-8")


def _pvd_text(entries, units):
    """The PVD collection: ``entries`` of ``(time, part, name, file)``."""
    lines = ['<?xml version="1.0"?>',
             "<!-- skporo time series; units: " + "; ".join(f"{k} [{u}]"
                                                           for k, u in units.items())
             + " -->",
             '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
             "  <Collection>"]
    for t, part, name, file in entries:
        lines.append(f'    <DataSet timestep="{t!r}" group="" part="{part}" '
                     f"name={quoteattr(name)} file={quoteattr(file)}/>")
    lines += ["  </Collection>", "</VTKFile>", ""]
    return "\n".join(lines)


# -- the writer ---------------------------------------------------------------------------
def write_series(result, path, fields=None, exact=None):
    """Write every stored snapshot of ``result`` as a ParaView time series.

    Parameters
    ----------
    result : skporo.post.results.Result
    path : str or Path
        The series directory (created; replaced if it holds nothing but files skporo
        wrote, unchanged: :func:`skporo.io.check_own_directory`).
    fields : iterable of str, optional
        Some of ``u_s, v_s, v_f, p, J, phi_f, v_flt, iota`` (default: all; ``iota`` only
        with interfaces).
    exact : mms.Case, optional
        Adds ``<field>_exact`` and ``<field>_error`` (numerical minus exact) arrays; a
        case of the mesh's dimension (``exact(key, X, Y, t, where)`` in 2D,
        ``exact(key, X, Y, Z, t, where)`` in 3D).

    Returns
    -------
    Path
        The ``.pvd`` file to open in ParaView.

    Raises
    ------
    ValueError, TypeError, OSError
        Before anything is written, naming the field or path: an unknown field, a case
        that cannot give a field, a path that is a file or a directory holding files
        skporo did not write (or changed since).
    """
    _check_result(result)
    space = result.space
    volume, interface = _check_fields(space, fields)
    _check_exact(space, exact, volume, interface, result.times[0])
    target = _check_target(path)
    tmp = make_temp_dir(target.parent, f".{target.name}.tmp-")
    try:
        _write_all(result, tmp, target.name, volume, interface, exact)
        write_manifest(tmp, "series")
        replace_directory(tmp, target, "series directory")
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return target / f"{target.name}.pvd"


def _array_names(volume, interface, exact):
    suffixes = ("", "_exact", "_error") if exact is not None else ("",)
    return ([f + s for f in volume for s in suffixes],
            [f + s for f in interface for s in suffixes])


def _with_exact(values, case, space, q, where, points, t):
    """``{q: v}``, plus ``q_exact`` and ``q_error`` with a case."""
    out = {q: values}
    if case is not None:
        e = exact_values(space, case, q, where, points, t)
        out[q + "_exact"], out[q + "_error"] = e, values - e
    return out


def volume_point_data(space, subs, volume, exact, x, vs, t):
    """Point arrays of the volume part for state ``x`` (solid velocity ``vs``) at time
    ``t``: the fields ``volume`` (and their exact and error arrays), subdomain after
    subdomain."""
    per_sub = [{} for _ in subs]
    for j, s in enumerate(subs):
        for q in volume:
            per_sub[j].update(_with_exact(subdomain_values(space, s, q, x, vs), exact,
                                          space, q, s.name, s.points, t))
    return {k: _as3(np.hstack([ps[k] for ps in per_sub])) for k in per_sub[0]}


def interface_point_data(space, itfs, exact, x, t):
    """Point arrays of the interface part: ``iota`` (and its exact and error arrays)."""
    per_itf = [_with_exact(interface_values(space, s, x), exact, space, "iota", s.name,
                           s.points, t) for s in itfs]
    return {k: _as3(np.hstack([pi[k] for pi in per_itf])) for k in per_itf[0]}


def _part_mesh(parts, cell_type, ids, label):
    """Points, cell blocks, cell data and name-number field data of a part made of
    ``parts`` (:class:`SubdomainNodes` or :class:`InterfaceNodes`)."""
    offsets = np.cumsum([0] + [s.points.shape[1] for s in parts])
    cells = [(cell_type, s.conn + offsets[i]) for i, s in enumerate(parts)]
    cdata = {label: [np.full(s.conn.shape[0], ids[s.name], dtype=np.int32) for s in parts]}
    return (np.hstack([s.points for s in parts]), cells, cdata,
            {f"{label}:{k}": v for k, v in ids.items()})


def _write_all(result, d, name, volume, interface, exact):
    """Frames, collection and metadata of the series into the empty directory ``d``."""
    space = result.space
    subs = subdomain_nodes(space)
    itfs = interface_nodes(space) if interface else []
    sub_ids = {s.name: i for i, s in enumerate(subs)}
    itf_ids = {s.name: i for i, s in enumerate(itfs)}
    dim = mesh_dim(space.disc)
    vol = _part_mesh(subs, VOLUME_CELLS[dim], sub_ids, "subdomain")
    itf = _part_mesh(itfs, INTERFACE_CELLS[dim], itf_ids, "interface") if itfs else None
    (d / "frames").mkdir()
    width = max(4, len(str(len(result.states) - 1)))
    entries, frames = [], []
    for i, (t, x, vs) in enumerate(zip(result.times, result.states, result.solid_velocities,
                                       strict=True)):
        t = float(t)
        frame = {"time": t, "volume": f"frames/{name}_volume_{i:0{width}d}.vtu"}
        write_frame(d / frame["volume"], vol[0], vol[1],
                    volume_point_data(space, subs, volume, exact, x, vs, t), vol[2],
                    {"TimeValue": t} | vol[3])
        entries.append((t, 0, "volume", frame["volume"]))
        if itf is not None:
            frame["interface"] = f"frames/{name}_interface_{i:0{width}d}.vtu"
            write_frame(d / frame["interface"], itf[0], itf[1],
                        interface_point_data(space, itfs, exact, x, t), itf[2],
                        {"TimeValue": t} | itf[3])
            entries.append((t, 1, "interfaces", frame["interface"]))
        frames.append(frame)
    table = _field_table(*_array_names(volume, interface, exact), bool(itfs))
    units = {k: v["unit"] for k, v in table.items() if v["location"] == "point"}
    (d / f"{name}.pvd").write_text(_pvd_text(entries, units))
    record, arrays = result_to_record(result)
    write_arrays(d / f"{name}.npz", arrays)   # d: the temporary directory
    write_json(d / f"{name}.json", {
        "format": FORMAT, "version": VERSION, "collection": f"{name}.pvd",
        "configuration": "points are the reference configuration [m]; warp by u_s for the "
                         "current one",
        "times": [f["time"] for f in frames], "frames": frames, "fields": table,
        "subdomains": sub_ids, "interfaces": itf_ids,
        "exact": None if exact is None else getattr(exact, "name", repr(exact)),
        "data": f"{name}.npz", **record})


def _field_table(vol_names, itf_names, has_itf):
    """``array name -> {unit, description, location, part}`` for the metadata."""
    out = {}
    for names, part in ((vol_names, "volume"), (itf_names, "interface")):
        for k in names:
            base, kind = k, ""
            for suffix in ("_exact", "_error"):
                if k.endswith(suffix):
                    base, kind = k[: -len(suffix)], suffix[1:]
            qd = QUANTITIES[base]
            desc = qd.description + {"": "", "exact": " (exact, mms case)",
                                     "error": " (numerical minus exact)"}[kind]
            out[k] = {"unit": qd.unit, "description": desc, "location": "point",
                      "part": part, "components": 3 if qd.vector else 1}
    out["subdomain"] = {"unit": "1", "description": "subdomain number (names: "
                        "'subdomains' here, field data subdomain:<name>)", "location": "cell",
                        "part": "volume", "components": 1}
    if has_itf:
        out["interface"] = {"unit": "1", "description": "interface number (names: "
                            "'interfaces' here, field data interface:<name>)",
                            "location": "cell", "part": "interface", "components": 1}
    return out


# -- the reader ---------------------------------------------------------------------------
def _series_dir(path) -> Path:
    """The series directory of ``path``: the directory itself, or its ``.pvd`` or
    ``.json`` file."""
    p = Path(path)
    if p.suffix in (".pvd", ".json") and p.is_file():
        return p.parent
    return p


def read_series(path) -> dict:
    """What a series written by :func:`write_series` stores, as the keyword arguments of
    :class:`~skporo.post.results.Result` (:func:`skporo.post.results.open_series` builds
    the result; ``path`` and the errors as there)."""
    d = _series_dir(path)
    shown = str(path)
    if not is_series(d):
        raise ValueError(f"series {shown!r}: not a skporo series (no {d.name}.json of "
                         f"format {FORMAT!r})")
    meta = json.loads((d / f"{d.name}.json").read_text())
    if meta.get("version") != VERSION or not isinstance(meta.get("data"), str):
        raise ValueError(f"series {shown!r}: format version {meta.get('version')!r} keeps no "
                         f"data file (this skporo reads version {VERSION}); write the series "
                         "again to probe it")
    arrays = read_arrays(d, meta["data"], f"series {shown!r}")
    return result_from_record(meta, arrays, what=f"series {shown!r}")
