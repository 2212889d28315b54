"""Flutter: state-space eigen analysis, p-k / determinant root, differentiable U_cr, statuses.

Where each expected number comes from is said in a comment: theory, docs/reference-values.md, an independent
computation (scipy.linalg.eig, finite differences, the simulator) or an invariant.
"""

import functools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

from jaxaero import flutter as fl
from jaxaero._results import RESULTS, status_name
from jaxaero.aero.derivatives import (
    AbstractFlutterDerivatives,
    FlatPlateDerivatives,
    TabulatedFlutterDerivatives,
)
from jaxaero.aero.rational import (
    RationalFlutterDerivatives,
    fd_to_matrices,
    fit_theodorsen_lags,
    flat_plate_jones,
    flat_plate_rational,
    matrices_to_fd,
)
from jaxaero.aero.static import LinearStaticCoefficients
from jaxaero.conventions import to_canonical
from jaxaero.forces.quasi_steady import LinearQuasiSteady
from jaxaero.structure import (
    MatrixStructure,
    section_model,
    span_model,
    typical_section,
)

# IABSE 1.1a (docs/reference-values.md#iabse-1-1a)
B, RHO, M, I = 31.0, 1.22, 22740.0, 2.47e6
FZ, FT, ZETA = 0.100, 0.278, 0.003
U_REF = 77.45
U_MAX = 120.0
KTAB = np.geomspace(0.08, 12.0, 48)

# one jitted trampoline for the few direct method calls (eager op-by-op dispatch is slow to warm up)
call = eqx.filter_jit(lambda fn, *args: fn(*args))


@functools.lru_cache(maxsize=None)
def iabse_structure():
    return section_model(M, I, (FZ, FT), ZETA, dofs="zt")


@functools.lru_cache(maxsize=None)
def flat_table():
    return TabulatedFlutterDerivatives(KTAB, call(FlatPlateDerivatives(), KTAB))


@pytest.fixture(scope="module")
def tab_system():
    return fl.DerivativeSystem(iabse_structure(), flat_table(), B, RHO)


@pytest.fixture(scope="module")
def tab_result(tab_system):
    return fl.flutter_speed(tab_system, U_MAX)


def lqs_model(slopes=(0.0, 2 * math.pi, math.pi / 2), aero_centre=(0.0, 0.25, 0.0)):
    return LinearQuasiSteady(LinearStaticCoefficients([0.0, 0.0, 0.0], list(slopes)), B, RHO, aero_centre=aero_centre)


class QSDerivatives(AbstractFlutterDerivatives):
    """Flutter derivatives equivalent to LQS (theory: K17 eq. 6 with C_D = C_L = 0 rewritten in the
    scanlan-up form): K H1 = −C_L', K H2 = m_L C_L', K²H3 = C_L', K A1 = −C_M', K A2 = m_M C_M', K²A3 = C_M'."""

    cl: float
    cm: float
    mL: float
    mM: float

    def __call__(self, K):
        K = jnp.asarray(K, dtype=float)
        z = jnp.zeros_like(K)
        H = [-self.cl / K, self.mL * self.cl / K, self.cl / K**2, z, z, z]
        A = [-self.cm / K, self.mM * self.cm / K, self.cm / K**2, z, z, z]
        return jnp.stack([jnp.stack([z] * 6, -1), jnp.stack(H, -1), jnp.stack(A, -1)], -2)


# --------------------------------------------------------------------------------------- RFA / algebra


def test_fd_matrix_arrangement_roundtrip():
    # invariant: the (S_FD, D_FD) arrangement is a permutation of the 18 FDs
    x = np.random.default_rng(0).normal(size=(4, 3, 6))
    s, d = fd_to_matrices(x)
    np.testing.assert_array_equal(np.asarray(matrices_to_fd(s, d)), x)
    assert float(s[0, 1, 1]) == x[0, 1, 3] and float(d[0, 2, 1]) == x[0, 2, 0]  # H4, A1


def test_jones_rfa_equals_theodorsen_formula_with_jones_C():
    # theory: the flat-plate FD formulas (docs/reference-values.md#flat-plate-derivatives) with F + iG replaced by
    # Jones' C(k) must equal the Roger-form realisation of the same aerodynamics, exactly.
    K = np.array([0.1, 0.4, 1.0, 3.0])
    k = K / 2
    C = 1 - 0.165 * 1j * k / (1j * k + 0.0455) - 0.335 * 1j * k / (1j * k + 0.3)
    F, G = C.real, C.imag
    pi = math.pi
    ss = np.zeros((4, 3, 6))
    ss[:, 1, :4] = np.stack([-2 * pi * F / K, -(pi / (2 * K)) * (1 + F + 4 * G / K),
                             -(2 * pi / K**2) * (F - K * G / 4), (pi / 2) * (1 + 4 * G / K)], -1)
    ss[:, 2, :4] = np.stack([pi * F / (2 * K), -(pi / (8 * K)) * (1 - F - 4 * G / K),
                             (pi / (2 * K**2)) * (K**2 / 32 + F - K * G / 4), -pi * G / (2 * K)], -1)
    expected = np.asarray(to_canonical(ss, K, "simiu-scanlan"))
    got = np.asarray(flat_plate_jones().flutter_derivatives(K))
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)
    # quasi-steady limit (theory): A1[L, θ] = C_L' = 2π, A1[M, θ] = C_M' = π/2
    A1 = np.asarray(flat_plate_jones().A[0])
    assert A1[1, 2] == pytest.approx(2 * pi) and A1[2, 2] == pytest.approx(pi / 2)


