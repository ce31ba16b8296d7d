"""Failure behaviour (issue #8): non-finite data and states are errors naming the item,
failed steps are cut back and recover on the original grid (or stop with the history of
every try), the CLI ends every anticipated failure with one line and a documented exit
code, strict JSON, and the writer's policy for non-regular files and symlinks."""

from __future__ import annotations

import json
import os
import stat

import numpy as np
import pytest

import skporo.solver.runner as solver_mod
from skporo.cli import main as skporo_main
from skporo.fem.geometry import stacked_rectangles
from skporo.io import atomic_write_bytes, write_json
from skporo.model.materials import Material
from skporo.model.problem import Dirichlet, InterfaceSpec, Problem, Traction
from skporo.solver import DataError, NewtonError, Solver, SolverOptions


def small(**kw):
    mesh = stacked_rectangles(x=(0, 1e-2), y=(0, 1e-2, 2e-2), n=2)
    args = {"mesh": mesh, "materials": {"A": Material(), "B": Material()},
            "interfaces": {"S": InterfaceSpec("A", "B")},
            "dirichlet": [Dirichlet("u", ("left", "right", "bottom"), 0.0),
                          Dirichlet("u", ("top",), lambda X, Y, t, k: -1e-4 * t + 0 * X,
                                    component=1)]}
    args.update(kw)
    return Problem(**args)


def later_nan(t, value, t_bad=1.5e-3):
    """``value`` until ``t_bad``, NaN from then on (passes the t = 0 check)."""
    return value * np.nan if t > t_bad else value


# -- non-finite inputs during a solve -----------------------------------------------------
NAN_DURING_SOLVE = {
    "dirichlet": (dict(dirichlet=[Dirichlet("u", ("left", "right", "bottom"), 0.0),
                                  Dirichlet("u", ("top",), lambda X, Y, t, k: later_nan(
                                      t, -1e-4 * t + 0 * X), component=1)]),
                  ["Dirichlet value of 'u' on 'top'", "is NaN at t = 0.002 s"]),
    "body-force": (dict(body_force_fluid=lambda X, Y, t, k: later_nan(
        t, np.array([0 * X, -1e3 + 0 * X]))), ["body_force_fluid in subdomain", "NaN",
                                                "t = 0.002 s"]),
    "traction": (dict(tractions=[Traction("fluid", ("left",), lambda X, Y, t, k: later_nan(
        t, np.array([-10.0 + 0 * X, 0 * X])) * np.where(k == "A", np.inf, 1.0))]),
        ["fluid traction on 'left'", "t = 0.002 s"]),
}


@pytest.mark.parametrize("kind", sorted(NAN_DURING_SOLVE))
def test_nan_input_during_solve_is_named(kind):
    """Data that turn non-finite at t > 0 stop the run with DataError naming the input
    and the time (no cut-back: smaller steps cannot repair data)."""
    kw, pieces = NAN_DURING_SOLVE[kind]
    if kind == "traction":   # inf in A from the start: caught by the t = 0 check instead
        with pytest.raises(ValueError, match="fluid traction on 'left' \\(subdomain 'A'\\)"):
            Solver(small(**kw))
        kw = dict(tractions=[Traction("fluid", ("left",), lambda X, Y, t, k: later_nan(
            t, np.array([-10.0 + 0 * X, 0 * X])))])
    s = Solver(small(**kw))
    with pytest.raises(DataError) as info:
        s.run(SolverOptions(dt=1e-3, t_end=3e-3))
    for piece in pieces:
        assert piece in str(info.value), str(info.value)
    assert s.stats.retries == 0 and s.stats.steps == 1


def test_nan_mms_source_is_named(paper_case, monkeypatch):
    from skporo.studies.mms_problem import mms_problem

    s = Solver(mms_problem(paper_case, 2))
    real = paper_case.sources

    def sources(X, Y, t, where):
        out = real(X, Y, t, where)
        if t > 1.5e-3 and where == "B":
            out = dict(out, mass=out["mass"] * np.nan)
        return out

    monkeypatch.setattr(paper_case, "sources", sources)
    with pytest.raises(DataError, match="source 'mass' of 'cjg-two-squares' on 'B' is NaN "
                                        "at t = 0.002 s"):
        s.run(SolverOptions(dt=1e-3, t_end=3e-3))


