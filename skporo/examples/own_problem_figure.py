"""The own-problem run file, from the run to a figure drawn from the files it wrote.

Runs ``skporo/examples/own_problem.toml`` (a layered tissue sample squeezed by an
impermeable platen; :func:`skporo.runfile.run_file`), then reads the ParaView series the
run wrote back from disk with meshio (``series/series.json`` for the times, frames and
units, ``series/frames/*_volume_<i>.vtu`` and ``*_interface_<i>.vtu`` for the values) and
draws, at three stored times, one panel per time:

* the pore pressure ``p`` [Pa] as filled contours, on both subdomains (A below, B above;
  each subdomain's own nodes, so the jump of ``p`` across the interface is kept), with one
  colour scale for the three panels and its unit on the colorbar;
* the filtration velocity ``v_flt = phi_f (v_f - v_s)`` [m/s] as arrows, interpolated
  onto a regular grid of points (a readable density whatever the mesh), one linear arrow
  scale for the three panels (the 95th percentile of the speeds is one grid spacing; the
  few faster arrows near the drained corners are longer), given by the arrow key (in
  um/s when the file's unit is m/s);
* the interface ``S`` as a line (its quadratic segments from the interface frames).

Positions are the reference configuration, in mm (the series stores the reference points;
the squeeze is 0.1 mm of 10 mm). Each quadratic triangle (``triangle6``) is split into
four linear triangles at its mid-side nodes, so the P2 values there are drawn too.

Nothing is taken from the in-memory result: :func:`figure_from_series` only needs the
output directory. Run::

    python -m skporo.examples.own_problem_figure [--quick] [--output DIR] [--figure PATH]

By default the run stores t = 0.05 s (mid-squeeze), 0.1 s (end of the squeeze) and
0.2 s (relaxation) besides t = 0; ``--quick`` is a coarse, short run (mesh.n = 4, dt =
0.01 s to t = 0.05 s) for the tests.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

RUN_FILE = Path(__file__).with_name("own_problem.toml")
#: Overrides of the run file: the output times (the file stores t = 0.1 s besides 0 and
#: t_end; t = 0 is the state at rest, so t = 0.05 s is added for a third moving time).
FULL = {"output.times": [0.05, 0.1]}
QUICK = {"mesh.n": 4, "time.dt": 1e-2, "time.t_end": 0.05, "output.times": [0.02, 0.03]}
#: Split of a quadratic triangle (VTK order: vertices 0, 1, 2, then the mid-side nodes
#: of edges 0-1, 1-2, 2-0) into four linear triangles.
SPLIT = np.array([[0, 3, 5], [3, 1, 4], [5, 4, 2], [3, 4, 5]])
MM = 1e3   # m -> mm for the axes


# -- reading the series ----------------------------------------------------------------------
def series_directory(directory) -> Path:
    """The series directory of a run's output directory (``<dir>/series``), or
    ``directory`` itself if it is a series (holds ``<name>.json`` of format
    ``skporo-series``)."""
    from skporo.post.series import is_series

    d = Path(directory)
    for cand in (d / "series", d):
        if is_series(cand):
            return cand
    raise FileNotFoundError(f"{str(directory)!r}: no skporo series (series/series.json) "
                            "found; is it the output directory of a run with "
                            "[output] series = true?")


def read_metadata(directory) -> tuple[Path, dict]:
    """``(series directory, content of its JSON sidecar)``."""
    d = series_directory(directory)
    return d, json.loads((d / f"{d.name}.json").read_text())


def pick_times(stored, times=None) -> list[int]:
    """Indices of three frames: those of ``times`` (each matched to a stored time), or by
    default three spread over the stored times, the last included, leaving out the
    first (the initial state) when more than three are stored."""
    stored = np.asarray(stored, dtype=float)
    if times is None:
        if stored.size < 3:
            raise ValueError(f"the series stores {stored.size} time(s) "
                             f"({', '.join(f'{t:g}' for t in stored)} s); three are needed "
                             "(add [output] times)")
        first = 1 if stored.size > 3 else 0
        idx = np.round(np.linspace(first, stored.size - 1, 3)).astype(int)
        return [int(i) for i in idx]
    out = []
    for t in times:
        tol = 1e-9 * max(1.0, abs(float(t)), float(np.max(np.abs(stored))))
        hit = np.flatnonzero(np.abs(stored - float(t)) <= tol)
        if hit.size == 0:
            raise ValueError(f"t = {t:g} s is not a stored time; the series stores "
                             + ", ".join(f"{s:g}" for s in stored) + " s")
        out.append(int(hit[0]))
    return out


def read_volume(path, subdomains) -> dict:
    """One volume frame: ``{subdomain name: (points (2, n) [m], linear triangles (m, 3),
    p (n,), v_flt (2, n))}``, each subdomain with only its own nodes."""
    import meshio

    mesh = meshio.read(path)
    cells = [(c.data, mesh.cell_data["subdomain"][i]) for i, c in enumerate(mesh.cells)
             if c.type == "triangle6"]
    if not cells:
        raise ValueError(f"{path}: no quadratic triangles (triangle6)")
    conn = np.vstack([c for c, _ in cells])
    sub = np.concatenate([s for _, s in cells])
    P = np.asarray(mesh.points[:, :2], dtype=float).T
    p = np.asarray(mesh.point_data["p"], dtype=float).reshape(-1)
    v = np.asarray(mesh.point_data["v_flt"], dtype=float)[:, :2].T
    out = {}
    for name, k in subdomains.items():
        c6 = conn[sub == k]
        nodes, inv = np.unique(c6, return_inverse=True)
        tri = inv.reshape(c6.shape)[:, SPLIT].reshape(-1, 3)
        out[name] = (P[:, nodes], tri, p[nodes], v[:, nodes])
    return out


def read_interface(path) -> list[np.ndarray]:
    """The interface polylines of one interface frame: ``(2, 3)`` points [m] (end, middle,
    end) of each quadratic segment."""
    import meshio

    mesh = meshio.read(path)
    P = np.asarray(mesh.points[:, :2], dtype=float).T
    return [P[:, [a, m, b]] for c in mesh.cells if c.type == "line3"
            for a, b, m in c.data]


# -- drawing ---------------------------------------------------------------------------------
def _velocity_unit(unit, vmax):
    """``(factor, unit)`` to show velocities of magnitude ``vmax`` given in ``unit``."""
    if unit == "m/s" and vmax > 0:
        for f, u in ((1.0, "m/s"), (1e3, "mm/s"), (1e6, "\N{MICRO SIGN}m/s")):
            if vmax * f >= 1:
                return f, u
        return 1e6, "\N{MICRO SIGN}m/s"
    return 1.0, unit


def _nice(x) -> float:
    """A round number (1, 2 or 5 times a power of ten) not above ``x`` > 0."""
    e = math.floor(math.log10(x))
    m = x / 10 ** e
    return next(k for k in (5, 2, 1) if m >= k) * 10 ** e


def _arrow_grid(frame, bbox, n=(11, 11)):
    """``(X, Y, vx, vy)`` of ``v_flt`` at the centres of an ``n`` grid over ``bbox``,
    interpolated on the subdomain holding each point (linear on the split triangles)."""
    from matplotlib.tri import LinearTriInterpolator, Triangulation

    (x0, x1), (y0, y1) = bbox
    gx = x0 + (np.arange(n[0]) + 0.5) * (x1 - x0) / n[0]
    gy = y0 + (np.arange(n[1]) + 0.5) * (y1 - y0) / n[1]
    X, Y = (a.ravel() for a in np.meshgrid(gx, gy))
    vx, vy, done = np.zeros(X.size), np.zeros(X.size), np.zeros(X.size, dtype=bool)
    for P, tri, _, v in frame.values():
        T = Triangulation(P[0], P[1], tri)
        ix = LinearTriInterpolator(T, v[0])(X, Y)
        iy = LinearTriInterpolator(T, v[1])(X, Y)
        inside = ~np.ma.getmaskarray(ix) & ~done
        vx[inside], vy[inside] = np.ma.getdata(ix)[inside], np.ma.getdata(iy)[inside]
        done |= inside
    return X[done], Y[done], vx[done], vy[done]


def figure_from_series(directory, times=None, figsize=(8.5, 3.0), levels=12, arrows=11):
    """Pressure and filtration velocity at three stored times, read from the files of a run.

    Parameters
    ----------
    directory : str or Path
        A run's output directory (holding ``series/``) or the series directory itself.
    times : sequence of three floats, optional
        Stored times [s] to draw (default: :func:`pick_times`).
    figsize : tuple of float
        Inches.
    levels : int
        About how many pressure contour levels (one set for the three panels).
    arrows : int
        Arrows per row (and about as many per column) of the regular arrow grid.

    Returns
    -------
    matplotlib.figure.Figure
        One panel per time (titled ``t = ... s``), the pressure colorbar in the unit of
        the series' JSON sidecar; attached to an Agg canvas, save it with
        :func:`skporo.io.save_figure`. Every value comes from the files on disk.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator
    from matplotlib.tri import Triangulation

    d, meta = read_metadata(directory)
    stored = meta["times"]
    idx = pick_times(stored, times)
    if len(idx) != 3:
        raise ValueError(f"times: expected three times, got {len(idx)}")
    fields = meta["fields"]
    for f in ("p", "v_flt"):
        if f not in fields:
            raise ValueError(f"{d}: the series has no field {f!r} (written fields: "
                             + ", ".join(k for k in fields if fields[k]["location"] ==
                                         "point") + "); add it to [output] fields")
    subdomains = meta["subdomains"]
    frames = [read_volume(d / meta["frames"][i]["volume"], subdomains) for i in idx]
    lines = [read_interface(d / meta["frames"][i]["interface"])
             if "interface" in meta["frames"][i] else [] for i in idx]

    p_all = np.concatenate([fr[k][2] for fr in frames for k in fr])
    lo, hi = float(p_all.min()), float(p_all.max())
    if hi - lo <= 1e-12 * max(1.0, abs(hi)):
        lo, hi = lo - 0.5, hi + 0.5
    lev = MaxNLocator(levels).tick_values(lo, hi)
    P_all = np.hstack([fr[k][0] for fr in frames for k in fr])
    bbox = [(P_all[c].min(), P_all[c].max()) for c in (0, 1)]
    width = bbox[0][1] - bbox[0][0]
    ny = max(1, round(arrows * (bbox[1][1] - bbox[1][0]) / width))
    grids = [_arrow_grid(fr, bbox, (arrows, ny)) for fr in frames]
    speeds = np.concatenate([np.hypot(g[2], g[3]) for g in grids])
    vref = float(np.percentile(speeds, 95)) if speeds.size else 0.0
    vf, vunit = _velocity_unit(fields["v_flt"]["unit"], vref)
    # one grid spacing (axes in mm) is the 95th percentile of the speeds of the three
    # panels: the few faster arrows (near the drained corners) are longer, none shortened
    vscale = (vref * vf) / (width * MM / arrows) if vref > 0 else 1.0

    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 3, sharex=True, sharey=True)
    cs = None
    for ax, i, fr, segs, g in zip(axes, idx, frames, lines, grids, strict=True):
        for name, (P, tri, p, _) in fr.items():
            T = Triangulation(P[0] * MM, P[1] * MM, tri)
            cs = ax.tricontourf(T, p, levels=lev, cmap="viridis", extend="neither")
            ax.text(bbox[0][0] * MM + 0.03 * width * MM, P[1].max() * MM - 0.03 * width * MM,
                    name, ha="left", va="top", fontsize=8, color="w", weight="bold",
                    zorder=5, bbox={"boxstyle": "round,pad=0.15", "fc": "k", "ec": "none",
                                    "alpha": 0.5})
        for s in segs:
            ax.plot(s[0] * MM, s[1] * MM, color="w", lw=1.6, solid_capstyle="butt")
            ax.plot(s[0] * MM, s[1] * MM, color="k", lw=0.7, ls=(0, (4, 2)))
        q = ax.quiver(g[0] * MM, g[1] * MM, g[2] * vf, g[3] * vf, angles="xy",
                      scale_units="xy", scale=vscale, color="w", edgecolor="k",
                      linewidth=0.3, width=0.007, pivot="mid")
        ax.set_title(f"t = {stored[i]:g} s", fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlim(bbox[0][0] * MM, bbox[0][1] * MM)
        ax.set_ylim(bbox[1][0] * MM, bbox[1][1] * MM)
        ax.set_xlabel("X [mm]", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0].set_ylabel("Y [mm]", fontsize=8)
    if vref > 0:
        key = _nice(vref * vf)
        axes[-1].quiverkey(q, 1.0, -0.13, key, f"$v_{{flt}}$: {key:g} {vunit}",
                           labelpos="E", coordinates="axes", fontproperties={"size": 7})
    cb = fig.colorbar(cs, ax=list(axes), shrink=0.9, pad=0.02)
    cb.set_label(f"pore pressure p [{fields['p']['unit']}]", fontsize=8)
    cb.ax.tick_params(labelsize=7)
    return fig


# -- command line ----------------------------------------------------------------------------
def main(argv=None) -> Path:
    """Run the run file and draw the figure from its output; returns the figure's path."""
    from skporo.io import check_output_file, figure_formats, save_figure
    from skporo.runfile import run_file

    ap = argparse.ArgumentParser(prog="python -m skporo.examples.own_problem_figure",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help="coarse, short run (mesh.n = 4, dt = 0.01 s, t_end = 0.05 s)")
    ap.add_argument("--output", metavar="DIR", default="own_problem_out",
                    help="output directory of the run (default: own_problem_out)")
    ap.add_argument("--figure", metavar="PATH", default=None,
                    help="the figure (default: own_problem.png in the output directory)")
    ap.add_argument("--quiet", action="store_true", help="no progress output")
    args = ap.parse_args(argv)
    out = Path(args.output)
    figure = Path(args.figure) if args.figure else out / "own_problem.png"
    if args.figure:   # before the solve; the default one's directory is made by the run
        check_output_file(figure, "figure", formats=figure_formats())
    result = run_file(RUN_FILE, quiet=args.quiet, output=out,
                      overrides=QUICK if args.quick else FULL)
    fig = figure_from_series(result.output_directory)
    save_figure(fig, figure)
    if figure.resolve().parent == result.output_directory.resolve():
        from skporo.io import record_files

        # listed in the output's manifest: a rerun may replace it (skporo wrote it)
        record_files(result.output_directory, "figure", [figure], "run")
    print(f"wrote {figure}")
    return figure


if __name__ == "__main__":
    main()
