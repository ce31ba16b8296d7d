"""Progress and logging (issue #14): a bar on a terminal only, log lines elsewhere."""

from __future__ import annotations

import io
import logging

from skporo.progress import Progress, configure_logging


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_not_a_terminal_logs_lines_with_eta_and_no_carriage_returns(caplog):
    stream = io.StringIO()
    with caplog.at_level(logging.INFO, logger="skporo"):
        with Progress(1.0, "mms n = 8", stream=stream) as p:
            for k in range(1, 101):
                p.update(k / 100, f"Newton {k % 4}")
    assert stream.getvalue() == ""                       # nothing on the stream itself
    lines = [r.getMessage() for r in caplog.records if r.name == "skporo"]
    assert len(lines) == 10, lines                       # one per tenth
    assert all("ETA" in m and "\r" not in m for m in lines)
    assert lines[-1].startswith("mms n = 8 100 %")


def test_terminal_gets_a_bar_and_notes_above_it():
    stream = _Terminal()
    with Progress(2.0, "run", stream=stream) as p:
        p.update(1.0, "dt = 1e-3 s")
        p.note("step 3: Newton failed, cutting the step")
        p.update(2.0)
    out = stream.getvalue()
    assert "100%" in out and "run" in out
    assert "step 3: Newton failed" in out


def test_disabled_is_silent(caplog):
    stream = _Terminal()
    with caplog.at_level(logging.DEBUG, logger="skporo"):
        p = Progress(1.0, "x", enabled=False, stream=stream)
        p.update(0.5)
        p.update(1.0)
        p.close()
    assert stream.getvalue() == "" and not caplog.records


def test_configure_logging_levels():
    saved = {n: (lg.handlers[:], lg.level, lg.propagate)
             for n in ("skporo", "mms") for lg in [logging.getLogger(n)]}
    try:
        _check_levels()
    finally:                                # other tests' caplog needs propagation
        for n, (h, level, prop) in saved.items():
            lg = logging.getLogger(n)
            lg.handlers[:], lg.level, lg.propagate = h, level, prop


def _check_levels():
    configure_logging(quiet=True)
    assert logging.getLogger("skporo").level == logging.WARNING
    configure_logging()
    assert logging.getLogger("mms").level == logging.INFO
    configure_logging(verbosity=1)
    assert logging.getLogger("skporo").level == logging.DEBUG
    assert not logging.getLogger("skporo").propagate
