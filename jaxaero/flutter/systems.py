"""Aeroelastic systems (structure + linear(ised) aerodynamics as functions of the mean wind speed U).

Every system is an ``eqx.Module`` whose array fields are differentiable parameters.  Two families:

* **State-space** systems ẋ = A(U) x, x = (η, η̇, ξ_1 … ξ_N) (modal displacements, velocities and the
  aerodynamic lag states).  All three share ONE assembly (:class:`AbstractSectionStateSpaceSystem`)
  from a section realisation :class:`jaxaero.forces.base.SectionStateSpace`
  F = F0 + K_a q + C_a q̇ + M_a q̈ + Σ_l E_l ξ_l,  ξ̇_l = q̇ − λ_l ξ_l;  they differ only in where the
  realisation comes from:

  - :class:`LinearModelSystem` — any :class:`~jaxaero.forces.base.AbstractLinearForceModel`, through its
    typed capability ``state_space(U)`` (LQS, LU/Roger RFA, MQS/MBM/CMBM, sums of them …);
  - :class:`RationalSystem` — a bare Roger RFA (:mod:`jaxaero.aero.rational`): K_a = ½ρU² S A1 T,
    C_a = ½ρUB S A2 T, M_a = ½ρB² S A3 T, E_l = ½ρU² S A_{l+3} T, λ_l = (U/B) d_l;
  - :class:`QuasiSteadySystem` — the tangent of a memoryless (possibly nonlinear) model,
    :func:`jaxaero.forces.base.linearise` (N = 0, M_a = 0).

  With modal matrices X̄ = Σ_n w_n Φ_nᵀ X Φ_n (strip integration, :func:`strip_tensor`) the equations are

      (M − M̄_a) η̈ + (C − C̄_a) η̇ + (K − K̄_a) η − Σ_l Ē_l ξ_l = 0,    ξ̇_l = η̇ − λ_l ξ_l,

  (the lag states are modal: q̇ = Φ η̇ at every node and λ_l is common to the nodes) and the flutter
  residual is E(U, ω) = (A(U) − iωI)/ω_ref.

* :class:`DerivativeSystem` — structure + 18 flutter derivatives vs K (tabulated, flat plate, RFA …):
  frequency dependent, analysed by p-k iteration and by the flutter determinant in (U, ω):
  F = Q_dim(ω) q with ``Q_dim = ½ρU²K² S (S_FD(K) + i D_FD(K)) T``, S = diag(B, B, B²),
  T = diag(1/B, 1/B, 1), K = Bω/U (:func:`jaxaero.aero.rational.fd_to_matrices`), and
  E(U, ω) = [−ω²M + iωC + K_s − Q_modal(U, ω)] / diag(K_s).

Capabilities used by the analyses (:mod:`.roots`), so no analysis switches on the system type:
``impedance(U, ω)`` (the residual matrix of E v = 0), ``seeding_sweep`` (the sweep that brackets the
flutter crossing, its valid branches and seed vectors), ``flutter_mode(v)`` (modal part of a root vector),
``k_out_of_range(U, ω)`` (flutter-derivative table policy) and ``divergence(U_max, sweep)`` (static
divergence speed and status).

**K outside the FD table.**  A :class:`~jaxaero.aero.derivatives.TabulatedFlutterDerivatives` with
``extrapolation="error"`` would raise inside ``jit``; the flutter routines instead evaluate such a table
with ``"clamp"`` (end values held) and flag ``RESULTS.k_out_of_range`` when K_cr is outside the table.
Tables built with ``"clamp"`` or ``"linear"`` are used as given (``k_out_of_range`` is still reported).
A table with the ``"quasi-steady"`` policy is used as given below its smallest K (the exact quasi-steady
limits blended into the first knot, not out of range) and its static divergence speed is computed
from the exact K → 0 limit, so it does not depend on where the table starts.
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float

from .._results import RESULTS, first_failure
from .._roots import newton_root
from .._validate import check_float64  # noqa: F401  (re-exported: the one float32 refusal)
from ..aero.derivatives import AbstractFlutterDerivatives, TabulatedFlutterDerivatives
from ..aero.rational import (
    RationalFunctionApproximation,
    fd_to_matrices,
    matrices_to_fd,
)
from ..conventions import reduced_frequency
from ..forces.base import (
    AbstractForceModel,
    AbstractLinearForceModel,
    SectionStateSpace,
    linearise,
)
from ..structure import AbstractStructure, MatrixStructure
from .sweeps import EigenSweep, eigen_sweep, mode_wise_sweep, pk_sweep, pk_track, still_air_modes

__all__ = [
    "AbstractFlutterSystem",
    "AbstractSectionStateSpaceSystem",
    "AbstractStateSpaceSystem",
    "DerivativeSystem",
    "LinearModelSystem",
    "QuasiSteadySystem",
    "RationalSystem",
    "Seeding",
    "ShiftedFlutterDerivatives",
    "TangentSystem",
    "modal_matrix",
    "shift_structure",
    "strip_tensor",
]


# ----------------------------------------------------------------------------------------------------
# Strip integration and modal matrices
# ----------------------------------------------------------------------------------------------------


def strip_tensor(structure: AbstractStructure) -> Float[Array, "3 3 modes modes"]:
    """G[i, j] = Σ_n w_n Φ_n[i, :]ᵀ Φ_n[j, :]: the modal matrix of a unit section term q_j → F_i."""
    phi = structure.mode_shapes
    return jnp.einsum("n,nim,njk->ijmk", structure.weights, phi, phi)


def modal_matrix(G, Qs):
    """Σ_ij Qs[..., i, j] G[i, j]: modal (modes, modes) matrix of the section matrix Qs (..., 3, 3)."""
    return jnp.einsum("...ij,ijmk->...mk", Qs, G.astype(jnp.result_type(Qs, G)))


def _scale_matrices(B):
    one = jnp.ones_like(B)
    S = jnp.stack([B, B, B**2])
    T = jnp.stack([1 / B, 1 / B, one])
    return S, T


# ----------------------------------------------------------------------------------------------------
# Flutter-derivative helpers
# ----------------------------------------------------------------------------------------------------


class ShiftedFlutterDerivatives(AbstractFlutterDerivatives):
    """Flutter derivatives referred to another rotation (reference) axis.

    ``base`` holds FDs about axis O; the new axis O' lies ``offset_chords``·B **downstream** of O.  With
    ē = offset_chords, the kinematics transform as z_O = z_O' + ē B θ and the moment as
    M_O' = M_O + ē B L (lift through O, upstream of O', is nose-up about O'), so in the non-dimensional
    form of :mod:`jaxaero.aero.rational` ``Q' = T_f Q T_q`` with
    ``T_q = [[1,0,0],[0,1,ē],[0,0,1]]`` and ``T_f = T_qᵀ``.  Since both are real,
    ``S_FD' = T_f S_FD T_q`` and ``D_FD' = T_f D_FD T_q``.  Exact for any K; differentiable in ē.
    """

    base: AbstractFlutterDerivatives
    offset_chords: Float[Array, ""]

    def __init__(self, base, offset_chords):
        self.base = base
        self.offset_chords = jnp.asarray(offset_chords, dtype=float)

    def __call__(self, K):
        stiff, damp = fd_to_matrices(self.base(K))
        e = self.offset_chords
        Tq = jnp.eye(3).at[1, 2].set(e)
        Tf = Tq.T
        return matrices_to_fd(Tf @ stiff @ Tq, Tf @ damp @ Tq)

    def with_held_ends(self) -> ShiftedFlutterDerivatives:
        """The same shift of ``base`` read with the flutter routines' out-of-range policy."""
        return ShiftedFlutterDerivatives(_safe_derivatives(self.base), self.offset_chords)

    def table_range(self):
        """(K_min, K_max) of the table behind ``base``."""
        return self.base.k_range()

    def k_range(self):
        return self.base.k_range()

    def quasi_steady_limit(self):
        """The base's K → 0 limit, shifted (the shift is real and K-independent, so it commutes with the
        reduced form)."""
        R = self.base.quasi_steady_limit()
        if R is None:
            return None
        stiff, damp = fd_to_matrices(R)
        Tq = jnp.eye(3).at[1, 2].set(self.offset_chords)
        return matrices_to_fd(Tq.T @ stiff @ Tq, Tq.T @ damp @ Tq)


