"""The interface-viscosity study (`subsec: Role of interface viscosity`) at full size.

    python benchmarks/inclusion_sweep.py --json benchmarks/results/inclusion.json

1. The mu_S sweep on the default mesh (h = L/16, L/128 along the interface, boundary-layer
   ring 1.5e-4 m thick with 1e-5 m first cells) with straight-sided triangles and with
   curved isoparametric ones: jumps along the arc length, their L2 norms and the
   roughness of the profiles (`skporo.studies.inclusion.roughness`).
2. The time step: the sweep's end points rerun at dt = 1e-3 s (the sweep uses --dt).
3. The wiggles of [[p]]: mu_S = 1e5 on isotropic interface refinement (L/64 ... L/256, no
   ring) against the ring (L/64, L/128), at --dt-rough.
Prints tables, writes JSON (after every part, "complete": false until the end) and PNGs.
"""

from __future__ import annotations

import argparse
import time

from skporo.io import write_json
from skporo.studies.inclusion import LAYER, L, plot_sweep, roughness, run_inclusion, sweep

MUS = [1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6]


def _run(mu, dt, t_end, **kw):
    t0 = time.perf_counter()
    solver, res, j, norms = run_inclusion(mu, dt=dt, t_end=t_end, **kw)
    return {"mu_S": mu, "dt": dt, "dofs": solver.layout.size, "norms": norms,
            "roughness": {"p": roughness(j, "p"), "vflt_t": roughness(j, "vflt_t")},
            "wall_s": time.perf_counter() - t0, **{k: v for k, v in kw.items()
                                                   if k in ("h_circle", "order")},
            "layer": None if kw.get("layer", LAYER) is None else list(kw.get("layer", LAYER))}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", default="benchmarks/results/inclusion.json")
    p.add_argument("--plot", default="benchmarks/results/inclusion.png")
    p.add_argument("--t-end", type=float, default=0.1)
    p.add_argument("--dt", type=float, default=5e-3, help="time step of the sweeps [s]")
    p.add_argument("--dt-rough", type=float, default=1e-2, help="time step of part 3 [s]")
    p.add_argument("--parts", type=int, nargs="+", default=[1, 2, 3])
    a = p.parse_args(argv)
    out = {"complete": False, "sweeps": {}, "dt_check": [], "roughness_study": []}
    t0 = time.perf_counter()
    if 1 in a.parts:
        for order in (1, 2):
            sw = sweep(MUS, h=L / 16, dt=a.dt, t_end=a.t_end, progress=False, order=order)
            out["sweeps"][str(order)] = sw
            print(f"sweep, order {order}: {sw['wall_s']:.1f} s, {sw['runs'][0]['dofs']} dofs")
            for r in sw["runs"]:
                print(f"  mu_S = {r['mu_S']:8.0e}: ||[[v_flt.t]]|| = {r['norms']['vflt_t']:.4e}, "
                      f"||[[p]]|| = {r['norms']['p']:.4e}, ||[[v_flt.n]]|| = "
                      f"{r['norms']['vflt_n']:.2e}, roughness p {r['roughness']['p']:.2e}")
            plot_sweep(sw, a.plot if order == 1 else a.plot.replace(".png", "_curved.png"))
            write_json(a.json, out)
    if 2 in a.parts:
        for mu in (1e3, 1e6):
            r = _run(mu, 1e-3, a.t_end, order=1)
            out["dt_check"].append(r)
            print(f"dt = 1e-3: mu_S = {mu:.0e}: {r['norms']} ({r['wall_s']:.0f} s)")
            write_json(a.json, out)
    if 3 in a.parts:
        for hc, layer in [(L / 64, None), (L / 128, None), (L / 256, None),
                          (L / 64, LAYER), (L / 128, LAYER)]:
            r = _run(1e5, a.dt_rough, a.t_end, h_circle=hc, layer=layer, order=1)
            out["roughness_study"].append(r)
            print(f"mu_S = 1e5, h_circle = L/{round(L / hc)}, ring {layer}: {r['dofs']} dofs, "
                  f"||[[p]]|| = {r['norms']['p']:.4e}, roughness p {r['roughness']['p']:.2e}, "
                  f"v_flt.t {r['roughness']['vflt_t']:.2e} ({r['wall_s']:.0f} s)")
            write_json(a.json, out)
    out["complete"] = True
    out["wall_s"] = time.perf_counter() - t0
    write_json(a.json, out)
    print(f"wrote {a.json}, {a.plot}")


if __name__ == "__main__":
    main()
