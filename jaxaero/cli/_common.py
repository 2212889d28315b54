"""What the ``jaxaero`` commands share: the user-error exception, run-time error messages and the
validators of flags (numbers, output paths) that run before any long computation.

Every validator raises :class:`CLIError` naming the flag and the value (``--dt nan: must be finite and
> 0 (s)``), which :func:`jaxaero.cli.main` prints without a traceback and turns into exit code 2.
"""

from __future__ import annotations

import math
import os
import pathlib

__all__ = [
    "CLIError",
    "runtime_message",
    "check_positive",
    "check_nonnegative",
    "check_positive_int",
    "check_output_path",
    "check_plot_path",
    "finite_or_none",
]


class CLIError(Exception):
    """An input problem reported to the user without a traceback (exit code 2)."""


def runtime_message(lines) -> str:
    """The informative line of a run-time error raised inside jit (equinox prints a long preamble)."""
    for line in reversed(lines):
        if "RuntimeError:" in line:
            return line.split("RuntimeError:", 1)[1].strip()
    for line in lines:
        if "outside" in line:
            return line.strip()
    return lines[0].strip() if lines else "unknown error"


def check_positive(flag: str, value, unit: str = "") -> float | None:
    """``value`` (None passes) finite and > 0; returns it as a float."""
    if value is None:
        return None
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise CLIError(f"{flag} {value!r}: must be finite and > 0" + (f" ({unit})" if unit else ""))
    return v


def check_nonnegative(flag: str, value, unit: str = "") -> float | None:
    """``value`` (None passes) finite and >= 0; returns it as a float."""
    if value is None:
        return None
    v = float(value)
    if not (math.isfinite(v) and v >= 0):
        raise CLIError(f"{flag} {value!r}: must be finite and >= 0" + (f" ({unit})" if unit else ""))
    return v


def check_positive_int(flag: str, value) -> int | None:
    """``value`` (None passes) an int >= 1."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise CLIError(f"{flag} {value!r}: must be an integer >= 1")
    return value


def check_output_path(flag: str, path) -> None:
    """An output file the command will write at the end: its folder must exist and be writable, and the
    path must not be a folder (checked before the run, so a long run never ends in a write error)."""
    if path is None:
        return
    p = pathlib.Path(path)
    if str(path) == "" or p.is_dir():
        raise CLIError(f"{flag} {str(path)!r}: is a folder, not a file name")
    parent = p.resolve().parent
    if not parent.is_dir():
        raise CLIError(f"{flag} {str(path)!r}: folder {str(parent)!r} does not exist")
    if p.exists() and not os.access(p, os.W_OK):
        raise CLIError(f"{flag} {str(path)!r}: the file exists and is not writable")
    if not p.exists() and not os.access(parent, os.W_OK | os.X_OK):
        raise CLIError(f"{flag} {str(path)!r}: folder {str(parent)!r} is not writable")


def check_plot_path(flag: str, path) -> None:
    """:func:`check_output_path` plus the figure format: matplotlib must be installed and know the
    file's suffix (``.png``, ``.pdf``, ``.svg``, …; none: PNG)."""
    if path is None:
        return
    check_output_path(flag, path)
    from ..plotting import require_matplotlib

    try:
        require_matplotlib()
    except ImportError as e:
        raise CLIError(f"{flag}: {e}") from None
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    formats = FigureCanvasAgg(Figure()).get_supported_filetypes()
    suffix = pathlib.Path(path).suffix.lower().lstrip(".")
    if suffix and suffix not in formats:  # no suffix: matplotlib writes its default format (PNG)
        raise CLIError(f"{flag} {str(path)!r}: unknown figure format {suffix!r}; "
                       f"valid suffixes: {', '.join('.' + f for f in sorted(formats))}")


def finite_or_none(obj):
    """``obj`` with every non-finite float replaced by None (JSON has no NaN/inf), recursively."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_or_none(v) for v in obj]
    return obj
