"""Figures of jaxaero.plotting (Agg canvas, no global backend) and the branch tracking of
jaxaero.flutter.tracking: each figure is produced, renders to PNG and carries its labels and values."""

import io
import math

import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate

from jaxaero import flutter as fl
from jaxaero import plotting
from jaxaero.flutter.tracking import mode_names, track_branches, tracked_sweep
from jaxaero.io import load_case


def _texts(fig):
    """Every string a reader sees: titles, axis labels, legend entries, annotations, suptitle."""
    out = []
    for a in fig.axes:
        out += [a.get_title(), a.get_xlabel(), a.get_ylabel()]
        leg = a.get_legend()
        if leg is not None:
            out += [t.get_text() for t in leg.get_texts()]
        out += [t.get_text() for t in a.texts]
    if fig._suptitle is not None:
        out.append(fig._suptitle.get_text())
    return out


def _renders(fig):
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=50)
    return buf.getvalue()[:8] == b"\x89PNG\r\n\x1a\n"


# ------------------------------------------------------------------------------------------------
# Branch tracking
# ------------------------------------------------------------------------------------------------


def _lam(f, zeta):
    return 2 * np.pi * f / np.sqrt(1 - zeta**2) * (-zeta + 1j * np.sqrt(1 - zeta**2))


def test_track_branches_cuts_jumps_merges_real_roots_and_heavy_damping():
    # Constructed branches (exact data): 0 linear in U throughout; 1 jumps at k = 6; 2 becomes real at
    # k = 4; 3 approaches branch 0 linearly and coincides with it from k = 7; 4 has ζ = 0.95 ≥ zeta_max
    # from k = 5.  Each is cut at the step before, with its reason.
    U = np.linspace(10.0, 100.0, 10)
    one = np.ones(10)
    f0 = 0.3 - 0.001 * U
    lam = np.stack([_lam(f0, 0.02 * one), _lam(0.1 * one, 0.01 * one), _lam(0.2 * one, 0.05 * one),
                    _lam(0.5 * one, 0.03 * one), _lam(0.4 * one, np.where(np.arange(10) >= 5, 0.95, 0.02))], axis=1)
    lam[6:, 1] = _lam(0.05, 0.01)  # the frequency halves
    lam[4:, 2] = -1.0 + 0j  # a real root
    lam[:, 3] = lam[:, 0] + 0.5 * np.clip(7 - np.arange(10), 0, None) / 7  # locks onto branch 0 at k = 7
    tb = track_branches(U, lam, labels=list("abcde"))
    assert tb.reason == ("", "jump", "non-oscillatory", "merged with a", "heavily damped")
    assert list(tb.end) == [9, 5, 3, 6, 4]
    # values up to the end are the input (exactly), NaN afterwards
    for j in range(5):
        k = tb.end[j]
        np.testing.assert_array_equal(tb.eigenvalues[: k + 1, j], lam[: k + 1, j])
        assert np.all(np.isnan(tb.frequency_hz[k + 1:, j]))
    np.testing.assert_allclose(tb.frequency_hz[:, 0], f0, rtol=1e-12)  # f = |Im λ|/2π inverts _lam
    np.testing.assert_allclose(tb.damping_ratio[:, 0], 0.02, rtol=1e-12)
    with pytest.raises(ValueError, match="eigenvalues"):
        track_branches(U, lam[:5])
    with pytest.raises(ValueError, match="U"):
        track_branches(U[::-1], lam)
    with pytest.raises(ValueError, match="labels"):
        track_branches(U, lam, labels=["x"])


