"""Run files: a user problem in TOML, solved by ``skporo run problem.toml``.

A run file describes one problem of :class:`skporo.model.problem.Problem` (mesh, materials
by subdomain, interfaces, boundary conditions by tag, body forces, initial data), its time
stepping (:class:`skporo.solver.SolverOptions`) and the outputs to write. Every number is
in SI units. ``docs/runfile.md`` documents each key with a complete example;
``skporo/examples/own_problem.toml`` is the README's own-problem example.

Tables (``?`` = optional)::

    title?, description?          strings; rigid_skeleton? = false (u_s = 0 everywhere);
                                  allow_large? = false (lift the limits of skporo.limits)
    [parameters]?                 name = number or expression in earlier parameters
    [mesh]                        file = "model.msh" (meshio; relative to the run file)
                                  or geometry = "stacked_rectangles" (x, y, n, names?,
                                  interface_names?, diagonal?, h_interface?, ny?)
                                  or geometry = "inclusion" (L?, radius?, h?, h_circle?,
                                  order?; needs gmsh)
                                  or, in 3D, geometry = "stacked_boxes" (x, y, z, n?,
                                  names?, interface_names?) or "sphere_inclusion" (L?,
                                  radius?, h?, h_sphere?; needs gmsh)
    [materials.<subdomain>]       rho_s, rho_f, mu_D, mu_B_bar, mu_f_bar, phi_Rs, kappa_s,
                                  mu_Re (all required), one table per mesh subdomain
    [interfaces.<tag>]?           minus, plus (subdomains; m from minus into plus),
                                  mu_S? = 0 [Pa s/m]
    [[boundary]]?                 kind = "dirichlet": field = "u" | "v", tags, components?
                                  = all of "x", "y" (, "z"), value (one expression per
                                  component),
                                  subdomains? (v only)
                                  kind = "traction": of = "fluid" | "mixture", tags,
                                  value = [tx, ty] or stress = [[sxx, sxy], [syx, syy]]
                                  kind = "impermeable": tags, subdomains?
    [body_force]?                 solid?, fluid? = [bx, by] [N/m^3]
    [initial]?                    u_s?, v_s?, v_f? (vectors), p?, iota? (scalars);
                                  [initial.<subdomain>] v_f?, p?; [initial.<interface>] iota?
    [time]                        dt, t_end, order?, adaptive?, rtol?, atol?, dt_min?,
                                  dt_max?, max_order?, error_fields?, error_per?,
                                  newton_rtol?, newton_xtol?, max_iter?, linear_solver?,
                                  linear_rtol?, retry?
    [time.krylov]?                schur?, momentum?, restart?, maxiter? (with
                                  linear_solver = "krylov": KrylovOptions)
    [output]?                     directory?, series? = true, fields?, times?, initial? = true
    [[output.points]]?            name, at = [X, Y] or [[X, Y], ...], fields?
    [[output.lines]]?             name, from, to, n? = 101, fields?

The mesh sets the dimension: triangles 2D, tetrahedra 3D. In 3D every vector above has
three components (``[x, y, z]``), a stress is 3 x 3, a point is ``[X, Y, Z]`` and ``Z`` a
coordinate.

Expressions (boundary values, body forces, initial data, and any number) are parsed by
:func:`mms.expr.parse_expression`, the whitelist of the ``mms`` case files (numbers,
``+ - * / **``, ``sin cos tan exp log sqrt sinh cosh tanh asin acos atan atan2 abs Min
Max``, ``pi``; never ``eval``), then compiled with sympy's ``lambdify``. Names: the
reference coordinates ``X``, ``Y`` (and ``Z``) [m], the time ``t`` [s] (not in ``[initial]``), the
``[parameters]``, and in ``[body_force]`` and the subdomain fields of ``[initial]`` the
material parameters of the subdomain where it is evaluated (``rho_f``, ``phi_Rs``, ...).

``kind = "impermeable"`` on a straight boundary whose normal is a coordinate axis is
``v.n = v_s.n``: a Dirichlet condition on that component of ``v`` equal to the time
derivative of the prescribed normal component of ``u`` there (differentiated
symbolically; at a kink of the history, the derivative from the left, the rate over the
step that ends there). The normal component of ``u`` must be prescribed on those tags.

Limits (:mod:`skporo.limits`), checked before the mesh is built: the estimated memory of
the mesh (its element count from ``n``, the gmsh sizes or the mesh file) and the linear
solver against this machine's, at most :data:`skporo.limits.MAX_STEPS` fixed steps and
:data:`skporo.limits.MAX_SAMPLE_POINTS` points per sample; ``allow_large = true`` (or
``skporo run --allow-large``) lifts them. Mesh sizes below
:data:`skporo.limits.MIN_RELATIVE_SIZE` times the domain's extent are refused always.
Once the mesh is built, every data expression (Dirichlet values and their impermeable
rates, tractions, body forces, initial data) is evaluated at the step times in ``[0,
t_end]`` (:func:`check_times`) on a few points of where it applies: a value that is
infinite, NaN or complex (``-depth/(t - 0.01)``, ``(0.015 - t)**0.5``, ``acos(2)``) is
an error naming the table and key, the time, the point and the value, before any solve.

Validation happens in :func:`load_run` before any mesh is built: every error is a
:class:`RunFileError` naming the file, the table and the key (``problem.toml:
[materials.A] mu_Re: expected a number >= 0, got -1``); unknown keys are rejected with a
did-you-mean. The mesh is then built (or read) and every subdomain, tag and interface name
is checked against it, listing what the mesh has, before :func:`run_file` starts the solve.

Outputs (:func:`write_outputs`) go to one directory, written into a temporary directory
next to it that replaces it at the end, so a failed or interrupted run leaves no partial
output: ``series/series.pvd`` (:func:`skporo.post.series.write_series`), ``samples.json``
and ``points_<name>.csv`` / ``line_<name>.csv`` (every stored time), ``summary.json``
(times, solver counters, interface jump norms), ``run.toml`` (a copy of the run file) and
``skporo-manifest.json`` (every file written, with its size and SHA-256). An existing
directory is replaced only if everything in it is listed in its manifest, unchanged
(:func:`skporo.io.check_own_directory`): checked in :func:`load_run`, before the solve,
and again just before the replacement.
"""

from __future__ import annotations

import argparse
import csv
import difflib
import functools
import io
import json
import math
import numbers
import os
import re
import shutil
import time as _time
from dataclasses import dataclass, field
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib

import numpy as np

__all__ = ["FORMAT", "LineSample", "OutputSpec", "PointSample", "Run", "RunFileError",
           "add_run_command", "cmd_run", "load_run", "run_file", "write_outputs"]

#: ``format`` of the ``summary.json`` a run writes (what its output is; the right to replace
#: the directory comes from its manifest, :func:`skporo.io.check_own_directory`).
FORMAT = "skporo-run"


TOP_KEYS = ("title", "description", "rigid_skeleton", "allow_large", "parameters", "mesh",
            "materials", "interfaces", "boundary", "body_force", "initial", "time", "output")
GEOMETRY_KEYS = {
    "stacked_rectangles": ("x", "y", "n", "names", "interface_names", "diagonal",
                           "h_interface", "ny"),
    "inclusion": ("L", "radius", "h", "h_circle", "order"),
    "stacked_boxes": ("x", "y", "z", "n", "names", "interface_names"),
    "sphere_inclusion": ("L", "radius", "h", "h_sphere"),
}
#: Dimension of the meshes of each built-in geometry (a mesh file's is its cells').
GEOMETRY_DIM = {"stacked_rectangles": 2, "inclusion": 2, "stacked_boxes": 3,
                "sphere_inclusion": 3}
BOUNDARY_KEYS = {
    "dirichlet": ("kind", "field", "tags", "components", "value", "subdomains"),
    "traction": ("kind", "of", "tags", "value", "stress"),
    "impermeable": ("kind", "tags", "subdomains"),
}
DIRICHLET_FIELDS = {"u": "solid displacement [m]", "v": "fluid velocity [m/s]"}
#: Component names of vectors (the first ``dim`` of them).
AXES = "xyz"
#: Initial fields: vector or scalar.
INITIAL_FIELDS = {"u_s": "vector", "v_s": "vector", "v_f": "vector", "p": "scalar",
                  "iota": "scalar"}
INITIAL_SUBDOMAIN_FIELDS = ("v_f", "p")
INITIAL_INTERFACE_FIELDS = ("iota",)
#: ``[time]`` key -> kind of value (checked here; ranges and cross-checks by
#: :meth:`SolverOptions.validate`).
TIME_KEYS = {"dt": "positive", "t_end": "positive", "order": "int", "adaptive": "bool",
             "rtol": "positive", "atol": "atol", "dt_min": "positive", "dt_max": "positive",
             "max_order": "int", "error_fields": "error_fields", "error_per": "error_per",
             "newton_rtol": "positive", "newton_xtol": "nonnegative", "max_iter": "int",
             "linear_solver": "linear_solver", "linear_rtol": "nonnegative", "retry": "bool",
             "krylov": "krylov"}
#: ``[time.krylov]`` key -> kind of value: the :class:`~skporo.fem.krylov.KrylovOptions`
#: of ``linear_solver = "krylov"``.
KRYLOV_KEYS = {"schur": "string", "momentum": "string", "restart": "int", "maxiter": "int"}
#: ``[time]`` keys used only with ``adaptive = true`` / only without it (refused otherwise:
#: a setting is never silently ignored).
ADAPTIVE_ONLY = ("rtol", "atol", "dt_max", "max_order", "error_fields", "error_per")
FIXED_ONLY = {"order": "the order is chosen up to max_order",
              "retry": "a step whose Newton fails is shrunk anyway"}
OUTPUT_KEYS = ("directory", "series", "fields", "times", "initial", "points", "lines")
POINT_KEYS = ("name", "at", "fields")
LINE_KEYS = ("name", "from", "to", "n", "fields")
DEFAULT_SAMPLE_FIELDS = ("u_s", "v_f", "p")
NAME_RULE = re.compile(r"[A-Za-z][A-Za-z0-9_-]{0,63}")
PARAMETER_RULE = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,63}")
#: Names a parameter may not have (besides the material parameters and the functions of
#: :mod:`mms.expr`).
RESERVED = {"X", "Y", "Z", "x", "y", "z", "t", "pi", "E"}
#: A rate of ``kind = "impermeable"`` is evaluated at ``t (1 - LEFT)``: the derivative
#: from the left at a kink of the prescribed history (robust to a few ulp in ``n dt``).
LEFT = 1e-12


class RunFileError(ValueError):
    """A run file that cannot be used; the message names the file, the table and the key."""


# -- the parsed run ----------------------------------------------------------------------
@dataclass
class PointSample:
    """Values of ``fields`` at the reference points ``points (2, n)`` [m], every stored
    time."""

    name: str
    points: np.ndarray
    fields: tuple[str, ...]


