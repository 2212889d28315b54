"""Nonlinear CQS with phase lag (K17 eqs. 9–11, 20–21) and time-domain CMBM (K17 §2.4, eq. 14).

Sources of the expected numbers: definitions (K* = 1 gives QS back; the linearised CQS is the tangent of
the nonlinear one), independent computations (SciPy quadrature of eq. 9, the exact transfer function
of the first-order lag filter, the p-k eigenproblem solved here with NumPy, the tabulated-FD flutter
speed of :func:`jaxaero.flutter.flutter_speed`, eigenvalues of the flutter module's mode-wise matrix) and
invariants (eigenvalue = time-domain growth rate).
"""

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import integrate

from jaxaero import flutter as fl
from jaxaero._results import status_name
from jaxaero.aero.derivatives import FlatPlateDerivatives
from jaxaero.aero.static import LinearStaticCoefficients, TabulatedStaticCoefficients
from jaxaero.flutter import complex_mode_by_mode
from jaxaero.forces.base import Kinematics, WindSample, linearise
from jaxaero.forces.corrected import (
    CorrectedQuasiSteady,
    CorrectedStaticCoefficients,
    LinearCorrectedQuasiSteady,
    corrected_quasi_steady,
)
from jaxaero.forces.hybrid import corrected_lf_model
from jaxaero.forces.quasi_steady import LinearQuasiSteady, QuasiSteady
from jaxaero.motion import HarmonicMotion
from jaxaero.simulate import simulate, simulate_forced
from jaxaero.structure import section_model, span_model
from jaxaero.wind.deterministic import HarmonicWind, SteadyWind

B, RHO = 33.15, 1.225
# a bluff-deck-like table (smooth, nonlinear): C_D, C_L, C_M over ±10°
_A = np.deg2rad(np.linspace(-10.0, 10.0, 21))
TABLE = TabulatedStaticCoefficients(
    _A, np.stack([0.9 + 2.0 * _A**2, 0.1 + 4.5 * _A - 9.0 * _A**3, 0.02 + 1.1 * _A - 2.0 * _A**3], axis=1)
)


def _random_kinematics(key, n=16):
    k1, k2, k3 = jax.random.split(key, 3)
    q = jax.random.normal(k1, (n, 3)) * jnp.array([[0.1, 0.2, 0.02]])
    qd = jax.random.normal(k2, (n, 3)) * jnp.array([[0.1, 0.3, 0.02]])
    uvw = jax.random.normal(k3, (n, 3)) * jnp.array([[2.0, 1.0, 1.0]])
    return Kinematics(q, qd, jnp.zeros((n, 3))), WindSample.frozen(jnp.full(n, 30.0), uvw[:, 0], uvw[:, 1], uvw[:, 2])


# --------------------------------------------------------------------------------------------------
# corrected static coefficients (K17 eq. 9)
# --------------------------------------------------------------------------------------------------


def test_alpha_dependent_correction_equals_scipy_quadrature():
    # independent: scipy.integrate.quad of K*(a) C'(a) from α_s to α, K* piecewise linear on its grid
    grid = np.deg2rad([-8.0, -3.0, 0.0, 4.0, 8.0])
    ks = np.array([[1.0, 0.8, 0.9], [1.1, 0.9, 1.2], [1.0, 1.0, 1.0], [0.7, 1.3, 0.8], [0.9, 1.1, 1.5]])
    cc = CorrectedStaticCoefficients(TABLE, 0.01, ks, grid)
    for alpha in np.deg2rad([-7.5, -2.0, 0.3, 5.0, 7.9]):
        got = np.asarray(cc(alpha))
        for j in range(3):
            f = lambda a, j=j: np.interp(a, grid, ks[:, j]) * float(TABLE.derivative(a)[j])
            ref = float(TABLE(0.01)[j]) + integrate.quad(f, 0.01, alpha, points=list(grid), limit=200)[0]
            assert got[j] == pytest.approx(ref, abs=2e-5)
    # derivative: fundamental theorem of calculus, against the autodiff of the integral
    a = jnp.asarray(0.05)
    assert np.allclose(cc.derivative(a), jax.jacfwd(cc)(a), rtol=1e-4)


