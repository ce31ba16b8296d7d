"""mms: manufactured solutions for the poroelastic interface model, derived in sympy.

>>> import mms
>>> mms.cases()                      # built-in case names
>>> case = mms.load("cjg-two-squares")   # or a path to your own TOML file
>>> case.source("mixture_momentum", X, Y, t, "A")   # (2, n), per unit current volume
>>> case.exact("p", X, Y, t, "B")
>>> case.sources(X, Y, t, "A")       # all sources of A in one pass: {key: array}
>>> mms.loads(toml_text)             # a case from TOML text, generated in memory
>>> cube = mms.load("cjg-two-cubes")     # a 3D case: cube.dim == 3
>>> cube.source("mixture_momentum", X, Y, Z, t, "A")   # (3, n): coordinates, t, where

A case derived from a TOML file or text is cached (:mod:`mms.cache`, in
``~/.cache/skporo/mms`` or ``$SKPORO_CACHE_DIR/mms``) and the next load of the same
text takes the cached module (``case.from_cache``); ``mms.load(path, no_cache=True)`` or
``SKPORO_NO_CACHE=1`` derives it again.
"""

from __future__ import annotations

from .case import CaseError, builtin_cases
from .evaluate import Case, load, loads

__all__ = ["Case", "CaseError", "cases", "load", "loads"]


def cases() -> list[str]:
    """Names of the built-in cases."""
    return builtin_cases()
