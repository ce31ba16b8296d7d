"""Sweeps: many independent solves as tasks, one after another or on a Dask cluster.

The studies researchers run most are many independent solves: the interface-viscosity
sweep over ``mu_S``, the mesh levels of a convergence study, a list of run files. Each is
a list of :class:`Task` objects; :func:`run_tasks` executes them

* ``scheduler="serial"``: in this process, one after another (the reference);
* ``scheduler="local"``: on a ``dask.distributed.LocalCluster`` of ``workers`` processes
  (one thread each: a solve is not thread-parallel here);
* ``scheduler="tcp://host:8786"`` (any address): on that Dask scheduler's workers, which
  need skporo installed and the sweep directory on a shared file system.

Every task writes its own result, atomically, to ``<directory>/<key>.json`` (with its
parameters, host, process and wall time) on the worker that ran it, as soon as it
finishes: a worker killed mid-sweep, or a driver interrupted, loses only the tasks in
flight. Running the same sweep again into the same directory resumes it: a task whose
result file exists with the same parameters is not rerun; one with other parameters is
an error naming the task and the first differing parameter.

The builders (:func:`inclusion_tasks`, :func:`level_tasks`, :func:`run_file_tasks`) and
combiners (:func:`inclusion_sweep`, :func:`level_study`, :func:`run_file_sweep`) give the
same outputs as the serial studies (:func:`skporo.studies.inclusion.sweep`,
:func:`skporo.studies.verification.run_study`). Needs the ``cluster`` extra
(``pip install 'skporo[cluster]'``: dask.distributed) for any scheduler but ``serial``.
"""

from __future__ import annotations

import json
import os
import re
import socket
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from ..progress import log

#: Format tag of a task's result file.
FORMAT = "skporo-task"


@dataclass(frozen=True)
class Task:
    """One independent solve: ``kind`` (a key of :data:`KINDS`), ``params`` (JSON-able
    keyword arguments of its function) and ``key``, the unique, file-safe name of its
    result file."""

    key: str
    kind: str
    params: dict = field(default_factory=dict)

    def __post_init__(self):
        if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.+-]*", self.key):
            raise ValueError(f"task key {self.key!r}: letters, digits and _ . + - only")
        if self.kind not in KINDS:
            raise ValueError(f"task {self.key!r}: unknown kind {self.kind!r} "
                             f"(use {', '.join(KINDS)})")


# -- task functions (run on the workers) ------------------------------------------------------
def _inclusion(mu_S, h, dt, t_end, h_circle, layer, order, time_options=None):
    from .inclusion import run_record

    return run_record(mu_S, h, dt, t_end, progress=False, h_circle=h_circle,
                      layer=None if layer is None else tuple(layer), order=order,
                      time_options=time_options)


def _level(case, n, dt, t_end, diagonal, geometry_order, time_options=None):
    import mms

    from .verification import run_study

    res = run_study(mms.load(case), levels=[n], dt=dt, t_end=t_end, progress=False,
                    diagonal=diagonal, geometry_order=geometry_order,
                    time_options=time_options)
    return asdict(res.levels[0])


def _run_file(path, output=None, overrides=None):
    from ..runfile import run_file

    res = run_file(path, quiet=True, output=output, overrides=overrides)
    summary = json.loads((res.output_directory / "summary.json").read_text())
    return {"output_directory": str(res.output_directory), "summary": summary}


#: Task kinds: name -> function of the task's params returning a JSON-able result.
KINDS = {"inclusion": _inclusion, "mms-level": _level, "run-file": _run_file}


def execute(task: dict, directory: str) -> str:
    """Run one task (a :class:`Task` as a dict) and write its result file atomically;
    returns the file's path. This is what a worker runs. A task whose result file
    already exists is not rerun: Dask may run a task again when the worker holding its
    result dies, and a finished result must stay as it was."""
    from ..io import jsonable, write_json

    t = Task(**task)
    path = Path(directory) / f"{t.key}.json"
    if finished(t, directory) is not None:
        return str(path)
    t0 = time.perf_counter()
    result = KINDS[t.kind](**t.params)
    write_json(path, {"format": FORMAT, "task": jsonable(asdict(t)), "result": result,
                      "host": socket.gethostname(), "pid": os.getpid(),
                      "wall_s": time.perf_counter() - t0})
    return str(path)


def finished(task: Task, directory) -> dict | None:
    """The record of ``task`` if its result file exists (None if not); ``ValueError`` if
    that file holds another task (other kind or parameters) or is not a result file."""
    from ..io import jsonable

    path = Path(directory) / f"{task.key}.json"
    if not path.is_file():
        return None
    try:
        rec = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"sweep: {path} is not a readable task result ({exc}); remove it "
                         "to rerun the task") from None
    if not isinstance(rec, dict) or rec.get("format") != FORMAT:
        raise ValueError(f"sweep: {path} is not a task result of skporo")
    mine = jsonable(asdict(task))
    if rec["task"]["kind"] != task.kind:
        raise ValueError(f"sweep: {path} holds a {rec['task']['kind']!r} task, not "
                         f"{task.kind!r}; use another directory")
    for k in sorted(set(mine["params"]) | set(rec["task"]["params"])):
        if mine["params"].get(k) != rec["task"]["params"].get(k):
            raise ValueError(f"sweep: task {task.key!r} in {directory} was run with "
                             f"{k} = {rec['task']['params'].get(k)!r}, not "
                             f"{mine['params'].get(k)!r}; use another directory")
    return rec


