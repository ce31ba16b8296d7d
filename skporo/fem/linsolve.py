"""Sparse direct solvers behind one small interface.

``make_solver(name)`` returns an object with ``factor(A)`` and ``solve(b)``. Backends:
``"superlu"`` (scipy, always available) and ``"pardiso"`` (MKL through pypardiso, the
``fast`` extra). ``"auto"`` takes Pardiso when importable. Systems are equilibrated
(row then column scaling by the largest entry) before factorization, since the blocks
differ by orders of magnitude (Pa vs m vs m/s).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sps
import scipy.sparse.linalg as spla


def _equilibrate(A):
    A = sps.csr_matrix(A)
    r = 1.0 / np.maximum(abs(A).max(axis=1).toarray().ravel(), 1e-300)
    Ar = sps.diags(r) @ A
    c = 1.0 / np.maximum(abs(Ar).max(axis=0).toarray().ravel(), 1e-300)
    return (Ar @ sps.diags(c)).tocsr(), r, c


class SuperLU:
    name = "superlu"

    def factor(self, A):
        As, self.r, self.c = _equilibrate(A)
        self.lu = spla.splu(As.tocsc(), permc_spec="COLAMD")

    def solve(self, b):
        return self.c * self.lu.solve(self.r * b)


class Pardiso:
    """MKL Pardiso (real nonsymmetric, ``mtype=11``); the symbolic analysis is kept
    across factorizations of matrices with the same pattern."""

    name = "pardiso"

    def __init__(self):
        import pypardiso

        self.solver = pypardiso.PyPardisoSolver(mtype=11)
        self._pattern = None

    def factor(self, A):
        As, self.r, self.c = _equilibrate(A)
        As.sort_indices()
        pattern = (As.indptr.tobytes(), As.indices.tobytes())
        if pattern != self._pattern:
            self.solver.set_phase(11)
            self.solver._call_pardiso(As, np.zeros(As.shape[0]))
            self._pattern = pattern
        self.solver.set_phase(22)
        self.solver._call_pardiso(As, np.zeros(As.shape[0]))
        self.A = As

    def solve(self, b):
        self.solver.set_phase(33)
        x = self.solver._call_pardiso(self.A, self.r * b)
        return self.c * x


def make_solver(name: str = "auto"):
    if name == "auto":
        try:
            return Pardiso()
        except ImportError:
            return SuperLU()
    if name == "superlu":
        return SuperLU()
    if name == "pardiso":
        return Pardiso()
    raise ValueError(f"unknown linear solver {name!r} (use auto, superlu or pardiso)")
