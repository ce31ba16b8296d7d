"""Progress of long runs and the library's logging.

The library logs to the ``skporo`` logger (Python :mod:`logging`; nothing is printed
unless the application configures logging, as the command line does with
:func:`configure_logging`). A time-stepping run shows a progress bar (``tqdm``) on
**stderr**, only when stderr is a terminal and the run asked for progress; elsewhere
(a log file, a pipe, CI) the same progress goes to the logger as a line every tenth of
the run, at level INFO, so logs hold no carriage returns and results on stdout stay
clean.
"""

from __future__ import annotations

import logging
import sys
import time

log = logging.getLogger("skporo")


class _StderrHandler(logging.StreamHandler):
    """A handler writing to whatever ``sys.stderr`` is when a record is emitted (not the
    stream of the moment it was configured: a replaced or closed ``sys.stderr``, as in
    a test's capture or an embedding application, must not end in a logging error)."""

    def __init__(self):
        super().__init__(sys.stderr)

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value):
        pass


def configure_logging(verbosity: int = 0, quiet: bool = False) -> None:
    """Log the ``skporo`` and ``mms`` loggers to stderr for a command-line run: info
    (what runs, progress lines when stderr is not a terminal) by default, warnings only
    with ``quiet``, debug with ``verbosity >= 1`` (``-v``)."""
    level = (logging.WARNING if quiet else
             logging.INFO if verbosity <= 0 else logging.DEBUG)
    handler = _StderrHandler()
    handler.setFormatter(logging.Formatter("%(name)s: %(message)s"))
    for name in ("skporo", "mms"):
        lg = logging.getLogger(name)
        lg.handlers[:] = [handler]
        lg.setLevel(level)
        lg.propagate = False


def _interactive(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


class Progress:
    """Progress over a run from ``0`` to ``total`` (simulated time [s], or a count).

    ``enabled=False``: nothing at all. Otherwise a ``tqdm`` bar on stderr with the
    elapsed time and an ETA if stderr is a terminal and ``tqdm`` is installed; else a
    log line (INFO, logger ``skporo``) at every tenth of ``total``. :meth:`update` takes
    the position reached and a short status (``"dt = 1e-3 s, Newton 3"``); :meth:`note`
    a message that must not be lost (a cut step), shown above the bar or logged as a
    warning; :meth:`close` ends the bar (also as a context manager).
    """

    def __init__(self, total: float, desc: str = "", enabled: bool = True,
                 unit: str = "s", stream=None):
        self.total, self.desc, self.enabled, self.unit = float(total), desc, enabled, unit
        self.stream = sys.stderr if stream is None else stream
        self.position, self._next_log, self._t0 = 0.0, 0.1, time.perf_counter()
        self._bar = None
        if enabled and _interactive(self.stream):
            try:
                from tqdm import tqdm
            except ImportError:
                tqdm = None
            if tqdm is not None:
                self._bar = tqdm(total=self.total, desc=desc, unit=unit, file=self.stream,
                                 dynamic_ncols=True, leave=True,
                                 bar_format="{desc} {percentage:3.0f}%|{bar}| "
                                            "{elapsed}<{remaining} {postfix}")

    def update(self, position: float, status: str = "") -> None:
        if not self.enabled:
            return
        position = min(float(position), self.total)
        if self._bar is not None:
            self._bar.update(position - self.position)
            if status:
                self._bar.set_postfix_str(status, refresh=False)
        elif self.total > 0 and position >= self._next_log * self.total * (1 - 1e-12):
            el = time.perf_counter() - self._t0
            frac = position / self.total
            eta = el * (1 - frac) / frac if frac > 0 else float("nan")
            log.info("%s %3.0f %% (%.4g of %.4g %s), %.0f s elapsed, ETA %.0f s%s",
                     self.desc, 100 * frac, position, self.total, self.unit, el, eta,
                     f", {status}" if status else "")
            while self._next_log * self.total <= position * (1 + 1e-12):
                self._next_log += 0.1
        self.position = position

    def note(self, message: str) -> None:
        if self._bar is not None:
            self._bar.write(message, file=self.stream)
        log.warning(message) if self._bar is None else log.info(message)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
