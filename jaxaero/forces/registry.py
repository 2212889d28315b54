"""The force-model catalogue: every model the package has, by name, with a typed option schema.

A catalogue entry (:class:`ModelSpec`) holds a *builder* ``build(ctx: ModelContext) -> AbstractForceModel``,
a one-line summary, the data it needs from a case (:data:`NEEDS`) and its options (:class:`Option`: name,
unit, shape, default, bounds, choices and a one-line meaning).  Option names are the model's own field
names (DIANA: ``beta``, ``psi_threshold``, ``element_damping``, ``sharpness``, ``mode``, …), so case files,
``--set model.OPTION=VALUE``, fits and :func:`model_options` address them alike.  The case loader, the CLI
``--model`` flag, ensembles and flutter all obtain models through :func:`build_model`, and
:func:`validate_options` checks a case file's ``[model]`` table against the schema (unknown option → "did
you mean", wrong shape/kind/bound → an error naming the model, the option and the value).

Adding a force model is one file (the model) plus one line::

    register("XYZ", lambda ctx: XYZ(ctx.static_coefficients, ctx.B, stiffness=ctx.options["stiffness"]),
             summary="…", options=(Option("stiffness", "N·m/m", default=0.0, doc="…"),))

Every built-in model is registered at the bottom of this module (never as a side effect of importing
another module).  Models whose builders need layers above ``forces`` (MBM/CMBM need the flutter
eigen-analysis, LU fits an RFA in ``identification``) receive those pieces through the context
(``ctx.modewise``, ``ctx.rational``), supplied by the caller (a case supplies them), so the layering holds.

Names are case-insensitive (stored upper-case); the built-in ones:

===========  =========================================================================  =====================
name         model (seed, equation)                                                     needs
===========  =========================================================================  =====================
ST           steady (K17 eq. 2)                                                         static coefficients
LST          linear steady (K17 eq. 3)                                                  static coefficients
QS           quasi-steady, nonlinear (K17 eqs. 4–6)                                     static coefficients
LQS          linear quasi-steady (K17 eq. 6 linearised)                                 static coefficients
LU           linear unsteady: Roger RFA lag states (K17 eqs. 7–8), fitted or explicit   FDs or an RFA
CQS          corrected quasi-steady at K = B·mean(ω_i)/U (K17 §2.3)                     FDs, structure, U
MQS          modified quasi-steady, least squares over the FDs' K range (K17 §2.3)      FDs, U
MBM, CMBM    mode-by-mode FDs at the still-air / complex in-wind modes (K17 §2.4)       FDs, section, U
DIANA        polynomial in ψ, ψ̇* + threshold rheological element (D10 eqs. 4–5)        static coefficients
RHEO         α-dependent rheological HF self-excited model (D13 Fig. 10, eq. 16)        static coefficients
BS, HNL      band superposition / hybrid nonlinear (D13 Fig. 8, K17 eq. 19)             a wind record
SKEW-3D, …   skew-wind quasi-steady 3D / 2D / 2D+1D / cosine rule (C22 eqs. 12–14)     skew coefficients
SUM          a self-excited model plus a buffeting model (e.g. MQS + LST)               its members' needs
===========  =========================================================================  =====================

``per_speed`` models are built for one mean speed (``ctx.U`` is required, and a run over several speeds
builds one model per speed).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from ..aero.derivatives import AbstractFlutterDerivatives, TabulatedFlutterDerivatives
from ..aero.static import AbstractStaticCoefficients
from ..conventions import reduced_frequency
from .base import AbstractForceModel

__all__ = [
    "ModelContext",
    "ModelSpec",
    "Option",
    "REQUIRED",
    "register",
    "unregister",
    "get",
    "names",
    "build_model",
    "validate_options",
    "validate_uncertainty",
    "model_options",
    "describe",
    "self_excited_plus_lst",
    "NEEDS",
    "FLAT_PLATE_K",
]

#: What a model may declare it needs from the context (checked by :func:`build_model` before building).
NEEDS = ("flutter_derivatives", "structure", "section", "U", "rational", "modewise", "skew_coefficients",
         "wind_record")
#: K range (60 log-spaced points) standing in for a table's K knots when the FDs are analytic (flat plate).
FLAT_PLATE_K = (0.05, 5.0)
#: Where each need comes from in a case file (for the error messages of :func:`build_model`).
NEED_SOURCES = {
    "flutter_derivatives": "an [aero.flutter_derivatives] section",
    "structure": "a [structure] section",
    "section": "a one-node (section) [structure]",
    "U": "a mean speed ([wind] U or --U)",
    "rational": "[aero.flutter_derivatives] (the Roger RFA is fitted to them) or an explicit [model.rfa]",
    "modewise": "the flutter layer's mode-wise builders (supplied by a case)",
    "skew_coefficients": "an [aero.skew] section (coefficient surfaces C(β, θ))",
    "wind_record": "a [wind] time series (kind = \"timeseries\" or \"turbulent\")",
}


class _Required:
    def __repr__(self):
        return "REQUIRED"


#: Default of an option that must be given.
REQUIRED = _Required()
OPTION_KINDS = ("float", "int", "bool", "str", "model", "table")


@dataclasses.dataclass(frozen=True)
class Option:
    """One option of a catalogue model.

    Fields:
        name: the option's name — the model's own field name (``beta``, ``psi_threshold``, …).
        unit: SI unit of the values ("-" for dimensionless; angles in rad).
        shape: shape of a float/int option (``()`` scalar, ``(3,)``, ``(3, 7)``; None: any shape).
        default: the value when the option is not given (:data:`REQUIRED`: it must be; None: the builder's
            own default, e.g. derived from the deck).
        bounds: ``(low, high)`` inclusive bounds of every entry (None for either side: unbounded).
        doc: one-line meaning.
        kind: "float" | "int" | "bool" | "str" | "model" (a sub-table naming another catalogue model) |
            "table" (a sub-table read by the builder itself).
        choices: valid values of a "str" option.
        allow_inf: a float option may be ±inf (e.g. an element threshold that never switches on).
    """

    name: str
    unit: str = "-"
    shape: tuple | None = ()
    default: Any = None
    bounds: tuple | None = None
    doc: str = ""
    kind: str = "float"
    choices: tuple = ()
    allow_inf: bool = False

    def __post_init__(self):
        if self.kind not in OPTION_KINDS:
            raise ValueError(f"Option {self.name!r}: kind = {self.kind!r}: expected one of {OPTION_KINDS}")

    def describe(self) -> str:
        """``name [unit] shape, default …, in [lo, hi]: doc`` (one line)."""
        bits = [self.kind if self.kind in ("bool", "str", "model", "table") else
                ("scalar" if self.shape == () else f"shape {self.shape}" if self.shape else "array")]
        if self.choices:
            bits.append("one of " + "/".join(self.choices))
        if self.bounds is not None:
            lo, hi = self.bounds
            bits.append(f"in [{'-inf' if lo is None else f'{lo:.6g}'}, {'inf' if hi is None else f'{hi:.6g}'}]")
        d = "required" if self.default is REQUIRED else ("from the case" if self.default is None else
                                                         f"default {_show(self.default)}")
        bits.append(d)
        return f"{self.name} [{self.unit}] ({', '.join(bits)}): {self.doc}"

    def validate(self, value, model: str, where: str):
        """The checked value (numbers as float64 arrays / ints / bools / strings); a ``ValueError`` naming
        ``where``, the model, the option and the value otherwise."""
        def fail(problem):
            raise ValueError(f"{where}: [model] {model}: {self.name} = {value!r}: {problem}")

        if self.kind == "bool":
            if not isinstance(value, bool):
                fail("expected true or false")
            return value
        if self.kind == "str":
            if not isinstance(value, str):
                fail("expected a string")
            if self.choices and value not in self.choices:
                fail(f"expected one of {', '.join(map(repr, self.choices))}" + _did_you_mean(value, self.choices))
            return value
        if self.kind in ("model", "table"):
            if not isinstance(value, Mapping):
                fail("expected a table (a [model.%s] section)" % self.name)
            return dict(value)
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            fail("expected " + ("a number" if self.shape == () else f"numbers of shape {self.shape}"))
        if isinstance(value, bool) or (arr.dtype == object):
            fail("expected a number")
        if self.shape is not None and arr.shape != tuple(self.shape):
            fail(f"expected shape {tuple(self.shape)} ({_shape_words(self.shape)}), got shape {arr.shape}")
        bad = ~np.isfinite(arr) if not self.allow_inf else np.isnan(arr)
        if bad.any():
            fail("must be finite" + ("" if self.allow_inf else " (no inf or nan)"))
        if self.kind == "int":
            if not np.all(arr == np.round(arr)):
                fail("expected an integer")
            if self.bounds is not None:
                self._check_bounds(arr, fail)
            return int(arr) if arr.ndim == 0 else arr.astype(int)
        if self.bounds is not None:
            self._check_bounds(arr, fail)
        return arr

    def _check_bounds(self, arr, fail):
        lo, hi = self.bounds
        if lo is not None and np.any(arr < lo):
            fail(f"must be >= {lo} {self.unit}".rstrip())
        if hi is not None and np.any(arr > hi):
            fail(f"must be <= {hi} {self.unit}".rstrip())


def _shape_words(shape):
    if shape == ():
        return "a number"
    if len(shape) == 1:
        return f"a list of {shape[0]}"
    return " × ".join(map(str, shape)) + " nested lists"


def _show(v):
    if isinstance(v, np.ndarray):
        return repr(v.tolist())
    return repr(v)


def _did_you_mean(key, candidates) -> str:
    close = difflib.get_close_matches(str(key), [str(c) for c in candidates], n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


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
        modewise: ``modewise(kind, ctx)`` with kind "MBM" or "CMBM" → the mode-wise self-excited model of
            the flutter layer (:func:`jaxaero.flutter.mode_by_mode` / :func:`~jaxaero.flutter.complex_mode_by_mode`),
            supplied by the caller; None when unavailable.
        skew_coefficients: skew-wind coefficient surfaces C(β, θ)
            (:class:`jaxaero.aero.skew.AbstractSkewCoefficients`) or None.
        wind: a zero-argument callable returning the case's wind at ``U`` (a
            :class:`jaxaero.wind.TimeSeriesWind` for the band-split models), or None.
        options: the model's validated options (:func:`validate_options`; defaults filled in).
        where: prefix of error messages (e.g. the case file name).
    """

    static_coefficients: AbstractStaticCoefficients | None
    B: float
    rho: float = 1.225
    alpha0: float = 0.0
    aero_centre: tuple[float, float, float] = (0.0, 0.0, 0.0)
    flutter_derivatives: AbstractFlutterDerivatives | None = None
    structure: Any = None
    U: float | None = None
    rational: Callable[[], Any] | None = None
    modewise: Callable[[str, Any], Any] | None = None
    skew_coefficients: Any = None
    wind: Callable[[], Any] | None = None
    options: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    where: str = "model"

    def __post_init__(self):
        if len(tuple(self.aero_centre)) != 3:
            raise ValueError(f"{self.where}: aero_centre = {self.aero_centre!r}: expected 3 values (m_D, m_L, m_M)")

    def option(self, name, default=None):
        """The option ``name`` (its validated value), or ``default`` when it is absent or None."""
        v = self.options.get(name)
        return default if v is None else v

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

    def member(self, table: Mapping) -> "ModelContext":
        """The context of a member model of a composite (``table``: its validated ``[model.X]`` table
        with ``name``)."""
        return dataclasses.replace(self, options=table)


