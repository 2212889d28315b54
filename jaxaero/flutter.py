"""Flutter and divergence of bridge decks: state-space eigen analysis, p-k / flutter-determinant analysis
with flutter derivatives, and a differentiable flutter speed U_cr.

Three aeroelastic *systems* (``eqx.Module``; every array field is a differentiable parameter):

* :class:`QuasiSteadySystem` — structure + a memoryless, frequency-independent force model (LQS, QS
  tangent) linearised by :func:`jaxaero.forces.base.linearise`:  ẋ = A(U) x,  x = (η, η̇).
* :class:`RationalSystem` — structure + a Roger rational-function approximation
  (:mod:`jaxaero.aero.rational`) with aerodynamic lag states: x = (η, η̇, ξ_1 … ξ_N).
* :class:`DerivativeSystem` — structure + 18 flutter derivatives vs K (tabulated, flat plate, RFA …):
  frequency dependent, analysed by p-k iteration and by the flutter determinant in (U, ω).

Modal aerodynamic matrices come from strip integration over the span nodes: for a section matrix
``Q_s`` (3, 3) acting on q = (y, z, θ), the modal matrix is ``Σ_n w_n Φ_nᵀ Q_s Φ_n`` (all nodes share the
section aerodynamics and the mean wind U).

Harmonic self-excited forces from scanlan-up flutter derivatives (:mod:`jaxaero.conventions`) at
``K = Bω/U``:  ``F = ½ρB²ω² S (S_FD + i D_FD) T q̂``-form, i.e. with S = diag(B, B, B²), T = diag(1/B, 1/B, 1)
``F = Q_dim(ω) q,  Q_dim = ½ρU²K² S (S_FD(K) + i D_FD(K)) T`` (see :func:`jaxaero.aero.rational.fd_to_matrices`).
The flutter equation is ``E(U, ω) η = 0`` with the impedance ``E = −ω²M + iωC + K_s − Q_modal(U, ω)``.

Flutter speed (:func:`flutter_speed`): a velocity sweep (eigenvalues tracked by eigenvector continuity,
or p-k branches) brackets the first zero crossing of a mode's damping; then U_cr, ω_cr and the complex
flutter mode v are the root of the bordered system

    E(U, ω) v = 0,    cᴴ v = 1          (c = seed mode; 2n + 2 real equations, 2n + 2 real unknowns)

by Newton's method, differentiated by the implicit function theorem (:func:`_newton_root`).  For the state-space systems
``E = A(U) − iωI``.  Gradients of U_cr therefore come from the implicit function theorem — they do not
differentiate through the sweep or the Newton iterations — and ``jax.grad`` works with respect to every
array in the system (masses, frequencies, damping ratios, mode-shape entries, FD table values, static
coefficient slopes, RFA matrices …); ``jax.vmap`` over a batch of systems works and a failed design gets
its own status without breaking the batch.

Outcomes (``FlutterResult.status``): ``FLUTTER`` (an oscillatory mode loses damping first),
``DIVERGENCE`` (static: a real eigenvalue crosses zero first; ``U_divergence``), ``NO_INSTABILITY``
(nothing below ``U_max``: ``U_cr`` = NaN), ``NOT_CONVERGED`` (Newton failed), ``NONFINITE`` (NaN/inf in the
system, e.g. NaN flutter derivatives or a singular mass matrix inside ``vmap``), ``K_OUT_OF_RANGE`` (flutter
found, but K_cr lies outside a flutter-derivative table; see the policy below).

**K outside the FD table.**  A :class:`~jaxaero.aero.derivatives.TabulatedFlutterDerivatives` with
``extrapolation="error"`` would raise inside ``jit``; the flutter routines instead evaluate such a table
with ``"clamp"`` (end values held) and flag the result ``K_OUT_OF_RANGE`` when K_cr is outside the table;
the sweep's ``K_outside`` marks points that used held values.  Tables built with ``"clamp"`` or
``"linear"`` are used as given (the user chose the policy; ``K_OUT_OF_RANGE`` is still reported).

Also here: MBM and CMBM flutter (K17 §2.4) and Selberg's formula.  Float64 is required for the eigen
analysis and the root (tests, CLI and notebooks enable x64; this module does not flip the config).
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, Int

from .aero.derivatives import AbstractFlutterDerivatives, TabulatedFlutterDerivatives
from .aero.rational import RationalFunctionApproximation, fd_to_matrices, matrices_to_fd
from .forces.base import AbstractForceModel, linearise
from .structure import AbstractStructure, MatrixStructure

__all__ = [
    "DIVERGENCE",
    "FLUTTER",
    "K_OUT_OF_RANGE",
    "NONFINITE",
    "NOT_CONVERGED",
    "NO_INSTABILITY",
    "STATUS_MESSAGES",
    "DerivativeSystem",
    "EigenSweep",
    "FlutterResult",
    "QuasiSteadySystem",
    "RationalSystem",
    "ShiftedFlutterDerivatives",
    "cmbm_flutter",
    "divergence_speed",
    "eigen_sweep",
    "flutter_speed",
    "mbm_flutter",
    "modal_matrix",
    "mode_wise_aero",
    "mode_wise_sweep",
    "pk_refine",
    "pk_sweep",
    "selberg",
    "shift_structure",
    "strip_tensor",
    "torsional_participation",
]

FLUTTER = 0
NO_INSTABILITY = 1
DIVERGENCE = 2
NOT_CONVERGED = 3
NONFINITE = 4
K_OUT_OF_RANGE = 5
STATUS_MESSAGES = {
    FLUTTER: "flutter",
    NO_INSTABILITY: "no instability below U_max",
    DIVERGENCE: "static divergence",
    NOT_CONVERGED: "root finding did not converge",
    NONFINITE: "non-finite input or result",
    K_OUT_OF_RANGE: "flutter, but K_cr outside the flutter-derivative table (end values held)",
}


def _check_float64(where: str):
    if jnp.zeros(()).dtype != jnp.float64:
        raise ValueError(
            f"{where}: flutter analysis needs float64; enable it with "
            "jax.config.update('jax_enable_x64', True) before creating arrays"
        )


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


def _safe_derivatives(fd: AbstractFlutterDerivatives) -> AbstractFlutterDerivatives:
    """The documented out-of-range policy: an ``"error"`` table is evaluated with held end values."""
    if isinstance(fd, TabulatedFlutterDerivatives) and fd.extrapolation == "error":
        return _ClampedTable(fd)
    if isinstance(fd, ShiftedFlutterDerivatives):
        return ShiftedFlutterDerivatives(_safe_derivatives(fd.base), fd.offset_chords)
    return fd


class _ClampedTable(AbstractFlutterDerivatives):
    table: TabulatedFlutterDerivatives

    def __call__(self, K):
        from .aero.special import cubic_spline_eval

        t = self.table
        return cubic_spline_eval(t.K, t.values, K, bc_type=t.bc_type, extrapolation="clamp", name="K")


def _table_range(fd):
    """(K_min, K_max) of the table behind ``fd`` (or (0, inf) for analytic derivatives)."""
    if isinstance(fd, (_ClampedTable,)):
        fd = fd.table
    if isinstance(fd, ShiftedFlutterDerivatives):
        return _table_range(fd.base)
    if isinstance(fd, TabulatedFlutterDerivatives):
        return fd.K[0], fd.K[-1]
    return jnp.asarray(0.0), jnp.asarray(jnp.inf)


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
# Systems
# ----------------------------------------------------------------------------------------------------


class AbstractFlutterSystem(eqx.Module):
    """Structure + aerodynamics as a function of the mean wind speed U."""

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


class QuasiSteadySystem(AbstractStateSpaceSystem):
    """Structure + memoryless linear(ised) force model (e.g. LQS):  f = K̄_a(U) η + C̄_a(U) η̇ with the
    section tangent matrices of :func:`jaxaero.forces.base.linearise` strip-integrated to modal ones."""

    structure: AbstractStructure
    model: AbstractForceModel

    def __check_init__(self):
        if isinstance(getattr(self.model, "rfa", None), RationalFunctionApproximation):
            raise ValueError(
                f"QuasiSteadySystem: {type(self.model).__name__} has RFA lag states, which a memoryless "
                "linearisation would drop; use model.flutter_system(structure) (a RationalSystem)"
            )

    @property
    def n_states(self):
        return 2 * self.n_modes

    def chord(self):
        return self.model.B

    def aero_matrices(self, U):
        lin = linearise(self.model, U)
        G = strip_tensor(self.structure)
        return modal_matrix(G, lin.stiffness), modal_matrix(G, lin.damping)

    def state_matrix(self, U):
        Ka, Ca = self.aero_matrices(U)
        return self.structure.state_matrix(Ka, Ca)


class RationalSystem(AbstractStateSpaceSystem):
    """Structure + Roger RFA with lag states (:mod:`jaxaero.aero.rational`).

    With Ā_k = Σ_n w_n Φ_nᵀ S A_k T Φ_n (S = diag(B, B, B²), T = diag(1/B, 1/B, 1)) the equations are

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
    def n_states(self):
        return (2 + self.rfa.n_lags) * self.n_modes

    def chord(self):
        return self.B

    def modal_rfa(self):
        S, T = _scale_matrices(self.B)
        G = strip_tensor(self.structure)
        Ad = S[:, None] * self.rfa.A * T[None, :]
        return modal_matrix(G, Ad)  # (3 + N, m, m)

    def state_matrix(self, U):
        U = jnp.asarray(U, dtype=float)
        n = self.n_modes
        N = self.rfa.n_lags
        Am = self.modal_rfa()
        q = 0.5 * self.rho
        M = self.structure.mass_matrix() - q * self.B**2 * Am[2]
        C = self.structure.damping_matrix() - q * U * self.B * Am[1]
        K = self.structure.stiffness_matrix() - q * U**2 * Am[0]
        Minv = jnp.linalg.inv(M)
        I = jnp.eye(n)
        Z = jnp.zeros((n, n))
        rows = [jnp.concatenate([Z, I] + [Z] * N, axis=1)]
        rows.append(jnp.concatenate([-Minv @ K, -Minv @ C] + [Minv @ (q * U**2 * Am[3 + k]) for k in range(N)], axis=1))
        for k in range(N):
            blocks = [Z, I] + [(-(U / self.B) * self.rfa.d[k]) * I if j == k else Z for j in range(N)]
            rows.append(jnp.concatenate(blocks, axis=1))
        return jnp.concatenate(rows, axis=0)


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

    def section_matrix(self, U, omega, K=None):
        """Complex section matrix Q_dim(U, ω) (…, 3, 3): F = Q_dim q for harmonic motion at ω (rad/s).
        ``K`` overrides the reduced frequency at which the FDs are read (MBM/CMBM)."""
        K = self.B * omega / U if K is None else K
        # FD models reject K <= 0 / NaN with a run-time error; read them at a harmless K instead and
        # propagate NaN, so one bad design (or a p-k iterate) cannot abort a vmapped batch.
        good = jnp.isfinite(K) & (K > 0)
        fd = _safe_derivatives(self.derivatives)(jnp.where(good, K, 1.0))
        fd = jnp.where(good[..., None, None], fd, jnp.nan)
        stiff, damp = fd_to_matrices(fd)
        S, T = _scale_matrices(self.B)
        fac = (0.5 * self.rho * U**2 * K**2)[..., None, None]
        return fac * S[:, None] * (stiff + 1j * damp) * T[None, :]

    def modal_aero(self, U, omega, K=None):
        """Modal (Ka, Ca) with f = Ka η + Ca η̇ for harmonic motion at ω: Ka = Re Q, Ca = Im Q / ω."""
        Qm = modal_matrix(strip_tensor(self.structure), self.section_matrix(U, omega, K))
        return jnp.real(Qm), jnp.imag(Qm) / omega

    def pk_state_matrix(self, U, omega):
        Ka, Ca = self.modal_aero(U, omega)
        return self.structure.state_matrix(Ka, Ca)

    def impedance(self, U, omega):
        """E(U, ω) = −ω²M + iωC + K_s − Q_modal(U, ω), rows scaled by 1/diag(K_s)."""
        st = self.structure
        Qm = modal_matrix(strip_tensor(st), self.section_matrix(U, omega))
        E = -(omega**2) * st.mass_matrix() + 1j * omega * st.damping_matrix() + st.stiffness_matrix() - Qm
        return E / jnp.diag(st.stiffness_matrix())[:, None]

    def static_stiffness_slope(self):
        """Modal aerodynamic stiffness per U² at K → 0 (read at the table's smallest K, or K = 1e-4)."""
        Kmin, _ = _table_range(self.derivatives)
        K0 = jnp.maximum(Kmin, 1e-4)
        stiff, _ = fd_to_matrices(_safe_derivatives(self.derivatives)(K0))
        S, T = _scale_matrices(self.B)
        sec = 0.5 * self.rho * K0**2 * S[:, None] * stiff * T[None, :]
        return modal_matrix(strip_tensor(self.structure), sec)


