"""Safe parsing of user-written math expressions into sympy.

Manufactured-solution case files (TOML) contain expressions such as
``"p_o*(1-cos(pi*t/t_o))*cos(pi*(x+y)/L)"``.  These strings come from users,
so they are never handed to ``eval``, ``exec``, ``sympify`` or ``parse_expr``
(all of which can execute arbitrary Python).  Instead the text is parsed with
``ast.parse(text, mode="eval")`` and the syntax tree is walked against an
explicit whitelist; anything not listed below raises :class:`ExpressionError`.

Whitelist
---------
* int and float literals (``2``, ``0.5``, ``1e-3``) -> ``sympy.Integer`` /
  ``sympy.Float``;
* names from the caller-supplied ``symbols`` mapping, then the constants
  ``pi`` and ``E`` (a symbol named ``E``, e.g. Young's modulus, wins);
* binary ``+ - * / **`` and unary ``+ -`` (parentheses are implicit in the tree);
* calls with positional arguments of the functions in :data:`ALLOWED_FUNCTIONS`
  (function names are valid only as call targets).

Everything else -- attribute access, subscripts, lambdas, comprehensions,
keyword arguments, strings, comparisons, boolean operators, ``*args``,
f-strings, names starting with ``_``, unknown names -- is rejected with a
message naming the field, the offending token and its column.  Input length,
nesting depth, numeric exponents and the size of exact rationals are bounded
so that a hostile string cannot exhaust memory or time.

Parse budget: at most :data:`MAX_LENGTH` characters, :data:`MAX_NODES` syntax-tree
expression nodes and :data:`MAX_MINMAX_ARGS` arguments of ``Min``/``Max`` calls in one
expression, counted on the syntax tree before sympy sees it.  sympy compares the
arguments of ``Min``/``Max`` pairwise, symbolically (measured: 16 arguments 0.4 s,
100 arguments 2.6 s, 200 arguments 12 s, 800 arguments minutes; a sum of 100
two-argument ``Min`` 2.6 s); other expressions of 2 000 nodes parse in about 0.5 s.
"""

from __future__ import annotations

import ast
import math
import operator
from collections.abc import Callable, Mapping

import sympy

__all__ = ["ALLOWED_FUNCTIONS", "ExpressionError", "parse_expression"]

MAX_LENGTH = 10_000
MAX_DEPTH = 200
MAX_EXPONENT = 1000
MAX_BITS = 256  # exact rationals beyond this make sympy's root/factor code very slow
#: Most expression nodes of an expression's syntax tree (names, numbers, operations,
#: calls).
MAX_NODES = 2000
#: Most arguments of all ``Min`` and ``Max`` calls of an expression together.
MAX_MINMAX_ARGS = 32

ALLOWED_FUNCTIONS: dict[str, Callable[..., sympy.Expr]] = {
    "sin": sympy.sin, "cos": sympy.cos, "tan": sympy.tan,
    "exp": sympy.exp, "log": sympy.log, "sqrt": sympy.sqrt,
    "sinh": sympy.sinh, "cosh": sympy.cosh, "tanh": sympy.tanh,
    "asin": sympy.asin, "acos": sympy.acos, "atan": sympy.atan,
    "atan2": sympy.atan2, "abs": sympy.Abs, "Min": sympy.Min, "Max": sympy.Max,
}
CONSTANTS: dict[str, sympy.Expr] = {"pi": sympy.pi, "E": sympy.E}

_BINOPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
           ast.Div: operator.truediv, ast.Pow: operator.pow}
_BAD_OPS = {ast.FloorDiv: "//", ast.Mod: "%", ast.MatMult: "@", ast.LShift: "<<",
            ast.RShift: ">>", ast.BitOr: "|", ast.BitAnd: "&", ast.BitXor: "^",
            ast.Invert: "~", ast.Not: "not"}
_KINDS = {ast.Subscript: "subscript", ast.Lambda: "lambda", ast.ListComp: "comprehension",
          ast.SetComp: "comprehension", ast.DictComp: "comprehension",
          ast.GeneratorExp: "comprehension", ast.Compare: "comparison",
          ast.BoolOp: "boolean operator", ast.Starred: "starred expression",
          ast.JoinedStr: "f-string", ast.IfExp: "conditional expression",
          ast.NamedExpr: "assignment expression", ast.Tuple: "tuple", ast.List: "list",
          ast.Dict: "dict", ast.Set: "set"}


