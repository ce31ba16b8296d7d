"""Results: fields at output times, norms against exact fields, interface jumps."""

from __future__ import annotations

import numpy as np

from . import physics


class Result:
    """Solution snapshots ``times[i] -> x`` of a :class:`skporo.solver.Solver` run."""

    def __init__(self, solver):
        self.solver = solver
        self.times: list[float] = []
        self.states: list[np.ndarray] = []
        self.stats = None

    def add(self, t, x):
        self.times.append(float(t))
        self.states.append(np.array(x))

    def field(self, name, i=-1):
        """Block ``name`` (``u``, ``v:A``, ``p:A``, ``iota:S``) of snapshot ``i``."""
        return self.states[i][self.solver.layout.slice(name)]

    # -- errors -------------------------------------------------------------------------
    def errors(self, case, i=-1):
        """Relative errors against an :class:`mms.Case`, each over its own domain in the
        current configuration: ``{field: {"L2": e, "H1": e}}`` for ``u_s``, ``v_f_<k>``,
        ``p_<k>`` and ``iota_<S>`` (L2 only)."""
        x, t = self.states[i], self.times[i]
        disc = self.solver.disc
        acc = {}
        for dom in disc.domains:
            X = dom.x
            Xf, Yf = X[0].ravel(), X[1].ravel()
            shp = dom.dx.shape
            if dom.kind == "volume":
                k = dom.name
                J_ex = case.exact("J", Xf, Yf, t, k).reshape(shp)
                G_ex = case.exact("grad_u_s", Xf, Yf, t, k).reshape((2, 2) + shp)
                Finv_ex = physics.adj2(physics.eye_like(J_ex) + G_ex) / J_ex
                u_h, Gu_h = dom.traces["u"].evaluate(x)
                Finv_h = physics.adj2(physics.eye_like(J_ex) + Gu_h) / physics.det2(
                    physics.eye_like(J_ex) + Gu_h)
                for fname, role, key, gkey in (("u_s", "u", "u_s", "grad_u_s"),
                                               (f"v_f_{k}", "v", "v_f", "grad_v_f"),
                                               (f"p_{k}", "p", "p", "grad_p")):
                    val_h, G_h = dom.traces[role].evaluate(x)
                    val_e = case.exact(key, Xf, Yf, t, k).reshape((-1,) + shp)
                    Ge = case.exact(gkey, Xf, Yf, t, k).reshape((val_h.shape[0], 2) + shp)
                    g_h = np.einsum("cKeq,Kjeq->cjeq", G_h, Finv_h)
                    g_e = np.einsum("cKeq,Kjeq->cjeq", Ge, Finv_ex)
                    w = dom.dx * J_ex
                    a = acc.setdefault(fname, np.zeros(4))
                    a += [np.sum(w * ((val_h - val_e) ** 2).sum(0)), np.sum(w * (val_e**2).sum(0)),
                          np.sum(w * ((g_h - g_e) ** 2).sum((0, 1))),
                          np.sum(w * (g_e**2).sum((0, 1)))]
            elif dom.kind == "interface":
                s = dom.name
                m_ex = case.exact("m", Xf, Yf, t, s)
                k = dom.data["minus"]
                G_ex = case.exact("grad_u_s", Xf, Yf, t, k).reshape((2, 2) + shp)
                N = physics.nanson(physics.eye_like(G_ex[0, 0]) + G_ex, dom.data["m_s"])
                da = np.sqrt(physics.dot(N, N)) * dom.dx
                del m_ex
                ih = dom.traces["iota"].evaluate(x)[0][0]
                ie = case.exact("iota", Xf, Yf, t, s).reshape(shp)
                a = acc.setdefault(f"iota_{s}", np.zeros(4))
                a += [np.sum(da * (ih - ie) ** 2), np.sum(da * ie**2), 0.0, 0.0]
        out = {}
        for f, (e0, n0, e1, n1) in acc.items():
            out[f] = {"L2": float(np.sqrt(e0 / n0)) if n0 > 0 else float(np.sqrt(e0))}
            if not f.startswith("iota"):
                out[f]["H1"] = float(np.sqrt(e1 / n1)) if n1 > 0 else float(np.sqrt(e1))
        return out
