"""Rheological HF model with α-dependent parameters (issue 8 item 2) and its identification (item 3)."""

import math

import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np
import pytest

from identification.derivatives import (
    ForcedMotionRecord,
    extract_flutter_derivatives,
    harmonic_fit,
)
from identification.rheology import fit_quality, fit_rheological_transfer
from jaxaero.aero.derivatives import FlatPlateDerivatives
from jaxaero.aero.rational import fd_to_matrices, flat_plate_jones
from jaxaero.forces.band_superposition import (
    RheologicalSelfExcited,
    RheologicalTransfer,
)
from jaxaero.motion import HarmonicMotion
from jaxaero.simulate import simulate_forced
from jaxaero.wind.deterministic import HarmonicWind, SteadyWind

U, B, RHO = 10.0, 1.0, 1.25
ALPHA = jnp.array([-0.1, 0.0, 0.1])


def _random_bank(seed, n1=1, n2=1):
    """A (3, 3) bank with smooth random α-dependence; poles d1, r2 ≥ 1 (times ≥ 0.95 across the grid),
    k2 in [0.5, 2] (decay rates (U/B)·d1 and (U/B)·r2/2 ≥ 4.75 /s for the transient)."""
    rng = np.random.default_rng(seed)
    na = ALPHA.shape[0]
    g = lambda *s: (rng.normal(size=(1, *s))
                    + 0.3 * rng.normal(size=(1, *s)) * np.asarray(ALPHA).reshape(na, *([1] * len(s))))
    pos = lambda lo, hi, *s: (rng.uniform(lo, hi, size=(1, *s))
                              * (1 + 0.5 * np.asarray(ALPHA).reshape(na, *([1] * len(s)))))
    return RheologicalTransfer.from_physical(
        ALPHA, k0=g(3, 3), c0=g(3, 3), m0=0.1 * g(3, 3), k1=g(3, 3, n1), d1=pos(1.0, 1.5, 3, 3, n1),
        m2=g(3, 3, n2), k2=pos(0.5, 2.0, 3, 3, n2), r2=pos(1.0, 1.5, 3, 3, n2), batch_shape=(3, 3),
    )


def test_steady_state_harmonic_response_equals_transfer():
    # Time-domain bank (RK4 in simulate_forced) in three multi-frequency, multi-DOF forced-motion runs at
    # constant α; the FDs extracted from the records must equal the analytic T(iK; α) = K²(S + iD).
    model = RheologicalSelfExcited(_random_bank(0), B=B, rho=RHO, alpha_static=0.04)
    freqs = np.array([0.7, 1.4, 2.3])
    rng = np.random.default_rng(5)
    recs = []
    for _ in range(3):
        amp = rng.uniform(0.3, 1.0, size=(3, 3)) * np.array([0.05, 0.05, 0.02])
        ph = rng.uniform(0, 2 * np.pi, size=(3, 3))
        motion = HarmonicMotion(freqs, amp, ph)
        res = simulate_forced(model, motion, SteadyWind(U), dt=0.0025, n_steps=3600)
        recs.append(ForcedMotionRecord.from_forced_result(res, U, freqs))
    # slowest decay rate 4.75 /s: e^{-24} at t = 5 s; 4 s analysed
    out = extract_flutter_derivatives(recs, B=B, rho=RHO, t_start=5.0)
    fd = np.asarray(model.flutter_derivatives(out.K))
    err = np.max(np.abs(np.asarray(out.values) - fd)) / np.max(np.abs(fd))
    assert err < 1e-7, err  # RK4 truncation at ω_max dt ≈ 0.04


def test_stability_by_construction():
    # Any raw parameters (including extrapolation in α) give poles in the open left half-plane; checked
    # by the eigenvalues of the Jacobian of state_derivative (an independent computation from the code's
    # own dynamics) and by the root formula of p² + r2 p + k2.
    rng = np.random.default_rng(3)
    n1, n2 = 2, 2
    raw = lambda *s: jnp.asarray(3.0 * rng.normal(size=s))
    tr = RheologicalTransfer(ALPHA, raw(3), raw(3), raw(3), raw(3, n1), raw(3, n1), raw(3, n2), raw(3, n2), raw(3, n2),
                             "linear")
    for a in (-0.5, -0.1, 0.03, 0.1, 0.7):
        c0 = jnp.zeros(())
        s0 = tr.init_state(c0)
        flat, unravel = jax.flatten_util.ravel_pytree(s0)
        rhs = lambda x, u=unravel, c=c0, a=a: jax.flatten_util.ravel_pytree(tr.state_derivative(u(x), c, c, a, 1.0))[0]
        J = jax.jacfwd(rhs)(flat)
        assert np.max(np.linalg.eigvals(np.asarray(J)).real) < 0
    with pytest.raises(ValueError, match="k2 must be > 0"):
        RheologicalTransfer.from_physical(0.0, m2=1.0, k2=-1.0, r2=0.5)
    with pytest.raises(ValueError, match="d1 must be > 0"):
        RheologicalTransfer.from_physical(0.0, k1=1.0, d1=0.0)
    with pytest.raises(ValueError, match="strictly increasing"):
        RheologicalTransfer.from_physical([0.1, 0.0, 0.2], k0=1.0)
    with pytest.raises(ValueError, match="alpha: non-finite"):
        RheologicalTransfer.from_physical([0.0, np.nan], k0=1.0)


