"""Meshes (2D and 3D): the public names of :mod:`skporo.fem.mesh`, kept importable from
here (``from skporo.fem.geometry import stacked_rectangles`` as before). New code imports
:mod:`skporo.fem.mesh`."""

from __future__ import annotations

from .mesh import (
    DIAGONALS,
    bend_interfaces,
    bend_interfaces_3d,
    check_mesh,
    graded_spacing,
    inclusion_mesh,
    read_mesh,
    stacked_boxes,
    stacked_rectangles,
)

__all__ = ["DIAGONALS", "bend_interfaces", "bend_interfaces_3d", "check_mesh",
           "graded_spacing", "inclusion_mesh", "read_mesh", "stacked_boxes",
           "stacked_rectangles"]