def test_nan_dirichlet_at_t0_fails_in_check():
    with pytest.raises(ValueError, match="Dirichlet value of 'u' on 'top' is NaN at t = 0"):
        Solver(small(dirichlet=[Dirichlet("u", ("top",), lambda X, Y, t, k: np.nan * X)]))


def test_newton_never_accepts_nonfinite_residual():
    s = Solver(small())
    real = s.assembler.residual

    def residual(x, state):
        R = real(x, state)
        if state.t > 1.5e-3:
            R[s.layout.slice("p:B")] = np.nan
        return R

    s.assembler.residual = residual
    with pytest.raises(NewtonError, match="residual of block 'p:B' is not finite at "
                                          "t = 0.002 s"):
        s.run(SolverOptions(dt=1e-3, t_end=3e-3, retry=False))


def test_newton_never_accepts_nonfinite_increment(monkeypatch):
    real = solver_mod.make_solver

    def make(name, **kw):
        lin = real(name, **kw)
        solve = lin.solve
        lin.solve = lambda b, **kw: solve(b, **kw) * np.where(np.arange(b.size) == 0, np.nan,
                                                               1.0)
        return lin

    monkeypatch.setattr(solver_mod, "make_solver", make)
    with pytest.raises(NewtonError, match="Newton increment of block 'u' is not finite"):
        Solver(small()).run(SolverOptions(dt=1e-3, t_end=1e-3, retry=False))


# -- cut-back -----------------------------------------------------------------------------
def fast_squeeze(A=1e-3):
    """Top squeezed by ``A`` within the first millisecond: Newton fails at dt = 1e-3 s."""
    return small(dirichlet=[Dirichlet("u", ("left", "right", "bottom"), 0.0),
                            Dirichlet("u", ("top",), lambda X, Y, t, k: np.array(
                                [0 * X, -A * min(t / 1e-3, 1.0) + 0 * X]))])


def test_cutback_recovers_on_the_original_grid():
    with pytest.raises(NewtonError, match="did not converge at t = 0.001 s"):
        Solver(fast_squeeze()).run(SolverOptions(dt=1e-3, t_end=3e-3, retry=False))
    s = Solver(fast_squeeze())
    real, calls = s.newton, []

    def spy(x, t, opts, lin):
        calls.append(t)
        return real(x, t, opts, lin)

    s.newton = spy
    r = s.run(SolverOptions(dt=1e-3, t_end=3e-3, output_times=(1e-3, 2e-3)))
    assert r.times == [1e-3, 2e-3, 3e-3]                  # exact, not approximately
    assert s.stats.retries >= 1 and s.stats.substeps >= 2
    assert 0.5e-3 in calls and len(s.stats.newton_iterations) == 3
    assert all(np.isfinite(x).all() for x in r.states)
    R = s.residual(r.states[-1])
    R[s.fixed] = 0.0
    assert np.abs(R).max() < 1e-6 * max(s.nonlinear.rscale.values())


