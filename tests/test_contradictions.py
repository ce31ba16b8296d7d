"""Contradictions and settings that would be silently ignored are refused: one line
``skporo: error: ...`` naming the item, exit 2, before any solve (issue 22, item 5).

Run files are checked with ``skporo run --check`` (validation and mesh only); study
commands stop in their argument checks, before any mesh is built."""

from __future__ import annotations

import numpy as np
import pytest

from skporo.cli import main
from skporo.fem.geometry import stacked_rectangles
from skporo.model.materials import Material
from skporo.model.problem import Dirichlet, InterfaceSpec, Problem, Traction
from skporo.solver import Solver, SolverOptions

TINY = """\
title = "tiny"

[mesh]
geometry = "stacked_rectangles"
x = [0.0, 1e-2]
y = [0.0, 5e-3, 1e-2]
n = 2
names = ["A", "B"]

[materials.A]
rho_s = 1.05e3
rho_f = 1e3
mu_D = 1e-3
mu_B_bar = 1e-3
mu_f_bar = 1e-3
phi_Rs = 0.2
kappa_s = 1e-12
mu_Re = 1e3

[materials.B]
rho_s = 1.1e3
rho_f = 1e3
mu_D = 1e-3
mu_B_bar = 1e-3
mu_f_bar = 1e-3
phi_Rs = 0.6
kappa_s = 1e-13
mu_Re = 1e4

[interfaces.S]
minus = "A"
plus = "B"
mu_S = 1e3

[[boundary]]
kind = "dirichlet"
field = "u"
tags = ["bottom"]
value = 0

[[boundary]]
kind = "impermeable"
tags = ["bottom"]

[[boundary]]
kind = "traction"
of = "mixture"
tags = ["top"]
value = ["0", "-10*Min(t/1e-2, 1)"]

[time]
dt = 1e-2
t_end = 2e-2

[[output.lines]]
name = "vertical"
from = [5e-3, 0.0]
to = [5e-3, 1e-2]
n = 5
"""


def edit(old, new, text=TINY):
    assert old in text, old
    return text.replace(old, new, 1)


def check_run(tmp_path, capsys, text, *extra):
    """``skporo run FILE --check`` on ``text``: (exit code, stderr lines)."""
    path = tmp_path / "run.toml"
    path.write_text(text)
    code = main(["run", str(path), "--check", *extra])
    return code, capsys.readouterr().err.splitlines()


def refused(tmp_path, capsys, text, *pieces, extra=()):
    code, err = check_run(tmp_path, capsys, text, *extra)
    assert code == 2, err
    assert len(err) == 1 and err[0].startswith("skporo: error: "), err
    for piece in pieces:
        assert piece in err[0], err[0]
    return err[0]


def cli_refused(capsys, argv, *pieces):
    assert main(argv) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("skporo: error: "), err
    for piece in pieces:
        assert piece in err[0], err[0]
    return err[0]


# -- boundary conditions ------------------------------------------------------------------
def test_two_dirichlet_on_the_same_tag_and_component(tmp_path, capsys):
    code, err = check_run(tmp_path, capsys, TINY)   # the base of the cases: valid
    assert code == 0, err
    text = TINY + '\n[[boundary]]\nkind = "dirichlet"\nfield = "u"\ntags = ["bottom"]\n' \
        'components = ["y"]\nvalue = "1e-4*t"\n'
    refused(tmp_path, capsys, text, "[[boundary]] #4 tags", "u (y) on 'bottom'",
            "[[boundary]] #1")


def test_impermeable_over_a_given_v(tmp_path, capsys):
    """An impermeable entry and a v Dirichlet entry on the same component."""
    text = edit('kind = "impermeable"\ntags = ["bottom"]\n',
                'kind = "impermeable"\ntags = ["bottom"]\n\n[[boundary]]\nkind = '
                '"dirichlet"\nfield = "v"\ntags = ["bottom"]\ncomponents = ["y"]\nvalue = 0\n')
    refused(tmp_path, capsys, text, "[[boundary]] #3 tags", "v (y) on 'bottom'",
            "[[boundary]] #2")


