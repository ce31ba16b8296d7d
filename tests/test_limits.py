"""Size and time sanity (issue 22, item 6): runs beyond the machine or beyond any wait,
data that fail somewhere in [0, t_end], and late or internal failures, refused before any
mesh is built or any solve started, with one line naming the item and exit code 2."""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pytest

import mms
from skporo.cli import main as skporo_main
from skporo.solver import Solver

MATERIALS = """
[materials.A]
rho_s = 1.05e3
rho_f = 1e3
phi_Rs = 0.2
kappa_s = 1e-12
mu_Re = 1e3
mu_D = 1e-3
mu_B_bar = 1e-3
mu_f_bar = 1e-3

[materials.B]
rho_s = 1.1e3
rho_f = 1e3
phi_Rs = 0.6
kappa_s = 1e-14
mu_Re = 1e4
mu_D = 1e-3
mu_B_bar = 1e-3
mu_f_bar = 1e-3
"""

MESH_2D = """
[mesh]
geometry = "stacked_rectangles"
x = [0.0, 1e-2]
y = [0.0, 1e-2, 2e-2]
n = 2
"""

RUN = """{top}
{mesh}
{materials}
[interfaces.S]
minus = "A"
plus = "B"

[[boundary]]
kind = "dirichlet"
field = "u"
tags = ["bottom"]
value = 0

[[boundary]]
kind = "dirichlet"
field = "u"
tags = ["top"]
components = ["y"]
value = "{value}"
{body}
[time]
dt = {dt}
t_end = 0.02

[output]
series = false
{output}"""


def run_file(tmp, top="", mesh=MESH_2D, value="-1e-4*Min(t/0.01, 1)", body="", dt="1e-3",
             output="", name="run.toml"):
    path = Path(tmp) / name
    path.write_text(RUN.format(top=top, mesh=mesh, materials=MATERIALS, value=value,
                               body=body, dt=dt, output=output))
    return str(path)


def _refuse(*a, **kw):
    raise AssertionError("a mesh was built or a solve started for a refused input")


@pytest.fixture
def nothing_built(monkeypatch):
    """Every mesher and the solver fail if called."""
    import skporo.fem.geometry as geometry
    import skporo.fem.geometry3d as geometry3d
    import skporo.studies.channel as channel
    import skporo.studies.inclusion as inclusion
    import skporo.studies.mms_problem as mms_problem

    for mod, names in ((geometry, ("stacked_rectangles", "stacked_boxes", "inclusion_mesh")),
                       (geometry3d, ("sphere_inclusion_mesh",)),
                       (mms_problem, ("stacked_rectangles", "stacked_boxes")),
                       (channel, ("stacked_rectangles",))):
        for name in names:
            monkeypatch.setattr(mod, name, _refuse)
    if hasattr(inclusion, "inclusion_mesh"):
        monkeypatch.setattr(inclusion, "inclusion_mesh", _refuse)
    monkeypatch.setattr(Solver, "__init__", _refuse)


def refused(argv, capsys, *pieces, seconds=5.0):
    """``skporo argv`` exits 2 within ``seconds`` with one line holding ``pieces``."""
    t0 = time.perf_counter()
    code = skporo_main(argv)
    wall = time.perf_counter() - t0
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("skporo: error: "), err
    for piece in pieces:
        assert piece in err, (piece, err)
    assert wall < seconds, wall
    return err


# -- sizes ---------------------------------------------------------------------------------
def test_run_file_n_1e6(tmp_path, capsys, nothing_built):
    f = run_file(tmp_path, mesh=MESH_2D.replace("n = 2", "n = 1000000"))
    refused(["run", f], capsys, "run.toml: [mesh] n:", "GB", "n = 1000000", "2D",
            "this machine has", "--allow-large", "allow_large = true")


def test_run_file_3d_n_3000(tmp_path, capsys, nothing_built):
    mesh = MESH_2D.replace("stacked_rectangles", "stacked_boxes").replace(
        "n = 2", "z = [0.0, 1e-2]\nn = 3000")
    f = run_file(tmp_path, mesh=mesh)
    refused(["run", f, "--check"], capsys, f, "[mesh] n:", "3D", "GB")


