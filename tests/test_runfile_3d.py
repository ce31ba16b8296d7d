"""Run files in 3D (issue #15): the dimension comes from the mesh (``stacked_boxes``,
``sphere_inclusion`` or a file with tetrahedra), vectors and points have three
components, ``Z`` is a coordinate. The 3D example run file equals its Python twin; a
plane-strain run file and its one-layer 3D extrusion agree, closer on the finer mesh;
bad 3D input names the table and the key; the outputs hold three components."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from skporo.runfile import RunFileError, load_run, run_file

EXAMPLES = Path(__file__).parents[1] / "skporo" / "examples"
EXAMPLE_3D = EXAMPLES / "own_problem_3d.toml"
QUICK = {"mesh.n": 2, "time.dt": 1e-2, "time.t_end": 0.03, "output.times": [],
         "time.linear_solver": "superlu"}


def write(tmp_path, text, name="run.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_3d_run_file_equals_the_python_problem(tmp_path):
    """The example's run file and :func:`own_problem.build_3d`: every block of the final
    state equal to 1e-12 relative to its largest value, the same Newton iterations."""
    from skporo.examples import own_problem
    from skporo.solver import Solver, SolverOptions

    toml = run_file(EXAMPLE_3D, quiet=True, output=tmp_path / "out",
                    overrides={**QUICK, "output.series": False})
    py = Solver(own_problem.build_3d(n=2)).run(SolverOptions(dt=1e-2, t_end=0.03,
                                                             linear_solver="superlu"))
    L = py.solver.layout
    assert toml.solver.disc.dim == 3 and toml.solver.layout.size == L.size
    for name in L.fields:
        a, b = toml.states[-1][L.slice(name)], py.states[-1][L.slice(name)]
        assert np.abs(b).max() > 0, name
        assert np.abs(a - b).max() <= 1e-12 * np.abs(b).max(), name
    assert toml.stats.newton_iterations == py.stats.newton_iterations


SYMMETRY = """
[[boundary]]
kind = "dirichlet"
field = "u"
tags = ["back", "front"]
components = ["z"]
value = 0

