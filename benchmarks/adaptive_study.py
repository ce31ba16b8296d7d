"""Adaptive versus constant BDF steps at equal accuracy (issue #12).

    nice python benchmarks/adaptive_study.py [--json benchmarks/results/adaptive.json]
    python benchmarks/adaptive_study.py --quick [--json PATH]          # seconds

1. **mms**: the paper's case at n = 32 to t = 0.1 s. The time error of a run is its
   difference at t_end to a run with constant steps of 1e-4 s on the same mesh (largest
   nodal |u| difference relative to the largest |u|, and the RMS ratio); the errors
   against the exact solution (space and time) are listed too. Constant BDF2 with
   dt = 1e-3 s (the paper's), then adaptive runs (error per step, atol_u = rtol max|u|,
   first step 1e-4 s) at three tolerances, and at the tolerance interpolated (log-log)
   to give the constant run's time error.
2. **inclusion**: one mu_S (1e3 Pa s/m) on the study's default mesh (h = L/16, L/128 on
   the circle, the boundary-layer ring), t = 0.1 s. Time error: the change of the jump
   norms ||[[v_flt.t]]||, ||[[p]]|| and of u against constant steps of 5e-4 s. Constant
   steps of 1e-2, 5e-3 (the benchmark sweep's) and 1e-3 s (the paper's), adaptive runs
   at three tolerances (atol_u = rtol u_top(t_end), the study's default).
3. **terzaghi**: the column to T_c against the series: largest pressure error at three
   depths (relative to p0) and settlement error (relative to s_inf) over t/T_c = 0.01,
   0.1, 1; constant T_c/100 and T_c/200 against adaptive rtol = 1e-3 and 1e-4 at
   max_order 2 and 3.
4. **orders**: BDF1 ... BDF5 on the paper's case at n = 4: given constant steps of 5e-3,
   2.5e-3, 1.25e-3 s (time error against constant BDF2 steps of 1e-4 s, in u and in v),
   and adaptive runs at max_order 2 and 3 with rtol 1e-6, 1e-7, 1e-8.

Prints a table per part and writes the JSON after every part (``"complete": false``
until the end). Wall times are of ``Solver.run`` alone, on a machine shared with other
jobs.

``--quick``: the same four parts on tiny meshes and short times (seconds); default JSON
``out/quick/adaptive.json`` (git-ignored, so the committed results stay).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time
import warnings
from pathlib import Path

import numpy as np

import mms
from skporo.io import write_json
from skporo.post.results import jump_norms
from skporo.post.steps import step_summary
from skporo.solver import Solver, SolverOptions
from skporo.studies import inclusion, terzaghi
from skporo.studies.verification import problem as mms_problem

QUICK_DIR = Path(__file__).parents[1] / "out" / "quick"

#: Full and quick settings of every part.
FULL = {"mms": {"n": 32, "t_end": 0.1, "dt_ref": 1e-4, "dt": 1e-3,
                "tols": [1e-5, 1e-6, 1e-7]},
        "inclusion": {"mu_S": 1e3, "mesh": {}, "t_end": 0.1, "dt_ref": 5e-4,
                      "dts": [1e-2, 5e-3, 1e-3], "tols": [1e-3, 1e-4, 1e-5]},
        "terzaghi": {"rows": terzaghi.ROWS, "fractions": [100, 200], "tols": [1e-3, 1e-4],
                     "orders": [2, 3]},
        "orders": {"n": 4, "t_end": 0.1, "dt_ref": 1e-4, "dts": [5e-3, 2.5e-3, 1.25e-3],
                   "orders": [1, 2, 3, 4, 5], "tols": [1e-6, 1e-7, 1e-8],
                   "max_orders": [2, 3]}}
QUICK = {"mms": {"n": 2, "t_end": 0.01, "dt_ref": 2e-4, "dt": 1e-3, "tols": [1e-3, 1e-4]},
         "inclusion": {"mu_S": 1e3, "mesh": {"h": inclusion.L / 4,
                                             "h_circle": inclusion.L / 16, "layer": None},
                       "t_end": 0.01, "dt_ref": 1e-3, "dts": [5e-3], "tols": [1e-3]},
         "terzaghi": {"rows": 8, "fractions": [50], "tols": [1e-2], "orders": [2]},
         "orders": {"n": 2, "t_end": 0.01, "dt_ref": 2e-4, "dts": [5e-3, 2.5e-3],
                    "orders": [2, 4], "tols": [1e-4], "max_orders": [2, 3]}}


def timed_run(solver, **opts):
    """``(result, wall [s])`` of ``solver.run(SolverOptions(**opts))``."""
    t0 = time.perf_counter()
    res = solver.run(SolverOptions(**opts))
    return res, time.perf_counter() - t0


def run_record(solver, res, wall, **extra) -> dict:
    """Steps, rejections, linear solves, factorizations and wall time of a run."""
    st = res.stats
    rec = {"steps": int(st.steps), "rejected": int(st.rejections),
           "newton": int(sum(st.newton_iterations)), "factorizations": int(st.factorizations),
           "wall_s": wall, **extra}
    if res.steps is not None:
        rec["summary"] = step_summary(res.steps)
    return rec


def block_difference(x, xr, slices) -> dict:
    """Largest nodal difference relative to the largest reference value (``max``) and
    the RMS ratio (``rms``) of the blocks ``slices`` together."""
    a = np.concatenate([x[s] for s in slices])
    b = np.concatenate([xr[s] for s in slices])
    return {"max": float(np.abs(a - b).max() / np.abs(b).max()),
            "rms": float(np.sqrt(np.mean((a - b) ** 2) / np.mean(b**2)))}


def interpolated_tolerance(tols, errs, target) -> float:
    """The tolerance at which the log-log interpolant of ``errs(tols)`` reaches
    ``target`` (the bracketing pair, or the end pair extrapolated)."""
    lt, le = np.log(np.asarray(tols, float)), np.log(np.asarray(errs, float))
    order = np.argsort(lt)
    lt, le = lt[order], le[order]
    i = int(np.clip(np.searchsorted(le, math.log(target)), 1, len(lt) - 1))
    slope = (le[i] - le[i - 1]) / (lt[i] - lt[i - 1])
    return float(math.exp(lt[i - 1] + (math.log(target) - le[i - 1]) / slope))


# -- part 1 ------------------------------------------------------------------------------
def part_mms(cfg, case):
    n, t_end = cfg["n"], cfg["t_end"]
    new = lambda: Solver(mms_problem(case, n))     # noqa: E731
    ref_solver = new()
    ref, wall = timed_run(ref_solver, dt=cfg["dt_ref"], t_end=t_end)
    xr = ref.states[-1]
    us = ref_solver.layout.slice("u")
    scale = float(np.abs(xr[us]).max())
    out = {"n": n, "dofs": ref_solver.layout.size, "t_end": t_end,
           "reference": run_record(ref_solver, ref, wall, dt=cfg["dt_ref"]), "runs": []}

    def measure(label, **opts):
        s = new()
        res, w = timed_run(s, t_end=t_end, **opts)
        exact = res.errors(case)
        rec = run_record(s, res, w, label=label,
                         time_error=block_difference(res.states[-1], xr, [us]),
                         u_s_L2_exact=float(exact["u_s"]["L2"]),
                         p_A_L2_exact=float(exact["p_A"]["L2"]),
                         **{k: v for k, v in opts.items() if k in ("dt", "rtol")})
        out["runs"].append(rec)
        print(f"  {label:<34s} {rec['steps']:6d} {rec['rejected']:5d} {rec['newton']:7d} "
              f"{w:8.1f} {rec['time_error']['max']:11.3e} {rec['time_error']['rms']:11.3e} "
              f"{rec['u_s_L2_exact']:11.3e}", flush=True)
        return rec

    print(f"1. mms, n = {n} ({out['dofs']} dofs), t_end = {t_end:g} s; time error against "
          f"constant dt = {cfg['dt_ref']:g} s ({wall:.0f} s)")
    print(f"  {'run':<34s} {'steps':>6s} {'rej':>5s} {'solves':>7s} {'wall s':>8s} "
          f"{'u max':>11s} {'u rms':>11s} {'u_s L2 ex':>11s}")
    const = measure(f"constant dt = {cfg['dt']:g}", dt=cfg["dt"])
    adaptive = dict(dt=cfg["dt_ref"], adaptive=True)
    errs = []
    for tol in cfg["tols"]:
        rec = measure(f"adaptive rtol = {tol:g}", rtol=tol, atol={"u": tol * scale},
                      **adaptive)
        errs.append(rec["time_error"]["max"])
    tol = interpolated_tolerance(cfg["tols"], errs, const["time_error"]["max"])
    rec = measure(f"adaptive rtol = {tol:.3g} (match)", rtol=tol, atol={"u": tol * scale},
                  **adaptive)
    out["matched"] = {"rtol": tol, "time_error_ratio": rec["time_error"]["max"]
                      / const["time_error"]["max"],
                      "steps_ratio": const["steps"] / rec["steps"],
                      "newton_ratio": const["newton"] / rec["newton"],
                      "wall_ratio": const["wall_s"] / rec["wall_s"]}
    return out


# -- part 2 ------------------------------------------------------------------------------
def part_inclusion(cfg):
    t_end, mu = cfg["t_end"], cfg["mu_S"]
    pb = inclusion.inclusion_problem(mu, **cfg["mesh"])

    def run(**opts):
        s = Solver(pb)
        res, w = timed_run(s, t_end=t_end, **inclusion.inclusion_time_options(opts, t_end))
        return s, res, w

    s, ref, wall = run(dt=cfg["dt_ref"])
    xr = ref.states[-1]
    us = s.layout.slice("u")
    nr = jump_norms(ref.jumps("S"))
    out = {"mu_S": mu, "dofs": s.layout.size, "t_end": t_end, "mesh": {
        k: (list(v) if isinstance(v, tuple) else v) for k, v in cfg["mesh"].items()},
        "reference": run_record(s, ref, wall, dt=cfg["dt_ref"], norms=nr), "runs": []}
    print(f"2. inclusion, mu_S = {mu:g}, {out['dofs']} dofs, t_end = {t_end:g} s; time "
          f"error against constant dt = {cfg['dt_ref']:g} s ({wall:.0f} s)")
    print(f"  {'run':<34s} {'steps':>6s} {'rej':>5s} {'solves':>7s} {'wall s':>8s} "
          f"{'[[vflt.t]]':>11s} {'[[p]]':>11s} {'u max':>11s}")
    runs = [(f"constant dt = {dt:g}", {"dt": dt}) for dt in cfg["dts"]]
    runs += [(f"adaptive rtol = {tol:g}", {"dt": 1e-3, "adaptive": True, "rtol": tol})
             for tol in cfg["tols"]]
    for label, opts in runs:
        s, res, w = run(**opts)
        nn = jump_norms(res.jumps("S"))
        rel = {k: float(abs(nn[k] - nr[k]) / abs(nr[k])) for k in ("vflt_t", "p")}
        rec = run_record(s, res, w, label=label, norms=nn, jump_error=rel,
                         u_error=block_difference(res.states[-1], xr, [us]),
                         **{k: v for k, v in opts.items() if k in ("dt", "rtol")})
        out["runs"].append(rec)
        print(f"  {label:<34s} {rec['steps']:6d} {rec['rejected']:5d} {rec['newton']:7d} "
              f"{w:8.1f} {rel['vflt_t']:11.3e} {rel['p']:11.3e} "
              f"{rec['u_error']['max']:11.3e}", flush=True)
    return out


# -- part 3 ------------------------------------------------------------------------------
def part_terzaghi(cfg):
    prm = terzaghi.parameters()
    Tc = prm.T_c
    out = {"rows": cfg["rows"], "T_c": Tc, "runs": []}
    print(f"3. Terzaghi, {cfg['rows']} rows, to T_c = {Tc:g} s; errors against the series "
          "(max over t/T_c = 0.01, 0.1, 1)")
    print(f"  {'run':<34s} {'steps':>6s} {'rej':>5s} {'solves':>7s} {'wall s':>8s} "
          f"{'p err/p0':>10s} {'s err/s_inf':>12s}")
    runs = [(f"constant dt = T_c/{k}", {"dt": Tc / k}) for k in cfg["fractions"]]
    runs += [(f"adaptive rtol = {tol:g}, order <= {mo}",
              {"dt": 1e-4 * Tc, "adaptive": True, "rtol": tol,
               "atol": {"u": tol * prm.s_inf}, "max_order": mo})
             for tol in cfg["tols"] for mo in cfg["orders"]]
    for label, opts in runs:
        dt = opts.pop("dt")
        kw = {"output_times": [d * Tc for d in terzaghi.DECADES]} if opts else {}
        r = terzaghi.run_terzaghi(dt, Tc, n=cfg["rows"], **kw, **opts)
        errs = terzaghi.max_errors(r)
        ep = max(v[0] for v in errs.values())
        es = max(v[1] for v in errs.values())
        rec = {"label": label, "steps": r["steps"], "rejected": r["rejections"],
               "newton": r["newton_iterations"], "wall_s": r["wall_s"], "p_error": ep,
               "s_error": es, "errors": {str(k): list(v) for k, v in errs.items()},
               "dt": dt, **{k: v for k, v in opts.items() if k in ("rtol", "max_order")}}
        if r["step_history"] is not None:
            rec["summary"] = step_summary(r["step_history"])
        out["runs"].append(rec)
        print(f"  {label:<34s} {rec['steps']:6d} {rec['rejected']:5d} {rec['newton']:7d} "
              f"{rec['wall_s']:8.1f} {ep:10.2e} {es:12.2e}", flush=True)
    return out


# -- part 4 ------------------------------------------------------------------------------
def part_orders(cfg, case):
    n, t_end = cfg["n"], cfg["t_end"]
    new = lambda: Solver(mms_problem(case, n))     # noqa: E731
    s = new()
    ref, wall = timed_run(s, dt=cfg["dt_ref"], t_end=t_end)
    xr = ref.states[-1]
    L = s.layout
    us = [L.slice("u")]
    vs = [L.slice(b) for b in L.fields if L.parse(b)[0] == "v"]
    scale = float(np.abs(xr[us[0]]).max())
    out = {"n": n, "t_end": t_end, "dt_ref": cfg["dt_ref"], "given": [], "adaptive": []}
    print(f"4. orders, paper case n = {n}, t_end = {t_end:g} s; time error against constant "
          f"BDF2 dt = {cfg['dt_ref']:g} s")
    print(f"  given constant steps: {'order':>5s} {'dt':>9s} {'u max':>11s} {'v max':>11s}")
    for k in cfg["orders"]:
        for dt in cfg["dts"]:
            rec = {"order": k, "dt": dt}
            try:
                res, w = timed_run(new(), time_steps=(dt,) * int(round(t_end / dt)),
                                   t_end=t_end, max_order=k)
                rec.update(u=block_difference(res.states[-1], xr, us)["max"],
                           v=block_difference(res.states[-1], xr, vs)["max"], wall_s=w)
            except Exception as exc:        # noqa: BLE001 - an unstable run: record it
                rec.update(u=None, v=None, failed=f"{type(exc).__name__}: {str(exc)[:200]}")
            out["given"].append(rec)
            u = "failed" if rec["u"] is None else f"{rec['u']:.3e}"
            v = "" if rec["v"] is None else f"{rec['v']:.3e}"
            print(f"  {'':21s} {k:5d} {dt:9.3g} {u:>11s} {v:>11s}", flush=True)
    print(f"  adaptive: {'max order':>9s} {'rtol':>8s} {'steps':>6s} {'rej':>5s} "
          f"{'solves':>7s} {'wall s':>8s} {'u max':>11s} {'v max':>11s}")
    for mo in cfg["max_orders"]:
        for tol in cfg["tols"]:
            sv = new()
            res, w = timed_run(sv, dt=cfg["dt_ref"], t_end=t_end, adaptive=True, rtol=tol,
                               atol={"u": tol * scale}, max_order=mo)
            rec = run_record(sv, res, w, max_order=mo, rtol=tol,
                             u=block_difference(res.states[-1], xr, us)["max"],
                             v=block_difference(res.states[-1], xr, vs)["max"])
            out["adaptive"].append(rec)
            print(f"  {'':10s} {mo:9d} {tol:8.0e} {rec['steps']:6d} {rec['rejected']:5d} "
                  f"{rec['newton']:7d} {w:8.1f} {rec['u']:11.3e} {rec['v']:11.3e}",
                  flush=True)
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", default=None, help="default benchmarks/results/adaptive.json "
                   "(--quick: out/quick/adaptive.json)")
    p.add_argument("--parts", nargs="+", default=["mms", "inclusion", "terzaghi", "orders"],
                   choices=["mms", "inclusion", "terzaghi", "orders"])
    p.add_argument("--quick", action="store_true", help="tiny meshes, short times (seconds)")
    a = p.parse_args(argv)
    cfg = QUICK if a.quick else FULL
    if a.json is None:
        a.json = str(QUICK_DIR / "adaptive.json") if a.quick else \
            "benchmarks/results/adaptive.json"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        case = mms.load("cjg-two-squares")
    out = {"quick": a.quick, "complete": False, "settings": cfg,
           "machine": {"python": platform.python_version(), "numpy": np.__version__,
                       "platform": platform.platform(), "cpus": os.cpu_count()}}
    t0 = time.perf_counter()
    parts = {"mms": lambda c: part_mms(c, case), "inclusion": part_inclusion,
             "terzaghi": part_terzaghi, "orders": lambda c: part_orders(c, case)}
    for name in a.parts:
        out[name] = parts[name](cfg[name])
        write_json(a.json, out)
    out["complete"] = True
    out["machine"]["total_wall_s"] = time.perf_counter() - t0
    write_json(a.json, out)
    print(f"wrote {a.json}")


if __name__ == "__main__":
    main()
