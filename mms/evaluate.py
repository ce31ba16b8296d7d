"""Loading a case for numerical evaluation: the committed module of a built-in case, a
cached module (:mod:`mms.cache`), or one derived and generated in memory."""

from __future__ import annotations

import importlib
import logging
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from . import cache
from .case import CaseError, case_hash, case_path, module_name, parse_case, read_case
from .derive import INTERFACE_FIELDS, INTERFACE_SOURCES, VOLUME_FIELDS, VOLUME_SOURCES, Derivation

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence
    from typing import Any

    from numpy.typing import NDArray

    from .derive import CaseSpec

GENERATED_DIR = Path(__file__).parent / "generated"

log = logging.getLogger("mms")


def generated_path(case_name: str) -> Path:
    """``mms/generated/<module>.py`` of a case; :class:`mms.CaseError` unless the name is
    valid and the path resolves to a file directly inside ``mms/generated``."""
    path = GENERATED_DIR / f"{module_name(case_name)}.py"
    if path.resolve().parent != GENERATED_DIR.resolve():
        raise CaseError(f"name = {case_name!r}: the module path {str(path)!r} is not inside "
                        f"{str(GENERATED_DIR)!r}")
    return path


def _derive_and_print(spec, text: str, source: str) -> tuple[str, Derivation]:
    from .codegen import generate_module

    try:
        der = Derivation(spec)
        return generate_module(der, case_hash(text)), der
    except ValueError as exc:       # CaseError, and the derivation's own checks
        raise CaseError(f"{source}: {exc}") from None


def build_module_text(case) -> tuple[str, Derivation]:
    """Derive and print the numpy module of ``case`` (name or TOML path)."""
    path = case_path(case)
    spec, text = read_case(path)
    return _derive_and_print(spec, text, str(path))


def _lookup(spec, text: str) -> tuple[str | None, Path]:
    """The cached module text of a case (or None) and its cache entry's path.

    The entry must pass :func:`mms.cache.read_entry` (trusted place, key and digest),
    carry the case's ``CASE`` and ``HASH`` (:func:`mms.case.case_hash`) and pass
    :func:`mms.codegen.audit_module`; otherwise it is a miss (logged). The audit is a
    check of the generator's output, not a sandbox: what keeps foreign code out is the
    trust check (:func:`mms.cache.untrusted`)."""
    from .codegen import audit_module

    key = cache.cache_key(text, spec.name)
    path = cache.entry_path(spec.name, key)
    src = cache.read_entry(path, key)
    if src is None:
        return None, path
    if (f"\nHASH = {case_hash(text)!r}\n" not in src
            or f"\nCASE = {spec.name!r}\n" not in src):
        log.warning("mms cache: %s does not belong to case %r; deriving it again", path,
                    spec.name)
        return None, path
    try:
        audit_module(src)
    except Exception as exc:       # a bad entry must never stop a load: a miss
        log.warning("mms cache: %s fails the audit (%s: %s); deriving the case again", path,
                    type(exc).__name__, exc)
        return None, path
    return src, path


def fresh_module_text(case, no_cache: bool = False) -> tuple[str, str]:
    """The numpy module of ``case`` (name or TOML path), always derived and printed in
    this process (what ``mms generate`` writes: a generated module is code that gets
    committed and imported, so it never comes from the cache); unless ``no_cache`` (or
    ``SKPORO_NO_CACHE``), it is also stored in the cache for later loads.

    Parameters
    ----------
    case : str or pathlib.Path
        Built-in case name or TOML path.
    no_cache : bool
        Do not store the module in the cache.

    Returns
    -------
    text : str
        The module, as :func:`build_module_text` prints it.
    name : str
        The case's name.
    """
    path = case_path(case)
    spec, text = read_case(path)
    src = _derive_and_print(spec, text, str(path))[0]
    if not cache.disabled(no_cache):
        key = cache.cache_key(text, spec.name)
        entry = cache.entry_path(spec.name, key)
        why = cache.untrusted(entry)
        if why is None:
            cache.write_entry(entry, key, src)
        else:
            log.warning("mms cache: not writing %s: %s", entry, why)
    return src, spec.name


