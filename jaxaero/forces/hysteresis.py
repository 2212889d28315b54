"""Diana's nonlinear hysteresis force model (D10 §4, eqs. 4–5, rheological element of §4.2 / Fig. 13).

Instantaneous angle of attack (D10 eq. 4; D10 writes v for the along-wind fluctuation, we write u):

    ψ = α0 + θ + φ,   φ = atan2(W_r, U_r),   W_r = w − ż + b* θ̇,   U_r = U + u − ẏ,   b* = B/2,

i.e. the relative wind seen by the point b* downstream of the rotation axis, as in
:mod:`jaxaero.forces.quasi_steady` with one aerodynamic centre m = b*/B for all three components.  Its
rate, non-dimensionalised by the mean speed U and the chord B (so one β set spans V* = 7–200), is

    ψ̇* = (B/U) ψ̇,   ψ̇ = θ̇ + (U_r Ẇ_r − W_r U̇_r)/(U_r² + W_r²),   Ẇ_r = ẇ − z̈ + b* θ̈,  U̇_r = u̇ − ÿ.

Coefficients (D10 eq. 5) for j = D, L, M, with Δψ = ψ − ψ_ref (ψ_ref defaults to α0; a polynomial in
the absolute ψ, as printed in D10, is the same model after an exact change of polynomial basis):

    C_j = C_j^static(ψ) + β_j1 + β_j2 Δψ + β_j3 ψ̇* + β_j4 Δψ² + β_j5 Δψ ψ̇* + β_j6 Δψ³ + β_j7 Δψ² ψ̇*
          + c_j g(ψ_peak) h(ψ̇*)                                                   (rheological element)

Rheological element (D10 §4.2, Fig. 13): a viscous element, C_j ⊃ c_j ψ̇*, switched on when ψ exceeds
ψ_threshold as ψ̇ turns negative (condition 1) and kept on while ψ̇ < 0 (condition 2).  With c_j > 0 it
is a *negative* damper: over a cycle it adds ∮ c_j ψ̇* dψ = c_j (B/U) ∫_{ψ̇<0} ψ̇² dt > 0 (energy in).
It is written through a memory state ψ_peak, the value of ψ at the last sample where ψ̇ ≥ 0 (so while
ψ̇ < 0 it holds the last maximum of ψ):

* sharp mode (``mode="sharp"``): a discrete latch ``latch = [ψ_peak > ψ_threshold]`` kept in the state
  and updated once per time step (``update``), g = latch and h(ψ̇*) = min(ψ̇*, 0);
* smooth mode (``mode="smooth"``): g = σ(s (ψ_peak − ψ_threshold)/δψ) and h = ψ̇* σ(−s ψ̇*/δψ̇*), with
  the explicit sharpness s and gate widths δψ (rad), δψ̇* (dimensionless); differentiable in
  ψ_threshold and c_j, and → the sharp element as s → ∞ (``tests/test_hysteresis.py``).

Forces per unit length from the coefficients with the relative wind (as QS, relative-wind axes
projected on the fixed axes), U_T² = U_r² + W_r²:

    F_D = ½ρU_T²B C_D,  F_L = ½ρU_T²B C_L,  M = ½ρU_T²B² C_M,
    D = F_D cos φ − F_L sin φ,   L = F_D sin φ + F_L cos φ.

Rates of the wind: every :class:`~jaxaero.kinematics.WindSample` carries u̇ and ẇ (``u_dot``, ``w_dot``),
computed exactly by the wind itself (forward-mode AD of its components in t), so the model needs no
wrapper and turbulence can never be mistaken for a steady wind.  Accelerations come from ``kin.qddot``:
exact in ``simulate_forced`` (the motion's analytic q̈); in the coupled ``simulate`` the section accelerations
of the previous Runge–Kutta stage (an explicit one-stage lag, accurate because the aerodynamic added inertia
is tiny next to the deck's mass).

Small-amplitude torsional motion θ = A sin ωt about ψ_ref (element off) gives the Zasso torsional
derivatives (M = ½ρU²B²(−a2* Bθ̇/U + a3* θ), K = Bω/U, see :func:`torsional_derivatives`):

    a2* = −[β_M3 + (b*/B)(C_M′(ψ_ref) + β_M2)],     a3* = C_M′(ψ_ref) + β_M2 − β_M3 (b*/B) K².

Units: ψ, ψ_threshold, α0 in rad; forces N/m, moment N·m/m; signs of ``jaxaero.conventions``.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._results import RESULTS, maybe_throw, status_message
from .._roots import newton_root
from .._validate import check_finite, check_positive, check_shape, is_concrete
from ..aero.static import AbstractStaticCoefficients, TabulatedStaticCoefficients
from ..conventions import vstar_to_K
from .base import AbstractForceModel, AbstractLinearForceModel, Kinematics, SectionStateSpace, WindSample

__all__ = [
    "HysteresisState",
    "DianaHysteresis",
    "LinearisedDianaHysteresis",
    "polynomial_basis",
    "element_gate",
    "torsional_derivatives",
    "N_BETA",
    "MODES",
    "StaticEquilibrium",
    "static_equilibrium",
    "diana2010_demonstration",
]

#: Number of polynomial coefficients per force component in D10 eq. 5.
N_BETA = 7
MODES = ("sharp", "smooth")


# ----------------------------------------------------------------------------------------------------
# Pieces shared with identification
# ----------------------------------------------------------------------------------------------------


def polynomial_basis(dpsi, rate):
    """The seven regressors of D10 eq. 5, (..., 7): (1, Δψ, ψ̇*, Δψ², Δψψ̇*, Δψ³, Δψ²ψ̇*)."""
    dpsi = jnp.asarray(dpsi)
    rate = jnp.asarray(rate)
    one = jnp.ones_like(dpsi + rate)
    return jnp.stack([one, dpsi * one, rate * one, dpsi**2, dpsi * rate, dpsi**3, dpsi**2 * rate], axis=-1)


def _sigmoid(x):
    return jax.nn.sigmoid(x)


def element_gate(psi_peak, rate, latch, psi_threshold, sharpness, mode, psi_width, rate_width):
    """g(ψ_peak)·h(ψ̇*) of the rheological element (module docstring); shape of ``rate``.

    ``mode="sharp"``: latch·min(ψ̇*, 0) (``latch`` is the state's discrete flag);
    ``mode="smooth"``: σ(s(ψ_peak − ψ_th)/δψ) · ψ̇* σ(−s ψ̇*/δψ̇*).
    """
    if mode == "sharp":
        return latch * jnp.minimum(rate, 0.0)
    g = _sigmoid(sharpness * (psi_peak - psi_threshold) / psi_width)
    return g * rate * _sigmoid(-sharpness * rate / rate_width)


def torsional_derivatives(model: "DianaHysteresis", vstar):
    """Zasso torsional flutter derivatives (a2*, a3*) of the model linearised for small torsional
    motion about ψ_ref at reduced velocity ``vstar`` = U/(fB) (element off; derivation in the module
    docstring).  a2* > 0 is positive aerodynamic damping (D10: a2* < 0 at θm = 6° is the instability)."""
    vstar = jnp.asarray(vstar, dtype=float)
    K = vstar_to_K(vstar)
    m = model.b_star / model.B
    slope = model.static.derivative(model.psi_ref)[2] + model.beta[2, 1]
    a2 = -(model.beta[2, 2] + m * slope)
    a3 = slope - model.beta[2, 2] * m * K**2
    return a2, a3


# ----------------------------------------------------------------------------------------------------
# The force model
# ----------------------------------------------------------------------------------------------------


class HysteresisState(eqx.Module):
    """Internal state: ``psi_peak`` (rad), ψ at the last step with ψ̇ ≥ 0 (the held maximum while
    ψ̇ < 0), and ``latch`` (0.0 or 1.0), the sharp element's switch [ψ_peak > ψ_threshold]."""

    psi_peak: Float[Array, "..."]
    latch: Float[Array, "..."]


class DianaHysteresis(AbstractForceModel):
    """Diana's nonlinear hysteresis model (D10 eqs. 4–5 and the rheological element of §4.2).

    Fields (all arrays are differentiable parameters):
        static: static coefficients C^static(ψ) (absolute ψ, rad).
        beta: (3, 7) β_{j,k}, row j = D, L, M, column k = 1…7 of D10 eq. 5 (dimensionless; powers of
            Δψ in rad, ψ̇* = ψ̇B/U).
        psi_threshold: ψ_threshold (rad, absolute angle of attack).
        element_damping: (3,) c_j of the rheological element (dimensionless; > 0 pumps energy).
        sharpness: s of the smooth gates (dimensionless, > 0); unused in sharp mode.
        B: chord (m).  rho: air density (kg/m³).  alpha0: mean incidence (rad).
        psi_ref: expansion angle of the polynomial (rad; default alpha0).
        b_star: length b* of D10 eq. 4 (m; default B/2).
        mode: ``"sharp"`` (discrete latch) or ``"smooth"`` (sigmoid gates), static.
        psi_width, rate_width: gate widths δψ (rad, default 1°) and δψ̇* (default 0.01), static.
    """

    static: AbstractStaticCoefficients
    beta: Float[Array, "3 7"]
    psi_threshold: Float[Array, ""]
    element_damping: Float[Array, " 3"]
    sharpness: Float[Array, ""]
    B: Float[Array, ""]
    rho: Float[Array, ""]
    alpha0: Float[Array, ""]
    psi_ref: Float[Array, ""]
    b_star: Float[Array, ""]
    mode: str = eqx.field(static=True)
    psi_width: float = eqx.field(static=True)
    rate_width: float = eqx.field(static=True)

    def __init__(
        self,
        static,
        B,
        *,
        beta=None,
        psi_threshold=math.inf,
        element_damping=0.0,
        sharpness=10.0,
        rho=1.225,
        alpha0=0.0,
        psi_ref=None,
        b_star=None,
        mode="sharp",
        psi_width=math.radians(1.0),
        rate_width=0.01,
    ):
        self.static = static
        self.B = jnp.asarray(B, dtype=float)
        self.beta = jnp.zeros((3, N_BETA)) if beta is None else jnp.asarray(beta, dtype=float)
        # An infinite threshold (element never switched on) is allowed; stored as a large finite angle
        # so gradients and the smooth gate stay finite.
        pt = jnp.asarray(psi_threshold, dtype=float)
        if is_concrete(pt) and np.ndim(pt) == 0 and np.isposinf(np.asarray(pt)):
            pt = jnp.asarray(1e3)
        self.psi_threshold = pt
        self.element_damping = jnp.broadcast_to(jnp.asarray(element_damping, dtype=float), (3,))
        self.sharpness = jnp.asarray(sharpness, dtype=float)
        self.rho = jnp.asarray(rho, dtype=float)
        self.alpha0 = jnp.asarray(alpha0, dtype=float)
        self.psi_ref = self.alpha0 if psi_ref is None else jnp.asarray(psi_ref, dtype=float)
        self.b_star = self.B / 2 if b_star is None else jnp.asarray(b_star, dtype=float)
        self.mode = mode
        self.psi_width = float(psi_width)
        self.rate_width = float(rate_width)

    def __check_init__(self):
        where = "DianaHysteresis."
        if not isinstance(self.static, AbstractStaticCoefficients):
            raise ValueError(f"{where}static must be an AbstractStaticCoefficients, got {type(self.static).__name__}")
        if self.mode not in MODES:
            raise ValueError(f"{where}mode must be one of {MODES}, got {self.mode!r}")
        check_shape("beta", self.beta, (3, N_BETA), where)
        check_finite("beta", self.beta, where)
        check_shape("psi_threshold", self.psi_threshold, (), where)
        check_finite("psi_threshold", self.psi_threshold, where)
        check_finite("element_damping", self.element_damping, where)
        check_positive("sharpness", self.sharpness, where)
        check_positive("B", self.B, where)
        check_positive("rho", self.rho, where)
        check_finite("alpha0", self.alpha0, where)
        check_finite("psi_ref", self.psi_ref, where)
        check_positive("b_star", self.b_star, where)
        check_positive("psi_width", self.psi_width, where)
        check_positive("rate_width", self.rate_width, where)

    # -- kinematics of the flow ------------------------------------------------------------------

    def angle_of_attack(self, kin: Kinematics, wind: WindSample):
        """(ψ [rad], ψ̇* = ψ̇B/U, φ [rad], U_T² [m²/s²]) of D10 eq. 4, each of the node shape (...)."""
        ydot, zdot, thdot = kin.qdot[..., 0], kin.qdot[..., 1], kin.qdot[..., 2]
        yddot, zddot, thddot = kin.qddot[..., 0], kin.qddot[..., 1], kin.qddot[..., 2]
        udot, wdot = wind.u_dot, wind.w_dot
        Ur = wind.U + wind.u - ydot
        Wr = wind.w - zdot + self.b_star * thdot
        Urd = udot - yddot
        Wrd = wdot - zddot + self.b_star * thddot
        UT2 = Ur**2 + Wr**2
        phi = jnp.arctan2(Wr, Ur)
        psi = self.alpha0 + kin.q[..., 2] + phi
        psidot = thdot + (Ur * Wrd - Wr * Urd) / UT2
        return psi, psidot * self.B / wind.U, phi, UT2

    # -- coefficients ----------------------------------------------------------------------------

    def polynomial(self, psi, rate):
        """β part of eq. 5, (..., 3)."""
        return polynomial_basis(psi - self.psi_ref, rate) @ self.beta.T

    def element(self, psi_peak, rate, latch):
        """Rheological-element part c_j g h, (..., 3)."""
        gh = element_gate(
            psi_peak, rate, latch, self.psi_threshold, self.sharpness, self.mode, self.psi_width, self.rate_width
        )
        return gh[..., None] * jnp.broadcast_to(self.element_damping, gh.shape + (3,))

    def coefficients(self, psi, rate, psi_peak, latch=None):
        """C_j(ψ, ψ̇*) of eq. 5 plus the element, (..., 3) = (C_D, C_L, C_M) in relative-wind axes.
        ``latch`` defaults to [ψ_peak > ψ_threshold] (the value ``update`` stores)."""
        if latch is None:
            latch = (psi_peak > self.psi_threshold).astype(jnp.result_type(psi, float))
        return self.static(psi) + self.polynomial(psi, rate) + self.element(psi_peak, rate, latch)

    # -- protocol --------------------------------------------------------------------------------

    def init(self, kin0: Kinematics, wind0: WindSample) -> HysteresisState:
        psi, _, _, _ = self.angle_of_attack(kin0, wind0)
        return HysteresisState(psi, (psi > self.psi_threshold).astype(psi.dtype))

    def forces(self, state: HysteresisState, t, kin: Kinematics, wind: WindSample):
        psi, rate, phi, UT2 = self.angle_of_attack(kin, wind)
        C = self.coefficients(psi, rate, state.psi_peak, state.latch)
        q = 0.5 * self.rho * UT2 * self.B
        FD, FL, FM = q * C[..., 0], q * C[..., 1], q * self.B * C[..., 2]
        c, s = jnp.cos(phi), jnp.sin(phi)
        return jnp.stack([FD * c - FL * s, FD * s + FL * c, FM], axis=-1)

    def state_derivative(self, state, t, kin, wind):
        return jax.tree_util.tree_map(jnp.zeros_like, state)

    def update(self, state: HysteresisState, t, kin: Kinematics, wind: WindSample) -> HysteresisState:
        """Once per step: ψ_peak ← ψ while ψ̇ ≥ 0 (held while ψ̇ < 0); latch ← [ψ_peak > ψ_threshold]."""
        psi, rate, _, _ = self.angle_of_attack(kin, wind)
        peak = jnp.where(rate >= 0, psi, state.psi_peak)
        return HysteresisState(peak, (peak > self.psi_threshold).astype(psi.dtype))

    # -- variants ----------------------------------------------------------------------------------

    def with_mode(self, mode: str, sharpness=None) -> "DianaHysteresis":
        """The same model with the element in ``mode`` ("sharp" or "smooth") and, optionally, another
        ``sharpness`` (``mode`` is a static field, so the model is rebuilt rather than edited in place)."""
        return DianaHysteresis(
            self.static, self.B, beta=self.beta, psi_threshold=self.psi_threshold,
            element_damping=self.element_damping, sharpness=self.sharpness if sharpness is None else sharpness,
            rho=self.rho, alpha0=self.alpha0, psi_ref=self.psi_ref, b_star=self.b_star, mode=mode,
            psi_width=self.psi_width, rate_width=self.rate_width)

    def without_element(self) -> "DianaHysteresis":
        """The polynomial model alone (D10 Fig. 20a): c_j = 0."""
        return eqx.tree_at(lambda m: m.element_damping, self, jnp.zeros(3))

    def linearised(self, U, q0=(0.0, 0.0, 0.0)) -> "LinearisedDianaHysteresis":
        """Tangent linear model about a still deck at ``q0`` in mean wind ``U`` (element off)."""
        return LinearisedDianaHysteresis(self.without_element(), U, q0)


class LinearisedDianaHysteresis(AbstractLinearForceModel):
    """Tangent linear model of :class:`DianaHysteresis` (element off) about a still deck at ``q0`` in the
    steady mean wind ``U``: F = F0 + ∂F/∂(q, q̇, q̈, u, w, u̇, ẇ)·(δq, q̇, q̈, u, w, u̇, ẇ), evaluated by one
    forward-mode JVP per call.  Linear in every input: the "linear model" beside the nonlinear one
    (response proportional to the excitation)."""

    model: DianaHysteresis
    U: Float[Array, ""]
    q0: Float[Array, " 3"]

    def __init__(self, model, U, q0=(0.0, 0.0, 0.0)):
        self.model = model
        self.U = jnp.asarray(U, dtype=float)
        self.q0 = jnp.asarray(q0, dtype=float)

    def __check_init__(self):
        check_positive("U", self.U, "LinearisedDianaHysteresis.")
        check_shape("q0", self.q0, (3,), "LinearisedDianaHysteresis.")

    def _f(self, q, qd, qdd, u, w, ud, wd):
        kin = Kinematics(q, qd, qdd)
        z = jnp.zeros_like(u)
        wind = WindSample(self.U, u, z, w, ud, z, wd)
        psi = self.model.angle_of_attack(kin, wind)[0]
        state = HysteresisState(psi, jnp.zeros_like(psi))
        return self.model.forces(state, jnp.zeros((), psi.dtype), kin, wind)

    def state_space(self, U=None) -> SectionStateSpace:
        """Realisation about (q0, still air): F0 and the Jacobians in (q, q̇, q̈, u, w, u̇, ẇ) at the model's
        own mean speed ``self.U`` (``U``, if given, must be that speed: the tangent is taken there).
        The static part is F(q0) − K q0, so that ``output(q, …)`` equals ``forces`` for absolute q."""
        if U is not None and is_concrete(U) and not np.allclose(np.asarray(U), np.asarray(self.U)):
            raise ValueError(
                f"LinearisedDianaHysteresis.state_space: U = {U!r} "
                f"differs from the model's U = {float(self.U)}"
            )
        z, z3 = jnp.zeros(()), jnp.zeros(3)
        primal = (self.q0, z3, z3, z, z, z, z)
        F0 = self._f(*primal)
        K, C, M, Bu, Bw, Bud, Bwd = jax.jacfwd(self._f, argnums=tuple(range(7)))(*primal)
        zc = jnp.zeros(3, F0.dtype)
        return SectionStateSpace(F0 - K @ self.q0, K, C, M, buffeting=jnp.stack([Bu, zc, Bw], axis=-1),
                                 buffeting_rate=jnp.stack([Bud, zc, Bwd], axis=-1))

    def forces(self, state, t, kin: Kinematics, wind: WindSample):
        udot, wdot = wind.u_dot, wind.w_dot
        shape = jnp.shape(wind.u + wind.U)
        z = jnp.zeros(shape)
        z3 = jnp.zeros(shape + (3,))
        primal = (jnp.broadcast_to(self.q0, shape + (3,)), z3, z3, z, z, z, z)
        tangent = (
            kin.q - jnp.broadcast_to(self.q0, kin.q.shape),
            kin.qdot,
            kin.qddot,
            jnp.broadcast_to(wind.u, shape),
            jnp.broadcast_to(wind.w, shape),
            jnp.broadcast_to(udot, shape),
            jnp.broadcast_to(wdot, shape),
        )
        F0, dF = jax.jvp(self._f, primal, tangent)
        return F0 + dF


# ----------------------------------------------------------------------------------------------------
# Static equilibrium and the D10 demonstration parameter set
# ----------------------------------------------------------------------------------------------------


class StaticEquilibrium(eqx.Module):
    """Static state of a deck in steady wind: ``eta`` (n_modes,) generalised displacements and ``status``
    (a :class:`~jaxaero._results.RESULTS` item: successful, not_converged or nonfinite)."""

    eta: Float[Array, " modes"]
    status: RESULTS


def static_equilibrium(structure, model: AbstractForceModel, U, *, max_steps: int = 50, rtol: float = 1e-12,
                       atol: float = 1e-14, throw: bool = True) -> StaticEquilibrium:
    """Static state η_s of the still deck (q̇ = q̈ = 0) in steady wind U (m/s): the root of

        r(η) = [K η − Σ_n w_n Φ_nᵀ F(Φ_n η)] / diag(K) = 0        (residual in units of η)

    by Newton's method on optimistix (:func:`jaxaero._roots.newton_root`: forward-mode Jacobian, LU), from
    η = 0, at most ``max_steps`` steps, tolerances on the step (``rtol``, ``atol``) and on r (``atol``).
    Derivatives of η_s with respect to the structure, the model's parameters and U come from the implicit
    function theorem (exact to every order; nothing is differentiated through the iterations).  Works under
    ``jit``/``vmap``.  Non-convergence is the status ``not_converged``; ``throw=True`` (default) raises it
    through ``eqx.error_if`` (also inside ``jit``), ``throw=False`` returns it."""
    sol = _static_root(structure, model, jnp.asarray(U, dtype=float), max_steps, rtol, atol)
    return StaticEquilibrium(sol.value, maybe_throw(sol.status, throw, "static_equilibrium"))


def _still_forces(structure, model, U, eta):
    q = structure.node_displacements(eta)
    z = jnp.zeros_like(q)
    kin = Kinematics(q, z, z)
    ws = WindSample.frozen(U).broadcast(q.shape[:-1])
    return structure.generalised_force(model.forces(model.init(kin, ws), jnp.zeros((), q.dtype), kin, ws))


def _static_residual(eta, args):
    structure, model, U = args
    K = structure.stiffness_matrix()
    return (K @ eta - _still_forces(structure, model, U, eta)) / jnp.diag(K)


@eqx.filter_jit
def _static_root(structure, model, U, max_steps, rtol, atol):
    return newton_root(_static_residual, jnp.zeros(structure.n_modes, U.dtype), (structure, model, U), rtol=rtol,
                       atol=atol, max_steps=max_steps)


def _incidence_residual(x, args):
    """Unknowns (η, α0): K η = f(η; α0) (scaled by 1/diag K) and α0 + θ(η) = θm at node 0."""
    structure, model, U, theta_mean = args
    n = structure.n_modes
    eta, a0 = x[:n], x[n]
    m = eqx.tree_at(lambda mm: mm.alpha0, model, a0)
    theta = structure.node_displacements(eta)[0, 2]
    K = structure.stiffness_matrix()
    r = (K @ eta - _still_forces(structure, m, U, eta)) / jnp.diag(K)
    return jnp.concatenate([r, (a0 + theta - theta_mean)[None]])


@eqx.filter_jit
def _static_root_incidence(structure, model, U, theta_mean, max_steps=50, rtol=1e-12, atol=1e-14):
    x0 = jnp.concatenate([jnp.zeros(structure.n_modes), theta_mean[None]])
    return newton_root(_incidence_residual, x0, (structure, model, U, theta_mean), rtol=rtol, atol=atol,
                       max_steps=max_steps)


def diana2010_demonstration(case, *, U=7.0, theta_mean_deg=3.5):
    """Nonlinear model and static state for the D10 amplitude-driven instability (D10 §3.2, Figs. 9, 21).

    The parameters are CHOSEN, not fitted (D10 publishes no β values): β_M3 = −0.6 (positive aerodynamic
    torsional damping at small amplitude, a2* > 0 at V* = 10), β_M7 = −200 (amplitude-dependent damping
    that bounds the limit cycle), element c_M = 2.0 with ψ_threshold = θm + 1.3°, between the ψ peaks of
    the w/V = 0.5° and 1° gusts; all other β are zero; static curve = the case's table (extrapolated
    linearly beyond its ±10–12° range), sharp element.  The incidence α0 is set so that the static
    equilibrium under U has the mean angle θm (3.5°, D10 §3.2).

    Returns (model, eta_s): ``model`` a :class:`DianaHysteresis`, ``eta_s`` the static generalised
    displacements (start the coupled run there: ``simulate(..., eta0=eta_s)``).
    """
    sc = case.static_coefficients
    static = TabulatedStaticCoefficients(sc.alpha, sc.values, extrapolation="linear") if isinstance(
        sc, TabulatedStaticCoefficients) else sc
    thm = math.radians(theta_mean_deg)
    beta = np.zeros((3, N_BETA))
    beta[2, 2] = -0.6
    beta[2, 6] = -200.0

    def make(alpha0):
        return DianaHysteresis(
            static, case.B, beta=beta, rho=case.rho, alpha0=alpha0, psi_ref=thm,
            psi_threshold=thm + math.radians(1.3), element_damping=(0.0, 0.0, 2.0), mode="sharp",
        )

    sol = _static_root_incidence(case.structure, make(thm), jnp.asarray(float(U)), jnp.asarray(thm))
    if sol.status != RESULTS.successful:  # eager builder (concrete values), not inside a traced function
        raise ValueError(f"diana2010_demonstration: static equilibrium at U = {U} m/s: {status_message(sol.status)}")
    n = case.structure.n_modes
    return make(float(sol.value[n])), sol.value[:n]
