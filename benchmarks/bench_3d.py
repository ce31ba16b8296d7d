"""The 3D manufactured-solution study (issue #15): ``cjg-two-cubes`` on tetrahedra.

Per level (divisions per L), in its own process: dofs, setup and run time, the split
(assembly, factorizations, solves), peak RSS and the relative errors at ``t_end``, with
the observed rates between levels. Printed as a table and written as JSON.

    python benchmarks/bench_3d.py --levels 2 4 8 --t-end 0.02 --json out/3d.json
    python benchmarks/bench_3d.py --quick
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

CHILD = r'''
import json, resource, sys, time, warnings
warnings.simplefilter("ignore")
import mms
from skporo.solver import Solver, SolverOptions
from skporo.studies.mms_problem import mms_problem
n, dt, t_end, case_name = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
case = mms.load(case_name)
t0 = time.perf_counter()
s = Solver(mms_problem(case, n))
t1 = time.perf_counter()
r = s.run(SolverOptions(dt=dt, t_end=t_end))
t2 = time.perf_counter()
err = r.errors(case)
st = r.stats
print("RESULT " + json.dumps({
    "n": n, "dofs": int(s.layout.size), "elements": int(s.problem.mesh.nelements),
    "setup_s": t1 - t0, "run_s": t2 - t1, "errors_s": time.perf_counter() - t2,
    "assembly_s": st.assembly_s, "jacobian_s": st.jacobian_s, "factor_s": st.factor_s,
    "solve_s": st.solve_s, "factorizations": st.factorizations,
    "solves_per_step": sum(st.newton_iterations) / max(len(st.newton_iterations), 1),
    "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    "errors": err}))
'''


def run(n, args):
    p = subprocess.run([sys.executable, "-c", CHILD, str(n), str(args.dt), str(args.t_end),
                        args.case], capture_output=True, text=True, cwd=ROOT)
    if p.returncode != 0:
        raise SystemExit(f"level {n} failed:\n{p.stderr[-3000:]}")
    line = next(ln for ln in p.stdout.splitlines() if ln.startswith("RESULT "))
    return json.loads(line[len("RESULT "):])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--levels", type=int, nargs="+", default=[2, 4, 8])
    ap.add_argument("--case", default="cjg-two-cubes")
    ap.add_argument("--dt", type=float, default=1e-3)
    ap.add_argument("--t-end", type=float, default=0.02)
    ap.add_argument("--quick", action="store_true", help="n = 2, 4; 2 steps")
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    if args.quick:
        args.levels, args.t_end = [2, 4], 2 * args.dt
    print(f"{'n':>3} {'dofs':>8} {'setup':>6} {'run':>7} {'Jac':>6} {'factor':>7} "
          f"{'solve':>6} {'RSS MB':>7}  u_s L2 (rate)   u_s H1 (rate)   p_A L2 (rate)"
          "   p_A H1 (rate)   iota L2 (rate)")
    out = []
    keys = [("u_s", "L2"), ("u_s", "H1"), ("p_A", "L2"), ("p_A", "H1"), ("iota_S", "L2")]
    for n in args.levels:
        r = run(n, args)
        if out:
            prev = out[-1]
            r["rates"] = {f"{f} {q}": float(np.log(prev["errors"][f][q] / r["errors"][f][q])
                                            / np.log(n / prev["n"])) for f, q in keys}
        out.append(r)
        rates = r.get("rates", {})
        cells = "".join(f"  {r['errors'][f][q]:.3e} ({rates.get(f'{f} {q}', float('nan')):.2f})"
                        for f, q in keys)
        print(f"{n:>3} {r['dofs']:>8} {r['setup_s']:>6.1f} {r['run_s']:>7.1f} "
              f"{r['jacobian_s']:>6.1f} {r['factor_s']:>7.1f} {r['solve_s']:>6.1f} "
              f"{r['peak_rss_mb']:>7.0f}{cells}", flush=True)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps({
            "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
            "case": args.case, "dt": args.dt, "t_end": args.t_end, "levels": out},
            indent=2) + "\n")
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
