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
  computed once by :func:`fft_buffeting_forces`, read at the model's clock state (dt/dt = 1, integrated
  exactly by RK4) and linearly interpolated.  The wind samples then only supply U.

Static part: ½ρU²(B C_D, B C_L, B² C_M) at α0 when ``coefficients`` are given.

The motion-independent parts are linear in (u, w), so the model is exactly linear; its state-space
matrices (:meth:`LinearUnsteady.flutter_system`) are those of :class:`jaxaero.flutter.RationalSystem`.
The coupled simulator hands ``forces`` the previous RK stage's acceleration (the A3 added-mass term).

Time-domain MBM (K17 §2.4): :func:`mode_by_mode` — for a section whose DOFs are its modes, the forces
due to DOF j's motion use the FDs frozen at that DOF's still-air frequency, K_j = 2π f_j B/U (a
column-wise secant MQS, :class:`~jaxaero.forces.corrected.ModifiedQuasiSteady`); ``coupled=False``
keeps only the diagonal (each mode its own self-excited force).  Time-domain CMBM (in-wind frequency
iteration) is not implemented; see :func:`jaxaero.flutter.cmbm_flutter` for its flutter analysis.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._validate import check_finite, check_positive
from ..aero.rational import AdmittanceRFA, RationalFunctionApproximation
from ..aero.static import AbstractStaticCoefficients
from .base import AbstractForceModel, Kinematics, WindSample

__all__ = [
    "LinearUnsteady",
    "PrecomputedBuffeting",
    "buffeting_matrix",
    "fft_buffeting_forces",
    "mode_by_mode",
]


def buffeting_matrix(coefficients: AbstractStaticCoefficients, alpha0, U, B, rho) -> Array:
    """Quasi-steady buffeting matrix Bw (3, 3) [N/m per m/s], rows (D, L, M), columns (u, v, w)."""
    C = coefficients(jnp.asarray(alpha0, dtype=float))
    dC = coefficients.derivative(jnp.asarray(alpha0, dtype=float))
    q = 0.5 * rho * U * B
    z = jnp.zeros_like(C[0])
    return q * jnp.stack(
        [
            jnp.stack([2 * C[0], z, dC[0] - C[1]]),
            jnp.stack([2 * C[1], z, dC[1] + C[0]]),
            B * jnp.stack([2 * C[2], z, dC[2]]),
        ]
    )


