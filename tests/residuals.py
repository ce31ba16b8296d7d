"""Residual references and a test state shared by the memory tests (tests/test_memory_peak.py,
tests/test_memory_chunks.py)."""

from __future__ import annotations

import numpy as np


def whole_domain_residual(solver, x, level):
    """The residual as it was assembled before issue #23's chunked projection: every
    term's inputs on every element at once, its integrand on them, its outputs
    projected at once (:meth:`skporo.fem.trace.Trace.project`)."""
    R = np.zeros(x.size)
    for term in solver.terms:
        out = term.integrand(term.evaluate_inputs(x), term.coefficients(level), level)
        for role, (cval, cgrad) in out.items():
            R += term.domain.traces[role].project(cval, cgrad, term.domain.dx)
    return R


def block_error(layout, R, R0):
    """``max over fields of max |R - R0| / max |R0|`` (fields with a nonzero R0)."""
    return max(np.abs(R - R0)[layout.slice(f)].max() / np.abs(R0[layout.slice(f)]).max()
               for f in layout.fields if np.abs(R0[layout.slice(f)]).max() > 0)


def perturbed_state(solver):
    """``(x, level)``: the exact state at t = 0.08 s perturbed by 5 % (a fixed seed) and
    its BDF2 time level of 1 ms steps."""
    dt, t = 1e-3, 0.08
    hist = [(solver.initial_state(t - dt), solver.initial_solid_velocity(t - dt)),
            (solver.initial_state(t - 2 * dt), solver.initial_solid_velocity(t - 2 * dt))]
    level = solver.time_level(t, dt, 2, hist)
    x = solver.initial_state(t)
    x *= 1 + 0.05 * np.random.default_rng(2).standard_normal(x.size)
    return x, level
