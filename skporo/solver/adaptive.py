r"""Local error control for variable-step BDF (orders 1 and 2).

The step is the variable-coefficient BDF (:func:`skporo.solver.bdf.bdf2_variable`), the
predictor the polynomial extrapolation of the history of the same order
(:meth:`~skporo.solver.bdf.History.predict`). Their difference estimates the local
truncation error (Milne's device): for a step to ``t_{n+1}`` both errors are multiples of
``y^{(k+1)}`` for a solution of degree ``k + 1``, so

.. math:: \mathrm{LTE} \approx \frac{e_c}{e_c - e_p}\,(x_{n+1} - x^P_{n+1}),

with ``e_c`` and ``e_p`` the corrector's and the predictor's errors on ``y = (t -
t_n)^{k+1}`` with exact history (:func:`lte_factor`; ``1/3`` for backward Euler and
``2/11`` for BDF2 at constant steps). The error is measured in the weighted RMS norm of
the differential unknowns only, ``u`` and every ``v`` block; the algebraic ones (``p``,
``iota``) are excluded, as DAE codes do:
``err = sqrt(mean(((LTE_i) / (rtol |x_i| + atol_b))^2))``, with ``atol_b`` per block kind
(default ``rtol`` times the block's largest value). A step with ``err <= 1`` is accepted;
the next step is ``h * clip(safety * err^{-1/(k+1)}, shrink, grow)``.

Error per step or per unit step: the local error of one step bounded by the tolerance
(``error_per = "step"``, the default) gives a global error that falls as
``tol^{k/(k+1)}`` (2/3 for BDF2; measured 0.60 on the paper's case); bounding the error
per unit step, ``err * t_end / h <= 1`` (``"unit step"``), makes it proportional to the
tolerance (measured slope 0.98) for smooth solutions, but fails on a ``sqrt(t)`` start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..fem.discretization import Layout
from .bdf import BDF, bdf2_variable


def bdf_coefficients(order: int, h: float, h_prev: float | None):
    """BDF coefficients of a step ``h`` after a step ``h_prev`` (``None``: constant)."""
    if order == 1 or h_prev is None:
        return BDF[order]
    return bdf2_variable(h / h_prev)


def lte_factor(times, a, order: int) -> float:
    """``e_c / (e_c - e_p)`` for the step to ``times[0]`` from ``times[1:]`` (newest
    first) with BDF coefficients ``a`` of order ``order`` and the predictor of degree
    ``order``."""
    t1, past = times[0], list(times[1:order + 2])
    tn = past[0]
    k = order

    def y(t):
        return (t - tn) ** (k + 1)

    def dy(t):
        return (k + 1) * (t - tn) ** k

    h = t1 - tn
    # corrector with exact history: sum_j a_j y_{n+1-j} = h y'(t_{n+1})
    rest = sum(a[j] * y(past[j - 1]) for j in range(1, k + 1))
    e_c = (h * dy(t1) - rest) / a[0] - y(t1)
    pred = 0.0
    pts = past[:k + 1]
    for j, tj in enumerate(pts):
        w = 1.0
        for m, tm in enumerate(pts):
            if m != j:
                w *= (t1 - tm) / (tj - tm)
        pred += w * y(tj)
    e_p = pred - y(t1)
    return e_c / (e_c - e_p)


@dataclass
class StepController:
    """Weighted-RMS error control of the differential blocks (see the module text).

    ``blocks``: name -> slice of the differential unknowns; ``rtol`` [-]; ``atol``: a
    number, or a dict by block kind (``"u"`` [m], ``"v"`` [m/s]) or block name, or
    ``None`` (``rtol`` times the block's largest value)."""

    blocks: dict
    rtol: float
    atol: object = None
    safety: float = 0.9
    shrink: float = 0.2
    grow: float = 2.0

    def _atol(self, name, x):
        a = self.atol
        if isinstance(a, dict):
            kind = Layout.parse(name)[0]
            a = a.get(name, a.get(kind))
        if a is None:
            return self.rtol * max(np.abs(x).max(initial=0.0), 1e-300)
        return float(a)

    def error(self, x, x_pred, factor) -> float:
        """Weighted RMS norm of ``factor (x - x_pred)`` over the differential blocks."""
        sq, n = 0.0, 0
        for name, s in self.blocks.items():
            xb = x[s]
            if xb.size == 0:
                continue
            w = np.maximum(self.rtol * np.abs(xb) + self._atol(name, xb), 1e-300)
            sq += float(np.sum((factor * (xb - x_pred[s]) / w) ** 2))
            n += xb.size
        return math.sqrt(sq / max(n, 1))

    def factor(self, err: float, order: int, per: str = "step") -> float:
        """Step-size factor after an error ``err`` at order ``order``: the local error
        scales as ``h^(order+1)``, per unit step as ``h^order``."""
        if err <= 0:
            return self.grow
        p = order + 1 if per == "step" else order
        return min(self.grow, max(self.shrink, self.safety * err ** (-1.0 / p)))