@dataclass
class LineSample:
    """Values of ``fields`` at ``n`` points from ``start`` to ``end`` [m] (interface
    crossings twice, once per side; :func:`skporo.post.probe.line`), every stored time."""

    name: str
    start: np.ndarray
    end: np.ndarray
    n: int
    fields: tuple[str, ...]


@dataclass
class OutputSpec:
    """What to write and where (see the module docstring)."""

    directory: Path
    series: bool = True
    series_fields: tuple[str, ...] | None = None
    times: tuple[float, ...] = ()
    initial: bool = True
    points: list[PointSample] = field(default_factory=list)
    lines: list[LineSample] = field(default_factory=list)


@dataclass
class Run:
    """A validated run file: the problem, the solver options and the outputs.

    Attributes
    ----------
    path : Path
        The run file.
    title : str
    problem : Problem
        Mesh, materials, interfaces, boundary conditions, body forces, initial data.
    options : SolverOptions
        Time stepping; ``output_times`` holds the requested output times.
    output : OutputSpec
    text : str
        The run file's text (copied into the output directory).
    """

    path: Path
    title: str
    problem: object
    options: object
    output: OutputSpec
    text: str


# -- compiled expressions ------------------------------------------------------------------
# sympy and mms (which imports sympy) are imported where they are used, not with this
# module: the CLI imports it to add its subcommand and starts in a fraction of a second.
def material_parameters() -> dict:
    """:data:`mms.parameters.MATERIAL_PARAMETERS`: name -> (unit, meaning)."""
    from mms.parameters import MATERIAL_PARAMETERS

    return MATERIAL_PARAMETERS


def symbol_groups(dim: int = 2) -> dict:
    """Name groups of run-file expressions: ``coords`` (``X``, ``Y``, and ``Z`` in 3D),
    ``time`` (``t``), ``materials`` (the material parameters)."""
    return {"coords": ("X", "Y", "Z")[:dim], "time": ("t",),
            "materials": tuple(material_parameters())}


@functools.cache
def _all_symbols() -> dict:
    import sympy as sp

    return {k: sp.Symbol(k, real=True) for g in symbol_groups(3).values() for k in g}


def symbols(*groups, dim: int = 2) -> dict:
    """The real sympy symbols of the name ``groups`` of :func:`symbol_groups`."""
    s, g = _all_symbols(), symbol_groups(dim)
    return {k: s[k] for name in groups for k in g[name]}


@functools.cache
def _printer():
    """sympy's numpy printer with every float printed to round-trip (it prints 15
    digits)."""
    from sympy.printing.numpy import NumPyPrinter

    class ExactFloats(NumPyPrinter):
        def _print_Float(self, expr):
            return repr(float(expr))

    return ExactFloats


def compile_expressions(exprs, dim: int = 2):
    """``f(X, Y, t)`` (``f(X, Y, Z, t)`` for ``dim = 3``) ``-> list`` of the values of
    the sympy expressions ``exprs`` (numpy).

    ``lambdify`` prints the expressions, which passed the :mod:`mms.expr` whitelist, as
    numpy code; floats are printed exactly."""
    import sympy as sp

    printer = _printer()({"fully_qualified_modules": False, "inline": True,
                          "allow_unknown_functions": False, "user_functions": {}})
    s = symbols("coords", "time", dim=dim)
    return sp.lambdify(tuple(s.values()), list(exprs), modules="numpy", printer=printer)


class DataField:
    """Problem data (a Dirichlet value, traction, body force, initial field) compiled
    from whitelisted expressions, in ``dim`` = 2 or 3 dimensions.

    ``exprs``: flat list of sympy expressions (components in C order of ``shape``:
    ``()`` scalar, ``(dim,)`` vector, ``(dim, dim)`` stress). Called as ``(X, Y, t,
    where)`` (``(X, Y, Z, t, where)`` in 3D, the signature of every data callback of
    :class:`Problem`) it returns an array of shape ``shape + X.shape``. Expressions with
    material parameters are compiled once per subdomain ``where`` with that subdomain's
    values. ``left``: evaluate at ``t (1 - LEFT)`` (a rate taken from the left at
    kinks)."""

    def __init__(self, exprs, shape, materials=None, left=False, label="data", dim=2):
        self.exprs = list(exprs)
        self.shape = tuple(shape)
        self.materials = materials or {}
        self.left = left
        self.label = label
        self.dim = dim
        mats = set(symbols("materials").values())
        self.uses_materials = any(e.free_symbols & mats for e in self.exprs)
        self._compiled: dict = {}

    @property
    def constant(self) -> bool:
        return not any(e.free_symbols for e in self.exprs)

    def _function(self, where):
        key = where if self.uses_materials else None
        if key not in self._compiled:
            exprs = self.exprs
            if self.uses_materials:
                if where not in self.materials:
                    raise ValueError(f"{self.label}: uses material parameters but is "
                                     f"evaluated on {where!r}, which is not a subdomain")
                import sympy as sp

                mat = self.materials[where]
                values = {s: sp.Float(float(getattr(mat, k)))
                          for k, s in symbols("materials").items()}
                exprs = [e.subs(values) for e in exprs]
            self._compiled[key] = compile_expressions(exprs, self.dim)
        return self._compiled[key]

    def __call__(self, *args):
        if not self.dim <= len(args) <= self.dim + 2:
            raise TypeError(f"{self.label}: called with {len(args)} arguments; expected "
                            f"the {self.dim} coordinates, then t and where (optional)")
        coords = [np.asarray(c, dtype=float) for c in args[:self.dim]]
        t = float(args[self.dim]) if len(args) > self.dim else 0.0
        where = args[self.dim + 1] if len(args) > self.dim + 1 else None
        if self.left:
            t -= LEFT * abs(t)
        fun = self._function(where)
        shape = np.broadcast_shapes(*(c.shape for c in coords))
        out = np.empty((len(self.exprs),) + shape)
        with np.errstate(all="ignore"):   # non-finite values are reported by the caller
            for i, v in enumerate(fun(*coords, t)):
                out[i] = np.broadcast_to(np.asarray(v, dtype=float), shape)
        return out.reshape(self.shape + shape)

    def sample(self, coords, times, where=None):
        """Values at the points ``coords`` (``dim`` arrays of ``m`` coordinates [m]) and
        every time of ``times`` [s] at once: ``ndarray (components, m, len(times))``, the
        components flat in C order of ``shape`` (NaN where numpy's real arithmetic
        fails)."""
        times = np.asarray(times, dtype=float)
        if self.left:
            times = times - LEFT * np.abs(times)
        fun = self._function(where)
        shape = (np.size(coords[0]), times.size)
        out = np.empty((len(self.exprs),) + shape)
        with np.errstate(all="ignore"):
            values = fun(*(np.asarray(c, dtype=float)[:, None] for c in coords),
                         times[None, :])
            for i, v in enumerate(values):
                out[i] = np.broadcast_to(np.asarray(v, dtype=float), shape)
        return out

    def exact(self, i, coords, t, where=None):
        """Component ``i`` at one point ``coords`` and time ``t`` [s], evaluated by sympy
        (complex where the real arithmetic fails: ``acos(2)``, ``(-1)**0.5``)."""
        import sympy as sp

        expr = self.exprs[i]
        if self.uses_materials and where in self.materials:
            mat = self.materials[where]
            expr = expr.subs({s: sp.Float(float(getattr(mat, k)))
                              for k, s in symbols("materials").items()})
        names = symbols("coords", "time", dim=self.dim)
        values = dict(zip(names.values(), [*map(float, coords), float(t)], strict=True))
        try:
            return complex(sp.N(expr.subs(values)))
        except (TypeError, ValueError, OverflowError):
            return complex("nan")


def _initial_function(fields, dim=2):
    """``initial(key, X, Y, [Z,] where)`` of :class:`Problem` from ``{(key, where):
    DataField}`` (``where`` None: everywhere); zero for fields not given."""

    def initial(key, *args):
        coords, where = args[:-1], args[-1]
        fun = fields.get((key, where), fields.get((key, None)))
        if fun is None:
            shape = np.shape(coords[0])
            return np.zeros((dim,) + shape if INITIAL_FIELDS.get(key) == "vector" else shape)
        return fun(*coords, 0.0, where)

    return initial


# -- messages -----------------------------------------------------------------------------
def _show(value, limit=60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 4] + "...'"


