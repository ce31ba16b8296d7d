"""Sphinx configuration of the skporo documentation.

Build: ``sphinx-build -W --keep-going -b html docs docs/_build/html`` (``.ci/docs``).
The pages are the markdown files of this folder (MyST); the API reference comes from the
docstrings (numpy style, ``sphinx.ext.napoleon``); the run-file key reference and the
executed examples come from ``_ext/skporo_docs.py``.
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
# the source tree documented here first (autodoc and the examples import it), then the
# extension
sys.path[:0] = [str(HERE.parent), str(HERE / "_ext")]

import skporo  # noqa: E402

project = "skporo"
author = "the skporo authors"
copyright = "the skporo authors, BSD-3-Clause"
release = getattr(skporo, "__version__", "0.1.0")
version = release

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "skporo_docs",
]

source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store"]
templates_path = ["_templates"]

# -- MyST ------------------------------------------------------------------------------------
myst_enable_extensions = ["dollarmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

# -- API reference ---------------------------------------------------------------------------
autosummary_generate = True
autosummary_imported_members = False
# each object once, where it is defined (a package's ``__all__`` re-exports are not
# documented again under the package)
autodoc_default_options = {"members": True, "show-inheritance": True, "ignore-module-all": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_rtype = False
napoleon_preprocess_types = False
# optional dependencies of the extras, absent from a plain ``.[docs]`` install
autodoc_mock_imports = ["petsc4py", "mpi4py", "distributed", "dask", "gmsh", "pypardiso"]

# Short names in numpy-style types ("(dim, n)", "Kinematics") may match several objects of
# the two packages; Sphinx then links the closest one and would warn (ref.python).
suppress_warnings = ["ref.python"]

# -- HTML ------------------------------------------------------------------------------------
html_theme = "furo"
html_title = f"skporo {release}"
html_static_path = ["_static"]
html_css_files = ["skporo.css"]
html_theme_options = {"navigation_with_keys": True}
