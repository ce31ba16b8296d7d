"""Constraints: Dirichlet data, the multiplier at interface ends, the pressure gauge, and
their condensation into the Jacobian by identity rows.

The fixed dofs (:attr:`Constraints.fixed`) get their values from :meth:`Constraints.apply`
at every time level; Newton zeroes their residual rows and the Jacobian has identity rows
and columns there (:meth:`Constraints.condense`).
"""

from __future__ import annotations

import numpy as np

from ..errors import DataError, check_finite
from ..model import callbacks
from ..model.problem import Dirichlet

#: Rows per chunk of the condensation's mask (:meth:`Constraints.condense`).
CONDENSE_CHUNK_ROWS = 1 << 14


class Constraints:
    """The constraints of ``problem`` on ``disc``.

    Dirichlet conditions of ``u`` (all subdomains) and ``v`` (per subdomain); with
    ``pin_multiplier_ends`` the multiplier dofs at interface end points on a
    ``v``-Dirichlet wall are set to ``problem.iota_value`` (by default they are unknowns);
    when both components of ``v`` are prescribed on the whole outer boundary nothing fixes
    the pressure level, and ``p`` is set to 0 at one node of the first subdomain
    (:attr:`gauge`, its global dof); a rigid skeleton fixes all of ``u``.

    Attributes
    ----------
    fixed : ndarray
        Sorted global indices of every constrained dof (with ``plates``, their slave
        dofs and the displacement-controlled plates' own, :mod:`skporo.solver.plates`).
    gauge : int or None
        The pressure-gauge dof, if one was needed.
    """

    def __init__(self, problem, disc, pin_multiplier_ends: bool = False, plates=None):
        self.problem, self.disc, self.pin_multiplier_ends = problem, disc, pin_multiplier_ends
        self.plates = plates      # rigid plates (skporo.solver.plates.Plates): their slaves
        self._mask = self._diag_fixed = None
        pb, d, mesh, L = problem, disc, problem.mesh, disc.layout
        self._bcs = []  # (global dofs, locations, components, bc, subdomain)
        self._solid = []  # (v dofs, u dofs at the same nodes): v = the discrete v_s
        v_dirichlet_facets = []
        for bc in pb.dirichlet:
            facets = np.concatenate([mesh.boundaries[t] for t in bc.tags])
            if bc.field == "u":
                targets = [(L.DISPLACEMENT, None)]
            else:
                subs = bc.subdomains or d.subdomains
                targets = [(L.velocity(k), k) for k in subs]
                v_dirichlet_facets.append(facets)
            for fname, k in targets:
                fac = facets if k is None else facets[d.owner[mesh.f2t[0, facets]]
                                                      == d.subdomains.index(k)]
                if fac.size == 0:
                    continue
                dofs = d.dirichlet_dofs(fname, fac, bc.component)
                gd, locs, comps = d.doflocs(fname)
                lookup = dict(zip(gd.tolist(), range(gd.size), strict=True))
                idx = np.array([lookup[g] for g in dofs.tolist()], dtype=int)
                self._bcs.append((dofs, locs[:, idx], comps[idx], bc, k))
                if bc.solid_velocity:
                    self._solid.append(self._solid_pairs(fname, fac, bc))
        # multiplier dofs at interface ends on a v-Dirichlet boundary: free unless pinned
        self._iota_fixed = []
        if v_dirichlet_facets and self.pin_multiplier_ends:
            vf = np.concatenate(v_dirichlet_facets)
            vnodes = np.unique(mesh.facets[:, vf])
            for s in pb.interfaces:
                f = L.fields[L.multiplier(s)]
                nodes = vnodes[f.compact[vnodes] >= 0]
                if nodes.size:
                    self._iota_fixed.append((f.offset + f.compact[nodes], mesh.p[:, nodes], s))
        # pressure gauge: with both components of v prescribed on the whole outer boundary
        # nothing fixes the pressure level (a constant added to every p and iota changes
        # no equation); then p = 0 at one node of the first subdomain
        full = [np.concatenate([mesh.boundaries[t] for t in bc.tags])
                for bc in pb.dirichlet
                if bc.field == "v" and bc.component is None and bc.subdomains is None]
        self.gauge = None
        if (full and not self.pin_multiplier_ends and not pb.rigid_skeleton
                and np.isin(mesh.boundary_facets(), np.concatenate(full)).all()):
            name = L.pressure(d.subdomains[0])
            g, locs, comps = d.doflocs(name)
            self.gauge = int(g[0])
            self._bcs.append((g[:1], locs[:, :1], comps[:1], Dirichlet("v", (), 0.0), None))
        if pb.rigid_skeleton:
            g, locs, comps = d.doflocs(L.DISPLACEMENT)
            self._bcs.append((g, locs, comps, Dirichlet("u", (), 0.0), None))
        alld = [b[0] for b in self._bcs] + [i[0] for i in self._iota_fixed]
        if plates:
            alld.append(plates.fixed)
        self.fixed = np.unique(np.concatenate(alld)) if alld else np.zeros(0, dtype=int)
        self._check_solid()

    def _solid_pairs(self, fname, facets, bc):
        """``(v dofs, u dofs)`` at the same nodes and components of a ``solid_velocity``
        condition on ``facets`` (velocity block ``fname``)."""
        d, L = self.disc, self.disc.layout
        b = d.u_basis.get_dofs(np.asarray(facets))
        full = b.all() if bc.component is None else b.all([f"u^{bc.component + 1}"])
        gv = L.global_dofs(fname, full)
        gu = L.global_dofs(L.DISPLACEMENT, full)
        keep = gv >= 0
        return gv[keep], gu[keep], bc

    def _check_solid(self):
        """The ``u`` dofs of every ``solid_velocity`` condition are prescribed: else its
        ``v`` would follow an unknown (``ValueError`` naming the condition)."""
        if not self._solid:
            return
        fixed_u = np.concatenate([b[0] for b in self._bcs if b[3].field == "u"]
                                 + [np.zeros(0, dtype=int)])
        for _gv, gu, bc in self._solid:
            free = ~np.isin(gu, fixed_u)
            if free.any():
                j = next(i for i, b in enumerate(self.problem.dirichlet) if b is bc)
                axis = "xyz"[bc.component] if bc.component is not None else "every component"
                raise ValueError(f"Dirichlet condition #{j + 1} (of dirichlet; v on "
                                 f"{', '.join(map(repr, bc.tags))}, solid_velocity=True): "
                                 f"u ({axis}) is not prescribed at "
                                 f"{int(free.sum())} of its {free.size} nodes, so v_s there is "
                                 "an unknown; prescribe that component of u there too")

    def apply(self, x, t, level=None):
        """Write the Dirichlet data at time ``t`` into ``x`` (in place); a non-finite
        value raises :class:`DataError` naming the condition and its tag. With the time
        level ``level`` (:class:`~skporo.solver.bdf.TimeLevel`), the ``v`` of the
        ``solid_velocity`` conditions is the discrete solid velocity ``c u + h_vs`` of
        their (prescribed) ``u``, and that of impermeable plates their plate's."""
        for dofs, locs, comps, bc, k in self._bcs:
            if callable(bc.value):
                val = np.asarray(callbacks.value(bc.value, locs, t, k), dtype=float)
                if val.ndim == 2:
                    val = val[comps, np.arange(comps.size)]
            else:
                val = np.full(dofs.size, float(bc.value))
            if not np.isfinite(val).all():
                self._dirichlet_error(val, dofs, locs, bc, k, t)
            x[dofs] = val
        for dofs, p, s in self._iota_fixed:
            fun = self.problem.iota_value
            if fun is None:
                x[dofs] = 0.0
                continue
            val = np.asarray(callbacks.value(fun, p, t, s), dtype=float)
            check_finite(val, f"iota_value on interface {s!r}", t, *p)
            x[dofs] = val
        if level is not None:
            for gv, gu, _ in self._solid:
                x[gv] = level.c * x[gu] + level.h_vs[gu]
        if self.plates:
            self.plates.apply(x, t, level)
        return x

    def _dirichlet_error(self, val, dofs, locs, bc, k, t):
        val = np.broadcast_to(val, dofs.shape)
        bad = ~np.isfinite(val)
        i = int(np.argmax(bad))
        mesh, d = self.problem.mesh, self.disc
        L = d.layout
        fname = L.DISPLACEMENT if k is None else L.velocity(k)
        tag = bc.tags[0] if len(bc.tags) == 1 else None
        for tg in bc.tags if tag is None else ():
            fac = np.asarray(mesh.boundaries[tg])
            if k is not None:
                fac = fac[d.owner[mesh.f2t[0, fac]] == d.subdomains.index(k)]
            if fac.size and np.isin(dofs[i], d.dirichlet_dofs(fname, fac, bc.component)):
                tag = tg
                break
        word = "NaN" if np.isnan(val[i]) else "infinite"
        raise DataError(f"Dirichlet value of {bc.field!r} on {tag!r}"
                        + ("" if k is None else f" (subdomain {k!r})")
                        + f" is {word} at t = {t:.6g} s ({int(bad.sum())} of {val.size} dofs, "
                        "e.g. at " + ", ".join(f"{c} = {x[i]:.6g}"
                                               for c, x in zip("XYZ", locs, strict=False))
                        + ")")

    def condense(self, K, diagonal: float = 1.0):
        """Identity rows and columns at the fixed dofs of ``K`` (in place; the pattern is
        the assembler's fixed one, so the mask is built once). ``diagonal``: the value
        put on their diagonal (0 for one part of a distributed matrix, whose owner of the
        row puts the 1, :mod:`skporo.parallel`). The mask is kept packed (a bit per entry)
        in chunks of :data:`CONDENSE_CHUNK_ROWS` rows and unpacked one chunk at a time (a
        byte per entry of the whole matrix was 0.17 KB per unknown of the 3D Jacobian on
        top of it, and its first build twice that)."""
        if self._mask is None:
            self._mask, self._diag_fixed = self._condense_mask(K)
        for lo, hi, packed in self._mask:
            K.data[lo:hi] *= np.unpackbits(packed, count=hi - lo).view(bool)
        K.data[self._diag_fixed] = diagonal
        return K

    def stored_bytes(self) -> int:
        """Memory [B] of the condensation's mask and diagonal positions (0 before the
        first :meth:`condense`)."""
        if self._mask is None:
            return 0
        return sum(p.nbytes for *_, p in self._mask) + self._diag_fixed.nbytes

    def _condense_mask(self, K):
        """The packed mask of the entries of ``K`` kept (``False`` in a fixed row or
        column) per chunk of rows, ``[(first entry, end, bits)]``, and the positions of the
        fixed rows' diagonal entries, built a chunk of rows at a time (a row index and two
        bytes per entry of one chunk; the fixed rows' int64 entry positions over the whole
        matrix were the first condensation's peak, the fixed rows being a fifth of the 3D
        two cubes' at n = 16)."""
        n = K.shape[0]
        isfix = np.zeros(n, dtype=bool)
        isfix[self.fixed] = True
        chunks, diag = [], []
        for r0 in range(0, n, CONDENSE_CHUNK_ROWS):
            r1 = min(r0 + CONDENSE_CHUNK_ROWS, n)
            lo, hi = int(K.indptr[r0]), int(K.indptr[r1])
            rows = np.repeat(np.arange(r0, r1, dtype=np.int32), np.diff(K.indptr[r0:r1 + 1]))
            cols = K.indices[lo:hi]
            fixrow = isfix[rows]
            mask = fixrow | isfix[cols]
            np.logical_not(mask, out=mask)
            chunks.append((lo, hi, np.packbits(mask)))
            fixrow &= cols == rows                   # the fixed rows' diagonal entries
            diag.append(lo + np.flatnonzero(fixrow))
            del rows, cols, fixrow, mask
        return chunks, np.concatenate(diag) if diag else np.zeros(0, dtype=np.int64)
