"""Speed of the paper's manufactured-solution study, level by level (issue #11).

For each level (divisions per L) one child process solves the paper case (P2/P2/P1/P1,
BDF2, dt = 1e-3 s, 100 steps by default) and reports its wall time, the split (residual
assembly, Jacobian assembly, factorizations, linear solves), Newton linear solves per
step, factorizations, peak RSS and the errors. ``--baseline TREE`` runs the same levels
with the code of another checkout (e.g. a git worktree of an older commit) right after
each level, in the same session, and prints the speed-up; timings of the two are only
comparable on an otherwise idle machine.

    python benchmarks/bench_levels.py --levels 16 32 64 --json out/levels.json
    python benchmarks/bench_levels.py --levels 64 --baseline ../baseline
    python benchmarks/bench_levels.py --quick
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r'''
import json, resource, sys, time
t_start = time.perf_counter()
import os
import mms
if os.path.isdir("skporo/studies"):
    from skporo.studies.verification import problem
else:                                    # a tree before the restructuring
    from skporo.mms_problem import mms_problem as problem
import skporo
assert skporo.__file__.startswith(os.getcwd()), skporo.__file__
from skporo.solver import Solver, SolverOptions
n, dt, t_end, solver_name, case_name = int(sys.argv[1]), float(sys.argv[2]), \
    float(sys.argv[3]), sys.argv[4], sys.argv[5]
case = mms.load(case_name)
t0 = time.perf_counter()
s = Solver(problem(case, n))
t1 = time.perf_counter()
r = s.run(SolverOptions(dt=dt, t_end=t_end, linear_solver=solver_name))
t2 = time.perf_counter()
st = r.stats
err = r.errors(case)
lin = getattr(getattr(s, "nonlinear", None), "linear", None)
lin = {k: getattr(lin, k, None) for k in ("name", "refinements", "inexact_solves",
                                           "gmres_solves", "fallbacks")}
out = {"n": n, "dofs": int(s.layout.size), "setup_s": t1 - t0, "run_s": t2 - t1,
       "wall_s": time.perf_counter() - t_start,
       "assembly_s": st.assembly_s, "jacobian_s": getattr(st, "jacobian_s", None),
       "factor_s": st.factor_s, "solve_s": st.solve_s,
       "factorizations": st.factorizations,
       "residuals": getattr(st, "residuals", None), "jacobians": getattr(st, "jacobians", None),
       "solves": int(sum(st.newton_iterations)),
       "solves_per_step": sum(st.newton_iterations) / max(len(st.newton_iterations), 1),
       "newton_iterations": list(map(int, st.newton_iterations)),
       "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
       "linear_solver": lin, "errors": err}
print("RESULT " + json.dumps(out))
'''


def run_level(tree: Path, n, args):
    env = dict(os.environ, PYTHONPATH=str(tree))
    p = subprocess.run([sys.executable, "-c", CHILD, str(n), str(args.dt), str(args.t_end),
                        args.solver, args.case], cwd=tree, env=env, capture_output=True,
                       text=True)
    for line in p.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    raise RuntimeError(f"level {n} in {tree} failed:\n{p.stderr[-2000:]}")


def row(r):
    res_s = r["assembly_s"] - (r["jacobian_s"] or 0.0)
    jac = "-" if r["jacobian_s"] is None else f"{r['jacobian_s']:.1f}"
    return (f"{r['n']:>4} {r['dofs']:>8} {r['wall_s']:>8.1f} {res_s:>8.1f} {jac:>7} "
            f"{r['factor_s']:>7.1f} {r['solve_s']:>7.1f} {r['solves_per_step']:>6.2f} "
            f"{r['factorizations']:>5} {r['peak_rss_mb']:>8.0f}  "
            f"u_s L2 {r['errors']['u_s']['L2']:.4e}")


HEADER = (f"{'n':>4} {'dofs':>8} {'wall s':>8} {'resid s':>8} {'jac s':>7} {'fact s':>7} "
          f"{'solve s':>7} {'sol/st':>6} {'facts':>5} {'RSS MB':>8}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--levels", type=int, nargs="+", default=[8, 16, 32, 64, 128])
    ap.add_argument("--dt", type=float, default=1e-3)
    ap.add_argument("--t-end", type=float, default=0.1)
    ap.add_argument("--case", default="cjg-two-squares")
    ap.add_argument("--solver", default="auto",
                    choices=["auto", "pardiso", "pardiso-mixed", "superlu"])
    ap.add_argument("--baseline", type=Path, help="another checkout to time beside this one")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--quick", action="store_true", help="levels 4 and 8, 5 steps")
    args = ap.parse_args(argv)
    if args.quick:
        args.levels, args.t_end = [4, 8], 5 * args.dt
        args.json = args.json or ROOT / "out" / "quick" / "levels.json"
    args.json = args.json or ROOT / "benchmarks" / "results" / "levels.json"
    out = {"case": args.case, "dt": args.dt, "t_end": args.t_end, "solver": args.solver,
           "machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                       "load_before": os.getloadavg()},
           "quick": args.quick, "levels": [], "baseline": [] if args.baseline else None,
           "started": time.strftime("%Y-%m-%d %H:%M:%S")}
    print(HEADER)
    for n in args.levels:
        r = run_level(ROOT, n, args)
        out["levels"].append(r)
        print(row(r), flush=True)
        if args.baseline:
            b = run_level(args.baseline.resolve(), n, args)
            out["baseline"].append(b)
            print(row(b) + "  (baseline)", flush=True)
            print(f"     speed-up {b['wall_s'] / r['wall_s']:.2f}x, u_s L2 "
                  f"{r['errors']['u_s']['L2']:.3e} vs {b['errors']['u_s']['L2']:.3e}", flush=True)
        args.json.parent.mkdir(parents=True, exist_ok=True)
        tmp = args.json.with_suffix(".tmp")
        tmp.write_text(json.dumps(out, indent=1))
        os.replace(tmp, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
