"""Problem definition: mesh, materials, interfaces, boundary and initial data (SI units)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

from .materials import Material


@dataclass
class InterfaceSpec:
    """A permeable interface: facet tag between subdomains ``minus`` and ``plus``
    (``m`` from minus into plus) with interface viscosity ``mu_S`` [Pa s/m]."""

    minus: str
    plus: str
    mu_S: float = 0.0


@dataclass
class Dirichlet:
    """Prescribed ``u`` (solid displacement [m]) or ``v`` (fluid velocity [m/s]) on tags.

    ``value(X, Y, t, subdomain)`` returns ``(2, n)`` (or ``(n,)`` for one component);
    ``component`` is ``None`` (both), ``0`` (x) or ``1`` (y). ``subdomains`` limits a ``v``
    condition to some subdomains (default: all adjacent)."""

    field: str
    tags: tuple[str, ...]
    value: Callable | float = 0.0
    component: int | None = None
    subdomains: tuple[str, ...] | None = None


@dataclass
class Traction:
    """Natural condition on tags: the fluid's partial traction ``(-phi_f p I + T_f^v) n``
    (``kind="fluid"``) or the mixture's total traction ``(T_s + T_f) n`` (``"mixture"``),
    per unit current area [Pa]. ``value(X, Y, t, subdomain)`` returns a traction ``(2, n)``
    or a stress ``(2, 2, n)`` (then ``T n`` with the current normal). Zero by default."""

    kind: str
    tags: tuple[str, ...]
    value: Callable | None = None


@dataclass
class Problem:
    """A poroelastic interface problem.

    Parameters
    ----------
    mesh : skfem.MeshTri
        Reference configuration with ``subdomains`` and ``boundaries`` tags [m].
    materials : dict
        Subdomain name -> :class:`Material`.
    interfaces : dict
        Facet tag -> :class:`InterfaceSpec`.
    dirichlet, tractions : lists
        Boundary conditions by tag. Untreated outer boundary parts carry zero traction
        (mixture and fluid).
    sources : object, optional
        Anything with ``source(key, X, Y, t, where)`` (an :class:`mms.Case`): volume and
        interface residual sources, added as body forces.
    body_force_solid, body_force_fluid : callable, optional
        ``(X, Y, t, subdomain) -> (2, n)`` [N/m^3] per unit current volume.
    initial : callable, optional
        ``(field, X, Y, where) -> values`` for ``u_s``, ``v_f``, ``p``, ``iota`` at t = 0;
        default: quiescent (zero).
    history : callable, optional
        ``(field, X, Y, where, t) -> values`` (``u_s``, ``v_s``, ``v_f``, ``p``, ``iota``)
        for ``t <= 0``: with it, BDF2 starts from the exact history at ``0`` and ``-dt``
        (manufactured solutions); without it the first step is BDF1.
    iota_value : callable, optional
        ``(X, Y, t, interface) -> (n,)`` data for the multiplier dofs that are condensed
        (interface end points on a Dirichlet boundary of ``v``); default zero.
    rigid_skeleton : bool
        Prescribe ``u_s = 0`` everywhere (a rigid porous skeleton; `subsec: A classic
        problem`). Required when a subdomain is a pure fluid (``phi_Rs = 0``), whose
        displacement has no stiffness of its own.
    """

    mesh: object
    materials: dict[str, Material]
    interfaces: dict[str, InterfaceSpec] = field(default_factory=dict)
    dirichlet: list[Dirichlet] = field(default_factory=list)
    tractions: list[Traction] = field(default_factory=list)
    sources: object | None = None
    body_force_solid: Callable | None = None
    body_force_fluid: Callable | None = None
    initial: Callable | None = None
    history: Callable | None = None
    iota_value: Callable | None = None
    rigid_skeleton: bool = False

    def check(self) -> None:
        """Validate names, tags and parameters before any long computation."""
        subs = self.mesh.subdomains or {}
        tags = self.mesh.boundaries or {}
        for k in subs:
            if k not in self.materials:
                raise ValueError(f"subdomain {k!r} has no material")
        for k, m in self.materials.items():
            if k not in subs:
                raise ValueError(f"material given for unknown subdomain {k!r} "
                                 f"(subdomains: {', '.join(subs)})")
            m.check(k)
            if m.phi_Rs == 0 and not self.rigid_skeleton:
                raise ValueError(f"subdomain {k!r} is a pure fluid (phi_Rs = 0): its solid "
                                 "displacement has no stiffness; use rigid_skeleton=True")
        for s, itf in self.interfaces.items():
            if itf.mu_S < 0:
                raise ValueError(f"interface {s!r}: mu_S = {itf.mu_S} must be >= 0")
        for bc in list(self.dirichlet) + list(self.tractions):
            for tag in bc.tags:
                if tag not in tags:
                    raise ValueError(f"{type(bc).__name__}: unknown boundary tag {tag!r} "
                                     f"(tags: {', '.join(tags)})")
        for bc in self.dirichlet:
            if bc.field not in ("u", "v"):
                raise ValueError(f"Dirichlet: field must be 'u' or 'v', got {bc.field!r}")
            if bc.component not in (None, 0, 1):
                raise ValueError(f"Dirichlet: component must be None, 0 or 1, got {bc.component!r}")
        for bc in self.tractions:
            if bc.kind not in ("fluid", "mixture"):
                raise ValueError(f"Traction: kind must be 'fluid' or 'mixture', got {bc.kind!r}")