# ----------------------------------------------------------------------------------------------------
# Mode tracking
# ----------------------------------------------------------------------------------------------------


def _scaled(w, V, n):
    """Eigenvectors with the velocity block divided by |λ| (so a mode and its conjugate are orthogonal
    for light damping), unit-normalised.  V: (N, N) columns."""
    lam = jnp.maximum(jnp.abs(w), 1e-12)
    V = V.at[n : 2 * n].set(V[n : 2 * n] / lam[None, :])
    return V / jnp.linalg.norm(V, axis=0, keepdims=True)


def _mac(Vref, Vnew):
    """|v_refᴴ v_new|² for unit columns: (N_ref, N_new)."""
    return jnp.abs(jnp.conj(Vref).T @ Vnew) ** 2


def _greedy_assign(S):
    """Greedy maximum-score assignment: perm[i] = column assigned to row i."""
    N, NC = S.shape

    def body(_, c):
        S, perm = c
        k = jnp.argmax(S)
        i, j = k // NC, k % NC
        perm = perm.at[i].set(j)
        S = S.at[i, :].set(-jnp.inf).at[:, j].set(-jnp.inf)
        return S, perm

    _, perm = jax.lax.fori_loop(0, N, body, (S, jnp.zeros(N, dtype=jnp.argmax(S).dtype)))
    return perm