class PrecomputedBuffeting(eqx.Module):
    """Buffeting forces sampled at t_k = k·dt (k = 0 … n−1): ``F`` (n, 3) or (n, nodes, 3) in N/m."""

    dt: float = eqx.field(static=True)
    F: Float[Array, "n ... 3"]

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
    p = 1j * omega * B / U
    chi = np.asarray(admittance(jnp.asarray(p)))
    chi_neg = np.asarray(admittance(jnp.asarray(-p)))
    if chi.shape != p.shape + (3, 3):
        raise ValueError(f"fft_buffeting_forces: admittance must return (..., 3, 3), got {chi.shape}")
    err = np.max(np.abs(chi_neg - np.conj(chi)))
    if not np.isfinite(err) or err > hermitian_tol * max(1.0, np.max(np.abs(chi))):
        raise ValueError(f"fft_buffeting_forces: admittance violates Hermitian symmetry χ(−iK) = conj χ(iK) (max error {err:.3g})")
    if np.max(np.abs(chi[0].imag)) > hermitian_tol:
        raise ValueError(f"fft_buffeting_forces: admittance at K = 0 must be real, got {chi[0]}")
    if causality_tol is not None:
        h = np.fft.irfft(chi, n=m, axis=0)  # (m, 3, 3) impulse responses
        e_tot = np.sum(h**2, axis=0)
        e_neg = np.sum(h[m // 2:] ** 2, axis=0)
        frac = np.max(np.where(e_tot > 0, e_neg / np.where(e_tot > 0, e_tot, 1), 0))
        if frac > causality_tol:
            raise ValueError(f"fft_buffeting_forces: admittance is not causal (negative-time energy fraction {frac:.3g})")
    Uh = np.fft.rfft(u, n=m)
    Wh = np.fft.rfft(w, n=m)
    Bw = np.asarray(Bw)
    Fh = Bw[None, :, 0] * chi[:, :, 0] * Uh[:, None] + Bw[None, :, 2] * chi[:, :, 2] * Wh[:, None]
    return jnp.asarray(np.fft.irfft(Fh, n=m, axis=0)[:n])


class LinearUnsteady(AbstractForceModel):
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
            raise ValueError(f"{where}admittance must be an AdmittanceRFA or None, got {type(self.admittance).__name__}")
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
        if self.precomputed is not None:
            st["t"] = jnp.zeros((), dtype)
        return st

    def _scales(self):
        one = jnp.ones_like(self.B)
        S = jnp.stack([self.B, self.B, self.B**2])
        T = jnp.stack([1 / self.B, 1 / self.B, one])
        return S, T

    def state_derivative(self, state, kin: Kinematics, wind: WindSample):
        _, T = self._scales()
        U = jnp.asarray(wind.U)[..., None, None]
        out = {"x": (kin.qdot * T)[..., None, :] - (U / self.B) * self.rfa.d[:, None] * state["x"]}
        if "z" in state:
            c = jnp.stack([wind.u, wind.v, wind.w], axis=-1)[..., None, :]
            out["z"] = (U / self.B) * self.admittance.e[:, None] * (c - state["z"])
        if "t" in state:
            out["t"] = jnp.ones_like(state["t"])
        return out

    def self_excited(self, state, kin: Kinematics, wind: WindSample):
        S, T = self._scales()
        U = jnp.asarray(wind.U)[..., None]
        A = self.rfa.A
        mv = lambda M, v: jnp.einsum("ij,...j->...i", M, v)  # noqa: E731
        Fh = (
            mv(A[0], kin.q * T)
            + (self.B / U) * mv(A[1], kin.qdot * T)
            + (self.B / U) ** 2 * mv(A[2], kin.qddot * T)
            + jnp.einsum("nij,...nj->...i", A[3:], state["x"])
        )
        return 0.5 * self.rho * U**2 * S * Fh

    def buffeting(self, state, kin: Kinematics, wind: WindSample):
        if "t" in state:
            return jnp.broadcast_to(self.precomputed(state["t"]), kin.q.shape)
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
        return 0.5 * self.rho * jnp.asarray(wind.U)[..., None] ** 2 * S * C * jnp.ones(shape)

    def forces(self, state, kin: Kinematics, wind: WindSample):
        return self.self_excited(state, kin, wind) + self.buffeting(state, kin, wind) + self.static(wind, kin.q.shape)

    # -- linear structure --------------------------------------------------------------------------
    def transfer(self, K) -> Array:
        """Dimensionless self-excited transfer Q(iK) (K.shape + (3, 3)) of the realisation."""
        return self.rfa(1j * jnp.asarray(K, dtype=float))

    def flutter_system(self, structure):
        """The :class:`jaxaero.flutter.RationalSystem` of this model on ``structure`` (same matrices)."""
        from ..flutter import RationalSystem

        return RationalSystem(structure, self.rfa, self.B, self.rho)


def mode_by_mode(derivatives, U, frequency_hz, B, rho=1.225, coupled: bool = False):
    """Time-domain MBM force model at mean speed ``U`` (module docstring): FD columns frozen at
    K_j = 2π f_j B/U for the section DOFs (y, z, θ) with still-air frequencies ``frequency_hz`` (3,)
    (a DOF without a mode: any positive value, its column is unused).  Returns a
    :class:`~jaxaero.forces.corrected.ModifiedQuasiSteady` (its ``rfa()`` gives the flutter system)."""
    from ..aero.rational import fd_to_matrices
    from .corrected import ModifiedQuasiSteady

    f = np.asarray(frequency_hz, dtype=float).reshape(-1)
    if f.shape != (3,) or not np.all(np.isfinite(f)) or np.any(f <= 0):
        raise ValueError(f"mode_by_mode: frequency_hz must be 3 finite values > 0 (y, z, θ), got {frequency_hz}")
    if not float(U) > 0:
        raise ValueError(f"mode_by_mode: U must be > 0, got {U}")
    K = 2 * np.pi * f * float(B) / float(U)
    S, D = (np.asarray(a) for a in fd_to_matrices(derivatives(jnp.asarray(K))))  # (3 K, 3, 3)
    cols = np.arange(3)
    stiff = (K**2)[None, :] * S[cols, :, cols].T  # column j from the FDs at K_j
    damp = K[None, :] * D[cols, :, cols].T
    if not coupled:
        stiff, damp = np.diag(np.diag(stiff)), np.diag(np.diag(damp))
    return ModifiedQuasiSteady(stiff, damp, B, rho)
