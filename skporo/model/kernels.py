r"""Compiled pointwise tangent of the volume integrand (issue #11, lever 3).

The assembler builds the consistent Jacobian by complex-step differentiation of
:func:`skporo.model.equations.volume`: one complex numpy evaluation per scalar input slot
(14 non-trivial slots, plus the unused value of ``p`` and the real base evaluation: 16
evaluations). :func:`volume_tangent` returns the same numbers from one compiled loop over
the points: the 15 test coefficients of the three volume terms and their derivatives
with respect to every input slot.

How it is built. The pointwise physics of :mod:`skporo.model.equations` (mixture
momentum, fluid momentum, mass, with the kinematics of :mod:`.kinematics` and the
*default* laws of :mod:`.constitutive`) is written once more, in sympy, on the symbols of
one point: the 14 input slots ``u`` (2), ``Grad u`` (4), ``v`` (2), ``Grad v`` (4),
``Grad p`` (2), the 15 coefficient values of :data:`skporo.model.weakform.COEFFICIENTS`
``["volume"]``, the BDF coefficient ``c`` and the material constants ``rho_s``,
``rho_f``, ``phi_Rs``, ``mu_Re``, ``mu_f_bar``, ``mu_B_bar`` and ``drag = mu_D /
kappa_s``. The 15 outputs are first reduced by ``sympy.cse`` to a straight-line program
of intermediates; their 15 x 14 Jacobian is then taken by forward mode on that program
(every intermediate differentiated by the chain rule through its own few free symbols,
identically zero derivatives dropped: much faster than ``diff`` on the full expression
trees); a second ``sympy.cse`` shares the subexpressions of the outputs and all nonzero
derivatives together, and the result is printed as the body of a numba
``@njit(cache=True, fastmath=False)`` loop over the flattened ``ne * nq`` points.
Derivation and compilation happen on first use, once per variant; the generated module
is kept in the user's cache directory (beside the ``mms`` derivation cache, keyed by a
hash of this file and the sympy/numba/Python versions) and numba caches its compiled
code there, so later runs load both (measured: 10-17 s the first time, well under 1 s
after). The variants are the two limits that the
numpy laws treat by a branch: ``phi_Rs == 0`` (pure fluid, no elastic stress:
:func:`~.constitutive.neo_hookean` returns zero) and ``mu_D == 0`` (no drag:
:func:`~.constitutive.darcy_coefficient` returns zero); in those the corresponding
constant is set to zero *before* differentiation, so the kernel has no such term at all
(in particular no ``J^{-5/3}``).

Only materials with the default laws can use it (:func:`has_compiled_volume`); a
user-defined law keeps the complex-step path, which stays the reference (nothing in
:mod:`.equations` depends on this module).

Zero derivatives. ``dout`` holds only the ``(test role, trial role, slot)`` keys whose
derivative is not identically zero (structurally, from the symbolic Jacobian); **an omitted
key means a zero derivative** (e.g. every slot of ``p`` for the test role ``p``, every
``("val", 0)`` slot of ``p``, ``Grad v`` for ``p``). Inside a present key, components that
are structurally zero are zero arrays.
"""

from __future__ import annotations

import functools
import time
from pathlib import Path

import numpy as np

from . import constitutive

__all__ = ["VOLUME_SLOTS", "has_compiled_volume", "volume_tangent"]

