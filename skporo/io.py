"""Output files: atomic writes, checks of output paths before any long work, strict JSON.

Writer policy (:func:`atomic_write`, which delegates to the one writer of ``mms`` and
``skporo``, :func:`mms.atomic.atomic_write`): the data go to a temporary file in the
target's directory, synced to the disk, which then replaces the target with
``os.replace`` (a failed or interrupted write never leaves a partial file, and the
previous file stays intact); the directory is synced after the rename. Only regular
files are replaced: an existing directory, device, FIFO or socket at the path is refused
(``OSError``). A symlink is **followed**: its final target is replaced (its directory
receives the temporary file) and the link itself is kept; a symlink whose target is not
a regular file is refused like that target. Missing parent directories are created by
the writer; :func:`check_output_file` (used by the CLI before any solve) requires them.

In a distributed run (``mpirun``, :mod:`skporo.parallel`) every rank holds the same
solution, and only rank 0 writes (:func:`is_writer`): on the other ranks
:func:`atomic_write` does nothing and :func:`replace_directory` discards its directory.

Output directories and their manifest: every directory skporo writes as a whole (a run's
output, a series) or fills file by file (``--vtu``) holds :data:`MANIFEST`
(``skporo-manifest.json``), the list of every file skporo wrote there with its size and
SHA-256 (:func:`write_manifest`, :func:`record_files`). An existing directory is replaced
only if every entry in it (recursively) is in its manifest with the same size and digest
(:func:`check_own_directory`): a file skporo did not write (a user's ``thesis.tex``, a
``notes.txt`` added to an earlier output), a modified one (an edited CSV), a symlink or
a foreign subdirectory makes it refuse with one line naming the directory and the first
such entry, and nothing is deleted. In a directory filled file by file, a file is
overwritten or removed only if it is in the manifest, unchanged (:func:`check_own_files`);
other files are left alone. New directories get the user's umask (``0777 & ~umask``,
:func:`make_temp_dir`).
"""

from __future__ import annotations

import errno
import hashlib
import json
import math
import os
import stat
import tempfile
from pathlib import Path, PurePosixPath

import numpy as np

from mms.atomic import atomic_write as _atomic_write
from mms.atomic import current_umask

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
    _atomic_write(real, write)


