"""Exceptions of a solve, and the finiteness check that raises them (shared by the model,
which evaluates the problem's data, and the solver)."""

from __future__ import annotations

import numpy as np


class NewtonError(RuntimeError):
    """Newton did not converge (message gives time, step and residual history)."""


class DataError(NewtonError):
    """Problem data (Dirichlet values, body forces, tractions, sources, initial data)
    evaluated to non-finite values during a solve; never retried with smaller steps."""


def check_finite(val, what, t, X=None, Y=None):
    """Raise :class:`DataError` naming ``what`` (and a point ``X, Y`` [m] where it fails)
    unless ``val`` is finite everywhere."""
    val = np.asarray(val)
    if val.dtype.kind not in "fc" or np.isfinite(val).all():
        return
    bad = ~np.isfinite(val)
    word = "NaN" if np.isnan(val).any() else "infinite"
    where = ""
    if X is not None:
        i = np.unravel_index(np.argmax(bad), val.shape)[-1] if val.ndim else 0
        Xf, Yf = np.ravel(X), np.ravel(Y)
        if val.ndim and val.shape[-1] == Xf.size:
            where = f", e.g. at X = {Xf[i]:.6g}, Y = {Yf[i]:.6g}"
    raise DataError(f"{what} is {word} at t = {t:.6g} s ({int(bad.sum())} of {val.size} "
                    f"values{where})")
