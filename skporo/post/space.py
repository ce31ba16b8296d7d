"""The function space a result lives in: the problem (mesh, materials, interfaces), its
discretization (:class:`skporo.fem.discretization.Discretization`) and the block layout
of the global vector (:class:`skporo.fem.discretization.Layout`).

A :class:`skporo.post.results.Result` carries one (as a dolfinx ``Function`` carries its
``FunctionSpace``), never the solver that produced it: probes, series, energy and output
read what they need from it, so a result rebuilt from a written series
(:func:`skporo.post.series.open_series`) is post-processed by the same code as a live one.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(eq=False)
class FieldSpace:
    """The fields of a result: ``problem`` (only its ``mesh``, ``materials`` and
    ``interfaces`` are read), ``disc`` (bases and integration domains on
    ``problem.mesh``) and ``layout`` (default ``disc.layout``)."""

    problem: object
    disc: object
    layout: object = None

    def __post_init__(self):
        if self.layout is None:
            self.layout = self.disc.layout

    @classmethod
    def of(cls, obj) -> FieldSpace:
        """The space of anything with ``problem``, ``disc`` and ``layout`` attributes (a
        :class:`skporo.solver.Solver`, read once: the space keeps none of the rest); a
        :class:`FieldSpace` is returned as it is. ``TypeError`` naming what is missing
        otherwise."""
        if isinstance(obj, cls):
            return obj
        missing = [a for a in ("problem", "disc", "layout") if not hasattr(obj, a)]
        if missing:
            raise TypeError(f"space: expected a FieldSpace (or an object with problem, disc "
                            f"and layout), got {type(obj).__name__} without "
                            f"{', '.join(missing)}")
        return cls(obj.problem, obj.disc, obj.layout)

    @property
    def mesh(self):
        """The reference mesh [m] (``disc.mesh``)."""
        return self.disc.mesh

    @property
    def dim(self) -> int:
        """The mesh's dimension (2 or 3)."""
        return int(self.disc.mesh.dim())
