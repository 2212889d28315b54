"""Loading case files: :func:`load_case` (embedded name or path), :func:`list_cases`.

Each section of the TOML file is read by one function with :class:`jaxaero.io.schema.Section`, which
names the file, section, key and value in every error and rejects unknown keys.  The ``[model]``
section is checked against the force-model registry (:mod:`jaxaero.forces.registry`): ``name`` must
be a registered model that is not built per mean speed, and only the ``[model]`` keys the model
declares (its ``options``: ``aero_centre`` for the quasi-steady family, ``n_lags`` for LU) are valid.
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import math
import os
import pathlib
import sys
import warnings

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._tables import check_increasing, label, read_csv_columns
from ..aero import EXTRAPOLATION_POLICIES, SPLINE_BC_TYPES
from ..aero.derivatives import FD_EXTRAPOLATION_POLICIES, FlatPlateDerivatives, QuasiSteadyFlutterDerivatives
from ..aero.static import LinearStaticCoefficients, PolynomialStaticCoefficients
from ..conventions import FD_CONVENTIONS
from ..flutter.systems import ShiftedFlutterDerivatives
from ..forces import registry
from ..forces.corrected import aerodynamic_centres
from ..structure import (
    MatrixStructure,
    ModalStructure,
    section_model,
    span_model,
    trapezoid_weights,
    typical_section,
)
from .case import LU_DEFAULT_LAGS, Case, SimulationSpec, WindSpec
from .paths import read_toml, resolve_data_file
from .schema import (
    FD_KINDS,
    STATIC_KINDS,
    STRUCTURE_KINDS,
    TOP_LEVEL,
    WIND_KINDS,
    Section,
    did_you_mean,
    fmt,
    is_number,
    wrap,
)
from .skew import load_skew
from .tables import read_flutter_derivatives_csv, read_static_csv
from .turbulence import load_admittance, load_self_excited, load_turbulence, node_coordinates

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["load_case", "list_cases", "embedded_case_path", "case_model_names", "parse_overrides"]


AERO_SECTIONS = ("static", "flutter_derivatives", "admittance", "self_excited", "skew")


def case_model_names() -> tuple[str, ...]:
    """Names valid as a case file's ``[model] name``: every catalogue model (per-speed models are built at
    the run's mean speed)."""
    return registry.names()


def _cases_dir():
    return importlib.resources.files("jaxaero.cases")


def list_cases() -> list[tuple[str, str]]:
    """Embedded cases as ``(name, description)``, sorted by name."""
    out = []
    for entry in sorted(_cases_dir().iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".toml"):
            with entry.open("rb") as fh:
                data = tomllib.load(fh)
            out.append((entry.name[: -len(".toml")], str(data.get("case", {}).get("description", ""))))
    return out


def embedded_case_path(name: str) -> pathlib.Path:
    """Path of the embedded case ``name`` (``jaxaero/cases/<name>.toml``)."""
    entry = _cases_dir() / f"{name}.toml"
    if not entry.is_file():
        names = ", ".join(n for n, _ in list_cases())
        raise ValueError(f"unknown case {name!r}: not an embedded case ({names}) nor an existing .toml file")
    return pathlib.Path(str(entry))


def load_case(name_or_path, overrides=None) -> Case:
    """Load an embedded case by name (``list_cases()``) or a case file by path (see module docstring).

    ``overrides``: ``{"section.key": value}`` (or an iterable of ``"section.key=value"`` strings, the
    value in TOML syntax — a bare word is a string) applied to the file's TOML data before it is
    validated, so an override is checked exactly like the file (``{"model.psi_threshold": 0.09}``,
    ``"wind.w_angle_deg=1.0"``, ``"model.self_excited.name=MQS"``)."""
    s = os.fspath(name_or_path)
    p = pathlib.Path(s)
    looks_like_path = p.suffix == ".toml" or os.sep in s or (os.altsep and os.altsep in s)
    if p.is_file():
        path = p
    elif looks_like_path:
        raise ValueError(f"{s}: case file not found")
    else:
        path = embedded_case_path(s)
    return _load_file(path, parse_overrides(overrides))


def parse_overrides(overrides) -> dict:
    """``{"a.b": value}`` from a mapping or from ``"a.b=value"`` strings (TOML values; bare words are
    strings); a ``ValueError`` names a malformed entry."""
    if overrides is None:
        return {}
    if isinstance(overrides, dict):
        items = list(overrides.items())
    else:
        items = []
        for item in overrides:
            if not isinstance(item, str) or "=" not in item:
                raise ValueError(f"--set {item!r}: expected SECTION.KEY=VALUE (e.g. model.psi_threshold=0.09)")
            key, text = item.split("=", 1)
            try:
                value = tomllib.loads(f"v = {text.strip()}")["v"]
            except tomllib.TOMLDecodeError:
                value = text.strip()
            items.append((key.strip(), value))
    out = {}
    for key, value in items:
        parts = key.split(".")
        if len(parts) < 2 or not all(parts) or parts[0] not in TOP_LEVEL:
            raise ValueError(f"--set {key}={value!r}: expected SECTION.KEY=VALUE with SECTION one of "
                             f"{', '.join(TOP_LEVEL)}" + did_you_mean(parts[0], TOP_LEVEL))
        out[key] = value
    return out


