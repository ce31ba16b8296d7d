"""The convergence figure (:mod:`skporo.post.figures`) and the results table
(:func:`skporo.studies.verification.format_table`).

Most tests use small synthetic studies (errors ``c (h/L)^k`` with a wobble, so that
pair rates differ from the fit); one runs a real 2-level study at n = 2, 4.
"""

from __future__ import annotations

import csv
import io
import math

import numpy as np
import pytest
from matplotlib.mathtext import MathTextParser

from skporo.studies.verification import (
    TABLE_FORMATS,
    Level,
    StudyResult,
    figure,
    format_table,
    plot_study,
    rates,
    run_study,
)

#: field -> (L2 order, H1 order or None, constant); p_A and p_B nearly coincide
ORDERS = {"u_s": (3, 2, 0.1), "v_f_A": (1.5, 0.5, 3.0), "v_f_B": (1.5, 0.5, 5.0),
          "p_A": (2, 1, 0.4), "p_B": (2, 1, 0.401), "iota": (2, None, 1.0)}
LEVELS = {2: (8, 16), 3: (8, 16, 32), 5: (8, 16, 32, 64, 128)}


def fake_study(ns, L=1e-2) -> StudyResult:
    """A complete study on levels ``ns`` with synthetic errors."""
    levels = []
    for n in ns:
        h = L / n
        wobble = 1 + 0.05 * math.sin(n)
        errs = {}
        for f, (k2, k1, c) in ORDERS.items():
            errs[f] = {"L2": c * (h / L) ** k2 * wobble}
            if k1 is not None:
                errs[f]["H1"] = 3 * c * (h / L) ** k1 / wobble
        levels.append(Level(n=n, h=h, dofs=30 * n * n + 7, errors=errs,
                            newton_iterations=[2, 3], wall_s=0.01 * n))
    res = StudyResult("fake-case", 1e-3, 0.01, levels=levels, complete=True)
    res.rates = rates(levels)
    return res


def _axes(fig):
    """The panels (in the figure's subfigures), left to right."""
    axes = list(fig.axes)                       # in creation order
    boxes = [ax.get_window_extent() for ax in axes]
    assert all(a.x1 <= b.x0 for a, b in zip(boxes, boxes[1:], strict=False))
    return axes


def _dashes(line):
    """A line's dash pattern (``get_linestyle`` names every custom pattern '--')."""
    return str(line._unscaled_dash_pattern)


def _drawn_tick_labels(axis, renderer):
    """(text, window extent, location) of every tick label the axis draws."""
    lo, hi = sorted(axis.get_view_interval())
    out = []
    for tick in axis.get_major_ticks() + axis.get_minor_ticks():
        lab = tick.label1
        if lab.get_visible() and lab.get_text() and lo <= tick.get_loc() <= hi:
            out.append((lab.get_text(), lab.get_window_extent(renderer), tick.get_loc()))
    return out


