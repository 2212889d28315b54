"""Tests of jaxaero.conventions: reduced quantities and exact flutter-derivative conversions.

Sources of the expected numbers are stated per test: "theory" (the defining equations quoted in
conventions.py and docs/concepts/flutter-derivatives.md: D10 eq. 2, D13 eqs. 1-3, Simiu & Scanlan),
"invariant" (round trips, force equality) or a published formula (docs/reference-values.md#flat-plate-derivatives).
"""

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxaero import conventions as cv
from jaxaero.aero import flat_plate_derivatives_simiu, theodorsen_FG

CONVS = cv.FD_CONVENTIONS


def _random_fds(shape, seed=0):
    rng = np.random.default_rng(seed)
    return rng.normal(size=shape + (3, 6)), rng.uniform(0.05, 5.0, size=shape)


def test_constants():
    # theory: fixed internal ordering q = (y, z, theta), forces (D, L, M)
    assert (cv.DOF_Y, cv.DOF_Z, cv.DOF_THETA) == (0, 1, 2)
    assert (cv.FORCE_D, cv.FORCE_L, cv.FORCE_M) == (0, 1, 2)
    assert cv.CANONICAL_CONVENTION == "scanlan-up"


def test_reduced_quantities():
    # theory: K = B omega / U, V* = U/(fB) = 2 pi / K, V*_omega = 1/K
    U = jnp.array([10.0, 30.0, 77.45])
    B, f = 31.0, jnp.array([0.1, 0.278, 0.5])
    omega = 2 * np.pi * f
    K = cv.reduced_frequency(omega, U, B)
    np.testing.assert_allclose(K, B * omega / U, rtol=1e-15)
    vs = cv.reduced_velocity(f, U, B)
    np.testing.assert_allclose(vs, U / (f * B), rtol=1e-15)
    np.testing.assert_allclose(vs, 2 * np.pi / K, rtol=1e-14)
    np.testing.assert_allclose(cv.reduced_velocity_omega(omega, U, B), 1 / K, rtol=1e-14)
    np.testing.assert_allclose(cv.vstar_to_K(vs), K, rtol=1e-14)
    np.testing.assert_allclose(cv.K_to_vstar(K), vs, rtol=1e-14)
    # D10: V* = 10 at V = 7 m/s, f = 0.7 Hz with B = 1 m
    assert float(cv.reduced_velocity(0.7, 7.0, 1.0)) == pytest.approx(10.0, rel=1e-14)


def test_unknown_convention_message():
    with pytest.raises(ValueError, match=r"'nasa'.*'scanlan-up'.*'simiu-scanlan'.*'zasso'"):
        cv.convert_flutter_derivatives(np.zeros((3, 6)), 1.0, "nasa", "zasso")
    with pytest.raises(ValueError, match="nasa"):
        cv.fd_names("nasa")


def test_shape_error():
    with pytest.raises(ValueError, match=r"\(\.\.\., 3, 6\).*\(3, 5\)"):
        cv.to_canonical(np.zeros((3, 5)), 1.0, "zasso")


def test_fd_names():
    up = cv.fd_names("scanlan-up")
    assert len(up) == 18 and up[0] == "P1*" and up[6] == "H1*" and up[17] == "A6*"
    assert cv.fd_names("simiu-scanlan") == up
    z = cv.fd_names("zasso")
    assert z[0] == "p1*" and z[8] == "h3*" and z[14] == "a3*"


@pytest.mark.parametrize("a,b", list(itertools.permutations(CONVS, 2)))
def test_round_trip_all_pairs(a, b):
    # invariant: a -> b -> a is the identity (to rounding)
    vals, K = _random_fds((4, 5), seed=CONVS.index(a) * 3 + CONVS.index(b))
    there = cv.convert_flutter_derivatives(vals, K, a, b)
    back = cv.convert_flutter_derivatives(there, K, b, a)
    np.testing.assert_allclose(back, vals, rtol=1e-14, atol=1e-14)
    # and through the third convention as well
    c = next(x for x in CONVS if x not in (a, b))
    via = cv.convert_flutter_derivatives(
        cv.convert_flutter_derivatives(there, K, b, c), K, c, a
    )
    np.testing.assert_allclose(via, vals, rtol=1e-14, atol=1e-14)


