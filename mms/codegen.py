"""Printing derived sources and exact fields as a numpy module.

The printer is separate from the derivation: :func:`generate_module` takes a
:class:`mms.derive.Derivation` and returns the text of a Python module with one function
per ``(key, where)``. Each function evaluates, in dependency order, the primitive jets it
needs (as functions of ``X, Y, t``, or of the current coordinates ``x = X + u_X``,
``y = Y + u_Y`` and ``t``), the intermediates (``J``, ``Finv01``, ``Te_A_00__100``, ...)
and the expression, with common subexpressions eliminated over all of them
(``sympy.cse``). The work is done in chunks of :data:`CHUNK` points so that the
temporaries stay in cache. Functions broadcast over their array arguments and return
arrays of shape ``(n,)``, ``(2, n)`` or ``(2, 2, n)`` (``n`` standing for the broadcast
shape of ``X, Y, t``). A 3D case (:attr:`mms.derive.CaseSpec.dim` = 3) gives functions
of ``X, Y, Z, t`` (current coordinates ``x, y, z``) returning ``(n,)``, ``(3, n)`` or
``(3, 3, n)``; the 2D text is unchanged.

User text reaches the module only as names checked against :data:`mms.case.NAME_RULES`
(checked again here): as ``repr()`` string literals, and inside identifiers and
docstrings (``mass__A``), where the rules leave nothing but letters, digits, '_' and
'-'. Everything else is printed from sympy expressions. Before printing,
:func:`check_expressions` refuses an expression the module could not evaluate (a
non-finite number such as ``zoo`` or ``nan``, a function the module does not import),
naming the case field; after printing, :func:`audit_module` checks that every name the
module uses is one it defines or imports from numpy.
"""

from __future__ import annotations

import dis
import heapq
import math
import types

import sympy as sp
from sympy.core.function import Application
from sympy.printing.numpy import NumPyPrinter

from .case import CaseError, check_name
from .derive import INTERFACE_SOURCES, VOLUME_SOURCES, Derivation, current_coords, reference_coords
from .expr import is_finite_expression

GENERATOR_VERSION = "2"

#: Points per chunk in the generated functions (temporaries of 2^13 doubles = 64 kB).
CHUNK = 1 << 13

_cbrt = sp.Function("cbrt")


class _Printer(NumPyPrinter):
    def __init__(self):
        super().__init__({"fully_qualified_modules": False, "inline": True})

    def _print_Float(self, expr):
        value = float(expr)
        if not math.isfinite(value):        # check_expressions refuses these first
            raise CaseError(f"number {expr} is not finite in double precision")
        return repr(value)

    def _print_Exp1(self, expr):
        return repr(math.e)                 # numpy's `e` is not imported

    def _print_Pow(self, expr, rational=False):
        b, e = expr.as_base_exp()
        base = self.parenthesize(b, sp.printing.precedence.PRECEDENCE["Mul"], strict=True)
        if e.is_Integer and 2 <= abs(int(e)) <= 4:
            prod = "*".join([base] * abs(int(e)))
            return f"({prod})" if e > 0 else f"(1/({prod}))"
        if e == -1:
            return f"(1/{base})"
        return super()._print_Pow(expr, rational=rational)

    def _print_Add(self, expr, order=None):
        # A positive term first: "c - a*b" costs one numpy operation less than
        # "-a*b + c" (a unary minus on an array is an operation).
        terms = self._as_ordered_terms(expr, order=order)
        coeffs = {abs(t.as_coeff_Mul()[0]) for t in terms}
        if len(terms) > 1 and len(coeffs) == 1:
            (c,) = coeffs
            if c.is_Rational and c != 1:      # (1/2)*a + (1/2)*b -> (1/2)*(a + b)
                inner = self._print_Add(sp.Add(*[t / c for t in terms], evaluate=False))
                return f"{self._print(c)}*({inner})"
        prec = sp.printing.precedence.precedence(expr)
        parts = []
        for term in terms:
            t = self._print(term)
            sign = "+"
            if t.startswith("-") and not term.is_Add:
                sign, t = "-", t[1:]
            if sp.printing.precedence.precedence(term) < prec or term.is_Add:
                t = f"({t})"
            parts.append((sign, t))
        first = next((i for i, (sg, _) in enumerate(parts) if sg == "+"), 0)
        parts.insert(0, parts.pop(first))
        sign, t = parts[0]
        out = ("-" if sign == "-" else "") + t
        for sg, t in parts[1:]:
            out += f" {sg} {t}"
        return out

    def _print_Function(self, expr):
        if expr.func == _cbrt:
            return f"cbrt({self._print(expr.args[0])})"
        return super()._print_Function(expr)


