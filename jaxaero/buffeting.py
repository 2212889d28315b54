"""Frequency-domain buffeting: multimode, span-integrated response spectra, RMS and peak factors.

Model-agnostic linear frequency-domain analysis (Davenport/Scanlan).  Per unit length at every node n,
for harmonic motion and wind at frequency f (Hz, ω = 2πf),

    F_n(f) = Q(f, U) q̂_n(f) + [B_w(U) ∘ χ(f, U)] ŵ_n(f),      q = (y, z, θ),  w = (u, v, w),

with ``Q`` the self-excited section transfer matrix (3, 3) (complex: aerodynamic stiffness + iω
aerodynamic damping), ``B_w`` the quasi-steady buffeting matrix (3, 3) of a force model linearised
about the mean state (:func:`jaxaero.forces.base.linearise`, K17 eq. 6 for LQS) and ``χ`` the
admittance (3, 3) multiplying it element by element (rows D, L, M; columns u, v, w).  Strip integration
with the strip lengths w_n and mode shapes Φ_n (:mod:`jaxaero.structure`) gives

    E(f) η̂ = f̂_b,   E = −ω² M + iω C + K − Σ_n w_n Φ_nᵀ Q Φ_n,
    S_f(f) = Σ_c Σ_{n,n'} a_{c,n} G_c(f)_{nn'} a_{c,n'}ᴴ,   a_{c,n} = w_n Φ_nᵀ (B_w ∘ χ)[:, c],
    S_η = H S_f Hᴴ  (H = E⁻¹),   S_q,n = Φ_n S_η Φ_nᵀ,

with ``G_c(f)`` the one-sided cross-spectral matrix **in Hz** of turbulence component c between nodes
(spectrum × co-coherence, components uncorrelated: C22 eqs. 1–2).  All spectra here are one-sided in
Hz, so variances are ``σ² = ∫_{f_min}^{f_max} S df`` (trapezoid rule on the frequency grid).

Self-excited models (:class:`AbstractSelfExcited`): :class:`NoSelfExcited`,
:class:`LinearisedSelfExcited` (the motion terms of any memoryless force model, e.g. LQS: K17 eq. 6) and
:class:`FlutterDerivativeSelfExcited` (18 flutter derivatives, scanlan-up, ``Q = ½ρU²K² S(S_FD + iD_FD)T``
at K = Bω/U; aerodynamic damping and stiffness per frequency).  Admittances (:class:`AbstractAdmittance`):
unit, Sears (complex, k = ωB/(2U)), Davenport in both readings of its expression D(f̂) (``davenport``:
D = |χ|², applied as χ = sqrt(D); ``davenport-amplitude``/``iabse``: χ = D, as in the IABSE TG3.1
benchmark; see :mod:`jaxaero.aero.admittance`), tabulated complex vs K.  Later models (RFA, issue 4)
plug in by implementing ``section_matrix``.

Peak factor (Davenport 1964): ``g = sqrt(2 ln(ν T)) + 0.5772/sqrt(2 ln(ν T))`` with the zero up-crossing
rate ``ν = sqrt(m₂/m₀)`` (Hz), ``m_k = ∫ f^k S df``.
"""

from __future__ import annotations

import abc
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Complex, Float

from ._repr import result_repr
from ._results import RESULTS, first_failure
from ._validate import check_positive, concrete_or_none
from .aero.admittance import TabulatedAdmittance, davenport_admittance_squared, sears
from .aero.derivatives import AbstractFlutterDerivatives
from .aero.rational import fd_to_matrices
from .conventions import inverse_reduced_velocity, reduced_frequency
from .flutter.sweeps import pk_sweep
from .flutter.systems import DerivativeSystem, LinearModelSystem, QuasiSteadySystem
from .forces.base import AbstractForceModel, AbstractLinearForceModel, linearise
from .structure import AbstractStructure
from .wind.coherence import AbstractCoherence, node_positions
from .wind.spectra import AbstractSpectrum

