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

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from typing import Any

    # the names of _LAZY, for type checkers
    from .case import CaseError as CaseError
    from .case import builtin_cases as builtin_cases
    from .evaluate import Case as Case
    from .evaluate import load as load
    from .evaluate import loads as loads

__all__ = ["Case", "CaseError", "cases", "load", "loads"]

#: The package's names and the module of each, imported at first use (PEP 562), so that
#: the light modules (:mod:`mms.atomic`, :mod:`mms.parameters`, :mod:`mms.pipes`) are
#: importable without sympy.
_LAZY = {"Case": "evaluate", "load": "evaluate", "loads": "evaluate",
         "CaseError": "case", "builtin_cases": "case"}


def __getattr__(name: str) -> Any:
    """``mms.load``, ``mms.CaseError``, ... and the submodules (``mms.evaluate``), imported
    at first use."""
    if name in _LAZY:
        value = getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
        globals()[name] = value
        return value
    if not name.startswith("__"):
        try:
            return importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"{__name__}.{name}":
                raise
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


def cases() -> list[str]:
    """Names of the built-in cases."""
    from .case import builtin_cases

    return builtin_cases()