@dataclasses.dataclass(frozen=True)
class ModelSpec:
    """A catalogue model: ``name``, ``build(ctx) -> model``, a one-line ``summary``, ``needs`` (a subset
    of :data:`NEEDS`), ``per_speed`` (built for one mean speed), ``options`` (:class:`Option` s, the
    ``[model]`` keys it reads), ``build_on_load`` (cheap enough for a case loader to build it once to
    validate the file; False when building fits something) and ``reference`` (seed and equation)."""

    name: str
    build: Callable[[ModelContext], AbstractForceModel]
    summary: str = ""
    needs: frozenset = frozenset()
    per_speed: bool = False
    options: tuple = ()
    build_on_load: bool = True
    reference: str = ""

    def option(self, name: str) -> Option:
        for o in self.options:
            if o.name == name:
                return o
        raise KeyError(name)

    @property
    def option_names(self) -> tuple[str, ...]:
        return tuple(o.name for o in self.options)


_REGISTRY: dict[str, ModelSpec] = {}

#: Options shared by several models, by name (a plain string in ``register(options=…)`` means one of these).
AERO_CENTRE = Option("aero_centre", "chords", (3,), (0.0, 0.0, 0.0), (-2.0, 2.0),
                     "aerodynamic centres (m_D, m_L, m_M) downstream of the rotation axis, in chords B")
