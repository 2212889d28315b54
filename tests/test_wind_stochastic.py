"""Spectra, coherence, spectral-representation wind fields and LF/HF band split.

Reference numbers: variances by ``scipy.integrate.quad`` (independent quadrature), sample spectra and
co-coherences by ``scipy.signal.welch``/``csd`` against the analytic targets (C22 eqs. 1, 2a; von Kármán)
with tolerances derived from the Welch estimator's sampling error, and exact invariants of the
double-indexed spectral representation.
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate
import scipy.signal
import scipy.special

from jaxaero.wind import (
    C22_TABLE1,
    AbstractCoherence,
    DavenportCoherence,
    ExponentialCoherence,
    KaimalSpectrum,
    N400Spectrum,
    SpectralRepresentation,
    TimeSeriesWind,
    VonKarmanSpectrum,
    band_split,
    coherence_matrix,
    cutoff_from_reduced_velocity,
    exponential_coherence,
    factorise_psd_matrix,
    n400_psd_hz,
    split_wind,
    von_karman_psd_hz,
)

SPECTRA = {
    "von-karman": VonKarmanSpectrum((0.12, 0.10, 0.06), (140.0, 50.0, 56.0)),
    "n400-c22": N400Spectrum.costa2022(),
    "kaimal": KaimalSpectrum((0.14, 0.11, 0.07), 50.0),
}


# ---------------------------------------------------------------------------------------------
# Spectra and coherence
# ---------------------------------------------------------------------------------------------


# ∫_0^∞ S df / σ²: exactly 1 for N400 and Kaimal (normalised in closed form); for von Kármán with the
# published constants 4/70.8 (u) and 4, 755.2/283.2 (v, w) the Beta-function closed forms give 0.99986
_VK_U = 4 * scipy.special.beta(0.5, 1 / 3) / (2 * math.sqrt(70.8))
_VK_VW = 4 * (scipy.special.beta(0.5, 4 / 3) / (2 * math.sqrt(283.2))
              + 755.2 * scipy.special.beta(1.5, 1 / 3) / (2 * 283.2**1.5))
NORMALISATION = {"von-karman": (_VK_U, _VK_VW, _VK_VW), "n400-c22": (1.0, 1.0, 1.0), "kaimal": (1.0, 1.0, 1.0)}


@pytest.mark.parametrize("name", sorted(SPECTRA))
def test_one_sided_spectra_integrate_to_variance(name):
    # theory (closed forms above) vs quadrature: ∫_0^∞ S df = σ² · normalisation, σ = I U
    sp, U = SPECTRA[name], 33.4
    var = np.asarray(sp.variance(U)) * np.asarray(NORMALISATION[name])
    assert np.all(np.abs(np.asarray(NORMALISATION[name]) - 1) < 2e-4)
    for c in range(3):
        g = lambda f, c=c: float(sp.one_sided_psd_hz(f, U)[c])  # noqa: E731
        val = scipy.integrate.quad(g, 0, 1, limit=200)[0] + scipy.integrate.quad(g, 1, np.inf, limit=200)[0]
        assert val == pytest.approx(var[c], rel=2e-6), (name, c)


def test_two_sided_omega_convention_integrates_to_variance():
    # convention invariant: ∫_{−∞}^{∞} S_ω(ω) dω = σ² for the two-sided rad/s density
    sp, U = SPECTRA["von-karman"], 25.0
    g = lambda w: float(sp.two_sided_psd_omega(w, U)[2])  # noqa: E731
    val = 2 * (scipy.integrate.quad(g, 0, 10, limit=200)[0] + scipy.integrate.quad(g, 10, np.inf, limit=200)[0])
    assert val == pytest.approx(float(sp.variance(U)[2]) * _VK_VW, rel=2e-6)


def test_n400_matches_c22_eq1_and_function_api():
    # C22 eq. 1 written out by hand with Table 1 parameters, at f = 0.1 Hz, U = 33.4 m/s
    sp = N400Spectrum.costa2022()
    U, f = C22_TABLE1["U"], 0.1
    for c in range(3):
        A, L, I = C22_TABLE1["A"][c], C22_TABLE1["length_scale"][c], C22_TABLE1["intensity"][c]
        fh = f * L / U
        expected = (I * U) ** 2 / f * A * fh / (1 + 1.5 * A * fh) ** (5 / 3)
        assert float(sp.one_sided_psd_hz(f, U)[c]) == pytest.approx(expected, rel=1e-12)
        assert float(n400_psd_hz(f, U, I * U, L, A)) == pytest.approx(expected, rel=1e-12)
    vk = SPECTRA["von-karman"]
    for c, comp in enumerate("uvw"):
        a = float(von_karman_psd_hz(0.2, 30.0, float(vk.sigma(30.0)[c]), float(vk.length_scale[c]), comp))
        assert a == pytest.approx(float(vk.one_sided_psd_hz(0.2, 30.0)[c]), rel=1e-12)


def test_coherence_models():
    # C22 eq. 2a evaluated by hand; Davenport = isotropic special case; unit coherence at zero distance
    coh = ExponentialCoherence.costa2022()
    f, U, d = 0.05, 33.4, np.array([10.0, 40.0, 5.0])
    K = np.asarray(C22_TABLE1["decay"])
    expected = np.exp(-np.sqrt(((K * f * d / U) ** 2).sum(axis=1)))
    np.testing.assert_allclose(np.asarray(coh(f, U, d)), expected, rtol=1e-12)
    np.testing.assert_allclose(float(exponential_coherence(f, d, U, K[0])), expected[0], rtol=1e-12)
    dav = DavenportCoherence(8.0)
    iso = ExponentialCoherence(np.full((3, 3), 8.0))
    np.testing.assert_allclose(np.asarray(dav(f, U, d)), np.asarray(iso(f, U, d)), rtol=1e-12)
    C = np.asarray(coherence_matrix(dav, jnp.array([0.01, 0.3]), U, np.array([[0, 0, 0], [0, 50.0, 0], [0, 80, 0]])))
    assert C.shape == (2, 3, 3, 3)
    np.testing.assert_allclose(np.diagonal(C, axis1=-2, axis2=-1), 1.0)
    np.testing.assert_allclose(C, np.swapaxes(C, -1, -2))
    assert C[1, 0, 0, 1] == pytest.approx(math.exp(-8 * 0.3 * 50 / U))


# ---------------------------------------------------------------------------------------------
# Spectral representation
# ---------------------------------------------------------------------------------------------

_sample = eqx.filter_jit(lambda g, k, U: g.sample_array(k, U))


def _generator(n_nodes=3, n_fft=2048, dt=0.1, periods=1, f_max=2.0, coherence=None):
    sp = SPECTRA["von-karman"]
    coh = DavenportCoherence(8.0) if coherence is None else coherence
    x = np.linspace(0.0, 40.0 * (n_nodes - 1), n_nodes)
    return SpectralRepresentation(sp, coh, x, dt=dt, n_samples=periods * n_nodes * n_fft, n_fft=n_fft, f_max=f_max)


def test_full_period_variance_is_exact_and_close_to_target():
    # invariant (double indexing: all frequencies distinct): over one period every realisation has the
    # discretised target variance exactly; that sum is a Riemann sum with one frequency in every cell of
    # width Δf = 1/(n_fft dt), so for a decreasing spectrum it lies within S(0)·Δf of ∫_0^{f_max} S df (quad)
    g = _generator()
    U = 30.0
    x = np.asarray(_sample(g, jax.random.key(0), U))
    np.testing.assert_allclose(x.var(axis=1), np.asarray(g.discrete_variance(U)), rtol=1e-10)
    assert np.abs(x.mean(axis=1)).max() < 1e-10
    for c in range(3):
        target = scipy.integrate.quad(lambda f: float(g.spectrum.one_sided_psd_hz(f, U)[c]), 0, g.f_max, limit=200)[0]
        bound = float(g.spectrum.one_sided_psd_hz(0.0, U)[c]) * g.df
        assert np.all(np.abs(x.var(axis=1)[c] - target) <= bound), (c, x.var(axis=1)[c], target, bound)


def test_sample_spectra_and_coherence_match_target_welch():
    # Welch (scipy) PSD / co-coherence of one ergodic realisation vs the target, band-averaged.
    # Tolerance: 4 standard errors of a Welch band average, 1/sqrt(K·b/1.5) (K segments, b bins, factor
    # 1.5 for the Hann 50 % overlap correlation), plus 3 % for window leakage; coherence: 4·(1 − γ²)/sqrt(K·b/1.5)
    # plus 0.03.
    g = _generator(n_nodes=3, n_fft=4096, dt=0.1)
    U = 30.0
    x = np.asarray(_sample(g, jax.random.key(7), U))  # (3, 12288, 3)
    nper = 256
    f, P = scipy.signal.welch(x, fs=1 / g.dt, nperseg=nper, axis=1)  # (3, nf, nodes)
    _, P01 = scipy.signal.csd(x[:, :, 0], x[:, :, 1], fs=1 / g.dt, nperseg=nper, axis=1)
    K = 2 * x.shape[1] // nper - 1
    target = np.asarray(g.spectrum.one_sided_psd_hz(f, U))  # (nf, 3)
    coh_t = np.asarray(g.coherence(f, U, np.array([0.0, 40.0, 0.0])))  # (nf, 3)
    for lo, hi in [(0.02, 0.1), (0.1, 0.3), (0.3, 1.0), (1.0, 1.9)]:
        band = (f >= lo) & (f < hi)
        b = band.sum()
        tol = 4 / math.sqrt(K * b / 1.5) + 0.03
        for c in range(3):
            ratio = P[c][band].mean(axis=0) / target[band, c].mean()
            assert np.all(np.abs(ratio - 1) < tol), (lo, hi, c, ratio, tol)
            gam = np.real(P01[c][band]) / np.sqrt(P[c][band, 0] * P[c][band, 1])
            ct = coh_t[band, c].mean()
            ctol = 4 * (1 - ct**2) / math.sqrt(K * b / 1.5) + 0.03
            assert abs(gam.mean() - ct) < ctol, (lo, hi, c, gam.mean(), ct, ctol)


def test_same_key_identical_different_keys_independent():
    # determinism; independence: for two independent random-phase records over a full period the
    # correlation coefficient ρ = Σ a_l² cos(Δφ_l)/Σ a_l² has mean 0 and std sqrt(Σ a_l⁴/2)/Σ a_l² (theory)
    g = _generator(n_nodes=1, n_fft=4096)
    U = 30.0
    a = np.asarray(_sample(g, jax.random.key(1), U))
    b = np.asarray(_sample(g, jax.random.key(1), U))
    c = np.asarray(_sample(g, jax.random.key(2), U))
    np.testing.assert_array_equal(a, b)
    amp2 = np.asarray(g.spectrum.one_sided_psd_hz(np.asarray(g.frequencies_hz())[0], U))  # (N, 3)
    for comp in range(3):
        rho = np.corrcoef(a[comp, :, 0], c[comp, :, 0])[0, 1]
        sd = math.sqrt((amp2[:, comp] ** 2).sum() / 2) / amp2[:, comp].sum()
        assert abs(rho) < 4 * sd, (comp, rho, sd)
    # the three components of one realisation are independent as well (different key streams)
    rho_uw = np.corrcoef(a[0, :, 0], a[2, :, 0])[0, 1]
    assert abs(rho_uw) < 0.2


def test_vmap_over_keys_and_speeds_and_timeseries_output():
    # invariant: vmapped realisations equal one-by-one realisations; output plugs into TimeSeriesWind
    g = _generator(n_nodes=2, n_fft=512)
    keys = jax.random.split(jax.random.key(3), 2)
    Us = jnp.array([20.0, 35.0])
    batched = eqx.filter_jit(jax.vmap(lambda k, U: g.sample_array(k, U)))(keys, Us)
    for i in range(2):
        np.testing.assert_allclose(np.asarray(batched[i]), np.asarray(_sample(g, keys[i], Us[i])),
                                   rtol=1e-12, atol=1e-12)
    wind = g.sample(keys[0], 20.0)
    assert isinstance(wind, TimeSeriesWind) and wind.u.shape == (g.n_samples, 2)
    s = wind.evaluate(3 * g.dt)
    assert float(s.w[1]) == pytest.approx(float(batched[0, 2, 3, 1]), rel=1e-12)


class _StretchedExponential(AbstractCoherence):
    """exp(−(C f d/U)³): NOT a positive-definite kernel (exponent > 2), a stand-in for fitted coherence."""

    def __call__(self, f, U, separation):
        d = jnp.sqrt(jnp.sum(jnp.asarray(separation) ** 2, axis=-1) + 1e-300)
        f, d = jnp.broadcast_arrays(jnp.abs(f), d)  # explicit broadcasting (strict rank promotion in tests)
        c = jnp.exp(-((10.0 * f * d / U) ** 3))
        return jnp.broadcast_to(c[..., None], c.shape + (3,))


def test_non_positive_definite_cross_spectrum_is_factorised_robustly():
    # theory (Higham 1988): clipping negative eigenvalues gives the nearest PSD matrix in Frobenius norm;
    # a Cholesky factorisation of the same matrix fails (NaN), which is what breaks other generators
    G = np.array([[1.0, 0.9, 0.0], [0.9, 1.0, 0.9], [0.0, 0.9, 1.0]])
    lam, V = np.linalg.eigh(G)
    assert lam[0] < 0
    proj = (V * np.maximum(lam, 0)) @ V.T
    H, lam_min = factorise_psd_matrix(jnp.asarray(G))
    np.testing.assert_allclose(np.asarray(H @ H.T), proj, atol=1e-12)
    assert float(lam_min) == pytest.approx(lam[0])
    assert np.isnan(np.asarray(jnp.linalg.cholesky(jnp.asarray(G)))).any()
    # PD input: exact
    Gp = np.array([[2.0, 0.5], [0.5, 1.0]])
    Hp, _ = factorise_psd_matrix(jnp.asarray(Gp))
    np.testing.assert_allclose(np.asarray(Hp @ Hp.T), Gp, atol=1e-12)
    # a generator with a non-PD coherence model: finite field, full-period variance still exact
    g = _generator(n_nodes=6, n_fft=512, coherence=_StretchedExponential())
    U = 20.0
    assert float(g.min_coherence_eigenvalue(U).min()) < -1e-6
    x = np.asarray(_sample(g, jax.random.key(0), U))
    assert np.isfinite(x).all()
    np.testing.assert_allclose(x.var(axis=1), np.asarray(g.discrete_variance(U)), rtol=1e-9)


def test_band_split_complementary_and_sharp():
    # invariants: low + high = x exactly; the low band holds no energy above f_cut (FFT), the high none below
    g = _generator(n_nodes=1, n_fft=2048)
    wind = g.sample(jax.random.key(5), 30.0)
    f_cut = cutoff_from_reduced_velocity(30.0, 30.0, 10.0)  # V* = 10, B = 30 m -> 0.1 Hz
    assert f_cut == pytest.approx(0.1)
    lf, hf = split_wind(wind, f_cut)
    np.testing.assert_allclose(np.asarray(lf.w + hf.w), np.asarray(wind.w), atol=1e-12)
    freqs = np.fft.rfftfreq(wind.w.shape[0], g.dt)
    L = np.abs(np.fft.rfft(np.asarray(lf.w[:, 0])))
    Hh = np.abs(np.fft.rfft(np.asarray(hf.w[:, 0])))
    scale = np.abs(np.fft.rfft(np.asarray(wind.w[:, 0]))).max()
    assert L[freqs > f_cut].max() < 1e-10 * scale
    assert Hh[freqs < f_cut].max() < 1e-10 * scale
    low, high = band_split(np.asarray(wind.u[:, 0]), g.dt, f_cut, width=0.04)
    np.testing.assert_allclose(np.asarray(low + high), np.asarray(wind.u[:, 0]), atol=1e-12)


# ---------------------------------------------------------------------------------------------
# Bad input
# ---------------------------------------------------------------------------------------------


def test_bad_input_errors():
    sp = SPECTRA["von-karman"]
    coh = DavenportCoherence(8.0)
    with pytest.raises(ValueError, match="length_scale must be > 0"):
        VonKarmanSpectrum((0.1, 0.1, 0.1), (140.0, -1.0, 50.0))
    with pytest.raises(ValueError, match="intensity must be >= 0"):
        N400Spectrum((-0.01, 0.1, 0.1), (100.0, 30.0, 10.0))
    # a zero intensity switches an unused component off (issue #14): σ = 0 and S = 0 for it, exactly
    off = N400Spectrum((0.0, 0.1, 0.1), (100.0, 30.0, 10.0))
    assert float(off.variance(jnp.asarray(30.0))[0]) == 0.0
    S_u = off.one_sided_psd_hz(jnp.asarray([0.01, 0.1, 1.0]), jnp.asarray(30.0))[..., 0]
    assert float(jnp.max(jnp.abs(S_u))) == 0.0
    with pytest.raises(ValueError, match="A must be > 0"):
        N400Spectrum((0.1, 0.1, 0.1), (100.0, 30.0, 10.0), A=(6.8, 0.0, 9.4))
    with pytest.raises(ValueError, match="height must be > 0"):
        KaimalSpectrum((0.1, 0.1, 0.1), -3.0)
    with pytest.raises(ValueError, match="U must be > 0"):
        sp.one_sided_psd_hz(0.1, 0.0)
    with pytest.raises(ValueError, match="decay must be >= 0"):
        DavenportCoherence(-1.0)
    with pytest.raises(ValueError, match="too coarse"):
        SpectralRepresentation(sp, coh, [0.0, 10.0], dt=0.5, n_samples=1000, f_max=2.0)
    with pytest.raises(ValueError, match="sorted"):
        SpectralRepresentation(sp, coh, [0.0, 20.0, 10.0], dt=0.1, n_samples=1000)
    with pytest.raises(ValueError, match="duplicated"):
        SpectralRepresentation(sp, coh, [0.0, 10.0, 10.0], dt=0.1, n_samples=1000)
    with pytest.raises(ValueError, match="coincide"):
        SpectralRepresentation(sp, coh, [[0, 0, 0], [0, 5.0, 0], [0, 0, 0]], dt=0.1, n_samples=1000)
    with pytest.raises(ValueError, match="n_samples must be an int >= 2"):
        SpectralRepresentation(sp, coh, [0.0], dt=0.1, n_samples=0)
    with pytest.raises(ValueError, match="outside the record's band"):
        band_split(np.zeros(100), 0.1, 6.0)
    with pytest.raises(ValueError, match="outside the record's band"):
        band_split(np.zeros(100), 0.1, 0.05)