def _safe_derivatives(fd: AbstractFlutterDerivatives) -> AbstractFlutterDerivatives:
    """The documented out-of-range policy: an ``"error"`` end of a table is evaluated with held end
    values (the ``"quasi-steady"`` low-K policy is kept)."""
    if isinstance(fd, (TabulatedFlutterDerivatives, ShiftedFlutterDerivatives)):
        return fd.with_held_ends()
    return fd


def _table_range(fd):
    """(K_min, K_max) where ``fd`` is defined by data or by a stated policy ((0, inf) for analytic
    derivatives, K_min = 0 for a table with the ``"quasi-steady"`` policy)."""
    return fd.k_range()


def shift_structure(structure: AbstractStructure, offset: float) -> MatrixStructure:
    """The same section structure described about an axis ``offset`` metres downstream of its current
    reference axis: q_old = T q_new with z_old = z_new + offset·θ.  The modal coordinates and the modal
    M, C, K are unchanged; the nodal mode shapes become Φ' = T⁻¹Φ.  With :class:`ShiftedFlutterDerivatives`
    (offset/B) the flutter determinant, hence U_cr, is invariant (a physical check of both
    transformations: the generalised force Φ'ᵀ T_f F = Φᵀ F since T_f = Tᵀ)."""
    Tinv = jnp.eye(3).at[1, 2].set(-offset)
    # modal coordinates unchanged; nodal shapes in the new reference: q_new = T⁻¹ q_old
    phi = jnp.einsum("ij,njm->nim", Tinv, structure.mode_shapes)
    return MatrixStructure(
        structure.mass_matrix(), structure.damping_matrix(), structure.stiffness_matrix(), phi, structure.weights
    )