[[boundary]]
kind = "impermeable"
tags = ["back", "front"]
"""


def test_one_layer_extrusion_gives_the_plane_strain_run(tmp_path):
    """The 2D example on the 3D example's layers, and the 3D example one cell deep with
    u_z = v_z = 0 on back and front: the largest pressure of each layer agrees within 5 %
    at n = 2 and closer at n = 4 (different meshes, the same plane-strain limit)."""
    base3 = EXAMPLE_3D.read_text().split("[output]")[0]
    base2 = (EXAMPLES / "own_problem.toml").read_text().split("[output]")[0]
    base2 = base2.replace("y = [0.0, 8e-3, 1e-2]", "y = [0.0, 5e-3, 1e-2]")
    diffs = []
    for n in (2, 4):
        t3 = base3.replace("z = [0.0, 1e-2]", f"z = [0.0, {1e-2 / n!r}]") + SYMMETRY
        ov = {"mesh.n": n, "time.dt": 1e-2, "time.t_end": 0.05, "output.series": False}
        r3 = run_file(write(tmp_path, t3, f"b{n}.toml"), quiet=True, overrides=ov,
                      output=tmp_path / f"b{n}")
        r2 = run_file(write(tmp_path, base2, f"r{n}.toml"), quiet=True, overrides=ov,
                      output=tmp_path / f"r{n}")
        d = [abs(np.abs(r3.field(f"p:{k}")).max() / np.abs(r2.field(f"p:{k}")).max() - 1)
             for k in ("A", "B")]
        diffs.append(max(d))
    assert diffs[0] < 0.05 and diffs[1] < diffs[0], diffs


BAD_3D = [
    # (old, new, expected message)
    ('solid = ["0", "-g*rho_s*phi_Rs", "0"]', 'solid = ["0", "-g*rho_s*phi_Rs"]',
     r"\[body_force\] solid: expected a list of 3 expressions \(components x, y, z\)"),
    ('value = ["0", "-depth*Min(t/t_ramp, 1)", "0"]', 'value = ["0", "-depth*Min(t/t_ramp, 1)"]',
     r"\[\[boundary\]\] #3 value: 2 expressions for 3 component\(s\) x, y, z"),
    ('at = [[5e-3, 2.5e-3, 5e-3], [5e-3, 7.5e-3, 5e-3]]', 'at = [[5e-3, 2.5e-3], [5e-3, 7.5e-3]]',
     r"\[\[output.points\]\] #1 at\[0\]: expected a point \[X, Y, Z\] \[m\]"),
    ('at = [[5e-3, 2.5e-3, 5e-3], [5e-3, 7.5e-3, 5e-3]]', 'at = [5e-3, 2.5e-3, 2e-2]',
     r"\[\[output.points\]\] #1 at: point \(0.005, 0.0025, 0.02\) lies outside the mesh"),
    ('to = [5e-3, 1e-2, 5e-3]', 'to = [5e-3, 1e-2]',
     r"\[\[output.lines\]\] #1 to: expected a point \[X, Y, Z\]"),
    ('z = [0.0, 1e-2]\n', '',
     r"\[mesh\] z: missing"),
    ('z = [0.0, 1e-2]', 'z = [1e-2, 0.0]',
     r"\[mesh\] z: coordinates must increase"),
    ('tags = ["top"]\nvalue = ["0"', 'tags = ["top"]\ncomponents = ["x", "w", "z"]\nvalue = ["0"',
     r"\[\[boundary\]\] #3 components: 'w' is not a component \(x, y, z\)"),
    ('fluid = ["0", "-g*rho_f*(1 - phi_Rs)", "0"]', 'fluid = ["0", "-g*rho_f*(1 - phi_Rs)", "W"]',
     r"unknown name 'W'"),
    ('geometry = "stacked_boxes"', 'geometry = "stacked_boxs"',
     r"\[mesh\] geometry: 'stacked_boxs' is not one of .* \(did you mean 'stacked_boxes'\?\)"),
]


@pytest.mark.parametrize("old, new, message", BAD_3D, ids=[b[2][:40] for b in BAD_3D])
def test_bad_3d_input_names_table_and_key(tmp_path, old, new, message):
    text = EXAMPLE_3D.read_text()
    assert old in text
    with pytest.raises(RunFileError, match=message):
        load_run(write(tmp_path, text.replace(old, new, 1)), output=tmp_path / "out")


BAD_2D = [
    ('tags = ["top"]\ncomponents = ["x", "y"]', 'tags = ["top"]\ncomponents = ["x", "z"]',
     r"\[\[boundary\]\] #3 components: 'z' is not a component \(x, y\)"),
    ('fluid = ["0", "-g*rho_f*(1 - phi_Rs)"]', 'fluid = ["0", "-g*rho_f*(1 - phi_Rs)", "0"]',
     r"\[body_force\] fluid: expected a list of 2 expressions \(components x, y\)"),
    ('value = ["0", "-depth*Min(t/t_ramp, 1)"]', 'value = ["Z", "-depth*Min(t/t_ramp, 1)"]',
     r"unknown name 'Z'.*\(coordinates are the reference X, Y \[m\]\)"),
    ('[parameters]\n', '[parameters]\nZ = 1\n',
     r"\[parameters\] Z: reserved name"),
]


@pytest.mark.parametrize("old, new, message", BAD_2D, ids=[b[2][:40] for b in BAD_2D])
def test_3d_words_in_a_2d_run_file_are_refused(tmp_path, old, new, message):
    text = (EXAMPLES / "own_problem.toml").read_text()
    assert old in text
    with pytest.raises(RunFileError, match=message):
        load_run(write(tmp_path, text.replace(old, new, 1)), output=tmp_path / "out")


def test_3d_mesh_file_gives_the_built_in_solution(tmp_path):
    """The example's boxes written as a gmsh file (physical volumes A, B; physical
    surfaces for every tag and the interface) and given as ``[mesh] file``: the same
    solution as ``geometry = "stacked_boxes"`` (the dimension is read from the file)."""
    import meshio

    from skporo.fem.geometry import stacked_boxes

    ref = stacked_boxes(x=(0.0, 1e-2), y=(0.0, 5e-3, 1e-2), z=(0.0, 1e-2), n=2)
    tags = np.where(np.isin(np.arange(ref.nelements), ref.subdomains["B"]), 2, 1)
    surf = list(ref.boundaries)
    tri = np.vstack([ref.facets[:, ref.boundaries[s]].T for s in surf])
    ttags = np.concatenate([np.full(len(ref.boundaries[s]), 10 + i)
                            for i, s in enumerate(surf)])
    field_data = {"A": np.array([1, 3]), "B": np.array([2, 3])}
    field_data.update({s: np.array([10 + i, 2]) for i, s in enumerate(surf)})
    meshio.write(tmp_path / "boxes.msh",
                 meshio.Mesh(ref.p.T, [("tetra", ref.t.T), ("triangle", tri)],
                             cell_data={"gmsh:physical": [tags, ttags]},
                             field_data=field_data), file_format="gmsh22", binary=False)
    text = EXAMPLE_3D.read_text()
    mesh_table = text[text.index("[mesh]"):text.index("# 2. Materials")]
    text = text.replace(mesh_table, '[mesh]\nfile = "boxes.msh"\n\n')
    ov = {**QUICK, "output.series": False}
    ov.pop("mesh.n")
    a = run_file(write(tmp_path, text), quiet=True, output=tmp_path / "a", overrides=ov)
    b = run_file(EXAMPLE_3D, quiet=True, output=tmp_path / "b",
                 overrides={**QUICK, "output.series": False})
    assert a.solver.disc.dim == 3
    assert np.abs(a.states[-1] - b.states[-1]).max() <= 1e-12 * np.abs(b.states[-1]).max()


@pytest.fixture(scope="module")
def run_3d(tmp_path_factory):
    """The 3D example through ``skporo run`` (n = 2, 3 steps, every output)."""
    from skporo.cli import main

    out = tmp_path_factory.mktemp("run3d") / "out"
    args = ["run", str(EXAMPLE_3D), "--output", str(out), "--quiet"]
    for k, v in {**QUICK, "output.times": [0.01]}.items():
        args += ["--set", f"{k}={json.dumps(v)}"]
    assert main(args) == 0
    res = run_file(EXAMPLE_3D, quiet=True, output=out.parent / "again",
                   overrides={**QUICK, "output.times": [0.01], "output.series": False})
    return out, res


def _csv(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], np.array(rows[1:], dtype=float)


def test_3d_outputs_hold_three_components(run_3d):
    """Point and line CSVs have X, Y, Z and the x, y, z components; the point values are
    :meth:`Result.evaluate`; the line crosses the interface once, inserted twice with
    each side's pressure; the series holds tetra10 cells with 3-component vectors; the
    summary has the interface's jump norms."""
    import meshio

    out, res = run_3d
    head, rows = _csv(out / "points_centres.csv")
    assert head[:5] == ["t [s]", "point", "X [m]", "Y [m]", "Z [m]"]
    assert head[5:8] == ["u_s_x [m]", "u_s_y [m]", "u_s_z [m]"] and head[8] == "p [Pa]"
    last = rows[rows[:, 0] == res.times[-1]]
    P = last[:, 2:5].T
    assert np.allclose(last[:, 5:8].T, res.evaluate("u_s", P), rtol=0, atol=1e-15)
    assert np.allclose(last[:, 8], res.evaluate("p", P), rtol=1e-12)
    assert np.all(last[:, 6] < 0)                      # squeezed down
    head, rows = _csv(out / "line_vertical.csv")
    assert head[:5] == ["t [s]", "s [m]", "X [m]", "Y [m]", "Z [m]"]
    last = rows[rows[:, 0] == res.times[-1]]
    s, p = last[:, 1], last[:, head.index("p [Pa]")]
    (k,) = np.nonzero(np.diff(s) == 0)[0]
    assert s[k] == pytest.approx(5e-3)
    A = float(res.evaluate("p", last[k, 2:5], subdomain="A"))
    B = float(res.evaluate("p", last[k, 2:5], subdomain="B"))
    assert (p[k], p[k + 1]) == pytest.approx((A, B), rel=1e-12) and abs(A - B) > 0
    pvd = out / "series" / "series.pvd"
    frames = sorted((out / "series" / "frames").glob("*_volume_*.vtu"))
    assert pvd.is_file() and len(frames) == 3          # t = 0, 0.01, 0.03
    m = meshio.read(frames[-1])
    assert {c.type for c in m.cells} == {"tetra10"}
    assert m.point_data["u_s"].shape[1] == 3 and m.point_data["v_flt"].shape[1] == 3
    summary = json.loads((out / "summary.json").read_text())
    assert summary["times"] == pytest.approx([0.0, 0.01, 0.03])
    assert set(summary["interfaces"]["S"]) == {"vflt_n", "vflt_t", "p"}
    assert summary["interfaces"]["S"]["p"] > 0


