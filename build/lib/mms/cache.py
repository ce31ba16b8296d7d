"""A cache of generated modules for case files, so that a case is derived only once.

Deriving and printing a user case takes seconds (5 s for the paper's case as TOML, 30 s
for long explicit ``v_f`` expressions); :func:`mms.load` and :func:`mms.loads` therefore
keep the generated module of every case they derive in the user's cache directory and
use it on the next load of the same case.

* **Where.** ``$SKPORO_CACHE_DIR/mms`` if that variable is set, else
  ``$XDG_CACHE_HOME/skporo/mms``, else ``~/.cache/skporo/mms`` (:func:`cache_dir`). One
  file per case and key: ``<module name>-<key>.py``.
* **Key.** :func:`cache_key`: a SHA-256 of the case file's text, the case name (a missing
  ``name`` defaults to the file's stem), the cache format :data:`CACHE_VERSION`, the
  generator's :data:`mms.codegen.GENERATOR_VERSION`, the sympy and Python versions and
  the sources of every module that parses, derives or prints a case (:data:`SOURCES`).
  Any change of these is a miss; a case file has no includes, and its parameters are in
  its text.
* **Integrity.** A file is written atomically (a temporary file in the same directory,
  then ``os.replace``) and starts with a header line holding the key and the SHA-256 of
  the rest. :func:`read_entry` returns the module text only if the name, the header's key
  and the digest all match; anything else (truncated, corrupt, edited, unreadable) is a
  miss, logged, and the entry is regenerated. :mod:`mms.evaluate` also checks the
  module's own ``HASH`` and audits it (:func:`mms.codegen.audit_module`) before it is
  executed.
* **Off.** ``no_cache=True`` in :func:`mms.load` / :func:`mms.loads`, ``--no-cache`` on
  the command line, or the environment variable ``SKPORO_NO_CACHE`` set to anything but
  ``""``, ``0``, ``false`` or ``no``: nothing is read or written. A cache directory that
  cannot be written only costs the derivation (a logged warning).

Messages go to the ``logging`` logger ``"mms"``: ``INFO`` when a cached module is used
or written, ``WARNING`` for an entry that is corrupt or cannot be written.
"""

from __future__ import annotations

import functools
import hashlib
import logging
import os
import re
import sys
import tempfile
from pathlib import Path

#: Version of the cache's file format and key; bump it to invalidate every entry.
CACHE_VERSION = "1"
#: Environment variable naming the cache's root directory (tests use a temporary one).
ENV_DIR = "SKPORO_CACHE_DIR"
#: Environment variable that turns the cache off.
ENV_DISABLE = "SKPORO_NO_CACHE"
#: Modules of :mod:`mms` whose sources are part of every key: everything that parses,
#: derives or prints a case, and this module.
SOURCES = ("case.py", "expr.py", "parameters.py", "laws.py", "derive.py", "codegen.py",
           "cache.py")

_HEADER = "# mms cache entry: key={key} sha256={digest}\n"
_HEADER_RE = re.compile(r"# mms cache entry: key=([0-9a-f]{64}) sha256=([0-9a-f]{64})")

log = logging.getLogger("mms")


def cache_dir() -> Path:
    """Directory of the cache's entries.

    Returns
    -------
    pathlib.Path
        ``$SKPORO_CACHE_DIR/mms``, else ``$XDG_CACHE_HOME/skporo/mms``, else
        ``~/.cache/skporo/mms`` (empty variables count as unset).
    """
    root = os.environ.get(ENV_DIR)
    if root:
        return Path(root).expanduser() / "mms"
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "skporo" / "mms"


def disabled(no_cache: bool = False) -> bool:
    """Whether the cache is off: ``no_cache``, or :data:`ENV_DISABLE` set to a true value.

    Parameters
    ----------
    no_cache : bool
        The caller's own switch (``--no-cache``, ``no_cache=True``).
    """
    flag = os.environ.get(ENV_DISABLE, "").strip().lower()
    return bool(no_cache) or flag not in ("", "0", "false", "no")


