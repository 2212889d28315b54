"""Measured records as laboratories store them, and the campaign file that lists them (issue #27).

A *record* is one test: a time vector and any subset of the columns below, in one CSV file (or an
HDF5 file, one 1-D dataset per column, read with ``h5py`` when it is installed).  Column names and units
(SI, signs of :mod:`jaxaero.conventions`):

=========  =======  ===================================================================================
column     unit     meaning
=========  =======  ===================================================================================
``t``      s        time, uniformly sampled and increasing (shifted to start at 0 on read)
``y``      m        along-wind displacement of the section (forced motion: prescribed; else measured)
``z``      m        vertical displacement, up
``theta``  rad      rotation, nose-up, **from the test's mean angle** ``alpha0_deg`` (below)
``D``      N/m      drag per unit length (along wind)
``L``      N/m      lift per unit length (up)
``M``      N·m/m    moment per unit length (nose-up)
``u``      m/s      along-wind fluctuation of the incoming wind
``v``      m/s      along-span fluctuation
``w``      m/s      vertical fluctuation (up)
=========  =======  ===================================================================================

Record kinds and their columns (``t`` always required):

* ``"forced-motion"``: prescribed motion (at least one of ``y``, ``z``, ``theta``; absent ones are zero),
  measured forces (at least one of ``D``, ``L``, ``M``: only those enter the fit), optionally the wind
  fluctuations ``u``, ``v``, ``w`` of a gust test (else steady wind ``U``).
* ``"free-decay"``: measured displacements (at least one of ``y``, ``z``, ``theta``), steady wind ``U``.
* ``"buffeting"``: measured displacements and the measured wind (at least one of ``u``, ``v``, ``w``).

Every bad record is a ``ValueError`` naming the file, the column and the line: an unknown or missing
column, a column the kind does not use, a non-finite cell (``nan``), a row of the wrong length,
decreasing or non-uniform time.

Campaign file (TOML)::

    [campaign]
    name = "diana-demo"                      # optional; default: the file stem
    description = "…"                        # optional
    case = "diana2010-section"               # optional: the case the records were measured on

    [[record]]
    file = "fm-a2.csv"                       # relative to the campaign file (.csv, .h5 or .hdf5)
    kind = "forced-motion"                   # "forced-motion" | "free-decay" | "buffeting"
    U = 7.0                                  # mean wind speed, m/s
    alpha0_deg = 3.5                         # mean angle of attack of the test, deg
    name = "torsion 2 deg"                   # optional; default: the file stem
    scale = 50.0                             # optional: model scale 1:scale (reported, not used)
    B = 1.0                                  # optional: deck width of the model (m), checked vs the case
    rho = 1.225                              # optional: air density (kg/m³), checked vs the case
    noise = [0.05, 0.1, 0.01]                # optional: noise std per column used, in its unit; a
                                             # number (all columns) or "estimate" (default)
    discard_s = 1.0                          # optional: leading seconds left out (start-up transient)
    weight = 1.0                             # optional: weight of the record in the fit
    frequency_hz = 1.0                       # optional: the excited frequency (or a list); needed by
                                             # `jaxaero fit --derivatives` (harmonic least squares)

``noise = "estimate"`` estimates each column's white-noise level from its second differences,
σ ≈ 1.4826·MAD(Δ²x)/√6 (the signal being smooth on the sampling scale, Δ² of white noise of variance σ²
has variance 6σ²); the fit's covariance is scaled by the residual variance anyway, so the noise levels
set the *relative* weights of columns and records.

:func:`load_campaign` reads and checks a campaign (every record read and checked); :func:`build_records`
turns it into :mod:`identification.simulator` records for a case
(:class:`~identification.simulator.ForcedMotionRecord` with a :class:`SampledMotion`, or
:class:`~identification.simulator.ResponseRecord` for free-decay and buffeting records).
"""

from __future__ import annotations

import csv
import dataclasses
import math
import pathlib
import sys

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ..kinematics import Kinematics
from .schema import Section

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = [
    "COLUMNS",
    "RECORD_KINDS",
    "MeasuredRecord",
    "RecordSpec",
    "Campaign",
    "SampledMotion",
    "read_record",
    "write_record_csv",
    "write_record_hdf5",
    "load_campaign",
    "build_records",
    "estimate_noise",
]

