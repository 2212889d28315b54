"""The force-model registry: model name → builder.

A *builder* is a function ``build(ctx: ModelContext) -> AbstractForceModel``.  The :class:`ModelContext`
carries everything a builder may use — the deck's static coefficients, flutter derivatives, width B,
air density ρ, mean incidence α0, aerodynamic centre, the structure, the mean speed U and (lazily) a
rational approximation of the flutter derivatives — so a builder never sees a case file, and the case
loader, :func:`jaxaero.simulate.simulate` callers, ensembles, the CLI ``--model`` flag and flutter all
obtain models through :func:`build_model`.  Adding a force model is one file (the model) plus one line::

    register("XYZ", lambda ctx: XYZModel(ctx.static_coefficients, ctx.B, ctx.rho), summary="…")

The built-in names are those of K17 (Kavrakov & Morgenthal 2017, Table 1):

======  =====================================================================  ==========================
name    model                                                                  needs
======  =====================================================================  ==========================
ST      steady (K17 eq. 2)                                                     static coefficients
LST     linear steady (K17 eq. 3)                                              static coefficients
QS      quasi-steady, nonlinear (K17 eqs. 4–6)                                 static coefficients
LQS     linear quasi-steady (K17 eq. 6 linearised)                             static coefficients
LU      linear unsteady: Roger RFA lag states (K17 eqs. 7–8, M25 eqs. 5–8)     FDs, a rational fit
CQS     corrected quasi-steady at K = B·mean(ω_i)/U (K17 §2.3)                 FDs, structure, U
MQS     modified quasi-steady, least squares over the FDs' K range (K17 §2.3)  FDs, U
======  =====================================================================  ==========================

``MBM`` and ``CMBM`` (mode-by-mode FDs frozen at the still-air / complex in-wind modes, K17 §2.4) need
the flutter eigen-analysis, which sits above ``forces`` in the core; they are registered by the layer
that may use flutter (:mod:`jaxaero.io.models`), with the same :func:`register`.

Names are case-insensitive (stored upper-case).  ``per_speed`` models are built for one mean speed
(``ctx.U`` is required, and a run over several speeds builds one model per speed).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ..aero.derivatives import AbstractFlutterDerivatives, TabulatedFlutterDerivatives
from ..aero.static import AbstractStaticCoefficients
from ..conventions import reduced_frequency
from .base import AbstractForceModel, sum_of_forces
from .corrected import corrected_quasi_steady, mqs_least_squares
from .quasi_steady import MODELS as QUASI_STEADY_MODELS
from .quasi_steady import LinearSteady
from .unsteady import LinearUnsteady

__all__ = [
    "ModelContext",
    "ModelSpec",
    "register",
    "unregister",
    "get",
    "names",
    "build_model",
    "self_excited_plus_lst",
    "NEEDS",
    "FLAT_PLATE_K",
]

#: What a model may declare it needs from the context (checked by :func:`build_model` before building).
NEEDS = ("flutter_derivatives", "structure", "section", "U", "rational")
#: K range (60 log-spaced points) standing in for a table's K knots when the FDs are analytic (flat plate).
FLAT_PLATE_K = (0.05, 5.0)


@dataclasses.dataclass(frozen=True, kw_only=True)
class ModelContext:
    """What a force-model builder gets.  SI units, angles in rad, signs of :mod:`jaxaero.conventions`.

    Fields:
        static_coefficients: C_D, C_L, C_M(α) (forces over ½ρU²B, moment over ½ρU²B²).
        B: deck width / chord (m).  rho: air density (kg/m³).  alpha0: mean incidence (rad).
        aero_centre: (m_D, m_L, m_M) in chords downstream of the rotation axis (quasi-steady family).
        flutter_derivatives: scanlan-up FDs (an :class:`AbstractFlutterDerivatives`) or None.
        structure: the structure (an :class:`jaxaero.structure.AbstractStructure`) or None.
        U: the mean wind speed (m/s) a per-speed model is built for, or None.
        rational: a zero-argument callable returning the Roger RFA
            (:class:`jaxaero.aero.rational.RationalFunctionApproximation`) fitted to the FDs — supplied
            by the caller (a case fits it lazily with :mod:`identification.rational`), so no builder
            depends on the fitting layer; None when unavailable.
        where: prefix of error messages (e.g. the case file name).
    """

    static_coefficients: AbstractStaticCoefficients
    B: float
    rho: float = 1.225
    alpha0: float = 0.0
    aero_centre: tuple[float, float, float] = (0.0, 0.0, 0.0)
    flutter_derivatives: AbstractFlutterDerivatives | None = None
    structure: Any = None
    U: float | None = None
    rational: Callable[[], Any] | None = None
    where: str = "model"

    def __post_init__(self):
        if len(tuple(self.aero_centre)) != 3:
            raise ValueError(f"{self.where}: aero_centre = {self.aero_centre!r}: expected 3 values (m_D, m_L, m_M)")

    def fd_K(self) -> np.ndarray:
        """Reduced frequencies K = Bω/U spanned by the flutter derivatives: a table's K knots, else
        (analytic FDs) 60 log-spaced points in :data:`FLAT_PLATE_K`.  Used for RFA and MQS fits."""
        fd = self.flutter_derivatives
        fd = getattr(fd, "base", fd)  # a table moved to another reference axis keeps its knots
        if isinstance(fd, TabulatedFlutterDerivatives):
            return np.asarray(fd.K, dtype=float)
        return np.geomspace(*FLAT_PLATE_K, 60)

    def mean_frequency_K(self) -> float:
        """K at the mean of the structure's still-air natural frequencies (K17's (f_h + f_α)/2 for a
        section): K = B·2π·mean(f_i)/U."""
        f = np.asarray(self.structure.natural_frequencies_hz())
        return float(reduced_frequency(2 * np.pi * float(np.mean(f)), self.U, self.B))


@dataclasses.dataclass(frozen=True)
class ModelSpec:
    """A registered model: ``name``, ``build(ctx) -> model``, a one-line ``summary``, ``needs`` (a
    subset of :data:`NEEDS`), ``per_speed`` (built for one mean speed), ``options`` (the case-file
    ``[model]`` keys it reads, e.g. ``aero_centre``, ``n_lags``) and ``build_on_load`` (cheap enough
    for a case loader to build it once to validate the file; False when building fits something)."""

    name: str
    build: Callable[[ModelContext], AbstractForceModel]
    summary: str = ""
    needs: frozenset = frozenset()
    per_speed: bool = False
    options: tuple[str, ...] = ()
    build_on_load: bool = True


_REGISTRY: dict[str, ModelSpec] = {}


def register(name, build, *, summary: str = "", needs=(), per_speed: bool = False, options=(),
             build_on_load: bool = True, replace: bool = False) -> ModelSpec:
    """Register ``build`` — a callable ``build(ctx: ModelContext) -> AbstractForceModel`` — under
    ``name`` (a string, case-insensitive).  ``per_speed`` implies ``needs`` "U".  Registering an existing
    name is an error unless ``replace=True``.  Returns the :class:`ModelSpec`.  (``name`` and ``build``
    are validated here, with ValueErrors naming them, rather than by type hints.)"""
    if not isinstance(name, str) or not name.strip() or not name.strip().replace("-", "").replace("_", "").isalnum():
        raise ValueError(f"register: name = {name!r}: expected a non-empty alphanumeric string")
    if not callable(build):
        raise ValueError(f"register({name!r}): build = {build!r}: expected a callable build(ctx) -> model")
    key = name.strip().upper()
    needs = frozenset(needs) | ({"U"} if per_speed else set())
    unknown = sorted(needs - set(NEEDS))
    if unknown:
        raise ValueError(f"register({name!r}): needs = {sorted(needs)!r}: unknown {unknown}; valid: {', '.join(NEEDS)}")
    if key in _REGISTRY and not replace:
        raise ValueError(f"register: model {key!r} is already registered (pass replace=True to replace it)")
    spec = ModelSpec(key, build, summary, needs, bool(per_speed), tuple(options), bool(build_on_load))
    _REGISTRY[key] = spec
    return spec


def unregister(name: str) -> None:
    """Remove ``name`` from the registry (ValueError if it is not registered)."""
    get(name)
    del _REGISTRY[name.upper()]


def names() -> tuple[str, ...]:
    """The registered names, in registration order."""
    return tuple(_REGISTRY)


def get(name: str) -> ModelSpec:
    """The :class:`ModelSpec` of ``name`` (case-insensitive); ValueError listing the valid names."""
    key = name.upper() if isinstance(name, str) else name
    if key not in _REGISTRY:
        import difflib

        close = difflib.get_close_matches(str(key), list(_REGISTRY), n=1, cutoff=0.6)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ValueError(f"model {name!r}: unknown{hint}; valid: {', '.join(_REGISTRY)}")
    return _REGISTRY[key]


def build_model(name: str, ctx: ModelContext) -> AbstractForceModel:
    """Build the registered model ``name`` from ``ctx`` after checking what the model needs (each
    missing piece is a ValueError starting with ``ctx.where`` and naming the model)."""
    spec = get(name)
    _check_needs(spec, ctx)
    return spec.build(ctx)


def _check_needs(spec: ModelSpec, ctx: ModelContext) -> None:
    name, where = spec.name, ctx.where
    if "flutter_derivatives" in spec.needs and ctx.flutter_derivatives is None:
        raise ValueError(f"{where}: model {name!r} needs flutter derivatives; add an [aero.flutter_derivatives] "
                         "section")
    if "U" in spec.needs and (ctx.U is None or not float(ctx.U) > 0 or not math.isfinite(float(ctx.U))):
        raise ValueError(f"{where}: model {name!r} is built for one mean speed: give U > 0 (got {ctx.U!r})")
    if ({"structure", "section"} & spec.needs) and ctx.structure is None:
        raise ValueError(f"{where}: model {name!r} needs the structure (its natural frequencies / modes)")
    if "section" in spec.needs and ctx.structure.n_nodes != 1:
        raise ValueError(f"{where}: model {name!r} needs a one-node (section) structure, got "
                         f"{ctx.structure.n_nodes} nodes")
    if "rational" in spec.needs and ctx.rational is None:
        raise ValueError(f"{where}: model {name!r} needs a rational approximation of the flutter derivatives "
                         "(ModelContext.rational)")


# ---------------------------------------------------------------------------------------------
# Built-in builders (one line each in the table below)
# ---------------------------------------------------------------------------------------------


def _quasi_steady(key):
    def build(ctx: ModelContext):
        return QUASI_STEADY_MODELS[key](ctx.static_coefficients, ctx.B, rho=ctx.rho, alpha0=ctx.alpha0,
                                        aero_centre=ctx.aero_centre)

    return build


def _linear_steady_buffeting(ctx: ModelContext) -> LinearSteady:
    """LST: static and buffeting forces of the self-excited-only K17 models (as in K17)."""
    return LinearSteady(ctx.static_coefficients, ctx.B, rho=ctx.rho, alpha0=ctx.alpha0)


def _lu(ctx: ModelContext):
    return LinearUnsteady(ctx.rational(), ctx.B, ctx.rho, coefficients=ctx.static_coefficients, alpha0=ctx.alpha0)


def _cqs(ctx: ModelContext):
    K = ctx.mean_frequency_K()
    fd = np.asarray(ctx.flutter_derivatives(K))
    return corrected_quasi_steady(ctx.static_coefficients, fd, K, ctx.B, ctx.rho, ctx.alpha0, linear=False)


def _mqs_self_excited(ctx: ModelContext):
    K = ctx.fd_K()
    return mqs_least_squares(K, np.asarray(ctx.flutter_derivatives(K)), ctx.B, ctx.rho)


def self_excited_plus_lst(self_excited: Callable[[ModelContext], AbstractForceModel]):
    """Builder of ``sum_of_forces(self_excited(ctx), LST)``: a self-excited-only model completed with the
    linear steady static and buffeting forces (K17's MQS, MBM, CMBM); a
    :class:`~jaxaero.forces.base.LinearSumOfForces` when the self-excited model is linear."""

    def build(ctx: ModelContext):
        return sum_of_forces(self_excited(ctx), _linear_steady_buffeting(ctx))

    return build


_QS_SUMMARY = {"ST": "steady (K17 eq. 2)", "LST": "linear steady (K17 eq. 3)",
               "QS": "quasi-steady (K17 eqs. 4-6)", "LQS": "linear quasi-steady (K17 eq. 6)"}
for _key in ("ST", "LST", "QS", "LQS"):
    register(_key, _quasi_steady(_key), summary=_QS_SUMMARY[_key], options=("aero_centre",))
register("LU", _lu, summary="linear unsteady, Roger RFA lag states (K17 eqs. 7-8)",
         needs=("flutter_derivatives", "rational"), options=("n_lags",), build_on_load=False)
register("CQS", _cqs, summary="corrected quasi-steady at the mean natural frequency (K17 2.3)",
         needs=("flutter_derivatives", "structure"), per_speed=True, build_on_load=False)
register("MQS", self_excited_plus_lst(_mqs_self_excited),
         summary="modified quasi-steady, least squares over the FDs' K range (K17 2.3) + LST",
         needs=("flutter_derivatives",), per_speed=True, build_on_load=False)
del _key