def _initial_order(w):
    im = jnp.imag(w)
    key = jnp.where(im > 0, jnp.abs(w), jnp.where(im < 0, 2e30 + jnp.abs(w), 1e30 + jnp.abs(w)))
    return jnp.argsort(key)


class EigenSweep(eqx.Module):
    """Eigenvalues and eigenvectors along a velocity sweep, tracked by eigenvector continuity.

    Fields: ``U`` (nU,) m/s; ``eigenvalues`` (nU, N) complex (column j = branch j, continuous in U);
    ``eigenvectors`` (nU, n_states, N) complex (unit norm, columns = branches); ``n_modes``.  For a
    state-space system N = n_states (every eigenvalue, conjugates and lag roots included); for a p-k sweep
    N = n_modes (one branch per structural mode, Im λ > 0) and ``K_outside`` flags FD reads outside a table.
    """

    U: Float[Array, " nU"]
    eigenvalues: Array
    eigenvectors: Array
    n_modes: int = eqx.field(static=True)
    K_outside: Array | None = None

    @property
    def frequency_hz(self):
        return jnp.abs(jnp.imag(self.eigenvalues)) / (2 * jnp.pi)

    @property
    def damping_ratio(self):
        """ζ = −Re λ / |λ| (negative = growing)."""
        return -jnp.real(self.eigenvalues) / jnp.abs(self.eigenvalues)

    @property
    def growth_rate(self):
        return jnp.real(self.eigenvalues)

    def oscillatory(self):
        """(N,) mask of branches with Im λ > 0 at the first speed (one of each conjugate pair)."""
        return jnp.imag(self.eigenvalues[0]) > 0


