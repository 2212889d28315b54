"""Guards of the time-domain driver (issue #15 items 3, 4 and 6): run/record checks before compiling,
outputs of a failed sample frozen like its state, and numerical vs physical divergence."""

import math
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxaero.simulate as sim
from jaxaero._results import RESULTS, status_name
from jaxaero.aero.static import PolynomialStaticCoefficients
from jaxaero.forces.base import NoAerodynamicForces
from jaxaero.forces.quasi_steady import LinearQuasiSteady, QuasiSteady
from jaxaero.io import load_case, result_summary
from jaxaero.simulate import MAX_STEPS, record_bytes, simulate, step_stability
from jaxaero.structure import section_model
from jaxaero.wind import SteadyWind, TimeSeriesWind

RHO, B = 1.22, 1.0
STRUCT = section_model(mass=[68.0, 68.0], inertia=8.3, frequency_hz=[0.74, 1.09, 0.99],
                       damping_ratio=[0.0023, 0.0094, 0.0030], dofs="yzt", span=1.0)
COEFFS = PolynomialStaticCoefficients(jnp.array([[0.9, 0.0, 2.0], [0.1, 4.0, -20.0], [0.03, 1.0, -5.0]]))
QS = QuasiSteady(COEFFS, B, RHO, alpha0=0.02, aero_centre=(0.0, 0.25, 0.1))
# torsional galloping-type instability: C_M' m_M > 0 gives negative aerodynamic damping (test_simulate)
UNSTABLE = LinearQuasiSteady(COEFFS, B, RHO, alpha0=0.0, aero_centre=(0.0, 0.25, 2.0))


@pytest.fixture
def no_compile(monkeypatch):
    """Fail if the compiled driver is reached: the guards must refuse before compiling."""
    def refuse(*a, **k):
        raise AssertionError("the run was compiled although a guard should have refused it")

    monkeypatch.setattr(sim, "_simulate", refuse)


# ------------------------------------------------------------------------------------------------
# Item 3: memory and step-count guards, dt / n_steps / save_every validation
# ------------------------------------------------------------------------------------------------


def test_record_bytes_is_the_size_of_the_saved_arrays():
    # independent count: the nbytes of t, eta, eta_dot, q and forces of an actual run
    res = simulate(STRUCT, QS, SteadyWind(3.0), dt=0.01, n_steps=200, save_every=4)
    saved = sum(np.asarray(a).nbytes for a in (res.t, res.eta, res.eta_dot, res.q, res.forces))
    assert record_bytes(STRUCT, 200, 4) == saved == 50 * (1 + 2 * 3 + 6 * 1) * 8
    assert record_bytes(STRUCT, 200, 4, batch=10) == 10 * saved


def test_huge_record_is_refused_before_compiling_with_the_amount(no_compile):
    # 2e8 steps of a 3-mode section: 2e8 x 13 values x 8 bytes = 20.8 GB (issue #15's example)
    with pytest.raises(ValueError, match=r"20\.8 GB, more than max_record_bytes = 1 GB.*save_every.*streaming"):
        simulate(STRUCT, QS, SteadyWind(3.0), dt=0.01, n_steps=2 * 10**8, max_record_bytes=1e9)
    # a vmapped batch: the guard multiplies by the declared batch size
    with pytest.raises(ValueError, match=r"x 100 members would need 1\.04 GB"):
        simulate(STRUCT, QS, SteadyWind(3.0), dt=0.01, n_steps=10**5, max_record_bytes=1e9, batch=100)


def test_default_record_limit_is_half_the_available_memory(monkeypatch, no_compile):
    monkeypatch.setattr(sim, "available_memory_bytes", lambda device=None: 2 * 10**9)
    # 10^7 steps x 104 bytes = 1.04 GB > 50 % of 2 GB
    with pytest.raises(ValueError, match=r"1\.04 GB, more than 50% of the available memory \(2 GB\) = 1 GB"):
        simulate(STRUCT, QS, SteadyWind(3.0), dt=0.01, n_steps=10**7)
    assert sim.available_memory_bytes() == 2 * 10**9
    # save_every shrinks the record below the limit: the guard passes (then the monkeypatched compile)
    with pytest.raises(AssertionError, match="compiled"):
        simulate(STRUCT, QS, SteadyWind(3.0), dt=0.01, n_steps=10**7, save_every=10)