class ExpressionError(ValueError):
    """A user expression is malformed or uses a construct outside the whitelist."""


def parse_expression(text: str, symbols: Mapping[str, sympy.Expr],
                     field: str = "expression") -> sympy.Expr:
    """Parse ``text`` into a sympy expression using a strict whitelist.

    Parameters
    ----------
    text : str
        Expression in Python syntax, e.g. ``"A*sin(pi*x/L)**2"``.  A plain
        int or float (as TOML may deliver) is accepted as well.
    symbols : Mapping[str, sympy.Expr]
        Names the expression may use (coordinates, time, parameters).
    field : str, optional
        Name of the input field, used in error messages (e.g. ``"fields.p.A"``).

    Returns
    -------
    sympy.Expr
        The parsed expression.

    Raises
    ------
    ExpressionError
        On syntax errors, forbidden constructs, unknown names, excessive
        length or nesting, or a non-finite number or result (``1e999``, ``1/0``,
        ``log(0)``, ``1e200*1e200``).
    """
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        if isinstance(text, float) and not math.isfinite(text):
            raise ExpressionError(f"{field}: {text!r} is not a finite number")
        text = repr(text)
    if not isinstance(text, str):
        raise ExpressionError(f"{field}: expected a string, got {type(text).__name__}")
    if len(text) > MAX_LENGTH:
        raise ExpressionError(f"{field}: expression longer than {MAX_LENGTH} characters")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        where = f" (column {exc.offset})" if exc.offset else ""
        raise ExpressionError(f"{field}: syntax error: {exc.msg}{where}") from None
    except (RecursionError, MemoryError, ValueError):
        raise ExpressionError(f"{field}: expression too deeply nested or too large") from None
    _check_budget(tree, field)
    result = _Walker(text.strip(), symbols, field).visit(tree.body, 0)
    if not is_finite_expression(result):
        raise ExpressionError(f"{field}: expression is not finite ({_short(result)})")
    if result.has(sympy.I):
        raise ExpressionError(f"{field}: expression is not real ({_short(result)})")
    return result


def _check_budget(tree: ast.AST, field: str) -> None:
    """:class:`ExpressionError` if ``tree`` has more than :data:`MAX_NODES` nodes or its
    ``Min``/``Max`` calls more than :data:`MAX_MINMAX_ARGS` arguments together."""
    nodes = minmax = 0
    for node in ast.walk(tree):
        nodes += isinstance(node, ast.expr)
        if nodes > MAX_NODES:
            raise ExpressionError(f"{field}: expression of more than {MAX_NODES} terms "
                                  "(names, numbers, operators and calls); split it into "
                                  "parameters")
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                and node.func.id in ("Min", "Max")):
            minmax += len(node.args)
            if minmax > MAX_MINMAX_ARGS:
                raise ExpressionError(f"{field}: Min/Max with more than {MAX_MINMAX_ARGS} "
                                      "arguments in one expression (sympy compares them "
                                      "pairwise: hundreds take minutes)")


def _short(expr) -> str:
    shown = str(expr)
    return shown if len(shown) <= 80 else shown[:77] + "..."


def is_finite_expression(expr: sympy.Expr) -> bool:
    """No infinity or NaN in ``expr``, and every number in it is a finite double
    (sympy's floats have an unbounded exponent: ``1e200*1e200`` is ``1e400`` to sympy,
    ``inf`` to numpy)."""
    if expr.has(sympy.zoo, sympy.nan, sympy.oo, -sympy.oo):
        return False
    for number in expr.atoms(sympy.Number):
        try:
            if not math.isfinite(float(number)):
                return False
        except OverflowError:       # an exact rational beyond the double range
            return False
    return True