def test_broadcast_scalar_K():
    vals, _ = _random_fds((7,))
    out = cv.from_canonical(vals, 0.7, "zasso")
    ref = cv.from_canonical(vals, np.full(7, 0.7), "zasso")
    np.testing.assert_array_equal(out, ref)


def test_simiu_sign_set():
    # theory (h = -z, L_ss = -L): exactly H2, H3, H5, H6, A1, A4, P5, P6 flip
    vals, K = _random_fds(())
    ss = np.asarray(cv.convert_flutter_derivatives(vals, K, "scanlan-up", "simiu-scanlan"))
    up = np.asarray(cv.convert_flutter_derivatives(vals, K, "simiu-scanlan", "scanlan-up"))
    names = cv.fd_names("scanlan-up")
    flipped = {"H2*", "H3*", "H5*", "H6*", "A1*", "A4*", "P5*", "P6*"}
    for n, v, s, u in zip(names, vals.ravel(), ss.ravel(), up.ravel()):
        expected = -v if n in flipped else v
        assert s == expected and u == expected, n


def test_zasso_explicit_entries():
    # theory (D10 eq. 2, D13 eqs. 1-3 with the uniform index map), entry by entry
    vals, K = _random_fds(())
    P, H, A = vals
    z = np.asarray(cv.from_canonical(vals, K, "zasso"))
    p, h, a = z
    for X, x in ((H, h), (A, a)):
        np.testing.assert_allclose(
            x,
            [-K * X[0], -K * X[1], K**2 * X[2], 2 / np.pi * X[3], -K * X[4], 2 / np.pi * X[5]],
            rtol=1e-15,
        )
    np.testing.assert_allclose(
        p,
        [-K * P[4], -K * P[1], K**2 * P[2], 2 / np.pi * P[5], -K * P[0], 2 / np.pi * P[3]],
        rtol=1e-15,
    )


def _forces_scanlan(fd, K, U, B, rho, q, qd, down=False):
    """Self-excited forces from the literal Scanlan form; down=True: h, L positive downward."""
    y, z, th = q
    yd, zd, thd = qd
    if down:
        z, zd = -z, -zd
    P, H, A = fd
    qU = 0.5 * rho * U**2
    D = qU * B * (K * P[0] * yd / U + K * P[1] * B * thd / U + K**2 * P[2] * th
                  + K**2 * P[3] * y / B + K * P[4] * zd / U + K**2 * P[5] * z / B)
    L = qU * B * (K * H[0] * zd / U + K * H[1] * B * thd / U + K**2 * H[2] * th
                  + K**2 * H[3] * z / B + K * H[4] * yd / U + K**2 * H[5] * y / B)
    M = qU * B**2 * (K * A[0] * zd / U + K * A[1] * B * thd / U + K**2 * A[2] * th
                     + K**2 * A[3] * z / B + K * A[4] * yd / U + K**2 * A[5] * y / B)
    if down:
        L = -L
    return np.array([D, L, M])


def _forces_zasso(fd, K, U, B, rho, q, qd):
    """Literal D10 eq. 2 / D13 eqs. 1-3 form, uniform map 1: zd, 2: thd, 3: th, 4: z, 5: yd, 6: y."""
    y, z, th = q
    yd, zd, thd = qd
    vsw = 1.0 / K
    c = np.pi / (2 * vsw**2)
    qU = 0.5 * rho * U**2

    def row(x):
        return (-x[0] * zd / U - x[1] * B * thd / U + x[2] * th + x[3] * c * z / B
                - x[4] * yd / U + x[5] * c * y / B)

    p, h, a = fd
    return np.array([qU * B * row(p), qU * B * row(h), qU * B**2 * row(a)])


def test_forces_equal_in_every_convention():
    # invariant: the same physical force (D, L, M; L up) whichever convention the FDs are in
    vals, K = _random_fds(())
    rng = np.random.default_rng(3)
    q, qd = rng.normal(size=3), rng.normal(size=3)
    U, B, rho = 23.0, 31.0, 1.22
    ref = _forces_scanlan(vals, K, U, B, rho, q, qd)
    ss = np.asarray(cv.from_canonical(vals, K, "simiu-scanlan"))
    np.testing.assert_allclose(_forces_scanlan(ss, K, U, B, rho, q, qd, down=True), ref,
                               rtol=1e-13)
    zs = np.asarray(cv.from_canonical(vals, K, "zasso"))
    np.testing.assert_allclose(_forces_zasso(zs, K, U, B, rho, q, qd), ref, rtol=1e-13)


