"""The documentation: every run-file key the parser accepts is documented, and the site
builds with warnings as errors (``.ci/docs``)."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
DOCS = ROOT / "docs"
sys.path.insert(0, str(DOCS / "_ext"))
import runfile_keys  # noqa: E402


@pytest.fixture(scope="module")
def keys():
    return runfile_keys.parser_keys()


def test_the_parser_is_asked_for_the_keys_of_every_table(keys):
    assert set(keys) == {t.name for t in runfile_keys.TABLES}
    assert "dt" in keys["[time]"] and "mu_S" in keys["[interfaces.<tag>]"]
    assert keys['[mesh] geometry = "sphere_inclusion"'][-1] == "h_sphere"
    assert all(k.isidentifier() for ks in keys.values() for k in ks), keys


def test_every_run_file_key_is_documented(keys):
    """Each key the parser accepts is named in its table's section of docs/runfile.md."""
    markdown = (DOCS / "runfile.md").read_text(encoding="utf-8")
    assert runfile_keys.undocumented(keys, markdown) == []


def test_an_undocumented_key_is_found(keys):
    markdown = (DOCS / "runfile.md").read_text(encoding="utf-8")
    doctored = markdown.replace("`h_sphere`", "`h_ball`")
    assert runfile_keys.undocumented(keys, doctored) == [
        '[mesh] geometry = "sphere_inclusion": h_sphere']
    extra = dict(keys, **{"[time]": keys["[time]"] + ("dt_first",)})
    assert runfile_keys.undocumented(extra, markdown) == ["[time]: dt_first"]


def test_the_key_reference_lists_every_key(keys):
    page = runfile_keys.reference_page(keys, (DOCS / "runfile.md").read_text(encoding="utf-8"))
    for table, ks in keys.items():
        section = page.split(f"## `{table}`\n", 1)[1].split("\n## ", 1)[0]
        for k in ks:
            assert f"| `{k}` |" in section, (table, k)


def _have(*modules):
    return all(importlib.util.find_spec(m) is not None for m in modules)


@pytest.mark.slow
@pytest.mark.skipif(not _have("sphinx", "myst_parser", "furo"),
                    reason="the docs extra is not installed (pip install -e '.[docs]')")
def test_the_docs_build_with_warnings_as_errors(tmp_path):
    """The whole site, examples executed (about 2 minutes on 2 cores: slow)."""
    proc = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
         "-d", str(tmp_path / "doctrees"), str(DOCS), str(tmp_path / "html")],
        capture_output=True, text=True, cwd=ROOT, timeout=1200)
    assert proc.returncode == 0, proc.stderr[-5000:]
    html = tmp_path / "html"
    assert "Run-file key reference" in (html / "_generated" / "runfile-keys.html").read_text()
    page = (html / "tutorials" / "own_problem.html").read_text()
    assert "run when this page was built" in page and "max |p_B|" in page
    assert (html / "_generated" / "api" / "skporo.solver.runner.html").is_file()
