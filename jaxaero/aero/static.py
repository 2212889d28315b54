"""Static aerodynamic coefficients ``(C_D, C_L, C_M)(alpha)`` of a deck section.

Convention (jaxaero, see ``jaxaero.conventions``): ``alpha`` is the angle of attack in **radians**,
nose-up positive; the mean forces per unit length are

    D = 1/2 rho U^2 B C_D(alpha),  L = 1/2 rho U^2 B C_L(alpha),  M = 1/2 rho U^2 B^2 C_M(alpha),

drag along wind, lift **upward**, moment nose-up (D10 Fig. 5, K17 eqs. 2-6 use the same forms).
``derivative(alpha)`` returns ``dC/dalpha`` per radian.  Every model is an ``eqx.Module`` whose
parameters are array fields (a differentiable pytree) and whose methods are pure ``jnp``, so
``jax.grad``/``jvp``/``vmap``/``jit`` apply.  Output shape is ``alpha.shape + (3,)`` with the last
axis ordered ``(C_D, C_L, C_M)`` (``FORCE_D, FORCE_L, FORCE_M``).
"""

from __future__ import annotations

import abc
import math

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from jaxaero._validate import (
    ArrayInput,
    as_float_array,
    check_finite,
    check_grid,
    check_same_length,
    check_shape,
    check_table,
    is_traced,
)
from jaxaero.aero._spline import check_bc_type, check_extrapolation, cubic_spline_eval, cubic_spline_slopes

__all__ = [
    "AbstractStaticCoefficients",
    "TabulatedStaticCoefficients",
    "PolynomialStaticCoefficients",
    "LinearStaticCoefficients",
    "COEFFICIENT_NAMES",
]

COEFFICIENT_NAMES = ("C_D", "C_L", "C_M")


class AbstractStaticCoefficients(eqx.Module):
    """Static coefficients ``(C_D, C_L, C_M)`` as functions of the angle of attack (rad)."""

    @abc.abstractmethod
    def __call__(self, alpha: ArrayLike) -> Float[Array, "*shape 3"]:
        """``(C_D, C_L, C_M)(alpha)``, alpha in rad (any shape); returns ``alpha.shape + (3,)``."""

    @abc.abstractmethod
    def derivative(self, alpha: ArrayLike) -> Float[Array, "*shape 3"]:
        """``d(C_D, C_L, C_M)/dalpha`` per radian; returns ``alpha.shape + (3,)``."""

    def in_range(self, alpha: ArrayLike) -> Array:
        """Whether ``alpha`` lies where the curve is defined (boolean, ``alpha.shape``).  Analytic curves
        are defined everywhere; tables only on their grid unless extrapolation was allowed."""
        return jnp.ones(jnp.shape(alpha), dtype=bool)

    def prepared(self) -> "AbstractStaticCoefficients":
        """The same curve with any per-call set-up (e.g. spline slopes) done once; the simulators call
        it outside their time loop (:func:`jaxaero.forces.base.prepare`).  Identity by default."""
        return self