_PRINTER = _Printer()


def _cube_roots(e):
    """Write ``b**(p/3)`` as ``cbrt(b)**p`` (integer powers print as products)."""
    def repl(p):
        b, ex = p.as_base_exp()
        q, r = divmod(int(ex.p), 3)    # p/3 = q + r/3, r in {1, 2}
        return b ** q * _cbrt(b) ** r
    return e.replace(lambda a: a.is_Pow and a.exp.is_Rational and a.exp.q == 3, repl)


def _integer_exponents(e):
    """``b**2.0`` -> ``b**2`` (float exponents that are integers)."""
    return e.replace(lambda a: a.is_Pow and a.exp.is_Float and a.exp == int(a.exp),
                     lambda a: a.base ** sp.Integer(int(a.exp)))


#: sympy functions the printer writes as names the module imports (or the builtin abs)
PRINTABLE_FUNCTIONS = frozenset((sp.sin, sp.cos, sp.tan, sp.exp, sp.log, sp.sinh, sp.cosh,
                                 sp.tanh, sp.asin, sp.acos, sp.atan, sp.atan2, sp.Abs, _cbrt))
_NONFINITE = (type(sp.zoo), type(sp.nan), type(sp.oo), type(-sp.oo))
_UNEVALUATED = (sp.Derivative, sp.Subs, sp.Integral)
_HINTS = {sp.Min: " (Min and Max are for constants only)",
          sp.Max: " (Min and Max are for constants only)",
          sp.sign: " (the derivative of abs: use smooth functions in fields)",
          sp.Heaviside: " (a derivative of Min or Max: use smooth functions in fields)",
          sp.DiracDelta: " (a derivative of abs, Min or Max: use smooth functions in fields)"}


def _problem(e) -> str | None:
    """Why expression ``e`` cannot be printed as numpy code, or None (one traversal)."""
    found = sp.sympify(e).atoms(sp.Number, Application, type(sp.zoo), type(sp.I),
                               *_UNEVALUATED)
    for a in sorted(found, key=sp.default_sort_key):
        if isinstance(a, _NONFINITE):
            return f"is not finite ({a})"
        if a.is_Number and not is_finite_expression(a):
            return f"is not finite (the number {a} is beyond the double range)"
        if a is sp.I:
            return "is not real"
        if isinstance(a, _UNEVALUATED):
            return f"has a term sympy could not evaluate ({type(a).__name__})"
        if isinstance(a, Application) and a.func not in PRINTABLE_FUNCTIONS:
            hint = _HINTS.get(a.func, "")
            return f"needs {a.func}(), which the generated code cannot evaluate{hint}"
    return None


def _field_labels(spec) -> dict[str, str]:
    """Primitive fields of the derivation (see :mod:`mms.derive`) -> case-file field."""
    labels = {f"u{V}": f"fields.u_{V}" for V in reference_coords(spec.dim)}
    for s in spec.subdomains:
        labels[f"p_{s}"] = f"fields.{s}.p"
        labels.update({f"v{c}_{s}": f"fields.{s}.v_f_{c}" for c in current_coords(spec.dim)})
    for i in spec.interfaces:
        labels[f"iota_{i.name}"] = f"interfaces.{i.name}.iota"
    return labels


