"""LU force model (jaxaero.forces.unsteady), FFT vs RFA admittance buffeting, CQS/MQS helpers.

Sources of the expected numbers: theory (Theodorsen flat-plate FDs, exact for harmonic motion),
docs/reference-values.md (IABSE 1.1a U_cr = 77.45 m/s; K17: FFT and RFA buffeting agree after the transient),
independent computations (the tabulated-FD flutter route, RationalSystem eigenvalues, LQS forces) and
invariants (Hermitian symmetry, linearity).
"""

import functools
import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

from identification.rational import fit_flutter_derivatives
from jaxaero import flutter as fl
from jaxaero.aero.derivatives import FlatPlateDerivatives, TabulatedFlutterDerivatives
from jaxaero.aero.rational import AdmittanceRFA, fd_to_matrices, flat_plate_fitted
from jaxaero.aero.static import LinearStaticCoefficients
from jaxaero.forces.corrected import (
    aerodynamic_centres,
    corrected_quasi_steady,
    mqs_least_squares,
    mqs_secant,
)
from jaxaero.forces.quasi_steady import LinearQuasiSteady
from jaxaero.forces.unsteady import (
    LinearUnsteady,
    PrecomputedBuffeting,
    buffeting_matrix,
    fft_buffeting_forces,
)
from jaxaero.motion import HarmonicMotion
from jaxaero.simulate import simulate, simulate_forced
from jaxaero.structure import section_model
from jaxaero.wind.deterministic import SteadyWind, TimeSeriesWind

# IABSE 1.1a (docs/reference-values.md#iabse-1-1a)
B, RHO, M, I = 31.0, 1.22, 22740.0, 2.47e6
FZ, FT, ZETA = 0.100, 0.278, 0.003
U_REF = 77.45
SD = np.array([B, B, B**2])
TM = np.array([1 / B, 1 / B, 1.0])


@functools.lru_cache(maxsize=None)
def iabse_structure():
    return section_model(M, I, (FZ, FT), ZETA, dofs="zt")


@functools.lru_cache(maxsize=None)
def fitted_rfa():
    # identification by variable projection: 4 shared lags, flat-plate FDs on K = 0.05–3 (same call
    # shape as tests/test_rational_fit.py, so the compiled fit is shared)
    K = np.geomspace(0.05, 3.0, 40)
    return fit_flutter_derivatives(K, np.asarray(FlatPlateDerivatives()(K)), 4, n_restarts=2).to_rfa()


OMEGA = 2 * np.pi * 0.2  # forced-motion frequency (rad/s); K is varied through U = Bω/K (one compilation)


def _harmonic_amplitude(model, K, amp, phase, n_per=400, n_cyc=24):
    """Steady-state complex force amplitude Fc (F = Re(Fc e^{iωt})) of a forced harmonic run at
    reduced frequency K (mean speed U = Bω/K), from the last 4 cycles."""
    U = B * OMEGA / K
    dt = 2 * np.pi / OMEGA / n_per
    r = simulate_forced(model, HarmonicMotion(OMEGA / (2 * np.pi), amp, phase), SteadyWind(U), dt=dt,
                        n_steps=n_per * n_cyc)
    sel = slice(n_per * (n_cyc - 4), n_per * n_cyc)
    t, F = np.asarray(r.t)[sel], np.asarray(r.forces)[sel]
    return 2 * np.mean(F * np.exp(-1j * OMEGA * t)[:, None], axis=0), U