N_LAGS = Option("n_lags", "-", (), 3, (1, 12), "lag poles of the Roger RFA fitted to the FDs on load", kind="int")
STANDARD_OPTIONS = {o.name: o for o in (AERO_CENTRE, N_LAGS)}


def register(name, build, *, summary: str = "", needs=(), per_speed: bool = False, options=(),
             build_on_load: bool = True, replace: bool = False, reference: str = "") -> ModelSpec:
    """Register ``build`` — a callable ``build(ctx: ModelContext) -> AbstractForceModel`` — under
    ``name`` (a string, case-insensitive) with its ``options`` (:class:`Option` s, or names of
    :data:`STANDARD_OPTIONS`).  ``per_speed`` implies ``needs`` "U".  Registering an existing name is an
    error unless ``replace=True``.  Returns the :class:`ModelSpec`."""
    if not isinstance(name, str) or not name.strip() or not name.strip().replace("-", "").replace("_", "").isalnum():
        raise ValueError(f"register: name = {name!r}: expected a non-empty alphanumeric string")
    if not callable(build):
        raise ValueError(f"register({name!r}): build = {build!r}: expected a callable build(ctx) -> model")
    key = name.strip().upper()
    needs = frozenset(needs) | ({"U"} if per_speed else set())
    unknown = sorted(needs - set(NEEDS))
    if unknown:
        raise ValueError(f"register({name!r}): needs = {sorted(needs)!r}: unknown {unknown}; valid: {', '.join(NEEDS)}")
    opts = []
    for o in options:
        if isinstance(o, str):
            if o not in STANDARD_OPTIONS:
                raise ValueError(f"register({name!r}): option {o!r}: not a standard option "
                                 f"({', '.join(STANDARD_OPTIONS)}); pass an Option")
            o = STANDARD_OPTIONS[o]
        if not isinstance(o, Option):
            raise ValueError(f"register({name!r}): options: {o!r} is not an Option")
        if o.name == "name":
            raise ValueError(f"register({name!r}): an option cannot be called 'name' (the [model] key of the model)")
        opts.append(o)
    if len({o.name for o in opts}) != len(opts):
        raise ValueError(f"register({name!r}): options: duplicate names in {[o.name for o in opts]}")
    if key in _REGISTRY and not replace:
        raise ValueError(f"register: model {key!r} is already registered (pass replace=True to replace it)")
    spec = ModelSpec(key, build, summary, needs, bool(per_speed), tuple(opts), bool(build_on_load), reference)
    _REGISTRY[key] = spec
    return spec