#: The column names of a record file (SI units: s, m, m, rad, N/m, N/m, N·m/m, m/s, m/s, m/s).
COLUMNS = ("t", "y", "z", "theta", "D", "L", "M", "u", "v", "w")
UNITS = {"t": "s", "y": "m", "z": "m", "theta": "rad", "D": "N/m", "L": "N/m", "M": "N·m/m", "u": "m/s",
         "v": "m/s", "w": "m/s"}
RECORD_KINDS = ("forced-motion", "free-decay", "buffeting")
MOTION, FORCES, WIND = ("y", "z", "theta"), ("D", "L", "M"), ("u", "v", "w")
#: Column groups per kind: (allowed columns, groups of which at least one column is required).
KIND_COLUMNS = {
    "forced-motion": (("t", *MOTION, *FORCES, *WIND), (MOTION, FORCES)),
    "free-decay": (("t", *MOTION), (MOTION,)),
    "buffeting": (("t", *MOTION, *WIND), (MOTION, WIND)),
}
#: The columns fitted (the residual's columns) per kind.
FITTED = {"forced-motion": FORCES, "free-decay": MOTION, "buffeting": MOTION}


@dataclasses.dataclass(frozen=True)
class MeasuredRecord:
    """One record file as read: ``columns`` {name: (n,) float array}, time shifted to start at 0,
    ``dt`` its uniform step (s), ``where`` the prefix of messages about it (the file name)."""

    columns: dict
    dt: float
    where: str

    @property
    def n(self) -> int:
        return int(self.columns["t"].size)


# --------------------------------------------------------------------------------------------------
# Reading record files


def _read_csv(path: pathlib.Path, where: str):
    """(header, data (n, ncol), line numbers (n,)) of a numeric CSV (``#`` comments, blank lines skipped)."""
    header, rows, lines = None, [], []
    with open(path, newline="", encoding="utf-8") as fh:
        for lineno, row in enumerate(csv.reader(fh), start=1):
            cells = [c.strip() for c in row]
            if not cells or all(c == "" for c in cells) or cells[0].startswith("#"):
                continue
            if header is None:
                header = cells
                continue
            if len(cells) != len(header):
                raise ValueError(f"{where}: line {lineno}: expected {len(header)} cells ({', '.join(header)}), "
                                 f"got {len(cells)}: {','.join(cells)!r}")
            vals = []
            for h, c in zip(header, cells):
                try:
                    x = float(c)
                except ValueError:
                    raise ValueError(f"{where}: column {h!r}, line {lineno}: {c!r} is not a number") from None
                vals.append(x)
            rows.append(vals)
            lines.append(lineno)
    if header is None:
        raise ValueError(f"{where}: no header line (expected columns among {', '.join(COLUMNS)})")
    data = np.asarray(rows, dtype=float).reshape(len(rows), len(header))
    return header, data, np.asarray(lines, dtype=int)


def _read_hdf5(path: pathlib.Path, where: str):
    try:
        import h5py
    except ImportError:  # pragma: no cover - depends on the environment
        raise ValueError(f"{where}: reading HDF5 records needs h5py (pip install h5py); or store the record "
                         "as CSV") from None
    with h5py.File(path, "r") as fh:
        header = list(fh.keys())
        arrays = {}
        for h in header:
            a = np.asarray(fh[h][()], dtype=float)
            if a.ndim != 1:
                raise ValueError(f"{where}: column {h!r}: expected a 1-D dataset, got shape {a.shape}")
            arrays[h] = a
    lengths = {h: a.size for h, a in arrays.items()}
    if "t" in lengths and len(set(lengths.values())) > 1:
        bad = next(h for h, n in lengths.items() if n != lengths["t"])
        raise ValueError(f"{where}: column {bad!r} has {lengths[bad]} rows but column 't' has {lengths['t']} "
                         "(length mismatch)")
    if len(set(lengths.values())) > 1:
        raise ValueError(f"{where}: columns have different lengths: {lengths}")
    n = next(iter(lengths.values()), 0)
    data = np.stack([arrays[h] for h in header], axis=1) if header else np.zeros((0, 0))
    return header, data, np.arange(1, n + 1)  # "row" numbers (1-based) for HDF5


