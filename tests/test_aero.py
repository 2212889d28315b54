"""Tests of jaxaero.aero: Bessel/Theodorsen, flutter derivatives, static coefficients, admittance.

Every expected number comes from SciPy (independent computation), published values
(docs/reference-values.md#analytic), theory (limits, exact identities) or an invariant; each test says which.
"""


import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.interpolate as si
import scipy.special as sp

from jaxaero import conventions as cv
from jaxaero.aero import (
    FlatPlateDerivatives,
    LinearStaticCoefficients,
    PolynomialStaticCoefficients,
    TabulatedAdmittance,
    TabulatedFlutterDerivatives,
    TabulatedStaticCoefficients,
    bessel_j0,
    bessel_j1,
    bessel_y0,
    bessel_y1,
    davenport_admittance_squared,
    flat_plate_derivatives_simiu,
    liepmann_sears_squared,
    sears,
    sears_squared,
    theodorsen,
    theodorsen_FG,
)


def _scipy_theodorsen(k):
    H0, H1 = sp.hankel2(0, k), sp.hankel2(1, k)
    return H1 / (H1 + 1j * H0)


# ------------------------------------------------------------------------------------------------
# Bessel functions (SciPy reference)
# ------------------------------------------------------------------------------------------------

X_BESSEL = np.concatenate([np.logspace(-3, 3, 3000), np.linspace(11.0, 13.0, 401)])


@pytest.mark.parametrize(
    "f,ref",
    [(bessel_j0, sp.j0), (bessel_j1, sp.j1), (bessel_y0, sp.y0), (bessel_y1, sp.y1)],
)
def test_bessel_vs_scipy(f, ref):
    # SciPy: absolute accuracy 1e-10 (relative 1e-13 where |Y1| is large near 0)
    np.testing.assert_allclose(np.asarray(f(X_BESSEL)), ref(X_BESSEL), rtol=1e-13, atol=1e-10)