def _werner_case():
    """Scalar transfer whose gains m2 and k0 are linear in α (3 collinear grid values: the not-a-knot
    spline is the line) with α-independent poles, so T(p; α) = T_a(p) + α T_b(p) exactly."""
    ga, gb, ka, kb = 0.8, 3.0, 0.5, -2.0
    k2, r2, k1, d1 = 1.3, 0.7, 0.4, 0.9
    tr = RheologicalTransfer.from_physical(
        ALPHA, k0=ka + kb * ALPHA, m2=(ga + gb * ALPHA)[:, None], k2=k2, r2=r2, k1=k1, d1=d1
    )

    def Tb(K):  # analytic: dT/dα = gb H2(iK) + kb, H2 = p²(k2 + r2 p)/(p² + r2 p + k2)
        p = 1j * K
        return gb * p**2 * (k2 + r2 * p) / (p**2 + r2 * p + k2) + kb

    return tr, Tb


def test_alpha_modulation_sidebands_exact_amplitude():
    # α(t) = α0 + A sin(Ωt), input c = sin(ωt).  Because the states do not depend on the modulated gains,
    # F = Re[(T(α0) + T_b A sin Ωt)(−i) e^{iωt}]: Werner's formula gives the sidebands at ω ± Ω with
    # complex amplitudes ∓ T_b(iK) A/2 (K = Bω/U) and the carrier T(iK; α0)(−i).
    tr, Tb = _werner_case()
    rate = U / B
    f_hf, f_lf, a0, A = 2.4, 0.25, 0.02, 0.06
    w, W = 2 * np.pi * f_hf, 2 * np.pi * f_lf
    dt, n = 0.0025, 5600

    def inputs(t):
        c = jnp.sin(w * t)
        return c, w * jnp.cos(w * t) / rate, -(w**2) * jnp.sin(w * t) / rate**2, a0 + A * jnp.sin(W * t)

    def f(t, s):
        c, cs, _, a = inputs(t)
        return tr.state_derivative(s, c, cs, a, rate)

    def step(s, k):
        t = k * dt
        c, cs, css, a = inputs(t)
        F = tr.output(s, c, cs, css, a)
        k1 = f(t, s)
        k2 = f(t + dt / 2, jax.tree_util.tree_map(lambda x, y: x + dt / 2 * y, s, k1))
        k3 = f(t + dt / 2, jax.tree_util.tree_map(lambda x, y: x + dt / 2 * y, s, k2))
        k4 = f(t + dt, jax.tree_util.tree_map(lambda x, y: x + dt * y, s, k3))
        s = jax.tree_util.tree_map(lambda x, a1, a2, a3, a4: x + dt / 6 * (a1 + 2 * a2 + 2 * a3 + a4),
                                   s, k1, k2, k3, k4)
        return s, F

    _, F = jax.lax.scan(step, tr.init_state(jnp.zeros(())), jnp.arange(n))
    t = np.arange(n) * dt
    fr = np.array([f_hf - f_lf, f_hf, f_hf + f_lf])
    hf = harmonic_fit(t, np.asarray(F), fr, t_start=6.0)  # decay ≥ (U/B)·min(d1, r2/2) = 3.5 /s: e^{-21}
    X = np.asarray(hf.amplitude)[:, 0]
    K = B * w / U
    np.testing.assert_allclose(X[1], complex(tr.transfer(K, a0)) * (-1j), rtol=1e-7)
    np.testing.assert_allclose(X[2], -Tb(K) * A / 2, rtol=1e-6)
    np.testing.assert_allclose(X[0], Tb(K) * A / 2, rtol=1e-6)
    assert float(hf.residual_rms[0]) < 1e-7 * abs(X[1])  # nothing else in the spectrum