def unregister(name: str) -> None:
    """Remove ``name`` from the catalogue (ValueError if it is not registered)."""
    get(name)
    del _REGISTRY[name.upper()]


def names() -> tuple[str, ...]:
    """The registered names, in registration order."""
    return tuple(_REGISTRY)


def get(name: str) -> ModelSpec:
    """The :class:`ModelSpec` of ``name`` (case-insensitive); ValueError listing the valid names."""
    key = name.upper() if isinstance(name, str) else name
    if key not in _REGISTRY:
        raise ValueError(f"model {name!r}: unknown; valid: {', '.join(_REGISTRY)}" + _did_you_mean(key, _REGISTRY))
    return _REGISTRY[key]


def validate_options(name: str, table: Mapping | None, where: str = "model", *, complete: bool = True) -> dict:
    """The ``[model]`` table of model ``name`` checked against its schema: every key an option of the model
    (unknown keys → a ``ValueError`` with "did you mean"), every value of the option's kind, shape and
    bounds; member models of composites (``kind="model"`` options) validated recursively.  Returns the
    validated options with the defaults filled in (``complete=False``: only the given ones)."""
    spec = get(name)
    table = {} if table is None else dict(table)
    table.pop("name", None)
    valid = spec.option_names
    out = {}
    # [model.uncertainty] (issue #27, written by `jaxaero fit`): the fitted parameters' Gaussian, valid for
    # every model and kept as given (checked by validate_uncertainty); builders never read it.
    if "uncertainty" in table and "uncertainty" not in valid:
        out["uncertainty"] = validate_uncertainty(table.pop("uncertainty"), spec.name, where)
    for key in table:
        if key not in valid:
            listing = ", ".join(valid) if valid else "none"
            raise ValueError(f"{where}: [model] {spec.name}: {key} = {table[key]!r}: unknown option of the "
                             f"{spec.name} model (its options: {listing})" + _did_you_mean(key, valid))
    for o in spec.options:
        if table.get(o.name) is not None:  # None: not given (a default of a table validated before)
            v = o.validate(table[o.name], spec.name, where)
            if o.kind == "model":
                member = v.get("name")
                if not isinstance(member, str):
                    raise ValueError(f"{where}: [model.{o.name}] name = {member!r}: expected the name of a "
                                     f"catalogue model ({', '.join(_REGISTRY)})")
                v = {"name": get(member).name, **validate_options(member, v, f"{where}: [model.{o.name}]",
                                                                  complete=complete)}
            out[o.name] = v
        elif o.default is REQUIRED:
            raise ValueError(f"{where}: [model] {spec.name}: {o.name}: required option missing ({o.describe()})")
        elif complete:
            out[o.name] = o.default
    return out


def validate_uncertainty(table, model: str, where: str = "model") -> dict:
    """A ``[model.uncertainty]`` table checked: ``names`` (m option entries, e.g. ``"beta[2,6]"``),
    ``mean`` (m,) and ``covariance`` (m, m) symmetric with a non-negative diagonal (``inf`` allowed on
    the diagonal of a parameter the fit could not identify); other keys (``rank``, ``s2``, …) kept."""
    def fail(problem):
        raise ValueError(f"{where}: [model.uncertainty] of {model}: {problem}")

    if not isinstance(table, Mapping):
        fail("expected a table with names, mean and covariance")
    t = dict(table)
    for key in ("names", "mean", "covariance"):
        if key not in t:
            fail(f"{key}: required key missing")
    names_ = t["names"]
    if not isinstance(names_, list) or not all(isinstance(n, str) for n in names_) or not names_:
        fail(f"names = {names_!r}: expected a non-empty list of strings")
    m = len(names_)
    try:
        mean = np.asarray(t["mean"], dtype=float)
        cov = np.asarray(t["covariance"], dtype=float)
    except (TypeError, ValueError):
        fail("mean and covariance must be numbers")
    if mean.shape != (m,) or cov.shape != (m, m):
        fail(f"expected mean ({m},) and covariance ({m}, {m}) for {m} names, got {mean.shape} and {cov.shape}")
    if not np.all(np.isfinite(mean)) or np.any(np.isnan(cov)) or np.any(np.diag(cov) < 0):
        fail("mean must be finite and the covariance's diagonal >= 0")
    t["mean"], t["covariance"] = mean, cov
    return t