def check_expressions(der: Derivation) -> None:
    """Refuse, with a :class:`mms.CaseError` naming the field, any jet, intermediate or
    output of ``der`` that the module could not evaluate: ``zoo``, ``nan``, ``oo`` or an
    overflowing number (``0**x`` differentiates to ``nan``), a complex number, or a
    function the module does not import (``sign``, ``DiracDelta``, ``Min`` ...)."""
    jets = der.jets
    outputs = [(key, where, i, e) for key, where in list(der.volume) + list(der.interface)
               for i, e in enumerate(_flat(der.expressions(key, where)))]
    comps = [e for *_, e in outputs]
    labels = _field_labels(der.spec)
    for s in jets.used(comps):
        why = _problem(jets.code_value(s))
        if why:
            name, order = jets.jet_info(s)
            vars_ = ", ".join(map(str, (jets.current_coords if jets.is_current(s)
                                        else jets.coords) + ("t",)))
            what = ("its value" if not any(order) else
                    f"its derivative of order {order} in ({vars_})")
            raise CaseError(f"{labels.get(name, name)}: {what} {why}")
    for s in jets.intermediates(comps):
        why = _problem(jets.definition(s))
        if why:
            raise CaseError(f"the derived quantity {s.name} {why} (check the materials, "
                            "level sets and fields it is built from)")
    for key, where, i, e in outputs:
        why = _problem(e)
        if why:
            raise CaseError(f"{key} on {where!r}, component {i}, {why}")


#: builtins the generated module may use (its header's `_evaluate`, and abs)
_BUILTINS = frozenset({"abs", "float", "int", "min", "range", "slice"})
#: attributes the header's `_evaluate` uses; the printed kernels use none
_HEADER_ATTRIBUTES = frozenset({"asarray", "broadcast_shapes", "shape", "prod", "float64",
                                "ndim", "broadcast_to", "reshape", "empty"})


def audit_module(text: str) -> None:
    """Check the compiled module ``text``: it imports from numpy only, and every name a
    function uses is one the module defines, imports or one of a few builtins; so no
    ``NameError`` at import or evaluation, and no code but the header's and the printer's
    (:class:`mms.CaseError` otherwise)."""
    code = compile(text, "<mms generated>", "exec")
    stored = set()
    for ins in dis.get_instructions(code):
        if ins.opname == "IMPORT_NAME" and ins.argval != "numpy":
            raise CaseError(f"generated module: unexpected import of {ins.argval!r}")
        if ins.opname == "STORE_NAME":
            stored.add(ins.argval)
        elif ins.opname in ("LOAD_NAME", "LOAD_GLOBAL") and ins.argval not in stored | _BUILTINS:
            raise CaseError(f"generated module: the name {ins.argval!r} is used at module "
                            "level before it is defined")

    def check(co, allowed):
        bad = set(co.co_names) - allowed
        if bad:
            raise CaseError(f"generated module: {co.co_name} uses the undefined name(s) "
                            f"{', '.join(sorted(bad))}")
        for c in co.co_consts:
            if isinstance(c, types.CodeType):
                check(c, allowed)

    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            extra = _HEADER_ATTRIBUTES if c.co_name == "_evaluate" else frozenset()
            check(c, stored | _BUILTINS | extra)


def _shape(obj):
    if isinstance(obj, sp.MatrixBase):
        return (obj.rows,) if obj.cols == 1 else (obj.rows, obj.cols)
    return ()


def _flat(obj):
    return list(obj) if isinstance(obj, sp.MatrixBase) else [sp.sympify(obj)]


def function_name(key: str, where: str) -> str:
    return f"{key}__{where}"


def _toposort(nodes):
    """Order ``[(lhs, rhs), ...]`` so that every lhs comes before its uses; among the
    ready ones, the one listed first goes first (deterministic)."""
    index = {lhs: i for i, (lhs, _) in enumerate(nodes)}
    deps = [{index[s] for s in rhs.free_symbols if s in index} for _, rhs in nodes]
    users = [[] for _ in nodes]
    for i, ds in enumerate(deps):
        for j in ds:
            users[j].append(i)
    count = [len(ds) for ds in deps]
    ready = [i for i, c in enumerate(count) if c == 0]
    heapq.heapify(ready)
    out = []
    while ready:
        i = heapq.heappop(ready)
        out.append(nodes[i])
        for u in users[i]:
            count[u] -= 1
            if count[u] == 0:
                heapq.heappush(ready, u)
    if len(out) != len(nodes):
        raise RuntimeError("cyclic definitions in generated code")
    return out


