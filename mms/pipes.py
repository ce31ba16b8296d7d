"""Standard output into a closed pipe (``mms list | head``, ``skporo mms | head``).

When the reader of a pipe exits early, the next write to it raises ``BrokenPipeError``.
A command line should then stop writing to standard output *quietly* and carry on with
its other work (a study still writes its JSON and figures): :func:`quiet_broken_pipe`
wraps ``sys.stdout`` for the duration of a command so that, once the pipe is gone, the
rest of standard output goes to ``os.devnull`` (the recipe of Python's ``signal``
documentation, applied at the first broken write instead of killing the process).
"""

from __future__ import annotations

import contextlib
import os
import sys


class _Guard:
    """A text stream that forwards to ``stream`` until its pipe breaks, then to
    ``os.devnull`` (file descriptor 1 is pointed there, so that the interpreter's final
    flush finds no broken pipe either)."""

    def __init__(self, stream):
        self._stream = stream
        self.broken = False

    def _reader_gone(self) -> None:
        self.broken = True
        try:
            fd = os.open(os.devnull, os.O_WRONLY)
            os.dup2(fd, self._stream.fileno())
            os.close(fd)
        except (OSError, ValueError, AttributeError):
            pass

    def write(self, text):
        if self.broken:
            return len(text)
        try:
            return self._stream.write(text)
        except BrokenPipeError:
            self._reader_gone()
            return len(text)

    def flush(self):
        if self.broken:
            return
        try:
            self._stream.flush()
        except BrokenPipeError:
            self._reader_gone()

    def __getattr__(self, name):
        return getattr(self._stream, name)


@contextlib.contextmanager
def quiet_broken_pipe():
    """Within the block, ``sys.stdout`` survives a reader that went away (see the module
    docstring); the previous ``sys.stdout`` is restored afterwards."""
    previous = sys.stdout
    guard = _Guard(previous)
    sys.stdout = guard
    try:
        yield guard
    finally:
        guard.flush()
        if sys.stdout is guard:
            sys.stdout = previous
