"""A field's values on an integration domain (:class:`Trace`) and what the traces of one
skfem basis share (:class:`BasisData`): the sparse operators from the field's dofs to
the quadrature points, their transposes for the residual's projection onto the test
functions, and the dense local basis values the Jacobian's element blocks need.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sps

if TYPE_CHECKING:
    from typing import Any

    from ..typing import Array, IntArray, Values
    from .layout import Field, Layout

    #: Elements: a slice or an index array.
    Cells = slice | IntArray


@dataclass
class BasisData:
    """What every trace of one skfem basis shares (the ``u`` and ``v`` traces of a
    subdomain are two fields on one P2 basis): the basis dofs its elements use
    (``used``), the sparse operators from their values to the quadrature points,
    ``value_op`` (rows ``(c, e, q)``) and ``grad_op`` (rows ``(c, d, e, q)``), and, if
    built ``dense``, the compact local basis values (:meth:`Trace.local`). Shared, they
    are stored once: the setup's live arrays 592 -> 374 MB at n = 128 on the paper case.

    With the dense values of one component per local function and numba, ``value_op``
    and ``grad_op`` are None: the values and gradients are evaluated and projected from
    :attr:`basis_values` and :attr:`basis_grads` by a compiled loop in the operators'
    own order (the same numbers, bit for bit), through each element's basis dofs in use
    ``local (nloc, ne)`` and its local functions of each component in the order of their
    dofs ``order (nloc, ne)`` (component ``c`` at ``cstart[c]:cstart[c + 1]``); the
    operators would hold the same values again (1330 of the 3D two cubes' bytes per
    unknown). :meth:`value_of`, :meth:`grad_of`, :meth:`value_project` and
    :meth:`grad_project` take either path."""

    used: np.ndarray
    value_op: sps.csr_matrix | None
    grad_op: sps.csr_matrix | None
    val_shape: tuple
    grad_shape: tuple
    basis_values: np.ndarray | None = None
    basis_grads: np.ndarray | None = None
    components: np.ndarray | None = None
    local: np.ndarray | None = None
    order: np.ndarray | None = None
    cstart: np.ndarray | None = None
    grad_rows: np.ndarray | None = None

    @classmethod
    def of(cls, basis: Any, ncomp: int, dense: bool = True) -> BasisData:
        """The data of ``basis`` (an skfem basis, or anything with its ``basis`` and
        ``element_dofs``, e.g. one that evaluates its functions when asked) for a field
        of ``ncomp`` components. With ``dense`` and numba, the local functions are read
        one at a time into the compact tables (:meth:`_compact`): no array of every
        function in every component (the setup's peak)."""
        used = np.unique(basis.element_dofs)
        local = np.searchsorted(used, basis.element_dofs)
        compact = _compact(basis.basis, ncomp) if dense and _grad_kernels() else None
        if compact is not None:
            v, g, comp, rows, val_shape, grad_shape = compact
            data = cls(used, None, None, val_shape, grad_shape)
            data.basis_values, data.basis_grads, data.components = v, g, comp
            data.grad_rows = rows
        else:
            val = np.array([_value(b[0], ncomp) for b in basis.basis])
            grad = np.array([_grad(b[0], ncomp) for b in basis.basis])
            data = cls(used, None, None, val.shape[1:], grad.shape[1:])
            if dense:
                data._keep_dense(val, grad)
        if data.components is not None and _grad_kernels() is not None:
            comp = data.components
            data.local = np.ascontiguousarray(local, dtype=np.int32)
            data.order = np.ascontiguousarray(np.lexsort(
                (local, np.broadcast_to(comp[:, None], local.shape)), axis=0), dtype=np.int32)
            data.cstart = np.concatenate([[0], np.cumsum(np.bincount(
                comp, minlength=data.grad_shape[0]))]).astype(np.int64)
        else:
            data.value_op = _operator(val, local, used.size)
            data.grad_op = _operator(grad, local, used.size)
        return data

    def _ident(self) -> IntArray:
        """Row ``j`` of the values for local function ``j``."""
        return np.arange(self.local.shape[0] if self.local is not None else 0, dtype=np.int64)

    def _rows(self) -> IntArray:
        """The row of :attr:`basis_grads` of every local function (:attr:`grad_rows`)."""
        return self._ident() if self.grad_rows is None else self.grad_rows

    def _values4(self, squared: bool = False) -> Array:
        """The dense basis values as ``(nloc, 1, ne, nq)`` (broadcast if kept once)."""
        v = self.basis_values
        assert v is not None
        v = v * v if squared else v
        return np.broadcast_to(v[:, None], (v.shape[0], 1) + self.val_shape[-2:])

    def value_of(self, xb: Values, cells: Cells | None = None) -> Values:
        """``value_op @ xb`` (the values at the quadrature points of the values ``xb`` at
        the basis dofs in use), shaped :attr:`val_shape`; on the elements ``cells`` only
        if given (a slice or an index array; each entry the same number as on all)."""
        shape = on_cells(self.val_shape, cells)
        if self.value_op is not None:
            return (_rows(self.value_op, self.val_shape, cells) @ xb).reshape(shape)
        out = np.zeros((shape[0], 1) + shape[1:], dtype=np.result_type(xb.dtype, np.float64))
        _grad_kernels()[0](self._values4(), self._ident(), self.local,  # type: ignore[index]
                           self.order, self.cstart, self._cells(cells),
                           np.ascontiguousarray(xb), out)
        return out.reshape(shape)

    def value_project(self, w: Array, squared: bool = False, cells: Cells | None = None,
                      out: Array | None = None) -> Array:
        """``value_op.T @ w`` (``w`` real, :attr:`val_shape` or flat); ``squared``: with
        the squares of the operator's entries (``value_op.multiply(value_op).T @ w``).
        ``cells``: ``w`` is on those elements only; ``out``: added to it (and
        returned; the compiled loop continues each entry's sum in place)."""
        if self.value_op is not None:
            op = self.value_op.multiply(self.value_op) if squared else self.value_op
            part = _rows(op, self.val_shape, cells).T @ np.ascontiguousarray(w).ravel()
            return part if out is None else _added(out, part)
        out = np.zeros(self.used.size) if out is None else out
        shape = on_cells(self.val_shape, cells)
        w4 = np.ascontiguousarray(w, dtype=np.float64).reshape((shape[0], 1) + shape[1:])
        _grad_kernels()[1](self._values4(squared), self._ident(),  # type: ignore[index]
                           self.local, self.order, self.cstart, self._cells(cells), w4, out)
        return out

    def grad_of(self, xb: Values, cells: Cells | None = None) -> Values:
        """``grad_op @ xb`` (the reference gradients at the quadrature points of the
        values ``xb`` at the basis dofs in use), shaped :attr:`grad_shape`; on the
        elements ``cells`` only if given (:meth:`value_of`)."""
        shape = on_cells(self.grad_shape, cells)
        if self.grad_op is not None:
            return (_rows(self.grad_op, self.grad_shape, cells) @ xb).reshape(shape)
        out = np.zeros(shape, dtype=np.result_type(xb.dtype, np.float64))
        _grad_kernels()[0](self.basis_grads, self._rows(), self.local,  # type: ignore[index]
                           self.order, self.cstart, self._cells(cells),
                           np.ascontiguousarray(xb), out)
        return out

    def grad_project(self, w: Array, cells: Cells | None = None,
                     out: Array | None = None) -> Array:
        """``grad_op.T @ w`` (``w`` real, of :attr:`grad_shape`; ``cells`` and ``out``:
        :meth:`value_project`)."""
        if self.grad_op is not None:
            part = _rows(self.grad_op, self.grad_shape, cells).T @ np.ascontiguousarray(w).ravel()
            return part if out is None else _added(out, part)
        out = np.zeros(self.used.size) if out is None else out
        _grad_kernels()[1](self.basis_grads, self._rows(), self.local,  # type: ignore[index]
                           self.order, self.cstart, self._cells(cells),
                           np.ascontiguousarray(w, dtype=np.float64), out)
        return out

    def _cells(self, cells: Cells | None) -> IntArray:
        """The element indices of ``cells`` (all if None) for the compiled loops."""
        if cells is None or isinstance(cells, slice):
            ne = self.val_shape[-2]
            return np.arange(*(slice(None) if cells is None else cells).indices(ne),
                             dtype=np.int64)
        return np.ascontiguousarray(cells, dtype=np.int64)

    def _keep_dense(self, val: Array, grad: Array) -> None:
        """Keep the local basis values compactly: each local function of a vector field
        has one nonzero component (:attr:`components`), and the values at the
        quadrature points are the same on every element when the basis is the
        reference one mapped (volume H1 bases): kept once, broadcast."""
        nloc = val.shape[0]
        comp = np.argmax(np.abs(val).reshape(nloc, val.shape[1], -1).max(axis=2)
                         + np.abs(grad).reshape(nloc, val.shape[1], -1).max(axis=2), axis=1)
        j = np.arange(nloc)
        v, g = val[j, comp], grad[j, comp]
        full_v = np.zeros_like(val)
        full_v[j, comp] = v
        full_g = np.zeros_like(grad)
        full_g[j, comp] = g
        if not (np.array_equal(full_v, val) and np.array_equal(full_g, grad)):
            v, g, comp = val, grad, None          # not one component per function
        if v.shape[-2] > 1 and np.array_equal(v, np.broadcast_to(v[..., :1, :], v.shape)):
            v = np.ascontiguousarray(v[..., :1, :])
        self.basis_values, self.basis_grads, self.components = v, g, comp


def _value(f: Any, ncomp: int) -> Array:
    """A local function's values ``(ncomp, ne, nq)`` (an skfem ``DiscreteField``)."""
    return np.asarray(f) if ncomp > 1 else np.asarray(f)[None]


def _grad(f: Any, ncomp: int) -> Array:
    """A local function's reference gradients ``(ncomp, dim, ne, nq)``."""
    return f.grad if ncomp > 1 else f.grad[None]


def _compact(functions: Any, ncomp: int
             ) -> tuple[Array, Array, IntArray, IntArray, tuple, tuple] | None:
    """:meth:`BasisData._keep_dense` one local function at a time: ``(values, gradients,
    components, gradient rows, val_shape, grad_shape)`` of the one nonzero component of
    each function (the values kept once if the same on every element), or None if a
    function has more than one nonzero component. Holds the compact gradients and one
    function's full arrays, not every function's (2.9 KB per element and point for the
    3D P2 vector basis). Equal gradients are kept once: ``gradients[rows[j]]`` is
    function ``j``'s (the components of a vector basis share their scalar function's:
    a third of the 3D P2 vector basis's, 1.1 -> 0.36 KB per unknown of the two
    cubes)."""
    nloc = len(functions)
    vals: Array | None = None
    unique: list[Array] = []
    seen: dict[bytes, list[int]] = {}
    rows = np.zeros(nloc, dtype=np.int64)
    comps = np.zeros(nloc, dtype=np.int64)
    shapes: tuple[tuple, tuple] = ((), ())
    for j in range(nloc):
        f = functions[j][0]
        val, grad = np.asarray(_value(f, ncomp), dtype=float), np.asarray(_grad(f, ncomp),
                                                                          dtype=float)
        c = int(np.argmax(np.abs(val).reshape(val.shape[0], -1).max(axis=1)
                          + np.abs(grad).reshape(val.shape[0], -1).max(axis=1)))
        full_v = np.zeros_like(val)
        full_v[c] = val[c]
        full_g = np.zeros_like(grad)
        full_g[c] = grad[c]
        if not (np.array_equal(full_v, val) and np.array_equal(full_g, grad)):
            return None                           # not one component per function
        del full_v, full_g
        if vals is None:
            shapes = (val.shape, grad.shape)
            vals = np.empty((nloc,) + val.shape[1:])
        vals[j], comps[j] = val[c], c
        g = grad[c]
        key = g[..., :min(g.shape[-2], 2), :].tobytes()     # candidates, then equality
        same = [u for u in seen.get(key, []) if np.array_equal(unique[u], g)]
        if same:
            rows[j] = same[0]
        else:
            rows[j] = len(unique)
            seen.setdefault(key, []).append(len(unique))
            unique.append(np.array(g))
        del val, grad, g
    if vals is None:
        return None
    grads = np.stack(unique)
    del unique
    v = vals
    if v.shape[-2] > 1 and np.array_equal(v, np.broadcast_to(v[..., :1, :], v.shape)):
        v = np.ascontiguousarray(v[..., :1, :])
    return v, grads, comps, rows, shapes[0], shapes[1]


class Trace:
    """A field's values on an integration domain: the field, its global dofs ``dofs
    (nloc, ne)`` (``-1``: not a dof of the field) and the :class:`BasisData` of the skfem
    basis whose quadrature points are the domain's (shared with the other fields on
    that basis). Evaluating a field is one sparse product (``value_op``, ``grad_op``) on
    its values at the basis dofs in use (global dofs :attr:`gmap`), and the
    residual's projection onto the test functions is the transposed product, scattered
    back. The dense local basis values ``val (nloc, ncomp, ne, nq)`` and ``grad (nloc,
    ncomp, dim, ne, nq)``, which the Jacobian's element blocks need, are kept (compactly,
    :meth:`local` expands them on some elements) only if built with ``dense=True``."""

    def __init__(self, field: str, gmap: IntArray, dofs: IntArray, data: BasisData,
                 size: int) -> None:
        self.field, self.gmap, self.dofs, self.data = field, gmap, dofs, data
        self.size = size
        valid = gmap >= 0
        self._valid = valid if not valid.all() else None
        self._take = np.where(valid, gmap, 0) if self._valid is not None else gmap
        self._put = (np.nonzero(valid)[0], gmap[valid]) if self._valid is not None else None

    @classmethod
    def from_basis(cls, basis: Any, fld: Field, layout: Layout, dense: bool = True,
                   shared: dict[Any, BasisData] | None = None) -> Trace:
        """The trace of field ``fld`` on ``basis``; traces built with the same
        ``shared`` dict share the :class:`BasisData` of one basis object."""
        key = (id(basis), fld.ncomp, dense)
        data = None if shared is None else shared.get(key)
        if data is None:
            data = BasisData.of(basis, fld.ncomp, dense)
            if shared is not None:
                shared[key] = data
        return cls(fld.name, layout.global_dofs(fld.name, data.used),
                   layout.global_dofs(fld.name, basis.element_dofs), data, layout.size)

    @property
    def val_shape(self) -> tuple[int, ...]:
        return self.data.val_shape

    @property
    def grad_shape(self) -> tuple[int, ...]:
        return self.data.grad_shape

    def local(self, cells: slice | IntArray = slice(None)) -> tuple[Array, Array]:
        """The dense local basis values ``val (nloc, ncomp, nc, nq)`` and reference
        gradients ``grad (nloc, ncomp, dim, nc, nq)`` on the elements ``cells`` (the
        Jacobian's element blocks need them; built with ``dense=True`` only)."""
        d = self.data
        if d.basis_grads is None or d.basis_values is None:   # (set together)
            raise ValueError(f"trace of {self.field!r} was built without dense values")
        g = d.basis_grads[..., cells, :]
        if d.grad_rows is not None:
            g = g[d.grad_rows]
        v = d.basis_values
        v = (v[..., cells, :] if v.shape[-2] > 1
             else np.broadcast_to(v, v.shape[:-2] + (g.shape[-2], v.shape[-1])))
        if d.components is None:
            return v, g
        nloc, j = v.shape[0], np.arange(v.shape[0])
        val = np.zeros((nloc,) + d.val_shape[:-2] + v.shape[-2:])
        val[j, d.components] = v
        grad = np.zeros((nloc,) + d.grad_shape[:-2] + g.shape[-2:])
        grad[j, d.components] = g
        return val, grad

    @property
    def val(self) -> Array:
        """Dense basis values ``(nloc, ncomp, ne, nq)`` on every element."""
        return self.local()[0]

    @property
    def grad(self) -> Array:
        """Dense reference gradients ``(nloc, ncomp, dim, ne, nq)`` on every element."""
        return self.local()[1]

    def gather(self, x: Values) -> Values:
        """The global vector ``x`` at the basis dofs in use (zero where they are not
        dofs of the field): what :meth:`at` evaluates."""
        xb = x[self._take]
        if self._valid is not None:
            xb = np.where(self._valid, xb, 0)
        return xb

    def at(self, xb: Values, cells: Cells | None = None) -> tuple[Values, Values]:
        """Value ``(ncomp, nc, nq)`` and reference gradient ``(ncomp, dim, nc, nq)`` on the
        elements ``cells`` (all if None) of the values ``xb`` at the basis dofs
        (:meth:`gather`)."""
        return self.data.value_of(xb, cells), self.data.grad_of(xb, cells)

    def evaluate(self, x: Values, cells: Cells | None = None) -> tuple[Values, Values]:
        """Value ``(ncomp, ne, nq)`` and reference gradient ``(ncomp, dim, ne, nq)`` of
        the global vector ``x`` (real or complex); on the elements ``cells`` only if
        given (:meth:`at`)."""
        return self.at(self.gather(x), cells)

    def project(self, cval: Values | None, cgrad: Values | None, dx: Array) -> Array:
        """``sum_q dx (cval . phi_i + cgrad : Grad phi_i)`` for every global dof ``i``
        (the real part; a vector of the global size)."""
        p = Projection(self)
        p.add(cval, cgrad, dx)
        full = np.zeros(self.size)
        p.into(full)
        return full


class Projection:
    """:meth:`Trace.project` summed over chunks of elements (:meth:`add`), then added into
    a global vector (:meth:`into`): the value and the gradient parts each one sum at the
    basis dofs in use, continued chunk by chunk, added together at the end (as
    :meth:`Trace.project` adds them). On one chunk of every element the same numbers as
    :meth:`Trace.project`; on several the same sums in another order."""

    def __init__(self, trace: Trace) -> None:
        self.trace = trace
        self.val: Array | None = None
        self.grad: Array | None = None

    def add(self, cval: Values | None, cgrad: Values | None, dx: Array,
            cells: Cells | None = None) -> None:
        """Add ``sum_q dx (cval . phi_i + cgrad : Grad phi_i)`` over the elements
        ``cells`` (all if None; ``cval``, ``cgrad`` and ``dx`` on them)."""
        d = self.trace.data
        if cval is not None:
            w = np.broadcast_to((cval * dx).real, on_cells(d.val_shape, cells))
            self.val = d.value_project(w, cells=cells, out=self.val)
        if cgrad is not None:
            w = np.broadcast_to((cgrad * dx).real, on_cells(d.grad_shape, cells))
            self.grad = d.grad_project(w, cells=cells, out=self.grad)

    def into(self, R: Array) -> None:
        """Add the sums to the global vector ``R`` at the trace's dofs."""
        out: Any = 0.0
        if self.val is not None:
            out = self.val
        if self.grad is not None:
            out = out + self.grad
        tr = self.trace
        if tr._put is None:
            R[tr.gmap] += out
        else:
            R[tr._put[1]] += out[tr._put[0]]   # a term has cval or cgrad


def on_cells(shape: tuple[int, ...], cells: Cells | None) -> tuple[int, ...]:
    """An array shape ``(..., ne, nq)`` on the elements ``cells`` (all if None)."""
    if cells is None:
        return shape
    nc = len(range(shape[-2])[cells]) if isinstance(cells, slice) else len(cells)
    return shape[:-2] + (nc, shape[-1])


def _rows(op: sps.csr_matrix, shape: tuple[int, ...], cells: Cells | None) -> sps.csr_matrix:
    """The rows of an operator with rows ``shape = (..., ne, nq)`` on the elements
    ``cells`` (the operator itself if None or every element)."""
    ne, nq = shape[-2:]
    if cells is None or (isinstance(cells, slice) and range(ne)[cells] == range(ne)):
        return op
    mid = int(np.prod(shape[:-2], dtype=int))
    e = np.arange(ne)[cells]
    rows = ((np.arange(mid)[:, None, None] * ne + e[None, :, None]) * nq
            + np.arange(nq)[None, None, :])
    return op[rows.ravel()]


def _added(out: Array, part: Array) -> Array:
    """``out += part``, returned."""
    out += part
    return out


def _operator(phi: Array, dofs: IntArray, size: int) -> sps.csr_matrix:
    """CSR of shape ``(prod(phi.shape[1:]), size)`` with ``op @ x = sum_j x[dofs[j, e]]
    phi[j, ..., e, q]`` (entries where ``dofs < 0`` or ``phi == 0`` left out)."""
    nloc = phi.shape[0]
    ne, nq = phi.shape[-2:]
    mid = int(np.prod(phi.shape[1:-2], dtype=int))
    ph = phi.reshape(nloc, mid, ne, nq)
    rows = np.broadcast_to(np.arange(mid * ne * nq).reshape(mid, ne, nq), ph.shape)
    cols = np.broadcast_to(dofs[:, None, :, None], ph.shape)
    keep = (cols >= 0) & (ph != 0)
    return sps.csr_matrix((ph[keep], (rows[keep], cols[keep])), shape=(mid * ne * nq, size))


def _grad_eval(G: Array, rows: IntArray, local: IntArray, order: IntArray, cstart: IntArray,
               cells: IntArray, x: Values, out: Values) -> None:  # pragma: no cover
    """``out[c, d, i, q] += G[rows[j], d, e, q] x[local[j, e]]``, ``e = cells[i]``, over the
    functions ``j`` of component ``c`` in the order of their dofs, zeros left out: every
    entry of ``out`` (zeros on entry) gets the CSR product's own sum, term by term
    (compiled by :func:`_grad_kernels`; the quadrature points innermost, contiguous)."""
    dim, nq = G.shape[1], G.shape[3]
    for c in range(cstart.size - 1):
        for d in range(dim):
            for i in range(cells.size):
                e = cells[i]
                for k in range(cstart[c], cstart[c + 1]):
                    j = order[k, e]
                    xv = x[local[j, e]]
                    r = rows[j]
                    for q in range(nq):
                        g = G[r, d, e, q]
                        if g != 0.0:
                            out[c, d, i, q] += g * xv


def _grad_project(G: Array, rows: IntArray, local: IntArray, order: IntArray,
                  cstart: IntArray, cells: IntArray, w: Array,
                  out: Array) -> None:  # pragma: no cover
    """``out[local[j, e]] += G[rows[j], d, e, q] w[c, d, i, q]``, ``e = cells[i]``, every
    entry of ``out`` in the order of the rows ``(c, d, i, q)``: the transposed CSR
    product's own on all the elements in order (compiled by :func:`_grad_kernels`)."""
    dim, nq = G.shape[1], G.shape[3]
    for c in range(cstart.size - 1):
        for d in range(dim):
            for i in range(cells.size):
                e = cells[i]
                for k in range(cstart[c], cstart[c + 1]):
                    j = order[k, e]
                    col = local[j, e]
                    acc = out[col]
                    r = rows[j]
                    for q in range(nq):
                        g = G[r, d, e, q]
                        if g != 0.0:
                            acc += g * w[c, d, i, q]
                    out[col] = acc


@functools.cache
def _grad_kernels() -> tuple[Any, Any] | None:
    """The compiled gradient kernels (numba, cached on disk), or None without numba."""
    try:
        import numba
    except ImportError:
        return None
    jit = numba.njit(cache=True, fastmath=False, nogil=True)
    return jit(_grad_eval), jit(_grad_project)
