"""The one differentiable root finder (jaxaero._roots on optimistix) and the static equilibrium built on
it (jaxaero.forces.hysteresis.static_equilibrium).

Expected numbers: closed forms (a torsion-only section with a linear moment curve has
θ_s = q C_M0 / (k − q C_M'), q = ½ρU²B²), an independent polynomial root (numpy.roots) for a cubic
moment curve, central finite differences of those closed forms for the first and second derivatives,
and Newton's convergence theory (one step from η = 0 cannot meet the tolerance of a nonlinear problem).
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxaero._results import RESULTS, status_name
from jaxaero._roots import newton_root
from jaxaero.aero.static import LinearStaticCoefficients, TabulatedStaticCoefficients
from jaxaero.forces.hysteresis import static_equilibrium
from jaxaero.forces.quasi_steady import QuasiSteady
from jaxaero.structure import section_model

B, RHO, I, FT = 31.0, 1.22, 2.47e6, 0.278
K_THETA = I * (2 * math.pi * FT) ** 2
C0, C1, C3 = 0.02, 1.1, -2.0  # C_M(α) = C0 + C1 α + C3 α³


def _torsion(coefficients):
    return section_model(22740.0, I, FT, 0.003, dofs="t"), QuasiSteady(coefficients, B, rho=RHO)


def _theta_linear(U):
    q = 0.5 * RHO * U**2 * B**2
    return q * C0 / (K_THETA - q * C1)


def test_newton_root_second_derivatives_are_exact():
    # theory: y = a^(1/3) solves y³ − a = 0; dy/da = a^(−2/3)/3, d²y/da² = −2 a^(−5/3)/9
    def cube_root(a):
        return newton_root(lambda y, a: y**3 - a, jnp.ones(1), a, rtol=1e-13, atol=1e-13, max_steps=50).value[0]

    a = 2.0
    assert float(cube_root(a)) == pytest.approx(a ** (1 / 3), rel=1e-14)
    assert float(jax.grad(cube_root)(a)) == pytest.approx(a ** (-2 / 3) / 3, rel=1e-12)
    assert float(jax.grad(jax.grad(cube_root))(a)) == pytest.approx(-2 * a ** (-5 / 3) / 9, rel=1e-12)
    # no real root of y² + a: a status, not an exception, also batched; a NaN input is flagged nonfinite
    # (start 0.3: Newton's map y → (y − a/y)/2 then wanders chaotically, never exactly onto y = 0)
    bad = jax.vmap(lambda a: newton_root(lambda y, a: y**2 + a, jnp.full(1, 0.3), a, rtol=1e-12, atol=1e-12,
                                         max_steps=20).status)(jnp.array([1.0, jnp.nan]))
    assert list(status_name(bad)) == ["not_converged", "nonfinite"]


def test_static_equilibrium_linear_moment_closed_form_and_derivatives():
    st, model = _torsion(LinearStaticCoefficients([0.0, 0.0, C0], [0.0, 0.0, C1]))
    U = 40.0
    res = static_equilibrium(st, model, U)
    assert res.status == RESULTS.successful
    theta = float(st.node_displacements(res.eta)[0, 2])
    assert theta == pytest.approx(_theta_linear(U), rel=1e-12)

    def theta_of(U):
        sol = static_equilibrium(st, model, U, throw=False)
        return st.node_displacements(sol.eta)[0, 2]

    h = 1e-3  # independent: central differences of the closed form (truncation ~h² relative)
    d1 = (_theta_linear(U + h) - _theta_linear(U - h)) / (2 * h)
    d2 = (_theta_linear(U + h) - 2 * _theta_linear(U) + _theta_linear(U - h)) / h**2
    assert float(jax.jit(jax.grad(theta_of))(U)) == pytest.approx(d1, rel=1e-8)
    assert float(jax.jit(jax.grad(jax.grad(theta_of)))(U)) == pytest.approx(d2, rel=1e-5)
    # vmap over speeds equals the closed form for each (jit/vmap-safe: no host-side check)
    Us = jnp.array([10.0, 30.0, 50.0])
    sols = jax.vmap(lambda u: static_equilibrium(st, model, u, throw=False))(Us)
    np.testing.assert_allclose(np.asarray(sols.eta)[:, 0] * np.asarray(st.mode_shapes)[0, 2, 0],
                               [_theta_linear(float(u)) for u in Us], rtol=1e-12)


def test_static_equilibrium_cubic_moment_and_non_convergence():
    alpha = np.deg2rad(np.linspace(-12.0, 12.0, 25))
    table = np.stack([np.zeros_like(alpha), np.zeros_like(alpha), C0 + C1 * alpha + C3 * alpha**3], axis=1)
    # the not-a-knot cubic spline of a cubic polynomial is that polynomial (exact)
    st, model = _torsion(TabulatedStaticCoefficients(alpha, table))
    U = 60.0
    q = 0.5 * RHO * U**2 * B**2
    # independent: the real root near 0 of q C3 θ³ + (q C1 − k) θ + q C0 = 0 (numpy.roots)
    roots = np.roots([q * C3, 0.0, q * C1 - K_THETA, q * C0])
    expected = min((r.real for r in roots if abs(r.imag) < 1e-12), key=abs)
    res = static_equilibrium(st, model, U)
    assert float(st.node_displacements(res.eta)[0, 2]) == pytest.approx(expected, rel=1e-10)
    # Newton theory: one step from η = 0 solves only the linearisation of a nonlinear problem
    one = static_equilibrium(st, model, U, max_steps=1, throw=False)
    assert one.status == RESULTS.not_converged
    with pytest.raises(Exception, match="did not converge"):
        static_equilibrium(st, model, U, max_steps=1)


def _cubic_system(y, args):
    # y0³ + a y0 − b = 0 and y1 − a b = 0 (a > 0: one real root y0, increasing in b)
    a, b = args
    return jnp.stack([y[0] ** 3 + a * y[0] - b, y[1] - a * b])


def _cubic_root_numpy(a, b):
    # independent root: numpy.roots of the cubic (the one real root), y1 = a b
    r = np.roots([1.0, 0.0, a, -b])
    return np.array([float(np.real(r[np.argmin(np.abs(np.imag(r)))])), a * b])


def test_implicit_root_derivatives_of_every_order_without_a_solve():
    # the root is found elsewhere (numpy, no derivatives); implicit_root adds the implicit-function
    # derivatives: first derivatives vs the implicit function theorem in closed form, second derivatives
    # vs central differences of the first; Python floats given to jax.grad are differentiated too
    from jaxaero._roots import implicit_root

    a0, b0 = 2.0, 3.0  # y0 = 1 (1 + 2 − 3 = 0)
    y_star = jnp.asarray(_cubic_root_numpy(a0, b0))
    assert abs(float(y_star[0]) - 1.0) < 1e-12

    def y0_of(a, b):
        return implicit_root(_cubic_system, y_star, (a, b))[0]

    # implicit function theorem: dy/da = −y/(3y² + a), dy/db = 1/(3y² + a) at y = 1, a = 2
    ga, gb = jax.grad(y0_of, argnums=(0, 1))(a0, b0)  # Python floats
    assert abs(float(ga) + 0.2) < 1e-14 and abs(float(gb) - 0.2) < 1e-14
    ga2, gb2 = jax.jit(jax.grad(y0_of, argnums=(0, 1)))(jnp.asarray(a0), jnp.asarray(b0))
    assert float(ga2) == float(ga) and float(gb2) == float(gb)
    # second derivatives: central differences of the closed-form gradient along the exact root curve
    def grad_closed(a, b):
        y = _cubic_root_numpy(a, b)[0]
        return np.array([-y / (3 * y**2 + a), 1 / (3 * y**2 + a)])

    h = 1e-5
    fd = np.stack([(grad_closed(a0 + h, b0) - grad_closed(a0 - h, b0)) / (2 * h),
                   (grad_closed(a0, b0 + h) - grad_closed(a0, b0 - h)) / (2 * h)])
    H = np.array(jax.jit(jax.hessian(y0_of, argnums=(0, 1)))(jnp.asarray(a0), jnp.asarray(b0)))
    np.testing.assert_allclose(H, fd, rtol=1e-8, atol=1e-10)
    # vmap over designs: each lane its own derivative (the closed form at its own root)
    a_s = jnp.asarray([1.0, 2.0, 4.0])
    roots = jnp.asarray(np.stack([_cubic_root_numpy(float(a), b0) for a in a_s]))
    g = jax.jit(jax.vmap(jax.grad(lambda a, y: implicit_root(_cubic_system, y, (a, b0))[0])))(a_s, roots)
    np.testing.assert_allclose(np.asarray(g), [grad_closed(float(a), b0)[0] for a in a_s], rtol=1e-12)
    # the value is the root given, bit for bit, and a program that is not differentiated holds no solve
    assert float(jax.jit(y0_of)(a0, b0)) == float(y_star[0])
    assert "_lu_solve" not in jax.jit(y0_of).lower(a0, b0).as_text()
    assert "_lu_solve" in jax.jit(jax.grad(y0_of)).lower(a0, b0).as_text()
