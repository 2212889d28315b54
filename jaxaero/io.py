"""Case files (TOML + CSV), coefficient / flutter-derivative tables and simulation results.

A *case* is one TOML file plus optional CSV tables next to it.  It describes a deck (width, air
density, mean incidence), its structure, its aerodynamic data, the default force model, the wind and
the simulation settings.  Nothing is ever pickled: every number lives in a plain-text file a person can
read, diff and cite.  Embedded reference cases live in ``jaxaero/cases/`` (``list_cases()``); any other
``.toml`` file is loaded by path (``load_case("my_deck.toml")``).

Case file format
================

CSV paths are **relative to the TOML file**.  Units are SI; angles are in degrees in files (the key says
so: ``alpha0_deg``) and in radians inside the library.  Signs follow :mod:`jaxaero.conventions`:
``y`` along the wind, ``z`` up, ``θ`` nose-up; drag along wind, lift up, moment nose-up.  Unknown
sections or keys are errors (typos are caught), and so is every key that the chosen ``kind`` does not
use.

``[case]`` (required)
    ``name`` (string, default: the file stem), ``description`` (string, default ""),
    ``source`` (string, **required**: the citation of the data).

``[deck]`` (required)
    ``B`` deck width/chord in m (> 0, required); ``rho`` air density in kg/m³ (> 0, default 1.225);
    ``alpha0_deg`` mean angle of incidence of the wind on the deck in degrees (default 0).

``[structure]`` (required) — ``kind`` is one of:

    ``"section"``: uncoupled section model, one mode per DOF (:func:`jaxaero.structure.section_model`).
        ``dofs`` (string over ``y``, ``z``, ``t``; default ``"yzt"``); ``mass`` in kg/m (scalar, or one
        value per translational DOF in ``dofs`` order, e.g. ``[m_y, m_z]`` for ``"yzt"``); ``inertia``
        in kg·m²/m (required iff ``t`` in ``dofs``); ``frequency_hz`` (one per DOF, in ``dofs`` order);
        ``damping_ratio`` (scalar or one per DOF, in [0, 1)); ``span`` strip length in m (default 1, so
        masses and forces are per unit length).
    ``"modal"``: uncoupled modes (:class:`jaxaero.structure.ModalStructure`).  ``modal_mass``,
        ``frequency_hz``, ``damping_ratio`` (lists of n_modes; damping may be a scalar) and either
        ``mode_shapes = [[y, z, θ], ...]`` (one triple per mode, a single node of strip length
        ``span``, default 1 m) or ``mode_shapes_file = "modes.csv"`` with columns
        ``x, y1, z1, theta1, y2, z2, theta2, ...`` (x = node span coordinate in m, strictly increasing;
        strip weights by the trapezoid rule, :func:`jaxaero.structure.span_model`).
    ``"matrix"``: full generalised matrices (:class:`jaxaero.structure.MatrixStructure`).  ``mass``,
        ``damping``, ``stiffness`` (n × n lists of lists), ``mode_shapes = [[y, z, θ], ...]`` (one per
        generalised coordinate, single node), ``span`` (default 1).
    ``"typical-section"``: two-DOF (z, θ) section with the mass centre ``offset`` m downstream of the
        rotation axis (:func:`jaxaero.structure.typical_section`).  ``mass`` (kg/m), ``inertia_cg``
        (kg·m²/m about the mass centre), ``frequency_z_hz``, ``frequency_theta_hz``, ``damping_ratio``
        (scalar or [ζ_z, ζ_θ]), ``offset`` (m, default 0), ``span`` (default 1).

``[aero.static]`` (required) — static coefficients C_D, C_L, C_M (forces over ½ρU²B, moment over
½ρU²B²); ``kind`` is one of:

    ``"table"``: ``file`` = CSV with columns ``alpha_deg, CD, CL, CM`` (alpha strictly increasing),
        C² cubic spline (:class:`jaxaero.aero.static.TabulatedStaticCoefficients`);
        ``extrapolation`` = ``"error"`` (default) | ``"clamp"`` | ``"linear"``;
        ``bc_type`` = ``"not-a-knot"`` (default) | ``"natural"``.
    ``"polynomial"``: ``CD``, ``CL``, ``CM`` = lists of coefficients of ascending powers of α in rad
        (lengths may differ; missing high powers are zero).
    ``"linear"``: ``values = [CD, CL, CM]`` at ``alpha0_deg`` (default 0; the linearisation angle, not
        the deck incidence), ``slopes = [CD', CL', CM']`` per rad.

``[aero.flutter_derivatives]`` (optional) — ``kind`` is ``"flat-plate"`` (Theodorsen, no other keys)
or ``"table"``: ``file`` = CSV with column ``x`` and the 18 names of
:func:`jaxaero.conventions.fd_names` for the ``convention`` (``P1*..P6*, H1*..H6*, A1*..A6*`` for
``"scanlan-up"`` and ``"simiu-scanlan"``; ``p1*.., h1*.., a1*..`` for ``"zasso"``); ``convention``
(required: ``"scanlan-up"``, ``"simiu-scanlan"`` or ``"zasso"``); ``x`` = ``"K"`` (K = Bω/U) or
``"vstar"`` (V* = U/(fB)); default ``"vstar"`` for zasso, ``"K"`` otherwise; the x column must be
strictly increasing; ``extrapolation``, ``bc_type`` as above.  Values are converted exactly to the
canonical scanlan-up convention on read.

``[model]`` (optional) — ``name`` = ``"ST"`` | ``"LST"`` | ``"QS"`` | ``"LQS"`` (default ``"QS"``, K17
eqs. 2–6) or ``"LU"``; ``aero_centre = [m_D, m_L, m_M]`` in chords downstream of the rotation axis
(default 0; quasi-steady family only, an error for LU).  ``"LU"`` (linear unsteady, K17 eqs. 7–8, M25 eqs. 5–8) needs
``[aero.flutter_derivatives]``: a Roger RFA with ``n_lags`` shared lag poles (integer ≥ 1, default 3;
key valid only for LU) is fitted by variable projection
(:func:`identification.rational.fit_flutter_derivatives`) to the FDs over the table's K range (a
flat plate: K ∈ [0.05, 5]) when the force model is first built, and the model is
:class:`jaxaero.forces.unsteady.LinearUnsteady` (self-excited forces through lag states, LQS
buffeting and static forces from ``[aero.static]`` at ``alpha0_deg``, unit admittance).

``[wind]`` (optional; default steady wind with the speed given at run time) — ``U`` mean speed in m/s
(required), ``kind`` is one of:

    ``"steady"`` (default): no fluctuations.
    ``"harmonic"``: ``frequency_hz`` (scalar or list); vertical amplitude as ``w_angle_deg``
        (w = U tan(angle), scales with U) **or** ``w_amplitude`` (m/s); ``u_amplitude`` (m/s);
        ``u_phase_deg``, ``w_phase_deg`` (degrees); each scalar or one per frequency; components are
        ``a cos(2π f t + φ)``.
    ``"timeseries"``: ``file`` = CSV with columns ``t`` (s, uniform, starting at 0) and any of
        ``u, v, w`` (m/s; missing components are zero), linearly interpolated; runs longer than the
        record are errors.

``[simulation]`` (optional) — ``dt`` time step (s, > 0), ``duration`` (s, > 0), ``initial_eta`` (one
value per generalised coordinate, default 0), ``save_every`` (int ≥ 1, default 1).  The number of steps
is ``round(duration/dt)``, raised to a multiple of ``save_every``.

CSV files
=========
Comma separated, first non-comment line is the header, lines starting with ``#`` are comments (use them
for provenance), blank lines are ignored, every cell must be a finite number.  Unknown or missing
columns are errors.

Errors
======
Every problem is a ``ValueError`` whose message starts with the file name and names the field and the
offending value, e.g. ``deck.toml: [structure] frequency_hz = [0.1, -0.3]: must be > 0 (entry 1 is
-0.3)`` or ``static.csv (from deck.toml [aero.static] file): column 'CL', line 7: 'nan' is not a finite
number``.

Results
=======
:func:`write_result_csv` writes a coupled run as CSV with columns ``t, eta_1 … eta_n, y, z, theta, D,
L, M`` (section displacements and forces per unit length at node 0); :func:`read_result_csv` reads it
back; :func:`result_summary` gives RMS (root mean square about zero) and maximum absolute values.
"""

