"""Sphinx extension of the skporo documentation.

* ``builder-inited``: writes ``_generated/runfile-keys.md``, the run-file key reference,
  from the keys the parser accepts (:mod:`runfile_keys`); a key that ``runfile.md`` does
  not document is a warning (an error under ``-W``).
* The ``run-example`` directive runs an example module (``python -m MODULE ARGS``) in a
  fresh working directory while the page is read, and shows what it printed and,
  with ``:figure:``, the figure it wrote. ``SKPORO_DOCS_EXECUTE=0`` skips the runs (the
  page then says so); a run that fails or times out is a warning.
"""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import runfile_keys
from docutils import nodes
from docutils.parsers.rst import Directive, directives
from sphinx.util import logging

log = logging.getLogger(__name__)

#: Where the generated pages and figures go, relative to the source directory.
GENERATED = "_generated"
#: Seconds one example may take.
TIMEOUT = 600


def write_key_reference(app) -> None:
    src = Path(app.srcdir)
    markdown = (src / "runfile.md").read_text(encoding="utf-8")
    keys = runfile_keys.parser_keys()
    for item in runfile_keys.undocumented(keys, markdown):
        log.warning(f"run-file key not documented in runfile.md: {item}",
                    location="runfile.md")
    page = runfile_keys.reference_page(keys, markdown)
    target = src / GENERATED / "runfile-keys.md"
    target.parent.mkdir(parents=True, exist_ok=True)
    if not target.is_file() or target.read_text(encoding="utf-8") != page:
        target.write_text(page, encoding="utf-8")   # unchanged: no rebuild of the page


def executing() -> bool:
    return os.environ.get("SKPORO_DOCS_EXECUTE", "1") not in ("0", "no", "false")


class RunExample(Directive):
    """``run-example MODULE`` with options ``:args:`` (``{out}`` is replaced by the
    working directory, ``{root}`` by the source tree) and ``:figure:`` (a file the run
    writes, relative to the working directory)."""

    required_arguments = 1
    option_spec = {"args": directives.unchanged, "figure": directives.unchanged,
                   "alt": directives.unchanged}

    def run(self):
        module = self.arguments[0]
        env = self.state.document.settings.env
        if not executing():
            note = nodes.note()
            note += nodes.paragraph(text=f"Not executed in this build "
                                         f"(SKPORO_DOCS_EXECUTE=0): python -m {module} "
                                         f"{self.options.get('args', '')}".rstrip())
            return [note]
        with tempfile.TemporaryDirectory(prefix="skporo-example-") as tmp:
            root = str(Path(env.srcdir).resolve().parent)
            args = shlex.split(self.options.get("args", "").replace("{out}", tmp)
                               .replace("{root}", root))
            cmd = [sys.executable, "-m", module, *args]
            start = time.perf_counter()
            try:
                proc = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True,
                                      timeout=TIMEOUT, env=self._env(env))
            except subprocess.TimeoutExpired:
                return self._fail(f"python -m {module}: no result in {TIMEOUT} s")
            wall = time.perf_counter() - start
            if proc.returncode != 0:
                return self._fail(f"python -m {module} exited with {proc.returncode}: "
                                  f"{proc.stderr.strip()[-2000:]}")
            text = proc.stdout.replace(tmp + os.sep, "").replace(root + os.sep, "")
            out = [self._caption(module, wall),
                   nodes.literal_block(text, text.rstrip() or "(no output)")]
            if "figure" in self.options:
                out.append(self._figure(env, Path(tmp) / self.options["figure"], module))
        return out

    @staticmethod
    def _env(env):
        e = dict(os.environ, MPLBACKEND="Agg")
        root = str(Path(env.srcdir).resolve().parent)   # the source tree being documented
        e["PYTHONPATH"] = os.pathsep.join(p for p in (root, e.get("PYTHONPATH")) if p)
        return e

    def _caption(self, module, wall):
        shown = self.options.get("args", "").replace("{out}/", "").replace("{root}/", "")
        p = nodes.paragraph()
        p += nodes.Text("Output of ")
        command = "skporo" if module == "skporo.cli" else f"python -m {module}"
        p += nodes.literal(text=f"{command} {shown}".rstrip())
        p += nodes.Text(f", run when this page was built ({wall:.0f} s):")
        return p

    def _figure(self, env, path, module):
        if not path.is_file():
            return self._fail(f"python -m {module} wrote no {path.name}")[0]
        name = f"{module.replace('.', '_')}_{path.name}"
        target = Path(env.srcdir) / GENERATED / "figures" / name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(path, target)
        return nodes.image(uri=f"/{GENERATED}/figures/{name}",
                           alt=self.options.get("alt", f"figure written by {module}"))

    def _fail(self, message):
        log.warning(message, location=(self.state.document.settings.env.docname, self.lineno))
        return [nodes.error("", nodes.paragraph(text=message))]


def setup(app):
    app.connect("builder-inited", write_key_reference)
    app.add_directive("run-example", RunExample)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