# --------------------------------------------------------------------------------- state-space route


def test_eigen_sweep_matches_scipy_and_tracks_continuously():
    rs = fl.RationalSystem(iabse_structure(), flat_plate_jones(), B, RHO)
    Us = jnp.linspace(5.0, 100.0, 40)
    sw = fl.eigen_sweep(rs, Us)
    assert sw.eigenvalues.shape == (40, 8) and sw.eigenvectors.shape == (40, 8, 8)
    for k in (0, 17, 39):  # independent: scipy.linalg.eig of the same matrix
        ref = scipy.linalg.eigvals(np.asarray(call(rs.state_matrix, Us[k])))
        np.testing.assert_allclose(np.sort_complex(np.asarray(sw.eigenvalues[k])), np.sort_complex(ref), rtol=1e-9,
                                   atol=1e-12)
        A = np.asarray(call(rs.state_matrix, Us[k]))
        V, W = np.asarray(sw.eigenvectors[k]), np.asarray(sw.eigenvalues[k])
        np.testing.assert_allclose(A @ V, V * W, atol=1e-10)
    # invariant: tracked branches are smooth — each eigenvalue at U_k+1 is the one nearest to the linear
    # extrapolation of its branch from U_k-1, U_k (by eigenvectors alone, eigenvalues were not used)
    W = np.asarray(sw.eigenvalues)
    pred = 2 * W[1:-1] - W[:-2]
    dist = np.abs(pred[:, :, None] - W[2:, None, :])  # (k, branch, candidate)
    assert (np.argmin(dist, axis=2) == np.arange(8)[None, :]).all()
    osc = np.asarray(sw.oscillatory())
    assert osc.sum() == 2
    # at low speed the two oscillatory branches are the still-air modes (theory: ω = 2πf)
    np.testing.assert_allclose(np.sort(np.asarray(sw.frequency_hz[0])[osc]), [FZ, FT], rtol=2e-2)


@pytest.mark.slow  # ≥ 15 s under load (compilation-bound); CI runs it in the slow pass
def test_iabse_state_space_rfa_within_one_percent():
    # docs/reference-values.md#iabse-1-1a-flutter: U_cr = 77.45 m/s (participants within ~1 %).
    r = fl.flutter_speed(fl.RationalSystem(iabse_structure(), flat_plate_jones(), B, RHO), U_MAX)
    assert r.status == RESULTS.successful
    assert abs(float(r.U_cr) / U_REF - 1) < 0.01  # Jones: 76.68 m/s, −0.996 %
    # a two-lag least-squares fit of Theodorsen's C(k) (poles 0.03, 0.25 in k) is closer: −0.3 %
    r2 = fl.flutter_speed(fl.RationalSystem(iabse_structure(), flat_plate_rational(*fit_theodorsen_lags((0.03, 0.25))),
                                            B, RHO), U_MAX)
    assert abs(float(r2.U_cr) / U_REF - 1) < 0.005
    # static divergence (theory, flat-plate moment slope π/2 about mid-chord): U_d = sqrt(2 k_θ/(ρB²π/2))
    Ud = math.sqrt(2 * I * (2 * math.pi * FT) ** 2 / (RHO * B**2 * math.pi / 2))
    assert float(r.U_divergence) == pytest.approx(Ud, rel=1e-8)


def test_state_space_and_fd_routes_agree():
    # invariant: the same aerodynamics (Jones RFA) as lag states and as frequency-domain FDs → same root
    st = iabse_structure()
    a = fl.flutter_speed(fl.RationalSystem(st, flat_plate_jones(), B, RHO), U_MAX)
    ds = fl.DerivativeSystem(st, RationalFlutterDerivatives(flat_plate_jones()), B, RHO)
    # the state-space root (U_cr, ω_cr, mode) solves the flutter determinant of the FD route
    E = np.asarray(call(ds.impedance, a.U_cr, a.omega_cr))
    assert np.abs(E @ np.asarray(a.mode)).max() < 1e-10
    # ... and p-k damping of the FD route changes sign at the same U_cr
    sw = fl.pk_sweep(ds, jnp.array([0.99, 1.01]) * a.U_cr, n_iter=12)
    assert float(sw.damping_ratio[0].min()) > 0 > float(sw.damping_ratio[1].min())


@pytest.mark.slow  # ≥ 15 s under load (compilation-bound); CI runs it in the slow pass
def test_lqs_state_space_and_case_note():
    st = iabse_structure()
    qs = fl.QuasiSteadySystem(st, lqs_model())
    r = fl.flutter_speed(qs, 60.0)
    # independent: the iabse-1.1a case file records LQS coupled flutter "near 24.1 m/s"
    assert r.status == RESULTS.successful and float(r.U_cr) == pytest.approx(24.1, abs=0.1)
    # invariant: frequency-independent FDs equivalent to LQS give the same determinant (no sweep needed)
    dq = fl.DerivativeSystem(st, QSDerivatives(2 * math.pi, math.pi / 2, 0.25, 0.0), B, RHO)
    E = np.asarray(call(dq.impedance, r.U_cr, r.omega_cr))
    assert abs(np.linalg.det(E)) < 1e-10


