"""``skporo channel``: Poiseuille flow over a rigid porous layer, analytic profiles and
the finite element solution (:mod:`skporo.studies.channel`; docs/channel.md)."""

from __future__ import annotations

from contextlib import nullcontext

from ..progress import log
from .checkpoints import checkpoint_dir, write_study_manifest
from .checks import adaptive_options, check_limits, check_outputs
from .common import add_adaptive, add_common, finite, plot_step_sizes, positive, positive_int

#: First step [s] and final time [s] of ``skporo channel --adaptive`` (the start-up from
#: rest; the flow develops on the viscous time ``rho_f h^2 / mu`` ~ 1e-5 s).
CHANNEL_DT, CHANNEL_T_END = 1e-8, 1e3


def add_command(sub) -> None:
    """Add the command to the subcommands ``sub`` of :func:`skporo.cli.build_parser`."""
    s = sub.add_parser("channel", help="Poiseuille flow over a rigid porous layer",
                       description="The classic problem: analytic profiles (paper, Hou et "
                       "al.) and the finite element solution.")
    s.add_argument("--H", type=positive, nargs="+", default=[1.0, 0.25],
                   help="channel to layer height ratios h1/h2 (default: 1 0.25)")
    s.add_argument("--eta", type=positive, nargs="+", default=[1.0, 2.0],
                   help="viscosity ratios mu_B/mu_f of the layer (default: 1 2)")
    s.add_argument("--delta", type=positive, nargs="+", default=[0.01, 0.1, 0.5],
                   help="Brinkman lengths sqrt(kappa/phi)/h2 (default: 0.01 0.1 0.5)")
    s.add_argument("--gamma", type=positive, default=1000.0,
                   help="interface parameter gamma of the analytic solution (default 1000)")
    s.add_argument("--n", type=positive_int, default=8, help="FE cells across Lx = h2/4 (4n "
                   "across h2 on a uniform mesh)")
    s.add_argument("--h-interface", default="auto",
                   help="height [m] of the rows next to the interface and the layer's wall "
                   "(graded mesh); 'auto' (default): 1/16 of the Brinkman length delta*h2; "
                   "'none': uniform rows")
    s.add_argument("--grading-ratio", type=finite, default=1.1,
                   help="largest ratio of neighbouring row heights when graded (default 1.1)")
    s.add_argument("--json", help="write the sampled profiles and differences as JSON")
    s.add_argument("--plot", help="write the paper-like figure (.png, .pdf, .svg, ...)")
    s.add_argument("--quiet", action="store_true", help="no progress or info on stderr")
    add_adaptive(s, "rtol times the velocity scale G h2^2 / mu_f", field="v",
                 what="the start-up from rest to --t-end with adaptive BDF steps instead "
                 "of one BDF1 step to the steady state; the error is measured on v_f")
    s.add_argument("--dt", type=positive, default=None,
                   help=f"with --adaptive: first step [s] (default {CHANNEL_DT:g})")
    s.add_argument("--t-end", type=positive, default=None,
                   help=f"with --adaptive: final time [s] (default {CHANNEL_T_END:g})")
    add_common(s, dt=False)
    s.set_defaults(func=cmd_channel)


def cmd_channel(args) -> int:
    """``skporo channel``: check every option, run the study, print, write; exit code."""
    from ..io import write_json
    from ..limits import LimitError
    from ..solver import checkpointing
    from ..studies import channel as study

    h_interface = study.parse_h_interface(args.h_interface)
    if not 1 < args.grading_ratio <= study.MAX_GRADING_RATIO:
        raise ValueError(f"--grading-ratio {args.grading_ratio:g} must be > 1 and <= "
                         f"{study.MAX_GRADING_RATIO:g} (above it the uniform row counts set "
                         "the rows, and the mesh would not have the ratio asked for)")
    try:
        elements = study.study_elements(args.H, args.eta, args.delta, args.gamma, args.n,
                                        h_interface, args.grading_ratio)
    except LimitError as exc:
        msg = str(exc).removeprefix("h_interface: ")
        raise LimitError(f"--h-interface {args.h_interface}: {msg}") from None
    check_limits(args, elements, 2, f"--n {args.n}, --h-interface {args.h_interface}, "
                 f"--grading-ratio {args.grading_ratio:g}")
    if not args.adaptive and (args.dt is not None or args.t_end is not None):
        raise ValueError("--dt and --t-end set the adaptive start-up run (with --adaptive); "
                         "without it the study takes one BDF1 step of 1e3 s to the steady "
                         "state")
    dt = CHANNEL_DT if args.dt is None else args.dt
    t_end = CHANNEL_T_END if args.t_end is None else args.t_end
    time_options = adaptive_options(args, dt, t_end, field="v")
    if time_options is not None:
        time_options.update(dt=dt, t_end=t_end, error_fields=("v",))
    check_outputs(args)
    params = {k: getattr(args, k) for k in ("H", "eta", "delta", "gamma", "n",
                                            "h_interface", "grading_ratio")}
    ckdir, resume = checkpoint_dir(args, "channel", params)
    if ckdir is not None and not resume:
        write_study_manifest(ckdir, "channel", params, False)
    args.solving = True
    with checkpointing(ckdir, 1, resume) if ckdir is not None else nullcontext():
        out = study.run(args.H, args.eta, args.delta, args.gamma, n=args.n,
                        h_interface=h_interface, grading_ratio=args.grading_ratio,
                        progress=not args.quiet, time_options=time_options)
    if ckdir is not None:
        write_study_manifest(ckdir, "channel", params, True)
    if args.json:
        write_json(args.json, out)
        log.info("wrote %s", args.json)
    if args.plot:
        study.plot(out, args.plot)
        log.info("wrote %s", args.plot)
        plot_step_sizes(args, {f"H={c['H']:g} eta={c['eta']:g} delta={c['delta']:g}":
                               c.get("steps") for c in out["cases"]},
                        f"channel start-up: adaptive BDF, rtol = {args.rtol:g}")
    return 0