def _apply_overrides(data: dict, overrides: dict, file: str) -> None:
    for key, value in overrides.items():
        parts = key.split(".")
        node = data
        for p in parts[:-1]:
            nxt = node.setdefault(p, {})
            if not isinstance(nxt, dict):
                raise ValueError(f"{file}: --set {key}: {p} = {nxt!r} is a value, not a section")
            node = nxt
        if parts == ["model", "name"] and str(value).upper() != str(node.get("name", "QS")).upper():
            # another model: the options of the file's model do not apply to it (its [models.NAME] ones do)
            node.clear()
            node.update(dict(data.get("models", {}).get(str(value).upper(), {})))
        node[parts[-1]] = value


def _load_file(path: pathlib.Path, overrides=None) -> Case:
    file = path.name
    try:
        data = read_toml(path, file)
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{file}: invalid TOML: {e}") from None
    except UnicodeDecodeError as e:  # UTF-16, Latin-1 or binary files (issue #15)
        raise ValueError(f"{file}: not a UTF-8 text file (TOML files are UTF-8; is it UTF-16 or binary?): "
                         f"{e.reason} at byte {e.start}") from None
    except OSError as e:
        raise ValueError(f"{file}: cannot be read: {e.strerror or e}") from None
    if overrides:
        _apply_overrides(data, overrides, file)
    for key in data:
        if key not in TOP_LEVEL:
            raise ValueError(
                f"{file}: [{key}]: unknown top-level section or key; valid: {', '.join(TOP_LEVEL)}"
                + did_you_mean(key, TOP_LEVEL)
            )
    for key in ("case", "deck", "structure", "aero"):
        if key not in data:
            raise ValueError(f"{file}: [{key}]: required section is missing")
    base = path.parent

    sec = Section(file, "case", data["case"])
    name = sec.string("name", default=path.stem)
    description = sec.string("description", default="")
    source = sec.string("source")
    sec.finish()

    sec = Section(file, "deck", data["deck"])
    B = sec.number("B", positive=True)
    rho = sec.number("rho", default=1.225, positive=True)
    alpha0_deg = sec.number("alpha0_deg", default=0.0)
    if not abs(alpha0_deg) <= 30.0:  # issue #15 item 8: physical sanity of the mean incidence
        sec.fail("alpha0_deg", alpha0_deg, "a mean wind incidence beyond ±30° is not a bridge-deck incidence "
                 "(natural wind inclinations stay within about ±10°; static coefficients and flutter derivatives "
                 "are measured within about ±20°), so the section models do not apply")
    sec.finish()

    structure, st_info = _load_structure(file, base, data["structure"])
    _check_structure_finite(file, structure)

    aero = data["aero"]
    if not isinstance(aero, dict):
        raise ValueError(f"{file}: [aero] = {fmt(aero)}: expected a table")
    for key in aero:
        if key not in AERO_SECTIONS:
            raise ValueError(f"{file}: [aero.{key}]: unknown section; valid: [aero.static], "
                             "[aero.flutter_derivatives], [aero.admittance], [aero.self_excited], [aero.skew]"
                             + did_you_mean(key, AERO_SECTIONS))
    if "static" not in aero and "flutter_derivatives" not in aero and "skew" not in aero:
        raise ValueError(f"{file}: [aero.static]: required section is missing (only a case with "
                         "[aero.flutter_derivatives], analysed by p-k, may omit it)")
    static_own, static_axis = (_load_static(file, base, aero["static"], st_info, B) if "static" in aero
                               else (None, None))
    static = None if static_own is None else _shift_static(static_own, static_axis.shift)
    table_alpha = None if static_own is None else getattr(static_own, "alpha", None)
    if table_alpha is not None and np.ndim(table_alpha) == 1:  # a tabulated static-coefficient curve
        lo, hi = (math.degrees(float(a)) for a in (table_alpha[0], table_alpha[-1]))
        if not lo <= alpha0_deg <= hi:
            raise ValueError(f"{file}: [deck] alpha0_deg = {fmt(alpha0_deg)}: outside the static-coefficient "
                             f"table of [aero.static] ({lo:.4g}° to {hi:.4g}°); the mean state would be read off "
                             "the table")
    admittance = load_admittance(file, base, aero["admittance"]) if "admittance" in aero else None
    self_excited = load_self_excited(file, aero["self_excited"]) if "self_excited" in aero else None

    skew = load_skew(file, base, aero["skew"]) if "skew" in aero else None
    model_table = data.get("model", {})
    if not isinstance(model_table, dict):
        raise ValueError(f"{file}: [model] = {fmt(model_table)}: expected a table (section)")
    model_name = model_table.get("name", "QS")
    if not isinstance(model_name, str) or model_name.upper() not in registry.names():
        raise ValueError(f"{file}: [model] name = {fmt(model_name)}: unknown model; valid: "
                         f"{', '.join(map(repr, registry.names()))}" + did_you_mean(str(model_name).upper(),
                                                                                  registry.names()))
    model_name = model_name.upper()
    spec = registry.get(model_name)
    if static is None and "model" in data and "skew_coefficients" not in spec.needs:
        raise ValueError(f"{file}: [model]: every force model needs static coefficients: add an [aero.static] "
                         "section (or drop [model]: a case with flutter derivatives alone runs p-k flutter)")
    model_options = registry.validate_options(model_name, model_table, file, complete=False)
    ac = model_options.get("aero_centre")
    ac = ac if ac is not None and np.shape(ac) == (3,) else None
    aero_centre = (0.0, 0.0, 0.0) if ac is None else tuple(float(x) for x in ac)
    fd = None
    if "flutter_derivatives" in aero:
        fd = _load_fd(file, base, aero["flutter_derivatives"], _FDContext(
            static_own, static_axis, math.radians(alpha0_deg), None if ac is None else aero_centre, st_info, B))
    n_lags = int(model_options.get("n_lags", LU_DEFAULT_LAGS))
    _check_model_data(file, spec, model_options, fd, skew, data)
    other_models = {}
    models_table = data.get("models", {})
    if not isinstance(models_table, dict):
        raise ValueError(f"{file}: [models] = {fmt(models_table)}: expected tables [models.NAME] of model options")
    for other, table in models_table.items():
        if other.upper() not in registry.names():
            raise ValueError(f"{file}: [models.{other}]: unknown model; valid: {', '.join(registry.names())}"
                             + did_you_mean(other.upper(), registry.names()))
        if not isinstance(table, dict) or "name" in table:
            raise ValueError(f"{file}: [models.{other}]: expected a table of the {other.upper()} model's options "
                             "(no name key)")
        other_models[other.upper()] = registry.validate_options(other, table, f"{file}: [models.{other}]",
                                                                complete=False)

    wind = _load_wind(file, base, data["wind"]) if "wind" in data else None
    sim = _load_simulation(file, data["simulation"], structure.n_modes) if "simulation" in data else None
    turbulence = load_turbulence(file, data["turbulence"]) if "turbulence" in data else None

    case = Case(name, description, source, B, rho, math.radians(alpha0_deg), structure, static, fd,
                model_name, aero_centre, wind, sim, path, n_lags=n_lags, mode_names=st_info.mode_names,
                turbulence=turbulence,
                admittance=admittance, self_excited=self_excited,
                node_coordinates=node_coordinates(base, data["structure"]),
                model_options=model_options, other_model_options=other_models, skew_coefficients=skew, data=data)
    # build the force model once so that its own validation runs with the file name attached (models
    # that fit something, e.g. LU's RFA, are built lazily, on the first force_model call)
    if spec.build_on_load and (static is not None or skew is not None):
        wrap(file, "model", case.force_model)
    return case


