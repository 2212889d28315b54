"""Bessel and Hankel functions of real argument, in pure ``jnp`` (``jax.scipy.special`` has no
``Y0``/``Y1``).

``J0, J1, Y0, Y1`` from their power series (A&S 9.1.10-13, ``|x| <= 12``) and Hankel asymptotic
expansions (A&S 9.2.5-10, ``x > 12``), all four in one pass (:func:`bessel01`, shared series variable,
logarithm and sin/cos), with ``jax.custom_jvp`` derivatives from the recurrences (A&S 9.1.27-28):
``J0' = -J1``, ``Y0' = -Y1``, ``J1' = J0 - J1/x``, ``Y1' = Y0 - Y1/x``.  Accuracy in float64 (tested
against SciPy on [1e-3, 1e3]): absolute < 1e-10, and relative < 1e-13 where |Y0|, |Y1| are large near 0.

Hankel functions of the second kind ``H_n^(2) = J_n - i Y_n`` (n = 0, 1) back Theodorsen's and Sears'
functions (:mod:`jaxaero.aero.theodorsen`, :mod:`jaxaero.aero.admittance`).  jit/vmap/grad compatible.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from jaxaero._validate import as_float_array

__all__ = ["bessel01", "bessel_j0", "bessel_j1", "bessel_y0", "bessel_y1", "hankel2_0", "hankel2_1"]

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


#: The four power series (J0, J1, Y0, Y1 in t = x²/4) and the four asymptotic polynomials (P0, Q0, P1, Q1
#: in s = 1/x²) as the columns of one table each, evaluated together by :func:`_polyval_columns`.
_SERIES = np.stack([_CJ0, _CJ1, _CY0, _CY1], axis=-1)
_ASYM = np.stack([_P0, _Q0, _P1, _Q1], axis=-1)


def _polyval_columns(coeffs: np.ndarray, t: Array) -> Array:
    """Horner's rule for every column of ``coeffs`` (highest power first) at once: shape ``t.shape +
    (columns,)``.  The same operations, in the same order, as one Horner evaluation per column, but one
    vector multiply-add per power instead of one per column and power: the program (and its compile
    time, which every flutter and buffeting program pays for each use of Theodorsen's or Sears'
    function) is a quarter of the size."""
    shape = t.shape + coeffs.shape[1:]
    tt = jnp.broadcast_to(t[..., None], shape)
    out = jnp.broadcast_to(jnp.asarray(coeffs[0], t.dtype), shape)
    for c in coeffs[1:]:
        out = out * tt + jnp.broadcast_to(jnp.asarray(c, t.dtype), shape)
    return out


def _split(x: Array):
    """|x|, small-branch argument and large-branch argument (each clamped into its own domain
    so that the unused branch of ``jnp.where`` never produces inf/NaN)."""
    ax = jnp.abs(x)
    small = ax <= _X_SWITCH
    xs = jnp.where(small, ax, _X_SWITCH)
    xl = jnp.where(small, _X_SWITCH + 1.0, ax)
    return ax, small, xs, xl


def _asym(xl: Array):
    """Hankel asymptotics for n = 0, 1: J_n = sqrt(2/(pi x)) (P_n cos chi_n - Q_n sin chi_n),
    Y_n = sqrt(2/(pi x)) (P_n sin chi_n + Q_n cos chi_n), chi_n = x - (n/2 + 1/4) pi."""
    pq = _polyval_columns(_ASYM, 1.0 / (xl * xl))
    amp = jnp.sqrt(2.0 / (np.pi * xl))
    out = []
    for nu in (0, 1):
        P, Q = pq[..., 2 * nu], pq[..., 2 * nu + 1] / xl
        chi = xl - (0.5 * nu + 0.25) * np.pi
        c, sn = jnp.cos(chi), jnp.sin(chi)
        out.append((amp * (P * c - Q * sn), amp * (P * sn + Q * c)))
    return out


@jax.jit
def _bessel01_impl(x):
    """(J0, J1, Y0, Y1)(x) in one pass (shared series variable, logarithm and sin/cos)."""
    ax, small, xs, xl = _split(x)
    t = 0.25 * xs * xs
    pos = xs > 0
    xs_safe = jnp.where(pos, xs, 1.0)
    log_half = jnp.log(0.5 * xs_safe)
    series = _polyval_columns(_SERIES, t)
    j0s = series[..., 0]
    j1s = 0.5 * xs * series[..., 1]
    y0s = (2.0 / np.pi) * (log_half + _EULER_GAMMA) * j0s + series[..., 2]
    y1s = (2.0 / np.pi) * log_half * j1s - 2.0 / (np.pi * xs_safe) + 0.5 * xs * series[..., 3]
    y0s = jnp.where(pos, y0s, -jnp.inf)
    y1s = jnp.where(pos, y1s, -jnp.inf)
    (j0l, y0l), (j1l, y1l) = _asym(xl)
    j0 = jnp.where(small, j0s, j0l)
    j1 = jnp.sign(x) * jnp.where(small, j1s, j1l)
    neg = x < 0
    y0 = jnp.where(neg, jnp.nan, jnp.where(small, y0s, y0l))
    y1 = jnp.where(neg, jnp.nan, jnp.where(small, y1s, y1l))
    return j0, j1, y0, y1


@jax.custom_jvp
def bessel01(x):
    """``(J0, J1, Y0, Y1)(x)`` elementwise (x float array; Y is -inf at 0 and NaN for x < 0)."""
    return _bessel01_impl(x)


@bessel01.defjvp
def _bessel01_jvp(primals, tangents):
    # A&S 9.1.27-28: J0' = -J1, Y0' = -Y1, J1' = J0 - J1/x (1/2 at 0), Y1' = Y0 - Y1/x
    (x,), (dx,) = primals, tangents
    j0, j1, y0, y1 = out = bessel01(x)
    x_safe = jnp.where(x == 0, 1.0, x)
    dj1 = jnp.where(x == 0, 0.5, j0 - j1 / x_safe)
    dy1 = y0 - y1 / x
    return out, (-j1 * dx, dj1 * dx, -y1 * dx, dy1 * dx)


def _j0(x):
    return bessel01(x)[0]


def _j1(x):
    return bessel01(x)[1]


def _y0(x):
    return bessel01(x)[2]


def _y1(x):
    return bessel01(x)[3]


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
