"""Role of interface viscosity in 3D: the cube ``[0, L]^3`` with a spherical inclusion B of
radius L/4 at its centre (the 2D study, :mod:`skporo.studies.inclusion`, with the disk
made a ball and the square a cube).

Parameters and conditions as in 2D, the Z faces joining the X faces as lateral sides:

* bottom (Y = 0): ``u_Y = 0``; top: ``u_Y = u_o (t/t_o)^2``; both impermeable
  (``v_Y`` = the skeleton's) and free tangentially;
* left, right, back, front: permeable and traction-free;
* the rigid motions left by that (translations in X and Z, rotation about Y) removed by
  ``u_X = u_Z = 0`` on the bottom facet nearest ``(L/2, 0, L/2)`` and ``u_X = 0`` on
  the bottom facet nearest ``(L/2, 0, L/4)``;
* quiescent start, BDF2 to ``t_end``.

The conditions are those of the 2D study, written once for both dimensions
(:func:`skporo.studies.inclusion.problem_on`). The sphere is represented by flat
triangles (gmsh, :func:`skporo.fem.mesh.sphere_inclusion_mesh`); no boundary-layer ring
(the 2D study's ring has no 3D twin here), so the pressure jump carries the mesh-scale
wiggles the 2D study measured without it. The message to reproduce is the 2D one: the
tangential jump of the filtration velocity falls with ``mu_S`` over decades, the pressure
jump does not vanish.
"""

from __future__ import annotations

import time

from ..fem.mesh import sphere_inclusion_mesh
from ..model.problem import Problem
from ..post.results import interface_jump_norms
from ..solver import Solver, SolverOptions
from .inclusion import L, problem_on


def sphere_problem(mu_S: float, h: float = L / 6, h_sphere: float | None = L / 12,
                   mesh=None, permeability_factor: float = 100.0) -> Problem:
    """The 3D inclusion problem for interface viscosity ``mu_S`` [Pa s/m], mesh size ``h``
    [m] away from the sphere and ``h_sphere`` [m] on it (:func:`problem_on` of the
    mesh, built here unless ``mesh`` is given)."""
    if not mu_S >= 0:
        raise ValueError(f"mu_S = {mu_S} must be >= 0")
    if mesh is None:
        mesh = sphere_inclusion_mesh(L=L, h=h, h_sphere=h_sphere)
    return problem_on(mesh, mu_S, permeability_factor)


def sphere_jump_norms(solver, x, vs) -> dict:
    """L2 norms over the current sphere of the jumps ``[[v_flt . n]]``, ``|[[v_flt]]_t|``
    (the tangential part, a vector in 3D) and ``[[p]]``: ``{vflt_n, vflt_t, p}``
    (:func:`skporo.post.results.interface_jump_norms`)."""
    return interface_jump_norms(solver, x, vs, "S")


def sphere_sweep(mu_S_list, h: float = L / 6, h_sphere: float | None = L / 12,
                 dt: float = 1e-3, t_end: float = 0.1, progress: bool = False) -> dict:
    """One run per ``mu_S`` on one mesh; JSON-ready dict: the mesh sizes, and per run the
    dofs, the jump norms at ``t_end`` (:func:`sphere_jump_norms`), Newton solves and wall
    time [s]."""
    mesh = sphere_inclusion_mesh(L=L, h=h, h_sphere=h_sphere)
    out = {"h": h, "h_sphere": h_sphere, "dt": dt, "t_end": t_end,
           "elements": int(mesh.nelements), "runs": []}
    for mu in mu_S_list:
        t0 = time.perf_counter()
        solver = Solver(sphere_problem(mu, mesh=mesh))
        res = solver.run(SolverOptions(dt=dt, t_end=t_end, progress=progress))
        out["runs"].append({"mu_S": mu, "dofs": solver.layout.size,
                            "norms": sphere_jump_norms(solver, res.states[-1],
                                                       res.solid_velocities[-1]),
                            "newton": int(sum(res.stats.newton_iterations)),
                            "wall_s": time.perf_counter() - t0})
    return out
