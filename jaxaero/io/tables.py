"""Coefficient and flutter-derivative tables as CSV files (format: :mod:`jaxaero._tables`).

* static coefficients: columns ``alpha_deg, CD, CL, CM`` (α strictly increasing, in degrees in the
  file, radians in the library) ↔ :class:`jaxaero.aero.static.TabulatedStaticCoefficients`;
* flutter derivatives: column ``x`` (K = Bω/U or V* = U/(fB)), in increasing or decreasing order (rows
  are sorted on read; a repeated value is an error naming the file and the value), and the 18 names of
  :func:`jaxaero.conventions.fd_names` for the file's convention ↔
  :class:`jaxaero.aero.derivatives.TabulatedFlutterDerivatives` (converted exactly to scanlan-up on read).
"""

from __future__ import annotations

import numpy as np

from .._tables import check_increasing, label, read_csv_columns, write_table
from ..aero.derivatives import TabulatedFlutterDerivatives
from ..aero.static import TabulatedStaticCoefficients
from ..conventions import fd_names

__all__ = [
    "read_csv_columns",
    "read_static_csv",
    "write_static_csv",
    "read_flutter_derivatives_csv",
    "write_flutter_derivatives_csv",
]


def read_static_csv(path, extrapolation="error", bc_type="not-a-knot", origin=""):
    """Static coefficients from a CSV with columns ``alpha_deg, CD, CL, CM``
    → :class:`jaxaero.aero.static.TabulatedStaticCoefficients` (α converted to rad)."""
    cols = read_csv_columns(path, ("alpha_deg", "CD", "CL", "CM"), origin=origin)
    where = label(path, origin)
    if cols["alpha_deg"].size < 2:
        raise ValueError(f"{where}: column 'alpha_deg' needs at least 2 rows, got {cols['alpha_deg'].size}")
    check_increasing(where, "alpha_deg", cols["alpha_deg"])
    try:
        return TabulatedStaticCoefficients.from_degrees(
            cols["alpha_deg"], cols["CD"], cols["CL"], cols["CM"], extrapolation=extrapolation, bc_type=bc_type
        )
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from None


def write_static_csv(path, alpha_deg, values, comment: str | None = None) -> None:
    """Write a static-coefficient table: ``alpha_deg`` (n,), ``values`` (n, 3) = (C_D, C_L, C_M)."""
    alpha_deg = np.asarray(alpha_deg, dtype=float)
    values = np.asarray(values, dtype=float)
    if values.shape != (alpha_deg.size, 3):
        raise ValueError(f"values: expected shape ({alpha_deg.size}, 3), got {values.shape}")
    write_table(path, ["alpha_deg", "CD", "CL", "CM"], np.column_stack([alpha_deg, values]), comment)


def read_flutter_derivatives_csv(path, convention, x_kind=None, extrapolation="error", bc_type="not-a-knot",
                                 origin="", quasi_steady=None, extrapolation_high=None):
    """Flutter derivatives from a CSV with column ``x`` and the 18 ``fd_names(convention)`` columns →
    :class:`jaxaero.aero.derivatives.TabulatedFlutterDerivatives` (converted exactly to scanlan-up; rows
    in any order of ``x``, sorted by K; duplicates rejected).  ``quasi_steady`` and
    ``extrapolation_high``: for ``extrapolation="quasi-steady"``.  The table's ``source`` (prefix of its
    out-of-range errors) is the file name and ``origin``."""
    names = fd_names(convention)
    cols = read_csv_columns(path, ["x", *names], origin=origin)
    where = label(path, origin)
    if cols["x"].size < 2:
        raise ValueError(f"{where}: column 'x' needs at least 2 rows, got {cols['x'].size}")
    x = cols["x"]
    order = np.argsort(x, kind="stable")
    dup = np.flatnonzero(np.diff(x[order]) == 0)
    if dup.size:
        v = x[order][dup[0]]
        rows = [str(int(r) + 1) for r in np.flatnonzero(x == v)]
        raise ValueError(f"{where}: column 'x': value {float(v)!r} appears more than once (data rows "
                         f"{', '.join(rows)}); each K or V* must be tabulated once")
    values = np.stack([cols[n] for n in names], axis=-1).reshape(-1, 3, 6)
    try:
        return TabulatedFlutterDerivatives.from_table(
            x, values, convention, x_kind=x_kind, extrapolation=extrapolation, bc_type=bc_type,
            quasi_steady=quasi_steady, extrapolation_high=extrapolation_high, source=where,
        )
    except ValueError as e:
        msg = str(e)
        raise ValueError(msg if msg.startswith(where) else f"{where}: {msg}") from None


def write_flutter_derivatives_csv(path, x, values, convention="scanlan-up", comment: str | None = None) -> None:
    """Write a flutter-derivative table: ``x`` (n,) (K or V*), ``values`` (n, 3, 6) in ``convention``."""
    x = np.asarray(x, dtype=float)
    values = np.asarray(values, dtype=float)
    if values.shape != (x.size, 3, 6):
        raise ValueError(f"values: expected shape ({x.size}, 3, 6), got {values.shape}")
    write_table(path, ["x", *fd_names(convention)], np.column_stack([x, values.reshape(x.size, 18)]), comment)