def _overlap(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def _rendered(fig):
    fig.canvas.draw()
    return fig.canvas.get_renderer()


@pytest.fixture(scope="module", params=sorted(LEVELS), ids=lambda k: f"{k}-levels")
def drawn(request):
    res = fake_study(LEVELS[request.param])
    fig = figure(res)
    return res, fig, _rendered(fig)


def test_tick_labels_do_not_overlap(drawn):
    res, fig, renderer = drawn
    axes = _axes(fig)
    assert len(axes) == 2
    for ax in axes:
        for axis in (ax.xaxis, ax.yaxis):
            labels = _drawn_tick_labels(axis, renderer)
            assert len(labels) >= 2, (axis.axis_name, labels)
            for i, (ta, a, _) in enumerate(labels):
                for tb, b, _ in labels[i + 1:]:
                    assert not _overlap(a, b), (axis.axis_name, ta, tb)


def test_x_ticks_are_the_levels_and_minor_ticks_off(drawn):
    res, fig, renderer = drawn
    h_mm = sorted(lv.h * 1e3 for lv in res.levels)
    for ax in _axes(fig):
        locs = [loc for _, _, loc in _drawn_tick_labels(ax.xaxis, renderer)]
        np.testing.assert_allclose(sorted(locs), h_mm, rtol=1e-12)
        assert len(ax.xaxis.get_minorticklocs()) == 0


def test_panels_and_their_labels_do_not_collide(drawn):
    _, fig, renderer = drawn
    left, right = _axes(fig)
    assert not _overlap(left.get_tightbbox(renderer), right.get_tightbbox(renderer))
    assert not _overlap(right.yaxis.label.get_window_extent(renderer),
                        left.get_tightbbox(renderer))
    fig_box = fig.bbox
    for ax in (left, right):       # nothing drawn outside the figure
        box = ax.get_tightbbox(renderer)
        assert box.x0 >= fig_box.x0 - 1 and box.x1 <= fig_box.x1 + 1


def test_reference_slopes_are_typeset(drawn):
    _, fig, renderer = drawn
    left, right = _axes(fig)
    for ax, orders in ((left, (3, 2)), (right, (2, 1))):
        texts = {t.get_text(): t for t in ax.texts}
        assert set(texts) == {f"$h^{{{k}}}$" for k in orders}
        boxes = [t.get_window_extent(renderer) for t in texts.values()]
        assert not _overlap(*boxes)
        for text in texts:              # valid mathtext: drawn as h with a superscript
            MathTextParser("path").parse(text)


def _legend_texts(ax):
    """The texts and the legend of a panel (its subfigure's only legend)."""
    legends = ax.figure.legends
    assert len(legends) == 1
    return [t.get_text() for t in legends[0].get_texts()], legends[0]


def test_legend_says_fitted_rate_with_the_study_numbers(drawn):
    res, fig, _ = drawn
    for ax, norm in zip(_axes(fig), ("L2", "H1"), strict=True):
        texts, legend = _legend_texts(ax)
        fields = [f for f in res.levels[0].errors if norm in res.levels[0].errors[f]]
        assert len(texts) == len(fields)
        for f, text in zip(fields, texts, strict=True):
            fit = res.rates[f][norm]["fit"]
            assert text.endswith(f", fitted rate {fit:.2f}"), (text, fit)
            assert text.startswith("$") and "_" not in text.split("$")[2]
        handles = legend.legend_handles
        for style in (lambda h: h.get_marker(), _dashes):   # every field drawn differently
            assert len({style(h) for h in handles}) == len(handles)


def test_overlapping_fields_stay_distinguishable(drawn):
    """p_A and p_B errors differ by 0.25 %: their lines differ in marker, line style
    and marker fill."""
    _, fig, _ = drawn
    ax = _axes(fig)[0]
    lines = {ln.get_label().split(",")[0]: ln for ln in ax.get_lines()}
    a, b = lines["$p_A$"], lines["$p_B$"]
    assert a.get_marker() != b.get_marker()
    assert _dashes(a) != _dashes(b)
    assert (a.get_markerfacecolor() == "none") != (b.get_markerfacecolor() == "none")


def test_many_levels_narrow_figure_still_readable():
    """Nine levels in a narrow figure: the labels are rotated or thinned, never overlap."""
    from skporo.post.figures import convergence_figure

    res = fake_study(tuple(4 * 2 ** i for i in range(9)))
    errors = {f: {q: [lv.errors[f][q] for lv in res.levels] for q in d}
              for f, d in res.levels[0].errors.items()}
    fig = convergence_figure([lv.h for lv in res.levels], errors, figsize=(4.0, 3.0))
    renderer = _rendered(fig)
    for ax in _axes(fig):
        labels = _drawn_tick_labels(ax.xaxis, renderer)
        assert len(labels) >= 4
        assert not any(_overlap(a, b) for i, (_, a, _) in enumerate(labels)
                       for _, b, _ in labels[i + 1:])


def test_missing_error_is_skipped_not_fatal():
    res = fake_study(LEVELS[3])
    res.levels[1].errors["p_A"]["L2"] = None          # a failed norm (JSON null)
    res.rates = rates(res.levels)
    fig = figure(res)
    _rendered(fig)
    line = next(ln for ln in _axes(fig)[0].get_lines()
                if ln.get_label().startswith("$p_A$"))
    assert len(line.get_xdata()) == 2
    assert "fitted rate n/a" in line.get_label()
    row = next(r for r in csv.reader(io.StringIO(format_table(res, "csv")))
               if r[:2] == ["p_A", "L2"])
    assert math.isnan(float(row[4])) and math.isnan(float(row[3])) and row[2] != "nan"


@pytest.mark.parametrize("suffix,magic", [(".png", b"\x89PNG"), (".pdf", b"%PDF")])
def test_plot_study_writes_png_and_pdf(tmp_path, suffix, magic):
    path = tmp_path / f"conv{suffix}"
    plot_study(fake_study(LEVELS[2]), path)
    assert path.read_bytes()[:4] == magic
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]   # atomic: no temp


# -- the table ---------------------------------------------------------------------------
def _expected(res):
    """(field, norm) -> (errors, pair rates, fit) straight from the study."""
    return {(f, q): ([lv.errors[f][q] for lv in res.levels], res.rates[f][q]["pairs"],
                     res.rates[f][q]["fit"])
            for f, d in res.levels[0].errors.items() for q in d}