def test_branch_point_is_non_oscillatory_not_a_jump():
    # A pair meeting the real axis at U* = 78: λ = −0.4 + 3i√(1 − U/U*) (Im ~ √(U* − U), exact).
    # With branch_point the fast fall is continuous and the branch is cut where it becomes real;
    # without it (p-k) the fall is flagged as a jump earlier.
    U = np.linspace(50.0, 100.0, 21)
    lam = (-0.4 + 3j * np.sqrt(np.clip(1 - U / 78.0, 0.0, None)))[:, None]
    k_real = int(np.flatnonzero(U >= 78.0)[0])
    tb = track_branches(U, lam, branch_point=True, zeta_max=1.0)
    assert tb.reason == ("non-oscillatory",) and tb.end[0] == k_real - 1
    strict = track_branches(U, lam, zeta_max=1.0)
    assert strict.reason == ("jump",) and strict.end[0] < k_real - 1


def test_state_space_heave_becomes_non_oscillatory_where_eig_says():
    # IABSE 1.1a, --method state-space (quasi-steady): the heave pair becomes two real roots; the cut
    # is the last speed before numpy.linalg.eig of A(U) has no eigenvalue near the heave branch off the
    # real axis (independent eigen-solve).
    from jaxaero.cli.flutter import model_system

    case = load_case("iabse-1.1a")
    system = model_system(case.structure, case.force_model(case.model_name.upper()))
    sw = fl.eigen_sweep(system, jnp.linspace(150.0 / 40, 150.0, 60))
    tb = tracked_sweep(sw, system.structure, case.B)
    assert tb.labels == ("heave (z), 0.100 Hz", "torsion (θ), 0.278 Hz")
    assert tb.reason == ("non-oscillatory", "")
    k = tb.end[0]
    after = np.linalg.eigvals(np.asarray(system.state_matrix(sw.U[k + 1])))
    before = np.linalg.eigvals(np.asarray(system.state_matrix(sw.U[k])))
    assert np.sum(np.abs(after.imag) < 1e-9) == 2 and np.sum(np.abs(before.imag) < 1e-9) == 0


@pytest.fixture(scope="module")
def iabse_sweep():
    case = load_case("iabse-1.1a")
    system = fl.DerivativeSystem(case.structure, case.flutter_derivatives, case.B, case.rho)
    sw = fl.pk_sweep(system, jnp.linspace(150.0 / 40, 150.0, 60))  # the CLI's default sweep
    return case, sw


def test_iabse_heave_branch_is_cut_before_it_jumps(iabse_sweep):
    # Issue #18: the raw p-k heave branch jumps 0.10 → 0.05 → 0.09 Hz near 77 m/s and collapses onto
    # the torsion branch beyond ~95 m/s.  Tracked, each drawn branch is smooth (every second difference
    # of λ below 15 % of |λ|, the jump criterion) and the heave branch ends before 77 m/s, flagged.
    case, sw = iabse_sweep
    raw_f = np.asarray(sw.frequency_hz)[:, 0]
    assert np.max(np.abs(np.diff(raw_f))) > 0.03  # the defect is in the raw sweep
    tb = tracked_sweep(sw, case.structure, case.B)
    assert tb.labels == ("heave (z), 0.100 Hz", "torsion (θ), 0.278 Hz")  # C22-independent: case data
    assert tb.reason[0] and not tb.reason[1]
    assert 60.0 < tb.end_speed(0) < 77.0
    for j in range(2):
        lam = tb.eigenvalues[: tb.end[j] + 1, j]
        d2 = np.abs(np.diff(lam, 2)) / np.abs(lam[1:-1])
        assert d2.max() < 0.15
        assert np.max(np.abs(np.diff(tb.frequency_hz[: tb.end[j] + 1, j]))) < 0.01


def test_mode_names():
    # Section model: mode 1 pure z, mode 2 pure θ (case data); the frequencies are the case's.
    case = load_case("iabse-1.1a")
    assert mode_names(case.structure, case.B) == ("heave (z), 0.100 Hz", "torsion (θ), 0.278 Hz")


# ------------------------------------------------------------------------------------------------
# Figures
# ------------------------------------------------------------------------------------------------


