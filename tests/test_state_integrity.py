"""State that resumes is the state that was written (issue #22, item 4).

A checkpoint (``DIR/n<n>.npz``) and a study manifest (``DIR/study.json``) carry a sha256
digest over everything they store, checked on load: any damage or edit (a scaled state
array, an advanced or negative step count, a NaN residual scale, a flipped byte, a
truncated file, malformed metadata, an edited manifest) is one line ``skporo: error:``
naming the file, exit 2, before any step. Metadata that match their digest (a forger
recomputed it) are still checked key by key. A sweep's task result is reused only when
its inputs (run/case/mesh file bytes, parameters, version) are those it was computed
from; sweeps that would overwrite or cannot write a result, or a scheduler that does not
answer, are refused before any solve.
"""

from __future__ import annotations

import json
import shutil
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from skporo.cli import main
from skporo.solver import Solver, checkpoint
from skporo.studies import sweeps
from skporo.studies.verification import MANIFEST

ARGS = ["mms", "--levels", "2", "3", "--t-end", "3e-3", "--checkpoint-every", "1",
        "--quiet", "--solver", "superlu"]
CK = "n3.npz"     # the checkpoint of the level in progress (level 2 is finished)


@pytest.fixture(scope="module")
def interrupted(tmp_path_factory):
    """A study of levels 2 and 3 interrupted after the first step of level 3: level 2 in
    the manifest, level 3 in its checkpoint at n = 1 of 3."""
    ck = tmp_path_factory.mktemp("interrupted") / "ck"
    real = checkpoint.write

    def write(path, state):
        real(path, state)
        if state.dofs > 300 and state.n == 1:
            raise KeyboardInterrupt

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(checkpoint, "write", write)
        assert main(ARGS + ["--checkpoint", str(ck)]) == 130
    with np.load(ck / CK) as z:
        assert json.loads(str(z["meta"]))["n"] == 1
    return ck


def _copy(interrupted, tmp_path):
    d = tmp_path / "ck"
    shutil.copytree(interrupted, d)
    return d


