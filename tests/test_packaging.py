"""Installed as users install it: the wheel carries every file the packages read, and the
command lines piped into ``head`` exit quietly (issue #22).

The wheel itself is built and installed non-editable in a fresh environment by CI
(``.ci/run``), which runs the main command and the shipped examples from it; here the
package-data declaration is checked against the files in the source tree, which is what
decides the wheel's content."""

from __future__ import annotations

import fnmatch
import subprocess
import sys
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:   # Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]


def test_every_data_file_of_the_packages_is_package_data():
    """Every non-Python file under ``skporo/`` and ``mms/`` (run files, cases) matches a
    ``[tool.setuptools.package-data]`` pattern of its package: the example run files were
    missing from the wheel, so ``python -m skporo.examples.own_problem_figure`` failed
    when installed."""
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"][
        "package-data"]
    missing = []
    for pkg in ("skporo", "mms"):
        for f in (ROOT / pkg).rglob("*"):
            if not f.is_file() or f.suffix in (".py", ".pyc") or "__pycache__" in f.parts:
                continue
            rel = f.relative_to(ROOT / pkg).as_posix()
            if not any(fnmatch.fnmatch(rel, pat) for pat in data.get(pkg, ())):
                missing.append(f"{pkg}/{rel}")
    assert not missing, missing


def _closed_pipe(*args):
    """Run ``python -m <args>`` with its standard output a pipe closed at once (like
    ``| head -0``); ``(exit code, stderr)``."""
    p = subprocess.Popen([sys.executable, "-m", *args], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, cwd=ROOT)
    p.stdout.close()
    err = p.stderr.read().decode()
    return p.wait(), err


def test_mms_list_into_a_closed_pipe_exits_quietly():
    code, err = _closed_pipe("mms.cli", "list")
    assert code == 0 and "Traceback" not in err and "BrokenPipe" not in err, err


def test_skporo_into_a_closed_pipe_exits_quietly():
    code, err = _closed_pipe("skporo.cli", "run", "--check",
                             "skporo/examples/own_problem.toml")
    assert code == 0 and "Traceback" not in err and "BrokenPipe" not in err, err
