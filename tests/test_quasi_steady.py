"""Steady and quasi-steady force models ST, LST, QS, LQS (K17 eqs. 2–6)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxaero.aero.static import PolynomialStaticCoefficients
from jaxaero.forces import registry
from jaxaero.forces.base import Kinematics, WindSample, linearise
from jaxaero.forces.quasi_steady import LinearQuasiSteady, LinearSteady, QuasiSteady, Steady

RHO, B, U = 1.22, 31.0, 40.0
# A smooth, curved, bluff-ish set of coefficients (ascending powers of α in rad).
COEFFS = PolynomialStaticCoefficients(
    jnp.array(
        [
            [0.08, 0.05, 1.5, 0.0],  # C_D
            [0.10, 5.0, -3.0, -40.0],  # C_L
            [0.02, 1.2, 0.5, -10.0],  # C_M
        ]
    )
)
ALPHA0 = np.deg2rad(2.0)
M_J = (0.1, 0.25, 0.3)


def _kin(q, qd):
    return Kinematics(jnp.asarray(q, float), jnp.asarray(qd, float), jnp.zeros(3))


def _wind(u=0.0, w=0.0, U=U):
    return WindSample.frozen(jnp.asarray(U, float), jnp.asarray(u, float), jnp.asarray(0.0), jnp.asarray(w, float))


def test_static_deck_forces_equal_half_rho_U2_B_C():
    # Theory: a still deck in steady wind feels ½ρU²B C(α0) (and ½ρU²B² C_M), for every model.
    C = np.asarray(COEFFS(ALPHA0))
    expected = 0.5 * RHO * U**2 * B * np.array([C[0], C[1], B * C[2]])
    for cls in (Steady, LinearSteady, QuasiSteady, LinearQuasiSteady):
        m = cls(COEFFS, B, RHO, ALPHA0, M_J)
        F = m.forces(None, 0.0, _kin(np.zeros(3), np.zeros(3)), _wind())
        np.testing.assert_allclose(F, expected, rtol=1e-13)


def test_qs_static_rotation_reads_coefficient_at_alpha0_plus_theta():
    m = QuasiSteady(COEFFS, B, RHO, ALPHA0, M_J)
    th = np.deg2rad(3.0)
    C = np.asarray(COEFFS(ALPHA0 + th))
    F = m.forces(None, 0.0, _kin([0.0, 0.0, th], np.zeros(3)), _wind())
    np.testing.assert_allclose(F, 0.5 * RHO * U**2 * B * np.array([C[0], C[1], B * C[2]]), rtol=1e-13)


def test_qs_vertical_gust_rotates_force_axes():
    # A pure vertical gust of angle β: wind-axis forces at α0+β rotated by β (K17 eq. 2), speed U/cos β.
    m = QuasiSteady(COEFFS, B, RHO, ALPHA0, M_J)
    w = 4.0
    beta = np.arctan2(w, U)
    C = np.asarray(COEFFS(ALPHA0 + beta))
    q = 0.5 * RHO * (U**2 + w**2) * B
    D = q * (C[0] * np.cos(beta) - C[1] * np.sin(beta))
    L = q * (C[0] * np.sin(beta) + C[1] * np.cos(beta))
    F = m.forces(None, 0.0, _kin(np.zeros(3), np.zeros(3)), _wind(w=w))
    np.testing.assert_allclose(F, [D, L, q * B * C[2]], rtol=1e-12)


def test_heave_velocity_equals_opposite_gust():
    # Galilean invariance: a deck moving up at ż sees the same relative wind as a downward gust w = −ż.
    m = QuasiSteady(COEFFS, B, RHO, ALPHA0, M_J)
    F1 = m.forces(None, 0.0, _kin(np.zeros(3), [0.0, 1.5, 0.0]), _wind())
    F2 = m.forces(None, 0.0, _kin(np.zeros(3), np.zeros(3)), _wind(w=-1.5))
    np.testing.assert_allclose(F1, F2, rtol=1e-13)


def test_lqs_is_linearised_qs_error_quadratic_in_amplitude():
    # Taylor's theorem: |QS − LQS| = O(ε²) for kinematics and gusts scaled by ε.
    qs = QuasiSteady(COEFFS, B, RHO, ALPHA0, M_J)
    lqs = LinearQuasiSteady(COEFFS, B, RHO, ALPHA0, M_J)
    direction_q = np.array([0.3, -0.2, 0.01])
    direction_qd = np.array([0.5, 0.8, 0.02])

    def err(eps):
        kin = _kin(eps * direction_q, eps * direction_qd)
        wind = _wind(u=eps * 2.0, w=eps * 1.0)
        return np.abs(np.asarray(qs.forces(None, 0.0, kin, wind) - lqs.forces(None, 0.0, kin, wind)))

    e1, e2, e3 = err(1e-2), err(5e-3), err(2.5e-3)
    ratios = e1 / e2, e2 / e3
    for r in ratios:
        np.testing.assert_allclose(r, 4.0, rtol=0.02)


def test_linearise_lqs_matches_k17_eq6():
    # ∂F/∂(q, q̇, u, w) of LQS against the closed-form K17 eq. 6 coefficients (our up/nose-up signs).
    lqs = LinearQuasiSteady(COEFFS, B, RHO, ALPHA0, M_J)
    lin = linearise(lqs, U)
    C = np.asarray(COEFFS(ALPHA0))
    dC = np.asarray(COEFFS.derivative(ALPHA0))
    q = 0.5 * RHO * U**2 * B
    Ka = np.zeros((3, 3))
    Ka[:, 2] = q * np.array([dC[0], dC[1], B * dC[2]])
    np.testing.assert_allclose(lin.stiffness, Ka, rtol=1e-13, atol=1e-9)
    fac = np.array([dC[0] - C[1], dC[1] + C[0], B * dC[2]]) * q / U  # per unit relative vertical speed
    Ca = np.zeros((3, 3))
    Ca[:, 0] = -2 * q / U * np.array([C[0], C[1], B * C[2]])
    Ca[:, 1] = -fac
    Ca[:, 2] = fac * np.array(M_J) * B
    np.testing.assert_allclose(lin.damping, Ca, rtol=1e-13, atol=1e-9)
    np.testing.assert_allclose(lin.buffeting[:, 0], -Ca[:, 0], rtol=1e-13)
    np.testing.assert_allclose(lin.buffeting[:, 2], fac, rtol=1e-13)
    # and the tangent of QS equals LQS exactly at the mean state
    lin_qs = linearise(QuasiSteady(COEFFS, B, RHO, ALPHA0, M_J), U)
    for a, b in [(lin_qs.stiffness, Ka), (lin_qs.damping, Ca)]:
        np.testing.assert_allclose(a, b, rtol=1e-11, atol=1e-8)


def test_steady_models_ignore_motion():
    kin = _kin([0.1, 0.2, 0.05], [1.0, -1.0, 0.1])
    for cls in (Steady, LinearSteady):
        m = cls(COEFFS, B, RHO, ALPHA0, M_J)
        np.testing.assert_array_equal(
            m.forces(None, 0.0, kin, _wind(u=1.0, w=0.5)),
            m.forces(None, 0.0, _kin(np.zeros(3), np.zeros(3)), _wind(u=1.0, w=0.5)),
        )


def test_forces_broadcast_over_nodes_and_grad():
    m = QuasiSteady(COEFFS, B, RHO, ALPHA0, M_J)
    n = 5
    q = jnp.zeros((n, 3)).at[:, 2].set(jnp.linspace(0, 0.02, n))
    kin = Kinematics(q, jnp.zeros((n, 3)), jnp.zeros((n, 3)))
    F = m.forces(None, 0.0, kin, _wind().broadcast((n,)))
    assert F.shape == (n, 3)
    # dM/dθ of QS on a still deck = ½ρU²B² C_M′(α0 + θ) (chain rule on K17 eq. 3)
    g = jax.grad(lambda th: m.forces(None, 0.0, _kin([0.0, 0.0, th], np.zeros(3)), _wind())[2])(0.0)
    np.testing.assert_allclose(g, 0.5 * RHO * U**2 * B**2 * COEFFS.derivative(ALPHA0)[2], rtol=1e-12)


def test_catalogue_builds_and_validation():
    ctx = registry.ModelContext(static_coefficients=COEFFS, B=B)
    assert isinstance(registry.build_model("lqs", ctx), LinearQuasiSteady)  # names are case-insensitive
    with pytest.raises(ValueError, match="model 'XQS': unknown"):
        registry.build_model("XQS", ctx)
    with pytest.raises(ValueError, match="B must be > 0"):
        QuasiSteady(COEFFS, -1.0)
    with pytest.raises(ValueError, match="rho must be > 0"):
        QuasiSteady(COEFFS, 1.0, rho=0.0)
    with pytest.raises(ValueError, match="coefficients must be"):
        QuasiSteady("flat-plate", 1.0)


def test_qs_still_air_still_deck_is_finite_and_zero():
    # U = 0 and no motion: no relative wind, so no force (and no NaN from the 0/0 direction).
    m = QuasiSteady(COEFFS, B, RHO, ALPHA0, M_J)
    F = m.forces(None, 0.0, _kin(np.zeros(3), np.zeros(3)), _wind(U=0.0))
    np.testing.assert_array_equal(F, np.zeros(3))
