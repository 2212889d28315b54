"""jaxaero.stability: Hopf points, limit cycles by shooting, Floquet multipliers, branches, folds and the
triggering amplitude — each checked against an answer from outside the code (flutter speed of the linear
state-space realisation, first-order averaging of a Rayleigh/Van der Pol-type oscillator, long
``simulate`` runs, central differences, physical invariants)."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import brentq

import jaxaero.flutter as fl
from jaxaero._results import RESULTS
from jaxaero.aero.rational import flat_plate_jones
from jaxaero.forces.unsteady import LinearUnsteady
from jaxaero.integrate import rk4_damping_ratio
from jaxaero.io import load_case
from jaxaero.simulate import simulate
from jaxaero.stability import (
    PolynomialTorsionalDamping,
    continue_branch,
    continue_orbit,
    equilibrium,
    fold_speed,
    hopf_speed,
    orbit_from_run,
    periodic_orbit,
    triggering_amplitude,
)
from jaxaero.stability.orbits import STEPS_PER_PERIOD
from jaxaero.structure import ModalStructure, section_model
from jaxaero.wind.deterministic import SteadyWind

# A 1-DOF torsional section (per unit length): I θ̈ + c_s θ̇ + k θ = M with the polynomial damping moment
# M = ½ρU²B²(d1 θ̇* + d3 θ̇*³ + d5 θ̇*⁵), θ̇* = θ̇B/U (jaxaero.stability.toy).
I_T, F_HZ, ZETA, B, RHO, D1 = 2.0e6, 0.5, 0.005, 30.0, 1.25, 0.5
OMEGA = 2 * math.pi * F_HZ
C_S = 2 * ZETA * I_T * OMEGA
U_H = C_S / (0.5 * RHO * B**3 * D1)  # μ(U_H) = 0: the Hopf speed of the averaged equation (exact for μ = 0)
STRUCTURE = section_model(1.0, I_T, [F_HZ], ZETA, dofs="t")


def coefficients(U, d1=D1, d3=-20.0, d5=0.0):
    """θ̈ − μθ̇ − ν3θ̇³ − ν5θ̇⁵ + ω²θ = 0 (module docstring of jaxaero.stability.toy)."""
    mu = (0.5 * RHO * U * B**3 * d1 - C_S) / I_T
    return mu, 0.5 * RHO * B**5 * d3 / (U * I_T), 0.5 * RHO * B**7 * d5 / (U**3 * I_T)


def averaged_amplitudes(U, d3, d5, rk4=True):
    """Roots A > 0 of the averaging equation μ/2 + (3/8)ν3 V² + (5/16)ν5 V⁴ = 0, V = Aω: the work of the
    damping over one cycle of θ = A cos ωt is zero (⟨θ̇²⟩ = V²/2, ⟨θ̇⁴⟩ = 3V⁴/8, ⟨θ̇⁶⟩ = 5V⁶/16).
    ``rk4``: μ less the numerical damping 2ζ_num ω of the RK4 flow map (200 steps per period,
    ζ_num = −ln|R(iωΔt)|/(ωΔt), jaxaero.integrate), which matters where μ → 0 at the Hopf point."""
    mu, n3, n5 = coefficients(U, D1, d3, d5)
    if rk4:
        mu -= 2 * OMEGA * rk4_damping_ratio(2 * math.pi / STEPS_PER_PERIOD)
    if n5 == 0:
        return [2 / OMEGA * math.sqrt(mu / (3 * -n3))] if mu / -n3 > 0 else []
    a, b, c = 5 * n5 / 16, 3 * n3 / 8, mu / 2  # a V⁴ + b V² + c = 0
    disc = b * b - 4 * a * c
    if disc < 0:
        return []
    roots = [(-b + sgn * math.sqrt(disc)) / (2 * a) for sgn in (1, -1)]
    return sorted(math.sqrt(r) / OMEGA for r in roots if r > 0)


@pytest.fixture(scope="module")
def supercritical():
    m = PolynomialTorsionalDamping(B, RHO, D1, -20.0)
    h = hopf_speed(STRUCTURE, m, 30.0)
    return m, h, continue_branch(STRUCTURE, m, h, n_points=12, amplitude_scale=0.01)


@pytest.fixture(scope="module")
def subcritical():
    m = PolynomialTorsionalDamping(B, RHO, D1, 20.0, -2000.0)
    h = hopf_speed(STRUCTURE, m, 30.0)
    return m, h, continue_branch(STRUCTURE, m, h, n_points=12, amplitude_scale=0.01)


def test_hopf_speed_of_lqs_is_its_flutter_speed():
    # LQS on the IABSE 1.1a plate (coupled flutter near 24 m/s): the Hopf point of the time-domain field's
    # Jacobian against flutter_speed on the model's own state-space realisation (LinearModelSystem)
    case = load_case("iabse-1.1a")
    model = case.force_model("LQS")
    ref = fl.flutter_speed(fl.LinearModelSystem(case.structure, model), 60.0)
    h = hopf_speed(case.structure, model, 60.0)
    assert h.status == RESULTS.successful
    assert float(h.U) == pytest.approx(float(ref.U_cr), rel=1e-8)
    assert float(h.omega) == pytest.approx(float(ref.omega_cr), rel=1e-8)


@pytest.mark.slow
def test_hopf_speed_of_lu_is_its_flutter_speed():
    # LU with R.T. Jones' two-lag RFA of Theodorsen on the IABSE 1.1a plate: the Jacobian of the
    # time-domain field (η, η̇ and 2 x 3 lag states) against the state matrix of RationalSystem, the
    # independent flutter route (bordered eigenproblem of flutter_speed).
    case = load_case("iabse-1.1a")
    model = LinearUnsteady(flat_plate_jones(), case.B, case.rho)
    ref = fl.flutter_speed(fl.RationalSystem(case.structure, flat_plate_jones(), case.B, case.rho), 150.0)
    h = hopf_speed(case.structure, model, 150.0)
    assert h.status == RESULTS.successful
    assert float(h.U) == pytest.approx(float(ref.U_cr), rel=1e-8)
    assert float(h.omega) == pytest.approx(float(ref.omega_cr), rel=1e-8)
    # the critical pair is on the imaginary axis at U_H (eigenvalues of the equilibrium's Jacobian)
    eq = equilibrium(case.structure, model, h.U)
    assert abs(float(jnp.real(eq.rightmost))) < 1e-9 * float(h.omega)


def test_toy_hopf_speed_and_its_derivative(supercritical):
    m, h, _ = supercritical
    # closed form U_H = c_s / (½ρB³d1): dU_H/dd1 = −U_H/d1; and central differences of hopf_speed itself
    assert float(h.U) == pytest.approx(U_H, rel=1e-10)
    assert float(h.omega) == pytest.approx(OMEGA, rel=1e-10)  # μ = 0: the undamped torsional frequency
    g = jax.grad(lambda d1: hopf_speed(STRUCTURE, PolynomialTorsionalDamping(B, RHO, d1, -20.0), 30.0).U)(D1)
    eps = 1e-5
    cd = (hopf_speed(STRUCTURE, PolynomialTorsionalDamping(B, RHO, D1 + eps, -20.0), 30.0).U
          - hopf_speed(STRUCTURE, PolynomialTorsionalDamping(B, RHO, D1 - eps, -20.0), 30.0).U) / (2 * eps)
    assert float(g) == pytest.approx(-U_H / D1, rel=1e-8)
    assert float(g) == pytest.approx(float(cd), rel=1e-6)
    # a structural parameter: U_H ∝ c_s ∝ ζ, so dU_H/dζ = U_H/ζ
    gz = jax.grad(lambda z: hopf_speed(eqx.tree_at(lambda st: st.damping_ratio, STRUCTURE, z), m, 30.0).U)(
        jnp.array([ZETA]))
    assert float(gz[0]) == pytest.approx(U_H / ZETA, rel=1e-8)


def test_limit_cycle_by_shooting_vs_averaging_and_floquet():
    m = PolynomialTorsionalDamping(B, RHO, D1, -20.0)
    U = 1.3 * U_H
    A = averaged_amplitudes(U, -20.0, 0.0)[0]
    o = periodic_orbit(STRUCTURE, m, U, jnp.array([1.2 * A, 0.0]), 2 * math.pi / OMEGA)
    assert o.status == RESULTS.successful
    mu = coefficients(U)[0]
    eps = mu / OMEGA  # ≈ 3e-3: first-order averaging is exact to O(ε²) in amplitude (Rayleigh eq.)
    assert float(o.amplitude[0]) == pytest.approx(A, rel=10 * eps**2 + 1e-6)
    assert float(o.period) == pytest.approx(2 * math.pi / OMEGA, rel=10 * eps**2 + 1e-6)
    # autonomous flow: one Floquet multiplier is exactly 1 (the flow direction); the other is the
    # contraction of the cycle's amplitude over a period, exp(−2μT) to first order (d/dA of the averaged
    # growth rate μ/2·(1 − A²/A_*²)·A at A_* is −μ)
    assert abs(complex(o.trivial) - 1.0) < 1e-8
    other = complex(np.asarray(o.multipliers)[np.argmax(np.abs(np.asarray(o.multipliers) - 1.0))])
    assert abs(other) == pytest.approx(math.exp(-mu * 2 * math.pi / OMEGA), rel=20 * eps)
    assert bool(o.stable)


def test_supercritical_branch_follows_averaging(supercritical):
    _, h, br = supercritical
    assert br.criticality == "supercritical" and not br.fold_speeds
    assert np.all(br.status == "successful") and np.all(br.stable) and len(br.U) >= 10
    assert np.all(np.diff(br.U) > 0) and br.U[0] > float(h.U)
    for U, A in zip(br.U, br.amplitude[:, 0]):
        eps = coefficients(U)[0] / OMEGA
        assert A == pytest.approx(averaged_amplitudes(U, -20.0, 0.0)[0], rel=10 * eps**2 + 1e-6)


def test_limit_cycle_equals_late_time_amplitude_of_simulate(supercritical):
    m, _, br = supercritical
    k = len(br.U) // 2
    U, A = float(br.U[k]), float(br.amplitude[k, 0])
    mu = coefficients(U)[0]
    # from half the cycle's amplitude, the transient decays as exp(−μt): 40/μ s leaves ≪ 1 %
    dt = 0.01
    n = int(round(min(40 / mu, 3000.0) / dt))
    r = simulate(STRUCTURE, m, SteadyWind(U), dt=dt, n_steps=n, eta0=jnp.array([0.5 * A]), save_every=2)
    late = np.asarray(r.eta[-int(round(4.0 / (2 * dt))):, 0])  # the last 4 s = two periods
    assert 0.5 * (late.max() - late.min()) == pytest.approx(A, rel=0.01)


def test_limit_cycle_amplitude_derivative_vs_central_differences():
    U = 1.3 * U_H
    x0 = jnp.array([averaged_amplitudes(U, -20.0, 0.0)[0], 0.0])

    def amp(d3):
        return periodic_orbit(STRUCTURE, PolynomialTorsionalDamping(B, RHO, D1, d3), U, x0, 2.0).amplitude[0]

    g = jax.grad(amp)(-20.0)
    eps = 1e-4
    cd = (amp(-20.0 + eps) - amp(-20.0 - eps)) / (2 * eps)
    assert float(g) == pytest.approx(float(cd), rel=1e-5)
    # averaging: A ∝ |d3|^(-1/2), so dA/dd3 = A/(2|d3|) at d3 = −20 (to O(ε²))
    assert float(g) == pytest.approx(float(amp(-20.0)) / 40.0, rel=1e-3)


def test_subcritical_branch_fold_and_stability(subcritical):
    _, h, br = subcritical
    d3, d5 = 20.0, -2000.0
    assert br.criticality == "subcritical" and len(br.fold_speeds) == 1
    # averaging: the fold is where the quadratic in V² has a double root (averaged_fold_speed)
    assert br.fold_speed == pytest.approx(averaged_fold_speed(d3, d5), rel=1e-5)
    assert br.critical_speed == pytest.approx(br.fold_speed)
    # the small cycle (below the fold in amplitude) is unstable, the large one stable; both match averaging
    small = br.U < float(h.U)
    i_small = np.nonzero(small & (br.amplitude[:, 0] < 0.004))[0]
    i_large = np.nonzero(br.amplitude[:, 0] > 0.008)[0]
    assert i_small.size and i_large.size
    assert not np.any(br.stable[i_small]) and np.all(br.stable[i_large])
    for i in np.concatenate([i_small, i_large]):
        roots = averaged_amplitudes(br.U[i], d3, d5)
        assert min(abs(br.amplitude[i, 0] / r - 1) for r in roots) < 2e-3


def test_triggering_amplitude_by_bisection_is_the_unstable_orbit(subcritical):
    m, h, br = subcritical
    U = 0.5 * (br.fold_speed + float(h.U))
    x_guess = jnp.array([averaged_amplitudes(U, 20.0, -2000.0)[0], 0.0])
    o = periodic_orbit(STRUCTURE, m, U, x_guess, 2.0)
    assert o.status == RESULTS.successful and not bool(o.stable)
    A_u = float(o.amplitude[0])
    # the unstable cycle passes θ̇ = 0 at θ = ±A_u: the basin boundary along the θ axis
    r = triggering_amplitude(STRUCTURE, m, U, 0.5 * A_u, 1.5 * A_u, dt=0.02, duration=150.0, n_grid=8,
                             n_rounds=3, save_every=5)
    assert r.found
    assert r.amplitude == pytest.approx(A_u, rel=0.01)


def test_statuses_per_speed_under_vmap(supercritical):
    m, h, br = supercritical
    # below the Hopf speed no cycle exists (μ < 0, averaging has no root): the shooting collapses onto the
    # equilibrium or fails — never a "successful" orbit; above it, the same guess converges
    x0 = jnp.array([0.01, 0.0])
    Us = jnp.array([0.8 * float(h.U), 1.5 * float(h.U)])
    orbits = jax.vmap(lambda U: periodic_orbit(STRUCTURE, m, U, x0, 2.0))(Us)
    ok = np.asarray(orbits.status == RESULTS.successful)
    assert not ok[0] and ok[1]
    assert float(orbits.amplitude[1, 0]) == pytest.approx(averaged_amplitudes(float(Us[1]), -20.0, 0.0)[0],
                                                        rel=1e-3)
    # a cycle whose twist exceeds the divergence limit (here 0.1 deg) is reported as diverged, not as a cycle
    big = periodic_orbit(STRUCTURE, m, Us[1], x0, 2.0, divergence_limit=(50.0, math.radians(0.1)))
    assert big.status == RESULTS.diverged


def averaged_fold_speed(d3, d5):
    """The fold of the averaging equation: its quadratic in V² has a double root,
    (3ν3/8)² = 4 (5ν5/16)(μ/2) (RK4's numerical damping included as in averaged_amplitudes)."""
    def disc(U):
        mu, n3, n5 = coefficients(U, D1, d3, d5)
        mu -= 2 * OMEGA * rk4_damping_ratio(2 * math.pi / STEPS_PER_PERIOD)
        return (3 * n3 / 8) ** 2 - 4 * (5 * n5 / 16) * mu / 2
    return brentq(disc, 1.0, U_H)


def test_fold_speed_derivative_vs_central_differences(subcritical):
    m, h, br = subcritical
    assert float(fold_speed(STRUCTURE, m, br)) == pytest.approx(br.fold_speed, rel=1e-10)
    g = jax.grad(lambda d5: fold_speed(STRUCTURE, PolynomialTorsionalDamping(B, RHO, D1, 20.0, d5), br))(-2000.0)

    def fold(d5):
        mm = PolynomialTorsionalDamping(B, RHO, D1, 20.0, d5)
        return continue_branch(STRUCTURE, mm, hopf_speed(STRUCTURE, mm, 30.0), n_points=12,
                               amplitude_scale=0.01).fold_speed

    eps = 5.0  # 0.25 % of d5: the central difference's truncation error ~ (eps/d5)² ≈ 6e-6
    assert float(g) == pytest.approx((fold(-2000.0 + eps) - fold(-2000.0 - eps)) / (2 * eps), rel=2e-5)
    # averaging: the same derivative of its fold speed, to the order the theory holds
    da = (averaged_fold_speed(20.0, -2000.0 + eps) - averaged_fold_speed(20.0, -2000.0 - eps)) / (2 * eps)
    assert float(g) == pytest.approx(da, rel=1e-3)


def test_orbit_from_a_run_periodic_and_quasi_periodic():
    # two uncoupled torsional modes (one per node) at 0.5 Hz and 0.5·φ Hz (golden ratio: incommensurate)
    # under the same moment; mode i has its Hopf point at U_H·f_i/f_1 (c_s ∝ ω)
    phi = np.zeros((2, 3, 2))
    phi[0, 2, 0] = phi[1, 2, 1] = 1.0
    st = ModalStructure([I_T, I_T], [F_HZ, F_HZ * (1 + 5**0.5) / 2], ZETA, phi, weights=[1.0, 1.0])
    m = PolynomialTorsionalDamping(B, RHO, D1, -20.0)
    # 1.3 U_H: only mode 1 is unstable, the run settles on its cycle (mode 2 decays) -> a periodic orbit of
    # the averaging amplitude; 2.1 U_H: both modes sit on their own cycles, a two-frequency torus ->
    # not_periodic (never a wrong orbit)
    out = {}
    for U in (1.3 * U_H, 2.1 * U_H):
        r = simulate(st, m, SteadyWind(U), dt=0.02, n_steps=30000, eta0=jnp.array([0.003, 0.003]))
        out[U] = orbit_from_run(st, m, U, r)
    periodic, torus = out[1.3 * U_H], out[2.1 * U_H]
    assert periodic.status == RESULTS.successful and bool(periodic.stable)
    assert float(periodic.amplitude[0]) == pytest.approx(averaged_amplitudes(1.3 * U_H, -20.0, 0.0)[0], rel=1e-4)
    assert abs(float(periodic.amplitude[1])) < 1e-8 and abs(complex(periodic.trivial) - 1) < 1e-8
    assert torus.status == RESULTS.not_periodic


class _StaticMoment(PolynomialTorsionalDamping.__mro__[1]):
    """M = ½ρU²B² (c0 + a θ): a constant moment and a torsional aerodynamic stiffness (a > 0: softening)."""

    B: float
    rho: float
    c0: float
    a: float
    uses_acceleration = False

    def forces(self, state, t, kin, wind):
        m = 0.5 * self.rho * wind.U**2 * self.B**2 * (self.c0 + self.a * kin.q[..., 2])
        z = jnp.zeros_like(m)
        return jnp.stack([z, z, m], axis=-1)


def test_equilibrium_closed_form_and_no_equilibrium():
    k = I_T * OMEGA**2
    model = _StaticMoment(B, RHO, 0.01, 0.5)
    # k θ = q (c0 + a θ), q = ½ρU²B²: θ_s = q c0 / (k − q a); torsional frequency² (k − q a)/I
    U = 20.0
    q = 0.5 * RHO * U**2 * B**2
    # at the static divergence speed q a = k the moment's stiffness cancels the structure's: k θ = q c0 + k θ
    # has no solution (in floating point Newton runs off to |θ| ~ 1e15 rad) -> no_equilibrium, per speed
    # under vmap (the first speed is fine)
    U_div = math.sqrt(k / (0.5 * RHO * B**2 * 0.5))
    eqs = jax.vmap(lambda u: equilibrium(STRUCTURE, model, u))(jnp.array([U, U_div]))
    assert float(eqs.eta[0, 0]) == pytest.approx(q * 0.01 / (k - q * 0.5), rel=1e-10)
    assert complex(eqs.rightmost[0]).imag == pytest.approx(
        math.sqrt((k - q * 0.5) / I_T - (C_S / (2 * I_T)) ** 2), rel=1e-10)
    assert list(np.asarray(eqs.status == RESULTS.successful)) == [True, False]
    assert list(np.asarray(eqs.status == RESULTS.no_equilibrium)) == [False, True]


def test_hopf_statuses_under_vmap():
    # d1 = 0.5: U_H = 7.45 m/s; d1 = 0.05: U_H = 74.5 m/s, beyond U_max = 30 -> no_instability
    hs = jax.vmap(lambda d1: hopf_speed(STRUCTURE, PolynomialTorsionalDamping(B, RHO, d1, -20.0), 30.0))(
        jnp.array([0.5, 0.05]))
    assert list(np.asarray(hs.status == RESULTS.successful)) == [True, False]
    assert bool(jnp.all((hs.status == RESULTS.no_instability) == jnp.array([False, True])))
    assert float(hs.U[0]) == pytest.approx(U_H, rel=1e-10) and np.isnan(float(hs.U[1]))


def test_branch_from_a_known_orbit_finds_the_same_fold(subcritical):
    m, h, br = subcritical
    # the stable large cycle between fold and Hopf speed, followed down in U: the branch turns at the
    # same fold (refined by shooting) and comes back as the unstable cycle
    U = 0.5 * (br.fold_speed + float(h.U))
    big = periodic_orbit(STRUCTURE, m, U, jnp.array([averaged_amplitudes(U, 20.0, -2000.0)[1], 0.0]), 2.0)
    assert big.status == RESULTS.successful and bool(big.stable)
    b2 = continue_orbit(STRUCTURE, m, big, direction=-1, n_points=8, amplitude_scale=0.01)
    assert len(b2.fold_speeds) == 1 and b2.fold_speed == pytest.approx(br.fold_speed, rel=1e-7)
    assert bool(b2.stable[0]) and not bool(b2.stable[-1]) and b2.U[-1] > b2.fold_speed
