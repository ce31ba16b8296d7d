"""Declaring options once each: default, check, unit and doc (:func:`option`, the
:class:`Option` in a dataclass field's metadata), in groups (:func:`group`, a frozen
dataclass whose docstring is written from its declarations), with the checks
(:func:`real`, :func:`positive`, :func:`integer`, :func:`one_of`) that
:meth:`skporo.solver.options.SolverOptions.validate` reads from there. deal.II's step-44
declares its parameters this way (``prm.declare_entry(name, default, pattern, doc)``)."""

from __future__ import annotations

import inspect
import math
import numbers
import textwrap
from dataclasses import dataclass, field, fields


# -- checks ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Check:
    """A check of one option: ``fn(label, value, opts)`` raises ``ValueError`` naming
    ``label`` (``SolverOptions.<name>``); ``text`` says what it accepts (for the docs)."""

    fn: object
    text: str

    def __call__(self, label, value, opts) -> None:
        self.fn(label, value, opts)


def real_number(v) -> bool:
    return not isinstance(v, bool) and isinstance(v, numbers.Real)


def real(lo=None, hi=None, lo_open=False, none=False) -> Check:
    """A finite number in ``[lo, hi]`` (``(lo, hi]`` if ``lo_open``); ``hi`` may name
    another option (``"dt"``); None allowed if ``none``."""
    def fn(label, v, opts):
        if v is None and none:
            return
        if not real_number(v) or not math.isfinite(v):
            raise ValueError(f"{label} = {v!r} must be a finite number")
        top = getattr(opts, hi) if isinstance(hi, str) else hi
        if lo is not None and (v <= lo if lo_open else v < lo):
            raise ValueError(f"{label} = {v} must be {'>' if lo_open else '>='} {lo}")
        if top is not None and v > top:
            raise ValueError(f"{label} = {v} must be <= {top}")

    bounds = [f"{'>' if lo_open else '>='} {lo:g}"] if lo is not None else []
    bounds += [f"<= {hi if isinstance(hi, str) else format(hi, 'g')}"] if hi is not None else []
    return Check(fn, "a finite number" + (f" {' and '.join(bounds)}" if bounds else "")
                 + (", or None" if none else ""))


def positive(none=False) -> Check:
    """A finite number > 0 (None allowed if ``none``)."""
    def fn(label, v, opts):
        if v is not None or not none:
            if not real_number(v) or not (math.isfinite(v) and v > 0):
                raise ValueError(f"{label} = {v!r} must be finite and > 0")

    return Check(fn, "finite and > 0" + (", or None" if none else ""))


def integer(lo, hi=None) -> Check:
    """An integer ``>= lo`` (and ``<= hi``)."""
    def fn(label, v, opts):
        if not isinstance(v, bool) and isinstance(v, numbers.Integral) and v >= lo \
                and (hi is None or v <= hi):
            return
        if hi is None:
            raise ValueError(f"{label} = {v!r} must be an integer >= {lo}")
        raise ValueError(f"{label} = {v!r}: an integer from {lo} to {hi}")

    return Check(fn, f"an integer >= {lo}" if hi is None else f"an integer from {lo} to {hi}")


def one_of(values, text) -> Check:
    """One of ``values`` (not a bool); the refusal says ``text``."""
    def fn(label, v, opts):
        if isinstance(v, bool) or v not in values:
            raise ValueError(f"{label} = {v!r}: {text}")

    return Check(fn, ", ".join(map(repr, values)))


# -- declaring options ----------------------------------------------------------------------
@dataclass(frozen=True)
class Option:
    """The declaration of one option (a group field's metadata): ``doc``, ``unit``, the
    ``check`` of every mode, those of ``fixed`` steps only and of ``variable`` ones
    (adaptive or given steps) only, and the ``flat`` name (``SolverOptions.<flat>``)."""

    doc: str
    unit: str = ""
    check: tuple = ()
    fixed: tuple = ()
    variable: tuple = ()
    flat: str = ""

    def checks(self, mode: str) -> tuple:
        """The checks of ``mode`` (``"fixed"`` or ``"variable"``)."""
        return self.check + (self.fixed if mode == "fixed" else self.variable)

    def text(self) -> str:
        """What the checks accept, for the docs."""
        def texts(checks, where=""):
            return [where + c.text for c in checks if isinstance(c, Check) and c.text]

        return "; ".join(dict.fromkeys(texts(self.check) + texts(self.fixed, "fixed steps: ")
                                       + texts(self.variable, "adaptive or given steps: ")))


def _tuple(c) -> tuple:
    return c if isinstance(c, tuple) else (c,)


def option(default, doc, *, unit="", check=(), fixed=(), variable=(), flat=""):
    """A group field declared once: its ``default``, ``doc``, ``unit`` [SI], checks
    (callables ``(label, value, opts)``: ``check`` in every mode, ``fixed`` with constant
    steps, ``variable`` with adaptive or given steps) and flat name (default: the field's
    name)."""
    return field(default=default, metadata={"option": Option(
        doc, unit, _tuple(check), _tuple(fixed), _tuple(variable), flat)})


def group(cls):
    """A frozen dataclass of options whose docstring lists its fields from their
    :class:`Option` (type, doc, unit, accepted values, default, flat name)."""
    cls = dataclass(frozen=True)(cls)
    lines = [inspect.cleandoc(cls.__doc__ or ""), "", "Attributes", "----------"]
    for f in fields(cls):
        o = f.metadata["option"]
        lines.append(f"{f.name} : {f.type}")
        text = (f"[{o.unit}] " if o.unit else "") + o.doc
        if o.text():
            text += f" Accepts: {o.text()}."
        text += f" Default ``{f.default!r}``; flat name ``SolverOptions.{o.flat or f.name}``."
        lines += textwrap.wrap(text, 84, initial_indent="    ", subsequent_indent="    ",
                               break_on_hyphens=False)
    cls.__doc__ = "\n".join(lines)
    return cls
