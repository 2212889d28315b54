"""Flutter derivatives (18 per reduced frequency) as functions of ``K = B omega / U``.

All models return arrays of shape ``K.shape + (3, 6)`` in the canonical ``"scanlan-up"`` convention
of :mod:`jaxaero.conventions` (row 0 drag ``P*``, row 1 lift ``H*``, row 2 moment ``A*``; column
``j - 1`` = index ``j``; z and L upward, theta and M nose-up, y and D along wind).  Tables in other
conventions (Simiu & Scanlan, Zasso ``h*, a*, p*`` vs ``V*``) are converted exactly on read
(:meth:`TabulatedFlutterDerivatives.from_table`).

Quasi-steady forms (:class:`QuasiSteadyFlutterDerivatives`): in *reduced* form ``R = K^p FD`` (``p = 1``
for the velocity indices 1, 2, 5 and ``p = 2`` for the displacement indices 3, 4, 6, the same in every
row) the linear quasi-steady model (K17 eq. 6, :mod:`jaxaero.forces.quasi_steady`) is frequency
independent.  Matching its motion terms term by term (C = C(α0), C' = dC/dα at α0, m_j the aerodynamic
centres in chords downstream of the reference axis, a = (C_D' − C_L, C_L' + C_D, C_M')):

    K P1 = −2 C_D,   K P2 = a_D m_D,   K² P3 = C_D',   P4 = 0,   K P5 = −a_D,   P6 = 0,
    K H1 = −a_L,     K H2 = a_L m_L,   K² H3 = C_L',   H4 = 0,   K H5 = −2 C_L, H6 = 0,
    K A1 = −C_M',    K A2 = C_M' m_M,  K² A3 = C_M',   A4 = 0,   K A5 = −2 C_M,  A6 = 0.

These are also the exact K → 0 limits a measured table tends to; a table's ``extrapolation =
"quasi-steady"`` policy uses them below its smallest K (:class:`TabulatedFlutterDerivatives`).
"""

from __future__ import annotations

import abc
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from jaxaero._validate import (
    ArrayInput,
    as_float_array,
    check_choice,
    check_finite,
    check_grid,
    check_positive,
    check_same_length,
    check_table,
    concrete_or_none,
    fmt_value,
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
    "FD_EXTRAPOLATION_POLICIES",
    "FlatPlateDerivatives",
    "QuasiSteadyFlutterDerivatives",
    "TabulatedFlutterDerivatives",
    "flat_plate_derivatives_simiu",
    "reduced_power",
]

FD_EXTRAPOLATION_POLICIES = ("error", "clamp", "linear", "quasi-steady")
"""Out-of-range policies of a flutter-derivative table: those of every table (``"error"``,
``"clamp"``, ``"linear"``, :data:`jaxaero.aero._spline.EXTRAPOLATION_POLICIES`) plus
``"quasi-steady"``: below the smallest K the exact quasi-steady limits, blended continuously into the
table's first knot (:class:`TabulatedFlutterDerivatives`); above the largest K the table's
``extrapolation_high`` policy."""

_POWER = np.array([1.0, 1.0, 2.0, 2.0, 1.0, 2.0])
_POWER36 = np.tile(_POWER, (3, 1))  # (3, 6): every row alike


def _full(K):
    """``K`` (…) broadcast explicitly to ``K.shape + (3, 6)``."""
    return jnp.broadcast_to(K[..., None, None], K.shape + (3, 6))


def _like(x, K):
    """A (3, 6) array broadcast explicitly to ``K.shape + (3, 6)``."""
    return jnp.broadcast_to(x, K.shape + (3, 6))


def reduced_power() -> np.ndarray:
    """(6,) powers p of the reduced form ``R = K^p FD`` (1 for indices 1, 2, 5; 2 for 3, 4, 6)."""
    return _POWER.copy()


