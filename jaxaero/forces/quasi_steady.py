"""Steady and quasi-steady force models ST, LST, QS and LQS (K17 §2.1, eqs. 2–6).

Sign conventions (``jaxaero.conventions``): z and L up, θ and M nose-up, y and D along the mean wind.
The relative wind seen by force component j (j = D, L, M) has

    horizontal  U_r  = U + u − ẏ
    vertical    W_rj = w − ż + m_j B θ̇        (air moving *up* relative to the deck is positive)

where ``m_j`` is the aerodynamic-centre coefficient: the point, at m_j·B *downstream* of the rotation
axis, whose velocity defines the angle of attack (flat plate: the ¾-chord point, m = 1/4; D10 eq. 4 uses
b* = B/2, i.e. m = 1/2).  With β_j = atan2(W_rj, U_r), the effective angle of attack and relative speed
(K17 eqs. 4–5) are

    α_ej = α0 + θ + β_j,      U_Tj² = U_r² + W_rj²,

and the forces (K17 eqs. 2–3, written with lift positive upward)

    D = F_D cos β_D − F_L sin β_D,   L = F_D sin β_L + F_L cos β_L,   M = F_M,
    F_D = ½ρU_TD² B C_D(α_eD),  F_L = ½ρU_TL² B C_L(α_eL),  F_M = ½ρU_TM² B² C_M(α_eM).

LQS is the first-order Taylor expansion about (α0, U) (K17 eq. 6 in these signs):

    D = ½ρU²B [C_D (1 + 2(u − ẏ)/U) + C_D′ θ + (C_D′ − C_L)(w − ż + m_D B θ̇)/U]
    L = ½ρU²B [C_L (1 + 2(u − ẏ)/U) + C_L′ θ + (C_L′ + C_D)(w − ż + m_L B θ̇)/U]
    M = ½ρU²B² [C_M (1 + 2(u − ẏ)/U) + C_M′ θ + C_M′ (w − ż + m_M B θ̇)/U]

ST and LST are QS and LQS without any motion terms (K17 below eq. 6): buffeting and static forces only.
``α0`` is the mean angle of incidence of the wind on the deck (rad); the deck rotation θ in the
kinematics adds to it (static deflection included when the structure is free).
"""

from __future__ import annotations

from typing import ClassVar

import jax.numpy as jnp
from jaxtyping import Array, Float

from .._validate import check_finite, check_positive, check_shape
from ..aero.static import AbstractStaticCoefficients
from .base import AbstractForceModel, AbstractLinearForceModel, Kinematics, SectionStateSpace, WindSample


