"""glibc's mmap threshold fixed by the solver (:func:`skporo.memory.fix_mmap_threshold`):
arrays of a few MB freed between live ones go back to the operating system."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from skporo import memory
from skporo.memory import fix_mmap_threshold

#: A process that frees 40 arrays of 5 MiB allocated between small live ones, after one
#: 16 MiB array freed (which raises glibc's dynamic threshold above 5 MiB): prints by how
#: much [MiB] its resident set fell.
FRAGMENT = r"""
import sys
import numpy as np
from skporo.memory import fix_mmap_threshold
if sys.argv[1] == "fixed":
    assert fix_mmap_threshold()
if sys.argv[1] == "solver":
    import mms
    from skporo.solver import Solver
    from skporo.studies.verification import problem
    Solver(problem(mms.load("cjg-two-squares"), 2))
def rss():
    for line in open("/proc/self/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
big = np.ones(2 * 2**20)
del big
arrays, small = [], []
for i in range(40):
    arrays.append(np.ones(5 * 2**17))
    small.append(np.ones(1000))
before = rss()
del arrays
print(before - rss())
"""

linux_glibc = pytest.mark.skipif(not sys.platform.startswith("linux")
                                 or os.confstr("CS_GNU_LIBC_VERSION") is None,
                                 reason="glibc's allocator")


def _released(mode: str, **environ: str) -> float:
    env = {k: v for k, v in os.environ.items() if k != "MALLOC_MMAP_THRESHOLD_"} | environ
    out = subprocess.run([sys.executable, "-c", FRAGMENT, mode], capture_output=True,
                         text=True, env=env, check=True)
    return float(out.stdout.split()[-1])


@linux_glibc
def test_fixed_threshold_returns_freed_arrays():
    """With the threshold fixed, the 200 MiB of freed 5 MiB arrays leave the resident set."""
    assert _released("fixed") > 150.0


@linux_glibc
def test_the_solver_fixes_the_threshold():
    """A :class:`~skporo.solver.Solver` makes the setting, so the same arrays freed after
    a solver's setup go back too."""
    assert _released("solver") > 150.0


def test_the_users_setting_is_kept(monkeypatch):
    """No setting made over the user's ``MALLOC_MMAP_THRESHOLD_`` (glibc applied it), nor
    with the library's switch off."""
    monkeypatch.setenv("MALLOC_MMAP_THRESHOLD_", "131072")
    assert fix_mmap_threshold() is False
    monkeypatch.delenv("MALLOC_MMAP_THRESHOLD_")
    monkeypatch.setattr(memory, "MMAP_THRESHOLD", None)
    assert fix_mmap_threshold() is False


def test_bad_threshold():
    with pytest.raises(ValueError, match="mmap threshold = 0"):
        fix_mmap_threshold(0)