def test_cutback_grows_back_and_keeps_second_order(paper_case):
    """An injected failure at t = 4e-3 and 1e-2: half steps, then the full step again;
    the variable-step BDF2 sub-steps keep the time error of the uncut run (BDF1 sub-steps
    would raise it about 100x; measured 1.8e-4 vs 3.0e-2 relative)."""
    from skporo.studies.mms_problem import mms_problem

    def run(dt, fail_at=()):
        s = Solver(mms_problem(paper_case, 2))
        real, seen, calls = s.newton, set(), []

        def flaky(x, t, opts, lin):
            calls.append(t)
            if any(abs(t - f) < 1e-12 for f in fail_at) and t not in seen:
                seen.add(t)
                raise NewtonError("injected failure")
            return real(x, t, opts, lin)

        s.newton = flaky
        r = s.run(SolverOptions(dt=dt, t_end=0.012))
        return r.states[-1][s.layout.slice("u")], s.stats, calls

    ref, _, _ = run(5e-4)
    u0, _, _ = run(2e-3)
    u1, st, calls = run(2e-3, (4e-3, 1e-2))
    assert st.retries == 2 and st.substeps == 4
    # 4e-3 fails -> 3e-3, 4e-3 (half steps) -> 6e-3 at the full step again
    i = calls.index(4e-3)
    assert calls[i:i + 4] == [4e-3, 3e-3, 4e-3, 6e-3]
    e0, e1 = (np.linalg.norm(u - ref) / np.linalg.norm(ref) for u in (u0, u1))
    assert e1 < 1.5 * e0


def test_cutback_stops_with_every_try():
    walls = ("left", "right", "bottom")
    pb = small(dirichlet=[Dirichlet("u", walls, 0.0),
                          Dirichlet("u", ("top",), lambda X, Y, t, k: np.array(
                              [0 * X, -3e-2 * t / 1e-3 + 0 * X]))])
    with pytest.raises(NewtonError) as info:
        Solver(pb).run(SolverOptions(dt=1e-3, t_end=2e-3, dt_min=1e-3 / 16))
    msg = str(info.value)
    assert "step 1 (t = 0.001 s) failed with every step size down to dt_min = 6.25e-05 s" \
        in msg
    for h in ("0.001", "0.0005", "0.00025", "0.000125", "6.25e-05"):
        assert f"dt = {h} s:" in msg
    assert "\n" not in msg


# -- JSON ---------------------------------------------------------------------------------
def test_json_nonfinite_is_null(tmp_path):
    path = tmp_path / "r.json"
    write_json(path, {"a": float("nan"), "b": [np.float64("inf"), np.float32("-inf")],
                      "c": np.array([1.0, np.nan]), "d": (np.int64(3), np.bool_(True)),
                      "e": 1.5})

    def refuse(name):
        raise ValueError(f"non-strict JSON constant {name}")

    d = json.loads(path.read_text(), parse_constant=refuse)
    assert d == {"a": None, "b": [None, None], "c": [1.0, None], "d": [3, True], "e": 1.5}


def test_study_with_nonfinite_errors_exits_3_after_json(tmp_path, capsys, monkeypatch):
    from skporo.post.results import Result

    real = Result.errors

    def errors(self, case, *a, **kw):
        e = real(self, case, *a, **kw)
        e["u_s"]["L2"] = float("nan")
        return e

    monkeypatch.setattr(Result, "errors", errors)
    out = tmp_path / "r.json"
    assert skporo_main(["mms", "--levels", "2", "--t-end", "1e-3", "--quiet",
                        "--json", str(out)]) == 3
    err = capsys.readouterr().err
    assert err.startswith("skporo: error: non-finite errors: n = 2 u_s L2")
    d = json.loads(out.read_text(), parse_constant=lambda c: pytest.fail(c))
    assert d["levels"][0]["errors"]["u_s"]["L2"] is None and d["complete"] is True


