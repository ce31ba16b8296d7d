r"""Backward differentiation formulas: the coefficient table, variable steps, the history of
states and the time level a step solves for.

A derivative at the new time level is ``dq/dt ~ (a[0] q^{n+1} + a[1] q^n + a[2] q^{n-1}
+ ...) / h`` = ``c q^{n+1} + h_q`` with the leading coefficient ``c = a[0] / h`` [1/s] and
the history part ``h_q`` (``order + 1`` coefficients: the table :data:`BDF` of constant
steps, :func:`bdf2_variable` and :func:`bdf_variable` for variable ones). The solid
acceleration is the BDF of ``v_s``, itself the BDF of ``u``, so a history level holds the
state ``x`` and the nodal solid velocity ``vs``. Nothing here knows the model: the
``displacement`` slice says which part of ``x`` is a position whose derivative is kept as
``vs`` (the whole vector for an ODE).
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass, field, replace

import numpy as np

#: BDF coefficients ``a`` of constant steps, by order.
BDF = {1: (1.0, -1.0, 0.0), 2: (1.5, -2.0, 0.5)}

#: Highest order of the variable-step BDF (BDF6 and above are not zero-stable).
MAX_ORDER = 5


def bdf2_variable(omega: float):
    """Variable-step BDF2 coefficients for a step ``h`` after a step ``h / omega``:
    ``dq/dt ~ (a[0] q^{n+1} + a[1] q^n + a[2] q^{n-1}) / h`` (``omega = 1``: ``BDF[2]``;
    zero-stable for ``omega < 1 + sqrt(2)``; the cut-back uses 1/2 and 2)."""
    return ((1 + 2 * omega) / (1 + omega), -(1 + omega), omega**2 / (1 + omega))


def bdf_variable(times):
    """Variable-coefficient BDF of order ``k = len(times) - 1`` for the step to
    ``times[0]`` from ``times[1:]`` (newest first) [s]: ``a_j = h l_j'(t_{n+1})`` with
    ``h = times[0] - times[1]`` and ``l_j`` the Lagrange basis through the ``k + 1``
    times, so that ``dq/dt ~ sum_j a_j q^{n+1-j} / h`` is exact for polynomials of degree
    ``k`` (constant steps: the classical BDF-k)."""
    ts = [float(t) for t in times]
    t1, k = ts[0], len(ts) - 1
    if k < 1:
        raise ValueError(f"bdf_variable: {len(ts)} time(s); at least two are needed")
    h = t1 - ts[1]
    a = [h * sum(1.0 / (t1 - ts[m]) for m in range(1, k + 1))]
    for j in range(1, k + 1):
        num = 1.0
        den = 1.0
        for m in range(k + 1):
            if m != j:
                den *= ts[j] - ts[m]
                if m != 0:
                    num *= t1 - ts[m]
        a.append(h * num / den)
    return tuple(a)


def coefficients(order: int, level: int, prev: int | None):
    """BDF coefficients for a step ``dt / 2**level`` after one of ``dt / 2**prev``
    (``prev = None``: no earlier step of known size)."""
    if order == 1 or prev is None or prev == level:
        return BDF[order]
    return bdf2_variable(2.0 ** (prev - level))


def order_of(a) -> int:
    """Order of a coefficient tuple: the index of its last nonzero entry (at least 1; the
    triple ``BDF[1]`` ends with a zero)."""
    k = len(a) - 1
    while k > 1 and a[k] == 0.0:
        k -= 1
    return k


@dataclass(eq=False)
class TimeLevel:
    """The time level one step solves for, passed to every coefficient function and
    integrand: time ``t`` [s], step ``dt`` [s], coefficients ``a``, leading coefficient
    ``c = a[0] / dt`` [1/s], and the history parts (global vectors) of ``v_s`` (``h_vs``,
    displacement block), of ``a_s`` (``h_as``) and of the derivative of the whole state
    (``h_v``). ``cache`` holds data computed once per level (sources and histories at
    quadrature points)."""

    t: float
    dt: float
    a: tuple
    c: float
    h_vs: np.ndarray
    h_as: np.ndarray
    h_v: np.ndarray
    cache: dict = field(default_factory=dict, repr=False)

    def without_cache(self) -> TimeLevel:
        return replace(self, cache={})


class History:
    """The last history levels, newest first: ``states[j] = (x, vs)`` at ``times[j]``
    [s]. BDF-k reads the first ``k``; one more serves the predictor of degree ``k``
    (``depth = 3`` for BDF2; the adaptive run sets ``max_order + 1``)."""

    def __init__(self, states=(), times=None, depth: int = 3):
        self.states = list(states)
        self.times = list(times) if times is not None else [None] * len(self.states)
        self.depth = depth

    def __len__(self):
        return len(self.states)

    def __getitem__(self, j):
        return self.states[j]

    def push(self, x, vs, t=None):
        self.states = [(x, vs)] + self.states[:self.depth - 1]
        self.times = [t] + self.times[:self.depth - 1]

    def _weights(self, t, degree):
        """Lagrange weights at ``t`` of the polynomial of degree ``min(degree, known
        levels - 1)`` through the newest levels (``[1.0]``: the newest state alone)."""
        k = 0
        while k < min(degree, len(self.states) - 1) and self.times[k + 1] is not None \
                and self.times[0] is not None:
            k += 1
        ts = self.times[:k + 1]
        ws = []
        for j in range(k + 1):
            w = 1.0
            for m in range(k + 1):
                if m != j:
                    w *= (t - ts[m]) / (ts[j] - ts[m])
            ws.append(w)
        return ws

    def predict(self, t, order: int = 2):
        """Predictor for the state at ``t``: the polynomial of degree ``min(order, known
        levels - 1)`` through the stored states at their times (Lagrange form; constant
        steps give ``3 x0 - 3 x1 + x2`` at degree 2); the newest state if times are not
        known."""
        ws = self._weights(t, order)
        if len(ws) == 1:
            return self.states[0][0].copy()
        out = np.zeros_like(self.states[0][0])
        for w, (x, _) in zip(ws, self.states, strict=False):
            out += w * x
        return out

    def interpolate(self, t, degree: int = 2):
        """``(x, vs)`` at ``t`` inside the stored range: the interpolant of degree
        ``degree`` (dense output of the adaptive steps; at most the stored levels - 1)."""
        ws = self._weights(t, degree)
        x = sum(w * xs for w, (xs, _) in zip(ws, self.states, strict=False))
        vs = sum(w * v for w, (_, v) in zip(ws, self.states, strict=False))
        return np.asarray(x, dtype=float), np.asarray(vs, dtype=float)

    def level(self, t: float, dt: float, a, displacement: slice) -> TimeLevel:
        """The :class:`TimeLevel` at ``t`` for a step ``dt`` with coefficients ``a`` (a
        tuple of ``order + 1``, or an int: the order of a constant step)."""
        if isinstance(a, numbers.Integral):
            a = BDF[int(a)]
        us = displacement
        x0 = self.states[0][0]
        h_vs = np.zeros_like(x0)
        h_as = np.zeros_like(x0)
        h_v = np.zeros_like(x0)
        for j in range(1, order_of(a) + 1):
            xj, vsj = self.states[j - 1]
            h_vs[us] += a[j] * xj[us] / dt
            h_as[us] += a[j] * vsj[us] / dt
            h_v += a[j] * xj / dt
        return TimeLevel(t, dt, tuple(a), a[0] / dt, h_vs, h_as, h_v)

    def solid_velocity(self, x, level: TimeLevel, displacement: slice):
        """Nodal ``vs`` of the new state ``x``: the BDF derivative of its displacement
        block (zero elsewhere)."""
        a, us = level.a, displacement
        vs = np.zeros_like(x)
        vs[us] = (a[0] * x[us] + sum(a[j] * self.states[j - 1][0][us]
                                     for j in range(1, order_of(a) + 1))) / level.dt
        return vs
