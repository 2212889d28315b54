"""The shared optimisation loop of every identification problem (one place, used by all fitters).

``minimise(loss, params, ...)`` runs gradient descent on a scalar loss of a parameter pytree inside one
compiled ``lax.while_loop``: an optax first-order phase (Adam by default) followed by an optional
L-BFGS phase (``optax.lbfgs`` with its zoom line search) that polishes to a tight gradient tolerance.
``least_squares_covariance`` gives the Gauss–Newton parameter covariance s²(JᵀJ)⁻¹ of a residual
function at the optimum (the "reported uncertainty" of a fit).

Positivity or other constraints are handled by the caller's parametrisation (e.g. poles d = softplus(x)),
never by clipping inside the loop.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import optax
from jax.flatten_util import ravel_pytree
from jaxtyping import Array, Float, Int

from jaxaero._repr import result_repr

PyTree = Any


class MinimiseResult(eqx.Module):
    """Outcome of :func:`minimise`.

    Fields: ``params`` (the optimum, same pytree as the initial guess), ``loss`` (final value),
    ``grad_norm`` (L2 norm of the final gradient), ``n_steps`` (iterations used: first-order + L-BFGS),
    ``converged`` (``grad_norm <= gtol`` or relative loss change below ``ftol`` in the L-BFGS phase),
    ``history`` (loss per iteration of the first-order phase, NaN where unused).
    """

    params: PyTree
    loss: Float[Array, ""]
    grad_norm: Float[Array, ""]
    n_steps: Int[Array, ""]
    converged: Array
    history: Float[Array, " steps"]

    __repr__ = result_repr(skip=("history",))


def _first_order(loss, params, optimiser, steps, args):
    opt_state = optimiser.init(params)
    vg = jax.value_and_grad(loss)

    def body(carry, _):
        p, s = carry
        val, g = vg(p, *args)
        updates, s = optimiser.update(g, s, p)
        return (optax.apply_updates(p, updates), s), val

    (params, _), history = jax.lax.scan(body, (params, opt_state), None, length=steps)
    return params, history


def _lbfgs(loss, params, steps, gtol, ftol, memory_size, args):
    fn = lambda p: loss(p, *args)  # noqa: E731
    opt = optax.lbfgs(memory_size=memory_size)
    vg = optax.value_and_grad_from_state(fn)
    state = opt.init(params)
    val0, g0 = jax.value_and_grad(fn)(params)

    def cond(c):
        _, _, k, val, prev, gnorm = c
        small_change = jnp.abs(prev - val) <= ftol * jnp.maximum(jnp.abs(val), 1e-300)
        return (k < steps) & (gnorm > gtol) & ~((k > 0) & small_change)

    def body(c):
        p, s, k, val, _, _ = c
        v, g = vg(p, state=s)
        updates, s = opt.update(g, s, p, value=v, grad=g, value_fn=fn)
        p = optax.apply_updates(p, updates)
        v_new, g_new = jax.value_and_grad(fn)(p)
        return p, s, k + 1, v_new, v, optax.tree_utils.tree_norm(g_new)

    init = (params, state, jnp.asarray(0), val0, jnp.asarray(jnp.inf, val0.dtype), optax.tree_utils.tree_norm(g0))
    p, _, k, val, prev, gnorm = jax.lax.while_loop(cond, body, init)
    return p, k, val, prev, gnorm


def minimise(
    loss: Callable[..., Array],
    params: PyTree,
    *,
    args: tuple = (),
    optimiser: optax.GradientTransformation | None = None,
    steps: int = 0,
    lbfgs_steps: int = 200,
    gtol: float = 1e-10,
    ftol: float = 1e-15,
    memory_size: int = 20,
) -> MinimiseResult:
    """Minimise ``loss(params, *args)`` (a scalar) over the pytree ``params``.

    Args:
        loss: differentiable scalar function of ``params`` (and ``args``).
        params: initial guess (pytree of float arrays).
        args: extra arguments passed to ``loss`` (data), differentiable through for implicit use.
        optimiser: optax transformation of the first-order phase (default ``optax.adam(1e-2)``).
        steps: iterations of the first-order phase (0 skips it).
        lbfgs_steps: maximum L-BFGS iterations after it (0 skips it).
        gtol: gradient-norm tolerance of the L-BFGS phase; ftol: relative loss-change tolerance.

    Returns:
        :class:`MinimiseResult`.  Works under ``jax.jit`` and ``jax.vmap`` (e.g. vmapped restarts).
    """
    if steps < 0 or lbfgs_steps < 0 or steps + lbfgs_steps == 0:
        raise ValueError(f"minimise: need steps + lbfgs_steps > 0 (got steps={steps}, lbfgs_steps={lbfgs_steps})")
    optimiser = optax.adam(1e-2) if optimiser is None else optimiser
    history = jnp.full((max(steps, 1),), jnp.nan)
    if steps:
        params, history = _first_order(loss, params, optimiser, steps, args)
    n = jnp.asarray(steps)
    if lbfgs_steps:
        params, k, val, prev, gnorm = _lbfgs(loss, params, lbfgs_steps, gtol, ftol, memory_size, args)
        converged = (gnorm <= gtol) | (jnp.abs(prev - val) <= ftol * jnp.maximum(jnp.abs(val), 1e-300))
        n = n + k
    else:
        val, g = jax.value_and_grad(loss)(params, *args)
        gnorm = optax.tree_utils.tree_norm(g)
        converged = gnorm <= gtol
    return MinimiseResult(params, val, gnorm, n, converged, history)


def least_squares_covariance(residuals: Callable[..., Array], params: PyTree, *args) -> tuple[PyTree, Array]:
    """Gauss–Newton covariance of the parameters of a least-squares fit at its optimum.

    With r(p) the residual vector (n,), J = ∂r/∂p (n × m) and s² = ‖r‖²/(n − m), the covariance is
    s² (JᵀJ)⁻¹.  Returns (standard deviations with the pytree structure of ``params``, full m × m
    covariance of the flattened parameters).  Raises if n ≤ m.
    """
    flat, unravel = ravel_pytree(params)
    r_flat = lambda x: residuals(unravel(x), *args).reshape(-1)  # noqa: E731
    r = r_flat(flat)
    n, m = r.shape[0], flat.shape[0]
    if n <= m:
        raise ValueError(f"least_squares_covariance: need more residuals ({n}) than parameters ({m})")
    J = jax.jacfwd(r_flat)(flat)
    s2 = jnp.sum(r**2) / (n - m)
    cov = s2 * jnp.linalg.inv(J.T @ J)
    return unravel(jnp.sqrt(jnp.diag(cov))), cov