def test_forced_harmonic_equals_fd_forces_within_fit_error():
    # theory: F = ½ρU² S Q(iK) T q̂c with Q = K²(S_FD + i D_FD) of the exact Theodorsen flat plate
    rfa = fitted_rfa()
    model = LinearUnsteady(rfa, B, RHO)
    amp = np.array([0.0, 0.5, 0.02])
    ph = np.array([0.0, 0.0, 0.7])
    qc = amp * np.exp(1j * (ph - np.pi / 2))  # amp sin(ωt + φ) = Re(amp e^{i(φ − π/2)} e^{iωt})
    for K in (0.2, 0.8, 2.0):
        Fc, U = _harmonic_amplitude(model, K, amp, ph)
        S_, D_ = (np.asarray(a) for a in fd_to_matrices(np.asarray(FlatPlateDerivatives()(K))))
        F_fd = 0.5 * RHO * U**2 * SD * ((K**2 * (S_ + 1j * D_)) @ (TM * qc))
        F_rfa = 0.5 * RHO * U**2 * SD * (np.asarray(rfa(1j * K)) @ (TM * qc))
        fit_err = np.abs(F_rfa - F_fd)[1:]
        # the realisation reproduces its own RFA (time-integration error and the decaying start-up transient,
        # measured ≤ 8e-5) ...
        assert np.all(np.abs(Fc - F_rfa)[1:] <= 2e-4 * np.abs(F_rfa)[1:])
        # ... hence the FD-defined forces (amplitude and phase) within the RFA fit error
        assert np.all(np.abs(Fc - F_fd)[1:] <= fit_err + 2e-4 * np.abs(F_fd)[1:])
        assert np.all(np.abs(Fc - F_fd)[1:] <= 0.01 * np.abs(F_fd)[1:])
        assert abs(Fc[0]) < 1e-9 * abs(Fc[1])  # no drag on the flat plate (theory)


def test_low_frequency_limit_is_lqs_with_matching_centres():
    # independent: LQS forces (K17 eq. 6) with C_L′ = A1[L,θ], C_M′ = A1[M,θ] (the RFA's static slopes)
    # and aerodynamic centres from K17 eq. 11 at the same K; the relative difference must vanish as K → 0
    rfa = flat_plate_fitted()
    model = LinearUnsteady(rfa, B, RHO)
    amp = np.array([0.0, 0.3, 0.01])
    ph = np.array([0.0, 0.0, 0.4])
    coeffs = LinearStaticCoefficients([0.0, 0.0, 0.0], [0.0, float(rfa.A[0, 1, 2]), float(rfa.A[0, 2, 2])])
    errs = []
    for K in (0.2, 0.02):
        fd = np.asarray(rfa.flutter_derivatives(K))
        m = np.asarray(aerodynamic_centres(fd, K, np.zeros(3)))
        lqs = LinearQuasiSteady(coeffs, B, RHO, aero_centre=m)
        F_lu, _ = _harmonic_amplitude(model, K, amp, ph)
        F_lqs, _ = _harmonic_amplitude(lqs, K, amp, ph)
        errs.append(np.max(np.abs(F_lu - F_lqs)[1:] / np.abs(F_lqs)[1:]))
    assert errs[1] < 0.05 and errs[1] < 0.3 * errs[0]


@pytest.fixture(scope="module")
def lu_flutter():
    model = LinearUnsteady(fitted_rfa(), B, RHO)
    return model, fl.flutter_speed(fl.LinearModelSystem(iabse_structure(), model), 120.0)


def test_lu_flutter_matches_tabulated_fd_route(lu_flutter):
    # independent: the frequency-domain (tabulated FD) flutter analysis of the flutter module;
    # docs/reference-values.md#iabse-1-1a-flutter: 77.45 m/s
    _, r = lu_flutter
    KTAB = np.geomspace(0.08, 12.0, 48)
    tab = TabulatedFlutterDerivatives(KTAB, np.asarray(FlatPlateDerivatives()(KTAB)))
    r_tab = fl.flutter_speed(fl.DerivativeSystem(iabse_structure(), tab, B, RHO), 120.0)
    assert r.message() == "success"
    assert abs(float(r.U_cr) / float(r_tab.U_cr) - 1) < 0.01
    assert abs(float(r.U_cr) / U_REF - 1) < 0.01


def test_coupled_growth_rate_matches_state_space_eigenvalues(lu_flutter):
    # independent: max Re λ of RationalSystem.state_matrix(U) vs the simulator's envelope growth
    model, r = lu_flutter
    U = 1.1 * float(r.U_cr)
    st = iabse_structure()
    lam = np.linalg.eigvals(np.asarray(fl.LinearModelSystem(st, model).state_matrix(U)))
    osc = lam[np.abs(lam.imag) > 0.1]
    sigma = osc.real.max()
    assert sigma > 0
    dt = 0.02
    n = 8000
    res = simulate(st, model, SteadyWind(U), dt=dt, n_steps=n, eta0=jnp.array([0.0, 1e-4]),
                   divergence_limit=(1e6, 1e6))
    th = np.abs(np.asarray(res.eta)[:, 1])
    t = np.asarray(res.t)
    # envelope: peaks of |θ| in two late windows (transient of the other mode gone)
    def peak(a, b):
        sel = (t >= a) & (t < b)
        return th[sel].max()
    g = math.log(peak(140, 160) / peak(60, 80)) / 80.0
    assert g == pytest.approx(sigma, rel=0.03)