class _Walker:
    def __init__(self, text: str, symbols: Mapping[str, sympy.Expr], field: str):
        self.text, self.symbols, self.field = text, symbols, field

    def fail(self, node: ast.AST, what: str, verdict: str = "is not allowed") -> ExpressionError:
        col = getattr(node, "col_offset", None)
        if isinstance(node, ast.Attribute):  # point at the dot, not the object
            col = getattr(node.value, "end_col_offset", col)
        where = f" at column {col + 1}" if col is not None else ""
        return ExpressionError(f"{self.field}: {what} {verdict}{where}")

    def check(self, expr: sympy.Expr, node: ast.AST) -> sympy.Expr:
        for r in expr.atoms(sympy.Rational):
            if max(abs(r.p).bit_length(), r.q.bit_length()) > MAX_BITS:
                raise self.fail(node, f"exact number with more than {MAX_BITS} bits")
        return expr

    def visit(self, node: ast.AST, depth: int) -> sympy.Expr:
        if depth > MAX_DEPTH:
            raise ExpressionError(f"{self.field}: expression nested deeper than {MAX_DEPTH}")
        if isinstance(node, ast.Constant):
            if type(node.value) is int:
                return self.check(sympy.Integer(node.value), node)
            if type(node.value) is float:
                if not math.isfinite(node.value):
                    segment = ast.get_source_segment(self.text, node) or repr(node.value)
                    raise self.fail(node, f"number {segment[:40]}", "is not finite "
                                    "(beyond the double range)")
                return sympy.Float(node.value)
            kind = "string literal" if isinstance(node.value, (str, bytes)) else "constant"
            raise self.fail(node, f"{kind} {node.value!r}")
        if isinstance(node, ast.Name):
            return self.name(node)
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
            left = self.visit(node.left, depth + 1)
            right = self.visit(node.right, depth + 1)
            if isinstance(node.op, ast.Pow) and right.is_Number and abs(right) > MAX_EXPONENT:
                raise self.fail(node, f"exponent {right} (limit {MAX_EXPONENT})")
            return self.check(_BINOPS[type(node.op)](left, right), node)
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.UAdd, ast.USub)):
            operand = self.visit(node.operand, depth + 1)
            return -operand if isinstance(node.op, ast.USub) else operand
        if isinstance(node, ast.Call):
            return self.call(node, depth)
        if isinstance(node, ast.Attribute):
            raise self.fail(node, f"attribute access '.{node.attr}'")
        op = getattr(node, "op", None)
        if type(op) in _BAD_OPS:
            hint = " (use '**' for powers)" if isinstance(op, ast.BitXor) else ""
            raise self.fail(node, f"operator '{_BAD_OPS[type(op)]}'{hint}")
        segment = ast.get_source_segment(self.text, node) or ""
        segment = segment if len(segment) <= 40 else segment[:37] + "..."
        raise self.fail(node, f"{_KINDS.get(type(node), type(node).__name__)} {segment!r}")

    def name(self, node: ast.Name) -> sympy.Expr:
        ident = node.id
        if ident.startswith("_"):
            raise self.fail(node, f"name {ident!r}")
        if ident in self.symbols:
            return self.symbols[ident]
        if ident in CONSTANTS:
            return CONSTANTS[ident]
        if ident in ALLOWED_FUNCTIONS:
            raise self.fail(node, f"function {ident!r} used as a variable")
        raise self.fail(node, f"unknown name {ident!r}")

    def call(self, node: ast.Call, depth: int) -> sympy.Expr:
        func = node.func
        if not isinstance(func, ast.Name):
            if isinstance(func, ast.Attribute):
                raise self.fail(func, f"attribute access '.{func.attr}'")
            raise self.fail(func, "call of a computed function")
        if func.id.startswith("_") or func.id not in ALLOWED_FUNCTIONS:
            raise self.fail(func, f"call of unknown function {func.id!r}")
        if node.keywords:
            kw = node.keywords[0]
            raise self.fail(kw, f"keyword argument '{kw.arg}='" if kw.arg
                            else "keyword argument unpacking '**'")
        for arg in node.args:
            if isinstance(arg, ast.Starred):
                raise self.fail(arg, "starred argument '*'")
        if not node.args:
            raise self.fail(node, f"call of {func.id!r} without arguments")
        args = [self.visit(a, depth + 1) for a in node.args]
        try:
            return self.check(ALLOWED_FUNCTIONS[func.id](*args), node)
        except (TypeError, ValueError) as exc:
            raise self.fail(node, f"call {func.id}() with {len(args)} argument(s)",
                            f"failed ({exc})") from None
