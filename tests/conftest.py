from __future__ import annotations

import contextlib
import hashlib
import os
import re
import shutil
import sys
import time
import warnings
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def paper_case():
    import mms
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return mms.load("cjg-two-squares")


@pytest.fixture(scope="session")
def two_cubes():
    import mms
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return mms.load("cjg-two-cubes")


@pytest.fixture(scope="session")
def paper_n8_superlu(paper_case):
    """``(layout, result)`` of the paper case at n = 8, ten steps of 1 ms with SuperLU:
    the engine's reference run, solved once for the tests that compare with it
    (tests/test_architecture.py, tests/test_krylov.py). Read it, do not change it."""
    from skporo.solver import Solver, SolverOptions
    from skporo.studies.verification import problem

    solver = Solver(problem(paper_case, 8))
    res = solver.run(SolverOptions(dt=1e-3, t_end=1e-2, linear_solver="superlu"))
    return solver.layout, res


@pytest.fixture(scope="session")
def paper_run(paper_case):
    """``paper_run(n) -> (solver, result)``: the paper case at ``n`` (default mesh), ten
    steps of 1 ms with the default options, solved once per ``n`` in a session for the
    tests that read it (tests/test_jumps.py, tests/test_accuracy.py). Read it, do not
    change it."""
    from skporo.solver import Solver, SolverOptions
    from skporo.studies.mms_problem import mms_problem

    runs = {}

    def run(n):
        if n not in runs:
            solver = Solver(mms_problem(paper_case, n))
            runs[n] = (solver, solver.run(SolverOptions(dt=1e-3, t_end=0.01)))
        return runs[n]

    return run


@pytest.fixture(scope="session")
def viscous_case():
    import mms
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return mms.load("cjg-two-squares-viscous")


# -- the session's cache: private, shared by xdist workers, seeded from the suite's store --
ROOT = Path(__file__).parents[1]
#: where the suite keeps the compiled kernels and derived modules between sessions
#: (``$SKPORO_TEST_STORE``; empty or "0": none), one folder per digest of the sources
STORE_ENV = "SKPORO_TEST_STORE"
#: the cache's parts kept between sessions (``<cache root>/kernels``: the generated volume
#: tangents and numba's compiled code; ``<cache root>/mms``: derived test cases)
KEPT = ("kernels", "mms")
#: how many source digests the store keeps (one per tree the suite ran on, newest first)
STORE_KEEP = 4
#: the file that marks a folder of the store as the suite's own: only such folders, named
#: by a digest, are ever removed (``$SKPORO_TEST_STORE`` may name a folder holding others)
STORE_MARK = ".skporo-test-store"


def _sources_digest() -> str:
    """SHA-256 (16 hex digits) of every file of ``skporo/`` and ``mms/`` (``__pycache__``
    excluded) and the Python version: the store is only used for the same sources, so a
    change of any source file derives and compiles everything again, as a cold cache does."""
    h = hashlib.sha256(sys.version.encode())
    for pkg in ("skporo", "mms"):
        for f in sorted((ROOT / pkg).rglob("*")):
            if f.is_file() and "__pycache__" not in f.parts:
                h.update(f"\0{f.relative_to(ROOT).as_posix()}\0".encode())
                h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _store() -> Path | None:
    """The suite's store for these sources (created 0700), or None if off or untrusted
    (the rules of :func:`mms.cache.untrusted`: numba's index is a pickle)."""
    from mms import cache

    base = os.environ.get(STORE_ENV)
    if base is None:
        xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
        base = str(Path(xdg) / "skporo-tests")
    if base.strip() in ("", "0"):
        return None
    base_dir = Path(base)
    store = base_dir / _sources_digest()
    for d in (store, *(store / k for k in KEPT), store / "kernels" / "__pycache__"):
        if cache.make_private_dir(d, root=base_dir) is not None or \
                cache.untrusted(d, root=base_dir, contents=True) is not None:
            return None
    (store / STORE_MARK).touch(mode=0o600)
    os.utime(store)
    try:                # the suite's older stores beyond STORE_KEEP, unused for an hour, go
        old = sorted((p for p in base_dir.iterdir() if p.is_dir() and p != store
                      and re.fullmatch("[0-9a-f]{16}", p.name)
                      and (p / STORE_MARK).is_file()),
                     key=lambda p: p.stat().st_mtime, reverse=True)
        for p in old[STORE_KEEP - 1:]:
            if time.time() - p.stat().st_mtime > 3600:
                shutil.rmtree(p, ignore_errors=True)
    except OSError:     # removed meanwhile by another session
        pass
    return store