def test_eigen_damping_equals_simulator_growth():
    # independent: coupled RK4 time-domain run (jaxaero.simulate) started on the least stable eigenmode
    from jaxaero.simulate import simulate
    from jaxaero.wind.deterministic import SteadyWind

    st = iabse_structure()
    model = lqs_model()
    qs = fl.QuasiSteadySystem(st, model)
    for U in (20.0, 27.0):  # below and above the LQS flutter speed
        A = np.asarray(call(qs.state_matrix, U))
        w, V = scipy.linalg.eig(A)
        j = int(np.argmax(np.where(w.imag > 0, w.real, -np.inf)))
        lam, v = w[j], V[:, j] / np.max(np.abs(V[:2, j]))
        T, dt = 40.0, 0.01
        res = simulate(st, model, SteadyWind(U), dt=dt, n_steps=int(T / dt), eta0=v[:2].real, eta_dot0=v[2:].real,
                       save_every=100)
        exact = (v[:2, None] * np.exp(lam * np.asarray(res.t))[None]).real.T
        np.testing.assert_allclose(np.asarray(res.eta), exact, atol=1e-7 * np.abs(exact).max())
        assert (lam.real < 0) == (U < 24.0)


# ------------------------------------------------------------------------------------------ FD route


def test_iabse_fd_route_within_one_percent(tab_result):
    r = tab_result
    assert r.status == RESULTS.successful
    assert int(r.n_unresolved) == 0 and r.message() == "success"  # every sweep crossing below U_cr resolved
    assert abs(float(r.U_cr) / U_REF - 1) < 0.01  # docs/reference-values.md#iabse-1-1a-flutter
    # root check (invariant): E(U_cr, ω_cr) v = 0 for the flutter mode; with the analytic Theodorsen FDs
    # (instead of the spline table) the same point is a root to the table's interpolation accuracy
    E = np.asarray(call(fl.DerivativeSystem(iabse_structure(), flat_table(), B, RHO).impedance, r.U_cr, r.omega_cr))
    assert np.abs(E @ np.asarray(r.mode)).max() < 1e-10
    Ea = np.asarray(call(fl.DerivativeSystem(iabse_structure(), FlatPlateDerivatives(), B, RHO).impedance, r.U_cr,
                         r.omega_cr))
    assert abs(np.linalg.det(Ea)) < 1e-4 * np.abs(Ea).max() ** 2
    assert float(r.K_cr) == pytest.approx(B * 2 * math.pi * float(r.f_cr) / float(r.U_cr))
    assert 0.4 < float(r.K_cr) < 0.6 and FZ < float(r.f_cr) < FT  # coupled flutter between the modes


def test_pk_sweep_branches(tab_system, tab_result):
    Us = jnp.linspace(5.0, 100.0, 25)
    sw = fl.pk_sweep(tab_system, Us)
    assert sw.eigenvalues.shape == (25, 2)
    np.testing.assert_allclose(np.asarray(sw.frequency_hz[0]), [FZ, FT], rtol=2e-2)  # still-air limit
    # p-k damping of the torsional branch changes sign at U_cr (the root found by Newton)
    z = np.asarray(sw.damping_ratio[:, 1])
    k = np.argmax(z <= 0)
    assert Us[k - 1] < float(tab_result.U_cr) <= Us[k]
    # independent: at a p-k converged point, λ is an eigenvalue (scipy) of the state matrix at K = B Im λ/U
    lam = complex(sw.eigenvalues[10, 1])
    A = np.asarray(call(tab_system.pk_state_matrix, Us[10], lam.imag))
    assert np.min(np.abs(scipy.linalg.eigvals(A) - lam)) < 1e-6 * abs(lam)


def test_multimode_span_strip_integration():
    # invariant: z and θ modes with the same shape sin(πx/L) behave as the section with generalised
    # masses m Σw φ², I Σw φ² (the common factor cancels); modes sin(2πx/L) are discretely orthogonal
    # (trapezoid weights, zero end values) and do not couple, so the 4-mode U_cr is the smaller one.
    L = 1000.0
    x = np.linspace(0, L, 41)
    w = np.diff(x)[0]
    phi1, phi2 = np.sin(np.pi * x / L), np.sin(2 * np.pi * x / L)
    g1, g2 = w * np.sum(phi1**2), w * np.sum(phi2**2)
    shapes = np.zeros((41, 3, 4))
    shapes[:, 1, 0], shapes[:, 2, 1], shapes[:, 1, 2], shapes[:, 2, 3] = phi1, phi1, phi2, phi2
    st = span_model([M * g1, I * g1, M * g2, I * g2], [FZ, FT, 0.2, 0.5], [ZETA] * 4, shapes, x)
    G = np.asarray(fl.strip_tensor(st))
    assert abs(G[1, 2, 0, 3]) < 1e-9 * G[1, 2, 0, 1]  # discrete orthogonality
    r4 = fl.flutter_speed(fl.DerivativeSystem(st, flat_table(), B, RHO), U_MAX)
    sec = fl.flutter_speed(fl.DerivativeSystem(iabse_structure(), flat_table(), B, RHO), U_MAX)
    assert float(r4.U_cr) == pytest.approx(float(sec.U_cr), rel=1e-7)
    assert np.abs(np.asarray(r4.mode))[2:].max() < 1e-8


