"""Meshes with tagged subdomains, boundaries and interfaces.

Convention used everywhere in skporo: a mesh is a scikit-fem mesh (:class:`skfem.MeshTri`,
``MeshTri2``, ``MeshTet`` or ``MeshTet2``) whose ``mesh.subdomains`` maps a subdomain name
to element indices and whose ``mesh.boundaries`` maps a tag to facet indices. Interfaces
are facet tags too (facets shared by two subdomains). Lengths in [m].

One job per module:

* :mod:`.structured`: rectangles and boxes stacked in Y (:func:`stacked_rectangles`,
  :func:`stacked_boxes`, :func:`graded_spacing`);
* :mod:`.curved`: their interfaces moved onto graphs (:func:`bend_interfaces`, in 2D and
  3D);
* :mod:`.gmsh`: the inclusion geometries meshed by gmsh (:func:`inclusion_mesh`,
  :func:`sphere_inclusion_mesh`);
* :mod:`.reading`: meshes from files (:func:`read_mesh`);
* :mod:`.tags`: tagged meshes from raw arrays (:func:`build_tagged_mesh`,
  :func:`facets_of`);
* :mod:`.checks`: validation (:func:`check_mesh`).
"""

from __future__ import annotations

from .checks import check_mesh
from .curved import bend_interfaces, bend_interfaces_3d
from .gmsh import FACES, inclusion_mesh, sphere_inclusion_mesh
from .reading import read_mesh
from .structured import DIAGONALS, graded_spacing, stacked_boxes, stacked_rectangles
from .tags import build_tagged_mesh, facets_of

__all__ = ["DIAGONALS", "FACES", "bend_interfaces", "bend_interfaces_3d",
           "build_tagged_mesh", "check_mesh", "facets_of", "graded_spacing",
           "inclusion_mesh", "read_mesh", "sphere_inclusion_mesh", "stacked_boxes",
           "stacked_rectangles"]