from __future__ import annotations

import csv
import dataclasses
import importlib.resources
import math
import os
import pathlib
import sys
from typing import Any

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = [
    "Case",
    "WindSpec",
    "SimulationSpec",
    "load_case",
    "list_cases",
    "embedded_case_path",
    "read_csv_columns",
    "read_static_csv",
    "write_static_csv",
    "read_flutter_derivatives_csv",
    "write_flutter_derivatives_csv",
    "write_result_csv",
    "read_result_csv",
    "result_summary",
    "result_columns",
    "RESULT_QUANTITIES",
]

STRUCTURE_KINDS = ("section", "modal", "matrix", "typical-section")
STATIC_KINDS = ("table", "polynomial", "linear")
FD_KINDS = ("flat-plate", "table")
WIND_KINDS = ("steady", "harmonic", "timeseries")
MODEL_NAMES = ("ST", "LST", "QS", "LQS", "LU")
FREQUENCY_MODELS = ("CQS", "MQS", "MBM", "CMBM")  # built at run time for one mean speed (need FDs)
LU_DEFAULT_LAGS = 3
LU_FLAT_PLATE_K = (0.05, 5.0)  # K range of the RFA fit for flat-plate FDs (no table)
TOP_LEVEL = ("case", "deck", "structure", "aero", "model", "wind", "simulation")
RESULT_QUANTITIES = ("y", "z", "theta")

_REQUIRED = object()


# ---------------------------------------------------------------------------------------------
# Reading TOML sections with clear messages
# ---------------------------------------------------------------------------------------------


def _fmt(value) -> str:
    return repr(value)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