def _check_model_data(file, spec, options, fd, skew, data):
    """Errors naming the missing section when the case lacks data the [model] needs."""
    name = spec.name
    members = [(spec, options)]
    for o in spec.options:  # composite models: their members' needs too
        if o.kind == "model" and o.name in options:
            sub = dict(options[o.name])
            members.append((registry.get(sub.pop("name")), sub))
    for sp, opts in members:
        if "flutter_derivatives" in sp.needs and fd is None:
            raise ValueError(f"{file}: [model] name = {name!r}: the {sp.name} model needs flutter derivatives: add "
                             "an [aero.flutter_derivatives] section")
        if "rational" in sp.needs and fd is None and opts.get("rfa") is None:
            raise ValueError(f"{file}: [model] name = {name!r}: the {sp.name} model needs a rational approximation of "
                             "flutter derivatives: add an [aero.flutter_derivatives] section (its Roger RFA is fitted "
                             "to them) or give "
                             "the RFA explicitly in [model.rfa] (d = poles, A = matrices)")
        if opts.get("rfa") is not None:  # an explicit RFA: checked now, naming the file
            registry._rfa_from_table(opts["rfa"], file)
        if "skew_coefficients" in sp.needs and skew is None:
            raise ValueError(f"{file}: [model] name = {name!r}: the {sp.name} model needs skew-wind coefficient "
                             "surfaces: add an [aero.skew] section")
        if "wind_record" in sp.needs and data.get("wind", {}).get("kind") not in ("timeseries", "turbulent"):
            raise ValueError(f"{file}: [model] name = {name!r}: the {sp.name} model splits a wind record into "
                             "bands: give [wind] kind = \"timeseries\" (a CSV) or \"turbulent\"")