__all__ = [
    "AbstractAdmittance",
    "UnitAdmittance",
    "SearsAdmittance",
    "DavenportAdmittance",
    "DavenportAmplitudeAdmittance",
    "ADMITTANCE_NAMES",
    "admittance_from_name",
    "TabulatedAdmittanceModel",
    "AbstractSelfExcited",
    "NoSelfExcited",
    "LinearisedSelfExcited",
    "FlutterDerivativeSelfExcited",
    "StateSpaceSelfExcited",
    "BuffetingAerodynamics",
    "BuffetingResponse",
    "buffeting_response",
    "aeroelastic_system",
    "aeroelastic_eigenvalues",
    "aeroelastic_growth_rate",
    "frequency_grid",
    "davenport_peak_factor",
]

EULER_GAMMA = 0.5772156649015329


# ------------------------------------------------------------------------------------------------
# Admittance
# ------------------------------------------------------------------------------------------------


class AbstractAdmittance(eqx.Module):
    """Admittance χ(f, U) multiplying the quasi-steady buffeting matrix element by element."""

    @abc.abstractmethod
    def __call__(self, f, U, B) -> Complex[Array, "... 3 3"]:
        """χ at frequencies f (Hz, > 0), mean speed U (m/s), chord B (m): ``f.shape + (3, 3)`` complex,
        rows (D, L, M), columns (u, v, w)."""


class UnitAdmittance(AbstractAdmittance):
    """χ = 1: quasi-steady buffeting forces."""

    def __call__(self, f, U, B):
        f = jnp.asarray(f, dtype=float)
        return jnp.ones(f.shape + (3, 3), jnp.result_type(f, jnp.complex64))


def _force_mask(forces) -> np.ndarray:
    idx = {"D": 0, "L": 1, "M": 2}
    if any(c not in idx for c in forces):
        raise ValueError(f"admittance forces must be letters of 'DLM', got {forces!r}")
    mask = np.zeros((3, 1), bool)
    for c in forces:
        mask[idx[c]] = True
    return mask


class SearsAdmittance(AbstractAdmittance):
    """Sears function S(k), k = ωb/U = π f B/U (b = B/2), on the rows in ``forces`` (default lift and
    moment, unit for drag: K17 §4); complex (the phase enters cross-spectra between forces with different
    admittances)."""

    forces: str = eqx.field(static=True, default="LM")

    def __check_init__(self):
        _force_mask(self.forces)

    def __call__(self, f, U, B):
        f = jnp.asarray(f, dtype=float)
        k = 0.5 * reduced_frequency(2 * math.pi * f, U, B)  # Sears' k = ω (B/2) / U = K / 2
        s = jnp.broadcast_to(sears(k)[..., None, None], k.shape + (3, 3))  # explicit (rank promotion)
        mask = jnp.broadcast_to(jnp.asarray(_force_mask(self.forces)), s.shape)
        return jnp.where(mask, s, jnp.ones_like(s))


class DavenportAdmittance(AbstractAdmittance):
    """Davenport's expression read as the admittance *function* of the force spectrum (name
    ``"davenport"``): ``|χ|² = D(f̂) = 2(7f̂ − 1 + e^{−7f̂})/(7f̂)²``, f̂ = fB/U, applied to the force
    amplitudes as ``χ = sqrt(D)`` on the rows in ``forces`` (default all).  The other reading, used by
    the IABSE TG3.1 benchmark, is :class:`DavenportAmplitudeAdmittance`; sources of both:
    :mod:`jaxaero.aero.admittance`."""

    forces: str = eqx.field(static=True, default="DLM")

    def __check_init__(self):
        _force_mask(self.forces)

    def _chi(self, fhat):
        return jnp.sqrt(davenport_admittance_squared(fhat))

    def __call__(self, f, U, B):
        f = jnp.asarray(f, dtype=float)
        chi = self._chi(inverse_reduced_velocity(f, U, B))
        chi = jnp.broadcast_to(chi[..., None, None], chi.shape + (3, 3))  # explicit (rank promotion)
        mask = jnp.broadcast_to(jnp.asarray(_force_mask(self.forces)), chi.shape)
        out = jnp.where(mask, chi, jnp.ones_like(chi))
        return out.astype(jnp.result_type(out, jnp.complex64))


