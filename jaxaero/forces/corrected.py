"""Corrected quasi-steady (CQS, Diana) and modified quasi-steady (MQS, Øiseth) models (K17 §2.2,
eqs. 9–12, 20–21), in the scanlan-up signs of :mod:`jaxaero.conventions`.

Aerodynamic centres (K17 eq. 11 rewritten in scanlan-up): matching the θ̇ terms of LQS
(``½ρU²B (C_L′ + C_D) m_L B θ̇/U`` etc., :mod:`.quasi_steady`) with the FD forces
``½ρU²B K H2 (B θ̇/U)`` and using the FD-consistent slopes K²P3, K²H3, K²A3 gives

    m_D = K P2 / (K² P3 − C_L),   m_L = K H2 / (K² H3 + C_D),   m_M = K A2 / (K² A3).

Correction coefficients (K17 eq. 10): K*_D = K² P3 / C_D′, K*_L = K² H3 / C_L′, K*_M = K² A3 / C_M′
(the ratio of the dynamic to the static moment/lift slope at the reduced frequency of interest).

CQS (K17 eq. 9): the QS model (:mod:`.quasi_steady`) with the static coefficients replaced by the
corrected coefficients :class:`CorrectedStaticCoefficients`

    C*_j(α) = C_j(α_s) + ∫_{α_s}^{α} K*_j(a) C_j′(a) da        (K*_j constant or a function of α),

the aerodynamic centres m_j, and the admittance phase-lag term of K17 eq. 20, W_rj = w − ż + m_j B θ̇ +
n_j ẇ (:class:`CorrectedQuasiSteady`; :class:`LinearCorrectedQuasiSteady` is its tangent at α_s, the
linearised CQS).  The rate ẇ is the wind sample's ``w_dot``, which every wind supplies exactly
(:mod:`jaxaero.kinematics`), so the phase-lag term is exact: transfer 1 + iωn_j of the gust.  The same
model with plain static coefficients (K* = 1) is the LF model of the band-superposition / hybrid models
(D13 eqs. 7–10, :func:`jaxaero.forces.hybrid.corrected_lf_model`): one CQS implementation.
:func:`corrected_quasi_steady` builds either form from FDs and admittances.

MQS (K17 eq. 12): self-excited forces ½ρU² (K-independent FD-like coefficients) — ``fd_bar`` (3, 6)
scanlan-up fitted over a K range by least squares (:func:`mqs_least_squares`) or taken at one K (the
secant of the aerodynamic transfer, :func:`mqs_secant`).
"""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._validate import check_finite, check_positive, is_concrete
from ..aero.rational import RationalFunctionApproximation, fd_to_matrices
from ..aero.static import AbstractStaticCoefficients
from .base import AbstractLinearForceModel, Kinematics, SectionStateSpace, WindSample
from .quasi_steady import _QuasiSteadyFamily

