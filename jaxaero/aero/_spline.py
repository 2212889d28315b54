"""C^2 cubic-spline interpolation of tabulated aerodynamic data, with an explicit out-of-range policy.

The spline is written in pure ``jnp`` so it is differentiable with respect to the query point, the
knots and the tabulated values (``lax.linalg.tridiagonal_solve`` for the knot slopes).  It backs every
tabulated quantity of :mod:`jaxaero.aero` (static coefficients, flutter derivatives, admittances) and
the tabulated models of :mod:`jaxaero.forces`.  End conditions ``"not-a-knot"`` (as
``scipy.interpolate.CubicSpline``) or ``"natural"``; out-of-range policies ``"error"`` (default; no
silent extrapolation), ``"clamp"`` and ``"linear"``.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike

from jaxaero._validate import as_float_array, check_choice, check_in_range

__all__ = [
    "EXTRAPOLATION_POLICIES",
    "SPLINE_BC_TYPES",
    "check_bc_type",
    "check_extrapolation",
    "cubic_spline_eval",
    "cubic_spline_slopes",
]

EXTRAPOLATION_POLICIES = ("error", "clamp", "linear")
"""Out-of-range policies of all tabulated quantities:

* ``"error"`` (default): a query outside ``[x_min, x_max]`` raises ``ValueError`` when concrete, or an
  ``eqx.error_if`` run-time error when traced.  No silent extrapolation.
