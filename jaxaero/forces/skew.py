"""Quasi-steady skew-wind loads: 2D, 2D+1D, cosine rule and 3D formulations (C22 §2.3, eqs. 6–13).

Geometry and signs (see :mod:`jaxaero.aero.skew`): local structural axes Ls (x along the girder, y
horizontal normal to it, z up), mean wind of yaw ``beta_rad`` and inclination ``theta_rad`` with unit
vector e_u = (−cos θ sin β, cos θ cos β, sin θ); wind axes (e_u, e_v, e_w) with e_v horizontal
(e_v = −x at β = 0) and e_w = e_u × e_v.  The turbulence of a :class:`~jaxaero.forces.base.WindSample`
is read in those wind axes: ``u`` along the mean wind, ``v`` along e_v (horizontal across the wind;
for β = 0 this is the span direction, positive towards −x), ``w`` along e_w (up).

Instantaneous relative wind (nonlinear versions; C22 §2.3 text, Fig. 9):

    Ũ = (U + u) e_u + v e_v + w e_w − (0, ẏ, ż) + (0, 0, m B θ̇)                   [fixed Ls]

(the motion terms only with ``motion=True``: quasi-steady motion-dependent forces, with the same
aerodynamic-centre convention as :mod:`jaxaero.forces.quasi_steady` — the point m·B downstream of the
axis defines the angle of attack).  The deck rotation θ (nose-up = −r_x) turns the section, so the
wind is expressed in the section's axes by R_x(θ): Ũ_b = (Ũ_x, Ũ_y cos θ − Ũ_z sin θ,
Ũ_y sin θ + Ũ_z cos θ); the instantaneous angles are β̃ = atan2(−Ũ_bx, Ũ_by),
θ̃ = atan2(Ũ_bz, √(Ũ_bx² + Ũ_by²)) (= arcsin(Ũ_z/|Ũ|)), and the loads computed in the section axes
are rotated back to the fixed axes by R_x(−θ).

Formulations (loads per unit length, vector order (f_x, f_y, f_z, m_rx, m_ry, m_rz)):

* **3D** (eq. 10):      f_i = ½ρ|Ũ|² B^{p_i} C_i(β̃, θ̃)  with all six C_i(β, θ) (symmetry-extended).
* **2D** (eqs. 8, 11):  f_i = ½ρŨ_yz² B^{p_i} C_i(0, θ̃_yz) for i = y, z, rx;  Ũ_yz² = Ũ_by² + Ũ_bz²,
  θ̃_yz = atan2(Ũ_bz, |Ũ_by|) (eq. 6); when the normal component comes from −y (|β̃| > 90°) the
  section's xz symmetry flips the signs of f_y and m_rx (T_b of eq. 14).  x, ry, rz: 0.
* **2D+1D**: the 2D loads plus the axial drag  f_x = −½ρB C_x(90°, 0°) Ũ_bx |Ũ_bx|  (C22 §2.5.2: the
  value of C_x at β = 90°, θ = 0° with the wind projection on x; odd in Ũ_x as symmetry requires).
* **Cosine rule** (eq. 9): f_i = ½ρ|Ũ|² cos²β̃ B^{p_i} C_i(0, θ̃) for i = y, z, rx (signs of f_y, m_rx
  flipped for |β̃| > 90°).  It is the 2D approach under U_yz ≈ U cos β, θ_yz ≈ θ (exact when θ̃ = 0).

Linearised versions (``linear=True``, C22 §2.5.1): the first-order Taylor expansion of the nonlinear
loads about the mean state (u = v = w = 0, deck at rest, q = 0), C̃ ≈ C + C^β Δβ + C^θ Δθ and
Ũ² ≈ U² + 2Uu.  It is computed exactly by forward-mode autodiff (one ``jax.jvp``), so it is linear in
(u, v, w, q, q̇) by construction.  For the 3D approach it equals the closed form
(:func:`buffeting_matrix_3d`)  f = ½ρU B^p [2C u + C^β v/cos θ + C^θ w]  (Δβ = v/(U cos θ), Δθ = w/U).

Mapping onto the 3-DOF section (y, z, θ) of the simulator
---------------------------------------------------------
``forces`` returns (D, L, M) = (f_y, f_z, −m_rx): the force along the horizontal normal y (positive
downstream for |β| < 90°), the vertical force (up) and the torsional moment about the girder axis,
nose-up positive (m_rx is nose-down positive).  The axial force f_x and the bending moments m_ry
(about the horizontal normal y) and m_rz (about the vertical z) act on DOFs the section model does not
carry: they are **not applied** to the structure, only reported by :meth:`loads` (all six components)
for post-processing (e.g. axial force in a curved girder).  The q = (y, z, θ) of the kinematics are the
girder displacements along Ls y, z and the nose-up rotation about x, exactly as for a normal-wind deck.

All angles in radians (``beta_rad``, ``theta_rad``); the models validate at construction.
"""

