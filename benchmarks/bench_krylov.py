"""The iterative solver against the direct one on the paper's case (issue #23, item 1).

Per level (divisions per L) and solver, in its own process: the paper case (BDF2,
dt = 1e-3 s) for a few steps, once through ``linear_solver="krylov"`` with Newton's
forcing ``linear_rtol`` (default 1e-6: every linear solve to a relative residual of
1e-6) and once through the direct solver (Pardiso if installed, else SuperLU). Reported:
FGMRES iterations of every linear solve, wall time per preconditioner build and per
solve against the direct solver's per factorization and per solve (wall and CPU time:
on a shared machine the wall times carry the other processes' load, recorded as
``load_average``), Newton iterations, peak RSS, and the largest difference between the
two final states (relative per block; Newton's tolerance). Printed as a table and
written as JSON.

    python benchmarks/bench_krylov.py --levels 8 16 32 64
    python benchmarks/bench_krylov.py --quick
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

CHILD = r'''
import json, resource, sys, time, warnings
warnings.simplefilter("ignore")
import numpy as np
import mms
from skporo.solver import Solver, SolverOptions
from skporo.studies.verification import problem
n, dt, steps, name, rtol, case_name, out = (int(sys.argv[1]), float(sys.argv[2]),
    int(sys.argv[3]), sys.argv[4], float(sys.argv[5]), sys.argv[6], sys.argv[7])
import skporo.fem.krylov as KR, skporo.fem.linsolve as LS
cpu = {"factor": 0.0, "solve": 0.0}
def timed(cls, meth):
    orig = cls.__dict__[meth]
    def wrapper(self, *a, **k):
        t = time.process_time()
        try:
            return orig(self, *a, **k)
        finally:
            cpu[meth] += time.process_time() - t
    setattr(cls, meth, wrapper)
for cls in (LS.SuperLU, LS.Pardiso, LS.MixedPardiso, KR.Krylov):
    for meth in ("factor", "solve"):
        if meth in cls.__dict__:
            timed(cls, meth)
case = mms.load(case_name)
t0 = time.perf_counter()
s = Solver(problem(case, n))
t1 = time.perf_counter()
c1 = time.process_time()
# the direct double-precision solvers are exact: linear_rtol is theirs to refuse
forcing = None if name in ("superlu", "pardiso") else rtol
r = s.run(SolverOptions(dt=dt, t_end=steps * dt, linear_solver=name, linear_rtol=forcing))
t2 = time.perf_counter()
c2 = time.process_time()
st, lin = r.stats, s.nonlinear.linear
np.save(out, r.states[-1])
print("RESULT " + json.dumps({
    "n": n, "solver": lin.name, "dofs": int(s.layout.size), "setup_s": t1 - t0,
    "run_s": t2 - t1, "run_cpu_s": c2 - c1, "factor_cpu_s": cpu["factor"],
    "solve_cpu_s": cpu["solve"], "newton": list(map(int, st.newton_iterations)),
    "factorizations": st.factorizations, "factor_s": st.factor_s, "solve_s": st.solve_s,
    "solves": int(sum(st.newton_iterations)), "assembly_s": st.assembly_s,
    "iterations": list(map(int, getattr(lin, "history", []))),
    "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    "blocks": {nm: [sl.start, sl.stop] for nm, sl in
               ((nm, s.layout.slice(nm)) for nm in s.layout.fields)}}))
'''


def child(n, dt, steps, name, rtol, case, out, blas_threads):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    if blas_threads:
        env["OPENBLAS_NUM_THREADS"] = str(blas_threads)
    proc = subprocess.run([sys.executable, "-c", CHILD, str(n), str(dt), str(steps), name,
                           str(rtol), case, str(out)], cwd=ROOT, capture_output=True,
                          text=True, env=env)
    if proc.returncode != 0:
        raise RuntimeError(f"n = {n}, {name}: {proc.stderr[-2000:]}")
    for line in proc.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    raise RuntimeError(f"n = {n}, {name}: no result")


def level(n, args, direct, tmp):
    k = child(n, args.dt, args.steps, "krylov", args.rtol, args.case, tmp / "k.npy",
              args.blas_threads)
    d = child(n, args.dt, args.steps, direct, args.rtol, args.case, tmp / "d.npy",
              args.blas_threads)
    xk, xd = np.load(tmp / "k.npy"), np.load(tmp / "d.npy")
    diff = max(float(np.abs(xk[a:b] - xd[a:b]).max() / np.abs(xd[a:b]).max())
               for a, b in k["blocks"].values())
    its = k["iterations"]
    return {"n": n, "dofs": k["dofs"], "iterations": its,
            "iterations_median": float(np.median(its)), "iterations_max": int(max(its)),
            "krylov_builds": k["factorizations"],
            "krylov_build_s": k["factor_s"] / max(k["factorizations"], 1),
            "krylov_solve_s": k["solve_s"] / max(k["solves"], 1),
            "krylov_per_iteration_s": k["solve_s"] / max(sum(its), 1),
            "krylov_build_cpu_s": k["factor_cpu_s"] / max(k["factorizations"], 1),
            "krylov_solve_cpu_s": k["solve_cpu_s"] / max(k["solves"], 1),
            "krylov_run_cpu_s": k["run_cpu_s"], "direct_run_cpu_s": d["run_cpu_s"],
            "direct_factor_cpu_s": d["factor_cpu_s"] / max(d["factorizations"], 1),
            "direct_solve_cpu_s": d["solve_cpu_s"] / max(d["solves"], 1),
            "krylov_newton": k["newton"], "krylov_run_s": k["run_s"],
            "krylov_peak_rss_mb": k["peak_rss_mb"],
            "direct": d["solver"], "direct_factorizations": d["factorizations"],
            "direct_factor_s": d["factor_s"] / max(d["factorizations"], 1),
            "direct_solve_s": d["solve_s"] / max(d["solves"], 1),
            "direct_newton": d["newton"], "direct_run_s": d["run_s"],
            "direct_peak_rss_mb": d["peak_rss_mb"], "max_rel_diff": diff}


def table(levels):
    """Wall times [s] per build / factorization and per solve, CPU times in brackets."""
    head = (f"{'n':>4} {'dofs':>8} {'its med':>7} {'its max':>7} {'build s (cpu)':>14} "
            f"{'solve s (cpu)':>14} | {'direct':>8} {'factor s (cpu)':>15} "
            f"{'solve s (cpu)':>15} | {'Newton K/D':>10} {'RSS K/D MB':>11} {'diff':>8}")
    rows = [head, "-" * len(head)]
    for lv in levels:
        rows.append(
            f"{lv['n']:>4} {lv['dofs']:>8} {lv['iterations_median']:>7.0f} "
            f"{lv['iterations_max']:>7} "
            f"{lv['krylov_build_s']:>6.2f} ({lv['krylov_build_cpu_s']:>5.2f}) "
            f"{lv['krylov_solve_s']:>6.2f} ({lv['krylov_solve_cpu_s']:>5.2f}) | "
            f"{lv['direct']:>8} {lv['direct_factor_s']:>6.2f} ({lv['direct_factor_cpu_s']:>6.2f}) "
            f"{lv['direct_solve_s']:>6.3f} ({lv['direct_solve_cpu_s']:>6.3f}) | "
            f"{sum(lv['krylov_newton']):>4}/{sum(lv['direct_newton']):<5} "
            f"{lv['krylov_peak_rss_mb']:>5.0f}/{lv['direct_peak_rss_mb']:<5.0f} "
            f"{lv['max_rel_diff']:>8.1e}")
    return "\n".join(rows)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--levels", type=int, nargs="+", default=[8, 16, 32, 64])
    ap.add_argument("--dt", type=float, default=1e-3)
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--rtol", type=float, default=1e-6,
                    help="Newton's forcing: relative residual of every linear solve")
    ap.add_argument("--case", default="cjg-two-squares")
    ap.add_argument("--direct", default=None, help="direct solver (default: pardiso if "
                    "installed, else superlu)")
    ap.add_argument("--blas-threads", type=int, default=1,
                    help="OPENBLAS_NUM_THREADS of the runs (default 1; 0: as inherited). "
                    "On a shared 2-core machine OpenBLAS's threads spin: FGMRES's "
                    "orthogonalization measured 7x slower with 2 threads under load")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--quick", action="store_true", help="level 4, 2 steps")
    args = ap.parse_args(argv)
    if args.quick:
        args.levels, args.steps = [4], 2
        args.json = args.json or ROOT / "out" / "quick" / "krylov.json"
    args.json = args.json or ROOT / "benchmarks" / "results" / "krylov.json"
    direct = args.direct
    if direct is None:
        try:
            import pypardiso  # noqa: F401
            direct = "pardiso"
        except ImportError:
            direct = "superlu"
    out = {"case": args.case, "dt": args.dt, "steps": args.steps, "rtol": args.rtol,
           "quick": args.quick, "blas_threads": args.blas_threads,
           "load_average": os.getloadavg()[0], "machine": {"cpus": os.cpu_count(),
                                            "python": platform.python_version()},
           "levels": []}
    args.json.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.levels:
            out["levels"].append(level(n, args, direct, Path(tmp)))
            rows = table(out["levels"][-1:]).splitlines()
            print("\n".join(rows if len(out["levels"]) == 1 else rows[-1:]), flush=True)
            part = args.json.with_suffix(".tmp")
            part.write_text(json.dumps(out, indent=1))
            os.replace(part, args.json)
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