class Case:
    """A manufactured-solution case ready for evaluation.

    Every evaluation takes the reference coordinates first (``X, Y`` for a plane-strain
    case, ``X, Y, Z`` for a 3D one: :attr:`dim` of them, [m]), then the time ``t`` [s],
    then the subdomain or interface name ``where``::

        case.source(key, X, Y, t, where)        # 2D
        case.source(key, X, Y, Z, t, where)     # 3D

    Coordinates and time broadcast against each other; vectors come back as
    ``(dim, n)``, tensors as ``(dim, dim, n)`` (``n`` the broadcast shape).

    Attributes
    ----------
    spec : mms.derive.CaseSpec
        Fields, materials, interfaces, geometry and parameters.
    dim : int
        Number of space dimensions: 2 (plane strain) or 3.
    functions : dict
        ``(key, where) -> f(X, Y, t)`` (2D) or ``f(X, Y, Z, t)`` (3D).
    origin : str
        Where the functions come from: ``"generated"`` (the committed module of a
        built-in case), ``"cache"`` (a cached module, :mod:`mms.cache`) or ``"derived"``
        (derived and generated in this process).
    cache_path : pathlib.Path or None
        The cache entry read or written, if any.
    """

    def __init__(self, spec: CaseSpec,
                 functions: dict[tuple[str, str], Callable[..., NDArray[np.float64]]],
                 groups: dict[str, tuple[Callable[..., NDArray[np.float64]],
                                         Sequence[tuple[str, tuple[int, ...], int]]]] | None = None,
                 origin: str = "derived", cache_path: Path | None = None) -> None:
        self.spec = spec
        self.functions = functions
        self.groups = groups or {}
        self.origin = origin
        self.cache_path = cache_path
        self.name = spec.name
        self.dim = spec.dim
        self.subdomains = list(spec.subdomains)
        self.interfaces = {i.name: i for i in spec.interfaces}
        self.materials = spec.materials

    @property
    def from_cache(self) -> bool:
        """Whether the functions were read from the cache (no derivation was run)."""
        return self.origin == "cache"

    @property
    def coordinates(self) -> tuple[str, ...]:
        """Names of the reference coordinates the functions take: ``("X", "Y")`` or
        ``("X", "Y", "Z")``."""
        return ("X", "Y", "Z")[:self.dim]

    def _points(self, what: str, args) -> tuple[list, str]:
        """Split ``(*coords, t, where)`` into float arrays and ``where``; a
        :class:`TypeError` naming ``what`` and the expected arguments unless there are
        exactly :attr:`dim` coordinates."""
        expected = ", ".join(self.coordinates + ("t", "where"))
        if len(args) != self.dim + 2:
            got = len(args) - 2
            hint = (f" ({max(got, 0)} coordinate(s) given)" if got >= 0 else "")
            raise TypeError(f"{what}: case {self.name!r} is {self.dim}D and takes "
                            f"({expected}); got {len(args)} argument(s) after the key"
                            f"{hint}")
        *points, where = args
        return [np.asarray(a, float) for a in points], where

    def _call(self, what, key, args, allowed):
        points, where = self._points(what, args)
        if key not in allowed:
            raise KeyError(f"unknown quantity {key!r}; expected one of {', '.join(allowed)}")
        f = self.functions.get((key, where))
        if f is None:
            names = self.interfaces if key in INTERFACE_SOURCES + INTERFACE_FIELDS \
                else self.subdomains
            raise KeyError(f"{key!r} is not defined on {where!r}; use one of {', '.join(names)}")
        return f(*points)

    def source(self, key: str, *args: Any) -> NDArray[np.float64]:
        """Source ``key`` at reference points and time on ``where``:
        ``source(key, X, Y, t, where)`` (2D) or ``source(key, X, Y, Z, t, where)`` (3D),
        coordinates [m], t [s].

        Volume keys (``mixture_momentum`` (dim, n) [N/m^3], ``fluid_momentum`` (dim, n),
        ``mass`` (n,) [1/s]) take a subdomain name; interface keys (``interface_mass``
        (n,) [m/s], ``interface_mixture``, ``interface_fluid_minus``,
        ``interface_fluid_plus`` (dim, n) [Pa]) an interface name.
        """
        return self._call("source", key, args, VOLUME_SOURCES + INTERFACE_SOURCES)

    def sources(self, *args: Any) -> dict[str, NDArray[np.float64]]:
        """All sources on subdomain or interface ``where`` at once, as ``{key: array}``
        with the shapes of :meth:`source`: ``sources(X, Y, t, where)`` (2D) or
        ``sources(X, Y, Z, t, where)`` (3D). One pass shares the common subexpressions
        (kinematics, stresses, velocity gradients): about twice as fast as calling
        :meth:`source` for every key."""
        points, where = self._points("sources", args)
        group = self.groups.get(where)
        if group is None:
            keys = INTERFACE_SOURCES if where in self.interfaces else VOLUME_SOURCES
            return {k: self.source(k, *args) for k in keys}
        f, layout = group
        out = f(*points)
        res = {}
        for key, shape, row in layout:
            size = int(np.prod(shape, dtype=int))
            res[key] = out[row] if shape == () else out[row:row + size].reshape(
                shape + out.shape[1:])
        return res

    def exact(self, field: str, *args: Any) -> NDArray[np.float64]:
        """Exact field at reference points: ``exact(field, X, Y, t, where)`` (2D) or
        ``exact(field, X, Y, Z, t, where)`` (3D), coordinates [m], t [s].

        On a subdomain: ``u_s``, ``v_s``, ``v_f`` (fluid velocity at the solid particle)
        (dim, n) [m, m/s], ``p`` (n,) [Pa], reference gradients ``grad_u_s``,
        ``grad_v_f`` (dim, dim, n) and ``grad_p`` (dim, n), ``J`` (n,), partial stresses
        ``T_f``, ``T_s`` (dim, dim, n) [Pa]; on an interface: ``iota`` (n,) [Pa] and the
        current unit normal ``m`` (dim, n)."""
        return self._call("exact", field, args, VOLUME_FIELDS + INTERFACE_FIELDS)