@eqx.filter_jit
def eigen_sweep(system: AbstractStateSpaceSystem, U) -> EigenSweep:
    """All eigenvalues/eigenvectors of A(U) along the speeds ``U`` (increasing), tracked branch by branch
    by maximum eigenvector correlation with the previous speed (greedy assignment on the MAC matrix of
    eigenvectors whose velocity block is divided by |λ|)."""
    U = jnp.asarray(U, dtype=float)
    n = system.n_modes
    A0 = system.state_matrix(U[0])
    w0, V0 = jnp.linalg.eig(A0)
    order = _initial_order(w0)
    w0, V0 = w0[order], V0[:, order]

    def step(carry, u):
        wp, Vp = carry
        w, V = jnp.linalg.eig(system.state_matrix(u))
        perm = _greedy_assign(_mac(_scaled(wp, Vp, n), _scaled(w, V, n)))
        w, V = w[perm], V[:, perm]
        return (w, V), (w, V)

    _, (W, VV) = jax.lax.scan(step, (w0, V0), U[1:])
    W = jnp.concatenate([w0[None], W])
    VV = jnp.concatenate([V0[None], VV])
    return EigenSweep(U, W, VV, n)


def _still_air_modes(structure: AbstractStructure):
    """Still-air (structure-only) eigenvalues with Im > 0, ascending, and eigenvectors (2n, n)."""
    n = structure.n_modes
    w, V = jnp.linalg.eig(structure.state_matrix())
    order = _initial_order(w)[:n]
    return w[order], V[:, order]


@eqx.filter_jit
def pk_sweep(system: DerivativeSystem, U, n_iter: int = 6) -> EigenSweep:
    """p-k analysis along the speeds ``U``: for each structural mode branch, iterate
    λ = eig(A(U, K = B Im λ / U)) ``n_iter`` times (warm-started from the previous speed), choosing the
    eigenvalue with Im λ > 0 whose eigenvector best matches the branch's eigenvector at the previous speed.
    Returns one branch per mode: in-wind frequency Im λ/2π and damping ratio −Re λ/|λ|.  A branch that
    becomes overdamped (no oscillatory root left, e.g. heave near static divergence) has no p-k solution;
    past that point it may lock onto a neighbouring branch — read the diagram up to there."""
    U = jnp.asarray(U, dtype=float)
    n = system.n_modes
    B = system.B
    w0, V0 = _still_air_modes(system.structure)
    Kmin, Kmax = _table_range(system.derivatives)

    om_floor_all = jnp.imag(w0)

    def one_mode(u, om0, vref, om_floor):
        vref_s = _scaled(jnp.abs(om0)[None], vref[:, None], n)

        def it(_, st):
            om, _, _ = st
            w, V = jnp.linalg.eig(system.pk_state_matrix(u, jnp.maximum(om, 0.05 * om_floor)))
            score = jnp.where(jnp.imag(w) > 0, _mac(vref_s, _scaled(w, V, n))[0], -1.0)
            k = jnp.argmax(score)
            return jnp.imag(w[k]), w[k], V[:, k]

        om, lam, v = jax.lax.fori_loop(0, n_iter, it, (om0, 1j * om0, vref))
        return om, lam, v

    def step(carry, u):
        om, V = carry
        om, lam, v = jax.vmap(one_mode, in_axes=(None, 0, 1, 0), out_axes=(0, 0, 1))(u, om, V, om_floor_all)
        return (om, v), (lam, v)

    _, (W, VV) = jax.lax.scan(step, (jnp.imag(w0), V0), U)
    K = B * jnp.imag(W) / U[:, None]
    outside = (K < Kmin) | (K > Kmax)
    return EigenSweep(U, W, VV, n, outside)


@eqx.filter_jit
def pk_refine(system: DerivativeSystem, U, omega, vref, n_iter: int = 80, relax: float = 0.5):
    """Converge the p-k roots at one speed ``U``: for each mode j, the damped fixed point
    ω ← ω + relax (Im λ(ω) − ω) with λ(ω) the eigenvalue of A(U, K = Bω/U) whose eigenvector best
    matches ``vref[:, j]`` (e.g. the last column set of a :func:`pk_sweep`), starting at ``omega[j]``.
    The relaxation makes the iteration converge where the plain p-k map oscillates (heavily damped
    branches near coupled flutter).  Returns (λ (n,), eigenvectors (2n, n), residual |Im λ − ω|/ω (n,))."""
    n = system.n_modes
    floor = 0.05 * jnp.imag(_still_air_modes(system.structure)[0])

    def one(om0, v0, om_floor):
        v0s = _scaled(jnp.abs(om0)[None], v0[:, None], n)

        def pick(om):
            w, V = jnp.linalg.eig(system.pk_state_matrix(U, jnp.maximum(om, om_floor)))
            score = jnp.where(jnp.imag(w) > 0, _mac(v0s, _scaled(w, V, n))[0], -1.0)
            k = jnp.argmax(score)
            return w[k], V[:, k]

        def it(_, om):
            lam, _ = pick(om)
            return om + relax * (jnp.imag(lam) - om)

        om = jax.lax.fori_loop(0, n_iter, it, om0)
        lam, v = pick(om)
        return lam, v, jnp.abs(jnp.imag(lam) - om) / jnp.abs(om)

    return jax.vmap(one, in_axes=(0, 1, 0), out_axes=(0, 1, 0))(jnp.asarray(omega), jnp.asarray(vref), floor)


