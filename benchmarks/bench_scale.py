"""Scale: the 3D two cubes (or any mms case) through the Krylov solver on large meshes, per
time step (issue #23, item 3).

Every level is its own process (its peak RSS is its own): ``cjg-two-cubes`` at the levels
``--levels`` (default 12 16), ``--steps`` BDF2 steps of ``--dt`` through
``linear_solver="krylov"`` (Newton's forcing ``--rtol``, default 1e-3 as in runs).
Recorded per level: unknowns, the solver's setup (mesh, discretization) and the run's wall
time, time per step, Newton iterations per step, GMRES iterations per linear solve,
preconditioner builds, the Jacobian's assembly time, peak RSS (the kernel's high-water
mark) and peak RSS per unknown, and the relative errors against the exact solution with
the rates between successive levels. Before each level the memory model of
:mod:`skporo.limits` (``krylov``) is asked, and a level it estimates above
``--max-gb`` (default 9) is skipped and recorded as such: the machine is shared.

A table is printed after every level and the JSON (``benchmarks/results/scale.json``,
``--json`` elsewhere) rewritten.

    python benchmarks/bench_scale.py --levels 12 16 --steps 3
    python benchmarks/bench_scale.py --levels 24 --steps 1 --max-gb 9
    python benchmarks/bench_scale.py --quick
    python benchmarks/bench_scale.py --levels 12 --steps 1 --matrix single   # float32 matrix

``--profile`` runs each level once more with the kernel's high-water mark reset at every
stage boundary (setup, its domains and each basis' data, Jacobian assembly, condensation,
Newton's round-off level, each momentum block's AMG setup, the Schur approximation, each
GMRES solve, the residuals, the error evaluation) and prints
the resident set entering, the peak within and the resident set leaving each stage:

    python benchmarks/bench_scale.py --profile --levels 8 12 --steps 1 \
        --json benchmarks/results/scale_profile.json
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
from pathlib import Path

from skporo.io import write_json

ROOT = Path(__file__).resolve().parents[1]

CHILD = r'''
import json, sys, time, warnings
warnings.simplefilter("ignore")
import mms
from skporo.fem.krylov import KrylovOptions
from skporo.solver import Solver, SolverOptions
from skporo.studies.verification import problem
spec = json.loads(sys.argv[1])
def hwm():
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return 0.0
case = mms.load(spec["case"])
if spec["heap"] == "dynamic":
    import skporo.memory
    skporo.memory.MMAP_THRESHOLD = None      # glibc's own dynamic threshold
t0 = time.perf_counter()
s = Solver(problem(case, spec["n"]))
t1 = time.perf_counter()
opts = SolverOptions(dt=spec["dt"], t_end=spec["steps"] * spec["dt"], linear_solver="krylov",
                     linear_rtol=spec["rtol"], progress=spec["progress"],
                     krylov=KrylovOptions(matrix=spec["matrix"]))
r = s.run(opts)
t2 = time.perf_counter()
st, lin = r.stats, s.nonlinear.linear
errs = {k: {q: float(e) for q, e in d.items()} for k, d in r.errors(case).items()}
print("RESULT " + json.dumps({
    "n": spec["n"], "dofs": int(s.layout.size), "setup_s": t1 - t0, "run_s": t2 - t1,
    "steps": spec["steps"], "newton": list(map(int, st.newton_iterations)),
    "iterations": list(map(int, lin.history)), "builds": int(lin.builds),
    "krylov_setup_s": lin.setup_s, "solve_s": st.solve_s, "factor_s": st.factor_s,
    "jacobian_s": st.jacobian_s, "jacobians": st.jacobians, "assembly_s": st.assembly_s,
    "peak_rss_mb": hwm(), "errors": errs,
    "schur": lin.schur_method, "matrix": spec["matrix"], "heap": spec["heap"]}))
'''

PROFILE = r'''
import json, sys, time, warnings
warnings.simplefilter("ignore")
import mms
import skporo.fem.krylov.amg as AMG
import skporo.fem.krylov.block as BLOCK
import skporo.fem.krylov.schur as SCHUR
import skporo.fem.krylov.solver as KSOLVER
import skporo.post.results as RESULTS
import skporo.fem.discretization as DISC
import skporo.fem.trace as TRACE
import skporo.solver.newton as NEWTON
from skporo.fem.krylov import KrylovOptions
from skporo.solver import Solver, SolverOptions
from skporo.studies.verification import problem
spec = json.loads(sys.argv[1])

def status(key):
    for line in open("/proc/self/status"):
        if line.startswith(key + ":"):
            return int(line.split()[1]) / 1024
    return 0.0

def reset():
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")

stack, stages = [], []

def enter(label):
    if stack:
        stack[-1][2] = max(stack[-1][2], status("VmHWM"))
    rss = status("VmRSS")
    reset()
    stack.append([label, rss, rss, time.perf_counter()])

def leave():
    label, rss_in, peak, t0 = stack.pop()
    peak = max(peak, status("VmHWM"))
    stages.append({"stage": label, "depth": len(stack), "rss_in": rss_in, "peak": peak,
                   "rss_out": status("VmRSS"), "s": time.perf_counter() - t0})
    if stack:
        stack[-1][2] = max(stack[-1][2], peak)
    reset()

def wrap(owner, name, label):
    f = getattr(owner, name)
    def g(*a, **k):
        lab = label(a) if callable(label) else label
        enter(lab)
        try:
            return f(*a, **k)
        finally:
            leave()
    setattr(owner, name, g)

wrap(AMG._BlockSolver, "__init__", lambda a: f"amg block ({a[1].shape[0]} rows)")
wrap(BLOCK, "mass_fraction", "mass fraction")
wrap(SCHUR._Schur, "__init__", "schur build")
wrap(SCHUR._SchurAMG, "__init__", "schur amg setup")
wrap(KSOLVER.Krylov, "factor", "preconditioner build (Krylov.factor)")
wrap(KSOLVER, "fgmres", "gmres solve")
wrap(KSOLVER, "to_single", "matrix to float32 (to_single)")
wrap(RESULTS.Result, "errors", "errors")
wrap(DISC.Discretization, "_domains", "domains (bases, traces)")
wrap(TRACE.BasisData, "of", "basis data")
wrap(NEWTON.Newton, "_roundoff", "round-off level (|K| |x|)")
case = mms.load(spec["case"])
if spec["heap"] == "dynamic":
    import skporo.memory
    skporo.memory.MMAP_THRESHOLD = None
enter("setup (Solver)")
s = Solver(problem(case, spec["n"]))
leave()
wrap(type(s.assembler), "jacobian", "jacobian assembly")
wrap(type(s.constraints), "condense", "condense")
wrap(type(s.assembler), "residual", "residual")
opts = SolverOptions(dt=spec["dt"], t_end=spec["steps"] * spec["dt"], linear_solver="krylov",
                     linear_rtol=spec["rtol"], progress=False,
                     krylov=KrylovOptions(matrix=spec["matrix"]))
enter("run")
r = s.run(opts)
leave()
lin = s.nonlinear.linear
enter("errors (all)")
r.errors(case)
leave()
print("RESULT " + json.dumps({"n": spec["n"], "dofs": int(s.layout.size),
                              "iterations": list(map(int, lin.history)),
                              "stages": stages}))
'''


def profile(args):
    """``--profile``: one process per level, the resident set entering, the peak within
    and the resident set leaving each stage [MiB] (the kernel's high-water mark reset at
    every stage boundary, ``/proc/self/clear_refs``); repeated stages merged (the largest
    peak, the number of calls, the total time)."""
    out = []
    for n in args.levels:
        spec = {"case": args.case, "n": n, "dt": args.dt, "steps": args.steps,
                "rtol": args.rtol, "matrix": args.matrix, "heap": args.heap}
        env = {**os.environ, "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1"}
        proc = subprocess.run([sys.executable, "-c", PROFILE, json.dumps(spec)], cwd=ROOT,
                              capture_output=True, text=True, env=env)
        if proc.returncode != 0:
            raise RuntimeError(f"n = {n}: {proc.stderr[-3000:]}")
        res = next(json.loads(x[7:]) for x in proc.stdout.splitlines()
                   if x.startswith("RESULT "))
        merged = {}
        for st in res["stages"]:
            m = merged.setdefault(st["stage"], {**st, "calls": 0, "s": 0.0})
            m["calls"] += 1
            m["s"] += st["s"]
            if st["peak"] > m["peak"]:
                m.update(rss_in=st["rss_in"], peak=st["peak"], rss_out=st["rss_out"])
        res["stages"] = list(merged.values())
        res["peak_rss_mb"] = max(st["peak"] for st in res["stages"])   # (VmHWM is reset)
        out.append(res)
        print(f"n = {n}: {res['dofs']} unknowns, peak {res['peak_rss_mb']:.0f} MiB "
              f"({res['peak_rss_mb'] * 1024 / res['dofs']:.2f} KiB/unknown), GMRES "
              f"{res['iterations']}")
        print(f"  {'stage':<40} {'calls':>5} {'in':>7} {'peak':>7} {'out':>7} "
              f"{'KiB/unk':>7} {'s':>7}")
        for st in res["stages"]:
            print(f"  {'  ' * st['depth'] + st['stage']:<40} {st['calls']:>5} "
                  f"{st['rss_in']:>7.0f} {st['peak']:>7.0f} {st['rss_out']:>7.0f} "
                  f"{st['peak'] * 1024 / res['dofs']:>7.2f} {st['s']:>7.1f}", flush=True)
    if args.json:
        write_json(args.json, {"case": args.case, "steps": args.steps, "matrix": args.matrix,
                               "heap": args.heap, "levels": out})


def estimate_gb(case: str, n: int) -> float:
    """The memory model's estimate [GB] for ``case`` at ``n`` with ``krylov``."""
    import warnings

    import mms
    from skporo.limits import memory_bytes, unknowns

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c = mms.load(case)
    dim = len(c.spec.geometry.get("z", ())) and 3 or 2
    x, y = c.spec.geometry["x"], c.spec.geometry["y"]
    ny = round(n * (y[-1] - y[0]) / (x[1] - x[0]))
    cells = n * ny * (n if dim == 3 else 1) * (6 if dim == 3 else 2)
    return memory_bytes(unknowns(cells, dim), dim, "krylov") / 1e9