def test_flutter_diagram_labels_values_and_cut_branches(iabse_sweep):
    case, sw = iabse_sweep
    tb = tracked_sweep(sw, case.structure, case.B)
    fig = plotting.plot_flutter_diagram(None, tracked=tb, U_cr=77.2421, f_cr=0.19358, U_divergence=90.4698,
                                        flutter_branch=1, title="IABSE 1.1a")
    texts = "\n".join(_texts(fig))
    for s in ("heave (z), 0.100 Hz", "torsion (θ), 0.278 Hz", "U_cr = 77.24 m/s", "f_cr = 0.1936 Hz",
              "static divergence U_d = 90.5 m/s", "frequency f [Hz]", "damping ratio ζ [-]",
              "mean wind speed U [m/s]", f"beyond {tb.end_speed(0):.1f} m/s"):
        assert s in texts, s
    # the drawn heave curve is the tracked one: NaN beyond the cut (nothing drawn there)
    heave = [ln for ln in fig.axes[0].lines if ln.get_label() == tb.labels[0]][0]
    y = np.asarray(heave.get_ydata(), dtype=float)
    assert np.all(np.isnan(y[tb.end[0] + 1:])) and np.all(np.isfinite(y[: tb.end[0] + 1]))
    assert _renders(fig)
    # raw arrays are tracked the same way (exact λ reconstruction from f and ζ)
    fig2 = plotting.plot_flutter_diagram(np.asarray(sw.U), np.asarray(sw.frequency_hz), np.asarray(sw.damping_ratio),
                                         U_cr=77.2421, labels=tb.labels)
    y2 = [ln for ln in fig2.axes[0].lines if ln.get_label() == tb.labels[0]][0].get_ydata()
    np.testing.assert_allclose(np.asarray(y2, dtype=float), y, rtol=1e-9)
    with pytest.raises(ValueError, match="frequency_hz"):
        plotting.plot_flutter_diagram(np.asarray(sw.U), np.ones((60, 2)), np.ones((60, 3)))


