"""The ``skporo`` command line: the paper's studies.

Every anticipated failure ends with one line ``skporo: error: ...`` on stderr (the
traceback only with ``--debug``) and an exit code (``docs/failure.md``):

* ``0`` success;
* ``2`` bad input: option values, case files, output paths, a missing optional
  dependency, problem data that are not finite, I/O errors;
* ``3`` solver failure (Newton did not converge down to the minimum step, ``J <= 0``)
  or a study whose errors are not finite (its JSON is written first, with ``null``);
* ``130`` interrupted (Ctrl-C, SIGINT): finished levels are in the JSON (marked
  ``"complete": false``) and, with ``--checkpoint DIR``, the run continues with
  ``--resume DIR``;
* ``1`` an unexpected internal error (a bug: please report it with ``--debug``).
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import re
import sys
from pathlib import Path

from .progress import configure_logging, log

EXIT_INPUT, EXIT_SOLVER, EXIT_INTERRUPTED, EXIT_INTERNAL = 2, 3, 130, 1
SOLVERS = ("auto", "pardiso", "pardiso-mixed", "superlu", "krylov")


class UsageError(Exception):
    """A command-line usage error (argparse's, as one line)."""


class StudyFailed(Exception):
    """The study ran but its result is unusable (non-finite errors): exit 3."""


class ArgumentParser(argparse.ArgumentParser):
    """One-line errors; ``-1e-3`` is a (negative) number, not an option."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self._negative_number_matcher = re.compile(
            r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|nan)$", re.IGNORECASE)

    def error(self, message):
        raise UsageError(f"{message} (see '{self.prog} --help')")


def _number(desc, lo=None, lo_open=True, integer=False):
    def parse(text):
        try:
            v = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {desc}") from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
        if lo is not None and (v <= lo if lo_open else v < lo):
            raise argparse.ArgumentTypeError(f"{text!r} is not {desc}")
        return v
    parse.__name__ = desc
    return parse


positive = _number("a number > 0", 0.0)
nonnegative = _number("a number >= 0", 0.0, lo_open=False)
finite = _number("a finite number")
positive_int = _number("an integer >= 1", 0, integer=True)


# -- checks before any solve -------------------------------------------------------------
def _check_outputs(args):
    """Every output path of the command is usable (before any solve)."""
    from .io import check_output_dir, check_output_file, figure_formats
    from .post.steps import steps_plot_path

    files = {}
    if getattr(args, "json", None):
        files["--json"] = check_output_file(args.json, "--json")
    if getattr(args, "plot", None):
        files["--plot"] = check_output_file(args.plot, "--plot", formats=figure_formats())
        if getattr(args, "adaptive", False):
            files["the dt(t) figure"] = check_output_file(
                steps_plot_path(args.plot), "--plot (its dt(t) figure)")
    if len(set(files.values())) < len(files):
        raise ValueError(" and ".join(files) + " name the same file")
    if getattr(args, "vtu", None):
        from .post.output import check_vtu_directory

        check_vtu_directory(args.vtu, what="--vtu")   # the study checks its frames' names
    if getattr(args, "series", None):
        check_output_dir(args.series, "--series")


def _check_solver(name):
    if name in ("pardiso", "pardiso-mixed"):
        try:
            importlib.import_module("pypardiso")
        except ImportError:
            raise ImportError(f"--solver {name} needs pypardiso (pip install "
                              "'skporo[fast]')", name="pypardiso") from None


def _check_limits(args, elements, dim, what, size=None, steps=None):
    """The size and time limits of :mod:`skporo.limits` (before any mesh is built): the
    estimated memory of ``elements`` elements and, if given, ``steps`` fixed steps;
    ``--allow-large`` lifts them."""
    from .limits import check_memory, check_steps

    allow = args.allow_large
    check_memory(elements, dim, getattr(args, "solver", "auto"), what, "--allow-large", allow,
                 size)
    if steps is not None:
        check_steps(steps, f"--dt {args.dt:g} and --t-end {args.t_end:g}", "--allow-large",
                    allow)


def _checkpoint_dir(args, command, params):
    """``(directory, resume)`` from ``--checkpoint`` / ``--resume`` (validated), or
    ``(None, False)``. A new checkpoint directory must not hold a checkpointed study
    already; a resumed one must hold one of this ``command`` with equal ``params``
    (the mms study compares its own parameters,
    :func:`skporo.studies.verification.read_manifest`)."""
    from .io import check_output_dir
    from .studies.verification import MANIFEST, read_manifest

    ck, res = getattr(args, "checkpoint", None), getattr(args, "resume", None)
    if res is not None:
        if ck is not None and Path(ck).resolve() != Path(res).resolve():
            raise ValueError("--resume DIR keeps checkpointing in DIR; do not give a "
                             "different --checkpoint")
        d = Path(res)
        if not d.is_dir():
            raise ValueError(f"--resume {str(d)!r}: no such directory")
        check_output_dir(d, "--resume")
        man = read_manifest(d)
        if man.get("command", "mms") != command:
            raise ValueError(f"--resume {str(d)!r} holds a {man.get('command')!r} study, "
                             f"not {command!r}")
        if params is not None:
            for k, v in params.items():
                if man.get("params", {}).get(k) != v:
                    raise ValueError(f"--resume: the study in {str(d)!r} was started with "
                                     f"{k} = {man['params'].get(k)!r}, not {v!r}; repeat "
                                     "its options")
        return d, True
    if ck is None:
        return None, False
    d = Path(ck)
    check_output_dir(d, "--checkpoint")
    if d.is_dir() and ((d / MANIFEST).exists() or any(d.glob("*.npz"))):
        raise ValueError(f"--checkpoint {str(d)!r} already holds a checkpointed study: "
                         "continue it with --resume DIR, or choose an empty directory")
    return d, False


def _write_manifest(d, command, params, complete):
    from .studies.verification import write_manifest

    d.mkdir(parents=True, exist_ok=True)
    write_manifest(d, {"command": command, "params": params, "complete": complete})


#: First step [s] and final time [s] of ``skporo channel --adaptive`` (the start-up from
#: rest; the flow develops on the viscous time ``rho_f h^2 / mu`` ~ 1e-5 s).
CHANNEL_DT, CHANNEL_T_END = 1e-8, 1e3


#: Options that only make sense with another: option -> (its attribute, the options it
#: needs, their attributes, its default once they are given). Given without them, they are
#: refused (never silently ignored); their defaults are None so that "given" is known.
REQUIRES = {
    "--rtol": ("rtol", "--adaptive", ("adaptive",), 1e-4),
    "--atol-u": ("atol_u", "--adaptive", ("adaptive",), None),
    "--atol-v": ("atol_v", "--adaptive", ("adaptive",), None),
    "--error-per": ("error_per", "--adaptive", ("adaptive",), "step"),
    "--max-order": ("max_order", "--adaptive", ("adaptive",), 2),
    "--checkpoint-every": ("checkpoint_every", "--checkpoint or --resume",
                           ("checkpoint", "resume"), 10),
    "--scheduler": ("scheduler", "--tasks", ("tasks",), "local"),
    "--workers": ("workers", "--tasks", ("tasks",), 2),
}


def _check_requires(args):
    """Refuse an option of :data:`REQUIRES` given without the options it needs
    (``ValueError`` naming both); then fill in the defaults of those not given."""
    for opt, (attr, needs, attrs, default) in REQUIRES.items():
        if not hasattr(args, attr):
            continue
        if getattr(args, attr) is None:
            setattr(args, attr, default)
        elif not any(getattr(args, a, None) for a in attrs):
            raise ValueError(f"{opt}: only used with {needs}; add it or drop {opt}")


def _time_options(args, dt, t_end, field="u"):
    """The adaptive :class:`~skporo.solver.SolverOptions` of ``--adaptive``, ``--rtol``,
    ``--atol-u`` (or ``--atol-v``: ``field``), ``--error-per``, ``--max-order``
    (validated; ``ValueError`` naming the option), or None without ``--adaptive``.
    First :func:`_check_requires`: those options (and ``--checkpoint-every``,
    ``--scheduler``, ``--workers``) are refused without the option they need."""
    _check_requires(args)
    if not args.adaptive:
        return None
    from .solver import SolverOptions

    if getattr(args, "checkpoint", None) or getattr(args, "resume", None):
        raise ValueError("--checkpoint and --resume: not available with --adaptive")
    atol = getattr(args, f"atol_{field}")
    opts = {"adaptive": True, "rtol": args.rtol,
            "atol": None if atol is None else {field: atol},
            "error_per": args.error_per, "max_order": args.max_order}
    try:
        SolverOptions(dt=dt, t_end=t_end, **opts).validate()
    except ValueError as exc:
        names = {"dt": "--dt", "t_end": "--t-end", "rtol": "--rtol", "atol": f"--atol-{field}",
                 "max_order": "--max-order", "error_per": "--error-per"}
        msg = str(exc)
        for k, v in names.items():
            msg = msg.replace(f"SolverOptions.{k}", v)
        raise ValueError(msg) from None
    return opts


def _plot_steps(args, series, title):
    """With ``--adaptive`` and ``--plot``: the dt(t) figure of the runs ``series`` (label
    -> step records) next to the study's figure (:func:`skporo.post.steps.plot_steps`)."""
    if not args.adaptive:
        return
    from .post.steps import plot_steps, steps_plot_path

    path = steps_plot_path(args.plot)
    plot_steps({k: v for k, v in series.items() if v}, path, title)
    log.info("wrote %s", path)


# -- commands ----------------------------------------------------------------------------
def cmd_mms(args) -> int:
    import mms

    from .io import write_json
    from .limits import stacked_elements
    from .solver import steps_of
    from .studies import verification as study

    case = mms.load(args.case, no_cache=args.no_cache)   # errors name the case first
    if getattr(case, "from_cache", False):
        log.info("using the cached derivation %s (--no-cache derives it again)",
                 case.cache_path)
    time_options = _time_options(args, args.dt, args.t_end)
    steps = steps_of(args.dt, args.t_end, ("--dt", "--t-end")) if time_options is None \
        else None
    _check_levels(args.levels)
    g, n = case.spec.geometry, max(args.levels)
    z = g.get("z", (0.0, g["x"][1] - g["x"][0])) if case.spec.dim == 3 else None
    _check_limits(args, stacked_elements(g["x"], g["y"], n, z=z), case.spec.dim,
                  f"--levels {n}", f"n = {n}", steps)
    _check_solver(args.solver)
    _check_outputs(args)
    tasks_dir = _check_tasks(args, ("--vtu", "--series", "--checkpoint", "--resume"))
    ckdir, resume = _checkpoint_dir(args, "mms", None)

    def on_level(res):
        if args.json:
            write_json(args.json, res.to_json())

    args.solving = True
    if tasks_dir is not None:
        from .studies import sweeps

        tasks = sweeps.level_tasks(args.case, args.levels, args.dt, args.t_end,
                                   args.diagonal, time_options=time_options)
        res = sweeps.level_study(tasks, sweeps.run_tasks(
            tasks, tasks_dir, args.scheduler, args.workers, progress=not args.quiet))
    else:
        res = study.run(case, levels=args.levels, dt=args.dt, t_end=args.t_end,
                        linear_solver=args.solver, progress=not args.quiet,
                        vtu_dir=args.vtu, diagonal=args.diagonal, on_level=on_level,
                        checkpoint_dir=ckdir, checkpoint_every=args.checkpoint_every,
                        resume=resume, time_options=time_options, series_dir=args.series)
    print(study.format_table(res, fmt=args.format))
    if args.json:
        write_json(args.json, res.to_json())
        log.info("wrote %s", args.json)
    if args.plot:
        study.plot(res, args.plot)
        log.info("wrote %s", args.plot)
        _plot_steps(args, {f"n = {lv.n}": lv.steps for lv in res.levels},
                    f"{case.name}: adaptive BDF, rtol = {args.rtol:g}")
    bad = res.nonfinite()
    if bad:
        raise StudyFailed("non-finite errors: " + ", ".join(
            f"n = {n} {f} {q}" for n, f, q in bad[:6]) + (" ..." if len(bad) > 6 else "")
            + (f" (null in {args.json})" if args.json else ""))
    return 0


def _check_levels(levels):
    """``--levels``: each level once (a repeated level would be solved twice and weigh
    twice in the fitted rate; two equal levels give a slope 0/0)."""
    dup = sorted({n for i, n in enumerate(levels) if n in levels[:i]})
    if dup:
        raise ValueError(f"--levels {' '.join(map(str, levels))}: level "
                         f"{', '.join(map(str, dup))} given more than once; give distinct "
                         "levels")


def cmd_channel(args) -> int:
    from .io import write_json
    from .limits import LimitError
    from .solver import checkpointing
    from .studies import channel as study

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
    _check_limits(args, elements, 2, f"--n {args.n}, --h-interface {args.h_interface}, "
                  f"--grading-ratio {args.grading_ratio:g}")
    if not args.adaptive and (args.dt is not None or args.t_end is not None):
        raise ValueError("--dt and --t-end set the adaptive start-up run (with --adaptive); "
                         "without it the study takes one BDF1 step of 1e3 s to the steady "
                         "state")
    dt = CHANNEL_DT if args.dt is None else args.dt
    t_end = CHANNEL_T_END if args.t_end is None else args.t_end
    time_options = _time_options(args, dt, t_end, field="v")
    if time_options is not None:
        time_options.update(dt=dt, t_end=t_end, error_fields=("v",))
    _check_outputs(args)
    params = {k: getattr(args, k) for k in ("H", "eta", "delta", "gamma", "n",
                                            "h_interface", "grading_ratio")}
    ckdir, resume = _checkpoint_dir(args, "channel", params)
    if ckdir is not None and not resume:
        _write_manifest(ckdir, "channel", params, False)
    args.solving = True
    with checkpointing(ckdir, 1, resume) if ckdir is not None else _nothing():
        out = study.run(args.H, args.eta, args.delta, args.gamma, n=args.n,
                        h_interface=h_interface, grading_ratio=args.grading_ratio,
                        progress=not args.quiet, time_options=time_options)
    if ckdir is not None:
        _write_manifest(ckdir, "channel", params, True)
    if args.json:
        write_json(args.json, out)
        log.info("wrote %s", args.json)
    if args.plot:
        study.plot(out, args.plot)
        log.info("wrote %s", args.plot)
        _plot_steps(args, {f"H={c['H']:g} eta={c['eta']:g} delta={c['delta']:g}":
                           c.get("steps") for c in out["cases"]},
                    f"channel start-up: adaptive BDF, rtol = {args.rtol:g}")
    return 0


def cmd_inclusion(args) -> int:
    from .solver import checkpointing, steps_of

    try:
        importlib.import_module("gmsh")
    except ImportError as exc:
        raise ImportError(f"the inclusion study meshes with gmsh, which is not usable here "
                          f"({exc}); install it with pip install 'skporo[gmsh]'",
                          name="gmsh") from None
    from .io import write_json
    from .limits import check_size, inclusion_elements, short
    from .studies import inclusion as study

    time_options = _time_options(args, args.dt, args.t_end)
    steps = steps_of(args.dt, args.t_end, ("--dt", "--t-end")) if time_options is None \
        else None
    if args.layer and args.no_layer:
        raise ValueError("--layer and --no-layer exclude each other")
    h = args.h if args.h is not None else study.L / 16
    hc = args.h_circle if args.h_circle is not None else study.H_CIRCLE
    layer = None if args.no_layer else tuple(args.layer) if args.layer else study.LAYER
    sizes = {"--h": h, "--h-circle": hc, "--layer (first cell)": layer and layer[1]}
    for opt, v in sizes.items():
        if v is not None:
            check_size(v, study.L, f"{opt} {v:g}")
    elements = inclusion_elements(study.L, None, h, hc, layer)
    _check_limits(args, elements, 2, f"--h {h:g}, --h-circle {hc:g}",
                  f"about {short(elements)} elements", steps)
    _check_solver(args.solver)
    _check_outputs(args)
    tasks_dir = _check_tasks(args, ("--vtu", "--checkpoint", "--resume"))
    params = {"mu_s": args.mu_s, "h": h, "h_circle": hc, "layer": layer and list(layer),
              "order": args.order, "dt": args.dt, "t_end": args.t_end}
    ckdir, resume = _checkpoint_dir(args, "inclusion", params)
    if ckdir is not None and not resume:
        _write_manifest(ckdir, "inclusion", params, False)
    args.solving = True
    if tasks_dir is not None:
        from .studies import sweeps

        tasks = sweeps.inclusion_tasks(args.mu_s, h, args.dt, args.t_end, hc,
                                       False if layer is None else layer, args.order,
                                       time_options)
        out = sweeps.inclusion_sweep(tasks, sweeps.run_tasks(
            tasks, tasks_dir, args.scheduler, args.workers, progress=not args.quiet))
    else:
        with (checkpointing(ckdir, args.checkpoint_every, resume) if ckdir is not None
              else _nothing()):
            out = study.run(args.mu_s, h=h, dt=args.dt, t_end=args.t_end,
                            linear_solver=args.solver, progress=not args.quiet,
                            vtu_dir=args.vtu, h_circle=hc, layer=layer, order=args.order,
                            time_options=time_options)
    if ckdir is not None:
        _write_manifest(ckdir, "inclusion", params, True)
    print(f"{'mu_S [Pa s/m]':>14} {'||[[v_flt.t]]||':>16} {'||[[p]]||':>12} "
          f"{'||[[v_flt.n]]||':>16}")
    for r in out["runs"]:
        n = r["norms"]
        print(f"{r['mu_S']:14.3g} {n['vflt_t']:16.4e} {n['p']:12.4e} {n['vflt_n']:16.4e}")
    print(f"sweep: {out['wall_s']:.1f} s")
    if args.json:
        write_json(args.json, out)
        log.info("wrote %s", args.json)
    if args.plot:
        study.plot(out, args.plot)
        log.info("wrote %s", args.plot)
        _plot_steps(args, {f"mu_S = {r['mu_S']:g}": r.get("steps") for r in out["runs"]},
                    f"inclusion: adaptive BDF, rtol = {args.rtol:g}")
    return 0


class _nothing:
    def __enter__(self):
        return None

    def __exit__(self, *exc):
        return False


def _add_common(s, dt=True):
    """Options every study command has: checkpoints, --debug."""
    s.add_argument("--checkpoint", metavar="DIR",
                   help="write checkpoints to DIR (created; must not hold a study yet): "
                   "a killed run loses at most the steps since the last checkpoint")
    s.add_argument("--resume", metavar="DIR",
                   help="continue the checkpointed study in DIR (same options): finished "
                   "levels/runs are skipped, the one in progress continues")
    if dt:
        s.add_argument("--checkpoint-every", type=positive_int, default=None, metavar="N",
                       help="with --checkpoint or --resume: steps between checkpoints "
                       "(default 10; always after the last)")
    s.add_argument("--allow-large", action="store_true",
                   help="go beyond the size and time limits: estimated memory above this "
                   "machine's, more than 1e6 steps (skporo.limits, docs/failure.md)")
    s.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                   help="show the traceback of a failure")


