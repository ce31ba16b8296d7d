"""The key table of run files (:mod:`skporo.runfile.keys`): the parser accepts every key
of the table and looks up no other, it takes ranges and defaults from the table, every
key is documented (in the table, in ``docs/runfile.md`` and in the rendered reference),
and ``[time]`` maps onto the option groups of :class:`SolverOptions`.

The parser is run on run files holding every key of every table (:data:`FILES`) up to
the mesh (everything is read before the mesh is built; :func:`parse_all` stops there),
with the TOML tables replaced by dicts that record each key the parser looks up."""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import skporo.runfile.load
from skporo.runfile import RunFileError, load_run
from skporo.runfile import keys as K
from skporo.solver import SolverOptions

DOCS = Path(__file__).parents[1] / "docs" / "runfile.md"

MATERIALS = "".join(f"""
[materials.{name}]
rho_s = 1e3
rho_f = 1e3
mu_D = 1e-3
mu_B_bar = 1e-3
mu_f_bar = 1e-3
phi_Rs = {phi}
kappa_s = 1e-12
mu_Re = 1e3
{law}""" for name, phi, law in (("A", 0.2, ""), ("B", 0.6, 'skeleton = "holmes-mow"\n'
                                                          "lambda_Re = 1e3\nbeta = 0.5\n")))

TOP = """\
title = "every key"
description = "each key of each table"
rigid_skeleton = false
allow_large = false

[parameters]
a = 1.0
"""

STACKED = """
[mesh]
geometry = "stacked_rectangles"
x = [0, 1e-2]
y = [0, 5e-3, 1e-2]
n = 2
names = ["A", "B"]
interface_names = ["S"]
diagonal = "nw-se"
h_interface = 1e-3
ny = [2, 2]
"""

REST_2D = """
[interfaces.S]
minus = "A"
plus = "B"
mu_S = 0
law = "kedem_katchalsky"
R_S = 1e9
sigma = 0.5
delta_pi = "10*t"

[[boundary]]
kind = "dirichlet"
field = "v"
tags = ["bottom"]
components = ["x", "y"]
value = ["0", "a*0"]
subdomains = ["A"]

[[boundary]]
kind = "traction"
of = "fluid"
tags = ["left"]
value = [0, "0*t"]

[[boundary]]
kind = "traction"
of = "mixture"
tags = "right"
stress = [[0, 0], [0, 0]]

[[boundary]]
kind = "impermeable"
tags = ["top"]
subdomains = ["B"]

[[boundary]]
kind = "plate"
name = "p1"
tags = ["bottom"]
axis = "y"
displacement = "0*t"
impermeable = false

[[boundary]]
kind = "plate"
tags = ["top"]
force = "-1"

[body_force]
solid = [0, 0]
fluid = [0, "-rho_f"]

[initial]
u_s = [0, 0]
v_s = [0, 0]
v_f = [0, 0]
p = 0
iota = 0

[initial.A]
v_f = [0, 0]
p = "rho_f*0"

[initial.S]
iota = 0
"""

FIXED = """
[time]
dt = 0.1
t_end = 0.2
order = 2
adaptive = false
dt_min = 0.01
newton_rtol = 1e-9
newton_xtol = 1e-10
max_iter = 10
linear_solver = "auto"
linear_rtol = 1e-3
retry = true
"""

ADAPTIVE = """
[time]
dt = 0.1
t_end = 0.2
adaptive = true
rtol = 1e-4
atol = {atol}
dt_min = 1e-6
dt_max = 0.1
max_order = 2
error_fields = ["u", "v"]
error_per = "unit step"
"""

OUTPUT = """
[output]
directory = "out"
series = true
fields = ["p"]
times = [0.1]
initial = true
reactions = ["left"]

[[output.points]]
name = "c"
at = [{point}]
fields = ["p"]

[[output.lines]]
name = "l"
from = [{point}]
to = [{end}]
n = 3
fields = ["p"]
"""

P2, E2, P3, E3 = "5e-3, 5e-3", "5e-3, 1e-2", "5e-3, 5e-3, 5e-3", "5e-3, 1e-2, 5e-3"

