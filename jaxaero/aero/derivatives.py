"""Flutter derivatives (18 per reduced frequency) as functions of ``K = B omega / U``.

All models return arrays of shape ``K.shape + (3, 6)`` in the canonical ``"scanlan-up"`` convention
of :mod:`jaxaero.conventions` (row 0 drag ``P*``, row 1 lift ``H*``, row 2 moment ``A*``; column
``j - 1`` = index ``j``; z and L upward, theta and M nose-up, y and D along wind).  Tables in other
conventions (Simiu & Scanlan, Zasso ``h*, a*, p*`` vs ``V*``) are converted exactly on read
(:meth:`TabulatedFlutterDerivatives.from_table`).
"""

from __future__ import annotations

import abc
import math

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from jaxaero._validate import (
    ArrayInput,
    as_float_array,
    check_choice,
    check_grid,
    check_positive,
    check_same_length,
    check_table,
    concrete_or_none,
)
from jaxaero.aero._spline import check_bc_type, check_extrapolation, cubic_spline_eval
from jaxaero.aero.theodorsen import theodorsen_FG_unchecked
from jaxaero.conventions import (
    K_to_vstar,
    check_convention,
    fd_names,
    from_canonical,
    to_canonical,
    vstar_to_K,
)

__all__ = [
    "AbstractFlutterDerivatives",
    "FlatPlateDerivatives",
    "TabulatedFlutterDerivatives",
    "flat_plate_derivatives_simiu",
]


class AbstractFlutterDerivatives(eqx.Module):
    """Flutter derivatives vs reduced frequency ``K = B omega / U`` (dimensionless, > 0)."""

    @abc.abstractmethod
    def __call__(self, K: ArrayLike) -> Float[Array, "*shape 3 6"]:
        """Scanlan-up flutter derivatives at ``K`` (any shape); returns ``K.shape + (3, 6)``."""

    def in_convention(self, K: ArrayLike, convention: str) -> Float[Array, "*shape 3 6"]:
        """The same derivatives expressed in another convention tag (exact conversion)."""
        K = as_float_array(K)
        return from_canonical(self(K), K, convention)


def flat_plate_derivatives_simiu(K: ArrayLike) -> Float[Array, "*shape 3 6"]:
    """Theodorsen flat-plate flutter derivatives in the **Simiu & Scanlan** convention.

    h and L positive downward, theta and M nose-up, rotation about mid-chord, forces normalised by
    ``1/2 rho U^2 B`` (and ``B^2`` for M); ``F + iG = C(k)``, ``k = K/2`` (REFERENCE_CASES,
    "Analytic references"):

        H1* = -2 pi F/K,  H2* = -(pi/2K)(1 + F + 4G/K),  H3* = -(2 pi/K^2)(F - KG/4),
        H4* = (pi/2)(1 + 4G/K),  A1* = pi F/(2K),  A2* = -(pi/8K)(1 - F - 4G/K),
        A3* = (pi/2K^2)(K^2/32 + F - KG/4),  A4* = -pi G/(2K);

    ``P*`` and ``H5, H6, A5, A6`` are zero (no drag, no lateral coupling for a flat plate).
    """
    K = check_positive("K (reduced frequency)", as_float_array(K), traced="error")
    return _flat_plate_simiu(K)


@jax.jit
def _flat_plate_simiu(K):
    F, G = theodorsen_FG_unchecked(0.5 * K)
    pi = math.pi
    zero = jnp.zeros_like(K)
    H = [
        -2.0 * pi * F / K,
        -(pi / (2.0 * K)) * (1.0 + F + 4.0 * G / K),
        -(2.0 * pi / K**2) * (F - K * G / 4.0),
        (pi / 2.0) * (1.0 + 4.0 * G / K),
        zero,
        zero,
    ]
    A = [
        pi * F / (2.0 * K),
        -(pi / (8.0 * K)) * (1.0 - F - 4.0 * G / K),
        (pi / (2.0 * K**2)) * (K**2 / 32.0 + F - K * G / 4.0),
        -pi * G / (2.0 * K),
        zero,
        zero,
    ]
    P = [zero] * 6
    return jnp.stack([jnp.stack(P, -1), jnp.stack(H, -1), jnp.stack(A, -1)], axis=-2)


class FlatPlateDerivatives(AbstractFlutterDerivatives):
    """Theodorsen thin flat plate (rotation about mid-chord), in scanlan-up.

    Computed from :func:`flat_plate_derivatives_simiu` and converted exactly; quasi-steady limits
    (K -> 0): ``K^2 H3* -> 2 pi = C_L'``, ``K^2 A3* -> pi/2 = C_M'``, ``K H1* -> -2 pi``.
    """

    def __call__(self, K: ArrayLike) -> Float[Array, "*shape 3 6"]:
        K = check_positive("K (reduced frequency)", as_float_array(K), traced="error")
        return _flat_plate_up(K)


