"""Diana's hysteresis model (D10 eqs. 4–5, rheological element), loop generators, work per cycle, and
the coupled amplitude-driven instability (D10 Figs. 9, 21)."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hysteresis_fixtures import A0, BETA, RHO, STATIC, B, U  # noqa: E402

from jaxaero._results import RESULTS
from jaxaero.experiments import (
    HarmonicAngleGust,
    MotionEquivalentGust,
    energy_sign,
    first_harmonic,
    gust_loop,
    loop_area,
    loop_work,
    time_work,
    torsional_loop,
)
from jaxaero.forces.base import Kinematics, WindSample
from jaxaero.forces.hysteresis import (
    DianaHysteresis,
    diana2010_demonstration,
    torsional_derivatives,
)
from jaxaero.forces.quasi_steady import QuasiSteady
from jaxaero.io import load_case
from jaxaero.motion import HarmonicMotion
from jaxaero.simulate import simulate, simulate_forced
from jaxaero.wind import HarmonicWind, TimeSeriesWind


def model(**kw):
    base = dict(beta=BETA, rho=RHO, alpha0=A0, psi_threshold=A0 + math.radians(1.5),
                element_damping=(0.0, 0.3, 1.5), mode="sharp")
    base.update(kw)
    return DianaHysteresis(STATIC, B, **base)


# ------------------------------------------------------------------------------------------------
# Force model
# ------------------------------------------------------------------------------------------------


def test_angle_of_attack_is_d10_eq4_and_rate_is_its_time_derivative():
    # ψ against eq. 4 written out in numpy; ψ̇ against a central difference of ψ(t) (independent).
    m = model()
    motion = HarmonicMotion([0.8, 1.3], jnp.array([[0.01, 0.02, 0.03], [0.005, -0.01, 0.02]]),
                            phase=jnp.array([[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]]))
    wind = HarmonicWind(U, [0.7, 1.1], u_amplitude=[0.3, 0.2], w_amplitude=[0.2, 0.1], w_phase=[0.0, 1.0])

    @jax.jit
    def psi_rate(t):
        psi, rate, _, _ = m.angle_of_attack(motion.evaluate(t), wind.evaluate(t))
        return psi, rate

    t = 0.37
    k, w = motion.evaluate(t), wind.evaluate(t)
    y_d, z_d, th_d = np.asarray(k.qdot)
    expect = A0 + float(k.q[2]) + np.arctan((B / 2 * th_d - z_d + float(w.w)) / (U + float(w.u) - y_d))
    psi, rate = psi_rate(t)
    np.testing.assert_allclose(psi, expect, rtol=1e-14)
    h = 1e-5
    fd = (psi_rate(t + h)[0] - psi_rate(t - h)[0]) / (2 * h) * B / U
    np.testing.assert_allclose(rate, fd, rtol=1e-7)


def test_coefficients_are_d10_eq5():
    # Eq. 5 evaluated independently in numpy (powers of Δψ = ψ − ψ_ref, ψ̇*).
    m = model(psi_threshold=10.0)  # element never on
    psi = A0 + np.linspace(-0.05, 0.05, 7)
    rate = np.linspace(0.03, -0.02, 7)
    d = psi - A0
    X = np.column_stack([np.ones(7), d, rate, d**2, d * rate, d**3, d**2 * rate])
    expect = np.asarray(STATIC(jnp.asarray(psi))) + X @ BETA.T
    got = m.coefficients(jnp.asarray(psi), jnp.asarray(rate), jnp.asarray(psi))
    np.testing.assert_allclose(got, expect, rtol=1e-13)


def test_zero_beta_reduces_to_quasi_steady_with_half_chord_centre():
    # Invariant: with β = 0 and no element, eq. 4/5 forces are QS (K17 eqs. 2–5) with m_j = b*/B = 1/2.
    hm = DianaHysteresis(STATIC, B, rho=RHO, alpha0=A0)
    qs = QuasiSteady(STATIC, B, rho=RHO, alpha0=A0, aero_centre=(0.5, 0.5, 0.5))
    rng = np.random.default_rng(1)
    q, qd = rng.normal(scale=0.02, size=(4, 3)), rng.normal(scale=0.2, size=(4, 3))
    kin = Kinematics(jnp.asarray(q), jnp.asarray(qd), jnp.zeros((4, 3)))
    ws = WindSample.frozen(jnp.full(4, U), jnp.asarray(rng.normal(scale=0.3, size=4)), jnp.zeros(4),
                    jnp.asarray(rng.normal(scale=0.3, size=4)))
    got = eqx.filter_jit(lambda m, k, w: m.forces(m.init(k, w), 0.0, k, w))(hm, kin, ws)
    np.testing.assert_allclose(got, eqx.filter_jit(lambda m, k, w: m.forces(None, 0.0, k, w))(qs, kin, ws), rtol=1e-12)


def test_bad_parameters_raise_naming_the_field():
    with pytest.raises(ValueError, match="beta"):
        DianaHysteresis(STATIC, B, beta=np.zeros((3, 6)))
    with pytest.raises(ValueError, match="beta"):
        DianaHysteresis(STATIC, B, beta=np.full((3, 7), np.nan))
    with pytest.raises(ValueError, match="sharpness"):
        DianaHysteresis(STATIC, B, sharpness=0.0)
    with pytest.raises(ValueError, match="mode"):
        DianaHysteresis(STATIC, B, mode="soft")
    with pytest.raises(ValueError, match="B"):
        DianaHysteresis(STATIC, -1.0)
    with pytest.raises(ValueError, match="element_damping"):
        DianaHysteresis(STATIC, B, element_damping=(0.0, np.inf, 0.0))
    with pytest.raises(ValueError, match="amplitude"):
        HarmonicAngleGust(U, 2.0, 1.0)


def test_smooth_element_is_differentiable_in_threshold_and_damping():
    # jax.grad through the smooth gates equals central finite differences.
    m = model(mode="smooth", sharpness=5.0)
    t = np.linspace(0, 1, 64, endpoint=False)
    psi = A0 + math.radians(2.0) * np.sin(2 * np.pi * t)
    rate = math.radians(2.0) * 2 * np.pi * np.cos(2 * np.pi * t) * 0.1
    peak = np.full_like(psi, A0 + math.radians(2.0))

    def f(th, c):
        mm = DianaHysteresis(STATIC, B, beta=BETA, alpha0=A0, psi_threshold=th, element_damping=c,
                             mode="smooth", sharpness=5.0)
        return jnp.sum(mm.coefficients(psi, rate, peak) ** 2)

    th0, c0 = m.psi_threshold, m.element_damping
    f = jax.jit(f)
    g_th, g_c = jax.jit(jax.grad(f, argnums=(0, 1)))(th0, c0)
    h = 1e-6
    np.testing.assert_allclose(g_th, (f(th0 + h, c0) - f(th0 - h, c0)) / (2 * h), rtol=1e-6)
    e = jnp.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(g_c[2], (f(th0, c0 + h * e) - f(th0, c0 - h * e)) / (2 * h), rtol=1e-6)
    assert abs(float(g_th)) > 0


# ------------------------------------------------------------------------------------------------
# Loops: element, sharp limit, work, linearisation, ψ premise
# ------------------------------------------------------------------------------------------------

VSTAR = 10.0
AMP = math.radians(2.0)


def test_sharp_element_switches_per_d10_and_pumps_the_theoretical_work():
    # Harmonic ψ = α0 + A sin ωt (gust on a fixed deck).  Theory: the element adds
    # ∮ c ψ̇* dψ over ψ̇ < 0 = c (B/U) ∫_{ψ̇<0} ψ̇² dt = c π² A² / V* per cycle when the peak exceeds
    # ψ_threshold, and nothing when it does not.
    m = model()
    on = gust_loop(m, U=U, vstar=VSTAR, amplitude=AMP)
    base = gust_loop(m.without_element(), U=U, vstar=VSTAR, amplitude=AMP)
    np.testing.assert_allclose(on.psi - A0, AMP * np.sin(2 * np.pi * U / (VSTAR * B) * on.t), atol=1e-13)
    dC = np.asarray(on.C - base.C)
    active = np.abs(dC[:, 2]) > 0
    np.testing.assert_array_equal(active, np.asarray(on.rate) < 0)  # only while ψ̇ < 0
    np.testing.assert_allclose(dC[:, 1] / 0.3, dC[:, 2] / 1.5, atol=1e-14)  # c_j ψ̇*, same gate
    work = loop_work(on.psi, dC[:, 2])
    np.testing.assert_allclose(work, 1.5 * math.pi**2 * AMP**2 / VSTAR, rtol=2e-3)
    below = gust_loop(m, U=U, vstar=VSTAR, amplitude=math.radians(1.4))  # peak < threshold (1.5°)
    below0 = gust_loop(m.without_element(), U=U, vstar=VSTAR, amplitude=math.radians(1.4))
    np.testing.assert_array_equal(below.C, below0.C)


def test_smooth_element_converges_to_sharp_element():
    # |g h − H·min(ψ̇*,0)| ≤ |c| (0.2785 δψ̇*/s + |ψ̇*|max e^{−s·margin/δψ}) (max of x σ(−x) is 0.2785).
    sharp = torsional_loop(model(), U=U, vstar=VSTAR, amplitude=AMP)
    errs = []
    margin = float(np.max(sharp.psi) - (A0 + math.radians(1.5)))
    for s in (10.0, 100.0, 1000.0):
        smooth = torsional_loop(model(mode="smooth", sharpness=s), U=U, vstar=VSTAR, amplitude=AMP)
        np.testing.assert_allclose(smooth.psi, sharp.psi, rtol=1e-14)
        err = float(np.max(np.abs(np.asarray(smooth.C - sharp.C)[:, 2])))
        bound = 1.5 * (0.2785 * 0.01 / s
                       + float(np.max(np.abs(sharp.rate))) * math.exp(-s * margin / math.radians(1.0)))
        assert err <= bound * 1.0001
        errs.append(err)
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 5e-6


def test_loop_area_equals_work_integral_and_energy_sign():
    # ∮ C dψ (closed trapezoid) = −shoelace area exactly; = ∫ C ψ̇ dt (time integral) to discretisation
    # error; the same for ∮ M dθ = ∫ M θ̇ dt.  Sign: element on at 2° pumps energy, element off dissipates.
    m = model(mode="smooth", sharpness=20.0)
    for mm, sign in ((m, 1.0), (m.without_element(), -1.0)):
        lp = torsional_loop(mm, U=U, vstar=VSTAR, amplitude=AMP, samples_per_cycle=400)
        W = loop_work(lp.psi, lp.C[:, 2])
        np.testing.assert_allclose(W, -loop_area(lp.psi, lp.C[:, 2]), rtol=1e-12)
        np.testing.assert_allclose(W, time_work(lp.t, lp.C[:, 2], lp.rate * U / B), rtol=2e-3)
        thdot = AMP * 2 * np.pi * U / (VSTAR * B) * np.cos(2 * np.pi * U / (VSTAR * B) * lp.t)
        Wth = loop_work(lp.theta, lp.forces[:, 2])
        np.testing.assert_allclose(Wth, time_work(lp.t, lp.forces[:, 2], thdot), rtol=2e-3)
        assert float(energy_sign(lp.theta, lp.forces[:, 2])) == sign


@pytest.mark.parametrize("vstar", [10.0, 50.0])
def test_small_amplitude_loops_give_the_derived_flutter_derivatives(vstar):
    # Derivation (module docstring of jaxaero.forces.hysteresis): for θ = A sin ωt about ψ_ref,
    # C_M ≈ C0 + a3* θ − a2* (Bθ̇/U) with a2* = −[β_M3 + ½(C_M′ + β_M2)], a3* = C_M′ + β_M2 − ½β_M3 K².
    # Checked against the Fourier projection of the simulated moment over ½ρU²B² and the loop work
    # ∮ C_M dθ = −π A² K a2*.
    m = model(psi_threshold=10.0)
    A = math.radians(0.02)
    lp = torsional_loop(m, U=U, vstar=vstar, amplitude=A, samples_per_cycle=256)
    f = U / (vstar * B)
    K = 2 * math.pi / vstar
    CM = lp.forces[:, 2] / (0.5 * RHO * U**2 * B**2)
    _, a_sin, a_cos = first_harmonic(lp.t, CM, f)
    a2, a3 = torsional_derivatives(m, vstar)
    slope = float(STATIC.derivative(A0)[2])
    np.testing.assert_allclose(a2, -(BETA[2, 2] + 0.5 * (slope + BETA[2, 1])), rtol=1e-14)
    np.testing.assert_allclose(-a_cos / (K * A), a2, rtol=2e-3)
    np.testing.assert_allclose(a_sin / A, a3, rtol=2e-3)
    np.testing.assert_allclose(loop_work(lp.theta, CM), -math.pi * A**2 * K * a2, rtol=2e-3)


def test_loops_from_motion_and_from_gust_with_equal_psi_coincide():
    # D10 premise (Fig. 11): forces depend on ψ only.  The gust that reproduces a torsional motion's ψ
    # on a fixed deck gives the same ψ history and the same coefficient loops (element on, smooth).
    m = model(mode="smooth", sharpness=20.0)
    f = U / (VSTAR * B)
    motion = HarmonicMotion.torsional(f, AMP, 0.0)
    mot = torsional_loop(m, U=U, vstar=VSTAR, amplitude=AMP)
    gst = gust_loop(m, U=U, vstar=VSTAR, amplitude=AMP, wind=MotionEquivalentGust(U, motion, B / 2))
    np.testing.assert_allclose(gst.psi, mot.psi, atol=1e-14)
    np.testing.assert_allclose(gst.rate, mot.rate, atol=1e-13)
    np.testing.assert_allclose(gst.C, mot.C, atol=1e-12)
    assert np.ptp(np.asarray(gst.theta)) == 0.0 and np.ptp(np.asarray(mot.theta)) > 0


def test_every_wind_sample_carries_exact_rates():
    # d/dt of a cos(2πft + φ) = −2πf a sin(2πft + φ) (analytic); no wrapper is needed.
    wind = HarmonicWind.vertical_gust(U, 1.0, 0.7, phase=0.3)
    s = wind.evaluate(0.4)
    a = U * math.tan(math.radians(1.0))
    np.testing.assert_allclose(s.w_dot, -2 * math.pi * 0.7 * a * math.sin(2 * math.pi * 0.7 * 0.4 + 0.3), rtol=1e-14)
    np.testing.assert_allclose(s.u_dot, 0.0, atol=0.0)


def test_turbulent_time_series_gives_the_hysteresis_model_the_exact_rates():
    # A turbulent TimeSeriesWind (random u, w records) in a forced-motion run of the polynomial model
    # (memoryless, so the saved forces are a pure function of t): the forces at t_k must equal the model
    # evaluated by hand with the exact slopes of the linear interpolant, (x_{k+1} − x_k)/dt (numpy,
    # independent of the AD rates) — what the old ``WithRates`` wrapper supplied.  Forgetting the rates
    # (u̇ = ẇ = 0) changes the forces by far more than the tolerance, so the test can fail.
    rng = np.random.default_rng(3)
    n, dt = 401, 0.01
    u, w = rng.normal(scale=0.4, size=n), rng.normal(scale=0.3, size=n)
    wind = TimeSeriesWind(U, dt, u=u, w=w)
    m = model().without_element()
    motion = HarmonicMotion(1.1, jnp.array([0.0, 0.01, 0.02]), mean=(0.0, 0.0, 0.01))
    res = simulate_forced(m, motion, wind, dt=dt, n_steps=n - 1)
    k = np.arange(n - 1)
    kin = jax.vmap(motion.evaluate)(jnp.asarray(k * dt))

    def by_hand(ud, wd):
        z = jnp.zeros(n - 1)
        ws = WindSample(jnp.full(n - 1, U), jnp.asarray(u[:-1]), z, jnp.asarray(w[:-1]),
                        jnp.asarray(ud), z, jnp.asarray(wd))
        return np.asarray(m.forces(m.init(kin, ws), 0.0, kin, ws))

    exact = by_hand(np.diff(u) / dt, np.diff(w) / dt)
    np.testing.assert_allclose(np.asarray(res.forces), exact, rtol=1e-12, atol=1e-12 * np.max(np.abs(exact)))
    s = wind.evaluate(0.155)  # inside [t_15, t_16]
    np.testing.assert_allclose([float(s.u_dot), float(s.w_dot)], [(u[16] - u[15]) / dt, (w[16] - w[15]) / dt],
                               rtol=1e-12)
    frozen = by_hand(np.zeros(n - 1), np.zeros(n - 1))
    assert np.max(np.abs(frozen - exact)) > 1e-3 * np.max(np.abs(exact))


# ------------------------------------------------------------------------------------------------
# Coupled: amplitude-driven instability (D10 §3.2, Figs. 9 and 21)
# ------------------------------------------------------------------------------------------------


@pytest.mark.slow  # long reproduction (≈9 s on 2 cores): `pytest -m slow` in CI (#17)
def test_amplitude_driven_instability_d10_section():
    # D10: U = 7 m/s, θm ≈ 3.5°, harmonic w at 0.7 Hz; w/V = 0.5° → small response, 1° → about ten
    # times larger.  Parameters CHOSEN (diana2010_demonstration), not fitted.  Invariants checked: the
    # linear (tangent) model responds exactly proportionally (ratio 2); the nonlinear model equals it
    # at 0.5° (element never switched on) and jumps by about an order of magnitude at 1°.
    case = load_case("diana2010-section")
    nl, eta_s = diana2010_demonstration(case)
    S = case.structure
    theta_s = float(S.node_displacements(eta_s)[0, 2])
    np.testing.assert_allclose(nl.alpha0 + theta_s, math.radians(3.5), atol=1e-10)
    lin = nl.linearised(U, S.node_displacements(eta_s)[0])
    rms = {}
    angles = jnp.array([0.5, 1.0])
    for name, mod in (("nl", nl), ("lin", lin)):
        run = jax.vmap(lambda ang: simulate(S, mod, HarmonicWind.vertical_gust(U, ang, 0.7), dt=0.01,
                                            n_steps=6000, eta0=eta_s, save_every=5))
        r = run(angles)
        assert np.all(np.asarray(r.status == RESULTS.successful))
        th = np.asarray(r.q[:, -600:, 0, 2]) - theta_s  # last 30 s
        for i, ang in enumerate((0.5, 1.0)):
            rms[name, ang] = float(np.std(th[i]))
    np.testing.assert_allclose(rms["lin", 1.0] / rms["lin", 0.5], 2.0, rtol=5e-3)
    np.testing.assert_allclose(rms["nl", 0.5], rms["lin", 0.5], rtol=0.03)
    ratio = rms["nl", 1.0] / rms["nl", 0.5]
    assert 6.0 < ratio < 20.0, ratio
    assert float(torsional_derivatives(nl, 10.0)[0]) > 0  # a2* > 0: stable at small amplitude
