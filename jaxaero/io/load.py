"""Loading case files: :func:`load_case` (embedded name or path), :func:`list_cases`.

Each section of the TOML file is read by one function with :class:`jaxaero.io.schema.Section`, which
names the file, section, key and value in every error and rejects unknown keys.  The ``[model]``
section is checked against the force-model registry (:mod:`jaxaero.forces.registry`): ``name`` must
be a registered model that is not built per mean speed, and only the ``[model]`` keys the model
declares (its ``options``: ``aero_centre`` for the quasi-steady family, ``n_lags`` for LU) are valid.
"""

from __future__ import annotations

import importlib.resources
import math
import os
import pathlib
import sys

import numpy as np

from .._tables import check_increasing, label, read_csv_columns
from ..aero import EXTRAPOLATION_POLICIES, SPLINE_BC_TYPES
from ..aero.derivatives import FlatPlateDerivatives
from ..aero.static import LinearStaticCoefficients, PolynomialStaticCoefficients
from ..conventions import FD_CONVENTIONS
from ..forces import registry
from ..structure import MatrixStructure, ModalStructure, section_model, span_model, typical_section
from .case import LU_DEFAULT_LAGS, Case, SimulationSpec, WindSpec
from .schema import FD_KINDS, STATIC_KINDS, STRUCTURE_KINDS, TOP_LEVEL, WIND_KINDS, Section, fmt, wrap
from .tables import read_flutter_derivatives_csv, read_static_csv

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["load_case", "list_cases", "embedded_case_path", "case_model_names"]


def case_model_names() -> tuple[str, ...]:
    """Names valid as a case file's ``[model] name``: the registered models not built per speed."""
    return tuple(n for n in registry.names() if not registry.get(n).per_speed)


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


def load_case(name_or_path) -> Case:
    """Load an embedded case by name (``list_cases()``) or a case file by path (see module docstring)."""
    s = os.fspath(name_or_path)
    p = pathlib.Path(s)
    looks_like_path = p.suffix == ".toml" or os.sep in s or (os.altsep and os.altsep in s)
    if p.is_file():
        path = p
    elif looks_like_path:
        raise ValueError(f"{s}: case file not found")
    else:
        path = embedded_case_path(s)
    return _load_file(path)


