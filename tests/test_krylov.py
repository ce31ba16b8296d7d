"""The iterative linear solver (`skporo.fem.krylov`, ``linear_solver="krylov"``): GMRES
with the block preconditioner, on the engine's own Jacobians."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from skporo.errors import LinearSolverError, NewtonError
from skporo.fem.krylov import Krylov, KrylovOptions, fgmres
from skporo.fem.linsolve import SOLVERS, make_solver

ROOT = Path(__file__).parents[1]


def _system(case, n, dt=1e-3):
    """``(solver, K, b)``: the Jacobian (constraints as identity rows) of ``case`` at ``n``
    divisions at the state after one BDF1 step of ``dt`` [s] (default 1e-3), and Newton's
    right-hand side there (zero at the fixed dofs, as Newton passes it)."""
    from skporo.solver import Solver, SolverOptions
    from skporo.studies.verification import problem

    solver = Solver(problem(case, n))
    res = solver.run(SolverOptions(dt=dt, t_end=dt, linear_solver="superlu"))
    R, K = solver.jacobian(res.states[-1], constrained=True)
    b = -R
    b[solver.fixed] = 0.0
    return solver, K, b


def _block_errors(layout, x, ref):
    return {n: np.abs(x[layout.slice(n)] - ref[layout.slice(n)]).max()
            / np.abs(ref[layout.slice(n)]).max() for n in layout.fields}


@pytest.fixture(scope="module")
def two_cubes():
    import warnings

    import mms

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return mms.load("cjg-two-cubes")


@pytest.mark.parametrize("which, n", [("paper", 4), ("cubes", 2)])
def test_krylov_reaches_the_direct_solution(which, n, paper_case, two_cubes):
    """2D paper case (n = 4) and 3D two cubes (n = 2), every block present (``u``, two
    subdomains' ``v`` and ``p``, the interface multiplier) and Dirichlet identity rows:
    the preconditioned solve to a relative residual of 1e-12 equals SuperLU's solution
    to 1e-10 relative per block; the identity rows are found and solved exactly."""
    solver, K, b = _system(paper_case if which == "paper" else two_cubes, n)
    L = solver.layout
    assert {L.parse(nm)[0] for nm in L.fields} == {"u", "v", "p", "iota"}
    assert len([nm for nm in L.fields if nm.startswith("v:")]) == 2
    lu = make_solver("superlu")
    lu.factor(K.copy())
    ref = lu.solve(b)
    kr = make_solver("krylov", disc=solver.disc)
    assert isinstance(kr, Krylov) and kr.name == "krylov"
    kr.factor(K.copy())
    assert np.array_equal(kr.prec.decoupled, solver.fixed)
    x = kr.solve(b, rtol=1e-12)
    err = _block_errors(L, x, ref)
    assert max(err.values()) <= 1e-10, err
    assert np.array_equal(x[solver.fixed], b[solver.fixed])
    assert 0 < kr.last_iterations < 100
    # a loose tolerance is honoured: fewer iterations, a residual within it, not exact
    xl = kr.solve(b, rtol=1e-4)
    res = np.linalg.norm(kr.r * (b - K @ xl)) / np.linalg.norm(kr.r * b)
    assert res <= 1e-4 and kr.last_iterations < kr.history[-2]
    assert max(_block_errors(L, xl, ref).values()) > 1e-10


@pytest.mark.parametrize("schur", ["harmonic", "lumped", "selfp"])
def test_amg_schur_solve_reaches_the_direct_solution(schur, paper_case, two_cubes,
                                                     monkeypatch):
    """``schur_solver="amg"``: the Schur approximation solved by one V-cycle of a
    hierarchy of several levels (its coarsest level cut to 20 unknowns here, so that
    these small systems have more than one), 2D (n = 4) and 3D (n = 2), every block
    present: the solution equals SuperLU's to 1e-10 relative per block, in at most 1.5x
    the iterations of the exact LU of the approximation (plus 2); the stored hierarchy is
    the Schur part of ``stored_bytes``."""
    import skporo.fem.krylov.schur as KR

    monkeypatch.setattr(KR, "SCHUR_AMG_COARSE", 20)
    for case, n in ((paper_case, 4), (two_cubes, 2)):
        solver, K, b = _system(case, n)
        lu = make_solver("superlu")
        lu.factor(K.copy())
        ref = lu.solve(b)
        its = {}
        for method in ("lu", "amg"):
            kr = Krylov.from_discretization(solver.disc, KrylovOptions(
                schur=schur, schur_solver=method))
            kr.factor(K.copy())
            assert kr.prec.schur.method == method
            x = kr.solve(b, rtol=1e-12)
            assert max(_block_errors(solver.layout, x, ref).values()) <= 1e-10
            kr.solve(b, rtol=1e-6)
            its[method] = kr.last_iterations
            if method == "amg":
                assert len(kr.prec.schur.inverse._ml.levels) >= 2
                assert kr.prec.stored_bytes()["schur"] == kr.prec.schur.stored_bytes() > 0
        assert its["amg"] <= 1.5 * its["lu"] + 2, its


def test_auto_schur_solver_by_size(paper_case, two_cubes, monkeypatch):
    """``schur_solver="auto"`` (the default) takes the exact LU in 2D and in 3D below
    :data:`~skporo.fem.krylov.SCHUR_AMG_MIN` unknowns of the approximation, AMG in 3D
    from there (the dimension found from the rigid-body modes)."""
    import skporo.fem.krylov.schur as KR

    assert KrylovOptions().schur_solver == "auto"
    assert KR.schur_method("auto", KR.SCHUR_AMG_MIN - 1, 3) == "lu"
    assert KR.schur_method("auto", KR.SCHUR_AMG_MIN, 3) == "amg"
    assert KR.schur_method("auto", 10**9, 2) == "lu"
    assert KR.schur_method("lu", 10**9, 3) == "lu" and KR.schur_method("amg", 1, 2) == "amg"
    for case, n, dim in ((paper_case, 4, 2), (two_cubes, 2, 3)):
        solver, K, _ = _system(case, n)
        kr = Krylov.from_discretization(solver.disc)
        kr.factor(K.copy())
        assert kr.prec.schur.method == "lu"
        monkeypatch.setattr(KR, "SCHUR_AMG_MIN", kr.prec.schur.size)
        kr.factor(K.copy())
        assert kr.prec.schur.method == ("amg" if dim == 3 else "lu"), dim
        monkeypatch.undo()


def _iterations(case, n, rtol=1e-6, dt=1e-3):
    solver, K, b = _system(case, n, dt)
    kr = make_solver("krylov", disc=solver.disc)
    kr.factor(K)
    kr.solve(b, rtol=rtol)
    return kr.last_iterations


@pytest.fixture(scope="module")
def coarse_iterations(paper_case):
    return _iterations(paper_case, 8)


def test_iterations_bounded_in_h(paper_case, coarse_iterations):
    """Paper case, Newton's first right-hand side after one step, relative residual 1e-6:
    GMRES iterations at n = 16 at most 1.5x those at n = 8 (the issue's bounded-growth
    goal; PETSc's ``selfp`` Schur approximation, ``schur="selfp"``, takes 34, 47, 52
    iterations at n = 8, 16, 32 on these systems, the lumped one 37, 39, 35, with the
    AMG of commit 3101874; the default harmonic one 26, 26 at n = 8, 16)."""
    it16 = _iterations(paper_case, 16)
    assert coarse_iterations <= 60 and it16 <= 1.5 * coarse_iterations, \
        (coarse_iterations, it16)


def test_iterations_bounded_in_dt(paper_case):
    """Paper case, n = 8, GMRES iterations to 1e-6 on Newton's first right-hand side
    after one step of dt = 1e-5 s and of 1e-2 s: within 1.5x of each other (tighter
    than the issue's 2x spread goal, so that the lumped form fails it clearly). At
    1e-5 s inertia dominates the solid block at the element scale and the solid part of
    the Schur complement is a pressure Laplacian, at 1e-2 s the stiffness does and it is
    a pressure mass matrix: the lumped diagonal alone took 51 and 18 iterations (51 and
    25 with the AMG of commit 3101874), the default ``harmonic`` form, which has both,
    20 and 19."""
    small = _iterations(paper_case, 8, dt=1e-5)
    large = _iterations(paper_case, 8, dt=1e-2)
    assert max(small, large) <= 1.5 * min(small, large) and max(small, large) <= 60, \
        (small, large)


@pytest.mark.slow
def test_iterations_bounded_in_h_n32(paper_case, coarse_iterations):
    """As above, n = 32 against n = 8 (the n = 32 system takes ~15 s to build)."""
    it32 = _iterations(paper_case, 32)
    assert it32 <= 1.5 * coarse_iterations, (coarse_iterations, it32)


def test_failed_solve_raises(paper_case):
    """A solve that does not reach its tolerance in ``maxiter`` iterations raises
    :class:`LinearSolverError` (a :class:`NewtonError`) naming the solver, the iterations
    and the residual reached; never an inexact increment in silence."""
    solver, K, b = _system(paper_case, 4)
    kr = Krylov.from_discretization(solver.disc, KrylovOptions(maxiter=3, restart=2))
    kr.factor(K)
    with pytest.raises(LinearSolverError, match=r"'krylov'.*relative residual "
                       r"[0-9.]+e[-+]\d+ > 1\.0e-08 after 3 iterations"):
        kr.solve(b, rtol=1e-8)
    assert issubclass(LinearSolverError, NewtonError)


def test_failed_solve_fails_the_run(paper_case, monkeypatch):
    """Through Newton: the run stops with the Krylov solver's error (``retry=False``)."""
    from skporo.solver import Solver, SolverOptions
    from skporo.studies.verification import problem

    build = Krylov.from_discretization.__func__
    monkeypatch.setattr(Krylov, "from_discretization", classmethod(
        lambda cls, disc, options=None, debug=False:
        build(cls, disc, KrylovOptions(maxiter=2), debug)))
    solver = Solver(problem(paper_case, 4))
    with pytest.raises(LinearSolverError, match="after 2 iterations"):
        solver.run(SolverOptions(dt=1e-3, t_end=1e-3, linear_solver="krylov", retry=False))


@pytest.mark.parametrize("kw, match", [
    ({"momentum": "ilu"}, "KrylovOptions.momentum = 'ilu': unknown preconditioner"),
    ({"schur": "exact"}, "KrylovOptions.schur = 'exact': unknown Schur"),
    ({"rtol": 0.0}, r"KrylovOptions.rtol = 0.0 must be a number in \(0, 1\)"),
    ({"rtol": -1e-6}, "KrylovOptions.rtol = -1e-06"),
    ({"rtol": float("nan")}, "KrylovOptions.rtol = nan"),
    ({"rtol": True}, "KrylovOptions.rtol = True"),
    ({"restart": 0}, "KrylovOptions.restart = 0 must be an integer >= 1"),
    ({"restart": 2.5}, "KrylovOptions.restart = 2.5"),
    ({"maxiter": 0}, "KrylovOptions.maxiter = 0"),
    ({"schur_solver": "ilu"}, "KrylovOptions.schur_solver = 'ilu': unknown Schur solver "
     r"\(use auto, lu, amg\)"),
    ({"schur_solver": None}, "KrylovOptions.schur_solver = None"),
    ({"matrix": "float"}, "KrylovOptions.matrix = 'float': unknown matrix precision "
     r"\(use double, single\)"),
])
def test_bad_options(kw, match):
    with pytest.raises(ValueError, match=match):
        KrylovOptions(**kw)


def test_selectable_by_name(tmp_path):
    """``krylov`` is a solver name of the options, the run files and ``--solver``;
    ``auto`` without the discretization does not take it; ``krylov`` without one is a
    clear error."""
    from skporo.cli import build_parser
    from skporo.runfile import load_run
    from skporo.solver import SolverOptions

    assert "krylov" in SOLVERS
    SolverOptions(t_end=1e-3, linear_solver="krylov").validate()
    with pytest.raises(ValueError, match="krylov"):
        SolverOptions(t_end=1e-3, linear_solver="krylof").validate()
    assert make_solver("auto").name != "krylov"
    with pytest.raises(ValueError, match="needs the discretization"):
        make_solver("krylov")
    args = build_parser().parse_args(["mms", "--solver", "krylov"])
    assert args.solver == "krylov"
    example = ROOT / "skporo" / "examples" / "own_problem.toml"
    run = load_run(example, output=tmp_path, overrides={"mesh.n": 2,
                                                        "time.linear_solver": "krylov"})
    assert run.options.linear_solver == "krylov"


def test_auto_takes_krylov_for_large_3d_systems(paper_case, two_cubes):
    """``auto`` takes ``krylov`` for 3D systems from the measured crossover
    (:data:`~skporo.fem.linsolve.KRYLOV_MIN_DOFS`), never in 2D nor without the
    discretization; the memory model estimates ``auto`` as the solver it takes."""
    from skporo.fem.linsolve import KRYLOV_MIN_DOFS, auto_solver
    from skporo.limits import factorization, memory_bytes
    from skporo.solver import Solver
    from skporo.studies.verification import problem

    big = KRYLOV_MIN_DOFS[3]
    assert auto_solver(big, 3) == "krylov" and auto_solver(big - 1, 3) == "pardiso"
    assert auto_solver(10**7, 2) == "pardiso-mixed" and auto_solver(None, 3) == "pardiso"
    cubes = Solver(problem(two_cubes, 2)).disc
    squares = Solver(problem(paper_case, 2)).disc
    assert make_solver("auto", size=big, disc=cubes).name == "krylov"
    assert make_solver("auto", size=big - 1, disc=cubes).name != "krylov"
    assert make_solver("auto", size=10**7, disc=squares).name != "krylov"
    assert make_solver("auto", size=big).name != "krylov"
    assert factorization("auto", big, 3) == "krylov"
    assert factorization("auto", big, 2) == "double"
    assert memory_bytes(1.6e6, 3, "auto") == memory_bytes(1.6e6, 3, "krylov")


def test_fgmres_on_a_nonsymmetric_matrix():
    """The bare FGMRES: the residual it reports is the true one, within ``rtol``; the
    non-flexible variant (``flexible=False``, the preconditioned vectors not kept, as
    :class:`Krylov` runs it) takes the same iterations to the same solution."""
    import scipy.sparse as sps

    rng = np.random.default_rng(0)
    A = sps.random(200, 200, density=0.05, random_state=rng) + 3.0 * sps.eye(200)
    b = rng.standard_normal(200)
    d = 1.0 / A.diagonal()
    x, its, res = fgmres(lambda z: A @ z, lambda v: d * v, b, 1e-10, 10, 300)
    true = np.linalg.norm(b - A @ x) / np.linalg.norm(b)
    assert res <= 1e-10 and true <= 1e-10 and its > 10     # restarted at least once
    assert fgmres(lambda z: A @ z, lambda v: v, np.zeros(200), 1e-10, 10, 5)[1] == 0
    xr, itr, rr = fgmres(lambda z: A @ z, lambda v: d * v, b, 1e-10, 10, 300,
                         flexible=False)
    assert itr == its and rr <= 1e-10
    assert np.linalg.norm(b - A @ xr) / np.linalg.norm(b) <= 1e-10
    assert np.abs(xr - x).max() <= 1e-8 * np.abs(x).max()


def test_newton_through_krylov_equals_the_lu_path(paper_case, paper_n8_superlu):
    """Paper case, n = 8, 10 steps: the run through ``krylov`` (Newton's forcing
    ``linear_rtol = 1e-3``, and every solve tight with ``0``) equals the SuperLU run to
    1e-9 relative per block (Newton's tolerance, as in test_architecture.py). The
    preconditioner is built exactly when Newton's lag policy factorizes (as many builds
    as factorizations, far fewer than solves)."""
    from skporo.solver import Solver, SolverOptions
    from skporo.studies.verification import problem

    runs = {}
    for name, rtol in (("krylov", 1e-3), ("krylov", 0.0)):
        solver = Solver(problem(paper_case, 8))
        res = solver.run(SolverOptions(dt=1e-3, t_end=1e-2, linear_solver=name,
                                       linear_rtol=rtol))
        runs[name, rtol] = (solver.layout, res, solver.nonlinear.linear)
    L, ref = paper_n8_superlu                  # the SuperLU run, shared (conftest.py)
    for key in (("krylov", 1e-3), ("krylov", 0.0)):
        _, res, lin = runs[key]
        err = _block_errors(L, res.states[-1], ref.states[-1])
        assert max(err.values()) <= 1e-9, (key, err)
        assert lin.builds == res.stats.factorizations < lin.solves / 5
        assert lin.solves == sum(res.stats.newton_iterations)
    # the tight run takes Newton's steps as LU does; the inexact one at most one more
    assert runs["krylov", 0.0][1].stats.newton_iterations == ref.stats.newton_iterations
    assert np.max(np.subtract(runs["krylov", 1e-3][1].stats.newton_iterations,
                              ref.stats.newton_iterations)) <= 1


def test_bench_krylov_quick(tmp_path):
    """``benchmarks/bench_krylov.py --quick`` runs and writes its JSON (a table of
    iterations per solve and times against the direct solver)."""
    out = tmp_path / "krylov.json"
    proc = subprocess.run([sys.executable, "benchmarks/bench_krylov.py", "--quick",
                           "--json", str(out)], cwd=ROOT, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    d = json.loads(out.read_text())
    assert d["quick"] is True and [lv["n"] for lv in d["levels"]] == [4]
    lv = d["levels"][0]
    assert lv["iterations"] and all(0 < i < 100 for i in lv["iterations"])
    assert lv["krylov_solve_s"] > 0 and lv["direct_solve_s"] > 0


def test_solver_options_pass_krylov_settings(paper_case):
    """``SolverOptions.krylov`` reaches the solver of a run; it is checked with the other
    options (a ``KrylovOptions`` or None, valid, and only with ``linear_solver =
    "krylov"``), each refusal naming the option."""
    from skporo.solver import Solver, SolverOptions
    from skporo.studies.verification import problem

    k = KrylovOptions(schur="selfp", restart=30)
    solver = Solver(problem(paper_case, 4))
    solver.run(SolverOptions(dt=1e-3, t_end=1e-3, linear_solver="krylov", krylov=k))
    assert solver.nonlinear.linear.options == k
    assert SolverOptions().krylov is None
    with pytest.raises(ValueError, match=r"SolverOptions.krylov: not used by linear_solver "
                       r"= 'superlu'; set linear_solver = 'krylov' or drop it"):
        SolverOptions(t_end=1e-3, linear_solver="superlu", krylov=k).validate()
    with pytest.raises(ValueError, match=r"SolverOptions.krylov = 'selfp': expected a "
                       "KrylovOptions"):
        SolverOptions(t_end=1e-3, linear_solver="krylov", krylov="selfp").validate()
    bad = KrylovOptions()
    object.__setattr__(bad, "restart", 0)          # past __post_init__'s check
    with pytest.raises(ValueError, match=r"SolverOptions.krylov: KrylovOptions.restart = 0"):
        SolverOptions(t_end=1e-3, linear_solver="krylov", krylov=bad).validate()


@pytest.mark.parametrize("table, match", [
    ({"schur": "lumped", "restart": 50}, None),
    ({"schur_solver": "amg"}, None),
    ({"matrix": "single"}, None),
    ({"matrix": "half"}, r"\[time.krylov\] matrix: 'half' is not one of"),
    ({"schur_solver": "exact"}, r"\[time.krylov\] schur_solver: 'exact' is not one of"),
    ({"schur": "exact"}, r"\[time.krylov\] schur: 'exact' is not one of"),
    ({"restart": 0}, r"\[time.krylov\] restart: expected an integer >= 1, got 0"),
    ({"maxiter": 2.5}, r"\[time.krylov\] maxiter: expected an integer >= 1, got 2.5"),
    ({"precond": "amg"}, r"\[time.krylov\] precond: unknown key"),
])
def test_run_file_krylov_table(tmp_path, table, match):
    """``[time.krylov]`` in a run file gives ``SolverOptions.krylov``; a bad key or value
    is a ``RunFileError`` naming ``[time.krylov]`` and the key, and the table without
    ``linear_solver = "krylov"`` one naming ``[time] krylov``."""
    from skporo.runfile import RunFileError, load_run

    example = ROOT / "skporo" / "examples" / "own_problem.toml"
    over = {"mesh.n": 2, "time.linear_solver": "krylov", "time.krylov": table}
    if match is None:
        run = load_run(example, output=tmp_path, overrides=over)
        assert run.options.krylov == KrylovOptions(**table)
        over["time.linear_solver"] = "superlu"
        match = r"\[time\] krylov: SolverOptions.krylov: not used by linear_solver"
    with pytest.raises(RunFileError, match=match):
        load_run(example, output=tmp_path, overrides=over)


def test_memory_limit_models_the_krylov_solver():
    """The size limit estimates ``krylov`` with its own measured peak per unknown (no
    factors of the whole system), not as Pardiso's LU: a 3D mesh of 1.6e6 unknowns
    (``cjg-two-cubes`` at n = 24) is estimated at about a fifth of the LU's, and a
    refusal names the Krylov solver."""
    from skporo.limits import LimitError, check_memory, factorization, memory_bytes

    n = 1.6e6
    assert factorization("krylov", n) == "krylov"
    assert memory_bytes(n, 3, "krylov") < 0.25 * memory_bytes(n, 3, "pardiso")
    assert memory_bytes(n, 2, "krylov") < 0.6 * memory_bytes(n, 2, "pardiso-mixed")
    with pytest.raises(LimitError, match=r"3D, Krylov\)"):
        check_memory(1e8, 3, "krylov", "--levels 400", "--allow-large")
