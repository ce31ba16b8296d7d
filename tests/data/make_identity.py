"""Regression references of the engine: the paper case at n = 8, every dof.

``identity_paper_n8.npz`` was written by the code before the restructuring of issue #10
(commit 739dbe8); ``engine_paper_n8.npz`` by the code after the Newton changes of issue
#11 (predictor and increment-based convergence test), rewritten after the Jacobian was
assembled chunk by chunk with ``np.add.at`` (issue #11, memory): the summation order of
the Jacobian's entries changed (37 entries of the n = 8 matrix by 1 ulp), which moved the
final iterates by 1.3e-12 at most (relative, block ``v:B``) against the previous file;
the same Newton iterations per step.

The paper case (``cjg-two-squares``) at n = 8, 10 steps of dt = 1e-3 s with SuperLU (a
deterministic linear solver: threaded Pardiso differs from run to run in the last bits);
every dof and the nodal solid velocity after the last step. Run from the repository root
with the tree to record on ``sys.path``:

    python tests/data/make_identity.py tests/data/engine_paper_n8.npz
"""

import sys

import numpy as np

import mms

try:
    from skporo.mms_problem import mms_problem
except ImportError:   # the restructured tree
    from skporo.studies.verification import problem as mms_problem
from skporo.solver import Solver, SolverOptions

case = mms.load("cjg-two-squares")
solver = Solver(mms_problem(case, 8))
res = solver.run(SolverOptions(dt=1e-3, t_end=1e-2, linear_solver="superlu"))
np.savez_compressed(sys.argv[1], x=res.states[-1], vs=res.solid_velocities[-1],
                    t=res.times[-1], newton=np.array(res.stats.newton_iterations))