def test_conversion_differentiable():
    # theory: d h1*/dK = -H1*, d h3*/dK = 2 K H3*, d H1*/dK (from zasso) = h1*/K^2
    vals, K = _random_fds(())
    jac = jax.jacfwd(lambda k: cv.from_canonical(vals, k, "zasso"))(jnp.asarray(K))
    np.testing.assert_allclose(jac[1, 0], -vals[1, 0], rtol=1e-14)
    np.testing.assert_allclose(jac[2, 2], 2 * K * vals[2, 2], rtol=1e-14)
    jac2 = jax.jacfwd(lambda k: cv.to_canonical(vals, k, "zasso"))(jnp.asarray(K))
    np.testing.assert_allclose(jac2[1, 0], vals[1, 0] / K**2, rtol=1e-14)
    # jit / vmap compatible
    f = jax.jit(jax.vmap(lambda v, k: cv.convert_flutter_derivatives(v, k, "zasso", "simiu-scanlan")))
    vb, Kb = _random_fds((3,))
    np.testing.assert_allclose(f(vb, Kb), cv.convert_flutter_derivatives(vb, Kb, "zasso", "simiu-scanlan"),
                               rtol=1e-15)


def test_zasso_requires_positive_K():
    with pytest.raises(ValueError, match="K .*0"):
        cv.from_canonical(np.ones((3, 6)), 0.0, "zasso")


# ------------------------------------------------------------------------------------------------
# Flat plate (Theodorsen; simiu-scanlan formulas, docs/reference-values.md#flat-plate-derivatives) through conversions
# ------------------------------------------------------------------------------------------------

K_SMALL = np.array([1e-2, 1e-3, 1e-4, 1e-5])


def test_flat_plate_quasi_steady_limits_all_conventions():
    ss = np.asarray(flat_plate_derivatives_simiu(K_SMALL))
    K2 = K_SMALL**2
    # theory (quasi-steady thin aerofoil): K^2 H3*(ss) -> -2 pi, K^2 A3* -> pi/2
    err_h3 = np.abs(K2 * ss[:, 1, 2] + 2 * np.pi)
    err_a3 = np.abs(K2 * ss[:, 2, 2] - np.pi / 2)
    assert np.all(np.diff(err_h3) < 0) and err_h3[-1] < 2 * np.pi * 1e-4
    assert np.all(np.diff(err_a3) < 0) and err_a3[-1] < np.pi / 2 * 1e-4
    up = np.asarray(cv.to_canonical(ss, K_SMALL, "simiu-scanlan"))
    np.testing.assert_allclose(K2[-1] * up[-1, 1, 2], 2 * np.pi, rtol=1e-4)  # +C_L' when L is up
    z = np.asarray(cv.convert_flutter_derivatives(ss, K_SMALL, "simiu-scanlan", "zasso"))
    # theory (D10 quasi-steady identification): h3* -> C_L' = 2 pi, a3* -> C_M' = pi/2,
    # h1* -> C_L' + C_D = 2 pi (C_D = 0 for the flat plate)
    np.testing.assert_allclose(z[-1, 1, 2], 2 * np.pi, rtol=1e-4)
    np.testing.assert_allclose(z[-1, 2, 2], np.pi / 2, rtol=1e-4)
    np.testing.assert_allclose(z[-1, 1, 0], 2 * np.pi, rtol=1e-4)


def test_flat_plate_zasso_h4_exact():
    # theory: h4* = (2/pi) H4* = 1 + 4 G/K exactly
    # (H4* = (pi/2)(1 + 4G/K), docs/reference-values.md#flat-plate-derivatives)
    K = np.array([0.05, 0.3, 1.0, 2.5, 8.0])
    _, G = theodorsen_FG(K / 2)
    z = np.asarray(cv.from_canonical(cv.to_canonical(flat_plate_derivatives_simiu(K), K,
                                                     "simiu-scanlan"), K, "zasso"))
    np.testing.assert_allclose(z[:, 1, 3], 1 + 4 * np.asarray(G) / K, rtol=1e-14)
    # and h1* = 2 pi F exactly
    F, _ = theodorsen_FG(K / 2)
    np.testing.assert_allclose(z[:, 1, 0], 2 * np.pi * np.asarray(F), rtol=1e-14)