# ----------------------------------------------------------------------------------------------------
# Flutter speed
# ----------------------------------------------------------------------------------------------------


class FlutterResult(eqx.Module):
    """Outcome of a flutter analysis (every field an array, so results ``vmap``).

    Fields:
        U_cr: flutter speed (m/s); NaN unless a flutter crossing exists below U_max.
        omega_cr: flutter circular frequency (rad/s); f_cr = omega_cr/2π (Hz); K_cr = B ω_cr/U_cr.
        mode: complex flutter mode in modal coordinates (n_modes,), normalised to unit norm with its largest
            entry real.
        branch: index of the sweep branch that goes unstable (p-k: the structural mode it started from).
        U_divergence: static divergence speed (m/s), NaN if none below U_max.
        status: FLUTTER, DIVERGENCE, NO_INSTABILITY, NOT_CONVERGED, NONFINITE or K_OUT_OF_RANGE.
        B: chord (for K_cr).
    """

    U_cr: Array
    omega_cr: Array
    mode: Array
    branch: Array
    U_divergence: Array
    status: Int[Array, ""]
    B: Array

    @property
    def f_cr(self):
        return self.omega_cr / (2 * jnp.pi)

    @property
    def K_cr(self):
        return self.B * self.omega_cr / self.U_cr

    @property
    def ok(self):
        return (self.status == FLUTTER) | (self.status == K_OUT_OF_RANGE)

    def message(self) -> str:
        return STATUS_MESSAGES[int(self.status)]



def torsional_participation(structure: AbstractStructure, result: FlutterResult):
    """Share of |mode|² of the flutter mode in torsion-dominated modes (|θ|·B larger than |y|, |z| at the
    node of largest motion): ≈ 1 for torsional (single-mode) flutter, clearly below 1 for coupled flutter."""
    mode, B = result.mode, result.B
    phi = structure.mode_shapes  # (nodes, 3, m)
    scale = jnp.stack([1.0, 1.0, B])
    amp = jnp.max(jnp.abs(phi) * scale[None, :, None], axis=0)  # (3, m)
    torsional = (amp[2] > amp[0]) & (amp[2] > amp[1])
    w = jnp.abs(mode) ** 2
    return jnp.sum(jnp.where(torsional, w, 0.0)) / jnp.sum(w)


def _bordered_residual(y, args):
    system, c, n = args
    U, om = y[0], y[1]
    v = y[2 : 2 + n] + 1j * y[2 + n :]
    r = system.impedance(U, om) @ v
    r2 = jnp.vdot(c, v) - 1.0
    return jnp.concatenate([jnp.real(r), jnp.imag(r), jnp.real(r2)[None], jnp.imag(r2)[None]])


def _newton_root(system, U0, om0, v0, max_steps, rtol, atol):
    """Newton on the bordered system, then one implicit-function-theorem step for the derivatives.

    The iterations run on ``stop_gradient`` copies; the returned root is
    ``y = y* − J(y*)⁻¹ r(y*, θ)`` with J frozen, whose value is y* (r(y*) = 0) and whose derivative is
    exactly dy/dθ = −J⁻¹ ∂r/∂θ (IFT) — the same as a ``custom_jvp``, with jvp, vjp and vmap for free and
    no differentiation through the iterations."""
    n = v0.shape[0]
    v0 = v0 / jnp.linalg.norm(v0)
    c = jax.lax.stop_gradient(v0)  # cᴴ v0 = 1
    y0 = jax.lax.stop_gradient(jnp.concatenate([jnp.stack([U0, om0]), jnp.real(v0), jnp.imag(v0)]))
    sys_ng = jax.lax.stop_gradient(system)
    res = lambda y, s: _bordered_residual(y, (s, c, n))
    jac = jax.jacfwd(res)

    def cond(st):
        i, y, dy, _ = st
        return (i < max_steps) & ~(jnp.max(jnp.abs(dy) - (atol + rtol * jnp.abs(y))) <= 0) & jnp.all(jnp.isfinite(y))

    def body(st):
        i, y, _, _ = st
        J = jac(y, sys_ng)
        dy = -jnp.linalg.solve(J, res(y, sys_ng))
        return i + 1, y + dy, dy, J

    N = y0.shape[0]
    init = (0, y0, jnp.full_like(y0, jnp.inf), jnp.eye(N, dtype=y0.dtype))
    _, y, dy, J = jax.lax.while_loop(cond, body, init)
    ok = jnp.max(jnp.abs(dy) - (atol + rtol * jnp.abs(y))) <= 0
    # J is the Jacobian at the last iterate (|Δy| ≤ atol + rtol|y| from the root): the IFT derivative
    # −J⁻¹ ∂r/∂θ is exact to that tolerance.
    J = jax.lax.stop_gradient(J)
    y = y - jnp.linalg.solve(J, res(y, system))
    return y[0], y[1], y[2 : 2 + n] + 1j * y[2 + n :], ok


def _first_crossing(zeta, valid):
    """zeta (nU, N): first k with zeta[k] > 0 ≥ zeta[k+1] for branches marked valid (N,).
    Returns (found, k, branch)."""
    cross = (zeta[:-1] > 0) & (zeta[1:] <= 0) & valid[None, :]
    nU1 = cross.shape[0]
    idx = jnp.where(cross, jnp.arange(nU1)[:, None], nU1 + 1)
    kb = jnp.min(idx, axis=0)  # per branch
    b = jnp.argmin(kb)
    k = kb[b]
    found = k <= nU1 - 1
    return found, jnp.minimum(k, nU1 - 1), b


