"""VTU output with meshio (vertex values of the P2/P1 fields, one file per snapshot; point
data named by :meth:`skporo.fem.discretization.Layout.label`: ``u_s``, ``v_f_A``, ``p_A``).

This is the CLI's ``--vtu`` format: linear triangles, no mid-side values, no times. For
ParaView prefer :func:`skporo.post.series.write_series` (a PVD time series with the P2
data on quadratic cells, derived fields, ``iota``, units and subdomain names)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io import atomic_write_bytes, check_output_dir


def vertex_values(solver, x, name):
    """Vertex values of block ``name`` (P2 and P1 dofs at vertices); NaN off its support."""
    f = solver.layout.fields[name]
    nv = solver.problem.mesh.nvertices
    g, locs, comps = solver.disc.doflocs(name)
    out = np.full((f.ncomp, nv), np.nan)
    full = np.nonzero(f.compact >= 0)[0]
    if f.ncomp == 2:
        node = full // 2   # skfem interleaves vector dofs: 2*i + component at node i
        sel = node < nv
        out[comps[sel], node[sel]] = x[g[sel]]
    else:
        sel = full < nv
        out[0, full[sel]] = x[g[sel]]
    return out


def write_vtu(solver, result, directory, prefix="skporo"):
    """Write ``prefix_<i>.vtu`` for every stored snapshot of ``result``; returns paths."""
    import meshio

    mesh = solver.problem.mesh
    d = Path(directory)
    check_output_dir(d, "VTU directory")   # a file or device there: a clear OSError
    d.mkdir(parents=True, exist_ok=True)
    cells = [("triangle", mesh.t.T)]
    sub = np.zeros(mesh.nelements, dtype=int)
    for i, els in enumerate(mesh.subdomains.values()):
        sub[els] = i
    paths = []
    for i, x in enumerate(result.states):
        pdata = {}
        L = solver.layout
        for name in L.fields:
            if L.is_multiplier(name):
                continue
            val = vertex_values(solver, x, name)
            key = L.label(name)
            pdata[key] = np.vstack([val, np.zeros((1, val.shape[1]))]).T if val.shape[0] == 2 \
                else val[0]
        m = meshio.Mesh(np.vstack([mesh.p, np.zeros((1, mesh.nvertices))]).T, cells,
                        point_data=pdata, cell_data={"subdomain": [sub]})
        path = d / f"{prefix}_{i:04d}.vtu"
        tmp = d / f".{path.name}.tmp.vtu"
        try:
            meshio.write(tmp, m)
            atomic_write_bytes(path, tmp.read_bytes())
        finally:
            tmp.unlink(missing_ok=True)
        paths.append(path)
    return paths
