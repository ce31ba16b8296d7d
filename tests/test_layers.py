"""The import layers (issue #24): no import circles in ``skporo`` and ``mms``, and the
lower floors never import the upper ones.

The graph is read from the source with :mod:`ast`: every ``import`` and ``from ...
import`` statement, those inside functions (the deferred imports) and under
``if TYPE_CHECKING:`` included; an edge goes to the module imported (``from pkg import
sub``: to ``pkg.sub`` when that is a module, else to ``pkg``, i.e. its ``__init__``).
The implicit import of a module's parent packages is not an edge. A dependency through an
object passed at run time (``Result(solver)`` keeps the solver it is given) is not an
import and not seen here.
"""

from __future__ import annotations

import ast
import functools
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
PACKAGES = ("skporo", "mms")

#: The lower floors and what they must never import.
LOWER = ("skporo.post", "skporo.model", "skporo.fem")
UPPER = ("skporo.solver", "skporo.studies", "skporo.cli", "skporo.runfile")


def modules(root: Path, packages) -> dict:
    """Dotted module name -> ``(file, is_package)`` of every ``.py`` file of ``packages``
    under ``root``."""
    out = {}
    for pkg in packages:
        for f in sorted((root / pkg).rglob("*.py")):
            parts = list(f.relative_to(root).with_suffix("").parts)
            is_package = parts[-1] == "__init__"
            out[".".join(parts[:-1] if is_package else parts)] = (f, is_package)
    return out


def _targets(name: str, is_package: bool, node) -> list:
    """The dotted names an import statement of module ``name`` may refer to."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    base = name.split(".") if is_package else name.split(".")[:-1]
    if node.level:
        base = base[:len(base) - node.level + 1]
        mod = ".".join(base + ([node.module] if node.module else []))
    else:
        mod = node.module
    return [f"{mod}.{a.name}" for a in node.names] + [mod]


def _imports(tree):
    """The import statements of a module, at any depth of its statements (functions,
    classes, ``if``, ``try``, ``with``, ...; expressions cannot hold one)."""
    todo = list(tree.body)
    while todo:
        node = todo.pop()
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
            continue
        for value in vars(node).values():
            if isinstance(value, list):
                todo.extend(v for v in value
                            if isinstance(v, (ast.stmt, ast.excepthandler, ast.match_case)))


def import_graph(root: Path, packages) -> dict:
    """Module -> set of the modules of ``packages`` it imports (see the module text)."""
    mods = modules(root, packages)
    graph = {}
    for name, (f, is_package) in mods.items():
        deps = set()
        for node in _imports(ast.parse(f.read_text(), str(f))):
            targets = _targets(name, is_package, node)
            if isinstance(node, ast.ImportFrom):        # submodules, else the package
                subs = [t for t in targets[:-1] if t in mods]
                targets = subs + ([targets[-1]] if len(subs) < len(targets) - 1 else [])
            for t in targets:
                while t not in mods and "." in t:     # a name inside a module
                    t = t.rsplit(".", 1)[0]
                if t in mods and t != name:
                    deps.add(t)
        graph[name] = deps
    return graph


@functools.cache
def project_graph() -> dict:
    """:func:`import_graph` of ``skporo`` and ``mms`` (read once)."""
    return import_graph(ROOT, PACKAGES)


def circles(graph: dict) -> list:
    """The import circles of ``graph``: its strongly connected components of more than
    one module (Tarjan), each sorted."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(out)


def _within(name: str, prefixes) -> bool:
    return any(name == p or name.startswith(p + ".") for p in prefixes)


def test_no_import_circles():
    """Among others ``solver/checkpoint.py`` <-> ``solver/runner.py`` (the loader
    imported ``LevelSystem``) and ``mms/cache.py`` <-> ``mms/evaluate.py``
    (``module_name``) were circles."""
    assert circles(project_graph()) == []


@pytest.mark.parametrize("lower", LOWER)
def test_lower_floors_do_not_import_upward(lower):
    graph = project_graph()
    bad = {m: sorted(d for d in deps if _within(d, UPPER))
           for m, deps in graph.items() if _within(m, (lower,))}
    assert not any(bad.values()), {m: d for m, d in bad.items() if d}


def test_mms_imports_nothing_of_skporo():
    """``mms`` is usable without ``skporo``."""
    graph = project_graph()
    bad = {m: sorted(d for d in deps if _within(d, ("skporo",)))
           for m, deps in graph.items() if _within(m, ("mms",))}
    assert not any(bad.values()), {m: d for m, d in bad.items() if d}


def test_the_graph_sees_deferred_relative_and_package_imports(tmp_path):
    """The checker itself, on a package written here: a circle closed by an import inside
    a function, one through a package's ``__init__`` (``from .. import sub``), one under
    ``TYPE_CHECKING``; a name imported from a module is an edge to that module."""
    files = {
        "p/__init__.py": "from .a import A\n",
        "p/a.py": "from . import b\nA = 1\n",
        "p/b.py": "def f():\n    from .a import A\n    return A\n",
        "p/sub/__init__.py": "",
        "p/sub/c.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                      "    from .d import D\n",
        "p/sub/d.py": "from .. import sub\nD = 2\n",
        "p/sub/e.py": "import p.sub.c\n",
        "p/free.py": "from .sub.d import D\nfrom .a import A\n",
    }
    for rel, text in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    graph = import_graph(tmp_path, ("p",))
    assert graph["p.b"] == {"p.a"} and graph["p.a"] == {"p.b"}
    assert graph["p.free"] == {"p.sub.d", "p.a"}
    assert graph["p.sub.d"] == {"p.sub"} and graph["p.sub.e"] == {"p.sub.c"}
    assert circles(graph) == [["p.a", "p.b"]]
    (tmp_path / "p/sub/__init__.py").write_text("try:\n    from .c import *\nexcept "
                                                "ImportError:\n    pass\n")
    assert circles(import_graph(tmp_path, ("p",))) == [["p.a", "p.b"],
                                                       ["p.sub", "p.sub.c", "p.sub.d"]]
