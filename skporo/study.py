"""The manufactured-solution convergence study (`subsec: Verification`).

For each mesh level (divisions per L) the case's problem is solved with BDF2 to
``t_end`` and the relative errors in L2 and the H1 semi-norm are measured over each
field's domain in the current configuration; observed rates are least-squares slopes
(``np.polyfit`` on log-log data) between consecutive levels and over all levels.
"""

from __future__ import annotations

import resource
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from .mms_problem import mms_problem
from .solver import Solver, SolverOptions

FIELDS = ("u_s", "v_f_A", "v_f_B", "p_A", "p_B", "iota")
OPTIMAL = {"u_s": {"L2": 3, "H1": 2}, "v_f": {"L2": 3, "H1": 2}, "p": {"L2": 2, "H1": 1},
           "iota": {"L2": 2}}


@dataclass
class Level:
    """One refinement level: ``n`` divisions per L, ``h`` = L/n [m], free+fixed ``dofs``,
    relative ``errors[field][norm]``, Newton linear solves per step, timings [s]."""

    n: int
    h: float
    dofs: int
    errors: dict
    newton_iterations: list
    wall_s: float
    assembly_s: float = 0.0
    factor_s: float = 0.0
    solve_s: float = 0.0
    factorizations: int = 0
    peak_rss_mb: float = 0.0


@dataclass
class StudyResult:
    case: str
    dt: float
    t_end: float
    diagonal: str = "sw-ne"
    geometry_order: int = 2
    levels: list = field(default_factory=list)
    rates: dict = field(default_factory=dict)

    def to_json(self):
        return asdict(self)


def _field_name(f):
    return "iota" if f.startswith("iota") else f


def rates(levels, key="pairs"):
    """Observed rates: per consecutive pair and the polyfit slope over all levels."""
    out = {}
    names = levels[0].errors.keys()
    h = np.array([lv.h for lv in levels])
    for f in names:
        out[f] = {}
        for norm in levels[0].errors[f]:
            e = np.array([lv.errors[f][norm] for lv in levels])
            pair = [float(np.log(e[i] / e[i + 1]) / np.log(h[i] / h[i + 1]))
                    for i in range(len(e) - 1)]
            fit = float(np.polyfit(np.log(h), np.log(e), 1)[0]) if len(e) > 1 else float("nan")
            out[f][norm] = {"pairs": pair, "fit": fit}
    return out


def run_study(case, levels=(8, 16, 32), dt=1e-3, t_end=0.1, linear_solver="auto",
              progress=True, vtu_dir=None, diagonal="sw-ne", on_level=None,
              geometry_order=2) -> StudyResult:
    """Run the convergence study of an :class:`mms.Case`; see the module docstring.

    ``diagonal`` is the direction of the cell diagonals (``"sw-ne"`` along (1, 1), the
    tables' default, or ``"nw-se"``); ``geometry_order`` meshes a curved interface with
    isoparametric (2) or straight-sided (1) triangles; ``on_level(result)`` is called
    after every level."""
    if int(round(t_end / dt)) < 1:
        raise ValueError(f"t_end = {t_end} is shorter than one step dt = {dt}")
    res = StudyResult(case.name, dt, t_end, diagonal, geometry_order)
    L = case.spec.geometry["x"][1] - case.spec.geometry["x"][0]
    for n in levels:
        t0 = time.perf_counter()
        solver = Solver(mms_problem(case, n, diagonal=diagonal, geometry_order=geometry_order))
        if progress:
            print(f"level n = {n}: {solver.layout.size} dofs")
        r = solver.run(SolverOptions(dt=dt, t_end=t_end, linear_solver=linear_solver,
                                     progress=progress))
        errs = {_field_name(k): v for k, v in r.errors(case).items()}
        st = r.stats
        res.levels.append(Level(
            n=n, h=L / n, dofs=solver.layout.size, errors=errs,
            newton_iterations=st.newton_iterations, wall_s=time.perf_counter() - t0,
            assembly_s=st.assembly_s, factor_s=st.factor_s, solve_s=st.solve_s,
            factorizations=st.factorizations,
            peak_rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024))
        if vtu_dir is not None:
            from .output import write_vtu
            write_vtu(solver, r, vtu_dir, prefix=f"{case.name}_n{n}")
        if len(res.levels) > 1:
            res.rates = rates(res.levels)
        if on_level is not None:
            on_level(res)
    return res


def format_table(res: StudyResult) -> str:
    """Text table of errors and pairwise rates."""
    lines = [f"case {res.case}: BDF2, dt = {res.dt:g} s, t = {res.t_end:g} s, "
             f"diagonals {res.diagonal}"]
    names = list(res.levels[0].errors)
    head = f"{'n':>5} {'dofs':>8} " + " ".join(
        f"{f + ' ' + q:>14}" for f in names for q in res.levels[0].errors[f])
    lines.append(head)
    prev = None
    for lv in res.levels:
        cells = []
        for f in names:
            for q, e in lv.errors[f].items():
                r = "" if prev is None else f"({np.log(prev.errors[f][q] / e) / np.log(prev.h / lv.h):.2f})"
                cells.append(f"{e:8.2e}{r:>6}")
        lines.append(f"{lv.n:>5} {lv.dofs:>8} " + " ".join(f"{c:>14}" for c in cells))
        prev = lv
    lines.append("timing: " + ", ".join(
        f"n={lv.n}: {lv.wall_s:.1f} s (asm {lv.assembly_s:.1f}, fact {lv.factor_s:.1f} x"
        f"{lv.factorizations}, solve {lv.solve_s:.1f}; Newton/step "
        f"{np.mean(lv.newton_iterations):.1f})" for lv in res.levels))
    return "\n".join(lines)


def plot_study(res: StudyResult, path) -> None:
    """Convergence figure like the paper's: L2 (left) and H1 semi-norm (right)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .io import save_figure

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    h = np.array([lv.h for lv in res.levels])
    for ax, norm in zip(axes, ("L2", "H1")):
        for f in res.levels[0].errors:
            if norm not in res.levels[0].errors[f]:
                continue
            e = np.array([lv.errors[f][norm] for lv in res.levels])
            rate = res.rates.get(f, {}).get(norm, {}).get("fit", float("nan"))
            ax.loglog(h * 1e3, e, "o-", label=f"{f} ({rate:.2f})")
        for order in ((3, 2) if norm == "L2" else (2, 1)):
            ax.loglog(h * 1e3, e[0] * (h / h[0]) ** order * 0.5, "k:", lw=0.8)
            ax.annotate(f"h^{order}", (h[-1] * 1e3, e[0] * (h[-1] / h[0]) ** order * 0.5),
                        fontsize=8)
        ax.set_xlabel("h [mm]")
        ax.set_ylabel(f"relative error, {'L2' if norm == 'L2' else 'H1 semi-norm'}")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"{res.case}: t = {res.t_end:g} s, dt = {res.dt:g} s")
    save_figure(fig, path)
    plt.close(fig)