class _QuasiSteadyFamily(AbstractForceModel):
    """Shared fields and validation of ST, LST, QS, LQS.

    Fields:
        coefficients: static coefficients C_D, C_L, C_M(α) (α in rad; forces over ½ρU²B, ½ρU²B²).
        B: deck chord/width (m).
        rho: air density (kg/m³).
        alpha0: mean angle of incidence (rad).
        aero_centre: (m_D, m_L, m_M), aerodynamic-centre coefficients in chords downstream of the
            rotation axis (see module docstring).  Irrelevant for ST/LST.
    """

    coefficients: AbstractStaticCoefficients
    B: Float[Array, ""]
    rho: Float[Array, ""]
    alpha0: Float[Array, ""]
    aero_centre: Float[Array, " 3"]
    uses_acceleration: ClassVar[bool] = False  # memoryless in q, q̇ and the wind only

    def __init__(self, coefficients, B, rho=1.225, alpha0=0.0, aero_centre=(0.0, 0.0, 0.0)):
        self.coefficients = coefficients
        self.B = jnp.asarray(B, dtype=float)
        self.rho = jnp.asarray(rho, dtype=float)
        self.alpha0 = jnp.asarray(alpha0, dtype=float)
        self.aero_centre = jnp.broadcast_to(jnp.asarray(aero_centre, dtype=float), (3,))

    def __check_init__(self):
        where = f"{type(self).__name__}."
        check_positive("B", self.B, where)
        check_positive("rho", self.rho, where)
        check_finite("alpha0", self.alpha0, where)
        check_shape("aero_centre", self.aero_centre, (3,), where)
        check_finite("aero_centre", self.aero_centre, where)
        if not isinstance(self.coefficients, AbstractStaticCoefficients):
            raise ValueError(
                f"{where}coefficients must be an AbstractStaticCoefficients, got {type(self.coefficients).__name__}"
            )

    def _phase_lag(self):
        """n_j (3,) s of the phase-lag term n_j ẇ in the vertical gust (zero but for the CQS)."""
        return None

    def _vertical_gust(self, wind: WindSample):
        """The vertical gust seen by each force component j = D, L, M, (..., 3) (m/s): ``w`` for the plain
        QS family, w + n_j ẇ for the CQS (K17 eq. 20, D13 eq. 10)."""
        w0 = jnp.asarray(wind.w, dtype=jnp.result_type(wind.w, float))
        w = jnp.broadcast_to(w0[..., None], w0.shape + (3,))
        n = self._phase_lag()
        if n is None:
            return w
        return w + jnp.broadcast_to(n, w.shape) * jnp.asarray(wind.w_dot)[..., None]

    def _relative_wind(self, kin: Kinematics, wind: WindSample, moving: bool):
        """(U_r (...), W_r (..., 3) per force component j = D, L, M, θ (...))."""
        U_r = wind.U + wind.u
        W = self._vertical_gust(wind)
        theta = jnp.zeros_like(U_r)
        if moving:
            ydot, zdot, thdot = kin.qdot[..., 0], kin.qdot[..., 1], kin.qdot[..., 2]
            U_r = U_r - ydot
            arm = jnp.broadcast_to(self.aero_centre * self.B, W.shape)  # scalar or per force (3,) -> (..., 3)
            W = W - zdot[..., None] + arm * thdot[..., None]
            theta = kin.q[..., 2]
        return U_r, W, theta

    def _effective_angles(self, kin: Kinematics, wind: WindSample, moving: bool):
        """(U_r (..., 1), W_r (..., 3), β (..., 3), α_e (..., 3)) per force component j = D, L, M
        (K17 eq. 4)."""
        U_r, W, theta = self._relative_wind(kin, wind, moving)
        U_r3 = U_r[..., None]
        beta = jnp.arctan2(W, U_r3)
        return U_r3, W, beta, self.alpha0 + theta[..., None] + beta

    def _valid(self, kin: Kinematics, wind: WindSample, moving: bool):
        return jnp.all(self.coefficients.in_range(self._effective_angles(kin, wind, moving)[3]))

    def _nonlinear(self, kin: Kinematics, wind: WindSample, moving: bool):
        U_r3, W, beta, alpha_e = self._effective_angles(kin, wind, moving)
        UT2 = U_r3**2 + W**2
        C = self.coefficients(alpha_e)  # (..., 3 angles, 3 coefficients)
        cD, cL, cM = C[..., 0, 0], C[..., 1, 1], C[..., 2, 2]
        q = 0.5 * self.rho * self.B
        FD = q * UT2[..., 0] * cD
        FL = q * UT2[..., 1] * cL
        FM = q * self.B * UT2[..., 2] * cM
        # D uses β_D, L uses β_L (K17 eq. 2); F_L at α_eL is needed in D and F_D at α_eD in L.
        FL_at_D = q * UT2[..., 0] * C[..., 0, 1]
        FD_at_L = q * UT2[..., 1] * C[..., 1, 0]
        bD, bL = beta[..., 0], beta[..., 1]  # still air (U_T = 0): arctan2(0, 0) = 0, no force
        D = FD * jnp.cos(bD) - FL_at_D * jnp.sin(bD)
        L = FD_at_L * jnp.sin(bL) + FL * jnp.cos(bL)
        return jnp.stack([D, L, FM], axis=-1)

    def _linear(self, kin: Kinematics, wind: WindSample, moving: bool):
        U = wind.U
        C = self.coefficients(self.alpha0)
        dC = self.coefficients.derivative(self.alpha0)
        cD, cL, cM = C[0], C[1], C[2]
        dD, dL, dM = dC[0], dC[1], dC[2]
        u_eff = wind.u
        W = self._vertical_gust(wind)
        theta = jnp.zeros_like(U + u_eff)
        if moving:
            u_eff = u_eff - kin.qdot[..., 0]
            arm = jnp.broadcast_to(self.aero_centre * self.B, W.shape)  # scalar or per force (3,) -> (..., 3)
            W = W - kin.qdot[..., 1][..., None] + arm * kin.qdot[..., 2][..., None]
            theta = kin.q[..., 2]
        q = 0.5 * self.rho * U**2 * self.B
        qU = 0.5 * self.rho * U * self.B  # q / U without the division: still air (U = 0) gives 0, not NaN
        D = q * (cD + dD * theta) + qU * (2 * cD * u_eff + (dD - cL) * W[..., 0])
        L = q * (cL + dL * theta) + qU * (2 * cL * u_eff + (dL + cD) * W[..., 1])
        M = self.B * (q * (cM + dM * theta) + qU * (2 * cM * u_eff + dM * W[..., 2]))
        return jnp.stack([D, L, M], axis=-1)

    def _linear_state_space(self, U, moving: bool) -> SectionStateSpace:
        """Closed-form realisation of :meth:`_linear` at mean speed U (K17 eq. 6 differentiated by hand):
        with q = ½ρU²B, row scale r = (1, 1, B), C = C(α0), C′ = C′(α0), a = (C_D′ − C_L, C_L′ + C_D, C_M′):
        F0 = q r C;  K[:, θ] = q r C′;  C[:, y] = −2q r C/U, C[:, z] = −q r a/U, C[:, θ] = q r a m B/U;
        B_w[:, u] = 2q r C/U, B_w[:, w] = q r a/U;  B_ẇ[:, ẇ] = q r a n/U (CQS phase lag)."""
        U = jnp.asarray(U, dtype=float)
        C = self.coefficients(self.alpha0)
        dC = self.coefficients.derivative(self.alpha0)
        r = jnp.stack([jnp.ones_like(self.B), jnp.ones_like(self.B), self.B])
        q = 0.5 * self.rho * U**2 * self.B
        qU = 0.5 * self.rho * U * self.B  # q / U, finite in still air
        a = jnp.stack([dC[0] - C[1], dC[1] + C[0], dC[2]])
        z = jnp.zeros(3, dtype=jnp.result_type(q, C))
        Bw = jnp.stack([2 * qU * r * C, z, qU * r * a], axis=-1)
        n = self._phase_lag()
        Bwd = jnp.zeros((3, 3), z.dtype) if n is None else jnp.stack([z, z, qU * r * a * n], axis=-1)
        if moving:
            K = jnp.stack([z, z, q * r * dC], axis=-1)
            Cm = jnp.stack([-2 * qU * r * C, -qU * r * a, qU * r * a * self.aero_centre * self.B], axis=-1)
        else:
            K = Cm = jnp.zeros((3, 3), z.dtype)
        return SectionStateSpace(q * r * C, K, Cm, buffeting=Bw, buffeting_rate=Bwd)