def test_bad_input():
    rfa = flat_plate_fitted()
    with pytest.raises(ValueError, match="admittance"):
        LinearUnsteady(rfa, B, RHO, admittance="sears")
    with pytest.raises(ValueError, match="B"):
        LinearUnsteady(rfa, -1.0, RHO)
    with pytest.raises(ValueError, match="e"):
        AdmittanceRFA(np.ones((2, 3, 3)), [-0.5])
    with pytest.raises(ValueError, match="fd must"):
        mqs_least_squares(np.array([0.1, 0.2]), np.zeros((2, 3, 5)), B)


# --------------------------------------------------------------------------------------------------
# Buffeting: admittance through RFA states vs the FFT method (K17 eq. 16)
# --------------------------------------------------------------------------------------------------

# lift/moment admittance χ = 1 − 0.5 p/(p + 0.13) − 0.3 p/(p + 1) (χ(0) = 1, χ(∞) = 0.2), unit for drag
_C = np.zeros((3, 3, 3))
_C[0] = 1.0
_C[1, 1:, :] = -0.5
_C[2, 1:, :] = -0.3
ADM = AdmittanceRFA(_C, [0.13, 1.0])
COEFFS = LinearStaticCoefficients([0.05, 0.1, 0.02], [0.3, 2 * math.pi, math.pi / 2])


def _wind_record(U=30.0, dt=0.05, n=3000, seed=3):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    f = np.linspace(0.01, 1.0, 60)
    u = sum(a * np.sin(2 * np.pi * fk * t + ph)
            for fk, a, ph in zip(f, 0.5 / np.sqrt(1 + 20 * f), rng.uniform(0, 6.3, 60)))
    w = sum(a * np.sin(2 * np.pi * fk * t + ph)
            for fk, a, ph in zip(f, 0.3 / np.sqrt(1 + 20 * f), rng.uniform(0, 6.3, 60)))
    ramp = np.clip(t / 10.0, 0, 1) ** 2  # record starts from still air: both routes then share the past
    return t, u * ramp, w * ramp


def test_fft_admittance_matches_rfa_admittance():
    # K17 eq. 16 (text to Fig. 12): FFT-admittance buffeting equals RFA-admittance buffeting after the transient
    U, dt = 30.0, 0.05
    t, u, w = _wind_record(U, dt)
    n = t.size
    wind = TimeSeriesWind(U, dt, u=u, w=w)
    rfa = flat_plate_fitted()
    still = HarmonicMotion(0.1, np.zeros(3))
    m_rfa = LinearUnsteady(rfa, B, RHO, coefficients=COEFFS, admittance=ADM)
    Bw = buffeting_matrix(COEFFS, 0.0, U, B, RHO)
    Fb = fft_buffeting_forces(u, w, dt, U, B, Bw, ADM)
    m_fft = LinearUnsteady(rfa, B, RHO, coefficients=COEFFS, precomputed=PrecomputedBuffeting(dt, Fb))
    r1 = simulate_forced(m_rfa, still, wind, dt=dt, n_steps=n - 1)
    r2 = simulate_forced(m_fft, still, wind, dt=dt, n_steps=n - 1)
    # the static part is common to both; compare the buffeting part
    F0 = np.asarray(m_rfa.static(wind.evaluate(0.0), (3,)))
    b1, b2 = np.asarray(r1.forces) - F0, np.asarray(r2.forces) - F0
    sel = t[: n - 1] > 20.0
    for j in range(3):
        rms = np.sqrt(np.mean(b1[sel, j] ** 2))
        assert abs(np.sqrt(np.mean(b2[sel, j] ** 2)) / rms - 1) < 0.005
        assert np.sqrt(np.mean((b1[sel, j] - b2[sel, j]) ** 2)) < 0.005 * rms
    # invariant (linearity): unit admittance through the FFT route is the quasi-steady Bw·(u, v, w)
    Fq = np.asarray(fft_buffeting_forces(u, w, dt, U, B, Bw, lambda p: jnp.ones(p.shape + (3, 3)) + 0j))
    assert np.allclose(Fq, u[:, None] * np.asarray(Bw)[:, 0] + w[:, None] * np.asarray(Bw)[:, 2],
                       atol=1e-9 * np.abs(Fq).max())
    # zero padding: the record starts from still air, so the padded (linear) convolution agrees with the
    # RFA states from t = 0 (measured 0.02 % RMS in the first 15 s); without padding the circular
    # convolution wraps the record's end onto its start (measured ≈ 5 %)
    Fc = np.asarray(fft_buffeting_forces(u, w, dt, U, B, Bw, ADM, pad=False))
    early = t[: n - 1] < 15.0
    rms_e = np.sqrt(np.mean(b1[early, 1] ** 2))
    assert np.sqrt(np.mean((np.asarray(Fb)[: n - 1][early, 1] - b1[early, 1]) ** 2)) < 0.005 * rms_e
    assert np.sqrt(np.mean((Fc[: n - 1][early, 1] - b1[early, 1]) ** 2)) > 0.01 * rms_e