class _Section:
    """One TOML table being read: remembers the keys it was asked for, to reject unknown ones."""

    def __init__(self, file: str, name: str, table):
        self.file = file
        self.name = name
        if not isinstance(table, dict):
            raise ValueError(f"{file}: [{name}] = {_fmt(table)}: expected a table (section)")
        self.table = table
        self.known: list[str] = []

    def fail(self, key, value, problem) -> None:
        raise ValueError(f"{self.file}: [{self.name}] {key} = {_fmt(value)}: {problem}")

    def has(self, key) -> bool:
        if key not in self.known:
            self.known.append(key)
        return key in self.table

    def raw(self, key, default=_REQUIRED):
        self.has(key)
        if key not in self.table:
            if default is _REQUIRED:
                raise ValueError(f"{self.file}: [{self.name}] {key}: required field is missing")
            return default
        return self.table[key]

    def string(self, key, default=_REQUIRED, choices=None) -> str:
        v = self.raw(key, default)
        if v is default and default is not _REQUIRED:
            return v
        if not isinstance(v, str):
            self.fail(key, v, f"expected a string, got {type(v).__name__}")
        if choices is not None and v not in choices:
            self.fail(key, v, f"unknown value; valid: {', '.join(map(repr, choices))}")
        return v

    def number(self, key, default=_REQUIRED, positive=False, nonneg=False) -> float:
        v = self.raw(key, default)
        if v is default and default is not _REQUIRED:
            return v
        if not _is_number(v):
            self.fail(key, v, f"expected a number, got {type(v).__name__}")
        v = float(v)
        self._check_values(key, v, [v], positive, nonneg)
        return v

    def integer(self, key, default=_REQUIRED, minimum=None) -> int:
        v = self.raw(key, default)
        if v is default and default is not _REQUIRED:
            return v
        if not isinstance(v, int) or isinstance(v, bool):
            self.fail(key, v, f"expected an integer, got {type(v).__name__}")
        if minimum is not None and v < minimum:
            self.fail(key, v, f"must be >= {minimum}")
        return v

    def numbers(self, key, default=_REQUIRED, length=None, positive=False, nonneg=False, damping=False,
                scalar_ok=False) -> np.ndarray:
        """A list of numbers (or a scalar when ``scalar_ok``, broadcast to ``length``)."""
        v = self.raw(key, default)
        if v is default and default is not _REQUIRED:
            return v
        if scalar_ok and _is_number(v):
            vals = [float(v)] * (length if length is not None else 1)
        else:
            if not isinstance(v, list) or not v or not all(_is_number(x) for x in v):
                self.fail(key, v, "expected a non-empty list of numbers" + (" or a number" if scalar_ok else ""))
            vals = [float(x) for x in v]
            if length is not None and len(vals) != length:
                self.fail(key, v, f"expected {length} value(s), got {len(vals)}")
        self._check_values(key, v, vals, positive, nonneg, damping)
        return np.asarray(vals, dtype=float)

    def matrix(self, key, rows=None, cols=None) -> np.ndarray:
        v = self.raw(key)
        ok = isinstance(v, list) and v and all(isinstance(r, list) and r for r in v)
        ok = ok and all(_is_number(x) for r in v for x in r)
        if not ok:
            self.fail(key, v, "expected a list of lists of numbers (a matrix)")
        if len({len(r) for r in v}) != 1:
            self.fail(key, v, "rows have different lengths")
        a = np.asarray(v, dtype=float)
        if (rows is not None and a.shape[0] != rows) or (cols is not None and a.shape[1] != cols):
            self.fail(key, v, f"expected shape ({rows or 'n'}, {cols or 'n'}), got {a.shape}")
        self._check_values(key, v, a.ravel().tolist(), False, False)
        return a

    def _check_values(self, key, shown, vals, positive, nonneg, damping=False):
        for i, x in enumerate(vals):
            where = f" (entry {i} is {x!r})" if len(vals) > 1 or isinstance(shown, list) else ""
            if not math.isfinite(x):
                self.fail(key, shown, f"must be finite{where}")
            if positive and not x > 0:
                self.fail(key, shown, f"must be > 0{where}")
            if nonneg and not x >= 0:
                self.fail(key, shown, f"must be >= 0{where}")
            if damping and not (0 <= x < 1):
                self.fail(key, shown, f"damping ratio must be in [0, 1){where}")

    def finish(self, context="") -> None:
        unknown = [k for k in self.table if k not in self.known]
        if unknown:
            raise ValueError(
                f"{self.file}: [{self.name}] {unknown[0]} = {_fmt(self.table[unknown[0]])}: unknown key"
                f"{context}; valid keys here: {', '.join(self.known)}"
            )


def _wrap(file, section, fn, *args, **kwargs):
    """Call a library constructor, prefixing its ValueError with the file and section."""
    try:
        return fn(*args, **kwargs)
    except ValueError as e:
        raise ValueError(f"{file}: [{section}]: {e}") from None


# ---------------------------------------------------------------------------------------------
# CSV tables
# ---------------------------------------------------------------------------------------------


def read_csv_columns(path, required, optional=(), origin: str = "") -> dict[str, np.ndarray]:
    """Read a numeric CSV file (see module docstring) into ``{column: float array}``.

    ``required`` columns must be present, ``optional`` ones may be; any other column is an error.
    ``origin`` (e.g. ``"from case.toml [aero.static] file"``) is added to error messages.
    """
    path = pathlib.Path(path)
    label = f"{path.name}" + (f" ({origin})" if origin else "")
    if not path.is_file():
        raise ValueError(f"{label}: file not found: {str(path)!r}")
    header = None
    rows: list[tuple[int, list[str]]] = []
    with open(path, newline="", encoding="utf-8") as fh:
        for lineno, row in enumerate(csv.reader(fh), start=1):
            cells = [c.strip() for c in row]
            if not cells or all(c == "" for c in cells) or cells[0].startswith("#"):
                continue
            if header is None:
                header = cells
                continue
            rows.append((lineno, cells))
    if header is None:
        raise ValueError(f"{label}: no header line found in {str(path)!r}")
    if len(set(header)) != len(header):
        dup = next(h for h in header if header.count(h) > 1)
        raise ValueError(f"{label}: column {dup!r} appears more than once")
    allowed = list(required) + list(optional)
    for h in header:
        if h not in allowed:
            raise ValueError(f"{label}: unknown column {h!r}; expected columns: {', '.join(allowed)}")
    for r in required:
        if r not in header:
            raise ValueError(f"{label}: required column {r!r} is missing (header: {', '.join(header)})")
    if not rows:
        raise ValueError(f"{label}: no data rows")
    data = {h: np.empty(len(rows)) for h in header}
    for k, (lineno, cells) in enumerate(rows):
        if len(cells) != len(header):
            raise ValueError(
                f"{label}: line {lineno}: expected {len(header)} cells, got {len(cells)}: {','.join(cells)!r}"
            )
        for h, c in zip(header, cells):
            try:
                x = float(c)
            except ValueError:
                x = math.nan
            if not math.isfinite(x):
                raise ValueError(f"{label}: column {h!r}, line {lineno}: {c!r} is not a finite number")
            data[h][k] = x
    return data


