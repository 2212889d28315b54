"""What the ``jaxaero`` commands share: the user-error exception, the exit-code policy, run-time error
messages and the validators of flags (numbers, output paths) that run before any long computation.

Every validator raises :class:`CLIError` naming the flag and the value (``--dt nan: must be finite and
> 0 (s)``), which :func:`jaxaero.cli.main` prints without a traceback and turns into exit code 2.

Exit codes (the same for every command, :func:`exit_code`; ``jaxaero --help`` prints :data:`EXIT_POLICY`):

* **0**: the analysis delivered its answer — success, or a physical outcome within the range asked
  (:data:`ANSWER_STATUSES`: ``no_instability`` up to ``--u-max``, ``static_divergence`` before flutter,
  ``unstable`` above U_cr in ``buffet``, Selberg's ``estimate``);
* **1**: the numerics did not deliver it (:data:`FAILED_STATUSES`): a run that stopped early
  (``diverged``, ``nonfinite``, ``out_of_range`` — also a check inside a compiled program that stopped
  it), a root that did not converge (``not_converged``), a flutter frequency outside the
  flutter-derivative table (``k_out_of_range``), a system already unstable at the lowest speed of the
  sweep (``unstable_at_u_min``: no flutter speed), a traced structural input outside its domain
  (``invalid_input``), non-finite sensitivities, failed Monte Carlo members,
  a reliability analysis that did not converge;
* **2**: bad input (a flag, a case file), printed without a traceback before any long computation.
"""

from __future__ import annotations

import math
import os
import pathlib
import re

__all__ = [
    "CLIError",
    "EXIT_ANSWER",
    "EXIT_FAILED",
    "EXIT_INPUT",
    "ANSWER_STATUSES",
    "FAILED_STATUSES",
    "EXIT_POLICY",
    "exit_code",
    "runtime_error_message",
    "check_positive",
    "check_nonnegative",
    "check_positive_int",
    "check_size",
    "MAX_SWEEP",
    "MAX_SAMPLES",
    "check_output_path",
    "check_plot_path",
    "finite_or_none",
]


class CLIError(Exception):
    """An input problem reported to the user without a traceback (exit code 2)."""


#: Exit code: the answer (success or a physical outcome), failed numerics, bad input (module docstring).
EXIT_ANSWER, EXIT_FAILED, EXIT_INPUT = 0, 1, 2

#: Status names that are an answer (exit 0): :class:`jaxaero._results.RESULTS` names, and ``estimate``
#: (Selberg's formula in ``jaxaero flutter``).
ANSWER_STATUSES = frozenset({"successful", "no_instability", "static_divergence", "unstable", "estimate",
                             "no_equilibrium", "not_periodic", "period_doubling"})  # last three: jaxaero.stability
#: Status names where the numerics did not deliver the answer (exit 1).
FAILED_STATUSES = frozenset({"diverged", "nonfinite", "out_of_range", "not_converged", "k_out_of_range",
                             "unstable_at_u_min", "invalid_input"})

#: The policy as ``jaxaero --help`` prints it.
EXIT_POLICY = """exit codes (every command):
  0  the answer: success, or a physical outcome within the range asked (no_instability up to --u-max,
     static_divergence before flutter, unstable above U_cr in buffet, Selberg's estimate)
  1  the numerics did not deliver it: a run stopped early (diverged, nonfinite, out_of_range, or a check
     inside the compiled program), a root did not converge (not_converged), K_cr outside the
     flutter-derivative table (k_out_of_range), unstable already at the lowest speed searched
     (unstable_at_u_min), a structural input outside its domain (invalid_input), non-finite
     sensitivities, failed Monte Carlo members, reliability not converged
  2  bad input: a flag or a case file (the message names it), or a usage error"""


def exit_code(*statuses) -> int:
    """:data:`EXIT_ANSWER` if every status (a name, or a concrete :class:`jaxaero._results.RESULTS` item) is in
    :data:`ANSWER_STATUSES`, else :data:`EXIT_FAILED`."""
    names = []
    for s in statuses:
        if not isinstance(s, str):
            from .._results import status_name

            s = status_name(s)
        if s not in ANSWER_STATUSES and s not in FAILED_STATUSES:
            raise ValueError(f"exit_code: status {s!r} is in neither ANSWER_STATUSES nor FAILED_STATUSES")
        names.append(s)
    return EXIT_ANSWER if all(n in ANSWER_STATUSES for n in names) else EXIT_FAILED


def runtime_error_message(error) -> str | None:
    """The message of a check raised inside ``jit`` (:func:`equinox.error_if`: an ``EquinoxRuntimeError``,
    or the ``JaxRuntimeError`` that wraps it), without JAX's and Equinox's preamble and traceback text, on
    one line; None when ``error`` (an exception, or its text) holds no such check."""
    text = error if isinstance(error, str) else str(error)
    m = re.search(r"EquinoxRuntimeError: (.*?)(?:\n\s*\n|\n-{5,}|$)", text, flags=re.DOTALL)
    return " ".join(line.strip() for line in m.group(1).strip().splitlines()) if m else None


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


#: Largest speeds of a seeding sweep (``--n-sweep``): the sweep is compiled as one program whose size
#: grows with it, so a typing slip (``--n-sweep 100000000``) is refused instead of hanging the compiler.
MAX_SWEEP = 10_000
#: Largest sample count of ``--samples``/``--is-samples`` (reliability; buffet has its own memory guard).
MAX_SAMPLES = 10_000_000


def check_size(flag: str, value, lo: int, hi: int, what: str = "") -> int | None:
    """``value`` (None passes) an integer in [lo, hi] (a size flag, checked before anything is compiled)."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise CLIError(f"{flag} {value!r}: must be an integer in [{lo}, {hi}]" + (f" ({what})" if what else ""))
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


def add_set_argument(parser) -> None:
    """The ``--set SECTION.KEY=VALUE`` flag (repeatable): overrides of the case file, validated like it."""
    parser.add_argument("--set", action="append", default=None, metavar="SECTION.KEY=VALUE", dest="set",
                        help="override a case-file value, checked like the file (repeatable; TOML values, e.g. "
                             "--set model.psi_threshold=0.09 --set wind.w_angle_deg=1.0 --set model.mode=smooth)")


def load_case_with_overrides(args):
    """The case of ``args.case`` with the ``--set`` overrides applied (bad input → :class:`CLIError`)."""
    from ..io import load_case

    try:
        return load_case(args.case, getattr(args, "set", None))
    except ValueError as e:
        raise CLIError(str(e)) from None