def test_fft_admittance_bad_input():
    u = np.zeros(64)
    Bw = np.eye(3)
    with pytest.raises(ValueError, match="Hermitian"):
        fft_buffeting_forces(u, u, 0.1, 30.0, B, Bw, lambda p: (1.0 + 0.2j) * jnp.ones(p.shape + (3, 3)))
    with pytest.raises(ValueError, match="causal"):
        # a pure time advance e^{+pτ0} (τ0 = 5 chords) is Hermitian but anticipates the input
        fft_buffeting_forces(np.r_[np.zeros(32), np.ones(32)], u, 0.1, 30.0, B, Bw,
                             lambda p: jnp.broadcast_to(jnp.exp(5.0 * p)[..., None, None], p.shape + (3, 3)),
                             causality_tol=0.05)
    with pytest.raises(ValueError, match="non-finite"):
        fft_buffeting_forces(np.full(64, np.nan), u, 0.1, 30.0, B, Bw, ADM)
    with pytest.raises(ValueError, match="not both"):
        LinearUnsteady(flat_plate_fitted(), B, RHO, coefficients=COEFFS, admittance=ADM,
                       precomputed=PrecomputedBuffeting(0.1, np.zeros((4, 3))))


# --------------------------------------------------------------------------------------------------
# CQS / MQS
# --------------------------------------------------------------------------------------------------


def _lqs_fd(model, U, K):
    """FDs (3, 6) of a memoryless linear model: Q(iK) = A1 + iK A2 from its tangent matrices."""
    from jaxaero.aero.rational import matrices_to_fd
    from jaxaero.forces.base import linearise

    lin = eqx.filter_jit(linearise)(model, U)
    scale = 0.5 * RHO * U**2 * SD[:, None] * TM[None, :]
    A1 = np.asarray(lin.stiffness) / scale
    A2 = np.asarray(lin.damping) * U / B / scale
    return np.asarray(matrices_to_fd(A1 / K**2, A2 / K)), A1, A2


def test_aerodynamic_centres_and_correction_roundtrip_lqs():
    # invariant: FDs generated by an LQS model (K17 eq. 6) give back its aerodynamic centres (eq. 11)
    # and unit correction coefficients K* (eq. 10), at any K
    m_true = np.array([0.1, 0.3, -0.2])
    lqs = LinearQuasiSteady(COEFFS, B, RHO, aero_centre=m_true)
    from jaxaero.forces.corrected import correction_coefficients

    for K in (0.3, 1.5):
        fd, _, _ = _lqs_fd(lqs, 40.0, K)
        m = np.asarray(aerodynamic_centres(fd, K, np.asarray(COEFFS(0.0))))
        assert np.allclose(m, m_true, rtol=1e-10)
        assert np.allclose(np.asarray(correction_coefficients(fd, K, np.asarray(COEFFS.derivative(0.0)))), 1.0)


