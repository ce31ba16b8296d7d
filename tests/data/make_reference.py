"""Regenerate ``tests/data/reference_errors.json``: the error magnitudes that
``tests/test_convergence.py`` compares within 5 % (run from the repository root after a
change that is meant to alter the errors, and say so in the commit)."""

import json
import warnings
from pathlib import Path

import mms
from skporo.studies.verification import run_study

ABOUT = ("Reference error magnitudes of tests/test_convergence.py (levels 8, 16, 32; BDF2, "
         "dt = 1e-3 s, t = 0.01 s from the exact history; diagonals sw-ne; error norms on "
         "order-10/12 rules; multiplier free at interface ends). Produced by "
         "`python tests/data/make_reference.py`; the tests compare within 5 %.")


def main():
    warnings.simplefilter("ignore")
    cases = {"cjg-two-squares": mms.load("cjg-two-squares"),
             "cjg-two-squares-viscous": mms.load("cjg-two-squares-viscous"),
             "single_square": mms.load(Path("tests/data/single_square.toml"))}
    out = {"about": ABOUT, "cases": {}}
    for name, case in cases.items():
        res = run_study(case, (8, 16, 32), dt=1e-3, t_end=0.01, progress=False)
        out["cases"][name] = {str(lv.n): lv.errors for lv in res.levels}
        print(name, {n: e["u_s"] for n, e in out["cases"][name].items()}, flush=True)
    Path("tests/data/reference_errors.json").write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
