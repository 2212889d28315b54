"""The static equilibrium of a deck in steady wind and its linear stability (eigenvalues of the exact
Jacobian of the coupled right-hand side, internal aerodynamic states included).

Equilibrium (generalising :func:`jaxaero.forces.hysteresis.static_equilibrium` to every model and
structure): η_s solves

    r(η) = −M η̈(x_rest(η)) / diag(K) = [K η − Σ_n w_n Φ_nᵀ F_n(still deck at η)] / diag(K) = 0,

x_rest(η) = (η, 0, s_rest) with the model's internal states of the still deck, by Newton's method
(:func:`jaxaero._roots.newton_root`: optimistix, implicit derivatives).  The whole field f(x_s) must then
vanish (internal states stationary too), else the status is ``no_equilibrium``.

Linear stability: J = ∂f/∂x at x_s by forward-mode AD of exactly the field the simulator integrates
(:class:`jaxaero.stability.field.VectorField`), eigenvalues λ (1/s; Re λ > 0 grows).  The *rightmost
pair* is the complex eigenvalue (Im λ > 0) of largest real part: its crossing of the imaginary axis in U
is the Hopf point (:mod:`jaxaero.stability.hopf`).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Complex, Float

from .._results import RESULTS, first_failure, maybe_throw
from .._roots import newton_root
from .field import VectorField

__all__ = ["Equilibrium", "equilibrium", "jacobian", "rightmost_pair", "OSCILLATORY_TOLERANCE"]

#: An eigenvalue counts as oscillatory (half of a complex pair) when Im λ > this × max |λ|.
OSCILLATORY_TOLERANCE = 1e-7

#: Largest |f(x_s)| (scaled as the field's rows, 1/s × state) accepted as stationary, relative to max|λ|·|x|.
STATIONARY_TOLERANCE = 1e-8


class Equilibrium(eqx.Module):
    """Static equilibrium at one mean speed and its linear stability (every field an array; ``vmap``-able).

    Fields: ``U`` (m/s); ``eta`` (n_modes,) generalised displacements; ``x`` the flat state (η, 0, s);
    ``jacobian`` (n_x, n_x) ∂f/∂x (1/s); ``eigenvalues`` (n_x,) complex, 1/s, sorted by decreasing real
    part; ``rightmost`` the complex eigenvalue with Im > 0 of largest real part (NaN if none);
    ``stable`` (every Re λ < 0); ``status`` successful, no_equilibrium or nonfinite.
    """

    U: Float[Array, ""]
    eta: Float[Array, " modes"]
    x: Float[Array, " n"]
    jacobian: Float[Array, "n n"]
    eigenvalues: Complex[Array, " n"]
    rightmost: Complex[Array, ""]
    status: RESULTS

    @property
    def stable(self):
        return jnp.all(jnp.real(self.eigenvalues) < 0)

    @property
    def ok(self):
        return self.status == RESULTS.successful


def _static_residual(eta, args):
    structure, model, U = args
    f = VectorField(structure, model, U)
    n = structure.n_modes
    acc = f(f.rest_state(eta))[n:2 * n]
    K = structure.stiffness_matrix()
    return -(structure.mass_matrix() @ acc) / jnp.diag(K)


def jacobian(structure, model, U, x):
    """∂f/∂x (n_x, n_x), 1/s, of the coupled field at flat state ``x`` in steady wind ``U``."""
    f = VectorField(structure, model, U)
    return jax.jacfwd(f)(x)


def rightmost_pair(eigenvalues):
    """The eigenvalue with Im λ > tolerance·max|λ| of largest real part (NaN + NaN j if none)."""
    lam = eigenvalues
    tol = OSCILLATORY_TOLERANCE * jnp.max(jnp.abs(lam))
    osc = jnp.imag(lam) > tol
    i = jnp.argmax(jnp.where(osc, jnp.real(lam), -jnp.inf))
    return jnp.where(jnp.any(osc), lam[i], jnp.nan + 1j * jnp.nan)


def equilibrium(structure, model, U, *, eta0=None, max_steps: int = 50, rtol: float = 1e-12, atol: float = 1e-13,
                divergence_limit=(50.0, 1.0), throw: bool = False) -> Equilibrium:
    """Static equilibrium at mean speed ``U`` (m/s) and its eigenvalues (module docstring).

    ``eta0``: Newton start (default η = 0, the unloaded deck).  A root whose section displacements exceed
    ``divergence_limit`` (translation m, rotation rad; as in :func:`jaxaero.simulate.simulate`) is no
    equilibrium of the deck (e.g. past static divergence, where Newton runs off to a huge twist).
    Derivatives of ``eta``/``eigenvalues``
    with respect to U, the structure's and the model's arrays come from the implicit function theorem.
    Works under ``jit``/``vmap`` (batched U gives one status per speed); ``throw=True`` raises on failure.
    """
    U = jnp.asarray(U, dtype=structure.mode_shapes.dtype)
    n = structure.n_modes
    e0 = jnp.zeros(n, U.dtype) if eta0 is None else jnp.asarray(eta0, U.dtype)
    sol = newton_root(_static_residual, e0, (structure, model, U), rtol=rtol, atol=atol, max_steps=max_steps)
    f = VectorField(structure, model, U)
    x = f.rest_state(sol.value)
    J = jax.jacfwd(f)(x)
    lam = jnp.linalg.eigvals(J)
    lam = lam[jnp.argsort(-jnp.real(lam))]
    scale = jnp.max(jnp.abs(lam)) * jnp.maximum(jnp.max(jnp.abs(x)), 1.0)
    stationary = jnp.max(jnp.abs(f(x))) <= STATIONARY_TOLERANCE * jnp.maximum(scale, 1e-300)
    finite = jnp.all(jnp.isfinite(J)) & jnp.all(jnp.isfinite(x))
    q = structure.node_displacements(sol.value)
    lim = jnp.array([divergence_limit[0], divergence_limit[0], divergence_limit[1]], dtype=q.dtype)
    beyond = ~jnp.all(jnp.abs(q) <= jnp.broadcast_to(lim, q.shape))
    status = first_failure(
        (~finite, RESULTS.nonfinite),
        (beyond, RESULTS.no_equilibrium),
        (sol.status != RESULTS.successful, RESULTS.no_equilibrium),
        (~stationary, RESULTS.no_equilibrium),
    )
    status = maybe_throw(status, throw, "equilibrium")
    return Equilibrium(U, sol.value, x, J, lam, rightmost_pair(lam), status)