def _check_structure_finite(file, structure):
    """Values that pass their own checks can still overflow together (a 1e300 Hz mode: K = m ω² = inf):
    the structure's matrices must be finite (issue #15: no silent non-finite number)."""
    for what in ("mass_matrix", "damping_matrix", "stiffness_matrix"):
        a = np.asarray(getattr(structure, what)(), dtype=float)
        if not np.all(np.isfinite(a)):
            idx = tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])
            raise ValueError(f"{file}: [structure]: the values give a non-finite {what.replace('_', ' ')} (entry "
                             f"{list(idx)} = {a[idx]!r}): they overflow float64; check their units and magnitudes")


@dataclasses.dataclass(frozen=True)
class _StructureInfo:
    """What the aerodynamic sections need to know of [structure]: the modes' names (case order), the
    elastic (rotation) axis in m downstream of mid-chord (None: not stated) and whether the section
    has an eccentricity (a typical section's offset or a stated elastic axis off mid-chord)."""

    kind: str
    mode_names: tuple
    elastic_axis: float | None
    offset: float = 0.0

    @property
    def eccentric(self) -> bool:
        return self.offset != 0.0 or (self.elastic_axis is not None and self.elastic_axis != 0.0)


@dataclasses.dataclass(frozen=True)
class _Axis:
    """A data section's reference axis: ``shift`` = (x_elastic_axis − x_reference)/B, the offset in
    chords of the structure's rotation axis downstream of the data's axis (0: the same axis)."""

    shift: float = 0.0
    stated: bool = False


def _mode_names(sec, n, default):
    names = sec.raw("mode_names", None)
    if names is None:
        return tuple(default)
    if not isinstance(names, list) or not all(isinstance(x, str) and x for x in names):
        sec.fail("mode_names", names, "expected a list of non-empty strings (one per mode, e.g. ['VS1', 'TS1'])")
    if len(names) != n:
        sec.fail("mode_names", names, f"expected {n} name(s) (one per mode), got {len(names)}")
    dup = [x for x in names if names.count(x) > 1]
    if dup:
        sec.fail("mode_names", names, f"name {dup[0]!r} is used more than once")
    return tuple(names)


def _modal_masses(sec, file, n, shapes, weights):
    """``modal_mass`` as given, or computed from ``mass_per_length`` m (kg/m, y and z) and
    ``inertia_per_length`` I (kg m²/m): M_i = Σ_n w_n [m (φ_y² + φ_z²) + I φ_θ²] (the strip weights of the
    structure, i.e. m∫(φ_y² + φ_z²) dx + I∫φ_θ² dx for a span model)."""
    has_mm, has_m = sec.has("modal_mass"), sec.has("mass_per_length")
    has_i = sec.has("inertia_per_length")
    if has_mm and (has_m or has_i):
        raise ValueError(f"{file}: [structure] modal_mass / mass_per_length, inertia_per_length: give either the "
                         "modal masses or the masses per unit length they are computed from, not both")
    if has_mm:
        return sec.numbers("modal_mass", length=n, positive=True)
    if not (has_m or has_i):
        raise ValueError(f"{file}: [structure] modal_mass: required field is missing (or give mass_per_length and "
                         "inertia_per_length, kg/m and kg m^2/m, to compute m∫φ² + I∫φ_θ² from the mode shapes)")
    m = sec.number("mass_per_length", positive=True) if has_m else 0.0
    inertia = sec.number("inertia_per_length", positive=True) if has_i else 0.0
    phi = np.asarray(shapes)  # (nodes, 3, modes)
    w = np.asarray(weights, dtype=float)
    mm = np.einsum("n,nm->m", w, m * (phi[:, 0] ** 2 + phi[:, 1] ** 2) + inertia * phi[:, 2] ** 2)
    for i, v in enumerate(mm):
        if not v > 0:
            missing = "mass_per_length" if not has_m else "inertia_per_length"
            raise ValueError(f"{file}: [structure] modal mass of mode {i + 1} computed from the shapes is {v!r}: "
                             f"the mode moves only DOFs whose mass is not given (add {missing})")
    return mm