def test_mms_levels_100000(capsys, nothing_built):
    refused(["mms", "--levels", "8", "100000"], capsys, "--levels 100000: estimated",
            "n = 100000", "2D", "GB", "--allow-large overrides")


def test_mms_3d_levels_3000(capsys, nothing_built):
    refused(["mms", "--case", "cjg-two-cubes", "--levels", "3000"], capsys,
            "--levels 3000", "3D", "GB")


def test_channel_n_beyond_memory(capsys, nothing_built):
    refused(["channel", "--n", "100000"], capsys, "--n 100000", "GB", "--allow-large")


def test_sample_line_of_3e8_points(tmp_path, capsys, nothing_built):
    line = ('[[output.lines]]\nname = "v"\nfrom = [5e-3, 0.0]\nto = [5e-3, 2e-2]\n'
            "n = 300000000\n")
    refused(["run", run_file(tmp_path, output=line)], capsys, "[[output.lines]] #1 n:",
            "300000000 sample points", "limit of 100000")


def test_gmsh_sizes_1e_7_estimated_before_meshing(tmp_path, capsys, nothing_built):
    mesh = '[mesh]\ngeometry = "inclusion"\nh = 1e-7\nh_circle = 1e-7\n'
    refused(["run", run_file(tmp_path, mesh=mesh)], capsys, "[mesh] h, h_circle:",
            "estimated", "GB")


def test_inclusion_h_1e_7(capsys, nothing_built):
    pytest.importorskip("gmsh")
    refused(["inclusion", "--h", "1e-7"], capsys, "--h 1e-07", "GB", "--allow-large")


@pytest.mark.parametrize("argv,pieces", [
    (["mms", "--t-end", "1e300"], ["--dt 0.001 and --t-end 1e+300", "time steps", "1e6"]),
    (["mms", "--dt", "1e-9"], ["--dt 1e-09 and --t-end 0.1", "1e8 time steps"]),
    (["inclusion", "--dt", "1e-9"], ["--dt 1e-09", "time steps"]),
], ids=["t-end-1e300", "dt-1e-9", "inclusion-dt-1e-9"])
def test_step_count(argv, pieces, capsys, nothing_built):
    if argv[0] == "inclusion":
        pytest.importorskip("gmsh")
    refused(argv, capsys, *pieces)


def test_run_file_steps(tmp_path, capsys, nothing_built):
    refused(["run", run_file(tmp_path, dt="1e-9")], capsys, "[time] dt = 1e-09",
            "2e7 time steps")


def test_min_of_800_terms_in_a_run_file(tmp_path, capsys, nothing_built):
    value = "-1e-4*Min(" + ", ".join(f"t/{i + 1}" for i in range(800)) + ")"
    refused(["run", run_file(tmp_path, value=value)], capsys, "[[boundary]] #2 value",
            "Min/Max with more than", seconds=3.0)


def test_parse_budget_of_case_files(tmp_path, capsys, nothing_built):
    text = (Path(mms.__file__).parent / "cases" / "cjg-two-squares-small.toml").read_text()
    old = 'p = "p_o*(1 - cos(pi*t/t_o))*cos(pi*(x + y)/L)"'
    assert text.count(old) == 1
    terms = "+".join(f"sin({i}*x/L)*cos({i}*y/L)*t" for i in range(190))
    (tmp_path / "big.toml").write_text(text.replace(old, f'p = "{terms}"'))
    refused(["mms", "--case", str(tmp_path / "big.toml"), "--no-cache"], capsys,
            "fields.A.p", "more than 2000 terms", seconds=3.0)


def test_parse_budget_is_fast():
    import sympy as sp

    from mms.expr import ExpressionError, parse_expression

    t = sp.Symbol("t", real=True)
    t0 = time.perf_counter()
    with pytest.raises(ExpressionError, match="Min/Max with more than 32 arguments"):
        parse_expression("Min(" + ", ".join(f"t*{i}" for i in range(800)) + ")", {"t": t})
    assert time.perf_counter() - t0 < 1.0
    parse_expression("Min(" + ", ".join(f"t*{i}" for i in range(8)) + ")", {"t": t})


