"""3D meshes from gmsh (the cube with a spherical inclusion) and facet matching: the
public names of :mod:`skporo.fem.mesh` this module held, kept importable from here. New
code imports :mod:`skporo.fem.mesh`."""

from __future__ import annotations

from .mesh import FACES, facets_of, sphere_inclusion_mesh

__all__ = ["FACES", "facets_of", "sphere_inclusion_mesh"]
