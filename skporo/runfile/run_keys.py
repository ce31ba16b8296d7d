"""The key tables of how a run goes and what it writes: ``[time]`` (onto the option groups
of :class:`skporo.solver.SolverOptions` through ``maps_to``), ``[time] atol``,
``[time.krylov]`` and ``[output]``; part of the key table of :mod:`skporo.runfile.keys`.
"""

from __future__ import annotations

from .schema import AT_LEAST_ONE, NONNEGATIVE, POSITIVE, Key, Range, Table


def _time(name, kind, doc, option, **kw) -> Key:
    return Key(name, kind, doc, maps_to=f"SolverOptions.{option}", **kw)



def time_tables() -> tuple[Table, ...]:
    """``[time]``, ``[time] atol = {...}`` and ``[time.krylov]``."""
    from ..fem.linsolve import SOLVERS

    adaptive = {"mode": "adaptive"}
    return (
        Table("[time]", "[time]", "`[time]`", "The time stepping (skporo.solver.SolverOptions).", (
            _time("dt", "number", "the step; with adaptive, the first step (optional there: "
                  "estimated); required without adaptive", "time.dt", unit="s",
                  range=POSITIVE, shown="adaptive: estimated"),
            _time("t_end", "number", "the final time; a whole number of steps unless "
                  "adaptive", "time.t_end", unit="s", range=POSITIVE, required=True),
            _time("order", "integer", "BDF order, 1 or 2", "time.order", range=AT_LEAST_ONE,
                  mode="fixed", why="the order is chosen up to max_order"),
            _time("adaptive", "bool", "adaptive steps", "time.adaptive"),
            _time("rtol", "number", "relative tolerance of the local error", "adaptivity.rtol",
                  range=POSITIVE, shown="1e-4, below 1", **adaptive),
            _time("atol", "atol", "absolute tolerance: a number, or a table {u = ..., v = ...}",
                  "adaptivity.atol", unit="m, m/s", range=NONNEGATIVE,
                  shown="rtol times each block's magnitude, floored (docs/time.md)",
                  **adaptive),
            _time("dt_min", "number", "smallest step: of a cut-back (fixed steps) or of the "
                  "adaptive steps", "time.dt_min", unit="s", range=POSITIVE,
                  shown="dt/64 (adaptive: dt 1e-6; without dt, 1e-14 min(dt_max, t_end))"),
            _time("dt_max", "number", "largest adaptive step", "adaptivity.dt_max", unit="s",
                  range=POSITIVE, shown="t_end", **adaptive),
            _time("max_order", "integer", "highest BDF order of the adaptive steps (1 to 5)",
                  "adaptivity.max_order", range=AT_LEAST_ONE, **adaptive),
            _time("error_fields", "names", "the block kinds in the error norm",
                  "adaptivity.error_fields", choices=("u", "v"), **adaptive),
            _time("error_per", "string", "the local error of each step, or per unit step",
                  "adaptivity.error_per", choices=("step", "unit step"), **adaptive),
            _time("newton_rtol", "number", "Newton's tolerance on the scaled residual, at most "
                  "0.1", "newton.rtol", range=POSITIVE),
            _time("newton_xtol", "number", "Newton's tolerance on the error estimated from the "
                  "increments, at most 0.1 (0: off)", "newton.xtol", range=NONNEGATIVE),
            _time("max_iter", "integer", "Newton iterations per step", "newton.max_iter",
                  range=AT_LEAST_ONE),
            _time("linear_solver", "string", "the linear solver", "linear.solver",
                  choices=SOLVERS),
            _time("linear_rtol", "number", "relative residual a Newton increment's linear "
                  "solve may leave (inexact Newton), at most 0.1; only pardiso-mixed (auto, "
                  "where it picks it) and krylov use it", "linear.rtol", range=NONNEGATIVE,
                  shown="1e-3"),
            _time("retry", "bool", "cut back a step whose Newton fails", "time.retry",
                  mode="fixed", why="a step whose Newton fails is shrunk anyway"),
            _time("krylov", "table", "settings of linear_solver = \"krylov\": "
                  "[time.krylov]; refused with any other solver", "linear.krylov",
                  shown="the defaults of [time.krylov]"))),
        Table("[time] atol = {...}", "[time] atol", "`[time]`",
              "Absolute tolerances by block kind.", (
                  _time("u", "number", "of the solid displacement", "adaptivity.atol",
                        unit="m", range=NONNEGATIVE, shown="rtol times its largest value"),
                  _time("v", "number", "of the fluid velocity", "adaptivity.atol",
                        unit="m/s", range=NONNEGATIVE, shown="rtol times its largest value"))),
        _krylov_table(),
    )