def _sparse_shapes(file, base, fname, n, names):
    """Mode shapes (nodes, 3, modes) and x from a CSV whose columns are ``x`` and, per mode i, any of
    ``y{i}, z{i}, theta{i}`` (absent columns are zero; each mode needs at least one)."""
    origin = f"from {file} [structure] mode_shapes_file"
    cols = [f"{c}{i + 1}" for i in range(n) for c in ("y", "z", "theta")]
    try:
        data = read_csv_columns(base / fname, ["x"], cols, origin=origin)
    except ValueError as first:  # columns of more modes than frequencies? report the count, not "unknown column"
        more = [f"{c}{i + 1}" for i in range(n + 64) for c in ("y", "z", "theta")]
        try:
            data = read_csv_columns(base / fname, ["x"], more, origin=origin)
        except ValueError:
            raise first from None
    where = label(base / fname, origin)
    in_file = sorted({int(k.lstrip("yzthea")) for k in data if k != "x"})
    n_file = in_file[-1] if in_file else 0
    count = (f"[structure] frequency_hz has {n} value(s) ({n} modes) and {label(base / fname)} has columns for "
             f"{n_file} mode(s) (1 … {n_file})")
    if n_file > n:  # issue #30: the counts, not "unknown column 'z6'"
        raise ValueError(f"{file}: {count}: give one frequency (and modal mass, damping ratio) per mode of the file")
    if data["x"].size < 2:
        raise ValueError(f"{where}: column 'x' needs at least 2 nodes, got {data['x'].size}")
    check_increasing(where, "x", data["x"])
    zero = np.zeros(data["x"].size)
    for i in range(n):
        if not any(f"{c}{i + 1}" in data for c in ("y", "z", "theta")):
            raise ValueError(f"{where}: mode {i + 1} ({names[i]!r}) has no column: give at least one of "
                             f"'y{i + 1}', 'z{i + 1}', 'theta{i + 1}' (absent DOF columns are zero)"
                             + (f"; {count}" if n_file < n else ""))
    shapes = np.stack([np.stack([data.get(f"{c}{i + 1}", zero) for c in ("y", "z", "theta")], axis=-1)
                       for i in range(n)], axis=-1)  # (nodes, 3, modes)
    return shapes, data["x"]


def _load_structure(file, base, table):
    """The structure of [structure] and its :class:`_StructureInfo`."""
    sec = Section(file, "structure", table)
    kind = sec.string("kind", choices=STRUCTURE_KINDS)
    ctx = f" for kind = {kind!r}"
    ea = sec.number("elastic_axis") if sec.has("elastic_axis") else None
    if kind == "section":
        dofs = sec.string("dofs", default="yzt")
        if not dofs or any(d not in "yzt" for d in dofs) or len(set(dofs)) != len(dofs):
            sec.fail("dofs", dofs, "must be distinct letters from 'yzt' (t = θ), e.g. 'zt'")
        n = len(dofs)
        n_tr = sum(d in "yz" for d in dofs)
        mass = sec.numbers("mass", length=n_tr, positive=True, scalar_ok=True) if n_tr else None
        inertia = sec.number("inertia", positive=True) if "t" in dofs else 1.0
        freq = sec.numbers("frequency_hz", length=n, positive=True)
        zeta = sec.numbers("damping_ratio", length=n, damping=True, scalar_ok=True)
        span = sec.number("span", default=1.0, positive=True)
        names = _mode_names(sec, n, [{"y": "y", "z": "z", "t": "theta"}[d] for d in dofs])
        sec.finish(ctx + f" with dofs = {dofs!r}")
        # section_model takes masses in dofs order (entries for t ignored)
        masses = []
        it = iter(mass if mass is not None else [])
        for d in dofs:
            masses.append(next(it) if d in "yz" else 0.0)
        st = wrap(file, "structure", section_model, np.asarray(masses), inertia, freq, zeta, dofs=dofs, span=span)
        return st, _StructureInfo(kind, names, ea)
    if kind == "modal":
        freq = sec.numbers("frequency_hz", positive=True)
        n = freq.size
        zeta = sec.numbers("damping_ratio", length=n, damping=True, scalar_ok=True)
        names = _mode_names(sec, n, [f"mode{i + 1}" for i in range(n)])
        has_inline = sec.has("mode_shapes")
        has_file = sec.has("mode_shapes_file")
        if has_inline == has_file:
            raise ValueError(
                f"{file}: [structure] mode_shapes / mode_shapes_file: give exactly one of them for kind = 'modal'"
                + (" (both given)" if has_inline else " (neither given)")
            )
        if has_inline:
            shapes = sec.matrix("mode_shapes", rows=n, cols=3)
            span = sec.number("span", default=1.0, positive=True)
            mm = _modal_masses(sec, file, n, shapes.T[None], [span])
            sec.finish(ctx)
            st = wrap(file, "structure", ModalStructure, mm, freq, zeta, shapes.T[None], weights=[span])
            return st, _StructureInfo(kind, names, ea)
        fname = sec.string("mode_shapes_file")
        fname = resolve_data_file(base, fname, f"{file} [structure] mode_shapes_file")
        shapes, x = _sparse_shapes(file, base, fname, n, names)
        mm = _modal_masses(sec, file, n, shapes, trapezoid_weights(x))
        sec.finish(ctx)
        return wrap(file, "structure", span_model, mm, freq, zeta, shapes, x), _StructureInfo(kind, names, ea)
    if kind == "matrix":
        M = sec.matrix("mass")
        n = M.shape[0]
        if M.shape != (n, n):
            sec.fail("mass", table["mass"], f"must be square, got shape {M.shape}")
        C = sec.matrix("damping", rows=n, cols=n)
        K = sec.matrix("stiffness", rows=n, cols=n)
        shapes = sec.matrix("mode_shapes", rows=n, cols=3)
        span = sec.number("span", default=1.0, positive=True)
        names = _mode_names(sec, n, [f"mode{i + 1}" for i in range(n)])
        sec.finish(ctx)
        st = wrap(file, "structure", MatrixStructure, M, C, K, shapes.T[None], weights=[span])
        return st, _StructureInfo(kind, names, ea)
    # typical-section
    m = sec.number("mass", positive=True)
    icg = sec.number("inertia_cg", positive=True)
    fz = sec.number("frequency_z_hz", positive=True)
    ft = sec.number("frequency_theta_hz", positive=True)
    zeta = sec.numbers("damping_ratio", length=2, damping=True, scalar_ok=True)
    offset = sec.number("offset", default=0.0)
    span = sec.number("span", default=1.0, positive=True)
    names = _mode_names(sec, 2, ["z", "theta"])
    sec.finish(ctx)
    st = wrap(file, "structure", typical_section, m, icg, fz, ft, zeta, offset=offset, span=span)
    return st, _StructureInfo(kind, names, ea, offset)