#: Run files that hold every key of every table between them: ``name -> text``.
FILES = {
    "2d fixed": TOP + STACKED + MATERIALS + REST_2D + FIXED + OUTPUT.format(point=P2, end=E2),
    "2d adaptive": TOP + STACKED + MATERIALS + ADAPTIVE.format(atol="{u = 1e-9, v = 1e-6}"),
    "2d adaptive, atol a number": TOP + STACKED + MATERIALS + ADAPTIVE.format(atol="1e-9"),
    "inclusion": TOP + """
[mesh]
geometry = "inclusion"
L = 1e-2
radius = 2.5e-3
h = 2.5e-3
h_circle = 2e-3
order = 2
""" + MATERIALS + FIXED,
    "boxes": TOP + """
[mesh]
geometry = "stacked_boxes"
x = [0, 1e-2]
y = [0, 5e-3, 1e-2]
z = [0, 1e-2]
n = 2
names = ["A", "B"]
interface_names = ["S"]
""" + MATERIALS + FIXED + OUTPUT.format(point=P3, end=E3),
    "sphere": TOP + """
[mesh]
geometry = "sphere_inclusion"
L = 1e-2
radius = 2.5e-3
h = 5e-3
h_sphere = 2.5e-3
""" + MATERIALS + FIXED,
    "file": TOP + '\n[mesh]\nfile = "model.msh"\n' + MATERIALS + FIXED,
    "krylov": TOP + STACKED + MATERIALS + FIXED.replace('"auto"', '"krylov"') + """
[time.krylov]
schur = "lumped"
schur_solver = "amg"
momentum = "lu"
restart = 50
maxiter = 200
matrix = "single"
""",
}


class Parsed(Exception):
    """Raised where the mesh would be built: everything has been read."""


class Recorded(dict):
    """A TOML table that records every key looked up in it (``d[k]``, ``d.get(k)``,
    ``k in d``) as ``(path, key)``; its tables and arrays of tables are recorded too."""

    def __init__(self, d, path, log):
        super().__init__({k: _wrap(v, f"{path}.{k}".lstrip("."), log) for k, v in d.items()})
        self.path, self.log = path, log

    def __getitem__(self, k):
        self.log.append((self.path, k))
        return super().__getitem__(k)

    def get(self, k, default=None):
        self.log.append((self.path, k))
        return super().get(k, default)

    def __contains__(self, k):
        self.log.append((self.path, k))
        return super().__contains__(k)


def _wrap(v, path, log):
    if isinstance(v, dict):
        return Recorded(v, path, log)
    if isinstance(v, list) and v and all(isinstance(e, dict) for e in v):
        return [Recorded(e, f"{path}#{i}", log) for i, e in enumerate(v, start=1)]
    return v


def _mesh_file(path):
    """Two triangles of one subdomain ``A`` in a gmsh 2.2 file."""
    import meshio

    pts = np.array([[0, 0, 0], [1e-2, 0, 0], [1e-2, 1e-2, 0], [0, 1e-2, 0]], dtype=float)
    tag = np.array([1, 1])
    meshio.write(path, meshio.Mesh(pts, [("triangle", np.array([[0, 1, 2], [0, 2, 3]]))],
                                   cell_data={"gmsh:physical": [tag], "gmsh:geometrical": [tag]},
                                   field_data={"A": np.array([1, 2])}),
                 file_format="gmsh22", binary=False)


def parse_all(tmp_path, monkeypatch, text):
    """``(data, log)``: the recorded TOML of ``text`` and the keys the parser looked up,
    running :func:`load_run` until it would build the mesh."""
    log, seen = [], {}
    read = skporo.runfile.load.read_toml

    def recorded(path, overrides=None):
        source, d = read(path, overrides)
        seen["data"] = Recorded(d, "", log)
        return source, seen["data"]

    def stop(*args):
        raise Parsed

    monkeypatch.setattr(skporo.runfile.load, "read_toml", recorded)
    monkeypatch.setattr(skporo.runfile.load, "build_mesh", stop)
    _mesh_file(tmp_path / "model.msh")
    path = tmp_path / "every.toml"
    path.write_text(text)
    with pytest.raises(Parsed):
        load_run(path, quiet=True)
    return seen["data"], log