def _krylov_table() -> Table:
    from ..fem.krylov import MATRIX, MOMENTUM, SCHUR, SCHUR_SOLVERS, KrylovOptions

    def k(name, kind, doc, **kw):
        return Key(name, kind, doc, maps_to=f"skporo.fem.krylov.KrylovOptions.{name}",
                   default=getattr(KrylovOptions(), name), **kw)

    return Table("[time.krylov]", "[time.krylov]", "`[time]`",
                 "Settings of linear_solver = \"krylov\" (skporo.fem.krylov.KrylovOptions).", (
                     k("schur", "string", "the Schur-complement approximation", choices=SCHUR),
                     k("schur_solver", "string", "how the approximation is solved: exact LU, "
                       "one AMG V-cycle, or auto (AMG on large systems)",
                       choices=SCHUR_SOLVERS),
                     k("momentum", "string", "the solver of each momentum block: one AMG "
                       "V-cycle, or exact LU (small systems)", choices=MOMENTUM),
                     k("restart", "integer", "GMRES restart length", range=AT_LEAST_ONE),
                     k("maxiter", "integer", "GMRES iterations per solve before it fails",
                       range=AT_LEAST_ONE),
                     k("matrix", "string", "precision of the Jacobian kept for the products: "
                       "double, or single (float32 values, half their memory; the "
                       "preconditioner built from the double matrix, products summed in "
                       "double)", choices=MATRIX)))


def output_tables() -> tuple[Table, ...]:
    """``[output]``, ``[[output.points]]`` and ``[[output.lines]]``."""
    sec = "`[output]`"
    name = Key("name", "string", "the sample's name (letters, digits, '_' and '-', starting "
               "with a letter: it names its file)", required=True, maps_to="PointSample.name")
    fields = Key("fields", "names", "the fields (of Result.evaluate; p_A, v_f:B restrict "
                 "one to a side)", default=("u_s", "v_f", "p"), maps_to="PointSample.fields")
    return (
        Table("[output]", "[output]", sec, "What to write and where.", (
            Key("directory", "path", "where to write, relative to the run file; --output "
                "replaces it", shown="<run file stem>_out", maps_to="OutputSpec.directory"),
            Key("series", "bool", "write the ParaView time series", default=True,
                maps_to="OutputSpec.series"),
            Key("fields", "names", "the fields of the series",
                shown="all: u_s v_s v_f p J phi_f v_flt iota", maps_to="OutputSpec.series_fields"),
            Key("times", "numbers", "increasing times to store besides the final one (on the "
                "step grid unless adaptive: then the steps land on them)", unit="s",
                range=NONNEGATIVE, default=(),
                maps_to="SolverOptions.output.times"),
            Key("initial", "bool", "also store t = 0", default=True,
                maps_to="OutputSpec.initial"),
            Key("reactions", "names", "boundary tags whose resultant force and moment are "
                "written at every step (forces.csv, summary.json); plates always are",
                default=(), maps_to="Problem.reactions"),
            Key("points", "tables", "point samples: [[output.points]]"),
            Key("lines", "tables", "line samples: [[output.lines]]"))),
        Table("[[output.points]]", "[[output.points]] #<i>", sec,
              "Values at points, every stored time.", (
                  name,
                  Key("at", "points", "a point or a list of points (reference configuration)",
                      unit="m", required=True, maps_to="PointSample.points"),
                  fields)),
        Table("[[output.lines]]", "[[output.lines]] #<i>", sec,
              "Values along a segment, every stored time.", (
                  name,
                  Key("from", "point", "the start", unit="m", required=True,
                      maps_to="LineSample.start"),
                  Key("to", "point", "the end", unit="m", required=True,
                      maps_to="LineSample.end"),
                  Key("n", "integer", "number of points", range=Range(2), default=101,
                      maps_to="LineSample.n"),
                  fields)),
    )