# -- expressions over the time interval ----------------------------------------------------
@pytest.mark.parametrize("value,pieces", [
    ("-1e-4/(t - 0.01)", ["[[boundary]] #2 value (y)", "infinite", "t = 0.01 s"]),
    ("-1e-4*(0.015 - t)**0.5", ["[[boundary]] #2 value (y)", "not real", "t = 0.016 s"]),
    ("1e-4*acos(200*t)", ["[[boundary]] #2 value (y)", "not real", "t = 0.006 s"]),
    ("acos(2)", ["[[boundary]] #2 value", "not real", "1.31696j"]),
], ids=["pole", "sqrt-negative", "acos-in-time", "acos-2"])
def test_data_fail_before_the_solve(value, pieces, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(Solver, "__init__", _refuse)
    refused(["run", run_file(tmp_path, value=value)], capsys, "run.toml", *pieces)


def test_body_force_and_initial_data_over_time(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(Solver, "__init__", _refuse)
    body = '[body_force]\nfluid = ["0", "-1e3/(t - 0.012)"]\n'
    refused(["run", run_file(tmp_path, body=body)], capsys, "[body_force] fluid[1]",
            "infinite", "t = 0.012 s", "in 'A'")
    initial = '[initial]\np = "log(X - 5e-3)"\n'
    refused(["run", run_file(tmp_path, body=initial)], capsys, "[initial] p:", "t = 0 s")


def test_check_times_are_the_step_times():
    from skporo.runfile import check_times
    from skporo.solver import SolverOptions

    opts = SolverOptions(dt=1e-3, t_end=0.02)
    assert np.array_equal(check_times(opts), [n * opts.dt for n in range(21)])
    long = check_times(SolverOptions(dt=1e-6, t_end=1.0))
    assert long.size < 50 and long[0] == 0 and long[-1] == 1e6 * 1e-6
    assert 1e-6 in long and 999_999 * 1e-6 in long


# -- late or internal failures made early ---------------------------------------------------
def test_h_interface_1e_300(capsys, nothing_built):
    refused(["channel", "--h-interface", "1e-300"], capsys, "--h-interface 1e-300:",
            "below", "geometric tolerance")


def test_run_file_h_interface_1e_300(tmp_path, capsys, nothing_built):
    mesh = MESH_2D + "h_interface = 1e-300\n"
    refused(["run", run_file(tmp_path, mesh=mesh)], capsys, "[mesh] h_interface:",
            "1e-300 m is below")


def test_symlink_loop_as_output_folder(tmp_path, capsys, nothing_built):
    os.symlink(tmp_path / "loop", tmp_path / "loop")
    refused(["mms", "--vtu", str(tmp_path / "loop")], capsys, "--vtu", "loop of symbolic")
    refused(["run", run_file(tmp_path), "--output", str(tmp_path / "loop")], capsys,
            "--output", "loop of symbolic links")


def test_binary_run_file(tmp_path, capsys, nothing_built):
    (tmp_path / "bin.toml").write_bytes(bytes(range(256)))
    refused(["run", str(tmp_path / "bin.toml")], capsys, "bin.toml is not a TOML run file")
    (tmp_path / "nul.toml").write_bytes(b"a = 1\0\n")
    refused(["run", str(tmp_path / "nul.toml")], capsys, "nul.toml is not a TOML run file")
    if Path("/bin/ls").is_file():
        refused(["run", "/bin/ls"], capsys, "/bin/ls is not a TOML run file")


# -- the override ---------------------------------------------------------------------------
def test_allow_large_lifts_the_memory_estimate(tmp_path, capsys, monkeypatch):
    from skporo import limits

    monkeypatch.setattr(limits, "machine_memory", lambda: 1e6)
    argv = ["mms", "--levels", "2", "--t-end", "0.002", "--quiet"]
    refused(argv, capsys, "--levels 2: estimated", "this machine has 0.001 GB")
    assert skporo_main(argv + ["--allow-large"]) == 0
    f = run_file(tmp_path)
    refused(["run", f, "--check"], capsys, "[mesh] n:", "allow_large = true")
    assert skporo_main(["run", f, "--check", "--allow-large"]) == 0
    assert skporo_main(["run", run_file(tmp_path, top="allow_large = true", name="a.toml"),
                        "--check"]) == 0


def test_allow_large_lifts_steps_and_samples(tmp_path, capsys, monkeypatch):
    from skporo import limits

    monkeypatch.setattr(limits, "MAX_STEPS", 5)
    monkeypatch.setattr(limits, "MAX_SAMPLE_POINTS", 10)
    f = run_file(tmp_path)
    refused(["run", f, "--check"], capsys, "[time] dt = 0.001, t_end = 0.02: 20 time steps")
    assert skporo_main(["run", f, "--check", "--allow-large"]) == 0
    line = '[[output.lines]]\nname = "v"\nfrom = [5e-3, 0.0]\nto = [5e-3, 2e-2]\nn = 41\n'
    g = run_file(tmp_path, top="allow_large = false", output=line, name="b.toml")
    refused(["run", g, "--check", "--set", "time.dt=4e-3"], capsys, "n: 41 sample points")
    assert skporo_main(["run", g, "--check", "--allow-large"]) == 0


# -- the model ------------------------------------------------------------------------------
@pytest.mark.parametrize("dim,n_unknowns,solver,peak", [
    (2, 141_385, "pardiso", 1308 * 2**20), (2, 561_289, "pardiso", 5058 * 2**20),
    (2, 561_289, "auto", 3803 * 2**20), (2, 141_385, "superlu", 2766 * 2**20),
    (3, 59_628, "pardiso", 2450 * 2**20), (3, 190_188, "pardiso", 9.0e9),
    (3, 26_592, "superlu", 948 * 2**20),
])
def test_memory_model_against_measured_peaks(dim, n_unknowns, solver, peak):
    """Never above a measured peak by more than 2 % (it refuses what cannot fit, not
    what does), and within 25 % of it from 5e4 unknowns."""
    from skporo import limits

    est = limits.memory_bytes(n_unknowns, dim, solver)
    assert est <= 1.02 * peak
    if n_unknowns >= 50_000:
        assert est >= 0.75 * peak


def test_krylov_3d_model_at_the_measured_peaks():
    """The 3D Krylov model: within 2 % of the n = 16 peak it is calibrated on (2 179 MiB,
    438 092 unknowns, bench_scale.py --steps 1, scale_memory_final.json) and below the
    n = 12 one (1 136 MiB, 190 188 unknowns)."""
    from skporo import limits

    peak16, peak12 = 2179 * 2**20, 1136 * 2**20
    assert abs(limits.memory_bytes(438_092, 3, "krylov") / peak16 - 1) < 0.02
    assert limits.memory_bytes(190_188, 3, "krylov") <= peak12


@pytest.mark.parametrize("dim,kw,low", [(2, {"n": 16}, 0.9), (2, {"n": 5, "ny": (3, 7)}, 0.7),
                                        (3, {"z": (0.0, 1e-2)}, 0.7)])
def test_element_count_without_the_mesh(dim, kw, low):
    """Exact element counts; unknowns a little low (the nodes on the boundary are not in
    the per-element count: 0.95 of them at 2D n = 16, 0.73 at 3D n = 4), never high."""
    from skporo import limits
    from skporo.fem.geometry import stacked_boxes, stacked_rectangles

    kw = dict(kw)
    x, y, n = (0.0, 1e-2), (0.0, 1e-2, 2.5e-2), kw.pop("n", 4)
    build = stacked_boxes if dim == 3 else stacked_rectangles
    mesh = build(x=x, y=y, n=n, names=("A", "B"), **kw)
    assert limits.stacked_elements(x, y, n, **kw) == mesh.nelements
    N = limits.unknowns(mesh.nelements, dim)
    assert low < N / _unknowns_of(mesh) <= 1.0


def _unknowns_of(mesh):
    from skporo.model.materials import Material
    from skporo.model.problem import InterfaceSpec, Problem

    return Solver(Problem(mesh, {"A": Material(), "B": Material()},
                          {"S": InterfaceSpec("A", "B")})).layout.size


def test_gmsh_element_estimates():
    from skporo import limits

    pytest.importorskip("gmsh")
    from skporo.fem.geometry import inclusion_mesh

    for kw in ({}, {"h_circle": 1e-2 / 128}, {"h_circle": 1e-2 / 128, "layer": (1.5e-4, 1e-5)}):
        est, real = limits.inclusion_elements(**kw), inclusion_mesh(**kw).nelements
        assert 0.85 < est / real < 1.15, (kw, est, real)