def _check_increasing(label, name, x):
    d = np.diff(x)
    if (d <= 0).any():
        i = int(np.argmax(d <= 0))
        raise ValueError(
            f"{label}: column {name!r} must be strictly increasing; value {x[i + 1]!r} (row {i + 2}) "
            f"follows {x[i]!r} (row {i + 1})"
        )


def _label(path, origin):
    return f"{pathlib.Path(path).name}" + (f" ({origin})" if origin else "")


def read_static_csv(path, extrapolation="error", bc_type="not-a-knot", origin=""):
    """Static coefficients from a CSV with columns ``alpha_deg, CD, CL, CM``
    → :class:`jaxaero.aero.static.TabulatedStaticCoefficients` (α converted to rad)."""
    from .aero.static import TabulatedStaticCoefficients

    cols = read_csv_columns(path, ("alpha_deg", "CD", "CL", "CM"), origin=origin)
    label = _label(path, origin)
    if cols["alpha_deg"].size < 2:
        raise ValueError(f"{label}: column 'alpha_deg' needs at least 2 rows, got {cols['alpha_deg'].size}")
    _check_increasing(label, "alpha_deg", cols["alpha_deg"])
    try:
        return TabulatedStaticCoefficients.from_degrees(
            cols["alpha_deg"], cols["CD"], cols["CL"], cols["CM"], extrapolation=extrapolation, bc_type=bc_type
        )
    except ValueError as e:
        raise ValueError(f"{label}: {e}") from None


def write_static_csv(path, alpha_deg, values, comment: str | None = None) -> None:
    """Write a static-coefficient table: ``alpha_deg`` (n,), ``values`` (n, 3) = (C_D, C_L, C_M)."""
    alpha_deg = np.asarray(alpha_deg, dtype=float)
    values = np.asarray(values, dtype=float)
    if values.shape != (alpha_deg.size, 3):
        raise ValueError(f"values: expected shape ({alpha_deg.size}, 3), got {values.shape}")
    _write_table(path, ["alpha_deg", "CD", "CL", "CM"], np.column_stack([alpha_deg, values]), comment)


def read_flutter_derivatives_csv(path, convention, x_kind=None, extrapolation="error", bc_type="not-a-knot",
                                 origin=""):
    """Flutter derivatives from a CSV with column ``x`` and the 18 ``fd_names(convention)`` columns →
    :class:`jaxaero.aero.derivatives.TabulatedFlutterDerivatives` (converted exactly to scanlan-up)."""
    from .aero.derivatives import TabulatedFlutterDerivatives
    from .conventions import fd_names

    names = fd_names(convention)
    cols = read_csv_columns(path, ["x", *names], origin=origin)
    label = _label(path, origin)
    if cols["x"].size < 2:
        raise ValueError(f"{label}: column 'x' needs at least 2 rows, got {cols['x'].size}")
    _check_increasing(label, "x", cols["x"])
    values = np.stack([cols[n] for n in names], axis=-1).reshape(-1, 3, 6)
    try:
        return TabulatedFlutterDerivatives.from_table(
            cols["x"], values, convention, x_kind=x_kind, extrapolation=extrapolation, bc_type=bc_type
        )
    except ValueError as e:
        raise ValueError(f"{label}: {e}") from None


def write_flutter_derivatives_csv(path, x, values, convention="scanlan-up", comment: str | None = None) -> None:
    """Write a flutter-derivative table: ``x`` (n,) (K or V*), ``values`` (n, 3, 6) in ``convention``."""
    from .conventions import fd_names

    x = np.asarray(x, dtype=float)
    values = np.asarray(values, dtype=float)
    if values.shape != (x.size, 3, 6):
        raise ValueError(f"values: expected shape ({x.size}, 3, 6), got {values.shape}")
    _write_table(path, ["x", *fd_names(convention)], np.column_stack([x, values.reshape(x.size, 18)]), comment)


def _write_table(path, header, data, comment=None) -> None:
    with open(path, "w", newline="", encoding="utf-8") as fh:
        if comment:
            for line in comment.splitlines():
                fh.write(f"# {line}\n")
        w = csv.writer(fh)
        w.writerow(header)
        for row in np.asarray(data):
            w.writerow([repr(float(v)) for v in row])