from __future__ import annotations

import abc
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._validate import check_finite, check_positive, is_concrete
from ..aero.skew import (
    B_NORMALISATION_POWERS,
    AbstractSkewCoefficients,
    NormalSectionCoefficients,
    wind_unit_vectors,
)
from .base import AbstractForceModel, Kinematics, Linearisation, WindSample

__all__ = [
    "AbstractSkewForceModel",
    "Skew3D",
    "Skew2D",
    "SkewCosineRule",
    "make_skew_model",
    "FORMULATIONS",
    "buffeting_matrix_3d",
    "linearise_skew",
    "wind_axes_positions",
    "load_vector_to_section",
]


def _check_angle(name, value, limit, where, closed=True):
    if not is_concrete(value):
        return
    arr = np.asarray(value, dtype=float)
    check_finite(name, arr, where)
    bad = np.abs(arr) > limit * (1 + 1e-12) if closed else np.abs(arr) >= limit
    if bad.any():
        v = arr[bad].flat[0] if arr.ndim else float(arr)
        raise ValueError(
            f"{where}{name}: {v!r} rad is outside the admissible range (|{name}| {'≤' if closed else '<'} "
            f"{limit:.6g} rad); angles are in radians (did you pass degrees? use numpy.deg2rad)"
        )


def load_vector_to_section(loads: Float[Array, "... 6"]) -> Float[Array, "... 3"]:
    """(f_x, f_y, f_z, m_rx, m_ry, m_rz) → the simulator's (D, L, M) = (f_y, f_z, −m_rx)."""
    return jnp.stack([loads[..., 1], loads[..., 2], -loads[..., 3]], axis=-1)


def _rot_x(vy, vz, angle):
    """Rotate the (y, z) components by ``angle`` about x (y towards z)."""
    c, s = jnp.cos(angle), jnp.sin(angle)
    return vy * c - vz * s, vy * s + vz * c