def table_of(data, path: str) -> K.Table | None:
    """The key table of the TOML table at ``path`` (None: names are free)."""
    tables = K.tables()
    if path == "":
        return tables["top level"]
    if path == "mesh":
        variants = [t for t in tables.values() if t.name.startswith("[mesh]")]
        return K.Table("[mesh]", "[mesh]", "", "", tuple(k for t in variants for k in t.keys))
    head = re.split(r"[.#]", path)[0]
    if path in ("parameters", "materials", "interfaces"):
        return None
    if head in ("materials", "interfaces"):
        return tables["[materials.<subdomain>]" if head == "materials" else "[interfaces.<tag>]"]
    if head == "boundary":
        entry = data["boundary"][int(path.split("#")[1]) - 1]
        return tables[f'[[boundary]] kind = "{dict.get(entry, "kind")}"']
    if path.startswith("output.") and "#" in path:
        return tables[f"[[{path.split('#')[0]}]]"]
    if path.startswith("initial."):
        return tables["[initial.<subdomain>], [initial.<interface>]"]
    return {"time.atol": tables["[time] atol = {...}"]}.get(path) or tables[f"[{path}]"]


@pytest.mark.parametrize("name", list(FILES))
def test_the_parser_looks_up_only_keys_of_the_table(name, tmp_path, monkeypatch):
    """Every key the parser reads (or asks for) in a table is declared in that table's
    key table; the file with every key of its tables is accepted up to the mesh."""
    data, log = parse_all(tmp_path, monkeypatch, FILES[name])
    undeclared = sorted({(p, k) for p, k in log if (t := table_of(data, p)) is not None
                         and k not in t})
    assert undeclared == []


def test_the_files_hold_every_key_of_every_table():
    """So the test above accepts each key of the table once (the table grows: a file
    here gets the new key)."""
    import tomllib

    present = {}

    def walk(root, d, path):
        t = table_of(root, path)
        if path == "mesh":
            t = K.table("[mesh] file" if "file" in d else f'[mesh] geometry = "{d["geometry"]}"')
        if t is not None:
            present.setdefault(t.name, set()).update(d)
        for k, v in d.items():
            sub = f"{path}.{k}".lstrip(".")
            if isinstance(v, dict):
                walk(root, v, sub)
            elif isinstance(v, list) and v and all(isinstance(e, dict) for e in v):
                for i, e in enumerate(v, start=1):
                    walk(root, e, f"{sub}#{i}")

    for text in FILES.values():
        root = tomllib.loads(text)
        walk(root, root, "")
    for t in K.tables().values():
        assert set(t.names) <= present.get(t.name, set()), (t.name, set(t.names) - present[t.name])


def test_a_probe_key_is_refused_with_the_keys_of_its_table(tmp_path):
    """The refusal lists the table's keys in the table's order (docs/_ext reads them)."""
    text = FILES["2d fixed"].replace("retry = true", "retry = true\nzz_probe = 1")
    path = tmp_path / "probe.toml"
    path.write_text(text)
    with pytest.raises(RunFileError) as exc:
        load_run(path, quiet=True)
    listed = str(exc.value).split("keys of [time]: ")[1].split(", ")
    assert tuple(listed) == K.table("[time]").names


def _patched(monkeypatch, name, key, **changes):
    tables = dict(K.tables())
    t = tables[name]
    tables[name] = replace(t, keys=tuple(replace(k, **changes) if k.name == key else k
                                          for k in t.keys))
    monkeypatch.setattr(K, "tables", lambda: tables)


def test_ranges_come_from_the_table(tmp_path, monkeypatch):
    """Narrow the range of ``mu_S`` in the table: the parser refuses 0.5 with the table's
    range in the message."""
    _patched(monkeypatch, "[interfaces.<tag>]", "mu_S", range=K.Range(1.0))
    path = tmp_path / "r.toml"
    path.write_text(FILES["2d fixed"].replace("mu_S = 0", "mu_S = 0.5"))
    with pytest.raises(RunFileError, match=r"\[interfaces\.S\] mu_S: expected a number >= 1, "
                       "got 0.5"):
        load_run(path, quiet=True)