# ------------------------------------------------------------------------- gradients and vmap (IFT)


def _fd(f, sys, get, idx, h):
    up = eqx.tree_at(get, sys, get(sys).at[idx].add(h))
    dn = eqx.tree_at(get, sys, get(sys).at[idx].add(-h))
    return (f(up) - f(dn)) / (2 * h)


@pytest.mark.slow  # long reproduction (≈10 s on 2 cores): `pytest -m slow` in CI (#17)
def test_grad_and_vmap_fd_route(tab_system):
    """One vmapped value-and-grad over a batch of designs: values equal a loop, gradients equal central
    finite differences (rel 1e-5), and a design with NaN flutter derivatives is flagged on its own."""
    f = lambda s: fl.flutter_speed(s, U_MAX).U_cr  # noqa: E731

    def variant(ft, a1):
        s = eqx.tree_at(lambda s: s.structure.frequency_hz, tab_system, jnp.array([FZ, ft]))
        return eqx.tree_at(lambda s: s.derivatives.values, s, s.derivatives.values.at[:, 2, 0].multiply(a1))

    designs = [variant(FT, 1.0), variant(0.2, 1.0), variant(0.35, 1.0), variant(FT, np.nan), variant(0.3, 0.9)]
    batch = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *designs)
    def value(s):
        r = fl.flutter_speed(s, U_MAX)
        return r.U_cr, r.status

    (out, status), g = eqx.filter_vmap(eqx.filter_value_and_grad(value, has_aux=True))(batch)
    out, st = np.asarray(out), status_name(status)
    assert st[3] == "nonfinite" and np.isnan(out[3])  # the NaN table breaks only its own design
    for i in (0, 1, 2, 4):
        assert st[i] == "successful"
        assert out[i] == pytest.approx(float(f(designs[i])), rel=1e-10)  # vmap equals a loop
    g0 = jax.tree_util.tree_map(lambda x: x[0], g)
    kc = int(np.argmin(np.abs(KTAB - 0.49)))  # K_cr ≈ 0.49
    checks = [
        (lambda s: s.structure.frequency_hz, 1, 1e-6),
        (lambda s: s.structure.damping_ratio, 1, 1e-6),
        (lambda s: s.structure.modal_mass, 0, 1.0),
        (lambda s: s.structure.mode_shapes, (0, 2, 1), 1e-6),
        (lambda s: s.derivatives.values, (kc, 2, 0), 1e-5),  # A1* at the knot nearest K_cr
        (lambda s: s.derivatives.values, (kc, 1, 2), 1e-5),  # H3*
        (lambda s: s.derivatives.values, (kc + 1, 2, 1), 1e-5),  # A2*
        (lambda s: s.rho, (), 1e-6),
    ]
    for get, idx, h in checks:
        fdv = float(_fd(f, designs[0], get, idx, h))  # independent: central finite difference
        assert float(get(g0)[idx]) == pytest.approx(fdv, rel=1e-5)


def test_grad_state_space_static_slopes():
    qs = fl.QuasiSteadySystem(iabse_structure(), lqs_model())
    f = lambda s: fl.flutter_speed(s, 60.0).U_cr
    g = eqx.filter_grad(f)(qs)
    for get, idx, h in [
        (lambda s: s.model.coefficients.slopes, 1, 1e-6),
        (lambda s: s.model.coefficients.slopes, 2, 1e-6),
        (lambda s: s.model.aero_centre, 1, 1e-7),
        (lambda s: s.structure.frequency_hz, 0, 1e-7),
    ]:
        fdv = float(_fd(f, qs, get, idx, h))
        assert float(get(g)[idx]) == pytest.approx(fdv, rel=1e-5)


# -------------------------------------------------------------------------------------------- status


def test_no_flutter_below_u_max(tab_system):
    r = fl.flutter_speed(tab_system, 60.0)  # U_cr ≈ 77 m/s and U_d ≈ 90 m/s are above 60 m/s
    assert r.status == RESULTS.no_instability and np.isnan(float(r.U_cr)) and np.isnan(float(r.U_divergence))


def test_static_divergence_reported():
    # theory: torsion-only LQS section, M = ½ρU²B² C_M' θ → U_d = sqrt(2 k_θ / (ρ B² C_M'))
    st = section_model(M, I, FT, ZETA, dofs="t")
    qs = fl.QuasiSteadySystem(st, lqs_model(aero_centre=(0.0, 0.0, 0.0)))
    r = fl.flutter_speed(qs, U_MAX)
    Ud = math.sqrt(2 * I * (2 * math.pi * FT) ** 2 / (RHO * B**2 * math.pi / 2))
    assert r.status == RESULTS.static_divergence
    assert float(r.U_divergence) == pytest.approx(Ud, rel=1e-8)
    assert np.isnan(float(r.U_cr))


@functools.lru_cache(maxsize=None)
def _bluff_table():
    """Synthetic bluff-section FDs: A2*(K) = 0.3/K − 0.15 (> 0 at low K), everything else zero."""
    vals = np.zeros((KTAB.size, 3, 6))
    vals[:, 2, 1] = 0.3 / KTAB - 0.15
    return TabulatedFlutterDerivatives(KTAB, vals)


