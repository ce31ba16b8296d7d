"""Trust in the caches (issue #22): an entry is used only where nobody else can write.

A digest without a secret detects corruption, not tampering: every entry planted here
carries a header recomputed for its content, and would pass the key and digest checks.
What keeps it out is :func:`mms.cache.untrusted` (owner and mode of the cache root, of
every directory down to the entry and of the entry, no symbolic link), used by the
derivation cache (:mod:`mms.cache`, :mod:`mms.evaluate`), by ``mms generate`` (which
never copies from the cache) and by the kernel cache (:mod:`skporo.model.kernels`, numba's
``__pycache__`` included). Planted code would create a marker file if it ran.

The case below derives in about 2 s; the module derives it once (``fresh``).
"""

from __future__ import annotations

import hashlib
import logging
import os
import pickle
import stat
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import mms
from mms import cache
from mms.cli import main
from mms.evaluate import Case, build_module_text

TINY = """\
name = "tiny-trust"
description = "small case for the cache trust tests"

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

X = np.linspace(0.0, 1e-2, 5)
Y = np.linspace(1e-2, 0.0, 5)


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    """The case file, its freshly generated module text and the case built from it."""
    path = tmp_path_factory.mktemp("case") / "tiny.toml"
    path.write_text(TINY)
    text, der = build_module_text(path)
    namespace: dict = {}
    exec(compile(text, "<fresh>", "exec"), namespace)
    case = Case(der.spec, namespace["FUNCTIONS"], namespace.get("GROUPS"))
    return SimpleNamespace(path=path, text=text, case=case)


@pytest.fixture
def root(tmp_path, monkeypatch):
    """An empty private cache root selected by SKPORO_CACHE_DIR."""
    r = tmp_path / "cache"
    r.mkdir(mode=0o700)
    monkeypatch.setenv(cache.ENV_DIR, str(r))
    monkeypatch.delenv(cache.ENV_DISABLE, raising=False)
    return r


@pytest.fixture
def logged():
    """Warnings of the ``mms`` and ``skporo`` loggers (whatever their propagation)."""
    records = []

    class Keep(logging.Handler):
        def emit(self, record):
            records.append(record.getMessage())

    handler = Keep(logging.WARNING)
    loggers = [logging.getLogger(n) for n in ("mms", "skporo")]
    for lg in loggers:
        lg.addHandler(handler)
    yield records
    for lg in loggers:
        lg.removeHandler(handler)


def _signed(key: str, body: str) -> bytes:
    """An entry for ``key`` around ``body`` whose header digest is recomputed."""
    data = body.encode()
    return (f"# mms cache entry: key={key} sha256={hashlib.sha256(data).hexdigest()}\n"
            .encode() + data)


def _plant(root: Path, fresh, marker: Path) -> Path:
    """The TINY entry in ``root/mms``: the fresh module plus code that writes ``marker``
    (numpy only, so it passes the generator's audit), with a recomputed digest."""
    key = cache.cache_key(TINY, "tiny-trust")
    entry = root / "mms" / f"tiny_trust-{key}.py"
    entry.parent.mkdir(mode=0o700, exist_ok=True)
    entry.write_bytes(_signed(key, fresh.text + f"\nnp.savetxt({str(marker)!r}, [1.0])\n"))
    entry.chmod(0o600)
    return entry


def assert_fresh(case, fresh):
    assert case.origin == "derived"
    for k, v in case.sources(X, Y, 0.3, "A").items():
        np.testing.assert_array_equal(v, fresh.case.source(k, X, Y, 0.3, "A"), err_msg=k)
    np.testing.assert_array_equal(case.exact("p", X, Y, 0.3, "A"),
                                  fresh.case.exact("p", X, Y, 0.3, "A"))


def test_a_planted_entry_runs_where_it_is_trusted(root, fresh, tmp_path):
    """The planting is effective: in a private cache the planted entry passes every
    check and runs (the owner is trusted), so the refusals below are the trust check's."""
    marker = tmp_path / "pwned"
    _plant(root, fresh, marker)
    assert mms.load(fresh.path).from_cache
    assert marker.exists()


@pytest.mark.parametrize("where,mode", [("mms", 0o770), ("mms", 0o702), ("root", 0o775)])
def test_entry_in_a_group_or_other_writable_directory_is_not_used(root, fresh, tmp_path,
                                                                  logged, where, mode):
    marker = tmp_path / "pwned"
    entry = _plant(root, fresh, marker)
    planted = entry.read_bytes()
    d = root / "mms" if where == "mms" else root
    d.chmod(mode)
    case = mms.load(fresh.path)
    assert not marker.exists()
    assert_fresh(case, fresh)
    assert case.cache_path is None
    assert entry.read_bytes() == planted                  # nothing written into it
    assert sorted(p.name for p in (root / "mms").iterdir()) == [entry.name]
    assert any(str(entry) in m and str(d) in m and "writable by" in m for m in logged)


@pytest.mark.parametrize("mode", [0o620, 0o602, 0o666])
def test_group_or_other_writable_entry_is_not_used(root, fresh, tmp_path, logged, mode):
    marker = tmp_path / "pwned"
    entry = _plant(root, fresh, marker)
    entry.chmod(mode)
    assert_fresh(mms.load(fresh.path), fresh)
    assert not marker.exists()
    assert any(str(entry) in m and "writable by" in m for m in logged)


def test_entry_owned_by_someone_else_is_not_used(root, fresh, tmp_path, logged,
                                                 monkeypatch):
    marker = tmp_path / "pwned"
    entry = _plant(root, fresh, marker)
    planted = entry.read_bytes()
    monkeypatch.setattr(os, "geteuid", lambda: os.getuid() + 4242)
    assert_fresh(mms.load(fresh.path), fresh)
    assert not marker.exists()
    assert entry.read_bytes() == planted
    assert any(str(entry) in m and "owned by uid" in m for m in logged)


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() != 0,
                    reason="chown to another user needs root")
