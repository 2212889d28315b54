"""D10 identification through the simulator vs the closed-form/profile loop fit, and checkpointed scans.

References: (i) checkpointing re-orders no arithmetic of the forward pass, so values and gradients must
equal the unchecked run to round-off; (ii) the two D10 routes — ``identification.loops.fit_loops``
(closed-form β, c_j profiled over ψ_threshold, then refined) and ``fit_through_simulator`` (forces
through the ``lax.scan``) — read the *same* samples (``identification.d10.record_loop``), so on
noise-free data both must return the generating parameters and hence each other (issue #13: ≤ 1e-6),
and on noisy data two consistent estimators of the same quantities from the same data must agree
within the stated uncertainty.
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hysteresis_fixtures import A0, BETA, RHO, STATIC, B

from identification.d10 import gust_record, record_loop, records_to_loops, torsional_record
from identification.loops import fit_loops, prepare_loops
from identification.simulator import ForcedMotionRecord, fit_through_simulator
from identification.transforms import Bounded, Free
from jaxaero.aero.static import LinearStaticCoefficients
from jaxaero.forces.hysteresis import DianaHysteresis
from jaxaero.forces.quasi_steady import LinearQuasiSteady
from jaxaero.motion import HarmonicMotion
from jaxaero.simulate import simulate, simulate_forced
from jaxaero.structure import section_model
from jaxaero.wind.deterministic import SteadyWind

THRESHOLD = A0 + math.radians(2.0)
C_J = np.array([0.05, 0.2, 0.3])  # element damping c_j (D, L, M)
F_HZ = 1.0  # one test frequency: V* = U/(fB) set by the speed, so all records share dt and stack (vmap)
SPC = 60  # samples per cycle
TORSIONAL = [(4.0, 1.5), (8.0, 3.0), (12.0, 4.0), (20.0, 2.5)]  # (V*, amplitude deg)
GUST = [(5.0, 2.5), (10.0, 3.5), (16.0, 1.5), (25.0, 3.0)]


def d10(beta=BETA, threshold=THRESHOLD, c=C_J):
    return DianaHysteresis(STATIC, B, beta=beta, psi_threshold=threshold, element_damping=c, rho=RHO, alpha0=A0,
                           mode="smooth", sharpness=5.0)


def records(model, cases, make):
    return [make(model, U=v * F_HZ * B, vstar=v, amplitude=math.radians(a), samples_per_cycle=SPC) for v, a in cases]


PARAMS = {"beta": Free(), "psi_threshold": Bounded(A0, A0 + 0.1), "element_damping": Free()}  # as fit_loops: 25
START = dict(beta=BETA * 1.2 + 0.01, threshold=A0 + math.radians(1.5), c=np.array([0.03, 0.15, 0.2]))


# --------------------------------------------------------------------------------------------------
# Checkpointing


def test_checkpointed_forced_run_equals_unchecked_run_and_its_gradient():
    """D10 forced motion, n = 500 steps saved every 5, chunks of 35 steps (14 chunks + a tail of 10):
    forces equal to 1e-14 and parameter gradients to 1e-12 relative."""
    model = d10()
    motion = HarmonicMotion.torsional(F_HZ, math.radians(3.0))
    wind = SteadyWind(8.0)

    def run(m, ck, save):
        return simulate_forced(m, motion, wind, dt=0.02, n_steps=500, save_every=save, checkpoint=ck)

    def loss(p, ck, save):
        m = eqx.tree_at(lambda x: (x.beta, x.element_damping, x.psi_threshold), model, p)
        return jnp.sum(run(m, ck, save).forces ** 2)

    p = (model.beta, model.element_damping, model.psi_threshold)
    grad = jax.jit(jax.grad(loss), static_argnums=(1, 2))
    ref, g_ref = run(model, None, 5), grad(p, None, 5)
    res, g = run(model, 35, 5), grad(p, 35, 5)
    np.testing.assert_allclose(res.forces, ref.forces, rtol=1e-14, atol=0)
    np.testing.assert_array_equal(res.t, ref.t)
    for a, b in zip(g, g_ref):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * float(jnp.max(jnp.abs(b))))
    with pytest.raises(ValueError, match="checkpoint must be None or a positive int multiple of save_every=5"):
        run(model, 7, 5)


@pytest.mark.slow  # long reproduction (≈7 s on 2 cores): `pytest -m slow` in CI (#17)
def test_checkpointed_coupled_run_equals_unchecked_run_and_its_gradient():
    """Coupled 2-DOF LQS section, 100 steps, chunks of 30 (3 + tail of 10): response and the gradient
    of a response loss with respect to the lift/moment slopes and the damping ratios."""
    st = section_model(22740.0, 2.47e6, [0.10, 0.278], [0.005, 0.005], dofs="zt")
    coef = LinearStaticCoefficients([0.0, 0.0, 0.0], [0.0, 2 * np.pi, np.pi / 2])
    model = LinearQuasiSteady(coef, 31.0, rho=1.25)
    e0 = jnp.array([0.3, 0.01])

    def loss(p, ck):
        s = eqx.tree_at(lambda x: x.damping_ratio, st, p[0])
        m = eqx.tree_at(lambda x: x.coefficients.slopes, model, p[1])
        r = simulate(s, m, SteadyWind(12.0), dt=0.1, n_steps=100, eta0=e0, checkpoint=ck)
        return jnp.sum(r.q**2), r.q

    p = (st.damping_ratio, model.coefficients.slopes)
    vg = jax.jit(jax.value_and_grad(loss, has_aux=True), static_argnums=1)
    (l0, q0), g0 = vg(p, None)
    (l1, q1), g1 = vg(p, 30)
    np.testing.assert_allclose(q1, q0, rtol=1e-14, atol=1e-16)
    for a, b in zip(g1, g0):
        np.testing.assert_allclose(a, b, rtol=1e-12)


@pytest.mark.slow  # long reproduction (≈12 s on 2 cores): `pytest -m slow` in CI (#17)
def test_checkpointed_streaming_statistics_equal_unchecked_and_their_gradient():
    """Ensemble member statistics (jaxaero.ensemble.streaming_statistics): each Welch half-segment
    block under jax.checkpoint; σ, PSD and the gradient of the θ-PSD area ∫S_θθ with respect to the
    damping ratios equal the unchecked run to round-off.  (Not d σ/d ζ: σ = √(m2/n) of the identically
    zero y channel of this z–θ section has an infinite derivative, whose 0·∞ turns the whole reverse
    pass into NaN — a limitation of ensemble.py's statistics, with or without checkpointing.)"""
    from jaxaero.ensemble import streaming_statistics

    coef = LinearStaticCoefficients([0.0, 0.0, 0.0], [0.0, 2 * np.pi, np.pi / 2])
    model = LinearQuasiSteady(coef, 31.0, rho=1.25)

    def stats(zeta, ck):
        st = section_model(22740.0, 2.47e6, [0.10, 0.278], zeta, dofs="zt")
        return streaming_statistics(st, model, SteadyWind(12.0), dt=0.1, n_steps=330, discard_steps=40,
                                    nperseg=64, eta0=jnp.array([0.3, 0.01]), checkpoint=ck)

    zeta = jnp.array([0.005, 0.005])
    f = jax.jit(lambda z, ck: (stats(z, ck).q_std[0, 2], stats(z, ck).q_psd), static_argnums=1)
    g = jax.jit(jax.grad(lambda z, ck: jnp.sum(stats(z, ck).q_psd[0, 2])), static_argnums=1)
    (s0, p0), (s1, p1) = f(zeta, False), f(zeta, True)
    np.testing.assert_allclose(s1, s0, rtol=1e-14)
    np.testing.assert_allclose(p1, p0, rtol=1e-13, atol=1e-16 * float(jnp.max(p0)))
    g0, g1 = g(zeta, False), g(zeta, True)
    assert bool(jnp.all(jnp.isfinite(g0)))
    np.testing.assert_allclose(g1, g0, rtol=1e-12)
    assert bool(g0[1] < 0)  # more torsional damping, less free-decay θ energy (physical sign)


def test_record_checkpoint_is_passed_to_the_simulator():
    rec = torsional_record(d10(), U=8.0, vstar=8.0, amplitude=0.05, samples_per_cycle=SPC, checkpoint=20)
    assert rec.checkpoint == 20
    plain = ForcedMotionRecord(rec.motion, rec.wind, rec.forces, dt=rec.dt, discard=rec.discard)
    np.testing.assert_allclose(rec.predict(d10())[0], plain.predict(d10())[0], rtol=1e-14, atol=0)
    np.testing.assert_allclose(rec.predict(d10())[0], rec.forces, rtol=1e-14, atol=0)  # same model, same run
    with pytest.raises(ValueError, match=r"ForcedMotionRecord 'x'\.checkpoint: must be None or a positive int"):
        ForcedMotionRecord(rec.motion, rec.wind, rec.forces, dt=rec.dt, substeps=2, checkpoint=3, name="x")


# --------------------------------------------------------------------------------------------------
# D10 through the simulator vs the closed-form/profile loop fit


def test_record_loop_inverts_the_force_model():
    """Coefficients recovered from simulated forces equal the model's eq.-5 coefficients at the loop's
    (ψ, ψ̇*, ψ_peak) — the loop route then sees exactly what the simulator produced."""
    model = d10()
    rec = gust_record(model, U=10.0, vstar=10.0, amplitude=math.radians(3.5), samples_per_cycle=SPC)
    lp = record_loop(rec, model)
    assert lp.vstar == pytest.approx(10.0, rel=1e-14) and lp.U == pytest.approx(10.0)
    data = prepare_loops([lp], B=B)
    np.testing.assert_allclose(np.asarray(data.C), np.asarray(model.coefficients(data.psi, data.rate, data.peak)),
                               rtol=1e-12, atol=1e-14)
    # ψ − α0 = A sin ωt exactly for the harmonic-angle gust on a still deck
    t = lp.t + rec.discard * rec.dt
    np.testing.assert_allclose(lp.psi - A0, math.radians(3.5) * np.sin(2 * np.pi * F_HZ * t), atol=1e-14)


@pytest.mark.slow  # long reproduction (≈15 s on 2 cores): `pytest -m slow` in CI (#17)
def test_noise_free_simulator_fit_equals_closed_form_profile_fit():
    """Torsional forced-motion and vertical-gust loops (D10 Figs. 7–9 kind), 8 records in one fit by
    each route (one vmapped group): β (3 × 7), c_D, c_L, c_M and ψ_threshold.  Both recover the truth,
    hence each other, ≤ 1e-6."""
    truth = d10()
    recs = records(truth, TORSIONAL, torsional_record) + records(truth, GUST, gust_record)
    loops = fit_loops(prepare_loops(records_to_loops(recs, truth), B=B), STATIC, B=B, psi_ref=A0, sharpness=5.0)
    assert bool(loops.converged)
    fit = fit_through_simulator(d10(**START), recs, PARAMS)
    assert fit.ok and fit.rank == fit.n_free == 25
    scale = np.maximum(np.abs(BETA), 1e-3)
    for est_beta, est_c, est_th in ((fit.values["beta"], fit.values["element_damping"], fit.values["psi_threshold"]),
                                    (np.asarray(loops.beta), np.asarray(loops.element_damping),
                                     np.asarray(loops.psi_threshold))):
        assert np.max(np.abs(est_beta - BETA) / scale) < 1e-6
        np.testing.assert_allclose(est_c, C_J, rtol=1e-6)
        np.testing.assert_allclose(est_th, THRESHOLD, rtol=1e-6)
    assert np.max(np.abs(fit.values["beta"] - np.asarray(loops.beta)) / scale) < 1e-6
    np.testing.assert_allclose(fit.values["element_damping"], np.asarray(loops.element_damping), rtol=1e-6)
    np.testing.assert_allclose(fit.values["psi_threshold"], float(loops.psi_threshold), rtol=1e-6)


@pytest.mark.slow  # long reproduction (≈14 s on 2 cores): `pytest -m slow` in CI (#17)
def test_noisy_simulator_fit_agrees_with_loop_fit_within_uncertainty():
    """Same noisy samples to both routes (white noise of 1 % of the coefficient scale, added to the
    measured forces at the matching force scale ½ρU²B·σ_C of each record, so both residuals weight the
    samples alike).  Two consistent estimators of the same data: their difference must lie well inside
    the stated standard deviations (|Δ| < 0.05 sd for every parameter: the two residuals differ only by
    U_T²/U² − 1 ~ 1e-3 within a loop), the stated sds must agree (1 %),
    and the truth lies inside 4 sd of each (a 4σ event: p < 1e-4 per parameter)."""
    truth = d10()
    clean = records(truth, TORSIONAL, torsional_record) + records(truth, GUST, gust_record)
    sigma_c = 0.01 * float(np.std(np.concatenate([np.asarray(record_loop(r, truth).C) for r in clean])))
    rng = np.random.default_rng(7)
    recs = []
    for r in clean:
        U = float(r.wind.U)
        q = 0.5 * RHO * U**2 * B
        s = sigma_c * q * np.array([1.0, 1.0, B])
        noisy = np.asarray(r.forces) + s * rng.standard_normal(r.forces.shape)
        recs.append(ForcedMotionRecord(r.motion, r.wind, noisy, dt=r.dt, discard=r.discard, sigma=s, name=r.name))
    loops = fit_loops(prepare_loops(records_to_loops(recs, truth), B=B), STATIC, B=B, psi_ref=A0, sharpness=5.0,
                      sigma=np.full(3, sigma_c))
    fit = fit_through_simulator(d10(**START), recs, PARAMS)
    assert fit.ok and bool(loops.converged)
    sim = np.concatenate([fit.values["beta"].ravel(), fit.values["element_damping"], [fit.values["psi_threshold"]]])
    sim_sd = np.concatenate([fit.std["beta"].ravel(), fit.std["element_damping"], [fit.std["psi_threshold"]]])
    lf = np.concatenate([np.asarray(loops.beta).ravel(), np.asarray(loops.element_damping),
                         [float(loops.psi_threshold)]])
    lf_sd = np.concatenate([np.asarray(loops.beta_sd).ravel(), np.asarray(loops.element_damping_sd),
                            [float(loops.psi_threshold_sd)]])
    true = np.concatenate([BETA.ravel(), C_J, [THRESHOLD]])
    print("max |sim - loops|/sd", np.max(np.abs(sim - lf) / sim_sd), "sd ratio", np.min(sim_sd / lf_sd),
          np.max(sim_sd / lf_sd), "max |z| sim", np.max(np.abs(sim - true) / sim_sd))
    assert np.all(np.abs(sim - lf) < 0.05 * sim_sd)  # measured: 0.0035 sd
    np.testing.assert_allclose(sim_sd, lf_sd, rtol=0.01)  # measured: 4e-4
    assert np.all(np.abs(sim - true) < 4 * sim_sd) and np.all(np.abs(lf - true) < 4 * lf_sd)