def test_torsional_single_mode_flutter():
    # theory (single DOF): I θ̈ + (2ζIω − ½ρB⁴ω A2) θ̇ + k θ = 0 → flutter when A2(K) = 4ζI/(ρB⁴) at
    # ω = ω_θ (A3 = 0), i.e. K* = 0.3/(0.15 + 4ζI/(ρB⁴)), U_cr = B ω_θ / K*.
    a2 = 4 * ZETA * I / (RHO * B**4)
    U_th = B * 2 * math.pi * FT / (0.3 / (0.15 + a2))
    r2 = fl.flutter_speed(fl.DerivativeSystem(iabse_structure(), _bluff_table(), B, RHO), U_MAX)
    # only A2* is non-zero, so the heave mode carries no aerodynamic force: the single-DOF theory applies
    assert r2.status == RESULTS.successful and float(r2.U_cr) == pytest.approx(U_th, rel=1e-5)
    assert float(fl.torsional_participation(iabse_structure(), r2)) > 0.999
    assert float(fl.torsional_participation(iabse_structure(), fl.flutter_speed(
        fl.DerivativeSystem(iabse_structure(), flat_table(), B, RHO), U_MAX))) < 0.99  # coupled flutter
    # MBM (no aerodynamic coupling, FDs at the still-air frequency) sees this torsional flutter
    # (A3 = 0, so ω stays ω_θ: same theory value up to the 400-point sweep interpolation)
    U_mbm, _, _ = fl.mbm_flutter(fl.DerivativeSystem(iabse_structure(), _bluff_table(), B, RHO), U_MAX)
    assert float(U_mbm) == pytest.approx(U_th, rel=2e-3)


def test_mbm_cmbm_flat_plate():
    ds = fl.DerivativeSystem(iabse_structure(), flat_table(), B, RHO)
    U_mbm, _, _ = fl.mbm_flutter(ds, U_MAX)
    assert np.isnan(float(U_mbm))  # theory: flat-plate A2* < 0 → no single-mode flutter without coupling
    U_cmbm, _, _ = fl.cmbm_flutter(ds, U_MAX)
    # CMBM keeps the coupling: near the p-k root (within the frequency-lag difference, ~0.5 %)
    assert float(U_cmbm) == pytest.approx(float(fl.flutter_speed(ds, U_MAX).U_cr), rel=5e-3)


def test_k_outside_table_policy():
    # policy (module docstring): an "error" table is read with held end values inside the flutter
    # routines and the result is flagged K_OUT_OF_RANGE when K_cr (≈ 0.49) is outside the table
    Kt = np.geomspace(0.8, 12.0, KTAB.size)
    ds = fl.DerivativeSystem(iabse_structure(), TabulatedFlutterDerivatives(Kt, FlatPlateDerivatives()(Kt)), B, RHO)
    r = fl.flutter_speed(ds, U_MAX)
    assert status_name(r.status) in ("k_out_of_range", "no_instability", "static_divergence")
    assert not bool(r.ok) or float(r.K_cr) < 0.8
    with pytest.raises(ValueError, match="outside the tabulated range"):
        ds.derivatives(0.5)  # direct evaluation keeps the table's own "error" policy


@pytest.mark.slow  # ≥ 15 s under load (compilation-bound); CI runs it in the slow pass
def test_singular_mass_matrix_and_mass_offset_in_one_batch(tab_result):
    with pytest.raises(ValueError, match="positive definite"):
        MatrixStructure(np.zeros((2, 2)), np.eye(2), np.eye(2), np.eye(3)[None, :, 1:])
    base = typical_section(M, I, FZ, FT, ZETA)

    def design(e, scale):
        # typical_section algebra (mass centre e downstream): M = [[m, −me], [−me, I + me²]]
        ie = I + M * e**2
        mass = jnp.array([[M, -M * e], [-M * e, ie]]) * jnp.array([[1.0, 1.0], [1.0, scale]])
        wz, wt = 2 * jnp.pi * FZ, 2 * jnp.pi * FT
        st = MatrixStructure(mass, jnp.diag(jnp.stack([2 * ZETA * M * wz, 2 * ZETA * ie * wt])),
                             jnp.diag(jnp.stack([M * wz**2, ie * wt**2])), base.mode_shapes)
        return fl.flutter_speed(fl.DerivativeSystem(st, flat_table(), B, RHO), U_MAX)

    out = jax.vmap(design)(jnp.array([0.0, 1.5, 0.0]), jnp.array([1.0, 1.0, 0.0]))  # design 2: singular M
    st = status_name(out.status)
    # a zero torsional mass is a structural input outside its domain: invalid_input (issue #30), not a
    # nonfinite sweep
    assert st[0] == "successful" and st[1] == "successful" and st[2] == "invalid_input"
    assert np.isnan(float(out.U_cr[2]))
    # invariant: e = 0 is the uncoupled section
    assert float(out.U_cr[0]) == pytest.approx(float(tab_result.U_cr), rel=1e-9)
    # theory: a mass centre downstream of the elastic axis lowers the flutter speed
    assert float(out.U_cr[1]) < float(out.U_cr[0])


# --------------------------------------------------------------------- reference axis, mass offset


