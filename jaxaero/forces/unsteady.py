"""Linear unsteady (LU) force model: self-excited forces through Roger RFA lag states, buffeting forces
through admittance RFA states or by the FFT method (K17 §2.3, eqs. 7–8 and 16; M25 eqs. 5–8, 22–27).

Self-excited part (:mod:`jaxaero.aero.rational`): with q̂ = (y/B, z/B, θ), S = diag(B, B, B²),

    F_se = ½ρU² S [A1 q̂ + (B/U) A2 q̂̇ + (B/U)² A3 q̂̈ + Σ_n A_{n+3} x_n],   ẋ_n = q̂̇ − (U/B) d_n x_n.

Buffeting part (K17 eq. 8, LQS buffeting matrix Bw at α0 in the signs of :mod:`.quasi_steady`)::

    Bw = ½ρU B [[2C_D, 0, C_D′ − C_L], [2C_L, 0, C_L′ + C_D], [2B C_M, 0, B C_M′]]   (columns u, v, w)

filtered by the admittance χ_jc:

* ``admittance=AdmittanceRFA`` — states ż_{n,c} = (U/B) e_n (c − z_{n,c}) per wind component, and
  F_b,j = Σ_c Bw_jc [C0_jc c + Σ_n C_{n,jc} (c − z_{n,c})];
* ``precomputed=PrecomputedBuffeting`` — the FFT method (K17 eq. 16): F_b(t) for a given wind record
  computed once by :func:`fft_buffeting_forces`, read at the time t the simulator passes in (protocol v2;
  the model has no clock of its own) and linearly interpolated.  The wind samples then only supply U.

Static part: ½ρU²(B C_D, B C_L, B² C_M) at α0 when ``coefficients`` are given.

The motion-independent parts are linear in (u, w), so the model is exactly linear; its realisation
(:meth:`LinearUnsteady.state_space`, a :class:`~jaxaero.forces.base.SectionStateSpace`) has
K_a = ½ρU² S A1 T, C_a = ½ρUB S A2 T, M_a = ½ρB² S A3 T, lag rates λ_n = (U/B) d_n and outputs
E_n = ½ρU² S A_{n+3} T on the lag states ξ_n = T⁻¹ x_n (ξ̇_n = q̇ − λ_n ξ_n), the matrices that
:class:`jaxaero.flutter.RationalSystem` assembles.
The coupled simulator hands ``forces`` the previous RK stage's acceleration (the A3 added-mass term).

The time-domain MBM and CMBM force models (K17 §2.4) are built by
:func:`jaxaero.flutter.mode_by_mode` and :func:`jaxaero.flutter.complex_mode_by_mode` (they need the
flutter analysis, which sits above the force models).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._validate import check_finite, check_positive
from ..aero.rational import AdmittanceRFA, RationalFunctionApproximation
from ..aero.static import AbstractStaticCoefficients
from ..conventions import reduced_frequency
from .base import AbstractLinearForceModel, Kinematics, SectionStateSpace, WindSample

__all__ = [
    "LinearUnsteady",
    "PrecomputedBuffeting",
    "buffeting_matrix",
    "fft_buffeting_forces",
]


def buffeting_matrix(coefficients: AbstractStaticCoefficients, alpha0, U, B, rho) -> Array:
    """Quasi-steady buffeting matrix Bw (3, 3) [N/m per m/s], rows (D, L, M), columns (u, v, w)."""
    C = coefficients(jnp.asarray(alpha0, dtype=float))
    dC = coefficients.derivative(jnp.asarray(alpha0, dtype=float))
    q = 0.5 * rho * U * B
    z = jnp.zeros_like(C[0])
    M = jnp.stack(
        [
            jnp.stack([2 * C[0], z, dC[0] - C[1]]),
            jnp.stack([2 * C[1], z, dC[1] + C[0]]),
            B * jnp.stack([2 * C[2], z, dC[2]]),
        ]
    )
    q, M = jnp.broadcast_arrays(q, M)  # explicit: a batched U (..., 1, 1) against (3, 3)
    return q * M


class PrecomputedBuffeting(eqx.Module):
    """Buffeting forces sampled at t_k = k·dt (k = 0 … n−1): ``F`` (n, 3) or (n, nodes, 3) in N/m."""

    dt: float = eqx.field(static=True)
    F: Float[Array, "n ... 3"] = eqx.field(converter=jnp.asarray)

    def __check_init__(self):
        check_positive("dt", self.dt, "PrecomputedBuffeting.")
        if self.F.ndim < 2 or self.F.shape[-1] != 3 or self.F.shape[0] < 2:
            raise ValueError(f"PrecomputedBuffeting.F: expected shape (n >= 2, ..., 3), got {tuple(self.F.shape)}")
        check_finite("F", self.F, "PrecomputedBuffeting.")

    def __call__(self, t):
        n = self.F.shape[0]
        s = jnp.clip(t / self.dt, 0.0, n - 1.0)
        i = jnp.clip(jnp.floor(s).astype(int), 0, n - 2)
        a = s - i
        return (1 - a) * self.F[i] + a * self.F[i + 1]


def fft_buffeting_forces(
    u,
    w,
    dt: float,
    U: float,
    B: float,
    Bw,
    admittance,
    *,
    pad: bool = True,
    hermitian_tol: float = 1e-8,
    causality_tol: float | None = None,
) -> Array:
    """Buffeting forces by the FFT method (K17 eq. 16): F_b,j(t) = IFFT[Σ_c Bw_jc χ_jc(iωB/U) ĉ(ω)].

    Args:
        u, w: (n,) wind fluctuation records (m/s) at t_k = k·dt (v is not used by K17 eq. 8).
        dt: sample interval (s); U: mean speed (m/s); B: chord (m); Bw: (3, 3) buffeting matrix
            (:func:`buffeting_matrix`).
        admittance: callable ``p -> (..., 3, 3)`` complex χ at ``p = iK`` (e.g. an
            :class:`~jaxaero.aero.rational.AdmittanceRFA`), evaluated on the non-negative FFT frequencies
            and on their negatives: χ(−iK) must equal conj χ(iK) (Hermitian symmetry, real forces) and
            χ(0) must be real, else ValueError.
        pad: zero-pad to the next power of two ≥ 2n (linear, not circular, convolution of the
            non-periodic record).
        causality_tol: if given, the impulse response of each χ_jc on the padded grid must carry at most
            this fraction of its energy at negative times (ValueError otherwise).

    Returns:
        (n, 3) forces (D, L, M) in N/m.
    """
    u = np.asarray(u, dtype=float)
    w = np.asarray(w, dtype=float)
    if u.ndim != 1 or u.shape != w.shape or u.size < 2:
        raise ValueError(f"fft_buffeting_forces: u and w must be equal 1-D records, got {u.shape}, {w.shape}")
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(w))):
        raise ValueError("fft_buffeting_forces: u or w contains non-finite values")
    n = u.size
    m = int(2 ** np.ceil(np.log2(2 * n))) if pad else n
    omega = 2 * np.pi * np.fft.rfftfreq(m, dt)
    p = 1j * np.asarray(reduced_frequency(omega, U, B))
    chi = np.asarray(admittance(jnp.asarray(p)))
    chi_neg = np.asarray(admittance(jnp.asarray(-p)))
    if chi.shape != p.shape + (3, 3):
        raise ValueError(f"fft_buffeting_forces: admittance must return (..., 3, 3), got {chi.shape}")
    err = np.max(np.abs(chi_neg - np.conj(chi)))
    if not np.isfinite(err) or err > hermitian_tol * max(1.0, np.max(np.abs(chi))):
        raise ValueError(
            f"fft_buffeting_forces: admittance violates Hermitian "
            f"symmetry χ(−iK) = conj χ(iK) (max error {err:.3g})"
        )
    if np.max(np.abs(chi[0].imag)) > hermitian_tol:
        raise ValueError(f"fft_buffeting_forces: admittance at K = 0 must be real, got {chi[0]}")
    if causality_tol is not None:
        h = np.fft.irfft(chi, n=m, axis=0)  # (m, 3, 3) impulse responses
        e_tot = np.sum(h**2, axis=0)
        e_neg = np.sum(h[m // 2:] ** 2, axis=0)
        frac = np.max(np.where(e_tot > 0, e_neg / np.where(e_tot > 0, e_tot, 1), 0))
        if frac > causality_tol:
            raise ValueError(
                f"fft_buffeting_forces: admittance is not causal "
                f"(negative-time energy fraction {frac:.3g})"
            )
    Uh = np.fft.rfft(u, n=m)
    Wh = np.fft.rfft(w, n=m)
    Bw = np.asarray(Bw)
    Fh = Bw[None, :, 0] * chi[:, :, 0] * Uh[:, None] + Bw[None, :, 2] * chi[:, :, 2] * Wh[:, None]
    return jnp.asarray(np.fft.irfft(Fh, n=m, axis=0)[:n])


class LinearUnsteady(AbstractLinearForceModel):
    """LU model (module docstring).

    Fields:
        rfa: self-excited Roger RFA (dimensionless, :class:`RationalFunctionApproximation`).
        B: chord (m); rho: air density (kg/m³).
        coefficients: static coefficients for the static and buffeting forces (None: self-excited only).
        alpha0: mean incidence (rad) at which the coefficients are evaluated.
        admittance: :class:`AdmittanceRFA` of the buffeting forces (None: unit admittance).
        precomputed: :class:`PrecomputedBuffeting` (FFT route); when given, replaces the wind-driven
            buffeting (then ``admittance`` must be None).
    """

    rfa: RationalFunctionApproximation
    B: Float[Array, ""]
    rho: Float[Array, ""]
    coefficients: AbstractStaticCoefficients | None
    alpha0: Float[Array, ""]
    admittance: AdmittanceRFA | None
    precomputed: PrecomputedBuffeting | None

    def __init__(self, rfa, B, rho=1.225, coefficients=None, alpha0=0.0, admittance=None, precomputed=None):
        self.rfa = rfa
        self.B = jnp.asarray(B, dtype=float)
        self.rho = jnp.asarray(rho, dtype=float)
        self.coefficients = coefficients
        self.alpha0 = jnp.asarray(alpha0, dtype=float)
        self.admittance = admittance
        self.precomputed = precomputed

    def __check_init__(self):
        where = "LinearUnsteady."
        if not isinstance(self.rfa, RationalFunctionApproximation):
            raise ValueError(f"{where}rfa must be a RationalFunctionApproximation, got {type(self.rfa).__name__}")
        check_positive("B", self.B, where)
        check_positive("rho", self.rho, where)
        check_finite("alpha0", self.alpha0, where)
        if self.coefficients is not None and not isinstance(self.coefficients, AbstractStaticCoefficients):
            raise ValueError(f"{where}coefficients must be AbstractStaticCoefficients or None")
        if self.admittance is not None and not isinstance(self.admittance, AdmittanceRFA):
            raise ValueError(
                f"{where}admittance must be an AdmittanceRFA "
                f"or None, got {type(self.admittance).__name__}"
            )
        if self.admittance is not None and self.precomputed is not None:
            raise ValueError(f"{where}give either admittance (RFA states) or precomputed (FFT), not both")
        if self.admittance is not None and self.coefficients is None:
            raise ValueError(f"{where}admittance needs coefficients (the buffeting matrix)")

    # -- state -------------------------------------------------------------------------------------
    def init(self, kin: Kinematics, wind: WindSample):
        lead = kin.q.shape[:-1]
        dtype = kin.q.dtype
        st = {"x": jnp.zeros(lead + (self.rfa.n_lags, 3), dtype)}
        if self.admittance is not None:
            c = jnp.stack([wind.u, wind.v, wind.w], axis=-1) * jnp.ones(lead + (3,), dtype)
            # start on the wind's current value (no start-up transient of the filters)
            st["z"] = jnp.broadcast_to(c[..., None, :], lead + (self.admittance.n_lags, 3))
        return st

    def _scales(self):
        one = jnp.ones_like(self.B)
        S = jnp.stack([self.B, self.B, self.B**2])
        T = jnp.stack([1 / self.B, 1 / self.B, one])
        return S, T

    def state_derivative(self, state, t, kin: Kinematics, wind: WindSample):
        _, T = self._scales()
        U = jnp.asarray(wind.U)[..., None, None]
        Tq = jnp.broadcast_to(T, kin.qdot.shape)  # explicit (3,) -> (..., 3), as below for the lag rates
        x = state["x"]
        out = {"x": (kin.qdot * Tq)[..., None, :] - (U / self.B) * jnp.broadcast_to(self.rfa.d[:, None], x.shape) * x}
        if "z" in state:
            z = state["z"]
            c = jnp.stack([wind.u, wind.v, wind.w], axis=-1)[..., None, :]
            out["z"] = (U / self.B) * jnp.broadcast_to(self.admittance.e[:, None], z.shape) * (c - z)
        return out

    def self_excited(self, state, t, kin: Kinematics, wind: WindSample):
        S, T = self._scales()
        U = jnp.asarray(wind.U)[..., None]
        A = self.rfa.A
        mv = lambda M, v: jnp.einsum("ij,...j->...i", M, v)
        Tb = jnp.broadcast_to(T, kin.q.shape)  # explicit (3,) -> (..., 3)
        # ½ρU² [A1 q + (B/U) A2 q̇ + (B/U)² A3 q̈ + Σ A x] with U multiplied in, not divided out: still air
        # (U = 0, documented as valid) gives the finite added-mass term ½ρB² A3 q̈, not 0·inf = NaN
        Fh = (
            U**2 * mv(A[0], kin.q * Tb)
            + (self.B * U) * mv(A[1], kin.qdot * Tb)
            + self.B**2 * mv(A[2], kin.qddot * Tb)
            + U**2 * jnp.einsum("nij,...nj->...i", A[3:], state["x"])
        )
        return 0.5 * self.rho * jnp.broadcast_to(S, Fh.shape) * Fh

    def buffeting(self, state, t, kin: Kinematics, wind: WindSample):
        if self.precomputed is not None:
            return jnp.broadcast_to(self.precomputed(t), kin.q.shape)
        if self.coefficients is None:
            return jnp.zeros_like(kin.q)
        U = jnp.asarray(wind.U)
        Bw = buffeting_matrix(self.coefficients, self.alpha0, U[..., None, None], self.B, self.rho)
        c = jnp.stack([wind.u, wind.v, wind.w], axis=-1) * jnp.ones_like(kin.q)
        if self.admittance is None:
            return jnp.einsum("...jc,...c->...j", Bw, c)
        ad = self.admittance
        eff = ad.C[0] * c[..., None, :] + jnp.einsum("njc,...nc->...jc", ad.C[1:], c[..., None, :] - state["z"])
        return jnp.sum(Bw * eff, axis=-1)

    def static(self, wind: WindSample, shape):
        if self.coefficients is None:
            return jnp.zeros(shape)
        S, _ = self._scales()
        C = self.coefficients(self.alpha0)
        U2, S, C, one = jnp.broadcast_arrays(jnp.asarray(wind.U)[..., None] ** 2, S, C, jnp.ones(shape))  # explicit
        return 0.5 * self.rho * U2 * S * C * one

    def forces(self, state, t, kin: Kinematics, wind: WindSample):
        return (self.self_excited(state, t, kin, wind) + self.buffeting(state, t, kin, wind)
                + self.static(wind, kin.q.shape))

    # -- linear structure --------------------------------------------------------------------------
    def transfer(self, K) -> Array:
        """Dimensionless self-excited transfer Q(iK) (K.shape + (3, 3)) of the realisation."""
        return self.rfa(1j * jnp.asarray(K, dtype=float))

    def state_space(self, U) -> SectionStateSpace:
        """Realisation at mean speed ``U`` (module docstring).  ``static`` and ``buffeting`` (the
        quasi-steady B_w) are those of ``coefficients`` (zero without); an ``admittance`` RFA or
        ``precomputed`` FFT forces are not part of it (the frequency-domain admittance is applied
        separately)."""
        U = jnp.asarray(U, dtype=float)
        S, T = self._scales()
        A = S[None, :, None] * self.rfa.A * T[None, None, :]
        q = 0.5 * self.rho
        K, C, M = q * U**2 * A[0], q * U * self.B * A[1], q * self.B**2 * A[2]
        E = q * U**2 * A[3:]
        lam = (U / self.B) * self.rfa.d
        if self.coefficients is None:
            F0, Bw = jnp.zeros(3, K.dtype), jnp.zeros((3, 3), K.dtype)
        else:
            F0 = q * U**2 * S * self.coefficients(self.alpha0)
            Bw = buffeting_matrix(self.coefficients, self.alpha0, U, self.B, self.rho)
        return SectionStateSpace(F0, K, C, M, lam, E, Bw)

    def lag_states(self, state):
        """The realisation's lag states ξ_n = T⁻¹ x_n (..., N, 3) (units of q) of a model state."""
        _, T = self._scales()
        x = state["x"]
        return x / jnp.broadcast_to(T, x.shape)