def test_correction_grid_is_not_extrapolated():
    grid = np.deg2rad([-5.0, 0.0, 5.0])
    cc = CorrectedStaticCoefficients(TABLE, 0.0, np.ones((3, 3)), grid)
    with pytest.raises(ValueError, match="outside the K\\* grid"):
        cc(np.deg2rad(6.0))
    assert not bool(cc.in_range(jnp.asarray(np.deg2rad(6.0))))
    with pytest.raises(ValueError, match="strictly increasing"):
        CorrectedStaticCoefficients(TABLE, 0.0, np.ones((3, 3)), grid[::-1])
    with pytest.raises(ValueError, match="alpha_s"):
        CorrectedStaticCoefficients(TABLE, 0.2, np.ones((3, 3)), grid)
    with pytest.raises(ValueError, match="k_star"):
        CorrectedStaticCoefficients(TABLE, 0.0, np.ones(2))
    # inside a simulation the flag becomes the per-sample status out_of_range (no NaN, no exception)
    st = section_model(28710.0, 2.992e6, (0.444, 0.913), 0.01, dofs="zt")
    cqs = CorrectedQuasiSteady(cc, B, RHO, aero_centre=(0.0, 0.25, 0.0))
    res = simulate(st, cqs, SteadyWind(20.0), dt=0.02, n_steps=50, eta0=jnp.array([0.0, 0.12]))
    assert status_name(res.status) == "out_of_range"


# --------------------------------------------------------------------------------------------------
# CQS force model
# --------------------------------------------------------------------------------------------------


def test_unit_correction_gives_quasi_steady_back():
    # definition: K* = 1, n = 0 → C* = C and the CQS is the QS model (same aerodynamic centres)
    kin, wind = _random_kinematics(jax.random.PRNGKey(0))
    m = (0.1, 0.25, 0.3)
    cqs = CorrectedQuasiSteady(CorrectedStaticCoefficients(TABLE, 0.02, jnp.ones(3)), B, RHO, alpha0=0.02,
                               aero_centre=m)
    qs = QuasiSteady(TABLE, B, RHO, alpha0=0.02, aero_centre=m)
    F1 = cqs.forces(cqs.init(kin, wind), 0.0, kin, wind)
    assert np.allclose(F1, qs.forces(None, 0.0, kin, wind), rtol=1e-12, atol=1e-9)


