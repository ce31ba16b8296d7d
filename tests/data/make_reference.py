import json, warnings, mms, numpy as np
warnings.simplefilter("ignore")
from pathlib import Path
from skporo.study import run_study
out = {"about": "Reference error magnitudes of tests/test_convergence.py (levels 8, 16, 32; BDF2, dt = 1e-3 s, t = 0.01 s from the exact history; diagonals sw-ne; error norms on order-10/12 rules; multiplier free at interface ends). Produced by `python tests/data/make_reference.py` at the commit that introduced it; the tests compare within 5 %.", "cases": {}}
for name, case in (("cjg-two-squares", mms.load("cjg-two-squares")), ("cjg-two-squares-viscous", mms.load("cjg-two-squares-viscous")), ("single_square", mms.load(Path("tests/data/single_square.toml")))):
    res = run_study(case, (8, 16, 32), dt=1e-3, t_end=0.01, progress=False)
    out["cases"][name] = {str(lv.n): lv.errors for lv in res.levels}
    print(name, {n: e["u_s"] for n, e in out["cases"][name].items()}, flush=True)
Path("tests/data/reference_errors.json").write_text(json.dumps(out, indent=1) + "\n")
