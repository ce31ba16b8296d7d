"""Observed convergence rates: the one place a rate is computed from errors.

For mesh sizes ``h`` and errors ``e`` (one per level), :func:`observed_rates` gives the
rate of every consecutive pair, ``log(e_i / e_{i+1}) / log(h_i / h_{i+1})``, and the
least-squares slope of ``log e`` against ``log h`` over all levels (``np.polyfit``).
"""

from __future__ import annotations

import numpy as np


def observed_rates(h, e) -> dict:
    """``{"pairs": [rate of levels i, i+1, ...], "fit": slope over all levels}``.

    NaN-safe: an error that is NaN (e.g. JSON ``null`` read back), zero or infinite gives
    a non-finite pair rate where it takes part, without a warning, and makes ``fit``
    NaN; so does a single level (no pairs, ``fit`` NaN). The values are Python floats.
    """
    h = np.asarray(h, dtype=float)
    e = np.asarray(e, dtype=float)
    if h.shape != e.shape or h.ndim != 1:
        raise ValueError(f"observed_rates: h {h.shape} and e {e.shape} must be equally long "
                         "1-d sequences")
    with np.errstate(all="ignore"):
        pairs = [float(np.log(e[i] / e[i + 1]) / np.log(h[i] / h[i + 1]))
                 for i in range(len(e) - 1)]
        ok = len(e) > 1 and np.all(np.isfinite(np.log(e)))
        fit = float(np.polyfit(np.log(h), np.log(e), 1)[0]) if ok else float("nan")
    return {"pairs": pairs, "fit": fit}
