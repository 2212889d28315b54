"""Flutter derivatives as measured: a long table of points, one grid per derivative (issue #27).

A forced-vibration campaign measures the heave derivatives (H1*, H4*, A1*, A4*, …) in heave tests and
the pitch derivatives (H2*, H3*, A2*, A3*, …) in pitch tests, at *different* reduced velocities, with
repeated points, and often not all 18 derivatives.  The case file takes such data as it is::

    [aero.flutter_derivatives]
    kind = "points"
    file = "fd-points.csv"          # columns derivative, x, value[, std]
    convention = "scanlan-up"       # the derivatives' convention (names H1* … A6*, P1* … P6*)
    x = "Vhat"                      # "K" = Bω/U | "Vstar" = U/(fB) | "Vhat" = U/(ωB) | "k" = bω/U (b = B/2)
    extrapolation = "error"         # out-of-range policy: "error" | "clamp" | "linear"
    smoothing = { kind = "polynomial", degree = 2 }          # optional, every measured derivative
    # per derivative: smoothing = { kind = "polynomial", degree = 2, "A2*" = { degree = 3 }, "P1*" = { kind = "none" } }

CSV (one row per measured point; ``#`` comments)::

    derivative,x,value,std
    H1*,2.0,-3.1,0.1
    H1*,2.0,-3.3,0.1        # a repeated x: averaged

Reading (:func:`read_fd_points`):

* x is converted to K = Bω/U (K = 2π/V* = 1/V̂ = 2k);
* per derivative, repeated x are averaged; the point's std is the scatter of the repeats (sample std,
  ddof = 1) when there are several, else the ``std`` cell (NaN without one);
* **smoothing** (optional) — the laboratory practice: a least-squares polynomial in K of K·X* for the
  damping terms (index 1, 2, 5: H1*, H2*, H5*, A1*, …) and of K²·X* for the stiffness terms (index 3, 4,
  6), of the chosen degree, fitted to every measured point (repeats included), X*(K) = poly(K)/K^p; its
  coefficients and residuals (RMS, max) are reported;
* the table's knots: the union of the measured K within the *common* range of the measured derivatives
  (the largest of their smallest K to the smallest of their largest K), where every measured derivative
  is measured; each derivative at the knots is its smoothing polynomial, or the linear interpolant of its
  averaged points.  That range is the table's range for the out-of-range policy (``extrapolation``);
* derivatives with no points are **absent**: taken as zero, and said so (a ``UserWarning`` on load, and
  :func:`points_report`).

The result is a :class:`jaxaero.aero.derivatives.TabulatedFlutterDerivatives` (cubic spline through the
knots, converted exactly to scanlan-up); :func:`points_report` gives its :class:`FDPointsReport`.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import pathlib
import warnings

import numpy as np

from ..aero.derivatives import TabulatedFlutterDerivatives
from ..conventions import FD_CONVENTIONS, fd_names
from .schema import did_you_mean

__all__ = ["X_KINDS", "FDPointsReport", "read_fd_points", "read_points_section", "points_report",
           "to_K", "smoothing_power"]

#: Abscissae of a points table and their conversion to K = Bω/U.
X_KINDS = ("K", "Vstar", "Vhat", "k")
_TO_K = {"K": lambda x: x, "Vstar": lambda x: 2 * math.pi / x, "Vhat": lambda x: 1.0 / x, "k": lambda x: 2.0 * x}
POINTS_EXTRAPOLATION = ("error", "clamp", "linear")
SMOOTHING_KINDS = ("none", "polynomial")

_REPORTS: dict = {}


def to_K(x, x_kind: str) -> np.ndarray:
    """K = Bω/U from ``x`` of kind ``x_kind`` (:data:`X_KINDS`)."""
    if x_kind not in _TO_K:
        raise ValueError(f"x = {x_kind!r}: expected one of {', '.join(map(repr, X_KINDS))}")
    return np.asarray(_TO_K[x_kind](np.asarray(x, dtype=float)), dtype=float)


def smoothing_power(name: str) -> int:
    """p of the smoothed quantity K^p·X*: 1 for the damping terms (index 1, 2, 5), 2 for the stiffness
    terms (index 3, 4, 6)."""
    return 1 if int(name[1]) in (1, 2, 5) else 2


@dataclasses.dataclass(frozen=True)
class FDPointsReport:
    """What a points table held and what was made of it.

    ``source`` the table's label; ``measured``/``absent`` derivative names (absent: taken as zero);
    ``K_range`` (lo, hi) the table's range; ``points`` {name: (K, value, std, count)} the averaged points
    (K increasing); ``smoothing`` {name: {"kind", "degree", "power", "coefficients" (highest power first,
    of K^p·X* in K), "rms_residual", "max_residual", "n_points"}}; ``outside`` {name: number of averaged
    points outside ``K_range``} (used by the smoothing fit, not tabulated)."""

    source: str
    measured: tuple
    absent: tuple
    K_range: tuple
    points: dict
    smoothing: dict
    outside: dict
    convention: str = "scanlan-up"

    def field_std(self) -> dict:
        """{name: RMS of the finite point stds} of the measured derivatives that have any: the absolute
        scale of each derivative for :class:`jaxaero.reliability.FlutterDerivativeField` (``relative=False``;
        the stds are in the file's convention, the same magnitude in scanlan-up for "scanlan-up" and
        "simiu-scanlan" tables)."""
        out = {}
        for n in self.measured:
            s = np.asarray(self.points[n][2], dtype=float)
            s = s[np.isfinite(s)]
            if s.size and np.any(s > 0):
                out[n] = float(np.sqrt(np.mean(s**2)))
        return out

    def summary(self) -> str:
        lines = [f"{self.source}: {len(self.measured)} measured derivatives on K in "
                 f"[{self.K_range[0]:.4g}, {self.K_range[1]:.4g}]"]
        if self.absent:
            lines.append(f"  absent (taken as zero): {', '.join(self.absent)}")
        for n, s in self.smoothing.items():
            lines.append(f"  {n}: polynomial of degree {s['degree']} in K of K^{s['power']}·{n}, "
                         f"residual RMS {s['rms_residual']:.3g}, max {s['max_residual']:.3g}")
        return "\n".join(lines)


def points_report(fd) -> FDPointsReport | None:
    """The :class:`FDPointsReport` of flutter derivatives read from a points table (also through a
    reference-axis shift), or None."""
    fd = getattr(fd, "base", fd)
    return _REPORTS.get(getattr(fd, "source", None))


def _read_rows(path: pathlib.Path, where: str):
    header, rows = None, []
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
                                 f"got {len(cells)}")
            rows.append((lineno, dict(zip(header, cells))))
    if header is None:
        raise ValueError(f"{where}: no header line (expected derivative,x,value[,std])")
    for h in header:
        if h not in ("derivative", "x", "value", "std"):
            raise ValueError(f"{where}: unknown column {h!r}; expected columns: derivative, x, value, std (optional)")
    for h in ("derivative", "x", "value"):
        if h not in header:
            raise ValueError(f"{where}: required column {h!r} is missing (header: {', '.join(header)})")
    if len(set(header)) != len(header):
        raise ValueError(f"{where}: a column appears more than once (header: {', '.join(header)})")
    if not rows:
        raise ValueError(f"{where}: no data rows")
    return header, rows


def _smoothing_for(smoothing, names, where):
    """{name: (kind, degree)} from the ``smoothing`` table (or None: none)."""
    if smoothing is None:
        return {n: ("none", 0) for n in names}
    if not isinstance(smoothing, dict):
        raise ValueError(f"{where}: smoothing = {smoothing!r}: expected a table, e.g. "
                         "{ kind = \"polynomial\", degree = 2 }")

    def one(tab, base, label):
        unknown = sorted(set(tab) - {"kind", "degree"})
        if unknown:
            raise ValueError(f"{where}: smoothing{label} {unknown[0]} = {tab[unknown[0]]!r}: unknown key (valid: "
                             "kind, degree)" + did_you_mean(unknown[0], ["kind", "degree"]))
        kind = tab.get("kind", "polynomial" if "degree" in tab else base[0])
        if kind not in SMOOTHING_KINDS:
            raise ValueError(f"{where}: smoothing{label} kind = {kind!r}: expected one of "
                             f"{', '.join(map(repr, SMOOTHING_KINDS))}")
        deg = tab.get("degree", base[1])
        if kind == "polynomial" and (isinstance(deg, bool) or not isinstance(deg, int) or not 0 <= deg <= 8):
            raise ValueError(f"{where}: smoothing{label} degree = {deg!r}: expected an integer in 0 … 8")
        return (kind, int(deg) if deg is not None else 0)

    table = {k: v for k, v in smoothing.items() if k not in names}
    per = {k: v for k, v in smoothing.items() if k in names}
    for k in table:
        if k not in ("kind", "degree"):
            raise ValueError(f"{where}: smoothing {k} = {table[k]!r}: neither kind, degree nor a derivative name "
                             f"({', '.join(names)})" + did_you_mean(k, ["kind", "degree", *names]))
    base = one(table, ("polynomial" if table else "none", None), "")
    out = {}
    for n in names:
        if n in per:
            if not isinstance(per[n], dict):
                raise ValueError(f"{where}: smoothing {n} = {per[n]!r}: expected a table {{ kind = …, degree = … }}")
            out[n] = one(per[n], base, f" {n}")
        else:
            out[n] = base
    return out


def read_fd_points(path, convention: str, x_kind: str = "K", *, smoothing=None, extrapolation: str = "error",
                   bc_type: str = "not-a-knot", origin: str = "", warn: bool = True):
    """Read a points table (module docstring) → (:class:`TabulatedFlutterDerivatives`, :class:`FDPointsReport`).

    ``convention`` of the derivatives (:data:`jaxaero.conventions.FD_CONVENTIONS`), ``x_kind`` of the
    abscissa (:data:`X_KINDS`), ``smoothing`` the ``smoothing`` table or None, ``extrapolation`` the
    out-of-range policy (:data:`POINTS_EXTRAPOLATION`), ``bc_type`` the spline's end condition.  Errors
    name the file, the line, the column and the value.  ``warn``: a ``UserWarning`` naming the absent
    derivatives (taken as zero)."""
    path = pathlib.Path(path)
    where = path.name + (f" ({origin})" if origin else "")
    if convention not in FD_CONVENTIONS:
        raise ValueError(f"{where}: convention = {convention!r}: expected one of {', '.join(FD_CONVENTIONS)}")
    if x_kind not in X_KINDS:
        raise ValueError(f"{where}: x = {x_kind!r}: expected one of {', '.join(map(repr, X_KINDS))}")
    if extrapolation not in POINTS_EXTRAPOLATION:
        raise ValueError(f"{where}: extrapolation = {extrapolation!r}: a points table takes one of "
                         f"{', '.join(map(repr, POINTS_EXTRAPOLATION))}")
    if not path.is_file():
        raise ValueError(f"{where}: file not found: {str(path)!r}")
    names = fd_names(convention)
    header, rows = _read_rows(path, where)
    raw: dict = {n: [] for n in names}
    for lineno, row in rows:
        d = row["derivative"]
        if d not in names:
            raise ValueError(f"{where}: column 'derivative', line {lineno}: {d!r} is not a flutter-derivative name "
                             f"of the {convention!r} convention ({names[0]} … {names[-1]})"
                             + did_you_mean(d, names))
        vals = []
        for col in ("x", "value", "std"):
            if col not in row:
                vals.append(math.nan)
                continue
            try:
                v = float(row[col])
            except ValueError:
                v = math.nan
            if not math.isfinite(v):
                raise ValueError(f"{where}: column {col!r}, line {lineno}: {row[col]!r} is not a finite number")
            if col == "x" and not v > 0:
                raise ValueError(f"{where}: column 'x', line {lineno}: {v!r}: must be > 0 ({x_kind})")
            if col == "std" and v < 0:
                raise ValueError(f"{where}: column 'std', line {lineno}: {v!r}: must be >= 0")
            vals.append(v)
        raw[d].append((float(to_K(vals[0], x_kind)), vals[1], vals[2], lineno))
    measured = tuple(n for n in names if raw[n])
    absent = tuple(n for n in names if not raw[n])
    if not measured:
        raise ValueError(f"{where}: no points")
    smooth = _smoothing_for(smoothing, names, where)
    points, fits, ranges = {}, {}, {}
    for n in measured:
        K = np.array([r[0] for r in raw[n]])
        X = np.array([r[1] for r in raw[n]])
        S = np.array([r[2] for r in raw[n]])
        uK = np.unique(K)
        mean = np.array([X[K == k].mean() for k in uK])
        count = np.array([int(np.sum(K == k)) for k in uK])
        std = np.array([X[K == k].std(ddof=1) if np.sum(K == k) > 1 else S[K == k][0] for k in uK])
        points[n] = (uK, mean, std, count)
        kind, deg = smooth[n]
        if kind == "polynomial":
            if uK.size < deg + 1:
                raise ValueError(f"{where}: {n}: {uK.size} distinct x for a polynomial of degree {deg} "
                                 f"(smoothing needs at least {deg + 1})")
            p = smoothing_power(n)
            coef = np.polyfit(K, K**p * X, deg)
            resid = X - np.polyval(coef, K) / K**p
            fits[n] = {"kind": "polynomial", "degree": deg, "power": p, "coefficients": coef,
                       "rms_residual": float(np.sqrt(np.mean(resid**2))),
                       "max_residual": float(np.max(np.abs(resid))), "n_points": int(K.size)}
        elif uK.size < 2:
            raise ValueError(f"{where}: {n}: one distinct x (line {raw[n][0][3]}); a derivative needs at least 2 "
                             "(or smoothing of degree 0)")
        ranges[n] = (float(uK[0]), float(uK[-1]))
    lo = max(r[0] for r in ranges.values())
    hi = min(r[1] for r in ranges.values())
    if not lo < hi:
        a = max(ranges, key=lambda n: ranges[n][0])
        b = min(ranges, key=lambda n: ranges[n][1])
        raise ValueError(f"{where}: the measured K ranges of {a} [{ranges[a][0]:.4g}, {ranges[a][1]:.4g}] and {b} "
                         f"[{ranges[b][0]:.4g}, {ranges[b][1]:.4g}] do not overlap: no common range to tabulate")
    allK = np.unique(np.concatenate([points[n][0] for n in measured] + [np.array([lo, hi])]))
    allK = allK[(allK >= lo) & (allK <= hi)]
    keep = np.concatenate([[True], np.diff(allK) > 1e-9 * allK[1:]])  # merge knots equal to rounding
    grid = allK[keep]
    grid[-1] = hi
    values = np.zeros((grid.size, 18))
    for n in measured:
        j = names.index(n)
        if n in fits:
            f = fits[n]
            values[:, j] = np.polyval(f["coefficients"], grid) / grid ** f["power"]
        else:
            values[:, j] = np.interp(grid, points[n][0], points[n][1])
    outside = {n: int(np.sum((points[n][0] < lo) | (points[n][0] > hi))) for n in measured}
    try:
        fd = TabulatedFlutterDerivatives.from_table(grid, values.reshape(-1, 3, 6), convention, x_kind="K",
                                                    extrapolation=extrapolation, bc_type=bc_type, source=where)
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from None
    report = FDPointsReport(where, measured, absent, (float(lo), float(hi)), points, fits, outside, convention)
    _REPORTS[where] = report
    if warn and absent:
        warnings.warn(f"{where}: flutter derivatives not measured, taken as zero: {', '.join(absent)}",
                      UserWarning, stacklevel=2)
    return fd, report


def read_points_section(file: str, base, sec):
    """``[aero.flutter_derivatives] kind = "points"`` of a case file (``sec``: its
    :class:`jaxaero.io.schema.Section`, ``kind`` and ``reference_axis`` already read) → the tabulated
    derivatives (the caller moves them to the rotation axis)."""
    fname = sec.string("file")
    convention = sec.string("convention", choices=FD_CONVENTIONS)
    x_kind = sec.string("x", default="K", choices=X_KINDS)
    extrap = sec.string("extrapolation", default="error", choices=POINTS_EXTRAPOLATION)
    bc = sec.string("bc_type", default="not-a-knot", choices=("not-a-knot", "natural"))
    smoothing = sec.raw("smoothing", default=None)
    sec.finish(" for kind = 'points'")
    fd, _ = read_fd_points(pathlib.Path(base) / fname, convention, x_kind, smoothing=smoothing,
                           extrapolation=extrap, bc_type=bc, origin=f"from {file} [{sec.name}] file")
    return fd
