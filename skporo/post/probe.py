"""Values of a result's fields at points and along segments.

Points are in the **reference configuration** (the mesh, which never moves) [m], arrays
``(dim, n)`` with ``dim`` the mesh's dimension: 2 (triangles, affine or isoparametric P2)
or 3 (tetrahedra); one code path serves both. A field is evaluated with its finite
element basis at the point, in the element that contains it, on the stored snapshot
(frame) whose time is ``t`` (default: the last one). Vector fields have ``dim``
components (:func:`ncomp`).

Field names (:data:`QUANTITIES`; the same names as in :func:`skporo.post.series.write_series`):
``u_s`` (or ``u``), ``v_s``, ``v_f``, ``p``, ``J``, ``phi_f``, ``v_flt`` in the volume,
``iota`` on the interfaces. A suffix ``_<subdomain>`` (``p_A``, ``v_f_B``) or a block
name (``p:A``, ``v:B``, ``iota:S``, see :class:`skporo.fem.discretization.Layout`)
restricts a volume field to one subdomain (``iota_<interface>`` to one interface).

Conventions
-----------
* A point outside the mesh (or outside the named subdomain, or, for ``iota``, off the
  interfaces) gets NaN; ``outside="raise"`` makes it a ``ValueError`` naming the first
  such points.
* A point on an interface (or on the boundary between two subdomains) belongs to the
  subdomain listed first in ``mesh.subdomains`` unless ``subdomain=`` names the side:
  fields that jump there (``p``, ``v_f``, ``J``, ``phi_f``, ``v_flt``) take that side's
  value. :func:`line` inserts each crossing of an interface twice, once per side, so a
  profile shows the jump exactly at the interface.
* ``J``, ``phi_f`` and ``v_flt`` involve ``Grad u_s``, which is discontinuous between
  elements: at an element edge (face) the value is that of the element found first.
* Interface crossings of a segment (:func:`interface_crossings`): in 2D with the facets as
  quadratic curves (curved interfaces exact), in 3D with the facets as plane triangles
  (the 3D meshes are affine).

Evaluation uses scikit-fem's element basis functions the way ``Basis.probes`` does
(inverse element map, ``gbasis`` at the reference point), but with the element chosen
here: ``probes`` of a basis restricted to a subdomain indexes its element dofs with
full-mesh element numbers, and picks either side of an interface.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sps
from skfem import Basis
from skfem.mapping import MappingAffine

from ..fem.discretization import elements
from ..fem.tensors import det
from ..model.kinematics import deformation_gradient, fluid_fraction


@dataclass(frozen=True)
class Quantity:
    """A field that can be evaluated: SI ``unit``, ``ncomp`` (1: a scalar, 2: a vector,
    whose components are the mesh's dimension: :meth:`components`, :func:`ncomp`), where
    it lives (``volume`` or ``interface``) and a description."""

    unit: str
    ncomp: int
    where: str
    description: str

    @property
    def vector(self) -> bool:
        """Whether the quantity is a vector (``dim`` components)."""
        return self.ncomp != 1

    def components(self, dim: int) -> int:
        """Number of components on a mesh of dimension ``dim``: ``dim`` or 1."""
        return int(dim) if self.vector else 1


#: Fields by name (the names of :func:`skporo.post.series.write_series`'s arrays);
#: ``ncomp`` 2 marks a vector (``dim`` components in ``dim`` dimensions, :func:`ncomp`).
QUANTITIES = {
    "u_s": Quantity("m", 2, "volume", "solid displacement u_s"),
    "v_s": Quantity("m/s", 2, "volume", "solid velocity v_s = du_s/dt (BDF)"),
    "v_f": Quantity("m/s", 2, "volume", "fluid velocity v_f"),
    "p": Quantity("Pa", 1, "volume", "pore pressure p"),
    "J": Quantity("1", 1, "volume", "volume ratio J = det F, F = I + Grad u_s"),
    "phi_f": Quantity("1", 1, "volume", "porosity (fluid volume fraction) "
                      "phi_f = 1 - phi_Rs / J"),
    "v_flt": Quantity("m/s", 2, "volume", "filtration velocity v_flt = phi_f (v_f - v_s)"),
    "iota": Quantity("Pa", 1, "interface", "interface multiplier iota (interface pressure)"),
}

#: Block kind (:meth:`Layout.parse`) -> quantity.
_BLOCK_QUANTITY = {"u": "u_s", "v": "v_f", "p": "p", "iota": "iota"}

#: Reference coordinate tolerance of "inside an element" (relative to the element).
TOL = 1e-10

_BASES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def ncomp(q, dim) -> int:
    """Components of quantity ``q`` (a name of :data:`QUANTITIES`) in ``dim`` dimensions:
    ``dim`` for a vector, 1 for a scalar."""
    return QUANTITIES[q].components(dim)


def mesh_dim(disc) -> int:
    """The dimension of ``disc``'s mesh (2 or 3)."""
    return int(disc.mesh.dim())


# -- names, frames ------------------------------------------------------------------------
def parse_field(space, name) -> tuple[str, str | None]:
    """``(quantity, where)`` of a field name: ``"p" -> ("p", None)``, ``"p_A"`` and
    ``"p:A" -> ("p", "A")``, ``"u" -> ("u_s", None)``. ``ValueError`` naming ``name``
    and the valid names otherwise."""
    disc = space.disc
    if not isinstance(name, str):
        raise TypeError(f"field: expected a name (str), got {type(name).__name__} {name!r}")
    if ":" in name:
        kind, where = space.layout.parse(name)
        q = _BLOCK_QUANTITY[kind]
        _check_place(disc, q, where, name)
        return q, where
    if name == "u":
        return "u_s", None
    if name == "iota" and not disc.interfaces:
        raise ValueError("field 'iota': the problem has no interface")
    if name in QUANTITIES:
        return name, None
    for q in sorted(QUANTITIES, key=len, reverse=True):   # v_flt before v_f
        if name.startswith(q + "_"):
            where = name[len(q) + 1:]
            if where in _places(disc, q):
                return q, where
    subs = ", ".join(disc.subdomains)
    itfs = ", ".join(disc.interfaces) or "none"
    raise ValueError(f"field {name!r}: unknown; use one of {', '.join(QUANTITIES)}, "
                     f"optionally suffixed _<subdomain> (subdomains: {subs}) or, for iota, "
                     f"_<interface> (interfaces: {itfs})")


def _places(disc, q):
    return list(disc.interfaces) if QUANTITIES[q].where == "interface" else disc.subdomains


def _check_place(disc, q, where, name):
    if where is not None and where not in _places(disc, q):
        kind = QUANTITIES[q].where
        raise ValueError(f"field {name!r}: no {'interface' if kind == 'interface' else 'subdomain'}"
                         f" {where!r} (there are: {', '.join(_places(disc, q)) or 'none'})")


def frame_index(result, t=None) -> int:
    """Index of the stored snapshot at time ``t`` [s] (``None``: the last); a time
    matches within 1e-9 of the run's time scale. ``ValueError`` listing the stored times
    otherwise."""
    n = len(result.states)
    if n == 0:
        raise ValueError("result has no stored states")
    if t is None:
        return n - 1
    t = float(t)
    times = np.asarray(result.times, dtype=float)
    if not np.isfinite(t):
        raise ValueError(f"t = {t} is not finite")
    tol = 1e-9 * max(np.abs(times).max(), abs(t), np.finfo(float).tiny)
    hits = np.nonzero(np.abs(times - t) <= tol)[0]
    if hits.size == 0:
        shown = ", ".join(f"{x:.6g}" for x in times[:10]) + (", ..." if n > 10 else "")
        raise ValueError(f"t = {t:.6g} s is not a stored time (stored: {shown}); store it "
                         "with SolverOptions(output_times=...)")
    return int(hits[-1])


# -- bases and point location -------------------------------------------------------------
def bases(disc) -> dict:
    """Full-mesh bases of ``disc`` by name, built once: ``P2V`` (the displacement basis),
    ``P2`` (scalar P2: node numbering and coordinates of quadratic cells), ``P1``; on
    the mesh's cells (:func:`skporo.fem.discretization.elements`: triangles in 2D,
    tetrahedra in 3D)."""
    if disc not in _BASES:
        p2v, p1 = elements(disc.mesh)
        _BASES[disc] = {"P2V": disc.u_basis,
                        "P2": Basis(disc.mesh, p2v.elem, intorder=1),
                        "P1": Basis(disc.mesh, p1, intorder=1)}
    return _BASES[disc]


def reference_coordinates(mapping, points, cells):
    """Reference coordinates ``(dim, n)`` of ``points (dim, n)`` [m] in elements
    ``cells (n,)``: the inverse affine map, or (isoparametric elements) Newton's method
    clipped to a box around the reference simplex (a point far outside never raises;
    check the result with :func:`inside`)."""
    x = np.asarray(points, dtype=float)[:, :, None]
    if isinstance(mapping, MappingAffine):
        return mapping.invF(x, tind=cells)[:, :, 0]
    X = np.full(x.shape, 1.0 / (x.shape[0] + 1))
    todo = np.arange(cells.size)
    for _ in range(40):
        c, xt, Xt = cells[todo], x[:, todo], X[:, todo]
        dX = np.einsum("ijkl,jkl->ikl", mapping.invDF(Xt, tind=c), xt - mapping.F(Xt, tind=c))
        X[:, todo] = np.clip(Xt + dX, -1.0, 2.0)
        todo = todo[np.abs(dX).max(axis=(0, 2)) >= 1e-13]
        if todo.size == 0:
            break
    return X[:, :, 0]


def barycentric(X):
    """Barycentric coordinates ``(dim + 1, n)`` of reference coordinates ``X (dim, n)``:
    ``1 - sum X``, then ``X`` (vertex 0 at the origin, vertex ``i`` on axis ``i``)."""
    return np.vstack([1.0 - X.sum(axis=0), X])


def _near(mesh, points, cells, reach=0.5):
    """Whether each point is near its element: barycentric coordinates of the straight
    simplex through its vertices >= ``-reach`` (a cheap filter before Newton's method
    on curved elements)."""
    dim = points.shape[0]
    v = mesh.p[:, mesh.t[:dim + 1, cells]]                 # (dim, dim + 1, n)
    E = np.moveaxis(v[:, 1:] - v[:, :1], -1, 0)            # (n, dim, dim): edge columns
    d = (points - v[:, 0]).T[:, :, None]                   # (n, dim, 1)
    lam = np.linalg.solve(E, d)[:, :, 0].T                 # (dim, n)
    return barycentric(lam).min(axis=0) >= -reach


def inside(mapping, points, cells, X, tol=TOL):
    """Whether each point lies in its element: barycentric coordinates >= ``-tol`` and the
    element map sends ``X`` to the point (to ``tol`` of the element's size, the
    ``dim``-th root of its Jacobian determinant [m])."""
    ok = np.all(barycentric(X) >= -tol, axis=0)
    if isinstance(mapping, MappingAffine) or not ok.any():
        return ok
    dim = X.shape[0]
    back = mapping.F(X[:, :, None], tind=cells)[:, :, 0]
    centre = np.full((dim, cells.size, 1), 1.0 / (dim + 1))
    size = np.abs(mapping.detDF(centre, tind=cells)) ** (1.0 / dim)
    return ok & (np.linalg.norm(back - points, axis=0) <= tol * size[:, 0])


def locate(disc, points, elements=None, tol=TOL):
    """Element containing each point and the point's reference coordinates there.

    Parameters
    ----------
    disc : Discretization
    points : ndarray (dim, n)
        Reference-configuration points [m] (``dim`` the mesh's dimension).
    elements : array of int, optional
        Elements to search (default: all), e.g. one subdomain's.

    Returns
    -------
    cells : ndarray (n,)
        Element index, ``-1`` where no element of ``elements`` contains the point.
    X : ndarray (dim, n)
        Reference coordinates (clipped onto the reference triangle or tetrahedron; NaN
        outside).
    """
    from scipy.spatial import cKDTree

    mesh = disc.mesh
    P = np.asarray(points, dtype=float)
    els = np.arange(mesh.nelements) if elements is None else np.asarray(elements, dtype=int)
    n = P.shape[1]
    cells = -np.ones(n, dtype=int)
    X = np.full((P.shape[0], n), np.nan)
    if els.size == 0 or n == 0:
        return cells, X
    centroids = mesh.p[:, mesh.t[:, els]].mean(axis=1)
    k = min(16, els.size)
    nearest = cKDTree(centroids.T).query(P.T, k)[1].reshape(n, k)
    for j in range(k):
        todo = np.nonzero(cells < 0)[0]
        if todo.size == 0:
            break
        _accept(disc, P, els[nearest[todo, j]], todo, cells, X, tol)
    todo = np.nonzero(cells < 0)[0]
    if todo.size:   # far from every centroid searched: all elements whose box holds it
        lo, hi = _boxes(disc, els, tol)
        for chunk in np.array_split(todo, max(1, todo.size * els.size // 2_000_000 + 1)):
            hit = np.all((P[:, chunk, None] >= lo[:, None, :])
                         & (P[:, chunk, None] <= hi[:, None, :]), axis=0)
            ip, ie = np.nonzero(hit)
            if ip.size:
                _accept(disc, P, els[ie], chunk[ip], cells, X, tol)
    return cells, X


def _accept(disc, P, cand, idx, cells, X, tol):
    """Give the points ``idx`` their candidate elements ``cand`` where they lie inside
    (a point listed with several candidates gets the first that holds it)."""
    mapping = bases(disc)["P2V"].mapping
    if not isinstance(mapping, MappingAffine):
        near = _near(disc.mesh, P[:, idx], cand)
        idx, cand = idx[near], cand[near]
        if idx.size == 0:
            return
    Xc = reference_coordinates(mapping, P[:, idx], cand)
    ok = np.nonzero(inside(mapping, P[:, idx], cand, Xc, tol))[0]
    pts, first = np.unique(idx[ok], return_index=True)
    cells[pts] = cand[ok[first]]
    X[:, pts] = _clip_to_simplex(Xc[:, ok[first]])


def _clip_to_simplex(X):
    """Reference coordinates ``(dim, n)`` moved onto the reference simplex (a point found
    within the tolerance just outside its element)."""
    X = np.clip(X, 0.0, 1.0)
    s = X.sum(axis=0)
    return np.where(s > 1.0, X / np.maximum(s, 1.0), X)


def _boxes(disc, els, tol):
    """Bounding boxes ``(dim, ne)`` of elements (their P2 nodes: six on a triangle, ten on
    a tetrahedron), widened by ``tol`` times their size."""
    b2 = bases(disc)["P2"]
    nodes = b2.doflocs[:, b2.element_dofs[:, els]]   # (dim, nloc, ne)
    lo, hi = nodes.min(axis=1), nodes.max(axis=1)
    pad = tol * (hi - lo).max(axis=0)
    return lo - pad, hi + pad


# -- evaluation at (element, reference point) pairs ----------------------------------------
class PointEvaluator:
    """Sparse maps from the global vector to field values at points given by their
    elements ``cells (n,)`` and reference coordinates ``X (dim, n)``: one product per field
    and snapshot (built once per block, reused for every snapshot). ``space``: a
    :class:`~skporo.post.space.FieldSpace` (its layout, discretization and materials)."""

    def __init__(self, space, cells, X):
        self.space = space
        self.cells = np.asarray(cells, dtype=int)
        self.X = np.asarray(X, dtype=float)
        self._ops: dict = {}

    @property
    def n(self) -> int:
        return self.cells.size

    @property
    def dim(self) -> int:
        """The dimension of the points (and of vector fields)."""
        return self.X.shape[0]

    def _operator(self, block, grad):
        key = (block, grad)
        if key not in self._ops:
            self._ops[key] = _point_operator(self.space, block, self.cells, self.X, grad)
        return self._ops[key]

    def value(self, block, x):
        """Values ``(ncomp, n)`` of block ``block`` of the global vector ``x``."""
        op = self._operator(block, False)
        return (op @ x).reshape(-1, self.n)

    def grad(self, block, x):
        """Reference gradient ``(ncomp, dim, n)`` of block ``block`` of ``x`` [unit/m]."""
        op = self._operator(block, True)
        return (op @ x).reshape(-1, self.dim, self.n)

    def quantity(self, q, k, x, vs, where=None):
        """Quantity ``q`` of :data:`QUANTITIES` at the points, all in subdomain ``k``
        (or, for ``iota``, on interface ``where``): ``(ncomp, n)`` (:func:`ncomp`)."""
        L = self.space.layout
        if q == "iota":
            return self.value(L.multiplier(where), x)
        if q == "u_s":
            return self.value(L.DISPLACEMENT, x)
        if q == "v_s":
            return self.value(L.DISPLACEMENT, vs)
        if q == "v_f":
            return self.value(L.velocity(k), x)
        if q == "p":
            return self.value(L.pressure(k), x)
        J = det(deformation_gradient(self.grad(L.DISPLACEMENT, x)))
        if q == "J":
            return J[None]
        phi_f = fluid_fraction(self.space.problem.materials[k].phi_Rs, J)
        if q == "phi_f":
            return phi_f[None]
        if q == "v_flt":
            return phi_f * (self.value(L.velocity(k), x) - self.value(L.DISPLACEMENT, vs))
        raise ValueError(f"unknown quantity {q!r}")


def _point_operator(space, block, cells, X, grad):
    """CSR ``(ncomp * n, size)`` (``(ncomp * dim * n, size)`` for the gradient) evaluating
    block ``block`` at the points, from the full-mesh basis of its element."""
    L = space.layout
    fld = L.fields[block]
    basis = bases(space.disc)["P2V" if fld.ncomp > 1 else "P1"]
    n = cells.size
    Xq = X[:, :, None]
    rows, cols, vals = [], [], []
    for j in range(basis.Nbfun):
        phi = basis.elem.gbasis(basis.mapping, Xq, j, tind=cells)[0]
        w = np.asarray(phi.grad if grad else phi).reshape(-1, n)   # (ncomp[*2], n)
        dofs = L.global_dofs(block, basis.element_dofs[j, cells])
        r = np.arange(w.size).reshape(w.shape)
        keep = (dofs[None, :] >= 0) & (w != 0)
        rows.append(r[keep])
        cols.append(np.broadcast_to(dofs, w.shape)[keep])
        vals.append(w[keep])
    size = fld.ncomp * (X.shape[0] if grad else 1) * n
    return sps.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(size, L.size))


# -- the public functions -----------------------------------------------------------------
def evaluate(result, field, points, t=None, subdomain=None, outside="nan"):
    """Values of ``field`` at reference points at the stored time ``t``.

    Parameters
    ----------
    result : skporo.post.results.Result
    field : str
        A name of :data:`QUANTITIES`, optionally restricted (``p_A``, ``p:A``, ``iota_S``).
    points : array_like (dim, n) or (dim,)
        Points of the reference configuration [m]; ``dim`` is the mesh's dimension (2 or
        3).
    t : float, optional
        Time [s] of a stored snapshot (default: the last).
    subdomain : str, optional
        The side for points on an interface (and the only subdomain searched); default:
        the first subdomain of ``mesh.subdomains`` that contains the point.
    outside : {"nan", "raise"}
        What a point outside the mesh (the subdomain; for ``iota`` off the interfaces)
        gets: NaN, or a ``ValueError`` naming it.

    Returns
    -------
    ndarray
        ``(n,)`` for a scalar field, ``(dim, n)`` for a vector field (``()`` and
        ``(dim,)`` for a single point), in the field's SI unit (:data:`QUANTITIES`).
    """
    space = result.space
    q, where = parse_field(space, field)
    if subdomain is not None and QUANTITIES[q].where == "interface":
        raise ValueError(f"field {field!r} lives on the interfaces: subdomain= does not apply")
    if subdomain is not None:
        if where is not None and where != subdomain:
            raise ValueError(f"field {field!r} is restricted to {where!r}, but subdomain = "
                             f"{subdomain!r}")
        _check_place(space.disc, q, subdomain, f"{q} (subdomain={subdomain!r})")
        where = subdomain
    if outside not in ("nan", "raise"):
        raise ValueError(f"outside = {outside!r}: use 'nan' or 'raise'")
    P, single = _points(points, mesh_dim(space.disc))
    i = frame_index(result, t)
    x, vs = result.states[i], result.solid_velocities[i]
    values = _interface_values if QUANTITIES[q].where == "interface" else _volume_values
    out, found = values(space, q, where, P, x, vs)
    bad = np.nonzero(~found)[0]
    if outside == "raise" and bad.size:
        pts = ", ".join(_show_point(P[:, j]) for j in bad[:3])
        what = {"interface": "on no interface" + ("" if where is None else f" {where!r}"),
                "volume": "outside the mesh" if where is None
                else f"outside subdomain {where!r}"}[QUANTITIES[q].where]
        raise ValueError(f"field {field!r}: {bad.size} point(s) {what}: {pts}"
                         + (", ..." if bad.size > 3 else ""))
    if QUANTITIES[q].ncomp == 1:
        out = out[0]
    return out[..., 0] if single else out


def _show_point(p):
    """``(x, y)`` or ``(x, y, z)`` of one point for a message."""
    return "(" + ", ".join(f"{c:.6g}" for c in p) + ")"


def _points(points, dim=2):
    """Points as ``(dim, n)`` floats and whether a single point was given; ``ValueError``
    naming the expected shape otherwise."""
    try:
        P = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"points: expected an array ({dim}, n) of coordinates [m], got "
                         f"{points!r}") from None
    single = P.ndim == 1
    if single:
        P = P[:, None]
    if P.ndim != 2 or P.shape[0] != dim:
        raise ValueError(f"points: expected shape ({dim}, n) or ({dim},) on this "
                         f"{dim}D mesh, got {np.shape(points)}")
    if not np.all(np.isfinite(P)):
        raise ValueError("points: some coordinates are not finite")
    return P, single


def _volume_values(space, q, where, P, x, vs):
    """``(ncomp, n)`` values of a volume quantity (NaN outside the subdomain) and which
    points were found."""
    disc = space.disc
    out = np.full((ncomp(q, P.shape[0]), P.shape[1]), np.nan)
    hit = np.zeros(P.shape[1], dtype=bool)
    todo = np.arange(P.shape[1])
    for k in [where] if where is not None else disc.subdomains:
        cells, X = locate(disc, P[:, todo], disc.mesh.subdomains[k])
        found = cells >= 0
        if found.any():
            ev = PointEvaluator(space, cells[found], X[:, found])
            out[:, todo[found]] = ev.quantity(q, k, x, vs)
            hit[todo[found]] = True
        todo = todo[~found]
        if todo.size == 0:
            break
    return out, hit


def opposite_vertices(mesh, cells):
    """Local vertex ``(nfacets, n)`` of each element ``cells (n,)`` opposite each of its
    facets ``mesh.t2f[:, cells]`` (row ``r``: the vertex not on facet ``t2f[r]``), found
    by comparing the vertex sets, so it holds for any ``t2f`` ordering (triangles: edges
    0-1, 1-2, 0-2 give 2, 0, 1; tetrahedra: faces 012, 013, 023, 123 give 3, 2, 1, 0)."""
    nv = mesh.facets.shape[0] + 1
    verts = mesh.t[:nv, cells]                                  # (nv, n)
    fverts = mesh.facets[:, mesh.t2f[:, cells]]                 # (nv - 1, nfacets, n)
    on = (verts[None, :, None, :] == fverts[:, None]).any(axis=0)   # (nv, nfacets, n)
    return np.argmin(on, axis=0)


def on_facets(mesh, cells, X, facets):
    """Whether each point, at reference coordinates ``X (dim, n)`` in element ``cells
    (n,)``, lies on one of ``facets`` (facet indices): on facet ``t2f[r]`` of its element
    when the barycentric coordinate of the vertex opposite it is <= :data:`TOL`."""
    tagged = np.zeros(mesh.facets.shape[1], dtype=bool)
    tagged[facets] = True
    lam = barycentric(X)
    on = lam[opposite_vertices(mesh, cells), np.arange(cells.size)] <= TOL   # (nfacets, n)
    return np.any(tagged[mesh.t2f[:, cells]] & on, axis=0)


def _interface_values(space, q, where, P, x, vs):
    """``(1, n)`` multiplier values at points on interface facets (edges in 2D, triangles
    in 3D; NaN elsewhere) and which points were on one (:func:`on_facets`). A point is
    located in the whole mesh first; one whose element touches the interface only at an
    edge or a vertex there is located again among the elements with a facet on it."""
    disc, mesh = space.disc, space.disc.mesh
    out = np.full((1, P.shape[1]), np.nan)
    hit = np.zeros(P.shape[1], dtype=bool)
    cells, X = locate(disc, P)
    found = np.nonzero(cells >= 0)[0]
    if found.size == 0:
        return out, hit
    names = [where] if where is not None else list(disc.interfaces)
    for s in names:
        on_s = on_facets(mesh, cells[found], X[:, found], mesh.boundaries[s])
        _put_iota(space, q, s, found[on_s & ~hit[found]], cells, X, x, vs, out, hit)
    for s in names:
        rest = found[~hit[found]]
        if rest.size == 0:
            break
        f = np.asarray(mesh.boundaries[s], dtype=int)
        c2, X2 = locate(disc, P[:, rest], np.unique(mesh.f2t[:, f]))
        ok = np.nonzero(c2 >= 0)[0]
        ok = ok[on_facets(mesh, c2[ok], X2[:, ok], f)]
        cells[rest[ok]], X[:, rest[ok]] = c2[ok], X2[:, ok]
        _put_iota(space, q, s, rest[ok], cells, X, x, vs, out, hit)
    return out, hit


def _put_iota(space, q, s, sel, cells, X, x, vs, out, hit):
    """``out[:, sel]``: quantity ``q`` of interface ``s`` at points ``sel``; marks them hit."""
    if sel.size:
        ev = PointEvaluator(space, cells[sel], X[:, sel])
        out[:, sel] = ev.quantity(q, None, x, vs, where=s)
        hit[sel] = True


def line(result, field, p0, p1, n=101, t=None, crossings=True, outside="nan"):
    """Values of ``field`` along the segment from ``p0`` to ``p1`` (reference points [m]).

    ``n`` equally spaced points including both ends; with ``crossings`` (default) every
    point where the segment crosses an interface is inserted twice, first with the value
    on the side the segment comes from, then with the value on the side it enters, so a
    field that jumps there (``p``, ``v_f``, ...) drops exactly at the interface in a plot
    of ``values`` against ``s`` (a continuous one, ``u_s``, repeats its value). A sample
    of the uniform grid that falls on a crossing is replaced by that pair.

    Returns
    -------
    s : ndarray (m,)
        Distance from ``p0`` [m], non-decreasing.
    values : ndarray (m,) or (dim, m)
        As :func:`evaluate` (NaN outside the mesh unless ``outside="raise"``).
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
        raise ValueError(f"n = {n!r}: need an integer >= 2 points")
    dim = mesh_dim(result.space.disc)
    a, b = (_points(p, dim)[0][:, 0] for p in (p0, p1))
    length = float(np.linalg.norm(b - a))
    if length == 0.0:
        raise ValueError("line: p0 and p1 coincide")
    s = np.linspace(0.0, length, n)
    sides = []
    q, where = parse_field(result.space, field)
    if crossings and where is None and QUANTITIES[q].where == "volume":
        cross = interface_crossings(result.space.disc, a, b)
        sides = _crossing_sides(result.space.disc, a, b, length, cross)
    eps = 1e-9 * length
    keep = np.ones(s.size, dtype=bool)
    for sc, _, _ in sides:
        keep &= np.abs(s - sc) > eps
    s = s[keep]
    d = (b - a) / length
    vals = evaluate(result, field, a[:, None] + d[:, None] * s, t, outside=outside)
    vals = vals.reshape(-1, s.size)
    for sc, before, after in sides:
        pc = a + d * sc
        pair = [evaluate(result, field, pc, t, subdomain=k).reshape(-1, 1)
                for k in (before, after)]
        j = int(np.searchsorted(s, sc))
        s = np.concatenate([s[:j], [sc, sc], s[j:]])
        vals = np.concatenate([vals[:, :j], pair[0], pair[1], vals[:, j:]], axis=1)
    return s, (vals[0] if vals.shape[0] == 1 else vals)


def interface_crossings(disc, a, b):
    """Distances from ``a`` [m] at which the segment ``a``-``b`` crosses an interface facet,
    sorted and without repeats. In 2D the facets are quadratic curves through their P2
    mid-side node (curved interfaces are exact), in 3D plane triangles (the 3D meshes are
    affine). A segment running along a facet (in 3D: lying in its plane) has no crossing
    there."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    length = float(np.linalg.norm(b - a))
    crossings = _triangle_crossings if mesh_dim(disc) == 3 else _curve_crossings
    out = []
    for s in disc.interfaces:
        out.extend(crossings(disc, np.asarray(disc.mesh.boundaries[s], dtype=int), a, b))
    out = np.sort(np.array(out))
    if out.size:
        out = out[np.concatenate([[True], np.diff(out) > 1e-9 * length])]
    return out


def _curve_crossings(disc, f, a, b):
    """Distances from ``a`` [m] at which the 2D segment ``a``-``b`` crosses the quadratic
    curves of facets ``f`` (with repeats)."""
    mesh = disc.mesh
    b2 = bases(disc)["P2"]
    d = b - a
    length = float(np.linalg.norm(d))
    nu = np.array([-d[1], d[0]]) / length
    out = []
    A, B = mesh.p[:, mesh.facets[0, f]], mesh.p[:, mesh.facets[1, f]]
    M = b2.doflocs[:, b2.facet_dofs[0, f]]
    # c(xi) = A + xi (4M - 3A - B) + xi^2 (2A + 2B - 4M); nu . (c - a) = 0
    c2, c1, c0 = (nu @ (2 * A + 2 * B - 4 * M), nu @ (4 * M - 3 * A - B), nu @ (A - a[:, None]))
    for q2, q1, q0, j in zip(c2, c1, c0, range(f.size), strict=True):
        for xi in _roots(q2, q1, q0, length):
            pt = A[:, j] + xi * (4 * M[:, j] - 3 * A[:, j] - B[:, j]) \
                + xi**2 * (2 * A[:, j] + 2 * B[:, j] - 4 * M[:, j])
            sc = float(d @ (pt - a)) / length
            if -1e-12 * length <= sc <= length * (1 + 1e-12):
                out.append(min(max(sc, 0.0), length))
    return out


def _triangle_crossings(disc, f, a, b, tol=1e-9):
    """Distances from ``a`` [m] at which the 3D segment ``a``-``b`` meets the plane
    triangles of facets ``f`` (with repeats: a crossing on a shared edge or vertex is
    found in every facet there). Moeller-Trumbore, all facets at once. A facet parallel
    to the segment (``|cos| <= tol`` between the segment and the facet's normal), in
    particular one whose plane holds the segment, has no crossing; barycentric
    coordinates within ``tol`` of the triangle's bounds count."""
    mesh = disc.mesh
    A, B, C = (mesh.p[:, mesh.facets[i, f]] for i in range(3))      # (3, nf) [m]
    d = b - a
    length = float(np.linalg.norm(d))
    e1, e2 = B - A, C - A
    h = np.cross(d[:, None], e2, axis=0)
    det_ = np.einsum("ij,ij->j", e1, h)                                 # = -d . (e1 x e2)
    normal = np.linalg.norm(np.cross(e1, e2, axis=0), axis=0)
    ok = np.abs(det_) > tol * length * normal
    inv = np.where(ok, 1.0 / np.where(ok, det_, 1.0), 0.0)
    r = a[:, None] - A
    u = np.einsum("ij,ij->j", r, h) * inv
    qv = np.cross(r, e1, axis=0)
    v = (d @ qv) * inv
    w = np.einsum("ij,ij->j", e2, qv) * inv                             # along a-b, in [0, 1]
    hit = ok & (u >= -tol) & (v >= -tol) & (u + v <= 1 + tol) & (w >= -1e-12) \
        & (w <= 1 + 1e-12)
    return list(np.clip(w[hit], 0.0, 1.0) * length)


def _roots(q2, q1, q0, scale):
    """Roots in [0, 1] of ``q2 xi^2 + q1 xi + q0`` (coefficients in m; a facet along the
    segment, all coefficients ~0, has none)."""
    tiny = 1e-12 * scale
    if max(abs(q2), abs(q1), abs(q0)) <= tiny:
        return []
    if abs(q2) <= tiny:
        r = [-q0 / q1] if abs(q1) > tiny else []
    else:
        disc = q1 * q1 - 4 * q2 * q0
        if disc < 0:
            return []
        sq = np.sqrt(disc)
        r = [(-q1 - sq) / (2 * q2), (-q1 + sq) / (2 * q2)]
    return [min(max(x, 0.0), 1.0) for x in r if -1e-9 <= x <= 1 + 1e-9]


def _crossing_sides(disc, a, b, length, cross):
    """``(s, subdomain before, subdomain after)`` for crossings between two subdomains."""
    d = (b - a) / length
    eps = 1e-7 * length
    out = []
    for sc in cross:
        if sc <= eps or sc >= length - eps:
            continue
        pts = np.array([a + d * (sc - eps), a + d * (sc + eps)]).T
        owner = [_subdomain_at(disc, pts[:, j]) for j in range(2)]
        if None not in owner and owner[0] != owner[1]:
            out.append((float(sc), owner[0], owner[1]))
    return out


def _subdomain_at(disc, point):
    cells, _ = locate(disc, point[:, None])
    return None if cells[0] < 0 else disc.subdomains[disc.owner[cells[0]]]
