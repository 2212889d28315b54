"""Special functions and small numerical kernels shared by the aerodynamic data modules.

Contents
--------
* Bessel functions ``J0, J1, Y0, Y1`` of real argument (``jax.scipy.special`` has no ``Y0``/``Y1``),
  implemented from their power series (``|x| <= 12``) and Hankel asymptotic expansions (``x > 12``),
  with ``jax.custom_jvp`` derivatives from the recurrences (A&S 9.1.27-28):
  ``J0' = -J1``, ``Y0' = -Y1``, ``J1' = J0 - J1/x``, ``Y1' = Y0 - Y1/x``.
  Accuracy in float64 (tested against SciPy on [1e-3, 1e3]): absolute < 1e-10, and relative
  < 1e-13 where |Y0|, |Y1| are large near 0.
* Hankel functions of the second kind ``H0^(2)``, ``H1^(2)`` and Theodorsen's circulation function
  ``C(k) = H1^(2)(k) / (H1^(2)(k) + i H0^(2)(k))`` (Theodorsen 1935; REFERENCE_CASES "Analytic
  references"), ``k = omega b / U = K / 2`` with ``b`` the half-chord.
* A C^2 cubic spline on a strictly increasing grid (not-a-knot or natural end conditions) with an
  explicit out-of-range policy, written in pure ``jnp`` so it is differentiable with respect to the
  query point, the knots and the tabulated values.  It backs every tabulated quantity in
  ``jaxaero.aero``.
* Validation helpers: a plain ``ValueError`` naming the value when the input is concrete, and
  ``eqx.error_if`` when it is traced (inside ``jit``/``vmap``).

Everything is jit/vmap/grad compatible.  Float64 is recommended (tests enable x64); the library does
not change the global JAX configuration.
"""

from __future__ import annotations

import functools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

__all__ = [
    "bessel_j0",
    "bessel_j1",
    "bessel_y0",
    "bessel_y1",
    "hankel2_0",
    "hankel2_1",
    "theodorsen",
    "theodorsen_FG",
    "EXTRAPOLATION_POLICIES",
    "SPLINE_BC_TYPES",
    "cubic_spline_slopes",
    "cubic_spline_eval",
]

# ----------------------------------------------------------------------------------------------
# Validation helpers
# ----------------------------------------------------------------------------------------------


def is_traced(x) -> bool:
    """True if any leaf of ``x`` is a JAX tracer (i.e. we are inside jit/vmap/grad)."""
    return any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree_util.tree_leaves(x))


def concrete_or_none(x):
    """``numpy`` view of ``x`` when it is concrete, else ``None``."""
    if is_traced(x):
        return None
    try:
        return np.asarray(x)
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
        return None


def fmt_value(v) -> str:
    """repr of a (numpy) scalar as a plain Python number, e.g. ``0.2`` rather than ``array(0.2)``."""
    try:
        return repr(np.asarray(v).item())
    except (ValueError, TypeError):
        return repr(v)


def as_float_array(x) -> Array:
    """``jnp.asarray`` promoting integers/bools to the default float dtype (keeps float32/64)."""
    x = jnp.asarray(x)
    if not jnp.issubdtype(x.dtype, jnp.inexact):
        x = x.astype(jnp.result_type(float))
    return x


def check_positive(x: Array, name: str) -> Array:
    """Require ``x > 0`` elementwise (NaN fails).

    Concrete input: raise ``ValueError`` naming ``name`` and the first offending value.
    Traced input: attach an ``eqx.error_if`` check (raises at run time) and return ``x``.
    """
    xc = concrete_or_none(x)
    if xc is not None:
        bad = ~(xc > 0)
        if np.any(bad):
            idx = tuple(int(i) for i in np.argwhere(bad)[0]) if xc.ndim else ()
            val = xc[idx] if xc.ndim else xc
            where = f"{name}[{', '.join(map(str, idx))}]" if idx else name
            raise ValueError(f"{where} must be finite and > 0; got {fmt_value(val)}.")
        return x
    return eqx.error_if(x, ~(x > 0), f"{name} must be finite and > 0 (a traced value was not).")