class TabulatedStaticCoefficients(AbstractStaticCoefficients):
    """Measured static coefficients interpolated by a C^2 cubic spline in ``alpha`` (rad).

    Fields:
        alpha: (n,) strictly increasing angles of attack [rad], n >= 2.
        values: (n, 3) tabulated ``(C_D, C_L, C_M)``.
        extrapolation: out-of-range policy, one of ``"error"`` (default; ``ValueError`` for
            concrete alpha outside ``[alpha[0], alpha[-1]]``; traced: clamped and flagged, see below),
            ``"clamp"`` (hold the end values, zero slope) or ``"linear"`` (continue with the end
            slope).
        bc_type: spline end condition, ``"not-a-knot"`` (default; reproduces cubics exactly, as
            ``scipy.interpolate.CubicSpline``) or ``"natural"``.

    The spline slopes are solved (tridiagonal, O(n)) at each call from ``alpha`` and ``values``, so
    the result is differentiable with respect to the query angle *and* the table (fitting).

    Out of range inside the simulators: with ``extrapolation="error"`` a *traced* query (inside
    ``jit``/``scan``) is evaluated clamped and flagged by :meth:`in_range`; the simulators turn the
    flag into the per-sample status ``OUT_OF_RANGE`` (and freeze that sample) instead of raising, so
    one member leaving the table never poisons a batch.  Concrete queries raise ``ValueError``.
    """

    alpha: Float[Array, " n"]
    values: Float[Array, "n 3"]
    extrapolation: str = eqx.field(static=True, default="error")
    bc_type: str = eqx.field(static=True, default="not-a-knot")
    _slopes: Float[Array, "n 3"] | None = None

    def __init__(
        self,
        alpha: ArrayInput,
        values: ArrayInput,
        extrapolation: str = "error",
        bc_type: str = "not-a-knot",
    ):
        self.alpha = as_float_array(alpha)
        self.values = as_float_array(values)
        self.extrapolation = extrapolation
        self.bc_type = bc_type
        self._slopes = None

    def prepared(self) -> "TabulatedStaticCoefficients":
        """A copy carrying the spline slopes, solved once here (differentiably in ``alpha`` and
        ``values``) instead of at every call — what the simulators use inside their scan."""
        return eqx.tree_at(lambda c: c._slopes, self, cubic_spline_slopes(self.alpha, self.values, self.bc_type),
                           is_leaf=lambda x: x is None)

    def __check_init__(self):
        check_extrapolation(self.extrapolation)
        check_bc_type(self.bc_type)
        check_grid("alpha", self.alpha)
        check_table(
            "values",
            self.values,
            (3,),
            describe=lambda idx: f"{COEFFICIENT_NAMES[idx[1]]} at alpha index {idx[0]}",
        )
        check_same_length("values", self.values, "alpha", self.alpha)

    @classmethod
    def from_degrees(
        cls,
        alpha_deg: ArrayInput,
        cd: ArrayInput,
        cl: ArrayInput,
        cm: ArrayInput,
        extrapolation: str = "error",
        bc_type: str = "not-a-knot",
    ) -> "TabulatedStaticCoefficients":
        """Build from a table in degrees: ``alpha_deg`` (n,), ``cd``, ``cl``, ``cm`` (n,) each.

        Only the abscissa is converted (``alpha = alpha_deg * pi/180``); the coefficients are
        dimensionless and stored as given (``derivative`` is then per radian).
        """
        alpha = as_float_array(alpha_deg) * (math.pi / 180.0)
        cols = [as_float_array(c) for c in (cd, cl, cm)]
        shapes = [tuple(c.shape) for c in cols]
        if len(set(shapes)) != 1 or len(shapes[0]) != 1:
            raise ValueError(f"cd, cl, cm must be 1-D of equal length; got shapes {shapes}.")
        return cls(alpha, jnp.stack(cols, axis=-1), extrapolation=extrapolation, bc_type=bc_type)

    def _policy(self, alpha) -> str:
        if self.extrapolation == "error" and is_traced(alpha):
            return "clamp"  # traced: flagged through in_range, reported as a status by the simulators
        return self.extrapolation

    def __call__(self, alpha: ArrayLike) -> Float[Array, "*shape 3"]:
        return cubic_spline_eval(
            self.alpha,
            self.values,
            alpha,
            bc_type=self.bc_type,
            extrapolation=self._policy(alpha),
            name="alpha",
            slopes=self._slopes,
        )

    def derivative(self, alpha: ArrayLike) -> Float[Array, "*shape 3"]:
        return cubic_spline_eval(
            self.alpha,
            self.values,
            alpha,
            bc_type=self.bc_type,
            extrapolation=self._policy(alpha),
            derivative=1,
            name="alpha",
            slopes=self._slopes,
        )

    def in_range(self, alpha: ArrayLike) -> Array:
        alpha = jnp.asarray(alpha)
        if self.extrapolation != "error":
            return jnp.ones(alpha.shape, dtype=bool)
        return (alpha >= self.alpha[0]) & (alpha <= self.alpha[-1])