#: The input slots the volume integrand depends on, per trial role, in the convention of
#: :func:`skporo.fem.assembly._slots` (``("val", comp)``, ``("grad", comp, d)``); the value
#: of ``p`` is not used (its derivative is zero, it has no slot here).
VOLUME_SLOTS = {
    "u": [("val", 0), ("val", 1), ("grad", 0, 0), ("grad", 0, 1), ("grad", 1, 0),
          ("grad", 1, 1)],
    "v": [("val", 0), ("val", 1), ("grad", 0, 0), ("grad", 0, 1), ("grad", 1, 0),
          ("grad", 1, 1)],
    "p": [("grad", 0, 0), ("grad", 0, 1)],
}
_ROLES = ("u", "v", "p")
_NCOMP = {"u": 2, "v": 2, "p": 1}
_NOUT = {r: 3 * n for r, n in _NCOMP.items()}          # cval (n) + cgrad (2 n) per point
_OUT0 = {"u": 0, "v": 6, "p": 12}                      # first output row of a test role
_NIN = 14                                              # input slots
_COEFFS = (("h_vs", (2,)), ("h_Gvs", (2, 2)), ("h_as", (2,)), ("h_v", (2,)),
           ("s_mix", (2,)), ("s_fluid", (2,)), ("s_mass", ()))   # name, shape at a point
_NX = _NIN + sum(int(np.prod(s)) for _, s in _COEFFS)  # 29 rows of packed point data
_CONSTS = ("c", "rho_s", "rho_f", "phi_Rs", "mu_Re", "mu_f_bar", "mu_B_bar", "drag")

#: Derivation and compilation times of the variants built so far, ``{(solid, drag):
#: (derive_s, compile_s)}`` (for reporting).
BUILD_TIMES: dict = {}
_KERNELS: dict = {}


# -- which materials -----------------------------------------------------------------------
@functools.lru_cache(maxsize=1)
def _numba_available() -> bool:
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def _default_partial(law, func, key, value) -> bool:
    return (isinstance(law, functools.partial) and law.func is func and law.args == ()
            and law.keywords == {key: value})


def has_compiled_volume(mat) -> bool:
    """True iff numba is importable and ``mat`` uses the default laws of
    :class:`~skporo.model.materials.Material` (``mu_f_law``, ``mu_B_law`` the default
    partials with the material's own ``mu_f_bar``, ``mu_B_bar``; ``darcy_law`` and
    ``stress_law`` the functions of :mod:`.constitutive`), so that :func:`volume_tangent`
    computes what :func:`skporo.model.equations.volume` and its complex-step derivatives
    compute."""
    if not _numba_available():
        return False
    try:
        return (_default_partial(mat.mu_f_law, constitutive.fluid_viscosity, "mu_f_bar",
                                 mat.mu_f_bar)
                and _default_partial(mat.mu_B_law, constitutive.brinkman_viscosity,
                                     "mu_B_bar", mat.mu_B_bar)
                and mat.darcy_law is constitutive.darcy_coefficient
                and mat.stress_law is constitutive.neo_hookean)
    except AttributeError:
        return False