# ----------------------------------------------------------------------------------------------
# Bessel functions of real argument
# ----------------------------------------------------------------------------------------------

_X_SWITCH = 12.0  # power series for |x| <= 12, Hankel asymptotics above
_N_SERIES = 40  # terms of the power series in t = x^2/4 (converged to < 1e-18 rel. at x = 12)
_N_ASYM = 24  # terms a_0..a_23 of the asymptotic series; first omitted term ~6e-12 at x = 12
_EULER_GAMMA = 0.57721566490153286060651209008240243


def _series_coefficients():
    """Power-series coefficients in t = x^2/4 (A&S 9.1.10-11), highest power first for polyval."""
    k = np.arange(_N_SERIES)
    fact = np.array([math.factorial(int(i)) for i in k], dtype=float)
    fact1 = np.array([math.factorial(int(i) + 1) for i in k], dtype=float)
    sign = (-1.0) ** k
    harm = np.concatenate([[0.0], np.cumsum(1.0 / np.arange(1, _N_SERIES))])  # H_k
    # J0 = sum (-t)^k/(k!)^2
    cj0 = sign / fact**2
    # J1 = (x/2) sum (-t)^k/(k!(k+1)!)
    cj1 = sign / (fact * fact1)
    # Y0 = (2/pi)(ln(x/2)+gamma) J0 - (2/pi) sum H_k (-t)^k/(k!)^2
    cy0 = -(2.0 / np.pi) * harm * sign / fact**2
    # Y1 = (2/pi) ln(x/2) J1 - 2/(pi x) - (1/pi)(x/2) sum (psi(k+1)+psi(k+2)) (-t)^k/(k!(k+1)!)
    #   psi(k+1) + psi(k+2) = 2 H_k + 1/(k+1) - 2 gamma
    psi_sum = 2.0 * harm + 1.0 / (k + 1.0) - 2.0 * _EULER_GAMMA
    cy1 = -(1.0 / np.pi) * psi_sum * sign / (fact * fact1)
    return tuple(c[::-1].copy() for c in (cj0, cj1, cy0, cy1))