def test_reference_axis_shift_invariance():
    # invariant: the same physical section described about two axes (structure by q_old = T q_new,
    # FDs by ShiftedFlutterDerivatives) has the same flutter determinant at every (U, ω), hence the
    # same U_cr, f_cr and flutter mode
    ts = typical_section(M, I, FZ, FT, ZETA, offset=1.5)
    d0 = fl.DerivativeSystem(ts, flat_table(), B, RHO)
    a = 3.1
    d1 = fl.DerivativeSystem(fl.shift_structure(ts, a), fl.ShiftedFlutterDerivatives(flat_table(), a / B), B, RHO)
    for U, om in [(20.0, 0.7), (70.0, 1.2), (110.0, 1.5)]:
        np.testing.assert_allclose(np.asarray(call(d1.impedance, U, om)), np.asarray(call(d0.impedance, U, om)),
                                   rtol=1e-12, atol=1e-14)
    # theory: shifting the plate's FDs to the quarter chord upstream (ē = −1/4) gives a zero
    # quasi-steady moment slope: K²A3* → C_M' − C_L'/4 = 0; the lift rows are unchanged
    sh = fl.ShiftedFlutterDerivatives(FlatPlateDerivatives(), -0.25)
    Ks = 1e-3
    assert float(Ks**2 * call(sh, Ks)[2, 2]) == pytest.approx(0.0, abs=2e-2)
    # theory: lift due to z (H1*, H4*) does not depend on the reference axis
    np.testing.assert_allclose(np.asarray(call(sh, 0.5)[1, [0, 3]]),
                               np.asarray(call(FlatPlateDerivatives(), 0.5)[1, [0, 3]]), rtol=1e-12)


def test_selberg():
    # theory: Selberg (Dyrbye & Hansen variant) for the IABSE plate, a few % from 77.45
    # (docs/reference-values.md#iabse-1-1a-flutter)
    u = float(fl.selberg(B, M, I, FZ, FT, RHO))
    assert abs(u / U_REF - 1) < 0.03


# ---------------------------------------------------------------------------------------------- CLI


