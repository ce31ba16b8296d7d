"""Figures for papers: the convergence figure of a manufactured-solution study.

:func:`convergence_figure` draws relative errors against the mesh size ``h`` on log-log
axes, one panel per norm, for any number of levels (2 to 5 and more):

* one marker, line style and colour per field, open and filled markers alternating, so
  that fields whose errors coincide (``p_A`` and ``p_B``) stay visible;
* legend entries with typeset field names and the least-squares slope, e.g.
  ``$p_A$, fitted rate 1.98``;
* dotted reference slopes typeset as ``$h^2$``, ``$h^3$``, below all the data;
* the legend below each panel, never over the data;
* x ticks exactly at the levels' ``h``, labelled with three significant digits, minor
  ticks off; y ticks at decades (and 2, 5 within a decade when the errors span less than
  two), so that labels never overlap;
* ``constrained_layout``, so that a panel's y label never runs into its neighbour.

The figure is a :class:`matplotlib.figure.Figure` (no pyplot state, no backend
switch); save it with :func:`skporo.io.save_figure`, which takes the format (PNG, PDF,
SVG, ...) from the suffix and writes atomically.
"""

from __future__ import annotations

import math
import re

import numpy as np

#: Marker, line style per field, cycled in the order the fields are drawn.
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">", "*")
LINESTYLES = ("-", "--", "-.", (0, (5, 1, 1, 1, 1, 1)), (0, (3, 1)), ":")
#: Norm key -> axis label and default reference orders.
NORMS = {"L2": ("$L^2$", (3, 2)), "H1": ("$H^1$ semi-norm", (2, 1))}

_GREEK = {"iota": r"\iota", "phi": r"\phi", "kappa": r"\kappa", "mu": r"\mu"}


def field_label(name: str) -> str:
    r"""Typeset a field name: ``u_s`` -> ``$u_s$``, ``v_f_A`` -> ``$v_{f,A}$``,
    ``iota`` -> ``$\iota$``, ``p_A`` -> ``$p_A$``.

    Parameters
    ----------
    name : str
        A field key of a study (letters, digits and ``_``); anything else is returned
        as plain text.

    Returns
    -------
    str
        Mathtext.
    """
    if not re.fullmatch(r"[A-Za-z][A-Za-z0-9]*(_[A-Za-z0-9]+)*", name):
        return name
    head, *subs = name.split("_")
    head = _GREEK.get(head, head)
    if not subs:
        return f"${head}$"
    sub = ",".join(subs)
    return f"${head}_{{{sub}}}$" if len(sub) > 1 else f"${head}_{sub}$"


def h_tick_label(value: float, _pos=None) -> str:
    """A mesh-size tick label: three significant digits, no trailing zeros."""
    return f"{value:.3g}"


def _style(i: int) -> dict:
    """Line properties of the ``i``-th field."""
    import matplotlib as mpl

    colors = mpl.rcParams["axes.prop_cycle"].by_key().get("color", ["k"])
    color = colors[i % len(colors)]
    return {"color": color, "marker": MARKERS[i % len(MARKERS)],
            "linestyle": LINESTYLES[i % len(LINESTYLES)], "markersize": 5.5 - 0.4 * (i % 3),
            "markerfacecolor": color if i % 2 == 0 else "none", "linewidth": 1.2}


def _fit(h, e) -> float:
    """Least-squares slope of log e against log h (NaN unless every error is > 0)."""
    from .rates import observed_rates

    return observed_rates(h, e)["fit"]


def _legend_label(name: str, rate: float) -> str:
    rate_text = f"{rate:.2f}" if math.isfinite(rate) else "n/a"
    return f"{field_label(name)}, fitted rate {rate_text}"