class DavenportAmplitudeAdmittance(DavenportAdmittance):
    """Davenport's expression multiplying the buffeting-force *amplitudes* (names
    ``"davenport-amplitude"``, ``"iabse"``): ``χ = D(f̂) = 2(7f̂ − 1 + e^{−7f̂})/(7f̂)²``, so the force
    spectrum carries D² (IABSE TG3.1 superstructure benchmark step 1.1a,
    docs/reference-values.md#davenport)."""

    def _chi(self, fhat):
        return davenport_admittance_squared(fhat)


#: Admittance names (case files ``[aero.admittance] kind``, CLI ``--admittance``) → class.  "iabse" is
#: an alias of "davenport-amplitude"; "table" (measured χ) is built from data by the case loader.
ADMITTANCE_NAMES = {
    "unit": UnitAdmittance,
    "sears": SearsAdmittance,
    "davenport": DavenportAdmittance,
    "davenport-amplitude": DavenportAmplitudeAdmittance,
    "iabse": DavenportAmplitudeAdmittance,
}


def admittance_from_name(name: str, forces: str | None = None) -> AbstractAdmittance:
    """The admittance called ``name`` (:data:`ADMITTANCE_NAMES`), on the force rows ``forces`` (letters
    of "DLM"; default: Sears on L and M, Davenport on all, unit everywhere)."""
    if name not in ADMITTANCE_NAMES:
        raise ValueError(f"admittance {name!r}: unknown; valid: {', '.join(map(repr, ADMITTANCE_NAMES))}")
    cls = ADMITTANCE_NAMES[name]
    if cls is UnitAdmittance:
        return cls()
    return cls() if forces is None else cls(forces=forces)


class TabulatedAdmittanceModel(AbstractAdmittance):
    """Measured complex admittance vs K = Bω/U: a :class:`jaxaero.aero.admittance.TabulatedAdmittance`
    with ``values`` of shape (nK, 3, 3) (forces D, L, M × components u, v, w)."""

    table: TabulatedAdmittance

    def __check_init__(self):
        if tuple(self.table.values.shape[1:]) != (3, 3):
            raise ValueError(
                f"TabulatedAdmittanceModel.table: values must have "
                f"shape (nK, 3, 3), got {tuple(self.table.values.shape)}"
            )

    def __call__(self, f, U, B):
        K = reduced_frequency(2 * math.pi * jnp.asarray(f, dtype=float), U, B)
        return self.table(K)


# ------------------------------------------------------------------------------------------------
# Self-excited forces
# ------------------------------------------------------------------------------------------------


class AbstractSelfExcited(eqx.Module):
    """Self-excited section transfer matrix Q(f, U): F_se = Q q̂ per unit length for harmonic motion."""

    @abc.abstractmethod
    def section_matrix(self, f, U) -> Complex[Array, "... 3 3"]:
        """Q at f (Hz), U (m/s): ``f.shape + (3, 3)`` complex, rows (D, L, M), columns (y, z, θ)."""


class NoSelfExcited(AbstractSelfExcited):
    """No motion-induced forces (the LST/ST view of buffeting)."""

    def section_matrix(self, f, U):
        f = jnp.asarray(f, dtype=float)
        return jnp.zeros(f.shape + (3, 3), jnp.result_type(f, jnp.complex64))


class LinearisedSelfExcited(AbstractSelfExcited):
    """Motion terms of a memoryless force model linearised about the still deck:
    ``Q = K_a + iω C_a`` (frequency independent K_a, C_a; exact for LQS, K17 eq. 6)."""

    model: AbstractForceModel

    def section_matrix(self, f, U):
        lin = linearise(self.model, U)
        w = 2 * math.pi * jnp.asarray(f, dtype=float)[..., None, None]
        return lin.stiffness + 1j * w * lin.damping


