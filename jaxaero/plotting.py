"""Matplotlib figures (optional extra: ``pip install jaxaero[plot]``).

Figures engineers expect, each returning a :class:`matplotlib.figure.Figure` whose axes carry labels
with units and a legend:

* :func:`plot_result` — time histories of a coupled run;
* :func:`plot_flutter_diagram` — V–f / V–ζ diagrams with named, continuously tracked branches (cut and
  marked where a branch stops being oscillatory, :mod:`jaxaero.flutter.tracking`), U_cr and f_cr
  annotated with their values, and the static divergence speed;
* :func:`plot_sigma_along_span` — RMS responses σ(x) along the span, one panel per DOF;
* :func:`plot_ucr_distribution` — histogram and empirical CDF of sampled flutter speeds (reliability);
* :func:`plot_hysteresis_loops` / :func:`plot_loop_fit` — measured loop points against the fitted model;
* :func:`plot_response_psd` — response PSDs (e.g. Welch estimates of simulations) against the
  frequency-domain prediction, with the σ of each curve in the legend.

matplotlib is imported lazily, and figures are built with the object-oriented API
(``matplotlib.figure.Figure`` rendered by the Agg canvas), so importing this module never selects or
changes a global backend and works on headless machines.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "require_matplotlib",
    "save_figure",
    "plot_result",
    "save_result_plot",
    "plot_flutter_diagram",
    "save_flutter_diagram",
    "plot_sigma_along_span",
    "plot_ucr_distribution",
    "plot_hysteresis_loops",
    "plot_loop_fit",
    "plot_response_psd",
]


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


def plot_result(result, title: str | None = None, node: int = 0, dofs=("y", "z", "theta")):
    """Figure of a coupled run (:class:`jaxaero.simulate.SimulationResult`): section displacements
    y, z (m) and θ (deg) and forces D, L (N/m), M (N·m/m) of ``node`` against time (s), one row per DOF
    in ``dofs`` (the DOFs the structure has, e.g. ``("z", "theta")`` for a z–θ section:
    :func:`jaxaero.io.structure_dofs`) with the force that works on it."""
    t = np.asarray(result.t, dtype=float)
    q = np.asarray(result.q, dtype=float)[:, node, :]
    F = np.asarray(result.forces, dtype=float)[:, node, :]
    rows = [i for i, k in enumerate(("y", "z", "theta")) if k in tuple(dofs)]
    if not rows:
        raise ValueError(f"plot_result: dofs must name some of 'y', 'z', 'theta', got {dofs!r}")
    fig = _figure((10, 2.4 * len(rows) + 0.6))
    axes = np.atleast_2d(fig.subplots(len(rows), 2, sharex=True))
    disp = [(q[:, 0], "y [m]"), (q[:, 1], "z [m]"), (np.rad2deg(q[:, 2]), "θ [deg]")]
    force = [(F[:, 0], "D [N/m]"), (F[:, 1], "L [N/m]"), (F[:, 2], "M [N·m/m]")]
    for r, i in enumerate(rows):
        for j, (x, label) in enumerate((disp[i], force[i])):
            ax = axes[r, j]
            ax.plot(t, x, lw=0.8)
            ax.set_ylabel(label)
            ax.grid(True, lw=0.3)
    axes[-1, 0].set_xlabel("t [s]")
    axes[-1, 1].set_xlabel("t [s]")
    if title:
        fig.suptitle(title)
    return fig


def save_result_plot(result, path, title: str | None = None, dpi: int = 120, node: int = 0,
                     dofs=("y", "z", "theta")) -> None:
    """Write :func:`plot_result` to ``path`` (format from the suffix, e.g. ``.png``, ``.pdf``)."""
    fig = plot_result(result, title=title, node=node, dofs=dofs)
    fig.savefig(path, dpi=dpi)


def save_figure(fig, path, dpi: int = 120) -> None:
    """Write ``fig`` to ``path`` (format from the suffix, e.g. ``.png``, ``.pdf``) at ``dpi``."""
    fig.savefig(path, dpi=dpi)


# ------------------------------------------------------------------------------------------------
# Flutter
# ------------------------------------------------------------------------------------------------

_END_TEXT = {
    "non-oscillatory": "non-oscillatory beyond",
    "heavily damped": "heavily damped beyond",
    "jump": "no continuous root beyond",
    "non-finite": "lost beyond",
}


def plot_flutter_diagram(U, frequency_hz=None, damping_ratio=None, U_cr=None, *, f_cr=None, U_divergence=None,
                         labels=None, tracked=None, flutter_branch=None, flutter_mode=None, mode_shares=None,
                         title=None):
    """V–f and V–ζ diagrams of a velocity sweep.

    Either ``tracked`` (a :class:`jaxaero.flutter.tracking.TrackedBranches`, branches already cut where
    they stop being continuous oscillatory modes; its ``labels`` name the curves and each cut is marked
    with ×), or raw arrays ``frequency_hz`` (Hz) and ``damping_ratio`` (-) of shape (n_U, n_branches)
    along ``U`` (m/s, (n_U,)), tracked here by :func:`jaxaero.flutter.tracking.track_branches` from
    λ = 2πf(−ζ + i√(1−ζ²))/√(1−ζ²) (exact inversion of the two definitions).

    ``labels`` (n_branches,) mode names (default ``branch j``); ``U_cr`` (m/s) and ``f_cr`` (Hz) are
    drawn and annotated with their values when finite (a dashed red line; the flutter point marked on
    both panels); ``U_divergence`` (m/s) a dotted line labelled "static divergence"; ``flutter_branch``
    the index of the branch that goes unstable (drawn thicker; an index into the plotted branches);
    ``flutter_mode`` the name of the flutter mode (the still-air mode its branch continues from), shown
    in the U_cr legend entry and annotation; ``mode_shares`` {mode name: kinetic-energy share} of the
    flutter eigenvector, listed in the annotation."""
    from .flutter.tracking import track_branches  # core, numpy-only

    if tracked is None:
        if frequency_hz is None or damping_ratio is None:
            raise ValueError("plot_flutter_diagram: give tracked=… or both frequency_hz and damping_ratio")
        f = np.atleast_2d(np.asarray(frequency_hz, dtype=float).T).T
        z = np.atleast_2d(np.asarray(damping_ratio, dtype=float).T).T
        if f.shape != z.shape:
            raise ValueError(f"plot_flutter_diagram: frequency_hz shape {f.shape} differs from damping_ratio {z.shape}")
        zc = np.clip(z, -1 + 1e-15, 1 - 1e-15)
        lam = 2 * np.pi * f / np.sqrt(1 - zc**2) * (-zc + 1j * np.sqrt(1 - zc**2))
        tracked = track_branches(U, lam, labels=labels)
    elif labels is not None:
        tracked = type(tracked)(tracked.U, tracked.eigenvalues, tracked.end, tracked.reason, tuple(labels))
    Uv = np.asarray(tracked.U, dtype=float)
    f, z = tracked.frequency_hz, tracked.damping_ratio
    fig = _figure((7.5, 7))
    ax = fig.subplots(2, 1, sharex=True)
    colors = [f"C{j % 10}" for j in range(f.shape[1])]
    for j, lab in enumerate(tracked.labels):
        lw = 2.2 if flutter_branch is not None and j == int(flutter_branch) else 1.4
        ax[0].plot(Uv, f[:, j], color=colors[j], lw=lw, label=lab)
        ax[1].plot(Uv, z[:, j], color=colors[j], lw=lw, label=lab)
        if tracked.reason[j]:
            k = int(tracked.end[j])
            why = tracked.reason[j]
            text = f"{_END_TEXT.get(why, why)} {Uv[k]:.1f} m/s"
            for a, y in ((ax[0], f[k, j]), (ax[1], z[k, j])):
                a.plot([Uv[k]], [y], "x", color=colors[j], ms=9, mew=2)
            ax[1].annotate(f"{lab}: {text}", (Uv[k], z[k, j]), textcoords="offset points", xytext=(-8, 4),
                           ha="right", fontsize=8, color=colors[j])
    ax[1].axhline(0, color="k", lw=0.6)
    if U_divergence is not None and np.isfinite(U_divergence):
        for a in ax:
            a.axvline(U_divergence, color="0.3", ls=":", lw=1.2)
        ax[1].plot([], [], color="0.3", ls=":", label=f"static divergence U_d = {U_divergence:.1f} m/s")
    if U_cr is not None and np.isfinite(U_cr):
        for a in ax:
            a.axvline(U_cr, color="r", ls="--", lw=0.9)
        lab = f"flutter U_cr = {U_cr:.2f} m/s" if not flutter_mode else (
            f"flutter ({flutter_mode} branch) U_cr = {U_cr:.2f} m/s")
        if f_cr is not None and np.isfinite(f_cr):
            lab += f", f_cr = {f_cr:.4f} Hz"
            ax[0].plot([U_cr], [f_cr], "o", color="r", ms=6, zorder=5)
            head = f"flutter mode: {flutter_mode}\n" if flutter_mode else ""
            if mode_shares:
                head += "energy shares: " + ", ".join(f"{k} {v:.2f}" for k, v in mode_shares.items()) + "\n"
            ax[0].annotate(f"{head}U_cr = {U_cr:.2f} m/s\nf_cr = {f_cr:.4f} Hz", (U_cr, f_cr),
                           textcoords="offset points", xytext=(10, -38), fontsize=9, color="r",
                           bbox={"boxstyle": "round", "fc": "white", "ec": "r", "alpha": 0.85})
        ax[1].plot([U_cr], [0.0], "o", color="r", ms=6, zorder=5)
        ax[1].plot([], [], color="r", ls="--", label=lab)
    ax[0].set_ylabel("frequency f [Hz]")
    ax[1].set_ylabel("damping ratio ζ [-]")
    ax[1].set_xlabel("mean wind speed U [m/s]")
    for a in ax:
        a.grid(True, lw=0.3)
    ax[0].legend(fontsize=8, loc="best")
    ax[1].legend(fontsize=8, loc="best")
    ax[0].set_title(title or "V–f and V–ζ diagram")
    return fig


def save_flutter_diagram(U, frequency_hz, damping_ratio, path, U_cr=None, dpi: int = 120, **kwargs) -> None:
    """Write :func:`plot_flutter_diagram` to ``path`` (format from the suffix); ``kwargs`` as there."""
    plot_flutter_diagram(U, frequency_hz, damping_ratio, U_cr=U_cr, **kwargs).savefig(path, dpi=dpi)


# ------------------------------------------------------------------------------------------------
# Buffeting: σ along the span, response PSDs
# ------------------------------------------------------------------------------------------------


def _curves(name, values, shape_hint=None):
    """``values`` as {label: (n, k) array}: an array is one unlabelled curve set, a mapping several."""
    if isinstance(values, dict):
        out = {str(k): np.asarray(v, dtype=float) for k, v in values.items()}
    else:
        out = {"": np.asarray(values, dtype=float)}
    for k, v in out.items():
        if v.ndim == 1:
            out[k] = v[:, None]
        elif v.ndim != 2:
            raise ValueError(f"{name}: expected arrays of shape (n, n_dof), got {v.shape} for {k or name!r}")
        if shape_hint is not None and out[k].shape[0] != shape_hint:
            raise ValueError(f"{name}: {out[k].shape[0]} rows for {k or name!r}, expected {shape_hint}")
    return out


def plot_sigma_along_span(x, sigma, dof_labels, units=None, *, reference=None, title=None,
                          xlabel="position along the span x [m]"):
    """RMS response σ along the span: one panel per DOF.

    ``x`` (n_x,) node positions (m); ``sigma`` (n_x, n_dof) standard deviations, or a mapping
    {curve label: (n_x, n_dof)} to compare several (e.g. ``{"frequency domain": …, "time domain": …}``);
    ``dof_labels`` (n_dof,) e.g. ``("y", "z", "θ")``; ``units`` (n_dof,) e.g. ``("m", "m", "rad")``;
    ``reference`` an optional mapping {label: (x_ref, sigma_ref (n_ref, n_dof))} drawn as markers
    (measurements, published values).  Axes: ``σ_<dof> [<unit>]`` against ``xlabel``."""
    x = np.asarray(x, dtype=float).ravel()
    curves = _curves("plot_sigma_along_span: sigma", sigma, x.size)
    n_dof = next(iter(curves.values())).shape[1]
    dof_labels = list(dof_labels)
    if len(dof_labels) != n_dof:
        raise ValueError(f"plot_sigma_along_span: dof_labels has {len(dof_labels)} names for {n_dof} columns")
    units = [None] * n_dof if units is None else list(units)
    if len(units) != n_dof:
        raise ValueError(f"plot_sigma_along_span: units has {len(units)} entries for {n_dof} columns")
    fig = _figure((7, 2.2 * n_dof + 0.6))
    axes = np.atleast_1d(fig.subplots(n_dof, 1, sharex=True))
    for i, a in enumerate(axes):
        for k, (lab, v) in enumerate(curves.items()):
            a.plot(x, v[:, i], color=f"C{k}", lw=1.4, label=lab or None)
        for k, (lab, (xr, sr)) in enumerate((reference or {}).items()):
            sr = np.asarray(sr, dtype=float).reshape(len(np.atleast_1d(xr)), -1)
            a.plot(np.atleast_1d(xr), sr[:, i], "o", color=f"C{k + len(curves)}", ms=4, label=lab)
        unit = f" [{units[i]}]" if units[i] else ""
        a.set_ylabel(f"σ_{dof_labels[i]}{unit}")
        a.grid(True, lw=0.3)
        if a.get_legend_handles_labels()[1]:
            a.legend(fontsize=8)
    axes[-1].set_xlabel(xlabel)
    axes[0].set_title(title or "standard deviation of the response along the span")
    return fig


def _trapezoid(y, x):
    return np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(x)[:, None], axis=0)


def plot_response_psd(f, psd, f_prediction, psd_prediction, dof_labels, units=None, *,
                      labels=("time domain (Welch)", "frequency domain"), title=None, loglog=True):
    """One-sided response PSDs S(f) of a simulation against the frequency-domain prediction.

    ``f`` (n_f,) Hz and ``psd`` (n_f, n_dof) in unit²/Hz; ``f_prediction`` (m,) and ``psd_prediction``
    (m, n_dof) the prediction.  The legend gives σ = √∫S df of each curve (trapezoid rule) so the two
    can be compared at a glance.  ``dof_labels``/``units`` as :func:`plot_sigma_along_span`."""
    f = np.asarray(f, dtype=float).ravel()
    fp = np.asarray(f_prediction, dtype=float).ravel()
    S = _curves("plot_response_psd: psd", psd, f.size)[""]
    Sp = _curves("plot_response_psd: psd_prediction", psd_prediction, fp.size)[""]
    if S.shape[1] != Sp.shape[1]:
        raise ValueError(f"plot_response_psd: psd has {S.shape[1]} DOFs, psd_prediction {Sp.shape[1]}")
    n_dof = S.shape[1]
    dof_labels = list(dof_labels)
    if len(dof_labels) != n_dof:
        raise ValueError(f"plot_response_psd: dof_labels has {len(dof_labels)} names for {n_dof} columns")
    units = [None] * n_dof if units is None else list(units)
    sig, sigp = np.sqrt(_trapezoid(S, f)), np.sqrt(_trapezoid(Sp, fp))
    fig = _figure((7, 2.3 * n_dof + 0.6))
    axes = np.atleast_1d(fig.subplots(n_dof, 1, sharex=True))
    for i, a in enumerate(axes):
        unit = units[i] or ""
        plot = a.loglog if loglog else a.plot
        plot(f, S[:, i], color="C0", lw=0.9, label=f"{labels[0]}: σ = {sig[i]:.3g} {unit}".rstrip())
        plot(fp, Sp[:, i], color="C3", lw=1.5, ls="--", label=f"{labels[1]}: σ = {sigp[i]:.3g} {unit}".rstrip())
        a.set_ylabel(f"S_{dof_labels[i]} [{unit}²/Hz]" if unit else f"S_{dof_labels[i]} [1/Hz]")
        a.grid(True, which="both", lw=0.3)
        a.legend(fontsize=8)
    axes[-1].set_xlabel("frequency f [Hz]")
    axes[0].set_title(title or "response power spectral densities")
    return fig


# ------------------------------------------------------------------------------------------------
# Reliability: distribution of U_cr
# ------------------------------------------------------------------------------------------------


def plot_ucr_distribution(U_cr, *, reference=None, quantiles=(0.05, 0.5, 0.95), bins="auto", label="U_cr",
                          unit="m/s", title=None):
    """Histogram (density) and empirical CDF of sampled flutter speeds ``U_cr`` (m/s, (n,)).

    Non-finite samples (no instability within the searched range) are left out of the histogram but
    kept in the CDF as +∞ (so the CDF tops out at the fraction of finite samples: a censored sample) and
    counted in the title.  ``quantiles`` are marked and annotated with their values (empirical, NumPy's
    default linear interpolation, over all samples); ``reference`` (m/s) a deterministic value drawn
    as a dashed black line (e.g. the nominal design)."""
    u = np.asarray(U_cr, dtype=float).ravel()
    if u.size == 0:
        raise ValueError("plot_ucr_distribution: U_cr is empty")
    finite = u[np.isfinite(u)]
    n_cens = u.size - finite.size
    fig = _figure((7.5, 6))
    ax = fig.subplots(2, 1, sharex=True)
    if finite.size:
        std = finite.std(ddof=1) if finite.size > 1 else 0.0
        ax[0].hist(finite, bins=bins, density=True, color="C0", alpha=0.7,
                   label=f"{finite.size} samples: mean {finite.mean():.2f}, std {std:.2f} {unit}")
    xs = np.sort(np.where(np.isfinite(u), u, np.inf))
    cdf = np.arange(1, u.size + 1) / u.size
    ax[1].step(xs[np.isfinite(xs)], cdf[np.isfinite(xs)], where="post", color="C0", label="empirical CDF")
    uq = np.where(np.isfinite(u), u, np.inf)
    for k, q in enumerate(quantiles):
        v = float(np.quantile(uq, q))
        if not np.isfinite(v):
            continue
        for a in ax:
            a.axvline(v, color=f"C{k + 1}", ls="-.", lw=0.9)
        ax[1].plot([], [], color=f"C{k + 1}", ls="-.", label=f"{100 * q:g} % quantile = {v:.2f} {unit}")
    if reference is not None and np.isfinite(reference):
        for a in ax:
            a.axvline(reference, color="k", ls="--", lw=1.0)
        ax[1].plot([], [], color="k", ls="--", label=f"reference {label} = {reference:.2f} {unit}")
    ax[0].set_ylabel(f"probability density [1/({unit})]")
    ax[1].set_ylabel(f"P({label} ≤ U) [-]")
    ax[1].set_xlabel(f"{label} [{unit}]")
    ax[1].set_ylim(0, 1.02)
    for a in ax:
        a.grid(True, lw=0.3)
        a.legend(fontsize=8, loc="best")
    t = title or f"distribution of {label}"
    ax[0].set_title(t + (f" ({n_cens} of {u.size} samples without instability)" if n_cens else ""))
    return fig


# ------------------------------------------------------------------------------------------------
# Hysteresis loops
# ------------------------------------------------------------------------------------------------


def plot_hysteresis_loops(psi_rad, measured, fitted, coefficients=("C_M",), *, loop_labels=None, title=None):
    """Force-coefficient loops against the instantaneous angle of attack ψ: measured points (dots)
    and the fitted model (lines), one colour per loop, one panel per coefficient.

    ``psi_rad``, ``measured``, ``fitted``: sequences over loops of arrays (n_samples,) for ψ (rad) and
    (n_samples,) or (n_samples, n_coef) for the coefficients (-), e.g. from
    :func:`identification.loops.predict`; ``coefficients`` (n_coef,) their names; ``loop_labels``
    (n_loops,) e.g. ``"V* = 10"``.  ψ is plotted in degrees."""
    psis = [np.asarray(p, dtype=float).ravel() for p in psi_rad]
    meas = [np.asarray(m, dtype=float).reshape(len(p), -1) for m, p in zip(measured, psis)]
    fits = [np.asarray(m, dtype=float).reshape(len(p), -1) for m, p in zip(fitted, psis)]
    if not (len(psis) == len(meas) == len(fits)) or not psis:
        raise ValueError(f"plot_hysteresis_loops: need the same number (≥ 1) of loops in psi_rad, measured and "
                         f"fitted, got {len(psis)}, {len(meas)}, {len(fits)}")
    coefficients = list(coefficients)
    n_c = len(coefficients)
    for i, (m, g) in enumerate(zip(meas, fits)):
        if m.shape[1] != n_c or g.shape[1] != n_c:
            raise ValueError(f"plot_hysteresis_loops: loop {i} has {m.shape[1]} measured / {g.shape[1]} fitted "
                             f"coefficients, expected {n_c} ({coefficients})")
    loop_labels = [f"loop {i}" for i in range(len(psis))] if loop_labels is None else list(loop_labels)
    colors = distinct_colors(len(psis))
    fig = _figure((4.2 * n_c + 0.6, 4.2))
    axes = np.atleast_1d(fig.subplots(1, n_c))
    for c, a in enumerate(axes):
        for i, (p, m, g) in enumerate(zip(psis, meas, fits)):
            col = colors[i]
            a.plot(np.rad2deg(p), m[:, c], ".", color=col, ms=3, alpha=0.6)
            a.plot(np.rad2deg(p), g[:, c], "-", color=col, lw=1.3, label=loop_labels[i])
        a.plot([], [], ".", color="0.3", label="measured")
        a.plot([], [], "-", color="0.3", label="fit")
        a.set_xlabel("angle of attack ψ [deg]")
        a.set_ylabel(f"{coefficients[c]} [-]")
        a.grid(True, lw=0.3)
        if c == 0 or len(psis) <= 4:  # many loops: one legend (the first panel), not one per coefficient
            a.legend(fontsize=7, ncol=2 if len(psis) > 6 else 1)
    fig.suptitle(title or "hysteresis loops: measured points and fit")
    return fig


def distinct_colors(n: int) -> list:
    """``n`` colours, all different: matplotlib's ten-colour cycle for n ≤ 10, ``tab20`` for n ≤ 20,
    evenly spaced samples of ``turbo`` beyond."""
    import matplotlib

    if n <= 10:
        return [f"C{i}" for i in range(n)]
    if n <= 20:
        cmap = matplotlib.colormaps["tab20"]
        return [cmap(i) for i in range(n)]
    cmap = matplotlib.colormaps["turbo"]
    return [cmap(x) for x in np.linspace(0.05, 0.95, n)]


#: Coefficient names as the package writes them everywhere (loops' components D, L, M are C_D, C_L, C_M).
COEFFICIENT_NAMES = {"D": "C_D", "L": "C_L", "M": "C_M", "CD": "C_D", "CL": "C_L", "CM": "C_M"}


def loop_labels(vstar, psi_rad, n) -> list:
    """A label per loop that tells the loops apart: ``V* = 7``, with the mean angle and amplitude of ψ
    (deg) added where several loops share a V* (``V* = 7, ψ = 3.5° ± 1°``), and a running number if
    even those coincide."""
    v = [float(x) for x in np.asarray(vstar)]
    labels = [f"V* = {x:g}" for x in v]
    for i, x in enumerate(v):
        if v.count(x) > 1:
            p = np.rad2deg(np.asarray(psi_rad[i], dtype=float)[: int(n[i])])
            mean, amp = round(0.5 * (p.max() + p.min()), 2) + 0.0, round(0.5 * (p.max() - p.min()), 2)
            labels[i] += f", ψ = {mean:g}° ± {amp:g}°"
    for i, lab in enumerate(list(labels)):
        if labels.count(lab) > 1:
            same = [j for j, other in enumerate(labels) if other == lab]
            for k, j in enumerate(same):
                labels[j] = f"{lab} (#{k + 1})"
    return labels


def plot_loop_fit(data, predicted, *, title=None):
    """:func:`plot_hysteresis_loops` of a prepared loop batch (``identification.loops.LoopSet``: fields
    ``psi`` (L, n) rad, ``C`` (L, n, k), ``n`` valid samples per loop, ``vstar``, ``components``) against
    ``predicted`` (L, n, k), e.g. ``identification.loops.predict(fit.model, data)``; padding is
    dropped and each loop is labelled with its reduced velocity V* (and its mean angle and amplitude
    where V* repeats: :func:`loop_labels`), each in its own colour; the coefficients are named C_D, C_L,
    C_M as in every other figure."""
    psi, C, P = np.asarray(data.psi), np.asarray(data.C), np.asarray(predicted)
    if P.shape != C.shape:
        raise ValueError(f"plot_loop_fit: predicted has shape {P.shape}, the loops' C {C.shape}")
    n = np.asarray(data.n).astype(int)
    names = [COEFFICIENT_NAMES.get(c, c) for c in data.components]
    return plot_hysteresis_loops([psi[i, : n[i]] for i in range(len(n))], [C[i, : n[i]] for i in range(len(n))],
                                 [P[i, : n[i]] for i in range(len(n))], names,
                                 loop_labels=loop_labels(data.vstar, psi, n), title=title)