# ----------------------------------------------------------------------------------------------------
# The abstract system
# ----------------------------------------------------------------------------------------------------


class Seeding(eqx.Module):
    """What a system's seeding sweep hands the root finder: the ``sweep``, the branches that may flutter
    (``valid`` (N,)), and the seed vectors of the residual's unknown v along the sweep (``vectors``
    (nU, n_v, N), n_v = the size of ``impedance``).  ``exact`` (static): the sweep's damping ratios are
    those of the system (state-space eigenvalues, p-k roots) rather than of an approximation (CMBM),
    whose crossings :func:`~jaxaero.flutter.flutter_speed` checks with :meth:`AbstractFlutterSystem.exact_sweep`
    in a window below the root it found."""

    sweep: EigenSweep
    valid: Bool[Array, " N"]
    vectors: Array
    exact: bool = eqx.field(static=True, default=True)


class AbstractFlutterSystem(eqx.Module):
    """Structure + aerodynamics as a function of the mean wind speed U (module docstring)."""

    structure: eqx.AbstractVar[AbstractStructure]

    @property
    def n_modes(self) -> int:
        return self.structure.n_modes

    def reference_omega(self):
        """Mean still-air circular frequency (rad/s), used to scale residuals."""
        m = jnp.diag(self.structure.mass_matrix())
        k = jnp.diag(self.structure.stiffness_matrix())
        return jnp.mean(jnp.sqrt(jnp.abs(k / m)))

    @abc.abstractmethod
    def chord(self):
        """Deck chord B (m) of the system's aerodynamics."""

    @abc.abstractmethod
    def impedance(self, U, omega) -> Array:
        """Complex residual matrix E(U, ω) (n_v, n_v), scaled to order one: E v = 0 at a flutter point
        (U m/s, ω rad/s, v the complex mode in the system's unknowns)."""

    @abc.abstractmethod
    def seeding_sweep(self, Us, *, seed: str, n_iter: int) -> Seeding:
        """The sweep along ``Us`` (m/s) that brackets the first flutter crossing (``seed`` and ``n_iter``
        select and tune it where a system has several)."""

    @abc.abstractmethod
    def flutter_mode(self, v) -> Array:
        """The modal part (n_modes,) of a root vector v of ``impedance``."""

    def exact_sweep(self, Us, seeding: Seeding, start, branches, *, n_iter: int) -> Seeding:
        """Exact damping of the ``branches`` (M,) of an approximate ``seeding`` (``exact=False``) along the
        speeds ``Us`` (m/s), tracked from their state at the sweep index ``start`` (below ``Us[0]``).  Only
        systems whose seeding can be approximate implement it."""
        raise NotImplementedError(f"{type(self).__name__}: seeding sweeps are exact, no exact_sweep needed")

    def k_out_of_range(self, U, omega) -> Bool[Array, ""]:
        """Whether the reduced frequency Bω/U at the flutter point lies outside the aerodynamic data
        (False unless the system reads a table)."""
        return jnp.asarray(False)

    @abc.abstractmethod
    def divergence(self, U_max, sweep: EigenSweep | None = None):
        """(U_divergence, status): static divergence speed (m/s) below ``U_max`` (NaN if none) and a
        :class:`~jaxaero._results.RESULTS` item (successful: found; no_instability: none below U_max;
        not_converged; nonfinite).  ``sweep``: a :meth:`seeding_sweep` to reuse where the system's
        method needs one."""