class StateSpaceSelfExcited(AbstractSelfExcited):
    """Self-excited forces of a linear force model from its realisation
    (:meth:`jaxaero.forces.base.AbstractLinearForceModel.state_space`):
    ``Q(iω) = K_a + iω C_a − ω² M_a + Σ_l E_l iω/(iω + λ_l)`` at the mean speed U — exact for harmonic
    motion, lag states included (for an LU model: the FDs of its RFA)."""

    model: AbstractLinearForceModel

    def __check_init__(self):
        if not isinstance(self.model, AbstractLinearForceModel):
            raise ValueError(
                f"StateSpaceSelfExcited.model must be an "
                f"AbstractLinearForceModel, got {type(self.model).__name__}"
            )

    def section_matrix(self, f, U):
        return self.model.state_space(U).transfer(2 * math.pi * jnp.asarray(f, dtype=float))


class FlutterDerivativeSelfExcited(AbstractSelfExcited):
    """Self-excited forces from 18 flutter derivatives (scanlan-up, :mod:`jaxaero.conventions`):
    ``Q = ½ρU²K² S (S_FD(K) + i D_FD(K)) T`` at ``K = 2πfB/U`` with S = diag(B, B, B²), T = diag(1/B, 1/B, 1).

    Fields: ``derivatives`` (``fd(K) -> (..., 3, 6)``), ``B`` chord (m), ``rho`` air density (kg/m³).
    The frequency grid must stay inside a tabulated FD range (or use a table with extrapolation)."""

    derivatives: AbstractFlutterDerivatives
    B: Float[Array, ""]
    rho: Float[Array, ""]

    def __init__(self, derivatives, B, rho=1.225):
        self.derivatives = derivatives
        self.B = jnp.asarray(B, dtype=float)
        self.rho = jnp.asarray(rho, dtype=float)

    def __check_init__(self):
        check_positive("B", self.B, "FlutterDerivativeSelfExcited.")
        check_positive("rho", self.rho, "FlutterDerivativeSelfExcited.")

    def section_matrix(self, f, U):
        K = reduced_frequency(2 * math.pi * jnp.asarray(f, dtype=float), U, self.B)
        stiff, damp = fd_to_matrices(self.derivatives(K))
        one = jnp.ones_like(self.B)
        S = jnp.stack([self.B, self.B, self.B**2])
        T = jnp.stack([1 / self.B, 1 / self.B, one])
        fac = (0.5 * self.rho * U**2 * K**2)[..., None, None]
        S, T = jnp.broadcast_to(S[:, None], stiff.shape), jnp.broadcast_to(T[None, :], stiff.shape)  # explicit
        return fac * S * (stiff + 1j * damp) * T


# ------------------------------------------------------------------------------------------------
# Aerodynamics bundle and response
# ------------------------------------------------------------------------------------------------


class BuffetingAerodynamics(eqx.Module):
    """What the frequency-domain analysis needs from the deck aerodynamics.

    Fields:
        model: a memoryless force model (ST/LST/QS/LQS, …) whose tangent at the still deck gives the
            quasi-steady buffeting matrix B_w(U) (:func:`jaxaero.forces.base.linearise`).
        B: chord (m), for the reduced frequency of the admittance.
        admittance: :class:`AbstractAdmittance` (default unit).
        self_excited: :class:`AbstractSelfExcited`; default, for a linear model
            (:class:`~jaxaero.forces.base.AbstractLinearForceModel`: LST, LQS, linearised CQS, MQS, LU, …),
            ``StateSpaceSelfExcited(model)`` (its realisation, lag states included: exact for harmonic
            motion), otherwise ``LinearisedSelfExcited(model)`` (the tangent of a memoryless model's
            motion terms; zero for ST).
    """

    model: AbstractForceModel
    B: Float[Array, ""]
    admittance: AbstractAdmittance
    self_excited: AbstractSelfExcited

    def __init__(self, model, B, admittance=None, self_excited=None):
        if not isinstance(model, AbstractForceModel):
            raise ValueError(f"BuffetingAerodynamics.model must be a force model, got {type(model).__name__}")
        self.model = model
        self.B = jnp.asarray(B, dtype=float)
        self.admittance = UnitAdmittance() if admittance is None else admittance
        if self_excited is None:
            linear = isinstance(model, AbstractLinearForceModel)
            self_excited = StateSpaceSelfExcited(model) if linear else LinearisedSelfExcited(model)
        self.self_excited = self_excited

    def __check_init__(self):
        check_positive("B", self.B, "BuffetingAerodynamics.")
        if not isinstance(self.admittance, AbstractAdmittance):
            raise ValueError("BuffetingAerodynamics.admittance must be an AbstractAdmittance")
        if not isinstance(self.self_excited, AbstractSelfExcited):
            raise ValueError("BuffetingAerodynamics.self_excited must be an AbstractSelfExcited")


