"""Calling the data callbacks of a :class:`~skporo.model.problem.Problem`, in either form.

A data callback takes the coordinates of ``n`` points as **one array** ``x`` of shape
``(dim, n)`` [m] (the *x form*, as dolfinx's ``lambda x: ...`` and scikit-fem's ``w.x``),
so one function serves 2D and 3D:

* Dirichlet, traction and body force values, ``iota_value``: ``f(x, t, where)``
  (split form ``f(X, Y[, Z], t, where)``);
* ``initial``: ``f(field, x, where)`` (``f(field, X, Y[, Z], where)``);
* ``history``: ``f(field, x, where, t)`` (``f(field, X, Y[, Z], where, t)``).

The split form (the coordinates as ``dim`` separate arguments) is the form of the
callbacks written before the x form; it keeps working. Which form a callback has is read
from its signature (:func:`form_of`): in every kind the split form takes ``dim - 1`` more
positional arguments than the x form, so a callable that can be called with the split
form's count is taken in the split form (everything written before keeps its meaning,
``*args`` callables included), and so is one whose parameter after the coordinates' place
is named ``Y`` (a split-form callback a parameter short fails as it did before); one that
can be called with the x form's count is taken in the x form; anything else is refused
naming the callback. A callable whose signature cannot
tell (an x-form callable with ``*args``) marks itself with :func:`x_form`.
"""

from __future__ import annotations

import functools
import inspect
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Sequence
    from typing import Any

    from ..typing import Array, DataCallback

#: The two forms: one coordinate array ``x (dim, n)``, or the coordinates split.
X_FORM, SPLIT_FORM = "x", "split"

#: Kinds of callbacks: where the coordinates go among the arguments and how many
#: arguments the x form takes.
KINDS = {"value": (0, 3), "initial": (1, 3), "history": (1, 4)}

#: The x form of each kind, for messages.
SIGNATURES = {"value": "(x, t, where)", "initial": "(field, x, where)",
              "history": "(field, x, where, t)"}


class CallbackFormError(ValueError):
    """A data callback that takes neither form (its message names the signatures)."""


def x_form(fun: DataCallback) -> DataCallback:
    """Mark ``fun`` as taking the x form (``x`` of shape ``(dim, n)``) whatever its
    signature says (for callables with ``*args``); returns ``fun`` (or, if it cannot
    carry an attribute, a wrapper)."""
    return _mark(fun, X_FORM)


def split_form(fun: DataCallback) -> DataCallback:
    """Mark ``fun`` as taking the split form (``X, Y[, Z]`` as separate arguments)."""
    return _mark(fun, SPLIT_FORM)


def _mark(fun: DataCallback, form: str) -> DataCallback:
    if not callable(fun):
        raise TypeError(f"{form}_form: {fun!r} is not callable")
    try:
        fun.data_form = form  # type: ignore[attr-defined]  # the mark is an attribute
        return fun
    except (AttributeError, TypeError):
        @functools.wraps(fun)
        def marked(*args: Any, **kwargs: Any) -> Any:
            return fun(*args, **kwargs)
        marked.data_form = form  # type: ignore[attr-defined]
        return marked


def _accepts(sig: inspect.Signature, n: int) -> bool:
    try:
        sig.bind(*range(n))
    except TypeError:
        return False
    return True


def form_of(fun: DataCallback, kind: str, dim: int) -> str:
    """:data:`X_FORM` or :data:`SPLIT_FORM`: how callback ``fun`` of ``kind`` (a key of
    :data:`KINDS`) takes the coordinates of a ``dim``-dimensional mesh. Marked
    (:func:`x_form`, :func:`split_form`): as marked; else the split form if ``fun`` can be
    called with the split form's number of positional arguments (or its signature cannot
    be read) or names its second coordinate ``Y`` (:func:`_spells_split`), the x form if it
    can be called with the x form's. :class:`CallbackFormError` otherwise."""
    marked = getattr(fun, "data_form", None)
    if marked in (X_FORM, SPLIT_FORM):
        return marked
    n_x = KINDS[kind][1]
    n_split = n_x + dim - 1
    try:
        sig = inspect.signature(fun)
    except (TypeError, ValueError):   # builtins and other callables without a signature
        return SPLIT_FORM
    if _accepts(sig, n_split) or _spells_split(sig, kind):
        return SPLIT_FORM
    if _accepts(sig, n_x):
        return X_FORM
    coords = ", ".join("XYZ"[:dim])
    split = SIGNATURES[kind].replace("x", coords)
    raise CallbackFormError(
        f"the callback {_name(fun)}{sig} takes neither {n_x} positional arguments "
        f"{SIGNATURES[kind]} (x the coordinates, an array ({dim}, n) [m]) nor {n_split} "
        f"{split} (the coordinates split)")


def _spells_split(sig: inspect.Signature, kind: str) -> bool:
    """Whether the parameter after the coordinates' place is named ``Y`` (or ``y``): a
    split-form callback (``f(X, Y, t)``, a parameter short, fails when called as it did
    before rather than being read as ``f(x, t, where)``)."""
    names = [p.name for p in sig.parameters.values()
             if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    pos = KINDS[kind][0]
    return len(names) > pos + 1 and names[pos + 1] in ("Y", "y")


def _name(fun: DataCallback) -> str:
    return getattr(fun, "__qualname__", None) or type(fun).__name__


def _call(fun: DataCallback, kind: str, x: Array | Sequence[Array], before: tuple[Any, ...],
          after: tuple[Any, ...]) -> Any:
    """``fun(*before, <coordinates>, *after)`` with the coordinates ``x`` (an array
    ``(dim, n)`` or ``dim`` arrays of ``n`` values) in ``fun``'s form."""
    dim = len(x)
    if form_of(fun, kind, dim) == SPLIT_FORM:
        return fun(*before, *x, *after)
    return fun(*before, np.array([np.asarray(c, dtype=float) for c in x]), *after)


def value(fun: DataCallback, x: Array | Sequence[Array], t: float,
          where: str | None) -> Any:
    """A Dirichlet, traction, body force or ``iota_value`` callback at the points ``x``
    (``(dim, n)`` [m], or ``dim`` coordinate arrays), time ``t`` [s], subdomain or
    interface ``where``."""
    return _call(fun, "value", x, (), (t, where))


def initial(fun: DataCallback, key: str, x: Array | Sequence[Array],
            where: str | None) -> Any:
    """``Problem.initial`` for field ``key`` at the points ``x`` in ``where``."""
    return _call(fun, "initial", x, (key,), (where,))


def history(fun: DataCallback, key: str, x: Array | Sequence[Array],
            where: str | None, t: float) -> Any:
    """``Problem.history`` for field ``key`` at the points ``x`` in ``where`` at time
    ``t <= 0`` [s]."""
    return _call(fun, "history", x, (key,), (where, t))