def _reference_slopes(ax, h, errors, orders) -> None:
    """Dotted lines ``c_k h^k`` at half the lowest ``c`` that keeps every error of the
    panel above them, labelled ``$h^k$`` at the end (fine or coarse) where they lie
    farthest apart.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    h : numpy.ndarray
        Mesh sizes of the levels (as drawn).
    errors : numpy.ndarray
        ``(fields, levels)`` errors of the panel (non-finite or non-positive ignored).
    orders : sequence of int
    """
    ok = np.isfinite(errors) & (errors > 0)
    if len(h) < 2 or not ok.any() or not orders:
        return
    ends = np.array([h.min(), h.max()])
    lines = {}
    for k in orders:
        c = 0.5 * np.min((errors / h ** k)[ok])
        lines[k] = c * ends ** k
    logs = np.log10(np.array(list(lines.values())))
    gaps = [np.min(np.abs(np.subtract.outer(logs[:, j], logs[:, j]))
                   + np.diag(np.full(len(logs), np.inf))) for j in range(2)]
    end = int(np.argmax(gaps))            # 0: fine end (left), 1: coarse end (right)
    for j, (k, y) in enumerate(lines.items()):
        ax.loglog(ends, y, color="0.35", linestyle=(0, (1, 1.5 + j)), linewidth=0.9,
                  label="_nolegend_")
        ax.annotate(f"$h^{{{k}}}$", (ends[end], y[end]), xytext=(4 if end else -4, 0),
                    textcoords="offset points", ha="left" if end else "right",
                    va="center", fontsize=8, color="0.25")


def _x_ticks(ax, h) -> None:
    """Ticks exactly at the levels' h, labelled by :func:`h_tick_label`; no minor ticks;
    a margin so that the reference slopes' labels fit."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullLocator

    ax.xaxis.set_major_locator(FixedLocator(sorted(h)))
    ax.xaxis.set_major_formatter(FuncFormatter(h_tick_label))
    ax.xaxis.set_minor_locator(NullLocator())
    lo, hi = float(np.min(h)), float(np.max(h))
    span = max(hi / lo, 2.0)
    ax.set_xlim(lo / span ** 0.2, hi * span ** 0.2)


def _y_ticks(ax) -> None:
    """Decade ticks; 1, 2, 5 within each decade when the axis spans less than two
    decades; minor ticks unlabelled."""
    from matplotlib.ticker import LogFormatterSciNotation, LogLocator, NullFormatter

    lo, hi = ax.get_ylim()
    if lo > 0 and hi > lo and math.log10(hi / lo) < 2:
        ax.yaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
        ax.yaxis.set_major_formatter(LogFormatterSciNotation(
            labelOnlyBase=False, minor_thresholds=(math.inf, math.inf)))   # label all
    else:
        ax.yaxis.set_major_locator(LogLocator(base=10, numticks=6))
    ax.yaxis.set_minor_formatter(NullFormatter())


def _panel(ax, h_mm, errors, norm, orders, fields, fits) -> None:
    """One norm's panel: the fields' errors, reference slopes, ticks, labels, legend
    (``fits[field]``: the slope in the legend, None for the errors' own)."""
    table = np.array([np.asarray(errors[f][norm], dtype=float) for f in fields])
    for i, (f, e) in enumerate(zip(fields, table, strict=True)):
        ok = np.isfinite(e) & (e > 0)
        rate = _fit(h_mm, e) if fits.get(f) is None else float(fits[f])
        ax.loglog(h_mm[ok], e[ok], label=_legend_label(f, rate), **_style(i))
    _reference_slopes(ax, h_mm, table, orders)
    _x_ticks(ax, h_mm)
    _y_ticks(ax)
    ax.set_xlabel("mesh size $h$ [mm]")
    ax.set_ylabel(f"relative error, {NORMS.get(norm, (norm,))[0]}")
    ax.grid(True, which="major", alpha=0.3)
    # below the panel (outside its subfigure's axes), never over the data;
    # constrained_layout makes room for it
    ax.figure.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncols=2,
                     fontsize=7.5, handlelength=3.2, columnspacing=1.0, frameon=False)


def _label_boxes(axis, renderer) -> list:
    """Window extents of the tick labels ``axis`` draws (in view, visible, not empty)."""
    lo, hi = sorted(axis.get_view_interval())
    boxes = []
    for tick in axis.get_major_ticks():
        lab = tick.label1
        if lab.get_visible() and lab.get_text() and lo <= tick.get_loc() <= hi:
            boxes.append(lab.get_window_extent(renderer))
    return boxes