def test_linearised_cqs_is_the_tangent_of_the_nonlinear_cqs():
    # the linear CQS (LQS form with slopes K* C') equals the autodiff tangent of the nonlinear CQS
    fd = np.asarray(FlatPlateDerivatives()(0.4))
    kw = dict(alpha0=0.02)
    nl = corrected_quasi_steady(TABLE, fd, 0.4, B, RHO, linear=False, **kw)
    lin = corrected_quasi_steady(TABLE, fd, 0.4, B, RHO, linear=True, **kw)
    lin_jit = eqx.filter_jit(linearise)
    a, b = lin_jit(nl, 30.0), lin_jit(lin, 30.0)
    for name in ("static", "stiffness", "damping", "buffeting"):
        assert np.allclose(getattr(a, name), getattr(b, name), rtol=1e-9, atol=1e-9), name
    # and K*_j C_j' is the θ slope: K*_L C_L' = K² H3 (K17 eq. 10), independent of the table
    from jaxaero.aero.rational import fd_to_matrices

    S, _ = fd_to_matrices(jnp.asarray(fd))
    q = 0.5 * RHO * 30.0**2 * B
    assert float(a.stiffness[1, 2]) / q == pytest.approx(0.4**2 * float(S[1, 2]), rel=1e-9)
    # the pure LQS with these slopes and centres gives the same tangent (the previous construction)
    C, dC = TABLE(jnp.asarray(0.02)), TABLE.derivative(jnp.asarray(0.02))
    lqs = LinearQuasiSteady(
        LinearStaticCoefficients(C, nl.coefficients.k_star * dC, 0.02), B, RHO, alpha0=0.02, aero_centre=nl.aero_centre
    )
    assert np.allclose(lin_jit(lqs, 30.0).damping, a.damping, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("n_lag", [-0.4, 0.25])
def test_phase_lag_has_the_exact_first_order_transfer(n_lag):
    # K17 eq. 20 with the exact gust rate every wind sample carries: the effective gust w + n ẇ has the
    # transfer H(iω) = 1 + iωn exactly (phase atan(ωn) ≈ ωn); the lift of the linearised CQS is
    # q (C_L' + C_D) H w / U.  (Before protocol v2 the rate was unknown and a first-order filter
    # realised the lag only approximately, 1/(1 + iω|n|); the exact transfer is the definition.)
    f, W = 0.08, 0.5
    om = 2 * np.pi * f
    coeffs = LinearStaticCoefficients([0.0, 0.0, 0.0], [0.0, 2 * np.pi, 0.0])
    cqs = LinearCorrectedQuasiSteady(coeffs, B, RHO, phase_lag=(0.0, n_lag, 0.0))
    wind = HarmonicWind(20.0, [f], u_amplitude=[0.0], w_amplitude=[W])
    dt, n = 0.01, 2500  # two whole periods (12.5 s each): the Fourier projection below is exact
    res = simulate_forced(cqs, HarmonicMotion(f, (0.0, 0.0, 0.0)), wind, dt=dt, n_steps=n)
    t = np.asarray(res.t)
    L = np.asarray(res.forces)[..., 1].reshape(-1)
    c = 2 * np.mean(L * np.exp(-1j * om * t))  # complex amplitude (rectangle rule, whole periods)
    gain = 0.5 * RHO * 20.0**2 * B * 2 * np.pi / 20.0 * W  # the wind's cos(ωt) convention: amplitude W
    H = 1 + 1j * om * n_lag
    assert abs(c - gain * H) / abs(gain * H) < 1e-10
    assert np.angle(H) == pytest.approx(om * n_lag, abs=(om * abs(n_lag)) ** 3)
    # the realisation carries the lag as the ẇ column of buffeting_rate: q (C_L' + C_D) n / U
    ss = cqs.state_space(20.0)
    assert float(ss.buffeting_rate[1, 2]) == pytest.approx(gain / W * n_lag, rel=1e-12)


def test_phase_lag_uses_the_exact_gust_rate_when_the_wind_has_it():
    # definition (K17 eq. 20): W_rj = w + n_j ẇ with the sample's ẇ
    kin, wind = _random_kinematics(jax.random.PRNGKey(1))
    n = jnp.array([0.1, -0.3, 0.2])
    wdot = jnp.linspace(-1.0, 1.0, wind.w.shape[0])
    cqs = CorrectedQuasiSteady(CorrectedStaticCoefficients(TABLE, 0.0, jnp.array([1.0, 0.9, 1.2])), B, RHO, phase_lag=n)
    z = jnp.zeros_like(wdot)
    got = cqs.forces(cqs.init(kin, wind), 0.0, kin, WindSample(wind.U, wind.u, wind.v, wind.w, z, z, wdot))
    for j in range(3):
        shifted = WindSample.frozen(wind.U, wind.u, wind.v, wind.w + n[j] * wdot)
        ref = cqs.forces(cqs.init(kin, shifted), 0.0, kin, shifted)
        assert np.allclose(got[:, j], ref[:, j], rtol=1e-12, atol=1e-9)


def test_lf_model_k_star_option():
    fd = np.asarray(FlatPlateDerivatives()(0.3))
    plain = corrected_lf_model(TABLE, fd, 0.3, B, RHO)
    corr = corrected_lf_model(TABLE, fd, 0.3, B, RHO, k_star=True)
    assert isinstance(corr.coefficients, CorrectedStaticCoefficients)
    assert np.allclose(corr.coefficients.derivative(0.0), corr.coefficients.k_star * TABLE.derivative(0.0))
    assert np.allclose(plain.coefficients(0.05), TABLE(0.05))


# --------------------------------------------------------------------------------------------------
# time-domain CMBM
# --------------------------------------------------------------------------------------------------


@functools.cache
def _k17_system():
    # K17-like section (docs/reference-values.md#k17) with flat-plate FDs: its heave branch keeps a p-k root up to
    # flutter
    st = section_model(28710.0, 2.992e6, (0.444, 0.913), 0.01, dofs="zt")
    return st, fl.DerivativeSystem(st, FlatPlateDerivatives(), B, RHO)


def _eig(st, model, U):
    w = np.linalg.eigvals(np.asarray(fl.LinearModelSystem(st, model).state_matrix(U)))
    return np.sort_complex(w[w.imag > 0])


def test_cmbm_has_the_p_k_complex_modes():
    # independent: each CMBM eigenvalue λ_j is an eigenvalue of the frequency-dependent system matrix
    # A(U, K = B Im λ_j / U) (the p-k condition), checked with NumPy
    st, dsys = _k17_system()
    U = 150.0
    lam = _eig(st, complex_mode_by_mode(dsys, U), U)
    for l in lam:
        w = np.linalg.eigvals(np.asarray(dsys.pk_state_matrix(U, l.imag)))
        assert np.min(np.abs(w - l)) < 1e-8 * abs(l)


def test_cmbm_flutters_at_the_tabulated_fd_flutter_speed_and_grows_as_its_eigenvalue():
    # K17 §3.4: CMBM has the complex modal properties of the full system → same U_cr as the
    # frequency-domain (determinant) flutter speed of the FDs
    st, dsys = _k17_system()
    Ucr = float(fl.flutter_speed(dsys, 400.0).U_cr)
    below = _eig(st, complex_mode_by_mode(dsys, 0.98 * Ucr), 0.98 * Ucr)
    at = _eig(st, complex_mode_by_mode(dsys, Ucr), Ucr)
    assert np.all(below.real < 0)
    assert np.max(at.real) == pytest.approx(0.0, abs=1e-6 * np.max(np.abs(at)))
    # time domain above U_cr: free response grows at max Re λ (the model is exactly linear)
    U = 1.03 * Ucr
    model = complex_mode_by_mode(dsys, U)
    lam = _eig(st, model, U)
    res = simulate(st, model, SteadyWind(U), dt=0.01, n_steps=3000, eta0=jnp.array([0.0, 1e-4]),
                   divergence_limit=(1e3, 1e3))
    assert status_name(res.status) == "successful"
    th = np.asarray(res.q)[:, 0, 2]
    t = np.asarray(res.t)
    late = t > 15.0  # the decaying heave-like mode has died out
    env = np.log(np.abs(th[late]) + 1e-300)
    peaks = (env[1:-1] > env[:-2]) & (env[1:-1] > env[2:])
    slope = np.polyfit(t[late][1:-1][peaks], env[1:-1][peaks], 1)[0]
    assert slope == pytest.approx(np.max(lam.real), rel=0.02)


def test_cmbm_columns_method_matches_the_flutter_module_sweep():
    # independent: the eigenvalues of the flutter module's CMBM (column-wise) sweep at the same speed
    st, dsys = _k17_system()
    U = 200.0
    lam = _eig(st, complex_mode_by_mode(dsys, U, method="columns"), U)
    sw = fl.mode_wise_sweep(dsys, jnp.linspace(U / 60, U, 60), cmbm=True)
    assert np.allclose(lam, np.sort_complex(np.asarray(sw.eigenvalues[-1])), rtol=1e-8)


def test_cmbm_bad_input():
    st, dsys = _k17_system()
    with pytest.raises(ValueError, match="method"):
        complex_mode_by_mode(dsys, 100.0, method="rfa")
    with pytest.raises(ValueError, match="U must be > 0"):
        complex_mode_by_mode(dsys, 0.0)
    shapes = np.zeros((3, 3, 1))
    shapes[:, 2, 0] = np.sin(np.pi * np.array([0.25, 0.5, 0.75]))
    span = span_model([2.992e6], [0.913], 0.01, shapes, np.linspace(0, 100, 3))
    with pytest.raises(ValueError, match="one-node"):
        complex_mode_by_mode(fl.DerivativeSystem(span, FlatPlateDerivatives(), B, RHO), 100.0)
    # IABSE 1.1a: the heave branch has no oscillatory p-k root just below flutter (77 m/s)
    ia = section_model(22740.0, 2.47e6, (0.1, 0.278), 0.003, dofs="zt")
    with pytest.raises(ValueError, match="did not converge"):
        complex_mode_by_mode(fl.DerivativeSystem(ia, FlatPlateDerivatives(), 31.0, 1.22), 77.0)