def _mesh():
    return stacked_rectangles(x=(0, 1e-2), y=(0, 1e-2, 2e-2), n=2)


def _problem(**kw):
    return Problem(_mesh(), {"A": Material(), "B": Material()},
                   {"S": InterfaceSpec("A", "B")}, **kw)


def test_api_refuses_two_dirichlet_on_shared_facets():
    with pytest.raises(ValueError, match=r"#1 and #3 .* 'u' \(y\) on facets of 'bottom'"):
        Solver(_problem(dirichlet=[Dirichlet("u", ("bottom",)),
                                   Dirichlet("v", ("bottom",)),
                                   Dirichlet("u", ("bottom",), 1e-4, component=1)]))
    # tags meeting at a corner share vertices, not facets; v on other subdomains is another
    # condition
    pb = _problem(dirichlet=[Dirichlet("u", ("bottom",)), Dirichlet("u", ("left",)),
                             Dirichlet("v", ("left",), subdomains=("A",)),
                             Dirichlet("v", ("left",), 1e-3, subdomains=("B",))])
    pb.check()
    assert pb.dirichlet_conflict() is None


def test_mixture_traction_on_a_fully_prescribed_u(tmp_path, capsys):
    text = edit('kind = "traction"', 'kind = "dirichlet"\nfield = "u"\ntags = ["top"]\n'
                'value = 0\n\n[[boundary]]\nkind = "traction"')
    refused(tmp_path, capsys, text, "[[boundary]] #4 tags",
            "every component of u is prescribed on 'top'", "mixture traction")


def test_fluid_traction_on_a_fully_prescribed_v():
    with pytest.raises(ValueError, match="fluid traction on 'top'.*'v' is prescribed"):
        Solver(_problem(dirichlet=[Dirichlet("u", ("bottom",)), Dirichlet("v", ("top",))],
                        tractions=[Traction("fluid", ("top",))]))
    # one free component: the traction acts on it
    _problem(dirichlet=[Dirichlet("u", ("bottom",)), Dirichlet("v", ("top",), component=1)],
             tractions=[Traction("fluid", ("top",))]).check()


# -- rigid skeleton -------------------------------------------------------------------------
RIGID = edit('title = "tiny"', 'title = "tiny"\nrigid_skeleton = true',
             edit('kind = "traction"\nof = "mixture"', 'kind = "traction"\nof = "fluid"'))


def test_rigid_skeleton_with_a_moving_u(tmp_path, capsys):
    code, err = check_run(tmp_path, capsys, RIGID)   # the base of the rigid cases: valid
    assert code == 0, err
    text = edit("value = 0\n", 'value = ["0", "-1e-4*t"]\n', RIGID)
    refused(tmp_path, capsys, text, "[[boundary]] #1 value", "rigid_skeleton = true")


def test_rigid_skeleton_with_an_initial_u_s(tmp_path, capsys):
    text = edit("[time]", '[initial]\nu_s = ["1e-6*X", "0"]\n\n[time]', RIGID)
    refused(tmp_path, capsys, text, "[initial] u_s", "rigid_skeleton = true")


def test_rigid_skeleton_with_a_mixture_traction(tmp_path, capsys):
    text = edit('of = "fluid"', 'of = "mixture"', RIGID)
    refused(tmp_path, capsys, text, "[[boundary]] #3 tags", "rigid_skeleton = true fixes u")


def test_api_rigid_skeleton_refuses_moving_u_and_initial_u_s():
    with pytest.raises(ValueError, match="Dirichlet value of 'u' on 'top': rigid_skeleton"):
        Solver(_problem(dirichlet=[Dirichlet("u", ("top",), 1e-4, component=1)],
                        rigid_skeleton=True))

    def initial(key, X, Y, where):
        if key == "u_s":
            return np.array([1e-6 * X, 0 * X])
        return np.zeros((2,) + np.shape(X)) if key in ("v_s", "v_f") else 0 * X

    with pytest.raises(ValueError, match="initial value of 'u_s' is not 0"):
        Solver(_problem(initial=initial, rigid_skeleton=True))