class AbstractSkewForceModel(AbstractForceModel):
    """Shared fields of the skew-wind load models.

    Fields:
        B: girder width (m) (normalisation of all six coefficients, B² for moments, C22 eq. 7).
        rho: air density (kg/m³).
        beta_rad: mean yaw angle β (rad, |β| ≤ π), scalar or one per node.
        theta_rad: mean inclination θ of the wind (rad, |θ| < π/2), scalar or one per node.
        aero_centre: aerodynamic-centre coefficient m (chords downstream of the axis) for the θ̇ term.
        linear: use the first-order Taylor expansion about the mean state (static).
        motion: include the quasi-steady motion-dependent terms (ẏ, ż, θ, θ̇) (static).
    """

    B: Float[Array, ""]
    rho: Float[Array, ""]
    beta_rad: Float[Array, "..."]
    theta_rad: Float[Array, "..."]
    aero_centre: Float[Array, ""]
    linear: bool = eqx.field(static=True)
    motion: bool = eqx.field(static=True)

    def _init_common(self, B, rho, beta_rad, theta_rad, aero_centre, linear, motion):
        self.B = jnp.asarray(B, dtype=float)
        self.rho = jnp.asarray(rho, dtype=float)
        self.beta_rad = jnp.asarray(beta_rad, dtype=float)
        self.theta_rad = jnp.asarray(theta_rad, dtype=float)
        self.aero_centre = jnp.asarray(aero_centre, dtype=float)
        self.linear = bool(linear)
        self.motion = bool(motion)

    def __check_init__(self):
        where = f"{type(self).__name__}."
        check_positive("B", self.B, where)
        check_positive("rho", self.rho, where)
        check_finite("aero_centre", self.aero_centre, where)
        _check_angle("beta_rad", self.beta_rad, math.pi, where)
        _check_angle("theta_rad", self.theta_rad, 0.5 * math.pi, where, closed=False)

    # -- kinematics of the relative wind ------------------------------------------------------------
    def _body_wind(self, kin: Kinematics, wind: WindSample):
        """Relative wind in the (rotated) section axes, (..., 3), and the deck rotation θ (...)."""
        e_u, e_v, e_w = wind_unit_vectors(self.beta_rad, self.theta_rad)
        Um, u, v, w = (jnp.asarray(a, dtype=float) for a in (wind.U, wind.u, wind.v, wind.w))
        # explicit broadcasting: speeds (...) and unit vectors (3,) or (..., 3) to one batch shape
        batch = jnp.broadcast_shapes(Um.shape, u.shape, v.shape, w.shape, e_u.shape[:-1])
        Uu, v, w = (jnp.broadcast_to(a, batch)[..., None] for a in (Um + u, v, w))
        e_u, e_v, e_w = (jnp.broadcast_to(e, batch + (3,)) for e in (e_u, e_v, e_w))
        U = Uu * e_u + v * e_v + w * e_w
        rot = jnp.zeros_like(U[..., 0])
        if self.motion:
            ydot, zdot, thdot = kin.qdot[..., 0], kin.qdot[..., 1], kin.qdot[..., 2]
            U = U.at[..., 1].add(-ydot)
            U = U.at[..., 2].add(-zdot + self.aero_centre * self.B * thdot)
            rot = rot + kin.q[..., 2]
        by, bz = _rot_x(U[..., 1], U[..., 2], rot)
        return jnp.stack([U[..., 0], by, bz], axis=-1), rot

    @abc.abstractmethod
    def _section_loads(self, Ub) -> Float[Array, "... 6"]:
        """Loads (..., 6) in the section axes from the section-axes relative wind (..., 3)."""

    def _nonlinear_loads(self, kin: Kinematics, wind: WindSample):
        Ub, rot = self._body_wind(kin, wind)
        L = self._section_loads(Ub)
        fy, fz = _rot_x(L[..., 1], L[..., 2], -rot)
        my, mz = _rot_x(L[..., 4], L[..., 5], -rot)
        return jnp.stack([L[..., 0], fy, fz, L[..., 3], my, mz], axis=-1)

    def _bvec(self):
        return jnp.stack([self.B**p for p in B_NORMALISATION_POWERS])

    def loads(self, state, t, kin: Kinematics, wind: WindSample) -> Float[Array, "... 6"]:
        """All six loads (f_x, f_y, f_z [N/m], m_rx, m_ry, m_rz [N·m/m]) in the fixed Ls axes."""
        if not self.linear:
            return self._nonlinear_loads(kin, wind)
        shape = jnp.broadcast_shapes(jnp.shape(wind.U), jnp.shape(wind.u), jnp.shape(self.beta_rad),
                                     kin.q.shape[:-1])
        wind = WindSample.frozen(wind.U, wind.u, wind.v, wind.w).broadcast(shape)
        z = jnp.zeros(shape, dtype=jnp.result_type(wind.U, float))
        z3 = jnp.zeros(shape + (3,), dtype=z.dtype)

        def f(u, v, w, q, qd):
            return self._nonlinear_loads(Kinematics(q, qd, z3), WindSample.frozen(wind.U, u, v, w))

        L0, dL = jax.jvp(f, (z, z, z, z3, z3), (wind.u, wind.v, wind.w, kin.q, kin.qdot))
        return L0 + dL

    def forces(self, state, t, kin: Kinematics, wind: WindSample) -> Float[Array, "... 3"]:
        """(D, L, M) = (f_y, f_z, −m_rx) on the 3-DOF section (module docstring)."""
        return load_vector_to_section(self.loads(state, t, kin, wind))


