"""The generated numpy modules against direct, high-precision sympy evaluation.

For random points ``(X, Y, t)`` the primitive jets of the derivation are evaluated with
sympy to 30 digits (``der.jets.value``), then the intermediates in dependency order
(``der.jets.intermediates``, ``der.jets.definition``), then every source and exact field.
The committed generated module must agree to 1e-12, relative to the size of the largest
term of each component (the sources are sums of large terms that nearly cancel in places,
e.g. ``phi_f grad p`` against the Darcy drag, so a plain relative error would measure
double-precision cancellation rather than the code generator).
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

import mms
from mms.case import read_case
from mms.derive import (
    INTERFACE_FIELDS,
    INTERFACE_SOURCES,
    VOLUME_FIELDS,
    VOLUME_SOURCES,
    Derivation,
    X,
    Y,
    t,
)

DIGITS = 30
RTOL = 1e-12


def high_precision(der, keys, where, point):
    """``{key: (values, term scales)}`` of the sympy expressions at ``point``."""
    X0, Y0, t0 = (sp.Float(repr(float(v)), DIGITS) for v in point)
    objs = {k: der.expressions(k, where) for k in keys}
    comps = [sp.sympify(e) for o in objs.values() for e in (o if isinstance(o, sp.MatrixBase)
                                                             else [o])]
    vals = {X: X0, Y: Y0, t: t0}
    for s in der.jets.used(comps):
        vals[s] = der.jets.value(s).evalf(DIGITS, subs=vals)
    for s in der.jets.intermediates(comps):
        vals[s] = der.jets.definition(s).xreplace(vals).evalf(DIGITS)

    def ev(e):
        return complex(e.xreplace(vals).evalf(DIGITS)).real

    out = {}
    for k, o in objs.items():
        flat = list(o) if isinstance(o, sp.MatrixBase) else [sp.sympify(o)]
        value = np.array([ev(e) for e in flat])
        scale = np.array([max(abs(ev(a)) for a in e.args) if e.is_Add else abs(ev(e))
                          for e in flat])
        shape = (o.rows,) if isinstance(o, sp.MatrixBase) and o.cols == 1 else \
            (o.rows, o.cols) if isinstance(o, sp.MatrixBase) else ()
        out[k] = value.reshape(shape), scale.reshape(shape)
    return out


@pytest.fixture(scope="module", params=["cjg-two-squares", "cjg-two-squares-viscous"])
def setup(request):
    spec, _ = read_case(request.param)
    return mms.load(request.param), Derivation(spec)


def _points(case, where, rng, n):
    L = case.spec.geometry["x"][1]
    y = case.spec.geometry["y"]
    Xs = rng.uniform(0, L, n)
    ts = rng.uniform(0.01, 0.3, n)
    if where in case.interfaces:
        return Xs, np.full(n, y[1]), ts
    j = case.spec.geometry["subdomains"].index(where)
    return Xs, rng.uniform(y[j], y[j + 1], n), ts


@pytest.mark.parametrize("where", ["A", "B", "S"])
def test_generated_equals_sympy(setup, where):
    case, der = setup
    rng = np.random.default_rng(7)
    is_itf = where in case.interfaces
    keys = (INTERFACE_SOURCES + INTERFACE_FIELDS) if is_itf else (VOLUME_SOURCES + VOLUME_FIELDS)
    Xs, Ys, ts = _points(case, where, rng, 3)
    worst = 0.0
    for X0, Y0, t0 in zip(Xs, Ys, ts, strict=True):
        ref = high_precision(der, keys, where, (X0, Y0, t0))
        grouped = case.sources(np.array([X0]), np.array([Y0]), t0, where)
        for k in keys:
            want, scale = ref[k]
            if k in grouped:     # per-key function and the grouped one (Case.sources)
                gots = [case.source(k, np.array([X0]), np.array([Y0]), t0, where)[..., 0],
                        grouped[k][..., 0]]
            else:
                gots = [case.exact(k, np.array([X0]), np.array([Y0]), np.array([t0]),
                                   where)[..., 0]]
            for got in gots:
                assert got.shape == want.shape, k
                ref_scale = np.maximum(scale, np.abs(want))
                zero = ref_scale == 0       # exact zeros must come out as exact zeros
                err = np.where(zero, np.abs(got), np.abs(got - want) / np.where(zero, 1, ref_scale))
                worst = max(worst, err.max())
                assert err.max() < RTOL, (k, where, X0, Y0, t0, got, want)
    print(f"worst relative deviation on {where}: {worst:.1e}")
    assert worst < RTOL


def test_shapes_and_broadcasting():
    case = mms.load("cjg-two-squares")
    X0 = np.linspace(0.001, 0.009, 6).reshape(2, 3)
    Y0 = np.full((2, 3), 0.004)
    assert case.source("mixture_momentum", X0, Y0, 0.1, "A").shape == (2, 2, 3)
    assert case.source("mass", X0, Y0, 0.1, "A").shape == (2, 3)
    assert case.exact("T_f", X0, Y0, 0.1, "A").shape == (2, 2, 2, 3)
    assert case.exact("u_s", 0.001, 0.002, 0.1, "A").shape == (2,)
    assert case.exact("p", 0.001, 0.002, 0.1, "A").shape == ()
    n = 3 * 8192 + 17      # several chunks and a ragged last one
    rng = np.random.default_rng(1)
    Xn, Yn, tn = rng.uniform(0, 0.01, n), rng.uniform(0, 0.01, n), rng.uniform(0, 0.2, n)
    full = case.source("fluid_momentum", Xn, Yn, tn, "A")
    assert full.shape == (2, n)
    part = case.source("fluid_momentum", Xn[-40:], Yn[-40:], tn[-40:], "A")
    np.testing.assert_allclose(full[:, -40:], part, rtol=1e-15, atol=0)
    assert case.source("mass", Xn[:0], Yn[:0], 0.1, "A").shape == (0,)
    src = case.sources(Xn, Yn, 0.1, "A")
    assert {k: v.shape for k, v in src.items()} == {
        "mixture_momentum": (2, n), "fluid_momentum": (2, n), "mass": (n,)}
    itf = case.sources(Xn, np.full(n, 0.01), 0.1, "S")
    assert {k: v.shape for k, v in itf.items()} == {
        "interface_mass": (n,), "interface_mixture": (2, n),
        "interface_fluid_minus": (2, n), "interface_fluid_plus": (2, n)}


def test_unknown_keys_and_places():
    case = mms.load("cjg-two-squares")
    with pytest.raises(KeyError, match="unknown quantity 'nope'"):
        case.source("nope", 0.0, 0.0, 0.0, "A")
    with pytest.raises(KeyError, match="not defined on 'C'"):
        case.source("mass", 0.0, 0.0, 0.0, "C")
    with pytest.raises(KeyError, match="not defined on 'A'"):
        case.source("interface_mass", 0.0, 0.0, 0.0, "A")
    assert mms.cases() == ["cjg-circular-arc", "cjg-kedem-katchalsky", "cjg-membrane",
                           "cjg-two-cubes", "cjg-two-cubes-viscous", "cjg-two-squares",
                           "cjg-two-squares-small", "cjg-two-squares-viscous",
                           "cjg-wavy-cubes", "skel-compressible-neo-hookean",
                           "skel-holmes-mow"]
