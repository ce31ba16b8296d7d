"""The strong equations of the model on manufactured fields, in sympy.

Everything here is a function of the reference coordinates ``X, Y`` and time ``t``;
spatial derivatives in the current configuration follow from the chain rule,
``grad_x q = Grad q F^{-1}``; the fluid acceleration is the ALE one,
``a_f = d_t v|_X + (Grad v F^{-1})(v - v_s)``. See ``DESIGN.md`` §1 for the equations.

Sign conventions (written down once, used by the solver too):

* ``m`` points from the minus subdomain (A) into the plus one (B); ``[[q]] = q+ - q-``.
* Sources are the *left-hand sides* of the strong equations with the body forces
  omitted, per unit current volume (per unit current area on the interface). A solver
  adds them as body forces: ``b_s + b_f = mixture_momentum``, ``b_f = fluid_momentum``.

Representation (see :class:`Jets`): the expressions are written in *jets* -- symbols for
the primitive fields and their partial derivatives -- and in named *intermediates*
(``J``, ``Finv01``, ``Te_A_00``, ...) whose derivatives are themselves intermediates, so
that nothing is ever expanded into one huge expression. The generated code evaluates the
jets, then the intermediates in dependency order, then the source.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import sympy as sp

from . import laws
from .parameters import check_material

X, Y, t = sp.symbols("X Y t", real=True)
x, y = sp.symbols("x y", real=True)


def _bump(order, k):
    o = list(order)
    o[k] += 1
    return tuple(o)


#: Derivative operators: total derivatives in the reference frame (``X``, ``Y``, ``t`` at
#: fixed ``X``) and partial derivatives in current coordinates (``x``, ``y`` at fixed t).
#: Within each family they commute; across families they do not.
REFERENCE_OPS = "XYt"
CURRENT_OPS = "xy"


def _normalize(ops):
    """Sort each maximal run of commuting operators (same family)."""
    out, run = [], []
    for o in ops:
        if run and (o in REFERENCE_OPS) != (run[-1] in REFERENCE_OPS):
            out += sorted(run)
            run = []
        run.append(o)
    return tuple(out + sorted(run))


class Jets:
    """Primitive fields, their derivatives ("jets") and named intermediates, as symbols.

    * A *reference* field ``f(X, Y, t)`` (the displacement components, and fields that
      depend explicitly on ``X, Y``) has jets ``f__abc`` for
      ``d^(a+b+c) f / dX^a dY^b dt^c``.
    * A *current* field ``P(x, y, t)`` (pressure, multiplier, explicit fluid velocity,
      given in current coordinates) has jets ``P__cabc`` for the partial derivatives
      ``d^(a+b+c) P / dx^a dy^b dt^c`` evaluated at ``x = X + u_X(X, Y, t)``,
      ``y = Y + u_Y``. Their total derivatives follow from the chain rule,
      ``D_X P_abc = P_(a+1)bc (1 + uX_X) + P_a(b+1)c uY_X`` (and likewise for ``Y``),
      ``D_t P_abc = P_ab(c+1) + P_(a+1)bc uX_t + P_a(b+1)c uY_t``; composing first and
      differentiating afterwards would make the third derivatives explode.
    * An *intermediate* ``q = define(name, expr)`` stands for ``expr`` (in jets, other
      intermediates and ``X, Y, t``). Its derivatives are intermediates too, named by the
      operators applied (``J__XY``, ``Te_A_00__x``): ``X, Y, t`` for total derivatives in
      the reference frame, ``x, y`` for current-coordinate derivatives at fixed ``t``.
      Each is defined on first use from its canonical predecessor (the same operator
      list without its last entry, after sorting runs of commuting operators), so every
      definition is independent of the order in which derivatives are requested.

    :meth:`D` differentiates with respect to ``X``, ``Y`` or ``t`` (at fixed ``X``),
    :meth:`Dx` with respect to the current coordinate ``x_j`` (``d/dx_j = Finv_Kj
    d/dX_K``, exact on the jets of current fields); :meth:`used` and :meth:`intermediates`
    list what an expression needs; :meth:`value` gives a primitive jet as an expression of
    ``X, Y, t`` and :meth:`definition` an intermediate's defining expression.
    """

    VARS = (X, Y, t)

    def __init__(self):
        self.base: dict[str, sp.Expr] = {}
        self.kind: dict[str, str] = {}
        self._info: dict[sp.Symbol, tuple[str, tuple[int, int, int]]] = {}
        self._defs: dict[sp.Symbol, sp.Expr] = {}
        self._inter: dict[sp.Symbol, tuple[str, tuple[str, ...]]] = {}
        self._known: dict[tuple, sp.Expr] = {}
        self._names: set[str] = set()
        #: displacement jets ``(uX, uY)``, for the chain rule of current fields
        self.motion: tuple[sp.Symbol, sp.Symbol] | None = None
        #: ``F^{-1}`` (2x2 of intermediates), for current derivatives of reference fields
        self.finv: sp.Matrix | None = None

    # -- registration ------------------------------------------------------------------
    def _new_name(self, name):
        if name in self._names:
            raise ValueError(f"jet {name!r} registered twice")
        self._names.add(name)

    def field(self, name: str, expr) -> sp.Symbol:
        """Register reference field ``name`` with expression ``expr(X, Y, t)``."""
        self._new_name(name)
        self.base[name] = sp.sympify(expr)
        self.kind[name] = "reference"
        return self.symbol(name, (0, 0, 0))

    def current_field(self, name: str, expr) -> sp.Symbol:
        """Register field ``name`` given as ``expr(x, y, t)`` in current coordinates."""
        if self.motion is None:
            raise ValueError("current-coordinate fields need the motion (set Jets.motion)")
        self._new_name(name)
        self.base[name] = sp.sympify(expr)
        self.kind[name] = "current"
        return self.symbol(name, (0, 0, 0))

    def symbol(self, name, order) -> sp.Symbol:
        """The jet of primitive field ``name`` of derivative order ``(a, b, c)``."""
        order = tuple(order)
        s = self._known.get(("jet", name, order))
        if s is None:
            c = "c" if self.kind[name] == "current" else ""
            s = sp.Symbol(f"{name}__{c}{order[0]}{order[1]}{order[2]}", real=True)
            self._info[s] = (name, order)
            self._known[("jet", name, order)] = s
        return s

    def define(self, name: str, expr):
        """Intermediate ``name`` standing for ``expr``; numbers are returned as they are."""
        expr = sp.sympify(expr)
        if expr.is_Number or self._is_affine_alias(expr):
            return expr
        self._new_name(name)
        return self._intermediate(name, (), expr)

    def _is_affine_alias(self, expr) -> bool:
        """``a*s + b`` of one jet or intermediate ``s``: kept inline (no numpy op saved
        by naming it, and its constants fold into the expressions that use it)."""
        free = expr.free_symbols
        if len(free) != 1:
            return False
        (s,) = free
        return (s in self._info or s in self._defs) and sp.diff(expr, s).is_Number

    def _intermediate(self, name, ops, expr):
        if expr.is_Number:
            self._known[("def", name, ops)] = expr
            return expr
        s = sp.Symbol(f"{name}__{''.join(ops)}" if ops else name, real=True)
        self._defs[s] = expr
        self._inter[s] = (name, ops)
        self._known[("def", name, ops)] = s
        return s

    def _derived(self, name, ops):
        """Intermediate ``name`` differentiated by ``ops`` (created on first use)."""
        got = self._known.get(("def", name, ops))
        if got is not None:
            return got
        base = self._derived(name, ops[:-1])
        op = ops[-1]
        if base not in self._defs:
            expr = sp.Integer(0)
        else:
            expr = self._apply(self._defs[base], op)
        return self._intermediate(name, ops, expr)

    # -- differentiation ---------------------------------------------------------------
    def is_current(self, s) -> bool:
        return s in self._info and self.kind[self._info[s][0]] == "current"

    def jet_info(self, s) -> tuple[str, tuple[int, int, int]]:
        """``(field name, derivative order)`` of the primitive jet ``s``."""
        return self._info[s]

    def partial_x(self, s, i):
        """``d s / dx_i`` (current-coordinate partial) of a current jet ``s``."""
        name, o = self._info[s]
        return self.symbol(name, _bump(o, i))

    def _D_symbol(self, s, op):
        if s in self._inter:
            name, ops = self._inter[s]
            return self._derived(name, _normalize(ops + (op,)))
        name, o = self._info[s]
        kind = self.kind[name]
        if op in CURRENT_OPS:
            j = CURRENT_OPS.index(op)
            if kind == "current":
                return self.symbol(name, _bump(o, j))
            if self.finv is None:
                raise ValueError("current derivatives need F^-1 (set Jets.finv)")
            return sum(self.symbol(name, _bump(o, K)) * self.finv[K, j] for K in range(2))
        k = REFERENCE_OPS.index(op)
        if kind == "reference":
            return self.symbol(name, _bump(o, k))
        uX, uY = self.motion
        dx = (1 if k == 0 else 0) + self._D_symbol(uX, op)
        dy = (1 if k == 1 else 0) + self._D_symbol(uY, op)
        out = self.symbol(name, _bump(o, 0)) * dx + self.symbol(name, _bump(o, 1)) * dy
        if k == 2:
            out += self.symbol(name, _bump(o, 2))
        return out

    def _apply(self, expr, op):
        if isinstance(expr, sp.MatrixBase):
            return expr.applyfunc(lambda e: self._apply(e, op))
        expr = sp.sympify(expr)
        if op in REFERENCE_OPS:
            out = sp.diff(expr, self.VARS[REFERENCE_OPS.index(op)])
        else:
            # explicit X, Y dependence (e.g. a level set): d/dx_j = Finv_Kj d/dX_K
            out = sp.Integer(0)
            for K, V in enumerate((X, Y)):
                if expr.has(V):
                    out += sp.diff(expr, V) * self.finv[K, CURRENT_OPS.index(op)]
        syms = [s for s in expr.free_symbols if s in self._info or s in self._inter]
        for s in sorted(syms, key=lambda s: s.name):
            ds = self._D_symbol(s, op)
            if ds != 0:
                out += sp.diff(expr, s) * ds
        return out

    def D(self, expr, var):
        """Total derivative of ``expr`` (scalar or matrix) with respect to X, Y or t
        (the latter at fixed reference point)."""
        return self._apply(expr, REFERENCE_OPS[self.VARS.index(var)])

    def Dx(self, expr, j):
        """Derivative of ``expr`` with respect to the current coordinate ``x_j`` at
        fixed time."""
        return self._apply(expr, CURRENT_OPS[j])

    # -- inspection --------------------------------------------------------------------
    def intermediates(self, exprs) -> list[sp.Symbol]:
        """Intermediates that ``exprs`` need, each after the ones its definition uses."""
        order, seen = [], set()

        def visit(s):
            if s in seen:
                return
            seen.add(s)
            for r in sorted(self._defs[s].free_symbols & self._defs.keys(), key=lambda r: r.name):
                visit(r)
            order.append(s)

        for e in exprs:
            for s in sorted(sp.sympify(e).free_symbols & self._defs.keys(), key=lambda s: s.name):
                visit(s)
        return order

    def used(self, exprs) -> list[sp.Symbol]:
        """Primitive jet symbols that ``exprs`` need (also through intermediates), sorted."""
        exprs = [sp.sympify(e) for e in exprs]
        exprs += [self._defs[s] for s in self.intermediates(exprs)]
        syms = set()
        for e in exprs:
            syms |= {s for s in e.free_symbols if s in self._info}
        return sorted(syms, key=lambda s: s.name)

    def definition(self, s: sp.Symbol) -> sp.Expr:
        """The defining expression of intermediate ``s``."""
        return self._defs[s]

    def code_value(self, s: sp.Symbol) -> sp.Expr:
        """A primitive jet as an expression of ``X, Y, t`` (reference) or ``x, y, t``
        (current fields, before composition with the motion)."""
        name, (a, b, c) = self._info[s]
        e = self.base[name]
        vars_ = (X, Y, t) if self.kind[name] == "reference" else (x, y, t)
        for var, n in zip(vars_, (a, b, c)):
            if n:
                e = sp.diff(e, var, n)
        return e

    def value(self, s: sp.Symbol) -> sp.Expr:
        """The primitive jet ``s`` as an expression of ``X, Y, t``."""
        e = self.code_value(s)
        if self.kind[self._info[s][0]] == "current":
            uX, uY = (self.base[self._info[m][0]] for m in self.motion)
            e = e.subs({x: X + uX, y: Y + uY}, simultaneous=True)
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
        """:func:`mms.parameters.check_material` (the check ``skporo`` uses too)."""
        check_material(self, where)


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
        self.jets = J_ = jets
        self.u_expr = tuple(sp.sympify(c) for c in u)
        self.u = sp.Matrix([J_.field("uX", u[0]), J_.field("uY", u[1])])
        J_.motion = (self.u[0], self.u[1])
        self.F = sp.eye(2) + self.grad_vec(self.u)
        self.J = J_.define("J", self.F.det())
        self.Jinv = J_.define("Jinv", 1 / self.J)
        adj = self.F.adjugate()
        self.Finv = sp.Matrix(2, 2, lambda i, j: J_.define(f"Finv{i}{j}", adj[i, j] * self.Jinv))
        J_.finv = self.Finv
        self.v_s = self.dt(self.u)
        self.a_s = self.dt(self.v_s)
        G = self.grad_x_vec(self.v_s)
        self.L_s = sp.Matrix(2, 2, lambda i, j: J_.define(f"Ls{i}{j}", G[i, j]))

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
        """Current-configuration gradient of a scalar (``F^{-T} Grad f``)."""
        return sp.Matrix([self.jets.Dx(f, 0), self.jets.Dx(f, 1)])

    def grad_x_vec(self, q) -> sp.Matrix:
        """Current-configuration gradient of a vector (``Grad q F^{-1}``)."""
        return sp.Matrix(2, 2, lambda i, j: self.jets.Dx(q[i], j))

    def div_x_vec(self, q):
        return sum(self.jets.Dx(q[j], j) for j in range(2))

    def div_x_tensor(self, T: sp.Matrix) -> sp.Matrix:
        """``(div_x T)_i = dT_ij/dx_j``."""
        return sp.Matrix([sum(self.jets.Dx(T[i, j], j) for j in range(2)) for i in range(2)])

    def nanson(self, m_s: sp.Matrix) -> sp.Matrix:
        """``J F^{-T} m_s = cof(F) m_s``: current area vector per unit reference area
        (Nanson)."""
        return self.F.adjugate().T * m_s

    def current_field(self, name: str, expr) -> sp.Symbol:
        """Register a field given in current coordinates (``x, y``, ``t``) as a jet;
        one that also depends explicitly on ``X, Y`` is composed with the motion and
        registered as a reference field."""
        expr = sp.sympify(expr)
        if expr.free_symbols & {X, Y}:
            return self.jets.field(name, compose(expr, self.u_expr))
        return self.jets.current_field(name, expr)

    def define_matrix(self, name: str, M: sp.Matrix, symmetric=False) -> sp.Matrix:
        """Intermediates ``name_ij`` for the entries of ``M`` (``M_10 := M_01`` if
        ``symmetric``)."""
        d = self.jets.define
        if symmetric:
            m00, m01, m11 = (d(f"{name}_{ij}", M[int(ij[0]), int(ij[1])])
                             for ij in ("00", "01", "11"))
            return sp.Matrix([[m00, m01], [m01, m11]])
        return sp.Matrix(2, 2, lambda i, j: d(f"{name}_{i}{j}", M[i, j]))


class Subdomain:
    """All strong-form quantities of one subdomain on the manufactured fields."""

    def __init__(self, name: str, kin: Kinematics, fields: SubdomainFields, mat: Material):
        self.kin, self.mat = kin, mat
        k = kin
        d = k.jets.define
        self.phi_s = d(f"phis_{name}", mat.phi_Rs * k.Jinv)
        self.phi_f = d(f"phif_{name}", 1 - self.phi_s)
        self.p = k.current_field(f"p_{name}", fields.p)
        self.grad_x_p = k.grad_x(self.p)
        if fields.v_f is None:
            kappa = fields.darcy_kappa if fields.darcy_kappa is not None else mat.kappa_s
            if mat.mu_D == 0:
                raise ValueError(f"subdomain {name!r}: darcy fluid velocity needs mu_D > 0")
            # `eq: mms vfe`: v_f = v_s - (phi_f / gamma) grad p, gamma = mu_D phi_f^2 / kappa
            c = d(f"kd_{name}", kappa / (mat.mu_D * self.phi_f))
            v = k.v_s - c * self.grad_x_p
            self.v = sp.Matrix([d(f"v{i}_{name}", v[i]) for i in range(2)])
        else:
            self.v = sp.Matrix([k.current_field(f"v{c}_{name}", e)
                                for c, e in zip("xy", fields.v_f)])
        self.w = self.v - k.v_s
        self.v_flt = sp.Matrix([d(f"vflt{i}_{name}", self.phi_f * self.w[i]) for i in range(2)])
        self.rho_s = mat.rho_s * self.phi_s
        self.rho_f = mat.rho_f * self.phi_f
        self.L_f = k.define_matrix(f"Lf_{name}", k.grad_x_vec(self.v))
        D_s = sym(k.L_s)
        D_f = sym(self.L_f)
        mu_f = d(f"muf_{name}", laws.fluid_viscosity(self.phi_f, mat.mu_f_bar))
        mu_B = d(f"muB_{name}", laws.brinkman_viscosity(self.phi_f, mat.mu_B_bar))
        self.T_e = k.define_matrix(
            f"Te_{name}", laws.neo_hookean_plane_strain(k.F, mat.phi_Rs, mat.mu_Re, J=k.J),
            symmetric=True)
        # T_fv = 2 mu_f D_f + 2 mu_B (D_f - D_s) and T_sv = -2 mu_B (D_f - D_s): the
        # Brinkman stresses are internal to the mixture, T_sv + T_fv = 2 mu_f D_f.
        T_mf = k.define_matrix(f"Tmf_{name}", 2 * mu_f * D_f, symmetric=True)
        T_B = k.define_matrix(f"TB_{name}", 2 * mu_B * (D_f - D_s), symmetric=True)
        self.T_sv = -T_B
        self.T_fv = k.define_matrix(f"Tfv_{name}", T_mf + T_B, symmetric=True)
        gamma = d(f"gam_{name}", laws.darcy_coefficient(self.phi_f, mat.mu_D, mat.kappa_s))
        self.f_f = -gamma * self.w
        self.a_f = k.dt(self.v) + self.L_f * self.w
        I = sp.eye(2)
        self.T_s = -self.phi_s * self.p * I + self.T_e + self.T_sv
        self.T_f = -self.phi_f * self.p * I + self.T_fv
        # extra stress of the mixture, T_e + T_sv + T_fv
        self.T_extra = k.define_matrix(f"Tx_{name}", self.T_e + T_mf, symmetric=True)

    # -- strong equations -------------------------------------------------------------
    def mixture_momentum(self) -> sp.Matrix:
        """`eq: balance of momentum mixture from variation`, with T_s + T_f = -p I + extra."""
        k = self.kin
        return (self.rho_s * k.a_s + self.rho_f * self.a_f + self.grad_x_p
                - k.div_x_tensor(self.T_extra))

    def fluid_momentum(self) -> sp.Matrix:
        """`eq: balance of momentum fluid from variation` with `eq: pf and ff full form`."""
        return (self.rho_f * self.a_f + self.phi_f * self.grad_x_p
                - self.kin.div_x_tensor(self.T_fv) - self.f_f)

    def mass(self):
        """`eq: div vvavg constraint expanded`: ``div(v_s + v_flt)``."""
        return self.kin.L_s.trace() + self.kin.div_x_vec(self.v_flt)


class Derivation:
    """Sources and exact fields of a case, as sympy expressions in jets and intermediates
    (see :class:`Jets`).

    ``volume[(key, subdomain)]`` and ``interface[(key, interface)]`` hold sympy matrices
    (vectors as 2x1, tensors as 2x2) or scalars; ``jets.value`` turns the primitive jets
    into expressions of ``X, Y, t`` and ``jets.definition`` gives the intermediates.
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
        d = self.jets.define
        n = itf.name
        g = sp.Matrix([sp.diff(itf.level_set, X), sp.diff(itf.level_set, Y)])
        m_s = g / sp.sqrt(g.dot(g))
        N = k.nanson(m_s)
        N = sp.Matrix([d(f"N{i}_{n}", N[i]) for i in range(2)])
        inv_norm = d(f"Ninv_{n}", 1 / sp.sqrt(N.dot(N)))
        m = sp.Matrix([d(f"m{i}_{n}", N[i] * inv_norm) for i in range(2)])
        iota = k.current_field(f"iota_{n}", self.spec.iota[n])
        A, B = self.sub[itf.minus], self.sub[itf.plus]
        jump_vflt = B.v_flt - A.v_flt

        def mixture_flux(s):
            # (rho_f w (x) w - T_s - T_f) m, with T_s + T_f = -p I + T_e + 2 mu_f D_f
            # (phi_s + phi_f = 1; the Brinkman stresses cancel)
            return s.rho_f * s.w * s.w.dot(m) - (-s.p * sp.eye(2) + s.T_extra) * m

        def fluid_condition(s):
            # `eq: final abstract form of the jump condition of the fluid momentum`
            k_f = s.rho_f * s.v.dot(s.v) / 2
            dd = s.rho_f * s.w.dot(m)
            return (k_f * m - dd * s.v + s.phi_f * iota * m + s.T_f * m
                    - s.phi_f * itf.mu_S * jump_vflt / 2)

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