def read_record(path, kind: str, origin: str = "") -> MeasuredRecord:
    """Read and check one record file of ``kind`` (module docstring); ``origin`` is added to messages."""
    path = pathlib.Path(path)
    where = path.name + (f" ({origin})" if origin else "")
    if kind not in RECORD_KINDS:
        raise ValueError(f"{where}: kind = {kind!r}: expected one of {', '.join(map(repr, RECORD_KINDS))}")
    if not path.is_file():
        raise ValueError(f"{where}: file not found: {str(path)!r}")
    hdf5 = path.suffix.lower() in (".h5", ".hdf5")
    header, data, lines = (_read_hdf5 if hdf5 else _read_csv)(path, where)
    row = "row" if hdf5 else "line"
    allowed, groups = KIND_COLUMNS[kind]
    if len(set(header)) != len(header):
        dup = next(h for h in header if header.count(h) > 1)
        raise ValueError(f"{where}: column {dup!r} appears more than once")
    for h in header:
        if h not in COLUMNS:
            raise ValueError(f"{where}: unknown column {h!r}; record columns are {', '.join(COLUMNS)} "
                             f"(SI: {', '.join(f'{c} [{UNITS[c]}]' for c in COLUMNS)})")
        if h not in allowed:
            raise ValueError(f"{where}: column {h!r} is not used by a {kind!r} record (its columns: "
                             f"{', '.join(allowed)})")
    if "t" not in header:
        raise ValueError(f"{where}: required column 't' (time, s) is missing (header: {', '.join(header)})")
    for g in groups:
        if not any(c in header for c in g):
            raise ValueError(f"{where}: a {kind!r} record needs at least one of the columns {', '.join(g)} "
                             f"(missing; header: {', '.join(header)})")
    if data.shape[0] < 3:
        raise ValueError(f"{where}: {data.shape[0]} data rows; a record needs at least 3")
    cols = {h: data[:, j] for j, h in enumerate(header)}
    for h in header:  # non-finite cells (nan, inf), first one named
        bad = ~np.isfinite(cols[h])
        if bad.any():
            i = int(np.argmax(bad))
            raise ValueError(f"{where}: column {h!r}, {row} {lines[i]}: {float(cols[h][i])!r} is not a finite number")
    t = cols["t"]
    d = np.diff(t)
    if np.any(d <= 0):
        i = int(np.argmax(d <= 0))
        raise ValueError(f"{where}: column 't', {row} {lines[i + 1]}: time {float(t[i + 1])!r} s does not increase "
                         f"(previous {row} {lines[i]}: {float(t[i])!r} s); time must be strictly increasing")
    dt = float((t[-1] - t[0]) / (t.size - 1))
    dev = np.abs(d - dt)
    if np.max(dev) > 1e-6 * dt:
        i = int(np.argmax(dev))
        raise ValueError(f"{where}: column 't', {row} {lines[i + 1]}: step {float(d[i])!r} s differs from the "
                         f"mean step {dt!r} s (non-uniform sampling; resample the record uniformly)")
    cols = dict(cols)
    cols["t"] = t - t[0]
    return MeasuredRecord(cols, dt, where)


def write_record_csv(path, columns: dict, comment: str | None = None) -> None:
    """Write a record CSV: ``columns`` {name: (n,) array} with ``t`` first, names among :data:`COLUMNS`."""
    names = [c for c in COLUMNS if c in columns]
    unknown = sorted(set(columns) - set(COLUMNS))
    if unknown or "t" not in columns:
        raise ValueError(f"write_record_csv: columns must include 't' and lie among {COLUMNS}; got {sorted(columns)}")
    data = np.column_stack([np.asarray(columns[c], dtype=float) for c in names])
    with open(path, "w", newline="", encoding="utf-8") as fh:
        if comment:
            for line in comment.splitlines():
                fh.write(f"# {line}\n")
        w = csv.writer(fh)
        w.writerow(names)
        for r in data:
            w.writerow([f"{float(v):.10g}" for v in r])


