"""Residual and consistent Jacobian assembly from pointwise integrands.

An integrand (see :mod:`skporo.model.equations`) maps input traces to test coefficients. The
residual is ``R_i = sum_q dx (c_val . phi_i + c_grad : Grad phi_i)``. The Jacobian is
the exact derivative of that, built at quadrature-point level by complex-step
differentiation: each scalar input slot (a component of a value or of a reference
gradient) is perturbed by ``i h`` (``h = 1e-30``), and ``Im(c) / h`` is the derivative to
machine precision (no subtractive cancellation), so the Jacobian is consistent, not
approximate. The sparsity pattern is fixed (reference mesh), found once, and every
Jacobian fills the same CSR data array.

The element blocks are contracted from the pointwise derivatives and added into that
array by an *engine*: ``numba`` or ``numpy`` (:mod:`skporo.fem.blocks`: each local
function only with its own component, the slots of a pair in one contraction, the blocks
added through stored entry offsets; numba from :data:`NUMBA_MIN_ENTRIES` local entries
on when it is installed), or ``reference`` (the per-slot projections and batched
products of the original algorithm, kept bit for bit; small problems, and traces whose
local functions are not one component each). All give the same matrix to round-off
(tested to 1e-12 per block: ``tests/test_assembly_fast.py``). The engines' timings are
measured by ``benchmarks/bench_assembly.py`` (documentation: the 3D page).

The rooms: :class:`Assembler` (here) chooses the engine, runs the residual and the
Jacobian over the terms and caches the engines' per-term arrays; :mod:`.term` is what is
integrated (:class:`~skporo.fem.term.Term`, input slots, chunks of elements);
:mod:`.reference` the reference engine's element blocks; :mod:`.derivatives` the
pointwise derivative rows of the numba and numpy engines; :mod:`.pattern` the fixed CSR
pattern and the position of every local entry in it.
"""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import scipy.sparse as sps

from . import blocks as _blocks
from .derivatives import (
    CS_BATCH_POINTS,
    CS_CHUNK_POINTS,
    FAST_CHUNK_POINTS,
    derivatives,
    fast_cells,
)
from .pattern import Pattern
from .reference import chunked
from .term import CHUNK_POINTS, H, Sums, Term, chunks, restrict_coefficients
from .term import slots as _slots  # noqa: F401  (read here by skporo.model.kernels)

if TYPE_CHECKING:
    from collections.abc import Iterable, Iterator, Sequence

    from ..typing import Array, BoolArray, IntArray, Level
    from .derivatives import Pairs, Tables
    from .term import Cells, Output

#: The names this module has always offered (the code behind them is in
#: :mod:`.term`, :mod:`.reference`, :mod:`.derivatives` and :mod:`.pattern`).
__all__ = ["CHUNK_POINTS", "CS_BATCH_POINTS", "CS_CHUNK_POINTS", "ENGINES", "ENTRIES_CACHE",
           "FAST_CHUNK_POINTS", "H", "NUMBA_MIN_ENTRIES", "RESIDUAL_CHUNK_POINTS", "Assembler",
           "Term"]

#: The assembly engines (:class:`Assembler`). ``auto``: from :data:`NUMBA_MIN_ENTRIES`
#: local Jacobian entries on ``numba`` (``numpy`` if numba cannot be imported), below
#: it ``reference``.
ENGINES = ("auto", "numba", "numpy", "reference")

#: ``engine="auto"`` takes numba from this many local Jacobian entries on (elements times
#: the square of their local functions, summed over the terms: :func:`_local_entries`;
#: 2D paper case: n = 16 0.87 M, n = 32 3.2 M; 3D cjg-two-cubes: n = 2 0.86 M, n = 4
#: 5.0 M, n = 8 33 M). Below it the Jacobians take a fraction of a second either way and
#: the reference engine keeps them bit for bit those of the code before (the regression
#: tests compare whole runs with stored states to 1e-12, which round-off of the order of
#: the sums alone already reaches), without the 1 s of loading compiled code.
NUMBA_MIN_ENTRIES = 2_000_000