class _FakeDevice:
    def __init__(self, platform, stats):
        self.platform, self._stats = platform, stats

    def memory_stats(self):
        return self._stats


def test_available_memory_of_host_and_accelerator():
    # host: positive and at most the physical memory (os.sysconf, an independent source)
    phys = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    assert 0 < sim.available_memory_bytes(_FakeDevice("cpu", None)) <= phys
    # an accelerator reporting its memory: bytes_limit - bytes_in_use
    gpu = _FakeDevice("gpu", {"bytes_limit": 80 * 10**9, "bytes_in_use": 30 * 10**9})
    assert sim.available_memory_bytes(gpu) == 50 * 10**9
    # one that reports nothing falls back to the host's memory
    assert 0 < sim.available_memory_bytes(_FakeDevice("gpu", {})) <= phys


@pytest.mark.parametrize("dt", [math.nan, math.inf, 0.0, -0.01, 5e-324])
def test_bad_dt_is_refused_naming_it(dt, no_compile):
    with pytest.raises(ValueError, match="dt"):
        simulate(STRUCT, QS, SteadyWind(3.0), dt=dt, n_steps=10)


def test_step_count_and_save_every_are_validated(no_compile):
    with pytest.raises(ValueError, match=f"exceeds the limit of {MAX_STEPS} steps"):
        simulate(STRUCT, QS, SteadyWind(3.0), dt=0.01, n_steps=10**12, save_every=10**6)
    with pytest.raises(ValueError, match="n_steps must be a positive int"):
        simulate(STRUCT, QS, SteadyWind(3.0), dt=0.01, n_steps=True)
    # a save_every that does not divide the run is refused with the neighbouring lengths (never stretched)
    with pytest.raises(ValueError, match=r"save_every = 7 does not divide n_steps = 100.*n_steps = 98 or 105"):
        simulate(STRUCT, QS, SteadyWind(3.0), dt=0.01, n_steps=100, save_every=7)
    with pytest.raises(ValueError, match=r"save_every = 1000 does not divide n_steps = 100.*n_steps = 1000"):
        simulate(STRUCT, QS, SteadyWind(3.0), dt=0.01, n_steps=100, save_every=1000)
    # float32 time t = k dt stops resolving dt/2 after 1/(2 eps32) = 4.19e6 steps
    s32 = jax.tree_util.tree_map(lambda a: a.astype(jnp.float32) if jnp.issubdtype(a.dtype, jnp.floating) else a,
                                 STRUCT)
    with pytest.raises(ValueError, match="float32 time"):
        simulate(s32, NoAerodynamicForces(), SteadyWind(0.0), dt=0.01, n_steps=5 * 10**6, save_every=10**6)


def test_absurdly_small_dt_is_refused(no_compile):
    # 1e-300 s: one period of the 1.09 Hz mode would take ~1e300 steps
    with pytest.raises(ValueError, match="absurdly small"):
        simulate(STRUCT, QS, SteadyWind(3.0), dt=1e-300, n_steps=10)


def test_case_run_length_is_shortened_to_a_multiple_of_save_every_with_a_warning():
    case = load_case("iabse-1.1a")
    # 1 s / 0.05 s = 20 steps; save_every 3 -> 18 steps (0.9 s), never 21
    with pytest.warns(UserWarning, match=r"running 18 steps \(0\.9 s instead of 1 s\)"):
        assert case.n_steps(1.0, 0.05, 3) == (18, 0.05, 3)
    assert case.n_steps(1.0, 0.05, 4) == (20, 0.05, 4)
    with pytest.raises(ValueError, match="longer than the whole run"):
        case.n_steps(1.0, 0.05, 1000)
    with pytest.raises(ValueError, match="steps: more than"):
        case.n_steps(300.0, 1e-300)


# ------------------------------------------------------------------------------------------------
# Item 4: a failed sample's outputs are frozen like its state
# ------------------------------------------------------------------------------------------------


