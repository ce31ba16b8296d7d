"""Bad input: clear errors naming the item, raised before long work; no partial files."""

import numpy as np
import pytest

from skporo.cli import main as skporo_main
from skporo.geometry import stacked_rectangles
from skporo.materials import Material
from skporo.problem import Dirichlet, InterfaceSpec, Problem, Traction
from skporo.solver import NewtonError, Solver, SolverOptions


def mesh():
    return stacked_rectangles(x=(0, 1e-2), y=(0, 1e-2, 2e-2), n=2)


def mats(**kw):
    return {"A": Material(**kw), "B": Material()}


@pytest.mark.parametrize("kw,msg", [
    ({"phi_Rs": 1.0}, "phi_Rs"), ({"phi_Rs": -0.1}, "phi_Rs"),
    ({"kappa_s": 0.0}, "kappa_s"), ({"mu_f_bar": -1.0}, "mu_f_bar"),
    ({"mu_Re": -1.0}, "mu_Re"),
])
def test_material_out_of_range(kw, msg):
    with pytest.raises(ValueError, match=f"'A'.*{msg}"):
        Solver(Problem(mesh(), mats(**kw), {"S": InterfaceSpec("A", "B")}))


def test_unknown_tag_and_subdomain():
    with pytest.raises(ValueError, match="unknown boundary tag 'lid'"):
        Solver(Problem(mesh(), mats(), {"S": InterfaceSpec("A", "B")},
                       dirichlet=[Dirichlet("u", ("lid",))]))
    with pytest.raises(ValueError, match="subdomain 'B' has no material"):
        Solver(Problem(mesh(), {"A": Material()}, {"S": InterfaceSpec("A", "B")}))
    with pytest.raises(ValueError, match="interface 'T'"):
        Solver(Problem(mesh(), mats(), {"T": InterfaceSpec("A", "B")}))
    with pytest.raises(ValueError, match="kind must be"):
        Solver(Problem(mesh(), mats(), {"S": InterfaceSpec("A", "B")},
                       tractions=[Traction("solid", ("top",))]))


def test_interface_with_no_facets():
    m = mesh()
    bnd = dict(m.boundaries)
    bnd["S"] = np.array([], dtype=np.int64)
    m = type(m)(m.p, m.t, _boundaries=bnd, _subdomains=m.subdomains)
    with pytest.raises(ValueError, match="interface 'S' has no facets"):
        Solver(Problem(m, mats(), {"S": InterfaceSpec("A", "B")}))


def test_inverted_elements():
    """Moving an interior vertex across its neighbours folds (inverts) elements."""
    m = mesh()
    p = m.p.copy()
    interior = np.setdiff1d(np.arange(m.nvertices), m.boundary_nodes())[0]
    p[:, interior] += np.array([0.6e-2, 0.0])
    m2 = type(m)(p, m.t, _boundaries=m.boundaries, _subdomains=m.subdomains)
    with pytest.raises(ValueError, match="folded|degenerate"):
        Solver(Problem(m2, mats(), {"S": InterfaceSpec("A", "B")}))


def test_J_nonpositive_during_solve():
    """Compressing the top to below the bottom inverts the solid: a clear error."""
    walls = ("left", "right", "bottom")
    pb = Problem(mesh(), mats(), {"S": InterfaceSpec("A", "B")},
                 dirichlet=[Dirichlet("u", walls, 0.0),
                            Dirichlet("u", ("top",), lambda X, Y, t, k: np.array(
                                [0 * X, -3e-2 * t / 1e-3 + 0 * X]))])
    with pytest.raises(NewtonError, match=r"J = .* <= 0|did not converge"):
        Solver(pb).run(SolverOptions(dt=1e-3, t_end=2e-3))


def test_cli_unknown_case_writes_nothing(tmp_path, capsys):
    out = tmp_path / "r.json"
    assert skporo_main(["mms", "--case", "no-such-case", "--json", str(out)]) == 2
    assert "unknown case 'no-such-case'" in capsys.readouterr().err
    assert not out.exists()


def test_cli_quick_study_writes_json(tmp_path):
    import json
    out = tmp_path / "r.json"
    assert skporo_main(["mms", "--levels", "2", "4", "--t-end", "2e-3", "--quiet",
                        "--json", str(out), "--plot", str(tmp_path / "r.png"),
                        "--vtu", str(tmp_path / "vtu")]) == 0
    d = json.loads(out.read_text())
    assert [lv["n"] for lv in d["levels"]] == [2, 4]
    assert set(d["levels"][0]["errors"]) == {"u_s", "v_f_A", "v_f_B", "p_A", "p_B", "iota"}
    assert "fit" in d["rates"]["u_s"]["L2"]
    assert (tmp_path / "r.png").stat().st_size > 1000
    assert not list(tmp_path.glob(".*tmp"))
    import meshio
    vtu = sorted((tmp_path / "vtu").glob("*.vtu"))
    assert len(vtu) == 2   # final state of each level
    assert {"u", "v_A", "p_B"} <= set(meshio.read(vtu[-1]).point_data)


def test_failed_step_is_retried_with_half_steps(paper_case):
    """A step whose Newton fails is redone as two half steps; the run goes on."""
    from skporo.mms_problem import mms_problem

    s = Solver(mms_problem(paper_case, 2))
    real = s.newton
    calls = []

    def flaky(x, t, opts, solver):
        calls.append(t)
        if abs(t - 2e-3) < 1e-12 and calls.count(t) == 1:
            raise NewtonError("injected failure")
        return real(x, t, opts, solver)

    s.newton = flaky
    res = s.run(SolverOptions(dt=1e-3, t_end=3e-3))
    assert res.stats.retries == 1
    assert any(abs(t - 1.5e-3) < 1e-12 for t in calls)     # the half step
    assert res.times[-1] == pytest.approx(3e-3)


def test_failure_after_retry_reports_both(monkeypatch):
    walls = ("left", "right", "bottom")
    pb = Problem(mesh(), mats(), {"S": InterfaceSpec("A", "B")},
                 dirichlet=[Dirichlet("u", walls, 0.0),
                            Dirichlet("u", ("top",), lambda X, Y, t, k: np.array(
                                [0 * X, -3e-2 * t / 1e-3 + 0 * X]))])
    with pytest.raises(NewtonError, match="retried with two half steps"):
        Solver(pb).run(SolverOptions(dt=1e-3, t_end=2e-3))
