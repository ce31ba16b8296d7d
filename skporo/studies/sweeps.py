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
result file exists with the same parameters and the same inputs is not rerun; one with
other parameters is an error naming the task and the first differing parameter. The
inputs are a digest (:func:`input_digest`) of the kind, the parameters, the skporo
version and the text of the files the task reads (the run file and its mesh file, the
mms case file): a result whose inputs changed (an edited run or case file, another
skporo version) is computed again, and the log says so.

Refused before any solve (``ValueError`` naming them): two tasks with the same result
file, two run files with the same stem, two run files writing the same (or nested)
output directories, a result path that is not a regular file, a Dask scheduler that does
not answer within :data:`CONNECT_TIMEOUT`.

The builders (:func:`inclusion_tasks`, :func:`level_tasks`, :func:`run_file_tasks`) and
combiners (:func:`inclusion_sweep`, :func:`level_study`, :func:`run_file_sweep`) give the
same outputs as the serial studies (:func:`skporo.studies.inclusion.sweep`,
:func:`skporo.studies.verification.run_study`). Needs the ``cluster`` extra
(``pip install 'skporo[cluster]'``: dask.distributed) for any scheduler but ``serial``.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import socket
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

from ..progress import log

#: Format tag of a task's result file.
FORMAT = "skporo-task"

#: Seconds to wait for a Dask scheduler given by address before giving up (before any
#: task is submitted).
CONNECT_TIMEOUT = 5.0


@dataclass(frozen=True)
class Task:
    """One independent solve: ``kind`` (a key of :data:`KINDS`), ``params`` (JSON-able
    keyword arguments of its function) and ``key``, the unique, file-safe name of its
    result file. ``inputs``: the digest of its inputs (:func:`input_digest`; filled in
    by :func:`run_tasks`, computed where empty)."""

    key: str
    kind: str
    params: dict = field(default_factory=dict)
    inputs: str = ""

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


def _input_files(task: Task) -> list[Path]:
    """The files a task reads: a run file and the mesh file it names (after the
    overrides), an mms case file (a built-in case's too)."""
    p = task.params
    if task.kind == "run-file":
        from ..runfile import read_toml

        path = Path(p["path"])
        _, d = read_toml(path, p.get("overrides"))
        files = [path]
        mesh = d.get("mesh")
        if isinstance(mesh, dict) and isinstance(mesh.get("file"), str):
            m = Path(mesh["file"])
            files.append(m if m.is_absolute() else path.resolve().parent / m)
        return files
    if task.kind == "mms-level":
        from mms.case import case_path

        return [case_path(p["case"])]
    return []


def input_digest(task: Task) -> str:
    """sha256 (hex) of what a task's result depends on: its kind and parameters, the
    skporo version, and the bytes of the files it reads (:func:`_input_files`; a file
    that is missing counts as such: the task itself then reports it)."""
    from .. import __version__
    from ..io import jsonable

    h = hashlib.sha256()

    def add(label, data: bytes):
        h.update(label.encode() + b"\0" + data + b"\0")

    add("skporo", __version__.encode())
    add("task", json.dumps(jsonable({"kind": task.kind, "params": task.params}),
                           sort_keys=True).encode())
    for f in _input_files(task):
        try:
            add(f"file {f}", Path(f).read_bytes())
        except OSError as exc:
            add(f"file {f}", f"unreadable: {type(exc).__name__}".encode())
    return h.hexdigest()


def _with_inputs(task: Task) -> Task:
    return task if task.inputs else replace(task, inputs=input_digest(task))


def execute(task: dict, directory: str) -> str:
    """Run one task (a :class:`Task` as a dict) and write its result file atomically;
    returns the file's path. This is what a worker runs. A task whose result file
    already exists with the same inputs is not rerun: Dask may run a task again when the
    worker holding its result dies, and a finished result must stay as it was."""
    from ..io import jsonable, write_json

    t = _with_inputs(Task(**task))
    path = Path(directory) / f"{t.key}.json"
    if finished(t, directory) is not None:
        return str(path)
    t0 = time.perf_counter()
    result = KINDS[t.kind](**t.params)
    write_json(path, {"format": FORMAT, "task": jsonable(asdict(t)), "inputs": t.inputs,
                      "result": result, "host": socket.gethostname(), "pid": os.getpid(),
                      "wall_s": time.perf_counter() - t0})
    return str(path)


def finished(task: Task, directory) -> dict | None:
    """The record of ``task`` if its result file exists and was computed from the same
    inputs (:func:`input_digest`); None if not (then the task runs, again); a
    ``ValueError`` if that file holds another task (other kind or parameters) or is not
    a result file."""
    rec = _record(task, directory)
    if rec is None or rec.get("inputs") != _with_inputs(task).inputs:
        return None
    return rec