def test_nonfinite_sample_has_frozen_finite_forces_and_neighbours_untouched():
    dt, n = 0.01, 300
    t = np.arange(2 * n + 1) * dt
    w_clean = 0.1 * np.sin(2 * np.pi * 0.9 * t)
    w_bad = w_clean.copy()
    w_bad[201:] = np.nan  # the wind record breaks at t = 2.01 s
    model = QuasiSteady(COEFFS, B, RHO, alpha0=0.02)

    def run(w):
        return simulate(STRUCT, model, TimeSeriesWind(5.0, dt, w=w), dt=dt, n_steps=n)

    batch = jax.vmap(run)(jnp.asarray(np.stack([w_clean, w_bad])))
    assert list(status_name(batch.status)) == ["successful", "nonfinite"]
    lone = run(jnp.asarray(w_clean))
    for field in ("q", "forces", "eta", "eta_dot"):  # vmap may reorder float operations: ULP-level only
        np.testing.assert_allclose(getattr(batch, field)[0], getattr(lone, field), rtol=1e-12, atol=1e-15)
    k = int(batch.diverged_step[1])
    nv = int(batch.n_valid[1])
    assert 195 <= k <= 201 and nv == k + 1  # the stage at t + dt/2 reads sample 201 in step 200
    for field in ("q", "forces", "eta", "eta_dot"):
        a = np.asarray(getattr(batch, field)[1])
        assert np.all(np.isfinite(a)), field  # was all-NaN forces on main (issue #15 item 4)
        # before the failure: the clean run's values; after it: the last valid sample repeated
        np.testing.assert_allclose(a[: nv - 1], np.asarray(getattr(lone, field))[: nv - 1], rtol=1e-12, atol=1e-15)
        np.testing.assert_array_equal(a[nv:], np.broadcast_to(a[nv - 1], a[nv:].shape))
    assert int(lone.n_valid) == n


def test_forces_of_a_sample_that_never_had_finite_forces_are_zero_not_nan():
    # a NaN mean speed inside vmap: forces are non-finite from step 0; the state stays at rest, the
    # recorded forces are zero (no finite force ever existed) and the status says why
    res = jax.vmap(lambda U: simulate(STRUCT, QS, SteadyWind(U), dt=0.01, n_steps=50))(jnp.array([3.0, jnp.nan]))
    assert list(status_name(res.status)) == ["successful", "nonfinite"]
    assert int(res.diverged_step[1]) == 0 and int(res.n_valid[1]) == 1
    np.testing.assert_array_equal(np.asarray(res.forces[1]), 0.0)
    assert np.all(np.isfinite(np.asarray(res.q)))


def test_summary_of_a_diverged_run_excludes_the_frozen_tail():
    res = simulate(STRUCT, UNSTABLE, SteadyWind(15.0), dt=0.01, n_steps=4000, save_every=4,
                   eta0=jnp.array([0.0, 0.0, 0.01]))
    assert res.status == RESULTS.diverged  # a physical instability (test_physical_instability_…): not refused
    k, nv = int(res.diverged_step), int(res.n_valid)
    assert nv == k // 4 + 1 < 1000
    q = np.asarray(res.q)[:, 0, :]
    # the frozen tail: every later sample is the state at diverged_step (between saved samples here)
    np.testing.assert_array_equal(q[nv:], np.broadcast_to(q[nv], q[nv:].shape))
    assert np.all(np.abs(q[:nv, 2]) <= 1.0) and not np.array_equal(q[nv], q[nv - 1])
    s = result_summary(res)
    assert s["n_valid"] == nv and s["n_saved"] == 1000 and s["diverged_step"] == k
    # independent recomputation over the samples before the failure
    assert s["rms"]["theta"] == pytest.approx(np.sqrt(np.mean(q[:nv, 2] ** 2)), rel=1e-12)
    assert s["max"]["theta"] == pytest.approx(np.max(np.abs(q[:nv, 2])), rel=1e-12)
    assert s["rms"]["theta"] < np.sqrt(np.mean(q[:, 2] ** 2))  # the tail at the limit would inflate it


# ------------------------------------------------------------------------------------------------
# Item 6: numerical vs physical divergence
# ------------------------------------------------------------------------------------------------