class BuffetingResponse(eqx.Module):
    """Frequency-domain buffeting response at one mean speed (one-sided spectra in Hz).

    Fields: ``f`` (n_f,) Hz; ``modal_psd`` (n_f, modes, modes) complex CSD of η [unit²/Hz];
    ``node_psd`` (n_f, nodes, 3) auto-spectra of (y [m²/Hz], z [m²/Hz], θ [rad²/Hz]) at nodes;
    ``node_std`` (nodes, 3) standard deviations (m, m, rad); ``modal_std`` (modes,);
    ``node_m2`` (nodes, 3) second spectral moments ∫ f² S df; ``U`` (m/s);
    ``status`` a :class:`jaxaero._results.RESULTS` item: ``successful``, ``unstable`` (the aeroelastic
    system — structure plus the self-excited model — has an eigenvalue with Re λ ≥ 0 at U: above
    flutter or divergence there is no stationary response, and ``node_std``/``modal_std`` are NaN
    instead of a finite number from the formal integral) or ``nonfinite``; ``growth_rate`` the largest
    Re λ (1/s) of the aeroelastic system at U (NaN when the stability check was skipped).
    """

    f: Float[Array, " nf"]
    modal_psd: Complex[Array, "nf modes modes"]
    node_psd: Float[Array, "nf nodes 3"]
    node_std: Float[Array, "nodes 3"]
    modal_std: Float[Array, " modes"]
    node_m2: Float[Array, "nodes 3"]
    U: Float[Array, ""]
    status: RESULTS
    growth_rate: Float[Array, ""]

    __repr__ = result_repr(units={"f": "Hz", "node_std": "m, m, rad (y, z, θ)", "node_psd": "m²/Hz, m²/Hz, rad²/Hz",
                                  "U": "m/s", "growth_rate": "1/s", "node_m2": "m²·Hz², rad²·Hz²"})

    def zero_upcrossing_rate(self) -> Float[Array, "nodes 3"]:
        """ν = sqrt(m₂/m₀) (Hz) per node and DOF."""
        return _safe_sqrt(self.node_m2 / jnp.maximum(self.node_std**2, jnp.finfo(self.node_std.dtype).tiny))

    def peak_factor(self, duration: float = 600.0) -> Float[Array, "nodes 3"]:
        """Davenport peak factor for a record of ``duration`` s (module docstring)."""
        return davenport_peak_factor(self.zero_upcrossing_rate(), duration)

    def expected_peak(self, duration: float = 600.0) -> Float[Array, "nodes 3"]:
        """Expected largest fluctuation g σ over ``duration`` s (about the mean)."""
        return self.peak_factor(duration) * self.node_std


def davenport_peak_factor(nu, duration):
    """Davenport's peak factor ``sqrt(2 ln νT) + γ/sqrt(2 ln νT)`` (γ = 0.5772); ν in Hz, T in s.
    The expression is an asymptote for many up-crossings (νT ≫ 1).  Below νT = e (fewer than about three
    expected up-crossings in the record) it is not defined in a useful sense; there νT is clipped to e
    (factor sqrt(2) + γ/sqrt(2)) and, for concrete inputs, a ``UserWarning`` names the smallest νT of the
    moving DOFs.  ν = 0 (a DOF that does not move, e.g. a support node) is clipped without a warning: its
    σ and so its expected peak are zero."""
    check_positive("duration", duration, "davenport_peak_factor: ")
    nu_T = jnp.asarray(nu, dtype=float) * duration
    if not isinstance(nu_T, jax.core.Tracer):
        moving = np.asarray(nu_T)[np.asarray(nu_T) > 0]
        if moving.size and float(moving.min()) < math.e:
            import warnings

            warnings.warn(f"davenport_peak_factor: nu*T = {float(moving.min()):.3g} < e (fewer than ~3 expected "
                          f"up-crossings in duration = {float(duration):g} s); Davenport's asymptotic peak factor "
                          "is clipped to its nu*T = e value there; use a longer duration or a direct extreme-value "
                          "analysis", UserWarning, stacklevel=2)
    x = jnp.maximum(nu_T, math.e)
    a = jnp.sqrt(2 * jnp.log(x))
    return a + EULER_GAMMA / a