def _add_tasks(s, what):
    """``--tasks DIR``, ``--scheduler``, ``--workers``: the study as independent tasks
    (:mod:`skporo.studies.sweeps`)."""
    s.add_argument("--tasks", metavar="DIR",
                   help=f"run each {what} as an independent task writing DIR/<task>.json "
                   "as soon as it finishes; the same command again resumes (finished "
                   "tasks are not rerun)")
    s.add_argument("--scheduler", default=None, metavar="WHERE",
                   help="with --tasks: 'local' (a Dask LocalCluster, default), 'serial' "
                   "(this process), or a Dask scheduler address (tcp://host:8786)")
    s.add_argument("--workers", type=positive_int, default=None,
                   help="with --tasks --scheduler local: worker processes (default 2)")


def _check_tasks(args, excluded):
    """``--tasks`` excludes per-run outputs and checkpoints (each task writes its own
    result); ``--scheduler``/``--workers`` need it."""
    if not getattr(args, "tasks", None):
        return None
    for opt in excluded:
        if getattr(args, opt.lstrip("-").replace("-", "_"), None):
            raise ValueError(f"{opt}: not available with --tasks")
    return args.tasks


def _add_adaptive(s, atol_default, field="u", what="adaptive BDF steps; --dt is then "
                  "the first step"):
    """``--adaptive``, ``--rtol``, ``--atol-u`` (or ``--atol-v``), ``--error-per``,
    ``--max-order`` (docs/time.md)."""
    s.add_argument("--adaptive", action="store_true", help=f"{what} (docs/time.md); with "
                   "--plot also the dt(t) figure, <plot>_steps.<suffix>")
    s.add_argument("--rtol", type=positive, default=None,
                   help="with --adaptive: relative local-error tolerance (default 1e-4)")
    unit = "u_s [m]" if field == "u" else "v_f [m/s]"
    s.add_argument(f"--atol-{field}", type=positive, default=None,
                   help=f"with --adaptive: absolute tolerance of {unit} (default: "
                   f"{atol_default})")
    s.add_argument("--error-per", choices=("step", "unit step"), default=None,
                   help="with --adaptive: bound the error per step (default) or per unit step")
    s.add_argument("--max-order", type=int, choices=range(1, 6), default=None, metavar="K",
                   help="with --adaptive: highest BDF order, 1 to 5 (default 2; orders above "
                   "2 are not A-stable and measured unstable on the paper's case at tight "
                   "tolerances, docs/time.md)")