# ----------------------------------------------------------------------------------------------------
# State-space systems
# ----------------------------------------------------------------------------------------------------


class AbstractStateSpaceSystem(AbstractFlutterSystem):
    """A frequency-independent system ẋ = A(U) x; its first ``2 n_modes`` states are (η, η̇)."""

    @abc.abstractmethod
    def state_matrix(self, U) -> Array:
        """System matrix A(U) of ẋ = A x (structure plus aerodynamic states)."""

    @property
    @abc.abstractmethod
    def n_states(self) -> int:
        """Number of states (2 n_modes plus aerodynamic lag states)."""

    def impedance(self, U, omega):
        """E(U, ω) = A(U) − iωI, scaled by 1/ω_ref."""
        A = self.state_matrix(U)
        n = A.shape[0]
        return (A - 1j * omega * jnp.eye(n)) / self.reference_omega()

    def seeding_sweep(self, Us, *, seed: str = "cmbm", n_iter: int = 3) -> Seeding:
        """:func:`~jaxaero.flutter.sweeps.eigen_sweep` (exact eigenvalues; ``seed``/``n_iter`` unused);
        valid branches are oscillatory (Im λ > 0) all along the sweep (one of each conjugate pair)."""
        del seed, n_iter
        sw = eigen_sweep(self, Us)
        valid = jnp.imag(sw.eigenvalues).min(axis=0) > 0
        return Seeding(sw, valid, sw.eigenvectors)

    def flutter_mode(self, v):
        return v[: self.n_modes]

    def divergence(self, U_max, sweep: EigenSweep | None = None, *, rtol: float = 1e-12, atol: float = 1e-12,
                   max_steps: int = 40):
        """Static divergence: a real eigenvalue of A(U) through zero, i.e. det A(U) = Π λ changes sign.
        Bracketed on ``sweep`` (default: 200 speeds in (0, U_max]) and solved by Newton on
        det(A(U)/ω_ref) = 0 inside the bracket (:func:`jaxaero._roots.newton_root`; derivatives of
        U_divergence by the implicit function theorem)."""
        U_max = jnp.asarray(U_max, dtype=float)
        if sweep is None:
            Us = jnp.linspace(0.0, 1.0, 201)[1:] * U_max
            sweep = eigen_sweep(jax.lax.stop_gradient(self), Us)
        Us = sweep.U
        w_ref = jax.lax.stop_gradient(self.reference_omega())
        d = jnp.real(jnp.prod(sweep.eigenvalues / w_ref, axis=1))  # det(A/ω_ref) along the sweep
        sgn = jnp.sign(d)
        flip = sgn[1:] != sgn[:-1]
        k = jnp.argmax(flip)
        found = jnp.any(flip)
        lo, hi = Us[k], Us[k + 1]
        d0, d1 = d[k], d[k + 1]
        t = jnp.clip(d0 / jnp.where(d0 - d1 == 0, 1.0, d0 - d1), 0.0, 1.0)
        t = jnp.where(jnp.isfinite(t), t, 0.5)
        U0 = jax.lax.stop_gradient(jnp.where(found, lo + t * (hi - lo), U_max))
        scale = jax.lax.stop_gradient(jnp.maximum(jnp.abs(d0), jnp.abs(d1)))
        scale = jnp.where(jnp.isfinite(scale) & (scale > 0), scale, 1.0)
        sol = newton_root(_det_residual, U0, (self, w_ref, scale), rtol=rtol, atol=atol, max_steps=max_steps,
                          lower=jax.lax.stop_gradient(lo), upper=jax.lax.stop_gradient(hi))
        Ud = sol.value
        ok = found & (sol.status == RESULTS.successful) & (Ud <= U_max)
        status = first_failure(
            (~jnp.all(jnp.isfinite(sweep.eigenvalues)), RESULTS.nonfinite),
            (~found, RESULTS.no_instability),
            (sol.status != RESULTS.successful, RESULTS.not_converged),
            (Ud > U_max, RESULTS.no_instability),
        )
        return jnp.where(ok, Ud, jnp.nan), status


def _det_residual(U, args):
    system, w_ref, scale = args
    return jnp.real(jnp.linalg.det(system.state_matrix(U) / w_ref)) / scale


