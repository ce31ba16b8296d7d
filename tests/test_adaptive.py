"""Adaptive time stepping (issue #12): variable-step BDF with local error control."""

from __future__ import annotations

import numpy as np
import pytest

from skporo.model.problem import Traction
from skporo.solver import NewtonError, Solver, SolverOptions
from skporo.solver.adaptive import lte_factor
from skporo.solver.bdf import BDF, bdf2_variable
from skporo.studies import terzaghi as tz
from skporo.studies.verification import problem as mms_problem


def test_lte_factors():
    """Milne's constants: 1/3 for backward Euler and 2/11 for BDF2 at constant steps; a
    variable-step BDF2 factor from the same polynomial construction."""
    assert lte_factor([3.0, 2.0, 1.0], BDF[1], 1) == pytest.approx(1 / 3, rel=1e-14)
    assert lte_factor([3.0, 2.0, 1.0, 0.0], BDF[2], 2) == pytest.approx(2 / 11, rel=1e-14)
    f = lte_factor([3.0, 2.0, 1.5, 0.0], bdf2_variable(2.0), 2)
    assert 0 < f < 1 and f != pytest.approx(2 / 11)


def test_tolerance_proportionality_on_the_paper_case(paper_case):
    """Paper case on a fixed mesh (n = 4), error per unit step: the difference at t_end to
    a constant-step run with dt = 1e-4 s (1000 steps; its own time error is ~1e-8
    relative) falls with the tolerance with slope 1 +- 0.15 (measured 0.98 at n = 8)."""
    t_end = 0.1
    ref = Solver(mms_problem(paper_case, 4))
    xr = ref.run(SolverOptions(dt=1e-4, t_end=t_end)).states[-1]
    us = ref.layout.slice("u")
    scale = np.abs(xr[us]).max()
    tols = np.array([1e-4, 1e-5, 1e-6])
    errs, steps = [], []
    for tol in tols:
        s = Solver(mms_problem(paper_case, 4))
        r = s.run(SolverOptions(dt=1e-4, t_end=t_end, adaptive=True, rtol=tol,
                                atol={"u": tol * scale}, error_per="unit step"))
        assert r.times[-1] == t_end
        errs.append(np.abs(r.states[-1][us] - xr[us]).max() / scale)
        steps.append(len(r.steps))
    slope = np.polyfit(np.log(tols), np.log(errs), 1)[0]
    assert abs(slope - 1) < 0.15, (slope, errs, steps)
    assert steps[0] < steps[1] < steps[2] < 1000


def _terzaghi_adaptive(prm, rtol=1e-3, load_at=None):
    pb = tz.terzaghi_problem(prm=prm)
    if load_at is not None:                       # the step load switched on later
        load = pb.tractions[0].value
        pb.tractions[0] = Traction("mixture", ("top",),
                                   lambda X, Y, t, k: load(X, Y, t, k) * (t >= load_at))
    return pb


def test_terzaghi_adaptive_five_times_fewer_steps():
    """Terzaghi over three decades: pressure at three depths and the settlement within
    1 % of the series at t/T_c = 0.01, 0.1, 1 (relative to p0 and to the final
    settlement) in at most 40 adaptive steps; constant BDF2 steps need dt = T_c/200 (200
    steps) for the same (tests/test_terzaghi.py)."""
    prm = tz.parameters()
    Tc, rtol = prm.T_c, 1e-3
    out = tz.run_terzaghi(1e-4 * Tc, Tc, output_times=[0.01 * Tc, 0.1 * Tc, Tc],
                          adaptive=True, rtol=rtol, atol={"u": rtol * prm.s_inf})
    errs = tz.max_errors(out)
    assert sorted(errs) == [0.01, 0.1, 1.0]
    for T, (ep, es) in errs.items():
        assert ep < 0.01 and es < 0.01, (T, ep, es)
    assert out["steps"] <= 40, out["steps"]


