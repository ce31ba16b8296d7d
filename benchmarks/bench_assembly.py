"""Jacobian assembly time and memory, new code against a reference checkout (issue #23).

For each case (2D paper case ``cjg-two-squares`` at n = 16, 32; 3D ``cjg-two-cubes`` at
n = 4, 8) and each volume path (``compiled=True``: the compiled pointwise kernel;
``auto``: the solver's default), two long-lived child processes build the same problem
and state, one on this tree and one on ``--reference-path`` (a checkout of the code
before, e.g. ``git worktree add ../ref 5eccefe``), and are driven in turn over a pipe:
the Jacobians alternate old, new, old, new, ... in the same run (the machine may be
shared: the minimum of ``--repeat`` is reported). Per child: the first Jacobian (it
finds the pattern) with the peak RSS increase during it, the steady Jacobian time, the
peak RSS increase of a steady Jacobian, and the assembler's stored arrays (pattern,
entry offsets) per unknown. The two matrices are compared block by block (``max |K_new
- K_old| / max |K_old|`` over each (test block, trial block) of the layout) and the
residuals likewise.

    python benchmarks/bench_assembly.py --reference-path ../ref
    python benchmarks/bench_assembly.py --quick     # 2D n = 4, 3D n = 2, the default path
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
import json, sys, time, warnings
warnings.simplefilter("ignore")
import numpy as np
import mms
from skporo.solver import Solver
from skporo.studies.mms_problem import mms_problem

case, n, compiled = sys.argv[1], int(sys.argv[2]), sys.argv[3]
compiled = {"true": True, "auto": "auto"}[compiled]


def status(key):
    for line in open("/proc/self/status"):
        if line.startswith(key + ":"):
            return int(line.split()[1]) * 1024
    return 0


def reset_peak():
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


solver = Solver(mms_problem(mms.load(case), n), compiled=compiled)
dt, t = 1e-3, 0.08
hist = [(solver.initial_state(t - dt), solver.initial_solid_velocity(t - dt)),
        (solver.initial_state(t - 2 * dt), solver.initial_solid_velocity(t - 2 * dt))]
level = solver.time_level(t, dt, 2, hist)
rng = np.random.default_rng(1)
x = solver.initial_state(t)
L = solver.layout
for name in L.fields:                     # a state that is not the exact one
    s = L.slice(name)
    x[s] *= 1 + 0.05 * rng.standard_normal(x[s].size)
A = solver.assembler
print(json.dumps({"dofs": int(L.size),
                  "tangent": [t.tangent is not None for t in solver.terms
                              if t.domain.kind == "volume"],
                  "engine": getattr(A, "engine", "before #23")}), flush=True)
K = R = None
for line in sys.stdin:
    cmd = line.split()
    if not cmd or cmd[0] == "quit":
        break
    out = {}
    if cmd[0] in ("first", "time"):
        ok = reset_peak()
        before = status("VmRSS")
        t0, c0 = time.perf_counter(), time.process_time()
        R, K = A.jacobian(x, level)
        out["s"] = time.perf_counter() - t0
        out["cpu_s"] = time.process_time() - c0
        out["peak_increase_bytes"] = status("VmHWM") - before if ok else None
        if cmd[0] == "first":
            P = getattr(A, "pattern", None)
            out["stored_bytes"] = (int(P.stored_bytes()) if hasattr(P, "stored_bytes")
                                   else int(sum(getattr(A, k).nbytes for k in
                                                ("indices", "indptr", "_off"))))
            out["nnz"] = int(K.nnz)
    elif cmd[0] == "mem":
        import tracemalloc
        tracemalloc.start()
        tracemalloc.reset_peak()
        cur = tracemalloc.get_traced_memory()[0]
        R, K = A.jacobian(x, level)
        out["traced_peak_bytes"] = tracemalloc.get_traced_memory()[1] - cur
        tracemalloc.stop()
    elif cmd[0] == "dump":
        np.savez(cmd[1], data=K.data, indices=K.indices, indptr=K.indptr, R=R)
        out["offsets"] = {nm: [L.slice(nm).start, L.slice(nm).stop] for nm in L.fields}
    print(json.dumps(out), flush=True)
'''


class Child:
    """One problem on one code tree, driven over a pipe."""

    def __init__(self, path, case, n, compiled):
        env = dict(os.environ, PYTHONPATH=str(path))
        self.p = subprocess.Popen([sys.executable, "-c", CHILD, case, str(n), compiled],
                                  stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                                  cwd=path, env=env)
        self.info = self._read()

    def _read(self):
        line = self.p.stdout.readline()
        if not line:
            raise SystemExit(f"child failed (exit {self.p.wait()})")
        return json.loads(line)

    def ask(self, *cmd):
        self.p.stdin.write(" ".join(map(str, cmd)) + "\n")
        self.p.stdin.flush()
        return self._read()

    def close(self):
        self.p.stdin.write("quit\n")
        self.p.stdin.flush()
        self.p.wait()


def block_difference(new, old, offsets):
    """``max over (test, trial) blocks of max |K_new - K_old| / max |K_old|`` and the
    same for the residual per block."""
    import scipy.sparse as sps

    def csr(z):
        n = z["indptr"].size - 1
        return sps.csr_matrix((z["data"], z["indices"], z["indptr"]), shape=(n, n))

    Kn, Ko = csr(new), csr(old)
    D = (Kn - Ko).tocsr()
    worst, rworst = 0.0, 0.0
    for a, b in offsets.values():
        rows_o, rows_d = Ko[a:b], D[a:b]
        for c, d in offsets.values():
            blk = rows_o[:, c:d]
            if blk.nnz == 0 or not np.abs(blk.data).max() > 0:
                continue
            dblk = rows_d[:, c:d]
            diff = np.abs(dblk.data).max() if dblk.nnz else 0.0
            worst = max(worst, diff / np.abs(blk.data).max())
        ro = old["R"][a:b]
        if np.abs(ro).max() > 0:
            rworst = max(rworst, np.abs(new["R"][a:b] - ro).max() / np.abs(ro).max())
    same = (np.array_equal(new["indptr"], old["indptr"])
            and np.array_equal(new["indices"], old["indices"]))
    return worst, rworst, bool(same)


def measure(case, n, compiled, args):
    """One configuration: both trees (or only the new one), alternating."""
    trees = {"new": ROOT}
    if args.reference_path:
        trees["old"] = Path(args.reference_path).resolve()
    kids = {k: Child(p, case, n, compiled) for k, p in trees.items()}
    res = {"case": case, "n": n, "compiled": compiled, "dofs": kids["new"].info["dofs"],
           "volume_tangent": kids["new"].info["tangent"],
           "engine": kids["new"].info["engine"]}
    for k, c in kids.items():
        res[k] = {"first": c.ask("first")}
    times = {k: [] for k in kids}
    cpus = {k: [] for k in kids}
    for _ in range(args.repeat):
        for k in sorted(kids, reverse=True):        # old first, then new
            r = kids[k].ask("time")
            times[k].append(r["s"])
            cpus[k].append(r["cpu_s"])
    dofs = res["dofs"]
    for k in kids:
        res[k]["mem"] = kids[k].ask("mem")
    for k in kids:
        f = res[k]["first"]
        res[k].update({
            "jacobian_s": min(times[k]), "jacobian_s_all": times[k],
            "jacobian_cpu_s": min(cpus[k]), "jacobian_cpu_s_all": cpus[k],
            "first_s": f["s"],
            "first_peak_increase_bytes_per_dof": (None if f["peak_increase_bytes"] is None
                                                  else f["peak_increase_bytes"] / dofs),
            "steady_traced_peak_bytes_per_dof": res[k]["mem"]["traced_peak_bytes"] / dofs,
            "stored_bytes_per_dof": f["stored_bytes"] / dofs,
            "matrix_bytes_per_dof": f["nnz"] * 8 / dofs})
    if "old" in kids:
        res["speedup"] = res["old"]["jacobian_s"] / res["new"]["jacobian_s"]
        res["median_speedup"] = (float(np.median(times["old"]))
                                 / float(np.median(times["new"])))
        res["cpu_speedup"] = res["old"]["jacobian_cpu_s"] / res["new"]["jacobian_cpu_s"]
        res["first_speedup"] = res["old"]["first_s"] / res["new"]["first_s"]
        with tempfile.TemporaryDirectory() as tmp:
            files = {k: Path(tmp) / f"{k}.npz" for k in kids}
            offsets = {k: kids[k].ask("dump", files[k])["offsets"] for k in kids}
            assert offsets["new"] == offsets["old"], "the layouts differ"
            z = {k: dict(np.load(f)) for k, f in files.items()}
            res["max_rel_block_diff"], res["max_rel_residual_diff"], res["same_pattern"] = \
                block_difference(z["new"], z["old"], offsets["new"])
    for c in kids.values():
        c.close()
    return res


def row(r):
    new, old = r["new"], r.get("old")

    def fmt(v, f):
        return "-" if v is None else format(v, f)

    return (f"{r['case']:<16} {r['n']:>3} {r['compiled']!s:>5} {r['dofs']:>7} "
            f"{fmt(old and old['jacobian_s'], '8.2f')} {new['jacobian_s']:>8.2f} "
            f"{fmt(r.get('speedup'), '6.1f')} {fmt(r.get('median_speedup'), '5.1f')} "
            f"{fmt(r.get('cpu_speedup'), '5.1f')} "
            f"{fmt(old and old['first_s'], '8.2f')} {new['first_s']:>8.2f} "
            f"{fmt(r.get('max_rel_block_diff'), '9.1e')} "
            f"{fmt(old and old['first_peak_increase_bytes_per_dof'], '8.0f')} "
            f"{fmt(new['first_peak_increase_bytes_per_dof'], '8.0f')} "
            f"{fmt(old and old['steady_traced_peak_bytes_per_dof'], '8.0f')} "
            f"{new['steady_traced_peak_bytes_per_dof']:>8.0f} "
            f"{new['stored_bytes_per_dof']:>7.0f}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reference-path", help="a checkout of the code to compare with")
    ap.add_argument("--repeat", type=int, default=3, help="steady Jacobians per tree")
    ap.add_argument("--quick", action="store_true",
                    help="2D n = 4 and 3D n = 2, compiled=auto, 2 repeats (seconds)")
    ap.add_argument("--compiled", nargs="+", default=["true", "auto"],
                    choices=["true", "auto"], help="volume paths to measure")
    ap.add_argument("--cases", nargs="+", metavar="CASE:N",
                    help="instead of the default cases, e.g. cjg-two-cubes:8")
    ap.add_argument("--json", default=str(ROOT / "benchmarks/results/assembly.json"))
    args = ap.parse_args(argv)
    cases = [("cjg-two-squares", 16), ("cjg-two-squares", 32), ("cjg-two-cubes", 4),
             ("cjg-two-cubes", 8)]
    if args.quick:
        cases = [("cjg-two-squares", 4), ("cjg-two-cubes", 2)]
        args.compiled, args.repeat = ["auto"], 2
    if args.cases:
        cases = [(c.rpartition(":")[0], int(c.rpartition(":")[2])) for c in args.cases]
    print(f"{'case':<16} {'n':>3} {'comp':>5} {'dofs':>7} {'old [s]':>8} {'new [s]':>8} "
          f"{'x':>6} {'x med':>5} {'x cpu':>5} {'1st old':>8} {'1st new':>8} {'max dK':>9} "
          f"{'1st B/o':>8} {'1st B/n':>8} {'B/dof o':>8} {'B/dof n':>8} {'stored':>7}")
    out = []
    for compiled in args.compiled:
        for case, n in cases:
            r = measure(case, n, compiled, args)
            out.append(r)
            print(row(r), flush=True)
    print("times: min of the alternating repeats, wall clock [s]; x: old / new of those, "
          "x med: of the medians, x cpu: of the minimum CPU times of the process (less "
          "sensitive to other jobs); 1st B/o, B/n: peak RSS "
          "increase per unknown during the first Jacobian (old, new) [bytes]; B/dof o, n: "
          "peak of the memory allocated during a later Jacobian (tracemalloc: numpy "
          "arrays, the matrix included) per unknown; stored: the assembler's pattern and "
          "entry offsets per unknown")
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps({
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                    "load": os.getloadavg()},
        "reference": args.reference_path, "repeat": args.repeat, "results": out},
        indent=2) + "\n")
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
