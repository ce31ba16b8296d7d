"""The ``skporo`` command line: the paper's studies."""

from __future__ import annotations

import argparse
import sys


def cmd_mms(args) -> int:
    import mms

    from .io import write_json
    from .study import format_table, plot_study, run_study

    case = mms.load(args.case)   # errors name the case before any long work
    if any(n < 1 for n in args.levels):
        raise ValueError(f"--levels must be positive integers, got {args.levels}")
    res = run_study(case, levels=args.levels, dt=args.dt, t_end=args.t_end,
                    linear_solver=args.solver, progress=not args.quiet, vtu_dir=args.vtu,
                    diagonal=args.diagonal)
    print(format_table(res))
    if args.json:
        write_json(args.json, res.to_json())
        print(f"wrote {args.json}")
    if args.plot:
        plot_study(res, args.plot)
        print(f"wrote {args.plot}")
    return 0


def cmd_channel(args) -> int:
    from .channel import channel_figure
    from .channel_fem import channel_study, parse_h_interface
    from .io import write_json

    h_interface = parse_h_interface(args.h_interface)
    if not args.grading_ratio > 1:
        raise ValueError("--grading-ratio must be > 1")
    for name in ("H", "eta", "delta"):
        if any(v <= 0 for v in getattr(args, name)):
            raise ValueError(f"--{name} values must be positive")
    if args.gamma <= 0:
        raise ValueError("--gamma must be positive")
    out = channel_study(args.H, args.eta, args.delta, args.gamma, n=args.n,
                        h_interface=h_interface, grading_ratio=args.grading_ratio,
                        progress=not args.quiet)
    if args.json:
        write_json(args.json, out)
        print(f"wrote {args.json}")
    if args.plot:
        fem = {(c["H"], c["eta"], c["delta"]): (c["fem"]["Z"], c["fem"]["V"])
               for c in out["cases"]}
        channel_figure(args.H, args.eta, args.delta, args.gamma, args.plot, fem=fem)
        print(f"wrote {args.plot}")
    return 0


def cmd_inclusion(args) -> int:
    from .inclusion import H_CIRCLE, LAYER, L, plot_sweep, sweep
    from .io import write_json

    if any(m < 0 for m in args.mu_s):
        raise ValueError("--mu-s values must be >= 0")
    h = args.h if args.h is not None else L / 16
    hc = args.h_circle if args.h_circle is not None else H_CIRCLE
    if not (h > 0 and hc > 0):
        raise ValueError("--h and --h-circle must be positive")
    layer = None if args.no_layer else tuple(args.layer) if args.layer else LAYER
    out = sweep(args.mu_s, h=h, dt=args.dt, t_end=args.t_end, linear_solver=args.solver,
                progress=not args.quiet, vtu_dir=args.vtu, h_circle=hc, layer=layer,
                order=args.order)
    print(f"{'mu_S [Pa s/m]':>14} {'||[[v_flt.t]]||':>16} {'||[[p]]||':>12} {'||[[v_flt.n]]||':>16}")
    for r in out["runs"]:
        n = r["norms"]
        print(f"{r['mu_S']:14.3g} {n['vflt_t']:16.4e} {n['p']:12.4e} {n['vflt_n']:16.4e}")
    print(f"sweep: {out['wall_s']:.1f} s")
    if args.json:
        write_json(args.json, out)
        print(f"wrote {args.json}")
    if args.plot:
        plot_sweep(out, args.plot)
        print(f"wrote {args.plot}")
    return 0


