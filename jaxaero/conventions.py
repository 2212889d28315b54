"""Sign conventions, reduced quantities and exact flutter-derivative convention conversions.

Internal convention (everywhere in jaxaero)
-------------------------------------------
Section DOFs ``q = (y, z, theta)``: ``y`` horizontal along the mean wind [m], ``z`` vertical **upward**
[m], ``theta`` rotation **nose-up** [rad].  Forces per unit length ``(D, L, M)``: drag along wind [N/m],
lift upward [N/m], moment nose-up [N m/m].  Angles are radians internally.

Reduced quantities (``B`` deck chord [m], ``U`` mean speed [m/s], ``omega`` circular frequency
[rad/s], ``f`` frequency [Hz]):

* ``K = B omega / U`` (Scanlan reduced frequency),
* ``V* = U / (f B) = 2 pi / K`` (Zasso reduced velocity, D10/D13),
* ``V*_omega = U / (omega B) = 1 / K``,
* and back: ``U = V* f B``, ``f = U / (V* B)``.

Call sites use these helpers (:func:`reduced_frequency`, :func:`reduced_velocity`,
:func:`inverse_reduced_velocity`, :func:`vstar_to_K`, :func:`speed_from_reduced_velocity`,
:func:`frequency_from_reduced_velocity`) instead of re-deriving the relations inline.

Flutter-derivative arrays
-------------------------
Shape ``(..., 3, 6)``: row 0 = drag (``P*`` / ``p*``), row 1 = lift (``H*`` / ``h*``), row 2 = moment
(``A*`` / ``a*``); column ``j - 1`` holds index ``j``.  The canonical internal convention is
``"scanlan-up"``:

    D = 1/2 rho U^2 B   (K P1 ydot/U + K P2 B thdot/U + K^2 P3 th + K^2 P4 y/B + K P5 zdot/U + K^2 P6 z/B)
    L = 1/2 rho U^2 B   (K H1 zdot/U + K H2 B thdot/U + K^2 H3 th + K^2 H4 z/B + K H5 ydot/U + K^2 H6 y/B)
    M = 1/2 rho U^2 B^2 (K A1 zdot/U + K A2 B thdot/U + K^2 A3 th + K^2 A4 z/B + K A5 ydot/U + K^2 A6 y/B)

Other tags:

* ``"simiu-scanlan"`` (Simiu & Scanlan): the same form with ``h`` and ``L`` positive **downward**
  (``h = -z``, ``L_ss = -L``).  Hence ``H2, H3, H5, H6, A1, A4, P5, P6`` change sign; all others are
  equal.
* ``"zasso"`` (Polimi; D10 eq. 2, D13 eqs. 1-3), tabulated against ``V* = U/(fB)``, with one uniform
  index -> DOF map for all three forces (1: zdot, 2: thdot, 3: th, 4: z, 5: ydot, 6: y):

      L = 1/2 rho V^2 B (-h1 zdot/V - h2 B thdot/V + h3 th + h4 (pi/(2 V*_w^2)) z/B
                         - h5 ydot/V + h6 (pi/(2 V*_w^2)) y/B),

  and likewise ``M`` with ``a_j`` (and ``B^2``), ``D`` with ``p_j``; ``pi/(2 V*_w^2) = pi K^2/2``.
  Therefore, for lift and moment, ``h1 = -K H1, h2 = -K H2, h3 = K^2 H3, h4 = (2/pi) H4,
  h5 = -K H5, h6 = (2/pi) H6`` (same with a/A), and for drag ``p1 = -K P5, p2 = -K P2, p3 = K^2 P3,
  p4 = (2/pi) P6, p5 = -K P1, p6 = (2/pi) P4`` (H, A, P in scanlan-up).
  Note: the printed D13 drag row (eqs. 1-3) is typographically damaged; we read it with the uniform
  index -> DOF map above, which is the one D10 eq. 2 and D13's lift/moment rows use.

Conversions are exact (one multiplication/division by ``K``-dependent factors and a fixed
permutation), differentiable and broadcast ``K`` of shape ``(...)`` against values ``(..., 3, 6)``.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from jaxaero._validate import check_choice, check_positive

__all__ = [
    "DOF_Y",
    "DOF_Z",
    "DOF_THETA",
    "FORCE_D",
    "FORCE_L",
    "FORCE_M",
    "CANONICAL_CONVENTION",
    "FD_CONVENTIONS",
    "reduced_frequency",
    "reduced_velocity",
    "reduced_velocity_omega",
    "inverse_reduced_velocity",
    "speed_from_reduced_velocity",
    "frequency_from_reduced_velocity",
    "vstar_to_K",
    "K_to_vstar",
    "check_convention",
    "fd_names",
    "convert_flutter_derivatives",
    "to_canonical",
    "from_canonical",
]

DOF_Y, DOF_Z, DOF_THETA = 0, 1, 2
FORCE_D, FORCE_L, FORCE_M = 0, 1, 2

CANONICAL_CONVENTION = "scanlan-up"
FD_CONVENTIONS = ("scanlan-up", "simiu-scanlan", "zasso")

# ---------------------------------------------------------------------------------------------
# Reduced quantities
# ---------------------------------------------------------------------------------------------


def reduced_frequency(omega: ArrayLike, U: ArrayLike, B: ArrayLike) -> Array:
    """Scanlan reduced frequency ``K = B omega / U`` (omega rad/s, U m/s, B m; dimensionless)."""
    return jnp.asarray(B) * jnp.asarray(omega) / jnp.asarray(U)


def reduced_velocity(f: ArrayLike, U: ArrayLike, B: ArrayLike) -> Array:
    """Zasso reduced velocity ``V* = U / (f B)`` (f Hz, U m/s, B m; dimensionless)."""
    return jnp.asarray(U) / (jnp.asarray(f) * jnp.asarray(B))


def reduced_velocity_omega(omega: ArrayLike, U: ArrayLike, B: ArrayLike) -> Array:
    """Circular reduced velocity ``V*_omega = U / (omega B) = 1/K``."""
    return jnp.asarray(U) / (jnp.asarray(omega) * jnp.asarray(B))


def inverse_reduced_velocity(f: ArrayLike, U: ArrayLike, B: ArrayLike) -> Array:
    """``1/V* = f B / U = K / (2 pi)`` (f Hz, U m/s, B m; dimensionless), e.g. the argument of
    Davenport's admittance."""
    return jnp.asarray(f) * jnp.asarray(B) / jnp.asarray(U)