def model_options(name: str, model) -> dict:
    """The option values of a built ``model`` of catalogue model ``name``: for each option that is a field
    of the model (option names are field names), the model's value — so a fitted model can be written back
    into a case file (:func:`jaxaero.io.save_case`)."""
    spec = get(name)
    out = {}
    for o in spec.options:
        if o.kind in ("float", "int", "bool", "str") and hasattr(model, o.name):
            v = getattr(model, o.name)
            if o.kind == "float":
                v = np.asarray(v, dtype=float)
            out[o.name] = v
    return out


def describe(name: str) -> str:
    """A multi-line description of a catalogue model: summary, reference, needs and options with units."""
    spec = get(name)
    lines = [f"{spec.name}: {spec.summary}"]
    if spec.reference:
        lines.append(f"  reference: {spec.reference}")
    needs = sorted(spec.needs) or ["static coefficients"]
    lines.append("  needs: " + ", ".join(NEED_SOURCES.get(n, n) for n in needs)
                 + ("; built per mean speed" if spec.per_speed else ""))
    if spec.options:
        lines.append("  options:")
        lines += [f"    {o.describe()}" for o in spec.options]
    else:
        lines.append("  options: none")
    return "\n".join(lines)


def build_model(name: str, ctx: ModelContext) -> AbstractForceModel:
    """Build the catalogue model ``name`` from ``ctx`` after checking its options (:func:`validate_options`
    on ``ctx.options``; defaults filled in) and what the model needs (each missing piece is a ValueError
    starting with ``ctx.where`` and naming the model)."""
    spec = get(name)
    opts = validate_options(name, ctx.options, ctx.where)
    if "aero_centre" in opts and np.shape(opts["aero_centre"]) == (3,):
        if ctx.options.get("aero_centre") is None:  # not given: the context's (a case's [model] aero_centre)
            opts["aero_centre"] = np.asarray(ctx.aero_centre, dtype=float)
        ctx = dataclasses.replace(ctx, aero_centre=tuple(float(x) for x in opts["aero_centre"]))
    ctx = dataclasses.replace(ctx, options=opts)
    _check_needs(spec, ctx)
    return spec.build(ctx)


def _check_needs(spec: ModelSpec, ctx: ModelContext) -> None:
    name, where = spec.name, ctx.where
    if spec.name != "SUM" and ctx.static_coefficients is None and "skew_coefficients" not in spec.needs:
        raise ValueError(f"{where}: the {name} force model needs static coefficients: add an [aero.static] section")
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
    for need, have in (("rational", ctx.rational), ("modewise", ctx.modewise),
                       ("skew_coefficients", ctx.skew_coefficients), ("wind_record", ctx.wind)):
        if need in spec.needs and have is None:
            if need == "rational" and ctx.options.get("rfa") is not None:
                continue
            raise ValueError(f"{where}: model {name!r} needs {NEED_SOURCES[need]}")


# ---------------------------------------------------------------------------------------------
# Built-in builders
# ---------------------------------------------------------------------------------------------


def _quasi_steady(key):
    def build(ctx: ModelContext):
        from .quasi_steady import MODELS

        return MODELS[key](ctx.static_coefficients, ctx.B, rho=ctx.rho, alpha0=ctx.alpha0,
                           aero_centre=ctx.aero_centre)

    return build


def _linear_steady_buffeting(ctx: ModelContext):
    """LST: static and buffeting forces of the self-excited-only K17 models (as in K17)."""
    from .quasi_steady import LinearSteady

    return LinearSteady(ctx.static_coefficients, ctx.B, rho=ctx.rho, alpha0=ctx.alpha0)


def _rfa_from_table(table, where):
    """A Roger RFA from an explicit ``[model.rfa]`` table: ``d`` (n_lags,) dimensionless poles and ``A``
    (3 + n_lags, 3, 3) matrices (rows D, L, M; columns y/B, z/B, θ)."""
    from ..aero.rational import RationalFunctionApproximation

    unknown = sorted(set(table) - {"d", "A"})
    if unknown:
        raise ValueError(f"{where}: [model.rfa] {unknown[0]} = {table[unknown[0]]!r}: unknown key (valid: d, A)")
    for key in ("d", "A"):
        if key not in table:
            raise ValueError(f"{where}: [model.rfa] {key}: required key missing (d: the lag poles, A: the "
                             "3 + n_lags matrices of 3 × 3)")
    try:
        return RationalFunctionApproximation(np.asarray(table["A"], dtype=float), np.asarray(table["d"], dtype=float))
    except (TypeError, ValueError) as e:
        raise ValueError(f"{where}: [model.rfa]: {e}") from None


