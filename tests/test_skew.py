"""Skew-wind coefficient data, geometry, symmetry and the 2D / 2D+1D / cosine-rule / 3D load models (C22)."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

from identification.polynomials import COSTA2022_DEGREES, Polynomial1D, costa2022_constraints, fit_bivariate
from jaxaero.aero.skew import (
    SKEW_COEFFICIENTS,
    CosineRuleSkewCoefficients,
    NormalSectionCoefficients,
    PolynomialSkewCoefficients,
    TwoDSkewCoefficients,
    U_yz_ratio,
    load_bjornafjord,
    symmetry_transform,
    theta_yz,
    wind_unit_vectors,
)
from jaxaero.aero.static import PolynomialStaticCoefficients
from jaxaero.forces.base import Kinematics, WindSample
from jaxaero.forces.quasi_steady import QuasiSteady
from jaxaero.forces.skew import (
    Skew2D,
    Skew3D,
    SkewCosineRule,
    buffeting_matrix_3d,
    linearise_skew,
    make_skew_model,
)

DATA = load_bjornafjord()
H = 0.5 * math.pi
B_DECK = 31.0
DEG = COSTA2022_DEGREES  # the C22 degrees: "max" 3 for C_x, 4 for the other five
# an arbitrary smooth normal-wind section (C_y, C_z, C_rx)(θ) (values typical of the C22 girder)
NORMAL = NormalSectionCoefficients((Polynomial1D([0.072, 0.02, -1.5]), Polynomial1D([-0.147, 3.6, 2.0]),
                                    Polynomial1D([-0.012, -1.0, 0.5])))


@pytest.fixture(scope="module")
def coef():
    fits = [fit_bivariate(DATA.beta_rad, DATA.theta_rad, DATA.column(n), DEG[n], costa2022_constraints(n))
            for n in SKEW_COEFFICIENTS]
    return PolynomialSkewCoefficients(fits)


def _samples(n=5, seed=0, v=True, motion=True):
    r = np.random.default_rng(seed)
    kin = Kinematics(jnp.asarray(r.normal(size=(n, 3)) * [0.1, 0.1, 0.02] * motion),
                     jnp.asarray(r.normal(size=(n, 3)) * [0.5, 0.5, 0.02] * motion), jnp.zeros((n, 3)))
    wind = WindSample.frozen(jnp.full(n, 30.0), jnp.asarray(r.normal(size=n) * 4),
                             jnp.asarray(r.normal(size=n) * 3 * v), jnp.asarray(r.normal(size=n) * 2))
    return kin, wind


def test_data_matches_c22_appendix():
    # Spot values of the C22 author's full-precision data file (shared/data, issue #18), which the
    # printed Tables A1–A5 round to 3 significant figures (e.g. C_z(29.93°, 2.60°) = 0.1180021, printed
    # 0.118, where the earlier transcription of a damaged print had 0.119).
    assert DATA.values.shape == (30, 6)
    k = np.flatnonzero((DATA.beta_deg == 0.0) & (DATA.theta_deg == 0.0))[0]
    assert DATA.column("Cz")[k] == -1.468034707e-01 and DATA.column("Cy")[k] == 7.108606784e-02
    k = np.flatnonzero((DATA.beta_deg == 49.93871) & (DATA.theta_deg == -1.931854))[0]
    assert DATA.column("Crx")[k] == 2.296065674e-03
    k = np.flatnonzero((np.round(DATA.beta_deg, 2) == 29.93) & (np.round(DATA.theta_deg, 2) == 2.60))[0]
    assert DATA.column("Cz")[k] == 1.180021407e-01
    # rounding the full-precision values to 3 significant figures gives the printed tables (≤ half an
    # ulp of the 3rd digit): the two sources agree
    nz = DATA.values != 0
    rel = np.abs(DATA.values[nz] - np.asarray([float(f"{v:.2e}") for v in DATA.values[nz]])) / np.abs(DATA.values[nz])
    assert rel.max() <= 5e-3
    assert DATA.uncertain.sum() == 0  # the author's data file has no reconstructed values
    assert DATA.forced_zero.sum() == 15 and np.all(DATA.values[DATA.forced_zero] == 0.0)  # β = 0: C_x, C_ry, C_rz
    assert np.all(DATA.beta_deg[DATA.forced_zero.any(axis=1)] == 0.0)
    assert "Costa" in DATA.source and "full precision" in DATA.source


def test_geometry_eq6_eq11():
    # Wind axes orthonormal and right-handed; the y–z projection of e_u reproduces C22 eqs. 6 and 11.
    b, t = jnp.array([0.0, 0.4, 1.2, 2.0, -0.7]), jnp.array([0.0, 0.05, -0.1, 0.2, 0.3])
    eu, ev, ew = wind_unit_vectors(b, t)
    F = jnp.stack([eu, ev, ew], axis=-2)
    np.testing.assert_allclose(F @ jnp.swapaxes(F, -1, -2), np.broadcast_to(np.eye(3), (5, 3, 3)), atol=1e-15)
    np.testing.assert_allclose(jnp.cross(eu, ev), ew, atol=1e-15)
    np.testing.assert_allclose(jnp.arctan2(-eu[:, 0], eu[:, 1]), b, atol=1e-15)  # β = atan2(−U_x, U_y)
    np.testing.assert_allclose(U_yz_ratio(b, t), jnp.hypot(eu[:, 1], eu[:, 2]), atol=1e-15)
    m = jnp.abs(b) < H
    np.testing.assert_allclose(theta_yz(b, t)[m], jnp.arcsin(jnp.sin(t) / U_yz_ratio(b, t))[m], atol=1e-14)


def test_symmetry_transform_table():
    # β* and T_sym derived from the two reflections (module docstring of jaxaero.aero.skew).
    bs, T = symmetry_transform(jnp.deg2rad(jnp.array([30.0, -30.0, 150.0, -150.0, 180.0, 390.0])))
    np.testing.assert_allclose(jnp.rad2deg(bs), [30, 30, 30, 30, 0, 30], atol=1e-12)
    np.testing.assert_array_equal(T, [[1, 1, 1, 1, 1, 1], [-1, 1, 1, 1, -1, -1], [1, -1, 1, -1, 1, -1],
                                      [-1, -1, 1, -1, -1, 1], [1, -1, 1, -1, 1, -1], [1, 1, 1, 1, 1, 1]])


@pytest.mark.parametrize("linear", [False, True])
def test_3d_with_2d_equivalent_coefficients_is_the_2d_approach(linear):
    # Identity of formulations: eq. 10 fed with the eq. 12 coefficients (symmetry-extended) is eq. 8,
    # for any yaw, turbulence and motion (independent code paths).
    kin, wind = _samples()
    for beta in (0.0, 0.5, 1.3, 2.4, -1.0):
        m3 = Skew3D(TwoDSkewCoefficients(NORMAL), B_DECK, beta_rad=beta, aero_centre=0.25, linear=linear)
        m2 = Skew2D(NORMAL, B_DECK, beta_rad=beta, aero_centre=0.25, linear=linear)
        np.testing.assert_allclose(m3.loads(None, 0.0, kin, wind), m2.loads(None, 0.0, kin, wind),
                                   rtol=1e-10, atol=1e-8)


def test_3d_with_cosine_coefficients_is_the_cosine_rule():
    kin, wind = _samples(seed=1)
    for beta in (0.0, 0.5, 1.3, 2.4, -2.9):
        m3 = Skew3D(CosineRuleSkewCoefficients(NORMAL), B_DECK, beta_rad=beta)
        mc = SkewCosineRule(NORMAL, B_DECK, beta_rad=beta)
        np.testing.assert_allclose(m3.loads(None, 0.0, kin, wind), mc.loads(None, 0.0, kin, wind),
                                   rtol=1e-10, atol=1e-8)


def test_3d_reduces_to_2d_at_zero_yaw(coef):
    # β = 0, no lateral turbulence: β̃ = 0 exactly, so eq. 10 with the bivariate fit equals eq. 8 with its
    # β = 0 section (nonlinear, with motion); x, ry, rz vanish by the Table 2 No. 1 constraints.
    kin, wind = _samples(v=False)
    m3 = make_skew_model("3D", coef, B_DECK, aero_centre=0.25)
    m2 = make_skew_model("2D", coef, B_DECK, aero_centre=0.25)
    l3, l2 = m3.loads(None, 0.0, kin, wind), m2.loads(None, 0.0, kin, wind)
    np.testing.assert_allclose(l3, l2, rtol=1e-10, atol=1e-7)
    # linearised with lateral turbulence too: ∂C/∂β(0, θ) = 0 (Table 2 No. 8) ⇒ y, z, rx agree
    kin, wind = _samples(seed=2)
    l3 = make_skew_model("3D", coef, B_DECK, linear=True).loads(None, 0.0, kin, wind)
    l2 = make_skew_model("2D", coef, B_DECK, linear=True).loads(None, 0.0, kin, wind)
    np.testing.assert_allclose(l3[:, 1:4], l2[:, 1:4], rtol=1e-9, atol=1e-7)


def test_2d_equals_cosine_rule_at_zero_inclination_and_differs_by_theory_in_w():
    # U_yz = U cos β and θ_yz = θ hold exactly when θ̃ = 0 (no w, no motion): 2D ≡ cosine rule.  In w the
    # linearised lift differs by the factor 1/cos β (δθ_yz = w/(U cos β) vs δθ = w/U): theory.
    r = np.random.default_rng(3)
    kin = Kinematics.still((4,))
    wind = WindSample.frozen(jnp.full(4, 30.0), jnp.asarray(r.normal(size=4) * 3), jnp.zeros(4), jnp.zeros(4))
    for beta in (0.9, 2.2):
        m2 = Skew2D(NORMAL, B_DECK, beta_rad=beta)
        mc = SkewCosineRule(NORMAL, B_DECK, beta_rad=beta)
        l2 = m2.loads(None, 0.0, kin, wind)
        np.testing.assert_allclose(l2, mc.loads(None, 0.0, kin, wind), rtol=1e-12, atol=1e-9)
        (lin2, _), (linc, _) = linearise_skew(m2, 30.0), linearise_skew(mc, 30.0)
        np.testing.assert_allclose(lin2.buffeting[1, 2] * abs(math.cos(beta)), linc.buffeting[1, 2], rtol=1e-10)
        np.testing.assert_allclose(lin2.buffeting[:, 0], linc.buffeting[:, 0], rtol=1e-10, atol=1e-9)


def test_linear_3d_equals_closed_form(coef):
    # jvp linearisation of the nonlinear eq. 10 = f = ½ρU B^p [2C u + C^β v/cos θ + C^θ w] (theory).
    for beta, theta in ((1.2, 0.05), (-2.5, -0.04)):
        m = Skew3D(coef, B_DECK, beta_rad=beta, theta_rad=theta, linear=True)
        _, Bw = linearise_skew(m, 30.0)
        ref = buffeting_matrix_3d(coef, 30.0, B_DECK, beta_rad=beta, theta_rad=theta)
        np.testing.assert_allclose(Bw, ref, rtol=1e-10, atol=1e-9 * float(jnp.abs(ref).max()))
        # the linear model is the tangent of the nonlinear one: error O(ε²)
        kin, wind = _samples(seed=4)
        mn = Skew3D(coef, B_DECK, beta_rad=beta, theta_rad=theta)
        errs = []
        for eps in (1e-2, 5e-3):
            k = Kinematics(kin.q * eps, kin.qdot * eps, kin.qddot)
            w = WindSample.frozen(wind.U, wind.u * eps, wind.v * eps, wind.w * eps)
            errs.append(float(jnp.max(jnp.abs(mn.loads(None, 0.0, k, w) - m.loads(None, 0.0, k, w)))))
        assert 3.0 < errs[0] / errs[1] < 5.0


def test_2d_at_zero_yaw_equals_the_2d_quasi_steady_model():
    # Independent implementation: jaxaero.forces.quasi_steady.QuasiSteady (wind axes D, L, M) with the
    # same section written in body axes, C_y = C_D cos α − C_L sin α, C_z = C_D sin α + C_L cos α,
    # C_rx = −C_M.  β = 0, all motion terms, nonlinear.
    static = PolynomialStaticCoefficients([[0.08, 0.0, 1.0], [-0.15, 4.0, 0.0], [0.01, 1.1, 0.0]])

    class Body(NormalSectionCoefficients):
        def __call__(self, a):
            c = static(a)
            return jnp.stack([c[..., 0] * jnp.cos(a) - c[..., 1] * jnp.sin(a),
                              c[..., 0] * jnp.sin(a) + c[..., 1] * jnp.cos(a), -c[..., 2]], axis=-1)

    kin, wind = _samples(seed=5, v=False)
    qs = QuasiSteady(static, B_DECK, rho=1.25, aero_centre=(0.25, 0.25, 0.25))
    sk = Skew2D(Body(NORMAL.functions), B_DECK, rho=1.25, aero_centre=0.25)
    np.testing.assert_allclose(sk.forces(None, 0.0, kin, wind), qs.forces(None, 0.0, kin, wind), rtol=1e-10, atol=1e-8)


def test_2d_plus_1d_axial_force(coef):
    # 2D+1D adds f_x = −½ρB C_x(90°,0°) U_x|U_x| (U_x = −U sin β): at β = 90°, θ = 0 the whole load is
    # f_x = ½ρU²B C_x(90°, 0°), equal to the 3D value there (same coefficients).
    kin, wind = Kinematics.still(()), WindSample.frozen(jnp.asarray(30.0), 0.0, 0.0, 0.0)
    m = make_skew_model("2D+1D", coef, B_DECK, beta_rad=H)
    l = m.loads(None, 0.0, kin, wind)
    cx90 = float(coef(H, 0.0)[0])
    assert cx90 < 0
    np.testing.assert_allclose(l[0], 0.5 * 1.25 * 30.0**2 * B_DECK * cx90, rtol=1e-12)
    np.testing.assert_allclose(l[1:], 0.0, atol=1e-9)
    np.testing.assert_allclose(make_skew_model("3D", coef, B_DECK, beta_rad=H).loads(None, 0.0, kin, wind)[0], l[0],
                               rtol=1e-10)
    # odd in β: the axial force reverses for β = −90°
    l_neg = make_skew_model("2D+1D", coef, B_DECK, beta_rad=-H).loads(None, 0.0, kin, wind)
    np.testing.assert_allclose(l_neg[0], -l[0], rtol=1e-12)


def test_section_forces_mapping_and_simulator(coef):
    # forces = (f_y, f_z, −m_rx); a coupled run with the nonlinear 3D model under steady wind settles at
    # the static equilibrium K q = F(q) of the linearised model to first order (invariant).
    from jaxaero.simulate import simulate
    from jaxaero.structure import section_model
    from jaxaero.wind.deterministic import SteadyWind

    m = Skew3D(coef, B_DECK, beta_rad=0.6, linear=True)
    kin, wind = _samples(seed=6)
    l, f = m.loads(None, 0.0, kin, wind), m.forces(None, 0.0, kin, wind)
    np.testing.assert_allclose(f, jnp.stack([l[:, 1], l[:, 2], -l[:, 3]], axis=-1))
    s = section_model([2.0e4, 2.0e4], 2.0e6, [0.3, 0.25, 0.5], 0.6)
    res = simulate(s, m, SteadyWind(20.0), dt=0.1, n_steps=400, save_every=400)
    lin, _ = linearise_skew(m, 20.0)
    q_static = np.linalg.solve(np.asarray(s.stiffness_matrix()) - np.asarray(lin.stiffness), np.asarray(lin.static))
    np.testing.assert_allclose(res.final_eta, q_static, rtol=1e-6, atol=1e-9)


def test_bad_inputs(coef):
    with pytest.raises(ValueError, match="beta_rad.*degrees"):
        Skew3D(coef, B_DECK, beta_rad=30.0)
    with pytest.raises(ValueError, match="theta_rad"):
        Skew2D(NORMAL, B_DECK, theta_rad=H)
    with pytest.raises(ValueError, match="B"):
        SkewCosineRule(NORMAL, -1.0)
    with pytest.raises(ValueError, match="coefficients"):
        Skew3D(NORMAL, B_DECK)
    with pytest.raises(ValueError, match="formulation"):
        make_skew_model("4D", coef, B_DECK)
    with pytest.raises(ValueError, match="name"):
        DATA.column("CD")
