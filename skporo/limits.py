"""Size and time limits, checked before any mesh is built or any system assembled.

A run that cannot fit the machine, or that would take more steps than anyone waits for,
is refused at once with one line naming the option or key, the estimate and the limit
(``--levels 100000: estimated 4.5e6 GB for n = 100000 (3.4e11 unknowns, 2D, LU, mixed
precision); this machine has 25 GB; --allow-large overrides``), instead of failing after
minutes of meshing or with a ``MemoryError`` after the solve. ``--allow-large`` (the
study commands and ``skporo run``) or ``allow_large = true`` at the top level of a run
file lifts the memory, step and sample limits; the geometric limit
:data:`MIN_RELATIVE_SIZE` is not a matter of resources and always holds.

Memory model
------------
The unknowns of a mesh of ``E`` elements: ``N = UNKNOWNS_PER_ELEMENT[dim] * E``. In 2D
(P2 u_s and v_f, P1 p) a triangle carries about 2 P2 nodes and half a vertex: ``2 * 2 * 2
+ 0.5 = 8.5``; the paper case at n = 128 (65 536 triangles) has 561 289 unknowns. In 3D
a tetrahedron of the structured meshes carries 4/3 P2 nodes and 1/6 vertex: ``3 * 4/3 * 2
+ 1/6 = 8.2``; ``cjg-two-cubes`` at n = 12 (20 736 tetrahedra) has 190 188 unknowns.

The peak memory [B] of a direct (LU) solve of ``N`` unknowns is ``BASE_BYTES + k N (N /
N_ref)^p``: ``k`` bytes per unknown measured at ``N_ref`` unknowns, and ``p`` the growth
of the factors' fill-in per unknown (:data:`MEMORY_MODEL`, by dimension and
factorization). Calibrated on peak RSS (README.md, ``benchmarks/results``, and runs of
``skporo mms --t-end 0.002`` here):

====  ==========  ======================  ===========================================
dim   solver      N [unknowns]: peak      k [kB], p
====  ==========  ======================  ===========================================
2     Pardiso     141 385: 1 308 MiB,     9.18 at 561 289; p = 0.05 (fitted on both)
                  561 289: 5 058 MiB
2     mixed       561 289: 3 803 MiB      6.84; p as Pardiso's
2     SuperLU     35 881: 511 MiB,        19.5 at 141 385; p = 0.43 (fitted on both)
                  141 385: 2 766 MiB
3     Pardiso     59 628: 2 450 MiB,      46.5 at 190 188 (the issue's ~47 kB); p = 1/3
                  190 188: 9.0 GB         (fill ~ N^(4/3), the README's scaling model)
3     mixed       (not measured)          34.6: Pardiso's times the 2D ratio 0.745
3     SuperLU     26 592: 948 MiB         31.7 at 26 592; p = 1/3 as Pardiso's
2     krylov      141 385: 901 MiB,       4.25 at 561 289; p = 0 (no factors of the
                  561 289: 2 419 MiB      whole system; bench_krylov.py --sweep levels)
3     krylov      190 188: 1 136 MiB,     4.87 at 438 092; p = 0 (bench_scale.py
                  438 092: 2 179 MiB      --steps 1, the default double matrix and the
                                          Solver's fixed mmap threshold: the AMG setup
                                          of the u block; 2 896 MiB before the pattern's
                                          offsets, the AMG's finest-level copy, the
                                          chunked residual and condensation; 4 254 MiB
                                          before the lean operators and pattern; n = 24,
                                          1 436 460, matrix = "single": see
                                          docs/solvers.md)
====  ==========  ======================  ===========================================

Below the larger reference sizes the model falls under the measured peaks (2D Pardiso at
141 385 unknowns: 1.2 GB against 1.37; 3D at 59 628: 2.0 GB against 2.57): it refuses
what cannot fit, not a run that does. ``auto`` is estimated as the solver it chooses
(:func:`skporo.fem.linsolve.auto_solver`): Pardiso, in mixed precision from
:data:`skporo.fem.linsolve.MIXED_MIN_DOFS` unknowns, and ``krylov`` for 3D systems from
:data:`skporo.fem.linsolve.KRYLOV_MIN_DOFS`.

The machine's memory (:func:`machine_memory`) is its physical memory (``os.sysconf``),
or the cgroup's limit (``/sys/fs/cgroup/memory.max``) when that is lower.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

__all__ = ["BASE_BYTES", "MEMORY_MODEL", "MAX_SAMPLE_POINTS", "MAX_STEPS",
           "MIN_RELATIVE_SIZE", "UNKNOWNS_PER_ELEMENT", "LimitError", "check_memory",
           "check_size", "check_steps", "inclusion_elements", "machine_memory",
           "memory_bytes", "short", "sphere_elements", "stacked_elements", "unknowns"]

#: Most time steps of a fixed-step run (``t_end / dt``): 1e6 steps are days of solving
#: even on the coarsest mesh (about 0.1 s per step at n = 8).
MAX_STEPS = 1_000_000

#: Most sample points of one ``[[output.lines]]`` entry (``n``) or ``[[output.points]]``
#: entry: each is located in the mesh and evaluated at every stored time, and its values
#: are held in memory until the outputs are written.
MAX_SAMPLE_POINTS = 100_000

#: Smallest mesh size (``h_interface``, gmsh sizes, layer cells) relative to the extent
#: of the domain: the meshes' geometric tolerance is 1e-9 of it (smaller cells merge
#: with their neighbours or leave the subdomain tests), and doubles resolve 1e-16.
MIN_RELATIVE_SIZE = 1e-8

#: Memory of the process besides the system's matrices and factors [B] (interpreter,
#: numpy, scipy, sympy, MKL; 150-180 MB measured at n = 2).
BASE_BYTES = 1.5e8

#: Unknowns per element (triangle in 2D, tetrahedron in 3D); see the module docstring.
UNKNOWNS_PER_ELEMENT = {2: 8.5, 3: 8.2}

#: ``(dim, factorization) -> (N_ref, k [B per unknown at N_ref], p)`` of the memory
#: model (module docstring); factorizations: ``"double"`` (Pardiso), ``"mixed"``
#: (Pardiso with single-precision factors), ``"superlu"``, ``"krylov"`` (the iterative
#: solver, whose peak is not a factorization's).
MEMORY_MODEL = {
    (2, "double"): (561_289, 9.18e3, 0.05),
    (2, "mixed"): (561_289, 6.84e3, 0.05),
    (2, "superlu"): (141_385, 19.5e3, 0.43),
    (3, "double"): (190_188, 46.5e3, 1 / 3),
    (3, "mixed"): (190_188, 34.6e3, 1 / 3),
    (3, "superlu"): (26_592, 31.7e3, 1 / 3),
    (2, "krylov"): (561_289, 4.25e3, 0.0),
    (3, "krylov"): (438_092, 4.87e3, 0.0),
}

#: Factorization of each ``--solver`` / ``[time] linear_solver`` name (``auto``: by size).
FACTORIZATION = {"pardiso": "double", "pardiso-mixed": "mixed", "superlu": "superlu",
                 "krylov": "krylov"}


class LimitError(ValueError):
    """A run beyond a size or time limit (exit 2); the message names the item."""


def unknowns(elements: float, dim: int) -> float:
    """Estimated unknowns of a mesh of ``elements`` triangles (``dim = 2``) or
    tetrahedra (``dim = 3``)."""
    return UNKNOWNS_PER_ELEMENT[dim] * float(elements)


def factorization(solver: str, n_unknowns: float, dim: int | None = None) -> str:
    """The factorization ``solver`` (a name of :data:`skporo.fem.linsolve.SOLVERS`) uses
    for ``n_unknowns`` in ``dim`` dimensions: ``"double"``, ``"mixed"``, ``"superlu"`` or
    ``"krylov"`` (no factorization of the whole system; ``auto`` takes it for large 3D
    systems, :func:`skporo.fem.linsolve.auto_solver`)."""
    if solver in FACTORIZATION:
        return FACTORIZATION[solver]
    from .fem.linsolve import auto_solver

    return FACTORIZATION[auto_solver(int(n_unknowns), dim)]


def memory_bytes(n_unknowns: float, dim: int, solver: str = "auto") -> float:
    """Estimated peak memory [B] of a direct solve of ``n_unknowns`` unknowns in ``dim``
    dimensions with ``solver`` (the model of the module docstring)."""
    n = max(float(n_unknowns), 1.0)
    n_ref, k, p = MEMORY_MODEL[dim, factorization(solver, n, dim)]
    return BASE_BYTES + k * n * (n / n_ref) ** p


def machine_memory() -> float:
    """Memory [B] a run may use: physical memory, or the cgroup's limit if lower; inf if
    neither is known."""
    try:
        total = float(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        total = math.inf
    try:
        text = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if text.isdigit():
            total = min(total, float(text))
    except OSError:
        pass
    return total


def short(x: float) -> str:
    """Two significant digits, the exponent without ``+`` and leading zeros
    (``3.1e5``)."""
    text = f"{float(x):.2g}"
    if "e" in text:
        mant, exp = text.split("e")
        text = f"{mant}e{int(exp)}"
    return text


def check_memory(elements: float, dim: int, solver: str, what: str, override: str,
                 allow_large: bool = False, size: str | None = None) -> float:
    """Refuse (:class:`LimitError`) a mesh of ``elements`` elements whose estimated
    memory (:func:`memory_bytes`) exceeds :func:`machine_memory`, unless
    ``allow_large``. ``what`` starts the message (the option or key, e.g. ``"--levels
    100000"``), ``override`` names the way round (``"--allow-large"``), ``size``
    describes the mesh (default: its element count). Returns the estimate [B]."""
    n = unknowns(elements, dim)
    need = memory_bytes(n, dim, solver)
    have = machine_memory()
    if need > have and not allow_large:
        size = size or f"{short(elements)} elements"
        kind = {"mixed": "LU, mixed precision", "krylov": "Krylov"}.get(
            factorization(solver, n, dim), "LU")
        raise LimitError(f"{what}: estimated {short(need / 1e9)} GB for {size} ({short(n)} "
                         f"unknowns, {dim}D, {kind}); this machine has {short(have / 1e9)} GB;"
                         f" {override} overrides")
    return need


def check_steps(steps: int, what: str, override: str, allow_large: bool = False) -> int:
    """Refuse (:class:`LimitError`) more than :data:`MAX_STEPS` fixed time steps unless
    ``allow_large``; ``what`` names the options (``"--dt 1e-09 and --t-end 0.1"``)."""
    if steps > MAX_STEPS and not allow_large:
        raise LimitError(f"{what}: {short(steps)} time steps, more than the limit of "
                         f"{short(MAX_STEPS)}; {override} overrides")
    return steps


def check_size(h: float, extent: float, what: str | None = None) -> float:
    """Refuse (:class:`LimitError`) a mesh size ``h`` [m] below :data:`MIN_RELATIVE_SIZE`
    times the domain's ``extent`` [m] (not representable; no override); ``what`` starts
    the message."""
    least = MIN_RELATIVE_SIZE * extent
    if not h >= least:
        msg = (f"{h:g} m is below {MIN_RELATIVE_SIZE:g} times the domain's extent "
               f"{extent:g} m ({least:g} m): cells that small are below the mesh's "
               "geometric tolerance")
        raise LimitError(f"{what}: {msg}" if what else msg)
    return h


def stacked_elements(x, y, n, z=None, ny=None) -> int:
    """Elements of :func:`skporo.fem.geometry.stacked_rectangles` (``z`` None: 2 per
    cell) or :func:`~skporo.fem.geometry.stacked_boxes` (6 per cell) with ``n``
    divisions per ``x1 - x0``, rows per subdomain ``ny`` (default ``round(n * height /
    width)``, at least 1), without building them."""
    width = x[1] - x[0]
    rows = ny if ny is not None else [max(1, round(n * (b - a) / width))
                                      for a, b in zip(y[:-1], y[1:], strict=False)]
    cells = int(n) * sum(int(r) for r in rows)
    if z is None:
        return 2 * cells
    return 6 * cells * max(1, round(n * (z[1] - z[0]) / width))


#: Mean element size of gmsh's unstructured meshes of target size h: triangle area over
#: h^2 and tetrahedron volume over h^3 (measured: 726 triangles in the 1e-2 m square at
#: h = L/16, 2 870 and 9 026 tetrahedra in the cube at h = L/8 and L/12; the equilateral
#: triangle's 0.433 and the regular tetrahedron's 0.118 are smaller than gmsh's).
TRIANGLE_AREA, TETRAHEDRON_VOLUME = 0.35, 0.19


def inclusion_elements(L=1e-2, radius=None, h=None, h_circle=None, layer=None) -> float:
    """Estimated triangles of :func:`skporo.fem.geometry.inclusion_mesh` (same arguments,
    same defaults), before gmsh runs: the square at size ``h``, plus the band where the
    size grows linearly from ``h_circle`` on the circle to ``h`` at ``R/2`` from it
    (``int 1/size^2`` over it: ``2 pi R * 2 * R / (2 h_circle h)``), plus the layer ring
    (``2 pi R / h_circle`` cells along, graded from ``first``, two triangles a cell)."""
    R = L / 4 if radius is None else radius
    h = L / 16 if h is None else h
    hc = h if h_circle is None else h_circle
    area = L * L / h**2
    if hc < h:
        area += 2 * math.pi * R * R / (hc * h)
    ring = 0.0
    if layer is not None:
        thick, first = layer
        ratio = 1.25   # skporo.fem.mesh.gmsh._progression
        rows = math.log1p((ratio - 1) * thick / first) / math.log(ratio)
        ring = 2 * 2 * (2 * math.pi * R / hc) * rows
    return area / TRIANGLE_AREA + ring


def sphere_elements(L=1e-2, radius=None, h=None, h_sphere=None) -> float:
    """Estimated tetrahedra of :func:`skporo.fem.geometry3d.sphere_inclusion_mesh` (same
    defaults), before gmsh runs: the cube at size ``h`` plus the shell where the size
    grows from ``h_sphere`` to ``h`` over ``R/2`` (``4 pi R^2 * 2 * int 1/size^3``)."""
    R = L / 4 if radius is None else radius
    h = L / 8 if h is None else h
    hs = h if h_sphere is None else h_sphere
    count = L**3 / h**3
    if hs < h:
        s = (h - hs) / (R / 2)
        count += 2 * 4 * math.pi * R * R * (1 / hs**2 - 1 / h**2) / (2 * s)
    return count / TETRAHEDRON_VOLUME