def frequency_grid(structure: AbstractStructure, f_max: float, f_min: float = 1e-3, points_per_bandwidth: float = 8.0,
                   max_points: int = 40000) -> np.ndarray:
    """Geometric frequency grid (Hz) on [f_min, f_max] fine enough for the sharpest structural peak:
    ratio ``1 + 2ζ_min/points_per_bandwidth`` (ζ_min the smallest structural damping ratio, at least
    1e-3), capped at ``max_points`` points."""
    if not (0 < f_min < f_max):
        raise ValueError(f"frequency_grid: need 0 < f_min < f_max, got f_min={f_min!r}, f_max={f_max!r}")
    zeta = getattr(structure, "damping_ratio", None)
    zmin = 0.01 if zeta is None else max(float(np.min(np.asarray(zeta))), 1e-3)
    r = 1 + 2 * zmin / points_per_bandwidth
    n = int(min(max_points, max(64, math.ceil(math.log(f_max / f_min) / math.log(r)) + 1)))
    return np.geomspace(f_min, f_max, n)


def aeroelastic_system(structure: AbstractStructure, aero: BuffetingAerodynamics):
    """The flutter system (:mod:`jaxaero.flutter.systems`) whose stability decides whether the
    frequency-domain response of ``aero.self_excited`` exists: :class:`LinearModelSystem` for
    :class:`StateSpaceSelfExcited` (lag states included), :class:`QuasiSteadySystem` for
    :class:`LinearisedSelfExcited`, :class:`DerivativeSystem` for :class:`FlutterDerivativeSelfExcited`
    (p-k) and None for :class:`NoSelfExcited` (the structure alone).  Other self-excited models:
    ``ValueError`` (pass ``check_stability=False`` to :func:`buffeting_response` and check yourself)."""
    se = aero.self_excited
    if isinstance(se, StateSpaceSelfExcited):
        return LinearModelSystem(structure, se.model)
    if isinstance(se, LinearisedSelfExcited):
        return QuasiSteadySystem(structure, se.model)
    if isinstance(se, FlutterDerivativeSelfExcited):
        return DerivativeSystem(structure, se.derivatives, se.B, se.rho)
    if isinstance(se, NoSelfExcited):
        return None
    raise ValueError(
        f"aeroelastic_system: no stability check for a {type(se).__name__} self-excited model; pass "
        "check_stability=False to buffeting_response"
    )


#: p-k sweep points from U/n to U used to track the modes of a flutter-derivative system up to U.
PK_STABILITY_POINTS = 24


def aeroelastic_eigenvalues(structure: AbstractStructure, aero: BuffetingAerodynamics, U):
    """Eigenvalues λ (1/s, complex) of the aeroelastic system at mean speed U (m/s)
    (:func:`aeroelastic_system`): every eigenvalue of the state matrix for state-space systems (lag
    roots included), one converged p-k root per mode (tracked from U/24 to U) for flutter derivatives.
    jit/vmap-safe in U."""
    U = jnp.asarray(U, dtype=float)
    system = aeroelastic_system(structure, aero)
    if system is None:
        return jnp.linalg.eigvals(structure.state_matrix())
    if isinstance(system, DerivativeSystem):
        Us = U * jnp.arange(1, PK_STABILITY_POINTS + 1) / PK_STABILITY_POINTS
        return pk_sweep(system, Us).eigenvalues[-1]
    return jnp.linalg.eigvals(system.state_matrix(U))