def _reference_axis(sec, st_info, B, what) -> _Axis:
    """The section's ``reference_axis``: ``"elastic-axis"`` (the structure's rotation axis), ``"mid-chord"``
    or a number (m downstream of mid-chord; both need [structure] elastic_axis).  Not stated: the
    rotation axis, with a warning when the section is eccentric (an offset or an elastic axis off
    mid-chord)."""
    v = sec.raw("reference_axis", None)
    if v is None:
        if st_info.eccentric:
            warnings.warn(
                f"{sec.file}: [{sec.name}] reference_axis is not stated although the section is eccentric "
                f"([structure] offset = {st_info.offset!r}, elastic_axis = {st_info.elastic_axis!r}): the {what} "
                "are taken about the structure's rotation (elastic) axis; say reference_axis = 'elastic-axis' or "
                "'mid-chord' (or its position in m downstream of mid-chord) to silence this",
                UserWarning, stacklevel=4)
        return _Axis()
    if v == "elastic-axis":
        return _Axis(0.0, True)
    if v == "mid-chord":
        x_ref = 0.0
    elif is_number(v) and math.isfinite(float(v)):
        x_ref = float(v)
    else:
        sec.fail("reference_axis", v, "expected 'elastic-axis', 'mid-chord' or a finite number (m downstream of "
                 "mid-chord)")
    if st_info.elastic_axis is None:
        sec.fail("reference_axis", v, "needs [structure] elastic_axis (the rotation axis of the structure, m "
                 "downstream of mid-chord) to place the data's axis relative to the structure's")
    return _Axis((st_info.elastic_axis - x_ref) / B, True)


def _shift_static(static, e):
    """The static coefficients about an axis ``e`` chords downstream of theirs: C_M' = C_M + e C_L (the
    steady lift acts upstream of the new axis: nose-up), exact for the steady forces; C_D, C_L unchanged."""
    if static is None or e == 0.0:
        return static
    if isinstance(static, LinearStaticCoefficients):
        v, d = np.asarray(static.values), np.asarray(static.slopes)
        v, d = v.copy(), d.copy()
        v[2] += e * v[1]
        d[2] += e * d[1]
        return LinearStaticCoefficients(v, d, static.alpha0)
    if isinstance(static, PolynomialStaticCoefficients):
        c = np.asarray(static.coefficients).copy()
        c[2] += e * c[1]
        return PolynomialStaticCoefficients(c)
    vals = np.asarray(static.values).copy()
    vals[:, 2] += e * vals[:, 1]
    return eqx.tree_at(lambda s: s.values, static, jnp.asarray(vals))


def _load_static(file, base, table, st_info, B):
    """(static coefficients about their own reference axis, that :class:`_Axis`)."""
    sec = Section(file, "aero.static", table)
    kind = sec.string("kind", choices=STATIC_KINDS)
    ctx = f" for kind = {kind!r}"
    axis = _reference_axis(sec, st_info, B, "static coefficients")
    if kind == "table":
        fname = sec.string("file")
        fname = resolve_data_file(base, fname, f"{file} [aero.static] file")
        extrap = sec.string("extrapolation", default="error", choices=EXTRAPOLATION_POLICIES)
        bc = sec.string("bc_type", default="not-a-knot", choices=SPLINE_BC_TYPES)
        sec.finish(ctx)
        return read_static_csv(base / fname, extrapolation=extrap, bc_type=bc,
                               origin=f"from {file} [aero.static] file"), axis
    if kind == "polynomial":
        rows = [sec.numbers(k) for k in ("CD", "CL", "CM")]
        sec.finish(ctx)
        p = max(r.size for r in rows)
        coeffs = np.zeros((3, p))
        for j, r in enumerate(rows):
            coeffs[j, : r.size] = r
        return wrap(file, "aero.static", PolynomialStaticCoefficients, coeffs), axis
    values = sec.numbers("values", length=3)
    slopes = sec.numbers("slopes", length=3)
    a0 = sec.number("alpha0_deg", default=0.0)
    sec.finish(ctx)
    return wrap(file, "aero.static", LinearStaticCoefficients, values, slopes, math.radians(a0)), axis