def write_record_hdf5(path, columns: dict, comment: str | None = None) -> None:
    """Write a record as HDF5 (one 1-D float dataset per column, names among :data:`COLUMNS`; ``comment``
    in the file's ``comment`` attribute); needs h5py."""
    import h5py

    unknown = sorted(set(columns) - set(COLUMNS))
    if unknown or "t" not in columns:
        raise ValueError(f"write_record_hdf5: columns must include 't' and lie among {COLUMNS}; got {sorted(columns)}")
    with h5py.File(path, "w") as fh:
        for c in COLUMNS:
            if c in columns:
                fh[c] = np.asarray(columns[c], dtype=float)
        if comment:
            fh.attrs["comment"] = comment


def estimate_noise(x) -> float:
    """White-noise standard deviation of a smooth signal's samples ``x`` from second differences:
    σ ≈ 1.4826·median|Δ²x − median Δ²x|/√6 (robust; Δ² of white noise of variance σ² has variance 6σ²)."""
    d2 = np.diff(np.asarray(x, dtype=float), 2)
    mad = float(np.median(np.abs(d2 - np.median(d2))))
    return 1.4826 * mad / math.sqrt(6.0)


# --------------------------------------------------------------------------------------------------
# Campaign files


@dataclasses.dataclass(frozen=True)
class RecordSpec:
    """One ``[[record]]`` of a campaign: the record read (``data``), its ``kind``, ``U`` (m/s),
    ``alpha0`` (rad), ``name``, ``scale``, ``B`` (m) / ``rho`` (kg/m³) or None, ``noise`` (None:
    estimate; else {column: std}), ``discard_s`` (s), ``weight``, ``frequency_hz`` (the excited
    frequencies, Hz, or None), ``file`` (as written)."""

    file: str
    kind: str
    U: float
    alpha0: float
    name: str
    data: MeasuredRecord
    scale: float | None = None
    B: float | None = None
    rho: float | None = None
    noise: dict | None = None
    discard_s: float = 0.0
    weight: float = 1.0
    frequency_hz: tuple | None = None

    @property
    def fitted_columns(self) -> tuple:
        return tuple(c for c in FITTED[self.kind] if c in self.data.columns)

    def noise_levels(self) -> dict:
        """{column: noise std} of the fitted columns (estimated where the campaign says so)."""
        if self.noise is not None:
            return dict(self.noise)
        out = {}
        for c in self.fitted_columns:
            s = estimate_noise(self.data.columns[c])
            if not s > 0:  # noise-free data: the column's RMS keeps the residual scaled
                s = float(np.sqrt(np.mean(self.data.columns[c] ** 2))) or 1.0
            out[c] = s
        return out


@dataclasses.dataclass(frozen=True)
class Campaign:
    """A campaign file read: ``name``, ``description``, ``case`` (or None), ``records`` (:class:`RecordSpec`),
    ``path``."""

    name: str
    description: str
    case: str | None
    records: tuple
    path: pathlib.Path

    @property
    def kinds(self) -> tuple:
        return tuple(dict.fromkeys(r.kind for r in self.records))