def run_tasks(tasks, directory, scheduler: str = "serial", workers: int = 2,
              progress: bool = True, on_result=None) -> dict:
    """Execute the unfinished ``tasks`` (see the module docstring); returns ``{key:
    record}`` for every task, in the tasks' order. ``on_result(key, record, client)``
    is called as each task finishes (``client``: the Dask client, or None)."""
    tasks = list(tasks)
    keys = [t.key for t in tasks]
    dup = {k for k in keys if keys.count(k) > 1}
    if dup:
        raise ValueError(f"sweep: task keys not unique: {', '.join(sorted(dup))}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"sweep: workers = {workers!r} must be an integer >= 1")
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    records = {t.key: finished(t, directory) for t in tasks}
    todo = [t for t in tasks if records[t.key] is None]
    if progress:
        log.info("sweep: %d tasks, %d finished before, %d to run (%s)", len(tasks),
                 len(tasks) - len(todo), len(todo), scheduler)
    t0 = time.perf_counter()

    def done(t, client=None):
        records[t.key] = finished(t, directory)
        if progress:
            n = sum(r is not None for r in records.values())
            log.info("sweep: %s done (%d/%d, %.0f s)", t.key, n, len(tasks),
                     time.perf_counter() - t0)
        if on_result is not None:
            on_result(t.key, records[t.key], client)

    if scheduler == "serial":
        for t in todo:
            execute(asdict(t), str(directory))
            done(t)
    elif todo:
        _on_dask(todo, directory, scheduler, workers, done)
    return {k: records[k] for k in keys}


def _on_dask(todo, directory, scheduler, workers, done):
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError as exc:
        raise ImportError("sweeps on Dask need dask.distributed: pip install "
                          "'skporo[cluster]'") from exc
    cluster = None
    if scheduler == "local":
        import logging

        # one thread per worker, BLAS and Pardiso included: the workers share the cores
        one = {v: "1" for v in ("OMP_NUM_THREADS", "MKL_NUM_THREADS",
                                "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS")}
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=":0", silence_logs=logging.CRITICAL,
                               env=one)
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        futures = {client.submit(execute, asdict(t), str(directory.resolve()), pure=False,
                                 key=f"skporo-task-{t.key}-{time.time_ns()}"): t
                   for t in todo}
        for fut in as_completed(list(futures)):
            fut.result()            # a task's exception is raised here, by name
            t = futures.pop(fut)
            fut.release()           # its file is written: the scheduler may forget it
            done(t, client)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


# -- builders and combiners ------------------------------------------------------------------
def inclusion_tasks(mu_S_list, h, dt=1e-3, t_end=0.1, h_circle=None, layer=None, order=1,
                    time_options=None) -> list[Task]:
    """One task per ``mu_S`` [Pa s/m] of the interface-viscosity study, keyed
    ``muS_<value>``; parameters as :func:`skporo.studies.inclusion.sweep`."""
    from .inclusion import H_CIRCLE, LAYER

    hc = H_CIRCLE if h_circle is None else h_circle
    lay = LAYER if layer is None else (None if layer is False else layer)
    return [Task(f"muS_{float(mu):g}", "inclusion",
                 {"mu_S": float(mu), "h": h, "dt": dt, "t_end": t_end, "h_circle": hc,
                  "layer": None if lay is None else list(lay), "order": order,
                  "time_options": time_options})
            for mu in mu_S_list]


def inclusion_sweep(tasks, records) -> dict:
    """The sweep's JSON (as :func:`skporo.studies.inclusion.sweep`) from its records."""
    from .inclusion import sweep_header

    p = tasks[0].params
    out = sweep_header(p["h"], p["dt"], p["t_end"], p["h_circle"], p["layer"], p["order"],
                       p["time_options"])
    out["runs"] = [records[t.key]["result"] for t in tasks]
    out["wall_s"] = sum(records[t.key]["wall_s"] for t in tasks)
    return out


def level_tasks(case: str, levels, dt=1e-3, t_end=0.1, diagonal="sw-ne", geometry_order=2,
                time_options=None) -> list[Task]:
    """One task per mesh level ``n`` of a convergence study of the mms case ``case`` (a
    name or a TOML path), keyed ``n<n>``."""
    return [Task(f"n{int(n)}", "mms-level",
                 {"case": str(case), "n": int(n), "dt": dt, "t_end": t_end,
                  "diagonal": diagonal, "geometry_order": geometry_order,
                  "time_options": time_options})
            for n in levels]


def level_study(tasks, records):
    """The :class:`~skporo.studies.verification.StudyResult` (with rates) of the levels."""
    import mms

    from .verification import Level, StudyResult, rates

    p = tasks[0].params
    res = StudyResult(mms.load(p["case"]).name, p["dt"], p["t_end"], p["diagonal"],
                      p["geometry_order"])
    res.levels = [Level(**records[t.key]["result"]) for t in tasks]
    if len(res.levels) > 1:
        res.rates = rates(res.levels)
    res.complete = True
    return res


def run_file_tasks(files, overrides=None) -> list[Task]:
    """One task per run file, keyed by the file's stem (which must be unique); each
    writes the outputs its ``[output]`` table names."""
    tasks = []
    for f in files:
        p = Path(f)
        if not p.is_file():
            raise FileNotFoundError(f"run file {str(f)!r} does not exist")
        tasks.append(Task(re.sub(r"[^A-Za-z0-9_.+-]", "_", p.stem), "run-file",
                          {"path": str(p.resolve()), "overrides": overrides or None}))
    return tasks


def run_file_sweep(tasks, records) -> dict:
    """``{key: {output_directory, summary}}`` of the run files."""
    return {t.key: records[t.key]["result"] for t in tasks}
