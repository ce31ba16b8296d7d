"""What the commands of :mod:`skporo.cli` share: exit codes, the argument parser and its
number types, the options of several commands (checkpoints, limits, adaptive steps,
tasks) and the dt(t) figure of ``--adaptive``."""

from __future__ import annotations

import argparse
import math
import re

from ..progress import log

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


# -- options of several commands ------------------------------------------------------
def add_common(s, dt=True):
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


def add_tasks(s, what):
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


def add_adaptive(s, atol_default, field="u", what="adaptive BDF steps; --dt is then "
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


def plot_step_sizes(args, series, title):
    """With ``--adaptive`` and ``--plot``: the dt(t) figure of the runs ``series`` (label
    -> step records) next to the study's figure (:func:`skporo.post.steps.plot_steps`)."""
    if not args.adaptive:
        return
    from ..post.steps import plot_steps, steps_plot_path

    path = steps_plot_path(args.plot)
    plot_steps({k: v for k, v in series.items() if v}, path, title)
    log.info("wrote %s", path)