class Steady(_QuasiSteadyFamily):
    """ST: nonlinear steady buffeting/static forces, no motion dependence (K17 eqs. 2–5 with q̇ = θ = 0)."""

    def forces(self, state, t, kin, wind):
        return self._nonlinear(kin, wind, moving=False)

    def valid(self, state, t, kin, wind):
        return self._valid(kin, wind, moving=False)


class LinearSteady(_QuasiSteadyFamily, AbstractLinearForceModel):
    """LST: linearised steady forces (K17 eq. 6 without motion terms); realisation: static and buffeting
    parts only (K = C = 0)."""

    def forces(self, state, t, kin, wind):
        return self._linear(kin, wind, moving=False)

    def state_space(self, U) -> SectionStateSpace:
        return self._linear_state_space(U, moving=False)


class QuasiSteady(_QuasiSteadyFamily):
    """QS: nonlinear quasi-steady forces with relative wind from turbulence and deck motion
    (K17 eqs. 2–5)."""

    def forces(self, state, t, kin, wind):
        return self._nonlinear(kin, wind, moving=True)

    def valid(self, state, t, kin, wind):
        return self._valid(kin, wind, moving=True)


class LinearQuasiSteady(_QuasiSteadyFamily, AbstractLinearForceModel):
    """LQS: quasi-steady forces linearised about α0 and U (K17 eq. 6).  Linear and frequency
    independent: :meth:`state_space` gives its exact coefficients in closed form."""

    def forces(self, state, t, kin, wind):
        return self._linear(kin, wind, moving=True)

    def state_space(self, U) -> SectionStateSpace:
        return self._linear_state_space(U, moving=True)


MODELS = {"ST": Steady, "LST": LinearSteady, "QS": QuasiSteady, "LQS": LinearQuasiSteady}


__all__ = ["Steady", "LinearSteady", "QuasiSteady", "LinearQuasiSteady", "MODELS"]