def test_cli_json(capsys):
    import argparse
    import json

    from jaxaero.cli import flutter as flutter_cli

    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="cmd")
    flutter_cli.add_subparser(sub)
    args = parser.parse_args(["flutter", "--json", "--method", "rfa"])
    assert flutter_cli.run(args) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("U_cr", "f_cr", "K_cr", "status", "method", "sensitivities"):
        assert key in out
    # docs/reference-values.md#iabse-1-1a-flutter
    assert out["status"] == "successful" and abs(out["U_cr"] / U_REF - 1) < 0.01
    args = parser.parse_args(["flutter", "--json", "--method", "rfa", "--u-max", "50"])
    assert flutter_cli.run(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["U_cr"] is None and out["status"] == "no_instability"


# ------------------------------------------------------- second derivatives (optimistix ImplicitAdjoint)


def _scaled_system(base, p, chord_of=lambda s: s):
    """``base`` with f_z, f_θ, ζ_θ, the torsional modal mass, B and ρ multiplied by p (6,) (p = 1: base).
    ``chord_of`` locates the object carrying B and ρ (the system, or its force model)."""
    st = base.structure
    s = eqx.tree_at(lambda s: s.structure.frequency_hz, base, st.frequency_hz * p[:2])
    s = eqx.tree_at(lambda s: s.structure.damping_ratio, s, st.damping_ratio.at[1].multiply(p[2]))
    s = eqx.tree_at(lambda s: s.structure.modal_mass, s, st.modal_mass.at[1].multiply(p[3]))
    s = eqx.tree_at(lambda s: chord_of(s).B, s, chord_of(base).B * p[4])
    return eqx.tree_at(lambda s: chord_of(s).rho, s, chord_of(base).rho * p[5])


def _check_hvp(ucr, n_dirs=2):
    """H·t (forward-over-reverse through the implicit adjoint) equals central finite differences of the
    exact gradient (independent), relative 1e-6, for random directions t; and dU_cr/dp is not trivial."""
    p0 = jnp.ones(6)
    grad = jax.jit(jax.grad(ucr))
    hvp = jax.jit(lambda p, t: jax.jvp(jax.grad(ucr), (p,), (t,))[1])
    g0 = np.asarray(grad(p0))
    assert np.all(np.isfinite(g0)) and np.abs(g0).min() > 0
    rng = np.random.default_rng(12)
    # relative parameter step: the difference to the exact H·t falls as h² (measured: 1.9e-5, 1.9e-7, 1.9e-9
    # at h = 1e-3, 1e-4, 1e-5 for the FD route), i.e. it is the finite-difference truncation only
    h = 2e-5
    for _ in range(n_dirs):
        t = jnp.asarray(rng.normal(size=6))
        exact = np.asarray(hvp(p0, t))
        fd = (np.asarray(grad(p0 + h * t)) - np.asarray(grad(p0 - h * t))) / (2 * h)
        assert np.linalg.norm(exact - fd) < 1e-6 * np.linalg.norm(exact), (exact, fd)


@pytest.mark.slow  # long reproduction (≈9 s on 2 cores): `pytest -m slow` in CI (#17)
def test_hessian_vector_product_of_ucr_fd_route(tab_system):
    _check_hvp(lambda p: fl.flutter_speed(_scaled_system(tab_system, p), U_MAX).U_cr)


@pytest.mark.slow  # long reproduction (≈10 s on 2 cores): `pytest -m slow` in CI (#17)
def test_hessian_vector_product_of_ucr_state_space_route():
    from jaxaero.forces.unsteady import LinearUnsteady

    base = fl.LinearModelSystem(iabse_structure(), LinearUnsteady(flat_plate_jones(), B, RHO))
    _check_hvp(lambda p: fl.flutter_speed(_scaled_system(base, p, lambda s: s.model), U_MAX).U_cr)


@pytest.mark.slow  # long reproduction (≈9 s on 2 cores): `pytest -m slow` in CI (#17)
def test_divergence_speed_and_its_derivatives_are_exact():
    # theory: torsion-only LQS section, U_d = sqrt(2 k_θ / (ρ B² C_M')), so dU_d/dρ = −U_d/(2ρ) and
    # d²U_d/dρ² = 3 U_d/(4ρ²): the state-space root (det A(U) = 0, Newton) and its implicit first and
    # second derivatives, and the closed form of the FD route, against these formulas
    st = section_model(M, I, FT, ZETA, dofs="t")
    Ud = math.sqrt(2 * I * (2 * math.pi * FT) ** 2 / (RHO * B**2 * math.pi / 2))
    qs = fl.QuasiSteadySystem(st, lqs_model(aero_centre=(0.0, 0.0, 0.0)))
    r = fl.divergence_speed(qs, U_MAX)
    assert r.status == RESULTS.successful and float(r.U_divergence) == pytest.approx(Ud, rel=1e-10)

    def ud(rho):
        return fl.divergence_speed(eqx.tree_at(lambda s: s.model.rho, qs, rho), U_MAX).U_divergence

    assert float(jax.grad(ud)(RHO)) == pytest.approx(-Ud / (2 * RHO), rel=1e-8)
    assert float(jax.grad(jax.grad(ud))(RHO)) == pytest.approx(3 * Ud / (4 * RHO**2), rel=1e-8)
    dq = fl.DerivativeSystem(st, QSDerivatives(2 * math.pi, math.pi / 2, 0.25, 0.0), B, RHO)
    assert float(fl.divergence_speed(dq, U_MAX).U_divergence) == pytest.approx(Ud, rel=1e-6)  # K0 = 1e-4 read
    none = fl.divergence_speed(qs, 0.5 * Ud)
    assert none.status == RESULTS.no_instability and np.isnan(float(none.U_divergence))
    with pytest.raises(Exception, match="no flutter|divergence"):
        fl.divergence_speed(qs, 0.5 * Ud, throw=True)


# ------------------------------------------------------------------ one state-space system, any model


@pytest.mark.slow  # long reproduction (≈8 s on 2 cores): `pytest -m slow` in CI (#17)
def test_linear_model_system_equals_rational_and_quasi_steady_systems():
    # invariant: the state space assembled from a linear model's realisation (state_space(U)) is the
    # RationalSystem (Roger RFA, here R.T. Jones) and the QuasiSteadySystem (LQS, N = 0) of the same
    # aerodynamics: same matrices, same U_cr to 1e-10
    from jaxaero.forces.unsteady import LinearUnsteady

    st = iabse_structure()
    pairs = [
        (fl.LinearModelSystem(st, LinearUnsteady(flat_plate_jones(), B, RHO)),
         fl.RationalSystem(st, flat_plate_jones(), B, RHO), U_MAX),
        (fl.LinearModelSystem(st, lqs_model()), fl.QuasiSteadySystem(st, lqs_model()), 60.0),
    ]
    for lin, ref, umax in pairs:
        assert lin.n_states == ref.n_states
        for U in (10.0, 50.0):
            A, Ar = np.asarray(call(lin.state_matrix, U)), np.asarray(call(ref.state_matrix, U))
            np.testing.assert_allclose(A, Ar, rtol=1e-12, atol=1e-12 * np.abs(Ar).max())
        a, b = fl.flutter_speed(lin, umax), fl.flutter_speed(ref, umax)
        assert a.status == RESULTS.successful
        assert float(a.U_cr) == pytest.approx(float(b.U_cr), rel=1e-10)
        assert float(a.omega_cr) == pytest.approx(float(b.omega_cr), rel=1e-10)
    # the memoryless linearisation refuses a model with lag states (typed: its realisation has N = 2)
    with pytest.raises(ValueError, match="lag states"):
        fl.QuasiSteadySystem(st, LinearUnsteady(flat_plate_jones(), B, RHO))
    with pytest.raises(ValueError, match="AbstractLinearForceModel"):
        fl.LinearModelSystem(st, _NotAForceModel())


class _NotAForceModel(AbstractFlutterDerivatives):
    """Not a force model at all (a stand-in for 'no state_space capability')."""

    def __call__(self, K):
        return jnp.zeros(jnp.shape(K) + (3, 6))


@pytest.mark.slow  # ≥ 15 s under load (compilation-bound); CI runs it in the slow pass
def test_linear_model_system_vmaps_over_designs():
    # vmap over torsional frequencies equals a loop (state-space route through state_space(U))
    from jaxaero.forces.unsteady import LinearUnsteady

    base = fl.LinearModelSystem(iabse_structure(), LinearUnsteady(flat_plate_jones(), B, RHO))

    def design(ft):
        return fl.flutter_speed(eqx.tree_at(lambda s: s.structure.frequency_hz, base, jnp.stack([jnp.asarray(FZ), ft])),
                                U_MAX)

    fts = jnp.array([0.25, FT, 0.32])
    out = jax.vmap(design)(fts)
    assert list(status_name(out.status)) == ["successful"] * 3
    for i, ft in enumerate(fts):
        assert float(out.U_cr[i]) == pytest.approx(float(design(ft).U_cr), rel=1e-10)
    assert np.all(np.diff(np.asarray(out.U_cr)) > 0)  # theory: wider frequency separation, higher U_cr


# ----------------------------------------------------------------------------- root-finder failures


@pytest.mark.slow  # long reproduction (≈7 s on 2 cores): `pytest -m slow` in CI (#17)
def test_non_convergence_is_a_status_not_an_exception(tab_system):
    # one Newton step from the sweep's interpolated seed cannot meet |Δy| ≤ 1e-11 (invariant of Newton
    # from an O(1e-3) seed error): status not_converged, NaN U_cr, inside jit and vmap; throw=True raises
    r = fl.flutter_speed(tab_system, U_MAX, max_steps=1)
    assert r.status == RESULTS.not_converged and np.isnan(float(r.U_cr)) and not bool(r.ok)
    # the sweep's crossing below U_max (the flutter point near 77 m/s) seeded a solve that failed: reported
    assert int(r.n_unresolved) >= 1
    assert r.message().startswith(RESULTS[RESULTS.not_converged]) and "first flutter point may be lower" in r.message()
    batch = jax.vmap(lambda n: fl.flutter_speed(tab_system, U_MAX * n, max_steps=1).status)(jnp.array([1.0, 0.5]))
    assert list(status_name(batch)) == ["not_converged", "no_instability"]
    with pytest.raises(Exception, match="did not converge"):
        fl.flutter_speed(tab_system, U_MAX, max_steps=1, throw=True)
    assert fl.flutter_speed(tab_system, U_MAX, throw=True).status == RESULTS.successful


def test_failed_solves_below_the_kept_root_are_counted():
    # the definition of FlutterResult.n_unresolved on hand-made seeds: bracketed (a damping sign change),
    # defined, Newton failed, below the kept root; a dip (not bracketed), a solve above the kept root, a
    # converged one and an undefined seed do not count
    from jaxaero.flutter.roots import _Roots, _Seeds, _unresolved_below, unresolved_warning

    n = 6
    seeds = _Seeds(U=jnp.array([50.0, 40.0, 55.0, 60.0, 70.0, 45.0]), omega=jnp.ones(n), v=jnp.ones((n, 2)),
                   k=jnp.zeros(n, int), branch=jnp.zeros(n, int),
                   bracketed=jnp.array([True, False, True, True, True, True]),
                   exists=jnp.array([True, True, True, True, True, False]))
    failed, ok = RESULTS.not_converged._value, RESULTS.successful._value
    codes = jnp.array([failed, failed, ok, ok, failed, failed])
    roots = _Roots(y=jnp.zeros((n, 6)), c=jnp.zeros((n, 6)), ok=codes == ok,
                   status=eqx.tree_at(lambda item: item._value, RESULTS.successful, codes))
    assert int(_unresolved_below(seeds, roots, 60.0)) == 1  # the 50 m/s seed only
    assert int(_unresolved_below(seeds, roots, 80.0)) == 2  # and the 70 m/s one
    assert int(_unresolved_below(seeds, roots, 45.0)) == 0
    assert unresolved_warning(0) == "" and "2 damping sign change(s)" in unresolved_warning(2)


def test_branch_modes_by_participation_not_by_order():
    # The IABSE section with its modes listed torsion first (mode 0: θ, 0.278 Hz; mode 1: z, 0.100 Hz).
    # p-k branches follow still-air frequency (branch 0 = heave = structure mode 1), so "branch j is mode j"
    # would swap the labels; the kinetic-energy participation M_ii|η_i|² of each branch's eigenvector
    # (uncoupled still-air modes: one entry non-zero, theory) names them right.
    from jaxaero.flutter.tracking import branch_modes, tracked_sweep

    st = iabse_structure()
    p = [1, 0]
    Mm, Cm, Km = (np.asarray(a)[np.ix_(p, p)] for a in (st.mass_matrix(), st.damping_matrix(),
                                                          st.stiffness_matrix()))
    swapped = MatrixStructure(Mm, Cm, Km, np.asarray(st.mode_shapes)[..., p], st.weights)
    sw = fl.pk_sweep(fl.DerivativeSystem(swapped, flat_table(), B, RHO), jnp.linspace(5.0, 60.0, 12))
    f0 = np.asarray(sw.frequency_hz)[0]
    assert f0[0] < f0[1]  # branch 0 is the lower-frequency (heave) branch
    assert branch_modes(sw, swapped).tolist() == [1, 0]
    assert branch_modes(sw).tolist() == [1, 0]  # unweighted |η|² agrees for uncoupled modes
    assert tracked_sweep(sw, swapped, B).labels == ("heave (z), 0.100 Hz", "torsion (θ), 0.278 Hz")
    # the state-space route labels its branches (one of each conjugate pair) the same way
    es = fl.eigen_sweep(fl.RationalSystem(swapped, flat_plate_jones(), B, RHO), jnp.linspace(5.0, 60.0, 12))
    assert tracked_sweep(es, swapped, B).labels == ("heave (z), 0.100 Hz", "torsion (θ), 0.278 Hz")
