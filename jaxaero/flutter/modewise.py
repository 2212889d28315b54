"""Mode-wise flutter models (K17 §2.4) and Selberg's formula.

Frequency domain:

* :func:`mbm_flutter` — MBM (mode by mode): every mode carries its own self-excited forces, the flutter
  derivatives frozen at its still-air frequency (K_j = B ω_j/U), no aerodynamic coupling;
* :func:`cmbm_flutter` — CMBM (complex mode by mode): the forces due to mode j's motion use the FDs at
  mode j's in-wind frequency Im λ_j, iterated at every speed, coupling kept.

Time domain (force models for :func:`jaxaero.simulate.simulate`, built here so that the force models in
:mod:`jaxaero.forces` never depend on the flutter analysis):

* :func:`mode_by_mode` — for a section whose DOFs are its modes, the forces due to DOF j's motion use
  the FDs frozen at that DOF's still-air frequency, K_j = 2π f_j B/U (a column-wise secant MQS,
  :class:`~jaxaero.forces.corrected.ModifiedQuasiSteady`); ``coupled=False`` keeps only the diagonal
  (each mode its own self-excited force).
* :func:`complex_mode_by_mode` (K17 §2.4, eq. 14) — a frequency-independent linear self-excited model at
  mean speed U whose state matrix has, exactly, the complex modes of the frequency-dependent system: the
  p-k eigenvalue λ_j and eigenvector ψ_j of every structural mode (each at its own in-wind frequency,
  tracked from low speed), assembled as X = Re[Ψ Λ Ψ⁻¹] with the conjugate pairs.  Because every
  ψ_j = (φ_j, λ_j φ_j), X is again a second-order (companion) matrix [[0, I], [−M⁻¹K_s, −M⁻¹C_s]], so it
  defines modal aerodynamic matrices K_a = K + M X₂₁, C_a = C + M X₂₂ that act like any section force
  model in the simulator (``method="complex-modes"``, default).  Its damping crosses zero exactly where
  the p-k damping does (K17: "the CMBM model has the same complex modal properties as the full
  frequency-independent system").  ``method="columns"`` instead freezes column j of the modal
  aerodynamic matrix at mode j's in-wind frequency, the assembly of :func:`cmbm_flutter` (same
  eigenvalues as that sweep).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._validate import check_float64, concrete_or_none, fmt_value
from ..aero.rational import fd_to_matrices
from ..forces.corrected import ModifiedQuasiSteady
from .sweeps import EigenSweep, first_crossing, mode_wise_sweep, pk_refine, pk_sweep
from .systems import DerivativeSystem

__all__ = [
    "cmbm_flutter",
    "complex_mode_by_mode",
    "mbm_flutter",
    "mode_by_mode",
    "mode_wise_aero",
    "selberg",
]


def mode_wise_aero(system: DerivativeSystem, U, omegas, coupled: bool = True):
    """Modal aerodynamic (K_a, C_a) whose column j (force due to mode j's motion) uses the FDs at
    K_j = B ω_j/U (MBM/CMBM, K17 §2.4); ``coupled=False`` keeps only the diagonal (modal self-excited)
    terms.  ``omegas`` (n_modes,) rad/s.  (:meth:`DerivativeSystem.mode_wise_aero`.)"""
    return system.mode_wise_aero(U, omegas, coupled)


# ----------------------------------------------------------------------------------------------------
# Frequency domain: MBM and CMBM flutter speeds
# ----------------------------------------------------------------------------------------------------


def _crossing_speed(sw: EigenSweep):
    """First + → − damping crossing (linear interpolation); NaN when there is none, or when a branch
    already grows at the first speed (``sw.status`` is then ``unstable_at_u_min``: no onset to bracket)."""
    zeta = sw.damping_ratio
    found, k, b = first_crossing(zeta, jnp.ones(zeta.shape[1], bool))
    found = found & ~sw.unstable_at_start()
    z0, z1 = zeta[k, b], zeta[k + 1, b]
    t = z0 / jnp.where(z0 - z1 == 0, 1.0, z0 - z1)
    U = sw.U[k] + t * (sw.U[k + 1] - sw.U[k])
    return jnp.where(found, U, jnp.nan), b


@eqx.filter_jit
def _mode_wise_flutter(system, U_max, n_sweep, cmbm, n_iter, coupled):
    Us = jnp.linspace(U_max / n_sweep, U_max, n_sweep)
    sw = mode_wise_sweep(system, Us, cmbm=cmbm, n_iter=n_iter, coupled=coupled)
    U, b = _crossing_speed(sw)
    return U, b, sw


def _check_mode_wise(where, U_max, n_sweep):
    check_float64(where, "mode-wise (MBM/CMBM) flutter analysis")
    if isinstance(n_sweep, bool) or not isinstance(n_sweep, (int, np.integer)) or n_sweep < 2:
        raise ValueError(f"{where}: n_sweep must be an integer >= 2, got {n_sweep!r}")
    u = concrete_or_none(U_max)
    if u is not None and not (np.all(np.isfinite(u)) and np.all(u > 0)):
        raise ValueError(f"{where}: U_max must be finite and > 0 (m/s), got {fmt_value(u)}")


def mbm_flutter(system: DerivativeSystem, U_max, n_sweep: int = 400, aero_coupling: bool = False):
    """MBM flutter (K17 §2.4, mode by mode): every mode carries only its own self-excited forces (no
    aerodynamic coupling between modes; ``aero_coupling=True`` keeps the cross terms), with the flutter
    derivatives frozen at its still-air natural frequency (K_j = B ω_j/U), no frequency iteration.  Only
    single-mode (e.g. torsional, A2 > 0) flutter can appear.  U_cr (m/s) by linear interpolation of the
    first damping sign change on a fine sweep of ``n_sweep`` speeds up to ``U_max`` (NaN if none; not
    differentiable).  Returns (U_cr, branch, sweep); U_cr is NaN either because nothing crosses below
    ``U_max`` or because ``sweep.status`` is not successful (``unstable_at_u_min``: a mode already has
    negative damping at the first speed U_max/n_sweep, e.g. a traced negative damping ratio; ``nonfinite``).
    Float64 required (``ValueError`` otherwise)."""
    _check_mode_wise("mbm_flutter", U_max, n_sweep)
    return _mode_wise_flutter(system, jnp.asarray(U_max, dtype=float), n_sweep, False, 1, aero_coupling)


def cmbm_flutter(system: DerivativeSystem, U_max, n_sweep: int = 400, n_iter: int = 8):
    """CMBM flutter (K17 §2.4, complex mode by mode): the forces due to mode j's motion use the flutter
    derivatives at mode j's in-wind (complex-mode) frequency Im λ_j, iterated to consistency at every
    speed, with the aerodynamic coupling between modes kept.  Comparing with :func:`mbm_flutter` shows the
    coupling effect of K17 Table 1.  Returns (U_cr, branch, sweep), U_cr NaN as in :func:`mbm_flutter`
    (no crossing, or ``sweep.status`` ``unstable_at_u_min``/``nonfinite``).  Float64 required."""
    _check_mode_wise("cmbm_flutter", U_max, n_sweep)
    return _mode_wise_flutter(system, jnp.asarray(U_max, dtype=float), n_sweep, True, n_iter, True)


# ----------------------------------------------------------------------------------------------------
# Time domain: MBM and CMBM force models
# ----------------------------------------------------------------------------------------------------


def mode_by_mode(derivatives, U, frequency_hz, B, rho=1.225, coupled: bool = False) -> ModifiedQuasiSteady:
    """Time-domain MBM force model at mean speed ``U`` (m/s) (module docstring): FD columns frozen at
    K_j = 2π f_j B/U for the section DOFs (y, z, θ) with still-air frequencies ``frequency_hz`` (3,) Hz
    (a DOF without a mode: any positive value, its column is unused); chord ``B`` (m), air density
    ``rho`` (kg/m³).  Returns a :class:`~jaxaero.forces.corrected.ModifiedQuasiSteady`."""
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
    phi = jnp.asarray(structure.mode_shapes)[0]  # (3, m)
    w = jnp.asarray(structure.weights)[0]
    P = phi @ jnp.linalg.inv(phi.T @ phi)
    Ks, Cs = P @ Ka @ P.T / w, P @ Ca @ P.T / w
    S = jnp.asarray([B, B, B**2])
    T = jnp.asarray([1 / B, 1 / B, 1.0])
    scale = 0.5 * rho * U**2 * S[:, None] * T[None, :]
    return ModifiedQuasiSteady(Ks / scale, Cs * U / (B * scale), B, rho)


def complex_mode_by_mode(system: DerivativeSystem, U, *, method: str = "complex-modes", n_sweep: int = 60,
                         n_iter: int = 8) -> ModifiedQuasiSteady:
    """Time-domain CMBM force model at mean speed ``U`` (m/s) (module docstring; K17 §2.4, eq. 14).

    Args:
        system: a one-node :class:`~jaxaero.flutter.systems.DerivativeSystem` (a section: its FDs,
            structure, B, ρ); the complex modes are those of this structure.
        U: mean wind speed (m/s) > 0.
        method: ``"complex-modes"`` (exact complex modal properties, p-k eigenpairs) or ``"columns"``
            (column-wise in-wind frequencies, as :func:`cmbm_flutter`).
        n_sweep: speeds from U/n_sweep to U along which the modes are tracked (mode identity).
        n_iter: frequency iterations per speed.

    Returns:
        a :class:`~jaxaero.forces.corrected.ModifiedQuasiSteady` (self-excited forces only; add the
        buffeting forces, e.g. by the FFT method, separately).

    Raises ValueError for a multi-node structure, an unknown method, U <= 0, a mode without an
    oscillatory root at U (overdamped, e.g. past divergence) or FDs read outside their table.
    The assembly runs eagerly in NumPy at a concrete U (not jit-able, not differentiable with respect
    to U or the FDs); the returned model itself is an ordinary differentiable force model.
    """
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
                f"complex_mode_by_mode: at U = {float(U)} m/s the p-k iteration of mode(s) "
                f"{np.flatnonzero(res >= 1e-6).tolist()} did not converge (residuals {res}); "
                "such a branch usually has no oscillatory p-k root there "
                "(overdamped, e.g. heave close to coupled flutter), and CMBM is undefined for it")
        Kj = float(system.B) * lam.imag / float(U)
        Kmin, Kmax = (float(k) for k in system.k_range())
        if np.any((Kj < Kmin) | (Kj > Kmax)):
            raise ValueError(f"complex_mode_by_mode: at U = {float(U)} m/s the modes' reduced frequencies {Kj} "
                             f"leave the FD table [{Kmin}, {Kmax}]")
    if not np.all(np.isfinite(lam)) or np.any(lam.imag <= 0):
        raise ValueError(f"complex_mode_by_mode: at U = {float(U)} m/s not every mode has an oscillatory root "
                         f"(eigenvalues {lam})")
    if method == "columns":
        Ka, Ca = system.mode_wise_aero(float(U), jnp.asarray(lam.imag), coupled=True)
    else:
        Psi = np.concatenate([V, V.conj()], axis=1)
        if np.linalg.cond(Psi) > 1e10:
            raise ValueError(f"complex_mode_by_mode: the complex modes at U = {float(U)} m/s are (nearly) parallel "
                             f"(cond {np.linalg.cond(Psi):.3g}); CMBM is undefined there")
        X = np.real(Psi @ np.diag(np.concatenate([lam, lam.conj()])) @ np.linalg.inv(Psi))
        Mm, Km, Cm = (np.asarray(a) for a in (st.mass_matrix(), st.stiffness_matrix(), st.damping_matrix()))
        Ka, Ca = Km + Mm @ X[n:, :n], Cm + Mm @ X[n:, n:]
    return _section_mqs(st, jnp.asarray(Ka), jnp.asarray(Ca), float(U), system.B, system.rho)


# ----------------------------------------------------------------------------------------------------
# Selberg
# ----------------------------------------------------------------------------------------------------


def selberg(B, mass, inertia, frequency_z_hz, frequency_theta_hz, rho=1.225):
    """Selberg's flutter-speed estimate (m/s) (variant of Dyrbye & Hansen, *Wind Loads on Structures*):

        U_cr = 0.44 B ω_θ √[ (1 − (ω_z/ω_θ)²) √ν / μ ],   ν = 8 r²/B²,  r² = I/m,  μ = πρB²/(2m).

    For flat-plate-like (streamlined) sections; B (m), m (kg/m) and I (kg·m²/m) per unit length,
    frequencies in Hz, rho (kg/m³).
    """
    wt = 2 * jnp.pi * jnp.asarray(frequency_theta_hz, dtype=float)
    ratio = jnp.asarray(frequency_z_hz, dtype=float) / jnp.asarray(frequency_theta_hz, dtype=float)
    nu = 8 * inertia / mass / B**2
    mu = jnp.pi * rho * B**2 / (2 * mass)
    return 0.44 * B * wt * jnp.sqrt((1 - ratio**2) * jnp.sqrt(nu) / mu)