class Skew3D(AbstractSkewForceModel):
    """3D approach (C22 eq. 10): all six C_i(β̃, θ̃) (an :class:`~jaxaero.aero.skew.AbstractSkewCoefficients`,
    e.g. symmetry-extended constrained bivariate fits)."""

    coefficients: AbstractSkewCoefficients

    def __init__(self, coefficients, B, rho=1.25, beta_rad=0.0, theta_rad=0.0, aero_centre=0.0,
                 linear=False, motion=True):
        if not isinstance(coefficients, AbstractSkewCoefficients):
            raise ValueError(f"Skew3D.coefficients must be an AbstractSkewCoefficients, got "
                             f"{type(coefficients).__name__}")
        self.coefficients = coefficients
        self._init_common(B, rho, beta_rad, theta_rad, aero_centre, linear, motion)

    def _section_loads(self, Ub):
        ux, uy, uz = Ub[..., 0], Ub[..., 1], Ub[..., 2]
        U2 = ux**2 + uy**2 + uz**2
        beta = jnp.arctan2(-ux, uy)
        theta = jnp.arctan2(uz, jnp.sqrt(ux**2 + uy**2))
        C = self.coefficients(beta, theta)
        return 0.5 * self.rho * U2[..., None] * jnp.broadcast_to(self._bvec(), C.shape) * C


class Skew2D(AbstractSkewForceModel):
    """2D approach (C22 eqs. 8, 11, 6) with the normal-wind coefficients C_i(0, θ) (i = y, z, rx);
    with ``axial_coefficient`` = C_x(90°, 0°) given it is the 2D+1D approach (module docstring)."""

    normal: NormalSectionCoefficients
    axial_coefficient: Float[Array, ""] | None

    def __init__(self, normal, B, rho=1.25, beta_rad=0.0, theta_rad=0.0, aero_centre=0.0, linear=False,
                 motion=True, axial_coefficient=None):
        if not isinstance(normal, NormalSectionCoefficients):
            raise ValueError(f"{type(self).__name__}.normal must be a NormalSectionCoefficients, got "
                             f"{type(normal).__name__}")
        self.normal = normal
        self.axial_coefficient = None if axial_coefficient is None else jnp.asarray(axial_coefficient, dtype=float)
        self._init_common(B, rho, beta_rad, theta_rad, aero_centre, linear, motion)

    def _section_loads(self, Ub):
        ux, uy, uz = Ub[..., 0], Ub[..., 1], Ub[..., 2]
        Uyz2 = uy**2 + uz**2
        th_yz = jnp.arctan2(uz, jnp.abs(uy))
        s = jnp.where(uy >= 0, 1.0, -1.0)
        c = self.normal(th_yz)
        q = 0.5 * self.rho * Uyz2
        zero = jnp.zeros_like(ux)
        fx = zero
        if self.axial_coefficient is not None:
            fx = -0.5 * self.rho * self.B * self.axial_coefficient * ux * jnp.abs(ux)
        return jnp.stack([fx, q * self.B * s * c[..., 0], q * self.B * c[..., 1],
                          q * self.B**2 * s * c[..., 2], zero, zero], axis=-1)


class SkewCosineRule(AbstractSkewForceModel):
    """Cosine rule (C22 eq. 9): ½ρ|Ũ|² cos²β̃ C_i(0, θ̃) for i = y, z, rx."""

    normal: NormalSectionCoefficients

    def __init__(self, normal, B, rho=1.25, beta_rad=0.0, theta_rad=0.0, aero_centre=0.0, linear=False,
                 motion=True):
        if not isinstance(normal, NormalSectionCoefficients):
            raise ValueError(f"SkewCosineRule.normal must be a NormalSectionCoefficients, got {type(normal).__name__}")
        self.normal = normal
        self._init_common(B, rho, beta_rad, theta_rad, aero_centre, linear, motion)

    def _section_loads(self, Ub):
        ux, uy, uz = Ub[..., 0], Ub[..., 1], Ub[..., 2]
        U2 = ux**2 + uy**2 + uz**2
        cos2b = uy**2 / jnp.maximum(ux**2 + uy**2, 1e-300)  # cos² β̃
        theta = jnp.arctan2(uz, jnp.sqrt(ux**2 + uy**2))
        s = jnp.where(uy >= 0, 1.0, -1.0)
        c = self.normal(theta)
        q = 0.5 * self.rho * U2 * cos2b
        zero = jnp.zeros_like(ux)
        return jnp.stack([zero, q * self.B * s * c[..., 0], q * self.B * c[..., 1],
                          q * self.B**2 * s * c[..., 2], zero, zero], axis=-1)


