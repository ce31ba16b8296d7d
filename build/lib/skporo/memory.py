"""Returning freed memory to the operating system.

numpy's large temporaries come from the C heap: after the first large array is freed,
glibc raises its mmap threshold (up to 32 MB), so later arrays of that size are carved
from the heap, and once freed that memory stays in the process's resident set until the
heap is trimmed. Measured on the paper case at n = 128: the solver's setup left 1 062 MB
resident for 690 MB of live data, 803 MB after a trim. :func:`trim_heap` is called after
the setup and before each factorization, so that a run's resident set between those
phases is its live data. It does not lower the peak, which is inside Pardiso's
factorization: Pardiso reuses the free heap (n = 128, 8 steps: 4 121 MB with the trims,
4 126 MB without).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools


@functools.lru_cache(maxsize=1)
def _malloc_trim():
    """glibc's ``malloc_trim``, or None (another C library or platform)."""
    name = ctypes.util.find_library("c")
    try:
        return ctypes.CDLL(name).malloc_trim if name else None
    except (OSError, AttributeError):
        return None


def trim_heap() -> bool:
    """Give the C heap's free pages back to the operating system (glibc
    ``malloc_trim(0)``; a few milliseconds). Returns whether it could (False where the C
    library has no ``malloc_trim``)."""
    trim = _malloc_trim()
    if trim is None:
        return False
    trim(0)
    return True
