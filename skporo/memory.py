"""Returning freed memory to the operating system (the C heap's free pages, freed
arrays above a threshold, the unused pages of an array: :func:`release_pages`).

numpy's large temporaries come from the C heap: after the first large array is freed,
glibc raises its mmap threshold (up to 32 MB), so later arrays of that size are carved
from the heap, and once freed that memory stays in the process's resident set until the
heap is trimmed. Measured on the paper case at n = 128: the solver's setup left 1 062 MB
resident for 690 MB of live data, 803 MB after a trim. :func:`trim_heap` is called after
the setup and before each factorization, so that a run's resident set between those
phases is its live data. It does not lower the peak, which is inside Pardiso's
factorization: Pardiso reuses the free heap (n = 128, 8 steps: 4 121 MB with the trims,
4 126 MB without).

The trims lower the resident set between phases, not the peak of a phase that reuses the
freed heap only in part: the holes between live arrays stay resident. :func:`fix_mmap_threshold`
(called by :class:`~skporo.solver.Solver`) fixes glibc's mmap threshold at
:data:`MMAP_THRESHOLD`, so every array above it is mapped on its own and given back when
it is freed. Measured on the two cubes through the Krylov solver (peak RSS, default
dynamic threshold against fixed): see :data:`MMAP_THRESHOLD`.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import mmap
import os
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .typing import Array

#: glibc's ``M_MMAP_THRESHOLD`` [B] set by :func:`fix_mmap_threshold`: 4 MiB. By default
#: glibc raises its threshold to the size of every mapped array freed (up to 32 MiB), so
#: after the first large temporaries the arrays of a few MB come from the heap, and the
#: holes they leave between live arrays stay in the resident set. Measured (3D two cubes,
#: Krylov, peak RSS): n = 8 659 -> 584 MiB, n = 12 1 447 -> 1 346 MiB (2 steps; 1 MiB:
#: 1 306), n = 24 7 117 -> 6 746 MiB (``matrix="single"``), for 3-5 s more system time
#: per minute of CPU (the page faults of fresh mappings).
MMAP_THRESHOLD: int | None = 4 * 2**20

#: ``mallopt``'s parameter number of the mmap threshold (glibc ``malloc.h``).
_M_MMAP_THRESHOLD = -3


@functools.lru_cache(maxsize=1)
def _libc():
    """The C library (ctypes), or None."""
    name = ctypes.util.find_library("c")
    try:
        return ctypes.CDLL(name) if name else None
    except OSError:
        return None


def _malloc_trim():
    """glibc's ``malloc_trim``, or None (another C library or platform)."""
    return getattr(_libc(), "malloc_trim", None)


def trim_heap() -> bool:
    """Give the C heap's free pages back to the operating system (glibc
    ``malloc_trim(0)``; a few milliseconds). Returns whether it could (False where the C
    library has no ``malloc_trim``)."""
    trim = _malloc_trim()
    if trim is None:
        return False
    trim(0)
    return True


def fix_mmap_threshold(threshold: int | None = None) -> bool:
    """Fix glibc's mmap threshold at ``threshold`` bytes (default :data:`MMAP_THRESHOLD`),
    so that arrays above it are mapped on their own and returned to the operating system
    when freed (module docstring). A process-wide setting of the C library: not made when
    the environment sets ``MALLOC_MMAP_THRESHOLD_`` (the user's own choice, which glibc has
    applied) or when :data:`MMAP_THRESHOLD` is None (the library's switch), nor on another C
    library. Returns whether it was made."""
    threshold = MMAP_THRESHOLD if threshold is None else threshold
    if threshold is not None and threshold <= 0:
        raise ValueError(f"mmap threshold = {threshold}: a positive number of bytes")
    if threshold is None or "MALLOC_MMAP_THRESHOLD_" in os.environ:
        return False
    libc = _libc()
    mallopt = getattr(libc, "mallopt", None) if libc is not None else None
    if mallopt is None:
        return False
    return bool(mallopt(_M_MMAP_THRESHOLD, int(threshold)))


def release_pages(a: Array | None, start: int) -> bool:
    """Give the whole pages of the bytes ``[start, a.nbytes)`` of the array ``a`` back to
    the operating system (``madvise(MADV_DONTNEED)``, Linux: they read as zeros after;
    :func:`skporo.fem.krylov.sparse.to_single` writes float32 values over a float64
    array's first half and gives its second half back). ``a=None``: only whether this
    platform can. True on success."""
    libc = _libc()
    madvise = getattr(libc, "madvise", None) if sys.platform.startswith("linux") else None
    if madvise is None:
        return False
    if a is None:
        return True
    madvise.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int]
    madvise.restype = ctypes.c_int
    page = mmap.PAGESIZE
    lo = -(-(a.ctypes.data + start) // page) * page
    hi = (a.ctypes.data + a.nbytes) // page * page
    if hi > lo:
        return madvise(ctypes.c_void_p(lo), ctypes.c_size_t(hi - lo), 4) == 0
    return True
