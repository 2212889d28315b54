"""The one differentiable root finder of jaxaero: Newton's method on optimistix/lineax, differentiated by
the implicit function theorem (docs/concepts/design.md#flutter).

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

**Derivatives of a root found without them** (:func:`implicit_root`).  Where many roots are solved without
derivatives and one is kept (the lowest flutter crossing of :mod:`jaxaero.flutter.roots`), the kept root
gets its derivatives from the same implicit-function rule directly, without a second Newton solve:
``implicit_root`` is the identity in value and a ``custom_jvp`` whose rule is −(∂r/∂y)⁻¹ (∂r/∂θ)·θ̇ at
the root, written in differentiable operations of the root itself (the rule calls ``implicit_root``
again), so derivatives of every order are exact, as for :func:`newton_root`.  Nothing of it enters a
program that is not differentiated.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Int, PyTree

from ._results import RESULTS, first_failure

__all__ = ["RootSolution", "implicit_root", "newton_root"]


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
    import lineax as lx  # imported here: a CLI run that loads a kept program never traces a solve
    import optimistix as optx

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


def implicit_root(fn: Callable[[Any, Any], Array], root: Array, args: PyTree) -> Array:
    """``root`` (a root of ``fn(y, args) = 0``, found without derivatives) as the implicit function
    y(args): the same value, with dy/dargs = −(∂fn/∂y)⁻¹ ∂fn/∂args at the root and every higher
    derivative exact (module docstring).  ``root`` and ``fn(root, args)`` are 1-D arrays of one length;
    derivatives flow to the floating-point arrays of ``args`` (``root`` itself carries none).  A singular
    or non-finite Jacobian gives non-finite derivatives of that root only (no error: in a vmapped batch
    the other designs keep theirs); the caller's status says whether ``root`` is a converged root."""
    return _implicit(jax.lax.stop_gradient(root), args, fn=fn)


@eqx.filter_custom_jvp
def _implicit(root, args, *, fn):
    return root


@_implicit.def_jvp
def _implicit_jvp(primals, tangents, *, fn):
    root, args = primals
    _, t_args = tangents
    y = _implicit(root, args, fn=fn)  # the root as a differentiable function of args: exact higher orders
    # differentiate with respect to exactly the leaves that carry a tangent (whatever their type: a
    # Python float given to jax.grad arrives here as a non-array scalar with a tangent)
    flat, treedef = jax.tree.flatten(args)
    flat_t = treedef.flatten_up_to(t_args)
    idx = [i for i, t in enumerate(flat_t) if t is not None]

    def r_of(xs):
        leaves = list(flat)
        for i, x in zip(idx, xs):
            leaves[i] = x
        return fn(y, jax.tree.unflatten(treedef, leaves))

    xs = [jnp.asarray(flat[i]) for i in idx]
    ts = [jnp.asarray(flat_t[i], dtype=x.dtype) for i, x in zip(idx, xs)]
    _, dr = jax.jvp(r_of, (xs,), (ts,))
    J = jax.jacfwd(lambda z: fn(z, args))(y)
    return y, -jnp.linalg.solve(J, dr)
