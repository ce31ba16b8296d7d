"""Exceptions of a solve, and the finiteness check that raises them (shared by the model,
which evaluates the problem's data, and the solver)."""

from __future__ import annotations

import numpy as np


class NewtonError(RuntimeError):
    """Newton did not converge (message gives time, step and residual history)."""


class LinearSolverError(NewtonError):
    """An iterative linear solve did not reach its tolerance (message names the solver,
    the iterations and the residual reached); Newton's step fails with it."""


class DataError(NewtonError):
    """Problem data (Dirichlet values, body forces, tractions, sources, initial data)
    evaluated to non-finite values during a solve; never retried with smaller steps."""


def check_finite(val, what, t, *coords):
    """Raise :class:`DataError` naming ``what`` (and a point ``X, Y[, Z]`` [m] where it
    fails, from the coordinate arrays ``coords``) unless ``val`` is finite everywhere."""
    val = np.asarray(val)
    if val.dtype.kind not in "fc" or np.isfinite(val).all():
        return
    bad = ~np.isfinite(val)
    word = "NaN" if np.isnan(val).any() else "infinite"
    where = ""
    coords = [np.ravel(c) for c in coords if c is not None]
    if coords:
        i = np.unravel_index(np.argmax(bad), val.shape)[-1] if val.ndim else 0
        if val.ndim and val.shape[-1] == coords[0].size:
            where = ", e.g. at " + ", ".join(f"{n} = {c[i]:.6g}"
                                              for n, c in zip("XYZ", coords, strict=False))
    raise DataError(f"{what} is {word} at t = {t:.6g} s ({int(bad.sum())} of {val.size} "
                    f"values{where})")