@pytest.mark.slow  # the whole CLI flutter run with its sweep and root (~25 s on 2 shared cores)
def test_cli_flutter_plot(tmp_path, capsys):
    from jaxaero.cli import main

    png = tmp_path / "vf.png"
    assert main(["flutter", "--plot", str(png)]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_sigma_along_span_labels_and_data():
    x = np.linspace(0.0, 1000.0, 21)
    s = np.stack([np.sin(np.pi * x / 1000), 2 * np.sin(np.pi * x / 1000), 1e-3 * np.sin(2 * np.pi * x / 1000) ** 2], 1)
    fig = plotting.plot_sigma_along_span(x, {"frequency domain": s, "time domain": 1.05 * s}, ("y", "z", "θ"),
                                         ("m", "m", "rad"), reference={"measured": (x[::5], s[::5])}, title="σ")
    texts = _texts(fig)
    for t in ("σ_y [m]", "σ_z [m]", "σ_θ [rad]", "frequency domain", "time domain", "measured",
              "position along the span x [m]"):
        assert t in texts, t
    assert len(fig.axes) == 3
    np.testing.assert_array_equal(fig.axes[1].lines[0].get_ydata(), s[:, 1])
    assert _renders(fig)
    one = plotting.plot_sigma_along_span(x, s[:, :1], ["z"])
    assert [a.get_ylabel() for a in one.axes] == ["σ_z"]
    with pytest.raises(ValueError, match="dof_labels"):
        plotting.plot_sigma_along_span(x, s, ("y", "z"))
    with pytest.raises(ValueError, match="rows"):
        plotting.plot_sigma_along_span(x[:-1], s, ("y", "z", "θ"))


def test_ucr_distribution_quantiles_and_censoring():
    rng = np.random.default_rng(0)
    u = rng.normal(80.0, 4.0, 400)
    u[:40] = np.inf  # 10 % without instability in the searched range
    fig = plotting.plot_ucr_distribution(u, reference=80.0, quantiles=(0.05, 0.5))
    texts = "\n".join(_texts(fig))
    for q in (0.05, 0.5):  # the annotated values are NumPy's empirical quantiles over all samples
        assert f"{100 * q:g} % quantile = {np.quantile(u, q):.2f} m/s" in texts
    assert "40 of 400 samples without instability" in texts and "reference U_cr = 80.00 m/s" in texts
    assert "P(U_cr ≤ U) [-]" in texts and "U_cr [m/s]" in texts
    cdf = fig.axes[1].lines[0].get_ydata()
    assert cdf.max() == pytest.approx(0.9)  # censored: the CDF tops out at the finite fraction
    assert _renders(fig)
    with pytest.raises(ValueError, match="empty"):
        plotting.plot_ucr_distribution([])


def test_response_psd_sigma_in_legend():
    # A flat PSD S0 on [0, F] has σ = √(S0 F) exactly; the prediction (SciPy trapezoid) likewise.
    f = np.linspace(0.0, 2.0, 201)
    S = np.full((201, 2), 0.5)
    fp = np.linspace(0.0, 2.0, 41)
    Sp = np.stack([np.exp(-fp), 0.5 + 0 * fp], axis=1)
    fig = plotting.plot_response_psd(f, S, fp, Sp, ("z", "θ"), ("m", "rad"))
    texts = "\n".join(_texts(fig))
    assert f"σ = {math.sqrt(0.5 * 2.0):.3g} m" in texts
    sp = math.sqrt(scipy.integrate.trapezoid(np.exp(-fp), fp))
    assert f"frequency domain: σ = {sp:.3g} m" in texts
    assert "S_z [m²/Hz]" in texts and "S_θ [rad²/Hz]" in texts and "frequency f [Hz]" in texts
    assert _renders(fig)
    with pytest.raises(ValueError, match="DOFs"):
        plotting.plot_response_psd(f, S, fp, Sp[:, :1], ("z", "θ"))


def test_hysteresis_loops_points_and_fit():
    psi = [np.deg2rad(2 * np.sin(np.linspace(0, 2 * np.pi, 50))) for _ in range(2)]
    meas = [np.stack([0.1 * p, 1.5 * p], 1) + 0.01 for p in psi]
    fit = [np.stack([0.1 * p, 1.5 * p], 1) for p in psi]
    fig = plotting.plot_hysteresis_loops(psi, meas, fit, ("C_L", "C_M"), loop_labels=["V* = 5", "V* = 10"])
    texts = _texts(fig)
    for t in ("C_L [-]", "C_M [-]", "angle of attack ψ [deg]", "measured", "fit", "V* = 5", "V* = 10"):
        assert t in texts, t
    pts = fig.axes[1].lines[0]
    np.testing.assert_allclose(pts.get_xdata(), np.rad2deg(psi[0]))
    np.testing.assert_allclose(pts.get_ydata(), meas[0][:, 1])
    assert _renders(fig)
    with pytest.raises(ValueError, match="coefficients"):
        plotting.plot_hysteresis_loops(psi, meas, fit, ("C_M",))


def test_loop_fit_drops_padding_and_labels_vstar():
    # A padded batch of two loops (second has 30 valid samples of 50), duck-typed like LoopSet.
    import types

    psi = np.deg2rad(np.stack([2 * np.sin(np.linspace(0, 2 * np.pi, 50))] * 2))
    C = np.stack([1.5 * psi[0], 1.4 * psi[1]])[..., None]  # (2, 50, 1)
    data = types.SimpleNamespace(psi=psi, C=C, n=np.array([50, 30]), vstar=np.array([5.0, 12.5]), components=("CM",))
    fig = plotting.plot_loop_fit(data, 0.99 * C)
    texts = _texts(fig)
    assert "V* = 5" in texts and "V* = 12.5" in texts and "C_M [-]" in texts
    assert len(fig.axes[0].lines[2].get_xdata()) == 30  # second loop's measured points, padding dropped
    with pytest.raises(ValueError, match="predicted"):
        plotting.plot_loop_fit(data, C[:1])
