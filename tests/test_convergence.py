"""Convergence rates of the manufactured-solution study on three coarse levels.

Short horizon (10 BDF2 steps of 1e-3 s from the exact history), levels 8, 16, 32 per L.
Rates are least-squares slopes of log(error) against log(h) (``np.polyfit``).
"""

import json
from pathlib import Path

import numpy as np
import pytest

from skporo.studies.verification import run_study

LEVELS = (8, 16, 32)
#: error magnitudes of these runs, stored when they were verified (tests/data/make_reference.py)
REFERENCE = json.loads((Path(__file__).parent / "data" / "reference_errors.json").read_text())


def assert_magnitudes(res, name, rel=0.05):
    """Every error of every level within ``rel`` of the stored reference: a regression of
    the constant (not only of the rate) fails."""
    ref = REFERENCE["cases"][name]
    for lv in res.levels:
        for field, norms in ref[str(lv.n)].items():
            for norm, e_ref in norms.items():
                e = lv.errors[field][norm]
                assert abs(e / e_ref - 1) < rel, (name, lv.n, field, norm, e, e_ref)


def fitted(res, field, norm):
    h = np.array([lv.h for lv in res.levels])
    e = np.array([lv.errors[field][norm] for lv in res.levels])
    return np.polyfit(np.log(h), np.log(e), 1)[0]


@pytest.fixture(scope="module")
def paper(paper_case):
    return run_study(paper_case, LEVELS, dt=1e-3, t_end=0.01, progress=False)


@pytest.fixture(scope="module")
def viscous(viscous_case):
    return run_study(viscous_case, LEVELS, dt=1e-3, t_end=0.01, progress=False)


@pytest.mark.parametrize("field,norm,optimal", [
    ("u_s", "L2", 3), ("u_s", "H1", 2),
    ("p_A", "L2", 2), ("p_A", "H1", 1), ("p_B", "L2", 2), ("p_B", "H1", 1),
    ("iota", "L2", 2),
])
def test_paper_case_optimal_fields(paper, field, norm, optimal):
    assert fitted(paper, field, norm) >= optimal - 0.2


def test_paper_case_error_magnitudes(paper):
    assert_magnitudes(paper, "cjg-two-squares")


def test_viscous_case_error_magnitudes(viscous):
    assert_magnitudes(viscous, "cjg-two-squares-viscous")


@pytest.mark.parametrize("field", ["v_f_A", "v_f_B"])
def test_paper_case_darcy_dominated_velocity(paper, field):
    """The paper's fluid is Darcy-dominated: the Brinkman length (3e-5 m in A, 3e-6 m in
    B) is below every mesh size, so v_f = v_s - kappa/(mu_D phi_f) grad p_h + a boundary
    layer that the mesh cannot resolve. The layer limits the rates to h^{3/2} in L2 and
    h^{1/2} in the H1 semi-norm (resolved layers would give the P2 optimum, as the
    viscous case shows); we assert those bounds."""
    assert fitted(paper, field, "L2") >= 1.5 - 0.1
    assert fitted(paper, field, "H1") >= 0.5 - 0.1


@pytest.mark.parametrize("field,norm,optimal", [
    ("u_s", "L2", 3), ("u_s", "H1", 2),
    ("v_f_A", "L2", 3), ("v_f_A", "H1", 2), ("v_f_B", "L2", 3), ("v_f_B", "H1", 2),
    ("p_A", "L2", 2), ("p_A", "H1", 1), ("p_B", "L2", 2), ("p_B", "H1", 1),
    ("iota", "L2", 2),
])
def test_viscous_case_all_fields_optimal(viscous, field, norm, optimal):
    """Brinkman length > domain: the Brinkman and interface-viscous terms are resolved
    and every field converges at the P2/P1 optimum."""
    assert fitted(viscous, field, norm) >= optimal - 0.2


def test_single_subdomain_no_interface():
    """One subdomain and no interface is plain finite-strain poroelasticity."""
    from pathlib import Path

    import mms

    case = mms.load(Path(__file__).parent / "data" / "single_square.toml")
    res = run_study(case, LEVELS, dt=1e-3, t_end=0.01, progress=False)
    assert set(res.levels[0].errors) == {"u_s", "v_f_A", "p_A"}
    assert_magnitudes(res, "single_square")
    assert fitted(res, "u_s", "L2") >= 3 - 0.2
    assert fitted(res, "u_s", "H1") >= 2 - 0.2
    assert fitted(res, "p_A", "L2") >= 2 - 0.2
    assert fitted(res, "p_A", "H1") >= 1 - 0.2


@pytest.mark.slow
def test_paper_study_full_horizon(paper_case):
    """The paper's setting (t = 0.1 s, dt = 1e-3 s) on 16, 32, 64 divisions: optimal
    orders for u_s, p and iota on the finest pair, and u_s errors within 10 % of an
    independent implementation (about 9 minutes)."""
    res = run_study(paper_case, (16, 32, 64), dt=1e-3, t_end=0.1, progress=False)
    # u_s L2 of an independent implementation of the same elements (issue 9)
    for lv, e_ind in zip(res.levels, (5.34e-4, 3.54e-5, 4.75e-6), strict=True):
        assert abs(lv.errors["u_s"]["L2"] / e_ind - 1) < 0.1, (lv.n, lv.errors["u_s"])
    last = res.rates
    for field, norm, optimal in [("u_s", "L2", 3), ("u_s", "H1", 2), ("p_A", "L2", 2),
                                 ("p_A", "H1", 1), ("p_B", "L2", 2), ("p_B", "H1", 1),
                                 ("iota", "L2", 2)]:
        assert last[field][norm]["pairs"][-1] >= optimal - 0.2, (field, norm, last[field])