def _lu(ctx: ModelContext):
    from .unsteady import LinearUnsteady

    table = ctx.options.get("rfa")
    rfa = _rfa_from_table(table, ctx.where) if table is not None else ctx.rational()
    return LinearUnsteady(rfa, ctx.B, ctx.rho, coefficients=ctx.static_coefficients, alpha0=ctx.alpha0)


def _cqs(ctx: ModelContext):
    from .corrected import corrected_quasi_steady

    K = ctx.mean_frequency_K()
    fd = np.asarray(ctx.flutter_derivatives(K))
    return corrected_quasi_steady(ctx.static_coefficients, fd, K, ctx.B, ctx.rho, ctx.alpha0,
                                  linear=bool(ctx.option("linear", False)))


def _mqs_self_excited(ctx: ModelContext):
    from .corrected import mqs_least_squares

    K = ctx.fd_K()
    return mqs_least_squares(K, np.asarray(ctx.flutter_derivatives(K)), ctx.B, ctx.rho)


def self_excited_plus_lst(self_excited: Callable[[ModelContext], AbstractForceModel]):
    """Builder of ``sum_of_forces(self_excited(ctx), LST)``: a self-excited-only model completed with the
    linear steady static and buffeting forces (K17's MQS, MBM, CMBM); a
    :class:`~jaxaero.forces.base.LinearSumOfForces` when the self-excited model is linear."""
    from .base import sum_of_forces

    def build(ctx: ModelContext):
        return sum_of_forces(self_excited(ctx), _linear_steady_buffeting(ctx))

    return build


def _modewise(kind):
    def build(ctx: ModelContext):
        return ctx.modewise(kind, ctx)

    return build


def _diana(ctx: ModelContext):
    from .hysteresis import DianaHysteresis

    o = ctx.options
    return DianaHysteresis(
        ctx.static_coefficients, ctx.B, beta=o["beta"], psi_threshold=o["psi_threshold"],
        element_damping=o["element_damping"], sharpness=o["sharpness"], rho=ctx.rho,
        alpha0=ctx.alpha0 if o["alpha0"] is None else o["alpha0"], psi_ref=o["psi_ref"], b_star=o["b_star"],
        mode=o["mode"], psi_width=o["psi_width"], rate_width=o["rate_width"])


def _rheological_bank(ctx: ModelContext):
    """The HF self-excited transfer bank of RHEO/BS: an explicit ``[model.transfer]`` table, or the
    quasi-steady-consistent bank built from the static coefficients
    (:func:`jaxaero.forces.band_superposition.quasi_steady_transfer`)."""
    from .band_superposition import RheologicalTransfer, quasi_steady_transfer

    table = ctx.options.get("transfer")
    if table is None:
        return quasi_steady_transfer(ctx.static_coefficients, ctx.options["bank_alpha"],
                                     ctx.options["bank_centre"], ctx.options["bank_lag"])
    keys = ("alpha", "k0", "c0", "m0", "k1", "d1", "m2", "k2", "r2")
    unknown = sorted(set(table) - set(keys))
    if unknown or "alpha" not in table:
        bad = unknown[0] if unknown else "alpha"
        problem = "unknown key" if unknown else "required key missing"
        raise ValueError(f"{ctx.where}: [model.transfer] {bad}: {problem}"
                         + f" (valid: {', '.join(keys)}; arrays (n_alpha, 3, 3[, n]) of physical parameters)")
    kw = {k: np.asarray(v, dtype=float) for k, v in table.items() if k != "alpha"}
    try:
        return RheologicalTransfer.from_physical(np.asarray(table["alpha"], dtype=float), batch_shape=(3, 3), **kw)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{ctx.where}: [model.transfer]: {e}") from None


def _rheo(ctx: ModelContext):
    from .band_superposition import RheologicalSelfExcited

    return RheologicalSelfExcited(_rheological_bank(ctx), float(ctx.B), float(ctx.rho), float(ctx.alpha0))


def _lf_model(ctx: ModelContext):
    from .corrected import CorrectedQuasiSteady

    return CorrectedQuasiSteady(ctx.static_coefficients, ctx.B, ctx.rho, alpha0=ctx.alpha0, aero_centre=ctx.aero_centre)


def _cut(ctx):
    f_cut = ctx.options.get("f_cut")
    if f_cut is not None:
        return dict(f_cut=float(f_cut), vstar=None)
    return dict(f_cut=None, vstar=float(ctx.options["vstar"]))


