"""Hostile case files (issue #8): code in names, path traversal, non-finite numbers.

Every refused case is tried through ``mms.load``, ``mms generate`` (default output path
and ``--out``) and ``skporo mms --case``: each gives a ``CaseError`` / exit code 2 whose
message names the file and the offending field, runs nothing (the payloads would create
a marker file) and writes nothing.
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
from pathlib import Path

import numpy as np
import pytest

import mms
import mms.evaluate
from mms.case import CaseError, parse_case
from mms.cli import main
from mms.codegen import audit_module, generate_module
from mms.derive import Derivation
from mms.evaluate import GENERATED_DIR, generated_path
from skporo.cli import main as skporo_main

CASES_DIR = Path(mms.__file__).parent / "cases"
NAME = 'name = "hostile-test"'
GOOD = (CASES_DIR / "cjg-two-squares-small.toml").read_text().replace(
    'name = "cjg-two-squares-small"', NAME)
P_A = 'p = "p_o*(1 - cos(pi*t/t_o))*cos(pi*(x + y)/L)"'
IOTA = 'iota = "iota_o*(1 - cos(pi*t/t_o))*cos(pi*x/L)"'
FIELDS_B = '[fields.B]\np = "p_o*(1 - cos(pi*t/t_o))*sin(pi*(x + y)/L)"\nv_f = "darcy"'


def _edit(text: str, *pairs) -> str:
    for old, new in pairs:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    return text


def _toml(s: str) -> str:
    """``s`` as a TOML basic string (JSON's escapes are TOML's)."""
    return json.dumps(s)


def _code(marker: Path) -> str:
    return f'__import__("os").system("touch {marker}")'


def _listing():
    return sorted(p.name for p in GENERATED_DIR.iterdir())


def _assert_refused(path: Path, pieces, capsys, tmp_path: Path) -> None:
    """``path`` is refused everywhere with a message containing ``pieces``; nothing is
    written (the only file in ``tmp_path`` stays ``path``)."""
    pieces = [str(path)] + list(pieces)
    with pytest.raises(CaseError) as exc:
        mms.load(path)
    for piece in pieces:
        assert piece in str(exc.value), (piece, str(exc.value))
    capsys.readouterr()
    before = _listing()
    out = tmp_path / "out" / "case.py"
    for argv in (["generate", str(path)], ["generate", str(path), "--out", str(out)]):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.startswith("mms: error: "), err
        for piece in pieces:
            assert piece in err, (piece, err)
    assert skporo_main(["mms", "--case", str(path), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("skporo: error: ") and all(p in err for p in pieces), err
    assert _listing() == before
    assert sorted(tmp_path.iterdir()) == [path]        # no marker, no output


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "case.toml"
    path.write_text(text)
    return path


# -- code in names -------------------------------------------------------------------------

def _rename_B(p):
    return [('subdomains = ["A", "B"]', f'subdomains = ["A", {_toml(p)}]'),
            ("[materials.B]", f"[materials.{_toml(p)}]"),
            ("[fields.B]", f"[fields.{_toml(p)}]"),
            ('between = ["A", "B"]', f'between = ["A", {_toml(p)}]')]


def _rename_S(p):
    return [("[interfaces.S]", f"[interfaces.{_toml(p)}]")]


def _parameter(p):
    return [("[parameters]", f"[parameters]\n{_toml(p)} = 1.0")]


HOSTILE = {
    # kind: (edits for a payload, payload for code c, expected message pieces)
    "case-name-docstring": (lambda p: [(NAME, f"name = {_toml(p)}")],
                            lambda c: f'x""";{c};"""', ["name = ", "is not a valid case name"]),
    "case-name-repr": (lambda p: [(NAME, f"name = {_toml(p)}")],
                       lambda c: f"x';{c};'", ["name = ", "is not a valid case name"]),
    "case-name-newline": (lambda p: [(NAME, f"name = {_toml(p)}")],
                          lambda c: f"x\n{c}\n", ["name = ", "is not a valid case name"]),
    "case-name-missing-from-file-name": (lambda p: [(NAME, "")], None,
                                         ["name: missing", "'2 bad' is not a valid"]),
    "subdomain-code": (_rename_B, lambda c: f'B"]; {c}; x = ["',
                       ["geometry.subdomains[1]", "is not a valid subdomain name"]),
    "subdomain-code-newline": (_rename_B, lambda c: f"B__X)\n{c}\n#",
                               ["geometry.subdomains[1]", "is not a valid subdomain name"]),
    "subdomain-hyphen": (_rename_B, lambda c: "B-1",
                         ["geometry.subdomains[1] = 'B-1'", "is not a valid subdomain name"]),
    "subdomain-double-underscore": (_rename_B, lambda c: "B__c000",
                                    ["geometry.subdomains[1] = 'B__c000'", "single '_'"]),
    "interface-code": (_rename_S, lambda c: f'S"]; {c}; #',
                       ["interfaces: ", "is not a valid interface name"]),
    "interface-code-quote": (_rename_S, lambda c: f"S'): {c} #",
                             ["interfaces: ", "is not a valid interface name"]),
    "interface-same-as-subdomain": (_rename_S, lambda c: "A",
                                    ["interfaces.A", "also a subdomain name"]),
    "parameter-code": (_parameter, lambda c: f'a"); {c}; ("',
                       ["parameters: ", "is not a valid parameter name"]),
}


@pytest.mark.parametrize("kind", sorted(HOSTILE))
def test_hostile_name_runs_nothing(kind, tmp_path, capsys, monkeypatch):
    edits, payload, pieces = HOSTILE[kind]
    marker = tmp_path / "PWNED"
    monkeypatch.chdir(tmp_path)
    if payload is None:     # no name: the file name, here not a valid name, is the default
        path = tmp_path / "2 bad.toml"
        path.write_text(_edit(GOOD, *edits(None)))
    else:
        path = _write(tmp_path, _edit(GOOD, *edits(payload(_code(marker)))))
    _assert_refused(path, pieces, capsys, tmp_path)
    assert not marker.exists()


def test_hostile_names_rechecked_by_the_generator(tmp_path):
    """A spec built around the parser still cannot put code into the module."""
    marker = tmp_path / "PWNED"
    spec = parse_case(GOOD, source="case.toml")
    der = Derivation(spec)
    for attr, obj, bad in [("name", spec, f'x""";{_code(marker)};"""'),
                           ("name", spec.interfaces[0], f"S'): {_code(marker)} #")]:
        good = getattr(obj, attr)
        setattr(obj, attr, bad)
        with pytest.raises(CaseError, match="is not a valid"):
            generate_module(der, "0" * 16)
        setattr(obj, attr, good)
    assert not marker.exists()


@pytest.mark.parametrize("text, piece", [
    ("import os\n", "unexpected import of 'os'"),
    ("from os import system\n", "unexpected import of 'os'"),
    ("import numpy as np\nx = np\ny = nan\n", "'nan'"),
    ("def _k(X, Y, t, out):\n    out[...] = inf*X\n", "_k uses the undefined name(s) inf"),
    ("def _k(X, Y, t, out):\n    out[...] = __import__('os')\n", "__import__"),
    ("def _k(X, Y, t, out):\n    out[...] = X.__class__\n", "__class__"),
])
def test_audit_module_refuses(text, piece):
    with pytest.raises(CaseError) as exc:
        audit_module(text)
    assert piece in str(exc.value)


def test_audit_module_accepts_the_committed_modules():
    for name in ("cjg-two-squares", "cjg-two-squares-small", "cjg-two-squares-viscous"):
        audit_module(generated_path(name).read_text())


def test_builtin_case_names_are_not_paths(capsys):
    for name in ("../cases/cjg-two-squares", "cjg-two-squares/../cjg-two-squares",
                 "/etc/passwd", ""):
        with pytest.raises(CaseError, match="unknown case"):
            mms.load(name)
    assert main(["generate", "../cases/cjg-two-squares"]) == 2
    assert "unknown case" in capsys.readouterr().err


# -- path traversal ------------------------------------------------------------------------

def _traversal_names(tmp_path: Path) -> dict[str, str]:
    target = tmp_path / "outside" / "escaped"
    return {"relative": os.path.relpath(target, GENERATED_DIR),
            "absolute": str(target),
            "deep": "../../../../tmp/x/escaped",
            "dotdot": "..",
            "inner": "a/../../escaped",
            "backslash": "..\\..\\escaped"}


@pytest.mark.parametrize("kind", ["relative", "absolute", "deep", "dotdot", "inner",
                                  "backslash"])
def test_traversal_name_writes_nothing(kind, tmp_path, capsys, monkeypatch):
    name = _traversal_names(tmp_path)[kind]
    monkeypatch.chdir(tmp_path)
    # where the unchecked `mms/generated/<name>.py` would have gone
    old = (GENERATED_DIR / f"{name.replace('-', '_')}.py").resolve()
    existed = old.exists()
    path = _write(tmp_path, _edit(GOOD, (NAME, f"name = {_toml(name)}")))
    _assert_refused(path, ["name = ", "is not a valid case name"], capsys, tmp_path)
    assert old.exists() == existed
    assert not (tmp_path / "outside").exists()


@pytest.mark.parametrize("name", ["cjg-two-squares-small", "cjg_two_squares_small"])
def test_user_case_cannot_overwrite_a_builtin_module(name, tmp_path, capsys):
    committed = generated_path("cjg-two-squares-small")
    before = (committed.read_bytes(), committed.stat().st_mtime_ns)
    path = _write(tmp_path, _edit(GOOD, (NAME, f"name = {_toml(name)}")))
    assert main(["generate", str(path)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and "would overwrite the module of the built-in case" in err
    assert (committed.read_bytes(), committed.stat().st_mtime_ns) == before
    assert sorted(tmp_path.iterdir()) == [path]


def test_default_output_must_resolve_inside_generated(tmp_path, capsys, monkeypatch):
    """A symlink in mms/generated pointing outside is refused (Path.resolve)."""
    gen = tmp_path / "generated"
    gen.mkdir()
    target = tmp_path / "outside" / "target.py"
    (gen / "evil.py").symlink_to(target)
    monkeypatch.setattr(mms.evaluate, "GENERATED_DIR", gen)
    path = tmp_path / "evil.toml"
    path.write_text(_edit(GOOD, (NAME, 'name = "evil"')))
    assert main(["generate", str(path)]) == 2
    err = capsys.readouterr().err
    assert "name = 'evil'" in err and "is not inside" in err
    assert not target.exists() and not target.parent.exists()
    assert sorted(p.name for p in gen.iterdir()) == ["evil.py"]
    with pytest.raises(CaseError, match="is not inside"):
        mms.evaluate.generated_path("evil")


# -- non-finite numbers --------------------------------------------------------------------

NONFINITE = {
    # kind: (edits, expected message pieces)
    "parameter-inf": ([("L = 1e-2", "L = inf")], ["parameters.L = inf", "not a finite"]),
    "parameter-nan": ([("L = 1e-2", "L = nan")], ["parameters.L = nan", "not a finite"]),
    "parameter-minus-inf": ([("u_o = 1e-6", "u_o = -inf")], ["parameters.u_o", "not a finite"]),
    "parameter-1e999": ([("L = 1e-2", "L = 1e999")], ["parameters.L", "not a finite"]),
    "parameter-huge-integer": ([("L = 1e-2", "L = 1" + "0" * 400)],
                               ["parameters.L", "not a finite"]),
    "parameter-expression-1e999": ([("L = 1e-2", 'L = "1e999"')],
                                   ["parameters.L", "1e999", "not finite"]),
    "parameter-expression-overflow": ([("L = 1e-2", 'L = "1e200*1e200"')],
                                      ["parameters.L", "not finite"]),
    "geometry-x-inf": ([('x = ["0", "L"]', 'x = [0, inf]')], ["geometry.x[1]", "not a finite"]),
    "geometry-y-expression": ([('y = ["0", "L", "2*L"]', 'y = ["0", "L", "2e999*L"]')],
                              ["geometry.y[2]", "not finite"]),
    "material-inf": ([("mu_Re = 1e3", "mu_Re = inf")], ["materials.A.mu_Re = inf"]),
    "material-nan": ([("phi_Rs = 0.8", "phi_Rs = nan")], ["materials.B.phi_Rs = nan"]),
    "material-expression": ([("kappa_s = 1e-9", 'kappa_s = "1e-9*1e999"')],
                            ["materials.A.kappa_s", "not finite"]),
    "interface-mu_S": ([("mu_S = 1e3", "mu_S = -inf")], ["interfaces.S.mu_S = -inf"]),
    "darcy-kappa": ([(P_A, P_A + "\ndarcy_kappa = inf")], ["fields.A.darcy_kappa = inf"]),
    "field-literal": ([(P_A, 'p = "p_o*1e999*x"')], ["fields.A.p", "1e999", "not finite"]),
    "field-toml-number": ([(FIELDS_B, FIELDS_B.replace('"darcy"', '"explicit"')
                            + "\nv_f_x = inf\nv_f_y = 0")],
                          ["fields.B.v_f_x", "inf is not a finite number"]),
    "displacement-overflow": ([('u_X = "u_o', 'u_X = "1e200*1e200*u_o')],
                              ["fields.u_X", "not finite"]),
    "level-set": ([('"Y - L"', '"Y - 1e999"')], ["interfaces.S.level_set", "not finite"]),
    "iota": ([(IOTA, 'iota = "nan"')], ["interfaces.S.iota", "unknown name 'nan'"]),
    # out of range (not non-finite): the existing message
    "range-kept": ([("mu_Re = 1e4", "mu_Re = -1.0")], ["material 'B'", "mu_Re = -1.0 must be"]),
}


@pytest.mark.parametrize("kind", sorted(NONFINITE))
def test_nonfinite_number(kind, tmp_path, capsys, monkeypatch):
    edits, pieces = NONFINITE[kind]
    monkeypatch.chdir(tmp_path)
    path = _write(tmp_path, _edit(GOOD, *edits))
    _assert_refused(path, pieces, capsys, tmp_path)


# -- expressions sympy turns into something the module cannot evaluate --------------------

DEGENERATE = {
    "log0": ([(P_A, 'p = "p_o*t*x*log(0)"')], ["fields.A.p", "not finite (zoo"]),
    "div0": ([(P_A, 'p = "p_o*t*x/0"')], ["fields.A.p", "not finite (zoo"]),
    "sqrt-negative": ([(P_A, 'p = "p_o*t*x*sqrt(-1)"')], ["fields.A.p", "not real"]),
    # finite as written, not after differentiation (found before the module is printed)
    "0**x": ([(P_A, 'p = "p_o*t*0**x"')], ["fields.A.p: its derivative", "not finite (nan)"]),
    "derivative-overflow": ([(P_A, 'p = "p_o*t*1e300*exp(1e10*x)"')],
                            ["fields.A.p: its derivative", "beyond the double range"]),
    "abs": ([(P_A, 'p = "p_o*t*abs(x)"')], ["fields.A.p: its derivative", "needs sign()"]),
    "max": ([(IOTA, 'iota = "Max(x, 0)*iota_o"')], ["interfaces.S.iota: its value",
                                                   "needs Max()"]),
    "level-set-abs": ([('"Y - L"', '"abs(Y - L)"')], ["needs sign()"]),
    "level-set-constant": ([('"Y - L"', '"0*X + L"')],
                           ["interfaces.S.level_set", "must depend on X or Y"]),
    "infinite-drag": ([("phi_Rs = 0.4", "phi_Rs = 0.0"), ("kappa_s = 1e-9", "kappa_s = 0.0")],
                      ["materials.A.kappa_s = 0 with mu_D > 0"]),
    "darcy-without-mu_D": ([("mu_D = 1e-2             # [Pa s]", "mu_D = 0.0")],
                           ["fields.A.v_f", "needs materials.A.mu_D > 0"]),
}


@pytest.mark.parametrize("kind", sorted(DEGENERATE))
def test_degenerate_expression(kind, tmp_path, capsys, monkeypatch):
    edits, pieces = DEGENERATE[kind]
    monkeypatch.chdir(tmp_path)
    path = _write(tmp_path, _edit(GOOD, *edits))
    _assert_refused(path, pieces, capsys, tmp_path)


# -- the positive control ------------------------------------------------------------------

def test_harmless_text_is_not_code(tmp_path, capsys, monkeypatch):
    """Text outside names (description, comments) never reaches the module; a valid name
    with '-' and the constant E work; the generated module evaluates."""
    marker = tmp_path / "PWNED"
    monkeypatch.chdir(tmp_path)
    desc = f'x""";{_code(marker)};"""\n\'; {_code(marker)} #'
    line = f"description = {_toml(desc)}\n# {_code(marker)}"
    text = re.sub(r"^description = .*$", lambda m: line, GOOD, count=1, flags=re.M)
    text = _edit(text, (NAME, 'name = "My-case_2"'),
                 (P_A, 'p = "p_o*(1 - cos(pi*t/t_o))*cos(pi*(x + y)/L)*E"'))
    assert parse_case(text).description == desc
    path = _write(tmp_path, text)
    out = tmp_path / "my_case.py"
    assert main(["generate", str(path), "--out", str(out)]) == 0
    src = out.read_text()
    assert "CASE = 'My-case_2'" in src and "__import__" not in src and "touch" not in src
    spec = importlib.util.spec_from_file_location("my_case", out)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    X = np.array([2e-3, 7e-3])
    res = mod.GROUPS["A"][0](X, X, 0.5)
    assert np.isfinite(res).all()
    assert not marker.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["case.toml", "my_case.py"]
