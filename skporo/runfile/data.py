"""Problem data from expressions: the names an expression may use, their compilation
(:func:`compile_expressions`), :class:`DataField` (a Dirichlet value, traction, body force
or initial field), and the ``[body_force]`` and ``[initial]`` tables that make them.

sympy and mms (which imports sympy) are imported where they are used, not with this
module: the CLI imports the package to add its subcommand and starts in a fraction of a
second."""

from __future__ import annotations

import functools

import numpy as np

from .keys import table

#: A rate of ``kind = "impermeable"`` is evaluated at ``t (1 - LEFT)``: the derivative
#: from the left at a kink of the prescribed history (robust to a few ulp in ``n dt``).
LEFT = 1e-12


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
    vectors = {k.name for k in table("[initial]").keys if k.kind == "vector"}

    def initial(key, *args):
        coords, where = args[:-1], args[-1]
        fun = fields.get((key, where), fields.get((key, None)))
        if fun is None:
            shape = np.shape(coords[0])
            return np.zeros((dim,) + shape if key in vectors else shape)
        return fun(*coords, 0.0, where)

    return initial


# -- the tables of data ---------------------------------------------------------------------
def parse_body_force(r, d, materials) -> dict:
    """``[body_force]``: ``solid``, ``fluid`` [N/m^3] as :class:`DataField` (material
    parameters of the subdomain allowed)."""
    t, spec = "[body_force]", table("[body_force]")
    bf = r.table(d, t, "body_force")
    r.keys(bf, t, spec)
    names = symbols("coords", "time", "materials", dim=r.dim)
    return {k: DataField(r.expressions(v, t, k, names), (r.dim,), materials, dim=r.dim,
                         label=f"{t} {k}") for k, v in bf.items()}


def parse_initial(r, d, materials) -> dict:
    """``[initial]`` and its subtables: ``{(field, where or None): DataField}`` (``where``
    checked against the mesh later). The fields of a subdomain (``v_f``, ``p``) may use
    its material parameters."""
    t, spec = "[initial]", table("[initial]")
    sub_spec = table("[initial.<subdomain>], [initial.<interface>]")
    of_subdomain = {k.name for k in sub_spec.keys if k.where == "subdomain"}
    ini = r.table(d, t, "initial")
    out = {}

    def one(key, value, label, where):
        vector = spec[key].kind == "vector"
        names = symbols("coords", *(("materials",) if key in of_subdomain else ()),
                        dim=r.dim)
        exprs = (r.expressions(value, label, key, names) if vector
                 else [r.expression(value, label, key, names)])
        out[(key, where)] = DataField(exprs, (r.dim,) if vector else (), materials, dim=r.dim,
                                      label=f"{label} {key}")

    for k, v in ini.items():
        if isinstance(v, dict):
            sub = f"[initial.{k}]"
            r.keys(v, sub, sub_spec)
            for kk, vv in v.items():
                one(kk, vv, sub, k)
        elif k in spec:
            one(k, v, t, None)
        else:
            raise r.unknown(t, k, spec)
    return out
