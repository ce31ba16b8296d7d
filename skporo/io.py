"""Output files: atomic writes, checks of output paths before any long work, strict JSON.

Writer policy (:func:`atomic_write`): the data go to a temporary file in the target's
directory, which then replaces the target with ``os.replace`` (a failed or interrupted
write never leaves a partial file, and the previous file stays intact). Only regular
files are replaced: an existing directory, device, FIFO or socket at the path is refused
(``OSError``). A symlink is **followed**: its final target is replaced (its directory
receives the temporary file) and the link itself is kept; a symlink whose target is not
a regular file is refused like that target. Missing parent directories are created by
the writer; :func:`check_output_file` (used by the CLI before any solve) requires them.

In a distributed run (``mpirun``, :mod:`skporo.parallel`) every rank holds the same
solution, and only rank 0 writes (:func:`is_writer`): on the other ranks
:func:`atomic_write` does nothing and :func:`replace_directory` discards its directory.
"""

from __future__ import annotations

import errno
import json
import math
import os
import stat
import tempfile
from pathlib import Path

import numpy as np

_KINDS = ((stat.S_ISREG, "a regular file"), (stat.S_ISDIR, "a directory"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISSOCK, "a socket"))


def _kind(mode) -> str:
    return next((name for test, name in _KINDS if test(mode)), "not a regular file")


def _target(path, what="output file") -> Path:
    """The file a write to ``path`` replaces: symlinks resolved; ``OSError`` if it exists
    and is not a regular file."""
    path = Path(path)
    if str(path) in ("", "."):
        raise IsADirectoryError(f"{what} {str(path)!r} is a directory")
    real = Path(os.path.realpath(path))
    try:
        st = os.stat(real)
    except FileNotFoundError:
        return real
    if not stat.S_ISREG(st.st_mode):
        link = f" (symlink to {str(real)!r})" if os.path.islink(path) else ""
        err = IsADirectoryError if stat.S_ISDIR(st.st_mode) else OSError
        raise err(f"{what} {str(path)!r}{link} is {_kind(st.st_mode)}, not a regular file; "
                  "refusing to replace it")
    return real


def _probe_dir(directory: Path, what: str, path) -> None:
    """``OSError`` unless a file can be created in ``directory``."""
    try:
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=".skporo-probe-")
    except OSError as exc:
        raise PermissionError(f"{what} {str(path)!r}: cannot create files in "
                              f"{str(directory)!r} ({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(tmp)


def check_output_file(path, what="output file", formats=None) -> Path:
    """Check, before any long work, that :func:`atomic_write` can write ``path``: its
    (symlink-resolved) target is absent or a regular file, its directory exists and
    accepts new files, and (``formats``: allowed suffixes without the dot) its suffix is
    one of them. Raises ``OSError`` (``ValueError`` for a suffix) naming ``what``."""
    if path is None or str(path).strip() == "":
        raise ValueError(f"{what}: empty path")
    real = _target(path, what)
    if formats is not None:
        suffix = Path(path).suffix.lower().lstrip(".")
        if suffix not in formats:
            raise ValueError(f"{what} {str(path)!r}: " + (
                f"unsupported format {suffix!r}" if suffix else "no file suffix")
                + f"; use one of {', '.join('.' + f for f in sorted(formats))}")
    parent = real.parent
    if not parent.is_dir():
        raise FileNotFoundError(f"{what} {str(path)!r}: directory {str(parent)!r} does not "
                                "exist")
    _probe_dir(parent, what, path)
    return real


def _loops(path) -> bool:
    """Whether resolving ``path`` runs into a loop of symbolic links (ELOOP)."""
    try:
        os.stat(path)
    except OSError as exc:
        return exc.errno == errno.ELOOP
    return False


def check_output_dir(path, what="output directory") -> Path:
    """Check that ``path`` is an existing writable directory, or absent with a writable
    existing parent (it will be created). Raises ``OSError`` naming ``what``."""
    if path is None or str(path).strip() == "":
        raise ValueError(f"{what}: empty path")
    p = Path(path)
    if p.exists():
        st = os.stat(p)
        if not stat.S_ISDIR(st.st_mode):
            raise NotADirectoryError(f"{what} {str(path)!r} is {_kind(st.st_mode)}, not a "
                                     "directory")
        _probe_dir(p, what, path)
    else:
        if _loops(p):
            raise OSError(f"{what} {str(path)!r}: a loop of symbolic links")
        parent = Path(os.path.realpath(p)).parent
        if not parent.is_dir():
            raise FileNotFoundError(f"{what} {str(path)!r}: directory {str(parent)!r} does "
                                    "not exist")
        _probe_dir(parent, what, path)
    return p


def is_writer() -> bool:
    """Whether this process writes output files: always, except on the ranks other than
    0 of a run started by ``mpirun`` with several ranks."""
    from .parallel.mpi import launched_size, rank

    return launched_size() <= 1 or rank() == 0


def atomic_write(path, write) -> None:
    """Write a file atomically: ``write(f)`` fills a temporary binary file next to the
    target, which then replaces the target (see the module docstring for the policy on
    symlinks and non-regular files). A new file gets the usual ``0666 & ~umask``
    permissions, a replaced one keeps its mode. Nothing on a rank that is not the
    writer (:func:`is_writer`)."""
    if not is_writer():
        return
    real = _target(path)
    real.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=real.parent, prefix=f".{real.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        try:
            mode = stat.S_IMODE(os.stat(real).st_mode)
        except FileNotFoundError:
            umask = os.umask(0)
            os.umask(umask)
            mode = 0o666 & ~umask
        os.chmod(tmp, mode)   # mkstemp creates 0600
        os.replace(tmp, real)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically: :func:`atomic_write` (the one writer) with
    ``f.write(data)``."""
    atomic_write(path, lambda f: f.write(data))


def replace_directory(tmp, target) -> None:
    """Put the finished directory ``tmp`` at ``target``, replacing what is there (the old
    directory is moved aside first and restored if the swap fails), so that a reader
    sees either the previous output or the new one, never a mix."""
    import shutil

    tmp, target = Path(tmp), Path(target)
    if not is_writer():
        shutil.rmtree(tmp, ignore_errors=True)
        return
    if not target.exists():
        os.replace(tmp, target)
        return
    old = Path(tempfile.mkdtemp(dir=target.parent, prefix=f".{target.name}.old-"))
    os.replace(target, old)   # onto the empty directory just made
    try:
        os.replace(tmp, target)
    except BaseException:
        os.replace(old, target)
        raise
    shutil.rmtree(old, ignore_errors=True)


def jsonable(obj):
    """``obj`` with numpy scalars and arrays as Python numbers and lists, tuples as
    lists, and every non-finite float as ``None`` (JSON ``null``: strict JSON has no NaN
    or Infinity)."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_json(path, obj) -> None:
    """Strict JSON (non-finite numbers as ``null``), written atomically."""
    text = json.dumps(jsonable(obj), indent=2, allow_nan=False)
    atomic_write_bytes(path, (text + "\n").encode())


def save_figure(fig, path) -> None:
    """Save a matplotlib figure atomically (format from the suffix)."""
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format=Path(path).suffix.lstrip(".") or "png", dpi=130,
                bbox_inches="tight")
    atomic_write_bytes(path, buf.getvalue())


def figure_formats() -> set:
    """File suffixes matplotlib can write (``png``, ``pdf``, ``svg``, ...)."""
    from matplotlib.backend_bases import FigureCanvasBase

    return set(FigureCanvasBase.get_supported_filetypes())
