"""Reading the values of a run file: :class:`_Reader` checks keys against the key table
(:mod:`skporo.runfile.keys`) and reads numbers, names, points and expressions, every
refusal a :class:`RunFileError` naming the file, the table and the key."""

from __future__ import annotations

import difflib
import math
import numbers
import re
from pathlib import Path

import numpy as np

from .keys import Key, Range, Table

#: Component names of vectors (the first ``dim`` of them).
AXES = "xyz"


class RunFileError(ValueError):
    """A run file that cannot be used; the message names the file, the table and the key."""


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


def _range_text(lo, lo_open, hi, hi_open) -> str:
    return Range(lo, lo_open, hi, hi_open).number_text()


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

    def unknown(self, label: str, key, spec: Table) -> RunFileError:
        """The refusal of ``key``, not a key of ``spec``: a did-you-mean and the table's
        keys."""
        return self.error(label, key, f"unknown key{_suggest(key, spec.names)}; keys of "
                          f"{label}: {_names(spec.names)}{spec.more}")

    def keys(self, d, label: str, spec: Table):
        """Reject keys of ``d`` not in the table ``spec`` (:meth:`unknown`) and missing
        required ones (in the table's order, each with its ``missing`` text)."""
        for k in d:
            if k not in spec:
                raise self.unknown(label, k, spec)
        for k in spec.required:
            if k not in d:
                raise self.error(label, k, spec[k].missing)

    def read(self, d, label: str, key: Key, name: str | None = None):
        """The value of ``key`` in the table ``d`` as the key table says (its kind,
        range and choices), or ``key.default`` if absent; ``name`` replaces the key's
        name in messages."""
        if key.name not in d:
            return key.default
        return self.value(d[key.name], label, key, name)

    def value(self, value, label: str, key: Key, name: str | None = None):
        """``value`` read as ``key``'s kind: ``string``, ``bool``, ``number``,
        ``integer``, ``names``, ``name list``."""
        name = key.name if name is None else name
        kind, rng = key.kind, key.range or Range()
        if kind == "number":
            return self.number(value, label, name, *rng.args)
        if kind == "integer":
            return self.integer(value, label, name, rng.lo, rng.hi)
        if kind == "bool":
            return self.boolean(value, label, name)
        if kind == "string":
            return self.string(value, label, name, key.choices or None)
        if kind in ("names", "name list"):
            out = tuple(self.strings(value, label, name, single=kind == "names"))
            for v in out if key.choices else ():
                if v not in key.choices:
                    raise self.error(label, name, f"{v!r} is not "
                                     f"{' or '.join(map(repr, key.choices))}")
            return out
        raise TypeError(f"{label} {name}: kind {kind!r} is read by its table's parser")

    # -- values ---------------------------------------------------------------------------
    def number(self, value, table, key, lo=None, lo_open=False, hi=None, hi_open=False):
        """A finite number (or a constant expression in the parameters) in the range."""
        rng = Range(lo, lo_open, hi, hi_open)
        want = rng.number_text()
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
        if not math.isfinite(v) or not rng.contains(v):
            raise self.error(table, key, f"expected {want}, got {_show(value)}")
        return v

    def integer(self, value, table, key, lo=None, hi=None):
        ok = (isinstance(value, numbers.Integral) and not isinstance(value, bool)
              and (lo is None or value >= lo) and (hi is None or value <= hi))
        if not ok:
            want = Range(lo, hi=hi).integer_text()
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

    def path(self, value, table, key) -> Path:
        """A path relative to the run file (or absolute)."""
        name = self.string(value, table, key)
        return Path(name) if Path(name).is_absolute() else self.base / name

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