def _normalise_mode(v):
    i = jnp.argmax(jnp.abs(v))
    v = v * jnp.conj(v[i]) / jnp.abs(v[i])
    return v / jnp.linalg.norm(v)


def divergence_speed(system, U_max):
    """Static divergence speed (m/s) below ``U_max`` or NaN.

    :class:`DerivativeSystem`: K_s − U² K̄_a0 singular, U_div = 1/√λ_max of K_s⁻¹ K̄_a0 (real positive
    eigenvalues; K̄_a0 the modal static aerodynamic stiffness per U², from K² S_FD at small K).
    State-space systems: the smallest U on a 200-point sweep where det A(U) = Π λ changes sign (a real
    eigenvalue through zero), refined by bisection.
    """
    if isinstance(system, DerivativeSystem):
        Ks = system.structure.stiffness_matrix()
        lam = jnp.linalg.eigvals(jnp.linalg.solve(Ks, system.static_stiffness_slope()))
        real_pos = (jnp.abs(jnp.imag(lam)) <= 1e-9 * jnp.abs(lam)) & (jnp.real(lam) > 0)
        lmax = jnp.max(jnp.where(real_pos, jnp.real(lam), 0.0))
        Ud = jnp.where(lmax > 0, 1.0 / jnp.sqrt(jnp.where(lmax > 0, lmax, 1.0)), jnp.nan)
        return jnp.where(Ud <= U_max, Ud, jnp.nan)
    Us = jnp.linspace(0.0, 1.0, 201)[1:] * U_max
    sw = eigen_sweep(system, Us)
    return _state_space_divergence(system, Us, sw.eigenvalues)


def _state_space_divergence(system, Us, W, n_bisect=40):
    """First sign change of det A(U) = Π λ on the sweep (a real eigenvalue through zero), refined by
    bisection; NaN if none."""
    sgn = jnp.sign(jnp.real(jnp.prod(W, axis=1)))
    flip = sgn[1:] != sgn[:-1]
    k = jnp.argmax(flip)
    found = jnp.any(flip)
    lo, hi, s_lo = Us[k], Us[k + 1], sgn[k]

    def sgn_det(u):
        return jnp.sign(jnp.real(jnp.prod(jnp.linalg.eigvals(system.state_matrix(u)))))

    def bis(_, c):
        lo, hi = c
        mid = 0.5 * (lo + hi)
        same = sgn_det(mid) == s_lo
        return jnp.where(same, mid, lo), jnp.where(same, hi, mid)

    lo, hi = jax.lax.fori_loop(0, n_bisect, bis, (lo, hi))
    return jnp.where(found, 0.5 * (lo + hi), jnp.nan)


def flutter_speed(
    system: AbstractFlutterSystem,
    U_max,
    *,
    n_sweep: int = 40,
    U_min=None,
    n_iter: int = 3,
    seed: str = "cmbm",
    max_steps: int = 40,
    rtol: float = 1e-11,
    atol: float = 1e-11,
    check_divergence: bool = True,
) -> FlutterResult:
    """Differentiable flutter speed of ``system`` below ``U_max`` (m/s).

    1. Sweep ``n_sweep`` speeds in [U_min, U_max] (default U_min = U_max/n_sweep): :func:`eigen_sweep`
       for state-space systems.  For a :class:`DerivativeSystem` the seeding sweep is, by default
       (``seed="cmbm"``), one eigen solution per speed and iteration with each mode's aerodynamic column at
       that mode's in-wind frequency (the CMBM matrix, ``n_iter`` iterations, warm-started) — n_modes
       times cheaper than p-k and within a fraction of a percent of it; ``seed="pk"`` uses
       :func:`pk_sweep`.  Either only brackets the crossing: the root below is the exact flutter point.
    2. Take the first speed interval where an oscillatory branch's damping ratio changes sign; seed
       (U, ω, v) by linear interpolation.
    3. Solve E(U, ω) v = 0, cᴴv = 1 by Newton; derivatives by the implicit function theorem.
    4. Static divergence (:func:`divergence_speed`, or the sign of det A(U) on the sweep) and the status.

    ``jax.grad``/``jax.vmap`` of ``flutter_speed(sys, U_max).U_cr`` work over the system's arrays (and
    U_max, U_min); integers (``n_sweep`` …) are static.
    """
    U_max = jnp.asarray(U_max, dtype=float)
    U_min = None if U_min is None else jnp.asarray(U_min, dtype=float)
    if seed not in ("cmbm", "pk"):
        raise ValueError(f"flutter_speed: seed must be 'cmbm' or 'pk', got {seed!r}")
    return _flutter_speed(system, U_max, U_min, n_sweep=n_sweep, n_iter=n_iter, seed=seed, max_steps=max_steps,
                          rtol=rtol, atol=atol, check_divergence=check_divergence)