def test_steps_grow_roughly_geometrically():
    prm = tz.parameters()
    s = Solver(_terzaghi_adaptive(prm))
    r = s.run(SolverOptions(dt=1e-4 * prm.T_c, t_end=prm.T_c, adaptive=True, rtol=1e-3,
                            atol={"u": 1e-3 * prm.s_inf}))
    dts = np.array([st["dt"] for st in r.steps])
    assert dts[-5:].min() > 100 * dts[:3].max()          # three decades of step sizes
    ratios = dts[1:-1] / dts[:-2]                         # (the last step lands on t_end)
    assert np.all(ratios <= 2.0 + 1e-12) and np.median(ratios) > 1.2


def test_controller_rejects_a_step_across_a_sudden_load():
    """The load is switched on at t = 0.05 T_c in a column at rest: the step that first
    crosses it sees a jump in the solution, its error estimate exceeds the tolerance and
    it is retried with smaller steps; the settlement at T_c still matches the series of a
    load applied at 0.05 T_c within 1 %."""
    prm = tz.parameters()
    t1 = 0.05 * prm.T_c
    s = Solver(_terzaghi_adaptive(prm, load_at=t1))
    r = s.run(SolverOptions(dt=1e-3 * prm.T_c, t_end=prm.T_c, adaptive=True, rtol=1e-3,
                            atol={"u": 1e-3 * prm.s_inf}))
    assert s.stats.rejections >= 1
    crossing = [st for st in r.steps if st["t"] >= t1][0]
    assert crossing["rejected"] >= 1
    probe = tz.Probe(s, prm, np.array([0.5 * prm.H]))
    settled = probe.settlement(r.states[-1])
    expected = tz.series_settlement(prm.T_c - t1, prm)
    assert abs(settled - expected) < 0.01 * prm.s_inf


@pytest.mark.parametrize("kw,piece", [
    (dict(rtol=0.0), "rtol"), (dict(error_fields=("p",)), "error_fields"),
    (dict(error_per="day"), "error_per"), (dict(max_order=3), "max_order"),
    (dict(checkpoint="ck.npz"), "checkpoint"), (dict(atol={"u": -1.0}), "atol"),
    (dict(dt_max=float("nan")), "dt_max"),
])
def test_adaptive_options_are_checked(kw, piece):
    opts = SolverOptions(dt=1e-3, t_end=0.1, adaptive=True, **kw)
    with pytest.raises(ValueError, match=piece):
        opts.validate()


def test_adaptive_gives_up_below_dt_min(paper_case):
    """A tolerance no step can meet ends with a NewtonError naming dt_min."""
    s = Solver(mms_problem(paper_case, 2))
    with pytest.raises(NewtonError, match="dt_min"):
        s.run(SolverOptions(dt=1e-3, t_end=0.01, adaptive=True, rtol=1e-14, atol=0.0,
                            dt_min=1e-4))


def test_cli_adaptive_study(tmp_path):
    """``skporo mms --adaptive`` runs, and the JSON records each level's steps."""
    import json

    from skporo.cli import main

    out = tmp_path / "a.json"
    assert main(["mms", "--levels", "2", "--t-end", "0.01", "--adaptive", "--rtol", "1e-3",
                 "--atol-u", "1e-9", "--quiet", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    steps = d["levels"][0]["steps"]
    assert steps and steps[-1]["t"] == pytest.approx(0.01) and d["complete"]
    assert {"t", "dt", "order", "newton", "error", "rejected"} <= set(steps[0])


@pytest.mark.parametrize("kw,piece", [
    (dict(predictor=-1), "predictor"), (dict(max_rate=0.0), "max_rate"),
    (dict(max_rate=1.5), "max_rate"), (dict(newton_xtol=float("nan")), "newton_xtol"),
])
def test_new_newton_options_are_checked(kw, piece):
    with pytest.raises(ValueError, match=piece):
        SolverOptions(dt=1e-3, t_end=0.01, **kw).validate()


def test_compiled_option_is_checked(paper_case):
    with pytest.raises(ValueError, match="compiled"):
        Solver(mms_problem(paper_case, 2), compiled="yes")


def test_cli_adaptive_bad_tolerance_writes_nothing(tmp_path, capsys):
    from skporo.cli import main

    out = tmp_path / "a.json"
    assert main(["mms", "--levels", "2", "--adaptive", "--rtol", "-1", "--json",
                 str(out)]) == 2
    assert "--rtol" in capsys.readouterr().err and not out.exists()
