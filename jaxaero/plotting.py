"""Matplotlib figures (optional extra: ``pip install jaxaero[plot]``).

matplotlib is imported lazily, and figures are built with the object-oriented API
(``matplotlib.figure.Figure`` rendered by the Agg canvas), so importing this module never selects or
changes a global backend and works on headless machines.
"""

from __future__ import annotations

import numpy as np

__all__ = ["require_matplotlib", "plot_result", "save_result_plot"]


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


def plot_result(result, title: str | None = None, node: int = 0):
    """Figure of a coupled run (:class:`jaxaero.simulate.SimulationResult`): section displacements
    y, z (m) and θ (deg) and forces D, L (N/m), M (N·m/m) of ``node`` against time (s)."""
    mfig = require_matplotlib()
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    t = np.asarray(result.t, dtype=float)
    q = np.asarray(result.q, dtype=float)[:, node, :]
    F = np.asarray(result.forces, dtype=float)[:, node, :]
    fig = mfig.Figure(figsize=(10, 7), layout="constrained")
    FigureCanvasAgg(fig)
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