def test_force_model_lf_gust_sidebands():
    # D13 §4.1-like BS test through the force model: LF vertical gust 0.25 Hz (angle amplitude 3°), HF
    # deck rotation 2.5 Hz (D13: 2.4 Hz; 2.5 puts all lines on the bins of an 8 s window).
    # α_LF = arctan(tan(3°) cos Ωt); T is linear in α on the grid, so the moment sidebands at
    # f_HF ± f_LF have modulus |T_b| a1 θ0 ½ρU²B² / 2 with a1 the first Fourier coefficient of α_LF
    # (computed here by quadrature, independent of the model).
    tr, Tb = _werner_case()
    bank = RheologicalTransfer(
        tr.alpha, *[jnp.zeros((3, 3, 3) + getattr(tr, n).shape[1:]).at[:, 2, 2].set(getattr(tr, n)) for n in
                    ("k0", "c0", "m0", "k1", "d1_raw", "m2", "k2_raw", "r2_raw")]
    )
    model = RheologicalSelfExcited(bank, B=B, rho=RHO)
    th0, A, f_hf = 0.02, math.radians(3.0), 2.5
    wind = HarmonicWind.vertical_gust(U, 3.0, 0.25)
    dt, n0, n_keep = 0.0025, 2400, 3200  # transient e^{-21} after 6 s; 8 s window (bins of 0.125 Hz)
    res = simulate_forced(model, HarmonicMotion.torsional(f_hf, th0), wind, dt=dt, n_steps=n0 + n_keep)
    M = np.asarray(res.forces[n0:, 2])
    fr = np.array([f_hf - 0.25, f_hf, f_hf + 0.25])
    hf = harmonic_fit(np.asarray(res.t[n0:]), M, fr)
    mag = np.abs(np.asarray(hf.amplitude)[:, 0])
    phi = np.linspace(0, 2 * np.pi, 4096, endpoint=False)
    a1 = 2 * np.mean(np.arctan(np.tan(A) * np.cos(phi)) * np.cos(phi))
    K = B * 2 * np.pi * f_hf / U
    expected = abs(Tb(K)) * a1 / 2 * th0 * 0.5 * RHO * U**2 * B**2
    np.testing.assert_allclose(mag[[0, 2]], expected, rtol=1e-6)
    # spectrum: the three largest lines are the carrier and the two sidebands f_HF ± f_LF
    spec = np.abs(np.fft.rfft(M - M.mean()))
    fgrid = np.fft.rfftfreq(n_keep, dt)
    np.testing.assert_allclose(np.sort(fgrid[np.argsort(spec)[-3:]]), fr, atol=1e-9)


# ---------------------------------------------------------------------------------------------
# Item 3: identification
# ---------------------------------------------------------------------------------------------

KG = np.geomspace(0.1, 3.0, 30)
AG = np.asarray(ALPHA)


def _targets(tr):
    return np.asarray(jax.vmap(lambda a: tr.transfer(jnp.asarray(KG), a))(jnp.asarray(AG)))


def _true_transfer():
    a = AG
    return RheologicalTransfer.from_physical(
        a, k0=1.2 + 2 * a, c0=-0.5 + a, k1=(0.8 - a)[:, None], d1=(0.4 * (1 + a))[:, None],
        m2=(-0.6 + a)[:, None], k2=(1.5 * (1 + 2 * a))[:, None], r2=(0.9 * (1 - a))[:, None],
    )


def test_recovery_from_synthetic_targets():
    # Targets generated by a known α-dependent transfer (one order-1, one order-2 element, k0, c0);
    # the fit from the default variable-projection start must recover the transfer and the parameters.
    true = _true_transfer()
    T = _targets(true)
    fit = fit_rheological_transfer(KG, AG, T, n1=1, n2=1, order0=("k0", "c0"), smoothness=0.0, steps=0)
    assert bool(fit.optimisation.converged)
    assert float(fit.data_loss) < 1e-18
    q = fit.quality
    assert np.max(np.asarray(q.max_magnitude_error)) < 1e-8
    assert np.max(np.asarray(q.max_phase_error_deg)) < 1e-6
    pt, pf = true.at(jnp.asarray(AG)), fit.transfer.at(jnp.asarray(AG))
    for n in ("k0", "c0", "k1", "d1", "m2", "k2", "r2"):
        np.testing.assert_allclose(np.asarray(getattr(pf, n)), np.asarray(getattr(pt, n)), rtol=1e-7, atol=1e-9)
    # the report's numbers equal a direct computation
    Tf = _targets(fit.transfer)
    np.testing.assert_allclose(
        np.asarray(q.rms_relative_error),
        np.sqrt(np.sum(np.abs(Tf - T) ** 2, 1) / np.sum(np.abs(T) ** 2, 1)),
        rtol=1e-10,
    )
    # between the tested angles the parameters follow the C² spline (interpolation of a linear
    # α-dependence on 3 points is exact)
    np.testing.assert_allclose(float(fit.transfer.at(0.05).k0), 1.2 + 2 * 0.05, rtol=1e-7)


