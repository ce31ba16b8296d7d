"""``[mesh]``: a mesh file or a built-in geometry (:class:`MeshSpec`), its size before it
is built (:func:`mesh_elements`) and the mesh itself (:func:`build_mesh`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from .keys import Table, table
from .reader import RunFileError, _names, _Reader, _show

#: Dimension of the meshes of each built-in geometry (a mesh file's is its cells').
GEOMETRY_DIM = {"stacked_rectangles": 2, "inclusion": 2, "stacked_boxes": 3,
                "sphere_inclusion": 3}


@dataclass
class MeshSpec:
    """How to get the mesh: ``kind`` ``"file"`` (``path``; the file is read when the
    table is, for its dimension, into ``mesh``) or a geometry of
    :mod:`skporo.fem.geometry` / :mod:`skporo.fem.geometry3d` with keyword arguments
    ``args``. ``dim``: 2 (triangles) or 3 (tetrahedra)."""

    kind: str
    path: Path | None = None
    args: dict = field(default_factory=dict)
    dim: int = 2
    mesh: object = None


def mesh_table(kind: str) -> Table:
    """The key table of ``[mesh]`` with ``geometry = kind`` (or ``kind = "file"``)."""
    return table("[mesh] file" if kind == "file" else f'[mesh] geometry = "{kind}"')


def parse_mesh(r: _Reader, d) -> MeshSpec:
    """``[mesh]``: a mesh file (must exist) or a built-in geometry with its arguments."""
    m = r.table(d, "[mesh]", "mesh", required=True)
    t = "[mesh]"
    geometries = mesh_table("inclusion")["geometry"].choices
    if ("file" in m) == ("geometry" in m):
        raise r.error(t, "file", "give either file = \"model.msh\" or geometry = "
                      f"{_names(geometries)}, not both or neither")
    if "file" in m:
        return _mesh_file(r, m)
    kind = r.string(m["geometry"], t, "geometry", choices=geometries)
    spec = mesh_table(kind)
    r.keys(m, t, spec)
    r.dim = GEOMETRY_DIM[kind]
    if kind in ("stacked_rectangles", "stacked_boxes"):
        args = _stacked(r, m, spec)
    else:
        args = {k.name: r.value(m[k.name], t, k) for k in spec.keys
                if k.kind in ("number", "integer") and k.name in m}
        for k in ("h", "h_circle", "h_sphere"):
            if k in args:
                _check_size(r, args[k], args.get("L", spec["L"].default), k)
    return MeshSpec(kind, args=args, dim=r.dim)


def _mesh_file(r: _Reader, m) -> MeshSpec:
    t = "[mesh]"
    r.keys(m, t, mesh_table("file"))
    name = r.string(m["file"], t, "file")
    path = Path(name) if Path(name).is_absolute() else r.base / name
    if not path.is_file():
        raise r.error(t, "file", f"no such mesh file {name!r} (looked for "
                      f"{str(path)!r}; a relative path is relative to the run file)")
    from ..fem.geometry import read_mesh

    try:
        mesh = read_mesh(path)
    except (ValueError, OSError) as exc:
        raise r.error(t, "file", str(exc)) from None
    r.dim = mesh.dim()
    return MeshSpec("file", path=path, dim=r.dim, mesh=mesh)


def _coordinates(r: _Reader, m, key) -> tuple:
    """``x``, ``z`` (``[a, b]``) or ``y`` (``[y0, y1, ...]``), increasing [m]."""
    t, k, v = "[mesh]", key.name, m[key.name]
    if not isinstance(v, list) or len(v) < 2 or (key.kind == "interval" and len(v) != 2):
        form = f"[{k}0, {k}1, ...]" if key.kind == "bounds" else f"[{k}0, {k}1]"
        raise r.error(t, k, f"expected {form} [{key.unit}], got {_show(v)}")
    vals = [r.number(e, t, f"{k}[{i}]") for i, e in enumerate(v)]
    if any(b <= a for a, b in zip(vals[:-1], vals[1:], strict=False)):
        raise r.error(t, k, f"coordinates must increase, got {_show(v)}")
    return tuple(vals)


def _stacked(r: _Reader, m, spec: Table) -> dict:
    """The arguments of ``stacked_rectangles`` / ``stacked_boxes``."""
    t = "[mesh]"
    args = {k.name: _coordinates(r, m, k) for k in spec.keys
            if k.kind in ("interval", "bounds")}
    nsub = len(args["y"]) - 1
    args["n"] = r.read(m, t, spec["n"])
    args["names"] = (r.read(m, t, spec["names"]) if "names" in m
                     else tuple(chr(ord("A") + i) for i in range(nsub)))
    if len(args["names"]) != nsub:
        raise r.error(t, "names", f"{len(args['names'])} names for {nsub} subdomains "
                      "(one per interval of y)")
    if "interface_names" in m:
        itf = r.read(m, t, spec["interface_names"])
        if len(itf) != nsub - 1:
            raise r.error(t, "interface_names", f"{len(itf)} names for {nsub - 1} "
                          "interfaces")
        args["interface_names"] = itf
    for k in ("diagonal", "h_interface"):
        if k in m:
            args[k] = r.read(m, t, spec[k])
    if "h_interface" in args:
        extent = max(args["x"][1] - args["x"][0], args["y"][-1] - args["y"][0])
        _check_size(r, args["h_interface"], extent, "h_interface")
    if "ny" in m:
        ny, lo = m["ny"], spec["ny"].range.lo
        if not isinstance(ny, list) or len(ny) != nsub:
            raise r.error(t, "ny", f"expected {nsub} row counts, got {_show(ny)}")
        args["ny"] = tuple(r.integer(v, t, f"ny[{i}]", lo=lo) for i, v in enumerate(ny))
    return args


def _check_size(r, h, extent, key):
    """:func:`skporo.limits.check_size` as a :class:`RunFileError` naming ``[mesh] key``."""
    from ..limits import LimitError, check_size

    try:
        check_size(h, extent)
    except LimitError as exc:
        raise r.error("[mesh]", key, str(exc)) from None


def mesh_elements(spec: MeshSpec) -> tuple[float, str, str]:
    """``(elements, keys, description)`` of the mesh of ``spec`` without building it:
    exact for the stacked geometries and mesh files, estimated for the gmsh geometries
    (:func:`skporo.limits.inclusion_elements`, :func:`~skporo.limits.sphere_elements`);
    ``keys`` are the ``[mesh]`` keys that set the size."""
    from .. import limits

    a = spec.args
    if spec.kind == "file":
        return spec.mesh.nelements, "file", f"{spec.mesh.nelements} elements"
    if spec.kind in ("stacked_rectangles", "stacked_boxes"):
        e = limits.stacked_elements(a["x"], a["y"], a["n"], z=a.get("z"), ny=a.get("ny"))
        return e, "n" if "ny" not in a else "n, ny", f"n = {a['n']}, {limits.short(e)} elements"
    L = a.get("L", mesh_table(spec.kind)["L"].default)
    if spec.kind == "inclusion":
        e = limits.inclusion_elements(L, a.get("radius"), a.get("h"), a.get("h_circle"))
        keys = "h, h_circle"
    else:
        e = limits.sphere_elements(L, a.get("radius"), a.get("h"), a.get("h_sphere"))
        keys = "h, h_sphere"
    return e, keys, f"about {limits.short(e)} elements"


def build_mesh(r: _Reader, spec: MeshSpec):
    """The mesh of ``spec`` (read or generated, then :func:`check_mesh`); errors name
    ``[mesh]``."""
    from ..fem import geometry

    key = "file" if spec.kind == "file" else "geometry"
    try:
        if spec.kind == "file":
            mesh = spec.mesh if spec.mesh is not None else geometry.read_mesh(spec.path)
        elif spec.kind == "stacked_rectangles":
            mesh = geometry.stacked_rectangles(**spec.args)
        elif spec.kind == "stacked_boxes":
            mesh = geometry.stacked_boxes(**spec.args)
        else:
            try:
                import gmsh  # noqa: F401
            except ImportError as exc:
                raise r.error("[mesh]", key, f"geometry {spec.kind!r} meshes with gmsh, "
                              f"which is not usable here ({exc}); install it with pip "
                              "install 'skporo[gmsh]'") from None
            if spec.kind == "inclusion":
                mesh = geometry.inclusion_mesh(**spec.args)
            else:
                from ..fem.geometry3d import sphere_inclusion_mesh

                mesh = sphere_inclusion_mesh(**spec.args)
        return geometry.check_mesh(mesh)
    except (ValueError, OSError) as exc:
        if isinstance(exc, RunFileError):
            raise
        raise r.error("[mesh]", key, str(exc)) from None
