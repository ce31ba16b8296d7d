"""Manufactured-solution cases: TOML files parsed into :class:`mms.derive.CaseSpec`.

A case file has the tables ``[parameters]`` (named constants, SI), ``[geometry]``,
``[materials.<subdomain>]``, ``[interfaces.<name>]`` and ``[fields]`` /
``[fields.<subdomain>]``; see ``mms/cases/cjg-two-squares.toml`` for a complete example.
Expressions are parsed by :func:`mms.expr.parse_expression` (a whitelist, no ``eval``):

* parameters, materials, geometry: numbers or expressions in earlier parameters;
* ``u_X``, ``u_Y``: reference coordinates ``X, Y`` and ``t``;
* ``p``, explicit ``v_f_x``/``v_f_y`` and interface ``iota``: current coordinates ``x, y``
  (composed with ``x = X + u_X``), and ``X, Y, t``;
* ``level_set``: ``X, Y`` only.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib

import sympy as sp

from .derive import (CaseSpec, Interface, Material, SubdomainFields, X, Y, t, x, y)
from .expr import ExpressionError, parse_expression

CASES_DIR = Path(__file__).parent / "cases"
MATERIAL_KEYS = ("rho_s", "rho_f", "mu_D", "mu_B_bar", "mu_f_bar", "phi_Rs", "kappa_s", "mu_Re")


class CaseError(ValueError):
    """A case file or case name that cannot be used; the message names the item."""


def builtin_cases() -> list[str]:
    """Names of the cases shipped in ``mms/cases``."""
    return sorted(p.stem for p in CASES_DIR.glob("*.toml"))


def case_path(case: str | Path) -> Path:
    """Resolve a built-in case name or a path to a TOML file."""
    p = Path(case)
    if p.suffix == ".toml":
        if not p.is_file():
            raise CaseError(f"case file {str(p)!r} does not exist")
        return p
    q = CASES_DIR / f"{case}.toml"
    if not q.is_file():
        raise CaseError(f"unknown case {str(case)!r}; built-in cases: {', '.join(builtin_cases())}")
    return q


def _table(d, key, where):
    v = d.get(key)
    if not isinstance(v, dict):
        raise CaseError(f"{where}: missing table [{key}]")
    return v


def _number(value, params, field):
    if isinstance(value, bool):
        raise CaseError(f"{field}: expected a number or expression, got {value!r}")
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, str):
        e = parse_expression(value, params, field=field)
        if e.free_symbols:
            names = ", ".join(sorted(s.name for s in e.free_symbols))
            raise CaseError(f"{field}: must be a constant, depends on {names}")
        return float(e)
    raise CaseError(f"{field}: expected a number or expression, got {type(value).__name__}")


def parse_case(text: str, source: str = "<string>") -> CaseSpec:
    """Parse the TOML text of a case into a :class:`CaseSpec`; errors name file and field."""
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"{source}: malformed TOML: {exc}") from None
    try:
        return _build(d, source)
    except ExpressionError as exc:
        raise CaseError(f"{source}: {exc}") from None
    except CaseError as exc:
        raise CaseError(f"{source}: {exc}") from None


def _build(d: dict, source: str) -> CaseSpec:
    name = d.get("name", Path(source).stem)
    params: dict[str, sp.Expr] = {}
    values: dict[str, float] = {}
    reserved = {"X", "Y", "x", "y", "t", "pi"}
    for k, v in d.get("parameters", {}).items():
        if k in reserved or k.startswith("_"):
            raise CaseError(f"parameters.{k}: reserved name")
        values[k] = _number(v, params, f"parameters.{k}")
        params[k] = sp.Float(values[k])
    geo = _table(d, "geometry", source)
    subs = geo.get("subdomains")
    if not isinstance(subs, list) or not subs or not all(isinstance(s, str) for s in subs):
        raise CaseError("geometry.subdomains: expected a list of subdomain names")
    geometry = {
        "x": [_number(v, params, f"geometry.x[{i}]") for i, v in enumerate(geo.get("x", []))],
        "y": [_number(v, params, f"geometry.y[{i}]") for i, v in enumerate(geo.get("y", []))],
        "subdomains": list(subs),
    }
    if len(geometry["x"]) != 2 or len(geometry["y"]) != len(subs) + 1:
        raise CaseError("geometry: need x = [x0, x1] and len(y) == len(subdomains) + 1")

    mats = _table(d, "materials", source)
    materials = {}
    for s in subs:
        m = mats.get(s)
        if not isinstance(m, dict):
            raise CaseError(f"materials.{s}: missing table for subdomain {s!r}")
        unknown = set(m) - set(MATERIAL_KEYS)
        if unknown:
            raise CaseError(f"materials.{s}: unknown parameter(s) {', '.join(sorted(unknown))}")
        missing = [k for k in MATERIAL_KEYS if k not in m]
        if missing:
            raise CaseError(f"materials.{s}: missing {', '.join(missing)}")
        materials[s] = Material(**{k: _number(m[k], params, f"materials.{s}.{k}")
                                   for k in MATERIAL_KEYS})
        try:
            materials[s].check(s)
        except ValueError as exc:
            raise CaseError(str(exc)) from None
    for s in mats:
        if s not in subs:
            raise CaseError(f"materials.{s}: {s!r} is not a subdomain ({', '.join(subs)})")

    ref = dict(params, X=X, Y=Y, t=t)
    cur = dict(ref, x=x, y=y)
    fields = _table(d, "fields", source)
    for k in ("u_X", "u_Y"):
        if not isinstance(fields.get(k), str):
            raise CaseError(f"fields.{k}: missing displacement expression")
    u = tuple(parse_expression(fields[k], ref, field=f"fields.{k}") for k in ("u_X", "u_Y"))
    subfields = {}
    for s in subs:
        f = fields.get(s)
        if not isinstance(f, dict) or not isinstance(f.get("p"), str):
            raise CaseError(f"fields.{s}.p: missing pressure expression")
        p = parse_expression(f["p"], cur, field=f"fields.{s}.p")
        vf = f.get("v_f", "darcy")
        if vf == "darcy":
            kappa = f.get("darcy_kappa")
            kappa = None if kappa is None else _number(kappa, params, f"fields.{s}.darcy_kappa")
            subfields[s] = SubdomainFields(p=p, darcy_kappa=kappa)
        elif vf == "explicit":
            comps = tuple(parse_expression(f.get(k, ""), cur, field=f"fields.{s}.{k}")
                          for k in ("v_f_x", "v_f_y"))
            subfields[s] = SubdomainFields(p=p, v_f=comps)
        else:
            raise CaseError(f"fields.{s}.v_f: expected 'darcy' or 'explicit', got {vf!r}")

    interfaces, iota = [], {}
    for iname, it in d.get("interfaces", {}).items():
        w = f"interfaces.{iname}"
        between = it.get("between")
        if not (isinstance(between, list) and len(between) == 2 and all(b in subs for b in between)):
            raise CaseError(f"{w}.between: expected two subdomain names out of {subs}")
        ls = parse_expression(it.get("level_set", ""), dict(params, X=X, Y=Y),
                              field=f"{w}.level_set")
        mu_S = _number(it.get("mu_S", 0.0), params, f"{w}.mu_S")
        if mu_S < 0:
            raise CaseError(f"{w}.mu_S = {mu_S} must be >= 0")
        interfaces.append(Interface(iname, between[0], between[1], ls, mu_S))
        iota[iname] = parse_expression(it.get("iota", "0"), cur, field=f"{w}.iota")
    return CaseSpec(name=name, u=u, subdomains=subfields, materials=materials,
                    interfaces=interfaces, iota=iota, description=d.get("description", ""),
                    parameters=values, geometry=geometry)


def read_case(case: str | Path) -> tuple[CaseSpec, str]:
    """Parse a built-in case or TOML file; returns the spec and the file's text."""
    path = case_path(case)
    text = path.read_text()
    return parse_case(text, source=str(path)), text


def case_hash(text: str) -> str:
    """Hash of a case's text and of the derivation/code-generation sources."""
    h = hashlib.sha256(text.encode())
    for mod in ("derive.py", "laws.py", "codegen.py"):
        h.update((Path(__file__).parent / mod).read_bytes())
    return h.hexdigest()[:16]
