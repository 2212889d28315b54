"""Band superposition / hybrid nonlinear model (issue 8 item 4, D13 §3 Fig. 8, K17 §2.5)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxaero.flutter as fl
from jaxaero.aero.rational import flat_plate_jones
from jaxaero.aero.static import PolynomialStaticCoefficients
from jaxaero.forces.band_superposition import RheologicalSelfExcited, RheologicalTransfer
from jaxaero.forces.base import Kinematics, WindSample
from jaxaero.forces.corrected import CorrectedQuasiSteady
from jaxaero.forces.hybrid import BandSuperposition, HybridNonlinear
from jaxaero.forces.unsteady import LinearUnsteady
from jaxaero.motion import HarmonicMotion
from jaxaero.simulate import simulate, simulate_forced
from jaxaero.structure import section_model
from jaxaero.wind.deterministic import SteadyWind, TimeSeriesWind

# D13 §4.1 test conditions: U = 11.9 m/s, B = 1.33 m, LF gust 0.25 Hz (5° angle), HF rotation 2.4 Hz
U, B, RHO = 11.9, 1.33, 1.25
F_LF, F_HF, DALPHA, TH0 = 0.25, 2.4, math.radians(5.0), math.radians(1.2)
DT = 0.01
# a multi-box-like (qualitative) static curve: C_D quadratic, C_L, C_M with slopes
STATIC = PolynomialStaticCoefficients([[0.1, 0.0, 2.0], [-0.2, 4.0, 0.0], [0.02, 1.0, -1.5]])


def _transfer(slope=0.8, d1_raw_shift=0.0):
    """A bank whose GAINS are linear in α (2-point grid: exact linear interpolation) and whose poles
    are α-independent, so T(iK; α) = T(iK; 0) + α T'(iK) exactly and the time-varying output is the
    quasi-static modulation of LTI state responses (see test_sidebands_at_f_hf_plus_minus_f_lf)."""
    alpha = jnp.array([-0.2, 0.2])
    k0 = jnp.zeros((2, 3, 3)).at[:, 2, 2].set(jnp.array([1.2 - 0.2 * slope, 1.2 + 0.2 * slope]))
    k0 = k0.at[:, 1, 2].set(jnp.array([4.0 - 0.4, 4.0 + 0.4]))
    c0 = jnp.zeros((2, 3, 3)).at[:, 2, 2].set(jnp.array([-0.3, -0.1])).at[:, 1, 2].set(0.8)
    k1 = jnp.zeros((2, 3, 3, 1)).at[:, 2, 2, 0].set(jnp.array([0.3 - 0.1 * slope, 0.3 + 0.1 * slope]))
    d1 = jnp.full((2, 3, 3, 1), 0.6)
    m2 = jnp.zeros((2, 3, 3, 1)).at[:, 2, 2, 0].set(jnp.array([0.05, 0.15]))
    k2, r2 = jnp.full((2, 3, 3, 1), 1.5), jnp.full((2, 3, 3, 1), 1.2)
    tr = RheologicalTransfer.from_physical(alpha, k0=k0, c0=c0, k1=k1, d1=d1, m2=m2, k2=k2, r2=r2, batch_shape=(3, 3))
    return tr if d1_raw_shift == 0.0 else RheologicalTransfer(
        tr.alpha, tr.k0, tr.c0, tr.m0, tr.k1, tr.d1_raw + d1_raw_shift, tr.m2, tr.k2_raw, tr.r2_raw)


def _lf_record(duration, w_fn):
    n = int(round(duration / DT))
    t = np.arange(n) * DT
    return TimeSeriesWind(U, DT, u=np.zeros(n), w=w_fn(t))


def _bs(transfer, wind, modulate=True, alpha0=0.0, vstar=12.0):
    lf = CorrectedQuasiSteady(STATIC, B, RHO, alpha0=alpha0, aero_centre=(0.0, 0.25, 0.25))
    hf = RheologicalSelfExcited(transfer, B, RHO, alpha_static=alpha0)
    return BandSuperposition.from_record(lf, hf, wind, vstar=vstar, modulate=modulate)


def _phasor(t, x, f):
    A = np.stack([np.cos(2 * np.pi * f * t), np.sin(2 * np.pi * f * t)], axis=1)
    c = np.linalg.lstsq(A, x, rcond=None)[0]
    return c[0] - 1j * c[1]  # x = Re(X e^{iωt})


def test_constant_lf_angle_equals_rheological_model_at_that_angle():
    # constant LF angle α* = atan(w/U) (a constant w stays in the LF band); independent computation:
    # the stand-alone rheological model at alpha_static = α* plus the QS static forces at α*; theory:
    # the steady-state HF moment phasor equals ½ρU²B² T_Mθ(iK; α*) θ0 (D13 eq. 16)
    a_star = math.radians(3.0)
    wind = _lf_record(6.02, lambda t: U * math.tan(a_star) * np.ones_like(t))
    tr = _transfer()
    bs = _bs(tr, wind)
    motion = HarmonicMotion.torsional(F_HF, TH0)
    res = simulate_forced(bs, motion, SteadyWind(U), dt=DT, n_steps=600)
    ref_model = RheologicalSelfExcited(tr, B, RHO, alpha_static=a_star)
    ref = simulate_forced(ref_model, motion, SteadyWind(U), dt=DT, n_steps=600)
    z = jnp.zeros(3)
    F_static = bs.lf_model.forces(None, 0.0, Kinematics(z, z, z), WindSample.frozen(U, 0.0, 0.0, U * math.tan(a_star)))
    diff = np.asarray(res.forces) - np.asarray(F_static) - np.asarray(ref.forces)
    assert np.max(np.abs(diff)) < 1e-9 * np.max(np.abs(np.asarray(ref.forces)))
    t = np.asarray(res.t)
    sel = t > 3.0
    M = np.asarray(res.forces)[sel, 2] - float(F_static[2])
    K = 2 * np.pi * F_HF * B / U
    expected = 0.5 * RHO * U**2 * B**2 * complex(tr.transfer(K, a_star)[2, 2]) * TH0
    got = _phasor(t[sel], M, F_HF) / (-1j)  # θ = θ0 sin ωt = Re(−i θ0 e^{iωt})
    assert abs(got - expected) < 1e-3 * abs(expected)


def test_sidebands_at_f_hf_plus_minus_f_lf():
    # LF gust with α_LF(t) = Δ sin(2π f_LF t) exactly (w = U tan(Δ sin)), forced rotation at f_HF.
    # With gains linear in α and α-independent poles, M_HF(t) = Re[(T0 + α(t) T') θ̂ e^{iωt}] exactly
    # (states do not depend on α), so theory gives sidebands at f_HF ± f_LF of amplitude
    # ½ Δ |T'_Mθ(iK)| θ0 ½ρU²B²; the linear (unmodulated) model has none (an LTI system's harmonic input).
    wind = _lf_record(32.0, lambda t: U * np.tan(DALPHA * np.sin(2 * np.pi * F_LF * t)))
    tr = _transfer()
    motion = HarmonicMotion.torsional(F_HF, TH0)
    n, win = 2800, 2000  # 8 s transient, 20 s window (bins of 0.05 Hz hold 0.25, 2.15, 2.4, 2.65 Hz)
    spectra = {}
    for mod in (True, False):
        res = simulate_forced(_bs(tr, wind, modulate=mod), motion, SteadyWind(U), dt=DT, n_steps=n)
        M = np.asarray(res.forces)[-win:, 2]
        spectra[mod] = 2 * np.abs(np.fft.rfft(M)) / win
    f = np.fft.rfftfreq(win, DT)
    band = (f > 1.5) & (f < 3.5)
    S = spectra[True]
    top3 = np.sort(f[band][np.argsort(S[band])[-3:]])
    np.testing.assert_allclose(top3, [F_HF - F_LF, F_HF, F_HF + F_LF], atol=1e-9)
    K = 2 * np.pi * F_HF * B / U
    Tp = complex((tr.transfer(K, 0.1)[2, 2] - tr.transfer(K, -0.1)[2, 2]) / 0.2)
    side = 0.5 * DALPHA * abs(Tp) * TH0 * 0.5 * RHO * U**2 * B**2
    for fs in (F_HF - F_LF, F_HF + F_LF):
        k = int(round(fs / 0.05))
        assert abs(S[k] - side) < 0.01 * side, (fs, S[k], side)
        assert spectra[False][k] < 1e-5 * spectra[False][int(round(F_HF / 0.05))]


@pytest.mark.slow  # long reproduction (≈7 s on 2 cores): `pytest -m slow` in CI (#17)
def test_hnl_flutter_equals_lu_flutter():
    # HNL (LF QS on the LF wind + LU on the motion) in steady wind: the time-domain response decays just
    # below and grows just above the LU flutter speed of the eigen analysis (independent computation:
    # jaxaero.flutter.flutter_speed on the same RFA).  IABSE 1.1a section, static angle 1°.
    Bp, rho = 31.0, 1.22
    st = section_model(22740.0, 2.47e6, (0.100, 0.278), 0.003, dofs="zt")
    lu = LinearUnsteady(flat_plate_jones(), Bp, rho)
    Ucr = float(fl.flutter_speed(fl.LinearModelSystem(st, lu), 120.0).U_cr)
    coeff = PolynomialStaticCoefficients([[0.0, 0.0, 0.0], [0.0, 2 * np.pi, 0.0], [0.0, np.pi / 2, 0.0]])
    growth = []
    for fac in (0.97, 1.03):
        Us = fac * Ucr
        n, dt = 2400, 0.05
        wind = TimeSeriesWind(Us, dt, u=np.zeros(n + 1), w=np.zeros(n + 1))
        lf = CorrectedQuasiSteady(coeff, Bp, rho, alpha0=math.radians(1.0))
        hnl = HybridNonlinear.from_record(lf, lu, wind, vstar=12.0)
        res = simulate(st, hnl, SteadyWind(Us), dt=dt, n_steps=n, eta0=jnp.array([0.0, 0.01]))
        th = np.asarray(res.q)[:, 0, 2]
        th = th - np.mean(th[-400:])  # remove the static twist of the mean moment
        t = np.asarray(res.t)
        growth.append(np.max(np.abs(th[t > 100])) / np.max(np.abs(th[(t > 10) & (t < 30)])))
        # and the rate itself: half peak-to-peak amplitudes of θ after the heave-like mode has decayed
        # equal Re λ of the LU flutter mode (eigenvalues of the same RFA state space)
        lam = np.linalg.eigvals(np.asarray(fl.LinearModelSystem(st, lu).state_matrix(Us)))
        lam = lam[np.argmax(np.where(lam.imag > 0, lam.real, -np.inf))]
        late = t > 40
        x, tl = th[late], t[late]
        imax = np.where((x[1:-1] > x[:-2]) & (x[1:-1] >= x[2:]))[0] + 1
        imin = np.where((x[1:-1] < x[:-2]) & (x[1:-1] <= x[2:]))[0] + 1
        m = min(imax.size, imin.size)
        rate = np.polyfit(0.5 * (tl[imax[:m]] + tl[imin[:m]]), np.log(0.5 * np.abs(x[imax[:m]] - x[imin[:m]])), 1)[0]
        assert rate == pytest.approx(lam.real, rel=0.05), (fac, rate, lam)  # measured: within 1 %
    assert growth[0] < 0.95 and growth[1] > 1.05, (Ucr, growth)


@pytest.mark.slow  # long reproduction (≈7 s on 2 cores): `pytest -m slow` in CI (#17)
def test_gradient_of_bs_statistic_matches_finite_differences():
    # d(mean-square HF moment)/d(rheological parameters) through the scan vs central differences
    wind = _lf_record(4.02, lambda t: U * np.tan(DALPHA * np.sin(2 * np.pi * F_LF * t)))
    motion = HarmonicMotion.torsional(F_HF, TH0)
    lf = CorrectedQuasiSteady(STATIC, B, RHO, aero_centre=(0.0, 0.25, 0.25))
    base = BandSuperposition.from_record(lf, RheologicalSelfExcited(_transfer(), B, RHO), wind, vstar=12.0)

    def stat(p):
        tr = _transfer(slope=p[0], d1_raw_shift=p[1])
        model = BandSuperposition(lf, RheologicalSelfExcited(tr, B, RHO), None, base.records, base.dt, base.f_cut)
        F = simulate_forced(model, motion, SteadyWind(U), dt=DT, n_steps=400).forces
        return jnp.mean(F[:, 2] ** 2)

    p0 = jnp.array([0.8, 0.1])
    g = np.asarray(jax.grad(stat)(p0))
    h = 1e-5
    fd = [(float(stat(p0.at[i].add(h))) - float(stat(p0.at[i].add(-h)))) / (2 * h) for i in range(2)]
    np.testing.assert_allclose(g, fd, rtol=1e-6)
    assert np.all(np.abs(g) > 0)


def test_bad_input_threshold_outside_record_band():
    wind = _lf_record(4.0, lambda t: np.zeros_like(t))
    lf = CorrectedQuasiSteady(STATIC, B, RHO)
    hf = RheologicalSelfExcited(_transfer(), B, RHO)
    with pytest.raises(ValueError, match="outside the record's band"):
        BandSuperposition.from_record(lf, hf, wind, f_cut=80.0)  # above Nyquist (50 Hz)
    with pytest.raises(ValueError, match="outside the record's band"):
        BandSuperposition.from_record(lf, hf, wind, vstar=1e4)  # f_cut = 9e-4 Hz < 1/(n dt) = 0.25 Hz
    with pytest.raises(ValueError, match="exactly one"):
        BandSuperposition.from_record(lf, hf, wind, f_cut=1.0, vstar=12.0)
    with pytest.raises(ValueError, match="disagree on alpha"):
        BandSuperposition.from_record(lf, RheologicalSelfExcited(_transfer(), B, RHO, alpha_static=0.1), wind,
                                      f_cut=1.0)
    # one final class per HF model: an LU HF model is the HNL model, a rheological one the BS model
    with pytest.raises(ValueError, match="HybridNonlinear"):
        BandSuperposition.from_record(lf, LinearUnsteady(flat_plate_jones(), B, RHO), wind, f_cut=1.0)
    with pytest.raises(ValueError, match="must be a LinearUnsteady"):
        HybridNonlinear.from_record(lf, hf, wind, f_cut=1.0)
