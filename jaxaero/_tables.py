"""Plain-text numeric tables (CSV) — the one reader and writer of jaxaero's data files.

Format: comma separated; the first non-comment line is the header; lines starting with ``#`` are
comments (provenance); blank lines are ignored; every cell must be a finite number.  Unknown, duplicate
or missing columns are errors.  Every error is a ``ValueError`` that starts with the file name (and,
where given, where the file was referenced from) and names the column, the line and the value.

This module is core (no case-file logic): :mod:`jaxaero.io` builds coefficient, flutter-derivative and
result tables on it, and :mod:`identification` reads measured loops with it.
"""

from __future__ import annotations

import csv
import math
import pathlib

import numpy as np

__all__ = ["read_csv_columns", "write_table", "check_increasing", "label"]


def label(path, origin: str = "") -> str:
    """``"name.csv (origin)"``: the prefix of every message about the file ``path``."""
    return f"{pathlib.Path(path).name}" + (f" ({origin})" if origin else "")


def read_csv_columns(path, required, optional=(), origin: str = "") -> dict[str, np.ndarray]:
    """Read a numeric CSV file (see module docstring) into ``{column: float array}``.

    ``required`` columns must be present, ``optional`` ones may be; any other column is an error.
    ``origin`` (e.g. ``"from case.toml [aero.static] file"``) is added to error messages.
    """
    path = pathlib.Path(path)
    where = label(path, origin)
    if not path.is_file():
        raise ValueError(f"{where}: file not found: {str(path)!r}")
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
        raise ValueError(f"{where}: no header line found in {str(path)!r}")
    if len(set(header)) != len(header):
        dup = next(h for h in header if header.count(h) > 1)
        raise ValueError(f"{where}: column {dup!r} appears more than once")
    allowed = list(required) + list(optional)
    for h in header:
        if h not in allowed:
            raise ValueError(f"{where}: unknown column {h!r}; expected columns: {', '.join(allowed)}")
    for r in required:
        if r not in header:
            raise ValueError(f"{where}: required column {r!r} is missing (header: {', '.join(header)})")
    if not rows:
        raise ValueError(f"{where}: no data rows")
    data = {h: np.empty(len(rows)) for h in header}
    for k, (lineno, cells) in enumerate(rows):
        if len(cells) != len(header):
            raise ValueError(
                f"{where}: line {lineno}: expected {len(header)} cells, got {len(cells)}: {','.join(cells)!r}"
            )
        for h, c in zip(header, cells):
            try:
                x = float(c)
            except ValueError:
                x = math.nan
            if not math.isfinite(x):
                raise ValueError(f"{where}: column {h!r}, line {lineno}: {c!r} is not a finite number")
            data[h][k] = x
    return data


def check_increasing(where: str, name: str, x) -> None:
    """ValueError ``"<where>: column 'name' must be strictly increasing; …"`` unless ``x`` increases."""
    d = np.diff(x)
    if (d <= 0).any():
        i = int(np.argmax(d <= 0))
        raise ValueError(
            f"{where}: column {name!r} must be strictly increasing; value {x[i + 1]!r} (row {i + 2}) "
            f"follows {x[i]!r} (row {i + 1})"
        )


def write_table(path, header, data, comment=None, integer_columns=()) -> None:
    """Write ``data`` (rows × len(header)) as CSV with ``# comment`` lines first; floats are written
    with ``repr`` (round-trip exact), the columns named in ``integer_columns`` (by header name, or the
    header name before a `` [unit]`` suffix) as integers."""
    ints = {i for i, h in enumerate(header) if h in integer_columns or h.split(" [", 1)[0] in integer_columns}
    with open(path, "w", newline="", encoding="utf-8") as fh:
        if comment:
            for line in comment.splitlines():
                fh.write(f"# {line}\n")
        w = csv.writer(fh)
        w.writerow(header)
        for row in np.asarray(data):
            w.writerow([str(int(v)) if i in ints and np.isfinite(v) else repr(float(v)) for i, v in enumerate(row)])
