"""Theodorsen's circulation function ``C(k)`` of the thin aerofoil in harmonic motion.

``C(k) = H1^(2)(k) / (H1^(2)(k) + i H0^(2)(k)) = F(k) + i G(k)`` (Theodorsen 1935, NACA Report 496;
docs/reference-values.md#theodorsen), with ``k = omega b / U = K / 2`` the reduced frequency on the half-chord
``b = B/2`` (``K = B omega / U``, :func:`jaxaero.conventions.reduced_frequency`).  Built on the in-house
Bessel functions of :mod:`jaxaero.aero._bessel`; jit/vmap/grad compatible.  Its rational (R.T. Jones,
multi-lag) approximations are in :mod:`jaxaero.aero.rational`.
"""

from __future__ import annotations

import jax
from jaxtyping import Array, ArrayLike

from jaxaero._validate import as_float_array, check_positive
from jaxaero.aero._bessel import bessel01

__all__ = ["theodorsen", "theodorsen_FG", "theodorsen_FG_unchecked"]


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
    k = check_positive("k (Theodorsen reduced frequency)", as_float_array(k), traced="error")
    return theodorsen_FG_unchecked(k)


@jax.jit
def theodorsen_FG_unchecked(k):
    """:func:`theodorsen_FG` without the input check (for callers that checked ``k`` already)."""
    j0, j1, y0, y1 = bessel01(k)
    a = j1 + y0
    b = j0 - y1
    d = a * a + b * b
    F = (j1 * a + y1 * (y1 - j0)) / d
    G = -(j1 * j0 + y1 * y0) / d
    return F, G


def theodorsen(k: ArrayLike) -> Array:
    """Theodorsen's circulation function C(k) = H1^(2)(k) / (H1^(2)(k) + i H0^(2)(k)) (complex).

    ``k = omega b / U = K/2``, real ``k > 0``.  See :func:`theodorsen_FG`.
    Reference values (docs/reference-values.md#theodorsen): C(0.1) = 0.831924 - 0.172302i,
    C(0.5) = 0.597936 - 0.150710i, C(1) = 0.539435 - 0.100273i.
    """
    F, G = theodorsen_FG(k)
    return jax.lax.complex(F, G)