def build_parser():
    p = argparse.ArgumentParser(prog="skporo", description="Large-deformation poroelastic flow "
                                "across permeable interfaces (Costanzo, Jannesari, Ghitti).")
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("mms", help="manufactured-solution convergence study",
                       description="Convergence study on an mms case (the paper's by default): "
                       "relative L2 and H1-semi errors at t_end and observed rates.")
    s.add_argument("--case", default="cjg-two-squares", help="mms case name or TOML file")
    s.add_argument("--levels", type=int, nargs="+", default=[8, 16, 32],
                   help="divisions per L (default: 8 16 32; the paper: 8 16 32 64 128)")
    s.add_argument("--dt", type=float, default=1e-3, help="time step [s] (default 1e-3)")
    s.add_argument("--t-end", type=float, default=0.1, help="final time [s] (default 0.1)")
    s.add_argument("--solver", default="auto", help="linear solver: auto, pardiso, superlu")
    s.add_argument("--diagonal", default="sw-ne", choices=("sw-ne", "nw-se"),
                   help="cell diagonals along (1, 1) (sw-ne, default) or (1, -1) (nw-se)")
    s.add_argument("--json", help="write levels, errors, rates and timings as JSON")
    s.add_argument("--plot", help="write the convergence figure (PNG)")
    s.add_argument("--vtu", help="directory for VTU output of the final state per level")
    s.add_argument("--quiet", action="store_true", help="no progress output")
    s.set_defaults(func=cmd_mms)
    s = sub.add_parser("channel", help="Poiseuille flow over a rigid porous layer",
                       description="The classic problem: analytic profiles (paper, Hou et "
                       "al.) and the finite element solution.")
    s.add_argument("--H", type=float, nargs="+", default=[1.0, 0.25], help="h1/h2")
    s.add_argument("--eta", type=float, nargs="+", default=[1.0, 2.0])
    s.add_argument("--delta", type=float, nargs="+", default=[0.01, 0.1, 0.5])
    s.add_argument("--gamma", type=float, default=1000.0)
    s.add_argument("--n", type=int, default=8, help="FE cells across Lx = h2/4 (4n across h2 "
                   "on a uniform mesh)")
    s.add_argument("--h-interface", default="auto",
                   help="height [m] of the rows next to the interface and the layer's wall "
                   "(graded mesh); 'auto' (default): 1/16 of the Brinkman length delta*h2; "
                   "'none': uniform rows")
    s.add_argument("--grading-ratio", type=float, default=1.1,
                   help="largest ratio of neighbouring row heights when graded (default 1.1)")
    s.add_argument("--json", help="write the sampled profiles and differences as JSON")
    s.add_argument("--plot", help="write the paper-like figure (PNG)")
    s.add_argument("--quiet", action="store_true")
    s.set_defaults(func=cmd_channel)
    s = sub.add_parser("inclusion", help="role of interface viscosity: circular inclusion",
                       description="Square with a circular inclusion: jumps of the "
                       "tangential filtration velocity and of the pressure along the "
                       "interface, and their L2 norms, for each mu_S.")
    s.add_argument("--mu-s", type=float, nargs="+", default=[1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6],
                   help="interface viscosities [Pa s/m]")
    s.add_argument("--h", type=float, help="mesh size away from the interface [m] (default L/16)")
    s.add_argument("--h-circle", type=float, help="mesh size on the interface [m] (default L/128)")
    s.add_argument("--layer", type=float, nargs=2, metavar=("THICKNESS", "FIRST"),
                   help="boundary-layer ring on both sides of the circle: thickness and first "
                   "cell [m] (default 1.5e-4 1e-5)")
    s.add_argument("--no-layer", action="store_true", help="no boundary-layer ring")
    s.add_argument("--order", type=int, choices=(1, 2), default=1,
                   help="geometry: 1 straight-sided triangles (default), 2 curved "
                   "(isoparametric quadratic)")
    s.add_argument("--dt", type=float, default=1e-3)
    s.add_argument("--t-end", type=float, default=0.1)
    s.add_argument("--solver", default="auto")
    s.add_argument("--json", help="write jumps along the arc length and norms as JSON")
    s.add_argument("--plot", help="write the paper's two figures (PNG)")
    s.add_argument("--vtu", help="directory for VTU output of the final state per mu_S")
    s.add_argument("--quiet", action="store_true")
    s.set_defaults(func=cmd_inclusion)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, KeyError) as exc:
        print(f"skporo: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
