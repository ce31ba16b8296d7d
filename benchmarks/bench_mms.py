"""Benchmark of the mms generator: derivation/generation time and source evaluation.

    python benchmarks/bench_mms.py [--points 1000000] [--repeat 3] [--json PATH]
    python benchmarks/bench_mms.py --quick [--json PATH]   # seconds: a smoke test

Measures, for the paper's case ``cjg-two-squares``:

* the time to parse, derive and generate the numpy module (in a fresh process, so with
  cold sympy caches), and the wall time of ``mms generate --check`` over all built-in
  cases;
* the time to evaluate all sources -- 3 volume sources on each of the two subdomains and
  the 4 interface sources, i.e. 10 functions -- at ``--points`` points, per key
  (``Case.source``) and in one pass per subdomain/interface (``Case.sources``), with the
  time a scalar (the solver's use) or one value per point.

Prints a table and writes the numbers as JSON (default ``benchmarks/results/mms.json``).
Times are the best of ``--repeat`` runs.

``--quick``: the small-deformation case ``cjg-two-squares-small``, ``--check`` of that
case only, 10^4 points, one run each (``"quick": true`` in the JSON; default path
``out/quick/mms.json``, git-ignored, so the committed results stay).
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

import numpy as np

CASE = "cjg-two-squares"
QUICK_CASE = "cjg-two-squares-small"
QUICK_DIR = Path(__file__).parents[1] / "out" / "quick"


def best_of(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


_COLD = """
import json, time
t0 = time.perf_counter()
from mms.case import case_hash, read_case
from mms.codegen import generate_module
from mms.derive import Derivation
spec, text = read_case({case!r})
t1 = time.perf_counter()
der = Derivation(spec)
t2 = time.perf_counter()
generate_module(der, case_hash(text))
t3 = time.perf_counter()
print(json.dumps({{"parse": t1 - t0, "derive": t2 - t1, "codegen": t3 - t2}}))
"""


def bench_generation(repeat, case=CASE, check=()):
    """Derive and generate in fresh processes (cold sympy caches, imports included);
    ``mms generate --check`` of the cases ``check`` (all built-in cases if empty)."""
    runs = []
    for _ in range(repeat):
        proc = subprocess.run([sys.executable, "-c", _COLD.format(case=case)],
                              capture_output=True, text=True, check=True)
        runs.append(json.loads(proc.stdout))
    best = min(runs, key=lambda r: sum(r.values()))
    out = dict(best, total=sum(best.values()))
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "mms.cli", "generate", "--check", *check],
                          capture_output=True, text=True)
    out["check_all_cases_wall"] = time.perf_counter() - t0
    out["check_exit_code"] = proc.returncode
    return out


def bench_evaluation(n, repeat, name=CASE):
    import mms

    case = mms.load(name)
    g = case.spec.geometry
    rng = np.random.default_rng(0)
    X = rng.uniform(g["x"][0], g["x"][1], n)
    Y = {"A": rng.uniform(g["y"][0], g["y"][1], n), "B": rng.uniform(g["y"][1], g["y"][2], n),
         "S": np.full(n, g["y"][1])}
    t_points = rng.uniform(0.0, 0.1, n)
    volume = ("mixture_momentum", "fluid_momentum", "mass")
    interface = ("interface_mass", "interface_mixture", "interface_fluid_minus",
                 "interface_fluid_plus")
    calls = [(k, w) for w in ("A", "B") for k in volume] + [(k, "S") for k in interface]
    out = {"points": n, "functions": len(calls)}
    for label, t in (("t_scalar", 0.1), ("t_per_point", t_points)):
        per_key = {f"{k}[{w}]": best_of(lambda k=k, w=w, t=t: case.source(k, X, Y[w], t, w),
                                        repeat)
                   for k, w in calls}
        out[f"per_key_{label}"] = per_key
        out[f"per_key_{label}_total"] = sum(per_key.values())
        out[f"grouped_{label}_total"] = best_of(
            lambda t=t: [case.sources(X, Y[w], t, w) for w in ("A", "B", "S")], repeat)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--points", type=int, default=None, help="default 10^6 (--quick: 10^4)")
    ap.add_argument("--repeat", type=int, default=None, help="default 3 (--quick: 1)")
    ap.add_argument("--json", default=None,
                    help="default benchmarks/results/mms.json (--quick: out/quick/mms.json)")
    ap.add_argument("--quick", action="store_true",
                    help=f"a tiny run in seconds: case {QUICK_CASE!r}, 10^4 points, one run")
    args = ap.parse_args(argv)
    quick = args.quick
    points = args.points if args.points is not None else 10**4 if quick else 10**6
    repeat = args.repeat if args.repeat is not None else 1 if quick else 3
    json_path = args.json if args.json is not None else str(
        QUICK_DIR / "mms.json" if quick else Path(__file__).parent / "results" / "mms.json")
    case = QUICK_CASE if quick else CASE
    check = (QUICK_CASE,) if quick else ()

    import mms

    gen = bench_generation(repeat, case, check)
    ev = bench_evaluation(points, repeat, case)
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    ncheck = len(check) or len(mms.cases())

    print(f"mms benchmark, case {case!r}, {os.cpu_count()} CPUs, load average {load}")
    print("\nderivation and code generation (one case, fresh process, imports included)")
    for k in ("parse", "derive", "codegen", "total"):
        print(f"  {k:28s} {gen[k]:8.2f} s")
    print(f"  {f'mms generate --check ({ncheck} cases)':28s} "
          f"{gen['check_all_cases_wall']:8.2f} s"
          f"   (exit {gen['check_exit_code']})")
    print(f"\nevaluation of all {ev['functions']} sources at {ev['points']:.0e} points")
    print(f"  {'':28s} {'t scalar':>10s} {'t per point':>12s}")
    for k in ev["per_key_t_scalar"]:
        print(f"  {k:28s} {ev['per_key_t_scalar'][k]:10.3f} {ev['per_key_t_per_point'][k]:12.3f}")
    print(f"  {'total, per key (source)':28s} {ev['per_key_t_scalar_total']:10.3f} "
          f"{ev['per_key_t_per_point_total']:12.3f}")
    print(f"  {'total, grouped (sources)':28s} {ev['grouped_t_scalar_total']:10.3f} "
          f"{ev['grouped_t_per_point_total']:12.3f}")

    result = {"case": case, "generation_s": gen, "evaluation_s": ev,
              "machine": {"cpus": os.cpu_count(), "load_average": load,
                          "python": platform.python_version(), "numpy": np.__version__,
                          "platform": platform.platform()}}
    if quick:
        result["quick"] = True
        gen["check_cases"] = list(check)
    path = Path(json_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=2) + "\n")
    print(f"\nwrote {path}")


if __name__ == "__main__":
    main()
