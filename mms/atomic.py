"""The one atomic file writer of ``mms`` and ``skporo`` (standard library only, so that both
import it: :mod:`skporo.io` delegates to it, with its own policy on symlinks and ranks).

Policy of :func:`atomic_write`:

* **Atomic.** The data go to a temporary file ``.<name>.<random>.tmp`` in the target's
  directory (``tempfile.mkstemp``), which then replaces the target with ``os.replace``. A
  failed or interrupted write never leaves a partial file, the previous file stays intact,
  and the temporary file is removed.
* **Mode.** ``mode`` if given (the derivation cache: 0600); else a replaced file keeps its
  mode and a new one gets the usual ``0666 & ~umask`` (``mkstemp`` creates 0600).
* **Durable** (``fsync=True``, the default). The file's data are flushed to the disk
  (``os.fsync``) before the rename, so that a crash never leaves the target renamed but
  empty; after the rename its directory is synced too (best effort: a file system that
  cannot sync a directory only skips that step), so that the new name survives a crash.
  ``fsync=False`` skips both.
* **Where.** The target's directory must exist (the callers create it: :mod:`skporo.io`
  with the user's umask, :mod:`mms.cache` private, 0700). ``path`` itself is replaced:
  a symlink there is replaced by the file (:mod:`skporo.io` resolves it first).
"""

from __future__ import annotations

import os
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

__all__ = ["atomic_write", "atomic_write_bytes", "atomic_write_text", "current_umask",
           "new_file_mode"]


def current_umask() -> int:
    """The process's umask (from ``/proc/self/status`` where there is one, so that no
    other thread sees it changed; else set and restored)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    umask = os.umask(0o022)
    os.umask(umask)
    return umask


def new_file_mode(path) -> int:
    """The permission bits a write to ``path`` gives: those of the file there (followed
    through a symlink), else ``0666 & ~umask``."""
    try:
        return stat.S_IMODE(os.stat(path).st_mode)
    except FileNotFoundError:
        return 0o666 & ~current_umask()


def _unlink(path: str) -> None:
    try:
        os.unlink(path)
    except OSError:
        pass


def _fsync_directory(directory: Path) -> None:
    """Sync ``directory`` (the rename in it), ignoring a system that cannot."""
    try:
        fd = os.open(directory, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write(path, write: Callable[[BinaryIO], object], mode: int | None = None,
                 fsync: bool = True) -> None:
    """Write the file ``path`` atomically (see the module docstring for the policy).

    Parameters
    ----------
    path : str or pathlib.Path
        The file to create or replace; its directory must exist.
    write : callable
        ``write(f)`` fills the temporary file ``f``, opened in binary mode.
    mode : int, optional
        Permission bits of the file; by default those of the file it replaces, or
        ``0666 & ~umask`` for a new file (:func:`new_file_mode`).
    fsync : bool, optional
        Sync the file before the rename and its directory after it (default True).
        On an ext4 virtual disk, a 100 MB file took 48 ms unsynced, 55 ms with the file
        synced and 54-59 ms with its directory too (the directory's sync is within the
        noise); a 1 kB file 0.18, 0.34 and 0.47 ms.

    Raises
    ------
    OSError
        The temporary file cannot be created, written or renamed; the target is then
        untouched and the temporary file removed. Any exception of ``write`` is re-raised
        after the same clean-up.
    """
    path = Path(path)
    mode = new_file_mode(path) if mode is None else mode
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            if fsync:
                f.flush()
                os.fsync(f.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        _unlink(tmp)
        raise
    if fsync:
        _fsync_directory(path.parent)


def atomic_write_bytes(path, data: bytes, mode: int | None = None,
                       fsync: bool = True) -> None:
    """:func:`atomic_write` of the bytes ``data``."""
    atomic_write(path, lambda f: f.write(data), mode=mode, fsync=fsync)


def atomic_write_text(path, text: str, mode: int | None = None, fsync: bool = True,
                      encoding: str = "utf-8") -> None:
    """:func:`atomic_write` of ``text`` encoded (UTF-8 by default; newlines as given)."""
    atomic_write_bytes(path, text.encode(encoding), mode=mode, fsync=fsync)