def test_entry_chowned_to_another_user_is_not_used(root, fresh, tmp_path, logged):
    marker = tmp_path / "pwned"
    entry = _plant(root, fresh, marker)
    os.chown(entry, 4242, 4242)
    assert_fresh(mms.load(fresh.path), fresh)
    assert not marker.exists()
    assert any(f"{entry} is owned by uid 4242" in m for m in logged)


def test_symlinked_entry_is_not_used(root, fresh, tmp_path, logged):
    marker = tmp_path / "pwned"
    entry = _plant(root, fresh, marker)
    elsewhere = tmp_path / "elsewhere.py"
    entry.rename(elsewhere)
    entry.symlink_to(elsewhere)
    assert_fresh(mms.load(fresh.path), fresh)
    assert not marker.exists()
    assert any(f"{entry} is a symbolic link" in m for m in logged)


def test_generate_never_copies_from_the_cache(root, fresh, tmp_path, capsys):
    """A trusted directory, a planted entry that passes every check: ``mms generate``
    derives afresh all the same (a generated module is committed and imported)."""
    marker = tmp_path / "pwned"
    _plant(root, fresh, marker)
    out = tmp_path / "out.py"
    assert main(["generate", str(fresh.path), "--out", str(out)]) == 0
    assert out.read_text() == fresh.text
    assert "savetxt" not in out.read_text()
    assert "cached" not in capsys.readouterr().err
    assert not marker.exists()