FORMULATIONS = ("3D", "2D", "2D+1D", "cosine")


def make_skew_model(formulation: str, coefficients: AbstractSkewCoefficients, B, *, rho=1.25, beta_rad=0.0,
                    theta_rad=0.0, aero_centre=0.0, linear=False, motion=True) -> AbstractSkewForceModel:
    """One of the four formulations from a single full coefficient set (as C22 Fig. 22: the same fits
    for all): the 2D/cosine models use its β = 0 section, 2D+1D also C_x(90°, 0°)."""
    kw = dict(rho=rho, beta_rad=beta_rad, theta_rad=theta_rad, aero_centre=aero_centre, linear=linear,
              motion=motion)
    if formulation == "3D":
        return Skew3D(coefficients, B, **kw)
    normal = NormalSectionCoefficients.from_skew(coefficients)
    if formulation == "2D":
        return Skew2D(normal, B, **kw)
    if formulation == "2D+1D":
        cx90 = coefficients(jnp.asarray(0.5 * math.pi), jnp.asarray(0.0))[0]
        return Skew2D(normal, B, axial_coefficient=cx90, **kw)
    if formulation == "cosine":
        return SkewCosineRule(normal, B, **kw)
    raise ValueError(f"formulation: unknown skew formulation {formulation!r}; choose one of {FORMULATIONS}")


def buffeting_matrix_3d(coefficients: AbstractSkewCoefficients, U, B, rho=1.25, beta_rad=0.0, theta_rad=0.0):
    """Closed-form linear 3D buffeting matrix (6, 3): loads per (u, v, w) in m/s,
    f = ½ρU B^p [2C u + C^β v/cos θ + C^θ w]  (C^β, C^θ partial derivatives per rad)."""
    b = jnp.asarray(beta_rad, dtype=float)
    t = jnp.asarray(theta_rad, dtype=float)
    C = coefficients(b, t)
    Cb = jax.jacfwd(coefficients, argnums=0)(b, t)
    Ct = jax.jacfwd(coefficients, argnums=1)(b, t)
    bvec = jnp.stack([jnp.asarray(B, dtype=float) ** p for p in B_NORMALISATION_POWERS])
    M = jnp.stack([2 * C, Cb / jnp.cos(t), Ct], axis=-1)
    return 0.5 * rho * U * bvec[:, None] * M


def linearise_skew(model: AbstractSkewForceModel, U) -> tuple[Linearisation, Float[Array, "6 3"]]:
    """Tangent model about the mean state for frequency-domain buffeting: the 3-DOF
    :class:`~jaxaero.forces.base.Linearisation` (rows D, L, M = f_y, f_z, −m_rx) and the full (6, 3)
    buffeting matrix of all six loads per (u, v, w).  Scalar ``beta_rad``/``theta_rad`` models only."""
    U = jnp.asarray(U, dtype=float)
    z3 = jnp.zeros(3)

    def f(q, qd, uvw):
        return model._nonlinear_loads(Kinematics(q, qd, z3), WindSample.frozen(U, uvw[0], uvw[1], uvw[2]))

    L0 = f(z3, z3, z3)
    Kq, Cq, Bw = jax.jacfwd(f, argnums=(0, 1, 2))(z3, z3, z3)
    sel = lambda a: jnp.stack([a[1], a[2], -a[3]])  # noqa: E731
    return Linearisation(sel(L0), sel(Kq), sel(Cq), sel(Bw)), Bw


def wind_axes_positions(node_x, beta_rad, theta_rad=0.0) -> np.ndarray:
    """Positions (n, 3) in the wind axes (X_u, Y_v, Z_w) of girder nodes at x = ``node_x`` (m) on a
    straight girder at mean yaw β and inclination θ — the separations that enter the coherence
    (C22 eq. 2a)."""
    e_u, e_v, e_w = (np.asarray(e) for e in wind_unit_vectors(beta_rad, theta_rad))
    x = np.asarray(node_x, dtype=float)
    # node position r = x e_x; its wind-axes coordinates are (r·e_u, r·e_v, r·e_w)
    return np.stack([x * e_u[0], x * e_v[0], x * e_w[0]], axis=-1)