# ---------------------------------------------------------------------------------------------
# Case specification
# ---------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class WindSpec:
    """Wind of a case.  ``kind`` ∈ {"steady", "harmonic", "timeseries"}; ``U`` mean speed (m/s).

    Harmonic: ``frequency_hz``, ``u_amplitude`` (m/s), ``w_amplitude`` (m/s) or ``w_angle_deg``
    (w = U tan(angle), scales with U), ``u_phase_deg``, ``w_phase_deg`` (tuples, one per frequency).
    Time series: ``dt`` (s) and ``u``, ``v``, ``w`` sample arrays (m/s) at t = k·dt.
    """

    kind: str
    U: float
    frequency_hz: tuple = ()
    u_amplitude: tuple = ()
    w_amplitude: tuple | None = None
    w_angle_deg: tuple | None = None
    u_phase_deg: tuple = ()
    w_phase_deg: tuple = ()
    dt: float | None = None
    u: Any = None
    v: Any = None
    w: Any = None

    def build(self, U=None):
        """The :mod:`jaxaero.wind` object at mean speed ``U`` (default: the case's)."""
        from .wind.deterministic import HarmonicWind, SteadyWind, TimeSeriesWind

        U = self.U if U is None else float(U)
        if self.kind == "steady":
            return SteadyWind(U)
        if self.kind == "harmonic":
            f = np.asarray(self.frequency_hz)
            if self.w_angle_deg is not None:
                w_amp = U * np.tan(np.deg2rad(np.asarray(self.w_angle_deg)))
            else:
                w_amp = np.asarray(self.w_amplitude)
            return HarmonicWind(U, f, u_amplitude=np.asarray(self.u_amplitude), w_amplitude=w_amp,
                                u_phase=np.deg2rad(np.asarray(self.u_phase_deg)),
                                w_phase=np.deg2rad(np.asarray(self.w_phase_deg)))
        return TimeSeriesWind(U, self.dt, u=self.u, v=self.v, w=self.w)


@dataclasses.dataclass(frozen=True)
class SimulationSpec:
    """Default time-integration settings: ``dt`` (s), ``duration`` (s), ``initial_eta`` (tuple or
    None), ``save_every`` (int)."""

    dt: float
    duration: float
    initial_eta: tuple | None = None
    save_every: int = 1