def aeroelastic_growth_rate(structure: AbstractStructure, aero: BuffetingAerodynamics, U):
    """Largest real part Re λ (1/s) of :func:`aeroelastic_eigenvalues` at mean speed U (m/s).  ≥ 0:
    unstable (no stationary buffeting response).  jit/vmap-safe in U."""
    return jnp.max(jnp.real(aeroelastic_eigenvalues(structure, aero, U)))


def _trapz(y, x, axis=0):
    dx = jnp.diff(x)
    y0 = jnp.take(y, jnp.arange(y.shape[axis] - 1), axis=axis)
    y1 = jnp.take(y, jnp.arange(1, y.shape[axis]), axis=axis)
    shape = [1] * y.ndim
    shape[axis] = dx.shape[0]
    return jnp.sum(0.5 * (y0 + y1) * dx.reshape(shape), axis=axis)


def buffeting_response(
    structure: AbstractStructure,
    aero: BuffetingAerodynamics,
    U,
    spectrum: AbstractSpectrum,
    coherence: AbstractCoherence | None = None,
    *,
    node_coordinates=None,
    f=None,
    f_max: float | None = None,
    f_min: float = 1e-3,
    batch_size: int = 512,
    check_stability: bool = True,
) -> BuffetingResponse:
    """Frequency-domain buffeting response of ``structure`` in turbulent wind of mean speed ``U``.

    Args:
        structure: modal structure (section: one node; span: nodes with strip weights).
        aero: :class:`BuffetingAerodynamics` (buffeting matrix, admittance, self-excited model).
        U: mean speed (m/s), a scalar (``jax.vmap`` over U works).
        spectrum: turbulence spectra (one-sided Hz).
        coherence: co-coherence model; required for more than one node.
        node_coordinates: span coordinates (n,) or wind-axis positions (n, 3) of the structure's nodes
            (m); default: a single node at the origin (section model).
        f: frequency grid (Hz, increasing, > 0); default :func:`frequency_grid` on [f_min, f_max].
        f_max: upper integration limit (Hz); default 5 × the highest natural frequency.  To compare with
            a simulated field use the generator's ``f_max``.
        batch_size: frequencies processed at once (memory ∝ batch_size · nodes²).
        check_stability: check the aeroelastic system at U (:func:`aeroelastic_growth_rate`); when it is
            unstable the response's ``status`` is ``RESULTS.unstable`` and its σ are NaN (issue 15.2:
            above U_cr the integral of the spectra is finite on any finite grid but meaningless).
    Returns:
        :class:`BuffetingResponse`.
    """
    n_nodes = structure.n_nodes
    if node_coordinates is None:
        if n_nodes != 1:
            raise ValueError(f"buffeting_response: node_coordinates required for a span model ({n_nodes} nodes)")
        positions = np.zeros((1, 3))
    else:
        positions = node_positions(node_coordinates)
        if positions.shape[0] != n_nodes:
            raise ValueError(
                f"buffeting_response: {positions.shape[0]} node coordinates for a structure with {n_nodes} nodes"
            )
    if n_nodes > 1 and coherence is None:
        raise ValueError("buffeting_response: a coherence model is required for more than one node")
    Uc = concrete_or_none(U)
    if Uc is not None and not (np.all(np.isfinite(Uc)) and np.all(Uc > 0)):  # issue #30 item 3
        raise ValueError(f"buffeting_response: U = {np.asarray(Uc).tolist()!r}: the mean speed must be finite and > 0 "
                         "(m/s); no buffeting without a mean wind")
    if f is None:
        if f_max is None:
            fn = concrete_or_none(structure.natural_frequencies_hz())
            if fn is None:
                raise ValueError("buffeting_response: the structure is traced (jit/vmap), so the default frequency "
                                 "grid (5 x its highest natural frequency) is unknown: give f (Hz) or f_max (Hz)")
            f_max = 5.0 * float(np.max(fn))
        fm = concrete_or_none(f_max)
        if fm is None:
            raise ValueError("buffeting_response: f_max is traced (jit/vmap): give it as a Python float, or give f")
        if not (np.isfinite(fm) and fm > f_min):
            raise ValueError(f"buffeting_response: f_max = {float(fm)!r}: must be finite and > f_min = {f_min!r} (Hz)")
        f = frequency_grid(structure, float(fm), f_min)
    if concrete_or_none(f) is None:
        raise ValueError("buffeting_response: the frequency grid f is traced (jit/vmap): give it as a concrete array")
    fc = np.asarray(f, dtype=float)  # concrete grid (checked here; also under jit/grad of the structure)
    f = jnp.asarray(fc)
    if f.ndim != 1 or f.shape[0] < 2:
        raise ValueError(f"buffeting_response: f must be a 1-D grid of >= 2 frequencies, got shape {f.shape}")
    if (np.diff(fc) <= 0).any() or fc[0] <= 0:
        raise ValueError("buffeting_response: f must be strictly increasing and > 0 (Hz)")

    if check_stability:
        aeroelastic_system(structure, aero)  # unsupported self-excited models fail here, concretely
    return _response(structure, aero, jnp.asarray(U, dtype=float), spectrum, coherence,
                     jnp.asarray(positions, dtype=float), f, batch_size, check_stability)