__all__ = [
    "CorrectedQuasiSteady",
    "CorrectedStaticCoefficients",
    "LinearCorrectedQuasiSteady",
    "ModifiedQuasiSteady",
    "aerodynamic_centres",
    "centres_and_lags",
    "corrected_quasi_steady",
    "correction_coefficients",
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


_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(8)


class CorrectedStaticCoefficients(AbstractStaticCoefficients):
    """Corrected static coefficients of the CQS model (K17 eq. 9), about the static angle ``alpha_s``:

        C*_j(α) = C_j(α_s) + ∫_{α_s}^{α} K*_j(a) C_j′(a) da.

    Fields:
        base: the measured static coefficients C_j(α).
        alpha_s: the static (mean) angle of attack α_s (rad) the correction is taken about.
        k_star: (3,) constant (K*_D, K*_L, K*_M) — then C*_j = C_j(α_s) + K*_j (C_j(α) − C_j(α_s))
            exactly — or (n, 3) values of K*_j at the angles ``alpha_grid`` (n,) (rad, strictly
            increasing), interpolated linearly in α and integrated piece by piece between the grid
            angles by 8-point Gauss–Legendre quadrature (exact for K* C′ polynomial of degree ≤ 15
            on each piece, e.g. a cubic-spline table).
        alpha_grid: None (constant K*) or the (n,) angles of ``k_star``.

    Out of range: the grid is not extrapolated; :meth:`in_range` is False outside it (and where the
    base is), so a simulation leaving the grid ends with status OUT_OF_RANGE, and a concrete query
    outside it raises ValueError.  K*_j = 1 everywhere gives back ``base``.
    """

    base: AbstractStaticCoefficients
    alpha_s: Float[Array, ""]
    k_star: Float[Array, "... 3"]
    alpha_grid: Float[Array, " n"] | None

    def __init__(self, base, alpha_s, k_star, alpha_grid=None):
        self.base = base
        self.alpha_s = jnp.asarray(alpha_s, dtype=float)
        self.k_star = jnp.asarray(k_star, dtype=float)
        self.alpha_grid = None if alpha_grid is None else jnp.asarray(alpha_grid, dtype=float)

    def __check_init__(self):
        where = "CorrectedStaticCoefficients."
        if not isinstance(self.base, AbstractStaticCoefficients):
            raise ValueError(f"{where}base must be AbstractStaticCoefficients, got {type(self.base).__name__}")
        check_finite("alpha_s", self.alpha_s, where)
        check_finite("k_star", self.k_star, where)
        if self.alpha_grid is None:
            if self.k_star.shape != (3,):
                raise ValueError(f"{where}k_star: expected shape (3,) without alpha_grid, got {self.k_star.shape}")
            return
        g = self.alpha_grid
        if g.ndim != 1 or g.shape[0] < 2 or self.k_star.shape != (g.shape[0], 3):
            raise ValueError(
                f"{where}alpha_grid (n >= 2,) and k_star (n, 3) "
                f"expected, got {g.shape} and {self.k_star.shape}"
            )
        check_finite("alpha_grid", g, where)
        if is_concrete(g) and not np.all(np.diff(np.asarray(g)) > 0):
            raise ValueError(f"{where}alpha_grid must be strictly increasing, got {np.asarray(g)}")
        if is_concrete(self.alpha_s) and not float(g[0]) <= float(self.alpha_s) <= float(g[-1]):
            raise ValueError(
                f"{where}alpha_s = {float(self.alpha_s)} rad lies "
                f"outside alpha_grid [{float(g[0])}, {float(g[-1])}]"
            )

    @classmethod
    def from_derivatives(cls, base, alpha_s, fd, K, alpha_grid=None):
        """K*_j from scanlan-up FDs (K17 eq. 10) at the reduced frequency ``K``: ``fd`` (3, 6) at α_s
        (constant K*), or (n, 3, 6) measured at the angles ``alpha_grid`` (n,) (α-dependent K*)."""
        fd = jnp.asarray(fd, dtype=float)
        if alpha_grid is None:
            slope = base.derivative(jnp.asarray(alpha_s, dtype=float))
            return cls(base, alpha_s, correction_coefficients(fd, K, slope))
        g = jnp.asarray(alpha_grid, dtype=float)
        if fd.shape != g.shape + (3, 6):
            raise ValueError(
                f"CorrectedStaticCoefficients.from_derivatives: fd "
                f"must have shape {g.shape + (3, 6)}, got {fd.shape}"
            )
        return cls(base, alpha_s, correction_coefficients(fd, K, base.derivative(g)), g)

    def prepared(self):
        return eqx.tree_at(lambda c: c.base, self, self.base.prepared())

    def _k_at(self, alpha):
        if self.alpha_grid is None:
            return jnp.broadcast_to(self.k_star, jnp.shape(alpha) + (3,))
        g = self.alpha_grid
        return jnp.stack([jnp.interp(alpha, g, self.k_star[:, j]) for j in range(3)], axis=-1)

    def _check_concrete(self, alpha):
        if self.alpha_grid is None or not is_concrete(alpha):
            return
        a = np.asarray(alpha)
        lo, hi = float(self.alpha_grid[0]), float(self.alpha_grid[-1])
        if np.any((a < lo) | (a > hi)):
            bad = a[(a < lo) | (a > hi)].ravel()[0]
            raise ValueError(
                f"CorrectedStaticCoefficients: alpha = {bad} rad "
                f"outside the K* grid [{lo}, {hi}] (no extrapolation)"
            )

    def __call__(self, alpha):
        alpha = jnp.asarray(alpha, dtype=float)
        self._check_concrete(alpha)
        C_s = self.base(self.alpha_s)
        if self.alpha_grid is None:
            C = self.base(alpha)
            C_s = jnp.broadcast_to(C_s, C.shape)  # explicit (3,) -> (..., 3)
            return C_s + jnp.broadcast_to(self.k_star, C.shape) * (C - C_s)
        # ∫ over [α_s, α] split at the grid nodes: Gauss–Legendre on each piece where K* is linear
        g = self.alpha_grid
        lo_q, hi_q = jnp.minimum(alpha, self.alpha_s), jnp.maximum(alpha, self.alpha_s)
        seg = lo_q.shape + (g.shape[0] - 1,)  # (..., n−1)
        g_lo, g_hi = jnp.broadcast_to(g[:-1], seg), jnp.broadcast_to(g[1:], seg)
        lo = jnp.clip(lo_q[..., None], g_lo, g_hi)
        hi = jnp.clip(hi_q[..., None], g_lo, g_hi)
        half = 0.5 * (hi - lo)
        x_gauss = jnp.broadcast_to(jnp.asarray(_GAUSS_X), seg + (len(_GAUSS_X),))
        nodes = (lo + half)[..., None] + half[..., None] * x_gauss  # (..., n−1, 8)
        integrand = self._k_at(nodes) * self.base.derivative(nodes)  # (..., n−1, 8, 3)
        total = jnp.einsum("...i,q,...iqj->...j", half, jnp.asarray(_GAUSS_W), integrand)
        return jnp.broadcast_to(C_s, total.shape) + jnp.sign(alpha - self.alpha_s)[..., None] * total

    def derivative(self, alpha):
        alpha = jnp.asarray(alpha, dtype=float)
        self._check_concrete(alpha)
        return self._k_at(alpha) * self.base.derivative(alpha)

    def in_range(self, alpha):
        ok = self.base.in_range(alpha)
        if self.alpha_grid is not None:
            alpha = jnp.asarray(alpha)
            ok = ok & (alpha >= self.alpha_grid[0]) & (alpha <= self.alpha_grid[-1])
        return ok


class _AbstractCorrectedQuasiSteady(_QuasiSteadyFamily):
    """Fields shared by the nonlinear and linearised CQS: those of the QS family plus ``phase_lag``
    (3,) n_j in s, acting on the wind rate ẇ in the vertical gust w + n_j ẇ (K17 eq. 20).  Memoryless:
    no internal state."""

    phase_lag: Float[Array, " 3"]
    uses_acceleration: ClassVar[bool] = False

    def __init__(self, coefficients, B, rho=1.225, alpha0=0.0, aero_centre=(0.0, 0.0, 0.0), phase_lag=(0.0, 0.0, 0.0)):
        super().__init__(coefficients, B, rho=rho, alpha0=alpha0, aero_centre=aero_centre)
        self.phase_lag = jnp.broadcast_to(jnp.asarray(phase_lag, dtype=float), (3,))

    def __check_init__(self):
        check_finite("phase_lag", self.phase_lag, f"{type(self).__name__}.")

    def _phase_lag(self):
        return self.phase_lag


class CorrectedQuasiSteady(_AbstractCorrectedQuasiSteady):
    """Nonlinear CQS force model (module docstring; K17 eqs. 9–11 and 20–21): the QS forces of K17
    eqs. 2–5 with the corrected coefficients (``coefficients`` should be a
    :class:`CorrectedStaticCoefficients`; any static coefficients are accepted: K* = 1), aerodynamic
    centres ``aero_centre`` m_j and phase-lag times ``phase_lag`` n_j (s).  With plain static
    coefficients this is also the LF model of D13 (eqs. 7–10)."""

    def forces(self, state, t, kin: Kinematics, wind: WindSample):
        return self._nonlinear(kin, wind, moving=True)

    def valid(self, state, t, kin, wind):
        return self._valid(kin, wind, moving=True)


class LinearCorrectedQuasiSteady(_AbstractCorrectedQuasiSteady, AbstractLinearForceModel):
    """Linearised CQS: the tangent of :class:`CorrectedQuasiSteady` about α0 (LQS form, K17 eq. 6, with
    slopes K*_j C_j′, centres m_j and the phase-lag term n_j ẇ); exactly linear, realisation in closed
    form (:meth:`state_space`, the phase lag in ``buffeting_rate``)."""

    def forces(self, state, t, kin: Kinematics, wind: WindSample):
        return self._linear(kin, wind, moving=True)

    def state_space(self, U) -> SectionStateSpace:
        return self._linear_state_space(U, moving=True)


def corrected_quasi_steady(coefficients: AbstractStaticCoefficients, fd, K, B, rho=1.225, alpha0=0.0, *,
                           linear: bool = True, chi_w=None, U=None, fd_grid=None, alpha_grid=None):
    """CQS model from the FDs at the reduced frequency of interest ``K`` (K17 eqs. 9–11, 20–21).

    K*_j by eq. 10 and aerodynamic centres m_j by eq. 11 from the scanlan-up ``fd`` (3, 6) at ``K`` and
    α0; ``K`` is e.g. that of (f_h + f_α)/2 or of f_α at the speed considered (K17 Table 1's two CQS
    variants).  ``chi_w`` (3,) complex w-admittances at K with the mean speed ``U`` add the phase-lag
    times n_j (eq. 21).  ``fd_grid`` (n, 3, 6) FDs at K measured at the angles ``alpha_grid`` (n,) make K*
    α-dependent (eq. 9 with K*(α)).  ``linear=True`` (default) returns the linearised CQS
    (:class:`LinearCorrectedQuasiSteady`, an LQS with slopes K*_j C_j′ and centres m_j), ``linear=False``
    the nonlinear :class:`CorrectedQuasiSteady`.
    """
    fd = jnp.asarray(fd)
    if fd.shape != (3, 6):
        raise ValueError(f"corrected_quasi_steady: fd must be the (3, 6) FDs at K, got shape {fd.shape}")
    check_positive("K", K, "corrected_quasi_steady.")
    a0 = jnp.asarray(alpha0, dtype=float)
    if fd_grid is None:
        corrected = CorrectedStaticCoefficients.from_derivatives(coefficients, a0, fd, K)
    else:
        corrected = CorrectedStaticCoefficients.from_derivatives(coefficients, a0, fd_grid, K, alpha_grid)
    m, n = centres_and_lags(coefficients, fd, K, B, a0, chi_w, U, "corrected_quasi_steady")
    cls = LinearCorrectedQuasiSteady if linear else CorrectedQuasiSteady
    return cls(corrected, B, rho, alpha0=a0, aero_centre=m, phase_lag=n)


def centres_and_lags(coefficients, fd, K, B, alpha0, chi_w=None, U=None, where="centres_and_lags"):
    """(m_j (3,), n_j (3,) s) of the (corrected) QS models: aerodynamic centres from the scanlan-up FDs
    ``fd`` (3, 6) at ``K`` (K17 eq. 11) and phase-lag times from the w-admittances ``chi_w`` (3,) at K and
    the mean speed ``U`` (K17 eq. 21; zero without ``chi_w``)."""
    m = aerodynamic_centres(jnp.asarray(fd, dtype=float), K, coefficients(jnp.asarray(alpha0, dtype=float)))
    if chi_w is None:
        return m, jnp.zeros(3)
    if U is None:
        raise ValueError(f"{where}: chi_w needs the mean speed U")
    return m, phase_lag_coefficient(jnp.asarray(chi_w), K, U, B)


class ModifiedQuasiSteady(AbstractLinearForceModel):
    """MQS (K17 eq. 12): F_se = ½ρU² S [S̄ q̂ + D̄ (B/U) q̂̇] with frequency-independent matrices
    (S̄, D̄) = K-independent K²(S_FD, K⁻¹ D_FD)... stored as ``stiffness`` (3, 3) and ``damping`` (3, 3),
    dimensionless on q̂ = (y/B, z/B, θ).  Self-excited forces only: add static and buffeting forces
    with :func:`jaxaero.forces.base.sum_of_forces` (e.g. with an LST model, as K17 does).  Realisation
    (:meth:`state_space`): K_a = ½ρU² S S̄ T, C_a = ½ρUB S D̄ T (S = diag(B, B, B²), T = diag(1/B, 1/B, 1)),
    no lags, no static or buffeting part."""

    stiffness: Float[Array, "3 3"]
    damping: Float[Array, "3 3"]
    B: Float[Array, ""]
    rho: Float[Array, ""]
    uses_acceleration: ClassVar[bool] = False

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

    def forces(self, state, t, kin: Kinematics, wind: WindSample):
        T = jnp.stack([1 / self.B, 1 / self.B, jnp.ones_like(self.B)])
        S = jnp.stack([self.B, self.B, self.B**2])
        U = jnp.asarray(wind.U)[..., None]
        Tq, Tqd = jnp.broadcast_to(T, kin.q.shape), jnp.broadcast_to(T, kin.qdot.shape)  # explicit (3,) -> (..., 3)
        Fh = jnp.einsum("ij,...j->...i", self.stiffness, kin.q * Tq) + (self.B / U) * jnp.einsum(
            "ij,...j->...i", self.damping, kin.qdot * Tqd
        )
        return 0.5 * self.rho * U**2 * jnp.broadcast_to(S, Fh.shape) * Fh

    def state_space(self, U) -> SectionStateSpace:
        U = jnp.asarray(U, dtype=float)
        T = jnp.stack([1 / self.B, 1 / self.B, jnp.ones_like(self.B)])
        S = jnp.stack([self.B, self.B, self.B**2])
        K = 0.5 * self.rho * U**2 * S[:, None] * self.stiffness * T[None, :]
        C = 0.5 * self.rho * U * self.B * S[:, None] * self.damping * T[None, :]
        return SectionStateSpace(jnp.zeros(3, K.dtype), K, C)

    def rfa(self):
        """The equivalent (lag-free) Roger RFA A1 = stiffness, A2 = damping, A3 = 0 (kept for the flutter
        module until it consumes :meth:`state_space`)."""
        A = jnp.stack([self.stiffness, self.damping, jnp.zeros((3, 3))])
        return RationalFunctionApproximation(A, jnp.zeros((0,)))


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