class AbstractSectionStateSpaceSystem(AbstractStateSpaceSystem):
    """A state-space system assembled from a section realisation (module docstring): subclasses say
    where ``section_state_space(U)`` comes from; the strip integration and the state matrix are shared."""

    @abc.abstractmethod
    def section_state_space(self, U) -> SectionStateSpace:
        """The section realisation at mean speed U (m/s)."""

    @property
    @abc.abstractmethod
    def n_lags(self) -> int:
        """Number N of aerodynamic lag poles (static)."""

    @property
    def n_states(self):
        return (2 + self.n_lags) * self.n_modes

    def modal_realisation(self, U):
        """Modal (K̄_a, C̄_a, M̄_a) (m, m), lag rates λ (N,) 1/s and Ē (N, m, m) at U."""
        ss = self.section_state_space(U)
        G = strip_tensor(self.structure)
        return (modal_matrix(G, ss.stiffness), modal_matrix(G, ss.damping), modal_matrix(G, ss.mass),
                ss.lag_rates, modal_matrix(G, ss.lag_outputs))

    def state_matrix(self, U):
        """A(U) of x = (η, η̇, ξ_1 … ξ_N) (module docstring)."""
        U = jnp.asarray(U, dtype=float)
        Ka, Ca, Ma, lam, E = self.modal_realisation(U)
        st = self.structure
        n, N = self.n_modes, self.n_lags
        rhs = jnp.concatenate([-(st.stiffness_matrix() - Ka), -(st.damping_matrix() - Ca)] + [E[k] for k in range(N)],
                              axis=1)
        acc = jnp.linalg.solve(st.mass_matrix() - Ma, rhs)
        I = jnp.eye(n)
        Z = jnp.zeros((n, n))
        rows = [jnp.concatenate([Z, I] + [Z] * N, axis=1), acc]
        for k in range(N):
            blocks = [Z, I] + [-lam[k] * I if j == k else Z for j in range(N)]
            rows.append(jnp.concatenate(blocks, axis=1))
        return jnp.concatenate(rows, axis=0)


class LinearModelSystem(AbstractSectionStateSpaceSystem):
    """Structure + any linear force model (:class:`~jaxaero.forces.base.AbstractLinearForceModel`) through
    its realisation ``model.state_space(U)``: LQS (N = 0), LU with Roger RFA lag states, MQS/MBM/CMBM,
    sums of linear models.  ``model.B`` is the chord (m)."""

    structure: AbstractStructure
    model: eqx.Module  # an AbstractLinearForceModel; __check_init__ rejects anything else with a ValueError

    def __check_init__(self):
        if not isinstance(self.model, AbstractLinearForceModel):
            raise ValueError(
                f"LinearModelSystem.model: needs an AbstractLinearForceModel (a state_space(U) realisation), got "
                f"{type(self.model).__name__}; for the tangent of a memoryless nonlinear model use QuasiSteadySystem"
            )

    @property
    def n_lags(self):
        return _n_lags(self.model)

    def chord(self):
        return self.model.B

    def section_state_space(self, U):
        return self.model.state_space(U)


def _n_lags(model: AbstractLinearForceModel) -> int:
    """Static number of lag states of a linear model's realisation (by shape evaluation, no FLOPs)."""
    return jax.eval_shape(lambda m: m.state_space(jnp.asarray(1.0)), model).lag_rates.shape[0]


class QuasiSteadySystem(AbstractSectionStateSpaceSystem):
    """Structure + memoryless linear(ised) force model (e.g. LQS, or the tangent of QS/CQS):
    f = K̄_a(U) η + C̄_a(U) η̇ with the section tangent matrices of :func:`jaxaero.forces.base.linearise`
    strip-integrated to modal ones (N = 0)."""

    structure: AbstractStructure
    model: AbstractForceModel

    def __check_init__(self):
        if isinstance(self.model, AbstractLinearForceModel) and _n_lags(self.model) > 0:
            raise ValueError(
                f"QuasiSteadySystem.model: {type(self.model).__name__} has {_n_lags(self.model)} aerodynamic lag "
                "states, which a memoryless linearisation would drop; use LinearModelSystem(structure, model)"
            )

    @property
    def n_lags(self):
        return 0

    def chord(self):
        return self.model.B

    def section_state_space(self, U):
        lin = linearise(self.model, U)
        return SectionStateSpace(lin.static, lin.stiffness, lin.damping)

    def aero_matrices(self, U):
        """Modal (K̄_a, C̄_a) at U."""
        Ka, Ca, _, _, _ = self.modal_realisation(U)
        return Ka, Ca