def load_campaign(path) -> Campaign:
    """Read a campaign TOML and every record it lists (module docstring); errors name the file, the
    record (``[[record]] 2``), the key and the value, or the record file, column and line."""
    path = pathlib.Path(path)
    file = path.name
    if not path.is_file():
        raise ValueError(f"{file}: campaign file not found: {str(path)!r}")
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{file}: not valid TOML: {e}") from None
    unknown = sorted(set(data) - {"campaign", "record"})
    if unknown:
        raise ValueError(f"{file}: [{unknown[0]}]: unknown section; a campaign has [campaign] and [[record]] tables")
    head = Section(file, "campaign", data.get("campaign", {}))
    name = head.string("name", default=path.stem)
    description = head.string("description", default="")
    case = head.string("case", default=None)
    head.finish()
    recs = data.get("record")
    if not isinstance(recs, list) or not recs:
        raise ValueError(f"{file}: no [[record]] tables: a campaign lists at least one record")
    out, names = [], set()
    for i, table in enumerate(recs, start=1):
        sec = Section(file, f"record #{i}", table)
        fname = sec.string("file")
        kind = sec.string("kind", choices=RECORD_KINDS)
        U = sec.number("U", positive=True)
        a_deg = sec.number("alpha0_deg")
        if abs(a_deg) > 30:
            sec.fail("alpha0_deg", a_deg, "expected a mean angle within +-30 deg")
        rname = sec.string("name", default=pathlib.Path(fname).stem)
        if rname in names:
            sec.fail("name", rname, "two records have this name (give each a unique name)")
        names.add(rname)
        scale = sec.number("scale", default=None, positive=True)
        B = sec.number("B", default=None, positive=True)
        rho = sec.number("rho", default=None, positive=True)
        discard = sec.number("discard_s", default=0.0, nonneg=True)
        weight = sec.number("weight", default=1.0, positive=True)
        freq = sec.numbers("frequency_hz", default=None, positive=True, scalar_ok=True)
        noise_raw = sec.raw("noise", default="estimate")
        rec = read_record(path.parent / fname, kind, origin=f"from {file} [[record]] {i}")
        fitted = tuple(c for c in FITTED[kind] if c in rec.columns)
        if noise_raw == "estimate":
            noise = None
        elif isinstance(noise_raw, (int, float)) and not isinstance(noise_raw, bool):
            noise = {c: float(noise_raw) for c in fitted}
        elif isinstance(noise_raw, list) and len(noise_raw) == len(fitted) and all(
                isinstance(x, (int, float)) and not isinstance(x, bool) for x in noise_raw):
            noise = {c: float(x) for c, x in zip(fitted, noise_raw)}
        else:
            sec.fail("noise", noise_raw, f"expected \"estimate\", a number or {len(fitted)} numbers (one per "
                     f"fitted column {', '.join(fitted)}, in their units)")
        if noise is not None and not all(math.isfinite(s) and s > 0 for s in noise.values()):
            sec.fail("noise", noise_raw, "noise levels must be finite and > 0")
        n_discard = int(round(discard / rec.dt))
        if rec.n - n_discard < 3:
            sec.fail("discard_s", discard, f"leaves {rec.n - n_discard} of the record's {rec.n} samples")
        sec.finish()
        out.append(RecordSpec(fname, kind, U, math.radians(a_deg), rname, rec, scale, B, rho, noise, discard, weight,
                              None if freq is None else tuple(float(f) for f in freq)))
    return Campaign(name, description, case, tuple(out), path)


# --------------------------------------------------------------------------------------------------
# Records of the identification layer


class SampledMotion(eqx.Module):
    """Prescribed motion from samples: the C² not-a-knot cubic spline through q_k = (y, z, θ) at
    t_k = k·dt, with its exact first and second derivatives (``evaluate(t) -> Kinematics``).  Beyond the
    last sample the last cubic piece continues (the simulator evaluates up to n·dt)."""

    coefficients: Float[Array, "n1 4 3"]  # per interval: q = c0 + c1 τ + c2 τ² + c3 τ³, τ = t − t_k
    dt: float = eqx.field(static=True)

    def __init__(self, q, dt):
        from scipy.interpolate import CubicSpline

        q = np.asarray(q, dtype=float)
        t = np.arange(q.shape[0]) * float(dt)
        sp = CubicSpline(t, q, axis=0, bc_type="not-a-knot")
        c = np.asarray(sp.c)  # (4, n-1, 3), highest power first
        self.coefficients = jnp.asarray(np.transpose(c[::-1], (1, 0, 2)))
        self.dt = float(dt)

    def evaluate(self, t) -> Kinematics:
        n1 = self.coefficients.shape[0]
        i = jnp.clip(jnp.floor(t / self.dt).astype(int), 0, n1 - 1)
        tau = t - i * self.dt
        c0, c1, c2, c3 = (self.coefficients[i, k] for k in range(4))
        q = c0 + tau * (c1 + tau * (c2 + tau * c3))
        qd = c1 + tau * (2 * c2 + 3 * tau * c3)
        qdd = 2 * c2 + 6 * tau * c3
        return Kinematics(q, qd, qdd)


def _extended(x, dt):
    """``x`` (n, …) with one more sample, linearly extrapolated: the simulator's last step reaches n·dt."""
    x = np.asarray(x, dtype=float)
    return np.concatenate([x, 2 * x[-1:] - x[-2:-1]], axis=0)


def _check_geometry(spec: RecordSpec, case, where):
    for key, mine, theirs, unit in (("B", spec.B, case.B, "m"), ("rho", spec.rho, case.rho, "kg/m^3")):
        if mine is not None and abs(mine - theirs) > 1e-9 * abs(theirs):
            raise ValueError(f"{where}: {key} = {mine!r} {unit} but the case {case.name!r} has {key} = {theirs!r}: "
                             "the case must describe the tested section model (same B and rho)")


