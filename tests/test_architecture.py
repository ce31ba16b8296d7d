"""The restructured engine (issue #10): behaviour identical to the code before it, and the
layers usable alone."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np

DATA = Path(__file__).parent / "data"


def test_identity_with_the_code_before_the_restructuring(paper_case):
    """Paper case, n = 8, 10 steps (SuperLU): every dof and the nodal solid velocity equal to
    the reference written by the code before the restructuring, to 1e-12 relative to each
    block's largest value; the same Newton iterations per step."""
    from skporo.solver import Solver, SolverOptions
    from skporo.studies.verification import problem

    ref = np.load(DATA / "identity_paper_n8.npz")
    solver = Solver(problem(paper_case, 8))
    res = solver.run(SolverOptions(dt=1e-3, t_end=1e-2, linear_solver="superlu"))
    assert res.times[-1] == float(ref["t"])
    L = solver.layout
    for name in L.fields:
        sl = L.slice(name)
        scale = np.abs(ref["x"][sl]).max()
        assert np.abs(res.states[-1][sl] - ref["x"][sl]).max() <= 1e-12 * scale, name
    sl = L.slice(L.DISPLACEMENT)
    assert np.abs(res.solid_velocities[-1][sl] - ref["vs"][sl]).max() \
        <= 1e-12 * np.abs(ref["vs"][sl]).max()
    assert res.stats.newton_iterations == ref["newton"].tolist()


def test_no_test_imports_private_names():
    """Tests use the public API: no ``from skporo... import _name``."""
    bad = []
    for f in Path(__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] in (
                    "skporo", "mms"):
                bad += [f"{f.name}: {a.name}" for a in node.names if a.name.startswith("_")]
    assert not bad, bad