def _bs(ctx: ModelContext):
    from .band_superposition import RheologicalSelfExcited, quasi_steady_buffeting_transfer
    from .hybrid import BandSuperposition

    hf = RheologicalSelfExcited(_rheological_bank(ctx), float(ctx.B), float(ctx.rho), float(ctx.alpha0))
    hfb = (quasi_steady_buffeting_transfer(ctx.static_coefficients, ctx.options["bank_alpha"])
           if ctx.options["hf_buffeting"] else None)
    return BandSuperposition.from_record(_lf_model(ctx), hf, ctx.wind(), hf_buffeting=hfb,
                                         modulate=bool(ctx.options["modulate"]), **_cut(ctx))


def _hnl(ctx: ModelContext):
    from .hybrid import HybridNonlinear
    from .unsteady import LinearUnsteady

    table = ctx.options.get("rfa")
    rfa = _rfa_from_table(table, ctx.where) if table is not None else ctx.rational()
    hf = LinearUnsteady(rfa, ctx.B, ctx.rho, coefficients=ctx.static_coefficients, alpha0=ctx.alpha0)
    return HybridNonlinear.from_record(_lf_model(ctx), hf, ctx.wind(), **_cut(ctx))


def _skew(formulation):
    def build(ctx: ModelContext):
        from .skew import make_skew_model

        o = ctx.options
        return make_skew_model(formulation, ctx.skew_coefficients, ctx.B, rho=ctx.rho, beta_rad=float(o["beta_rad"]),
                               theta_rad=float(o["theta_rad"]), aero_centre=float(o["aero_centre"]),
                               linear=bool(o["linear"]), motion=bool(o["motion"]))

    return build


def _sum(ctx: ModelContext):
    from .base import sum_of_forces

    members = []
    for key in ("self_excited", "buffeting"):
        table = dict(ctx.options[key])
        members.append(build_model(table.pop("name"), ctx.member(table)))
    return sum_of_forces(*members)


# ---------------------------------------------------------------------------------------------
# The catalogue (one line per model)
# ---------------------------------------------------------------------------------------------

_QS_SUMMARY = {"ST": ("steady", "K17 eq. 2"), "LST": ("linear steady", "K17 eq. 3"),
               "QS": ("quasi-steady, nonlinear in the relative wind", "K17 eqs. 4-6"),
               "LQS": ("linear quasi-steady", "K17 eq. 6")}
for _key, (_summary, _ref) in _QS_SUMMARY.items():
    register(_key, _quasi_steady(_key), summary=_summary, reference=_ref, options=("aero_centre",))
del _key, _summary, _ref

_RFA = Option("rfa", "-", None, None, None, "explicit Roger RFA: d = [poles], A = [(3 + n_lags) 3 × 3 matrices] "
              "(instead of the RFA fitted to the FDs on load)", kind="table")
register("LU", _lu, summary="linear unsteady: Roger RFA lag states", reference="K17 eqs. 7-8, M25 eqs. 5-8",
         needs=("rational",), options=(N_LAGS, _RFA), build_on_load=False)
register("CQS", _cqs, summary="corrected quasi-steady at the mean natural frequency", reference="K17 2.3, eqs. 9-11",
         needs=("flutter_derivatives", "structure"), per_speed=True, build_on_load=False,
         options=(Option("linear", "-", (), False, doc="the linearised CQS (tangent about alpha0)", kind="bool"),))
register("MQS", self_excited_plus_lst(_mqs_self_excited),
         summary="modified quasi-steady, least squares over the FDs' K range, + LST", reference="K17 2.3, eq. 12",
         needs=("flutter_derivatives",), per_speed=True, build_on_load=False)
register("MBM", self_excited_plus_lst(_modewise("MBM")), summary="mode-by-mode FDs at the still-air modes + LST",
         reference="K17 2.4", needs=("flutter_derivatives", "section", "modewise"), per_speed=True, build_on_load=False)
register("CMBM", self_excited_plus_lst(_modewise("CMBM")),
         summary="complex mode-by-mode FDs at the in-wind p-k modes + LST", reference="K17 2.4, eq. 14",
         needs=("flutter_derivatives", "section", "modewise"), per_speed=True, build_on_load=False)

_DEG = math.pi / 180.0
register("DIANA", _diana, summary="nonlinear polynomial in psi, psi-dot* with the threshold rheological element",
         reference="D10 eqs. 4-5, 4.2 (Fig. 13)", options=(
             Option("beta", "-", (3, 7), np.zeros((3, 7)), None,
                    "beta_jk of D10 eq. 5, rows D, L, M; columns 1..7 (powers of dpsi in rad, psi-dot* = psi-dot B/U)"),
             Option("psi_threshold", "rad", (), math.inf, None, "absolute angle of attack beyond which the "
                    "element switches on (inf: never)", allow_inf=True),
             Option("element_damping", "-", (3,), np.zeros(3), None,
                    "c_j of the rheological element (> 0 pumps energy)"),
             Option("sharpness", "-", (), 10.0, (1e-6, None), "s of the smooth gates (smooth mode)"),
             Option("mode", "-", (), "sharp", None, "sharp: discrete latch; smooth: sigmoid gates (differentiable)",
                    kind="str", choices=("sharp", "smooth")),
             Option("alpha0", "rad", (), None, (-30 * _DEG, 30 * _DEG),
                    "mean incidence of the model (default: [deck] alpha0_deg)"),
             Option("psi_ref", "rad", (), None, (-30 * _DEG, 30 * _DEG),
                    "expansion angle of the polynomial (default: alpha0)"),
             Option("b_star", "m", (), None, (0.0, None), "length b* of D10 eq. 4 (default: B/2)"),
             Option("psi_width", "rad", (), _DEG, (1e-9, None), "gate width of psi (smooth mode)"),
             Option("rate_width", "-", (), 0.01, (1e-9, None), "gate width of psi-dot* (smooth mode)"),
         ))

