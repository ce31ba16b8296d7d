"""One atomic writer (issue #24): :func:`mms.atomic.atomic_write` is the only code of
``skporo`` and ``mms`` that makes a temporary file and renames it over a target; the
output files (:mod:`skporo.io`), the generated modules (``mms generate``) and the
derivation cache (:mod:`mms.cache`) all go through it, with one fsync policy (the file,
then its directory) and one mode policy (given, else kept, else ``0666 & ~umask``)."""

from __future__ import annotations

import ast
import os
import stat
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: The calls that make or rename files behind a target's back.
MAKES = {"mkstemp", "NamedTemporaryFile"}
RENAMES = {"replace", "rename", "move"}
#: The functions allowed to make such calls, and why.
ALLOWED = {
    "mms.atomic.atomic_write": MAKES | RENAMES,        # the writer
    "skporo.io._probe_dir": {"mkstemp"},               # a probe file, removed at once
    "skporo.io.replace_directory": {"replace"},        # whole directories (mkdtemp)
}


def _call_name(node: ast.Call) -> str | None:
    """``mkstemp`` for ``tempfile.mkstemp(...)`` or ``mkstemp(...)``; ``replace`` for
    ``os.replace(a, b)`` or ``path.replace(target)`` (one argument: not ``str.replace``)."""
    f = node.func
    name = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) \
        else None
    if name in MAKES:
        return name
    if name in RENAMES and isinstance(f, ast.Attribute):
        base = f.value.id if isinstance(f.value, ast.Name) else None
        if base in ("os", "shutil") or len(node.args) + len(node.keywords) == 1:
            return name
    return None


def file_writers(root: Path, packages=("skporo", "mms")) -> dict:
    """``"module.function" -> {call names}`` of every function of ``packages`` that makes
    a temporary file or renames one (:data:`MAKES`, :data:`RENAMES`)."""
    found = {}
    for pkg in packages:
        for f in sorted((root / pkg).rglob("*.py")):
            if "generated" in f.parts:
                continue
            parts = list(f.relative_to(root).with_suffix("").parts)
            mod = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)

            def visit(node, where, mod=mod):
                for child in ast.iter_child_nodes(node):
                    inner = where
                    if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                        inner = f"{where}.{child.name}"
                    if isinstance(child, ast.Call) and (name := _call_name(child)):
                        found.setdefault(where, set()).add(name)
                    visit(child, inner)

            visit(ast.parse(f.read_text(), str(f)), mod)
    return found


def test_one_module_makes_and_renames_temporary_files():
    """Three writers (``mms/cli.py`` ``_atomic_write``, ``mms/cache.py``
    ``write_entry``, ``skporo/io.py`` ``atomic_write``) differed in fsync and file mode;
    now only :func:`mms.atomic.atomic_write` makes a temporary file and replaces a target
    with it."""
    found = file_writers(ROOT)
    extra = {k: sorted(v - ALLOWED.get(k, set())) for k, v in found.items()}
    assert not any(extra.values()), {k: v for k, v in extra.items() if v}
    assert found["mms.atomic.atomic_write"] >= {"mkstemp", "replace"}


def test_the_check_finds_a_writer(tmp_path):
    """The checker itself: a hand-made writer (``tempfile.mkstemp`` then ``os.replace``,
    or ``Path.replace``) is found; ``str.replace`` is not a rename."""
    (tmp_path / "p").mkdir()
    (tmp_path / "p" / "w.py").write_text(
        "import os, tempfile\nfrom tempfile import mkstemp\n"
        "def save(p):\n    fd, tmp = tempfile.mkstemp()\n    os.replace(tmp, p)\n"
        "def other(p, q):\n    _, t = mkstemp()\n    q.replace(p)\n"
        "def text(s):\n    return s.replace('a', 'b')\n")
    assert file_writers(tmp_path, ("p",)) == {"p.w.save": {"mkstemp", "replace"},
                                              "p.w.other": {"mkstemp", "replace"}}


@pytest.fixture
def spy(monkeypatch):
    """Records the module that calls ``tempfile.mkstemp`` and the number of ``os.fsync``
    calls."""
    calls = {"mkstemp": [], "fsync": 0}
    mkstemp, fsync = tempfile.mkstemp, os.fsync

    def spy_mkstemp(*a, **kw):
        calls["mkstemp"].append(sys._getframe(1).f_globals["__name__"])
        return mkstemp(*a, **kw)

    def spy_fsync(fd):
        calls["fsync"] += 1
        return fsync(fd)

    monkeypatch.setattr(tempfile, "mkstemp", spy_mkstemp)
    monkeypatch.setattr(os, "fsync", spy_fsync)
    return calls


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def _umask() -> int:
    from mms.atomic import current_umask

    return current_umask()


def test_outputs_go_through_the_writer(tmp_path, spy):
    """:func:`skporo.io.write_json`: the writer, the file and its directory synced, a
    new file ``0666 & ~umask``, a replaced one keeps its mode."""
    from skporo.io import write_json

    out = tmp_path / "r.json"
    write_json(out, {"a": 1})
    assert spy["mkstemp"] == ["mms.atomic"] and spy["fsync"] == 2
    assert _mode(out) == 0o666 & ~_umask()
    out.chmod(0o640)
    write_json(out, {"a": 2})
    assert _mode(out) == 0o640 and out.read_text() == '{\n  "a": 2\n}\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]


def test_generated_modules_go_through_the_writer(tmp_path, spy, monkeypatch, capsys):
    """``mms generate --out``: the writer (it did not sync, and it reset a replaced
    module's mode to ``0666 & ~umask``): synced, and a replaced module keeps its mode."""
    import mms.cli

    case = ROOT / "mms" / "cases" / "cjg-two-squares.toml"
    monkeypatch.setattr(mms.cli, "fresh_module_text", lambda path, no_cache=False:
                        ("# generated\nHASH = 'x'\n", "cjg-two-squares"))
    out = tmp_path / "gen" / "m.py"
    assert mms.cli.main(["generate", str(case), "--out", str(out)]) == 0
    assert spy["mkstemp"] == ["mms.atomic"] and spy["fsync"] == 2
    assert out.read_text() == "# generated\nHASH = 'x'\n"
    assert _mode(out) == 0o666 & ~_umask()
    out.chmod(0o640)
    assert mms.cli.main(["generate", str(case), "--out", str(out)]) == 0
    assert _mode(out) == 0o640
    assert sorted(p.name for p in out.parent.iterdir()) == ["m.py"]
    capsys.readouterr()


def test_cache_entries_go_through_the_writer(tmp_path, spy, monkeypatch):
    """:func:`mms.cache.write_entry`: the writer, synced, the entry 0600 in a 0700
    directory, whatever the umask."""
    from mms import cache

    monkeypatch.setenv(cache.ENV_DIR, str(tmp_path / "root"))
    monkeypatch.delenv(cache.ENV_DISABLE, raising=False)
    entry = cache.cache_dir() / f"x-{'0' * 64}.py"
    old = os.umask(0o002)
    try:
        assert cache.write_entry(entry, "0" * 64, "X = 1\n")
    finally:
        os.umask(old)
    assert spy["mkstemp"] == ["mms.atomic"] and spy["fsync"] == 2
    assert _mode(entry) == 0o600 and _mode(entry.parent) == 0o700
    assert cache.read_entry(entry, "0" * 64) == "X = 1\n"
