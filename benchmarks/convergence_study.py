"""The paper's manufactured-solution study at full size (`subsec: Verification`).

    python benchmarks/convergence_study.py --levels 8 16 32 64 128 --dt 1e-3 \
        --json benchmarks/results/mms_paper.json --plot benchmarks/results/mms_paper.png

    python benchmarks/convergence_study.py --case cjg-circular-arc --geometry-order 1 ...

    python benchmarks/convergence_study.py --quick [--json PATH] [--plot PATH]   # seconds

Prints the error/rate table and the timing split (assembly / factorization / solve),
Newton iterations per step and peak memory per level; writes JSON after every level
(``"complete": false`` until the end) and a PNG.

``--quick``: levels 4 8 and 2 steps (t = 2e-3 s) unless ``--levels`` / ``--t-end`` are
given; default JSON ``out/quick/mms_paper.json`` (git-ignored, so the committed results
stay).
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import mms
from skporo.io import write_json
from skporo.studies import verification

QUICK_DIR = Path(__file__).parents[1] / "out" / "quick"


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--case", default="cjg-two-squares")
    p.add_argument("--levels", type=int, nargs="+", default=None,
                   help="divisions per L (default 8 16 32 64; --quick: 4 8)")
    p.add_argument("--dt", type=float, default=1e-3)
    p.add_argument("--t-end", type=float, default=None,
                   help="final time [s] (default 0.1; --quick: 2e-3)")
    p.add_argument("--solver", default="auto")
    p.add_argument("--json", default=None, help="default benchmarks/results/mms_paper.json "
                   "(--quick: out/quick/mms_paper.json)")
    p.add_argument("--plot", default=None)
    p.add_argument("--diagonal", default="sw-ne", choices=("sw-ne", "nw-se"))
    p.add_argument("--geometry-order", type=int, default=2, choices=(1, 2),
                   help="curved interfaces: isoparametric (2) or straight-sided (1) triangles")
    p.add_argument("--quick", action="store_true",
                   help="a tiny run in seconds: levels 4 8, two steps")
    a = p.parse_args(argv)
    if a.levels is None:
        a.levels = [4, 8] if a.quick else [8, 16, 32, 64]
    if a.t_end is None:
        a.t_end = 2e-3 if a.quick else 0.1
    if a.json is None:
        a.json = str(QUICK_DIR / "mms_paper.json") if a.quick else \
            "benchmarks/results/mms_paper.json"
    t0 = time.perf_counter()

    def save(res, complete=False):
        out = res.to_json()
        out["complete"] = complete
        out["machine"] = {"python": platform.python_version(), "cpu": platform.processor(),
                          "total_wall_s": time.perf_counter() - t0, "solver": a.solver}
        if a.quick:
            out["quick"] = True
        write_json(a.json, out)

    res = verification.run(mms.load(a.case), levels=a.levels, dt=a.dt, t_end=a.t_end,
                           linear_solver=a.solver, progress=False, diagonal=a.diagonal,
                           on_level=save, geometry_order=a.geometry_order)
    print(verification.format_table(res))
    for lv in res.levels:
        print(f"n={lv.n:4d} dofs={lv.dofs:8d} wall={lv.wall_s:7.1f} s asm={lv.assembly_s:6.1f} "
              f"fact={lv.factor_s:6.1f} ({lv.factorizations}x) solve={lv.solve_s:6.1f} "
              f"newton/step={sum(lv.newton_iterations) / len(lv.newton_iterations):.2f} "
              f"peak_rss={lv.peak_rss_mb:.0f} MB")
    save(res, complete=True)
    if a.plot:
        verification.plot(res, a.plot)
    print(f"wrote {a.json}")


if __name__ == "__main__":
    main()
