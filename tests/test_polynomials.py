"""Polynomial fits of static coefficients (C22 §2.3): free, constrained (exact/KKT/optax), inequalities,
R², symmetry extension, differentiability, errors."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize

from identification.polynomials import (
    BivariatePolynomial,
    Constraint,
    constraint_matrix,
    costa2022_constraints,
    design_matrix,
    fit_bivariate,
    fit_univariate,
    grid_inequalities,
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