# -- numerical options ----------------------------------------------------------------------
def test_newton_tolerances_of_one(tmp_path, capsys):
    text = edit("t_end = 2e-2", "t_end = 2e-2\nnewton_rtol = 1\nnewton_xtol = 1")
    refused(tmp_path, capsys, text, "[time] newton_rtol", "<= 0.1")
    with pytest.raises(ValueError, match="newton_xtol = 0.5 must be <= 0.1"):
        SolverOptions(newton_xtol=0.5).validate()
    with pytest.raises(ValueError, match="newton_rtol = 1 must be <= 0.1"):   # adaptive too
        SolverOptions(adaptive=True, newton_rtol=1).validate()


def test_linear_rtol_with_an_exact_solver(tmp_path, capsys):
    text = edit("t_end = 2e-2", 't_end = 2e-2\nlinear_solver = "superlu"\nlinear_rtol = 1e-3')
    refused(tmp_path, capsys, text, "[time] linear_rtol", "'superlu'")
    with pytest.raises(ValueError, match="linear_rtol = 0.001: not used by linear_solver = "
                       "'pardiso'"):
        SolverOptions(linear_solver="pardiso", linear_rtol=1e-3).validate()
    for name in ("auto", "pardiso-mixed"):
        SolverOptions(linear_solver=name, linear_rtol=1e-3).validate()
    opts = SolverOptions(linear_solver="superlu")
    opts.validate()
    assert opts.linear_rtol is None and opts.linear_forcing == 1e-3


@pytest.mark.parametrize("key", ["rtol = 1e-3", "atol = 1e-9", "dt_max = 1e-2",
                                 "max_order = 2", 'error_per = "unit step"',
                                 'error_fields = ["u"]'])
def test_adaptive_option_without_adaptive(tmp_path, capsys, key):
    text = edit("t_end = 2e-2", f"t_end = 2e-2\n{key}")
    refused(tmp_path, capsys, text, f"[time] {key.split()[0]}", "adaptive = true")


@pytest.mark.parametrize("key", ["order = 1", "retry = false"])
def test_fixed_step_option_with_adaptive(tmp_path, capsys, key):
    text = edit("t_end = 2e-2", f"t_end = 2e-2\nadaptive = true\n{key}")
    refused(tmp_path, capsys, text, f"[time] {key.split()[0]}", "not used with adaptive")


# -- command line ---------------------------------------------------------------------------
@pytest.mark.parametrize("argv, opt, needs", [
    (["mms", "--levels", "2", "--rtol", "1e-3"], "--rtol", "--adaptive"),
    (["mms", "--levels", "2", "--atol-u", "1e-9"], "--atol-u", "--adaptive"),
    (["mms", "--levels", "2", "--error-per", "unit step"], "--error-per", "--adaptive"),
    (["mms", "--levels", "2", "--max-order", "3"], "--max-order", "--adaptive"),
    (["channel", "--rtol", "1e-3"], "--rtol", "--adaptive"),
    (["mms", "--levels", "2", "--checkpoint-every", "5"], "--checkpoint-every",
     "--checkpoint or --resume"),
    (["mms", "--levels", "2", "--workers", "3"], "--workers", "--tasks"),
    (["mms", "--levels", "2", "--scheduler", "serial"], "--scheduler", "--tasks"),
])
def test_option_without_the_option_it_needs(capsys, argv, opt, needs):
    cli_refused(capsys, argv, f"{opt}: only used with {needs}")


