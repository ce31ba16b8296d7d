"""The derivation cache (:mod:`mms.cache`): hits, misses, corrupt entries, switches.

Each derivation of the small case below takes about 2 s; the module derives it once
(``primed``) and every test works on its own copy of that cache directory.
"""

from __future__ import annotations

import hashlib
import logging
import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import mms
from mms import cache
from mms.cli import main

#: A one-subdomain case with cheap fields (a derivation of about 2 s).
TINY = """\
name = "tiny-cache"
description = "small case for the cache tests"

[parameters]
L = 1e-2
u_o = 1e-3
p_o = 2.5e3

[geometry]
x = ["0", "L"]
y = ["0", "L"]
subdomains = ["A"]

[materials.A]
rho_s = 1e3
rho_f = 1e3
mu_D = 1e-2
mu_B_bar = 1e-2
mu_f_bar = 1e-2
phi_Rs = 0.4
kappa_s = 1e-9
mu_Re = 1e3

[fields]
u_X = "u_o*t*X*Y/L"
u_Y = "u_o*t*sin(X/L)"

[fields.A]
p = "p_o*t*(x + y*y/L)"
v_f = "darcy"
"""

X = np.linspace(0.0, 1e-2, 7)
Y = np.linspace(1e-2, 0.0, 7)


def _values(case) -> dict:
    """Sources and exact fields of ``case`` on subdomain A at a few points."""
    out = {f"source {k}": v for k, v in case.sources(X, Y, 0.3, "A").items()}
    for f in ("u_s", "p", "v_f", "grad_p", "T_s"):
        out[f"exact {f}"] = case.exact(f, X, Y, 0.3, "A")
    return out


def assert_same_values(a, b):
    va, vb = _values(a), _values(b)
    assert va.keys() == vb.keys()
    for k in va:
        assert np.all(np.isfinite(va[k])), k
        np.testing.assert_allclose(va[k], vb[k], rtol=1e-14, atol=0, err_msg=k)


@pytest.fixture(scope="module")
def primed(tmp_path_factory):
    """A cache directory holding the entry of TINY (derived once), the case file, and
    the case as derived."""
    root = tmp_path_factory.mktemp("cache")
    path = tmp_path_factory.mktemp("case") / "tiny.toml"
    path.write_text(TINY)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(cache.ENV_DIR, str(root))
        mp.delenv(cache.ENV_DISABLE, raising=False)
        first = mms.load(path)
    return SimpleNamespace(root=root, path=path, first=first)


@pytest.fixture
def env(primed, tmp_path, monkeypatch):
    """A private copy of the primed cache, selected by SKPORO_CACHE_DIR."""
    root = tmp_path / "cache"
    shutil.copytree(primed.root, root)
    monkeypatch.setenv(cache.ENV_DIR, str(root))
    monkeypatch.delenv(cache.ENV_DISABLE, raising=False)
    return SimpleNamespace(root=root, dir=root / "mms", path=primed.path, first=primed.first)


def _entry(env) -> Path:
    (entry,) = env.dir.glob("*.py")
    return entry


def test_first_load_derives_and_writes_one_entry(primed):
    assert primed.first.origin == "derived" and not primed.first.from_cache
    files = sorted(p.name for p in (primed.root / "mms").iterdir())
    assert len(files) == 1                      # no temporary file left behind
    key = cache.cache_key(TINY, "tiny-cache")
    assert files == [f"tiny_cache-{key}.py"]
    assert primed.first.cache_path == primed.root / "mms" / files[0]
    text = (primed.root / "mms" / files[0]).read_text()
    assert text.startswith(f"# mms cache entry: key={key} sha256=")
    assert "\nCASE = 'tiny-cache'\n" in text


def test_second_load_uses_the_cache_with_identical_results(env, caplog):
    with caplog.at_level(logging.INFO, logger="mms"):
        case = mms.load(env.path)
    assert case.origin == "cache" and case.from_cache
    assert case.cache_path == _entry(env)
    hits = [r for r in caplog.records if r.name == "mms" and "using" in r.getMessage()]
    assert len(hits) == 1 and str(_entry(env)) in hits[0].getMessage()
    assert_same_values(case, env.first)


def test_loads_and_a_copy_of_the_file_hit_the_same_entry(env, tmp_path):
    """The key is the content (and name), not the path."""
    copy = tmp_path / "elsewhere" / "copy.toml"
    copy.parent.mkdir()
    copy.write_text(TINY)
    assert mms.load(copy).from_cache
    assert mms.loads(TINY, source="text").from_cache
    assert len(list(env.dir.glob("*.py"))) == 1


