"""Flutter derivatives of a 2-DOF (z, θ) section from free-decay (and buffeting) records.

Two routes to the same eight flutter derivatives H1*–H4*, A1*–A4* (scanlan-up,
:mod:`jaxaero.conventions`) per wind speed:

1. **The classical wind-tunnel route** (:func:`itd_flutter_derivatives`, pure NumPy): Ibrahim time-domain
   (ITD) modal identification of the free decay, in the modified form of Sarkar, Jones & Scanlan (1994,
   "MITD"), then the effective stiffness and damping of the section in wind, then the aerodynamic
   matrices by difference with the known still-air ones.
2. **The simulator route** (:func:`simulator_flutter_derivatives`): the frequency-independent
   aerodynamic matrices of a :class:`~jaxaero.forces.corrected.ModifiedQuasiSteady` model fitted to the
   same records by differentiating the coupled simulator
   (:func:`identification.simulator.fit_through_simulator`, initial states fitted).  Any coupled
   record works, buffeting records under a known turbulent wind included (the ITD needs free decay).

Equation of motion (generalised coordinates η = (z, θ) of a section with unit mode shapes, span 1 m;
z up in m, θ nose-up in rad; forces per unit length, lift up, moment nose-up)::

    M η̈ + C η̇ + K η = K_a η + C_a η̇        ⇔        M η̈ + C_e η̇ + K_e η = 0,
    K_e = K − K_a,  C_e = C − C_a,

with (K_a, C_a) the 2 × 2 aerodynamic stiffness and damping in (N/m, N/rad, N·m/m, N·m/rad per unit
length; the damping per m/s or rad/s).

ITD / MITD (Ibrahim & Mikulcik 1977; Sarkar, Jones & Scanlan 1994)
================================================================
The n_d measured displacements x_k = x(k Δt) (n_d = 2) are stacked with ``n_shifts`` time shifts of
``shift`` samples into y_k = (x_k, x_{k+s}, …) of size N = n_d·n_shifts (N ≥ 2·n_modes).  A free decay is
a sum of exponentials, y_k = Σ_j ψ̃_j c_j μ_j^k, so y_{k+L} = A y_k with one transition matrix A
(L = ``lag`` samples).  Least squares over all k (``numpy.linalg.lstsq``, never a normal-equation
inverse): A = Y₂ Y₁⁺.  Its eigenvalues give the continuous ones λ_j = ln μ_j / (L Δt) (damped
frequency ω_j = |Im λ_j|, damping ratio ζ_j = −Re λ_j / |λ_j|) and the first n_d rows of its
eigenvectors the complex mode shapes ψ_j.  When N exceeds the number of modes in the data (noise,
aerodynamic lag modes of a frequency-dependent section) the extra eigenvalues are computational: the
``n_modes`` oscillatory pairs of largest modal amplitude |c_j|·‖ψ_j‖ in the record are kept.

From the two kept pairs (Ψ = [ψ_1 ψ̄_1 ψ_2 ψ̄_2] (2, 4), Λ = diag(λ)) the effective system follows
exactly (MITD step): every pair satisfies (λ² I + λ M⁻¹C_e + M⁻¹K_e) ψ = 0, so

    [M⁻¹K_e  M⁻¹C_e] · [Ψ; ΨΛ] = −ΨΛ²,

a 4 × 4 complex linear system with a real solution (conjugate pairs), then K_a = K − M·(M⁻¹K_e) and
C_a = C − M·(M⁻¹C_e).

Flutter derivatives and the reduced-frequency assignment
=========================================================
With K_j = B ω_j / U (:func:`jaxaero.conventions.reduced_frequency`, ω_j the damped circular frequency
of mode j) and the scanlan-up forms::

    L = ½ρU²B  (K H1 ż/U + K H2 B θ̇/U + K² H3 θ + K² H4 z/B),
    M = ½ρU²B² (K A1 ż/U + K A2 B θ̇/U + K² A3 θ + K² A4 z/B),

**convention**: the derivatives of the forces due to heave (H1, H4, A1, A4: the z column of K_a, C_a)
are given at the reduced frequency K_h of the heave-dominated mode, those due to pitch (H2, H3, A2, A3:
the θ column) at K_α of the pitch-dominated mode (Sarkar et al. 1994; a mode is heave-dominated when
|ψ_z|/B > |ψ_θ|, comparing the dimensionless q̂ = (z/B, θ)).  Then
H4 = K_a[L,z]/(½ρU² K_h²), H1 = C_a[L,z]/(½ρUB K_h), A4 = K_a[M,z]/(½ρU²B K_h²),
A1 = C_a[M,z]/(½ρUB² K_h), H3 = K_a[L,θ]/(½ρU²B K_α²), H2 = C_a[L,θ]/(½ρUB² K_α),
A3 = K_a[M,θ]/(½ρU²B² K_α²), A2 = C_a[M,θ]/(½ρUB³ K_α) — the MQS normalisation
(S̄ = K² S_FD, D̄ = K D_FD, :func:`jaxaero.forces.corrected.mqs_secant`) read column by column.

A frequency-independent (K_a, C_a) reproduces a frequency-dependent section exactly at its own modal
frequencies only, and there at the complex λ_j, not at iω_j: the FDs of a Theodorsen-like section
recovered this way differ from the exact FDs at K_j by terms of order ζ_j and of the modal coupling.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Sequence

import jax.numpy as jnp
import numpy as np

from jaxaero.aero.rational import RationalFlutterDerivatives, matrices_to_fd
from jaxaero.conventions import reduced_frequency
from jaxaero.forces.base import sum_of_forces
from jaxaero.forces.corrected import ModifiedQuasiSteady
from jaxaero.forces.unsteady import LinearUnsteady

from .simulator import ResponseRecord, SimulatorFit, fit_through_simulator
from .transforms import Free

__all__ = [
    "ItdModes",
    "SectionFlutterDerivatives",
    "aero_matrices_from_modes",
    "itd_flutter_derivatives",
    "itd_modes",
    "section_flutter_derivatives",
    "simulator_flutter_derivatives",
    "simulator_rfa_fit",
]

_Z, _T = 0, 1  # positions of z and θ in the 2-DOF generalised coordinates
_MQS_MASK = np.zeros((3, 3), bool)
_MQS_MASK[1:, 1:] = True  # lift/moment rows × z/θ columns of the MQS matrices


# --------------------------------------------------------------------------------------------------
# ITD modal identification (pure NumPy)


@dataclasses.dataclass(frozen=True)
class ItdModes:
    """Modes identified by :func:`itd_modes` (one entry per kept mode, Im λ > 0, in ascending frequency).

    ``eigenvalues`` (n_modes,) complex λ (1/s); ``shapes`` (n_dofs, n_modes) complex mode shapes (units
    of the record's channels, normalised to unit 2-norm); ``amplitudes`` (n_modes,) modal amplitude in
    the record; ``frequency_hz`` damped frequencies |Im λ|/2π; ``damping_ratio`` −Re λ/|λ|;
    ``all_eigenvalues`` every eigenvalue of the identified transition matrix (computational ones too)."""

    eigenvalues: np.ndarray
    shapes: np.ndarray
    amplitudes: np.ndarray
    all_eigenvalues: np.ndarray

    @property
    def frequency_hz(self) -> np.ndarray:
        return np.abs(self.eigenvalues.imag) / (2 * np.pi)

    @property
    def damping_ratio(self) -> np.ndarray:
        return -self.eigenvalues.real / np.abs(self.eigenvalues)


def itd_modes(q, dt: float, n_modes: int = 2, *, n_shifts: int | None = None, shift: int = 1, lag: int = 1,
              discard: int = 0, name: str = "record") -> ItdModes:
    """Ibrahim time-domain identification of the ``n_modes`` oscillatory modes of a free decay.

    Args:
        q: (n, n_dofs) displacement record at t_k = k·dt (any units per channel).
        dt: sample interval (s).
        n_modes: number of oscillatory modes kept (conjugate pairs).
        n_shifts: time-shifted copies stacked per augmented vector (default: ceil(2·n_modes / n_dofs), the
            minimum); more over-sizes the model (noise, unmodelled aerodynamic lag modes).
        shift: samples between the shifted copies; lag: samples between y_k and y_{k+L}.
        discard: leading samples left out (start-up transient).
        name: record name for error messages.

    Returns:
        :class:`ItdModes`.  Pure NumPy (module docstring for the equations).
    """
    where = f"itd_modes({name!r})"
    x = np.asarray(q, dtype=float)
    if x.ndim != 2 or x.shape[1] < 1:
        raise ValueError(f"{where}.q: expected shape (n, n_dofs), got {x.shape}")
    if not np.all(np.isfinite(x)):
        idx = tuple(int(i) for i in np.argwhere(~np.isfinite(x))[0])
        raise ValueError(f"{where}.q: non-finite value at index {idx}")
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"{where}.dt: must be a finite float > 0, got {dt!r}")
    for label, v, lo in (("n_modes", n_modes, 1), ("shift", shift, 1), ("lag", lag, 1), ("discard", discard, 0)):
        if not (isinstance(v, (int, np.integer)) and v >= lo):
            raise ValueError(f"{where}.{label}: must be an int >= {lo}, got {v!r}")
    n_d = x.shape[1]
    n_sh = int(np.ceil(2 * n_modes / n_d)) if n_shifts is None else n_shifts
    if not (isinstance(n_sh, (int, np.integer)) and n_sh * n_d >= 2 * n_modes):
        raise ValueError(f"{where}.n_shifts: need n_shifts·n_dofs >= 2·n_modes = {2 * n_modes}, got {n_shifts!r}")
    x = x[discard:]
    n_cols = x.shape[0] - (n_sh - 1) * shift - lag
    if n_cols < 2 * n_sh * n_d:
        raise ValueError(f"{where}.q: {x.shape[0]} samples after discard are too few for "
                         f"{n_sh} shifts of {shift} and lag {lag} (need {2 * n_sh * n_d + (n_sh - 1) * shift + lag})")
    Y = np.concatenate([x[i * shift : i * shift + n_cols + lag] for i in range(n_sh)], axis=1)  # (n_cols+lag, N)
    Y1, Y2 = Y[:n_cols], Y[lag : lag + n_cols]
    # y_{k+L}ᵀ = y_kᵀ Aᵀ for every k: least squares for Aᵀ
    At, *_ = np.linalg.lstsq(Y1, Y2, rcond=None)
    mu, V = np.linalg.eig(At.T)
    lam = np.log(mu.astype(complex)) / (lag * dt)
    # modal amplitudes: least-squares modal coordinates of the augmented record, y_k = V (c ⊙ μ^k)
    c, *_ = np.linalg.lstsq(V, Y1[0].astype(complex), rcond=None)
    amp = np.abs(c) * np.linalg.norm(V[:n_d], axis=0)
    osc = np.flatnonzero(lam.imag > 1e-9 * np.max(np.abs(lam)))
    if osc.size < n_modes:
        raise ValueError(f"{where}: found {osc.size} oscillatory modes, asked for {n_modes}")
    keep = osc[np.argsort(-amp[osc])[:n_modes]]
    keep = keep[np.argsort(lam[keep].imag)]
    shapes = V[:n_d, keep]
    shapes = shapes / np.linalg.norm(shapes, axis=0)
    return ItdModes(lam[keep], shapes, amp[keep], lam)


def aero_matrices_from_modes(modes: ItdModes, M, C, K):
    """(K_a, C_a) (2, 2) of a 2-DOF section from its two identified modes in wind and the still-air
    M, C, K (2, 2) (MITD step, module docstring).  Pure NumPy."""
    M, C, K = (np.asarray(a, dtype=float) for a in (M, C, K))
    if modes.eigenvalues.shape != (2,) or modes.shapes.shape != (2, 2):
        raise ValueError(f"aero_matrices_from_modes: need 2 modes of a 2-DOF record, got eigenvalues "
                         f"{modes.eigenvalues.shape} and shapes {modes.shapes.shape}")
    for label, a in (("M", M), ("C", C), ("K", K)):
        if a.shape != (2, 2) or not np.all(np.isfinite(a)):
            raise ValueError(f"aero_matrices_from_modes.{label}: expected a finite (2, 2) matrix, got {a.shape}")
    lam = np.concatenate([modes.eigenvalues, modes.eigenvalues.conj()])
    Psi = np.concatenate([modes.shapes, modes.shapes.conj()], axis=1)  # (2, 4)
    lhs = np.concatenate([Psi, Psi * lam], axis=0)  # (4, 4)
    # X lhs = −Ψ Λ²  ⇔  lhsᵀ Xᵀ = −(Ψ Λ²)ᵀ
    X = np.linalg.solve(lhs.T, -(Psi * lam**2).T).T
    if np.max(np.abs(X.imag)) > 1e-6 * np.max(np.abs(X)):
        raise ValueError("aero_matrices_from_modes: identified modes are not conjugate-consistent "
                         f"(imaginary part {np.max(np.abs(X.imag)):.3g} of the effective matrices)")
    Kt, Ct = X.real[:, :2], X.real[:, 2:]
    return K - M @ Kt, C - M @ Ct


# --------------------------------------------------------------------------------------------------
# Flutter derivatives of the 2 × 2 aerodynamic matrices


@dataclasses.dataclass(frozen=True)
class SectionFlutterDerivatives:
    """FDs of a 2-DOF section at one wind speed (module docstring for the K assignment).

    ``U`` (m/s); ``fd`` (3, 6) scanlan-up (drag row and indices 5, 6 zero: not identified by a 2-DOF
    (z, θ) record); ``fd_std`` (3, 6) standard deviations (simulator route; NaN for the ITD, which has no
    error model), at fixed K; ``K`` (2,) = (K_h, K_α) reduced frequencies of the heave- and
    pitch-dominated modes; ``frequency_hz``/``damping_ratio`` (2,) of those modes (heave, pitch);
    ``aero_stiffness``/``aero_damping`` (2, 2) K_a, C_a in (z, θ) coordinates; ``method`` "itd" or
    "simulator"; ``details`` the :class:`ItdModes` or the :class:`~identification.simulator.SimulatorFit`."""

    U: float
    fd: np.ndarray
    fd_std: np.ndarray
    K: np.ndarray
    frequency_hz: np.ndarray
    damping_ratio: np.ndarray
    aero_stiffness: np.ndarray
    aero_damping: np.ndarray
    method: str
    details: Any

    def named(self) -> dict:
        """{"H1": …, …, "A4": …} (scanlan-up)."""
        return {f"{r}{j}": float(self.fd[i, j - 1]) for i, r in ((1, "H"), (2, "A")) for j in range(1, 5)}


def _heave_pitch_order(shapes, B, where):
    """Indices (heave-dominated, pitch-dominated) of two mode shapes (2, 2) in (z, θ)."""
    heave = np.abs(shapes[_Z]) / B > np.abs(shapes[_T])
    if heave.sum() != 1:
        raise ValueError(f"{where}: cannot assign the modes to heave and pitch (|z|/B > |θ| for "
                         f"{int(heave.sum())} of 2 modes)")
    return int(np.flatnonzero(heave)[0]), int(np.flatnonzero(~heave)[0])


def section_flutter_derivatives(aero_stiffness, aero_damping, omega, U, B, rho):
    """(fd (3, 6) scanlan-up, K (2,)) from K_a, C_a (2, 2) in (z, θ) and the circular frequencies
    ``omega`` = (ω_h, ω_α) (rad/s) at which the z and θ columns are given (module docstring)."""
    Ka, Ca = np.asarray(aero_stiffness, dtype=float), np.asarray(aero_damping, dtype=float)
    U, B, rho = float(U), float(B), float(rho)
    for label, v in (("U", U), ("B", B), ("rho", rho)):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"section_flutter_derivatives.{label}: must be finite and > 0, got {v!r}")
    Kr = np.asarray(reduced_frequency(np.asarray(omega, dtype=float), U, B))  # (K_h, K_α)
    if Kr.shape != (2,) or not np.all(Kr > 0):
        raise ValueError(f"section_flutter_derivatives.omega: expected 2 frequencies > 0, got {omega!r}")
    S = np.array([B, B**2])  # lift, moment force scales
    T = np.array([1 / B, 1.0])  # z, θ → (z/B, θ)
    q = 0.5 * rho
    Sbar = Ka / (q * U**2 * S[:, None] * T[None, :])  # = K_j² S_FD (column j)
    Dbar = Ca / (q * U * B * S[:, None] * T[None, :])  # = K_j D_FD
    S3, D3 = np.zeros((3, 3)), np.zeros((3, 3))
    S3[1:, 1:] = Sbar / Kr[None, :] ** 2
    D3[1:, 1:] = Dbar / Kr[None, :]
    return np.asarray(matrices_to_fd(S3, D3)), Kr


def _check_matrices(where, M, C, K):
    out = []
    for label, a in (("M", M), ("C", C), ("K", K)):
        a = np.asarray(a, dtype=float)
        if a.shape != (2, 2) or not np.all(np.isfinite(a)):
            raise ValueError(f"{where}.{label}: expected a finite (2, 2) matrix in (z, θ), got shape {a.shape}")
        out.append(a)
    return out


def itd_flutter_derivatives(q, dt: float, U: float, M, C, K, B: float, rho: float, *, n_shifts=None, shift=1,
                            lag=1, discard=0, name="record") -> SectionFlutterDerivatives:
    """The classical route (module docstring): ITD modes of the free decay ``q`` (n, 2) = (z [m], θ [rad])
    at ``dt`` (s) and mean speed ``U`` (m/s), the still-air matrices ``M``, ``C``, ``K`` (2, 2) in (z, θ)
    (per unit length), chord ``B`` (m) and air density ``rho`` → eight FDs.  Pure NumPy up to the shared
    FD normalisation (:func:`section_flutter_derivatives`)."""
    M, C, K = _check_matrices(f"itd_flutter_derivatives({name!r})", M, C, K)
    x = np.asarray(q, dtype=float)
    if x.ndim != 2 or x.shape[1] != 2:
        raise ValueError(f"itd_flutter_derivatives({name!r}).q: expected shape (n, 2) = (z, θ), got {x.shape}")
    modes = itd_modes(x, dt, 2, n_shifts=n_shifts, shift=shift, lag=lag, discard=discard, name=name)
    Ka, Ca = aero_matrices_from_modes(modes, M, C, K)
    ih, ia = _heave_pitch_order(modes.shapes, B, f"itd_flutter_derivatives({name!r})")
    omega = np.abs(modes.eigenvalues.imag)[[ih, ia]]
    fd, Kr = section_flutter_derivatives(Ka, Ca, omega, U, B, rho)
    return SectionFlutterDerivatives(float(U), fd, np.full((3, 6), np.nan), Kr, modes.frequency_hz[[ih, ia]],
                                     modes.damping_ratio[[ih, ia]], Ka, Ca, "itd", modes)


# --------------------------------------------------------------------------------------------------
# Simulator route


def _section_matrices(structure):
    M = np.asarray(structure.mass_matrix(), dtype=float)
    C = np.asarray(structure.damping_matrix(), dtype=float)
    K = np.asarray(structure.stiffness_matrix(), dtype=float)
    phi = np.asarray(structure.mode_shapes)
    expected = np.zeros((1, 3, 2))
    expected[0, 1, 0] = expected[0, 2, 1] = 1.0
    unit_span = np.allclose(np.asarray(structure.weights), 1.0)
    if phi.shape != (1, 3, 2) or not np.array_equal(phi, expected) or not unit_span:
        raise ValueError("simulator_flutter_derivatives.structure: expected a 2-DOF (z, θ) section with unit mode "
                         f"shapes and span 1 m (section_model(..., dofs='zt')), got mode shapes of shape {phi.shape}")
    return M, C, K


def simulator_flutter_derivatives(structure, records: Sequence[ResponseRecord], B: float, rho: float, *,
                                  start: ModifiedQuasiSteady | None = None, extra_forces=None,
                                  fit_initial_state: bool = True, **fit_options) -> SectionFlutterDerivatives:
    """The simulator route (module docstring): fit the lift/moment × (z, θ) entries of the stiffness and
    damping matrices of a :class:`~jaxaero.forces.corrected.ModifiedQuasiSteady` model (8 parameters) to
    ``records`` (coupled :class:`~identification.simulator.ResponseRecord`\\ s at one mean speed: free
    decays, or buffeting under a known wind), then the eight FDs at the modal frequencies of the fitted
    section in wind.

    Args:
        structure: the 2-DOF (z, θ) section (:func:`jaxaero.structure.section_model` with ``dofs="zt"``,
            span 1 m), known (still air).
        records: response records, all at the same mean speed U (m/s).
        B, rho: chord (m) and air density (kg/m³) of the MQS model.
        start: initial MQS model (default: zero matrices; e.g. the ITD estimate).
        extra_forces: a fixed force model added to the MQS (e.g. the
            :class:`~jaxaero.forces.quasi_steady.LinearSteady` static and buffeting forces of a buffeting
            record); the fitted model is ``sum_of_forces(mqs, extra_forces)``.
        fit_initial_state: fit each record's (η₀, η̇₀) too (default True).
        fit_options: passed to :func:`~identification.simulator.fit_through_simulator`.

    Returns:
        :class:`SectionFlutterDerivatives` with ``fd_std`` from the Gauss–Newton covariance of the eight
        matrix entries (FDs are linear in them at fixed K) and ``details`` the
        :class:`~identification.simulator.SimulatorFit` (check its ``status``).
    """
    M, C, K = _section_matrices(structure)
    records = [records] if isinstance(records, ResponseRecord) else list(records)
    if not records:
        raise ValueError("simulator_flutter_derivatives: records is empty")
    speeds = []
    for r in records:
        Ur = np.unique(np.asarray(r.wind.U, dtype=float))
        if Ur.size != 1:
            raise ValueError(f"simulator_flutter_derivatives: record {r.name!r}.wind.U is not one mean speed: {Ur}")
        speeds.append(float(Ur[0]))
    U = speeds[0]
    if not np.allclose(speeds, U, rtol=1e-12, atol=0):
        raise ValueError(f"simulator_flutter_derivatives: records' mean speeds differ: {speeds} "
                         "(fit one speed at a time)")
    mqs = ModifiedQuasiSteady(np.zeros((3, 3)), np.zeros((3, 3)), B, rho) if start is None else start
    if not isinstance(mqs, ModifiedQuasiSteady):
        raise ValueError("simulator_flutter_derivatives.start: expected a ModifiedQuasiSteady, "
                         f"got {type(mqs).__name__}")
    if extra_forces is None:
        model, prefix = mqs, "1."
    else:
        model, prefix = sum_of_forces(mqs, extra_forces), "1.models[0]."
    params = {prefix + "stiffness": Free(mask=_MQS_MASK, scale=1.0),
              prefix + "damping": Free(mask=_MQS_MASK, scale=1.0)}
    fit: SimulatorFit = fit_through_simulator((structure, model), records, params, fit_initial_state=fit_initial_state,
                                              **fit_options)
    fitted = fit.target[1] if extra_forces is None else fit.target[1].models[0]
    ss = fitted.state_space(U)
    Ka, Ca = np.asarray(ss.stiffness)[1:, 1:], np.asarray(ss.damping)[1:, 1:]
    # modes of the fitted section in wind: M η̈ + (C − C_a) η̇ + (K − K_a) η = 0
    A = np.asarray(structure.state_matrix(jnp.asarray(Ka), jnp.asarray(Ca)))
    lam, V = np.linalg.eig(A)
    up = np.flatnonzero(lam.imag > 0)
    if up.size != 2:
        raise ValueError(f"simulator_flutter_derivatives: fitted section has {up.size} oscillatory modes, expected 2 "
                         f"(eigenvalues {lam})")
    lam, shapes = lam[up], V[:2, up]
    ih, ia = _heave_pitch_order(shapes, B, "simulator_flutter_derivatives")
    omega = np.abs(lam.imag)[[ih, ia]]
    fd, Kr = section_flutter_derivatives(Ka, Ca, omega, U, B, rho)
    # standard deviations: FD entries are the MQS entries times fixed factors (1/K_j², 1/K_j) at fixed K
    sd_s = np.asarray(fit.std[prefix + "stiffness"])[1:, 1:]
    sd_d = np.asarray(fit.std[prefix + "damping"])[1:, 1:]
    S3, D3 = np.zeros((3, 3)), np.zeros((3, 3))
    S3[1:, 1:] = sd_s / Kr[None, :] ** 2
    D3[1:, 1:] = sd_d / Kr[None, :]
    fd_std = np.asarray(matrices_to_fd(S3, D3))
    return SectionFlutterDerivatives(U, fd, fd_std, Kr, np.abs(lam.imag)[[ih, ia]] / (2 * np.pi),
                                     (-lam.real / np.abs(lam))[[ih, ia]], Ka, Ca, "simulator", fit)


def simulator_rfa_fit(structure, records: Sequence[ResponseRecord], start: LinearUnsteady, *,
                      fit_initial_state: bool = True, **fit_options):
    """The simulator route with a frequency-dependent model: one :class:`~jaxaero.forces.unsteady.LinearUnsteady`
    (Roger RFA, dimensionless, hence the same at every speed) fitted jointly to coupled records at several
    mean speeds — the lift/moment × (z, θ) entries of all its matrices A1 … A_{3+N} (lag poles d held at
    those of ``start``, e.g. Jones' or poles from :mod:`identification.rational`), initial states fitted.
    Returns ``(fit, fds)``: the
    :class:`~identification.simulator.SimulatorFit` and the fitted model's
    :class:`~jaxaero.aero.rational.RationalFlutterDerivatives` (exact for harmonic motion at any K, so the
    FDs need no modal-frequency assignment).  Free decays at one speed do not separate stiffness, damping
    and added mass (U², U, U⁰ scaling); several speeds do — check ``fit.rank``."""
    _section_matrices(structure)
    if not isinstance(start, LinearUnsteady):
        raise ValueError(f"simulator_rfa_fit.start: expected a LinearUnsteady, got {type(start).__name__}")
    records = [records] if isinstance(records, ResponseRecord) else list(records)
    n_mats = int(np.shape(start.rfa.A)[0])
    mask = np.zeros((n_mats, 3, 3), bool)
    mask[:, 1:, 1:] = True
    params = {"1.rfa.A": Free(mask=mask, scale=1.0)}
    fit = fit_through_simulator((structure, start), records, params, fit_initial_state=fit_initial_state,
                                **fit_options)
    return fit, RationalFlutterDerivatives(fit.target[1].rfa)
