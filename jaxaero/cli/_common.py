"""What the ``jaxaero`` commands share: the user-error exception and run-time error messages."""

from __future__ import annotations

__all__ = ["CLIError", "runtime_message"]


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
