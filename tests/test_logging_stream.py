"""The command line's log handler writes to the ``sys.stderr`` of the moment a record is
emitted: a ``sys.stderr`` replaced and closed after ``configure_logging`` (a test's
capture, an embedding application) must not turn later log records into "--- Logging
error ---" tracebacks (seen in the full suite: an mms cache message after a skporo CLI
test had configured logging on its captured stream)."""

from __future__ import annotations

import io
import logging
import sys

import pytest

from skporo.progress import configure_logging


@pytest.fixture
def loggers():
    """The ``skporo`` and ``mms`` loggers restored after the test."""
    saved = {n: (lg.handlers[:], lg.level, lg.propagate)
             for n, lg in ((n, logging.getLogger(n)) for n in ("skporo", "mms"))}
    yield
    for n, (handlers, level, propagate) in saved.items():
        lg = logging.getLogger(n)
        lg.handlers[:] = handlers
        lg.setLevel(level)
        lg.propagate = propagate


def test_log_records_follow_the_current_stderr(monkeypatch, loggers):
    first = io.StringIO()
    monkeypatch.setattr(sys, "stderr", first)
    configure_logging()
    first.close()
    second = io.StringIO()
    monkeypatch.setattr(sys, "stderr", second)
    logging.getLogger("mms").info("cache: wrote x")
    logging.getLogger("skporo").warning("careful")
    assert second.getvalue() == "mms: cache: wrote x\nskporo: careful\n"