def speed_from_reduced_velocity(vstar, f, B):
    """Mean wind speed ``U = V* f B`` (m/s) at the reduced velocity ``V*`` (-), frequency f (Hz), chord B (m).

    The operands are combined as given (no conversion): Python/NumPy inputs give a Python/NumPy result
    in their own precision (for host-side set-up), JAX inputs a JAX array (inside jit/grad).
    """
    return vstar * f * B


def frequency_from_reduced_velocity(vstar, U, B):
    """Frequency ``f = U / (V* B)`` (Hz) at the reduced velocity ``V*`` (-), speed U (m/s), chord B (m).

    Operands are combined as given, as in :func:`speed_from_reduced_velocity`.
    """
    return U / (vstar * B)


def vstar_to_K(vstar: ArrayLike) -> Array:
    """``K = 2 pi / V*``."""
    return 2.0 * math.pi / jnp.asarray(vstar)


def K_to_vstar(K: ArrayLike) -> Array:
    """``V* = 2 pi / K``."""
    return 2.0 * math.pi / jnp.asarray(K)


# ---------------------------------------------------------------------------------------------
# Convention tables
# ---------------------------------------------------------------------------------------------

_ROW_LETTERS = {"upper": ("P", "H", "A"), "lower": ("p", "h", "a")}

# simiu-scanlan <-> scanlan-up: elementwise sign (an involution).
_SIMIU_SIGN = np.ones((3, 6))
for _row, _cols in ((0, (5, 6)), (1, (2, 3, 5, 6)), (2, (1, 4))):
    for _c in _cols:
        _SIMIU_SIGN[_row, _c - 1] = -1.0

# zasso[row, j] = scale_j(K) * up[row, _ZASSO_SRC[row, j]]
_ZASSO_SRC = np.array(
    [
        [4, 1, 2, 5, 0, 3],  # p1<-P5, p2<-P2, p3<-P3, p4<-P6, p5<-P1, p6<-P4
        [0, 1, 2, 3, 4, 5],
        [0, 1, 2, 3, 4, 5],
    ]
)
# inverse permutation: up[row, c] = zasso[row, _ZASSO_INV[row, c]] / scale_{_ZASSO_INV[row, c]}
_ZASSO_INV = np.argsort(_ZASSO_SRC, axis=1)