def test_changed_content_is_a_miss(env, tmp_path):
    changed = TINY.replace("p_o = 2.5e3", "p_o = 3.5e3")
    path = tmp_path / "changed.toml"
    path.write_text(changed)
    case = mms.load(path)
    assert case.origin == "derived"
    assert len(list(env.dir.glob("*.py"))) == 2
    ratio = case.exact("p", X, Y, 0.3, "A")[1:] / env.first.exact("p", X, Y, 0.3, "A")[1:]
    np.testing.assert_allclose(ratio, 3.5 / 2.5, rtol=1e-12)
    assert mms.load(path).from_cache and mms.load(env.path).from_cache


@pytest.mark.parametrize("edit", [
    lambda t: t + "\n# a comment\n",
    lambda t: t.replace("u_o = 1e-3", "u_o = 1.0e-3"),
    lambda t: t.replace('name = "tiny-cache"', 'name = "tiny-cache2"'),
])
def test_any_change_of_text_or_name_changes_the_key(edit):
    key = cache.cache_key(TINY, "tiny-cache")
    assert edit(TINY) != TINY
    assert cache.cache_key(edit(TINY), "tiny-cache") != key
    assert cache.cache_key(TINY, "other") != key


def test_key_covers_the_generator(monkeypatch):
    key = cache.cache_key(TINY, "tiny-cache")
    monkeypatch.setattr("mms.codegen.GENERATOR_VERSION", "999")
    cache.generator_fingerprint.cache_clear()
    try:
        assert cache.cache_key(TINY, "tiny-cache") != key
    finally:
        monkeypatch.undo()
        cache.generator_fingerprint.cache_clear()
    assert cache.cache_key(TINY, "tiny-cache") == key


def _resign(body: bytes, key: str) -> bytes:
    """An entry for ``key`` with a valid header around ``body``."""
    return (f"# mms cache entry: key={key} sha256={hashlib.sha256(body).hexdigest()}\n"
            .encode() + body)