def test_sphere_inclusion_geometry(tmp_path):
    """``geometry = "sphere_inclusion"`` (gmsh): a 3D mesh with the ball B, the matrix A
    and the interface S; :func:`load_run` (what ``--check`` does) builds it, no solve."""
    pytest.importorskip("gmsh")
    text = EXAMPLE_3D.read_text()
    mesh_table = text[text.index("[mesh]"):text.index("# 2. Materials")]
    text = text.replace(mesh_table, '[mesh]\ngeometry = "sphere_inclusion"\nL = 1e-2\n'
                        'h = 3e-3\n\n')
    run = load_run(write(tmp_path, text), output=tmp_path / "out")
    mesh = run.problem.mesh
    assert mesh.dim() == 3 and set(mesh.subdomains) == {"A", "B"}
    assert "S" in mesh.boundaries and np.all(mesh.f2t[1, mesh.boundaries["S"]] >= 0)


def test_bad_sphere_inclusion_is_refused_before_any_solve(tmp_path):
    """A ball that does not fit in the cube is refused naming ``[mesh] geometry``, and no
    output directory is written."""
    pytest.importorskip("gmsh")
    text = EXAMPLE_3D.read_text()
    mesh_table = text[text.index("[mesh]"):text.index("# 2. Materials")]
    text = text.replace(mesh_table, '[mesh]\ngeometry = "sphere_inclusion"\nL = 1e-2\n'
                        'radius = 6e-3\n\n')
    with pytest.raises(RunFileError, match=r"\[mesh\] geometry: .*radius = 0.006 must lie "
                                           r"in \(0, L/2"):
        load_run(write(tmp_path, text), output=tmp_path / "out")
    with pytest.raises(RunFileError, match=r"\[mesh\] h_sphere: expected a positive"):
        load_run(write(tmp_path, text.replace("radius = 6e-3", "h_sphere = 0")),
                 output=tmp_path / "out")
    assert not (tmp_path / "out").exists()