def check_convention(convention: str) -> str:
    """Return ``convention`` if it is a known flutter-derivative tag, else raise ``ValueError``."""
    return check_choice("convention", convention, FD_CONVENTIONS, what="flutter-derivative convention")


def fd_names(convention: str = CANONICAL_CONVENTION) -> list[str]:
    """The 18 flutter-derivative names in row-major ``(3, 6)`` order, e.g. for CSV headers.

    ``"scanlan-up"``/``"simiu-scanlan"``: ``P1*..P6*, H1*..H6*, A1*..A6*``;
    ``"zasso"``: ``p1*..p6*, h1*..h6*, a1*..a6*``.
    """
    check_convention(convention)
    letters = _ROW_LETTERS["lower" if convention == "zasso" else "upper"]
    return [f"{r}{j}*" for r in letters for j in range(1, 7)]


def _zasso_scale(K: Array) -> Array:
    """Column factors (..., 1, 6): zasso_j = scale_j * (source scanlan-up derivative)."""
    two_over_pi = jnp.full_like(K, 2.0 / math.pi)
    s = jnp.stack([-K, -K, K * K, two_over_pi, -K, two_over_pi], axis=-1)
    return s[..., None, :]


def _check_K(K: Array) -> Array:
    return check_positive("K (reduced frequency)", K, traced="error")


def from_canonical(values: ArrayLike, K: ArrayLike, convention: str) -> Array:
    """Convert scanlan-up flutter derivatives ``values`` (..., 3, 6) at ``K`` (...) to ``convention``."""
    check_convention(convention)
    values = jnp.asarray(values)
    _check_shape(values)
    if convention == "scanlan-up":
        return values
    if convention == "simiu-scanlan":
        return values * jnp.broadcast_to(jnp.asarray(_SIMIU_SIGN, dtype=values.dtype), values.shape)
    K = _check_K(jnp.asarray(K, dtype=jnp.result_type(values, float)))
    return _from_zasso_core(values, K)


@jax.jit
def _from_zasso_core(values, K):
    permuted = jnp.take_along_axis(
        values, jnp.broadcast_to(jnp.asarray(_ZASSO_SRC), values.shape), axis=-1
    )
    permuted, scale = jnp.broadcast_arrays(permuted, _zasso_scale(K))  # explicit: K (...) vs (..., 3, 6)
    return permuted * scale


def to_canonical(values: ArrayLike, K: ArrayLike, convention: str) -> Array:
    """Convert flutter derivatives ``values`` (..., 3, 6) in ``convention`` at ``K`` to scanlan-up."""
    check_convention(convention)
    values = jnp.asarray(values)
    _check_shape(values)
    if convention == "scanlan-up":
        return values
    if convention == "simiu-scanlan":
        return values * jnp.broadcast_to(jnp.asarray(_SIMIU_SIGN, dtype=values.dtype), values.shape)
    K = _check_K(jnp.asarray(K, dtype=jnp.result_type(values, float)))
    return _to_zasso_inverse_core(values, K)


@jax.jit
def _to_zasso_inverse_core(values, K):
    values, scale = jnp.broadcast_arrays(values, _zasso_scale(K))  # explicit: K (...) vs (..., 3, 6)
    unscaled = values / scale
    return jnp.take_along_axis(
        unscaled, jnp.broadcast_to(jnp.asarray(_ZASSO_INV), unscaled.shape), axis=-1
    )


def convert_flutter_derivatives(
    values: ArrayLike, K: ArrayLike, from_convention: str, to_convention: str
) -> Array:
    """Exact conversion of flutter derivatives between conventions.

    Args:
        values: (..., 3, 6) flutter derivatives in ``from_convention`` (rows D, L, M).
        K: reduced frequency ``B omega / U`` of each set, shape broadcastable to ``values.shape[:-2]``
            (needed only when ``"zasso"`` is involved; must be > 0).
        from_convention, to_convention: tags in ``FD_CONVENTIONS``.

    Returns:
        (..., 3, 6) values in ``to_convention``.  Differentiable in ``values`` and ``K``.
    """
    check_convention(from_convention)
    check_convention(to_convention)
    if from_convention == to_convention:
        return jnp.asarray(values)
    return from_canonical(to_canonical(values, K, from_convention), K, to_convention)


def _check_shape(values: Array) -> None:
    if values.ndim < 2 or values.shape[-2:] != (3, 6):
        raise ValueError(
            f"flutter-derivative values must have shape (..., 3, 6); got {tuple(values.shape)}."
        )

