"""The floors of skporo (issue #24): ``skporo.fem``, ``skporo.model`` and ``skporo.post``
never import upward (``skporo.solver``, ``skporo.studies``, ``skporo.runfile``,
``skporo.cli``, ``skporo.examples``), and the post layer takes what it reads (a
:class:`~skporo.post.space.FieldSpace`, states, times), not a solver object.

Checked on the source with :mod:`ast`: every ``import`` and ``from ... import`` anywhere in
a module (inside functions too), relative ones resolved, and ``importlib.import_module``
/ ``__import__`` calls with a literal name."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "skporo"
LOW = ("fem", "model", "post")
UPWARD = ("skporo.solver", "skporo.studies", "skporo.runfile", "skporo.cli",
          "skporo.examples")


def _module(path: Path) -> str:
    rel = path.relative_to(ROOT.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imported_names(source: str, module: str, package: bool = False) -> list[tuple[int, str]]:
    """``(line, absolute module name)`` of every import in ``source``, the text of module
    ``module`` (a package's ``__init__`` if ``package``): ``from X import y`` gives ``X``
    and ``X.y`` (``y`` may be a submodule)."""
    tree = ast.parse(source)
    parent = module.split(".") if package else module.split(".")[:-1]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = parent[:len(parent) - node.level + 1] if node.level else []
            mod = ".".join(base + ([node.module] if node.module else []))
            out.append((node.lineno, mod))
            out += [(node.lineno, f"{mod}.{a.name}") for a in node.names]
        elif isinstance(node, ast.Call) and node.args \
                and isinstance(node.args[0], ast.Constant) \
                and isinstance(node.args[0].value, str):
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", None)
            if name in ("import_module", "__import__"):
                out.append((node.lineno, node.args[0].value))
    return out


def file_imports(path: Path) -> list[tuple[int, str]]:
    """:func:`imported_names` of a file of the package."""
    return imported_names(path.read_text(), _module(path), path.name == "__init__.py")


def _files(layer):
    return sorted((ROOT / layer).rglob("*.py"))


def _upward(name: str) -> bool:
    return any(name == u or name.startswith(u + ".") for u in UPWARD)


@pytest.mark.parametrize("layer", LOW)
def test_low_floors_never_import_upward(layer):
    """No module of ``skporo.<layer>`` imports a higher floor, at any depth."""
    files = _files(layer)
    assert files, layer
    bad = [f"{p.relative_to(ROOT.parent)}:{line}: {name}" for p in files
           for line, name in file_imports(p) if _upward(name)]
    assert not bad, "upward imports:\n" + "\n".join(bad)


def test_the_checker_sees_function_level_and_relative_imports():
    """The checker itself: relative imports (at module level and inside functions) and an
    ``import_module`` call are found and resolved, so the test above can fail."""
    assert (15, "skporo.post.probe.evaluate") in imported_names(
        "\n" * 14 + "from .probe import evaluate\n", "skporo.post.results")
    src = ("def f():\n    from ..solver import Solver\n"
           "    import importlib\n    importlib.import_module('skporo.cli')\n"
           "    from . import series\n")
    found = {n for _, n in imported_names(src, "skporo.post.fake")}
    assert {"skporo.solver", "skporo.solver.Solver", "skporo.cli",
            "skporo.post.series"} <= found
    assert "skporo.fem.x" in {n for _, n in imported_names("from .x import y\n",
                                                           "skporo.fem", package=True)}
    assert {n for n in found if _upward(n)} == {"skporo.solver", "skporo.solver.Solver",
                                                "skporo.cli"}


def test_post_takes_a_space_not_a_solver():
    """No function of ``skporo.post`` takes a parameter named ``solver`` and no code there
    reads an attribute ``.solver``: results, probes, series, energy and output read a
    :class:`~skporo.post.space.FieldSpace` (``Result.solver`` remains only as the former
    name of ``Result.space``, a property)."""
    bad = []
    for p in _files("post"):
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                a = node.args
                params = [x.arg for x in a.posonlyargs + a.args + a.kwonlyargs]
                if "solver" in params:
                    bad.append(f"{p.name}:{node.lineno}: parameter 'solver'")
            elif isinstance(node, ast.Attribute) and node.attr == "solver":
                bad.append(f"{p.name}:{node.lineno}: reads .solver")
    assert not bad, "\n".join(bad)
