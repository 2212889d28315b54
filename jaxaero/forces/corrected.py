"""Corrected quasi-steady (CQS, Diana) and modified quasi-steady (MQS, Øiseth) models (K17 §2.2,
eqs. 9–12, 20–21), in the scanlan-up signs of :mod:`jaxaero.conventions`.

Aerodynamic centres (K17 eq. 11 rewritten in scanlan-up): matching the θ̇ terms of LQS
(``½ρU²B (C_L′ + C_D) m_L B θ̇/U`` etc., :mod:`.quasi_steady`) with the FD forces
``½ρU²B K H2 (B θ̇/U)`` and using the FD-consistent slopes K²P3, K²H3, K²A3 gives

    m_D = K P2 / (K² P3 − C_L),   m_L = K H2 / (K² H3 + C_D),   m_M = K A2 / (K² A3).

Correction coefficients (K17 eq. 10): K*_D = K² P3 / C_D′, K*_L = K² H3 / C_L′, K*_M = K² A3 / C_M′
(the ratio of the dynamic to the static moment/lift slope at the reduced frequency of interest).

CQS (K17 eq. 9 linearised about α0 with constant K*_j): the LQS model with slopes K*_j C_j′ and
aerodynamic centres m_j, plus the admittance phase-lag term n_j ẇ in the effective angle (K17 eq. 20):
W_rj = w − ż + m_j B θ̇ + n_j ẇ ... the ẇ term needs the wind derivative, which the force protocol
does not supply, so ``n_j`` is provided by :func:`phase_lag_coefficient` for frequency-domain use only.

MQS (K17 eq. 12): self-excited forces ½ρU² (K-independent FD-like coefficients) — ``fd_bar`` (3, 6)
scanlan-up fitted over a K range by least squares (:func:`mqs_least_squares`) or taken at one K (the
secant of the aerodynamic transfer, :func:`mqs_secant`).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._validate import check_finite, check_positive
from ..aero.rational import fd_to_matrices
from ..aero.static import AbstractStaticCoefficients, LinearStaticCoefficients
from .base import AbstractForceModel, Kinematics, WindSample
from .quasi_steady import LinearQuasiSteady

__all__ = [
    "ModifiedQuasiSteady",
    "aerodynamic_centres",
    "correction_coefficients",
    "corrected_quasi_steady",
    "mqs_least_squares",
    "mqs_secant",
    "phase_lag_coefficient",
]


def aerodynamic_centres(fd, K, static_values) -> Array:
    """(m_D, m_L, m_M) (..., 3) from scanlan-up FDs ``fd`` (..., 3, 6) at ``K`` (broadcast to
    fd.shape[:-2]) and the static coefficients (C_D, C_L, C_M) at α0 (module docstring)."""
    fd = jnp.asarray(fd)
    K = jnp.broadcast_to(jnp.asarray(K, dtype=float), fd.shape[:-2])
    S, D = fd_to_matrices(fd)
    C = jnp.asarray(static_values, dtype=float)
    def ratio(num, den):  # no θ̇ term (num = 0, e.g. an absent drag row) → m = 0
        return jnp.where(num == 0, 0.0, num / jnp.where(num == 0, 1.0, den))

    mD = ratio(K * D[..., 0, 2], K**2 * S[..., 0, 2] - C[1])
    mL = ratio(K * D[..., 1, 2], K**2 * S[..., 1, 2] + C[0])
    mM = ratio(K * D[..., 2, 2], K**2 * S[..., 2, 2])
    return jnp.stack([mD, mL, mM], axis=-1)


def correction_coefficients(fd, K, static_slopes) -> Array:
    """(K*_D, K*_L, K*_M) = (K² P3 / C_D′, K² H3 / C_L′, K² A3 / C_M′) (K17 eq. 10); a zero slope gives 1."""
    fd = jnp.asarray(fd)
    K = jnp.broadcast_to(jnp.asarray(K, dtype=float), fd.shape[:-2])
    S, _ = fd_to_matrices(fd)
    dC = jnp.asarray(static_slopes, dtype=float)
    num = (K**2)[..., None] * S[..., :, 2]
    return jnp.where(dC != 0, num / jnp.where(dC != 0, dC, 1.0), 1.0)


def phase_lag_coefficient(chi_w, K, U, B) -> Array:
    """n_j (s) of K17 eq. 21 from the w-admittance χ_jw(iK) = F + iG at reduced frequency K:
    n_j = G V_r B / (F 2π U) with V_r = 2π/K, i.e. n_j = (G/F) B / (K U)."""
    chi_w = jnp.asarray(chi_w)
    return jnp.imag(chi_w) / jnp.real(chi_w) * B / (jnp.asarray(K, dtype=float) * U)


def corrected_quasi_steady(coefficients: AbstractStaticCoefficients, fd, K, B, rho=1.225, alpha0=0.0):
    """Linearised CQS: an LQS model with slopes K*_j C_j′ (K17 eqs. 9–10, constant K* at ``K``) and
    aerodynamic centres m_j from the FDs at ``K`` (eq. 11).  ``K`` is the reduced frequency of interest,
    e.g. that of (f_h + f_α)/2 or of f_α at the speed considered (K17 Table 1's two CQS variants)."""
    fd = jnp.asarray(fd)
    if fd.shape != (3, 6):
        raise ValueError(f"corrected_quasi_steady: fd must be the (3, 6) FDs at K, got shape {fd.shape}")
    check_positive("K", K, "corrected_quasi_steady.")
    a0 = jnp.asarray(alpha0, dtype=float)
    C = coefficients(a0)
    dC = coefficients.derivative(a0)
    Ks = correction_coefficients(fd, K, dC)
    m = aerodynamic_centres(fd, K, C)
    lin = LinearStaticCoefficients(C, Ks * dC, a0)
    return LinearQuasiSteady(lin, B, rho, alpha0=a0, aero_centre=m)


class ModifiedQuasiSteady(AbstractForceModel):
    """MQS (K17 eq. 12): F_se = ½ρU² S [S̄ q̂ + D̄ (B/U) q̂̇] with frequency-independent matrices
    (S̄, D̄) = K-independent K²(S_FD, K⁻¹ D_FD)... stored as ``stiffness`` (3, 3) and ``damping`` (3, 3),
    dimensionless on q̂ = (y/B, z/B, θ); plus LQS static and buffeting forces when ``coefficients``."""

    stiffness: Float[Array, "3 3"]
    damping: Float[Array, "3 3"]
    B: Float[Array, ""]
    rho: Float[Array, ""]

    def __init__(self, stiffness, damping, B, rho=1.225):
        self.stiffness = jnp.asarray(stiffness, dtype=float)
        self.damping = jnp.asarray(damping, dtype=float)
        self.B = jnp.asarray(B, dtype=float)
        self.rho = jnp.asarray(rho, dtype=float)

    def __check_init__(self):
        for name in ("stiffness", "damping"):
            if getattr(self, name).shape != (3, 3):
                raise ValueError(f"ModifiedQuasiSteady.{name}: expected shape (3, 3), got {getattr(self, name).shape}")
            check_finite(name, getattr(self, name), "ModifiedQuasiSteady.")
        check_positive("B", self.B, "ModifiedQuasiSteady.")
        check_positive("rho", self.rho, "ModifiedQuasiSteady.")

    def forces(self, state, kin: Kinematics, wind: WindSample):
        T = jnp.stack([1 / self.B, 1 / self.B, jnp.ones_like(self.B)])
        S = jnp.stack([self.B, self.B, self.B**2])
        U = jnp.asarray(wind.U)[..., None]
        Fh = jnp.einsum("ij,...j->...i", self.stiffness, kin.q * T) + (self.B / U) * jnp.einsum(
            "ij,...j->...i", self.damping, kin.qdot * T
        )
        return 0.5 * self.rho * U**2 * S * Fh

    def rfa(self):
        """The equivalent (lag-free) Roger RFA A1 = stiffness, A2 = damping, A3 = 0 (for flutter)."""
        from ..aero.rational import RationalFunctionApproximation

        return RationalFunctionApproximation(jnp.stack([self.stiffness, self.damping, jnp.zeros((3, 3))]), jnp.zeros((0,)))


def _mqs_from_q(Q, K):
    return np.real(Q), np.imag(Q) / K


def mqs_secant(fd, K, B, rho=1.225) -> ModifiedQuasiSteady:
    """MQS coefficients from the FDs at one reduced frequency K (the secant of Q(iK) = K²(S + iD)):
    stiffness = K² S_FD, damping = K D_FD; exact for harmonic motion at that K."""
    fd = np.asarray(fd, dtype=float)
    if fd.shape != (3, 6) or not np.all(np.isfinite(fd)):
        raise ValueError(f"mqs_secant: fd must be finite with shape (3, 6), got {fd.shape}")
    if not float(K) > 0:
        raise ValueError(f"mqs_secant: K must be > 0, got {K}")
    S, D = (np.asarray(a) for a in fd_to_matrices(fd))
    return ModifiedQuasiSteady(K**2 * S, K * D, B, rho)


def mqs_least_squares(K, fd, B, rho=1.225, weights=None) -> ModifiedQuasiSteady:
    """MQS coefficients by least squares over a K range: minimise Σ_k w_k |Q(iK_k) − (S̄ + iK_k D̄)|²
    entry by entry (real and imaginary parts decouple: S̄ = weighted mean of K²S_FD, D̄ = weighted
    least-squares slope of K²D_FD through the origin)."""
    K = np.asarray(K, dtype=float)
    fd = np.asarray(fd, dtype=float)
    if K.ndim != 1 or K.size < 2 or np.any(K <= 0):
        raise ValueError(f"mqs_least_squares: K must be 1-D with >= 2 values > 0, got {K}")
    if fd.shape != K.shape + (3, 6) or not np.all(np.isfinite(fd)):
        raise ValueError(f"mqs_least_squares: fd must be finite with shape {K.shape + (3, 6)}, got {fd.shape}")
    w = np.ones_like(K) if weights is None else np.asarray(weights, dtype=float)
    S, D = (np.asarray(a) for a in fd_to_matrices(fd))
    K2 = (K**2)[:, None, None]
    Sbar = np.sum(w[:, None, None] * K2 * S, 0) / np.sum(w)
    Dbar = np.sum(w[:, None, None] * K[:, None, None] * K2 * D, 0) / np.sum(w * K**2)
    return ModifiedQuasiSteady(Sbar, Dbar, B, rho)
