"""The strong equations of the model on manufactured fields, in sympy.

Everything here is a function of the reference coordinates ``X, Y`` and time ``t``:
fields given in current coordinates are composed with ``x = X + u_X``, ``y = Y + u_Y``;
spatial derivatives in the current configuration follow from the chain rule,
``grad_x q = Grad q F^{-1}``; the fluid acceleration is the ALE one,
``a_f = d_t v|_X + (Grad v F^{-1})(v - v_s)``. See ``DESIGN.md`` §1 for the equations.

Sign conventions (written down once, used by the solver too):

* ``m`` points from the minus subdomain (A) into the plus one (B); ``[[q]] = q+ - q-``.
* Sources are the *left-hand sides* of the strong equations with the body forces
  omitted, per unit current volume (per unit current area on the interface). A solver
  adds them as body forces: ``b_s + b_f = mixture_momentum``, ``b_f = fluid_momentum``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import sympy as sp

from . import laws

X, Y, t = sp.symbols("X Y t", real=True)
x, y = sp.symbols("x y", real=True)


class Jets:
    """Primitive fields and their derivatives ("jets") as plain symbols.

    Differentiating the composed, fully substituted expressions makes them explode
    (10^5 operations per source component). Instead every primitive field ``f(X, Y, t)``
    (the displacement components, the pulled-back pressures, velocities, multipliers) is
    represented by symbols ``f__abc`` for ``d^(a+b+c) f / dX^a dY^b dt^c`` and
    derivatives of composite expressions follow from the chain rule (:meth:`D`).
    :meth:`values` turns the jets back into expressions of ``X, Y, t``.
    """

    VARS = (X, Y, t)

    def __init__(self):
        self.base: dict[str, sp.Expr] = {}
        self._info: dict[sp.Symbol, tuple[str, tuple[int, int, int]]] = {}

    def field(self, name: str, expr) -> sp.Symbol:
        """Register primitive field ``name`` with expression ``expr(X, Y, t)``."""
        if name in self.base:
            raise ValueError(f"jet {name!r} registered twice")
        self.base[name] = sp.sympify(expr)
        return self.symbol(name, (0, 0, 0))

    def symbol(self, name, order) -> sp.Symbol:
        s = sp.Symbol(f"{name}__{order[0]}{order[1]}{order[2]}", real=True)
        self._info[s] = (name, tuple(order))
        return s

    def D(self, expr, var):
        """Total derivative of ``expr`` (scalar or matrix) with respect to X, Y or t."""
        if isinstance(expr, sp.MatrixBase):
            return expr.applyfunc(lambda e: self.D(e, var))
        expr = sp.sympify(expr)
        k = self.VARS.index(var)
        out = sp.diff(expr, var)
        for s in expr.free_symbols:
            if s in self._info:
                name, o = self._info[s]
                o2 = list(o)
                o2[k] += 1
                out += sp.diff(expr, s) * self.symbol(name, o2)
        return out

    def used(self, exprs) -> list[sp.Symbol]:
        """Jet symbols appearing in ``exprs``, in a deterministic order."""
        syms = set()
        for e in exprs:
            syms |= {s for s in sp.sympify(e).free_symbols if s in self._info}
        return sorted(syms, key=lambda s: s.name)

    def value(self, s: sp.Symbol) -> sp.Expr:
        """The jet symbol ``s`` as an expression of ``X, Y, t``."""
        name, (a, b, c) = self._info[s]
        e = self.base[name]
        for var, n in zip(self.VARS, (a, b, c)):
            if n:
                e = sp.diff(e, var, n)
        return e

#: Keys of volume sources (per subdomain) and of interface sources.
VOLUME_SOURCES = ("mixture_momentum", "fluid_momentum", "mass")
INTERFACE_SOURCES = ("interface_mass", "interface_mixture",
                     "interface_fluid_minus", "interface_fluid_plus")
#: Exact fields available per subdomain (reference gradients ``grad_*``).
VOLUME_FIELDS = ("u_s", "v_s", "v_f", "p", "grad_u_s", "grad_v_f", "grad_p", "J", "T_f", "T_s")
INTERFACE_FIELDS = ("iota", "m")


@dataclass
class Material:
    """Per-subdomain parameters (`tab:mms-properties`), SI units.

    rho_s, rho_f: true densities [kg/m^3]; mu_D, mu_B_bar, mu_f_bar: viscosities [Pa s];
    phi_Rs: referential solid volume fraction [-]; kappa_s: permeability [m^2];
    mu_Re: shear modulus [Pa].
    """

    rho_s: float
    rho_f: float
    mu_D: float
    mu_B_bar: float
    mu_f_bar: float
    phi_Rs: float
    kappa_s: float
    mu_Re: float

    def check(self, where: str) -> None:
        if not 0.0 <= self.phi_Rs < 1.0:
            raise ValueError(f"material {where!r}: phi_Rs = {self.phi_Rs} must lie in [0, 1)")
        if self.phi_Rs > 0 and not self.kappa_s > 0:
            raise ValueError(f"material {where!r}: kappa_s = {self.kappa_s} must be > 0 "
                             "where there is solid")
        for name in ("rho_s", "rho_f", "mu_D", "mu_B_bar", "mu_f_bar", "mu_Re"):
            if getattr(self, name) < 0:
                raise ValueError(f"material {where!r}: {name} = {getattr(self, name)} "
                                 "must be >= 0")


@dataclass
class SubdomainFields:
    """Manufactured fields of one subdomain: pressure (current coordinates allowed) and
    fluid velocity, either ``darcy`` (``v_f = v_s - kappa/(mu_D phi_f) grad p`` as in
    `eq: mms vfe`, with its own ``kappa``) or explicit components (current coords allowed)."""

    p: sp.Expr
    v_f: tuple[sp.Expr, sp.Expr] | None = None
    darcy_kappa: float | None = None


@dataclass
class Interface:
    """An interface between subdomains ``minus`` (A) and ``plus`` (B): the zero level set of
    ``level_set(X, Y)``, negative on the minus side; ``m_s = Grad ls / |Grad ls|``."""

    name: str
    minus: str
    plus: str
    level_set: sp.Expr
    mu_S: float


@dataclass
class CaseSpec:
    """Everything that defines a manufactured-solution case, in sympy form."""

    name: str
    u: tuple[sp.Expr, sp.Expr]
    subdomains: dict[str, SubdomainFields]
    materials: dict[str, Material]
    interfaces: list[Interface]
    iota: dict[str, sp.Expr] = field(default_factory=dict)
    description: str = ""
    parameters: dict[str, float] = field(default_factory=dict)
    geometry: dict = field(default_factory=dict)


def compose(expr, u):
    """Pull a field given in current coordinates back to the solid reference."""
    return sp.sympify(expr).subs({x: X + u[0], y: Y + u[1]}, simultaneous=True)


def sym(A):
    return (A + A.T) / 2


class Kinematics:
    """Kinematics of the solid motion ``x = X + u(X, t)`` (`sec: Basics`), on jets."""

    def __init__(self, jets: Jets, u):
        self.jets = jets
        self.u_expr = tuple(sp.sympify(c) for c in u)
        self.u = sp.Matrix([jets.field("uX", u[0]), jets.field("uY", u[1])])
        self.F = sp.eye(2) + self.grad_vec(self.u)
        self.J = self.F.det()
        self.Finv = self.F.adjugate() / self.J
        self.v_s = self.dt(self.u)
        self.a_s = self.dt(self.v_s)

    def dt(self, q):
        """Time derivative at fixed reference point X."""
        return self.jets.D(q, t)

    def grad_vec(self, q) -> sp.Matrix:
        """``Grad q`` of a 2-vector: ``G[i, K] = dq_i/dX_K``."""
        D = self.jets.D
        return sp.Matrix(2, 2, lambda i, K: D(q[i], (X, Y)[K]))

    def grad(self, f) -> sp.Matrix:
        """``Grad f`` of a scalar (reference gradient)."""
        return sp.Matrix([self.jets.D(f, X), self.jets.D(f, Y)])

    def grad_x(self, f) -> sp.Matrix:
        """Current-configuration gradient of a scalar: ``F^{-T} Grad f``."""
        return self.Finv.T * self.grad(f)

    def grad_x_vec(self, q) -> sp.Matrix:
        """Current-configuration gradient of a vector: ``Grad q F^{-1}``."""
        return self.grad_vec(q) * self.Finv

    def div_x_vec(self, q):
        return self.grad_x_vec(q).trace()

    def div_x_tensor(self, T: sp.Matrix) -> sp.Matrix:
        """``(div_x T)_i = dT_ij/dx_j = dT_ij/dX_K Finv_Kj``."""
        D = self.jets.D
        return sp.Matrix([
            sum(D(T[i, j], (X, Y)[K]) * self.Finv[K, j] for j in range(2) for K in range(2))
            for i in range(2)])

    def nanson(self, m_s: sp.Matrix) -> sp.Matrix:
        """``J F^{-T} m_s``: current area vector per unit reference area (Nanson)."""
        return self.J * self.Finv.T * m_s

    def pull_back(self, name: str, expr) -> sp.Symbol:
        """Register a field given in current coordinates (``x, y``) as a primitive jet."""
        return self.jets.field(name, compose(expr, self.u_expr))


class Subdomain:
    """All strong-form quantities of one subdomain on the manufactured fields."""

    def __init__(self, name: str, kin: Kinematics, fields: SubdomainFields, mat: Material):
        self.kin, self.mat = kin, mat
        k = kin
        self.phi_s = mat.phi_Rs / k.J
        self.phi_f = 1 - self.phi_s
        self.p = k.pull_back(f"p_{name}", fields.p)
        self.grad_x_p = k.grad_x(self.p)
        if fields.v_f is None:
            kappa = fields.darcy_kappa if fields.darcy_kappa is not None else mat.kappa_s
            if mat.mu_D == 0:
                raise ValueError(f"subdomain {name!r}: darcy fluid velocity needs mu_D > 0")
            # `eq: mms vfe`: v_f = v_s - (phi_f / gamma) grad p, gamma = mu_D phi_f^2 / kappa
            self.v = k.v_s - kappa / (mat.mu_D * self.phi_f) * self.grad_x_p
        else:
            self.v = sp.Matrix([k.pull_back(f"v{c}_{name}", e) for c, e in zip("xy", fields.v_f)])
        self.w = self.v - k.v_s
        self.v_flt = self.phi_f * self.w
        self.rho_s = mat.rho_s * self.phi_s
        self.rho_f = mat.rho_f * self.phi_f
        D_s = sym(k.grad_x_vec(k.v_s))
        D_f = sym(k.grad_x_vec(self.v))
        mu_f = laws.fluid_viscosity(self.phi_f, mat.mu_f_bar)
        mu_B = laws.brinkman_viscosity(self.phi_f, mat.mu_B_bar)
        self.T_e = laws.neo_hookean_plane_strain(k.F, mat.phi_Rs, mat.mu_Re)
        self.T_sv = 2 * mu_B * (D_s - D_f)
        self.T_fv = 2 * mu_f * D_f + 2 * mu_B * (D_f - D_s)
        self.f_f = -laws.darcy_coefficient(self.phi_f, mat.mu_D, mat.kappa_s) * self.w
        self.a_f = k.dt(self.v) + k.grad_x_vec(self.v) * self.w
        I = sp.eye(2)
        self.T_s = -self.phi_s * self.p * I + self.T_e + self.T_sv
        self.T_f = -self.phi_f * self.p * I + self.T_fv

    # -- strong equations -------------------------------------------------------------
    def mixture_momentum(self) -> sp.Matrix:
        """`eq: balance of momentum mixture from variation`, with T_s + T_f = -p I + extra."""
        k = self.kin
        return (self.rho_s * k.a_s + self.rho_f * self.a_f + self.grad_x_p
                - k.div_x_tensor(self.T_e + self.T_sv + self.T_fv))

    def fluid_momentum(self) -> sp.Matrix:
        """`eq: balance of momentum fluid from variation` with `eq: pf and ff full form`."""
        return (self.rho_f * self.a_f + self.phi_f * self.grad_x_p
                - self.kin.div_x_tensor(self.T_fv) - self.f_f)

    def mass(self):
        """`eq: div vvavg constraint expanded`: ``div(v_s + v_flt)``."""
        return self.kin.div_x_vec(self.kin.v_s + self.v_flt)


class Derivation:
    """Sources and exact fields of a case, as sympy expressions in jets (see :class:`Jets`).

    ``volume[(key, subdomain)]`` and ``interface[(key, interface)]`` hold sympy matrices
    (vectors as 2x1, tensors as 2x2) or scalars; ``jets.value`` turns the jet symbols into
    expressions of ``X, Y, t``.
    """

    def __init__(self, spec: CaseSpec):
        self.spec = spec
        for name, mat in spec.materials.items():
            mat.check(name)
        self.jets = Jets()
        self.kin = k = Kinematics(self.jets, spec.u)
        self.sub = {name: Subdomain(name, k, f, spec.materials[name])
                    for name, f in spec.subdomains.items()}
        self.volume: dict[tuple[str, str], object] = {}
        self.interface: dict[tuple[str, str], object] = {}
        for name, s in self.sub.items():
            self.volume.update({
                ("mixture_momentum", name): s.mixture_momentum(),
                ("fluid_momentum", name): s.fluid_momentum(),
                ("mass", name): s.mass(),
                ("u_s", name): k.u, ("v_s", name): k.v_s, ("v_f", name): s.v,
                ("p", name): s.p, ("grad_u_s", name): k.grad_vec(k.u),
                ("grad_v_f", name): k.grad_vec(s.v), ("grad_p", name): k.grad(s.p),
                ("J", name): k.J, ("T_f", name): s.T_f, ("T_s", name): s.T_s,
            })
        for itf in spec.interfaces:
            self.interface.update(self._interface(itf))

    def _interface(self, itf: Interface):
        k = self.kin
        g = sp.Matrix([sp.diff(itf.level_set, X), sp.diff(itf.level_set, Y)])
        m_s = g / sp.sqrt(g.dot(g))
        N = k.nanson(m_s)
        m = N / sp.sqrt(N.dot(N))
        iota = k.pull_back(f"iota_{itf.name}", self.spec.iota[itf.name])
        A, B = self.sub[itf.minus], self.sub[itf.plus]
        jump_vflt = B.v_flt - A.v_flt

        def mixture_flux(s):
            # (rho_f w (x) w - T_s - T_f) m
            return s.rho_f * s.w * s.w.dot(m) - (s.T_s + s.T_f) * m

        def fluid_condition(s):
            # `eq: final abstract form of the jump condition of the fluid momentum`
            k_f = s.rho_f * s.v.dot(s.v) / 2
            d = s.rho_f * s.w.dot(m)
            return (k_f * m - d * s.v + s.phi_f * iota * m + s.T_f * m
                    - s.phi_f * itf.mu_S * jump_vflt / 2)

        n = itf.name
        return {
            ("interface_mass", n): jump_vflt.dot(m),
            ("interface_mixture", n): mixture_flux(B) - mixture_flux(A),
            ("interface_fluid_minus", n): fluid_condition(A),
            ("interface_fluid_plus", n): fluid_condition(B),
            ("iota", n): iota,
            ("m", n): m,
        }

    def expressions(self, key: str, where: str):
        """The sympy object for ``key`` on subdomain or interface ``where``."""
        table = self.interface if (key, where) in self.interface else self.volume
        try:
            return table[(key, where)]
        except KeyError:
            raise KeyError(f"no quantity {key!r} on {where!r}") from None
