"""Before/after identity data: paper case n = 8, 10 steps (every dof) and error tables n=8,16."""
import json
import sys

import numpy as np

import mms
from skporo.solver import Solver, SolverOptions
from skporo.studies.mms_problem import mms_problem

case = mms.load("cjg-two-squares")
out = sys.argv[1]
pb = mms_problem(case, 8)
s = Solver(pb)
r = s.run(SolverOptions(dt=1e-3, t_end=1e-2))
np.savez_compressed(out, x=r.states[-1], vs=r.solid_velocities[-1], t=r.times[-1], size=s.layout.size)
tabs = {}
for n in (8, 16):
    s = Solver(mms_problem(case, n))
    r = s.run(SolverOptions(dt=1e-3, t_end=1e-2))
    tabs[n] = r.errors(case)
json.dump(tabs, open(sys.argv[2], "w"), indent=1, default=float)
