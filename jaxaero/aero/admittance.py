"""Aerodynamic admittance: Sears, Liepmann, Davenport, and tabulated complex admittance.

The admittance ``chi`` relates a buffeting force to the quasi-steady force of a gust component of the
same frequency.  Frequencies are dimensionless:

* Sears / Liepmann use ``k = omega b / U = K/2`` (b half-chord), as Theodorsen;
* Davenport uses ``fhat = f B / U = K/(2 pi) = 1/V*``;
* :class:`TabulatedAdmittance` uses Scanlan's ``K = B omega / U``.

**Two readings of Davenport's expression** ``D(fhat) = 2 (7 fhat - 1 + exp(-7 fhat)) / (7 fhat)^2``
(both in use; :func:`davenport_admittance_squared` returns D itself, the choice is the caller's):

* ``"davenport"`` -- D is the *aerodynamic admittance function* |chi|^2 multiplying the force
  spectrum (Davenport 1962, "The response of slender, line-like structures to a gusty wind",
  Proc. ICE 23, where D is the spanwise-averaging/"aerodynamic admittance" of the force *spectrum*;
  also the usual reading in textbooks, e.g. Dyrbye & Hansen, *Wind Loads on Structures*, 1997).  The
  force amplitudes then carry ``chi = sqrt(D)``.
* ``"davenport-amplitude"`` (alias ``"iabse"``) -- D multiplies the buffeting-force *amplitudes*, so
  the force spectrum carries D^2.  This is what the IABSE Task Group 3.1 superstructure benchmark does
  (Diana et al., Struct. Eng. Int. 2020; docs/reference-values.md#davenport): with this reading the
  benchmark's RMS responses are reproduced (vertical within 6 %, torsional within 17 % at 15-75 m/s),
  with the other the torsional RMS comes out 8-28 % high.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Complex, Float

from jaxaero._validate import ArrayInput, as_float_array, check_grid, check_positive, check_same_length, check_table
from jaxaero.aero._bessel import bessel01
from jaxaero.aero._spline import check_bc_type, check_extrapolation, cubic_spline_eval

__all__ = [
    "sears",
    "sears_squared",
    "liepmann_sears_squared",
    "davenport_admittance_squared",
    "TabulatedAdmittance",
]


def sears(k: ArrayLike) -> Complex[Array, "*shape"]:
    """Sears function ``S(k) = 2 / (pi k (H0^(2)(k) - i H1^(2)(k)))`` (complex), real ``k > 0``.

    ``k = omega b / U = K/2``; lift on a thin aerofoil due to a sinusoidal vertical gust, referred to
    the gust at mid-chord (equal to ``(J0 - i J1) C + i J1``).  ``S(0+) = 1``,
    ``|S|^2 ~ 1/(2 pi k)`` for large k.  Concrete ``k <= 0``/NaN -> ``ValueError``; traced ->
    ``eqx.error_if``.
    """
    k = check_positive("k (Sears reduced frequency)", as_float_array(k), traced="error")
    return _sears(k)


@jax.jit
def _sears(k):
    j0, j1, y0, y1 = bessel01(k)
    # H0 - i H1 = (J0 - i Y0) - i (J1 - i Y1) = (J0 - Y1) - i (Y0 + J1)
    s = 0.5 * math.pi * k
    den = jax.lax.complex((j0 - y1) * s, -(y0 + j1) * s)
    return 1.0 / den


def sears_squared(k: ArrayLike) -> Float[Array, "*shape"]:
    """``|S(k)|^2`` (real), ``k = omega b / U > 0``."""
    k = check_positive("k (Sears reduced frequency)", as_float_array(k), traced="error")
    return _sears_squared(k)


@jax.jit
def _sears_squared(k):
    j0, j1, y0, y1 = bessel01(k)
    return 4.0 / ((math.pi * k) ** 2 * ((j0 - y1) ** 2 + (y0 + j1) ** 2))


def liepmann_sears_squared(k: ArrayLike) -> Float[Array, "*shape"]:
    """Liepmann's approximation ``|S(k)|^2 ~ 1/(1 + 2 pi k)``, ``k = omega b / U``.

    An approximation only: on ``0 < k < 2`` it lies below the exact ``|S|^2`` by up to ~15 %
    (ratio exact/Liepmann in [1, 1.17]); both tend to ``1/(2 pi k)`` as k -> inf.
    """
    k = as_float_array(k)
    return 1.0 / (1.0 + 2.0 * math.pi * k)


_DAV_SERIES_X = 0.5  # use the Taylor series for x = 7 fhat below this
_DAV_N = 16  # terms; remainder < 2 * 0.5^16 / 18! ~ 5e-21


def davenport_admittance_squared(fhat: ArrayLike) -> Float[Array, "*shape"]:
    """Davenport's expression ``D = 2 (7 fhat - 1 + exp(-7 fhat)) / (7 fhat)^2``, read as |chi|^2
    (``"davenport"``) or as the amplitude chi itself (``"davenport-amplitude"``, IABSE TG3.1): see the
    module docstring for the two readings and their sources.

    ``fhat = f B / U`` (IABSE TG3.1 benchmark buffeting, docs/reference-values.md#davenport).  The 0/0 at
    ``fhat = 0`` is removed with the Taylor series ``sum_n 2 (-x)^n / (n + 2)!`` (x = 7 fhat) for
    ``x < 0.5``, so the function is finite, equals 1 at 0 and is smooth (differentiable) everywhere.
    """
    return _davenport(as_float_array(fhat))


@jax.jit
def _davenport(fhat):
    x = 7.0 * fhat
    small = jnp.abs(x) < _DAV_SERIES_X
    xs = jnp.where(small, x, 0.0)
    xl = jnp.where(small, 1.0, x)
    coeffs = [2.0 * (-1.0) ** n / math.factorial(n + 2) for n in range(_DAV_N)]
    ser = jnp.full_like(xs, coeffs[-1])
    for c in coeffs[-2::-1]:
        ser = ser * xs + c
    direct = 2.0 * (xl + jnp.expm1(-xl)) / (xl * xl)
    return jnp.where(small, ser, direct)


class TabulatedAdmittance(eqx.Module):
    """Complex admittance tabulated vs ``K = B omega / U``, cubic-spline interpolated.

    Fields:
        K: (nK,) strictly increasing reduced frequencies (> 0).
        values: (nK, n_forces, n_components) complex admittances (e.g. forces D, L, M and gust
            components u, w).  Real and imaginary parts are interpolated separately with the same
            C^2 spline.
        extrapolation: ``"error"`` (default), ``"clamp"`` or ``"linear"`` (see
            ``jaxaero.aero.EXTRAPOLATION_POLICIES``).
        bc_type: ``"not-a-knot"`` (default) or ``"natural"``.

    ``__call__(K)`` returns complex ``K.shape + (n_forces, n_components)``.
    """

    K: Float[Array, " nK"]
    values: Complex[Array, "nK nf nc"]
    extrapolation: str = eqx.field(static=True, default="error")
    bc_type: str = eqx.field(static=True, default="not-a-knot")

    def __init__(
        self,
        K: ArrayInput,
        values: ArrayInput,
        extrapolation: str = "error",
        bc_type: str = "not-a-knot",
    ):
        self.K = as_float_array(K)
        v = jnp.asarray(values)
        if not jnp.issubdtype(v.dtype, jnp.complexfloating):
            v = v.astype(jnp.result_type(v, complex))
        self.values = v
        self.extrapolation = extrapolation
        self.bc_type = bc_type

    def __check_init__(self):
        check_extrapolation(self.extrapolation)
        check_bc_type(self.bc_type)
        check_grid("K", self.K)
        check_positive("K", self.K)
        if self.values.ndim != 3:
            raise ValueError(
                f"values must have shape (nK, n_forces, n_components); got {tuple(self.values.shape)}."
            )
        check_table(
            "values",
            self.values,
            (None, None),
            describe=lambda idx: f"force {idx[1]}, component {idx[2]} at K index {idx[0]}",
        )
        check_same_length("values", self.values, "K", self.K)

    def __call__(self, K: ArrayLike) -> Complex[Array, "*shape nf nc"]:
        ri = jnp.stack([jnp.real(self.values), jnp.imag(self.values)], axis=-1)
        out = cubic_spline_eval(
            self.K, ri, K, bc_type=self.bc_type, extrapolation=self.extrapolation, name="K"
        )
        return jax.lax.complex(out[..., 0], out[..., 1])