def _suggest(word, choices) -> str:
    """`` (did you mean 'x'?)`` for the closest of ``choices``, or nothing."""
    close = difflib.get_close_matches(str(word), [str(c) for c in choices], n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _value(z: complex) -> str:
    """A value for a message: the real number, or the complex one."""
    if z.imag == 0:
        return f"{z.real:.6g}"
    return f"{z.imag:.6g}j" if z.real == 0 else f"{z.real:.6g}{z.imag:+.6g}j"


def _names(items) -> str:
    items = list(items)
    return ", ".join(map(str, items)) if items else "none"


class _Reader:
    """Parses the tables of one run file; every error names ``source``, table and key."""

    def __init__(self, source: str, base: Path):
        self.source = source
        self.base = base
        self.params = {}   # name -> sympy Float
        self.dim = 2       # the mesh's, known once [mesh] is read

    def error(self, table: str, key: str | None, message: str) -> RunFileError:
        where = f"{table} {key}" if key else table
        return RunFileError(f"{self.source}: {where}: {message}")

    # -- structure ------------------------------------------------------------------------
    def table(self, d, table, key=None, required=False):
        """``d[key]`` (or ``d``) as a dict (empty if absent and not required)."""
        value = d if key is None else d.get(key)
        label = table if key is None else f"[{key}]"
        if value is None and key is not None:
            if required:
                raise self.error(label, None, "missing table")
            return {}
        if not isinstance(value, dict):
            raise self.error(label, None, f"expected a table, got {type(value).__name__} "
                             f"{_show(value)}")
        return value

    def keys(self, d, table, allowed, required=()):
        """Reject keys not in ``allowed`` (with a did-you-mean) and missing ``required``."""
        for k in d:
            if k not in allowed:
                raise self.error(table, k, f"unknown key{_suggest(k, allowed)}; keys of "
                                 f"{table}: {_names(allowed)}")
        for k in required:
            if k not in d:
                raise self.error(table, k, "missing")

    # -- values ---------------------------------------------------------------------------
    def number(self, value, table, key, lo=None, lo_open=False, hi=None, hi_open=False):
        """A finite number (or a constant expression in the parameters) in the range."""
        want = _range_text(lo, lo_open, hi, hi_open)
        if isinstance(value, bool) or not isinstance(value, (numbers.Real, str)):
            raise self.error(table, key, f"expected {want}, got {_show(value)}")
        if isinstance(value, str):
            expr = self.expression(value, table, key, {})
            if expr.free_symbols:
                raise self.error(table, key, f"expected {want}, got an expression in "
                                 f"{_names(sorted(s.name for s in expr.free_symbols))}")
            try:
                v = float(expr)
            except (TypeError, OverflowError):
                raise self.error(table, key, f"expected {want}, got {_show(value)}") from None
        else:
            try:
                v = float(value)
            except OverflowError:
                raise self.error(table, key, f"expected {want}, got {_show(value)}") from None
        bad = (not math.isfinite(v) or (lo is not None and (v <= lo if lo_open else v < lo))
               or (hi is not None and (v >= hi if hi_open else v > hi)))
        if bad:
            raise self.error(table, key, f"expected {want}, got {_show(value)}")
        return v

    def integer(self, value, table, key, lo=None, hi=None):
        ok = (isinstance(value, numbers.Integral) and not isinstance(value, bool)
              and (lo is None or value >= lo) and (hi is None or value <= hi))
        if not ok:
            want = ("an integer" + (f" >= {lo}" if lo is not None and hi is None else "")
                    + (f" from {lo} to {hi}" if lo is not None and hi is not None else ""))
            raise self.error(table, key, f"expected {want}, got {_show(value)}")
        return int(value)

    def boolean(self, value, table, key):
        if not isinstance(value, bool):
            raise self.error(table, key, f"expected true or false, got {_show(value)}")
        return value

    def string(self, value, table, key, choices=None):
        if not isinstance(value, str):
            raise self.error(table, key, f"expected a string, got {_show(value)}")
        if choices is not None and value not in choices:
            raise self.error(table, key, f"{value!r} is not one of {_names(choices)}"
                             f"{_suggest(value, choices)}")
        return value

    def strings(self, value, table, key, single=True):
        """A list of strings (``single``: a lone string counts as a list of one)."""
        if single and isinstance(value, str):
            value = [value]
        if not isinstance(value, list) or not value \
                or not all(isinstance(v, str) for v in value):
            raise self.error(table, key, f"expected a non-empty list of names, got "
                             f"{_show(value)}")
        dup = [v for i, v in enumerate(value) if v in value[:i]]
        if dup:
            raise self.error(table, key, f"{dup[0]!r} is listed twice")
        return list(value)

    @property
    def axes(self) -> str:
        """The component names of vectors: ``x, y`` (and ``z`` in 3D)."""
        return AXES[:self.dim]

    @property
    def coords(self) -> str:
        """The reference coordinates: ``X, Y`` (and ``Z`` in 3D)."""
        return ", ".join(self.axes.upper())

    def point(self, value, table, key):
        """``[X, Y]`` (``[X, Y, Z]`` in 3D) [m]."""
        if not isinstance(value, list) or len(value) != self.dim:
            raise self.error(table, key, f"expected a point [{self.coords}] [m], got "
                             f"{_show(value)}")
        return np.array([self.number(v, table, f"{key}[{i}]") for i, v in enumerate(value)])

    def expression(self, value, table, key, symbols):
        """A sympy expression through the :mod:`mms.expr` whitelist; names: the
        parameters and ``symbols``."""
        if isinstance(value, bool) or not isinstance(value, (numbers.Real, str)):
            raise self.error(table, key, f"expected an expression (a string or a number), "
                             f"got {_show(value)}")
        from mms.expr import ExpressionError, parse_expression

        names = dict(self.params, **symbols)
        try:
            expr = parse_expression(value, names, field=f"{table} {key}")
        except ExpressionError as exc:
            msg = str(exc)
            hint = ""
            if re.search(r"unknown name '[xyzZ]'", msg):
                hint = f" (coordinates are the reference {self.coords} [m])"
            elif "unknown name 't'" in msg:
                hint = " (initial data are at t = 0: no t)"
            raise RunFileError(f"{self.source}: {msg}{hint}") from None
        if not expr.free_symbols:
            try:
                z = complex(expr)
            except (TypeError, ValueError, OverflowError):
                z = complex("nan")
            if z.imag != 0 or not math.isfinite(z.real):
                what = "not real" if math.isfinite(z.imag) and z.imag else "not finite"
                raise self.error(table, key, f"{_show(value)} is {what} ({_value(z)})")
        return expr

    def expressions(self, value, table, key, symbols):
        """A list of ``dim`` expressions (the components of a vector)."""
        n = self.dim
        if not isinstance(value, list) or len(value) != n:
            raise self.error(table, key, f"expected a list of {n} expressions "
                             f"(components {', '.join(self.axes)}), got {_show(value)}")
        return [self.expression(v, table, f"{key}[{i}]", symbols) for i, v in enumerate(value)]


def _range_text(lo, lo_open, hi, hi_open) -> str:
    if lo == 0 and lo_open and hi is None:
        return "a positive number"
    if lo is not None and hi is None:
        return f"a number {'>' if lo_open else '>='} {lo:g}"
    if lo is not None:
        return f"a number in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    return "a finite number"




# -- tables -------------------------------------------------------------------------------
def parse_parameters(r: _Reader, d) -> None:
    """``[parameters]``: named constants (numbers, or expressions in earlier ones)."""
    import sympy as sp

    from mms.expr import ALLOWED_FUNCTIONS

    for k, v in r.table(d, "[parameters]", "parameters").items():
        if not (isinstance(k, str) and PARAMETER_RULE.fullmatch(k)):
            raise r.error("[parameters]", _show(k), "not a valid name (letters, digits and "
                          "'_', starting with a letter)")
        if k in RESERVED or k in ALLOWED_FUNCTIONS or k in material_parameters():
            raise r.error("[parameters]", k, "reserved name (a coordinate, t, a constant, a "
                          "function or a material parameter)")
        r.params[k] = sp.Float(r.number(v, "[parameters]", k))


@dataclass
class MeshSpec:
    """How to get the mesh: ``kind`` ``"file"`` (``path``; the file is read when the
    table is, for its dimension, into ``mesh``) or a geometry of
    :mod:`skporo.fem.geometry` / :mod:`skporo.fem.geometry3d` with keyword arguments
    ``args``. ``dim``: 2 (triangles) or 3 (tetrahedra)."""

    kind: str
    path: Path | None = None
    args: dict = field(default_factory=dict)
    dim: int = 2
    mesh: object = None


def parse_mesh(r: _Reader, d) -> MeshSpec:
    """``[mesh]``: a mesh file (must exist) or a built-in geometry with its arguments."""
    m = r.table(d, "[mesh]", "mesh", required=True)
    t = "[mesh]"
    if ("file" in m) == ("geometry" in m):
        raise r.error(t, "file", "give either file = \"model.msh\" or geometry = "
                      f"{_names(GEOMETRY_KEYS)}, not both or neither")
    if "file" in m:
        r.keys(m, t, ("file",))
        name = r.string(m["file"], t, "file")
        path = Path(name) if Path(name).is_absolute() else r.base / name
        if not path.is_file():
            raise r.error(t, "file", f"no such mesh file {name!r} (looked for "
                          f"{str(path)!r}; a relative path is relative to the run file)")
        from .fem.geometry import read_mesh

        try:
            mesh = read_mesh(path)
        except (ValueError, OSError) as exc:
            raise r.error(t, "file", str(exc)) from None
        r.dim = mesh.dim()
        return MeshSpec("file", path=path, dim=r.dim, mesh=mesh)
    kind = r.string(m["geometry"], t, "geometry", choices=tuple(GEOMETRY_KEYS))
    r.keys(m, t, ("geometry",) + GEOMETRY_KEYS[kind])
    r.dim = GEOMETRY_DIM[kind]
    args = {}
    if kind in ("stacked_rectangles", "stacked_boxes"):
        for k in ("x", "y", "z")[:r.dim]:
            if k not in m:
                raise r.error(t, k, "missing")
            v = m[k]
            if not isinstance(v, list) or len(v) < 2 or (k != "y" and len(v) != 2):
                raise r.error(t, k, f"expected {'[y0, y1, ...]' if k == 'y' else f'[{k}0, {k}1]'}"
                              f" [m], got {_show(v)}")
            vals = [r.number(e, t, f"{k}[{i}]") for i, e in enumerate(v)]
            if any(b <= a for a, b in zip(vals[:-1], vals[1:], strict=False)):
                raise r.error(t, k, f"coordinates must increase, got {_show(v)}")
            args[k] = tuple(vals)
        nsub = len(args["y"]) - 1
        args["n"] = r.integer(m.get("n", 8 if r.dim == 2 else 4), t, "n", lo=1)
        names = m.get("names", [chr(ord("A") + i) for i in range(nsub)])
        args["names"] = tuple(r.strings(names, t, "names", single=False))
        if len(args["names"]) != nsub:
            raise r.error(t, "names", f"{len(args['names'])} names for {nsub} subdomains "
                          "(one per interval of y)")
        if "interface_names" in m:
            itf = r.strings(m["interface_names"], t, "interface_names", single=False)
            if len(itf) != nsub - 1:
                raise r.error(t, "interface_names", f"{len(itf)} names for {nsub - 1} "
                              "interfaces")
            args["interface_names"] = tuple(itf)
        if "diagonal" in m:
            args["diagonal"] = r.string(m["diagonal"], t, "diagonal", ("sw-ne", "nw-se"))
        if "h_interface" in m:
            args["h_interface"] = r.number(m["h_interface"], t, "h_interface", 0.0, True)
            extent = max(args["x"][1] - args["x"][0], args["y"][-1] - args["y"][0])
            _check_size(r, args["h_interface"], extent, "h_interface")
        if "ny" in m:
            ny = m["ny"]
            if not isinstance(ny, list) or len(ny) != nsub:
                raise r.error(t, "ny", f"expected {nsub} row counts, got {_show(ny)}")
            args["ny"] = tuple(r.integer(v, t, f"ny[{i}]", lo=1) for i, v in enumerate(ny))
    else:
        for k in ("L", "radius", "h", "h_circle", "h_sphere"):
            if k in m:
                args[k] = r.number(m[k], t, k, 0.0, True)
        for k in ("h", "h_circle", "h_sphere"):
            if k in args:
                _check_size(r, args[k], args.get("L", 1e-2), k)
        if "order" in m:
            args["order"] = r.integer(m["order"], t, "order", lo=1, hi=2)
    return MeshSpec(kind, args=args, dim=r.dim)


def _check_size(r, h, extent, key):
    """:func:`skporo.limits.check_size` as a :class:`RunFileError` naming ``[mesh] key``."""
    from .limits import LimitError, check_size

    try:
        check_size(h, extent)
    except LimitError as exc:
        raise r.error("[mesh]", key, str(exc)) from None


#: How a run file lifts the limits of :mod:`skporo.limits`.
ALLOW_LARGE = "allow_large = true (top level) or --allow-large"


def mesh_elements(spec: MeshSpec) -> tuple[float, str, str]:
    """``(elements, keys, description)`` of the mesh of ``spec`` without building it:
    exact for the stacked geometries and mesh files, estimated for the gmsh geometries
    (:func:`skporo.limits.inclusion_elements`, :func:`~skporo.limits.sphere_elements`);
    ``keys`` are the ``[mesh]`` keys that set the size."""
    from . import limits

    a = spec.args
    if spec.kind == "file":
        return spec.mesh.nelements, "file", f"{spec.mesh.nelements} elements"
    if spec.kind in ("stacked_rectangles", "stacked_boxes"):
        e = limits.stacked_elements(a["x"], a["y"], a["n"], z=a.get("z"), ny=a.get("ny"))
        return e, "n" if "ny" not in a else "n, ny", f"n = {a['n']}, {limits.short(e)} elements"
    if spec.kind == "inclusion":
        e = limits.inclusion_elements(a.get("L", 1e-2), a.get("radius"), a.get("h"),
                                      a.get("h_circle"))
        keys = "h, h_circle"
    else:
        e = limits.sphere_elements(a.get("L", 1e-2), a.get("radius"), a.get("h"),
                                   a.get("h_sphere"))
        keys = "h, h_sphere"
    return e, keys, f"about {limits.short(e)} elements"


def check_limits(r, spec: MeshSpec, options, out, allow: bool) -> None:
    """The limits of :mod:`skporo.limits` before the mesh is built (unless ``allow``):
    the estimated memory of the mesh with ``[time] linear_solver``, the number of fixed
    steps, the points of each sample. :class:`RunFileError` naming the key."""
    from . import limits
    from .solver import steps_of

    elements, keys, size = mesh_elements(spec)
    try:
        limits.check_memory(elements, spec.dim, options.linear_solver,
                            f"{r.source}: [mesh] {keys}", ALLOW_LARGE, allow, size)
        if not options.adaptive:
            limits.check_steps(steps_of(options.dt, options.t_end),
                               f"{r.source}: [time] dt = {options.dt:g}, t_end = "
                               f"{options.t_end:g}", ALLOW_LARGE, allow)
    except limits.LimitError as exc:
        raise RunFileError(str(exc)) from None
    if allow:
        return
    for kind, samples in (("points", out.points), ("lines", out.lines)):
        for i, smp in enumerate(samples, start=1):
            n = smp.n if kind == "lines" else smp.points.shape[1]
            if n > limits.MAX_SAMPLE_POINTS:
                raise r.error(f"[[output.{kind}]] #{i}", "n" if kind == "lines" else "at",
                              f"{n} sample points, more than the limit of "
                              f"{limits.MAX_SAMPLE_POINTS}; {ALLOW_LARGE} overrides")


def parse_materials(r: _Reader, d) -> dict:
    """``[materials.<subdomain>]``: every parameter of :class:`Material`, in range."""
    from .model.materials import Material

    mats = r.table(d, "[materials]", "materials", required=True)
    if not mats:
        raise r.error("[materials]", None, "no subdomain tables ([materials.<subdomain>])")
    out = {}
    for name, m in mats.items():
        t = f"[materials.{name}]"
        m = r.table(m, t)
        params = material_parameters()
        r.keys(m, t, tuple(params))
        for k, (unit, meaning) in params.items():
            if k not in m:
                raise r.error(t, k, f"missing: the {meaning} [{unit}]")
        v = {k: r.number(m[k], t, k, 0.0) for k in params if k != "phi_Rs"}
        v["phi_Rs"] = r.number(m["phi_Rs"], t, "phi_Rs", 0.0, False, 1.0, True)
        if v["phi_Rs"] > 0 and v["kappa_s"] == 0:
            raise r.error(t, "kappa_s", "expected a positive number where there is solid "
                          f"(phi_Rs = {v['phi_Rs']:g} > 0), got 0")
        if v["mu_D"] > 0 and v["kappa_s"] == 0:
            raise r.error(t, "kappa_s", "is 0 with mu_D > 0: the Darcy drag mu_D phi_f^2 / "
                          "kappa_s is infinite (set mu_D = 0 for no drag)")
        out[name] = Material(**v)
    return out


def parse_interfaces(r: _Reader, d, materials) -> dict:
    """``[interfaces.<tag>]``: sides (subdomains with a material) and ``mu_S`` [Pa s/m]."""
    from .model.problem import InterfaceSpec

    out = {}
    for name, it in r.table(d, "[interfaces]", "interfaces").items():
        t = f"[interfaces.{name}]"
        it = r.table(it, t)
        r.keys(it, t, ("minus", "plus", "mu_S"), required=("minus", "plus"))
        sides = {}
        for k in ("minus", "plus"):
            s = r.string(it[k], t, k)
            if s not in materials:
                raise r.error(t, k, f"{s!r} is not a subdomain with a [materials.<name>] "
                              f"table{_suggest(s, materials)}; subdomains: {_names(materials)}")
            sides[k] = s
        if sides["minus"] == sides["plus"]:
            raise r.error(t, "plus", f"minus and plus are both {sides['plus']!r}")
        mu_S = r.number(it.get("mu_S", 0.0), t, "mu_S", 0.0)
        out[name] = InterfaceSpec(sides["minus"], sides["plus"], mu_S)
    return out


@dataclass
class BoundarySpec:
    """One parsed ``[[boundary]]`` entry: ``quantity`` is the Dirichlet ``field`` (``u``
    or ``v``); ``values`` are sympy expressions, one per component in ``components``
    (Dirichlet) or the traction / stress components."""

    index: int
    kind: str
    tags: tuple
    quantity: str | None = None
    components: tuple = ()
    values: list = field(default_factory=list)
    of: str | None = None
    stress: bool = False
    subdomains: tuple | None = None

    @property
    def label(self) -> str:
        return f"[[boundary]] #{self.index}"


def parse_boundary(r: _Reader, d) -> list[BoundarySpec]:
    """``[[boundary]]`` entries (an array of tables)."""
    entries = d.get("boundary", [])
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
        raise r.error("[[boundary]]", None, "expected an array of tables ([[boundary]] "
                      "entries), got " + _show(entries))
    out = []
    for i, e in enumerate(entries, start=1):
        t = f"[[boundary]] #{i}"
        if "kind" not in e:
            raise r.error(t, "kind", f"missing ({_names(BOUNDARY_KEYS)})")
        kind = r.string(e["kind"], t, "kind", tuple(BOUNDARY_KEYS))
        required = {"dirichlet": ("field", "tags", "value"), "traction": ("of", "tags"),
                    "impermeable": ("tags",)}[kind]
        r.keys(e, t, BOUNDARY_KEYS[kind], required)
        b = BoundarySpec(i, kind, tuple(r.strings(e["tags"], t, "tags")))
        if "subdomains" in e:
            b.subdomains = tuple(r.strings(e["subdomains"], t, "subdomains"))
        if kind == "dirichlet":
            b.quantity = r.string(e["field"], t, "field", tuple(DIRICHLET_FIELDS))
            if b.subdomains is not None and b.quantity != "v":
                raise r.error(t, "subdomains", "only for field = \"v\" (u is one field over "
                              "all subdomains)")
            comps = r.strings(e.get("components", list(r.axes)), t, "components")
            for c in comps:
                if c not in r.axes:
                    raise r.error(t, "components", f"{c!r} is not a component "
                                  f"({', '.join(r.axes)})")
            b.components = tuple(r.axes.index(c) for c in comps)
            value = e["value"]
            names = symbols("coords", "time", dim=r.dim)
            if isinstance(value, list):
                if len(value) != len(comps):
                    raise r.error(t, "value", f"{len(value)} expressions for {len(comps)} "
                                  f"component(s) {_names(comps)}")
                b.values = [r.expression(v, t, f"value[{j}]", names)
                            for j, v in enumerate(value)]
            else:   # one expression for every component
                b.values = [r.expression(value, t, "value", names)] * len(comps)
        elif kind == "traction":
            b.of = r.string(e["of"], t, "of", ("fluid", "mixture"))
            vec = "[" + ", ".join(f"t{a}" for a in r.axes) + "]"
            mat = "[" + ", ".join("[" + ", ".join(f"s{a}{c}" for c in r.axes) + "]"
                                  for a in r.axes) + "]"
            if ("value" in e) == ("stress" in e):
                raise r.error(t, "value", f"give either value = {vec} (a traction [Pa]) "
                              f"or stress = {mat} [Pa], not both or neither")
            names = symbols("coords", "time", dim=r.dim)
            if "value" in e:
                b.values = r.expressions(e["value"], t, "value", names)
            else:
                s = e["stress"]
                if not isinstance(s, list) or len(s) != r.dim:
                    raise r.error(t, "stress", f"expected {mat}, got {_show(s)}")
                b.values = [v for j, row in enumerate(s)
                            for v in r.expressions(row, t, f"stress[{j}]", names)]
                b.stress = True
        out.append(b)
    return out


def parse_body_force(r: _Reader, d, materials) -> dict:
    """``[body_force]``: ``solid``, ``fluid`` [N/m^3] as :class:`DataField` (material
    parameters of the subdomain allowed)."""
    t = "[body_force]"
    bf = r.table(d, t, "body_force")
    r.keys(bf, t, ("solid", "fluid"))
    names = symbols("coords", "time", "materials", dim=r.dim)
    return {k: DataField(r.expressions(v, t, k, names), (r.dim,), materials, dim=r.dim,
                         label=f"{t} {k}") for k, v in bf.items()}


def parse_initial(r: _Reader, d, materials) -> dict:
    """``[initial]`` and its subtables: ``{(field, where or None): DataField}`` (``where``
    checked against the mesh later)."""
    t = "[initial]"
    ini = r.table(d, t, "initial")
    out = {}

    def one(key, value, table, where):
        vector = INITIAL_FIELDS[key] == "vector"
        names = symbols("coords", *(("materials",) if key in INITIAL_SUBDOMAIN_FIELDS
                                     else ()), dim=r.dim)
        exprs = (r.expressions(value, table, key, names) if vector
                 else [r.expression(value, table, key, names)])
        out[(key, where)] = DataField(exprs, (r.dim,) if vector else (), materials, dim=r.dim,
                                      label=f"{table} {key}")

    for k, v in ini.items():
        if isinstance(v, dict):
            sub = f"[initial.{k}]"
            r.keys(v, sub, INITIAL_SUBDOMAIN_FIELDS + INITIAL_INTERFACE_FIELDS)
            for kk, vv in v.items():
                one(kk, vv, sub, k)
        elif k in INITIAL_FIELDS:
            one(k, v, t, None)
        else:
            raise r.error(t, k, f"unknown key{_suggest(k, INITIAL_FIELDS)}; keys of {t}: "
                          f"{_names(INITIAL_FIELDS)} and subtables [initial.<subdomain>] / "
                          "[initial.<interface>]")
    return out


def parse_time(r: _Reader, d) -> dict:
    """``[time]`` -> keyword arguments of :class:`SolverOptions` (types checked here)."""
    t = "[time]"
    tm = r.table(d, t, "time", required=True)
    r.keys(tm, t, tuple(TIME_KEYS), required=("dt", "t_end"))
    kw = {}
    for k, v in tm.items():
        kind = TIME_KEYS[k]
        if kind == "positive":
            kw[k] = r.number(v, t, k, 0.0, True)
        elif kind == "nonnegative":
            kw[k] = r.number(v, t, k, 0.0)
        elif kind == "int":
            kw[k] = r.integer(v, t, k, lo=1)
        elif kind == "bool":
            kw[k] = r.boolean(v, t, k)
        elif kind == "atol":
            if isinstance(v, dict):
                r.keys(v, f"{t} atol", ("u", "v"))
                kw[k] = {kk: r.number(vv, t, f"atol.{kk}", 0.0) for kk, vv in v.items()}
            else:
                kw[k] = r.number(v, t, k, 0.0)
        elif kind == "error_fields":
            kw[k] = tuple(r.strings(v, t, k))
            for f in kw[k]:
                if f not in ("u", "v"):
                    raise r.error(t, k, f"{f!r} is not 'u' or 'v'")
        elif kind == "error_per":
            kw[k] = r.string(v, t, k, ("step", "unit step"))
        elif kind == "linear_solver":
            from .fem.linsolve import SOLVERS

            kw[k] = r.string(v, t, k, SOLVERS)
        elif kind == "krylov":
            kw[k] = parse_krylov(r, tm)
    check_time_mode(r, tm, kw.get("adaptive", False))
    return kw


def parse_krylov(r: _Reader, tm):
    """``[time.krylov]`` -> :class:`~skporo.fem.krylov.KrylovOptions` (its checks,
    naming the key)."""
    from .fem.krylov import MOMENTUM, SCHUR, KrylovOptions

    t = "[time.krylov]"
    kr = r.table(tm, t, "krylov")
    r.keys(kr, t, tuple(KRYLOV_KEYS))
    choices = {"schur": SCHUR, "momentum": MOMENTUM}
    kw = {}
    for k, v in kr.items():
        kind = KRYLOV_KEYS[k]
        if kind == "string":
            kw[k] = r.string(v, t, k, choices[k])
        else:
            kw[k] = r.integer(v, t, k, lo=1)
    return KrylovOptions(**kw)


def check_time_mode(r: _Reader, tm, adaptive) -> None:
    """``[time]`` keys of the other mode are refused: the adaptive tolerances without
    ``adaptive = true``, ``order`` and ``retry`` with it (never silently ignored)."""
    t = "[time]"
    for k in ADAPTIVE_ONLY:
        if k in tm and not adaptive:
            raise r.error(t, k, "only used with adaptive = true (fixed steps of dt have no "
                          "error control); add adaptive = true or remove it")
    for k, why in FIXED_ONLY.items():
        if k in tm and adaptive:
            raise r.error(t, k, f"not used with adaptive = true ({why}); remove it")


def parse_output(r: _Reader, d, directory=None) -> OutputSpec:
    """``[output]`` with ``[[output.points]]`` and ``[[output.lines]]`` (field names and
    points are checked against the mesh later). ``directory`` (the CLI's ``--output``)
    replaces ``[output] directory``."""
    t = "[output]"
    out = r.table(d, t, "output")
    r.keys(out, t, OUTPUT_KEYS)
    if directory is not None:
        target = Path(directory)
    elif "directory" in out:
        name = r.string(out["directory"], t, "directory")
        if not name.strip():
            raise r.error(t, "directory", "empty path")
        target = Path(name) if Path(name).is_absolute() else r.base / name
    else:
        target = r.base / f"{Path(r.source).stem}_out"
    spec = OutputSpec(directory=target)
    if "series" in out:
        spec.series = r.boolean(out["series"], t, "series")
    if "initial" in out:
        spec.initial = r.boolean(out["initial"], t, "initial")
    if "fields" in out:
        spec.series_fields = tuple(r.strings(out["fields"], t, "fields"))
    if "times" in out:
        times = out["times"]
        if not isinstance(times, list):
            raise r.error(t, "times", f"expected a list of times [s], got {_show(times)}")
        spec.times = tuple(r.number(v, t, f"times[{i}]", 0.0) for i, v in enumerate(times))
    seen = set()
    for key, keys, cls in (("points", POINT_KEYS, PointSample), ("lines", LINE_KEYS, LineSample)):
        entries = out.get(key, [])
        if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
            raise r.error(f"[[output.{key}]]", None, "expected an array of tables, got "
                          + _show(entries))
        for i, e in enumerate(entries, start=1):
            tt = f"[[output.{key}]] #{i}"
            required = ("name", "at") if key == "points" else ("name", "from", "to")
            r.keys(e, tt, keys, required)
            name = r.string(e["name"], tt, "name")
            if not NAME_RULE.fullmatch(name):
                raise r.error(tt, "name", f"{name!r} is not a valid sample name (letters, "
                              "digits, '_' and '-', starting with a letter: it names a file)")
            if name in seen:
                raise r.error(tt, "name", f"{name!r} is used by another sample")
            seen.add(name)
            fields = tuple(r.strings(e.get("fields", list(DEFAULT_SAMPLE_FIELDS)), tt,
                                     "fields"))
            if cls is PointSample:
                at = e["at"]
                many = isinstance(at, list) and at and isinstance(at[0], list)
                pts = [r.point(p, tt, f"at[{j}]") for j, p in enumerate(at)] if many \
                    else [r.point(at, tt, "at")]
                spec.points.append(PointSample(name, np.array(pts).T, fields))
            else:
                a, b = r.point(e["from"], tt, "from"), r.point(e["to"], tt, "to")
                if np.array_equal(a, b):
                    raise r.error(tt, "to", "the line's ends coincide")
                n = r.integer(e.get("n", 101), tt, "n", lo=2)
                spec.lines.append(LineSample(name, a, b, n, fields))
    return spec


# -- checks against the mesh ----------------------------------------------------------------
def build_mesh(r: _Reader, spec: MeshSpec):
    """The mesh of ``spec`` (read or generated, then :func:`check_mesh`); errors name
    ``[mesh]``."""
    from .fem import geometry

    key = "file" if spec.kind == "file" else "geometry"
    try:
        if spec.kind == "file":
            mesh = spec.mesh if spec.mesh is not None else geometry.read_mesh(spec.path)
        elif spec.kind == "stacked_rectangles":
            mesh = geometry.stacked_rectangles(**spec.args)
        elif spec.kind == "stacked_boxes":
            mesh = geometry.stacked_boxes(**spec.args)
        else:
            try:
                import gmsh  # noqa: F401
            except ImportError as exc:
                raise r.error("[mesh]", key, f"geometry {spec.kind!r} meshes with gmsh, "
                              f"which is not usable here ({exc}); install it with pip "
                              "install 'skporo[gmsh]'") from None
            if spec.kind == "inclusion":
                mesh = geometry.inclusion_mesh(**spec.args)
            else:
                from .fem.geometry3d import sphere_inclusion_mesh

                mesh = sphere_inclusion_mesh(**spec.args)
        return geometry.check_mesh(mesh)
    except (ValueError, OSError) as exc:
        if isinstance(exc, RunFileError):
            raise
        raise r.error("[mesh]", key, str(exc)) from None


def check_names(r, mesh, materials, interfaces, boundary, initial):
    """Every subdomain, tag and interface name of the run file exists in the mesh."""
    subs = list(mesh.subdomains or {})
    tags = list(mesh.boundaries or {})
    for k in subs:
        if k not in materials:
            raise r.error("[materials]", None, f"no table [materials.{k}] for subdomain "
                          f"{k!r} of the mesh (mesh subdomains: {_names(subs)}; tables given:"
                          f" {_names(materials)})")
    for k in materials:
        if k not in subs:
            raise r.error(f"[materials.{k}]", None, f"the mesh has no subdomain {k!r}"
                          f"{_suggest(k, subs)}; mesh subdomains: {_names(subs)}")
    for s in interfaces:
        if s not in tags:
            raise r.error(f"[interfaces.{s}]", None, f"the mesh has no facet tag {s!r}"
                          f"{_suggest(s, tags)}; mesh tags: {_names(tags)}")
    for b in boundary:
        for tag in b.tags:
            if tag not in tags:
                raise r.error(b.label, "tags", f"the mesh has no tag {tag!r}"
                              f"{_suggest(tag, tags)}; mesh tags: {_names(tags)}")
        for k in b.subdomains or ():
            if k not in subs:
                raise r.error(b.label, "subdomains", f"the mesh has no subdomain {k!r}"
                              f"{_suggest(k, subs)}; mesh subdomains: {_names(subs)}")
    for key, where in initial:
        if where is None:
            continue
        table = f"[initial.{where}]"
        if where in subs:
            if key not in INITIAL_SUBDOMAIN_FIELDS:
                raise r.error(table, key, f"not a field of a subdomain (give "
                              f"{_names(INITIAL_SUBDOMAIN_FIELDS)}; u_s and v_s in [initial])")
        elif where in interfaces:
            if key not in INITIAL_INTERFACE_FIELDS:
                raise r.error(table, key, "not a field of an interface (give iota)")
        else:
            places = subs + list(interfaces)
            raise r.error(table, None, f"{where!r} is neither a subdomain nor an interface"
                          f"{_suggest(where, places)}; subdomains: {_names(subs)}; "
                          f"interfaces: {_names(interfaces)}")


def check_field_name(r, name, table, key, subs, itfs):
    """``name`` is a field of :mod:`skporo.post.probe` for this mesh (a quantity,
    optionally ``_<subdomain>`` / ``_<interface>``, or a block name ``p:A``)."""
    from .post.probe import QUANTITIES

    def places(q):
        return itfs if QUANTITIES[q].where == "interface" else subs

    if name == "u" or (name in QUANTITIES and (name != "iota" or itfs)):
        return
    block = {"u": "u_s", "v": "v_f", "p": "p", "iota": "iota"}
    if ":" in name:
        kind, where = name.split(":", 1)
        if kind in block and kind != "u" and where in places(block[kind]):
            return
    for q in sorted(QUANTITIES, key=len, reverse=True):
        if name.startswith(q + "_") and name[len(q) + 1:] in places(q):
            return
    names = [q for q in QUANTITIES if q != "iota" or itfs]
    raise r.error(table, key, f"unknown field {name!r}{_suggest(name, names)}; fields: "
                  f"{_names(names)}, optionally suffixed _<subdomain> (subdomains: "
                  f"{_names(subs)})" + (f" or, for iota, _<interface> (interfaces: "
                                        f"{_names(itfs)})" if itfs else ""))


def check_outputs(r, mesh, interfaces, out: OutputSpec):
    """Series fields, sample fields and sample points (inside the mesh)."""
    from .post.series import INTERFACE_FIELDS, VOLUME_FIELDS

    subs, itfs = list(mesh.subdomains), list(interfaces)
    allowed = VOLUME_FIELDS + (INTERFACE_FIELDS if itfs else ())
    for f in out.series_fields or ():
        if f not in allowed:
            raise r.error("[output]", "fields", f"{f!r} is not a series field"
                          f"{_suggest(f, allowed)}; series fields: {_names(allowed)}")
    if not (out.points or out.lines):
        return
    outside = _outside_finder(mesh)

    def shown(p):
        return "(" + ", ".join(f"{c:g}" for c in p) + ")"

    for i, s in enumerate(out.points, start=1):
        t = f"[[output.points]] #{i}"
        for f in s.fields:
            check_field_name(r, f, t, "fields", subs, itfs)
        j = outside(s.points)
        if j is not None:
            raise r.error(t, "at", f"point {shown(s.points[:, j])} lies outside the mesh")
    for i, s in enumerate(out.lines, start=1):
        t = f"[[output.lines]] #{i}"
        for f in s.fields:
            check_field_name(r, f, t, "fields", subs, itfs)
        for key, p in (("from", s.start), ("to", s.end)):
            if outside(p[:, None]) is not None:
                raise r.error(t, key, f"point {shown(p)} lies outside the mesh")
        P = line_points(s)
        j = outside(P)
        if j is not None:
            raise r.error(t, None, f"line {s.name!r} leaves the mesh: its sample point "
                          f"{j + 1} of {s.n}, {shown(P[:, j])}, lies outside (its values "
                          "would be NaN); move from/to so that the segment stays inside")


def line_points(s: LineSample) -> np.ndarray:
    """The ``n`` equally spaced sample points ``(dim, n)`` [m] of a line, ends included
    (those of :func:`skporo.post.probe.line`, before interface crossings are added)."""
    w = np.linspace(0.0, 1.0, s.n)
    return s.start[:, None] + (s.end - s.start)[:, None] * w


class _MeshBases:
    """What :func:`skporo.post.probe.locate` needs of a discretization: the mesh and its
    displacement basis (the same point location as the sampling of a result)."""

    def __init__(self, mesh):
        from skfem import Basis

        from .fem.discretization import elements

        self.mesh = mesh
        self.u_basis = Basis(mesh, elements(mesh)[0], intorder=1)


def _outside_finder(mesh):
    """``outside(P)``: the index of the first of the points ``P (dim, n)`` [m] that no
    element of ``mesh`` holds (as the sampling locates them), or None."""
    from .post.probe import locate

    disc = _MeshBases(mesh)

    def outside(P):
        cells, _ = locate(disc, np.asarray(P, dtype=float))
        bad = np.flatnonzero(cells < 0)
        return int(bad[0]) if bad.size else None

    return outside


def check_output_directory(path: Path, source: str, label: str) -> None:
    """``path`` can receive a run's output: absent or empty, or holding only files that
    skporo wrote there, unchanged (every entry listed in its manifest with the same
    digest, :func:`skporo.io.check_own_directory`), with a writable parent directory.
    :class:`RunFileError` naming ``label`` and the first foreign or changed file
    otherwise."""
    from .io import check_output_dir, check_own_directory

    try:
        check_output_dir(path, label)
        check_own_directory(path, label)
    except OSError as exc:
        raise RunFileError(f"{source}: {exc}") from None


def is_run_output(directory) -> bool:
    """Whether ``directory`` holds the output of a run (:func:`write_outputs`; its
    ``summary.json`` says so). Not a permission to replace it: that takes
    :func:`check_output_directory`."""
    try:
        meta = json.loads((Path(directory) / "summary.json").read_text())
        return meta.get("format") == FORMAT
    except (OSError, ValueError, AttributeError):
        return False


# -- boundary conditions -----------------------------------------------------------------
def normal_component(mesh, tag):
    """The axis (0: x, 1: y, 2: z) along which the normal of every facet of ``tag``
    lies (the facets have no extent along it), else None."""
    f = np.asarray(mesh.boundaries[tag], dtype=int)
    v = mesh.p[:, mesh.facets[:, f]]                  # (dim, vertices per facet, nf)
    extent = v.max(axis=1) - v.min(axis=1)            # (dim, nf)
    size = np.linalg.norm(extent, axis=0)
    for comp in range(mesh.dim()):
        if np.all(extent[comp] <= 1e-9 * size):
            return comp
    return None


def impermeable_rates(r, mesh, b: BoundarySpec, boundary):
    """``(tag, component, rate expression)`` for each tag of an impermeable entry: the
    time derivative of the prescribed normal component of ``u`` there."""
    import sympy as sp

    out = []
    for tag in b.tags:
        comp = normal_component(mesh, tag)
        if comp is None:
            raise r.error(b.label, "tags", f"impermeable on {tag!r} needs a straight "
                          "boundary whose normal is a coordinate axis (v.n = v_s.n is then "
                          "a condition on one component of v); use kind = \"dirichlet\" "
                          "with field = \"v\" there")
        source = next((u for u in boundary if u.kind == "dirichlet" and u.quantity == "u"
                       and tag in u.tags and comp in u.components), None)
        if source is None:
            axis = AXES[comp]
            raise r.error(b.label, "tags", f"impermeable on {tag!r}: the normal component "
                          f"({axis}) of u is not prescribed there, so v_s.n is unknown; "
                          f"prescribe u ({axis}) on {tag!r} with a dirichlet entry, or give "
                          "v with kind = \"dirichlet\", field = \"v\"")
        expr = source.values[source.components.index(comp)]
        rate = sp.diff(expr, symbols("time")["t"])
        if rate.has(sp.Derivative, sp.Subs, sp.DiracDelta):
            raise r.error(b.label, "tags", f"impermeable on {tag!r}: cannot differentiate "
                          f"the u value of {source.label} in t ({expr})")
        out.append((tag, comp, rate))
    return out


def _dirichlet_value(exprs, shape, label, dim, left=False):
    """A float when every component is the same constant (as in the Python API), else a
    :class:`DataField`."""
    if all(not e.free_symbols for e in exprs) and len({float(e) for e in exprs}) == 1:
        return float(exprs[0])
    return DataField(exprs, shape, left=left, label=label, dim=dim)


def build_conditions(r, mesh, boundary, labels=None):
    """:class:`Dirichlet` and :class:`Traction` lists of the ``[[boundary]]`` entries;
    ``labels`` (``{"dirichlet": [], "traction": []}``, optional) receives the label of
    the entry of each condition, in the lists' order."""
    from .model.problem import Dirichlet, Traction

    dim = mesh.dim()
    dirichlet, tractions = [], []
    labels = {"dirichlet": [], "traction": []} if labels is None else labels
    for b in boundary:
        if b.kind == "dirichlet":
            if len(b.components) == dim:   # every component, as a vector in axis order
                b.values = [b.values[b.components.index(c)] for c in range(dim)]
                b.components = tuple(range(dim))
                dirichlet.append(Dirichlet(b.quantity, b.tags, _dirichlet_value(
                    b.values, (dim,), f"{b.label} value", dim), None, b.subdomains))
                labels["dirichlet"].append(b.label)
                continue
            for c, v in zip(b.components, b.values, strict=True):   # one per component
                dirichlet.append(Dirichlet(b.quantity, b.tags, _dirichlet_value(
                    [v], (), f"{b.label} value ({AXES[c]})", dim), c, b.subdomains))
                labels["dirichlet"].append(b.label)
        elif b.kind == "traction":
            tractions.append(Traction(b.of, b.tags, DataField(
                b.values, (dim, dim) if b.stress else (dim,), label=f"{b.label} value",
                dim=dim)))
            labels["traction"].append(b.label)
        else:
            for tag, comp, rate in impermeable_rates(r, mesh, b, boundary):
                dirichlet.append(Dirichlet("v", (tag,), _dirichlet_value(
                    [rate], (), f"{b.label} (rate on {tag!r})", dim, left=True), comp,
                    b.subdomains))
                labels["dirichlet"].append(b.label)
    return dirichlet, tractions


def check_rigid(r, boundary, initial) -> None:
    """With ``rigid_skeleton = true`` (``u_s = 0`` everywhere): a ``u`` Dirichlet value
    other than 0 and an initial ``u_s`` or ``v_s`` other than 0 are refused (they would
    be dropped, while a ``kind = "impermeable"`` rate taken from them would be applied)."""
    for b in boundary:
        if b.kind == "dirichlet" and b.quantity == "u" and any(v != 0 for v in b.values):
            raise r.error(b.label, "value", "rigid_skeleton = true fixes u_s = 0 everywhere: "
                          "a u other than 0 would be ignored (and an impermeable rate taken "
                          "from it applied); give 0 or set rigid_skeleton = false")
    for (key, _where), f in initial.items():
        if key in ("u_s", "v_s") and any(e != 0 for e in f.exprs):
            raise r.error("[initial]", key, "rigid_skeleton = true fixes u_s = 0 (and "
                          f"v_s = 0) everywhere: an initial {key} other than 0 would be "
                          "ignored; remove it or set rigid_skeleton = false")


def check_conditions(r, problem, labels) -> None:
    """Two entries prescribing the same component of a field on shared facets, and a
    traction where every component it acts on is prescribed, are refused naming the
    entries (:meth:`Problem.dirichlet_conflict`, :meth:`Problem.inert_traction`)."""
    hit = problem.dirichlet_conflict()
    if hit is not None:
        i, j, tag, c = hit
        fld = problem.dirichlet[j].field
        first, later = labels["dirichlet"][i], labels["dirichlet"][j]
        rate = (" (and a kind = \"impermeable\" entry would take its rate from the first)"
                if fld == "u" else "")
        raise r.error(later, "tags", f"{fld} ({AXES[c]}) on {tag!r} is prescribed by {first} "
                      f"already: the later value would silently replace the earlier{rate}; "
                      "prescribe each component once")
    hit = problem.inert_traction()
    if hit is not None:
        i, tag = hit
        bc = problem.tractions[i]
        fld = "u" if bc.kind == "mixture" else "v"
        why = ("rigid_skeleton = true fixes u everywhere" if fld == "u" and
               problem.rigid_skeleton else f"every component of {fld} is prescribed on "
               f"{tag!r} by dirichlet entries")
        raise r.error(labels["traction"][i], "tags", f"{why}, so this {bc.kind} traction "
                      f"(which acts on the {fld} equation) would do nothing there; remove it "
                      "or leave a component free")


# -- data over the time interval ---------------------------------------------------------
#: Most step times at which the data are checked before a fixed-step solve: every step
#: time ``n dt`` up to this many steps, else the first and last
#: :data:`CHECKED_END_STEPS` and 17 spread over the interval.
CHECKED_STEPS = 10_000
CHECKED_END_STEPS = 8
#: Facets (elements) of a tag (subdomain) whose vertices and midpoints (centroids) the
#: data are checked at.
CHECKED_PLACES = 16


def check_times(options) -> np.ndarray:
    """Times [s] in ``[0, t_end]`` at which the data of a run are checked before the
    solve: the step times ``n dt`` (the very floats the solver evaluates at; all of them
    up to :data:`CHECKED_STEPS` steps, else those near both ends and 17 spread between);
    with adaptive steps, 0, ``dt``, ``t_end``, 17 evenly spaced times and the output
    times."""
    dt, t_end = options.dt, options.t_end
    if options.adaptive:
        times = np.concatenate([[0.0, dt, t_end], np.linspace(0.0, t_end, 17),
                                list(options.output_times or ())])
        return np.unique(times[(times >= 0) & (times <= t_end)])
    n = int(round(t_end / dt))
    if n <= CHECKED_STEPS:
        steps = np.arange(n + 1)
    else:
        k = CHECKED_END_STEPS
        steps = np.unique(np.concatenate([np.arange(k + 1), n - np.arange(k + 1),
                                          np.linspace(0, n, 17).round()]).astype(np.int64))
    return np.array([int(j) * dt for j in steps])


def _facet_places(mesh, facets):
    from .model.problem import _facet_points

    return _facet_points(mesh, np.asarray(facets, dtype=int), k=CHECKED_PLACES)


def _element_places(mesh, elements):
    from .model.problem import _element_points

    return _element_points(mesh, np.asarray(elements, dtype=int), k=CHECKED_PLACES)


def _check_field(r, fun: DataField, P, times, where=None) -> None:
    """``fun`` finite and real at the points ``P`` and ``times``; else a
    :class:`RunFileError` naming its table and key, the first time, the point and the
    value."""
    if np.size(P[0]) == 0:
        return
    values = fun.sample(P, times, where)
    bad = ~np.isfinite(values)
    if not bad.any():
        return
    i, j, k = min(np.argwhere(bad), key=lambda ijk: (ijk[2], ijk[0], ijk[1]))
    point = [c[j] for c in P]
    z = fun.exact(i, point, times[k] - (LEFT * abs(times[k]) if fun.left else 0.0), where)
    if z.imag != 0 and math.isfinite(z.imag):
        word = f"not real ({_value(z)})"
    else:
        word = "NaN" if np.isnan(values[i, j, k]) else f"infinite ({values[i, j, k]:g})"
    comp = ""
    if len(fun.exprs) > 1:
        comp = "".join(f"[{c}]" for c in np.unravel_index(i, fun.shape))
    at = ", ".join(f"{c} = {x:.6g}" for c, x in zip(r.axes.upper(), point, strict=False))
    on = f" in {where!r}" if where is not None else ""
    raise RunFileError(f"{r.source}: {fun.label}{comp}: {_show(str(fun.exprs[i]))} is {word} "
                       f"at t = {times[k]:.6g} s ({at}{on}); the solve would fail there")


def check_data(r, mesh, dirichlet, tractions, body, initial, options) -> None:
    """Evaluate every data expression of the run before any solve (its Dirichlet values
    and impermeable rates, tractions and body forces at :func:`check_times`, its initial
    data at t = 0) at the vertices and midpoints of some facets of its tags or the
    vertices and centroids of some elements of its subdomains; a value that is not
    finite or not real is a :class:`RunFileError` (:func:`_check_field`)."""
    times = check_times(options)
    tags, subs = mesh.boundaries or {}, mesh.subdomains or {}
    for bc in list(dirichlet) + list(tractions):
        if isinstance(bc.value, DataField):
            facets = np.concatenate([np.asarray(tags[g], dtype=int) for g in bc.tags])
            _check_field(r, bc.value, _facet_places(mesh, facets), times)
    for fun in body.values():
        for k, els in subs.items():
            _check_field(r, fun, _element_places(mesh, els), times, k)
    zero = np.zeros(1)
    for (_key, where), fun in initial.items():
        if where is None:
            places = {k: _element_places(mesh, els) for k, els in subs.items()}
        elif where in subs:
            places = {where: _element_places(mesh, subs[where])}
        else:
            places = {where: _facet_places(mesh, tags[where])}
        for k, P in places.items():
            _check_field(r, fun, P, zero, k)


# -- options --------------------------------------------------------------------------------
def build_options(r, time_kw, out: OutputSpec, quiet):
    """:class:`SolverOptions` from ``[time]`` and the output times, validated; an error
    names ``[time]`` (or ``[output] times``) and the key."""
    from .solver import SolverOptions

    times = set(out.times) | ({0.0} if out.initial else set())
    opts = SolverOptions(**time_kw, output_times=tuple(sorted(times)), progress=not quiet)
    try:
        opts.validate()
    except ValueError as exc:
        msg = str(exc)
        m = re.match(r"(?:SolverOptions\.)?(\w+)", msg)
        key = m.group(1) if m else "dt"
        if key in ("output_times", "output"):
            raise r.error("[output]", "times", msg) from None
        raise r.error("[time]", key if key in TIME_KEYS else "dt", msg) from None
    return opts


# -- loading ------------------------------------------------------------------------------
def read_toml(path, overrides=None):
    """``(text, dict)`` of a run file; ``overrides`` ``{"table.key": value}`` replace or
    add values (``"mesh.n": 4``) before validation."""
    p = Path(path)
    source = str(path)
    if not p.is_file():
        raise RunFileError(f"{source}: no such run file")
    data = p.read_bytes()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise RunFileError(f"{source} is not a TOML run file (not UTF-8 text: byte "
                           f"{exc.start})") from None
    if "\0" in text:
        raise RunFileError(f"{source} is not a TOML run file (a NUL character at "
                           f"offset {text.index(chr(0))}: binary data)")
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise RunFileError(f"{source}: malformed TOML: {exc}") from None
    for dotted, value in (overrides or {}).items():
        parts = str(dotted).split(".")
        node = d
        for k in parts[:-1]:
            nxt = node.setdefault(k, {})
            if not isinstance(nxt, dict):
                raise RunFileError(f"{source}: override {dotted!r}: [{k}] is not a table")
            node = nxt
        node[parts[-1]] = value
    return text, d


def load_run(path, output=None, overrides=None, quiet=False, allow_large=False) -> Run:
    """Read and validate a run file; build its mesh and problem (no solve).

    Parameters
    ----------
    path : str or Path
        The run file (TOML; the format is in the module docstring and ``docs/runfile.md``).
    output : str or Path, optional
        Output directory replacing ``[output] directory`` (relative to the working
        directory, unlike paths in the file, which are relative to the run file).
    overrides : dict, optional
        ``{"table.key": value}`` applied to the file's tables before validation, e.g.
        ``{"mesh.n": 4, "time.dt": 1e-2}``.
    quiet : bool
        No progress output during the solve.
    allow_large : bool
        Lift the limits of :mod:`skporo.limits` (as ``allow_large = true`` in the file).

    Returns
    -------
    Run

    Raises
    ------
    RunFileError
        Naming the file, the table and the key: malformed TOML, unknown keys (with a
        did-you-mean), values of the wrong type or out of range, expressions outside the
        whitelist, a missing mesh file, names that the mesh does not have, an unusable
        output directory; and, after the mesh is built, the checks of
        :meth:`Problem.check`.
    """
    from .model.problem import Problem

    source = str(path)
    text, d = read_toml(path, overrides)
    r = _Reader(source, Path(path).resolve().parent)
    r.keys(d, "top level", TOP_KEYS)
    title = r.string(d.get("title", Path(source).stem), "top level", "title")
    r.string(d.get("description", ""), "top level", "description")
    rigid = r.boolean(d.get("rigid_skeleton", False), "top level", "rigid_skeleton")
    allow = r.boolean(d.get("allow_large", False), "top level", "allow_large") or allow_large
    parse_parameters(r, d)
    mesh_spec = parse_mesh(r, d)
    materials = parse_materials(r, d)
    interfaces = parse_interfaces(r, d, materials)
    boundary = parse_boundary(r, d)
    body = parse_body_force(r, d, materials)
    initial = parse_initial(r, d, materials)
    time_kw = parse_time(r, d)
    out = parse_output(r, d, output)
    options = build_options(r, time_kw, out, quiet)
    label = "--output" if output is not None else "[output] directory"
    if output is None and "directory" not in d.get("output", {}):
        label = "output directory (default)"
    check_output_directory(out.directory, source, label)
    if rigid:
        check_rigid(r, boundary, initial)
    check_limits(r, mesh_spec, options, out, allow)
    # everything is read: the mesh, then the names against it
    mesh = build_mesh(r, mesh_spec)
    check_names(r, mesh, materials, interfaces, boundary, initial)
    check_outputs(r, mesh, interfaces, out)
    labels = {"dirichlet": [], "traction": []}
    dirichlet, tractions = build_conditions(r, mesh, boundary, labels)
    check_data(r, mesh, dirichlet, tractions, body, initial, options)
    problem = Problem(mesh, materials, interfaces, dirichlet=dirichlet, tractions=tractions,
                      body_force_solid=body.get("solid"), body_force_fluid=body.get("fluid"),
                      initial=_initial_function(initial, r.dim) if initial else None,
                      rigid_skeleton=rigid)
    check_conditions(r, problem, labels)
    try:
        problem.check()
    except ValueError as exc:
        msg = str(exc)
        if msg.startswith("subdomains ") and "no interface given" in msg:
            msg = msg.split("; add interfaces=")[0] + ("; add a table [interfaces.<tag>] "
                                                       "with minus, plus and mu_S")
            raise r.error("[interfaces]", None, msg) from None
        raise RunFileError(f"{source}: {msg}") from None
    return Run(Path(path), title, problem, options, out, text)


# -- running and writing ---------------------------------------------------------------------
def run_file(path, quiet=False, output=None, overrides=None, allow_large=False):
    """Validate a run file (:func:`load_run`), solve it and write its outputs.

    Returns the :class:`skporo.post.results.Result`; its ``output_directory`` attribute is
    the directory written (see :func:`write_outputs`). Nothing is written unless the solve
    succeeds."""
    from .solver import Solver

    run = load_run(path, output=output, overrides=overrides, quiet=quiet,
                   allow_large=allow_large)
    solver = Solver(run.problem)
    wall = _time.perf_counter()
    result = solver.run(run.options)
    wall = _time.perf_counter() - wall
    result.output_directory = write_outputs(run, result, wall_s=wall)
    return result


def _columns(name, values):
    """CSV column names and rows of a sampled field: ``(ncomp, n)`` or ``(n,)``."""
    values = np.asarray(values)
    if values.ndim == 1:
        return [name], values[None]
    return [f"{name}_{c}" for c in AXES[:values.shape[0]]], values


def sample_points(result, s: PointSample):
    """``{field: ndarray (ntimes, [dim,] n)}`` at every stored time."""
    return {f: np.array([result.evaluate(f, s.points, t) for t in result.times])
            for f in s.fields}


def sample_line(result, s: LineSample):
    """``(s, X (dim, m), {field: ndarray (ntimes, [dim,] m)})`` along the line at every stored
    time; interface crossings only when every field is unrestricted (the same positions
    for all of them)."""
    from .post.probe import QUANTITIES

    crossings = all(f in QUANTITIES and QUANTITIES[f].where == "volume" for f in s.fields)
    values, dist = {}, None
    for f in s.fields:
        rows = []
        for t in result.times:
            d, v = result.line(f, s.start, s.end, s.n, t=t, crossings=crossings)
            if dist is None:
                dist = d
            rows.append(v)
        values[f] = np.array(rows)
    e = (s.end - s.start) / np.linalg.norm(s.end - s.start)
    return dist, s.start[:, None] + e[:, None] * dist, values


def _csv_text(header, rows) -> bytes:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for row in rows:
        w.writerow([repr(float(v)) if isinstance(v, (float, np.floating)) else v
                    for v in row])
    return buf.getvalue().encode()


def quantity_of(name) -> str:
    """The quantity of :data:`skporo.post.probe.QUANTITIES` a field name refers to
    (``"p_A" -> "p"``, ``"v:B" -> "v_f"``, ``"u" -> "u_s"``)."""
    from .post.probe import QUANTITIES

    if ":" in name:
        return {"u": "u_s", "v": "v_f", "p": "p", "iota": "iota"}.get(name.split(":")[0], name)
    if name == "u":
        return "u_s"
    return next((q for q in sorted(QUANTITIES, key=len, reverse=True)
                 if name == q or name.startswith(q + "_")), name)


def _units(fields) -> dict:
    from .post.probe import QUANTITIES

    return {f: QUANTITIES[quantity_of(f)].unit for f in fields}


def write_samples(result, out: OutputSpec, d: Path) -> dict:
    """Point and line samples into directory ``d``: ``points_<name>.csv``,
    ``line_<name>.csv`` and ``samples.json``; returns the JSON's content."""
    from .io import atomic_write_bytes, write_json

    times = [float(t) for t in result.times]
    doc = {"format": "skporo-samples", "version": 1, "times": times, "points": {},
           "lines": {}, "units": {}}
    for s in out.points:
        vals = sample_points(result, s)
        units = _units(s.fields)
        doc["units"].update(units)
        coords = AXES[:s.points.shape[0]].upper()
        doc["points"][s.name] = {**dict(zip(coords, s.points, strict=True)),
                                 "fields": {f: v for f, v in vals.items()}}
        header = ["t [s]", "point"] + [f"{c} [m]" for c in coords]
        cols = [_columns(f, vals[f][0]) for f in s.fields]
        header += [f"{c} [{units[f]}]" for f, (names, _) in zip(s.fields, cols, strict=True)
                   for c in names]
        rows = []
        for i, t in enumerate(times):
            blocks = [_columns(f, vals[f][i])[1] for f in s.fields]
            for j in range(s.points.shape[1]):
                rows.append([t, j, *s.points[:, j]]
                            + [float(v) for b in blocks for v in b[:, j]])
        atomic_write_bytes(d / f"points_{s.name}.csv", _csv_text(header, rows))
    for s in out.lines:
        dist, P, vals = sample_line(result, s)
        units = _units(s.fields)
        doc["units"].update(units)
        coords = AXES[:P.shape[0]].upper()
        doc["lines"][s.name] = {"from": s.start, "to": s.end, "s": dist,
                                **dict(zip(coords, P, strict=True)), "fields": vals}
        cols = [_columns(f, vals[f][0]) for f in s.fields]
        header = ["t [s]", "s [m]"] + [f"{c} [m]" for c in coords] + [
            f"{c} [{units[f]}]" for f, (names, _) in zip(s.fields, cols, strict=True)
            for c in names]
        rows = []
        for i, t in enumerate(times):
            blocks = [_columns(f, vals[f][i])[1] for f in s.fields]
            for j in range(dist.size):
                rows.append([t, dist[j], *P[:, j]]
                            + [float(v) for b in blocks for v in b[:, j]])
        atomic_write_bytes(d / f"line_{s.name}.csv", _csv_text(header, rows))
    if out.points or out.lines:
        write_json(d / "samples.json", doc)
    return doc


def write_outputs(run: Run, result, directory=None, wall_s=None) -> Path:
    """Write the outputs of ``run`` (its ``[output]`` table) for ``result``.

    Everything goes to a temporary directory next to the target, which then replaces it:
    a failure leaves the previous output (or nothing) at the path. Files: ``series/``
    (:func:`skporo.post.series.write_series`, if ``series``), the samples
    (:func:`write_samples`), ``summary.json``, ``run.toml`` and ``skporo-manifest.json``
    (:func:`skporo.io.write_manifest`). An existing target is replaced only if it holds
    nothing but files skporo wrote, unchanged (:func:`check_output_directory`, again
    just before the replacement); :class:`RunFileError` otherwise.

    Returns
    -------
    Path
        The output directory.
    """
    from .io import (
        MANIFEST,
        atomic_write_bytes,
        make_temp_dir,
        replace_directory,
        write_json,
        write_manifest,
    )
    from .post.results import interface_jump_norms
    from .post.series import write_series

    target = Path(directory) if directory is not None else run.output.directory
    check_output_directory(target, str(run.path), "output directory")
    target = Path(os.path.realpath(target))
    tmp = make_temp_dir(target.parent, f".{target.name}.tmp-")
    try:
        files = ["run.toml", "summary.json", MANIFEST]
        atomic_write_bytes(tmp / "run.toml", run.text.encode())
        if run.output.series:
            write_series(result, tmp / "series", fields=run.output.series_fields)
            files.append("series/series.pvd")
        write_samples(result, run.output, tmp)
        files += [f"points_{s.name}.csv" for s in run.output.points]
        files += [f"line_{s.name}.csv" for s in run.output.lines]
        if run.output.points or run.output.lines:
            files.append("samples.json")
        stats = result.stats.to_dict() if result.stats is not None else {}
        write_json(tmp / "summary.json", {
            "format": FORMAT, "version": 1, "title": run.title,
            "run_file": str(Path(run.path).resolve()), "times": result.times,
            "wall_s": wall_s, "stats": stats, "files": files,
            "interfaces": {s: interface_jump_norms(result.solver, result.states[-1],
                                                   result.solid_velocities[-1], s)
                           for s in run.problem.interfaces},
        })
        write_manifest(tmp, "run")
        try:
            replace_directory(tmp, target, "output directory")
        except FileExistsError as exc:   # a foreign file appeared during the solve
            raise RunFileError(f"{run.path}: {exc}") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return target


# -- command line ---------------------------------------------------------------------------
def parse_set(items) -> dict:
    """``["time.dt=1e-3", ...]`` (the CLI's ``--set``) -> overrides; a value is read as a
    TOML value (``4``, ``1e-3``, ``true``, ``"text"``, ``[1, 2]``), else as a string."""
    out = {}
    for item in items or ():
        bad = next((c for c in str(item) if ord(c) < 32 or ord(c) == 127), None)
        if bad is not None:
            raise ValueError(f"--set {item!r}: control character U+{ord(bad):04X} in the "
                             "key or value (the rest of the line would be dropped); give "
                             "one TABLE.KEY=VALUE per --set")
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not re.fullmatch(r"[A-Za-z_][\w-]*(\.[\w-]+)+", key):
            raise ValueError(f"--set {item!r}: expected TABLE.KEY=VALUE (e.g. time.dt=1e-3)")
        try:
            out[key] = tomllib.loads(f"v = {value.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            out[key] = value.strip()
    return out


def add_run_command(subparsers):
    """Add ``skporo run FILE [--output DIR] [--set TABLE.KEY=VALUE] [--check] [--quiet]``
    to the CLI's subparsers; returns the sub-parser."""
    s = subparsers.add_parser(
        "run", help="solve your own problem described by a run file (TOML)",
        description="Validate a run file (docs/runfile.md), solve the problem and write "
        "its outputs: a ParaView series, point and line samples, a summary.")
    s.add_argument("file", metavar="FILE", help="the run file (TOML)")
    s.add_argument("--output", metavar="DIR", default=None,
                   help="output directory (default: [output] directory of the run file, "
                   "else <FILE stem>_out beside it); replaced only if empty or holding "
                   "nothing but files skporo wrote there, unchanged")
    s.add_argument("--set", metavar="TABLE.KEY=VALUE", action="append", default=[],
                   help="override a value of the run file, e.g. --set time.dt=1e-3 "
                   "(repeatable; the value is read as TOML)")
    s.add_argument("--check", action="store_true",
                   help="only validate the run file and build the mesh (no solve)")
    s.add_argument("--allow-large", action="store_true",
                   help="go beyond the size and time limits (estimated memory above this "
                   "machine's, more than 1e6 steps or 1e5 sample points; also "
                   "allow_large = true in the file)")
    s.add_argument("--quiet", action="store_true", help="no progress output")
    s.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                   help="show the traceback of a failure")
    s.set_defaults(func=cmd_run)
    return s


def cmd_run(args) -> int:
    """Handler of ``skporo run`` (errors propagate to the CLI's one-line reporting)."""
    overrides = parse_set(args.set)
    if args.check:
        run = load_run(args.file, output=args.output, overrides=overrides, quiet=True,
                       allow_large=args.allow_large)
        mesh, o = run.problem.mesh, run.options
        steps = (f"adaptive steps from {o.dt:g} s" if o.adaptive
                 else f"{int(round(o.t_end / o.dt))} steps of {o.dt:g} s")
        print(f"{args.file}: ok ({mesh.nelements} elements, subdomains "
              f"{_names(mesh.subdomains)}, {steps} to t = {o.t_end:g} s); output to "
              f"{run.output.directory}")
        return 0
    args.solving = True
    result = run_file(args.file, quiet=args.quiet, output=args.output, overrides=overrides,
                      allow_large=args.allow_large)
    d = result.output_directory
    print(f"t = {result.times[-1]:.6g} s: {len(result.times)} stored time(s); wrote {d}")
    if (d / "series" / "series.pvd").is_file():
        print(f"  ParaView: {d / 'series' / 'series.pvd'}")
    return 0