def _newer(f: Path, target: Path) -> bool:
    """Whether ``f`` is missing at ``target`` or newer there (numba adds to its index)."""
    try:
        return f.stat().st_mtime_ns > target.stat().st_mtime_ns
    except FileNotFoundError:
        return True


def _copy_new(src: Path, dst: Path) -> None:
    """Copy the files below ``src`` that ``dst`` lacks or has older, with their mode and
    times (numba checks its source's time and size), each written atomically; temporary
    files of a writer (``.name.*.tmp``, numba's ``name.tmp.*``) are left out."""
    for f in sorted(src.rglob("*")):
        target = dst / f.relative_to(src)
        if f.is_dir():
            target.mkdir(mode=0o700, exist_ok=True)
        elif (f.is_file() and not f.name.startswith(".") and ".tmp" not in f.name
              and _newer(f, target)):
            target.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
            tmp = target.with_name(f".tmp-{os.getpid()}-{target.name}")
            try:
                shutil.copy2(f, tmp)
                os.replace(tmp, target)
            except OSError:     # a store is a help, never a failure: the file is a miss
                tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def _locked(path: Path):
    """An exclusive lock on the file ``path`` (POSIX; none elsewhere)."""
    try:
        import fcntl
    except ImportError:
        yield
        return
    with open(path, "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


@pytest.fixture(autouse=True, scope="session")
def _private_mms_cache(tmp_path_factory):
    """The suite's derivation and kernel cache is a temporary directory, not the user's
    ``~/.cache/skporo`` (subprocesses inherit it through the environment). One directory
    for the session: under pytest-xdist, every worker uses the same one (below the
    session's base temporary directory), so a kernel is derived and compiled once. It
    starts from the suite's store (:func:`_store`: what an earlier session on the same
    sources derived and compiled) and leaves what it added there."""
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent                  # shared by the workers of this session
    root = base / "mms-cache"
    store = _store()
    with _locked(base / "mms-cache.lock"):
        fresh = not root.exists()
        root.mkdir(mode=0o700, exist_ok=True)
        if fresh and store is not None:
            _copy_new(store, root)
    mp = pytest.MonkeyPatch()
    mp.setenv("SKPORO_CACHE_DIR", str(root))
    yield
    mp.undo()
    if store is not None:
        with _locked(base / "mms-cache.lock"):
            for k in KEPT:
                if (root / k).is_dir():
                    _copy_new(root / k, store / k)


#: test files that read the same session solve (above): one pytest-xdist group per solve
SHARED_SOLVES = {"test_architecture.py": "paper_n8_superlu", "test_krylov.py": "paper_n8_superlu",
                 "test_jumps.py": "paper_run", "test_accuracy.py": "paper_run"}


def pytest_collection_modifyitems(config, items):
    """Under pytest-xdist's ``--dist loadgroup`` each test file is one group (so a module
    fixture is computed once, on one worker), and the files of :data:`SHARED_SOLVES` one
    group per solve (a session fixture solved once); a test's own ``xdist_group`` stays."""
    if not config.pluginmanager.hasplugin("xdist"):
        return
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            name = item.path.relative_to(config.rootpath).as_posix()
            item.add_marker(pytest.mark.xdist_group(SHARED_SOLVES.get(item.path.name, name)))