def test_defaults_and_choices_come_from_the_table(tmp_path, monkeypatch):
    """A line without ``n`` gets the table's default; a ``[time] linear_solver`` outside
    the table's choices is refused listing them."""
    _patched(monkeypatch, "[[output.lines]]", "n", default=7)
    data, _ = parse_all(tmp_path, monkeypatch, FILES["2d fixed"].replace("n = 3\n", ""))
    spec = skporo.runfile.parse_output(skporo.runfile._Reader("x.toml", tmp_path), data)
    assert spec.lines[0].n == 7
    _patched(monkeypatch, "[time]", "linear_solver", choices=("only-this",))
    with pytest.raises(RunFileError, match="'auto' is not one of only-this"):
        parse_all(tmp_path, monkeypatch, FILES["2d fixed"])


def test_time_keys_map_onto_the_option_groups(tmp_path):
    """Each ``[time]`` key names a field of a group of SolverOptions (``maps_to``), whose
    flat name is the key; the run's options hold the values there."""
    for k in K.table("[time]").keys:
        group, name = k.option.split(".")
        assert name in {f for f in getattr(SolverOptions(), group).__dataclass_fields__}
        assert SolverOptions.flat_name(k.option) == k.name
    path = tmp_path / "t.toml"
    path.write_text(TOP + STACKED + MATERIALS + REST_2D.split("\n[[boundary]]")[0] + FIXED
                    .replace("max_iter = 10", "max_iter = 7")
                    .replace("newton_rtol = 1e-9", "newton_rtol = 1e-8"))
    opts = load_run(path, quiet=True).options
    assert (opts.newton.max_iter, opts.newton.rtol, opts.linear.rtol) == (7, 1e-8, 1e-3)
    assert opts.output.times == (0.0,) and opts.time.dt_min == 0.01


KINDS = {"string", "bool", "number", "integer", "names", "name list", "path", "interval",
         "bounds", "integers", "numbers", "expression", "vector", "stress", "components",
         "point", "points", "atol", "table", "tables"}


def test_every_key_is_declared_with_kind_doc_and_target():
    for t in K.KEYS.values():
        assert t.doc and t.section, t.name
        for k in t.keys:
            assert k.kind in KINDS and len(k.doc) > 3, (t.name, k.name)
            assert k.maps_to or k.kind in ("table", "tables") or t.name == "top level", \
                (t.name, k.name)
            if k.range is not None:
                assert k.kind in ("number", "integer", "integers", "numbers", "atol")
            assert k.default_text() is not None


def _sections(markdown):
    out, name = {}, None
    for line in markdown.splitlines():
        m = re.match(r"#{2,3} (.*)", line)
        if m:
            name = m[1].strip()
            out[name] = ""
        elif name is not None:
            out[name] += line + "\n"
    return out


def _named(key, text):
    """Whether a code span of ``text`` names ``key`` (``key``, ``key = ...``, a list)."""
    return any(re.search(rf"(?:^|[\s{{,\[.]){re.escape(key)}(?:$|[\s=\[\],}}.])", s)
               for s in re.findall(r"`([^`\n]+)`", text))


def test_docs_runfile_md_names_every_key_in_its_section():
    """docs/runfile.md documents each key of each table in the table's section (the
    tables of the top level by their own sections)."""
    secs = _sections(DOCS.read_text(encoding="utf-8"))
    missing = []
    for t in K.KEYS.values():
        body = secs.get(t.section)
        assert body is not None, f"no section {t.section!r} in docs/runfile.md"
        if t.name == "top level":
            body += " ".join(f"`{h}`" for h in secs)
        missing += [f"{t.name}: {k}" for k in t.names if not _named(k, body)]
    assert missing == []


def test_the_reference_lists_every_key():
    page = K.reference_markdown()
    for t in K.KEYS.values():
        section = page.split(f"## `{t.name}`\n", 1)[1].split("\n## ", 1)[0]
        for k in t.keys:
            row = next(r for r in section.splitlines() if r.startswith(f"| `{k.name}` |"))
            doc = k.doc.split(";")[0].replace("|", "\\|").replace("<", "\\<")
            assert doc in row, (t.name, k.name)
        if t.free:
            assert "Free names" in section
    assert K.table_keys()["[time]"][:2] == ("dt", "t_end")