def test_cqs_matches_fd_theta_terms_at_its_frequency():
    # theory (K17 eqs. 9–11): CQS reproduces the θ-stiffness and θ-damping FDs of lift and moment at K
    K = 0.6
    fd = np.asarray(FlatPlateDerivatives()(K))
    coeffs = LinearStaticCoefficients([0.0, 0.0, 0.0], [0.0, 2 * math.pi, math.pi / 2])
    cqs = corrected_quasi_steady(coeffs, fd, K, B, RHO)
    fd_c, _, _ = _lqs_fd(cqs, 40.0, K)
    S, D = (np.asarray(a) for a in fd_to_matrices(fd))
    Sc, Dc = (np.asarray(a) for a in fd_to_matrices(fd_c))
    assert np.allclose(Sc[1:, 2], S[1:, 2], rtol=1e-10)  # H3, A3
    assert np.allclose(Dc[1:, 2], D[1:, 2], rtol=1e-10)  # H2, A2


def test_mqs_secant_and_least_squares():
    KTAB = np.geomspace(0.1, 2.0, 12)
    fd = np.asarray(FlatPlateDerivatives()(KTAB))
    # invariant: the secant MQS is exact at its K
    sec = mqs_secant(fd[5], KTAB[5], B, RHO)
    Q = KTAB[5] ** 2 * np.asarray(fd_to_matrices(fd[5])[0] + 1j * fd_to_matrices(fd[5])[1])
    assert np.allclose(np.asarray(sec.stiffness) + 1j * KTAB[5] * np.asarray(sec.damping), Q, atol=1e-12)
    # invariant: least squares recovers K-independent (quasi-steady-consistent) coefficients exactly
    lqs = LinearQuasiSteady(COEFFS, B, RHO, aero_centre=(0.1, 0.25, 0.2))
    fds, A1s, A2s = zip(*(_lqs_fd(lqs, 40.0, k) for k in KTAB))
    ls = mqs_least_squares(KTAB, np.stack(fds), B, RHO)
    assert np.allclose(np.asarray(ls.stiffness), A1s[0], atol=1e-10)
    assert np.allclose(np.asarray(ls.damping), A2s[0], atol=1e-10)
    # MQS forces equal the LQS self-excited forces (same matrices; independent: LQS model forces)
    from jaxaero.forces.base import Kinematics, WindSample

    kin = Kinematics(jnp.array([0.1, 0.2, 0.01]), jnp.array([0.3, -0.2, 0.05]), jnp.zeros(3))
    wnd = WindSample.frozen(jnp.asarray(40.0), jnp.asarray(0.0), jnp.asarray(0.0), jnp.asarray(0.0))
    F_lqs = np.asarray(lqs.forces(None, 0.0, kin, wnd)) - np.asarray(lqs.forces(None, 0.0, Kinematics.still(), wnd))
    assert np.allclose(np.asarray(ls.forces(None, 0.0, kin, wnd)), F_lqs, rtol=1e-9, atol=1e-6)


def test_time_domain_mbm_matches_flutter_module_mode_wise_matrix():
    # independent: the flutter module's mode-wise (MBM) state matrix at the still-air frequencies
    from jaxaero.flutter import mode_by_mode

    st = iabse_structure()
    KTAB = np.geomspace(0.08, 12.0, 48)
    tab = TabulatedFlutterDerivatives(KTAB, np.asarray(FlatPlateDerivatives()(KTAB)))
    dsys = fl.DerivativeSystem(st, tab, B, RHO)
    om = 2 * np.pi * np.array([FZ, FT])
    for coupled in (False, True):
        U = 60.0
        mbm = mode_by_mode(tab, U, (FZ, FZ, FT), B, RHO, coupled=coupled)
        A_td = np.asarray(fl.RationalSystem(st, mbm.rfa(), B, RHO).state_matrix(U))
        A_ref = np.asarray(dsys.mode_wise_state_matrix(U, jnp.asarray(om), coupled))
        lam_td = np.sort_complex(np.linalg.eigvals(A_td))
        lam_ref = np.sort_complex(np.linalg.eigvals(A_ref))
        assert np.allclose(lam_td, lam_ref, rtol=1e-9)
