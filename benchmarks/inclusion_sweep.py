"""The interface-viscosity study (`subsec: Role of interface viscosity`) at full size.

    python benchmarks/inclusion_sweep.py --json benchmarks/results/inclusion.json
    python benchmarks/inclusion_sweep.py --quick [--json PATH] [--plot PATH]   # seconds

1. The mu_S sweep on the default mesh (h = L/16, L/128 along the interface, boundary-layer
   ring 1.5e-4 m thick with 1e-5 m first cells) with straight-sided triangles and with
   curved isoparametric ones: jumps along the arc length, their L2 norms and the
   roughness of the profiles (`skporo.studies.inclusion.roughness`).
2. The time step: the sweep's end points rerun at dt = 1e-3 s (the sweep uses --dt).
3. The wiggles of [[p]]: mu_S = 1e5 on isotropic interface refinement (L/64 ... L/256, no
   ring) against the ring (L/64, L/128), at --dt-rough.
Prints tables, writes JSON (after every part, "complete": false until the end) and PNGs.

``--quick``: the same three parts on a coarse mesh without the ring (h = L/4, L/16 along
the circle), mu_S = 1 and 1e6, two steps of 1e-3 s (t = 2e-3 s; --dt, --dt-rough and
--t-end as given), one time-step check, two meshes in part 3 (L/8, L/16 along the circle,
no ring); default outputs in ``out/quick/`` (git-ignored, so the committed results stay).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from skporo.io import write_json
from skporo.studies import inclusion
from skporo.studies.inclusion import LAYER, L, roughness, run_inclusion

MUS = [1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6]
QUICK_DIR = Path(__file__).parents[1] / "out" / "quick"
#: --quick: mu_S values, mesh (h, h_circle along the circle, no ring), part-2 mu_S values
#: and part-3 meshes (h_circle, layer)
QUICK = {"mus": [1e0, 1e6], "mesh": {"h": L / 4, "h_circle": L / 16, "layer": None},
         "dt_check": (1e6,), "rough": [(L / 8, None), (L / 16, None)]}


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
    p.add_argument("--json", default=None,
                   help="default benchmarks/results/inclusion.json (--quick: out/quick/)")
    p.add_argument("--plot", default=None,
                   help="default benchmarks/results/inclusion.png (--quick: out/quick/)")
    p.add_argument("--t-end", type=float, default=None, help="default 0.1 (--quick: 2e-3)")
    p.add_argument("--dt", type=float, default=None,
                   help="time step of the sweeps [s] (default 5e-3; --quick: 1e-3)")
    p.add_argument("--dt-rough", type=float, default=None,
                   help="time step of part 3 [s] (default 1e-2; --quick: 1e-3)")
    p.add_argument("--parts", type=int, nargs="+", default=[1, 2, 3])
    p.add_argument("--quick", action="store_true",
                   help="a tiny run in seconds: coarse mesh, two mu_S, two steps")
    a = p.parse_args(argv)
    q = a.quick
    results = QUICK_DIR if q else Path("benchmarks/results")
    if a.json is None:
        a.json = str(results / "inclusion.json")
    if a.plot is None:
        a.plot = str(results / "inclusion.png")
    if a.t_end is None:
        a.t_end = 2e-3 if q else 0.1
    if a.dt is None:
        a.dt = 1e-3 if q else 5e-3
    if a.dt_rough is None:
        a.dt_rough = 1e-3 if q else 1e-2
    mus = QUICK["mus"] if q else MUS
    sweep_mesh = QUICK["mesh"] if q else {"h": L / 16}   # part 1
    check_mesh = QUICK["mesh"] if q else {}   # part 2
    rough_mesh = {"h": QUICK["mesh"]["h"]} if q else {}   # part 3 (h_circle, layer: its own)
    out = {"complete": False, "sweeps": {}, "dt_check": [], "roughness_study": []}
    if q:
        out["quick"] = True
    t0 = time.perf_counter()
    if 1 in a.parts:
        for order in (1, 2):
            sw = inclusion.run(mus, dt=a.dt, t_end=a.t_end, progress=False, order=order,
                               **sweep_mesh)
            out["sweeps"][str(order)] = sw
            print(f"sweep, order {order}: {sw['wall_s']:.1f} s, {sw['runs'][0]['dofs']} dofs")
            for r in sw["runs"]:
                print(f"  mu_S = {r['mu_S']:8.0e}: ||[[v_flt.t]]|| = {r['norms']['vflt_t']:.4e}, "
                      f"||[[p]]|| = {r['norms']['p']:.4e}, ||[[v_flt.n]]|| = "
                      f"{r['norms']['vflt_n']:.2e}, roughness p {r['roughness']['p']:.2e}")
            inclusion.plot(sw, a.plot if order == 1 else a.plot.replace(".png", "_curved.png"))
            write_json(a.json, out)
    if 2 in a.parts:
        for mu in QUICK["dt_check"] if q else (1e3, 1e6):
            r = _run(mu, 1e-3, a.t_end, order=1, **check_mesh)
            out["dt_check"].append(r)
            print(f"dt = 1e-3: mu_S = {mu:.0e}: {r['norms']} ({r['wall_s']:.0f} s)")
            write_json(a.json, out)
    if 3 in a.parts:
        meshes = QUICK["rough"] if q else [(L / 64, None), (L / 128, None), (L / 256, None),
                                           (L / 64, LAYER), (L / 128, LAYER)]
        for hc, layer in meshes:
            r = _run(1e5, a.dt_rough, a.t_end, h_circle=hc, layer=layer, order=1,
                     **rough_mesh)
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
