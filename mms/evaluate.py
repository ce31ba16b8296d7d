"""Loading a case for numerical evaluation (generated module, or generated in memory)."""

from __future__ import annotations

import importlib
import warnings
from pathlib import Path

import numpy as np

from .case import CaseError, case_hash, case_path, check_name, parse_case, read_case
from .derive import (INTERFACE_FIELDS, INTERFACE_SOURCES, VOLUME_FIELDS, VOLUME_SOURCES,
                     Derivation)

GENERATED_DIR = Path(__file__).parent / "generated"


def module_name(case_name: str) -> str:
    return check_name(case_name, "name").replace("-", "_")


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


class Case:
    """A manufactured-solution case ready for evaluation.

    Attributes
    ----------
    spec : mms.derive.CaseSpec
        Fields, materials, interfaces, geometry and parameters.
    functions : dict
        ``(key, where) -> f(X, Y, t)``.
    """

    def __init__(self, spec, functions, groups=None):
        self.spec = spec
        self.functions = functions
        self.groups = groups or {}
        self.name = spec.name
        self.subdomains = list(spec.subdomains)
        self.interfaces = {i.name: i for i in spec.interfaces}
        self.materials = spec.materials

    def _call(self, key, X, Y, t, where, allowed):
        if key not in allowed:
            raise KeyError(f"unknown quantity {key!r}; expected one of {', '.join(allowed)}")
        f = self.functions.get((key, where))
        if f is None:
            names = self.interfaces if key in INTERFACE_SOURCES + INTERFACE_FIELDS \
                else self.subdomains
            raise KeyError(f"{key!r} is not defined on {where!r}; use one of {', '.join(names)}")
        return f(np.asarray(X, float), np.asarray(Y, float), np.asarray(t, float))

    def source(self, key, X, Y, t, where):
        """Source ``key`` at reference points (X, Y) [m] and time t [s] on ``where``.

        Volume keys (``mixture_momentum`` (2, n) [N/m^3], ``fluid_momentum`` (2, n),
        ``mass`` (n,) [1/s]) take a subdomain name; interface keys (``interface_mass``
        [m/s], ``interface_mixture``, ``interface_fluid_minus``, ``interface_fluid_plus``
        (2, n) [Pa]) an interface name.
        """
        return self._call(key, X, Y, t, where, VOLUME_SOURCES + INTERFACE_SOURCES)

    def sources(self, X, Y, t, where) -> dict:
        """All sources on subdomain or interface ``where`` at once, as ``{key: array}``
        with the shapes of :meth:`source`. One pass shares the common subexpressions
        (kinematics, stresses, velocity gradients): about twice as fast as calling
        :meth:`source` for every key."""
        group = self.groups.get(where)
        if group is None:
            keys = INTERFACE_SOURCES if where in self.interfaces else VOLUME_SOURCES
            return {k: self.source(k, X, Y, t, where) for k in keys}
        f, layout = group
        out = f(np.asarray(X, float), np.asarray(Y, float), np.asarray(t, float))
        res = {}
        for key, shape, row in layout:
            size = int(np.prod(shape, dtype=int))
            res[key] = out[row] if shape == () else out[row:row + size].reshape(
                shape + out.shape[1:])
        return res

    def exact(self, field, X, Y, t, where):
        """Exact field at reference points: ``u_s``, ``v_s``, ``v_f`` (fluid velocity at the
        solid particle), ``p``, reference gradients ``grad_u_s``, ``grad_v_f``, ``grad_p``,
        ``J``, partial stresses ``T_f``, ``T_s`` (2, 2, n) on a subdomain; ``iota`` and the
        current normal ``m`` on an interface."""
        return self._call(field, X, Y, t, where, VOLUME_FIELDS + INTERFACE_FIELDS)


def _from_source(spec, src: str, label: str) -> Case:
    # `src` is generate_module's output: names checked, everything else printed from
    # sympy expressions, and audited (mms.codegen.audit_module); never text from the case
    namespace: dict = {}
    exec(compile(src, f"<mms generated {label}>", "exec"), namespace)
    return Case(spec, namespace["FUNCTIONS"], namespace.get("GROUPS"))


def loads(text: str, source: str = "<string>") -> Case:
    """A case from the text of a TOML case file, derived and generated in memory
    (a few seconds). Errors are :class:`mms.CaseError` naming ``source`` and the field."""
    spec = parse_case(text, source=source)
    src, _ = _derive_and_print(spec, text, source)
    return _from_source(spec, src, spec.name)


def load(case="cjg-two-squares") -> Case:
    """Load a case by built-in name or TOML path.

    Uses the committed generated module when it is up to date; otherwise derives and
    generates the module in memory (and warns, for built-in cases, that it is stale).
    """
    path = case_path(case)
    spec, text = read_case(path)
    gen = generated_path(spec.name)
    if gen.is_file() and path.parent == GENERATED_DIR.parent / "cases":
        mod = importlib.import_module(f"mms.generated.{module_name(spec.name)}")
        if mod.HASH == case_hash(text):
            return Case(spec, mod.FUNCTIONS, getattr(mod, "GROUPS", None))
        warnings.warn(f"generated module for {spec.name!r} is stale; regenerating in memory "
                      f"(run `mms generate {spec.name}`)", stacklevel=2)
    src, _ = _derive_and_print(spec, text, str(path))
    return _from_source(spec, src, spec.name)
