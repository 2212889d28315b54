"""Turbulence generated in blocks inside the scan (jaxaero.wind.streaming).

Reference numbers: the target spectra and coherence (C22 eqs. 1, 2a; von Kármán) evaluated directly;
the exact spectrum of the FIR process by ``scipy.signal.freqz`` of its taps (independent DTFT); the
trapezoid rule of the target on the design grid (Parseval); a direct ``np.convolve`` of the same white
noise (independent of the overlap-save FFT blocks); sample spectra and co-coherences by
``scipy.signal.welch``/``csd`` with tolerances from the Welch estimator's sampling error; XLA's own
buffer accounting (``memory_analysis``) for memory independent of the record length.
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate
import scipy.signal

from jaxaero.aero.static import LinearStaticCoefficients
from jaxaero.ensemble import member_statistics, run_ensemble, streaming_statistics
from jaxaero.forces.quasi_steady import LinearQuasiSteady
from jaxaero.structure import section_model
from jaxaero.wind import DavenportCoherence, VonKarmanSpectrum, coherence_matrix
from jaxaero.wind.streaming import StreamingTurbulence, symmetric_psd_sqrt

SPEC = VonKarmanSpectrum((0.12, 0.10, 0.06), (140.0, 50.0, 56.0))
COH = DavenportCoherence(8.0)
X3 = np.array([0.0, 40.0, 80.0])
_taps = eqx.filter_jit(lambda g, U: g.taps(U))
_sample = eqx.filter_jit(lambda g, k, U, n, block: g.sample_array(k, U, n, block))


def _gen(**kw):
    kw.setdefault("dt", 0.1)
    kw.setdefault("f_max", 2.0)
    return StreamingTurbulence(SPEC, COH, X3, **kw)


def test_symmetric_sqrt_is_the_nearest_psd_root():
    # theory: R symmetric, R² = projection of G on the PSD cone (Higham 1988; eigenvalues clipped)
    G = np.array([[1.0, 0.9, 0.0], [0.9, 1.0, 0.9], [0.0, 0.9, 1.0]])
    lam, V = np.linalg.eigh(G)
    R = np.asarray(symmetric_psd_sqrt(jnp.asarray(G)))
    np.testing.assert_allclose(R, R.T, atol=1e-14)
    np.testing.assert_allclose(R @ R, (V * np.maximum(lam, 0)) @ V.T, atol=1e-12)


def test_realised_csd_equals_target_at_design_frequencies_and_variance_is_trapezoid():
    # exact properties of the FIR design: 2 dt H(f_k) H(f_k)ᵀ = S(f_k) coh(f_k) at the design grid (H by
    # scipy.signal.freqz of the taps), and Σ h² = trapezoid rule of the target (Parseval)
    g = _gen()
    U = 30.0
    h = np.asarray(_taps(g, U))  # (3, n, n, P)
    fk = g.design_frequencies()
    sel = np.arange(1, len(fk), 37)  # a spread of design frequencies below f_max
    sel = sel[fk[sel] <= g.f_max]
    f = fk[sel]
    target = np.asarray(SPEC.one_sided_psd_hz(f, U))[:, :, None, None] * np.asarray(
        coherence_matrix(COH, f, U, g.positions))  # (K, 3, n, n)
    for c in range(3):
        H = np.empty((len(f), 3, 3), complex)
        for j in range(3):
            for m in range(3):
                H[:, j, m] = scipy.signal.freqz(h[c, j, m], worN=f, fs=1 / g.dt)[1]
        G = 2 * g.dt * H @ np.conj(np.swapaxes(H, -1, -2))
        np.testing.assert_allclose(G.real, target[:, c], rtol=1e-9, atol=1e-12 * target[:, c].max())
        assert np.abs(G.imag).max() < 1e-9 * target[:, c].max()
    S = np.asarray(SPEC.one_sided_psd_hz(fk, U))  # (K, 3)
    w = np.where(fk <= g.f_max, 1.0, 0.0)
    w[0] *= 0.5
    w[-1] *= 0.5
    trap = (S * w[:, None]).sum(axis=0) * g.df
    np.testing.assert_allclose(np.asarray(g.variance(U)), np.repeat(trap[:, None], 3, axis=1), rtol=1e-10)
    for c in range(3):  # and the trapezoid sum is within S(0)·Δf of the integral (decreasing spectrum)
        q = scipy.integrate.quad(lambda f, c=c: float(SPEC.one_sided_psd_hz(f, U)[c]), 0, g.f_max, limit=200)[0]
        assert abs(trap[c] - q) <= float(SPEC.one_sided_psd_hz(0.0, U)[c]) * g.df


def test_realised_spectrum_close_to_target_between_design_frequencies():
    # between design frequencies the FIR interpolates; with a 205 s filter the exact realised spectrum
    # (freqz) is within 2 % of the target over 0.01 … 1.9 Hz at U = 30 m/s (bound measured once: 1.2 %)
    g = _gen()
    U = 30.0
    f = np.geomspace(0.01, 1.9, 200)
    G = np.asarray(g.realised_cross_spectrum(f, U)).real  # (3, K, n, n)
    t = np.asarray(SPEC.one_sided_psd_hz(f, U))
    assert np.abs(G[:, :, 0, 0].T / t - 1).max() < 0.02


def test_overlap_save_blocks_equal_direct_convolution_of_the_same_noise():
    # independent: np.convolve of the white-noise sequence (history + blocks, same keys) with the taps
    g = StreamingTurbulence(SPEC, COH, [0.0, 30.0], dt=0.2, n_taps=64, f_max=2.0, components=("u", "w"))
    key = jax.random.key(4)
    U = 25.0
    x = np.asarray(_sample(g, key, U, 1 + 3 * 50, 50))  # (3, 151, 2)
    P, c, n = g.n_taps, 2, 2
    hist = np.asarray(jax.random.normal(jax.random.fold_in(key, 0x7FFFFFFF), (c, n, P)))
    blocks = [np.asarray(jax.random.normal(jax.random.fold_in(key, b), (c, n, 50))) for b in range(3)]
    xi = np.concatenate([hist] + blocks, axis=-1)
    h = np.asarray(_taps(g, U))
    for ci, comp in enumerate((0, 2)):
        for j in range(n):
            ref = sum(np.convolve(xi[ci, m], h[ci, j, m])[P - 1 : P - 1 + 151] for m in range(n))
            np.testing.assert_allclose(x[comp, :, j], ref, rtol=1e-10, atol=1e-12 * np.abs(ref).max())
    assert np.all(x[1] == 0)  # v not simulated


def test_sample_spectra_and_coherence_match_target_welch():
    # Welch PSD / co-coherence of one long realisation vs the target, band-averaged; tolerance as for the
    # spectral representation: 4 standard errors of a band average 1/sqrt(K·b/1.5) (K segments, b bins,
    # 1.5 for the Hann 50 % overlap) + 3 % (leakage and the ≤ 2 % design error tested above; over 8 keys
    # the 0.03–0.1 Hz band ratio measured 1.00–1.03 ± 0.03, the predicted SE 0.029);
    # coherence 4(1 − γ²)/sqrt(K·b/1.5) + 0.03
    g = _gen()
    U = 30.0
    x = np.asarray(_sample(g, jax.random.key(7), U, 2**17, 4096))
    nper = 1024  # bins of 0.01 Hz: with 0.04 Hz bins the per-segment mean removal biases the lowest bins low
    f, P = scipy.signal.welch(x, fs=1 / g.dt, nperseg=nper, axis=1)
    _, P01 = scipy.signal.csd(x[:, :, 0], x[:, :, 1], fs=1 / g.dt, nperseg=nper, axis=1)
    K = 2 * x.shape[1] // nper - 1
    target = np.asarray(SPEC.one_sided_psd_hz(f, U))
    coh_t = np.asarray(COH(f, U, np.array([0.0, 40.0, 0.0])))
    for lo, hi in [(0.03, 0.1), (0.1, 0.3), (0.3, 1.0), (1.0, 1.9)]:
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
    # components independent: |ρ| of u and w below 4/sqrt(effective samples) (K segments as a floor)
    assert abs(np.corrcoef(x[0, :, 0], x[2, :, 0])[0, 1]) < 4 / math.sqrt(K)


def test_same_key_same_field_and_vmap():
    g = StreamingTurbulence(SPEC, COH, [0.0], dt=0.1, n_taps=128, f_max=2.0)
    a = _sample(g, jax.random.key(1), 30.0, 300, 100)
    b = _sample(g, jax.random.key(1), 30.0, 300, 100)
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    keys = jax.random.split(jax.random.key(2), 2)
    Us = jnp.array([20.0, 35.0])
    batched = eqx.filter_jit(jax.vmap(lambda k, u: g.sample_array(k, u, 300, block=100)))(keys, Us)
    for i in range(2):
        np.testing.assert_allclose(np.asarray(batched[i]), np.asarray(_sample(g, keys[i], Us[i], 300, 100)),
                                   rtol=1e-12, atol=1e-12)


# ---------------------------------------------------------------------------------------------
# Inside the ensemble scan
# ---------------------------------------------------------------------------------------------

B = 33.15
STRUCT = section_model(28710.0, 2.992e6, [0.401, 0.444, 0.913], 0.01)
MODEL = LinearQuasiSteady(LinearStaticCoefficients([0.8, -0.2, 0.05], [0.5, 4.0, 1.0]), B, rho=1.225,
                          aero_centre=(0.0, 0.25, 0.25))


def _section_gen(dt_w):
    return StreamingTurbulence(SPEC, COH, [0.0], dt=dt_w, f_max=2.0, filter_seconds=80.0, components=("u", "w"))


@pytest.mark.slow  # long reproduction (≈14 s on 2 cores): `pytest -m slow` in CI (#17)
def test_streamed_statistics_equal_simulate_on_the_same_record():
    # independent: the streamed member's statistics equal simulate() driven by the same wind record
    # (materialised with the same block layout) + NumPy statistics.  Wind at dt/2 (exact RK4 stages) and
    # at 2·dt (linear in between, as TimeSeriesWind).
    from jaxaero.simulate import simulate
    from jaxaero.wind import TimeSeriesWind

    dt, n, nper = 0.05, 640, 128
    key, U = jax.random.key(3), 40.0
    for dt_w, per_block in ((dt / 2, 2 * nper // 2), (2 * dt, nper // 4)):
        g = _section_gen(dt_w)
        st = member_statistics(STRUCT, MODEL, g, key, U, n_steps=n, dt=dt, nperseg=nper)
        n_w = int(round(n * dt / dt_w)) + 1
        x = np.asarray(_sample(g, key, U, n_w, per_block))
        wind = TimeSeriesWind(U, dt_w, u=x[0][:, 0], w=x[2][:, 0])
        ref = simulate(STRUCT, MODEL, wind, dt=dt, n_steps=n)
        q = np.asarray(ref.q)[:, 0, :]
        np.testing.assert_allclose(np.asarray(st.q_std)[0], q.std(axis=0), rtol=1e-8)
        np.testing.assert_allclose(np.asarray(st.q_max)[0], q.max(axis=0), rtol=1e-8)


@pytest.mark.slow  # long reproduction (≈7 s on 2 cores): `pytest -m slow` in CI (#17)
def test_streamed_ensemble_memory_does_not_grow_with_record():
    # XLA's buffer accounting of the compiled, vmapped member: temporaries for a 10× longer record are
    # the same (O(batch × (states + one block))), while the materialised generator's grow with the record
    g = _section_gen(0.1)
    keys = jax.random.split(jax.random.key(0), 8)

    def temp_bytes(n_steps):
        f = jax.jit(jax.vmap(lambda k: member_statistics(STRUCT, MODEL, g, k, 40.0, n_steps=n_steps, dt=0.05,
                                                         nperseg=512)))
        return f.lower(keys).compile().memory_analysis().temp_size_in_bytes

    short, long = temp_bytes(4_000), temp_bytes(40_000)
    assert long <= 1.01 * short + 4096, (short, long)


@pytest.mark.slow  # long reproduction (≈8 s on 2 cores): `pytest -m slow` in CI (#17)
def test_streamed_ensemble_gradient_matches_finite_differences():
    # jax.grad of the ensemble-mean σ_θ² through the streamed scan w.r.t. the torsional frequency vs central
    # differences with the same keys (common random numbers)
    g = _section_gen(0.05)
    keys = jax.random.split(jax.random.key(5), 2)

    def mean_var(f_theta):
        st = section_model(28710.0, 2.992e6, jnp.stack([0.401, 0.444, f_theta]), 0.01)
        stats = jax.vmap(lambda k: member_statistics(st, MODEL, g, k, 40.0, n_steps=600, dt=0.05,
                                                     discard_steps=88, nperseg=256))(keys)
        return jnp.mean(stats.q_std[:, 0, 2] ** 2)

    gr = float(jax.jit(jax.grad(mean_var))(0.913))
    h = 1e-5
    f = jax.jit(mean_var)
    fd = (float(f(0.913 + h)) - float(f(0.913 - h))) / (2 * h)
    assert gr == pytest.approx(fd, rel=1e-4)


def test_streaming_bad_input():
    with pytest.raises(ValueError, match="n_taps must be an even int"):
        StreamingTurbulence(SPEC, COH, [0.0], dt=0.1, n_taps=101)
    with pytest.raises(ValueError, match="too coarse"):
        StreamingTurbulence(SPEC, COH, [0.0], dt=0.5, f_max=2.0)
    with pytest.raises(ValueError, match="components"):
        StreamingTurbulence(SPEC, COH, [0.0], dt=0.1, components=("x",))
    g = _section_gen(0.1)
    with pytest.raises(ValueError, match="n_steps is required"):
        run_ensemble(STRUCT, MODEL, g, [40.0], 2, dt=0.05)
    wind = g.stream(jax.random.key(0), 40.0)
    with pytest.raises(ValueError, match="must be dt/r or q·dt"):
        streaming_statistics(STRUCT, MODEL, wind, dt=0.03, n_steps=600, nperseg=128)
    with pytest.raises(ValueError, match="multiples of q"):
        streaming_statistics(STRUCT, MODEL, wind, dt=0.05, n_steps=600, discard_steps=3, nperseg=128)


@pytest.mark.slow  # long reproduction (≈10 s on 2 cores): `pytest -m slow` in CI (#17)
def test_cache_blocked_sub_batches_give_the_same_members():
    # invariant: running a chunk as sub-batches (tile) changes nothing per member
    g = _section_gen(0.1)
    kw = dict(seed=2, dt=0.05, n_steps=600, nperseg=128, chunk_size=5, devices=None)
    a = run_ensemble(STRUCT, MODEL, g, [40.0], 5, tile=2, **kw)
    b = run_ensemble(STRUCT, MODEL, g, [40.0], 5, **kw)
    np.testing.assert_allclose(np.asarray(a.stats.q_std), np.asarray(b.stats.q_std), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(a.stats.q_psd), np.asarray(b.stats.q_psd), rtol=1e-12, atol=1e-30)
    with pytest.raises(ValueError, match="tile must be an int"):
        run_ensemble(STRUCT, MODEL, g, [40.0], 5, tile=0, **kw)