* ``"clamp"``: hold the end values (zero slope outside).
* ``"linear"``: continue linearly with the end slope of the spline (C^1 across the ends).
"""

SPLINE_BC_TYPES = ("not-a-knot", "natural")

_OUT_OF_RANGE_HINT = " and extrapolation='error'; use extrapolation='clamp' or 'linear' to allow it"


def check_extrapolation(extrapolation: str, where: str = "") -> str:
    """``extrapolation`` is one of :data:`EXTRAPOLATION_POLICIES` (else ``ValueError``)."""
    return check_choice("extrapolation", extrapolation, EXTRAPOLATION_POLICIES, where, what="out-of-range policy")


def check_bc_type(bc_type: str, where: str = "") -> str:
    """``bc_type`` is one of :data:`SPLINE_BC_TYPES` (else ``ValueError``)."""
    return check_choice("bc_type", bc_type, SPLINE_BC_TYPES, where, what="spline end condition")


def cubic_spline_slopes(x: Array, y: Array, bc_type: str = "not-a-knot") -> Array:
    """Knot slopes ``s_i = S'(x_i)`` of the C^2 cubic spline through ``(x_i, y_i)``.

    ``x``: (n,) strictly increasing; ``y``: (n, m).  End conditions: ``"not-a-knot"`` (third
    derivative continuous at ``x_1`` and ``x_{n-2}``; n = 3 gives the interpolating parabola,
    n = 2 the straight line, as in SciPy) or ``"natural"`` (S'' = 0 at both ends).  Interior rows:

        h_i s_{i-1} + 2 (h_{i-1} + h_i) s_i + h_{i-1} s_{i+1} = 3 (h_i d_{i-1} + h_{i-1} d_i),

    with ``h_i = x_{i+1} - x_i`` and ``d_i = (y_{i+1} - y_i)/h_i``.  The tridiagonal system is solved
    with ``lax.linalg.tridiagonal_solve`` (differentiable in x and y).
    """
    n = x.shape[0]
    h = jnp.diff(x)
    d = jnp.diff(y, axis=0) / h[:, None]
    if n == 2:
        return jnp.concatenate([d, d], axis=0)
    dtype = jnp.result_type(x, y)
    if n == 3 and bc_type == "not-a-knot":
        # Parabola: s0 + s1 = 2 d0 ; h1 s0 + 2(h0+h1) s1 + h0 s2 = 3(h1 d0 + h0 d1) ; s1 + s2 = 2 d1
        diag = jnp.stack([1.0, 2.0 * (h[0] + h[1]), 1.0 + 0 * h[0]]).astype(dtype)
        lower = jnp.stack([0.0 * h[0], h[1], 1.0 + 0 * h[0]]).astype(dtype)
        upper = jnp.stack([1.0 + 0 * h[0], h[0], 0.0 * h[0]]).astype(dtype)
        rhs = jnp.stack([2.0 * d[0], 3.0 * (h[1] * d[0] + h[0] * d[1]), 2.0 * d[1]])
        return jax.lax.linalg.tridiagonal_solve(lower, diag, upper, rhs.astype(dtype))
    # interior rows i = 1..n-2
    lo_i = h[1:]  # coefficient of s_{i-1}
    di_i = 2.0 * (h[:-1] + h[1:])
    up_i = h[:-1]  # coefficient of s_{i+1}
    rhs_i = 3.0 * (h[1:, None] * d[:-1] + h[:-1, None] * d[1:])
    if bc_type == "natural":
        d0, u0, r0 = 2.0 + 0 * h[0], 1.0 + 0 * h[0], 3.0 * d[0]
        ln, dn, rn = 1.0 + 0 * h[0], 2.0 + 0 * h[0], 3.0 * d[-1]
    else:  # not-a-knot, n >= 4
        w = h[0] + h[1]
        d0, u0 = h[1], w
        r0 = ((h[0] + 2.0 * w) * h[1] * d[0] + h[0] ** 2 * d[1]) / w
        w = h[-1] + h[-2]
        ln, dn = w, h[-2]
        rn = (h[-1] ** 2 * d[-2] + (2.0 * w + h[-1]) * h[-2] * d[-1]) / w
    zero = 0.0 * h[0]
    lower = jnp.concatenate([zero[None], lo_i, ln[None]]).astype(dtype)
    diag = jnp.concatenate([d0[None], di_i, dn[None]]).astype(dtype)
    upper = jnp.concatenate([u0[None], up_i, zero[None]]).astype(dtype)
    rhs = jnp.concatenate([r0[None], rhs_i, rn[None]], axis=0).astype(dtype)
    return jax.lax.linalg.tridiagonal_solve(lower, diag, upper, rhs)


def cubic_spline_eval(
    x: Array,
    y: Array,
    xq: ArrayLike,
    *,
    bc_type: str = "not-a-knot",
    extrapolation: str = "error",
    derivative: int = 0,
    name: str = "query",
    slopes: Array | None = None,
) -> Array:
    """Evaluate the C^2 cubic spline through ``(x, y)`` (or its first derivative) at ``xq``.

    Args:
        x: (n,) strictly increasing knots.
        y: (n, *trail) tabulated values (real).
        xq: query points, any shape ``Q``.
        bc_type: ``"not-a-knot"`` or ``"natural"``.
        extrapolation: ``"error"``, ``"clamp"`` or ``"linear"`` (see ``EXTRAPOLATION_POLICIES``).
        derivative: 0 for values, 1 for ``dS/dx``.
        name: used in error messages.
        slopes: the knot slopes ``cubic_spline_slopes(x, y.reshape(n, -1), bc_type)`` if already
            computed (e.g. once outside a time-stepping loop); None solves them here.

    Returns:
        Array of shape ``Q + trail``.  Piecewise Hermite form on ``[x_i, x_{i+1}]``, ``t = xq - x_i``:
        ``S = y_i + s_i t + c2 t^2 + c3 t^3``, ``c2 = (3 d_i - 2 s_i - s_{i+1})/h_i``,
        ``c3 = (s_i + s_{i+1} - 2 d_i)/h_i^2``.
    """
    xq = as_float_array(xq)
    check_extrapolation(extrapolation)
    check_bc_type(bc_type)
    check_choice("derivative", derivative, (0, 1))
    if extrapolation == "error":
        xq = check_in_range(name, xq, x[0], x[-1], traced="error", what="the tabulated range",
                            hint=_OUT_OF_RANGE_HINT)
    return _spline_eval(x, y, xq, bc_type, extrapolation, derivative, slopes)


@functools.partial(jax.jit, static_argnums=(3, 4, 5))
def _spline_eval(x, y, xq, bc_type, extrapolation, derivative, slopes=None):
    trail = y.shape[1:]
    n = x.shape[0]
    y2 = y.reshape(n, -1)
    s = cubic_spline_slopes(x, y2, bc_type) if slopes is None else slopes.reshape(n, -1)
    xc = jnp.clip(xq, x[0], x[-1])
    # "compare_all" is branch-free and far faster than the default binary-search loop for the small
    # tables of bridge aerodynamics (inside a scan step it avoids a nested while loop).
    method = "compare_all" if n <= 256 else "scan"
    i = jnp.clip(jnp.searchsorted(x, xc, side="right", method=method) - 1, 0, n - 2)
    h = (x[i + 1] - x[i])[..., None]
    t = (xc - x[i])[..., None]
    yi, yj, si, sj = y2[i], y2[i + 1], s[i], s[i + 1]
    dd = (yj - yi) / h
    c2 = (3.0 * dd - 2.0 * si - sj) / h
    c3 = (si + sj - 2.0 * dd) / (h * h)
    if derivative == 0:
        out = yi + t * (si + t * (c2 + t * c3))
        if extrapolation == "linear":
            below = (xq < x[0])[..., None]
            slope_end = jnp.where(below, s[0], s[-1])
            out = out + slope_end * (xq - xc)[..., None]
    elif derivative == 1:
        out = si + t * (2.0 * c2 + 3.0 * t * c3)
        outside = ((xq < x[0]) | (xq > x[-1]))[..., None]
        if extrapolation == "clamp":
            out = jnp.where(outside, 0.0, out)
        elif extrapolation == "linear":
            below = (xq < x[0])[..., None]
            out = jnp.where(outside, jnp.where(below, s[0], s[-1]), out)
    else:
        raise ValueError(f"derivative must be 0 or 1; got {derivative!r}.")
    return out.reshape(xq.shape + trail)