def child(spec, blas_threads):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    if blas_threads:
        env["OPENBLAS_NUM_THREADS"] = str(blas_threads)
    proc = subprocess.run([sys.executable, "-c", CHILD, json.dumps(spec)], cwd=ROOT,
                          capture_output=True, text=True, env=env)
    if proc.returncode != 0:
        raise RuntimeError(f"n = {spec['n']}: {proc.stderr[-3000:]}")
    for line in proc.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    raise RuntimeError(f"n = {spec['n']}: no result")


def record(k):
    """Per-step figures of one level's run."""
    its = k["iterations"]
    return {**k, "step_s": k["run_s"] / k["steps"],
            "newton_per_step": sum(k["newton"]) / k["steps"],
            "iterations_median": sorted(its)[len(its) // 2] if its else 0,
            "iterations_max": max(its) if its else 0,
            "kb_per_dof": k["peak_rss_mb"] * 1024 / k["dofs"]}


def add_rates(levels):
    """``rates[field][norm]`` of each level against the previous one."""
    for a, b in zip(levels, levels[1:], strict=False):
        b["rates"] = {f: {q: math.log(a["errors"][f][q] / e) / math.log(b["n"] / a["n"])
                          for q, e in d.items() if e > 0 and a["errors"][f].get(q, 0) > 0}
                      for f, d in b["errors"].items() if f in a["errors"]}


def table(levels):
    head = (f"{'n':>3} {'unknowns':>9} {'setup s':>8} {'s/step':>7} {'Newton/step':>11} "
            f"{'GMRES med (max)':>15} {'builds':>6} {'Jac s':>6} {'peak MB':>8} "
            f"{'KB/unk':>7} {'schur':>5}")
    rows = [head, "-" * len(head)]
    for lv in levels:
        if lv.get("skipped"):
            rows.append(f"{lv['n']:>3} skipped: {lv['skipped']}")
            continue
        rows.append(f"{lv['n']:>3} {lv['dofs']:>9} {lv['setup_s']:>8.1f} {lv['step_s']:>7.1f} "
                    f"{lv['newton_per_step']:>11.1f} "
                    f"{lv['iterations_median']:>8} ({lv['iterations_max']:>4}) "
                    f"{lv['builds']:>6} "
                    f"{lv['jacobian_s'] / max(lv['jacobians'], 1):>6.1f} "
                    f"{lv['peak_rss_mb']:>8.0f} {lv['kb_per_dof']:>7.2f} {lv['schur'] or '-':>5}")
    done = [lv for lv in levels if not lv.get("skipped")]
    for lv in done:
        cells = ", ".join(f"{f} {q} {e:.2e}" + (f" (rate {lv['rates'][f][q]:.2f})"
                                                 if q in lv.get("rates", {}).get(f, {}) else "")
                          for f, d in lv["errors"].items() for q, e in d.items())
        rows.append(f"  n = {lv['n']}: {cells}")
    return "\n".join(rows)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--case", default="cjg-two-cubes")
    ap.add_argument("--levels", type=int, nargs="+", default=[12, 16])
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--dt", type=float, default=1e-3)
    ap.add_argument("--rtol", type=float, default=1e-3, help="Newton's forcing (linear_rtol)")
    ap.add_argument("--matrix", choices=("double", "single"), default="double",
                    help="KrylovOptions.matrix: the precision of the kept Jacobian")
    ap.add_argument("--heap", choices=("fixed", "dynamic"), default="fixed",
                    help="glibc's mmap threshold: fixed by the Solver (skporo.memory."
                         "fix_mmap_threshold, the default) or glibc's dynamic one")
    ap.add_argument("--max-gb", type=float, default=9.0,
                    help="skip a level the memory model estimates above this [GB]")
    ap.add_argument("--blas-threads", type=int, default=1)
    ap.add_argument("--progress", action="store_true", help="the runs' progress lines")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--quick", action="store_true", help="levels 2 3, 1 step")
    ap.add_argument("--profile", action="store_true",
                    help="the resident set per stage instead (profile())")
    args = ap.parse_args(argv)
    if args.profile:
        return profile(args)
    if args.quick:
        args.levels, args.steps = [2, 3], 1
        args.json = args.json or ROOT / "out" / "quick" / "scale.json"
    args.json = args.json or ROOT / "benchmarks" / "results" / "scale.json"
    args.json.parent.mkdir(parents=True, exist_ok=True)
    out = {"case": args.case, "dt": args.dt, "steps": args.steps, "rtol": args.rtol,
           "matrix": args.matrix,
           "quick": args.quick, "machine": {"cpus": os.cpu_count(),
                                            "python": platform.python_version()},
           "levels": []}
    for n in args.levels:
        est = estimate_gb(args.case, n)
        load = os.getloadavg()[0]
        if est > args.max_gb:
            lv = {"n": n, "estimate_gb": est, "skipped": f"estimated {est:.1f} GB > "
                  f"--max-gb {args.max_gb:g}"}
        else:
            spec = {"case": args.case, "n": n, "dt": args.dt, "steps": args.steps,
                    "rtol": args.rtol, "progress": args.progress, "matrix": args.matrix,
                    "heap": args.heap}
            lv = {**record(child(spec, args.blas_threads)), "estimate_gb": est,
                  "load_average": load}
        out["levels"].append(lv)
        add_rates([v for v in out["levels"] if not v.get("skipped")])
        write_json(args.json, out)
        print(table(out["levels"]), flush=True)
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