def _arrays(path):
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def _resume_fails(d, capsys, monkeypatch, *pieces):
    """``--resume d``: exit 2, one line naming the pieces, no step taken."""
    capsys.readouterr()
    monkeypatch.setattr(Solver, "step", lambda *a: pytest.fail("a step was taken"))
    assert main(ARGS + ["--resume", str(d)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("skporo: error: resume: "), err
    for p in pieces:
        assert p in err, err
    return err


def _edit(f):
    """Rewrite the checkpoint with ``f(arrays)`` applied (digest left as it was)."""
    def go(path):
        a = _arrays(path)
        f(a)
        np.savez(path, **a)
    return go


def _meta(f):
    def go(a):
        m = json.loads(str(a["meta"]))
        f(m)
        a["meta"] = np.array(json.dumps(m))
    return go


def _flip(path):
    b = bytearray(path.read_bytes())
    b[len(b) // 2] ^= 0xFF
    path.write_bytes(bytes(b))


def _truncate(path):
    path.write_bytes(path.read_bytes()[:-200])


DAMAGED = [
    # id, change of DIR/n3.npz, message pieces
    ("scaled-array", _edit(lambda a: a.__setitem__("x0", 1.01 * a["x0"])), ["digest"]),
    ("advanced-step", _edit(_meta(lambda m: m.update(n=2))), ["digest"]),
    ("negative-step", _edit(_meta(lambda m: m.update(n=-1))), ["digest"]),
    ("nan-rscale", _edit(_meta(lambda m: m["rscale"].update(u=float("nan")))), ["digest"]),
    ("missing-key", _edit(_meta(lambda m: m.pop("dofs"))), ["digest"]),
    ("flipped-byte", _flip, ["not a readable skporo checkpoint", "BadZipFile"]),
    ("truncated", _truncate, ["not a readable skporo checkpoint"]),
    ("nested-meta", _edit(lambda a: a.__setitem__("meta", np.array("[" * 10**5 + "]" * 10**5))),
     ["metadata is not valid JSON"]),
]


@pytest.mark.parametrize("change,pieces", [c[1:] for c in DAMAGED], ids=[c[0] for c in DAMAGED])
def test_damaged_checkpoint_is_one_line(change, pieces, interrupted, tmp_path, capsys,
                                        monkeypatch):
    d = _copy(interrupted, tmp_path)
    change(d / CK)
    _resume_fails(d, capsys, monkeypatch, str(d / CK), *pieces)


def _signed(f):
    """The change ``f`` with the digest recomputed (as a forger would; files without a
    digest are rewritten as they are)."""
    def go(a):
        f(a)
        if "digest" in a:
            a["digest"] = np.array(checkpoint.digest(a))
    return _edit(go)


FORGED = [
    # id, change with a recomputed digest, message pieces
    ("negative-step", _meta(lambda m: m.update(n=-1)), ["'n' = -1", "out of range"]),
    ("advanced-step", _meta(lambda m: m.update(n=2)), ["'t' = 0.001", "'n' = 2"]),
    ("nan-rscale", _meta(lambda m: m["rscale"].update(u=float("nan"))),
     ["'rscale.u' = nan", "not a finite number"]),
    ("missing-key", _meta(lambda m: m.pop("dofs")), ["metadata 'dofs' is missing"]),
    ("hist-beyond", _meta(lambda m: m.update(hist=5)), ["'hist' = 5", "out of range"]),
    ("hist-text", _meta(lambda m: m.update(hist="2")), ["'hist' = '2'", "not an integer"]),
    ("options-missing", _meta(lambda m: m["options"].pop("dt")), ["'options.dt' is missing"]),
    ("stats-unknown", _meta(lambda m: m["stats"].update(bogus=1)), ["'stats.bogus'"]),
    ("meta-not-object", lambda a: a.__setitem__("meta", np.array("[1, 2]")),
     ["not a skporo checkpoint"]),
    ("nan-state", lambda a: a["x1"].__setitem__(3, np.nan), ["'x1'", "non-finite"]),
    ("short-state", lambda a: a.__setitem__("vs0", a["vs0"][:-1]), ["'vs0'", "shape"]),
]


@pytest.mark.parametrize("change,pieces", [c[1:] for c in FORGED], ids=[c[0] for c in FORGED])
def test_forged_checkpoint_is_checked_key_by_key(change, pieces, interrupted, tmp_path,
                                                 capsys, monkeypatch):
    d = _copy(interrupted, tmp_path)
    _signed(change)(d / CK)
    _resume_fails(d, capsys, monkeypatch, str(d / CK), *pieces)


def test_edited_manifest_is_refused(interrupted, tmp_path, capsys, monkeypatch):
    """A finished level's error edited in study.json is not served as a result."""
    d = _copy(interrupted, tmp_path)
    man = json.loads((d / MANIFEST).read_text())
    (lv,) = man["study"]["levels"]
    lv["errors"]["u_s"]["L2"] *= 0.5
    (d / MANIFEST).write_text(json.dumps(man, indent=2))
    _resume_fails(d, capsys, monkeypatch, str(d / MANIFEST), "digest")


# -- sweeps ------------------------------------------------------------------------------------
QUICK = ["--set", "mesh.n=2", "--set", "time.dt=1e-2", "--set", "time.t_end=0.02",
         "--set", "output.times=[]", "--set", "output.series=false",
         "--set", 'time.linear_solver="superlu"', "--scheduler", "serial"]
SRC = (Path(__file__).parents[1] / "skporo" / "examples" / "own_problem.toml").read_text()


def _runfile(path, text=SRC):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def _counting(monkeypatch):
    """Count the run-file tasks executed (the real function runs)."""
    calls = []
    real = sweeps.KINDS["run-file"]

    def run(**kw):
        calls.append(kw["path"])
        return real(**kw)

    monkeypatch.setitem(sweeps.KINDS, "run-file", run)
    return calls


def _no_solve(monkeypatch):
    monkeypatch.setitem(sweeps.KINDS, "run-file", lambda **kw: pytest.fail("a task ran"))


def test_sweep_reruns_a_task_whose_run_file_changed(tmp_path, capsys, monkeypatch):
    f = _runfile(tmp_path / "one.toml")
    tasks = tmp_path / "tasks"
    calls = _counting(monkeypatch)
    argv = ["sweep", str(f), "--tasks", str(tasks), *QUICK]
    assert main(argv) == 0 and len(calls) == 1
    assert main(argv) == 0 and len(calls) == 1                # unchanged: reused
    first = json.loads((tasks / "one.json").read_text())["result"]["summary"]
    f.write_text(SRC.replace("mu_S = 1e4", "mu_S = 1e2"))
    capsys.readouterr()
    assert main(argv) == 0 and len(calls) == 2                # edited: run again
    assert "one: its inputs changed" in capsys.readouterr().err
    again = json.loads((tasks / "one.json").read_text())["result"]["summary"]
    assert again["interfaces"]["S"] != first["interfaces"]["S"]


def test_level_task_reruns_after_its_case_file_changed(tmp_path, monkeypatch):
    """``mms --tasks``: a level's result is not reused once its case file is edited."""
    import mms

    case = tmp_path / "case.toml"
    case.write_text((Path(mms.__file__).parent / "cases" / "cjg-two-squares-small.toml")
                    .read_text())
    monkeypatch.setitem(sweeps.KINDS, "mms-level", lambda **kw: {"n": kw["n"]})
    (task,) = sweeps.level_tasks(str(case), [2], dt=1e-3, t_end=2e-3)
    sweeps.run_tasks([task], tmp_path / "tasks", progress=False)
    assert sweeps.finished(task, tmp_path / "tasks") is not None
    case.write_text(case.read_text() + "\n# edited\n")
    assert sweeps.finished(task, tmp_path / "tasks") is None


def _fails(argv, capsys, *pieces):
    capsys.readouterr()
    assert main(argv + ["--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("skporo: error: sweep: "), err
    for p in pieces:
        assert p in err, err


def test_sweep_refuses_two_tasks_writing_one_output_directory(tmp_path, capsys, monkeypatch):
    text = SRC.replace("[output]\n", '[output]\ndirectory = "shared_out"\n')
    a, b = _runfile(tmp_path / "a.toml", text), _runfile(tmp_path / "b.toml", text)
    _no_solve(monkeypatch)
    _fails(["sweep", str(a), str(b), "--tasks", str(tmp_path / "tasks"), *QUICK], capsys,
           "a.toml", "b.toml", "same output directory", "shared_out")
    assert not (tmp_path / "shared_out").exists()


def test_sweep_refuses_two_files_with_one_stem(tmp_path, capsys, monkeypatch):
    a, b = _runfile(tmp_path / "x" / "run.toml"), _runfile(tmp_path / "y" / "run.toml")
    _no_solve(monkeypatch)
    _fails(["sweep", str(a), str(b), "--tasks", str(tmp_path / "tasks"), *QUICK], capsys,
           str(a), str(b), "run.json")


def test_sweep_result_path_that_is_a_directory_is_found_before_solving(tmp_path, capsys,
                                                                       monkeypatch):
    f = _runfile(tmp_path / "one.toml")
    (tmp_path / "tasks" / "one.json").mkdir(parents=True)
    _no_solve(monkeypatch)
    _fails(["sweep", str(f), "--tasks", str(tmp_path / "tasks"), *QUICK], capsys,
           "task 'one'", "one.json", "directory")


def _sweep_to(address, tmp_path):
    f = _runfile(tmp_path / "one.toml")
    argv = ["sweep", str(f), "--tasks", str(tmp_path / "tasks"), *QUICK]
    return argv[:-1] + [address]                       # the last QUICK item: 'serial'


def test_unreachable_scheduler_is_one_line_quickly(tmp_path, capsys, monkeypatch):
    pytest.importorskip("distributed")
    assert getattr(sweeps, "CONNECT_TIMEOUT", 30.0) <= 10.0
    monkeypatch.setattr(sweeps, "CONNECT_TIMEOUT", 1.0, raising=False)
    _no_solve(monkeypatch)
    t0 = time.perf_counter()
    _fails(_sweep_to("tcp://127.0.0.1:1", tmp_path), capsys, "'tcp://127.0.0.1:1'",
           "no Dask scheduler answered")
    assert time.perf_counter() - t0 < 15.0


def test_scheduler_address_of_another_server_is_one_line(tmp_path, capsys, monkeypatch):
    """Something else listening there (its banner read as a Dask message length gave a
    MemoryError): one line naming the address, exit 2."""
    pytest.importorskip("distributed")
    server = socket.create_server(("127.0.0.1", 0))
    port = server.getsockname()[1]

    def serve():
        with server:
            conn, _ = server.accept()
            with conn:
                conn.sendall(b"SSH-2.0-OpenSSH_9.6\r\n" * 10)
                time.sleep(2)

    threading.Thread(target=serve, daemon=True).start()
    monkeypatch.setattr(sweeps, "CONNECT_TIMEOUT", 2.0, raising=False)
    _no_solve(monkeypatch)
    _fails(_sweep_to(f"tcp://127.0.0.1:{port}", tmp_path), capsys,
           f"'tcp://127.0.0.1:{port}'", "not a Dask scheduler")
