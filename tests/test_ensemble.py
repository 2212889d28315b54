"""Monte Carlo ensembles with streaming statistics (jaxaero.ensemble).

Reference numbers: the stored trajectory of ``jaxaero.simulate.simulate`` with NumPy statistics and
``scipy.signal.welch`` (independent computation of the streaming accumulators); the frequency-domain
RMS of :mod:`jaxaero.buffeting` (theory for a linear model) within the Monte Carlo confidence interval;
central finite differences with common random numbers for the gradient.
"""

import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.signal

from jaxaero._results import RESULTS, status_name
from jaxaero.aero.static import LinearStaticCoefficients
from jaxaero.buffeting import BuffetingAerodynamics, buffeting_response
from jaxaero.ensemble import member_statistics, run_ensemble, streaming_statistics
from jaxaero.forces.quasi_steady import LinearQuasiSteady
from jaxaero.simulate import simulate
from jaxaero.structure import section_model
from jaxaero.wind import DavenportCoherence, SpectralRepresentation, VonKarmanSpectrum

# K17-like 3-DOF section (docs/reference-values.md#k17: B = 33.15 m, m = 28.71 t/m, I = 2992 t·m²/m,
# 0.401/0.444/0.913 Hz, ζ = 1 %), linear static coefficients (qualitative), LQS with aerodynamic centre at B/4
B = 33.15
STRUCT = section_model(28710.0, 2.992e6, [0.401, 0.444, 0.913], 0.01)
MODEL = LinearQuasiSteady(LinearStaticCoefficients([0.8, -0.2, 0.05], [0.5, 4.0, 1.0]), B, rho=1.225,
                          aero_centre=(0.0, 0.25, 0.25))
SPEC = VonKarmanSpectrum((0.12, 0.10, 0.06), (140.0, 50.0, 56.0))  # K17 §4 (I_v, L_v added)
COH = DavenportCoherence(8.0)


def _gen(duration, dt_wind, f_max=3.0):
    return SpectralRepresentation(SPEC, COH, [0.0], dt=dt_wind, n_samples=int(round(duration / dt_wind)) + 1,
                                  f_max=f_max, components=("u", "w"))


