"""The interface-viscosity study in 3D (issue #15): a ball of radius L/4 in a cube
(:mod:`skporo.studies.inclusion3d`). One run per mu_S on one gmsh mesh; the L2 norms over
the current sphere of the jumps of the tangential and normal filtration velocity and of
the pressure at t_end. Printed as a table and written as JSON.

    python benchmarks/inclusion3d_sweep.py --mu-s 1 1e2 1e4 1e6 --json out/sphere.json
    python benchmarks/inclusion3d_sweep.py --quick
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from skporo.studies.inclusion import L
from skporo.studies.inclusion3d import sphere_sweep


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mu-s", type=float, nargs="+", default=[1.0, 1e2, 1e4, 1e6])
    ap.add_argument("--h", type=float, default=L / 6, help="mesh size away from the sphere [m]")
    ap.add_argument("--h-sphere", type=float, default=L / 12, help="mesh size on it [m]")
    ap.add_argument("--dt", type=float, default=1e-3)
    ap.add_argument("--t-end", type=float, default=0.02)
    ap.add_argument("--quick", action="store_true", help="two mu_S, a coarse mesh, 2 steps")
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    if args.quick:
        args.mu_s, args.h, args.h_sphere, args.t_end = [1.0, 1e6], L / 3, L / 4, 2 * args.dt
    out = sphere_sweep(args.mu_s, h=args.h, h_sphere=args.h_sphere, dt=args.dt,
                       t_end=args.t_end)
    out["quick"] = args.quick
    print(f"{out['elements']} tetrahedra, {out['runs'][0]['dofs']} dofs, t = {args.t_end:g} s")
    print(f"{'mu_S [Pa s/m]':>14} {'||[[v_flt]]_t||':>16} {'||[[p]]||':>12} "
          f"{'||[[v_flt.n]]||':>16} {'wall [s]':>9}")
    for r in out["runs"]:
        n = r["norms"]
        print(f"{r['mu_S']:14.3g} {n['vflt_t']:16.4e} {n['p']:12.4e} {n['vflt_n']:16.4e} "
              f"{r['wall_s']:9.1f}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=2) + "\n")
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