# -- the pointwise physics in sympy ---------------------------------------------------------
def _physics(sp, solid: bool, drag: bool):
    """``(inputs, outputs)``: the 14 slot symbols (in :data:`VOLUME_SLOTS` order) and the 15
    output expressions (per test role: cval components, then cgrad ``(comp, d)``), written
    as :func:`skporo.model.equations.volume` computes them."""
    M = sp.Matrix

    def vec(name):
        return M(sp.symbols(f"{name}0 {name}1", real=True))

    def ten(name):
        return M(2, 2, sp.symbols(f"{name}00 {name}01 {name}10 {name}11", real=True))

    u, Gu, v, Gv = vec("u"), ten("Gu"), vec("v"), ten("Gv")
    Gp = vec("Gp")
    h_vs, h_Gvs, h_as, h_v = vec("hvs"), ten("hGvs"), vec("has"), vec("hv")
    s_mix, s_fluid, s_mass = vec("smix"), vec("sfl"), sp.Symbol("smass", real=True)
    c, rho_s, rho_f, phi_Rs, mu_Re, mu_f_bar, mu_B_bar, k_drag = sp.symbols(
        " ".join(_CONSTS), real=True)
    if not solid:
        phi_Rs = sp.Integer(0)
    if not drag:
        k_drag = sp.Integer(0)
    inputs = list(u) + list(Gu) + list(v) + list(Gv) + list(Gp)

    # kinematics (`Kinematics`)
    F = sp.eye(2) + Gu
    J = F.det()
    Finv = F.adjugate() / J
    v_s = c * u + h_vs
    Gv_s = c * Gu + h_Gvs
    a_s = c * v_s + h_as
    # constitutive state (`MixtureState`)
    phi_s = phi_Rs / J
    phi_f = 1 - phi_s
    rho_sp, rho_fp = rho_s * phi_s, rho_f * phi_f
    w = v - v_s
    v_flt = phi_f * w
    Lf, Ls = Gv * Finv, Gv_s * Finv
    D_f, D_s = (Lf + Lf.T) / 2, (Ls + Ls.T) / 2
    mu_f, mu_B = mu_f_bar * phi_f**2, mu_B_bar * phi_f**2
    T_sv = 2 * mu_B * (D_s - D_f)
    T_fv = 2 * mu_f * D_f + 2 * mu_B * (D_f - D_s)
    B = F * F.T
    T_e = phi_Rs * mu_Re * J ** sp.Rational(-5, 3) * (B - (B.trace() + 1) / 3 * sp.eye(2))
    gamma = k_drag * phi_f**2
    f_f = -gamma * w
    a_f = (c * v + h_v) + Lf * w
    gp = Finv.T * Gp
    # the three terms (`mixture_momentum`, `fluid_momentum`, `mass`)
    r_u = J * (rho_sp * a_s + rho_fp * a_f + gp - s_mix)
    P_u = J * (T_e + T_sv + T_fv) * Finv.T
    r_v = J * (rho_fp * a_f + phi_f * gp - f_f - s_fluid)
    P_v = J * T_fv * Finv.T
    r_p = -J * s_mass
    G_p = -J * Finv * (v_s + v_flt)
    outputs = list(r_u) + list(P_u) + list(r_v) + list(P_v) + [r_p] + list(G_p)
    names = [s.name for s in inputs] + [s.name for s in (*h_vs, *h_Gvs, *h_as, *h_v,
                                                       *s_mix, *s_fluid, s_mass)]
    return inputs, outputs, names


def _derive(solid: bool, drag: bool):
    """Source of the kernel and the layout of its derivative rows: ``(source, keys,
    nrows)``, ``keys`` the present ``(test role, trial role, slot)`` in row-block order,
    each block :data:`_NOUT` ``[test role]`` rows."""
    import sympy as sp
    from sympy.printing.pycode import PythonCodePrinter

    inputs, outputs, names = _physics(sp, solid, drag)
    # forward mode on the reduced graph: share the outputs' subexpressions first, then
    # differentiate every intermediate a_k = e_k(inputs, a_<k) by the chain rule,
    # d a_k / d x_j = sum_s (d e_k / d s) (d s / d x_j) (s the free symbols of e_k), keeping
    # only the nonzero ones; the derivatives are expressions in the a_k and the inputs
    prog, red = sp.cse(outputs, symbols=sp.numbered_symbols("a_"))
    tangent = [{x: sp.Integer(1)} for x in inputs]   # per slot: symbol -> d symbol / d slot

    def forward(e, j):
        return sp.Add(*[sp.diff(e, s) * tangent[j][s] for s in e.free_symbols
                        if s in tangent[j]])

    for a, e in prog:
        for j in range(len(inputs)):
            d = forward(e, j)
            if d != 0:
                tangent[j][a] = d
    # input slot index of each (trial role, slot)
    slot_index = {(role, slot): j for j, (role, slot) in enumerate(
        (role, slot) for role in _ROLES for slot in VOLUME_SLOTS[role])}
    # present keys (a derivative not identically zero) and the rows of their nonzero entries
    keys, entries, nrows = [], [], 0          # entries: (row in D, expression)
    for trole in _ROLES:
        o0 = _OUT0[trole]
        for role in _ROLES:
            for slot in VOLUME_SLOTS[role]:
                j = slot_index[role, slot]
                derivs = [forward(red[o0 + m], j) for m in range(_NOUT[trole])]
                if all(d == 0 for d in derivs):
                    continue
                keys.append((trole, role, slot))
                entries += [(nrows + m, d) for m, d in enumerate(derivs) if d != 0]
                nrows += _NOUT[trole]
    # one more elimination over the outputs and all derivatives together
    repl, red = sp.cse(list(red) + [e for _, e in entries], symbols=sp.numbered_symbols("t_"))
    repl = list(prog) + list(repl)
    pr = PythonCodePrinter({"standard": "python3"})
    lines = ["def kernel(X, P, OUT, D):"]
    lines += [f"    {name} = P[{i}]" for i, name in enumerate(_CONSTS)]
    lines += ["    for i in range(X.shape[1]):"]
    lines += [f"        {name} = X[{i}, i]" for i, name in enumerate(names)]
    lines += [f"        {s} = {pr.doprint(e)}" for s, e in repl]
    lines += [f"        OUT[{m}, i] = {pr.doprint(e)}" for m, e in enumerate(red[:len(outputs)])]
    lines += [f"        D[{row}, i] = {pr.doprint(e)}"
              for (row, _), e in zip(entries, red[len(outputs):], strict=True)]
    return "\n".join(lines) + "\n", keys, nrows