@eqx.filter_jit
def _flutter_speed(
    system: AbstractFlutterSystem,
    U_max,
    U_min,
    *,
    n_sweep: int,
    n_iter: int,
    seed: str,
    max_steps: int,
    rtol: float,
    atol: float,
    check_divergence: bool,
) -> FlutterResult:
    _check_float64("flutter_speed")
    U_max = jnp.asarray(U_max, dtype=float)
    U_lo = U_max / n_sweep if U_min is None else jnp.asarray(U_min, dtype=float)
    # the seeding sweep runs 10 % past U_max so that a crossing just below U_max is bracketed even where
    # the seeding approximation crosses a little later; roots above U_max are reported as no instability
    U_hi = 1.1 * U_max
    Us = U_lo + (U_hi - U_lo) * jnp.linspace(0.0, 1.0, n_sweep)
    sys_ng = jax.lax.stop_gradient(system)
    n = system.n_modes
    if isinstance(system, DerivativeSystem):
        if seed == "pk":
            sw = pk_sweep(sys_ng, Us, n_iter=n_iter)
        else:
            sw = mode_wise_sweep(sys_ng, Us, cmbm=True, n_iter=n_iter, coupled=True)
        valid = jnp.ones(n, bool)
        V = sw.eigenvectors[:, :n, :]
    else:
        sw = eigen_sweep(sys_ng, Us)
        valid = jnp.imag(sw.eigenvalues).min(axis=0) > 0  # oscillatory all along (one of each pair)
        V = sw.eigenvectors
    zeta = sw.damping_ratio
    found, k, b = _first_crossing(zeta, valid)
    z0, z1 = zeta[k, b], zeta[k + 1, b]
    t = jnp.clip(z0 / jnp.where(z0 - z1 == 0, 1.0, z0 - z1), 0.0, 1.0)
    U0 = Us[k] + t * (Us[k + 1] - Us[k])
    om0 = (1 - t) * jnp.imag(sw.eigenvalues[k, b]) + t * jnp.imag(sw.eigenvalues[k + 1, b])
    v0 = V[k + 1, :, b]
    # a benign seed when no crossing (vmap evaluates every branch): keep the arithmetic finite
    U0 = jnp.where(found, U0, U_max)
    om0 = jnp.where(found & (om0 > 0), om0, system.reference_omega())
    v0 = jnp.where(jnp.all(jnp.isfinite(v0)) & (jnp.linalg.norm(v0) > 0), v0, jnp.ones_like(v0))
    U_cr, om_cr, v, conv = _newton_root(system, U0, om0, v0, max_steps, rtol, atol)
    conv = conv & jnp.isfinite(U_cr) & (U_cr > 0) & (om_cr > 0)
    found = found & ~(conv & (U_cr > U_max))
    # non-finite values matter up to the bracket (after a crossing, branches may legitimately degenerate)
    upto = jnp.arange(n_sweep) <= jnp.where(found, k + 1, n_sweep)
    finite_sweep = jnp.all(jnp.isfinite(sw.eigenvalues) | ~upto[:, None])
    if check_divergence and isinstance(system, DerivativeSystem):
        Ud = divergence_speed(sys_ng, U_max)
    elif check_divergence:
        Ud = _state_space_divergence(sys_ng, Us, sw.eigenvalues)
        Ud = jnp.where(Ud <= U_max, Ud, jnp.nan)
    else:
        Ud = jnp.asarray(jnp.nan)
    mode = v[:n] if not isinstance(system, DerivativeSystem) else v
    mode = _normalise_mode(mode)
    div_first = jnp.isfinite(Ud) & (~found | (Ud < jnp.where(conv, U_cr, U0)))
    if isinstance(system, DerivativeSystem):
        Kmin, Kmax = _table_range(system.derivatives)
        Kc = system.B * om_cr / U_cr
        k_out = (Kc < Kmin) | (Kc > Kmax)
    else:
        k_out = jnp.asarray(False)
    status = jnp.where(
        ~finite_sweep,
        NONFINITE,
        jnp.where(
            div_first,
            DIVERGENCE,
            jnp.where(
                ~found,
                NO_INSTABILITY,
                jnp.where(~conv, NOT_CONVERGED, jnp.where(k_out, K_OUT_OF_RANGE, FLUTTER)),
            ),
        ),
    )
    good = found & conv & finite_sweep
    nan = jnp.asarray(jnp.nan)
    return FlutterResult(
        U_cr=jnp.where(good, U_cr, nan),
        omega_cr=jnp.where(good, om_cr, nan),
        mode=jnp.where(good, mode, nan),
        branch=b,
        U_divergence=Ud,
        status=status,
        B=jnp.asarray(system.chord(), dtype=float),
    )


# ----------------------------------------------------------------------------------------------------
# MBM and CMBM (K17 §2.4)
# ----------------------------------------------------------------------------------------------------


def mode_wise_aero(system: DerivativeSystem, U, omegas, coupled: bool = True):
    """Modal aerodynamic (K_a, C_a) whose column j (force due to mode j's motion) uses the FDs at
    K_j = B ω_j/U (MBM/CMBM, K17 §2.4); ``coupled=False`` keeps only the diagonal (modal self-excited)
    terms.  ``omegas`` (n_modes,) rad/s."""
    K = system.B * omegas / U  # (n,)
    Qs = system.section_matrix(U, omegas, K)  # (n, 3, 3): section matrix at each mode's frequency
    G = strip_tensor(system.structure)
    Qm_all = modal_matrix(G, Qs)  # (n, m, m): column j of entry j is what we want
    n = system.n_modes
    cols = jnp.arange(n)
    Qm = Qm_all[cols, :, cols].T  # Qm[:, j] = Qm_all[j][:, j]
    if not coupled:
        Qm = jnp.diag(jnp.diag(Qm))
    return jnp.real(Qm), jnp.imag(Qm) / omegas[None, :]