_BANK = (
    Option("transfer", "-", None, None, None, "explicit transfer bank: alpha [rad] (n), k0, c0, m0 (n, 3, 3), "
           "k1, d1, m2, k2, r2 (n, 3, 3, order) physical parameters (default: the quasi-steady bank)", kind="table"),
    Option("bank_alpha", "rad", None, np.radians(np.linspace(-8.0, 8.0, 9)), (-30 * _DEG, 30 * _DEG),
           "angle-of-attack grid of the quasi-steady bank (strictly increasing)"),
    Option("bank_centre", "chords", (), 0.25, (-2.0, 2.0), "aerodynamic centre of the quasi-steady bank's damping"),
    Option("bank_lag", "-", (2,), np.array([0.3, 0.6]), (0.0, None),
           "order-1 lag (gain on C', rate) on the theta column of L and M in the quasi-steady bank"),
)
register("RHEO", _rheo, summary="alpha-dependent rheological HF self-excited model", reference="D13 Fig. 10, eq. 16",
         options=_BANK)
_CUT = (Option("vstar", "-", (), 10.0, (1e-6, None), "LF/HF cut-off as a reduced velocity V* = U/(f B) (D13: 10-15)"),
        Option("f_cut", "Hz", (), None, (1e-9, None), "LF/HF cut-off frequency (instead of vstar)"))
register("BS", _bs, summary="band superposition: corrected QS on the LF band + alpha-modulated rheological HF model",
         reference="D13 Fig. 8, 3", needs=("wind_record",), per_speed=True, build_on_load=False, options=(
             AERO_CENTRE, *_CUT, *_BANK,
             Option("modulate", "-", (), True, doc="HF parameters at the instantaneous LF angle (false: at alpha0)",
                    kind="bool"),
             Option("hf_buffeting", "-", (), True, doc="rheological HF buffeting transfers (quasi-steady bank)",
                    kind="bool")))
register("HNL", _hnl, summary="hybrid nonlinear: corrected QS on the LF band + LU on the HF band",
         reference="K17 2.5, eq. 19", needs=("wind_record", "rational"), per_speed=True, build_on_load=False,
         options=(AERO_CENTRE, *_CUT, N_LAGS, _RFA))

_SKEW = (Option("beta_rad", "rad", (), 0.0, (-math.pi, math.pi), "yaw angle of the mean wind from the girder normal"),
         Option("theta_rad", "rad", (), 0.0, (-0.5 * math.pi, 0.5 * math.pi), "inclination of the mean wind"),
         Option("aero_centre", "chords", (), 0.0, (-2.0, 2.0), "aerodynamic centre of the relative-wind angle"),
         Option("linear", "-", (), False, doc="the model linearised about the mean wind", kind="bool"),
         Option("motion", "-", (), True, doc="include the deck velocities in the relative wind (self-excited forces)",
                kind="bool"))
for _key, _form, _summary in (("SKEW-3D", "3D", "3D quasi-steady skew-wind buffeting on C(beta, theta)"),
                              ("SKEW-2D", "2D", "2D approach: normal-section coefficients, U_yz (C22 eq. 12)"),
                              ("SKEW-2D1D", "2D+1D", "2D approach plus the axial drag C_x(90 deg)"),
                              ("SKEW-COSINE", "cosine", "cosine rule C(0, theta) cos^2 beta (C22 eq. 13)")):
    register(_key, _skew(_form), summary=_summary, reference="C22 eqs. 3-14", needs=("skew_coefficients",),
             options=_SKEW)
del _key, _form, _summary

register("SUM", _sum, summary="a self-excited model plus a buffeting model (e.g. MQS + LST)",
         reference="K17 Table 1 (MQS, MBM, CMBM + LST)", build_on_load=False, options=(
             Option("self_excited", "-", None, REQUIRED, doc="[model.self_excited]: name = a catalogue model, + its "
                    "options", kind="model"),
             Option("buffeting", "-", None, REQUIRED, doc="[model.buffeting]: name = a catalogue model, + its options",
                    kind="model")))