def test_adaptive_option_on_resume(tmp_path, capsys):
    """A resumed study is not adaptive (checkpoints are fixed-step only): --rtol there
    would be ignored."""
    (tmp_path / "ck").mkdir()
    cli_refused(capsys, ["mms", "--levels", "2", "--resume", str(tmp_path / "ck"),
                         "--rtol", "1e-6"], "--rtol: only used with --adaptive")


def test_set_with_a_newline(tmp_path, capsys):
    refused(tmp_path, capsys, TINY, "--set", "control character U+000A",
            extra=("--set", "time.dt=1e-2\ntime.t_end=1"))


def test_repeated_levels(capsys):
    cli_refused(capsys, ["mms", "--levels", "2", "2"], "--levels 2 2", "level 2")


def test_grading_ratio_the_mesh_cannot_have(capsys):
    from skporo.studies.channel import (
        MAX_GRADING_RATIO,
        channel_grading,
        channel_problem,
        mesh_grading_ratio,
    )

    cli_refused(capsys, ["channel", "--grading-ratio", "1e300"], "--grading-ratio 1e+300",
                "<= 2")
    _, prm = channel_problem(1.0, 1.0, 0.1, 1e3, n=2, h_interface=None)
    with pytest.raises(ValueError, match="grading_ratio = 3.0 must be > 1 and <= 2"):
        channel_grading(prm, n=2, h_interface=1e-5, grading_ratio=3.0)
    # the ratio the mesh has is at most the bound, and is what the JSON records
    pb, _ = channel_problem(1.0, 1.0, 0.1, 1e3, n=2, h_interface=1e-5,
                            grading_ratio=MAX_GRADING_RATIO)
    assert 1.0 < mesh_grading_ratio(pb.mesh) <= MAX_GRADING_RATIO * (1 + 1e-9)


# -- samples --------------------------------------------------------------------------------
def _l_shaped_mesh(path):
    """An L-shaped mesh file (the square [0, 2e-2]^2 without its upper right quarter),
    one subdomain ``tag1``."""
    import meshio
    from skfem import MeshTri

    m = MeshTri.init_tensor(np.linspace(0, 2e-2, 5), np.linspace(0, 2e-2, 5))
    mid = m.p[:, m.t].mean(axis=1)
    t = m.t[:, ~((mid[0] > 1e-2) & (mid[1] > 1e-2))]
    used = np.unique(t)
    index = -np.ones(m.p.shape[1], dtype=int)
    index[used] = np.arange(used.size)
    pts = np.vstack([m.p[:, used], np.zeros(used.size)]).T
    tag = np.ones(t.shape[1], dtype=int)
    meshio.write(path, meshio.Mesh(pts, [("triangle", index[t].T)], cell_data={
        "gmsh:physical": [tag], "gmsh:geometrical": [tag]}), file_format="gmsh22",
        binary=False)


L_SHAPED = """\
[mesh]
file = "L.msh"

[materials.tag1]
rho_s = 1.05e3
rho_f = 1e3
mu_D = 1e-3
mu_B_bar = 1e-3
mu_f_bar = 1e-3
phi_Rs = 0.2
kappa_s = 1e-12
mu_Re = 1e3

[time]
dt = 1e-2
t_end = 2e-2

[[output.lines]]
name = "diagonal"
from = [5e-3, 1.8e-2]
to = [1.8e-2, 5e-3]
n = 11
"""


def test_sample_line_leaving_the_domain(tmp_path, capsys):
    """Both ends inside the L, the middle across the missing quarter: the samples there
    would be NaN rows."""
    _l_shaped_mesh(tmp_path / "L.msh")
    line = refused(tmp_path, capsys, L_SHAPED, "[[output.lines]] #1", "'diagonal'",
                   "sample point 5 of 11", "(0.0102, 0.0128)")
    assert "lies outside" in line
    ok = edit("to = [1.8e-2, 5e-3]", "to = [5e-3, 5e-3]", L_SHAPED)   # inside the L
    code, err = check_run(tmp_path, capsys, ok)
    assert code == 0, err
