"""Checkpoint and resume (issue #8).

The kill-and-resume test runs ``skporo mms`` in subprocesses with single-threaded BLAS
(``OPENBLAS_NUM_THREADS=1`` etc.: multi-threaded BLAS reductions differ between runs at
round-off, 1e-12 absolute, even without any interruption). Every level writes its final
state into its checkpoint file ``DIR/n<n>.npz`` (``x0``), so the uninterrupted and the
resumed studies are compared dof by dof there: ``|a - b| <= 1e-12 |a|`` in every dof
(in practice bitwise equal: the resumed run refactorizes the lagged Jacobian at the
recorded linearisation point, the same matrix).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from skporo.solver import Solver, SolverOptions, checkpoint, checkpointing
from skporo.studies.verification import MANIFEST, run_study

ENV = dict(os.environ, OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1", OMP_NUM_THREADS="1")
ARGS = ["mms", "--levels", "8", "--t-end", "0.02", "--checkpoint-every", "2", "--quiet"]


def skporo(*args, **kw):
    return [sys.executable, "-c", "import sys; from skporo.cli import main; "
            "sys.exit(main(sys.argv[1:]))", *args]


def meta(path):
    with np.load(path) as z:
        return json.loads(str(z["meta"])), z["x0"].copy()


def test_killed_study_resumes_to_the_same_state(tmp_path):
    full, part = tmp_path / "full", tmp_path / "part"
    ref = subprocess.run(skporo(*ARGS, "--checkpoint", str(full), "--json",
                                str(tmp_path / "full.json")),
                         env=ENV, capture_output=True, text=True, timeout=300)
    assert ref.returncode == 0, ref.stderr
    # SIGINT after the first checkpoint file appears (the default handler: Ctrl-C)
    p = subprocess.Popen(skporo(*ARGS, "--checkpoint", str(part), "--json",
                                str(tmp_path / "part.json")), env=ENV,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    t0 = time.time()
    while not (part / "n8.npz").exists():
        assert p.poll() is None and time.time() - t0 < 120, p.communicate()
        time.sleep(0.01)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert err.count("\n") == 1 and f"--resume {part}" in err, err
    m, _ = meta(part / "n8.npz")
    assert not m["complete"] and 2 <= m["n"] < 20       # killed mid-level
    assert sorted(f.name for f in part.iterdir()) == ["n8.npz", MANIFEST]  # no temp file
    man = json.loads((part / MANIFEST).read_text())
    assert man["study"]["complete"] is False and man["study"]["levels"] == []
    res = subprocess.run(skporo(*ARGS, "--resume", str(part), "--json",
                                str(tmp_path / "part.json")),
                         env=ENV, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    (ma, a), (mb, b) = meta(full / "n8.npz"), meta(part / "n8.npz")
    assert ma["complete"] and mb["complete"] and ma["n"] == mb["n"] == 20
    assert np.all(np.abs(a - b) <= 1e-12 * np.abs(a)), np.abs(a - b).max()
    ja, jb = (json.loads((tmp_path / f).read_text()) for f in ("full.json", "part.json"))
    assert jb["complete"] is True
    assert ja["levels"][0]["errors"] == jb["levels"][0]["errors"]
    assert ja["levels"][0]["newton_iterations"] == jb["levels"][0]["newton_iterations"]


class Stop(Exception):
    pass


def test_library_resume_is_bitwise(paper_case, tmp_path):
    """Interrupted after step 5 (checkpoint at 4), resumed: the same states and Newton
    counts as the uninterrupted run; a finished checkpoint returns without solving."""
    from skporo.studies.mms_problem import mms_problem

    opts = SolverOptions(dt=1e-3, t_end=8e-3, output_times=(2e-3,),
                         checkpoint=str(tmp_path / "ck.npz"), checkpoint_every=2)
    s0 = Solver(mms_problem(paper_case, 4))
    r0 = s0.run(SolverOptions(dt=1e-3, t_end=8e-3, output_times=(2e-3,)))

    def stop(n, t, x, vs):
        if n == 5:
            raise Stop

    with pytest.raises(Stop):
        Solver(mms_problem(paper_case, 4)).run(opts, callback=stop)
    assert json.loads(str(np.load(tmp_path / "ck.npz")["meta"]))["n"] == 4
    s1 = Solver(mms_problem(paper_case, 4))
    steps = []
    r1 = s1.run(opts, resume=tmp_path / "ck.npz", callback=lambda n, *a: steps.append(n))
    assert steps == [5, 6, 7, 8]
    assert r1.times == r0.times == [2e-3, 8e-3]
    for a, b in zip(r0.states, r1.states, strict=True):
        assert np.array_equal(a, b)
    assert r1.stats.newton_iterations == r0.stats.newton_iterations
    s2 = Solver(mms_problem(paper_case, 4))
    s2.newton = lambda *a: pytest.fail("a finished checkpoint must not solve")
    r2 = s2.run(opts, resume=tmp_path / "ck.npz")
    assert np.array_equal(r2.states[-1], r0.states[-1]) and r2.times == r0.times


def test_study_resume_skips_finished_levels(paper_case, tmp_path, monkeypatch):
    ref = run_study(paper_case, (2, 4), dt=1e-3, t_end=4e-3, progress=False)
    real = checkpoint.write
    calls = []

    def write(path, state):
        real(path, state)
        calls.append((state.dofs, state.n))
        if state.dofs > 300 and state.n == 2:       # level 4, first checkpoint
            raise KeyboardInterrupt

    monkeypatch.setattr(checkpoint, "write", write)
    ck = tmp_path / "ck"
    with pytest.raises(KeyboardInterrupt):
        run_study(paper_case, (2, 4), dt=1e-3, t_end=4e-3, progress=False,
                  checkpoint_dir=ck, checkpoint_every=2)
    man = json.loads((ck / MANIFEST).read_text())
    assert [lv["n"] for lv in man["study"]["levels"]] == [2] and not man["study"]["complete"]
    monkeypatch.setattr(checkpoint, "write", real)
    built = []
    real_init = Solver.__init__

    def init(self, problem, *a, **kw):
        built.append(problem.mesh.nelements)
        real_init(self, problem, *a, **kw)

    monkeypatch.setattr(Solver, "__init__", init)
    res = run_study(paper_case, (2, 4), dt=1e-3, t_end=4e-3, progress=False,
                    checkpoint_dir=ck, checkpoint_every=2, resume=True)
    assert len(built) == 1                        # level 2 was not recomputed
    assert res.complete and [lv.n for lv in res.levels] == [2, 4]
    for a, b in zip(ref.levels, res.levels, strict=True):
        assert a.errors == b.errors and a.newton_iterations == b.newton_iterations
    assert json.loads((ck / MANIFEST).read_text())["study"]["complete"] is True


def test_checkpointing_context_skips_finished_runs(tmp_path):
    """The hook used by `skporo inclusion|channel --checkpoint`: one file per problem
    (named by its hash); with resume, finished runs return their stored result."""
    from skporo.fem.geometry import stacked_rectangles
    from skporo.model.materials import Material
    from skporo.model.problem import Dirichlet, InterfaceSpec, Problem

    def small(materials=None):
        return Problem(stacked_rectangles(x=(0, 1e-2), y=(0, 1e-2, 2e-2), n=2),
                       materials or {"A": Material(), "B": Material()},
                       {"S": InterfaceSpec("A", "B")},
                       dirichlet=[Dirichlet("u", ("bottom",), 0.0),
                                  Dirichlet("u", ("top",), lambda X, Y, t, k: -1e-4 * t + 0 * X,
                                            component=1)])

    problems = [small(), small(materials={"A": Material(mu_Re=2e3), "B": Material()})]
    opts = SolverOptions(dt=1e-3, t_end=2e-3)
    with checkpointing(tmp_path, every=1):
        first = [Solver(p).run(opts).states[-1] for p in problems]
    files = sorted(tmp_path.glob("run-*.npz"))
    assert len(files) == 2
    with checkpointing(tmp_path, every=1, resume=True):
        for p, x in zip(problems, first, strict=True):
            s = Solver(p)
            s.newton = lambda *a: pytest.fail("finished run solved again")
            assert np.array_equal(s.run(opts).states[-1], x)