def _safe_sqrt(x):
    pos = x > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, x, 1.0)), 0.0)


@eqx.filter_jit
def _response(structure, aero, U, spectrum, coherence, pos, f, batch_size, check_stability):
    n_nodes = structure.n_nodes
    phi = structure.mode_shapes  # (n, 3, m)
    wts = structure.weights
    M, C, K = structure.mass_matrix(), structure.damping_matrix(), structure.stiffness_matrix()
    Bw = linearise(aero.model, U).buffeting  # (3 forces, 3 comps)
    sep = pos[:, None, :] - pos[None, :, :]

    def one(fk):
        w = 2 * jnp.pi * fk
        Q = aero.self_excited.section_matrix(fk, U)
        Qm = jnp.einsum("n,nim,ij,njk->mk", wts, phi, Q, phi)
        E = -(w**2) * M + 1j * w * C + K - Qm
        H = jnp.linalg.inv(E)
        Bx = Bw * aero.admittance(fk, U, aero.B)  # (3, 3)
        a = jnp.einsum("n,nim,ic->cnm", wts, phi, Bx)  # (comp, node, mode)
        S = spectrum.one_sided_psd_hz(fk, U)  # (3,)
        if n_nodes > 1:
            coh = jnp.moveaxis(coherence(fk, U, sep), -1, 0)  # (3, n, n)
        else:
            coh = jnp.ones((3, 1, 1))
        G = S[:, None, None] * coh
        Sf = jnp.einsum("cnm,cnp,cpk->mk", a, G, jnp.conj(a))
        Seta = H @ Sf @ jnp.conj(H).T
        Sq = jnp.real(jnp.einsum("nim,mk,nik->ni", phi, Seta, phi))
        return Seta, Sq

    Seta, Sq = jax.lax.map(one, f, batch_size=batch_size)
    var = _trapz(Sq, f)
    m2 = _trapz(Sq * (f**2)[:, None, None], f)
    mvar = _trapz(jnp.real(jnp.diagonal(Seta, axis1=1, axis2=2)), f)
    # a status check, not differentiated (eigenvector derivatives of the still-air modes do not exist in JAX)
    growth = (aeroelastic_growth_rate(*jax.lax.stop_gradient((structure, aero, U))) if check_stability
              else jnp.asarray(jnp.nan, var.dtype))
    unstable = growth >= 0
    bad_U = ~(jnp.isfinite(U) & (U > 0))  # a traced U <= 0 (a concrete one is refused before)
    std, mstd = _safe_sqrt(var), _safe_sqrt(mvar)
    status = first_failure(
        (bad_U, RESULTS.out_of_range),
        (unstable, RESULTS.unstable),
        (~(jnp.all(jnp.isfinite(std)) & jnp.all(jnp.isfinite(mstd))), RESULTS.nonfinite),
    )
    # NaN by multiplication, not jnp.where: the gradient of a σ without an answer is NaN too (issue #30 item 10)
    poison = jnp.where(unstable | bad_U, jnp.nan, 1.0)
    std = std * poison
    mstd = mstd * poison
    return BuffetingResponse(f, Seta, Sq, std, mstd, m2, U, status, growth)
