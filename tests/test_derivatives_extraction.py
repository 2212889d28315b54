"""Flutter-derivative and admittance extraction from forced-motion and gust records (issue 8, item 1)."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

from identification.derivatives import (
    ForcedMotionRecord,
    GustRecord,
    extract_admittances,
    extract_flutter_derivatives,
    harmonic_fit,
)
from jaxaero.aero.admittance import sears
from jaxaero.aero.derivatives import FlatPlateDerivatives
from jaxaero.aero.rational import RationalFunctionApproximation, fd_to_matrices
from jaxaero.conventions import from_canonical
from jaxaero.forces.base import AbstractForceModel
from jaxaero.motion import HarmonicMotion
from jaxaero.simulate import simulate_forced
from jaxaero.wind.deterministic import SteadyWind

U, B, RHO = 10.0, 1.0, 1.25


def _norm(U=U):
    return 0.5 * RHO * U**2 * B * jnp.array([1.0, 1.0, B])


class MemorylessFD(AbstractForceModel):
    """Test model realising FDs ``fd`` exactly at one reduced frequency K0:
    F̂ = K0² S q̂ + K0 D (B/U) q̂̇, so for harmonic motion at K0, F̂ = K0²(S + iD) q̂ (definition)."""

    S: jnp.ndarray
    D: jnp.ndarray
    K0: jnp.ndarray  # an array leaf (not static), so runs at different K0 share one compilation

    def forces(self, state, t, kin, wind):
        scale = jnp.array([B, B, 1.0])
        qh, qdh = kin.q / scale, kin.qdot / scale
        Fh = self.K0**2 * self.S @ qh + self.K0 * self.D @ qdh * (B / wind.U)
        return Fh * _norm(wind.U)


class RFAForces(AbstractForceModel):
    """Test model: the Roger RFA in state space (jaxaero.aero.rational docstring):
    ẋ_n = q̂̇ − (U/B) d_n x_n,  F̂ = A1 q̂ + (B/U) A2 q̂̇ + (B/U)² A3 q̂̈ + Σ A_{n+3} x_n."""

    rfa: RationalFunctionApproximation

    def init(self, kin0, wind0):
        return jnp.zeros((self.rfa.n_lags, 3))

    def state_derivative(self, x, t, kin, wind):
        qd = kin.qdot / jnp.array([B, B, 1.0])
        return qd[None, :] - (wind.U / B) * self.rfa.d[:, None] * x

    def forces(self, x, t, kin, wind):
        scale = jnp.array([B, B, 1.0])
        A = self.rfa.A
        Fh = A[0] @ (kin.q / scale) + (B / wind.U) * A[1] @ (kin.qdot / scale)
        Fh = Fh + (B / wind.U) ** 2 * A[2] @ (kin.qddot / scale) + jnp.einsum("nij,nj->i", A[3:], x)
        return Fh * _norm(wind.U)


def _run(model, motion, T, dt):
    n = round(T / dt)
    res = simulate_forced(model, motion, SteadyWind(U), dt=dt, n_steps=n)
    return ForcedMotionRecord.from_forced_result(res, U, motion.frequency_hz)


def test_harmonic_fit_exact_and_phase_origin():
    # invariant: a signal built as Re(X e^{iωt}) + mean is recovered exactly, whatever the window start
    t = np.arange(1000) * 0.01 + 3.3
    X = np.array([0.7 - 0.2j, -0.1 + 1.3j])
    f = np.array([1.0, 2.7])
    x = 0.5 + sum(np.real(X[k] * np.exp(2j * np.pi * f[k] * t)) for k in range(2))
    hf = harmonic_fit(t, x, f)
    np.testing.assert_allclose(np.asarray(hf.amplitude)[:, 0], X, atol=1e-12)
    np.testing.assert_allclose(float(hf.mean[0]), 0.5, atol=1e-12)


def test_roundtrip_memoryless_flat_plate_all_conventions():
    # Flat-plate FDs realised exactly at K0 by the memoryless test model; single-DOF records in y, z, θ.
    f = 1.2
    K0 = B * 2 * math.pi * f / U
    fd_true = np.asarray(FlatPlateDerivatives()(K0))
    # add non-zero drag / lateral terms so that all 18 entries are exercised
    fd_true = fd_true + np.arange(18).reshape(3, 6) * 0.01 * (fd_true == 0)
    S, D = fd_to_matrices(fd_true)
    model = MemorylessFD(S, D, jnp.asarray(K0))
    recs = [
        _run(model, HarmonicMotion(f, np.eye(3)[j] * (0.05, 0.05, 0.02)[j]), 20.0, 0.01) for j in range(3)
    ]
    for conv in ("scanlan-up", "simiu-scanlan", "zasso"):
        out = extract_flutter_derivatives(recs, B=B, rho=RHO, convention=conv)
        assert out.K.shape == (1,)
        np.testing.assert_allclose(float(out.K[0]), K0, rtol=1e-12)
        # expected values by the exact library conversion of the known canonical FDs
        expected = np.asarray(from_canonical(fd_true, K0, conv))
        np.testing.assert_allclose(np.asarray(out.values[0]), expected, rtol=1e-9, atol=1e-9)


def test_roundtrip_rfa_multifrequency():
    # An RFA with random coefficients (all 18 FDs non-zero) and lag states integrated by the simulator;
    # three multi-frequency, multi-DOF records.  Reference: rfa.flutter_derivatives(K) (Q(iK) = K²(S+iD)).
    rng = np.random.default_rng(0)
    rfa = RationalFunctionApproximation(rng.normal(size=(5, 3, 3)), np.array([0.3, 1.0]))
    model = RFAForces(rfa)
    freqs = np.array([0.5, 1.0, 1.7])
    recs = []
    for r in range(3):
        amp = rng.uniform(0.3, 1.0, size=(3, 3)) * np.array([0.05, 0.05, 0.02])
        ph = rng.uniform(0, 2 * np.pi, size=(3, 3))
        recs.append(_run(model, HarmonicMotion(freqs, amp, ph), 16.0, 0.0025))
    # lag transients decay as exp(-(U/B) d_min t) = exp(-3 t): e^-30 at t = 10 s
    out = extract_flutter_derivatives(recs, B=B, rho=RHO, t_start=10.0)
    K_expected = B * 2 * np.pi * freqs / U
    np.testing.assert_allclose(np.asarray(out.K), K_expected, rtol=1e-12)
    fd_true = np.asarray(rfa.flutter_derivatives(K_expected))
    err = np.max(np.abs(np.asarray(out.values) - fd_true)) / np.max(np.abs(fd_true))
    # RK4 truncation of the lag states at (U/B) d dt = 0.025 is ~1e-9 relative
    assert err < 1e-8, err
    np.testing.assert_array_equal(out.n_harmonics, [3, 3, 3])


def test_noise_within_stated_uncertainty():
    # Gaussian force noise σ; theory: std of Re/Im of a harmonic amplitude = σ sqrt(2/N), so the FD std
    # of a single-DOF record with amplitude a is σ sqrt(2/N) / (norm a K²).  Errors must lie within 4σ.
    f = 1.0
    K0 = B * 2 * math.pi * f / U
    fd_true = np.asarray(FlatPlateDerivatives()(K0))
    S, D = fd_to_matrices(fd_true)
    model = MemorylessFD(S, D, jnp.asarray(K0))
    amps = (0.05, 0.05, 0.02)
    rng = np.random.default_rng(1)
    sigma = 0.5  # N/m (N·m/m for M): a few % of the force amplitudes
    recs = []
    for j in range(3):
        rec = _run(model, HarmonicMotion(f, np.eye(3)[j] * amps[j]), 20.0, 0.01)
        noisy = np.asarray(rec.forces) + sigma * rng.normal(size=rec.forces.shape)
        recs.append(ForcedMotionRecord(rec.t, rec.q, noisy, U, f))
    out = extract_flutter_derivatives(recs, B=B, rho=RHO)
    val, sd = np.asarray(out.values[0]), np.asarray(out.std[0])
    N = recs[0].t.shape[0]
    norm = np.asarray(_norm())
    scale_q = np.array([B, B, 1.0])
    for i in range(3):
        for j in range(3):
            th = sigma * math.sqrt(2.0 / N) / (norm[i] * amps[j] / scale_q[j] * K0**2)
            S_sd, D_sd = fd_to_matrices(sd)
            np.testing.assert_allclose(float(S_sd[i, j]), th, rtol=0.06)
            np.testing.assert_allclose(float(D_sd[i, j]), th, rtol=0.06)
    assert np.all(np.abs(val - fd_true) < 4 * sd)


def test_admittance_from_gust_records():
    # Analytic gust records F = Re((B_w ∘ χ) W e^{iωt}) with χ = Sears(K/2) for L, M on w and unit
    # otherwise (a definition-level construction, independent of the extraction code).
    f = 0.8
    K0 = B * 2 * math.pi * f / U
    Bw = np.array([[2.0, 0.0, 0.3], [0.4, 0.0, 6.0], [0.1, 0.0, 1.5]])
    chi = np.ones((3, 3), complex)
    s = complex(sears(K0 / 2))
    chi[1, 2] = chi[2, 2] = s
    t = np.arange(4000) * 0.005
    recs = []
    for W in (np.array([1.0, 0.0, 0.0]), np.array([0.2, 0.0, 0.9j])):
        wind = np.real(W[None, :] * np.exp(2j * np.pi * f * t)[:, None])
        F = np.real(((Bw * chi) @ W)[None, :] * np.exp(2j * np.pi * f * t)[:, None])
        recs.append(GustRecord(t, wind, F, U, f))
    out = extract_admittances(recs, B=B, buffeting_matrix=Bw)
    np.testing.assert_allclose(float(out.K[0]), K0, rtol=1e-12)
    G = np.asarray(out.gust_transfer[0])
    np.testing.assert_allclose(G[:, [0, 2]], (Bw * chi)[:, [0, 2]], atol=1e-10)
    assert np.all(np.isnan(G[:, 1]))  # v never excited
    X = np.asarray(out.admittance[0])
    np.testing.assert_allclose(X[:, [0, 2]], chi[:, [0, 2]], atol=1e-10)


def _good_record():
    t = np.arange(500) * 0.01
    q = np.zeros((500, 3))
    q[:, 2] = 0.01 * np.sin(2 * np.pi * t)
    return t, q, np.ones((500, 3))


def test_bad_input():
    t, q, F = _good_record()
    t_bad = t.copy()
    t_bad[100] += 0.003
    with pytest.raises(ValueError, match="uniformly sampled"):
        extract_flutter_derivatives([ForcedMotionRecord(t_bad, q, F, U, 1.0)], B=B, rho=RHO)
    with pytest.raises(ValueError, match="too short"):
        extract_flutter_derivatives([ForcedMotionRecord(t, q, F, U, 0.2)], B=B, rho=RHO)
    F_nan = F.copy()
    F_nan[7, 1] = np.nan
    with pytest.raises(ValueError, match="forces: non-finite"):
        ForcedMotionRecord(t, q, F_nan, U, 1.0)
    with pytest.raises(ValueError, match="Nyquist"):
        harmonic_fit(t, F, 60.0)
    with pytest.raises(ValueError, match="not resolved"):
        harmonic_fit(t, F, [1.0, 1.1])
    with pytest.raises(ValueError, match="U must be"):
        ForcedMotionRecord(t, q, F, -1.0, 1.0)
    with pytest.raises(ValueError, match="convention"):
        extract_flutter_derivatives([ForcedMotionRecord(t, q, F, U, 1.0)], B=B, rho=RHO, convention="x")
    # two records with the same (z, θ) amplitude direction cannot separate the z and θ columns
    q2 = np.zeros((500, 3))
    q2[:, 1] = q2[:, 2] = 0.01 * np.sin(2 * np.pi * t)
    recs = [ForcedMotionRecord(t, q2, F, U, 1.0), ForcedMotionRecord(t, 2 * q2, F, U, 1.0)]
    with pytest.raises(ValueError, match="linearly dependent"):
        extract_flutter_derivatives(recs, B=B, rho=RHO)