@dataclasses.dataclass(frozen=True, eq=False)
class Case:
    """A loaded case: deck data, structure, aerodynamic data, default model, wind and simulation.

    Fields: ``name``, ``description``, ``source`` (citation); ``B`` (m), ``rho`` (kg/m³), ``alpha0``
    (mean incidence, rad); ``structure`` (a :class:`jaxaero.structure.AbstractStructure`);
    ``static_coefficients`` (:class:`jaxaero.aero.static.AbstractStaticCoefficients`);
    ``flutter_derivatives`` (:class:`jaxaero.aero.derivatives.AbstractFlutterDerivatives` or None);
    ``model_name`` ("ST" | "LST" | "QS" | "LQS" | "LU"); ``aero_centre`` (m_D, m_L, m_M) in chords;
    ``wind_spec`` (:class:`WindSpec` or None); ``simulation`` (:class:`SimulationSpec` or None);
    ``path`` (the TOML file); ``n_lags`` (lag poles of the LU model's RFA, default 3).
    """

    name: str
    description: str
    source: str
    B: float
    rho: float
    alpha0: float
    structure: Any
    static_coefficients: Any
    flutter_derivatives: Any
    model_name: str
    aero_centre: tuple
    wind_spec: WindSpec | None
    simulation: SimulationSpec | None
    path: pathlib.Path | None
    n_lags: int = LU_DEFAULT_LAGS
    _cache: dict = dataclasses.field(default_factory=dict, repr=False, compare=False)

    @property
    def alpha0_deg(self) -> float:
        return math.degrees(self.alpha0)

    @property
    def U(self) -> float | None:
        """The case's mean wind speed (m/s), or None when the file has no [wind]."""
        return None if self.wind_spec is None else self.wind_spec.U

    def force_model(self, name: str | None = None, U: float | None = None):
        """The force model ``name`` (default: the case's).

        * ST/LST/QS/LQS: built from the case's static coefficients, B, ρ, α0 and aerodynamic centre
          (:func:`jaxaero.forces.quasi_steady.make_model`).
        * LU: :class:`jaxaero.forces.unsteady.LinearUnsteady` with the RFA of :meth:`rational_fit`
          (self-excited forces) and the static coefficients at α0 (static + LQS buffeting forces).
        * The frequency-independent K17 models, which need the flutter derivatives and the mean speed
          ``U`` (default: the case's): CQS — the nonlinear corrected QS model (K*, m_j from the FDs at
          the reduced frequency of the mean of the structure's natural frequencies, K17's (f_h + f_α)/2);
          MQS — least-squares MQS over the FDs' K range; MBM / CMBM — mode-by-mode FDs frozen at the
          still-air / complex in-wind modes (section cases).  MQS, MBM and CMBM carry self-excited forces
          only, so they are returned as :class:`jaxaero.forces.base.SumOfForces` with the LST static and
          buffeting forces (as in K17).
        """
        name = (name or self.model_name).upper()
        if name == "LU":
            from .forces.unsteady import LinearUnsteady

            return LinearUnsteady(self.rational_fit().to_rfa(), self.B, self.rho,
                                  coefficients=self.static_coefficients, alpha0=self.alpha0)
        if name in FREQUENCY_MODELS:
            return self._frequency_model(name, U)
        if name not in MODEL_NAMES:
            raise ValueError(f"model {name!r}: unknown; valid: {', '.join(MODEL_NAMES + FREQUENCY_MODELS)}")
        from .forces.quasi_steady import make_model

        return make_model(name, self.static_coefficients, self.B, rho=self.rho,
                          alpha0=self.alpha0, aero_centre=self.aero_centre)

    def _frequency_model(self, name, U):
        where = self.path.name if self.path is not None else f"case {self.name!r}"
        if self.flutter_derivatives is None:
            raise ValueError(f"{where}: model {name!r} needs flutter derivatives; add an [aero.flutter_derivatives] section")
        U = self.U if U is None else U
        if U is None or not float(U) > 0:
            raise ValueError(f"{where}: model {name!r} is built for one mean speed: give U > 0 (got {U!r})")
        U = float(U)
        from .forces.base import SumOfForces
        from .forces.quasi_steady import LinearSteady

        st = self.structure
        f = np.asarray(st.natural_frequencies_hz())
        if name == "CQS":
            from .forces.corrected import corrected_quasi_steady

            K = 2 * np.pi * float(np.mean(f)) * self.B / U
            fd = np.asarray(self.flutter_derivatives(K))
            return corrected_quasi_steady(self.static_coefficients, fd, K, self.B, self.rho, self.alpha0, linear=False)
        if name == "MQS":
            from .forces.corrected import mqs_least_squares

            K = self.rfa_K()
            se = mqs_least_squares(K, np.asarray(self.flutter_derivatives(K)), self.B, self.rho)
        else:
            if st.n_nodes != 1:
                raise ValueError(f"{where}: model {name!r} needs a one-node (section) structure, got {st.n_nodes} nodes")
            if name == "MBM":
                from .forces.unsteady import mode_by_mode

                # each section DOF takes the still-air frequency of the mode that moves it most
                phi = np.abs(np.asarray(st.mode_shapes)[0])  # (3, modes)
                f_dof = np.where(phi.max(axis=1) > 0, f[np.argmax(phi, axis=1)], 1.0)
                se = mode_by_mode(self.flutter_derivatives, U, f_dof, self.B, self.rho, coupled=False)
            else:
                from .flutter import DerivativeSystem
                from .forces.unsteady import complex_mode_by_mode

                se = complex_mode_by_mode(DerivativeSystem(st, self.flutter_derivatives, self.B, self.rho), U)
        lst = LinearSteady(self.static_coefficients, self.B, rho=self.rho, alpha0=self.alpha0)
        return SumOfForces(se, lst)

    def rfa_K(self) -> np.ndarray:
        """Reduced frequencies K = Bω/U at which the LU model's RFA is fitted: the knots of a tabulated
        FD set (its K range), else 60 log-spaced points in ``LU_FLAT_PLATE_K``."""
        from .aero.derivatives import TabulatedFlutterDerivatives

        fd = self.flutter_derivatives
        if isinstance(fd, TabulatedFlutterDerivatives):
            return np.asarray(fd.K, dtype=float)
        return np.geomspace(*LU_FLAT_PLATE_K, 60)

    def rational_fit(self, n_lags: int | None = None, **kwargs):
        """Roger RFA (``n_lags`` shared lag poles, default the case's ``n_lags``) fitted to the case's
        flutter derivatives at :meth:`rfa_K` by variable projection
        (:func:`identification.rational.fit_flutter_derivatives`; ``kwargs`` passed on).  Returns the
        :class:`identification.rational.RationalFit` (``.to_rfa()`` gives the RFA); cached per
        (n_lags, kwargs)."""
        n_lags = self.n_lags if n_lags is None else n_lags
        if isinstance(n_lags, bool) or not isinstance(n_lags, (int, np.integer)) or n_lags < 1:
            raise ValueError(f"case {self.name!r}: n_lags = {n_lags!r}: must be an integer >= 1")
        if self.flutter_derivatives is None:
            where = self.path.name if self.path is not None else f"case {self.name!r}"
            raise ValueError(f"{where}: [model] name = 'LU': the LU model needs flutter derivatives; add an "
                             "[aero.flutter_derivatives] section (its Roger RFA is fitted to them)")
        key = (int(n_lags), tuple(sorted((k, repr(v)) for k, v in kwargs.items())))
        if key not in self._cache:
            from identification.rational import fit_flutter_derivatives

            K = self.rfa_K()
            fd = np.asarray(self.flutter_derivatives(K), dtype=float)
            self._cache[key] = fit_flutter_derivatives(K, fd, int(n_lags), **kwargs)
        return self._cache[key]

    def wind(self, U=None):
        """The case's wind at mean speed ``U`` (default: the case's).  A case without [wind] gives a
        steady wind and needs ``U``."""
        if self.wind_spec is None:
            if U is None:
                raise ValueError(f"case {self.name!r} has no [wind] section: give U")
            from .wind.deterministic import SteadyWind

            return SteadyWind(float(U))
        return self.wind_spec.build(U)

    def n_steps(self, duration=None, dt=None, save_every=None) -> tuple[int, float, int]:
        """(n_steps, dt, save_every) for a run: round(duration/dt) raised to a multiple of save_every."""
        sim = self.simulation
        dt = dt if dt is not None else (sim.dt if sim else None)
        duration = duration if duration is not None else (sim.duration if sim else None)
        save_every = save_every if save_every is not None else (sim.save_every if sim else 1)
        if dt is None or duration is None:
            raise ValueError(f"case {self.name!r} has no [simulation] section: give dt and duration")
        if not (float(dt) > 0) or not math.isfinite(float(dt)):
            raise ValueError(f"dt must be > 0 (s), got {dt!r}")
        if not (float(duration) > 0) or not math.isfinite(float(duration)):
            raise ValueError(f"duration must be > 0 (s), got {duration!r}")
        if not isinstance(save_every, int) or save_every < 1:
            raise ValueError(f"save_every must be an int >= 1, got {save_every!r}")
        n = max(1, int(round(float(duration) / float(dt))))
        n = -(-n // save_every) * save_every
        return n, float(dt), save_every

    def run(self, model=None, U=None, duration=None, dt=None, save_every=None, eta0=None, **kwargs):
        """Coupled run with :func:`jaxaero.simulate.simulate`.

        Args:
            model: a model name ("QS", …), a force-model object, or None for the case's model.
            U: mean wind speed (m/s; default the case's).  duration, dt (s), save_every: override
                [simulation].  eta0: initial generalised displacements (default ``initial_eta``).
            kwargs: passed to ``simulate`` (``eta_dot0``, ``divergence_limit``).
        Returns:
            :class:`jaxaero.simulate.SimulationResult`.
        """
        from .simulate import simulate

        if model is None or isinstance(model, str):
            model = self.force_model(model)
        n, dt, save_every = self.n_steps(duration, dt, save_every)
        if eta0 is None and self.simulation is not None and self.simulation.initial_eta is not None:
            eta0 = np.asarray(self.simulation.initial_eta)
        return simulate(self.structure, model, self.wind(U), dt=dt, n_steps=n, eta0=eta0,
                        save_every=save_every, **kwargs)


# ---------------------------------------------------------------------------------------------
# Loading
# ---------------------------------------------------------------------------------------------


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

    sec = _Section(file, "case", data["case"])
    name = sec.string("name", default=path.stem)
    description = sec.string("description", default="")
    source = sec.string("source")
    sec.finish()

    sec = _Section(file, "deck", data["deck"])
    B = sec.number("B", positive=True)
    rho = sec.number("rho", default=1.225, positive=True)
    alpha0_deg = sec.number("alpha0_deg", default=0.0)
    sec.finish()

    structure = _load_structure(file, base, data["structure"])

    aero = data["aero"]
    if not isinstance(aero, dict):
        raise ValueError(f"{file}: [aero] = {_fmt(aero)}: expected a table")
    for key in aero:
        if key not in ("static", "flutter_derivatives"):
            raise ValueError(f"{file}: [aero.{key}]: unknown section; valid: [aero.static], [aero.flutter_derivatives]")
    if "static" not in aero:
        raise ValueError(f"{file}: [aero.static]: required section is missing")
    static = _load_static(file, base, aero["static"])
    fd = _load_fd(file, base, aero["flutter_derivatives"]) if "flutter_derivatives" in aero else None

    sec = _Section(file, "model", data.get("model", {}))
    model_name = sec.string("name", default="QS")
    if model_name.upper() not in MODEL_NAMES:
        sec.fail("name", model_name, f"unknown model; valid: {', '.join(map(repr, MODEL_NAMES))}")
    model_name = model_name.upper()
    ac = sec.numbers("aero_centre", default=None, length=3) if model_name != "LU" else None
    aero_centre = (0.0, 0.0, 0.0) if ac is None else tuple(float(x) for x in ac)
    n_lags = LU_DEFAULT_LAGS
    if model_name == "LU":
        n_lags = sec.integer("n_lags", default=LU_DEFAULT_LAGS, minimum=1)
        if fd is None:
            sec.fail("name", "LU", "the LU model needs flutter derivatives: add an [aero.flutter_derivatives] "
                     "section (its Roger RFA is fitted to them)")
    sec.finish(f" for name = {model_name!r}")

    wind = _load_wind(file, base, data["wind"]) if "wind" in data else None
    sim = _load_simulation(file, data["simulation"], structure.n_modes) if "simulation" in data else None

    case = Case(name, description, source, B, rho, math.radians(alpha0_deg), structure, static, fd,
                model_name, aero_centre, wind, sim, path, n_lags=n_lags)
    # build the force model once so that its own validation runs with the file name attached (LU: its
    # RFA is fitted lazily, on the first force_model("LU") call, so loading stays fast)
    if model_name != "LU":
        _wrap(file, "model", case.force_model)
    return case


def _load_structure(file, base, table):
    from .structure import MatrixStructure, ModalStructure, section_model, span_model, typical_section

    sec = _Section(file, "structure", table)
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
        return _wrap(file, "structure", section_model, np.asarray(masses), inertia, freq, zeta, dofs=dofs, span=span)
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
            return _wrap(file, "structure", ModalStructure, mm, freq, zeta, shapes.T[None], weights=[span])
        fname = sec.string("mode_shapes_file")
        sec.finish(ctx)
        cols = [f"{c}{i + 1}" for i in range(n) for c in ("y", "z", "theta")]
        data = read_csv_columns(base / fname, ["x", *cols], origin=f"from {file} [structure] mode_shapes_file")
        label = _label(base / fname, f"from {file} [structure] mode_shapes_file")
        if data["x"].size < 2:
            raise ValueError(f"{label}: column 'x' needs at least 2 nodes, got {data['x'].size}")
        _check_increasing(label, "x", data["x"])
        shapes = np.stack([np.stack([data[f"{c}{i + 1}"] for c in ("y", "z", "theta")], axis=-1)
                           for i in range(n)], axis=-1)  # (nodes, 3, modes)
        return _wrap(file, "structure", span_model, mm, freq, zeta, shapes, data["x"])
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
        return _wrap(file, "structure", MatrixStructure, M, C, K, shapes.T[None], weights=[span])
    # typical-section
    m = sec.number("mass", positive=True)
    icg = sec.number("inertia_cg", positive=True)
    fz = sec.number("frequency_z_hz", positive=True)
    ft = sec.number("frequency_theta_hz", positive=True)
    zeta = sec.numbers("damping_ratio", length=2, damping=True, scalar_ok=True)
    offset = sec.number("offset", default=0.0)
    span = sec.number("span", default=1.0, positive=True)
    sec.finish(ctx)
    return _wrap(file, "structure", typical_section, m, icg, fz, ft, zeta, offset=offset, span=span)


def _load_static(file, base, table):
    from .aero.special import EXTRAPOLATION_POLICIES, SPLINE_BC_TYPES
    from .aero.static import LinearStaticCoefficients, PolynomialStaticCoefficients

    sec = _Section(file, "aero.static", table)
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
        return _wrap(file, "aero.static", PolynomialStaticCoefficients, coeffs)
    values = sec.numbers("values", length=3)
    slopes = sec.numbers("slopes", length=3)
    a0 = sec.number("alpha0_deg", default=0.0)
    sec.finish(ctx)
    return _wrap(file, "aero.static", LinearStaticCoefficients, values, slopes, math.radians(a0))


def _load_fd(file, base, table):
    from .aero.derivatives import FlatPlateDerivatives
    from .aero.special import EXTRAPOLATION_POLICIES, SPLINE_BC_TYPES
    from .conventions import FD_CONVENTIONS

    sec = _Section(file, "aero.flutter_derivatives", table)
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
    sec = _Section(file, "wind", table)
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
    label = _label(base / fname, origin)
    cols = read_csv_columns(base / fname, ("t",), ("u", "v", "w"), origin=origin)
    tt = cols["t"]
    if tt.size < 2:
        raise ValueError(f"{label}: column 't' needs at least 2 samples, got {tt.size}")
    if not any(c in cols for c in ("u", "v", "w")):
        raise ValueError(f"{label}: give at least one of the columns 'u', 'v', 'w'")
    dt = float(tt[1] - tt[0])
    if abs(tt[0]) > 1e-9 * max(abs(dt), 1.0):
        raise ValueError(f"{label}: column 't' must start at 0, got {tt[0]!r}")
    if not dt > 0:
        raise ValueError(f"{label}: column 't' must be increasing, got {tt[0]!r} then {tt[1]!r}")
    dev = np.abs(tt - dt * np.arange(tt.size))
    if dev.max() > 1e-6 * dt:
        i = int(np.argmax(dev))
        raise ValueError(f"{label}: column 't' must be uniformly spaced (dt = {dt!r}); t = {tt[i]!r} at row {i + 1}")
    zeros = np.zeros(tt.size)
    return WindSpec("timeseries", U, dt=dt, u=cols.get("u", zeros), v=cols.get("v", zeros), w=cols.get("w", zeros))


def _load_simulation(file, table, n_modes):
    sec = _Section(file, "simulation", table)
    dt = sec.number("dt", positive=True)
    duration = sec.number("duration", positive=True)
    eta0 = sec.numbers("initial_eta", default=None, length=n_modes)
    save_every = sec.integer("save_every", default=1, minimum=1)
    sec.finish()
    return SimulationSpec(dt, duration, None if eta0 is None else tuple(float(x) for x in eta0), save_every)


# ---------------------------------------------------------------------------------------------
# Results
# ---------------------------------------------------------------------------------------------


def result_columns(result, node: int = 0) -> tuple[list[str], np.ndarray]:
    """Header and (n_save, n_cols) array of a :class:`~jaxaero.simulate.SimulationResult`:
    ``t, eta_1 … eta_n, y, z, theta, D, L, M`` (displacements and forces of ``node``)."""
    t = np.asarray(result.t, dtype=float)
    eta = np.asarray(result.eta, dtype=float)
    q = np.asarray(result.q, dtype=float)[:, node, :]
    F = np.asarray(result.forces, dtype=float)[:, node, :]
    header = ["t", *[f"eta_{i + 1}" for i in range(eta.shape[1])], "y", "z", "theta", "D", "L", "M"]
    return header, np.column_stack([t, eta, q, F])


def write_result_csv(path, result, comment: str | None = None, node: int = 0) -> None:
    """Write a coupled run as CSV (columns ``t, eta_1 … eta_n, y, z, theta, D, L, M``; SI units,
    θ in rad, displacements and forces per unit length at ``node``, default 0)."""
    header, data = result_columns(result, node)
    _write_table(path, header, data, comment)


def read_result_csv(path) -> dict[str, np.ndarray]:
    """Read a file written by :func:`write_result_csv` into ``{column: array}``."""
    path = pathlib.Path(path)
    with open(path, newline="", encoding="utf-8") as fh:
        for line in fh:
            if line.strip() and not line.startswith("#"):
                header = [h.strip() for h in line.split(",")]
                break
        else:
            raise ValueError(f"{path.name}: no header line")
    return read_csv_columns(path, header)


def result_summary(result, node: int = 0) -> dict:
    """Status and statistics of ``node`` (default 0): ``{"status", "status_code", "rms": {y, z, theta},
    "max": {y, z, theta}, "n_saved"}``; rms = sqrt(mean(x²)) and max = max |x| over the saved samples
    (m, m, rad)."""
    from .simulate import STATUS_MESSAGES

    q = np.asarray(result.q, dtype=float)[:, node, :]
    code = int(result.status)
    return {
        "status": STATUS_MESSAGES.get(code, f"status {code}"),
        "status_code": code,
        "rms": {k: float(np.sqrt(np.mean(q[:, i] ** 2))) for i, k in enumerate(RESULT_QUANTITIES)},
        "max": {k: float(np.max(np.abs(q[:, i]))) for i, k in enumerate(RESULT_QUANTITIES)},
        "n_saved": int(q.shape[0]),
    }