@dataclasses.dataclass(frozen=True)
class _FDContext:
    static: object  # static coefficients about their own axis (None when [aero.static] is absent)
    static_axis: _Axis | None
    alpha0: float  # rad
    model_aero_centre: tuple | None  # [model] aero_centre when stated
    st_info: _StructureInfo
    B: float


def _load_fd(file, base, table, ctx: _FDContext):
    """[aero.flutter_derivatives] → scanlan-up FDs about the structure's rotation axis.

    Kinds: ``flat-plate`` (Theodorsen, about mid-chord), ``table`` (CSV; ``extrapolation`` one of
    :data:`jaxaero.aero.derivatives.FD_EXTRAPOLATION_POLICIES`, ``"quasi-steady"`` with
    ``extrapolation_high`` above the table) and ``quasi-steady`` (the exact QS forms from [aero.static]
    at α0 and ``aero_centre``, about the static coefficients' axis).  ``reference_axis`` (flat-plate,
    table) places the data's axis; the FDs are shifted exactly to the rotation axis
    (:class:`jaxaero.flutter.ShiftedFlutterDerivatives`).  ``aero_centre`` (chords downstream of the
    data's axis) defaults to [model] aero_centre when stated, else (quasi-steady policy of a table) to the
    table's centres at its first knot (K17 eq. 11, :func:`jaxaero.forces.corrected.aerodynamic_centres`),
    else 0."""
    name = "aero.flutter_derivatives"
    sec = Section(file, name, table)
    kind = sec.string("kind", choices=FD_KINDS)
    if kind == "quasi-steady":
        if ctx.static is None:
            sec.fail("kind", kind, "needs the static coefficients, their slopes and the aerodynamic centre: add an "
                     "[aero.static] section")
        ac = _aero_centre(sec, ctx)
        sec.finish(" for kind = 'quasi-steady' (its axis is the [aero.static] reference_axis)")
        qs = wrap(file, name, QuasiSteadyFlutterDerivatives.from_static, ctx.static, ctx.alpha0,
                  (0.0, 0.0, 0.0) if ac is None else ac)
        return _shifted(qs, ctx.static_axis.shift)
    if kind == "flat-plate":
        axis = _reference_axis(sec, ctx.st_info, ctx.B, "flutter derivatives")
        sec.finish(" for kind = 'flat-plate'")
        return _shifted(FlatPlateDerivatives(), axis.shift)
    axis = _reference_axis(sec, ctx.st_info, ctx.B, "flutter derivatives")
    if kind == "points":  # measured points, one grid per derivative (issue #27): jaxaero.io.fd_points
        from .fd_points import read_points_section

        return _shifted(read_points_section(file, base, sec), axis.shift)
    fname = sec.string("file")
    fname = resolve_data_file(base, fname, f"{file} [{name}] file")
    convention = sec.string("convention", choices=FD_CONVENTIONS)
    x_kind = sec.string("x", default="vstar" if convention == "zasso" else "K", choices=("K", "vstar"))
    extrap = sec.string("extrapolation", default="error", choices=FD_EXTRAPOLATION_POLICIES)
    bc = sec.string("bc_type", default="not-a-knot", choices=SPLINE_BC_TYPES)
    high = None
    ac = None
    if extrap == "quasi-steady":
        high = sec.string("extrapolation_high", default="error", choices=EXTRAPOLATION_POLICIES)
        ac = _aero_centre(sec, ctx)
        if ctx.static is None:
            sec.fail("extrapolation", extrap, "needs the static coefficients (the quasi-steady limits C', C and the "
                     "aerodynamic centre): add an [aero.static] section, or use 'error', 'clamp' or 'linear'")
    sec.finish(f" for kind = 'table' with extrapolation = {extrap!r}")
    origin = f"from {file} [{name}] file"
    kw = {}
    if extrap == "quasi-steady":
        # the quasi-steady limit about the table's own axis: static coefficients moved from their axis
        e = ctx.static_axis.shift - axis.shift  # chords from the static axis to the table's axis
        static = _shift_static(ctx.static, e)
        if ac is None:  # the table's own aerodynamic centres at its first knot (K17 eq. 11)
            plain = read_flutter_derivatives_csv(base / fname, convention, x_kind=x_kind, extrapolation="clamp",
                                                 bc_type=bc, origin=origin)
            K0 = plain.K[0]
            ac = tuple(float(v) for v in aerodynamic_centres(plain(K0), K0, static(jnp.asarray(ctx.alpha0))))
        kw = dict(quasi_steady=wrap(file, name, QuasiSteadyFlutterDerivatives.from_static, static, ctx.alpha0, ac),
                  extrapolation_high=high)
    fd = read_flutter_derivatives_csv(base / fname, convention, x_kind=x_kind, extrapolation=extrap, bc_type=bc,
                                      origin=origin, **kw)
    return _shifted(fd, axis.shift)