CORRUPTIONS = {
    "truncated": lambda d, key: d[:len(d) // 2],
    "empty": lambda d, key: b"",
    "header only": lambda d, key: d.split(b"\n", 1)[0],
    "byte flipped": lambda d, key: d[:-20] + bytes([d[-20] ^ 1]) + d[-19:],
    "no header": lambda d, key: d.split(b"\n", 1)[1],
    "other key": lambda d, key: _resign(d.split(b"\n", 1)[1], "0" * 64),
    "not utf-8": lambda d, key: _resign(b"\xff\xfe" + d.split(b"\n", 1)[1], key),
}


@pytest.mark.parametrize("kind", sorted(CORRUPTIONS))
def test_corrupt_entry_is_a_logged_miss(env, kind, caplog):
    entry = _entry(env)
    key = cache.cache_key(TINY, "tiny-cache")
    assert cache.read_entry(entry, key) is not None
    entry.write_bytes(CORRUPTIONS[kind](entry.read_bytes(), key))
    with caplog.at_level(logging.WARNING, logger="mms"):
        assert cache.read_entry(entry, key) is None
    assert any(r.name == "mms" and str(entry) in r.getMessage() for r in caplog.records)


def test_entry_under_another_name_is_refused(env):
    entry = _entry(env)
    key = cache.cache_key(TINY, "tiny-cache")
    other = entry.with_name("tiny_cache-" + "1" * 64 + ".py")
    shutil.copy(entry, other)
    assert cache.read_entry(other, key) is None
    assert cache.read_entry(env.dir / "missing.py", key) is None


def _payload(marker: Path) -> str:
    return f"\nimport os\nos.system('touch {marker}')\n"


@pytest.mark.parametrize("kind", ["truncated", "re-signed payload"])
def test_corrupt_entry_is_regenerated_and_never_executed(env, kind, tmp_path, caplog):
    entry = _entry(env)
    key = cache.cache_key(TINY, "tiny-cache")
    marker = tmp_path / "pwned"
    data = entry.read_bytes()
    if kind == "truncated":
        entry.write_bytes(data[:len(data) - 1000])
    else:   # a valid header over a module that would run code: refused by the audit
        entry.write_bytes(_resign(data.split(b"\n", 1)[1] + _payload(marker).encode(), key))
    with caplog.at_level(logging.WARNING, logger="mms"):
        case = mms.load(env.path)
    assert case.origin == "derived"
    assert not marker.exists()
    assert any(str(entry) in r.getMessage() for r in caplog.records if r.name == "mms")
    assert entry.read_bytes() == data                 # regenerated: the same entry again
    assert_same_values(case, env.first)
    assert mms.load(env.path).from_cache


def test_no_cache_writes_nothing_and_gives_the_same_results(env, tmp_path, monkeypatch):
    empty = tmp_path / "empty-cache"
    monkeypatch.setenv(cache.ENV_DIR, str(empty))
    case = mms.load(env.path, no_cache=True)
    assert case.origin == "derived" and case.cache_path is None
    assert not empty.exists()
    assert_same_values(case, env.first)


def test_no_cache_does_not_read(env):
    assert mms.load(env.path).from_cache
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr("mms.evaluate._derive_and_print", _refuse)
        with pytest.raises(RuntimeError, match="derivation"):
            mms.load(env.path, no_cache=True)
        mp.setenv(cache.ENV_DISABLE, "1")
        with pytest.raises(RuntimeError, match="derivation"):
            mms.load(env.path)


def _refuse(*args):
    raise RuntimeError("derivation called")


@pytest.mark.parametrize("value,off", [("", False), ("0", False), ("false", False),
                                       ("no", False), ("1", True), ("yes", True)])
def test_environment_switch(monkeypatch, value, off):
    monkeypatch.setenv(cache.ENV_DISABLE, value)
    assert cache.disabled() is off
    assert cache.disabled(no_cache=True)


def test_cache_directory(monkeypatch, tmp_path):
    monkeypatch.setenv(cache.ENV_DIR, str(tmp_path / "a"))
    assert cache.cache_dir() == tmp_path / "a" / "mms"
    monkeypatch.delenv(cache.ENV_DIR)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.cache_dir() == tmp_path / "xdg" / "skporo" / "mms"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache.cache_dir() == tmp_path / "home" / ".cache" / "skporo" / "mms"


def test_unwritable_cache_is_a_warning(tmp_path, caplog):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    with caplog.at_level(logging.WARNING, logger="mms"):
        assert cache.write_entry(blocker / "mms" / "x-0.py", "0" * 64, "X = 1\n") is False
    assert any("cannot write" in r.getMessage() for r in caplog.records)


def test_builtin_case_keeps_its_committed_module(tmp_path, monkeypatch):
    monkeypatch.setenv(cache.ENV_DIR, str(tmp_path / "c"))
    case = mms.load("cjg-two-squares-small")
    assert case.origin == "generated" and case.cache_path is None
    assert not (tmp_path / "c").exists()


def test_cli_generate_derives_afresh(env, tmp_path, capsys, monkeypatch):
    """``mms generate`` never copies a module from the cache (it writes code that gets
    committed and imported): it derives the case, with the same text as the entry."""
    out = tmp_path / "out.py"
    calls = []
    real = mms.evaluate._derive_and_print
    monkeypatch.setattr("mms.evaluate._derive_and_print",
                        lambda *a: calls.append(1) or real(*a))
    assert main(["generate", str(env.path), "--out", str(out)]) == 0
    assert calls and "cached" not in capsys.readouterr().err
    body = _entry(env).read_bytes().split(b"\n", 1)[1]
    assert out.read_bytes() == body
    assert main(["generate", str(env.path), "--out", str(out), "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def test_cli_no_cache_derives_and_writes_no_entry(env, tmp_path, capsys, monkeypatch):
    empty = tmp_path / "empty-cache"
    monkeypatch.setenv(cache.ENV_DIR, str(empty))
    out = tmp_path / "out.py"
    assert main(["generate", str(env.path), "--out", str(out), "--no-cache"]) == 0
    assert "cached" not in capsys.readouterr().err
    assert not empty.exists()
    assert out.read_bytes() == _entry(env).read_bytes().split(b"\n", 1)[1]


def test_cli_cache_list_and_clear(env, capsys):
    assert main(["cache"]) == 0
    out = capsys.readouterr().out
    assert str(env.dir) in out and _entry(env).name in out and "1 cached" in out
    assert main(["cache", "--clear"]) == 0
    assert "removed 1" in capsys.readouterr().out
    assert list(env.dir.iterdir()) == []