def _from_source(spec, src: str, label: str) -> Case:
    # `src` is generate_module's output: names checked, everything else printed from
    # sympy expressions, and audited (mms.codegen.audit_module); never text from the case
    namespace: dict = {}
    exec(compile(src, f"<mms generated {label}>", "exec"), namespace)
    return Case(spec, namespace["FUNCTIONS"], namespace.get("GROUPS"))


def _cached_case(spec, text: str) -> tuple[Case | None, Path]:
    """The case from its cache entry (or None: a miss) and the entry's path."""
    src, entry = _lookup(spec, text)
    if src is None:
        return None, entry
    try:
        case = _from_source(spec, src, f"{spec.name} (cached)")
    except Exception as exc:       # a bad entry must never stop a load: a miss
        log.warning("mms cache: %s cannot be executed (%s: %s); deriving the case again",
                    entry, type(exc).__name__, exc)
        return None, entry
    case.origin, case.cache_path = "cache", entry
    log.info("mms cache: using %s for case %r (derivation skipped)", entry, spec.name)
    return case, entry


def _derive(spec, text: str, source: str, no_cache: bool) -> Case:
    """The case from the cache, else derived, generated and (unless off) cached."""
    entry = None
    if not cache.disabled(no_cache):
        case, entry = _cached_case(spec, text)
        if case is not None:
            return case
    src, _ = _derive_and_print(spec, text, source)
    case = _from_source(spec, src, spec.name)
    # an untrusted place was reported by the lookup: nothing is written into it
    if (entry is not None and cache.untrusted(entry) is None
            and cache.write_entry(entry, cache.cache_key(text, spec.name), src)):
        case.cache_path = entry
    return case


def loads(text: str, source: str = "<string>", no_cache: bool = False) -> Case:
    """A case from the text of a TOML case file.

    Derived and generated in memory (seconds), or taken from the cache
    (:mod:`mms.cache`) if this text was derived before; errors are
    :class:`mms.CaseError` naming ``source`` and the field.

    Parameters
    ----------
    text : str
        The case file's text.
    source : str
        Its name in messages (and, for a text without ``name``, the case name's stem).
    no_cache : bool
        Neither read nor write the cache.
    """
    spec = parse_case(text, source=source)
    return _derive(spec, text, source, no_cache)


def load(case: str | Path = "cjg-two-squares", no_cache: bool = False) -> Case:
    """Load a case by built-in name or TOML path.

    A built-in case uses its committed module in ``mms/generated`` when it is up to date
    (and warns that it is stale otherwise). Any other case (and a stale built-in one) is
    taken from the cache (:mod:`mms.cache`; logged on the ``"mms"`` logger) or derived,
    generated in memory and cached. ``case.origin`` says which.

    Parameters
    ----------
    case : str or pathlib.Path
        Built-in case name or path to a TOML file.
    no_cache : bool
        Neither read nor write the cache (also: ``SKPORO_NO_CACHE=1``).
    """
    path = case_path(case)
    spec, text = read_case(path)
    gen = generated_path(spec.name)
    if gen.is_file() and path.parent == GENERATED_DIR.parent / "cases":
        mod = importlib.import_module(f"mms.generated.{module_name(spec.name)}")
        if mod.HASH == case_hash(text):
            return Case(spec, mod.FUNCTIONS, getattr(mod, "GROUPS", None), origin="generated")
        warnings.warn(f"generated module for {spec.name!r} is stale; deriving it again "
                      f"(or taking it from the derivation cache; run `mms generate "
                      f"{spec.name}`)", stacklevel=2)
    return _derive(spec, text, str(path), no_cache)