class TangentSystem(AbstractSectionStateSpaceSystem):
    """Structure + any force model through its tangent at the static equilibrium of each mean speed U: the
    still deck's equilibrium q_s(U) (:func:`jaxaero.forces.hysteresis.static_equilibrium`, Newton with
    implicit derivatives), then the section realisation of the model linearised there — the model's own
    ``linearised(U, q0)`` when it has one (e.g. :class:`~jaxaero.forces.hysteresis.DianaHysteresis`: added
    mass and the ψ̇* terms included, the threshold element off), else the memoryless tangent of
    :func:`jaxaero.forces.base.linearise` about the equilibrium rotation (QS, CQS, skew models).  For a
    linear model this is :class:`LinearModelSystem`; for QS it differs from :class:`QuasiSteadySystem` (the
    tangent about the undeflected deck) by the static rotation θ_s(U) at which C′ is read.  Sections only
    (one node: the equilibrium rotation is one angle)."""

    structure: AbstractStructure
    model: AbstractForceModel

    def __check_init__(self):
        if self.structure.n_nodes != 1:
            raise ValueError(f"TangentSystem.structure: {self.structure.n_nodes} nodes; the tangent at the static "
                             "equilibrium is implemented for one-node (section) structures")

    @property
    def n_lags(self):
        return 0

    def chord(self):
        return self.model.B

    def equilibrium(self, U):
        """The section displacements q_s (3,) (m, m, rad) of the static equilibrium at U (m/s)."""
        from ..forces.hysteresis import static_equilibrium

        eq = static_equilibrium(self.structure, self.model, U, throw=False)
        return self.structure.node_displacements(eq.eta)[0]

    def section_state_space(self, U):
        U = jnp.asarray(U, dtype=float)
        q_s = self.equilibrium(U)
        if hasattr(self.model, "linearised"):
            ss = self.model.linearised(U, q_s).state_space()
            return SectionStateSpace(ss.static, ss.stiffness, ss.damping, ss.mass)
        lin = linearise(self.model, U, alpha_offset=q_s[2])
        return SectionStateSpace(lin.static, lin.stiffness, lin.damping)


class RationalSystem(AbstractSectionStateSpaceSystem):
    """Structure + Roger RFA with lag states (:mod:`jaxaero.aero.rational`), chord B (m), air density rho
    (kg/m³): the realisation K_a = ½ρU² S A1 T, C_a = ½ρUB S A2 T, M_a = ½ρB² S A3 T,
    E_l = ½ρU² S A_{l+3} T, λ_l = (U/B) d_l, so that

        (M − ½ρB² Ā3) η̈ + (C − ½ρUB Ā2) η̇ + (K − ½ρU² Ā1) η − ½ρU² Σ_n Ā_{n+3} ξ_n = 0,
        ξ̇_n = η̇ − (U/B) d_n ξ_n,

    state x = (η, η̇, ξ_1, …, ξ_N), n_states = (2 + N) n_modes.
    """

    structure: AbstractStructure
    rfa: RationalFunctionApproximation
    B: Float[Array, ""]
    rho: Float[Array, ""]

    def __init__(self, structure, rfa, B, rho):
        self.structure = structure
        self.rfa = rfa
        self.B = jnp.asarray(B, dtype=float)
        self.rho = jnp.asarray(rho, dtype=float)

    @property
    def n_lags(self):
        return self.rfa.n_lags

    def chord(self):
        return self.B

    def section_state_space(self, U):
        U = jnp.asarray(U, dtype=float)
        S, T = _scale_matrices(self.B)
        A = self.rfa.A
        Ad = jnp.broadcast_to(S[:, None], A.shape) * A * jnp.broadcast_to(T[None, :], A.shape)  # explicit
        q = 0.5 * self.rho
        return SectionStateSpace(
            jnp.zeros(3), q * U**2 * Ad[0], q * U * self.B * Ad[1], q * self.B**2 * Ad[2],
            (U / self.B) * self.rfa.d, q * U**2 * Ad[3:],
        )

    def modal_rfa(self):
        """Ā_k = Σ_n w_n Φ_nᵀ S A_k T Φ_n (3 + N, m, m)."""
        S, T = _scale_matrices(self.B)
        G = strip_tensor(self.structure)
        A = self.rfa.A
        Ad = jnp.broadcast_to(S[:, None], A.shape) * A * jnp.broadcast_to(T[None, :], A.shape)  # explicit
        return modal_matrix(G, Ad)


# ----------------------------------------------------------------------------------------------------
# Flutter-derivative system
# ----------------------------------------------------------------------------------------------------


