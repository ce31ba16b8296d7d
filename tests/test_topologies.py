"""Any number of subdomains and interfaces: three stacked layers, two interfaces."""

import numpy as np

from skporo.fem.geometry import stacked_rectangles
from skporo.model.materials import Material
from skporo.model.problem import Dirichlet, InterfaceSpec, Problem
from skporo.solver import Solver, SolverOptions


def test_three_layers_two_interfaces():
    L = 1e-2
    mesh = stacked_rectangles(x=(0, L), y=(0, L / 2, L, 1.5 * L), n=4, names=("A", "B", "C"))
    mats = {"A": Material(phi_Rs=0.4, kappa_s=1e-9, mu_Re=1e3),
            "B": Material(phi_Rs=0.8, kappa_s=1e-11, mu_Re=1e4),
            "C": Material(phi_Rs=0.6, kappa_s=1e-10, mu_Re=3e3)}
    itf = {"S1": InterfaceSpec("A", "B", 1e3), "S2": InterfaceSpec("B", "C", 1e2)}
    pb = Problem(mesh, mats, itf,
                 dirichlet=[Dirichlet("u", ("bottom",), 0.0),
                            Dirichlet("v", ("bottom",), 0.0, component=1),
                            Dirichlet("u", ("top",), lambda X, Y, t, k: -1e-3 * t + 0 * X,
                                      component=1),
                            Dirichlet("v", ("top",), lambda X, Y, t, k: -1e-3 + 0 * X,
                                      component=1)])
    s = Solver(pb)
    assert {"iota:S1", "iota:S2", "p:C", "v:C"} <= set(s.layout.fields)
    res = s.run(SolverOptions(dt=1e-3, t_end=3e-3))
    R = s.residual(res.states[-1])
    R[s.fixed] = 0.0
    assert np.abs(R).max() < 1e-6 * max(s.nonlinear.rscale.values())
    for name in ("S1", "S2"):
        j = res.jumps(name)
        assert 0.95 * L < j["s"].max() < L
        assert np.all(np.isfinite(j["p"]))
