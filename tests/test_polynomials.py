"""Polynomial fits of static coefficients (C22 §2.3): free, constrained (exact/KKT/optax), inequalities,
R², symmetry extension, differentiability, errors."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize

from identification.polynomials import (
    COSTA2022_DEGREES,
    SKEW_DATA_HULL,
    SKEW_DOMAIN,
    BivariatePolynomial,
    BoxBound,
    Constraint,
    bernstein_enclosure,
    bernstein_matrix,
    constraint_matrix,
    costa2022_constraints,
    cross_validate_smoothness,
    design_matrix,
    fit_bivariate,
    fit_univariate,
    grid_inequalities,
    smoothness_matrix,
    surface_range,
)
from jaxaero.aero.skew import SKEW_COEFFICIENTS, PolynomialSkewCoefficients, load_bjornafjord

DATA = load_bjornafjord()
B, T = DATA.beta_rad, DATA.theta_rad
DEG = (4, 3)
H = 0.5 * math.pi


@pytest.fixture(scope="module")
def constrained_fits():
    return {n: fit_bivariate(B, T, DATA.column(n), DEG, costa2022_constraints(n)) for n in SKEW_COEFFICIENTS}


def test_free_bivariate_equals_numpy_lstsq():
    # Independent computation: numpy.linalg.lstsq on the C22 eq. 16 design matrix built here by hand.
    v = DATA.column("Cz")
    A = np.array([[b**i * t**j for i in range(DEG[0] + 1) for j in range(DEG[1] + 1)] for b, t in zip(B, T)])
    ref = np.linalg.lstsq(A, v, rcond=None)[0]
    fit = fit_bivariate(B, T, v, DEG)
    np.testing.assert_allclose(
        np.asarray(fit.polynomial.coefficients).ravel(), ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max()
    )
    np.testing.assert_allclose(fit.polynomial(B, T), A @ ref, atol=1e-13)
    # R² as defined: 1 − RSS/TSS (computed with numpy)
    r = v - A @ ref
    assert float(fit.r2) == pytest.approx(1 - r @ r / np.sum((v - v.mean()) ** 2), rel=1e-12)
    np.testing.assert_allclose(fit.residuals, r, atol=1e-13)


def test_free_univariate_equals_polyfit():
    # numpy.polyfit on the five β = 0 points (independent).
    m = DATA.at_beta0()
    fit = fit_univariate(T[m], DATA.column("Cz")[m], 2)
    np.testing.assert_allclose(fit.polynomial.coefficients, np.polyfit(T[m], DATA.column("Cz")[m], 2)[::-1], rtol=1e-10)


@pytest.mark.parametrize("name", SKEW_COEFFICIENTS)
def test_constrained_fit_satisfies_table2_to_machine_precision(constrained_fits, name):
    # Invariant: every imposed equality of C22 Table 2 holds, checked by evaluating P (or ∂P/∂β) on the
    # constrained lines/points, independently of the constraint matrix used to impose them.
    P = constrained_fits[name].polynomial
    scale = float(jnp.max(jnp.abs(P.coefficients)))
    grid = np.linspace(-H, H, 9)
    for c in costa2022_constraints(name):
        b = grid if c.beta_rad is None else np.full(9, c.beta_rad)
        t = grid if c.theta_rad is None else np.full(9, c.theta_rad)
        got = np.asarray(P.derivative(b, t, c.d_beta, c.d_theta))
        np.testing.assert_allclose(got, c.value, atol=1e-12 * max(scale, 1.0), err_msg=c.label)
    assert float(constrained_fits[name].constraint_violation) < 1e-13 * max(scale, 1.0)


@pytest.mark.parametrize("name", ["Cz", "Cy"])
def test_exact_kkt_and_optax_solvers_agree(name):
    v = DATA.column(name)
    cons = costa2022_constraints(name)
    ref = fit_bivariate(B, T, v, DEG, cons).polynomial
    kkt = fit_bivariate(B, T, v, DEG, cons, method="kkt").polynomial
    opt = fit_bivariate(B, T, v, DEG, cons, method="optax")
    scale = float(jnp.max(jnp.abs(ref.coefficients)))
    np.testing.assert_allclose(kkt.coefficients, ref.coefficients, atol=1e-8 * scale)
    np.testing.assert_allclose(opt.polynomial.coefficients, ref.coefficients, atol=1e-8 * scale)
    # the fitted values agree to 1e-8 absolute as well
    np.testing.assert_allclose(opt.polynomial(B, T), ref(B, T), atol=1e-8)


def test_constrained_fit_matches_scipy_trust_constr():
    # Independent solver: SciPy trust-constr (Byrd–Omojokun, as C22 used) on the same problem.
    name = "Cz"
    v = DATA.column(name)
    cons = costa2022_constraints(name)
    ours = fit_bivariate(B, T, v, DEG, cons).polynomial
    A = np.asarray(design_matrix(DEG, T, B))
    C, d, _ = constraint_matrix(cons, DEG)
    # trust-constr needs independent equality rows: keep a row basis (rank from numpy)
    keep = []
    for i in range(C.shape[0]):
        if np.linalg.matrix_rank(C[keep + [i]]) > len(keep):
            keep.append(i)
    res = scipy.optimize.minimize(
        lambda x: np.sum((A @ x - v) ** 2), np.zeros(A.shape[1]), method="trust-constr",
        jac=lambda x: 2 * A.T @ (A @ x - v), hess=lambda x: 2 * A.T @ A,
        constraints=[scipy.optimize.LinearConstraint(C[keep], d[keep], d[keep])],
        options={"gtol": 1e-14, "xtol": 1e-14, "maxiter": 5000})
    bb, tt = np.meshgrid(np.linspace(0, H, 7), np.deg2rad(np.linspace(-10, 10, 7)))
    pred_sp = np.asarray(design_matrix(DEG, tt.ravel(), bb.ravel())) @ res.x
    np.testing.assert_allclose(ours(bb.ravel(), tt.ravel()), pred_sp, atol=1e-6)
    np.testing.assert_allclose(np.asarray(ours.coefficients).ravel(), res.x, atol=1e-6 * np.abs(res.x).max())


def test_inequality_constraints_match_trust_constr():
    # C_x ≤ 0 on a (β, θ) grid (a physically expected sign: axial drag along the wind's x projection),
    # on a free (3, 2) fit which violates it somewhere; compare to trust-constr with the same inequalities.
    name, deg = "Cx", (3, 2)
    v = DATA.column(name)
    grid_b, grid_t = np.linspace(0.05, H, 8), np.deg2rad(np.linspace(-10, 10, 5))
    ineq = grid_inequalities(grid_b, grid_t, 0.0, sense="le")
    eq = costa2022_constraints(name)[:1]  # P(0, θ) = 0
    free = fit_bivariate(B, T, v, deg, eq).polynomial
    gb, gt = np.meshgrid(grid_b, grid_t, indexing="ij")
    assert float(jnp.max(free(gb, gt))) > 1e-4  # the inequality is active
    fit = fit_bivariate(B, T, v, deg, eq + ineq)
    assert float(jnp.max(fit.polynomial(gb, gt))) <= 1e-12
    assert fit.active_inequalities
    A = np.asarray(design_matrix(deg, T, B))
    C, d, _ = constraint_matrix(eq, deg)
    G, h, _ = constraint_matrix(ineq, deg)  # rows as G x ≥ h
    res = scipy.optimize.minimize(
        lambda x: np.sum((A @ x - v) ** 2), np.zeros(A.shape[1]), method="trust-constr",
        jac=lambda x: 2 * A.T @ (A @ x - v), hess=lambda x: 2 * A.T @ A,
        constraints=[scipy.optimize.LinearConstraint(C, d, d), scipy.optimize.LinearConstraint(G, h, np.inf)],
        options={"gtol": 1e-13, "xtol": 1e-14, "maxiter": 10000})
    ref = (np.asarray(design_matrix(deg, gt.ravel(), gb.ravel())) @ res.x).reshape(gb.shape)
    np.testing.assert_allclose(fit.polynomial(gb, gt), ref, atol=1e-6)
    assert float(jnp.sum(fit.residuals**2)) <= res.fun * (1 + 1e-6)


def test_symmetry_extension_continuous_and_c1(constrained_fits):
    # With the Table 2 constraints, the eq. 14 extension is continuous and C¹ in β at 0, ±90°, ±180°
    # (invariant: one-sided values and slopes agree as ε → 0; with ε = 1e-7 the jumps are O(ε)).
    coef = PolynomialSkewCoefficients([constrained_fits[n] for n in SKEW_COEFFICIENTS])
    eps = 1e-7
    beta0 = jnp.array([0.0, H, -H, math.pi, -math.pi])[:, None]
    theta = jnp.deg2rad(jnp.array([-6.0, 0.0, 4.0]))[None, :]
    np.testing.assert_allclose(coef(beta0 - eps, theta), coef(beta0 + eps, theta), atol=1e-5)
    dcoef = jax.jit(jax.vmap(jax.vmap(jax.jacfwd(coef, argnums=0))))
    bb, tt = jnp.broadcast_arrays(beta0, theta)
    np.testing.assert_allclose(dcoef(bb - eps, tt), dcoef(bb + eps, tt), atol=1e-4)


def test_free_fit_extension_is_discontinuous_where_c22_says():
    # C22 §2.3.4.1: a free fit of C_y is discontinuous at β = 90° (it does not vanish there).
    cy = fit_bivariate(B, T, DATA.column("Cy"), DEG)
    zero = BivariatePolynomial(np.zeros((1, 1)))
    coef = PolynomialSkewCoefficients([zero, cy, zero, zero, zero, zero])
    jump = coef(H + 1e-9, 0.0)[1] - coef(H - 1e-9, 0.0)[1]
    assert abs(float(jump)) > 1e-3


def test_fit_is_differentiable_wrt_data():
    # The fit is linear in the data: its Jacobian is the constrained-LS solution operator, checked by
    # finite differences (exact for a linear map up to rounding), and for the free fit against pinv(A).
    name = "Cy"
    v = jnp.asarray(DATA.column(name))
    cons = costa2022_constraints(name)
    f = lambda vals: fit_bivariate(B, T, vals, DEG, cons).polynomial(0.7, 0.05)  # noqa: E731
    g = jax.grad(f)(v)
    k = 7
    fd = (f(v.at[k].add(1e-3)) - f(v.at[k].add(-1e-3))) / 2e-3
    assert float(g[k]) == pytest.approx(float(fd), rel=1e-7, abs=1e-10)
    J = jax.jacobian(lambda vals: fit_bivariate(B, T, vals, DEG).polynomial.coefficients.ravel())(v)
    np.testing.assert_allclose(J, np.linalg.pinv(np.asarray(design_matrix(DEG, T, B))), atol=1e-7 * np.abs(J).max())


def test_bad_inputs():
    m = DATA.at_beta0()
    with pytest.raises(ValueError, match="degree too high"):
        fit_univariate(T[m], DATA.column("Cz")[m], 5)  # 6 coefficients, 5 points
    with pytest.raises(ValueError, match="degree too high"):
        fit_bivariate(B[m], T[m], DATA.column("Cz")[m], (1, 2))  # no β spread in the data
    with pytest.raises(ValueError, match="inconsistent"):
        fit_bivariate(B, T, DATA.column("Cz"), (2, 2), [Constraint(0.0, None, 0.0), Constraint(0.0, 0.0, 1.0)])
    with pytest.raises(ValueError, match="redundant"):
        fit_bivariate(B, T, DATA.column("Cy"), DEG, costa2022_constraints("Cy"), redundant="error")
    with pytest.raises(ValueError, match="theta_rad.*degrees"):
        fit_bivariate(B, DATA.theta_deg, DATA.column("Cz"), DEG)
    with pytest.raises(ValueError, match="beta_rad.*degrees"):
        fit_bivariate(DATA.beta_deg, T, DATA.column("Cz"), DEG)
    with pytest.raises(ValueError, match="theta_rad"):
        Constraint(None, 90.0)
    with pytest.raises(ValueError, match="degree"):
        fit_bivariate(B, T, DATA.column("Cz"), 3)
    with pytest.raises(ValueError, match="values"):
        fit_bivariate(B, T, np.full(30, np.nan), DEG)
    with pytest.raises(ValueError, match="name"):
        costa2022_constraints("CD")
    with pytest.raises(ValueError, match="inequality constraints must be point"):
        Constraint(None, 0.0, 0.0, sense="ge")


def test_bivariate_section_and_derivative_consistent():
    # ∂P/∂θ by the analytic derivative equals autodiff of the evaluation (invariant).
    P = BivariatePolynomial(np.arange(12.0).reshape(3, 4) / 10)
    d_an = P.derivative(0.4, 0.2, 1, 1)
    d_ad = jax.grad(jax.grad(P, argnums=0), argnums=1)(0.4, 0.2)
    assert float(d_an) == pytest.approx(float(d_ad), rel=1e-12)
    assert float(P.section(0.4)(0.2)) == pytest.approx(float(P(0.4, 0.2)), rel=1e-12)


# ------------------------------------------------------------------------------------------------
# Whole-domain conditions, smoothness regularisation, cross-validation (issue #18)
# ------------------------------------------------------------------------------------------------


def _random_poly(deg, seed=0):
    return BivariatePolynomial(np.random.default_rng(seed).normal(size=(deg[0] + 1, deg[1] + 1)))


def test_bernstein_coefficients_reproduce_the_polynomial_and_enclose_it():
    # Independent reconstruction: Σ_kl b_kl B_k(u) B_l(v) with the Bernstein basis written here from
    # scipy.special.comb equals P; corner coefficients are corner values (a Bernstein property); every
    # value on a dense grid lies in [min b, max b]; the enclosure tightens with the degree elevation.
    from scipy.special import comb

    deg = (4, 3)
    P = _random_poly(deg)
    (a, b), (c, d) = SKEW_DOMAIN
    for e in (0, 3):
        bern = (bernstein_matrix(deg, (a, b), (c, d), e) @ np.asarray(P.coefficients).ravel()).reshape(
            deg[0] + e + 1, deg[1] + e + 1)
        u, v = np.random.default_rng(1).uniform(size=(2, 7))
        def basis(n, xs):
            return np.array([[comb(n, k) * x**k * (1 - x) ** (n - k) for k in range(n + 1)] for x in xs])

        Bu, Bv = basis(deg[0] + e, u), basis(deg[1] + e, v)
        np.testing.assert_allclose(np.einsum("pk,kl,pl->p", Bu, bern, Bv), P(a + (b - a) * u, c + (d - c) * v),
                                   rtol=1e-10, atol=1e-10)
        corners = np.asarray(P(np.array([a, a, b, b]), np.array([c, d, c, d])))
        np.testing.assert_allclose(bern[[0, 0, -1, -1], [0, -1, 0, -1]], corners, rtol=1e-10, atol=1e-12)
    bb, tt = np.meshgrid(np.linspace(a, b, 101), np.linspace(c, d, 101))
    vals = np.asarray(P(bb, tt))
    lo0, hi0 = bernstein_enclosure(P, elevation=0)
    lo, hi = bernstein_enclosure(P, elevation=30)
    assert lo0 <= lo <= vals.min() + 1e-12 and vals.max() - 1e-12 <= hi <= hi0
    assert (vals.min() - lo) + (hi - vals.max()) < 0.1 * ((vals.min() - lo0) + (hi0 - vals.max()) + 1e-300)


def test_smoothness_matrix_is_the_thin_plate_energy():
    # xᵀRx against SciPy dblquad of P_uu² + 2P_uv² + P_vv² in normalised coordinates (independent);
    # planes are in the null space (invariant).
    deg = (3, 2)
    P = _random_poly(deg, seed=3)
    (a, b), (c, d) = SKEW_DOMAIN
    R = smoothness_matrix(deg)
    x = np.asarray(P.coefficients).ravel()

    from numpy.polynomial import polynomial as npp

    cm = np.asarray(P.coefficients)  # [i, j] multiplies β^i θ^j: numpy's polyval2d convention
    d20, d02 = npp.polyder(cm, 2, axis=0), npp.polyder(cm, 2, axis=1)
    d11 = npp.polyder(npp.polyder(cm, 1, axis=0), 1, axis=1)

    def energy(v, u):
        be, th = a + (b - a) * u, c + (d - c) * v
        return ((b - a) ** 4 * npp.polyval2d(be, th, d20) ** 2 + 2 * (b - a) ** 2 * (d - c) ** 2
                * npp.polyval2d(be, th, d11) ** 2 + (d - c) ** 4 * npp.polyval2d(be, th, d02) ** 2)

    ref = scipy.integrate.dblquad(energy, 0.0, 1.0, 0.0, 1.0, epsabs=1e-10, epsrel=1e-10)[0]
    assert x @ R @ x == pytest.approx(ref, rel=1e-8)
    plane = np.zeros((4, 3))
    plane[0, 0], plane[1, 0], plane[0, 1] = 0.3, -1.2, 2.0
    assert abs(plane.ravel() @ R @ plane.ravel()) < 1e-10 * np.abs(R).max()
    assert np.linalg.eigvalsh(R).min() > -1e-10 * np.abs(R).max()


def test_smoothness_penalised_fit_equals_kkt_solution():
    # Independent: the KKT system of min ‖Ax − b‖² + λ xᵀRx s.t. Cx = d solved by numpy lstsq.
    name, lam = "Cz", 1e-4
    deg, cons, v = COSTA2022_DEGREES[name], costa2022_constraints(name), DATA.column(name)
    fit = fit_bivariate(B, T, v, deg, cons, smoothness=lam)
    A = np.asarray(design_matrix(deg, T, B))
    C, d, _ = constraint_matrix(cons, deg)
    R = smoothness_matrix(deg)
    K = np.block([[2 * (A.T @ A + lam * R), C.T], [C, np.zeros((C.shape[0], C.shape[0]))]])
    ref = np.linalg.lstsq(K, np.concatenate([2 * A.T @ v, d]), rcond=None)[0][: A.shape[1]]
    np.testing.assert_allclose(fit.polynomial(B, T), A @ ref, atol=1e-9)
    # R² and residuals are those of the data alone; the penalty costs residual (never gains)
    np.testing.assert_allclose(fit.residuals, v - A @ ref, atol=1e-9)
    assert float(fit.r2) < float(fit_bivariate(B, T, v, deg, cons).r2)


def test_cross_validation_equals_brute_force_leave_one_out():
    # Brute force: refit with fit_bivariate without point k (same constraints, same λ) and predict it.
    name = "Crx"
    deg, cons, v = COSTA2022_DEGREES[name], costa2022_constraints(name), DATA.column(name)
    weights = [0.0, 1e-4]
    cv = cross_validate_smoothness(B, T, v, deg, cons, weights)
    for i, lam in enumerate(weights):
        errs = []
        for k in range(v.size):
            m = np.arange(v.size) != k
            P = fit_bivariate(B[m], T[m], v[m], deg, cons, smoothness=lam).polynomial
            errs.append(v[k] - float(P(B[k], T[k])))
        assert cv.cv_rms[i] == pytest.approx(np.sqrt(np.mean(np.square(errs))), rel=1e-7)
    assert cv.best_weight in weights and cv.cv_rms[weights.index(cv.best_weight)] == cv.cv_rms.min()
    with pytest.raises(ValueError, match="weights"):
        cross_validate_smoothness(B, T, v, deg, cons, [-1.0])


@pytest.fixture(scope="module")
def cz_bounded():
    # C_z at the C22 degree (4, 4) with Table 2: the exact constrained optimum extrapolates to
    # C_z(90°, 10°) ≈ 2.7 while the data span [−0.33, 0.16].  Box: the data range widened by one data
    # span on each side (the stated physical range of the notebook).
    v = DATA.column("Cz")
    span = v.max() - v.min()
    bound = BoxBound(v.min() - span, v.max() + span, elevation=1, label="Cz box")
    deg, cons = COSTA2022_DEGREES["Cz"], costa2022_constraints("Cz")
    return v, bound, fit_bivariate(B, T, v, deg, cons), fit_bivariate(B, T, v, deg, cons, bounds=[bound])


def test_box_bound_holds_on_the_whole_domain_and_is_the_qp_optimum(cz_bounded):
    v, bound, free, fit = cz_bounded
    assert surface_range(free.polynomial)["grid_max"] > 2.0  # the defect issue #18 reports
    # guaranteed over the continuum: the certified Bernstein enclosure is inside the box
    lo, hi = bernstein_enclosure(fit.polynomial, elevation=bound.elevation)
    assert bound.lower - 1e-12 <= lo and hi <= bound.upper + 1e-12
    rng = surface_range(fit.polynomial, n=201)
    assert bound.lower - 1e-12 <= rng["grid_min"] and rng["grid_max"] <= bound.upper + 1e-12
    assert fit.active_inequalities and float(fit.constraint_violation) < 1e-10
    # Table 2 still exact
    for c in costa2022_constraints("Cz"):
        g = np.linspace(-H, H, 5)
        bb = g if c.beta_rad is None else np.full(5, c.beta_rad)
        tt = g if c.theta_rad is None else np.full(5, c.theta_rad)
        np.testing.assert_allclose(fit.polynomial.derivative(bb, tt, c.d_beta, c.d_theta), c.value, atol=1e-9)
    # the same QP by SciPy SLSQP (independent solver)
    deg = COSTA2022_DEGREES["Cz"]
    A = np.asarray(design_matrix(deg, T, B))
    C, d, _ = constraint_matrix(costa2022_constraints("Cz"), deg)
    keep = []
    for i in range(C.shape[0]):
        if np.linalg.matrix_rank(C[keep + [i]]) > len(keep):
            keep.append(i)
    G, h, _ = bound.rows(deg)
    D = 1.0 / np.linalg.norm(A, axis=0)  # column scaling x = D y (the monomials differ by 10⁴)
    As, Cs, Gs = A * D, C[keep] * D, G * D
    res = scipy.optimize.minimize(
        lambda y: np.sum((As @ y - v) ** 2), np.zeros(A.shape[1]), method="SLSQP",
        jac=lambda y: 2 * As.T @ (As @ y - v),
        constraints=[{"type": "eq", "fun": lambda y: Cs @ y - d[keep], "jac": lambda y: Cs},
                     {"type": "ineq", "fun": lambda y: Gs @ y - h, "jac": lambda y: Gs}],
        options={"ftol": 1e-14, "maxiter": 1000})
    assert res.success, res.message
    ours = float(np.sum(np.asarray(fit.residuals) ** 2))
    assert ours <= res.fun * (1 + 1e-6)
    assert ours == pytest.approx(res.fun, rel=1e-4)
    # the residual cost of the box: more than the unconstrained-at-infinity optimum, still R² > 0.99
    assert ours > float(np.sum(np.asarray(free.residuals) ** 2)) and float(fit.r2) > 0.99


def test_surface_range_outside_the_hull():
    # P = β − 2θ: on the domain the extremes are at the corners (exact), outside the hull likewise.
    P = BivariatePolynomial(np.array([[0.0, -2.0], [1.0, 0.0]]))
    r = surface_range(P, exclude=SKEW_DATA_HULL, n=91)
    (a, b), (c, d) = SKEW_DOMAIN
    assert r["grid_max"] == pytest.approx(b - 2 * c) and r["argmax_deg"] == pytest.approx((90.0, -10.0))
    assert r["grid_min"] == pytest.approx(a - 2 * d) and r["argmin_deg"] == pytest.approx((0.0, 10.0))
    assert r["certified"] == pytest.approx((a - 2 * d, b - 2 * c))  # linear: the enclosure is exact


def test_box_bound_bad_inputs():
    with pytest.raises(ValueError, match="lower, upper"):
        BoxBound()
    with pytest.raises(ValueError, match="lower must be < upper"):
        BoxBound(1.0, 0.0)
    with pytest.raises(ValueError, match="theta_rad.*degrees"):
        BoxBound(0.0, beta_rad=(0.0, 1.0), theta_rad=(-10.0, 10.0))
    with pytest.raises(ValueError, match="elevation"):
        BoxBound(0.0, elevation=-1)
    with pytest.raises(ValueError, match="smoothness"):
        fit_bivariate(B, T, DATA.column("Cz"), DEG, smoothness=-1.0)
    with pytest.raises(ValueError, match="bounds"):
        fit_bivariate(B, T, DATA.column("Cz"), DEG, bounds=[(0.0, 1.0)])
    with pytest.raises(ValueError, match="method"):
        fit_bivariate(B, T, DATA.column("Cz"), DEG, bounds=[BoxBound(-1.0, 1.0)], method="kkt")