def test_rk4_stability_boundary_on_the_axes():
    # theory: |R(iy)| = 1 at y = 2 sqrt(2); on the negative real axis R(-x) = 1 at x = 2.785293563405...
    # (the real root of x^3/24 - x^2/6 + x/2 - 1 = 0, i.e. of R(-x) = 1 besides x = 0)
    assert sim._rk4_ray_limit(1j) == pytest.approx(2 * math.sqrt(2), rel=1e-9)
    x = sim._rk4_ray_limit(-1.0 + 0j)
    assert x == pytest.approx(2.785293563405, rel=1e-9)
    assert x**3 / 24 - x**2 / 6 + x / 2 - 1 == pytest.approx(0.0, abs=1e-9)


def test_step_limit_of_an_undamped_oscillator_is_2_sqrt2_over_omega():
    one = section_model(mass=[10.0], inertia=1.0, frequency_hz=[2.0], damping_ratio=[0.0], dofs="z")
    rep = step_stability(one, NoAerodynamicForces(), SteadyWind(0.0), 0.01)
    omega = 2 * np.pi * 2.0
    np.testing.assert_allclose(np.sort(rep.eigenvalues.imag), [-omega, omega], rtol=1e-12)
    assert rep.dt_limit == pytest.approx(2 * math.sqrt(2) / omega, rel=1e-9)
    assert rep.max_abs_lambda_dt == pytest.approx(omega * 0.01, rel=1e-12)
    assert rep.numerically_stable and rep.physically_stable and rep.divergence is None
    assert not step_stability(one, NoAerodynamicForces(), SteadyWind(0.0), 0.23).numerically_stable  # 2.89 > 2.83


def test_dt_beyond_rk4_limit_is_refused_and_named_numerical():
    # in vacuo the structure is physically stable; its fastest mode, λ = ω(−ζ + i√(1−ζ²)) with f = 1.09 Hz
    # and ζ = 0.94 %, limits the step: |R(λ dt_limit)| = 1 on RK4's boundary, just beyond 2√2/ω (ζ > 0 tilts
    # the ray off the imaginary axis, into the bulge of the region)
    w, z = 2 * np.pi * 1.09, 0.0094
    lam = w * (-z + 1j * math.sqrt(1 - z**2))
    rep = step_stability(STRUCT, NoAerodynamicForces(), SteadyWind(0.0), 0.5)
    R = lambda h: abs(1 + h + h**2 / 2 + h**3 / 6 + h**4 / 24)  # noqa: E731
    assert R(lam * rep.dt_limit) == pytest.approx(1.0, abs=1e-9) and R(lam * rep.dt_limit * 1.001) > 1
    assert 2 * math.sqrt(2) / w < rep.dt_limit < 1.01 * 2 * math.sqrt(2) / w
    assert rep.divergence == "numerical"
    with pytest.raises(ValueError, match=r"diverge numerically.*use dt <= 0\.41"):
        simulate(STRUCT, NoAerodynamicForces(), SteadyWind(0.0), dt=0.5, n_steps=100, eta0=jnp.array([0.01, 0, 0]))
    # "warn" runs anyway: the run does diverge (numerically) where the physical system decays
    with pytest.warns(RuntimeWarning, match="diverge numerically"):
        res = simulate(STRUCT, NoAerodynamicForces(), SteadyWind(0.0), dt=0.5, n_steps=400,
                       eta0=jnp.array([0.01, 0.01, 0.01]), stability="warn")
    assert status_name(res.status) == "diverged"
    with pytest.raises(ValueError, match="stability must be one of"):
        simulate(STRUCT, QS, SteadyWind(3.0), dt=0.01, n_steps=10, stability="maybe")


def test_physical_instability_is_recognised_and_run():
    rep = step_stability(STRUCT, UNSTABLE, SteadyWind(15.0), 0.01)
    assert rep.numerically_stable and not rep.physically_stable and rep.growth_rate > 0
    assert rep.divergence == "physical"
    # such a run is not refused: test_summary_of_a_diverged_run_excludes_the_frozen_tail runs it to divergence
