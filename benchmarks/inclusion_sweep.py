"""The interface-viscosity study (`subsec: Role of interface viscosity`) at full size.

    python benchmarks/inclusion_sweep.py --json benchmarks/results/inclusion.json

Runs the mu_S sweep (h = L/16 with L/128 on the interface, dt = 1e-3 s, t = 0.1 s) and a
mesh study of the jump norms at mu_S = 1e3 and 1e6: uniform meshes (h = L/8, L/16, L/32)
and interface-refined ones (h = L/16, h_circle = L/32 ... L/256); prints tables, writes
JSON and PNG.
"""

from __future__ import annotations

import argparse
import time

from skporo.inclusion import L, plot_sweep, run_inclusion, sweep
from skporo.io import write_json


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", default="benchmarks/results/inclusion.json")
    p.add_argument("--plot", default="benchmarks/results/inclusion.png")
    p.add_argument("--t-end", type=float, default=0.1)
    a = p.parse_args(argv)
    mus = [1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6]
    out = sweep(mus, h=L / 16, t_end=a.t_end, progress=False)
    print(f"sweep over {len(mus)} values of mu_S: {out['wall_s']:.1f} s")
    for r in out["runs"]:
        print(f"mu_S = {r['mu_S']:8.0e}: ||[[v_flt.t]]|| = {r['norms']['vflt_t']:.4e}, "
              f"||[[p]]|| = {r['norms']['p']:.4e}, dofs = {r['dofs']}")
    mesh_study = []
    meshes = [(L / 8, None), (L / 16, None), (L / 32, None)] + \
        [(L / 16, L / k) for k in (32, 64, 128, 256)]
    for mu in (1e3, 1e6):
        for h, hc in meshes:
            t0 = time.perf_counter()
            solver, res, j, norms = run_inclusion(mu, h=h, h_circle=hc, t_end=a.t_end)
            mesh_study.append({"mu_S": mu, "h": h, "h_circle": hc, "dofs": solver.layout.size,
                               "norms": norms, "wall_s": time.perf_counter() - t0})
            ref = "uniform" if hc is None else f"h_circle = L/{round(L / hc)}"
            print(f"mu_S = {mu:.0e}, h = L/{round(L / h)}, {ref}: {norms} "
                  f"({solver.layout.size} dofs, {mesh_study[-1]['wall_s']:.1f} s)")
    out["mesh_study"] = mesh_study
    write_json(a.json, out)
    plot_sweep(out, a.plot)
    print(f"wrote {a.json}, {a.plot}")


if __name__ == "__main__":
    main()