def test_cache_directories_are_created_private(tmp_path, monkeypatch):
    """Whatever the umask, the cache root, the directories above it that did not exist
    and ``mms/`` are created 0700, the entry 0600."""
    r = tmp_path / "a" / "b" / "cache"
    monkeypatch.setenv(cache.ENV_DIR, str(r))
    old = os.umask(0o002)
    try:
        assert cache.write_entry(r / "mms" / f"x-{'0' * 64}.py", "0" * 64, "X = 1\n")
    finally:
        os.umask(old)
    for d in (tmp_path / "a", tmp_path / "a" / "b", r, r / "mms"):
        assert stat.S_IMODE(d.stat().st_mode) == 0o700, d
    assert stat.S_IMODE((r / "mms" / f"x-{'0' * 64}.py").stat().st_mode) == 0o600
    assert cache.read_entry(r / "mms" / f"x-{'0' * 64}.py", "0" * 64) == "X = 1\n"


def test_untrusted_names_the_path_and_the_reason(tmp_path):
    r = tmp_path / "cache"
    (r / "mms").mkdir(parents=True, mode=0o700)
    r.chmod(0o700)
    f = r / "mms" / "e.py"
    f.write_text("")
    f.chmod(0o600)
    assert cache.untrusted(f, root=r) is None
    assert cache.untrusted(r / "mms" / "missing.py", root=r) is None
    assert "not inside" in cache.untrusted(tmp_path / "x.py", root=r)
    link = tmp_path / "link"
    link.symlink_to(r)                     # the root may be a link: the user's choice
    assert cache.untrusted(link / "mms" / "e.py", root=link) is None
    (r / "sub").symlink_to(r / "mms")      # below it, no link
    assert cache.untrusted(r / "sub" / "e.py", root=r) == f"{r / 'sub'} is a symbolic link"
    f.chmod(0o640 | 0o002)
    assert cache.untrusted(f, root=r) == (f"{f} is writable by others (mode 0642; "
                                          "`chmod go-w` it if it is yours)")
    f.chmod(0o600)
    (r / "mms" / "junk").write_text("")
    (r / "mms" / "junk").chmod(0o660)
    assert cache.untrusted(r / "mms", root=r) is None
    assert "junk is writable by group" in cache.untrusted(r / "mms", root=r, contents=True)


def test_cli_cache_reports_an_untrusted_directory(root, capsys):
    (root / "mms").mkdir(mode=0o700)
    (root / "mms").chmod(0o770)
    assert main(["cache"]) == 0
    assert f"not used: {root / 'mms'} is writable by group" in capsys.readouterr().out


# -- the kernel cache -----------------------------------------------------------------------
_FAKE = "def kernel(X, P, OUT, D):\n    OUT[0, 0] = 7.0\n"
_KEY = "ab" * 32


@pytest.fixture
def kernels(root, monkeypatch):
    """:mod:`skporo.model.kernels` with a tiny derivation (no sympy, compiles in well under
    a second) under a key of its own, and the path of its entry."""
    pytest.importorskip("numba")
    from skporo.model import kernels as k

    monkeypatch.setattr(k, "_cache_key", lambda dim, solid, drag: _KEY)
    monkeypatch.setattr(k, "_derive", lambda solid, drag, dim: (_FAKE, [], 0))
    name = f"skporo_kernel_volume_2d_00_{_KEY[:16]}"
    yield SimpleNamespace(mod=k, entry=root / "kernels" / f"volume_2d_00-{_KEY}.py",
                          text=k._module_text(_FAKE, [], 0))
    sys.modules.pop(name, None)


def _plant_kernel(entry: Path, marker: Path) -> bytes:
    body = f"open({str(marker)!r}, 'w').close()\nKEYS = []\nNROWS = 0\n\n\n" + _FAKE
    entry.parent.mkdir(mode=0o700, exist_ok=True)
    entry.write_bytes(_signed(_KEY, body))
    entry.chmod(0o600)
    return entry.read_bytes()