def _kernel(solid: bool, drag: bool):
    """The compiled kernel of a variant: from the on-disk cache (:func:`_cached_module`)
    or derived and compiled on first use, then kept for the process."""
    key = (solid, drag)
    if key not in _KERNELS:
        t0 = time.perf_counter()
        mod, source, derive_s = _cached_module(solid, drag)
        t1 = time.perf_counter()
        fn, keys, nrows = mod.kernel, [tuple(k) for k in mod.KEYS], mod.NROWS
        X = np.zeros((_NX, 1))
        X[2] = X[5] = 1.0                  # compile now (on a harmless point), not later
        fn(X, np.ones(len(_CONSTS)), np.empty((15, 1)), np.zeros((nrows, 1)))
        BUILD_TIMES[key] = (derive_s, time.perf_counter() - t1 + (t1 - t0 - derive_s))
        _KERNELS[key] = (fn, keys, nrows, source)
    return _KERNELS[key]


def _module_text(source, keys, nrows):
    """The kernel as a Python module (numba caches what it compiles from a real file)."""
    return ("import math\n\nimport numba\n\n"
            f"KEYS = {[list(k) for k in keys]!r}\nNROWS = {nrows}\n\n\n"
            "@numba.njit(cache=True, fastmath=False)\n" + source)


def _cache_key(solid, drag) -> str:
    """SHA-256 of what the generated kernel depends on: this module's source, the sympy,
    numba and Python versions, and the variant."""
    import hashlib
    import sys

    import numba
    import sympy

    h = hashlib.sha256(Path(__file__).read_bytes())
    for part in (sympy.__version__, numba.__version__, sys.version, solid, drag):
        h.update(f"\0{part}".encode())
    return h.hexdigest()


def _cached_module(solid, drag):
    """``(module, source, derive seconds)`` of a variant's kernel. The generated module is
    kept in the user's cache (``<cache>/kernels``, the directory of :mod:`mms.cache`;
    ``SKPORO_NO_CACHE=1`` turns it off), written atomically and imported only when its
    key and digest match; numba keeps the compiled code beside it (``cache=True``), so a
    later run skips both the derivation and the compilation."""
    import importlib.util
    import sys
    import tempfile

    from mms import cache

    key = _cache_key(solid, drag)
    text, derive_s = None, 0.0
    path = cache.cache_dir().parent / "kernels" / f"volume_{int(solid)}{int(drag)}-{key}.py"
    if not cache.disabled():
        text = cache.read_entry(path, key)
    if text is None:
        t0 = time.perf_counter()
        source, keys, nrows = _derive(solid, drag)
        derive_s = time.perf_counter() - t0
        text = _module_text(source, keys, nrows)
        if cache.disabled() or not cache.write_entry(path, key, text):
            path = Path(tempfile.mkdtemp(prefix="skporo-kernel-")) / path.name
            path.write_text(text)
    # registered under a stable name: numba's cache finds the module by it when it loads
    name = f"skporo_kernel_volume_{int(solid)}{int(drag)}_{key[:16]}"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        try:
            spec.loader.exec_module(mod)
        except BaseException:
            del sys.modules[name]
            raise
    return sys.modules[name], text, derive_s


