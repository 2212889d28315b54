"""Case-file schema: the sections and keys of a case TOML and their validation.

:class:`Section` reads one TOML table with messages that name the file, the section, the key and the
offending value (``deck.toml: [structure] frequency_hz = [0.1, -0.3]: must be > 0 (entry 1 is -0.3)``)
and rejects unknown keys (typos are caught).  :func:`wrap` prefixes a library constructor's
``ValueError`` with the file and section.  The format itself is documented in :mod:`jaxaero.io`.
"""

from __future__ import annotations

import difflib
import math

import numpy as np

__all__ = ["Section", "wrap", "did_you_mean", "TOP_LEVEL", "STRUCTURE_KINDS", "STATIC_KINDS", "FD_KINDS", "WIND_KINDS"]

STRUCTURE_KINDS = ("section", "modal", "matrix", "typical-section")
STATIC_KINDS = ("table", "polynomial", "linear")
FD_KINDS = ("flat-plate", "table", "quasi-steady", "points")  # points: jaxaero.io.fd_points (#27)
WIND_KINDS = ("steady", "harmonic", "timeseries", "turbulent")
TOP_LEVEL = ("case", "deck", "structure", "aero", "model", "models", "wind", "simulation", "turbulence", "reliability")

_REQUIRED = object()


def did_you_mean(key, candidates) -> str:
    """``" (did you mean 'x'?)"`` for the closest of ``candidates`` to a mistyped ``key`` (difflib), or ""."""
    close = difflib.get_close_matches(str(key), [str(c) for c in candidates], n=1, cutoff=0.75)
    return f" (did you mean {close[0]!r}?)" if close else ""


def fmt(value) -> str:
    """How a value is shown in a message (its repr)."""
    return repr(value)


def is_number(v) -> bool:
    """A TOML int or float (not a bool)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool)


class Section:
    """One TOML table being read: remembers the keys it was asked for, to reject unknown ones."""

    def __init__(self, file: str, name: str, table):
        self.file = file
        self.name = name
        if not isinstance(table, dict):
            raise ValueError(f"{file}: [{name}] = {fmt(table)}: expected a table (section)")
        self.table = table
        self.known: list[str] = []

    def fail(self, key, value, problem) -> None:
        raise ValueError(f"{self.file}: [{self.name}] {key} = {fmt(value)}: {problem}")

    def has(self, key) -> bool:
        if key not in self.known:
            self.known.append(key)
        return key in self.table

    def raw(self, key, default=_REQUIRED):
        self.has(key)
        if key not in self.table:
            if default is _REQUIRED:
                typo = difflib.get_close_matches(key, [k for k in self.table if isinstance(k, str)], n=1, cutoff=0.75)
                if typo:  # a misspelt required key: report the unknown key with the suggestion
                    raise ValueError(f"{self.file}: [{self.name}] {typo[0]} = {fmt(self.table[typo[0]])}: unknown key "
                                     f"(did you mean {key!r}?); the required field {key} is missing")
                raise ValueError(f"{self.file}: [{self.name}] {key}: required field is missing")
            return default
        return self.table[key]

    def string(self, key, default=_REQUIRED, choices=None) -> str | None:  # None: a None default
        v = self.raw(key, default)
        if v is default and default is not _REQUIRED:
            return v
        if not isinstance(v, str):
            self.fail(key, v, f"expected a string, got {type(v).__name__}")
        if choices is not None and v not in choices:
            self.fail(key, v, f"unknown value; valid: {', '.join(map(repr, choices))}")
        return v

    def number(self, key, default=_REQUIRED, positive=False, nonneg=False) -> float | None:
        v = self.raw(key, default)
        if v is default and default is not _REQUIRED:
            return v
        if not is_number(v):
            self.fail(key, v, f"expected a number, got {type(v).__name__}")
        v = float(v)
        self._check_values(key, v, [v], positive, nonneg)
        return v

    def integer(self, key, default=_REQUIRED, minimum=None) -> int | None:
        v = self.raw(key, default)
        if v is default and default is not _REQUIRED:
            return v
        if not isinstance(v, int) or isinstance(v, bool):
            self.fail(key, v, f"expected an integer, got {type(v).__name__}")
        if minimum is not None and v < minimum:
            self.fail(key, v, f"must be >= {minimum}")
        return v

    def numbers(self, key, default=_REQUIRED, length=None, positive=False, nonneg=False, damping=False,
                scalar_ok=False) -> np.ndarray | None:
        """A list of numbers (or a scalar when ``scalar_ok``, broadcast to ``length``)."""
        v = self.raw(key, default)
        if v is default and default is not _REQUIRED:
            return v
        if scalar_ok and is_number(v):
            vals = [float(v)] * (length if length is not None else 1)
        else:
            if not isinstance(v, list) or not v or not all(is_number(x) for x in v):
                self.fail(key, v, "expected a non-empty list of numbers" + (" or a number" if scalar_ok else ""))
            vals = [float(x) for x in v]
            if length is not None and len(vals) != length:
                self.fail(key, v, f"expected {length} value(s), got {len(vals)}")
        self._check_values(key, v, vals, positive, nonneg, damping)
        return np.asarray(vals, dtype=float)

    def matrix(self, key, rows=None, cols=None) -> np.ndarray:
        v = self.raw(key)
        ok = isinstance(v, list) and v and all(isinstance(r, list) and r for r in v)
        ok = ok and all(is_number(x) for r in v for x in r)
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
                f"{self.file}: [{self.name}] {unknown[0]} = {fmt(self.table[unknown[0]])}: unknown key"
                f"{did_you_mean(unknown[0], self.known)}{context}; valid keys here: {', '.join(self.known)}"
            )


def wrap(file, section, fn, *args, **kwargs):
    """Call a library constructor, prefixing its ValueError with the file and section."""
    try:
        return fn(*args, **kwargs)
    except ValueError as e:
        raise ValueError(f"{file}: [{section}]: {e}") from None