def _asymptotic_coefficients(nu: int):
    """a_k(nu) = prod_{j<=k} (4 nu^2 - (2j-1)^2) / (k! 8^k) (A&S 9.2.5-10), split into P and Q.

    P(x) = sum_m (-1)^m a_{2m} x^{-2m},  Q(x) = sum_m (-1)^m a_{2m+1} x^{-2m-1}.
    Returned as polynomial coefficients in s = 1/x^2 (highest first): P = p(s), Q = q(s)/x.
    """
    a = [1.0]
    for kk in range(1, _N_ASYM):
        a.append(a[-1] * (4.0 * nu * nu - (2 * kk - 1) ** 2) / (kk * 8.0))
    a = np.array(a)
    p = np.array([(-1.0) ** m * a[2 * m] for m in range(_N_ASYM // 2)])
    q = np.array([(-1.0) ** m * a[2 * m + 1] for m in range(_N_ASYM // 2)])
    return p[::-1].copy(), q[::-1].copy()


_CJ0, _CJ1, _CY0, _CY1 = _series_coefficients()
_P0, _Q0 = _asymptotic_coefficients(0)
_P1, _Q1 = _asymptotic_coefficients(1)


def _polyval(coeffs: np.ndarray, t: Array) -> Array:
    out = jnp.full_like(t, coeffs[0])
    for c in coeffs[1:]:
        out = out * t + c
    return out


def _split(x: Array):
    """|x|, small-branch argument and large-branch argument (each clamped into its own domain
    so that the unused branch of ``jnp.where`` never produces inf/NaN)."""
    ax = jnp.abs(x)
    small = ax <= _X_SWITCH
    xs = jnp.where(small, ax, _X_SWITCH)
    xl = jnp.where(small, _X_SWITCH + 1.0, ax)
    return ax, small, xs, xl


def _asym(xl: Array, nu: int):
    """Hankel asymptotics: J = sqrt(2/(pi x)) (P cos chi - Q sin chi), Y = ... (P sin chi + Q cos chi)."""
    p, q = (_P0, _Q0) if nu == 0 else (_P1, _Q1)
    s = 1.0 / (xl * xl)
    P = _polyval(p, s)
    Q = _polyval(q, s) / xl
    chi = xl - (0.5 * nu + 0.25) * np.pi
    amp = jnp.sqrt(2.0 / (np.pi * xl))
    c, sn = jnp.cos(chi), jnp.sin(chi)
    return amp * (P * c - Q * sn), amp * (P * sn + Q * c)


@jax.jit
def _bessel01_impl(x):
    """(J0, J1, Y0, Y1)(x) in one pass (shared series variable, logarithm and sin/cos)."""
    ax, small, xs, xl = _split(x)
    t = 0.25 * xs * xs
    pos = xs > 0
    xs_safe = jnp.where(pos, xs, 1.0)
    log_half = jnp.log(0.5 * xs_safe)
    j0s = _polyval(_CJ0, t)
    j1s = 0.5 * xs * _polyval(_CJ1, t)
    y0s = (2.0 / np.pi) * (log_half + _EULER_GAMMA) * j0s + _polyval(_CY0, t)
    y1s = (2.0 / np.pi) * log_half * j1s - 2.0 / (np.pi * xs_safe) + 0.5 * xs * _polyval(_CY1, t)
    y0s = jnp.where(pos, y0s, -jnp.inf)
    y1s = jnp.where(pos, y1s, -jnp.inf)
    j0l, y0l = _asym(xl, 0)
    j1l, y1l = _asym(xl, 1)
    j0 = jnp.where(small, j0s, j0l)
    j1 = jnp.sign(x) * jnp.where(small, j1s, j1l)
    neg = x < 0
    y0 = jnp.where(neg, jnp.nan, jnp.where(small, y0s, y0l))
    y1 = jnp.where(neg, jnp.nan, jnp.where(small, y1s, y1l))
    return j0, j1, y0, y1


@jax.custom_jvp
def _bessel01(x):
    return _bessel01_impl(x)


@_bessel01.defjvp
def _bessel01_jvp(primals, tangents):
    # A&S 9.1.27-28: J0' = -J1, Y0' = -Y1, J1' = J0 - J1/x (1/2 at 0), Y1' = Y0 - Y1/x
    (x,), (dx,) = primals, tangents
    j0, j1, y0, y1 = out = _bessel01(x)
    x_safe = jnp.where(x == 0, 1.0, x)
    dj1 = jnp.where(x == 0, 0.5, j0 - j1 / x_safe)
    dy1 = y0 - y1 / x
    return out, (-j1 * dx, dj1 * dx, -y1 * dx, dy1 * dx)


def _j0(x):
    return _bessel01(x)[0]


def _j1(x):
    return _bessel01(x)[1]


def _y0(x):
    return _bessel01(x)[2]


def _y1(x):
    return _bessel01(x)[3]


def bessel_j0(x: ArrayLike) -> Array:
    """Bessel function of the first kind J0(x), real x (any sign), elementwise.

    Power series (A&S 9.1.10) for ``|x| <= 12``, Hankel asymptotic expansion (A&S 9.2.5) above.
    Derivative ``J0' = -J1`` (custom JVP).  Absolute error < 1e-10 (float64).
    """
    return _j0(as_float_array(x))


def bessel_j1(x: ArrayLike) -> Array:
    """Bessel function of the first kind J1(x), real x (odd in x).  ``J1' = J0 - J1/x``."""
    return _j1(as_float_array(x))


def bessel_y0(x: ArrayLike) -> Array:
    """Bessel function of the second kind Y0(x) for x > 0 (``-inf`` at 0, NaN for x < 0).

    Power series (A&S 9.1.13) for ``x <= 12``, Hankel asymptotics above.  ``Y0' = -Y1``.
    """
    return _y0(as_float_array(x))


def bessel_y1(x: ArrayLike) -> Array:
    """Bessel function of the second kind Y1(x) for x > 0 (``-inf`` at 0, NaN for x < 0).

    Power series (A&S 9.1.11) for ``x <= 12``, Hankel asymptotics above.  ``Y1' = Y0 - Y1/x``.
    """
    return _y1(as_float_array(x))


def hankel2_0(x: ArrayLike) -> Array:
    """Hankel function of the second kind H0^(2)(x) = J0(x) - i Y0(x), x > 0 (complex)."""
    x = as_float_array(x)
    return jax.lax.complex(_j0(x), -_y0(x))


def hankel2_1(x: ArrayLike) -> Array:
    """Hankel function of the second kind H1^(2)(x) = J1(x) - i Y1(x), x > 0 (complex)."""
    x = as_float_array(x)
    return jax.lax.complex(_j1(x), -_y1(x))


# ----------------------------------------------------------------------------------------------
# Theodorsen
# ----------------------------------------------------------------------------------------------


def theodorsen_FG(k: ArrayLike) -> tuple[Array, Array]:
    """Real and imaginary parts (F, G) of Theodorsen's function C(k) = F + iG.

    ``k = omega b / U = K/2`` (b = half-chord, dimensionless), real ``k > 0``.  With
    ``C = H1^(2)/(H1^(2) + i H0^(2))`` and ``H_n^(2) = J_n - i Y_n``:

        F = (J1 (J1 + Y0) + Y1 (Y1 - J0)) / D,   G = -(J1 J0 + Y1 Y0) / D,
        D = (J1 + Y0)^2 + (J0 - Y1)^2.

    Limits: C(0+) = 1, C(inf) = 1/2; G < 0 for all k > 0.
    ``k <= 0`` or NaN raises ``ValueError`` (concrete input) or an ``eqx.error_if`` run-time error
    (traced input).
    """
    k = check_positive(as_float_array(k), "k (Theodorsen reduced frequency)")
    return _theodorsen_FG(k)


@jax.jit
def _theodorsen_FG(k):
    j0, j1, y0, y1 = _bessel01(k)
    a = j1 + y0
    b = j0 - y1
    d = a * a + b * b
    F = (j1 * a + y1 * (y1 - j0)) / d
    G = -(j1 * j0 + y1 * y0) / d
    return F, G


def theodorsen(k: ArrayLike) -> Array:
    """Theodorsen's circulation function C(k) = H1^(2)(k) / (H1^(2)(k) + i H0^(2)(k)) (complex).

    ``k = omega b / U = K/2``, real ``k > 0``.  See :func:`theodorsen_FG`.
    REFERENCE_CASES: C(0.1) = 0.831924 - 0.172302i, C(0.5) = 0.597936 - 0.150710i,
    C(1) = 0.539435 - 0.100273i.
    """
    F, G = theodorsen_FG(k)
    return jax.lax.complex(F, G)


# ----------------------------------------------------------------------------------------------
# Cubic spline kernel with explicit out-of-range policy
# ----------------------------------------------------------------------------------------------

EXTRAPOLATION_POLICIES = ("error", "clamp", "linear")
"""Out-of-range policies of all tabulated quantities:

* ``"error"`` (default): a query outside ``[x_min, x_max]`` raises ``ValueError`` when concrete, or an
  ``eqx.error_if`` run-time error when traced.  No silent extrapolation.
* ``"clamp"``: hold the end values (zero slope outside).
* ``"linear"``: continue linearly with the end slope of the spline (C^1 across the ends).
"""

SPLINE_BC_TYPES = ("not-a-knot", "natural")


def check_policy(extrapolation: str, field: str = "extrapolation") -> None:
    if extrapolation not in EXTRAPOLATION_POLICIES:
        raise ValueError(
            f"{field}={extrapolation!r} is not a valid out-of-range policy; "
            f"valid: {', '.join(map(repr, EXTRAPOLATION_POLICIES))}."
        )


def check_bc_type(bc_type: str, field: str = "bc_type") -> None:
    if bc_type not in SPLINE_BC_TYPES:
        raise ValueError(
            f"{field}={bc_type!r} is not a valid spline end condition; "
            f"valid: {', '.join(map(repr, SPLINE_BC_TYPES))}."
        )


def check_grid(x, name: str) -> None:
    """Validate a concrete 1-D grid: finite, at least 2 points, strictly increasing."""
    xc = concrete_or_none(x)
    if xc is None:
        return
    if xc.ndim != 1:
        raise ValueError(f"{name} must be 1-D; got shape {xc.shape}.")
    if xc.shape[0] < 2:
        raise ValueError(f"{name} needs at least 2 points; got {xc.shape[0]}.")
    bad = ~np.isfinite(xc)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise ValueError(f"{name}[{i}] is not finite: {fmt_value(xc[i])}.")
    dx = np.diff(xc)
    if np.any(dx <= 0):
        i = int(np.argmax(dx <= 0)) + 1
        raise ValueError(
            f"{name} must be strictly increasing; {name}[{i}] = {fmt_value(xc[i])} <= "
            f"{name}[{i - 1}] = {fmt_value(xc[i - 1])}."
        )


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


def _out_of_range_check(xq: Array, x: Array, name: str) -> Array:
    xqc = concrete_or_none(xq)
    xc = concrete_or_none(x)
    if xqc is not None and xc is not None:
        lo, hi = xc[0], xc[-1]
        bad = ~((xqc >= lo) & (xqc <= hi))
        if np.any(bad):
            val = xqc[tuple(np.argwhere(bad)[0])] if xqc.ndim else xqc
            raise ValueError(
                f"{name} = {fmt_value(val)} is outside the tabulated range "
                f"[{fmt_value(lo)}, {fmt_value(hi)}] and "
                f"extrapolation='error'; use extrapolation='clamp' or 'linear' to allow it."
            )
        return xq
    return eqx.error_if(
        xq,
        ~((xq >= x[0]) & (xq <= x[-1])),
        f"{name} is outside the tabulated range and extrapolation='error'.",
    )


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
    if extrapolation == "error":
        xq = _out_of_range_check(xq, x, name)
    if derivative not in (0, 1):
        raise ValueError(f"derivative must be 0 or 1; got {derivative!r}.")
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


def check_table_values(values, name: str, expected_trailing: tuple, describe) -> None:
    """Validate a concrete table ``values`` of shape ``(n, *expected_trailing)``: shape and finiteness.

    ``describe(index_tuple) -> str`` names an entry (e.g. ``"C_L at alpha index 4"``) for messages.
    ``expected_trailing`` may contain ``None`` for free dimensions.
    """
    vc = concrete_or_none(values)
    if vc is None:
        return
    trail = vc.shape[1:]
    ok = vc.ndim == 1 + len(expected_trailing) and all(
        e is None or e == g for e, g in zip(expected_trailing, trail)
    )
    if not ok:
        exp = ", ".join("n" if e is None else str(e) for e in (None,) + tuple(expected_trailing))
        raise ValueError(f"{name} must have shape ({exp}); got {tuple(vc.shape)}.")
    bad = ~np.isfinite(vc)
    if np.any(bad):
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(
            f"{name}[{', '.join(map(str, idx))}] ({describe(idx)}) is not finite: "
            f"{fmt_value(vc[idx])}."
        )


def check_same_length(x, values, xname: str, vname: str) -> None:
    xc, vc = concrete_or_none(x), concrete_or_none(values)
    if xc is None or vc is None:
        return
    if vc.ndim == 0 or vc.shape[0] != xc.shape[0]:
        raise ValueError(
            f"{vname} must have one row per {xname} point: expected leading dimension "
            f"{xc.shape[0]}, got shape {tuple(vc.shape)}."
        )
