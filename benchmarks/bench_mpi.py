"""The petsc backend at 1 and 2 MPI ranks against the serial solver (issue #13).

For each level, the paper case (P2/P2/P1/P1, BDF2, dt = 1e-3 s; 20 steps by default, so
per-step costs) is solved by the serial backend (Pardiso) and by
``mpirun -n R`` with the petsc backend (MUMPS) for each R, each in its own process.
Per run: setup, wall time, the split (assembly = residuals + Jacobians, factorizations,
solves) as seen by rank 0, the per-rank assembly time and peak RSS, Newton solves per
step and the u_s L2 error (the same for all). Printed as a table and written as JSON.
Needs mpirun, mpi4py and petsc4py (the second environment of ``.ci/mpi-env``).

    python benchmarks/bench_mpi.py --levels 64 128 --ranks 1 2 --json out/mpi.json
    python benchmarks/bench_mpi.py --quick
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
import warnings
warnings.simplefilter("ignore")
import mms
from skporo.solver import Solver, SolverOptions
from skporo.studies.verification import problem
n, dt, t_end, backend = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
case = mms.load("cjg-two-squares")
t0 = time.perf_counter()
s = Solver(problem(case, n), backend=backend)
t1 = time.perf_counter()
r = s.run(SolverOptions(dt=dt, t_end=t_end, backend=backend))
t2 = time.perf_counter()
st = r.stats
mine = {"assembly_s": st.assembly_s, "jacobian_s": st.jacobian_s,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "setup_s": t1 - t0}
ranks = [mine]
if s.dist is not None:
    ranks = s.dist.comm.gather(mine, root=0)
    if s.dist.rank != 0:
        sys.exit(0)
err = r.errors(case)
print("RESULT " + json.dumps({
    "n": n, "backend": backend, "ranks": len(ranks), "dofs": int(s.layout.size),
    "setup_s": t1 - t0, "run_s": t2 - t1, "wall_s": time.perf_counter() - t_start,
    "assembly_s": st.assembly_s, "jacobian_s": st.jacobian_s, "factor_s": st.factor_s,
    "solve_s": st.solve_s, "factorizations": st.factorizations,
    "solves_per_step": sum(st.newton_iterations) / max(len(st.newton_iterations), 1),
    "per_rank": ranks, "u_s_L2": err["u_s"]["L2"]}))
'''


def run(n, backend, ranks, args):
    cmd = [sys.executable, "-c", CHILD, str(n), str(args.dt), str(args.t_end), backend]
    env = dict(os.environ)
    if backend == "petsc":
        env.update(OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
        cmd = ["mpirun", "--oversubscribe", "-n", str(ranks)] + cmd
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT)
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(cmd[:6])} ... failed:\n{p.stderr[-3000:]}")
    line = next(ln for ln in p.stdout.splitlines() if ln.startswith("RESULT "))
    out = json.loads(line[len("RESULT "):])
    out["process_s"] = time.perf_counter() - t0
    return out


def row(r):
    rss = "/".join(f"{q['peak_rss_mb']:.0f}" for q in r["per_rank"])
    asm = "/".join(f"{q['assembly_s']:.1f}" for q in r["per_rank"])
    return (f"{r['n']:>4} {r['dofs']:>8} {r['backend']:>7} {r['ranks']:>5} "
            f"{r['setup_s']:>7.1f} {r['run_s']:>7.1f} {asm:>13} {r['factor_s']:>7.1f} "
            f"{r['solve_s']:>7.1f} {r['solves_per_step']:>6.2f} {rss:>13} "
            f"{r['u_s_L2']:.5e}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--levels", type=int, nargs="+", default=[32, 64])
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--dt", type=float, default=1e-3)
    ap.add_argument("--t-end", type=float, default=0.02)
    ap.add_argument("--no-serial", action="store_true", help="skip the serial backend")
    ap.add_argument("--quick", action="store_true", help="n = 8, 5 steps")
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    if args.quick:
        args.levels, args.t_end = [8], 5 * args.dt
    print(f"{'n':>4} {'dofs':>8} {'backend':>7} {'ranks':>5} {'setup':>7} {'run':>7} "
          f"{'assembly/rank':>13} {'factor':>7} {'solve':>7} {'s/step':>6} "
          f"{'RSS/rank MB':>13} u_s L2")
    results = []
    for n in args.levels:
        todo = ([] if args.no_serial else [("serial", 1)]) + [("petsc", r) for r in args.ranks]
        for backend, ranks in todo:
            results.append(run(n, backend, ranks, args))
            print(row(results[-1]), flush=True)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps({
            "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
            "dt": args.dt, "t_end": args.t_end, "results": results}, indent=2) + "\n")
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