@pytest.mark.parametrize("k", sorted(LEVELS))
def test_csv_parses_back_to_the_study_numbers(k):
    res = fake_study(LEVELS[k])
    rows = list(csv.reader(io.StringIO(format_table(res, "csv"))))
    ns = [lv.n for lv in res.levels]
    assert rows[0][:3] == ["field", "norm", f"e_n{ns[0]}"] and rows[0][-1] == "fit"
    assert len(rows[0]) == 2 + 2 * k
    assert [float(v) for v in rows[1][2::2]] == [lv.h for lv in res.levels]
    assert [int(v) for v in rows[2][2::2]] == [lv.dofs for lv in res.levels]
    expected = _expected(res)
    body = {(r[0], r[1]): r[2:] for r in rows[3:]}
    assert body.keys() == expected.keys() and len(rows) == 3 + len(expected)
    for key, (errs, pairs, fit) in expected.items():
        cells = body[key]
        assert [float(c) for c in cells[0:-1:2]] == errs
        assert [float(c) for c in cells[1:-1:2]] == pairs
        assert float(cells[-1]) == fit


@pytest.mark.parametrize("k", sorted(LEVELS))
def test_markdown_rows_and_numbers(k):
    res = fake_study(LEVELS[k])
    text = format_table(res, "markdown")
    rows = [ln for ln in text.splitlines() if ln.startswith("|")]
    expected = _expected(res)
    assert len(rows) == 2 + 2 + len(expected)      # header, alignment, h, dofs, fields
    cells = [[c.strip() for c in r.strip("|").split("|")] for r in rows]
    assert all(len(c) == 2 + 2 * k for c in cells)
    assert set(cells[1]) <= {":--", "--:"}
    for r in cells[4:]:
        errs, pairs, fit = expected[(r[0], r[1])]
        np.testing.assert_allclose([float(c) for c in r[2:-1:2]], errs, rtol=5.1e-3)
        np.testing.assert_allclose([float(c) for c in r[3:-1:2]], pairs, atol=5.1e-3)
        assert abs(float(r[-1]) - fit) <= 5.1e-3


@pytest.mark.parametrize("k", sorted(LEVELS))
def test_text_is_compact_one_row_per_field_and_norm(k):
    res = fake_study(LEVELS[k])
    lines = format_table(res).splitlines()
    assert max(len(ln) for ln in lines) <= 100
    expected = _expected(res)
    body = [ln.split() for ln in lines if ln.split()[:2] and tuple(ln.split()[:2]) in expected]
    assert len(body) == len(expected)
    for parts in body:
        errs, pairs, fit = expected[(parts[0], parts[1])]
        assert len(parts) == 2 + 2 * k
        np.testing.assert_allclose([float(c) for c in parts[2:-1:2]], errs, rtol=5.1e-3)
        np.testing.assert_allclose([float(c) for c in parts[3:-1:2]], pairs, atol=5.1e-3)
        assert "(" not in " ".join(parts)           # rates in their own columns
    assert sum(ln.startswith("timing n = ") for ln in lines) == k


def test_unknown_format_is_refused():
    with pytest.raises(ValueError, match="fmt = 'latex'; expected one of text, markdown"):
        format_table(fake_study(LEVELS[2]), "latex")
    assert TABLE_FORMATS == ("text", "markdown", "csv")


def test_real_two_level_study_table_and_figure(paper_case, tmp_path):
    """A real study at n = 2, 4 (two BDF2 steps): the table's numbers are the study's
    and the figure is drawn without overlapping labels."""
    res = run_study(paper_case, (2, 4), dt=1e-3, t_end=2e-3, progress=False)
    rows = list(csv.reader(io.StringIO(format_table(res, "csv"))))
    body = {(r[0], r[1]): r[2:] for r in rows[3:]}
    for (f, q), (errs, pairs, fit) in _expected(res).items():
        assert [float(c) for c in body[(f, q)][0::2][:2]] == errs
        assert float(body[(f, q)][1]) == pairs[0] and float(body[(f, q)][-1]) == fit
    fig = figure(res)
    renderer = _rendered(fig)
    for ax in _axes(fig):
        for axis in (ax.xaxis, ax.yaxis):
            labels = _drawn_tick_labels(axis, renderer)
            assert len(labels) >= 2
            assert not any(_overlap(a, b) for i, (_, a, _) in enumerate(labels)
                           for _, b, _ in labels[i + 1:])
    plot_study(res, tmp_path / "real.pdf")
    assert (tmp_path / "real.pdf").read_bytes()[:4] == b"%PDF"