def _aero_centre(sec, ctx):
    ac = sec.numbers("aero_centre", default=None, length=3)
    if ac is not None:
        return tuple(float(v) for v in ac)
    return ctx.model_aero_centre


def _shifted(fd, e):
    return fd if e == 0.0 else ShiftedFlutterDerivatives(fd, e)


def _load_wind(file, base, table):
    sec = Section(file, "wind", table)
    kind = sec.string("kind", default="steady", choices=WIND_KINDS)
    ctx = f" for kind = {kind!r}"
    if kind == "steady":
        U = sec.number("U", nonneg=True)
        sec.finish(ctx)
        return WindSpec("steady", U)
    U = sec.number("U", positive=True)
    if kind == "harmonic":
        f = sec.numbers("frequency_hz", positive=True, scalar_ok=True)
        n = f.size
        u_amp = sec.numbers("u_amplitude", default=np.zeros(n), length=n, scalar_ok=True)
        w_amp = sec.numbers("w_amplitude", default=None, length=n, scalar_ok=True)
        w_ang = sec.numbers("w_angle_deg", default=None, length=n, scalar_ok=True)
        if w_amp is not None and w_ang is not None:
            sec.fail("w_amplitude", table["w_amplitude"], "give either w_amplitude or w_angle_deg, not both")
        if w_ang is not None and (np.abs(w_ang) >= 90).any():
            sec.fail("w_angle_deg", table["w_angle_deg"], "must lie in (-90, 90) degrees")
        if w_amp is None and w_ang is None:
            w_amp = np.zeros(n)
        u_ph = sec.numbers("u_phase_deg", default=np.zeros(n), length=n, scalar_ok=True)
        w_ph = sec.numbers("w_phase_deg", default=np.zeros(n), length=n, scalar_ok=True)
        sec.finish(ctx)
        t = lambda a: None if a is None else tuple(float(x) for x in a)  # noqa: E731
        return WindSpec("harmonic", U, frequency_hz=t(f), u_amplitude=t(u_amp), w_amplitude=t(w_amp),
                        w_angle_deg=t(w_ang), u_phase_deg=t(u_ph), w_phase_deg=t(w_ph))
    if kind == "turbulent":
        I = sec.numbers("intensity", length=3, nonneg=True)
        L = sec.numbers("length_scale", length=3, positive=True)
        dt = sec.number("dt", positive=True)
        duration = sec.number("duration", positive=True)
        f_max = sec.number("f_max", default=0.5 / dt, positive=True)
        seed = sec.integer("seed", default=0, minimum=0)
        sec.finish(ctx)
        if f_max > 0.5 / dt * (1 + 1e-12):
            sec.fail("f_max", f_max, f"above the Nyquist frequency 1/(2 dt) = {0.5 / dt:g} Hz")
        if duration / dt > 2e6:
            sec.fail("duration", duration, f"{duration / dt:.3g} samples of dt = {dt:g} s: more than 2e6")
        return WindSpec("turbulent", U, dt=dt, intensity=tuple(map(float, I)), length_scale=tuple(map(float, L)),
                        duration=duration, f_max=f_max, seed=seed)
    fname = sec.string("file")
    fname = resolve_data_file(base, fname, f"{file} [wind] file")
    sec.finish(ctx)
    origin = f"from {file} [wind] file"
    where = label(base / fname, origin)
    cols = read_csv_columns(base / fname, ("t",), ("u", "v", "w"), origin=origin)
    tt = cols["t"]
    if tt.size < 2:
        raise ValueError(f"{where}: column 't' needs at least 2 samples, got {tt.size}")
    if not any(c in cols for c in ("u", "v", "w")):
        raise ValueError(f"{where}: give at least one of the columns 'u', 'v', 'w'")
    dt = float(tt[1] - tt[0])
    if abs(tt[0]) > 1e-9 * max(abs(dt), 1.0):
        raise ValueError(f"{where}: column 't' must start at 0, got {tt[0]!r}")
    if not dt > 0:
        raise ValueError(f"{where}: column 't' must be increasing, got {tt[0]!r} then {tt[1]!r}")
    dev = np.abs(tt - dt * np.arange(tt.size))
    if dev.max() > 1e-6 * dt:
        i = int(np.argmax(dev))
        raise ValueError(f"{where}: column 't' must be uniformly spaced (dt = {dt!r}); t = {tt[i]!r} at row {i + 1}")
    zeros = np.zeros(tt.size)
    return WindSpec("timeseries", U, dt=dt, u=cols.get("u", zeros), v=cols.get("v", zeros), w=cols.get("w", zeros))


def _load_simulation(file, table, n_modes):
    sec = Section(file, "simulation", table)
    dt = sec.number("dt", positive=True)
    duration = sec.number("duration", positive=True)
    eta0 = sec.numbers("initial_eta", default=None, length=n_modes)
    save_every = sec.integer("save_every", default=1, minimum=1)
    sec.finish()
    return SimulationSpec(dt, duration, None if eta0 is None else tuple(float(x) for x in eta0), save_every)