def _assignments(der: Derivation, comps):
    """Jets and intermediates needed by ``comps``, as ``(symbol, expression)`` pairs."""
    jets = der.jets
    inters = jets.intermediates(comps)
    prims = jets.used(comps)
    current = any(jets.is_current(s) for s in prims)
    if current:
        prims = sorted(set(prims) | set(jets.motion), key=lambda s: s.name)
    nodes = [(s, jets.code_value(s)) for s in prims]
    if current:     # x_i = X_i + u_i
        nodes += [(c, V + u_i) for c, V, u_i in zip(jets.current_coords, jets.coords,
                                                   jets.motion, strict=True)]
    nodes += [(s, jets.definition(s)) for s in inters]
    return nodes


def _arguments(der: Derivation) -> str:
    """``"X, Y, t"`` (2D) or ``"X, Y, Z, t"`` (3D): the arguments of the functions."""
    return ", ".join(str(v) for v in der.jets.VARS)


def _kernel(der: Derivation, name: str, comps, rows) -> list[str]:
    """Lines of ``_name(X, Y[, Z], t, out)`` writing ``comps[i]`` into ``out[rows[i]]``."""
    nodes = _assignments(der, comps)
    exprs = [_integer_exponents(_cube_roots(sp.sympify(e)))
             for e in [e for _, e in nodes] + list(comps)]
    sub, red = sp.cse(exprs, symbols=sp.numbered_symbols("r"), optimizations=None,
                      order="none")
    lhs = [s for s, _ in nodes]
    nodes = _toposort(list(sub) + list(zip(lhs, red[:len(lhs)])))
    outs = red[len(lhs):]
    # free every temporary after its last use: the working set of a chunk stays small
    stmts = [(s, e) for s, e in nodes] + [(row, e) for row, e in zip(rows, outs)]
    names = {s for s, _ in nodes}
    last = {}
    for i, (_, e) in enumerate(stmts):
        for r in e.free_symbols & names:
            last[r] = i
    dead = [[] for _ in stmts]
    for r, i in last.items():
        dead[i].append(r)
    lines = [f"def _{name}({_arguments(der)}, out):"]
    for i, (s, e) in enumerate(stmts):
        target = f"out[{s}]" if isinstance(s, str) else _PRINTER.doprint(s)
        lines.append(f"    {target} = {_PRINTER.doprint(e)}")
        if dead[i] and i < len(stmts) - 1:
            lines.append(f"    del {', '.join(sorted(r.name for r in dead[i]))}")
    return lines


def _rows(shape):
    """Indices of ``out`` for the flattened components of an object of ``shape``."""
    if shape == ():
        return ["..."]
    if len(shape) == 1:
        return [str(i) for i in range(shape[0])]
    return [f"{i}, {j}" for i in range(shape[0]) for j in range(shape[1])]


def _function(der: Derivation, key: str, where: str) -> str:
    # `where` (a subdomain or interface name) goes into identifiers and the docstring
    check_name(where, "subdomain or interface", "subdomain")
    obj = der.expressions(key, where)
    shape = _shape(obj)
    name = function_name(key, where)
    args = _arguments(der)
    lines = [f"def {name}({args}):",
             f'    """{key} on {where}; shape {shape + ("n",)}."""',
             f"    return _evaluate(_{name}, {shape!r}, {args})", "", ""]
    return "\n".join(lines + _kernel(der, name, _flat(obj), _rows(shape)))


def _group(der: Derivation, where: str, keys) -> tuple[str, tuple]:
    """All sources ``keys`` on ``where`` in one kernel (shared subexpressions), stacked
    as rows of one array; returns the code and the layout ``((key, shape, row), ...)``."""
    check_name(where, "subdomain or interface", "subdomain")
    comps, rows, layout, row = [], [], [], 0
    for key in keys:
        obj = der.expressions(key, where)
        shape = _shape(obj)
        flat = _flat(obj)
        comps += flat
        rows += [str(row + i) for i in range(len(flat))]
        layout.append((key, shape, row))
        row += len(flat)
    name = f"sources__{where}"
    args = _arguments(der)
    lines = [f"def {name}({args}):",
             f'    """All sources on {where}, stacked: {layout!r} as (key, shape, first row)."""',
             f"    return _evaluate(_{name}, ({row},), {args})", "", ""]
    return "\n".join(lines + _kernel(der, name, comps, rows)), tuple(layout)