class AbstractFlutterDerivatives(eqx.Module):
    """Flutter derivatives vs reduced frequency ``K = B omega / U`` (dimensionless, > 0)."""

    @abc.abstractmethod
    def __call__(self, K: ArrayLike) -> Float[Array, "*shape 3 6"]:
        """Scanlan-up flutter derivatives at ``K`` (any shape); returns ``K.shape + (3, 6)``."""

    def in_convention(self, K: ArrayLike, convention: str) -> Float[Array, "*shape 3 6"]:
        """The same derivatives expressed in another convention tag (exact conversion)."""
        K = as_float_array(K)
        return from_canonical(self(K), K, convention)

    def quasi_steady_limit(self) -> Float[Array, "3 6"] | None:
        """The exact K → 0 limit of the reduced form ``K^p FD`` (module docstring), or None when these
        derivatives do not know it (then static divergence reads them at their smallest K)."""
        return None

    def k_range(self):
        """(K_min, K_max) inside which these derivatives are defined by data or by a stated policy
        ((0, inf) for analytic derivatives)."""
        return jnp.asarray(0.0), jnp.asarray(jnp.inf)


def flat_plate_derivatives_simiu(K: ArrayLike) -> Float[Array, "*shape 3 6"]:
    """Theodorsen flat-plate flutter derivatives in the **Simiu & Scanlan** convention.

    h and L positive downward, theta and M nose-up, rotation about mid-chord, forces normalised by
    ``1/2 rho U^2 B`` (and ``B^2`` for M); ``F + iG = C(k)``, ``k = K/2``
    (docs/reference-values.md#flat-plate-derivatives):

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


class QuasiSteadyFlutterDerivatives(AbstractFlutterDerivatives):
    """The exact quasi-steady flutter derivatives (module docstring), in scanlan-up.

    Fields (about the same reference axis as the structure's rotation axis):
        values: (3,) static coefficients (C_D, C_L, C_M) at the mean incidence α0.
        slopes: (3,) their slopes (C_D', C_L', C_M') per radian at α0.
        aero_centre: (3,) aerodynamic centres (m_D, m_L, m_M) in chords downstream of the reference
            axis (flat plate: 1/4, the three-quarter-chord point; as the ``aero_centre`` of the LQS
            model, :mod:`jaxaero.forces.quasi_steady`).

    With these FDs the p-k system is the LQS model's state space exactly (frequency-independent
    reduced form), and ``quasi_steady_limit()`` is the constant reduced form itself.  Differentiable in
    every field.  Build from a static-coefficient object with :meth:`from_static`.
    """

    values: Float[Array, " 3"]
    slopes: Float[Array, " 3"]
    aero_centre: Float[Array, " 3"]

    def __init__(self, values: ArrayInput, slopes: ArrayInput, aero_centre: ArrayInput = (0.0, 0.0, 0.0)):
        self.values = jnp.broadcast_to(as_float_array(values), (3,))
        self.slopes = jnp.broadcast_to(as_float_array(slopes), (3,))
        self.aero_centre = jnp.broadcast_to(as_float_array(aero_centre), (3,))

    def __check_init__(self):
        for name in ("values", "slopes", "aero_centre"):
            check_finite(name, getattr(self, name), "QuasiSteadyFlutterDerivatives.")

    @classmethod
    def from_static(cls, coefficients, alpha0: float = 0.0, aero_centre: ArrayInput = (0.0, 0.0, 0.0)):
        """From an :class:`~jaxaero.aero.static.AbstractStaticCoefficients` at ``alpha0`` (rad)."""
        a = jnp.asarray(alpha0, dtype=float)
        return cls(coefficients(a), coefficients.derivative(a), aero_centre)

    def quasi_steady_limit(self) -> Float[Array, "3 6"]:
        C, dC, m = self.values, self.slopes, self.aero_centre
        a = jnp.stack([dC[0] - C[1], dC[1] + C[0], dC[2]])
        z = jnp.zeros_like(a)
        velocity_y = -2.0 * C
        # columns: index 1 (drag: y-dot; lift/moment: z-dot), 2 (theta-dot), 3 (theta), 4, 5, 6
        col1 = jnp.stack([velocity_y[0], -a[1], -a[2]])
        col5 = jnp.stack([-a[0], velocity_y[1], velocity_y[2]])
        return jnp.stack([col1, a * m, dC, z, col5, z], axis=-1)

    def __call__(self, K: ArrayLike) -> Float[Array, "*shape 3 6"]:
        K = check_positive("K (reduced frequency)", as_float_array(K), traced="error")
        return _like(self.quasi_steady_limit(), K) / _full(K) ** _like(_POWER36, K)


class TabulatedFlutterDerivatives(AbstractFlutterDerivatives):
    """Measured flutter derivatives interpolated by a C^2 cubic spline in ``K``.

    Fields:
        K: (nK,) strictly increasing reduced frequencies ``B omega / U`` (> 0).
        values: (nK, 3, 6) scanlan-up flutter derivatives at ``K``.
        extrapolation: out-of-range policy (:data:`FD_EXTRAPOLATION_POLICIES`): ``"error"`` (default;
            ``ValueError`` naming ``source``, the K reached and the policies for concrete K outside
            ``[K[0], K[-1]]``, ``eqx.error_if`` when traced), ``"clamp"`` (hold end values),
            ``"linear"`` (continue with the end slope in K) or ``"quasi-steady"`` (below ``K[0]``:
            the reduced form ``R = K^p FD`` (module docstring) is interpolated linearly in K between the
            exact quasi-steady limit ``quasi_steady.quasi_steady_limit()`` at K = 0 and the table's value
            at ``K[0]``, so ``FD = [R_qs + (K/K0)(K0^p FD(K0) − R_qs)] / K^p`` — continuous at the first
            knot, exact as K → 0; above ``K[-1]``: ``extrapolation_high``).
        bc_type: spline end condition, ``"not-a-knot"`` (default) or ``"natural"``.
        quasi_steady: the :class:`QuasiSteadyFlutterDerivatives` of the deck (required by
            ``"quasi-steady"``; else unused).
        extrapolation_high: policy above ``K[-1]`` when ``extrapolation = "quasi-steady"``
            (``"error"`` (default), ``"clamp"`` or ``"linear"``); None otherwise.
        source: where the table comes from (a file name), the prefix of its error messages.

    Interpolation is in ``K`` on the canonical derivatives (not on the V*-scaled Zasso values);
    differentiable with respect to K and the table values.  Build from published tables with
    :meth:`from_table` (either abscissa, either order).
    """

    K: Float[Array, " nK"]
    values: Float[Array, "nK 3 6"]
    quasi_steady: QuasiSteadyFlutterDerivatives | None
    extrapolation: str = eqx.field(static=True, default="error")
    bc_type: str = eqx.field(static=True, default="not-a-knot")
    extrapolation_high: str | None = eqx.field(static=True, default=None)
    source: str = eqx.field(static=True, default="")

    def __init__(
        self,
        K: ArrayInput,
        values: ArrayInput,
        extrapolation: str = "error",
        bc_type: str = "not-a-knot",
        *,
        quasi_steady: QuasiSteadyFlutterDerivatives | None = None,
        extrapolation_high: str | None = None,
        source: str = "",
    ):
        self.K = as_float_array(K)
        self.values = as_float_array(values)
        self.extrapolation = extrapolation
        self.bc_type = bc_type
        self.quasi_steady = quasi_steady
        self.extrapolation_high = extrapolation_high
        self.source = source

    def __check_init__(self):
        where = f"{self.source}: " if self.source else ""
        check_choice("extrapolation", self.extrapolation, FD_EXTRAPOLATION_POLICIES, where,
                     what="out-of-range policy")
        if self.extrapolation == "quasi-steady":
            if not isinstance(self.quasi_steady, QuasiSteadyFlutterDerivatives):
                raise ValueError(f"{where}extrapolation='quasi-steady' needs the deck's quasi-steady derivatives "
                                 "(quasi_steady=QuasiSteadyFlutterDerivatives.from_static(static coefficients, "
                                 "alpha0, aero_centre)); got quasi_steady="
                                 f"{type(self.quasi_steady).__name__}")
            if self.extrapolation_high is not None:
                check_extrapolation(self.extrapolation_high, where)
        elif self.extrapolation_high is not None:
            raise ValueError(f"{where}extrapolation_high={self.extrapolation_high!r} is only used with "
                             f"extrapolation='quasi-steady' (got extrapolation={self.extrapolation!r})")
        check_bc_type(self.bc_type)
        check_grid("K", self.K, where)
        check_positive("K", self.K, where)
        names = fd_names("scanlan-up")
        check_table(
            "values",
            self.values,
            (3, 6),
            describe=lambda idx: f"row {idx[1]}, {names[6 * idx[1] + idx[2]]} at K index {idx[0]}",
        )
        check_same_length("values", self.values, "K", self.K)

    # ---- policies -------------------------------------------------------------------------------

    @property
    def low_policy(self) -> str:
        """The policy below ``K[0]``."""
        return self.extrapolation

    @property
    def high_policy(self) -> str:
        """The policy above ``K[-1]``."""
        if self.extrapolation == "quasi-steady":
            return self.extrapolation_high or "error"
        return self.extrapolation

    def with_held_ends(self) -> "TabulatedFlutterDerivatives":
        """The same table with ``"error"`` ends read as held end values (the flutter routines' policy:
        they report ``RESULTS.k_out_of_range`` instead of raising inside ``jit``)."""
        if self.extrapolation == "quasi-steady":
            high = "clamp" if self.high_policy == "error" else self.high_policy
            return TabulatedFlutterDerivatives(self.K, self.values, "quasi-steady", self.bc_type,
                                               quasi_steady=self.quasi_steady, extrapolation_high=high,
                                               source=self.source)
        if self.extrapolation == "error":
            return TabulatedFlutterDerivatives(self.K, self.values, "clamp", self.bc_type, source=self.source)
        return self

    def k_range(self):
        """(K_min, K_max): the table's range, with K_min = 0 under the ``"quasi-steady"`` policy."""
        lo = jnp.zeros_like(self.K[0]) if self.extrapolation == "quasi-steady" else self.K[0]
        return lo, self.K[-1]

    def quasi_steady_limit(self):
        if self.extrapolation == "quasi-steady":
            return self.quasi_steady.quasi_steady_limit()
        return None

    def check_K(self, K: ArrayLike, what: str = "K"):
        """Raise the table's out-of-range ``ValueError`` (naming ``source``, the K reached, the range and
        the policies available) if a concrete ``K`` leaves the range its policies allow; traced K gets
        an ``eqx.error_if`` with the same message (less the value).  Returns K."""
        K = as_float_array(K)
        lo_err, hi_err = self.low_policy == "error", self.high_policy == "error"
        if not (lo_err or hi_err):
            return K
        where = f"{self.source}: " if self.source else ""
        Kc, Tc = concrete_or_none(K), concrete_or_none(self.K)
        # traced table (e.g. passed into jit): the range is not known here; check_K on concrete K gives it
        rng = f" [{fmt_value(Tc[0])}, {fmt_value(Tc[-1])}]" if Tc is not None else ""
        side = "below" if not hi_err else ("above" if not lo_err else "outside")
        if self.extrapolation == "quasi-steady":
            fix = "extrapolation_high = 'error' (above the table); policies available there: 'clamp', 'linear'"
        else:
            fix = ("extrapolation = 'error'; policies available: 'quasi-steady' (below the smallest K: the exact "
                   "quasi-steady limits from the static coefficients, blended into the first knot), 'clamp', "
                   "'linear'")
        tail = f"the tabulated range{rng} of the flutter-derivative table, with {fix}"
        if Kc is not None and Tc is not None:
            bad = np.zeros(Kc.shape, bool)
            if lo_err:
                bad |= ~(Kc >= Tc[0])
            if hi_err:
                bad |= ~(Kc <= Tc[-1])
            if np.any(bad):
                v = Kc[bad]
                worst = float(v.min() if (lo_err and np.any(v < Tc[0])) else v.max())
                raise ValueError(f"{where}{what} = {fmt_value(worst)} is {side} {tail}")
            return K
        bad = jnp.zeros(K.shape, bool)
        if lo_err:
            bad = bad | ~(K >= self.K[0])
        if hi_err:
            bad = bad | ~(K <= self.K[-1])
        return eqx.error_if(K, bad, f"{where}{what} {side} {tail}")

    # ---- construction ---------------------------------------------------------------------------

    @classmethod
    def from_table(
        cls,
        x: ArrayInput,
        values: ArrayInput,
        convention: str,
        x_kind: str | None = None,
        extrapolation: str = "error",
        bc_type: str = "not-a-knot",
        **kwargs,
    ) -> "TabulatedFlutterDerivatives":
        """Build from a published table, converting exactly to scanlan-up.

        Args:
            x: (n,) abscissa, ``K = B omega/U`` (``x_kind="K"``) or ``V* = U/(fB)``
                (``x_kind="vstar"``, converted by ``K = 2 pi / V*``), in any order.
            values: (n, 3, 6) derivatives in ``convention`` (rows D, L, M; columns index 1..6).
            convention: ``"scanlan-up"``, ``"simiu-scanlan"`` or ``"zasso"``.
            x_kind: ``"K"`` or ``"vstar"``; default ``"vstar"`` for ``"zasso"`` (Zasso tables are
                given vs V*), ``"K"`` otherwise.
            extrapolation, bc_type, kwargs (``quasi_steady``, ``extrapolation_high``, ``source``): as
                for the class.

        Rows are sorted so that K increases; a repeated abscissa value is a ``ValueError`` naming it.
        With traced input the table is assumed monotone in the usual direction (V* or K increasing).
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
        if Kc is not None and Kc.ndim == 1:
            xc = np.asarray(concrete_or_none(x))
            order = np.argsort(Kc, kind="stable")
            ks = Kc[order]
            dup = np.flatnonzero(np.diff(ks) == 0)
            if dup.size:
                where = f"{kwargs['source']}: " if kwargs.get("source") else ""
                rows = np.flatnonzero(Kc == ks[dup[0]])
                raise ValueError(f"{where}x = {float(xc[rows[0]])!r} ({x_kind}) appears more than once "
                                 f"(rows {', '.join(str(int(r) + 1) for r in rows)}): duplicate abscissa")
            K, canon = K[order], canon[order]
        elif x_kind == "vstar":
            K, canon = K[::-1], canon[::-1]
        return cls(K, canon, extrapolation=extrapolation, bc_type=bc_type, **kwargs)

    # ---- evaluation -----------------------------------------------------------------------------

    def _spline(self, K, policy):
        return cubic_spline_eval(self.K, self.values, K, bc_type=self.bc_type,
                                 extrapolation="clamp" if policy == "error" else policy, name="K")

    def __call__(self, K: ArrayLike) -> Float[Array, "*shape 3 6"]:
        K = self.check_K(K)
        lo, hi = self.low_policy, self.high_policy
        if lo != "quasi-steady":
            if lo == hi or (lo in ("error", "clamp") and hi in ("error", "clamp")):
                return self._spline(K, hi)
            return jnp.where(_full(K < self.K[0]), self._spline(K, lo), self._spline(K, hi))
        K0 = self.K[0]
        table = self._spline(jnp.maximum(K, K0), hi)
        below = K < K0
        Kb = _full(jnp.where(below, K, K0))
        P = _like(_POWER36, K)
        R_qs = _like(self.quasi_steady.quasi_steady_limit(), K)
        R_0 = _like(self.values[0] * K0**_POWER36, K)
        R = R_qs + (Kb / K0) * (R_0 - R_qs)
        return jnp.where(_full(below), R / Kb**P, table)

    def derivative(self, K: ArrayLike) -> Float[Array, "*shape 3 6"]:
        """``d(FD)/dK`` of the interpolant (and of the extrapolation), shape ``K.shape + (3, 6)``."""
        K = self.check_K(K)
        lo, hi = self.low_policy, self.high_policy

        def spline_slope(Kq, policy):
            return cubic_spline_eval(self.K, self.values, Kq, bc_type=self.bc_type, derivative=1, name="K",
                                     extrapolation="clamp" if policy == "error" else policy)

        if lo != "quasi-steady":
            if lo == hi or (lo in ("error", "clamp") and hi in ("error", "clamp")):
                return spline_slope(K, hi)
            return jnp.where(_full(K < self.K[0]), spline_slope(K, lo), spline_slope(K, hi))
        K0 = self.K[0]
        below = K < K0
        table = spline_slope(jnp.where(below, K0, K), hi)
        Kb = _full(jnp.where(below, K, K0))
        P = _like(_POWER36, K)
        R_qs = _like(self.quasi_steady.quasi_steady_limit(), K)
        dR = (_like(self.values[0] * K0**_POWER36, K) - R_qs) / K0
        R = R_qs + Kb * dR
        slope = dR / Kb**P - P * R / Kb ** (P + 1)
        return jnp.where(_full(below), slope, table)

    def to_table(self, convention: str = "scanlan-up", x_kind: str = "K"):
        """``(x, values)`` of the knots in another convention/abscissa (inverse of ``from_table``)."""
        vals = from_canonical(self.values, self.K, convention)
        check_choice("x_kind", x_kind, ("K", "vstar"), what="abscissa kind")
        if x_kind == "K":
            return self.K, vals
        return K_to_vstar(self.K)[::-1], vals[::-1]
