"""The step history of a variable-step run (``Result.steps``): summary and dt(t) figure.

A step record (:meth:`skporo.solver.Solver.run` with ``adaptive=True`` or
``time_steps``) is a dict with ``t`` [s] (the end of the step), ``dt`` [s], ``order``,
``newton`` (linear solves), ``error`` (the weighted RMS estimate; ``None`` where none was
made), ``rejected`` (tries before it) and ``rejected_dt`` [s] (their step sizes).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def steps_plot_path(path) -> Path:
    """The file of the dt(t) figure next to a study's figure ``path``:
    ``<stem>_steps<suffix>``."""
    p = Path(path)
    return p.with_name(f"{p.stem}_steps{p.suffix}")


def step_summary(steps) -> dict:
    """JSON-ready summary of step records: ``steps`` accepted, ``rejected`` tries,
    ``newton`` linear solves (rejected tries included only through the accepted steps'
    Newton counts), the smallest and largest accepted ``dt_min``, ``dt_max`` [s], the
    largest ratio of consecutive steps (``max_ratio``, the last step excluded: it lands
    on ``t_end``) and the steps per ``order``."""
    dts = np.array([s["dt"] for s in steps], dtype=float)
    orders = [int(s["order"]) for s in steps]
    ratios = dts[1:-1] / dts[:-2] if dts.size > 2 else np.array([])
    return {"steps": len(steps), "rejected": int(sum(s["rejected"] for s in steps)),
            "newton": int(sum(s["newton"] for s in steps)),
            "dt_min": float(dts.min()) if dts.size else None,
            "dt_max": float(dts.max()) if dts.size else None,
            "max_ratio": float(ratios.max()) if ratios.size else None,
            "orders": {str(k): orders.count(k) for k in sorted(set(orders))}}


def plot_steps(series, path, title=None):
    """The step size against time, log-log, one curve per run: ``series`` maps a label to
    the step records of a run. Accepted steps are dots at ``(t, dt)``; every rejected try
    is a cross at the time it aimed for, ``(t - dt + dt_try, dt_try)``. Written
    atomically to ``path`` (format from the suffix); returns the figure."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..io import save_figure

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    marked = False
    for i, (label, steps) in enumerate(series.items()):
        if not steps:
            continue
        col = f"C{i % 10}"
        t = np.array([s["t"] for s in steps], dtype=float)
        dt = np.array([s["dt"] for s in steps], dtype=float)
        summary = step_summary(steps)
        ax.loglog(t, dt, ".-", color=col, ms=4, lw=0.8,
                  label=f"{label}: {summary['steps']} steps, {summary['rejected']} rejected")
        tr, hr = [], []
        for s in steps:
            start = s["t"] - s["dt"]
            for h in s.get("rejected_dt", ()):
                tr.append(start + h)
                hr.append(h)
        if tr:
            ax.loglog(tr, hr, "x", color=col, ms=6, mew=1.2,
                      label=None if marked else "rejected tries")
            marked = True
    ax.set_xlabel("t [s]")
    ax.set_ylabel("step dt [s]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    if title:
        ax.set_title(title, fontsize=9)
    save_figure(fig, path)
    plt.close(fig)
    return fig
