"""The shared optimisation loop: against closed-form least squares and scipy."""

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
import scipy.optimize

from identification.fit import least_squares_covariance, minimise

RNG = np.random.default_rng(0)
X = RNG.normal(size=(50, 4))
Y = X @ np.array([1.0, -2.0, 0.5, 3.0]) + 0.1 * RNG.normal(size=50)


def _resid(p, X, Y):
    return X @ p["w"] - Y


def _loss(p, X, Y):
    return 0.5 * jnp.sum(_resid(p, X, Y) ** 2)


def test_minimise_reaches_lstsq_solution():
    # Linear least squares: the optimum is numpy.linalg.lstsq's solution (independent computation).
    ref = np.linalg.lstsq(X, Y, rcond=None)[0]
    res = minimise(_loss, {"w": jnp.zeros(4)}, args=(X, Y), optimiser=optax.adam(0.05), steps=200)
    np.testing.assert_allclose(res.params["w"], ref, rtol=1e-8)
    assert bool(res.converged)


def test_covariance_matches_classical_ols_formula():
    # OLS covariance s²(XᵀX)⁻¹ with s² = RSS/(n − p): the textbook formula, computed by hand.
    ref = np.linalg.lstsq(X, Y, rcond=None)[0]
    sd, cov = least_squares_covariance(_resid, {"w": jnp.asarray(ref)}, X, Y)
    r = X @ ref - Y
    expected = (r @ r) / (50 - 4) * np.linalg.inv(X.T @ X)
    np.testing.assert_allclose(cov, expected, rtol=1e-10)
    np.testing.assert_allclose(sd["w"], np.sqrt(np.diag(expected)), rtol=1e-10)


def test_minimise_nonlinear_rosenbrock_vs_scipy():
    # Rosenbrock: scipy's BFGS and our L-BFGS reach the known minimum (1, 1).
    f = lambda p: (1 - p[0]) ** 2 + 100 * (p[1] - p[0] ** 2) ** 2  # noqa: E731
    res = minimise(f, jnp.array([-1.2, 1.0]), lbfgs_steps=500, gtol=1e-10)
    sp = scipy.optimize.minimize(lambda p: float(f(jnp.asarray(p))), [-1.2, 1.0], method="BFGS", tol=1e-12)
    np.testing.assert_allclose(res.params, [1.0, 1.0], atol=1e-7)
    np.testing.assert_allclose(res.params, sp.x, atol=1e-5)


def test_minimise_vmaps_over_restarts():
    f = lambda p, c: jnp.sum((p - c) ** 2)  # noqa: E731
    starts = jnp.array([[0.0, 0.0], [5.0, -3.0], [10.0, 1.0]])
    res = jax.vmap(lambda s: minimise(f, s, args=(jnp.array([1.0, 2.0]),), lbfgs_steps=50))(starts)
    np.testing.assert_allclose(res.params, np.tile([1.0, 2.0], (3, 1)), atol=1e-9)


def test_bad_arguments():
    with pytest.raises(ValueError, match="steps"):
        minimise(_loss, {"w": jnp.zeros(4)}, args=(X, Y), steps=0, lbfgs_steps=0)
    with pytest.raises(ValueError, match="more residuals"):
        least_squares_covariance(lambda p: p, jnp.zeros(3))