HEADER = '''"""Generated by `mms generate {name}` — do not edit.

Manufactured-solution case {name!r}: sources (left-hand sides of the strong equations,
body forces omitted, per unit current volume or area) and exact fields, as functions of
the reference coordinates {coords} [m] and time t [s]. Regenerate with
`mms generate {name}`; CI runs `mms generate --check`.
"""

import numpy as np
from numpy import pi, sin, cos, tan, exp, log, sqrt, cbrt
from numpy import sinh, cosh, tanh, arcsin, arccos, arctan, arctan2

CASE = {name!r}
HASH = {hash!r}
GENERATOR_VERSION = {version!r}
SUBDOMAINS = {subdomains!r}
INTERFACES = {interfaces!r}
#: points per chunk: the temporaries of a chunk stay in cache
CHUNK = {chunk}


def _evaluate(kernel, shape, {args}):
    # A scalar argument (typically t) stays a scalar, so that subexpressions in it alone
    # are computed once; array arguments are broadcast and cut into chunks.
    args = [np.asarray(a, dtype=float) for a in ({args})]
    points = np.broadcast_shapes(*(a.shape for a in args))
    n = int(np.prod(points))
    args = [np.float64(a) if a.ndim == 0 else np.broadcast_to(a, points).reshape(-1) for a in args]
    out = np.empty(shape + (n,))
    for i in range(0, n, CHUNK):
        s = slice(i, min(i + CHUNK, n))
        kernel(*[a if a.ndim == 0 else a[s] for a in args], out[..., s])
    return out.reshape(shape + points)

'''


def generate_module(der: Derivation, case_hash: str) -> str:
    """Text of the numpy module for all sources and exact fields of ``der``.

    Raises :class:`mms.CaseError` (naming the field) if a name is not valid or an
    expression could not be evaluated by the module."""
    spec = der.spec
    check_name(spec.name, "name")                  # in the docstring, and as repr()
    for s in spec.subdomains:
        check_name(s, "geometry.subdomains", "subdomain")
    for i in spec.interfaces:
        check_name(i.name, "interfaces", "interface", key=True)
    if not all(isinstance(h, str) and h.isalnum() for h in (case_hash, GENERATOR_VERSION)):
        raise ValueError("hash and version must be alphanumeric")
    check_expressions(der)
    parts = [HEADER.format(name=spec.name, hash=case_hash, version=GENERATOR_VERSION,
                           subdomains=list(spec.subdomains), chunk=CHUNK,
                           args=_arguments(der),
                           coords=", ".join(map(str, der.jets.coords)),
                           interfaces={i.name: (i.minus, i.plus) for i in spec.interfaces})]
    table = []
    for key, where in list(der.volume) + list(der.interface):
        parts.append(_function(der, key, where) + "\n\n")
        table.append(f"    ({key!r}, {where!r}): {function_name(key, where)},")
    groups = []
    for where in spec.subdomains:
        code, layout = _group(der, where, VOLUME_SOURCES)
        parts.append(code + "\n\n")
        groups.append(f"    {where!r}: (sources__{where}, {layout!r}),")
    for itf in spec.interfaces:
        code, layout = _group(der, itf.name, INTERFACE_SOURCES)
        parts.append(code + "\n\n")
        groups.append(f"    {itf.name!r}: (sources__{itf.name}, {layout!r}),")
    parts.append("FUNCTIONS = {\n" + "\n".join(table) + "\n}\n")
    parts.append("#: where -> (function, layout): all sources of a subdomain or interface in one "
                 "pass\nGROUPS = {\n" + "\n".join(groups) + "\n}\n")
    text = "\n".join(parts)
    audit_module(text)
    return text