class PolynomialStaticCoefficients(AbstractStaticCoefficients):
    """``C_j(alpha) = sum_p c[j, p] alpha^p`` (alpha in rad, ascending powers), j = D, L, M.

    Fields:
        coefficients: (3, deg + 1), row j = ``(C_D, C_L, C_M)[j]``, column p = coefficient of
            ``alpha^p`` (per rad^p).  Valid for any alpha (no range policy).
    """

    coefficients: Float[Array, "3 p"]

    def __init__(self, coefficients: ArrayInput):
        self.coefficients = as_float_array(coefficients)

    def __check_init__(self):
        c = self.coefficients
        if c.ndim != 2 or c.shape[0] != 3 or c.shape[1] < 1:
            raise ValueError(
                f"coefficients must have shape (3, deg + 1); got {tuple(c.shape)}."
            )
        check_table(
            "coefficients", c, (None,), describe=lambda idx: f"{COEFFICIENT_NAMES[idx[0]]}, power {idx[1]}"
        )

    @staticmethod
    def _horner(coeffs: Array, alpha: Array) -> Array:
        # coeffs: (3, P) ascending; returns alpha.shape + (3,)
        shape = alpha.shape + (3,)
        a = jnp.broadcast_to(alpha[..., None], shape)
        out = jnp.broadcast_to(coeffs[:, -1], shape)
        for p in range(coeffs.shape[1] - 2, -1, -1):
            out = out * a + jnp.broadcast_to(coeffs[:, p], shape)
        return out

    def __call__(self, alpha: ArrayLike) -> Float[Array, "*shape 3"]:
        return self._horner(self.coefficients, as_float_array(alpha))

    def derivative(self, alpha: ArrayLike) -> Float[Array, "*shape 3"]:
        alpha = as_float_array(alpha)
        P = self.coefficients.shape[1]
        if P == 1:
            return jnp.zeros(alpha.shape + (3,), dtype=jnp.result_type(alpha, self.coefficients))
        powers = jnp.arange(1, P, dtype=self.coefficients.dtype)
        return self._horner(self.coefficients[:, 1:] * powers[None, :], alpha)


class LinearStaticCoefficients(AbstractStaticCoefficients):
    """Linearised coefficients ``C_j(alpha) = values_j + slopes_j (alpha - alpha0)`` (alpha rad).

    Fields:
        values: (3,) ``(C_D, C_L, C_M)`` at ``alpha0``.
        slopes: (3,) ``(C_D', C_L', C_M')`` per rad.
        alpha0: reference angle [rad] (default 0).

    Example: IABSE TG3.1 flat plate (docs/reference-values.md#iabse-1-1a): ``values = (0, 0, 0)``,
    ``slopes = (0, 2 pi, pi/2)``; see :meth:`flat_plate`.
    """

    values: Float[Array, " 3"]
    slopes: Float[Array, " 3"]
    alpha0: Float[Array, ""]

    def __init__(self, values: ArrayInput, slopes: ArrayInput, alpha0: ArrayInput = 0.0):
        self.values = as_float_array(values)
        self.slopes = as_float_array(slopes)
        self.alpha0 = as_float_array(alpha0)

    def __check_init__(self):
        for name in ("values", "slopes"):
            v = getattr(self, name)
            check_shape(name, v, (3,))
            check_finite(name, v, describe=lambda idx: COEFFICIENT_NAMES[idx[0]])
        check_shape("alpha0 (rad)", self.alpha0, ())
        check_finite("alpha0 (rad)", self.alpha0)

    @classmethod
    def flat_plate(cls) -> "LinearStaticCoefficients":
        """Thin-airfoil flat plate: ``C_D = C_L = C_M = 0``, ``C_L' = 2 pi``, ``C_M' = pi/2``
        (moment about mid-chord, nose-up; IABSE TG3.1 step 1.1a)."""
        return cls(jnp.zeros(3), jnp.array([0.0, 2.0 * math.pi, 0.5 * math.pi]))

    def __call__(self, alpha: ArrayLike) -> Float[Array, "*shape 3"]:
        alpha = as_float_array(alpha)
        shape = alpha.shape + (3,)  # explicit broadcasting of the (3,) fields
        values, slopes = jnp.broadcast_to(self.values, shape), jnp.broadcast_to(self.slopes, shape)
        return values + slopes * (alpha - self.alpha0)[..., None]

    def derivative(self, alpha: ArrayLike) -> Float[Array, "*shape 3"]:
        alpha = as_float_array(alpha)
        return jnp.broadcast_to(self.slopes, alpha.shape + (3,))

