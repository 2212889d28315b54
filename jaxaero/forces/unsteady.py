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
keeps only the diagonal (each mode its own self-excited force).

Time-domain CMBM (K17 §2.4, eq. 14): :func:`complex_mode_by_mode` — a frequency-independent linear
self-excited model at mean speed U whose state matrix has, exactly, the complex modes of the
frequency-dependent system: the p-k eigenvalue λ_j and eigenvector ψ_j of every structural mode (each at
its own in-wind frequency, tracked from low speed), assembled as X = Re[Ψ Λ Ψ⁻¹] with the conjugate
pairs.  Because every ψ_j = (φ_j, λ_j φ_j), X is again a second-order (companion) matrix
[[0, I], [−M⁻¹K_s, −M⁻¹C_s]], so it defines modal aerodynamic matrices K_a = K + M X₂₁, C_a = C + M X₂₂
that act like any section force model in the simulator (``method="complex-modes"``, default).  Its
damping crosses zero exactly where the p-k damping does (K17: "the CMBM model has the same complex modal
properties as the full frequency-independent system").  ``method="columns"`` instead freezes column j of
the modal aerodynamic matrix at mode j's in-wind frequency, the assembly of
:func:`jaxaero.flutter.cmbm_flutter` (same eigenvalues as that sweep).
"""

from __future__ import annotations

import equinox as eqx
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
    "complex_mode_by_mode",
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
        mv = lambda M, v: jnp.einsum("ij,...j->...i", M, v)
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


def _section_mqs(structure, Ka, Ca, U, B, rho):
    """The :class:`~jaxaero.forces.corrected.ModifiedQuasiSteady` section model whose modal matrices on
    the one-node ``structure`` are (Ka, Ca): section K = P Ka Pᵀ / w with P = Φ(ΦᵀΦ)⁻¹."""
    from .corrected import ModifiedQuasiSteady

    phi = jnp.asarray(structure.mode_shapes)[0]  # (3, m)
    w = jnp.asarray(structure.weights)[0]
    P = phi @ jnp.linalg.inv(phi.T @ phi)
    Ks, Cs = P @ Ka @ P.T / w, P @ Ca @ P.T / w
    S = jnp.asarray([B, B, B**2])
    T = jnp.asarray([1 / B, 1 / B, 1.0])
    scale = 0.5 * rho * U**2 * S[:, None] * T[None, :]
    return ModifiedQuasiSteady(Ks / scale, Cs * U / (B * scale), B, rho)


def complex_mode_by_mode(system, U, *, method: str = "complex-modes", n_sweep: int = 60, n_iter: int = 8):
    """Time-domain CMBM force model at mean speed ``U`` (m/s) (module docstring; K17 §2.4, eq. 14).

    Args:
        system: a one-node :class:`jaxaero.flutter.DerivativeSystem` (a section: its FDs, structure,
            B, ρ); the complex modes are those of this structure.
        U: mean wind speed (m/s) > 0.
        method: ``"complex-modes"`` (exact complex modal properties, p-k eigenpairs) or ``"columns"``
            (column-wise in-wind frequencies, as :func:`jaxaero.flutter.cmbm_flutter`).
        n_sweep: speeds from U/n_sweep to U along which the modes are tracked (mode identity).
        n_iter: frequency iterations per speed.

    Returns:
        a :class:`~jaxaero.forces.corrected.ModifiedQuasiSteady` (self-excited forces only; add the
        buffeting forces, e.g. by the FFT method, separately), whose ``rfa()`` gives its flutter system.

    Raises ValueError for a multi-node structure, an unknown method, U <= 0, a mode without an
    oscillatory root at U (overdamped, e.g. past divergence) or FDs read outside their table.
    The assembly runs eagerly in NumPy at a concrete U (not jit-able, not differentiable with respect
    to U or the FDs); the returned model itself is an ordinary differentiable force model.
    """
    from ..flutter import (
        DerivativeSystem,
        _table_range,
        mode_wise_aero,
        mode_wise_sweep,
        pk_refine,
        pk_sweep,
    )

    if not isinstance(system, DerivativeSystem):
        raise ValueError(f"complex_mode_by_mode: system must be a DerivativeSystem, got {type(system).__name__}")
    st = system.structure
    if st.n_nodes != 1:
        raise ValueError(f"complex_mode_by_mode: needs a one-node section structure, got {st.n_nodes} nodes")
    if method not in ("complex-modes", "columns"):
        raise ValueError(f"complex_mode_by_mode: method must be 'complex-modes' or 'columns', got {method!r}")
    if not float(U) > 0:
        raise ValueError(f"complex_mode_by_mode: U must be > 0, got {U}")
    Us = jnp.linspace(float(U) / n_sweep, float(U), n_sweep)
    n = st.n_modes
    if method == "columns":
        sw = mode_wise_sweep(system, Us, cmbm=True, n_iter=n_iter, coupled=True)
        lam = np.asarray(sw.eigenvalues[-1])
    else:
        sw = pk_sweep(system, Us, n_iter=n_iter)
        lam, V, res = pk_refine(system, jnp.asarray(float(U)), jnp.imag(sw.eigenvalues[-1]), sw.eigenvectors[-1])
        lam, V, res = np.asarray(lam), np.asarray(V), np.asarray(res)
        if not np.all(res < 1e-6):
            raise ValueError(
                f"complex_mode_by_mode: at U = {float(U)} m/s the p-k iteration of mode(s) {np.flatnonzero(res >= 1e-6).tolist()} "
                f"did not converge (residuals {res}); such a branch usually has no oscillatory p-k root there "
                "(overdamped, e.g. heave close to coupled flutter), and CMBM is undefined for it")
        Kj = float(system.B) * lam.imag / float(U)
        Kmin, Kmax = (float(k) for k in _table_range(system.derivatives))
        if np.any((Kj < Kmin) | (Kj > Kmax)):
            raise ValueError(f"complex_mode_by_mode: at U = {float(U)} m/s the modes' reduced frequencies {Kj} leave the FD table [{Kmin}, {Kmax}]")
    if not np.all(np.isfinite(lam)) or np.any(lam.imag <= 0):
        raise ValueError(f"complex_mode_by_mode: at U = {float(U)} m/s not every mode has an oscillatory root (eigenvalues {lam})")
    if method == "columns":
        Ka, Ca = mode_wise_aero(system, float(U), jnp.asarray(lam.imag), coupled=True)
    else:
        Psi = np.concatenate([V, V.conj()], axis=1)
        if np.linalg.cond(Psi) > 1e10:
            raise ValueError(f"complex_mode_by_mode: the complex modes at U = {float(U)} m/s are (nearly) parallel (cond {np.linalg.cond(Psi):.3g}); CMBM is undefined there")
        X = np.real(Psi @ np.diag(np.concatenate([lam, lam.conj()])) @ np.linalg.inv(Psi))
        Mm, Km, Cm = (np.asarray(a) for a in (st.mass_matrix(), st.stiffness_matrix(), st.damping_matrix()))
        Ka, Ca = Km + Mm @ X[n:, :n], Cm + Mm @ X[n:, n:]
    return _section_mqs(st, jnp.asarray(Ka), jnp.asarray(Ca), float(U), system.B, system.rho)