def _load_file(path: pathlib.Path) -> Case:
    file = path.name
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{file}: invalid TOML: {e}") from None
    for key in data:
        if key not in TOP_LEVEL:
            raise ValueError(
                f"{file}: [{key}]: unknown top-level section or key; valid: {', '.join(TOP_LEVEL)}"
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
    sec.finish()

    structure = _load_structure(file, base, data["structure"])

    aero = data["aero"]
    if not isinstance(aero, dict):
        raise ValueError(f"{file}: [aero] = {fmt(aero)}: expected a table")
    for key in aero:
        if key not in ("static", "flutter_derivatives"):
            raise ValueError(f"{file}: [aero.{key}]: unknown section; valid: [aero.static], [aero.flutter_derivatives]")
    if "static" not in aero:
        raise ValueError(f"{file}: [aero.static]: required section is missing")
    static = _load_static(file, base, aero["static"])
    fd = _load_fd(file, base, aero["flutter_derivatives"]) if "flutter_derivatives" in aero else None

    sec = Section(file, "model", data.get("model", {}))
    valid = case_model_names()
    model_name = sec.string("name", default="QS")
    if model_name.upper() not in valid:
        sec.fail("name", model_name, f"unknown model; valid: {', '.join(map(repr, valid))}")
    model_name = model_name.upper()
    spec = registry.get(model_name)
    ac = sec.numbers("aero_centre", default=None, length=3) if "aero_centre" in spec.options else None
    aero_centre = (0.0, 0.0, 0.0) if ac is None else tuple(float(x) for x in ac)
    n_lags = sec.integer("n_lags", default=LU_DEFAULT_LAGS, minimum=1) if "n_lags" in spec.options else LU_DEFAULT_LAGS
    if "flutter_derivatives" in spec.needs and fd is None:
        why = " (its Roger RFA is fitted to them)" if "rational" in spec.needs else ""
        sec.fail("name", model_name, f"the {model_name} model needs flutter derivatives: add an "
                 f"[aero.flutter_derivatives] section{why}")
    sec.finish(f" for name = {model_name!r}")

    wind = _load_wind(file, base, data["wind"]) if "wind" in data else None
    sim = _load_simulation(file, data["simulation"], structure.n_modes) if "simulation" in data else None

    case = Case(name, description, source, B, rho, math.radians(alpha0_deg), structure, static, fd,
                model_name, aero_centre, wind, sim, path, n_lags=n_lags)
    # build the force model once so that its own validation runs with the file name attached (models
    # that fit something, e.g. LU's RFA, are built lazily, on the first force_model call)
    if spec.build_on_load:
        wrap(file, "model", case.force_model)
    return case


def _load_structure(file, base, table):
    sec = Section(file, "structure", table)
    kind = sec.string("kind", choices=STRUCTURE_KINDS)
    ctx = f" for kind = {kind!r}"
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
        sec.finish(ctx + f" with dofs = {dofs!r}")
        # section_model takes masses in dofs order (entries for t ignored)
        masses = []
        it = iter(mass if mass is not None else [])
        for d in dofs:
            masses.append(next(it) if d in "yz" else 0.0)
        return wrap(file, "structure", section_model, np.asarray(masses), inertia, freq, zeta, dofs=dofs, span=span)
    if kind == "modal":
        mm = sec.numbers("modal_mass", positive=True)
        n = mm.size
        freq = sec.numbers("frequency_hz", length=n, positive=True)
        zeta = sec.numbers("damping_ratio", length=n, damping=True, scalar_ok=True)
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
            sec.finish(ctx)
            return wrap(file, "structure", ModalStructure, mm, freq, zeta, shapes.T[None], weights=[span])
        fname = sec.string("mode_shapes_file")
        sec.finish(ctx)
        cols = [f"{c}{i + 1}" for i in range(n) for c in ("y", "z", "theta")]
        data = read_csv_columns(base / fname, ["x", *cols], origin=f"from {file} [structure] mode_shapes_file")
        where = label(base / fname, f"from {file} [structure] mode_shapes_file")
        if data["x"].size < 2:
            raise ValueError(f"{where}: column 'x' needs at least 2 nodes, got {data['x'].size}")
        check_increasing(where, "x", data["x"])
        shapes = np.stack([np.stack([data[f"{c}{i + 1}"] for c in ("y", "z", "theta")], axis=-1)
                           for i in range(n)], axis=-1)  # (nodes, 3, modes)
        return wrap(file, "structure", span_model, mm, freq, zeta, shapes, data["x"])
    if kind == "matrix":
        M = sec.matrix("mass")
        n = M.shape[0]
        if M.shape != (n, n):
            sec.fail("mass", table["mass"], f"must be square, got shape {M.shape}")
        C = sec.matrix("damping", rows=n, cols=n)
        K = sec.matrix("stiffness", rows=n, cols=n)
        shapes = sec.matrix("mode_shapes", rows=n, cols=3)
        span = sec.number("span", default=1.0, positive=True)
        sec.finish(ctx)
        return wrap(file, "structure", MatrixStructure, M, C, K, shapes.T[None], weights=[span])
    # typical-section
    m = sec.number("mass", positive=True)
    icg = sec.number("inertia_cg", positive=True)
    fz = sec.number("frequency_z_hz", positive=True)
    ft = sec.number("frequency_theta_hz", positive=True)
    zeta = sec.numbers("damping_ratio", length=2, damping=True, scalar_ok=True)
    offset = sec.number("offset", default=0.0)
    span = sec.number("span", default=1.0, positive=True)
    sec.finish(ctx)
    return wrap(file, "structure", typical_section, m, icg, fz, ft, zeta, offset=offset, span=span)


def _load_static(file, base, table):
    sec = Section(file, "aero.static", table)
    kind = sec.string("kind", choices=STATIC_KINDS)
    ctx = f" for kind = {kind!r}"
    if kind == "table":
        fname = sec.string("file")
        extrap = sec.string("extrapolation", default="error", choices=EXTRAPOLATION_POLICIES)
        bc = sec.string("bc_type", default="not-a-knot", choices=SPLINE_BC_TYPES)
        sec.finish(ctx)
        return read_static_csv(base / fname, extrapolation=extrap, bc_type=bc,
                               origin=f"from {file} [aero.static] file")
    if kind == "polynomial":
        rows = [sec.numbers(k) for k in ("CD", "CL", "CM")]
        sec.finish(ctx)
        p = max(r.size for r in rows)
        coeffs = np.zeros((3, p))
        for j, r in enumerate(rows):
            coeffs[j, : r.size] = r
        return wrap(file, "aero.static", PolynomialStaticCoefficients, coeffs)
    values = sec.numbers("values", length=3)
    slopes = sec.numbers("slopes", length=3)
    a0 = sec.number("alpha0_deg", default=0.0)
    sec.finish(ctx)
    return wrap(file, "aero.static", LinearStaticCoefficients, values, slopes, math.radians(a0))


def _load_fd(file, base, table):
    sec = Section(file, "aero.flutter_derivatives", table)
    kind = sec.string("kind", choices=FD_KINDS)
    if kind == "flat-plate":
        sec.finish(" for kind = 'flat-plate'")
        return FlatPlateDerivatives()
    fname = sec.string("file")
    convention = sec.string("convention", choices=FD_CONVENTIONS)
    x_kind = sec.string("x", default="vstar" if convention == "zasso" else "K", choices=("K", "vstar"))
    extrap = sec.string("extrapolation", default="error", choices=EXTRAPOLATION_POLICIES)
    bc = sec.string("bc_type", default="not-a-knot", choices=SPLINE_BC_TYPES)
    sec.finish(" for kind = 'table'")
    return read_flutter_derivatives_csv(base / fname, convention, x_kind=x_kind, extrapolation=extrap,
                                        bc_type=bc, origin=f"from {file} [aero.flutter_derivatives] file")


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
    fname = sec.string("file")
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