@functools.lru_cache(maxsize=1)
def generator_fingerprint() -> str:
    """SHA-256 of what the generated module depends on besides the case.

    The cache format, :data:`mms.codegen.GENERATOR_VERSION`, the sympy and Python
    versions and the sources :data:`SOURCES` (read once per process).
    """
    import sympy

    from .codegen import GENERATOR_VERSION

    python = "{}.{}".format(*sys.version_info[:2])
    h = hashlib.sha256(f"{CACHE_VERSION}\0{GENERATOR_VERSION}\0{sympy.__version__}\0"
                       f"{python}\0".encode())
    here = Path(__file__).parent
    for name in SOURCES:
        data = (here / name).read_bytes()
        h.update(f"{name}\0{len(data)}\0".encode())
        h.update(data)
    return h.hexdigest()


def cache_key(text: str, name: str) -> str:
    """Key of the module generated from case text ``text`` named ``name``.

    Parameters
    ----------
    text : str
        The case file's text.
    name : str
        The case's name (it is printed into the module; a file without ``name`` takes
        its stem, so the same text may give different modules).

    Returns
    -------
    str
        64 hexadecimal digits.
    """
    h = hashlib.sha256(generator_fingerprint().encode())
    h.update(f"\0{name}\0".encode())
    h.update(text.encode())
    return h.hexdigest()


def entry_path(name: str, key: str) -> Path:
    """File of the entry for case ``name`` (a checked case name) and ``key``."""
    from .evaluate import module_name

    return cache_dir() / f"{module_name(name)}-{key}.py"


def read_entry(path: Path, key: str) -> str | None:
    """The module text stored in ``path`` for ``key``, or None.

    Parameters
    ----------
    path : pathlib.Path
        From :func:`entry_path`.
    key : str
        From :func:`cache_key`.

    Returns
    -------
    str or None
        None if there is no entry (silently) or if it is unreadable, truncated or does
        not match ``key`` and its digest (with a logged warning); never raises.
    """
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None
    except OSError as exc:
        log.warning("mms cache: cannot read %s (%s); deriving the case again", path, exc)
        return None
    why = _check(data, path, key)
    if why is not None:
        log.warning("mms cache: %s is %s; deriving the case again", path, why)
        return None
    return data.split(b"\n", 1)[1].decode("utf-8")


def _check(data: bytes, path: Path, key: str) -> str | None:
    """Why ``data`` is not a valid entry for ``key`` at ``path``, or None."""
    if not path.name.endswith(f"-{key}.py"):
        return "not named for its key"
    head, sep, body = data.partition(b"\n")
    m = _HEADER_RE.fullmatch(head.decode("ascii", "replace")) if sep else None
    if m is None:
        return "corrupt (no valid header)"
    if m.group(1) != key:
        return "an entry for another key"
    if hashlib.sha256(body).hexdigest() != m.group(2):
        return "corrupt or truncated (digest mismatch)"
    try:
        body.decode("utf-8")
    except UnicodeDecodeError:
        return "corrupt (not UTF-8)"
    return None


def write_entry(path: Path, key: str, text: str) -> bool:
    """Store module ``text`` for ``key`` at ``path`` atomically; True if written.

    The directory is created (mode 0700); a failure (read-only or full disk) is logged
    and returns False, it never raises ``OSError``.
    """
    body = text.encode("utf-8")
    data = _HEADER.format(key=key, digest=hashlib.sha256(body).hexdigest()).encode() + body
    try:
        path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        log.warning("mms cache: cannot write %s (%s)", path, exc)
        return False
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        _unlink(tmp)
        log.warning("mms cache: cannot write %s (%s)", path, exc)
        return False
    except BaseException:
        _unlink(tmp)
        raise
    log.info("mms cache: wrote %s", path)
    return True


def _unlink(path) -> None:
    try:
        os.unlink(path)
    except OSError:
        pass


def entries() -> list[Path]:
    """The cache's entry files, sorted by name."""
    d = cache_dir()
    return sorted(d.glob("*.py")) if d.is_dir() else []


def clear() -> int:
    """Remove every entry (and left-over temporary file); returns the number removed."""
    d = cache_dir()
    files = entries() + (sorted(d.glob(".*.tmp")) if d.is_dir() else [])
    for p in files:
        _unlink(p)
    return len(files)