@pytest.mark.slow  # long reproduction (≈9 s on 2 cores): `pytest -m slow` in CI (#17)
def test_streaming_statistics_equal_stored_trajectory_and_scipy_welch():
    # independent: simulate() trajectory → numpy mean/std/max/min and scipy.signal.welch (same defaults)
    dt, n, disc, nper = 0.05, 2200, 200, 256
    gen = _gen(n * dt, dt)
    wind = gen.sample(jax.random.key(0), 40.0)
    st = streaming_statistics(STRUCT, MODEL, wind, dt=dt, n_steps=n, discard_steps=disc, nperseg=nper)
    ref = simulate(STRUCT, MODEL, wind, dt=dt, n_steps=n)
    q = np.asarray(ref.q)[disc:, 0, :]  # (samples, 3)
    np.testing.assert_allclose(np.asarray(st.q_mean)[0], q.mean(axis=0), rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(np.asarray(st.q_std)[0], q.std(axis=0), rtol=1e-9)
    np.testing.assert_allclose(np.asarray(st.q_max)[0], q.max(axis=0), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(st.q_min)[0], q.min(axis=0), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(st.eta_std), np.asarray(ref.eta)[disc:].std(axis=0), rtol=1e-9)
    f, P = scipy.signal.welch(q, fs=1 / dt, nperseg=nper, axis=0)
    np.testing.assert_allclose(np.asarray(st.q_psd)[0], P.T, rtol=1e-8, atol=1e-12 * P.max())
    assert status_name(st.status) == "successful" and int(st.count) == n - disc


@pytest.mark.slow  # long reproduction (≈8 s on 2 cores): `pytest -m slow` in CI (#17)
def test_ensemble_rms_equals_frequency_domain_rms_section():
    # acceptance: linear model (LQS, unit admittance): ensemble σ of every DOF = frequency-domain σ within
    # the Monte Carlo interval, |σ_MC − σ_FD| ≤ 3.5 SE (SE from the spread of the members' σ², delta
    # method).  Wind sampled at dt/2 so the RK4 half-step stages read exact field values.
    U, dt, T, disc = 40.0, 0.05, 600.0, 1200
    gen = _gen(T + disc * dt, dt / 2)
    res = run_ensemble(STRUCT, MODEL, gen, [U], 64, seed=11, dt=dt, discard_steps=disc, nperseg=1024,
                       chunk_size=64, devices=None)
    sigma, half = res.q_std(z=3.5)
    fd = buffeting_response(STRUCT, BuffetingAerodynamics(MODEL, B), U, SPEC, f_max=gen.f_max, f_min=1e-3)
    err = np.abs(sigma[0, 0] - np.asarray(fd.node_std)[0])
    assert np.all(err <= half[0, 0]), (sigma, np.asarray(fd.node_std), half)
    assert np.all(half[0, 0] / sigma[0, 0] < 0.05)  # the interval is informative (< 5 %)
    assert res.status_counts()[0]["successful"] == 64


def test_streamed_ensemble_rms_equals_frequency_domain_rms_section():
    # acceptance for the in-scan generator (jaxaero.wind.streaming): the same linear case as above with the
    # turbulence generated in blocks inside the scan (samples at dt/2, 80 s FIR filter whose realised
    # spectrum is within 2.5 % of the target, tests/test_streaming_wind.py): ensemble σ = frequency-domain σ
    # within 3.5 SE.  A Gaussian field's member σ² spread more than those of the spectral representation
    # (exactly ergodic over its period), so the interval is wider for the same members: ≤ 10 % here (measured
    # 4 % for y, z and 8.5 % for the narrow-band torsion with 32 members × 400 s)
    from jaxaero.wind.streaming import StreamingTurbulence

    U, dt, T, disc = 40.0, 0.05, 400.0, 1024
    gen = StreamingTurbulence(SPEC, COH, [0.0], dt=dt / 2, f_max=3.0, filter_seconds=80.0, components=("u", "w"))
    res = run_ensemble(STRUCT, MODEL, gen, [U], 32, seed=11, dt=dt, n_steps=int(T / dt) + disc, discard_steps=disc,
                       nperseg=1024, chunk_size=32, devices=None)
    sigma, half = res.q_std(z=3.5)
    fd = buffeting_response(STRUCT, BuffetingAerodynamics(MODEL, B), U, SPEC, f_max=gen.f_max, f_min=1e-3)
    err = np.abs(sigma[0, 0] - np.asarray(fd.node_std)[0])
    assert np.all(err <= half[0, 0]), (sigma, np.asarray(fd.node_std), half)
    assert np.all(half[0, 0] / sigma[0, 0] < 0.10)
    assert res.status_counts()[0]["successful"] == 32


@pytest.mark.slow  # long reproduction (≈9 s on 2 cores): `pytest -m slow` in CI (#17)
def test_gradient_of_ensemble_rms_matches_finite_differences_crn():
    # jax.grad of the ensemble-mean σ_θ² through the scan w.r.t. the torsional frequency vs central
    # differences with the same keys (common random numbers)
    dt, n, disc = 0.05, 800, 200
    gen = _gen(n * dt, dt)
    keys = jax.random.split(jax.random.key(5), 3)

    def mean_var(f_theta):
        st = section_model(28710.0, 2.992e6, jnp.stack([0.401, 0.444, f_theta]), 0.01)
        stats = jax.vmap(lambda k: member_statistics(st, MODEL, gen, k, 40.0, n_steps=n, discard_steps=disc,
                                                     nperseg=256))(keys)
        return jnp.mean(stats.q_std[:, 0, 2] ** 2)

    g = float(jax.jit(jax.grad(mean_var))(0.913))
    h = 1e-5
    f = jax.jit(mean_var)
    fd = (float(f(0.913 + h)) - float(f(0.913 - h))) / (2 * h)
    assert g == pytest.approx(fd, rel=1e-4)


@pytest.mark.slow  # long reproduction (≈7 s on 2 cores): `pytest -m slow` in CI (#17)
def test_per_member_status_and_chunking():
    # torsional divergence of LQS above U_div = sqrt(k_θ/(½ρB²C_M′)) ≈ 382 m/s (theory): the members at
    # 500 m/s diverge, those at 40 m/s are untouched and finite; results do not depend on chunking/padding
    gen = _gen(30.0, 0.05)
    kw = dict(seed=0, discard_steps=0, nperseg=128, chunk_size=4, devices=None)
    res = run_ensemble(STRUCT, MODEL, gen, [40.0, 500.0], 3, **kw)  # 6 members: chunks of 4 and 2 (+2 pad)
    st = res.status_names()
    assert (st[0] == "successful").all() and (st[1] == "diverged").all()
    assert res.ok.tolist() == [[True] * 3, [False] * 3]
    assert np.asarray(res.stats.status == RESULTS.diverged)[1].all()
    assert np.isfinite(np.asarray(res.stats.q_std)).all()
    alone = run_ensemble(STRUCT, MODEL, gen, [40.0], 3, **kw)  # 3 members: one chunk (+1 pad)
    np.testing.assert_allclose(np.asarray(res.stats.q_std)[0], np.asarray(alone.stats.q_std)[0], rtol=1e-12)
    assert np.asarray(alone.stats.q_std).shape == (1, 3, 1, 3)
    sigma, _ = res.q_std()
    assert np.isnan(sigma[1]).all() and np.isfinite(sigma[0]).all()
    assert res.status_counts()[1] == {"successful": 0, "diverged": 3, "nonfinite": 0, "out_of_range": 0}
    with pytest.raises(ValueError, match="not every member succeeded"):
        run_ensemble(STRUCT, MODEL, gen, [40.0, 500.0], 3, throw=True, **kw)


def test_ensemble_bad_input():
    gen = _gen(30.0, 0.05)
    with pytest.raises(ValueError, match="n_samples must be an int >= 1"):
        run_ensemble(STRUCT, MODEL, gen, [30.0], 0)
    with pytest.raises(ValueError, match="mean speeds must be finite and > 0"):
        run_ensemble(STRUCT, MODEL, gen, [0.0], 2)
    wind = gen.sample(jax.random.key(0), 30.0)
    with pytest.raises(ValueError, match="nperseg must be even"):
        streaming_statistics(STRUCT, MODEL, wind, dt=0.05, n_steps=500, nperseg=255)
    with pytest.raises(ValueError, match="shorter than one Welch segment"):
        streaming_statistics(STRUCT, MODEL, wind, dt=0.05, n_steps=500, discard_steps=400, nperseg=256)
    with pytest.raises(ValueError, match="record covers"):
        streaming_statistics(STRUCT, MODEL, wind, dt=0.05, n_steps=700, nperseg=256)


_SHARD_SCRIPT = textwrap.dedent(
    """
    import jax
    jax.config.update("jax_enable_x64", True)
    import numpy as np
    from jaxaero.aero.static import LinearStaticCoefficients
    from jaxaero.ensemble import run_ensemble
    from jaxaero.forces.quasi_steady import LinearQuasiSteady
    from jaxaero.structure import section_model
    from jaxaero.wind import DavenportCoherence, SpectralRepresentation, VonKarmanSpectrum
    assert len(jax.devices()) == 4, jax.devices()
    st = section_model(28710.0, 2.992e6, [0.401, 0.444, 0.913], 0.01)
    m = LinearQuasiSteady(LinearStaticCoefficients([0.8, -0.2, 0.05], [0.5, 4.0, 1.0]), 33.15)
    gen = SpectralRepresentation(VonKarmanSpectrum((0.12, 0.1, 0.06), (140.0, 50.0, 56.0)), DavenportCoherence(8.0),
                                 [0.0], dt=0.05, n_samples=401, f_max=3.0, components=("u", "w"))
    a = run_ensemble(st, m, gen, [30.0, 40.0], 3, seed=1, nperseg=64, chunk_size=4, devices="all")
    b = run_ensemble(st, m, gen, [30.0, 40.0], 3, seed=1, nperseg=64, chunk_size=4, devices=None)
    np.testing.assert_allclose(np.asarray(a.stats.q_std), np.asarray(b.stats.q_std), rtol=1e-10)
    print("SHARDED-OK", len(jax.devices()))
    """
)


@pytest.mark.slow  # long reproduction (≈11 s on 2 cores): `pytest -m slow` in CI (#17)
def test_sharded_ensemble_over_four_host_devices():
    # the same ensemble sharded over 4 (virtual CPU) devices equals the single-device result
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4", JAX_PLATFORMS="cpu")
    out = subprocess.run([sys.executable, "-c", _SHARD_SCRIPT], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "SHARDED-OK 4" in out.stdout


@pytest.mark.slow  # long reproduction (≈18 s on 2 cores): `pytest -m slow` in CI (#17)
def test_ensemble_rms_equals_frequency_domain_rms_span_model():
    # acceptance (multimode span case): a simply supported 400 m girder, 9 nodes, sine modes in y, z, θ
    # (the K17-like section properties), Davenport coherence along the span. Linear LQS model: the
    # ensemble σ at quarter- and mid-span equals the frequency-domain σ within the MC interval (3.5 SE).
    from jaxaero.structure import span_model

    L, n_nodes = 400.0, 9
    x = np.linspace(0.0, L, n_nodes)
    shapes = np.zeros((n_nodes, 3, 3))
    for k in range(3):
        shapes[:, k, k] = np.sin(np.pi * x / L)
    gm = np.array([28710.0, 28710.0, 2.992e6]) * L / 2  # generalised masses ∫ m sin² = mL/2
    span = span_model(gm, [0.401, 0.444, 0.913], 0.01, shapes, x)
    U, dt, T, disc = 40.0, 0.05, 600.0, 1200
    gen = SpectralRepresentation(SPEC, COH, x, dt=dt / 2, n_samples=int(round((T + disc * dt) / (dt / 2))) + 1,
                                 f_max=1.5, components=("u", "w"))
    res = run_ensemble(span, MODEL, gen, [U], 32, seed=3, dt=dt, discard_steps=disc, nperseg=1024,
                       chunk_size=32, devices=None)
    sigma, half = res.q_std(z=3.5)
    fd = buffeting_response(span, BuffetingAerodynamics(MODEL, B), U, SPEC, COH, node_coordinates=x,
                            f_max=gen.f_max, f_min=1e-3)
    fd_std = np.asarray(fd.node_std)
    for node in (2, 4):
        err = np.abs(sigma[0, node] - fd_std[node])
        assert np.all(err <= half[0, node]), (node, sigma[0, node], fd_std[node], half[0, node])
        assert np.all(half[0, node] / sigma[0, node] < 0.08)
    assert res.status_counts()[0]["successful"] == 32


# ------------------------------------------------------------------------------------------------
# The exact affine step of a linear time-invariant model (jaxaero.linear_step, issue #17 item 3)
# ------------------------------------------------------------------------------------------------


def _streamed(dt_w):
    from jaxaero.wind.streaming import StreamingTurbulence

    return StreamingTurbulence(SPEC, COH, [0.0], dt=dt_w, f_max=2.0, filter_seconds=40.0, components=("u", "w"))


def _fields(res):
    s = res.stats
    return {k: np.asarray(getattr(s, k)) for k in ("q_mean", "q_std", "q_max", "q_min", "eta_std", "q_psd")}


def _compare_paths(dt_w, n, disc):
    g = _streamed(dt_w)
    kw = dict(seed=4, dt=0.05, n_steps=n, discard_steps=disc, nperseg=128, chunk_size=3, devices=None,
              block_steps=8)
    a = run_ensemble(STRUCT, MODEL, g, [40.0, 55.0], 3, linear_step=False, **kw)
    b = run_ensemble(STRUCT, MODEL, g, [40.0, 55.0], 3, **kw)  # automatic: LQS is linear, time invariant
    fa, fb = _fields(a), _fields(b)
    for k in fa:
        assert np.abs(fb[k] - fa[k]).max() <= 1e-10 * np.abs(fa[k]).max(), k
    assert (a.status_names() == "successful").all() and (b.status_names() == "successful").all()


@pytest.mark.slow  # ≥ 15 s under load (compilation-bound); CI runs it in the slow pass
def test_linear_step_reproduces_the_generic_rk4_ensemble():
    # independent: the generic RK4 step (stage-by-stage force evaluation) on the same keys.  Wind sampled
    # every 2 steps (two phases of the map); blocks of 8 steps with remainders (discard tail, rest)
    _compare_paths(0.1, 1000, 70 * 2)


@pytest.mark.slow  # two more compilations (≈15 s on 2 cores): `pytest -m slow` in CI (#17)
def test_linear_step_reproduces_the_generic_step_with_wind_finer_than_the_step():
    # as above with the wind sampled twice per step (r = 2: the map reads three samples per step)
    _compare_paths(0.025, 900, 77)


@pytest.mark.slow  # four compilations (≈20 s on 2 cores): `pytest -m slow` in CI (#17)
def test_linear_step_statuses_equal_the_generic_step():
    # torsional divergence above ≈ 382 m/s (test_per_member_status_and_chunking): the same status and the
    # same diverged step per member, the frozen state's statistics finite and equal
    g = _streamed(0.1)
    kw = dict(seed=0, dt=0.05, n_steps=800, nperseg=128, chunk_size=4, devices=None)
    a = run_ensemble(STRUCT, MODEL, g, [40.0, 500.0], 3, linear_step=False, **kw)
    b = run_ensemble(STRUCT, MODEL, g, [40.0, 500.0], 3, linear_step=True, block_steps=16, **kw)
    assert (a.status_names()[1] == "diverged").all()
    np.testing.assert_array_equal(a.status_names(), b.status_names())
    np.testing.assert_array_equal(np.asarray(a.stats.diverged_step), np.asarray(b.stats.diverged_step))
    np.testing.assert_allclose(np.asarray(b.stats.q_std), np.asarray(a.stats.q_std), rtol=1e-10)
    # a non-finite initial state: ``nonfinite`` at step 0 in both
    from jaxaero.linear_step import checked_map

    amap, err = checked_map(STRUCT, MODEL, jnp.asarray(40.0), 0.05, g.dt, g.components, 1, (50.0, 1.0),
                            jax.random.key(0))
    assert float(err) <= 1e-9
    wind = g.stream(jax.random.key(1), 40.0)
    eta0 = jnp.array([jnp.nan, 0.0, 0.0])
    kw2 = dict(dt=0.05, n_steps=256, nperseg=128, eta0=eta0)
    ref = streaming_statistics(STRUCT, MODEL, wind, **kw2)
    got = streaming_statistics(STRUCT, MODEL, wind, step_map=amap, block_steps=8, **kw2)
    assert status_name(ref.status) == status_name(got.status) == "nonfinite"
    assert int(ref.diverged_step) == int(got.diverged_step) == 0


def test_linear_step_is_never_used_where_it_is_not_exact():
    from jaxaero.aero.static import PolynomialStaticCoefficients
    from jaxaero.forces.base import AbstractLinearForceModel
    from jaxaero.forces.quasi_steady import QuasiSteady
    from jaxaero.linear_step import affine_eligible

    class _TimeVarying(AbstractLinearForceModel):
        """Linear in the state, but with a force that varies in time (a read record): not time invariant."""

        base: LinearQuasiSteady

        def forces(self, state, t, kin, wind):
            return self.base.forces(state, t, kin, wind) + jnp.zeros_like(kin.q).at[..., 1].set(1e3 * jnp.sin(0.5 * t))

        def state_space(self, U):
            return self.base.state_space(U)

    qs = QuasiSteady(PolynomialStaticCoefficients(jnp.asarray([[0.7, 0.2, 3.0], [-0.2, 4.5, -5.0],
                                                               [0.05, 1.1, -2.0]])), B, 1.225)
    g = _streamed(0.1)
    tv = _TimeVarying(MODEL)
    assert affine_eligible(MODEL) and not affine_eligible(qs) and affine_eligible(tv)  # typed rule
    kw = dict(seed=1, dt=0.05, n_steps=300, nperseg=128, chunk_size=2, devices=None)
    with pytest.raises(ValueError, match="linear_step=True but QuasiSteady is not a linear"):
        run_ensemble(STRUCT, qs, g, [40.0], 2, linear_step=True, **kw)
    with pytest.raises(ValueError, match="does not reproduce its generic step"):  # the numerical rule
        run_ensemble(STRUCT, tv, g, [40.0], 2, linear_step=True, **kw)
    with pytest.raises(ValueError, match="not a StreamingTurbulence"):
        run_ensemble(STRUCT, MODEL, _gen(30.0, 0.05), [40.0], 2, linear_step=True, seed=0, nperseg=128,
                     devices=None)
    # automatic: the time-varying model falls back to the generic step (the same numbers as linear_step=False)
    auto = run_ensemble(STRUCT, tv, g, [40.0], 2, **kw)
    gen = run_ensemble(STRUCT, tv, g, [40.0], 2, linear_step=False, **kw)
    np.testing.assert_array_equal(np.asarray(auto.stats.q_std), np.asarray(gen.stats.q_std))