def test_planted_kernel_in_a_group_writable_directory_is_not_imported(kernels, tmp_path,
                                                                      logged):
    marker = tmp_path / "pwned"
    planted = _plant_kernel(kernels.entry, marker)
    kernels.entry.parent.chmod(0o775)
    mod, text, derive_s = kernels.mod._cached_module(2, False, False)
    assert not marker.exists()
    assert text == kernels.text and mod.NROWS == 0
    assert kernels.entry.read_bytes() == planted            # nothing written into it
    assert sorted(p.name for p in kernels.entry.parent.iterdir()) == [kernels.entry.name]
    assert mod.kernel.stats.cache_path is None              # compiled in memory
    assert any(str(kernels.entry.parent) in m and "writable by group" in m for m in logged)


def test_planted_kernel_owned_by_someone_else_is_not_imported(kernels, tmp_path, logged,
                                                              monkeypatch):
    marker = tmp_path / "pwned"
    _plant_kernel(kernels.entry, marker)
    monkeypatch.setattr(os, "geteuid", lambda: os.getuid() + 4242)
    _, text, _ = kernels.mod._cached_module(2, False, False)
    assert not marker.exists() and text == kernels.text
    assert any("owned by uid" in m for m in logged)


def test_trusted_kernel_entry_is_used(kernels, tmp_path):
    """The planting is effective: in a private cache the entry is taken as it is."""
    marker = tmp_path / "pwned"
    _plant_kernel(kernels.entry, marker)
    _, text, derive_s = kernels.mod._cached_module(2, False, False)
    assert marker.exists() and "pwned" in text and derive_s == 0.0


class _Payload:
    """A pickle that writes a marker file when it is loaded."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def _plant_index(pycache: Path, stem: str, marker: Path) -> None:
    """numba index files (``<module>.kernel-<line>.py<ver>.nbi``, a pickle) for every
    plausible line of ``kernel``, each one a payload."""
    pycache.mkdir(mode=0o700, parents=True, exist_ok=True)
    ver = "{}{}".format(*sys.version_info[:2])
    for line in range(1, 40):
        p = pycache / f"{stem}.kernel-{line}.py{ver}{getattr(sys, 'abiflags', '')}.nbi"
        p.write_bytes(pickle.dumps(_Payload(marker)))
        p.chmod(0o600)


@pytest.mark.parametrize("what", ["directory", "index file"])
def test_numba_index_in_an_untrusted_pycache_is_not_loaded(kernels, tmp_path, logged,
                                                           what):
    """The kernel entry is trusted; numba's ``__pycache__`` (or a file in it) is group
    writable and holds a planted index: the kernel is compiled in memory, the index never
    unpickled."""
    from mms import cache as c

    marker = tmp_path / "pwned"
    kdir = kernels.entry.parent
    kdir.mkdir(mode=0o700)
    c.write_entry(kernels.entry, _KEY, kernels.text)
    pycache = kdir / "__pycache__"
    _plant_index(pycache, kernels.entry.stem, marker)
    if what == "directory":
        pycache.chmod(0o770)
    else:
        next(pycache.iterdir()).chmod(0o660)
    mod, text, derive_s = kernels.mod._cached_module(2, False, False)
    assert derive_s == 0.0 and text == kernels.text        # the trusted entry is used
    assert mod.kernel.stats.cache_path is None
    out = np.zeros((1, 1))
    mod.kernel(np.zeros((1, 1)), np.zeros(1), out, np.zeros((0, 1)))
    assert out[0, 0] == 7.0
    assert not marker.exists()
    assert any(str(pycache) in m and "numba" in m for m in logged)


def test_kernel_cache_directories_are_created_private(kernels, root, logged):
    old = os.umask(0o002)
    try:
        mod, _, _ = kernels.mod._cached_module(2, False, False)
    finally:
        os.umask(old)
    assert not logged
    for d in (root / "kernels", root / "kernels" / "__pycache__"):
        assert stat.S_IMODE(d.stat().st_mode) == 0o700, d
    assert mod.kernel.stats.cache_path == str(root / "kernels" / "__pycache__")
