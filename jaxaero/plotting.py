"""Matplotlib figures (optional extra: ``pip install jaxaero[plot]``).

matplotlib is imported lazily, and figures are built with the object-oriented API
(``matplotlib.figure.Figure`` rendered by the Agg canvas), so importing this module never selects or
changes a global backend and works on headless machines.
"""

from __future__ import annotations

import numpy as np

__all__ = ["require_matplotlib", "plot_result", "save_result_plot", "plot_flutter_diagram", "save_flutter_diagram"]


def require_matplotlib():
    """Import and return ``matplotlib.figure``; raise ``ImportError`` with install advice if missing."""
    try:
        import matplotlib.figure as mfig
        from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: F401
    except ImportError as e:  # pragma: no cover - exercised by monkeypatching in tests
        raise ImportError(
            "plotting needs matplotlib, which is not installed: pip install 'jaxaero[plot]'"
        ) from e
    return mfig


def _figure(figsize):
    """A new Agg-backed figure (no global backend is selected or changed)."""
    mfig = require_matplotlib()
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # optional dependency, after the check

    fig = mfig.Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def plot_result(result, title: str | None = None, node: int = 0):
    """Figure of a coupled run (:class:`jaxaero.simulate.SimulationResult`): section displacements
    y, z (m) and θ (deg) and forces D, L (N/m), M (N·m/m) of ``node`` against time (s)."""
    t = np.asarray(result.t, dtype=float)
    q = np.asarray(result.q, dtype=float)[:, node, :]
    F = np.asarray(result.forces, dtype=float)[:, node, :]
    fig = _figure((10, 7))
    axes = fig.subplots(3, 2, sharex=True)
    disp = [(q[:, 0], "y [m]"), (q[:, 1], "z [m]"), (np.rad2deg(q[:, 2]), "θ [deg]")]
    force = [(F[:, 0], "D [N/m]"), (F[:, 1], "L [N/m]"), (F[:, 2], "M [N·m/m]")]
    for i in range(3):
        for j, (x, label) in enumerate((disp[i], force[i])):
            ax = axes[i, j]
            ax.plot(t, x, lw=0.8)
            ax.set_ylabel(label)
            ax.grid(True, lw=0.3)
    axes[-1, 0].set_xlabel("t [s]")
    axes[-1, 1].set_xlabel("t [s]")
    if title:
        fig.suptitle(title)
    return fig


def save_result_plot(result, path, title: str | None = None, dpi: int = 120) -> None:
    """Write :func:`plot_result` to ``path`` (format from the suffix, e.g. ``.png``, ``.pdf``)."""
    fig = plot_result(result, title=title)
    fig.savefig(path, dpi=dpi)


def plot_flutter_diagram(U, frequency_hz, damping_ratio, U_cr=None):
    """V–f and V–ζ diagrams: ``frequency_hz`` (Hz) and ``damping_ratio`` (-) of each branch (n_U,
    n_branches) against the wind speed ``U`` (m/s, (n_U,)); a dashed line at ``U_cr`` if finite."""
    fig = _figure((6, 6))
    ax = fig.subplots(2, 1, sharex=True)
    ax[0].plot(U, frequency_hz)
    ax[0].set_ylabel("frequency (Hz)")
    ax[1].plot(U, damping_ratio)
    ax[1].axhline(0, color="k", lw=0.5)
    ax[1].set_ylabel("damping ratio (-)")
    ax[1].set_xlabel("U (m/s)")
    if U_cr is not None and np.isfinite(U_cr):
        for a in ax:
            a.axvline(U_cr, color="r", ls="--", lw=0.8)
    return fig


def save_flutter_diagram(U, frequency_hz, damping_ratio, path, U_cr=None, dpi: int = 120) -> None:
    """Write :func:`plot_flutter_diagram` to ``path`` (format from the suffix)."""
    plot_flutter_diagram(U, frequency_hz, damping_ratio, U_cr=U_cr).savefig(path, dpi=dpi)
