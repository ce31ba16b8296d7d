"""A scaling model of the petsc backend from measured runs (issue #13), on paper.

Reads ``benchmarks/results/mpi.json`` (``bench_mpi.py``: the paper case at n = 64 and 128
on the serial backend and on 1 and 2 MPI ranks) and ``benchmarks/results/3d.json``
(``bench_3d.py``: cjg-two-cubes), fits the model below and prints its predictions for the
paper's case at n = 256 and for a 3D problem of 1e7 dofs on 64 ranks.

Model (per time step, P ranks, N dofs); each line is an assumption:

* assembly (residuals and Jacobians) is element-local: ``t_a = a N / (P e_a)``, with the
  parallel efficiency ``e_a`` measured from 1 to 2 ranks;
* a sparse LU (MUMPS, nested dissection) costs ``f N^1.5`` in 2D and ``f N^2`` in 3D per
  factorization, its factors take ``m N log2 N`` (2D) or ``m N^(4/3)`` (3D) bytes; its
  parallel efficiency drops by the measured 1-to-2-rank factor at every doubling of P,
  ``e_f(P) = min(1, e_f)^log2(P)`` (an extrapolation of two points; a superlinear
  two-rank measurement counts as 1);
* a solve (two triangular solves) costs ``s N log2 N`` (2D) or ``s N^(4/3)`` (3D), with
  the same kind of efficiency;
* Newton needs the measured solves and factorizations per step at the finest level (they
  do not grow with n here: 2.55 and 2.75 solves per step at n = 64 and 128);
* memory per rank = replicated part (mesh, layout, state vectors: ``r N``) + distributed
  part / P, the two separated from the 1- and 2-rank peak RSS.

    python benchmarks/scaling_model.py [--mpi benchmarks/results/mpi.json]
                                       [--three-d benchmarks/results/3d.json] [--json out]
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _runs(mpi):
    return {(r["n"], r["backend"], r["ranks"]): r for r in mpi["results"]}


def fit_2d(mpi):
    """Model constants from the largest level measured at 1 and 2 ranks."""
    runs = _runs(mpi)
    n = max(k[0] for k in runs if k[1] == "petsc" and k[2] == 2)
    one, two = runs[(n, "petsc", 1)], runs[(n, "petsc", 2)]
    steps = round(mpi["t_end"] / mpi["dt"])
    N = one["dofs"]
    asm1 = one["per_rank"][0]["assembly_s"] / steps
    asm2 = max(q["assembly_s"] for q in two["per_rank"]) / steps
    fac1 = one["factor_s"] / one["factorizations"]
    fac2 = two["factor_s"] / two["factorizations"]
    solves = one["solves_per_step"] * steps
    sol1, sol2 = one["solve_s"] / solves, two["solve_s"] / solves
    rss1 = one["per_rank"][0]["peak_rss_mb"]
    rss2 = sum(q["peak_rss_mb"] for q in two["per_rank"]) / 2
    dist = 2 * (rss1 - rss2)                  # MB, split over the ranks
    rep = rss1 - dist                         # MB, on every rank
    return {"n": n, "N": N, "steps": steps,
            "a": asm1 / N, "e_a": asm1 / (2 * asm2),
            "f": fac1 / N**1.5, "e_f": fac1 / (2 * fac2),
            "s": sol1 / (N * math.log2(N)), "e_s": sol1 / (2 * sol2),
            "solves_per_step": one["solves_per_step"],
            "factorizations_per_step": one["factorizations"] / steps,
            "rep_mb_per_dof": rep / N, "dist_mb_per_dof": dist / (N * math.log2(N))}


def _efficiency(e, P):
    """Efficiency at P ranks from the measured 1-to-2-rank efficiency ``e`` (capped at 1:
    a superlinear two-rank measurement is not extrapolated)."""
    return min(1.0, e) ** math.log2(P) if P > 1 else 1.0


def predict_2d(c, N, P):
    def eff(e):
        return _efficiency(e, P)
    t_a = c["a"] * N / (P * eff(c["e_a"]))
    t_f = c["f"] * N**1.5 / (P * eff(c["e_f"])) * c["factorizations_per_step"]
    t_s = c["s"] * N * math.log2(N) / (P * eff(c["e_s"])) * c["solves_per_step"]
    mem = c["rep_mb_per_dof"] * N + c["dist_mb_per_dof"] * N * math.log2(N) / P
    return {"N": N, "P": P, "step_s": t_a + t_f + t_s, "assembly_s": t_a,
            "factor_s": t_f, "solve_s": t_s, "mb_per_rank": mem}


def fit_3d(three):
    """3D constants from the finest level of ``bench_3d.py`` (one process)."""
    lv = max(three["levels"], key=lambda v: v["n"])
    steps = round(three["t_end"] / three["dt"])
    N = lv["dofs"]
    solves = lv["solves_per_step"] * steps
    return {"n": lv["n"], "N": N, "a": lv["assembly_s"] / steps / N,
            "f": lv["factor_s"] / lv["factorizations"] / N**2,
            "s": lv["solve_s"] / solves / N ** (4 / 3),
            "mem_mb": lv["peak_rss_mb"], "solves_per_step": lv["solves_per_step"],
            "factorizations_per_step": lv["factorizations"] / steps}


def predict_3d(c3, c2, N, P):
    """3D at N dofs on P ranks, with the 2D parallel efficiencies."""
    def eff(e):
        return _efficiency(e, P)
    t_a = c3["a"] * N / (P * eff(c2["e_a"]))
    t_f = c3["f"] * N**2 / (P * eff(c2["e_f"])) * c3["factorizations_per_step"]
    t_s = c3["s"] * N ** (4 / 3) / (P * eff(c2["e_s"])) * c3["solves_per_step"]
    factors_mb = c3["mem_mb"] * (N / c3["N"]) ** (4 / 3)
    rep_mb = c2["rep_mb_per_dof"] * N * 1.5          # 3-component u, v: more per dof
    return {"N": N, "P": P, "step_s": t_a + t_f + t_s, "assembly_s": t_a, "factor_s": t_f,
            "solve_s": t_s, "mb_per_rank": rep_mb + factors_mb / P}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mpi", default=str(ROOT / "benchmarks/results/mpi.json"))
    ap.add_argument("--three-d", default=str(ROOT / "benchmarks/results/3d.json"))
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    c2 = fit_2d(json.loads(Path(args.mpi).read_text()))
    print(f"fitted on n = {c2['n']} ({c2['N']} dofs): parallel efficiency 1 -> 2 ranks "
          f"assembly {c2['e_a']:.2f}, factorization {c2['e_f']:.2f}, solve {c2['e_s']:.2f}; "
          f"replicated memory {c2['rep_mb_per_dof'] * 1e3:.2f} kB/dof")
    out = {"fit_2d": c2, "paper_n256": [], "three_d": []}
    N256 = 4 * c2["N"]
    print(f"\npaper case, n = 256 ({N256:.3g} dofs), per step (100 steps = x100):")
    print(f"{'ranks':>5} {'step [s]':>9} {'assembly':>9} {'factor':>8} {'solve':>7} "
          f"{'MB/rank':>8} {'100 steps [min]':>16}")
    for P in (1, 2, 4, 8, 16):
        r = predict_2d(c2, N256, P)
        out["paper_n256"].append(r)
        print(f"{P:>5} {r['step_s']:>9.2f} {r['assembly_s']:>9.2f} {r['factor_s']:>8.2f} "
              f"{r['solve_s']:>7.2f} {r['mb_per_rank']:>8.0f} {100 * r['step_s'] / 60:>16.1f}")
    p3 = Path(args.three_d)
    if p3.is_file():
        c3 = fit_3d(json.loads(p3.read_text()))
        out["fit_3d"] = c3
        print(f"\n3D, fitted on cjg-two-cubes n = {c3['n']} ({c3['N']} dofs, serial):")
        print(f"{'dofs':>8} {'ranks':>5} {'step [s]':>10} {'factor':>10} {'MB/rank':>9}")
        for N, P in ((1e6, 8), (1e7, 64)):
            r = predict_3d(c3, c2, N, P)
            out["three_d"].append(r)
            print(f"{N:>8.0e} {P:>5} {r['step_s']:>10.3g} {r['factor_s']:>10.3g} "
                  f"{r['mb_per_rank']:>9.3g}")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2) + "\n")
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