# -- CLI: one line, exit code, --debug ------------------------------------------------------
@pytest.mark.parametrize("exc,code,piece", [
    (NewtonError("Newton did not converge"), 3, "solver failed: step 1 (t = 0.001 s) failed "
     "with every step size down to dt_min"),
    (DataError("Dirichlet value of 'u' on 'top' is NaN at t = 0.001 s"), 2,
     "Dirichlet value of 'u' on 'top' is NaN"),
    (KeyboardInterrupt(), 130, "interrupted"),
    (OSError(28, "No space left on device", "/tmp/x"), 2, "No space left on device"),
    (ZeroDivisionError("boom"), 1, "internal error: ZeroDivisionError: boom"),
])
def test_cli_failure_is_one_line(exc, code, piece, tmp_path, capsys, monkeypatch):
    def fail(self, *a, **kw):
        raise exc

    monkeypatch.setattr(Solver, "newton", fail)
    out = tmp_path / "r.json"
    assert skporo_main(["mms", "--levels", "2", "--t-end", "1e-3", "--json", str(out)]) \
        == code
    lines = capsys.readouterr().err.splitlines()
    # the failure is one line, the last; the lines before it are the log's info lines
    # ("skporo: level n = 2: 211 dofs"), never a traceback
    assert lines and lines[-1].startswith("skporo: error: ") and piece in lines[-1], lines
    assert all(ln.startswith("skporo: ") and not ln.startswith("skporo: error")
               for ln in lines[:-1]), lines
    assert not out.exists()           # nothing finished: no partial result file
    assert not list(tmp_path.iterdir())
    with pytest.raises(type(exc)):
        skporo_main(["--debug", "mms", "--levels", "2", "--t-end", "1e-3", "--quiet"])
    with pytest.raises(type(exc)):
        skporo_main(["mms", "--levels", "2", "--t-end", "1e-3", "--quiet", "--debug"])


def test_cli_version(capsys):
    import skporo

    assert skporo_main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"skporo {skporo.__version__}"


def test_cli_interrupt_keeps_finished_levels(tmp_path, capsys, monkeypatch):
    """Ctrl-C in the second level: exit 130, the JSON holds the first, not complete."""
    real = Solver.newton

    def newton(self, x, t, opts, lin):
        if self.layout.size > 700:      # the second level (n = 6: 1431 dofs)
            raise KeyboardInterrupt
        return real(self, x, t, opts, lin)

    monkeypatch.setattr(Solver, "newton", newton)
    out = tmp_path / "r.json"
    assert skporo_main(["mms", "--levels", "2", "6", "--t-end", "1e-3", "--quiet",
                        "--json", str(out)]) == 130
    assert capsys.readouterr().err.startswith("skporo: error: interrupted")
    d = json.loads(out.read_text())
    assert d["complete"] is False and [lv["n"] for lv in d["levels"]] == [2]


# -- the writer ---------------------------------------------------------------------------
def test_writer_follows_symlinks_and_keeps_them(tmp_path):
    target = tmp_path / "real.json"
    target.write_text("old")
    os.chmod(target, 0o640)
    link = tmp_path / "link.json"
    link.symlink_to(target)
    atomic_write_bytes(link, b"new")
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert target.read_bytes() == b"new"
    assert stat.S_IMODE(target.stat().st_mode) == 0o640      # a replaced file keeps its mode
    dangling = tmp_path / "dangling.json"
    dangling.symlink_to(tmp_path / "created.json")
    atomic_write_bytes(dangling, b"x")
    assert (tmp_path / "created.json").read_bytes() == b"x" and dangling.is_symlink()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["created.json", "dangling.json",
                                                           "link.json", "real.json"]


@pytest.mark.parametrize("kind", ["directory", "fifo", "device", "link-to-device"])
def test_writer_replaces_only_regular_files(kind, tmp_path):
    path = tmp_path / "out"
    if kind == "directory":
        path.mkdir()
    elif kind == "fifo":
        os.mkfifo(path)
    elif kind == "device":
        path = "/dev/null"
    else:
        path.symlink_to("/dev/null")
    before = sorted(tmp_path.iterdir())
    with pytest.raises(OSError, match="refusing to replace it|is a directory"):
        atomic_write_bytes(path, b"x")
    assert sorted(tmp_path.iterdir()) == before           # no temporary file left
    assert os.path.exists("/dev/null") and not os.path.isfile("/dev/null")


def test_writer_interrupted_leaves_old_file(tmp_path):
    from skporo.io import atomic_write

    path = tmp_path / "ck.npz"
    path.write_bytes(b"previous")

    def write(f):
        f.write(b"half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(path, write)
    assert path.read_bytes() == b"previous" and [p.name for p in tmp_path.iterdir()] == \
        ["ck.npz"]