class DerivativeSystem(AbstractFlutterSystem):
    """Structure + 18 flutter derivatives (scanlan-up, ``fd(K) -> (..., 3, 6)``) of the section, chord B
    (m), air density rho (kg/m³).  Frequency dependent: p-k and flutter-determinant analysis."""

    structure: AbstractStructure
    derivatives: AbstractFlutterDerivatives
    B: Float[Array, ""]
    rho: Float[Array, ""]

    def __init__(self, structure, derivatives, B, rho):
        self.structure = structure
        self.derivatives = derivatives
        self.B = jnp.asarray(B, dtype=float)
        self.rho = jnp.asarray(rho, dtype=float)

    def chord(self):
        return self.B

    def k_range(self):
        """(K_min, K_max) of the flutter-derivative table ((0, inf) for analytic derivatives)."""
        return _table_range(self.derivatives)

    def section_matrix(self, U, omega, K=None):
        """Complex section matrix Q_dim(U, ω) (…, 3, 3): F = Q_dim q for harmonic motion at ω (rad/s).
        ``K`` overrides the reduced frequency at which the FDs are read (MBM/CMBM)."""
        K = reduced_frequency(omega, U, self.B) if K is None else K
        # FD models reject K <= 0 / NaN with a run-time error; read them at a harmless K instead and
        # propagate NaN, so one bad design (or a p-k iterate) cannot abort a vmapped batch.
        good = jnp.isfinite(K) & (K > 0)
        fd = _safe_derivatives(self.derivatives)(jnp.where(good, K, 1.0))
        fd = jnp.where(good[..., None, None], fd, jnp.nan)
        stiff, damp = fd_to_matrices(fd)
        S, T = _scale_matrices(self.B)
        fac = (0.5 * self.rho * U**2 * K**2)[..., None, None]
        S, T = jnp.broadcast_to(S[:, None], stiff.shape), jnp.broadcast_to(T[None, :], stiff.shape)  # explicit
        return fac * S * (stiff + 1j * damp) * T

    def modal_aero(self, U, omega, K=None):
        """Modal (Ka, Ca) with f = Ka η + Ca η̇ for harmonic motion at ω: Ka = Re Q, Ca = Im Q / ω."""
        Qm = modal_matrix(strip_tensor(self.structure), self.section_matrix(U, omega, K))
        return jnp.real(Qm), jnp.imag(Qm) / omega

    def pk_state_matrix(self, U, omega):
        """State matrix of x = (η, η̇) with the aerodynamic matrices frozen at ω (p-k iteration)."""
        Ka, Ca = self.modal_aero(U, omega)
        return self.structure.state_matrix(Ka, Ca)

    def mode_wise_aero(self, U, omegas, coupled: bool = True):
        """Modal aerodynamic (K_a, C_a) whose column j (force due to mode j's motion) uses the FDs at
        K_j = B ω_j/U (MBM/CMBM, K17 §2.4); ``coupled=False`` keeps only the diagonal (modal self-excited)
        terms.  ``omegas`` (n_modes,) rad/s."""
        K = reduced_frequency(omegas, U, self.B)  # (n,)
        Qs = self.section_matrix(U, omegas, K)  # (n, 3, 3): section matrix at each mode's frequency
        G = strip_tensor(self.structure)
        Qm_all = modal_matrix(G, Qs)  # (n, m, m): column j of entry j is what we want
        n = self.n_modes
        cols = jnp.arange(n)
        Qm = Qm_all[cols, :, cols].T  # Qm[:, j] = Qm_all[j][:, j]
        if not coupled:
            Qm = jnp.diag(jnp.diag(Qm))
        return jnp.real(Qm), jnp.imag(Qm) / omegas[None, :]

    def mode_wise_state_matrix(self, U, omegas, coupled: bool = True):
        """State matrix with the modal aerodynamic matrices of :meth:`mode_wise_aero`."""
        return self.structure.state_matrix(*self.mode_wise_aero(U, omegas, coupled))

    def impedance(self, U, omega):
        """E(U, ω) = −ω²M + iωC + K_s − Q_modal(U, ω), rows scaled by 1/diag(K_s)."""
        st = self.structure
        Qm = modal_matrix(strip_tensor(st), self.section_matrix(U, omega))
        E = -(omega**2) * st.mass_matrix() + 1j * omega * st.damping_matrix() + st.stiffness_matrix() - Qm
        return E / jnp.diag(st.stiffness_matrix())[:, None]

    def seeding_sweep(self, Us, *, seed: str = "cmbm", n_iter: int = 3) -> Seeding:
        """``seed="cmbm"``: one eigen solution per speed and iteration with each mode's aerodynamic column
        at that mode's in-wind frequency (the CMBM matrix, ``n_iter`` iterations, warm-started) — n_modes
        times cheaper than p-k and within a fraction of a percent of it; ``seed="pk"``:
        :func:`~jaxaero.flutter.sweeps.pk_sweep`.  Every branch is valid; seeds are the displacement
        parts of the eigenvectors."""
        if seed == "pk":
            sw = pk_sweep(self, Us, n_iter=n_iter)
        elif seed == "cmbm":
            sw = mode_wise_sweep(self, Us, cmbm=True, n_iter=n_iter, coupled=True)
        else:
            raise ValueError(f"DerivativeSystem.seeding_sweep: seed must be 'cmbm' or 'pk', got {seed!r}")
        n = self.n_modes
        return Seeding(sw, jnp.ones(n, bool), sw.eigenvectors[:, :n, :], exact=seed == "pk")

    def exact_sweep(self, Us, seeding: Seeding, start, branches, *, n_iter: int = 3) -> Seeding:
        """p-k roots (:func:`~jaxaero.flutter.sweeps.pk_track`) of the ``branches`` of a CMBM ``seeding``
        along ``Us``, warm-started from their CMBM frequency and eigenvector at sweep index ``start``."""
        sw = seeding.sweep
        om0 = jnp.imag(sw.eigenvalues[start, branches])
        V0 = sw.eigenvectors[start][:, branches]
        floor = jnp.imag(still_air_modes(self.structure)[0])[branches]
        pk = pk_track(self, Us, jnp.maximum(om0, 0.05 * floor), V0, n_iter, floor)
        n = self.n_modes
        return Seeding(pk, jnp.ones(branches.shape[0], bool), pk.eigenvectors[:, :n, :])

    def flutter_mode(self, v):
        return v

    def k_out_of_range(self, U, omega):
        Kmin, Kmax = self.k_range()
        Kc = reduced_frequency(omega, U, self.B)
        return (Kc < Kmin) | (Kc > Kmax)

    def static_stiffness_slope(self):
        """Modal aerodynamic stiffness per U² at K → 0: the exact limit ``lim K² S_FD`` where the
        derivatives know it (:meth:`~jaxaero.aero.derivatives.AbstractFlutterDerivatives.quasi_steady_limit`:
        quasi-steady FDs, tables with the ``"quasi-steady"`` policy — then independent of where the table
        starts), else read at the table's smallest K (or K = 1e-4 for analytic derivatives)."""
        S, T = _scale_matrices(self.B)
        R = self.derivatives.quasi_steady_limit()
        if R is not None:
            stiff, _ = fd_to_matrices(R)
            sec = 0.5 * self.rho * S[:, None] * stiff * T[None, :]
        else:
            Kmin, _ = self.k_range()
            K0 = jnp.maximum(Kmin, 1e-4)
            stiff, _ = fd_to_matrices(_safe_derivatives(self.derivatives)(K0))
            sec = 0.5 * self.rho * K0**2 * S[:, None] * stiff * T[None, :]
        return modal_matrix(strip_tensor(self.structure), sec)

    def divergence(self, U_max, sweep: EigenSweep | None = None):
        """K_s − U² K̄_a0 singular: U_div = 1/√λ_max of K_s⁻¹ K̄_a0 (real positive eigenvalues; K̄_a0 the
        modal static aerodynamic stiffness per U², :meth:`static_stiffness_slope`); closed form, no sweep.
        Differentiable once (JAX's eigenvalue derivative; second derivatives would need eigenvector
        derivatives, which JAX refuses for non-symmetric matrices)."""
        del sweep
        Ks = self.structure.stiffness_matrix()
        lam = jnp.linalg.eigvals(jnp.linalg.solve(Ks, self.static_stiffness_slope()))
        real_pos = (jnp.abs(jnp.imag(lam)) <= 1e-9 * jnp.abs(lam)) & (jnp.real(lam) > 0)
        lmax = jnp.max(jnp.where(real_pos, jnp.real(lam), 0.0))
        Ud = jnp.where(lmax > 0, 1.0 / jnp.sqrt(jnp.where(lmax > 0, lmax, 1.0)), jnp.nan)
        Ud = jnp.where(Ud <= U_max, Ud, jnp.nan)
        status = first_failure((~jnp.all(jnp.isfinite(lam)), RESULTS.nonfinite),
                               (~jnp.isfinite(Ud), RESULTS.no_instability))
        return Ud, status