@pytest.mark.slow  # long reproduction (≈7 s on 2 cores): `pytest -m slow` in CI (#17)
def test_flat_plate_moment_fit_beats_jones():
    # T_Mθ = K²(A3* + iA2*) of the Theodorsen flat plate on K = 0.1–3 with order-0 (k0, c0, m0) + two
    # order-1 elements.  R.T. Jones' two-lag flat plate (jaxaero.aero.rational.flat_plate_jones) is a
    # member of this family, so the least-squares optimum cannot be worse (invariant); stated error:
    # RMS relative < 0.5 %, magnitude < 1 %, phase < 0.5° (observed 0.21 %, 0.33 %, 0.14°).
    fd = np.asarray(FlatPlateDerivatives()(KG))
    S, D = fd_to_matrices(fd)
    Tm = KG**2 * (np.asarray(S)[:, 2, 2] + 1j * np.asarray(D)[:, 2, 2])
    tgt = np.stack([Tm] * 3)
    fit = fit_rheological_transfer(KG, AG, tgt, n1=2, n2=0, smoothness=0.0, steps=0)
    Tj = np.asarray(flat_plate_jones()(1j * KG))[:, 2, 2]
    jones_loss = np.sum(np.abs(Tj - Tm) ** 2) / np.sum(np.abs(Tm) ** 2)
    assert float(fit.data_loss) <= jones_loss
    q = fit.quality
    assert np.max(np.asarray(q.rms_relative_error)) < 5e-3
    assert np.max(np.asarray(q.max_magnitude_error)) < 1e-2
    assert np.max(np.asarray(q.max_phase_error_deg)) < 0.5


def test_alpha_variation_regularisation():
    # k0 jumps from 1 to 5 over one 5.73° step (14 %/° relative to the larger value); with D13's limit of
    # 10 %/° as a heavy penalty the fitted physical parameters respect it (to 1 % of the limit), while the
    # exact (unregularised, cf. the recovery test) solution would need the jump.
    a = AG
    tr = RheologicalTransfer.from_physical(a, k0=np.array([1.0, 5.0, 5.0]), k1=0.8, d1=0.4)
    T = _targets(tr)
    lim = fit_rheological_transfer(
        KG, AG, T, n1=1, n2=0, order0=("k0",), smoothness=0.0, max_rate=0.1, rate_weight=1e4, steps=0
    )
    da = np.degrees(np.diff(AG))

    def max_rate(transfer):
        p = transfer.at(jnp.asarray(AG))
        rates = []
        for n in ("k0", "k1", "d1"):
            v = np.asarray(getattr(p, n)).reshape(3, -1)
            rates.append(np.abs(np.diff(v, axis=0)) / np.maximum(np.abs(v[1:]), np.abs(v[:-1])) / da[:, None])
        return np.max(np.concatenate([r.ravel() for r in rates]))

    assert max_rate(tr) > 0.13  # what an exact fit would need
    assert max_rate(lim.transfer) < 0.101
    assert float(lim.data_loss) > 1e-6  # the limit costs fit quality


def test_identification_bad_input():
    T = _targets(_true_transfer())
    with pytest.raises(ValueError, match="strictly increasing"):
        fit_rheological_transfer(KG, AG[::-1], T)
    with pytest.raises(ValueError, match="target must have shape"):
        fit_rheological_transfer(KG, AG, T[:, :-1])
    with pytest.raises(ValueError, match="r2 must be > 0"):
        fit_rheological_transfer(KG, AG, T, init={"m2": 1.0, "k2": 1.0, "r2": -0.2})
    with pytest.raises(ValueError, match="K\\[0\\]"):
        fit_rheological_transfer(-KG, AG, T)
    with pytest.raises(ValueError, match="not finite"):
        fit_quality(_true_transfer(), KG, AG, T * np.nan)