@jax.jit
def _flat_plate_up(K):
    return to_canonical(_flat_plate_simiu(K), K, "simiu-scanlan")


class TabulatedFlutterDerivatives(AbstractFlutterDerivatives):
    """Measured flutter derivatives interpolated by a C^2 cubic spline in ``K``.

    Fields:
        K: (nK,) strictly increasing reduced frequencies ``B omega / U`` (> 0).
        values: (nK, 3, 6) scanlan-up flutter derivatives at ``K``.
        extrapolation: ``"error"`` (default; ``ValueError`` for concrete K outside
            ``[K[0], K[-1]]``, ``eqx.error_if`` when traced), ``"clamp"`` (hold end values) or
            ``"linear"`` (continue with the end slope in K).
        bc_type: spline end condition, ``"not-a-knot"`` (default) or ``"natural"``.

    Interpolation is in ``K`` on the canonical derivatives (not on the V*-scaled Zasso values);
    differentiable with respect to K and the table values.  Build from published tables with
    :meth:`from_table`.
    """

    K: Float[Array, " nK"]
    values: Float[Array, "nK 3 6"]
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
        self.values = as_float_array(values)
        self.extrapolation = extrapolation
        self.bc_type = bc_type

    def __check_init__(self):
        check_extrapolation(self.extrapolation)
        check_bc_type(self.bc_type)
        check_grid("K", self.K)
        check_positive("K", self.K)
        names = fd_names("scanlan-up")
        check_table(
            "values",
            self.values,
            (3, 6),
            describe=lambda idx: f"row {idx[1]}, {names[6 * idx[1] + idx[2]]} at K index {idx[0]}",
        )
        check_same_length("values", self.values, "K", self.K)

    @classmethod
    def from_table(
        cls,
        x: ArrayInput,
        values: ArrayInput,
        convention: str,
        x_kind: str | None = None,
        extrapolation: str = "error",
        bc_type: str = "not-a-knot",
    ) -> "TabulatedFlutterDerivatives":
        """Build from a published table, converting exactly to scanlan-up.

        Args:
            x: (n,) abscissa, ``K = B omega/U`` (``x_kind="K"``) or ``V* = U/(fB)``
                (``x_kind="vstar"``, converted by ``K = 2 pi / V*``).
            values: (n, 3, 6) derivatives in ``convention`` (rows D, L, M; columns index 1..6).
            convention: ``"scanlan-up"``, ``"simiu-scanlan"`` or ``"zasso"``.
            x_kind: ``"K"`` or ``"vstar"``; default ``"vstar"`` for ``"zasso"`` (Zasso tables are
                given vs V*), ``"K"`` otherwise.
            extrapolation, bc_type: as for the class.

        Rows are reordered so that K increases (a V*-increasing table is reversed).  With traced
        input the table is assumed monotone in the usual direction (V* or K increasing).
        """
        check_convention(convention)
        if x_kind is None:
            x_kind = "vstar" if convention == "zasso" else "K"
        check_choice("x_kind", x_kind, ("K", "vstar"), what="abscissa kind")
        x = as_float_array(x)
        values = as_float_array(values)
        if values.ndim != 3 or values.shape[1:] != (3, 6):
            raise ValueError(f"values must have shape (n, 3, 6); got {tuple(values.shape)}.")
        if x_kind == "vstar":
            K = vstar_to_K(check_positive("vstar", x, traced="error"))
        else:
            K = x
        canon = to_canonical(values, K, convention)
        Kc = concrete_or_none(K)
        if Kc is not None:
            flip = Kc.ndim == 1 and Kc.shape[0] >= 2 and Kc[0] > Kc[-1]
        else:
            flip = x_kind == "vstar"
        if flip:
            K, canon = K[::-1], canon[::-1]
        return cls(K, canon, extrapolation=extrapolation, bc_type=bc_type)

    def __call__(self, K: ArrayLike) -> Float[Array, "*shape 3 6"]:
        return cubic_spline_eval(
            self.K,
            self.values,
            K,
            bc_type=self.bc_type,
            extrapolation=self.extrapolation,
            name="K",
        )

    def derivative(self, K: ArrayLike) -> Float[Array, "*shape 3 6"]:
        """``d(FD)/dK`` of the interpolant, shape ``K.shape + (3, 6)``."""
        return cubic_spline_eval(
            self.K,
            self.values,
            K,
            bc_type=self.bc_type,
            extrapolation=self.extrapolation,
            derivative=1,
            name="K",
        )

    def to_table(self, convention: str = "scanlan-up", x_kind: str = "K"):
        """``(x, values)`` of the knots in another convention/abscissa (inverse of ``from_table``)."""
        vals = from_canonical(self.values, self.K, convention)
        check_choice("x_kind", x_kind, ("K", "vstar"), what="abscissa kind")
        if x_kind == "K":
            return self.K, vals
        return K_to_vstar(self.K)[::-1], vals[::-1]
