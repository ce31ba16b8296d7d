"""The own-problem figure (issue 14, "Measured"): from the run file to a figure drawn from
the files the run wrote, not from the in-memory result."""

from __future__ import annotations

import csv
import json
import shutil

import meshio
import numpy as np
import pytest
from matplotlib.contour import ContourSet
from matplotlib.quiver import Quiver
from matplotlib.tri import LinearTriInterpolator, Triangulation

from skporo.examples.own_problem_figure import figure_from_series, main, read_volume

QUICK_TIMES = [0.02, 0.03, 0.05]   # the stored times the quick mode draws (not t = 0)


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    """The quick mode (``python -m skporo.examples.own_problem_figure --quick``) into a
    fresh directory; its figure at the default place."""
    d = tmp_path_factory.mktemp("own-figure") / "run"
    figure = main(["--quick", "--quiet", "--output", str(d)])
    assert figure == d / "own_problem.png"
    return d


def panels(fig):
    return [ax for ax in fig.axes if ax.get_title()]


def levels(fig):
    sets = [c for ax in panels(fig) for c in ax.collections if isinstance(c, ContourSet)]
    assert sets
    lev = [tuple(c.levels) for c in sets]
    assert len(set(lev)) == 1   # one colour scale for every panel and subdomain
    return np.array(lev[0])


def arrows(ax):
    (q,) = [c for c in ax.collections if isinstance(c, Quiver)]
    return np.hypot(q.U, q.V)


def frame_path(directory, t):
    meta = json.loads((directory / "series" / "series.json").read_text())
    i = meta["times"].index(t)
    return directory / "series" / meta["frames"][i]["volume"]


def scale_on_disk(path, field, factor):
    m = meshio.read(path)
    m.point_data[field] = m.point_data[field] * factor
    meshio.write(path, m, file_format="vtu")


def test_png_written_in_the_output_directory(out):
    png = out / "own_problem.png"
    assert png.is_file()
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "summary.json").is_file()   # still a run's output directory


def test_three_panels_titled_with_the_stored_times(out):
    meta = json.loads((out / "series" / "series.json").read_text())
    assert meta["times"] == [0.0] + QUICK_TIMES
    fig = figure_from_series(out)
    titles = [ax.get_title() for ax in panels(fig)]
    assert titles == [f"t = {t:g} s" for t in QUICK_TIMES]
    labels = [ax.get_ylabel() for ax in fig.axes if ax not in panels(fig)]
    assert any("[Pa]" in s for s in labels)   # the colorbar, with the sidecar's unit
    for ax in panels(fig):
        assert arrows(ax).size > 20 and ax.lines   # arrows and the interface line
    chosen = figure_from_series(out / "series", times=[0.0, 0.03, 0.05])
    assert [ax.get_title() for ax in panels(chosen)] == ["t = 0 s", "t = 0.03 s",
                                                         "t = 0.05 s"]
    with pytest.raises(ValueError, match="not a stored time"):
        figure_from_series(out, times=[0.02, 0.03, 0.04])


def test_values_are_read_from_the_files(out, tmp_path):
    """Scaling one frame's ``p`` and ``v_flt`` on disk changes the figure accordingly."""
    d = tmp_path / "copy"
    shutil.copytree(out, d)
    path = frame_path(d, QUICK_TIMES[-1])
    p = meshio.read(path).point_data["p"]
    assert p.min() < 0 < p.max()
    fig = figure_from_series(d)
    lev0 = levels(fig)
    assert lev0[0] <= p.min() and lev0[-1] >= p.max() and lev0[-1] < 10 * p.max()
    a0 = [arrows(ax) for ax in panels(fig)]

    scale_on_disk(path, "p", 10.0)
    scale_on_disk(path, "v_flt", 3.0)
    fig = figure_from_series(d)
    lev1 = levels(fig)
    assert lev1[0] <= 10 * p.min() < lev0[0] and lev1[-1] >= 10 * p.max() > lev0[-1]
    a1 = [arrows(ax) for ax in panels(fig)]
    np.testing.assert_allclose(a1[2], 3 * a0[2], rtol=1e-12)   # same display unit
    np.testing.assert_allclose(a1[0], a0[0], rtol=1e-12)


def test_read_values_match_the_point_samples(out):
    """The frames read back (P2 nodes, each triangle split in four) give the pressure the
    run sampled at the points of ``points_centres.csv`` (the P1 field, exactly)."""
    meta = json.loads((out / "series" / "series.json").read_text())
    with open(out / "points_centres.csv") as f:
        rows = list(csv.DictReader(f))
    for row in rows:
        t, X, Y = float(row["t [s]"]), float(row["X [m]"]), float(row["Y [m]"])
        frame = read_volume(frame_path(out, t), meta["subdomains"])
        sub = "A" if Y < 8e-3 else "B"
        P, tri, p, _ = frame[sub]
        got = float(LinearTriInterpolator(Triangulation(P[0], P[1], tri), p)(X, Y))
        assert got == pytest.approx(float(row["p [Pa]"]), rel=1e-9, abs=1e-9 * np.ptp(p))