#: Quadrature points per chunk of :meth:`Assembler.residual`: each chunk's inputs,
#: integrand and projection, summed into ``R`` (the integrand's temporaries over a whole
#: 3D subdomain took 0.55 KB per unknown of the two cubes on top of the preconditioner at
#: the run's peak; then its inputs and outputs at every point 0.4 KB at n = 24).
RESIDUAL_CHUNK_POINTS = CHUNK_POINTS

#: At most this many entries in an assembler's cache (:meth:`Assembler._entries`).
ENTRIES_CACHE = 10_000


class Assembler:
    """Assembles ``R(x)`` and ``dR/dx`` over a list of :class:`Term` objects.

    ``diagonal``: the pattern holds every diagonal entry (a direct solver wants them);
    a distributed run (:mod:`skporo.parallel`) assembles only its part's couplings and
    adds the diagonal of its own rows itself. ``engine``: how the element blocks are
    built and added (:data:`ENGINES`; module docstring). The sparsity pattern
    (:class:`~skporo.fem.pattern.Pattern`) is found by the first :meth:`jacobian`."""

    def __init__(self, terms: Sequence[Term], size: int, diagonal: bool = True,
                 engine: str = "auto") -> None:
        self.terms, self.size = terms, size
        self.diagonal = diagonal
        if engine not in ENGINES:
            raise ValueError(f"engine = {engine!r}: use one of {', '.join(ENGINES)}")
        if engine == "numba" and not _blocks.numba_available():
            raise ValueError("engine = 'numba': numba is not installed")
        if engine == "auto":
            if _local_entries(terms) < NUMBA_MIN_ENTRIES:
                engine = "reference"
            else:
                engine = "numba" if _blocks.numba_available() else "numpy"
        self.engine = engine
        self._pattern: Pattern | None = None
        # term index -> {role: RoleTable} or None (reference path)
        self._tables: dict[int, Tables | None] = {}
        # per-term arrays of the engines (weights, kernel tables)
        self._cache: dict[tuple[Any, ...], Any] = {}

    # -- residual -----------------------------------------------------------------------
    def residual(self, x: Array, level: Level) -> Array:
        """``R(x)`` at the time level ``level``: each term's inputs, integrand and
        projection on chunks of :data:`RESIDUAL_CHUNK_POINTS` quadrature points, summed
        into ``R`` (pointwise inputs and integrand: the same numbers as on the whole
        domain at once; the projection's sums in chunk order; no input or output of
        every element alive)."""
        R = np.zeros(self.size)
        for term in self.terms:
            inputs = term.inputs_on(x)
            C = term.coefficients(level)
            shape = term.domain.dx.shape
            sums = Sums(term.domain)
            for cells in chunks(shape[0], shape[1], RESIDUAL_CHUNK_POINTS):
                sums.add(term.integrand(inputs(cells), restrict_coefficients(C, cells, shape),
                                        level), cells)
            sums.into(R)
        return R

    # -- Jacobian -----------------------------------------------------------------------
    def jacobian(self, x: Array, level: Level) -> tuple[Array, sps.csr_matrix]:
        """Return ``(R, K)`` at the time level ``level``, ``K`` the CSR Jacobian (fixed
        pattern), assembled chunk by chunk of elements into one data array."""
        if self._pattern is None:
            self._build_pattern(x, level)
        P = self.pattern
        R = np.zeros(self.size)
        data = np.zeros(P.nnz + 1)          # the last slot collects absent dofs
        for ti, term in enumerate(self.terms):
            tables = self._role_tables(ti)
            sums = Sums(term.domain)
            if tables is None:
                self._reference_term(ti, term, x, level, data, sums)
            else:
                self._fast_term(ti, term, tables, x, level, data, sums)
            sums.into(R)
        K = sps.csr_matrix((data[:P.nnz], P.indices, P.indptr), shape=(self.size, self.size))
        return R, K

    def _reference_term(self, ti: int, term: Term, x: Array, level: Level,
                        data: Array, sums: Sums) -> None:
        """Add term ``ti``'s element blocks into ``data`` the reference way
        (:mod:`skporo.fem.reference`), its outputs chunk by chunk into ``sums``."""
        P = self.pattern
        for cells, blocks, base in chunked(term, x, level):
            sums.add(base, cells)
            for (tr, ro), K in blocks.items():
                key = P.key(ti, tr, ro)
                np.add.at(data, P.positions(key, cells), K.ravel())

    def _fast_term(self, ti: int, term: Term, tables: Tables, x: Array, level: Level,
                   data: Array, sums: Sums) -> None:
        """Add term ``ti``'s element blocks into ``data`` by the numba or numpy engine
        (:mod:`skporo.fem.blocks`), its outputs chunk by chunk into ``sums``."""
        P = self.pattern
        dx = self._dx(ti)
        ne = dx.shape[0]
        for cells, base, D, pairs in self._fast_chunked(term, tables, x, level):
            sums.add(base, cells)
            nonzero = np.any(D, axis=1)
            todo: list[tuple[str, str, _blocks.Entries, int]] = []
            for (tr, ro), slots in pairs.items():
                key = P.key(ti, tr, ro)
                ent = self._entries(ti, tr, ro, slots, tables, nonzero)
                if ent.x.size == 0:
                    continue
                if self.engine == "numba":
                    todo.append((tr, ro, ent, P.segment[key]))
                else:
                    cs = cast(slice, cells)     # slices: only numba reorders the elements
                    K = _blocks.pair_numpy(tables[tr], tables[ro], D, ent, dx, cs)
                    np.add.at(data, P.positions(key, cs), K.ravel())
            if todo:
                _blocks.term_numba(self._term_tables(ti, tables), todo, D, dx,
                                   np.arange(ne)[cells] if isinstance(cells, slice) else cells,
                                   P.indices, P.starts, data)

    def _fast_chunked(self, term: Term, tables: Tables, x: Array, level: Level,
                      first: bool = False) -> Iterator[tuple[Cells, Output, Array, Pairs]]:
        """``(cells, base, D, pairs)`` (:func:`skporo.fem.derivatives.derivatives`) over
        the chunks of :meth:`_fast_cells` (``first``: the first chunk only), the inputs
        evaluated chunk by chunk."""
        inputs = term.inputs_on(x)
        C = term.coefficients(level)
        shape = term.domain.dx.shape
        chunks = self._fast_cells(term)
        for cells in chunks[:1] if first else chunks:
            Cc = restrict_coefficients(C, cells, shape)
            yield (cells, *derivatives(term, tables, inputs(cells), Cc, level, cells))

    # -- the pattern --------------------------------------------------------------------
    def _build_pattern(self, x: Array, level: Level) -> None:
        """Find the structural couplings with a random probe state and build the
        :class:`~skporo.fem.pattern.Pattern` of their blocks."""
        rng = np.random.default_rng(0)
        r = rng.standard_normal(x.size)
        probe = x * (1 + 1e-3 * r) + 1e-9 * r
        present: set[tuple[int, str, str]] = set()
        for ti, term in enumerate(self.terms):
            present.update((ti, tr, ro) for tr, ro in self._probe(ti, term, probe, level))
        traces = [term.domain.traces for term in self.terms]
        self._pattern = Pattern(self.size, self.diagonal,
                                {(ti, tr, ro): (traces[ti][tr].dofs, traces[ti][ro].dofs)
                                 for ti, tr, ro in present}, self.engine)

    def _probe(self, ti: int, term: Term, x: Array, level: Level) -> set[tuple[str, str]]:
        """The (test role, trial role) couplings of term ``ti`` at the state ``x``: those
        of its first chunk (the couplings are the integrand's, the same on every
        element; a coupling outside the pattern would be an error in :meth:`jacobian`)."""
        tables = self._role_tables(ti)
        if tables is None:
            found: set[tuple[str, str]] = set()
            for _, blocks, _ in itertools.islice(chunked(term, x, level), 1):
                found.update(blocks)
            return found
        found = set()
        for *_, pairs in self._fast_chunked(term, tables, x, level, first=True):
            found.update(pairs)
        return found

    @property
    def pattern(self) -> Pattern:
        """The fixed sparsity pattern of the Jacobian (found by the first
        :meth:`jacobian`)."""
        if self._pattern is None:
            raise AttributeError("the Jacobian pattern is found by the first jacobian()")
        return self._pattern

    @property
    def nnz(self) -> int:
        """Stored entries of the Jacobian."""
        return self.pattern.nnz

    @property
    def indices(self) -> IntArray:
        """The Jacobian's CSR column indices (int32)."""
        return self.pattern.indices

    @property
    def indptr(self) -> IntArray:
        """The Jacobian's CSR row pointers (int32)."""
        return self.pattern.indptr

    @property
    def _off(self) -> IntArray | None:
        return self.pattern.off

    @property
    def _offsets(self) -> dict[tuple[int, str, str], tuple[int, int]]:
        return self.pattern.offsets

    # -- the engines' cached arrays -----------------------------------------------------
    def _role_tables(self, ti: int) -> Tables | None:
        """``{role: RoleTable}`` of term ``ti`` (:mod:`skporo.fem.blocks`), or None when
        it takes the reference path (that engine, or a trace whose local functions are
        not one component each)."""
        if ti not in self._tables:
            tables: Tables | None = None
            if self.engine != "reference":
                found = {r: _blocks.RoleTable.of(tr)
                         for r, tr in self.terms[ti].domain.traces.items()}
                if not any(t is None for t in found.values()):
                    tables = {r: t for r, t in found.items() if t is not None}
            self._tables[ti] = tables
        return self._tables[ti]

    def _fast_cells(self, term: Term) -> list[Cells]:
        """The chunks of the numba and numpy engines
        (:func:`skporo.fem.derivatives.fast_cells`, cached)."""
        key = ("cells", id(term))
        if key not in self._cache:
            self._cache[key] = fast_cells(term, self.engine)
        return self._cache[key]

    def _entries(self, ti: int, tr: str, ro: str, slots: list[tuple[int, int, int, int]],
                 tables: Tables, nonzero: BoolArray) -> _blocks.Entries:
        """The :class:`blocks.Entries` of a pair from its slots and the nonzero rows of a
        chunk (cached: every chunk and Jacobian of a term has the same ones, as a rule)."""
        key = ("entries", ti, tr, ro, tuple(slots), nonzero.tobytes())
        ent = self._cache.get(key)
        if ent is None:
            ent = _blocks.Entries.of(slots, tables[tr].ncomp, tables[ro].dim, nonzero)
            if len(self._cache) < ENTRIES_CACHE:
                self._cache[key] = ent
        return ent

    def _term_tables(self, ti: int, tables: Tables) -> _blocks.TermTables:
        """Term ``ti``'s :class:`blocks.TermTables` (cached)."""
        key = ("numba", ti)
        if key not in self._cache:
            self._cache[key] = _blocks.TermTables(tables)
        return self._cache[key]

    def _dx(self, ti: int) -> Array:
        """Term ``ti``'s quadrature weights as a C-contiguous float array (cached)."""
        key = ("dx", ti)
        if key not in self._cache:
            self._cache[key] = np.ascontiguousarray(self.terms[ti].domain.dx, dtype=float)
        return self._cache[key]


def _local_entries(terms: Iterable[Term]) -> int:
    """An upper bound of the local Jacobian entries of ``terms``: per term its elements
    times the square of its local functions over all roles."""
    total = 0
    for term in terms:
        traces = term.domain.traces.values()
        total += term.domain.dx.shape[0] * sum(t.dofs.shape[0] for t in traces) ** 2
    return total
