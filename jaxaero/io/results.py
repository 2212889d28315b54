"""Results of runs as files and summaries: result CSV, statistics, status fields for JSON.

:func:`write_result_csv` writes a coupled run (:class:`jaxaero.simulate.SimulationResult`) as CSV with
columns ``t, eta_1 … eta_n, y, z, theta, D, L, M`` (section displacements in m, m, rad and forces per
unit length in N/m, N/m, N·m/m at one node); :func:`read_result_csv` reads it back;
:func:`result_summary` gives the status, RMS (root mean square about zero) and maximum absolute values.
Statuses are items of :class:`jaxaero._results.RESULTS`; files and JSON carry their name
(``"successful"``, ``"out_of_range"``, …) and integer code (:func:`status_fields`).
"""

from __future__ import annotations

import pathlib

import numpy as np

from .._results import RESULTS, status_code, status_message, status_name
from .._tables import read_csv_columns, write_table

__all__ = [
    "RESULT_QUANTITIES",
    "result_columns",
    "write_result_csv",
    "read_result_csv",
    "result_summary",
    "structure_dofs",
    "status_fields",
    "is_successful",
]

RESULT_QUANTITIES = ("y", "z", "theta")


def status_fields(status) -> dict:
    """``{"status": name, "status_code": int, "status_message": str}`` of a concrete scalar
    :class:`~jaxaero._results.RESULTS` item (the message is "success" for ``successful``)."""
    return {"status": status_name(status), "status_code": status_code(status), "status_message": status_message(status)}


def is_successful(status) -> bool:
    """Whether a concrete scalar status item is ``RESULTS.successful``."""
    return bool(status == RESULTS.successful)


def result_columns(result, node: int = 0) -> tuple[list[str], np.ndarray]:
    """Header and (n_save, n_cols) array of a :class:`~jaxaero.simulate.SimulationResult`:
    ``t, eta_1 … eta_n, y, z, theta, D, L, M`` (displacements and forces of ``node``)."""
    t = np.asarray(result.t, dtype=float)
    eta = np.asarray(result.eta, dtype=float)
    q = np.asarray(result.q, dtype=float)[:, node, :]
    F = np.asarray(result.forces, dtype=float)[:, node, :]
    header = ["t", *[f"eta_{i + 1}" for i in range(eta.shape[1])], "y", "z", "theta", "D", "L", "M"]
    return header, np.column_stack([t, eta, q, F])


#: Units of the result CSV columns (the header carries them: ``t [s]``, ``theta [rad]``, ``M [N·m/m]``);
#: modal coordinates η are in the unit of the mode-shape normalisation.
COLUMN_UNITS = {"t": "s", "y": "m", "z": "m", "theta": "rad", "D": "N/m", "L": "N/m", "M": "N·m/m"}


def _with_unit(name: str) -> str:
    return f"{name} [{COLUMN_UNITS[name]}]" if name in COLUMN_UNITS else name


def _strip_unit(name: str) -> str:
    return name.split(" [", 1)[0]


def write_result_csv(path, result, comment: str | None = None, node: int = 0) -> None:
    """Write a coupled run as CSV (columns ``t [s], eta_1 … eta_n, y [m], z [m], theta [rad], D [N/m],
    L [N/m], M [N·m/m]``: SI units in the header, θ in rad, displacements and forces per unit length at
    ``node``, default 0)."""
    header, data = result_columns(result, node)
    write_table(path, [_with_unit(h) for h in header], data, comment)


def read_result_csv(path) -> dict[str, np.ndarray]:
    """Read a file written by :func:`write_result_csv` into ``{column: array}`` (column names without
    their ``[unit]`` suffix: ``t``, ``eta_1``, …, ``theta``, ``M``)."""
    path = pathlib.Path(path)
    with open(path, newline="", encoding="utf-8") as fh:
        for line in fh:
            if line.strip() and not line.startswith("#"):
                header = [h.strip() for h in line.split(",")]
                break
        else:
            raise ValueError(f"{path.name}: no header line")
    return {_strip_unit(k): v for k, v in read_csv_columns(path, header).items()}


def structure_dofs(structure) -> tuple:
    """The section DOFs (of ``y``, ``z``, ``theta``) that the structure's modes move: a z–θ section
    (mode shapes with a zero y row) has ``("z", "theta")``."""
    phi = np.asarray(structure.mode_shapes, dtype=float)  # (nodes, 3, modes)
    moves = np.any(phi != 0.0, axis=(0, 2))
    return tuple(k for k, m in zip(RESULT_QUANTITIES, moves) if m) or RESULT_QUANTITIES


def result_summary(result, node: int = 0) -> dict:
    """Status and statistics of ``node`` (default 0): ``{"status", "status_code", "status_message",
    "rms": {y, z, theta}, "mean": {…}, "std": {…}, "max": {y, z, theta}, "n_saved", "n_valid",
    "diverged_step"}``; ``status`` is the :class:`~jaxaero._results.RESULTS` name (``"successful"``,
    ``"diverged"``, …); rms = sqrt(mean(x²)) (static mean included), mean, std = σ about the mean, and
    max = max |x| (m, m, rad) over the ``n_valid`` samples saved before a failure (all of them for
    a successful run; the frozen tail of a diverged run is excluded); ``diverged_step`` the step of the
    failure (−1 if none)."""
    q = np.asarray(result.q, dtype=float)[:, node, :]
    n_valid = int(getattr(result, "n_valid", q.shape[0]))
    qv = q[: max(n_valid, 1)]
    return {
        **status_fields(result.status),
        "rms": {k: float(np.sqrt(np.mean(qv[:, i] ** 2))) for i, k in enumerate(RESULT_QUANTITIES)},
        "mean": {k: float(np.mean(qv[:, i])) for i, k in enumerate(RESULT_QUANTITIES)},
        "std": {k: float(np.std(qv[:, i])) for i, k in enumerate(RESULT_QUANTITIES)},
        "max": {k: float(np.max(np.abs(qv[:, i]))) for i, k in enumerate(RESULT_QUANTITIES)},
        "n_saved": int(q.shape[0]),
        "n_valid": n_valid,
        "diverged_step": int(getattr(result, "diverged_step", -1)),
    }