def _any_overlap(boxes, pad=1.0) -> bool:
    """Whether two of ``boxes`` overlap, with ``pad`` pixels of clearance."""
    return any(a.x0 < b.x1 + pad and b.x0 < a.x1 + pad and a.y0 < b.y1 + pad
               and b.y0 < a.y1 + pad for i, a in enumerate(boxes) for b in boxes[i + 1:])


def _rotate_x_labels(ax, angle) -> None:
    """Rotate the x tick labels, each ending at its tick."""
    try:       # matplotlib >= 3.10 aligns rotated tick labels itself
        ax.tick_params(axis="x", labelrotation=angle, labelrotation_mode="xtick")
    except (ValueError, TypeError):
        ax.tick_params(axis="x", labelrotation=angle)
        for lab in ax.get_xticklabels():
            lab.set(ha="right", rotation_mode="anchor")


def _fit_x_tick_labels(fig, axes) -> None:
    """If the h tick labels of a panel overlap or nearly touch (many levels, a narrow
    figure), rotate
    those of every panel by 45, then 90 degrees, then label every other level only."""
    from matplotlib.ticker import FuncFormatter

    def crowded():
        fig.draw_without_rendering()
        renderer = fig.canvas.get_renderer()
        # clearance: half a character of the tick labels' font
        em = max(lab.get_fontsize() for ax in axes for lab in ax.get_xticklabels())
        pad = 0.5 * em * fig.dpi / 72
        return any(_any_overlap(_label_boxes(ax.xaxis, renderer), pad) for ax in axes)

    for angle in (45, 90):
        if not crowded():
            return
        for ax in axes:
            _rotate_x_labels(ax, angle)
    if crowded():
        for ax in axes:
            locs = sorted(ax.xaxis.get_majorticklocs())
            keep = set(locs[::-2])          # the coarsest level, and every other one
            ax.xaxis.set_major_formatter(FuncFormatter(
                lambda v, pos, keep=keep: h_tick_label(v) if v in keep else ""))


def convergence_figure(h, errors, norms=("L2", "H1"), fits=None, orders=None, title=None,
                       figsize=(7.0, 3.9)):
    """Caption-ready convergence figure: relative errors against h, one panel per norm.

    Parameters
    ----------
    h : array_like
        Mesh size of every level [m] (drawn in mm).
    errors : dict
        ``{field: {norm: errors per level}}`` (NaN or None where missing); fields
        without a norm are left out of its panel.
    norms : sequence of str
        The panels, left to right; norms no field has are dropped.
    fits : dict, optional
        ``{field: {norm: slope}}`` for the legend (e.g. a study's ``rates[f][q]["fit"]``);
        by default the least-squares slope of the errors drawn
        (:func:`skporo.post.rates.observed_rates`).
    orders : dict, optional
        ``{norm: (k, ...)}`` reference slopes ``h^k`` (default :data:`NORMS`).
    title : str, optional
        A figure title (none by default: a paper's caption says it).
    figsize : tuple of float
        Inches; the default fits a two-column page.

    Returns
    -------
    matplotlib.figure.Figure
        Attached to an Agg canvas; save with :func:`skporo.io.save_figure`.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    h_mm = np.asarray(h, dtype=float) * 1e3
    panels = [q for q in norms if any(q in d for d in errors.values())]
    if not panels:
        raise ValueError(f"convergence_figure: no field has any of the norms {list(norms)}")
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    subfigs = np.atleast_1d(fig.subfigures(1, len(panels)))
    for sub, norm in zip(subfigs, panels, strict=True):
        ax = sub.subplots()
        fields = [f for f in errors if norm in errors[f]]
        errs = {f: {norm: [np.nan if e is None else e for e in errors[f][norm]]}
                for f in fields}
        ref = (orders or {}).get(norm, NORMS.get(norm, (None, ()))[1])
        fit = {f: (fits or {}).get(f, {}).get(norm) for f in fields}
        _panel(ax, h_mm, errs, norm, ref, fields, fit)
    if title:
        fig.suptitle(title, fontsize=10)
    _fit_x_tick_labels(fig, [sub.axes[0] for sub in subfigs])
    return fig