def build_parser():
    from . import __version__

    p = ArgumentParser(prog="skporo", description="Large-deformation poroelastic flow "
                       "across permeable interfaces (Costanzo, Jannesari, Ghitti).",
                       epilog="exit codes: 0 success, 2 bad input, 3 solver failure, "
                       "130 interrupted (docs/failure.md)")
    p.add_argument("--version", action="version", version=f"skporo {__version__}")
    p.add_argument("--debug", action="store_true", help="show the traceback of a failure")
    p.add_argument("-v", "--verbose", action="count", default=0,
                   help="debug messages of the library (logger 'skporo') on stderr")
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("mms", help="manufactured-solution convergence study",
                       description="Convergence study on an mms case (the paper's by default): "
                       "relative L2 and H1-semi errors at t_end and observed rates.")
    s.add_argument("--case", default="cjg-two-squares", help="mms case name or TOML file")
    s.add_argument("--levels", type=positive_int, nargs="+", default=[8, 16, 32],
                   help="divisions per L (default: 8 16 32; the paper: 8 16 32 64 128)")
    s.add_argument("--dt", type=positive, default=1e-3, help="time step [s] (default 1e-3)")
    s.add_argument("--t-end", type=positive, default=0.1,
                   help="final time [s], a whole number of steps (default 0.1)")
    s.add_argument("--solver", default="auto", choices=SOLVERS,
                   help="linear solver: auto (Pardiso; mixed precision from 2e5 unknowns), "
                   "pardiso, pardiso-mixed (single-precision factors), superlu, krylov "
                   "(GMRES, block preconditioner)")
    s.add_argument("--diagonal", default="sw-ne", choices=("sw-ne", "nw-se"),
                   help="cell diagonals along (1, 1) (sw-ne, default) or (1, -1) (nw-se)")
    s.add_argument("--json", help="write levels, errors, rates and timings as JSON (after "
                   "every level, \"complete\": false until the end)")
    s.add_argument("--plot", help="write the convergence figure (.png, .pdf, .svg, ...)")
    s.add_argument("--vtu", help="directory for VTU output of the final state per level")
    s.add_argument("--series", metavar="DIR", help="directory for ParaView time series "
                   "(PVD + quadratic VTU, exact and error fields), one per level")
    s.add_argument("--format", choices=("text", "markdown", "csv"), default="text",
                   help="results table: aligned text, a markdown pipe table, or csv with "
                   "exact numbers (default: %(default)s)")
    s.add_argument("--no-cache", action="store_true",
                   help="derive a TOML case again instead of using the derivation cache "
                   "(~/.cache/skporo/mms, or $SKPORO_CACHE_DIR/mms; also SKPORO_NO_CACHE=1)")
    s.add_argument("--quiet", action="store_true", help="no progress or info on stderr")
    _add_adaptive(s, "rtol times the largest |u_s|")
    _add_tasks(s, "level")
    _add_common(s)
    s.set_defaults(func=cmd_mms)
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
    _add_adaptive(s, "rtol times the velocity scale G h2^2 / mu_f", field="v",
                  what="the start-up from rest to --t-end with adaptive BDF steps instead "
                  "of one BDF1 step to the steady state; the error is measured on v_f")
    s.add_argument("--dt", type=positive, default=None,
                   help=f"with --adaptive: first step [s] (default {CHANNEL_DT:g})")
    s.add_argument("--t-end", type=positive, default=None,
                   help=f"with --adaptive: final time [s] (default {CHANNEL_T_END:g})")
    _add_common(s, dt=False)
    s.set_defaults(func=cmd_channel)
    s = sub.add_parser("inclusion", help="role of interface viscosity: circular inclusion",
                       description="Square with a circular inclusion: jumps of the "
                       "tangential filtration velocity and of the pressure along the "
                       "interface, and their L2 norms, for each mu_S.")
    s.add_argument("--mu-s", type=nonnegative, nargs="+",
                   default=[1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6],
                   help="interface viscosities [Pa s/m]")
    s.add_argument("--h", type=positive, help="mesh size away from the interface [m] "
                   "(default L/16)")
    s.add_argument("--h-circle", type=positive, help="mesh size on the interface [m] "
                   "(default L/128)")
    s.add_argument("--layer", type=positive, nargs=2, metavar=("THICKNESS", "FIRST"),
                   help="boundary-layer ring on both sides of the circle: thickness and first "
                   "cell [m] (default 1.5e-4 1e-5)")
    s.add_argument("--no-layer", action="store_true", help="no boundary-layer ring")
    s.add_argument("--order", type=int, choices=(1, 2), default=1,
                   help="geometry: 1 straight-sided triangles (default), 2 curved "
                   "(isoparametric quadratic)")
    s.add_argument("--dt", type=positive, default=1e-3, help="time step [s] (default 1e-3)")
    s.add_argument("--t-end", type=positive, default=0.1, help="final time [s] (default 0.1)")
    s.add_argument("--solver", default="auto", choices=SOLVERS,
                   help="linear solver: auto, pardiso, pardiso-mixed, superlu, krylov "
                   "(default auto)")
    s.add_argument("--json", help="write jumps along the arc length and norms as JSON")
    s.add_argument("--plot", help="write the paper's two figures (.png, .pdf, .svg, ...)")
    s.add_argument("--vtu", help="directory for VTU output of the final state per mu_S")
    s.add_argument("--quiet", action="store_true", help="no progress or info on stderr")
    _add_adaptive(s, "rtol times the top displacement at --t-end")
    _add_tasks(s, "mu_S")
    _add_common(s)
    s.set_defaults(func=cmd_inclusion)
    from .runfile import add_run_command

    add_run_command(sub)
    s = sub.add_parser("sweep", help="many run files as independent tasks (Dask)",
                       description="Solve each run file (docs/runfile.md) as an independent "
                       "task, on a Dask cluster or one after another; each writes its own "
                       "outputs and DIR/<file stem>.json; the same command resumes.")
    s.add_argument("files", metavar="FILE", nargs="+", help="run files (TOML)")
    s.add_argument("--set", metavar="TABLE.KEY=VALUE", action="append", default=[],
                   help="override a value of every run file (repeatable)")
    s.add_argument("--json", help="write the runs' summaries as JSON")
    s.add_argument("--quiet", action="store_true", help="no progress or info on stderr")
    _add_tasks(s, "run file")
    s.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                   help="show the traceback of a failure")
    s.set_defaults(func=cmd_sweep)
    return p


