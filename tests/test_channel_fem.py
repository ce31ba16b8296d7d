"""The finite element solution of the classic problem matches the analytic profile of the
paper's interface law, with the error shrinking under refinement (P2 velocity: at least
third order at the nodes)."""

import numpy as np
import pytest

from skporo.channel_fem import solve_channel


@pytest.mark.parametrize("H,eta,delta,gamma", [(1.0, 1.0, 0.5, 1e3), (0.25, 2.0, 0.2, 10.0)])
def test_fem_matches_analytic_under_refinement(H, eta, delta, gamma):
    ns = (2, 4, 8)
    err, h = [], []
    for n in ns:
        r = solve_channel(H, eta, delta, gamma, n=n)
        err.append(np.abs(r["v"] - r["v_exact"]).max() / np.abs(r["v_exact"]).max())
        h.append(1.0 / n)
    rate = np.polyfit(np.log(h), np.log(err), 1)[0]
    print(f"H={H} eta={eta} delta={delta} gamma={gamma}: errors {err}, rate {rate:.2f}")
    assert err[-1] < 1e-5
    assert rate >= 3.0 - 0.2


def test_pure_fluid_needs_rigid_skeleton():
    from skporo.channel_fem import channel_problem
    from skporo.solver import Solver

    pb, _ = channel_problem(1.0, 1.0, 0.5, 1e3, n=2)
    pb.rigid_skeleton = False
    with pytest.raises(ValueError, match="'B' is a pure fluid"):
        Solver(pb)