@pytest.mark.parametrize(
    "f,n,ref",
    [(bessel_j0, 0, sp.jvp), (bessel_j1, 1, sp.jvp), (bessel_y0, 0, sp.yvp), (bessel_y1, 1, sp.yvp)],
)
def test_bessel_derivatives_vs_scipy(f, n, ref):
    # SciPy jvp/yvp; first and second derivatives through the custom JVP rules
    x = np.logspace(-2, 2, 101)
    d1 = jax.jit(jax.vmap(jax.grad(f)))(jnp.asarray(x))
    d2 = jax.jit(jax.vmap(jax.grad(jax.grad(f))))(jnp.asarray(x))
    np.testing.assert_allclose(d1, ref(n, x, 1), rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(d2, ref(n, x, 2), rtol=1e-9, atol=1e-9)


def test_bessel_symmetry_and_zero():
    # theory: J0 even, J1 odd, J0(0) = 1, J1(0) = 0, J1'(0) = 1/2
    x = jnp.array([0.3, 4.0, 20.0])
    np.testing.assert_allclose(bessel_j0(-x), bessel_j0(x), rtol=1e-15)
    np.testing.assert_allclose(bessel_j1(-x), -bessel_j1(x), rtol=1e-15)
    assert float(bessel_j0(0.0)) == 1.0 and float(bessel_j1(0.0)) == 0.0
    assert float(jax.grad(bessel_j1)(0.0)) == 0.5


# ------------------------------------------------------------------------------------------------
# Theodorsen
# ------------------------------------------------------------------------------------------------


def test_theodorsen_vs_scipy():
    # SciPy hankel2 (independent computation), k in [1e-3, 50]
    k = np.logspace(-3, np.log10(50.0), 400)
    C = np.asarray(theodorsen(k))
    np.testing.assert_allclose(C, _scipy_theodorsen(k), rtol=0, atol=1e-9)
    F, G = theodorsen_FG(k)
    np.testing.assert_array_equal(F, C.real)
    np.testing.assert_array_equal(G, C.imag)


@pytest.mark.parametrize(
    "k,ref",
    [(0.1, 0.831924 - 0.172302j), (0.5, 0.597936 - 0.150710j), (1.0, 0.539435 - 0.100273j)],
)
def test_theodorsen_reference_values(k, ref):
    # published to 6 decimals (docs/reference-values.md#theodorsen)
    assert abs(complex(theodorsen(k)) - ref) < 1e-6


def test_theodorsen_limits():
    # theory: C(0+) = 1, C(inf) = 1/2 (C ~ 1/2 - i/(8k) for large k)
    assert abs(complex(theodorsen(1e-9)) - 1.0) < 1e-7
    assert abs(complex(theodorsen(1e4)) - 0.5) < 1e-4
    # theory: G < 0 for all k > 0, F decreasing
    F, G = theodorsen_FG(np.logspace(-3, 2, 200))
    assert np.all(np.asarray(G) < 0) and np.all(np.diff(np.asarray(F)) < 0)


def test_theodorsen_jones_approximation():
    # R.T. Jones two-lag approximation (docs/reference-values.md#jones); approximation, |error| < 0.02
    k = np.logspace(-3, 2, 300)
    jones = 1 - 0.165 * 1j * k / (1j * k + 0.0455) - 0.335 * 1j * k / (1j * k + 0.3)
    assert np.max(np.abs(np.asarray(theodorsen(k)) - jones)) < 0.02


def test_theodorsen_grad_vs_finite_differences():
    # invariant: jax.grad of F(k), G(k) equals central differences (of both jax and SciPy values)
    k = np.array([0.01, 0.2, 1.0, 11.9, 12.1, 40.0])
    h = 1e-4 * k  # large enough that the ~1e-12 approximation noise / 2h stays < 1e-9
    for part, fn in ((0, np.real), (1, np.imag)):
        g = jax.jit(jax.vmap(jax.grad(lambda kk: theodorsen_FG(kk)[part])))(jnp.asarray(k))
        fd_jax = (np.asarray(theodorsen_FG(k + h)[part]) - np.asarray(theodorsen_FG(k - h)[part])) / (2 * h)
        fd_sp = (fn(_scipy_theodorsen(k + h)) - fn(_scipy_theodorsen(k - h))) / (2 * h)
        np.testing.assert_allclose(g, fd_jax, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(g, fd_sp, rtol=1e-6, atol=1e-9)


def test_theodorsen_jit_vmap():
    k = jnp.linspace(0.05, 3.0, 7)
    np.testing.assert_allclose(jax.jit(theodorsen)(k), theodorsen(k), rtol=1e-15)
    np.testing.assert_allclose(jax.vmap(theodorsen)(k), theodorsen(k), rtol=1e-15)


@pytest.mark.parametrize("bad", [0.0, -0.3, float("nan")])
def test_theodorsen_bad_k(bad):
    with pytest.raises(ValueError, match=r"k .*(0\.0|-0\.3|nan)"):
        theodorsen(bad)
    with pytest.raises(Exception, match="must be finite and > 0"):
        jax.block_until_ready(jax.jit(theodorsen)(jnp.array([0.5, bad])))


# ------------------------------------------------------------------------------------------------
# Flat-plate flutter derivatives
# ------------------------------------------------------------------------------------------------


def test_flat_plate_matches_theodorsen_forces():
    # independent computation: harmonic lift and moment from Theodorsen's formulas (h down, L up,
    # a = 0, C(k) from SciPy) equal those of the scanlan-up FDs, L = 1/2 rho U^2 B (K H1 zd/U ...)
    rho, U, B = 1.22, 20.0, 2.0
    b = B / 2
    for K in (0.05, 0.4, 1.3, 4.0):
        w = K * U / B
        k = K / 2
        C = _scipy_theodorsen(k)
        z0, th0 = 0.1 + 0.02j, 0.03 - 0.01j  # complex amplitudes, e^{i w t}
        zd, thd, zdd, thdd = 1j * w * z0, 1j * w * th0, -(w**2) * z0, -(w**2) * th0
        hd, hdd = -zd, -zdd  # h = -z (Theodorsen's h is positive downward)
        L_T = np.pi * rho * b**2 * (hdd + U * thd) + 2 * np.pi * rho * U * b * C * (
            hd + U * th0 + b / 2 * thd)
        M_T = np.pi * rho * b**2 * (-U * b / 2 * thd - b**2 / 8 * thdd) + np.pi * rho * U * b**2 * C * (
            hd + U * th0 + b / 2 * thd)
        fd = np.asarray(FlatPlateDerivatives()(K))
        H, A = fd[1], fd[2]
        q = 0.5 * rho * U**2
        L = q * B * (K * H[0] * zd / U + K * H[1] * B * thd / U + K**2 * H[2] * th0 + K**2 * H[3] * z0 / B)
        M = q * B**2 * (K * A[0] * zd / U + K * A[1] * B * thd / U + K**2 * A[2] * th0 + K**2 * A[3] * z0 / B)
        np.testing.assert_allclose(L, L_T, rtol=1e-9)
        np.testing.assert_allclose(M, M_T, rtol=1e-9)
        assert np.all(fd[0] == 0) and np.all(fd[1:, 4:] == 0)  # no drag / lateral terms


def test_flat_plate_quasi_steady_scanlan_up():
    # theory: K^2 H3* -> C_L' = 2 pi, K^2 A3* -> C_M' = pi/2, K H1* -> -(C_L' + C_D) = -2 pi
    K = 1e-5
    fd = np.asarray(FlatPlateDerivatives()(K))
    np.testing.assert_allclose(K**2 * fd[1, 2], 2 * np.pi, rtol=1e-4)
    np.testing.assert_allclose(K**2 * fd[2, 2], np.pi / 2, rtol=1e-4)
    np.testing.assert_allclose(K * fd[1, 0], -2 * np.pi, rtol=1e-4)
    # in_convention is the exact inverse conversion
    np.testing.assert_allclose(FlatPlateDerivatives().in_convention(0.7, "simiu-scanlan"),
                               flat_plate_derivatives_simiu(0.7), rtol=1e-15)


def test_flat_plate_shapes_and_grad():
    fp = FlatPlateDerivatives()
    assert fp(jnp.ones((2, 4))).shape == (2, 4, 3, 6)
    # invariant: jax.grad vs central difference of A2*(K)
    g = jax.jit(jax.grad(lambda K: fp(K)[2, 1]))(0.8)
    fd = (fp(0.8 + 1e-6)[2, 1] - fp(0.8 - 1e-6)[2, 1]) / 2e-6
    np.testing.assert_allclose(g, fd, rtol=1e-6)


# ------------------------------------------------------------------------------------------------
# Tabulated flutter derivatives
# ------------------------------------------------------------------------------------------------

K_GRID = np.linspace(0.1, 3.0, 30)


def _fp_table():
    return TabulatedFlutterDerivatives(K_GRID, FlatPlateDerivatives()(K_GRID))


def test_tabulated_fd_knots_and_accuracy():
    tab = _fp_table()
    exact = np.asarray(FlatPlateDerivatives()(K_GRID))
    Kq = np.concatenate([K_GRID, np.linspace(0.1, 3.0, 47)])
    out = np.asarray(tab(Kq))
    np.testing.assert_allclose(out[:30], exact, rtol=1e-13, atol=1e-13)  # interpolates knots
    # SciPy: identical not-a-knot spline through the same data
    ref = si.CubicSpline(K_GRID, exact, axis=0, bc_type="not-a-knot")
    np.testing.assert_allclose(out, ref(Kq), rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(tab.derivative(Kq), ref(Kq, 1), rtol=1e-10, atol=1e-10)


def test_tabulated_fd_from_table_conventions():
    # invariant: a table written in any convention (vs K or V*) reads back to the same canonical FDs
    fp = FlatPlateDerivatives()
    exact = np.asarray(fp(K_GRID))
    for conv in cv.FD_CONVENTIONS:
        vals = cv.from_canonical(exact, K_GRID, conv)
        tab = TabulatedFlutterDerivatives.from_table(K_GRID, vals, conv, x_kind="K")
        np.testing.assert_allclose(tab.values, exact, rtol=1e-14, atol=1e-14)
    vstar = np.sort(2 * np.pi / K_GRID)  # increasing V*
    Kv = 2 * np.pi / vstar
    z = cv.from_canonical(fp(Kv), Kv, "zasso")
    tab = TabulatedFlutterDerivatives.from_table(vstar, z, "zasso")  # zasso -> x_kind vstar
    assert np.all(np.diff(np.asarray(tab.K)) > 0)
    np.testing.assert_allclose(tab.K, K_GRID, rtol=1e-14)
    np.testing.assert_allclose(tab.values, exact, rtol=1e-13, atol=1e-13)
    x, back = tab.to_table("zasso", "vstar")
    np.testing.assert_allclose(x, vstar, rtol=1e-14)
    np.testing.assert_allclose(back, z, rtol=1e-13, atol=1e-13)


def test_tabulated_fd_extrapolation_policies():
    exact = FlatPlateDerivatives()(K_GRID)
    err = TabulatedFlutterDerivatives(K_GRID, exact)
    with pytest.raises(ValueError, match=r"K = 3\.5 is outside.*\[0\.1, 3\.0\]"):
        err(3.5)
    with pytest.raises(Exception, match="outside the tabulated range"):
        jax.block_until_ready(jax.jit(lambda K: err(K))(jnp.array(0.05)))
    clamp = TabulatedFlutterDerivatives(K_GRID, exact, extrapolation="clamp")
    np.testing.assert_allclose(clamp(5.0), exact[-1], rtol=1e-14)
    np.testing.assert_allclose(clamp(0.01), exact[0], rtol=1e-14)
    lin = TabulatedFlutterDerivatives(K_GRID, exact, extrapolation="linear")
    slope = lin.derivative(3.0)
    # theory: linear continuation with the end slope
    np.testing.assert_allclose(lin(3.4), exact[-1] + 0.4 * slope, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(lin.derivative(3.4), slope, rtol=1e-14)
    with pytest.raises(ValueError, match="'cubic'.*'error'"):
        TabulatedFlutterDerivatives(K_GRID, exact, extrapolation="cubic")


def test_tabulated_fd_validation():
    exact = np.array(FlatPlateDerivatives()(K_GRID))
    bad = exact.copy()
    bad[4, 1, 2] = np.nan
    with pytest.raises(ValueError, match=r"values\[4, 1, 2\].*row 1, H3\*.*nan"):
        TabulatedFlutterDerivatives(K_GRID, bad)
    Kb = K_GRID.copy()
    Kb[7] = Kb[6]
    with pytest.raises(ValueError, match=r"strictly increasing; K\[7\]"):
        TabulatedFlutterDerivatives(Kb, exact)
    with pytest.raises(ValueError, match=r"K must be > 0"):
        TabulatedFlutterDerivatives(K_GRID - 1.0, exact)
    with pytest.raises(ValueError, match=r"shape \(n, 3, 6\); got \(30, 3, 5\)"):
        TabulatedFlutterDerivatives(K_GRID, exact[..., :5])
    with pytest.raises(ValueError, match=r"expected leading dimension 30, got shape \(29, 3, 6\)"):
        TabulatedFlutterDerivatives(K_GRID, exact[:29])


def test_tabulated_fd_gradients():
    exact = jnp.asarray(FlatPlateDerivatives()(K_GRID))
    tab = TabulatedFlutterDerivatives(K_GRID, exact)
    # invariant: grad wrt K vs derivative() (analytic spline derivative)
    g = jax.jit(jax.grad(lambda K: tab(K)[1, 0]))(1.234)
    np.testing.assert_allclose(g, tab.derivative(1.234)[1, 0], rtol=1e-12)
    # SciPy: the spline is linear in the data, so d S(Kq)/d values[i] is the cardinal spline e_i
    Kq = 1.234
    gv = jax.jit(jax.grad(lambda v: TabulatedFlutterDerivatives(K_GRID, v)(Kq)[2, 1]))(exact)
    card = si.CubicSpline(K_GRID, np.eye(len(K_GRID)), axis=0)(Kq)
    np.testing.assert_allclose(gv[:, 2, 1], card, rtol=1e-10, atol=1e-12)
    assert np.all(np.asarray(gv)[:, [0, 1], :] == 0)
    # works with the table constructed inside jit (tracer fields skip concrete validation)
    f = jax.jit(lambda v, K: TabulatedFlutterDerivatives(K_GRID, v)(K))
    np.testing.assert_allclose(f(exact, 0.77), tab(0.77), rtol=1e-14)


# ------------------------------------------------------------------------------------------------
# Static coefficients
# ------------------------------------------------------------------------------------------------

ALPHA_DEG = np.array([-10.0, -8.0, -6.0, -4.5, -3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0, 4.5, 6.0, 8.0, 10.0])
ALPHA = np.deg2rad(ALPHA_DEG)


def _static_table():
    a = ALPHA
    cd = 0.08 + 0.9 * a**2 + 0.01 * np.sin(7 * a)
    cl = 4.5 * a - 20 * a**3 + 0.02 * np.cos(5 * a)
    cm = 0.01 + 1.2 * a - 3 * a**3
    return np.stack([cd, cl, cm], axis=-1)


@pytest.mark.parametrize("bc", ["not-a-knot", "natural"])
def test_static_spline_vs_scipy(bc):
    # SciPy CubicSpline with the same end conditions
    vals = _static_table()
    tab = TabulatedStaticCoefficients(ALPHA, vals, bc_type=bc)
    aq = np.linspace(ALPHA[0], ALPHA[-1], 301)
    ref = si.CubicSpline(ALPHA, vals, axis=0, bc_type=bc)
    np.testing.assert_allclose(tab(aq), ref(aq), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(tab.derivative(aq), ref(aq, 1), rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(tab(ALPHA), vals, rtol=1e-14, atol=1e-15)  # knots


def test_static_spline_reproduces_cubic():
    # theory: a not-a-knot spline reproduces any cubic polynomial exactly
    a = ALPHA
    coef = np.array([[0.1, -0.3, 2.0, 5.0], [0.0, 6.0, -1.0, -12.0], [0.02, 1.5, 0.0, -4.0]])
    vals = np.stack([np.polynomial.polynomial.polyval(a, c) for c in coef], -1)
    tab = TabulatedStaticCoefficients(a, vals)
    poly = PolynomialStaticCoefficients(coef)
    aq = np.linspace(a[0], a[-1], 97)
    np.testing.assert_allclose(tab(aq), poly(aq), rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(tab.derivative(aq), poly.derivative(aq), rtol=1e-11, atol=1e-12)
    # n = 3: parabola; n = 2: straight line (theory, as SciPy)
    t3 = TabulatedStaticCoefficients(a[:3], vals[:3] * 0 + (a[:3, None] ** 2))
    np.testing.assert_allclose(t3(a[1] + 0.001), (a[1] + 0.001) ** 2 * np.ones(3), rtol=1e-12)
    t2 = TabulatedStaticCoefficients(a[:2], vals[:2])
    m = 0.5 * (a[0] + a[1])
    np.testing.assert_allclose(t2(m), 0.5 * (vals[0] + vals[1]), rtol=1e-13)


@pytest.mark.parametrize("bc", ["not-a-knot", "natural"])
def test_static_spline_smooth_at_knots(bc):
    # theory (C^2 spline): value, slope and curvature continuous across interior knots
    tab = TabulatedStaticCoefficients(ALPHA, _static_table(), bc_type=bc)
    eps = 1e-12
    k = jnp.asarray(ALPHA[1:-1])
    both = jnp.concatenate([k + eps, k - eps])
    v, d = tab(both), tab.derivative(both)
    np.testing.assert_allclose(v[: len(k)], v[len(k):], atol=1e-10)
    np.testing.assert_allclose(d[: len(k)], d[len(k):], atol=1e-10)
    curv = jax.jit(jax.vmap(jax.jacfwd(tab.derivative)))(jnp.concatenate([k + eps, k - eps]))
    np.testing.assert_allclose(curv[: len(k)], curv[len(k):], atol=1e-7, rtol=1e-9)


def test_static_derivative_grad_fd():
    # invariant: derivative() == jax.grad == central finite difference
    tab = TabulatedStaticCoefficients(ALPHA, _static_table())
    aq = jnp.asarray(np.deg2rad([-9.3, -0.4, 0.0, 2.2, 7.7]))
    d = tab.derivative(aq)
    jac = jax.jit(jax.vmap(jax.jacfwd(lambda a: tab(a))))(aq)
    np.testing.assert_allclose(jac, d, rtol=1e-12, atol=1e-12)
    h = 1e-6
    fd = (tab(aq + h) - tab(aq - h)) / (2 * h)
    np.testing.assert_allclose(d, fd, rtol=1e-6, atol=1e-7)
    assert tab(jnp.zeros((2, 3))).shape == (2, 3, 3)


def test_static_from_degrees_and_policies():
    vals = _static_table()
    tab = TabulatedStaticCoefficients.from_degrees(ALPHA_DEG, vals[:, 0], vals[:, 1], vals[:, 2])
    np.testing.assert_allclose(tab.alpha, ALPHA, rtol=1e-15)
    with pytest.raises(ValueError, match=r"alpha = 0\.2 is outside"):
        tab(0.2)  # 11.5 deg
    # traced queries (inside jit/scan) are clamped and flagged by in_range (the simulators report the
    # flag as a per-sample status instead of raising inside a batch)
    traced = jax.jit(lambda a: (tab(a), tab.in_range(a)))(jnp.array([0.0, 0.2]))
    np.testing.assert_allclose(traced[0][1], tab(ALPHA[-1]), rtol=1e-14)
    assert traced[1].tolist() == [True, False]
    lin = TabulatedStaticCoefficients(ALPHA, vals, extrapolation="linear")
    a_end = ALPHA[-1]
    np.testing.assert_allclose(lin(a_end + 0.05), vals[-1] + 0.05 * lin.derivative(a_end),
                               rtol=1e-12)
    clamp = TabulatedStaticCoefficients(ALPHA, vals, extrapolation="clamp")
    np.testing.assert_allclose(clamp(-1.0), vals[0], rtol=1e-14)
    assert np.all(np.asarray(clamp.derivative(-1.0)) == 0)


def test_static_validation():
    vals = _static_table()
    bad = vals.copy()
    bad[2, 1] = np.inf
    with pytest.raises(ValueError, match=r"values\[2, 1\] \(C_L at alpha index 2\).*inf"):
        TabulatedStaticCoefficients(ALPHA, bad)
    a = ALPHA.copy()
    a[3], a[4] = a[4], a[3]
    with pytest.raises(ValueError, match=r"alpha must be strictly increasing; alpha\[4\]"):
        TabulatedStaticCoefficients(a, vals)
    with pytest.raises(ValueError, match=r"shape \(n, 3\); got \(15, 2\)"):
        TabulatedStaticCoefficients(ALPHA, vals[:, :2])
    with pytest.raises(ValueError, match="at least 2"):
        TabulatedStaticCoefficients(ALPHA[:1], vals[:1])
    with pytest.raises(ValueError, match="'quadratic'.*'not-a-knot'"):
        TabulatedStaticCoefficients(ALPHA, vals, bc_type="quadratic")
    with pytest.raises(ValueError, match=r"\(3, deg \+ 1\); got \(2, 3\)"):
        PolynomialStaticCoefficients(np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"slopes\[1\] \(C_L\)"):
        LinearStaticCoefficients(np.zeros(3), np.array([0.0, np.nan, 1.0]))


def test_polynomial_and_linear():
    # numpy.polynomial (independent computation)
    coef = np.array([[0.1, 0.0, 0.9], [0.05, 5.2, 0.0], [0.02, 1.1, -0.5]])
    poly = PolynomialStaticCoefficients(coef)
    a = np.linspace(-0.2, 0.2, 11)
    np.testing.assert_allclose(poly(a), np.stack([np.polynomial.polynomial.polyval(a, c) for c in coef], -1),
                               rtol=1e-14)
    der = np.stack([np.polynomial.polynomial.polyval(a, np.polynomial.polynomial.polyder(c)) for c in coef], -1)
    np.testing.assert_allclose(poly.derivative(a), der, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(
        jax.jit(jax.vmap(jax.jacfwd(lambda x: poly(x))))(jnp.asarray(a)), der, rtol=1e-13, atol=1e-15
    )
    assert PolynomialStaticCoefficients(np.ones((3, 1))).derivative(a).shape == (11, 3)
    # theory: IABSE flat plate C_L' = 2 pi, C_M' = pi/2
    fp = LinearStaticCoefficients.flat_plate()
    np.testing.assert_allclose(fp(0.01), [0.0, 0.02 * np.pi, 0.005 * np.pi], rtol=1e-15)
    np.testing.assert_allclose(fp.derivative(jnp.zeros(4)), np.tile([0, 2 * np.pi, np.pi / 2], (4, 1)))
    lin = LinearStaticCoefficients([1.0, 0.1, 0.02], [0.0, 3.0, 1.12], alpha0=0.05)  # M25 Table 1
    np.testing.assert_allclose(lin(0.05), [1.0, 0.1, 0.02], rtol=1e-15)
    np.testing.assert_allclose(lin(0.15), [1.0, 0.4, 0.132], rtol=1e-14)


# ------------------------------------------------------------------------------------------------
# Admittance
# ------------------------------------------------------------------------------------------------


def test_sears_vs_scipy_and_identity():
    k = np.logspace(-3, np.log10(50.0), 300)
    H0, H1 = sp.hankel2(0, k), sp.hankel2(1, k)
    ref = 2 / (np.pi * k * (H0 - 1j * H1))  # SciPy, the formula of docs/reference-values.md#sears
    S = np.asarray(sears(k))
    np.testing.assert_allclose(S, ref, rtol=1e-9, atol=1e-9)
    # theory: S = (J0 - i J1) C + i J1 (Sears referred to mid-chord)
    ident = (sp.j0(k) - 1j * sp.j1(k)) * _scipy_theodorsen(k) + 1j * sp.j1(k)
    np.testing.assert_allclose(S, ident, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(sears_squared(k), np.abs(S) ** 2, rtol=1e-12)
    assert abs(complex(sears(1e-9)) - 1) < 1e-7  # theory: S(0+) = 1
    with pytest.raises(ValueError, match="k .*-1"):
        sears(-1.0)


def test_liepmann_is_an_approximation_of_sears():
    # Liepmann |S|^2 ~ 1/(1 + 2 pi k) is an approximation: ratio exact/Liepmann lies in [1, 1.2]
    # on 0 < k < 2 (SciPy exact |S|^2 gives max ~1.17 near k ~ 0.3) and tends to 1 for k -> 0, inf
    k = np.logspace(-3, np.log10(2.0), 200)
    r = np.asarray(sears_squared(k)) / np.asarray(liepmann_sears_squared(k))
    assert np.all(r >= 0.999) and np.all(r <= 1.2)
    assert abs(float(sears_squared(1e-4)) / float(liepmann_sears_squared(1e-4)) - 1) < 1e-2
    assert abs(float(sears_squared(200.0)) / float(liepmann_sears_squared(200.0)) - 1) < 2e-2


def test_davenport():
    fh = np.concatenate([[0.0, 1e-12, 1e-6, 1e-3], np.linspace(0.01, 2.0, 200), [10.0, 100.0]])
    x = 7 * fh.astype(np.longdouble)
    with np.errstate(invalid="ignore", divide="ignore"):
        ref = np.where(x > 0.02, 2 * (x - 1 + np.exp(-x)) / x**2,
                       1 - x / 3 + x**2 / 12 - x**3 / 60 + x**4 / 360)  # long double / Taylor
    np.testing.assert_allclose(davenport_admittance_squared(fh), ref.astype(float), rtol=1e-13)
    assert float(davenport_admittance_squared(0.0)) == 1.0  # theory: limit f -> 0
    # theory: d|chi|^2/dfhat at 0 = -7/3; grad finite and equal to central differences elsewhere
    dav_grad = jax.jit(jax.vmap(jax.grad(davenport_admittance_squared)))
    g = dav_grad(jnp.asarray(fh))
    assert np.all(np.isfinite(g))
    np.testing.assert_allclose(g[0], -7 / 3, rtol=1e-14)
    fq = jnp.asarray([0.03, 0.5 / 7 - 1e-4, 0.5 / 7 + 1e-4, 0.4])
    h = 1e-7
    fd = (davenport_admittance_squared(fq + h) - davenport_admittance_squared(fq - h)) / (2 * h)
    np.testing.assert_allclose(dav_grad(fq), fd, rtol=1e-6)


def test_tabulated_admittance():
    K = np.linspace(0.05, 4.0, 40)
    vals = np.stack([np.ones_like(K) + 0j, np.asarray(sears(K / 2))], -1)[:, None, :]  # (nK, 1, 2)
    tab = TabulatedAdmittance(K, vals)
    Kq = np.concatenate([K, np.linspace(0.05, 4.0, 60)])
    out = np.asarray(tab(Kq))
    assert out.shape == (100, 1, 2) and np.iscomplexobj(out)
    np.testing.assert_allclose(out[:40], vals, rtol=1e-13, atol=1e-14)  # knots
    ref = si.CubicSpline(K, vals.real, axis=0)(Kq) + 1j * si.CubicSpline(K, vals.imag, axis=0)(Kq)
    np.testing.assert_allclose(out, ref, rtol=1e-11, atol=1e-12)  # SciPy, same spline
    np.testing.assert_allclose(out[40:, 0, 1], sears(Kq[40:] / 2), atol=2e-3)  # coarse-grid accuracy
    with pytest.raises(ValueError, match="outside"):
        tab(5.0)
    np.testing.assert_allclose(TabulatedAdmittance(K, vals, extrapolation="clamp")(5.0), vals[-1])
    bad = vals.copy()
    bad[3, 0, 1] = np.nan
    with pytest.raises(ValueError, match=r"values\[3, 0, 1\]"):
        TabulatedAdmittance(K, bad)
    with pytest.raises(ValueError, match=r"\(nK, n_forces, n_components\)"):
        TabulatedAdmittance(K, vals[:, 0])


def test_prepared_table_is_the_same_function_with_the_same_gradients():
    # invariant: prepare() only moves the spline-slope solve out of the call (simulators call it once)
    from jaxaero.forces.base import prepare
    from jaxaero.forces.corrected import CorrectedQuasiSteady, CorrectedStaticCoefficients

    a = np.deg2rad(np.linspace(-10, 10, 9))
    tab = TabulatedStaticCoefficients(a, np.stack([1 + a**2, 4 * a - 3 * a**3, 0.9 * a + a**2], axis=1))
    model = CorrectedQuasiSteady(CorrectedStaticCoefficients(tab, 0.0, jnp.array([1.0, 0.9, 1.1])), 30.0)
    prep = prepare(model)
    assert prep.coefficients.base._slopes is not None and model.coefficients.base._slopes is None
    q = jnp.linspace(-0.15, 0.15, 7)
    assert np.allclose(prep.coefficients(q), model.coefficients(q), rtol=1e-13, atol=1e-14)
    assert np.allclose(prep.coefficients.derivative(q), model.coefficients.derivative(q), rtol=1e-13, atol=1e-14)
    g = lambda vals, p: jnp.sum(  # noqa: E731
        (prepare(TabulatedStaticCoefficients(a, vals)) if p else TabulatedStaticCoefficients(a, vals))(q) ** 2
    )
    assert np.allclose(jax.grad(g)(tab.values, True), jax.grad(g)(tab.values, False), rtol=1e-12)