def cmd_sweep(args) -> int:
    from .io import write_json
    from .runfile import load_run, parse_set
    from .studies import sweeps

    overrides = parse_set(args.set)
    if not args.tasks:
        raise ValueError("--tasks DIR: skporo sweep needs a directory for the task results")
    _check_requires(args)
    outputs = [load_run(f, overrides=overrides, quiet=True).output.directory
               for f in args.files]       # every file validated before any solve
    tasks = sweeps.run_file_tasks(args.files, overrides, outputs, args.tasks)
    args.solving = True
    out = sweeps.run_file_sweep(tasks, sweeps.run_tasks(
        tasks, args.tasks, args.scheduler, args.workers, progress=not args.quiet))
    for key, r in out.items():
        print(f"{key}: t = {r['summary']['times'][-1]:.6g} s; wrote {r['output_directory']}")
    if args.json:
        write_json(args.json, out)
        log.info("wrote %s", args.json)
    return 0


def _oserror(exc: OSError) -> str:
    if exc.filename is not None and exc.strerror:
        return f"{exc.strerror}: {exc.filename!r}"
    return str(exc)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        args = build_parser().parse_args(argv)
    except UsageError as exc:
        print(f"skporo: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except SystemExit as exc:   # --help, --version
        return exc.code if isinstance(exc.code, int) else 0
    debug = getattr(args, "debug", False)
    from .io import is_writer

    writer = is_writer()     # under mpirun: rank 0 reports and writes, the others are quiet
    configure_logging(verbosity=getattr(args, "verbose", 0),
                      quiet=getattr(args, "quiet", False) or not writer)
    if not writer:
        sys.stdout = open(os.devnull, "w")  # kept for the life of the process

    def fail(code, msg):
        if debug:
            raise
        print(f"skporo: error: {msg}", file=sys.stderr)
        return code

    from mms.pipes import quiet_broken_pipe

    from .solver import DataError, NewtonError

    try:
        with quiet_broken_pipe():      # skporo mms --format csv | head: the study goes on
            return args.func(args)
    except KeyboardInterrupt:
        d = getattr(args, "resume", None) or getattr(args, "checkpoint", None)
        hint = (f"; continue with the same command and --resume {d}" if d else "")
        if getattr(args, "json", None):
            hint += f"; finished levels/runs are in {args.json}" if args.command == "mms" \
                else ""
        return fail(EXIT_INTERRUPTED, "interrupted" + hint)
    except DataError as exc:
        return fail(EXIT_INPUT, str(exc))
    except NewtonError as exc:
        return fail(EXIT_SOLVER, f"solver failed: {exc}")
    except StudyFailed as exc:
        return fail(EXIT_SOLVER, str(exc))
    except ImportError as exc:
        return fail(EXIT_INPUT, f"missing optional dependency: {exc}")
    except OSError as exc:
        return fail(EXIT_INPUT, _oserror(exc))
    except (ValueError, KeyError, json.JSONDecodeError) as exc:
        return fail(EXIT_INPUT, str(exc))
    except Exception as exc:   # noqa: BLE001 - a bug: one line, --debug for the traceback
        return fail(EXIT_INTERNAL, f"internal error: {type(exc).__name__}: {exc} (run with "
                    "--debug for the traceback)")


if __name__ == "__main__":
    sys.exit(main())