def atomic_write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically: :func:`atomic_write` (the one writer) with
    ``f.write(data)``."""
    atomic_write(path, lambda f: f.write(data))


def replace_directory(tmp, target, what="output directory") -> None:
    """Put the finished directory ``tmp`` at ``target``, replacing what is there (the old
    directory is moved aside first and restored if the swap fails), so that a reader
    sees either the previous output or the new one, never a mix. An existing ``target``
    is checked first (:func:`check_own_directory`, naming ``what``): it is replaced only
    if it holds nothing but files skporo wrote, unchanged."""
    import shutil

    tmp, target = Path(tmp), Path(target)
    if not is_writer():
        shutil.rmtree(tmp, ignore_errors=True)
        return
    if os.path.lexists(target):
        check_own_directory(target, what)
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


# -- the manifest of an output directory -----------------------------------------------------
#: The file listing what skporo wrote in an output directory (see the module docstring).
MANIFEST = "skporo-manifest.json"
#: Its ``format``.
MANIFEST_FORMAT = "skporo-manifest"
_REFUSE = "(move it, or choose another directory)"


def make_temp_dir(parent, prefix) -> Path:
    """A new, empty directory in ``parent`` (``tempfile.mkdtemp``) with the mode a
    directory made by the user gets, ``0777 & ~umask`` (``mkdtemp`` makes it 0700): the
    directory that becomes an output directory."""
    tmp = Path(tempfile.mkdtemp(dir=parent, prefix=prefix))
    os.chmod(tmp, 0o777 & ~current_umask())
    return tmp


def file_record(path) -> dict:
    """``{"size": bytes, "sha256": hex digest}`` of a regular file."""
    h = hashlib.sha256()
    size = 0
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
            size += len(chunk)
    return {"size": size, "sha256": h.hexdigest()}


def _walk(directory: Path, rel: PurePosixPath = PurePosixPath(".")):  # noqa: B008 (immutable)
    """``(relative path, os.DirEntry)`` of every entry under ``directory``, sorted by name,
    a directory before its content; symlinks are not followed."""
    for entry in sorted(os.scandir(directory / rel), key=lambda e: e.name):
        r = rel / entry.name
        yield r, entry
        if entry.is_dir(follow_symlinks=False):
            yield from _walk(directory, r)


def write_manifest(directory, kind: str) -> dict:
    """Write :data:`MANIFEST` into ``directory``, which skporo has just filled: every
    regular file and subdirectory under it, each file with its size and SHA-256. ``kind``
    (``"run"``, ``"series"``, ...) is for the reader. Returns the manifest."""
    d = Path(directory)
    files, dirs = {}, []
    for rel, entry in _walk(d):
        if entry.is_dir(follow_symlinks=False):
            dirs.append(str(rel))
        elif entry.is_file(follow_symlinks=False) and str(rel) != MANIFEST:
            files[str(rel)] = file_record(entry.path)
    man = {"format": MANIFEST_FORMAT, "version": 1, "kind": kind, "files": files,
           "directories": dirs}
    write_json(d / MANIFEST, man)
    return man


def read_manifest(directory, what="output directory", path=None):
    """The manifest of ``directory`` (``None`` if it has none); ``FileExistsError`` naming
    ``what`` if :data:`MANIFEST` is there but is not a manifest skporo wrote."""
    m = Path(directory) / MANIFEST
    if not os.path.lexists(m):
        return None
    shown = str(path if path is not None else directory)
    try:
        if m.is_symlink() or not m.is_file():
            raise ValueError("not a regular file")
        man = json.loads(m.read_text())
        if not isinstance(man, dict) or man.get("format") != MANIFEST_FORMAT:
            raise ValueError(f"no format = {MANIFEST_FORMAT!r}")
        files, dirs = man.get("files"), man.get("directories", [])
        if not isinstance(files, dict) or not isinstance(dirs, list) or not all(
                isinstance(v, dict) for v in files.values()):
            raise ValueError("no files table")
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise FileExistsError(f"{what} {shown!r}: holds {MANIFEST!r}, which is not a "
                              f"manifest skporo wrote ({exc}); refusing to use it "
                              f"{_REFUSE}") from None
    return man


def _matches(entry, rec) -> bool:
    """Whether the file ``entry`` has the size and digest of the manifest record ``rec``
    (or of the one it replaces while a file is being rewritten, ``rec["before"]``)."""
    recs = [rec] + ([rec["before"]] if isinstance(rec.get("before"), dict) else [])
    size = entry.stat(follow_symlinks=False).st_size
    if not any(r.get("size") == size for r in recs):
        return False
    digest = file_record(entry.path)["sha256"]
    return any(r.get("size") == size and r.get("sha256") == digest for r in recs)


def _check_entry(entry, name, rec, what, path, action) -> None:
    """``FileExistsError`` unless the entry ``name`` (an ``os.DirEntry``) is a regular file
    with the size and digest of its manifest record ``rec`` (``None``: not listed)."""
    if entry.is_symlink() or not entry.is_file(follow_symlinks=False) or rec is None:
        shown = name + "/" if entry.is_dir(follow_symlinks=False) else name
        raise FileExistsError(f"{what} {str(path)!r}: holds {shown!r}, which skporo did "
                              f"not write; refusing to {action} {_REFUSE}")
    if not _matches(entry, rec):
        raise FileExistsError(f"{what} {str(path)!r}: holds {name!r}, which was changed "
                              f"after skporo wrote it; refusing to {action} {_REFUSE}")


def _own_manifest(path, what):
    """``(real directory or None if absent, manifest or an empty one)``."""
    empty = {"format": MANIFEST_FORMAT, "version": 1, "files": {}, "directories": []}
    if not os.path.lexists(path):
        return None, empty
    real = Path(os.path.realpath(path))
    if not real.is_dir():
        raise NotADirectoryError(f"{what} {str(path)!r} is not a directory")
    return real, read_manifest(real, what, path) or empty


def check_own_directory(path, what="output directory", action="replace it") -> dict:
    """Check that skporo may replace ``path`` as a whole: it is absent, empty, or every
    entry under it (recursively) is listed in its :data:`MANIFEST`, each file with the
    size and SHA-256 recorded there.

    Returns the manifest (``{"files": {}, "directories": []}`` for an absent or empty
    directory). Raises ``FileExistsError`` naming ``what``, the directory and the first
    entry (in name order) that skporo did not write or that changed since, and
    ``NotADirectoryError`` if ``path`` is not a directory; nothing is touched."""
    real, man = _own_manifest(path, what)
    if real is None:
        return man
    files, dirs = man["files"], set(man.get("directories", []))
    for rel, entry in _walk(real):
        name = str(rel)
        if name == MANIFEST:
            continue
        if entry.is_dir(follow_symlinks=False) and not entry.is_symlink() and name in dirs:
            continue
        _check_entry(entry, name, files.get(name), what, path, action)
    return man


def check_own_files(path, touched, what="output directory", action="overwrite it") -> dict:
    """Check that skporo may overwrite or remove the files of the directory ``path``
    (which may hold other files: they are left alone) for which ``touched(name,
    record)`` is true (``record``: the manifest's, or ``None``): each is listed in its
    :data:`MANIFEST` with the same size and SHA-256. Returns the manifest; raises like
    :func:`check_own_directory`."""
    real, man = _own_manifest(path, what)
    if real is None:
        return man
    for entry in sorted(os.scandir(real), key=lambda e: e.name):
        rec = man["files"].get(entry.name)
        if entry.name != MANIFEST and touched(entry.name, rec):
            _check_entry(entry, entry.name, rec, what, path, action)
    return man


def record_files(directory, group: str, written, kind: str) -> None:
    """Update the manifest of ``directory``, which skporo fills file by file (``--vtu``):
    the files ``written`` (paths in it, just written) replace the earlier files of
    ``group`` (a prefix: one level, one ``mu_S``); those earlier files that were not
    written again are deleted (they are listed in the manifest, so skporo wrote them), so
    that no stale frame of an earlier output stays beside the new ones. Call
    :func:`check_own_files` first. Nothing on a rank that is not the writer."""
    if not is_writer():
        return
    d = Path(directory)
    man = read_manifest(d) or {"format": MANIFEST_FORMAT, "version": 1, "kind": kind,
                               "files": {}, "directories": []}
    names = {Path(p).name for p in written}
    for name, rec in list(man["files"].items()):
        if rec.get("group") == group and name not in names:
            stale = d / name
            if "/" not in name and name not in ("", ".", "..") and stale.is_file() \
                    and not stale.is_symlink():
                stale.unlink()
            del man["files"][name]
    for name in names:
        man["files"][name] = {**file_record(d / name), "group": group}
    write_json(d / MANIFEST, man)


def announce_files(directory, group: str, pending: dict, kind: str) -> None:
    """Before overwriting files of ``directory`` (``--vtu``): record in its manifest the
    size and digest each will have (``pending``: ``name -> file_record``), keeping the
    current record as ``before``, so that a write interrupted half-way leaves files the
    manifest still vouches for (old or new content); :func:`record_files` afterwards.
    Nothing on a rank that is not the writer."""
    if not is_writer():
        return
    d = Path(directory)
    man = read_manifest(d) or {"format": MANIFEST_FORMAT, "version": 1, "kind": kind,
                               "files": {}, "directories": []}
    for name, rec in pending.items():
        old = man["files"].get(name)
        man["files"][name] = {**rec, "group": group}
        if old is not None:
            man["files"][name]["before"] = {k: old[k] for k in ("size", "sha256") if k in old}
    write_json(d / MANIFEST, man)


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