def _mode_wise_state_matrix(system: DerivativeSystem, U, omegas, coupled: bool = True):
    """State matrix with the modal aerodynamic matrices of :func:`mode_wise_aero`."""
    return system.structure.state_matrix(*mode_wise_aero(system, U, omegas, coupled))


def mode_wise_sweep(system: DerivativeSystem, Us, cmbm: bool, n_iter: int = 8, coupled: bool = True) -> EigenSweep:
    """Eigenvalues (one branch per structural mode) of the MBM (``cmbm=False``: FDs at the still-air
    frequencies) or CMBM (``cmbm=True``: at the in-wind frequencies Im λ_j, iterated ``n_iter`` times at
    each speed, warm-started from the previous one) state matrix along the speeds ``Us`` (increasing)."""
    n = system.n_modes
    w0, V0 = _still_air_modes(system.structure)
    om_nat = jnp.imag(w0)

    def at_speed(carry, u):
        om, Vp = carry

        def it(_, c):
            om, _, _ = c
            # an overdamped branch (no oscillatory root left) keeps FDs at a floor frequency
            om_eval = jnp.maximum(om, 0.05 * om_nat) if cmbm else om_nat
            A = _mode_wise_state_matrix(system, u, om_eval, coupled)
            w, V = jnp.linalg.eig(A)
            score = jnp.where((jnp.imag(w) > 0)[None, :], _mac(_scaled(jnp.imag(w0) * 1j, Vp, n), _scaled(w, V, n)), -1.0)
            perm = _greedy_assign(score)[:n]
            lam = w[perm]
            return jnp.imag(lam), lam, V[:, perm]

        om, lam, V = jax.lax.fori_loop(0, n_iter if cmbm else 1, it, (om, 1j * om, Vp))
        return (om, V), (lam, V)

    _, (W, VV) = jax.lax.scan(at_speed, (om_nat, V0), Us)
    return EigenSweep(Us, W, VV, n)


def _crossing_speed(sw: EigenSweep):
    zeta = sw.damping_ratio
    found, k, b = _first_crossing(zeta, jnp.ones(zeta.shape[1], bool))
    z0, z1 = zeta[k, b], zeta[k + 1, b]
    t = z0 / jnp.where(z0 - z1 == 0, 1.0, z0 - z1)
    U = sw.U[k] + t * (sw.U[k + 1] - sw.U[k])
    return jnp.where(found, U, jnp.nan), b


def mbm_flutter(system: DerivativeSystem, U_max, n_sweep: int = 400, aero_coupling: bool = False):
    """MBM flutter (K17 §2.4, mode by mode): every mode carries only its own self-excited forces (no
    aerodynamic coupling between modes; ``aero_coupling=True`` keeps the cross terms), with the flutter
    derivatives frozen at its still-air natural frequency (K_j = B ω_j/U), no frequency iteration.  Only
    single-mode (e.g. torsional, A2 > 0) flutter can appear.  U_cr by linear interpolation of the first
    damping sign change on a fine sweep (NaN if none; not differentiable).  Returns (U_cr, branch, sweep)."""
    return _mode_wise_flutter(system, jnp.asarray(U_max, dtype=float), n_sweep, False, 1, aero_coupling)


@eqx.filter_jit
def _mode_wise_flutter(system, U_max, n_sweep, cmbm, n_iter, coupled):
    Us = jnp.linspace(U_max / n_sweep, U_max, n_sweep)
    sw = mode_wise_sweep(system, Us, cmbm=cmbm, n_iter=n_iter, coupled=coupled)
    U, b = _crossing_speed(sw)
    return U, b, sw


def cmbm_flutter(system: DerivativeSystem, U_max, n_sweep: int = 400, n_iter: int = 8):
    """CMBM flutter (K17 §2.4, complex mode by mode): the forces due to mode j's motion use the flutter
    derivatives at mode j's in-wind (complex-mode) frequency Im λ_j, iterated to consistency at every
    speed, with the aerodynamic coupling between modes kept.  Comparing with :func:`mbm_flutter` shows the
    coupling effect of K17 Table 1.  Returns (U_cr, branch, sweep)."""
    return _mode_wise_flutter(system, jnp.asarray(U_max, dtype=float), n_sweep, True, n_iter, True)


# ----------------------------------------------------------------------------------------------------
# Selberg
# ----------------------------------------------------------------------------------------------------


def selberg(B, mass, inertia, frequency_z_hz, frequency_theta_hz, rho=1.225):
    """Selberg's flutter-speed estimate (variant of Dyrbye & Hansen, *Wind Loads on Structures*, eq. 8.x):

        U_cr = 0.44 B ω_θ √[ (1 − (ω_z/ω_θ)²) √ν / μ ],   ν = 8 r²/B²,  r² = I/m,  μ = πρB²/(2m).

    For flat-plate-like (streamlined) sections; m (kg/m) and I (kg·m²/m) per unit length.
    """
    wt = 2 * jnp.pi * jnp.asarray(frequency_theta_hz, dtype=float)
    ratio = jnp.asarray(frequency_z_hz, dtype=float) / jnp.asarray(frequency_theta_hz, dtype=float)
    nu = 8 * inertia / mass / B**2
    mu = jnp.pi * rho * B**2 / (2 * mass)
    return 0.44 * B * wt * jnp.sqrt((1 - ratio**2) * jnp.sqrt(nu) / mu)
