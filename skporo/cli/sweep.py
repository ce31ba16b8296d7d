"""``skporo sweep``: many run files (docs/runfile.md) as independent tasks, on a Dask
cluster or one after another (:mod:`skporo.studies.sweeps`)."""

from __future__ import annotations

import argparse

from ..progress import log
from .checks import check_requires
from .common import add_tasks


def add_command(sub) -> None:
    """Add the command to the subcommands ``sub`` of :func:`skporo.cli.build_parser`."""
    s = sub.add_parser("sweep", help="many run files as independent tasks (Dask)",
                       description="Solve each run file (docs/runfile.md) as an independent "
                       "task, on a Dask cluster or one after another; each writes its own "
                       "outputs and DIR/<file stem>.json; the same command resumes.")
    s.add_argument("files", metavar="FILE", nargs="+", help="run files (TOML)")
    s.add_argument("--set", metavar="TABLE.KEY=VALUE", action="append", default=[],
                   help="override a value of every run file (repeatable)")
    s.add_argument("--json", help="write the runs' summaries as JSON")
    s.add_argument("--quiet", action="store_true", help="no progress or info on stderr")
    add_tasks(s, "run file")
    s.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                   help="show the traceback of a failure")
    s.set_defaults(func=cmd_sweep)


def cmd_sweep(args) -> int:
    """``skporo sweep``: validate every run file, then solve each as a task; exit
    code."""
    from ..io import write_json
    from ..runfile import load_run, parse_set
    from ..studies import sweeps

    overrides = parse_set(args.set)
    if not args.tasks:
        raise ValueError("--tasks DIR: skporo sweep needs a directory for the task results")
    check_requires(args)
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