def build_records(campaign: Campaign, case, model=None):
    """The :mod:`identification.simulator` records of ``campaign`` for ``case`` (a loaded case;
    ``model`` its force model, default the case's).  Forced-motion records → ``ForcedMotionRecord``
    (a :class:`SampledMotion`; θ offset by the test's mean angle minus the model's incidence, so the
    angle of attack at θ = 0 is ``alpha0_deg``; steady wind U or the record's gust); free-decay and
    buffeting records → ``ResponseRecord`` of the case's one-node structure (initial modal state from the
    first samples by least squares on the mode shapes).  Returns ``(records, kind)`` with kind
    "forced" or "coupled"; records of both families in one campaign are an error (one fit is either
    forced or coupled)."""
    from identification.simulator import ForcedMotionRecord, ResponseRecord

    from ..wind.deterministic import SteadyWind, TimeSeriesWind

    forced = [r.kind == "forced-motion" for r in campaign.records]
    if any(forced) and not all(forced):
        raise ValueError(f"{campaign.path.name}: the campaign mixes forced-motion records with free-decay/buffeting "
                         "records; fit them in separate campaigns (a fit runs either the forced-motion simulator "
                         "or the coupled one)")
    model = case.force_model() if model is None else model
    incidence = float(getattr(model, "alpha0", case.alpha0))
    out = []
    for i, spec in enumerate(campaign.records, start=1):
        where = f"{campaign.path.name} [[record]] {i} ({spec.name})"
        _check_geometry(spec, case, where)
        cols, dt, n = spec.data.columns, spec.data.dt, spec.data.n
        fitted = spec.fitted_columns
        noise = spec.noise_levels()
        discard = int(round(spec.discard_s / dt))
        has_wind = any(c in cols for c in WIND)
        if has_wind:
            wind = TimeSeriesWind(spec.U, dt, **{c: _extended(cols[c], dt) for c in WIND if c in cols})
        else:
            wind = SteadyWind(spec.U)
        if spec.kind == "forced-motion":
            q = np.stack([cols.get(c, np.zeros(n)) for c in MOTION], axis=1)
            q[:, 2] += spec.alpha0 - incidence
            F = np.stack([cols.get(c, np.zeros(n)) for c in FORCES], axis=1)
            comps = tuple(FORCES.index(c) for c in fitted)
            sigma = np.ones(3)
            sigma[list(comps)] = [noise[c] for c in fitted]
            out.append(ForcedMotionRecord(SampledMotion(q, dt), wind, F, dt=dt, components=comps, discard=discard,
                                          weight=spec.weight, sigma=sigma, name=spec.name))
            continue
        if abs(spec.alpha0 - case.alpha0) > math.radians(0.01):
            raise ValueError(f"{where}: alpha0_deg = {math.degrees(spec.alpha0):g} but the case's deck angle is "
                             f"{case.alpha0_deg:g} deg: a coupled record runs the case's structure at its own angle")
        st = case.structure
        if st.n_nodes != 1:
            raise ValueError(f"{where}: {spec.kind} records need a one-node (section) structure; the case has "
                             f"{st.n_nodes} nodes")
        q = np.stack([cols.get(c, np.zeros(n)) for c in MOTION], axis=1)
        dofs = tuple(MOTION.index(c) for c in fitted)
        phi = np.asarray(jax.jacfwd(st.node_displacements)(jnp.zeros(st.n_modes)))[0][list(dofs)]  # (dofs, modes)
        q0 = q[0, list(dofs)]
        v0 = ((-3 * q[0] + 4 * q[1] - q[2]) / (2 * dt))[list(dofs)]
        eta0 = np.linalg.lstsq(phi, q0, rcond=None)[0]
        etad0 = np.linalg.lstsq(phi, v0, rcond=None)[0]
        sigma = np.ones(3)
        sigma[list(dofs)] = [noise[c] for c in fitted]
        out.append(ResponseRecord(wind, q[:, None, :], dt=dt, eta0=eta0, eta_dot0=etad0, dofs=dofs, discard=discard,
                                  weight=spec.weight, sigma=sigma, name=spec.name))
    return out, ("forced" if all(forced) else "coupled")
