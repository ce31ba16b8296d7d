"""Tests for the whitelist-based expression parser ``mms.expr``."""

from __future__ import annotations

import builtins
import os

import pytest
import sympy

from mms.expr import ALLOWED_FUNCTIONS, ExpressionError, parse_expression

X, Y, x, y, t, L, p_o, t_o = sympy.symbols("X Y x y t L p_o t_o")
SYMS = {"X": X, "Y": Y, "x": x, "y": y, "t": t, "L": L, "p_o": p_o, "t_o": t_o}
FIELD = "fields.p.A"


def parse(text):
    return parse_expression(text, SYMS, field=FIELD)


def test_manufactured_pressure():
    got = parse("p_o*(1-cos(pi*t/t_o))*cos(pi*(x+y)/L)")
    want = p_o * (1 - sympy.cos(sympy.pi * t / t_o)) * sympy.cos(sympy.pi * (x + y) / L)
    assert sympy.simplify(got - want) == 0
    assert got == want


@pytest.mark.parametrize(
    "text, want",
    [
        ("x**2", x**2),
        ("-x**2", -(x**2)),
        ("(-x)**3", -(x**3)),
        ("+x - -y", x + y),
        ("2**-1", sympy.Rational(1, 2)),
        ("1/3", sympy.Rational(1, 3)),
        ("1e-3*x", sympy.Float(1e-3) * x),
        ("2.5E+2", sympy.Float(250.0)),
        ("exp(-t)*sqrt(X**2+Y**2)", sympy.exp(-t) * sympy.sqrt(X**2 + Y**2)),
        ("abs(x) + Min(x, y) + Max(x, 1)", sympy.Abs(x) + sympy.Min(x, y) + sympy.Max(x, 1)),
        ("atan2(y, x) + log(E)", sympy.atan2(y, x) + 1),
        ("  x  ", x),
    ],
)
def test_valid_expressions(text, want):
    assert parse(text) == want


def test_types_of_numbers():
    assert isinstance(parse("3"), sympy.Integer)
    assert isinstance(parse("3.0"), sympy.Float)
    assert parse(1.5) == sympy.Float(1.5)  # TOML may hand over plain numbers
    assert set(ALLOWED_FUNCTIONS) >= {"sin", "cos", "exp", "log", "sqrt", "abs", "Min", "Max"}


def test_symbol_shadows_constant():
    E_mod = sympy.Symbol("E_mod")
    assert parse_expression("2*E", {"E": E_mod}) == 2 * E_mod
    assert parse_expression("E", {}) == sympy.E


@pytest.mark.parametrize(
    "text, token",
    [
        ("x.real", "attribute access '.real'"),
        ("x[0]", "subscript 'x[0]'"),
        ("(lambda: 1)()", "call of a computed function"),
        ("lambda: 1", "lambda"),
        ("[x for x in y]", "comprehension"),
        ("sum(x for x in y)", "'sum'"),
        ("sin(x=1)", "keyword argument 'x='"),
        ("sin(**d)", "keyword argument unpacking '**'"),
        ("'os'", "string literal 'os'"),
        ("x + 'a'", "string literal 'a'"),
        ("x < y", "comparison 'x < y'"),
        ("x and y", "boolean operator 'x and y'"),
        ("not x", "operator 'not'"),
        ("sin(*x)", "starred argument '*'"),
        ("f'{x}'", "f-string"),
        ("__import__", "'__import__'"),
        ("__import__('os')", "'__import__'"),
        ("_x", "'_x'"),
        ("z + 1", "unknown name 'z'"),
        ("x if y else t", "conditional expression"),
        ("x // y", "operator '//'"),
        ("x % y", "operator '%'"),
        ("x ^ 2", "operator '^' (use '**' for powers)"),
        ("True", "constant True"),
        ("1j", "constant 1j"),
        ("(x, y)", "tuple"),
        ("(y := 2)", "assignment expression"),
        ("foo(x)", "'foo'"),
        ("sin", "function 'sin' used as a variable"),
        ("x*cos + 1", "function 'cos' used as a variable"),
        ("x(1)", "'x'"),
        ("sin()", "without arguments"),
        ("atan2(x)", "atan2()"),
        ("2**(10**10)", "exponent"),
    ],
)
def test_forbidden_constructs(text, token):
    with pytest.raises(ExpressionError) as info:
        parse(text)
    msg = str(info.value)
    assert msg.startswith(FIELD + ":")
    assert token in msg


def test_column_reported():
    with pytest.raises(ExpressionError, match=r"'z' is not allowed at column 5"):
        parse("x + z")


def test_import_attack_not_executed(monkeypatch):
    calls = []
    real_import = builtins.__import__

    def spy_import(name, *args, **kwargs):
        calls.append(name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", spy_import)
    monkeypatch.setattr(os, "system", lambda *a: calls.append(("system", a)))
    for text in ["__import__('os').system('ls')", "().__class__.__bases__[0]"]:
        with pytest.raises(ExpressionError) as info:
            parse(text)
        assert FIELD in str(info.value)
    monkeypatch.undo()
    assert "os" not in calls and not any(isinstance(c, tuple) for c in calls)
    with pytest.raises(ExpressionError, match=r"attribute access '\.system' .* column 17"):
        parse("__import__('os').system('ls')")


def test_is_value_error():
    assert issubclass(ExpressionError, ValueError)


@pytest.mark.parametrize(
    "text, token",
    [
        ("x +", "syntax error"),
        ("", "syntax error"),
        ("sin(x", "syntax error"),
        ("x = 1", "syntax error"),
        ("x" * 10_001, "longer than"),
        ("(" * 300 + "x" + ")" * 300, "fields.p.A"),
        ("-" * 5000 + "x", "fields.p.A"),
        ("+".join(["x"] * 500), "nested deeper"),
        ("9" * 5000, "fields.p.A"),
        ("9" * 100, "more than 256 bits"),
        ("sqrt(" + "*".join(["10**18"] * 30) + ")", "more than 256 bits"),
        ("(x*2**200)**100", "more than 256 bits"),
        ("1/0", "not finite"),
        ("1e400", "not finite"),
    ],
)
def test_syntax_and_limits(text, token):
    with pytest.raises(ExpressionError) as info:
        parse(text)
    assert FIELD in str(info.value) and token in str(info.value)


def test_non_string_input():
    with pytest.raises(ExpressionError, match="expected a string"):
        parse(None)