def kernel_source(mat) -> str:
    """The generated kernel source for ``mat`` (derived on first use; for inspection)."""
    return _kernel(mat.phi_Rs != 0, mat.mu_D != 0)[3]


# -- evaluation ----------------------------------------------------------------------------
def volume_tangent(U, C, mat, c):
    """The volume integrand and its derivatives at every point, from the compiled kernel.

    Returns ``(out, dout)``: ``out`` as :func:`skporo.model.equations.volume` ``(U, C, mat,
    c)`` (``{"u": (r_u, P_u), "v": (r_v, P_v), "p": (r_p, G_p)}``, shapes ``(n, ne, nq)``
    and ``(n, 2, ne, nq)``); ``dout[(test role, trial role, slot)] = (dval, dgrad)``, the
    derivative of the test role's ``(cval, cgrad)`` with respect to the scalar input
    ``slot`` of the trial role (:data:`VOLUME_SLOTS`, the convention of
    :func:`skporo.fem.assembly._slots`) at every point, what the complex-step loop of
    :meth:`skporo.fem.assembly.Assembler._local_blocks` computes as ``Im(...) / h``.
    **An omitted key is a zero derivative.** The arrays are views into two buffers
    allocated per call. ``mat`` must satisfy :func:`has_compiled_volume`; inputs are real.
    """
    if not has_compiled_volume(mat):
        raise ValueError("volume_tangent needs numba and a material with the default laws "
                         "(has_compiled_volume); use the complex-step path")
    fn, keys, nrows, _ = _kernel(mat.phi_Rs != 0, mat.mu_D != 0)
    val_u = U["u"][0]
    ne, nq = val_u.shape[1:]
    n = ne * nq
    X = np.empty((_NX, n))
    r = 0
    for role, part in (("u", 0), ("u", 1), ("v", 0), ("v", 1), ("p", 1)):
        a = U[role][part]
        if np.iscomplexobj(a):
            raise TypeError("volume_tangent takes real inputs")
        m = a.size // n
        X[r:r + m].reshape(a.shape)[...] = a
        r += m
    for name, shape in _COEFFS:
        a = C[name]                        # an array, or a scalar broadcast to all points
        if np.iscomplexobj(a):
            raise TypeError("volume_tangent takes real inputs")
        m = int(np.prod(shape))
        X[r:r + m].reshape(shape + (ne, nq))[...] = a
        r += m
    P = np.array([float(c), mat.rho_s, mat.rho_f, mat.phi_Rs, mat.mu_Re, mat.mu_f_bar,
                  mat.mu_B_bar, mat.mu_D / mat.kappa_s if mat.mu_D != 0 else 0.0])
    OUT = np.empty((15, n))
    D = np.zeros((nrows, n))
    fn(X, P, OUT, D)

    def split(A, r0, nc):
        return (A[r0:r0 + nc].reshape(nc, ne, nq),
                A[r0 + nc:r0 + 3 * nc].reshape(nc, 2, ne, nq))

    out = {t: split(OUT, _OUT0[t], _NCOMP[t]) for t in _ROLES}
    dout, b = {}, 0
    for key in keys:
        dout[key] = split(D, b, _NCOMP[key[0]])
        b += _NOUT[key[0]]
    return out, dout