def _record(task: Task, directory) -> dict | None:
    """The record in ``task``'s result file whatever its inputs (None if there is no
    file); ``ValueError`` as :func:`finished`."""
    from ..io import jsonable

    path = Path(directory) / f"{task.key}.json"
    if not path.is_file():
        return None
    try:
        rec = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"sweep: {path} is not a readable task result ({exc}); remove it "
                         "to rerun the task") from None
    if not isinstance(rec, dict) or rec.get("format") != FORMAT or not isinstance(
            rec.get("task"), dict) or not isinstance(rec["task"].get("params"), dict):
        raise ValueError(f"sweep: {path} is not a task result of skporo")
    mine = jsonable(asdict(task))
    if rec["task"].get("kind") != task.kind:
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
    tasks = [_with_inputs(t) for t in tasks]
    _check_result_paths(tasks, directory)
    records = {t.key: finished(t, directory) for t in tasks}
    todo = [t for t in tasks if records[t.key] is None]
    changed = [t.key for t in todo if _record(t, directory) is not None]
    if progress:
        log.info("sweep: %d tasks, %d finished before, %d to run (%s)", len(tasks),
                 len(tasks) - len(todo), len(todo), scheduler)
        for key in changed:
            log.info("sweep: %s: its inputs changed since its result was written (run or "
                     "case file, mesh file or skporo version): running it again", key)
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


def _check_result_paths(tasks, directory):
    """Every task's result path ``directory/<key>.json`` is absent or a regular file
    (:func:`skporo.io.check_output_file`): a directory there is refused before any
    solve, not found when the result is written."""
    from ..io import check_output_file

    for t in tasks:
        path = directory / f"{t.key}.json"
        if path.exists() or path.is_symlink():
            if not path.is_file():
                check_output_file(path, f"sweep: the result file of task {t.key!r}")


def _connect(Client, scheduler):
    """A Dask client of the scheduler at ``scheduler``, or a ``ValueError`` naming the
    address when none answers within :data:`CONNECT_TIMEOUT` (or what answers is not a
    Dask scheduler: its reply read as a message length gave a ``MemoryError``)."""
    try:
        return Client(scheduler, timeout=CONNECT_TIMEOUT)
    except (OSError, TimeoutError) as exc:
        why = f"no Dask scheduler answered within {CONNECT_TIMEOUT:g} s ({exc})"
    except (ValueError, TypeError) as exc:
        why = f"not a Dask scheduler address ({exc})"
    except Exception as exc:  # noqa: BLE001 - MemoryError, protocol errors: not Dask there
        why = f"what answers there is not a Dask scheduler ({type(exc).__name__})"
    raise ValueError(f"sweep: scheduler {scheduler!r}: {why}; start one (dask scheduler) "
                     "or use 'local' or 'serial'") from None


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
        client = _connect(Client, scheduler)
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


def run_file_tasks(files, overrides=None, outputs=None, directory=None) -> list[Task]:
    """One task per run file, keyed by the file's stem; each writes the outputs its
    ``[output]`` table names.

    ``outputs``: each file's output directory (:func:`skporo.runfile.load_run`'s
    ``output.directory``; the files are loaded here when not given); ``directory``: the
    sweep's directory of task results. Refused (``ValueError`` naming both files): two
    files with the same task key (the same stem, in different folders), one file given
    twice, two files writing the same output directory or one inside the other's
    (writing the outer one replaces the inner one), an output directory holding
    ``directory``."""
    paths = []
    for f in files:
        p = Path(f)
        if not p.is_file():
            raise FileNotFoundError(f"run file {str(f)!r} does not exist")
        paths.append(p)
    tasks = [Task(re.sub(r"[^A-Za-z0-9_.+-]", "_", p.stem), "run-file",
                  {"path": str(p.resolve()), "overrides": overrides or None}) for p in paths]
    _check_keys(paths, tasks, directory)
    if outputs is None:
        from ..runfile import load_run

        outputs = [load_run(p, overrides=overrides, quiet=True).output.directory
                   for p in paths]
    _check_run_outputs(paths, outputs, directory)
    return tasks


def _check_keys(paths, tasks, directory):
    """No two run files with the same task key (result file ``<key>.json``)."""
    seen = {}
    for p, t in zip(paths, tasks, strict=True):
        if t.key in seen:
            q = seen[t.key]
            if q.resolve() == p.resolve():
                raise ValueError(f"sweep: run file {str(p)!r} is given twice")
            where = Path(directory) if directory is not None else Path("DIR")
            raise ValueError(f"sweep: run files {str(q)!r} and {str(p)!r} map to the same "
                             f"task result {str(where / (t.key + '.json'))!r} (a task is "
                             "named by its file's stem); rename one")
        seen[t.key] = p


def _check_run_outputs(paths, outputs, directory):
    """No two run files writing the same or nested output directories, none holding the
    sweep's ``directory``."""
    owner = {}
    for p, o in zip(paths, outputs, strict=True):
        o = Path(o).resolve()
        if o in owner:
            raise ValueError(f"sweep: run files {str(owner[o])!r} and {str(p)!r} write the "
                             f"same output directory {str(o)!r}; give each its own [output] "
                             "directory")
        owner[o] = p
    for o, p in owner.items():
        for parent in o.parents:
            if parent in owner:
                raise ValueError(f"sweep: run file {str(p)!r} writes {str(o)!r}, inside the "
                                 f"output directory of {str(owner[parent])!r}, "
                                 f"{str(parent)!r}, which writing that one replaces")
    if directory is not None:
        d = Path(directory).resolve()
        for o, p in owner.items():
            if o == d or o in d.parents:
                raise ValueError(f"sweep: run file {str(p)!r} writes its outputs to "
                                 f"{str(o)!r}, which holds the task results {str(d)!r}; "
                                 "choose another --tasks directory or [output] directory")


def run_file_sweep(tasks, records) -> dict:
    """``{key: {output_directory, summary}}`` of the run files."""
    return {t.key: records[t.key]["result"] for t in tasks}
