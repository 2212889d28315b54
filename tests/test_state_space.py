"""The typed linear capability: every linear force model's ``state_space(U)`` reproduces its own forces.

For each linear model (LST, LQS, linearised CQS, MQS, LU with Roger lags, sums of them, the tangent Diana
model, no forces) the realisation F = F0 + K q + C q̇ + M q̈ + Σ E_l ξ_l + B_w (u, v, w) + B_ẇ (u̇, v̇, ẇ),
ξ̇_l = q̇ − λ_l ξ_l, must equal the model's ``forces`` (and lag-state derivatives) at random inputs to
1e-10 relative, and a time-domain forced run of the realisation must equal the model's forced run.
The LU realisation is also checked against the state matrix that :class:`jaxaero.flutter.RationalSystem`
assembles, and its transfer against the RFA's Q(iK) (Roger form, exact).
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxaero import flutter as fl
from jaxaero.aero.derivatives import FlatPlateDerivatives
from jaxaero.aero.rational import flat_plate_jones
from jaxaero.aero.static import PolynomialStaticCoefficients
from jaxaero.forces.base import (
    AbstractForceModel,
    AbstractLinearForceModel,
    Kinematics,
    LinearSumOfForces,
    NoAerodynamicForces,
    SectionStateSpace,
    SumOfForces,
    WindSample,
    linearise,
    sum_of_forces,
)
from jaxaero.forces.corrected import LinearCorrectedQuasiSteady, corrected_quasi_steady, mqs_secant
from jaxaero.forces.hysteresis import DianaHysteresis
from jaxaero.forces.quasi_steady import LinearQuasiSteady, LinearSteady, QuasiSteady
from jaxaero.forces.unsteady import LinearUnsteady
from jaxaero.motion import HarmonicMotion
from jaxaero.simulate import simulate_forced
from jaxaero.structure import section_model
from jaxaero.wind import HarmonicWind

B, RHO, U = 31.0, 1.22, 40.0
COEFFS = PolynomialStaticCoefficients(jnp.array([[0.9, 0.1, 2.0], [0.1, 4.0, -20.0], [0.03, 1.0, -5.0]]))
SCALE = np.array([B, B, B**2])  # force scale of the rows (D, L, M)


def _models():
    fd = np.asarray(FlatPlateDerivatives()(0.4))
    lst = LinearSteady(COEFFS, B, RHO, alpha0=0.02)
    lqs = LinearQuasiSteady(COEFFS, B, RHO, alpha0=0.02, aero_centre=(0.1, 0.25, 0.3))
    cqs = corrected_quasi_steady(COEFFS, fd, 0.4, B, RHO, alpha0=0.02, chi_w=np.array([0.9 - 0.2j] * 3), U=U)
    mqs = mqs_secant(fd, 0.4, B, RHO)
    lu = LinearUnsteady(flat_plate_jones(), B, RHO, coefficients=COEFFS, alpha0=0.02)
    diana = DianaHysteresis(COEFFS, B, rho=RHO, alpha0=0.02, beta=np.full((3, 7), 0.1)).linearised(U, (0.0, 0.01, 0.02))
    return {
        "LST": lst, "LQS": lqs, "CQS": cqs, "MQS": mqs, "LU": lu, "MQS+LST": sum_of_forces(mqs, lst),
        "LU+LQS": sum_of_forces(lu, lqs), "Diana tangent": diana, "none": NoAerodynamicForces(),
    }


def _inputs(key, n_lags):
    k = jax.random.split(key, 6)
    q = jax.random.normal(k[0], (3,)) * jnp.array([0.1, 0.2, 0.02])
    qd = jax.random.normal(k[1], (3,)) * jnp.array([0.1, 0.3, 0.02])
    qdd = jax.random.normal(k[2], (3,)) * jnp.array([0.1, 0.3, 0.02])
    uvw = jax.random.normal(k[3], (3,)) * jnp.array([2.0, 1.0, 1.0])
    rates = jax.random.normal(k[4], (3,)) * jnp.array([3.0, 2.0, 2.0])
    xi = jax.random.normal(k[5], (n_lags, 3)) * jnp.array([[0.05, 0.1, 0.01]])
    return Kinematics(q, qd, qdd), WindSample(jnp.asarray(U), *uvw, *rates), xi, uvw, rates


def _lag_states(model, state):
    """The realisation's lag states of a model state (members' lags concatenated for sums)."""
    if isinstance(model, LinearUnsteady):
        return model.lag_states(state)
    if isinstance(model, LinearSumOfForces):
        parts = [_lag_states(m, s) for m, s in zip(model.models, state)]
        return jnp.concatenate([p for p in parts], axis=0)
    return jnp.zeros((0, 3))


def _with_lags(model, state, xi):
    """``state`` with the lag states set from ξ (inverse of :func:`_lag_states`)."""
    if isinstance(model, LinearUnsteady):
        _, T = model._scales()
        return {**state, "x": xi * jnp.broadcast_to(T, xi.shape)}  # explicit (strict rank promotion)
    if isinstance(model, LinearSumOfForces):
        out, i = [], 0
        for m, s in zip(model.models, state):
            n = m.state_space(U).n_lags
            out.append(_with_lags(m, s, xi[i:i + n]))
            i += n
        return tuple(out)
    return state


@pytest.mark.parametrize("name", list(_models()))
def test_state_space_reproduces_the_models_forces_and_lag_dynamics(name):
    model = _models()[name]
    assert isinstance(model, AbstractLinearForceModel)
    ss = model.state_space(U)
    assert isinstance(ss, SectionStateSpace)
    for seed in range(3):
        kin, wind, xi, uvw, rates = _inputs(jax.random.PRNGKey(seed), ss.n_lags)
        state = _with_lags(model, model.init(kin, wind), xi)
        F = np.asarray(model.forces(state, 0.7, kin, wind))
        G = np.asarray(ss.output(kin.q, kin.qdot, kin.qddot, xi, uvw, rates))
        np.testing.assert_allclose(G / SCALE, F / SCALE, rtol=1e-10, atol=1e-10 * np.max(np.abs(F / SCALE)))
        if ss.n_lags:
            dxi = _lag_states(model, model.state_derivative(state, 0.7, kin, wind))
            np.testing.assert_allclose(dxi, ss.lag_derivative(xi, kin.qdot), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("name", ["LQS", "CQS", "MQS", "MQS+LST"])
def test_memoryless_realisation_equals_the_autodiff_tangent(name):
    # closed-form realisations (K17 eq. 6 by hand) against forward-mode autodiff of the model's forces
    model = _models()[name]
    ss, lin = model.state_space(U), eqx.filter_jit(linearise)(model, U)
    for f in ("static", "stiffness", "damping", "buffeting"):
        a, b = np.asarray(getattr(ss, f)), np.asarray(getattr(lin, f))
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-10 * max(np.max(np.abs(b)), 1.0), err_msg=f)


class _Realisation(AbstractForceModel):
    """A test-only force model that *is* a SectionStateSpace (independent of the models under test)."""

    ss: SectionStateSpace

    def init(self, kin0, wind0):
        return jnp.zeros((self.ss.n_lags, 3))

    def forces(self, state, t, kin, wind):
        return self.ss.output(kin.q, kin.qdot, kin.qddot, state, jnp.stack([wind.u, wind.v, wind.w]),
                              jnp.stack([wind.u_dot, wind.v_dot, wind.w_dot]))

    def state_derivative(self, state, t, kin, wind):
        return self.ss.lag_derivative(state, kin.qdot)


@pytest.mark.parametrize("name", ["LU", "LU+LQS", "CQS"])
def test_forced_run_of_the_realisation_equals_the_models_run(name):
    # time domain: a two-harmonic forced motion in a gusty wind; lag states start at zero in both
    model = _models()[name]
    motion = HarmonicMotion([0.3, 0.7], jnp.array([[0.05, 0.1, 0.01], [0.02, -0.05, 0.02]]))
    wind = HarmonicWind(U, [0.2, 0.5], u_amplitude=[1.0, 0.5], w_amplitude=[0.8, 0.3], w_phase=[0.3, 1.0])
    a = simulate_forced(model, motion, wind, dt=0.02, n_steps=500)
    b = simulate_forced(_Realisation(model.state_space(U)), motion, wind, dt=0.02, n_steps=500)
    Fa, Fb = np.asarray(a.forces) / SCALE, np.asarray(b.forces) / SCALE
    np.testing.assert_allclose(Fb, Fa, rtol=1e-10, atol=1e-10 * np.max(np.abs(Fa)))


def test_lu_realisation_is_the_rational_system_and_its_transfer_the_rfa():
    lu = _models()["LU"]
    st = section_model(22740.0, 2.47e6, (0.100, 0.278), 0.003, dofs="zt")
    ss = lu.state_space(U)
    # modal assembly of the section realisation (one node, weight w): ξ_modal with ξ = Φ ξ_modal
    phi, w = np.asarray(st.mode_shapes)[0], float(np.asarray(st.weights)[0])
    modal = lambda X: w * phi.T @ np.asarray(X) @ phi  # noqa: E731
    n, N = st.n_modes, ss.n_lags
    Mt = np.asarray(st.mass_matrix()) - modal(ss.mass)
    Ct = np.asarray(st.damping_matrix()) - modal(ss.damping)
    Kt = np.asarray(st.stiffness_matrix()) - modal(ss.stiffness)
    Mi = np.linalg.inv(Mt)
    A = np.zeros(((2 + N) * n, (2 + N) * n))
    A[:n, n:2 * n] = np.eye(n)
    A[n:2 * n, :n], A[n:2 * n, n:2 * n] = -Mi @ Kt, -Mi @ Ct
    for k in range(N):
        A[n:2 * n, (2 + k) * n:(3 + k) * n] = Mi @ modal(ss.lag_outputs[k])
        A[(2 + k) * n:(3 + k) * n, n:2 * n] = np.eye(n)
        A[(2 + k) * n:(3 + k) * n, (2 + k) * n:(3 + k) * n] = -float(ss.lag_rates[k]) * np.eye(n)
    ref = np.asarray(fl.RationalSystem(st, lu.rfa, B, RHO).state_matrix(U))
    np.testing.assert_allclose(A, ref, rtol=1e-12, atol=1e-12 * np.max(np.abs(ref)))
    # transfer: Q(iω) = ½ρU² S Q_rfa(iK) T at K = ωB/U
    om = np.array([0.3, 1.0, 2.5])
    Q = np.asarray(ss.transfer(om))
    T = np.array([1 / B, 1 / B, 1.0])
    Qr = 0.5 * RHO * U**2 * SCALE[:, None] * np.asarray(lu.rfa(1j * om * B / U)) * T[None, :]
    np.testing.assert_allclose(Q, Qr, rtol=1e-12, atol=1e-12 * np.max(np.abs(Qr)))


def test_sums_are_typed_by_their_members():
    lst, qs = _models()["LST"], QuasiSteady(COEFFS, B, RHO)
    assert isinstance(sum_of_forces(lst, _models()["MQS"]), LinearSumOfForces)
    mixed = sum_of_forces(lst, qs)
    assert isinstance(mixed, SumOfForces) and not isinstance(mixed, AbstractLinearForceModel)
    with pytest.raises(ValueError, match="AbstractLinearForceModel"):
        LinearSumOfForces(lst, qs)
    # uses_acceleration is a static field fixed at construction: any member reading q̈ (LU: A3) sets it
    assert sum_of_forces(lst, _models()["LU"]).uses_acceleration
    assert not sum_of_forces(lst, _models()["MQS"]).uses_acceleration


def test_section_state_space_bad_input():
    z = np.zeros((3, 3))
    with pytest.raises(ValueError, match="stiffness"):
        SectionStateSpace(np.zeros(3), np.zeros((2, 3)), z)
    with pytest.raises(ValueError, match="lag_rates"):
        SectionStateSpace(np.zeros(3), z, z, lag_rates=np.ones(2), lag_outputs=np.zeros((1, 3, 3)))
    with pytest.raises(ValueError, match="damping"):
        SectionStateSpace(np.zeros(3), z, np.full((3, 3), np.nan))
    assert isinstance(_models()["CQS"], LinearCorrectedQuasiSteady)
