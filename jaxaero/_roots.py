"""The one differentiable root finder of jaxaero: Newton's method on optimistix/lineax, differentiated by
the implicit function theorem (DESIGN.md, "Numerics").

Used for the flutter point (the bordered system E(U, ω) v = 0, cᴴ v = 1 of :mod:`jaxaero.flutter.roots`),
the static divergence speed of state-space systems (det A(U) = 0) and the static equilibrium of a deck in
steady wind (:func:`jaxaero.forces.hysteresis.static_equilibrium`).

:func:`newton_root` wraps ``optimistix.root_find`` with ``optimistix.Newton`` (an LU factorisation of the
forward-mode Jacobian at every step) and ``adjoint=optimistix.ImplicitAdjoint`` (LU again): the root y(θ)
of r(y, θ) = 0 has the derivative dy/dθ = −(∂r/∂y)⁻¹ ∂r/∂θ, evaluated at the root, and that rule is itself
written in differentiable operations of the root, so second derivatives (Hessian–vector products,
``jax.hessian``) are exact too — nothing is differentiated through the iterations and no Jacobian is
frozen by ``stop_gradient``.  Failures are reported, never raised inside a traced function: the
optimistix result is mapped onto :class:`jaxaero._results.RESULTS` (``nonfinite`` for NaN/inf iterates or
residuals, ``not_converged`` for every other failure: steps exhausted, singular Jacobian).

**Non-finite guard (batches).**  Inside ``vmap(grad(...))`` one bad design (a NaN table, a singular mass
matrix) must not poison the batch, but the implicit adjoint's linear solve raises on a non-finite
Jacobian.  So the residual is solved in the guarded form r̃(y) = r(y) where r(y) is finite, else y − y0:
identical (with all its derivatives) wherever r is finite, and a harmless identity system where it is
not.  A root whose last residual evaluation was not finite is reported as ``nonfinite``, so the guard
never turns a non-root into a "converged" answer.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import optimistix as optx
from jaxtyping import Array, Int, PyTree

from ._results import RESULTS, first_failure

__all__ = ["RootSolution", "newton_root"]


class RootSolution(eqx.Module):
    """Outcome of :func:`newton_root`: ``value`` (the root, same pytree as ``y0``), ``status`` (a
    :class:`~jaxaero._results.RESULTS` item: successful, not_converged or nonfinite) and ``n_steps``
    (Newton steps taken)."""

    value: PyTree[Array]
    status: RESULTS
    n_steps: Int[Array, ""]


def newton_root(
    fn: Callable[[Any, Any], PyTree[Array]],
    y0: PyTree[Array],
    args: PyTree = None,
    *,
    rtol: float,
    atol: float,
    max_steps: int,
    lower: PyTree[Array] | None = None,
    upper: PyTree[Array] | None = None,
) -> RootSolution:
    """Root of ``fn(y, args) = 0`` (as many equations as unknowns) by Newton's method from ``y0``.

    Termination (optimistix's Cauchy criterion, max norm): the last step |Δy| ≤ atol + rtol |y| and the
    residual |fn| ≤ atol, so ``fn`` should be scaled to order one.  ``lower``/``upper`` clip the iterates
    to a box (e.g. a bracket).  Gradients and higher derivatives of ``value`` with respect to anything in
    ``args`` come from the implicit function theorem (module docstring); ``y0`` carries no derivative.
    Works under ``jit``/``vmap``; failures go into ``status``.  ``y`` and ``fn(y, args)`` must be arrays of
    the same shape (the non-finite guard of the module docstring).
    """
    y0 = jax.lax.stop_gradient(y0)
    solver = optx.Newton(rtol=rtol, atol=atol, linear_solver=lx.LU())
    options = {}
    if lower is not None:
        options["lower"] = lower
    if upper is not None:
        options["upper"] = upper
    sol = optx.root_find(
        _guarded,
        solver,
        y0,
        (fn, y0, args),
        options,
        has_aux=True,
        max_steps=max_steps,
        adjoint=optx.ImplicitAdjoint(linear_solver=lx.LU()),
        throw=False,
    )
    # sol.aux: whether r was finite at the last evaluated iterate, whose residual met the tolerance
    finite = _all_finite(sol.value) & sol.aux
    status = first_failure(
        (~finite | (sol.result == optx.RESULTS.nonfinite), RESULTS.nonfinite),
        (sol.result != optx.RESULTS.successful, RESULTS.not_converged),
    )
    return RootSolution(sol.value, status, sol.stats["num_steps"])


def _all_finite(tree):
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree_util.tree_leaves(tree)]))


def _guarded(y, args):
    """(r(y) where finite, else y − y0; whether r(y) was finite): module docstring.  y and r are arrays of
    the same shape."""
    fn, y0, fn_args = args
    r = fn(y, fn_args)
    finite = _all_finite(r)
    return jnp.where(finite, r, y - y0), finite
