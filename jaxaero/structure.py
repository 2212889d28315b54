"""Modal structural models of a bridge deck.

Generalised coordinates ``η`` (n_modes,) obey  ``M η̈ + C η̇ + K η = f(t)``  with the generalised force
obtained by strip integration of the section forces per unit length ``F_n = (D, L, M)`` at span nodes:

    f = Σ_n w_n Φ_nᵀ F_n,        (K17 eq. 1 with f = Ψᵀ f_o)

where ``Φ_n`` (3, n_modes) holds the mode shapes (y, z, θ) of every mode at node n (y along wind, z up,
θ nose-up; units m/unit-η and rad/unit-η) and ``w_n`` the strip length of node n in m.  Section
displacements follow as ``q_n = Φ_n η``.

Two concrete models share :class:`AbstractStructure`:

* :class:`ModalStructure` — uncoupled modes given by modal masses, natural frequencies (Hz) and damping
  ratios; the parameters are the differentiable fields (``jax.grad`` w.r.t. a frequency works).
* :class:`MatrixStructure` — full ``M, C, K`` (e.g. a section with a mass-centre offset).

A *section model* is either of these with a single node of strip length ``span`` (default 1 m, in which
case masses are per unit length and forces per unit length integrate to themselves).
"""

from __future__ import annotations

import abc
import functools
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._validate import (
    check_damping_ratio,
    check_finite,
    check_positive,
    check_shape,
    concrete_or_none,
    fmt_value,
    is_concrete,
)


def trapezoid_weights(x) -> np.ndarray:
    """Strip lengths (m) of nodes at span coordinates ``x`` (m) by the trapezoid rule."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or x.size < 2:
        raise ValueError(f"node_coordinates: need a 1-D array of at least 2 nodes, got shape {x.shape}")
    if (np.diff(x) <= 0).any():
        raise ValueError("node_coordinates must be strictly increasing")
    w = np.zeros_like(x)
    dx = np.diff(x)
    w[:-1] += dx / 2
    w[1:] += dx / 2
    return w


class AbstractStructure(eqx.Module):
    """Linear modal structure: mass/damping/stiffness matrices, mode shapes at nodes, strip weights."""

    mode_shapes: eqx.AbstractVar[Float[Array, "nodes 3 modes"]]
    weights: eqx.AbstractVar[Float[Array, " nodes"]]

    @abc.abstractmethod
    def mass_matrix(self) -> Float[Array, "modes modes"]:
        """Generalised mass matrix (n_modes, n_modes)."""

    @abc.abstractmethod
    def damping_matrix(self) -> Float[Array, "modes modes"]:
        """Generalised damping matrix (n_modes, n_modes)."""

    @abc.abstractmethod
    def stiffness_matrix(self) -> Float[Array, "modes modes"]:
        """Generalised stiffness matrix (n_modes, n_modes)."""

    @property
    def n_modes(self) -> int:
        return self.mode_shapes.shape[-1]

    @property
    def n_nodes(self) -> int:
        return self.mode_shapes.shape[0]

    def node_displacements(self, eta: Float[ArrayLike, " modes"]) -> Float[Array, "nodes 3"]:
        """Section displacements q_n = Φ_n η: (y [m], z [m], θ [rad]) per node."""
        return jnp.einsum("nkm,m->nk", self.mode_shapes, eta)

    def generalised_force(self, section_forces: Float[ArrayLike, "nodes 3"]) -> Float[Array, " modes"]:
        """Strip integration f = Σ_n w_n Φ_nᵀ F_n of section forces (D, L, M) per unit length."""
        return jnp.einsum("n,nkm,nk->m", self.weights, self.mode_shapes, section_forces)

    def natural_frequencies_hz(self) -> Float[Array, " modes"]:
        """Undamped natural frequencies from the generalised eigenproblem K φ = ω² M φ (Hz)."""
        m = self.mass_matrix()
        k = self.stiffness_matrix()
        w2 = jnp.linalg.eigvals(jnp.linalg.solve(m, k))
        return jnp.sort(jnp.sqrt(jnp.real(w2))) / (2 * jnp.pi)

    def invalid_parameters(self):
        """Whether a structural parameter is outside its domain (Bool array, traced-safe): non-finite mass or
        stiffness, a mass diagonal <= 0 or a stiffness diagonal < 0.  Concrete structures are refused at
        construction; traced ones (a vmapped batch, reliability draws) are reported by the flutter analyses
        as ``RESULTS.invalid_input`` for that sample (issue #30), never as a physical outcome."""
        m, k = self.mass_matrix(), self.stiffness_matrix()
        ok = (jnp.all(jnp.isfinite(m)) & jnp.all(jnp.isfinite(k)) & jnp.all(jnp.diagonal(m) > 0)
              & jnp.all(jnp.diagonal(k) >= 0) & jnp.all(jnp.isfinite(self.damping_matrix())))
        return ~ok

    def still_air_unstable(self, tolerance: float = 1e-9):
        """Whether the structure alone (still air, U = 0) has a growing free vibration: an eigenvalue λ of
        :meth:`state_matrix` with Re λ > ``tolerance``·max|λ| (Bool array; works on traced fields, e.g. a
        damping matrix that is not positive semi-definite inside ``vmap``).  A passive structure never
        has one; the flutter analyses report ``RESULTS.unstable_at_u_min`` instead of a flutter speed."""
        w = jnp.linalg.eigvals(self.state_matrix())
        return jnp.any(jnp.real(w) > tolerance * jnp.max(jnp.abs(w)))

    def state_matrix(
        self,
        aero_stiffness: Float[ArrayLike, "modes modes"] | None = None,
        aero_damping: Float[ArrayLike, "modes modes"] | None = None,
    ) -> Float[Array, "states states"]:
        """First-order system matrix of x = (η, η̇):  ẋ = A x, with generalised aerodynamic
        stiffness/damping (f_aero = K_a η + C_a η̇) moved to the left-hand side."""
        n = self.n_modes
        m = self.mass_matrix()
        k = self.stiffness_matrix()
        c = self.damping_matrix()
        if aero_stiffness is not None:
            k = k - aero_stiffness
        if aero_damping is not None:
            c = c - aero_damping
        minv_k = jnp.linalg.solve(m, k)
        minv_c = jnp.linalg.solve(m, c)
        top = jnp.concatenate([jnp.zeros((n, n), m.dtype), jnp.eye(n, dtype=m.dtype)], axis=1)
        bot = jnp.concatenate([-minv_k, -minv_c], axis=1)
        return jnp.concatenate([top, bot], axis=0)


def _check_modes(where, mode_shapes, weights, n_modes):
    if np.ndim(mode_shapes) != 3 or np.shape(mode_shapes)[1] != 3:
        raise ValueError(
            f"{where}mode_shapes: expected shape (n_nodes, 3, n_modes), got {tuple(np.shape(mode_shapes))}"
        )
    n_nodes = np.shape(mode_shapes)[0]
    check_shape("mode_shapes", mode_shapes, (n_nodes, 3, n_modes), where)
    check_shape("weights", weights, (n_nodes,), where)
    check_finite("mode_shapes", mode_shapes, where)
    check_positive("weights", weights, where)
    shapes = concrete_or_none(mode_shapes)
    if shapes is not None and shapes.size:
        zero = ~np.any(shapes != 0, axis=(0, 1))
        if zero.any():
            j = int(np.flatnonzero(zero)[0])
            raise ValueError(
                f"{where}mode_shapes[:, :, {j}] is zero at every node: mode {j} has no motion (y, z, θ), so no "
                "force can excite it and no displacement shows it; remove the mode or give its shape"
            )


class ModalStructure(AbstractStructure):
    """Uncoupled modes: M = diag(m), K = diag(m ω²), C = diag(2 ζ m ω), ω = 2π f.

    Fields (all differentiable):
        modal_mass: generalised mass of each mode (kg, or kg·m² for a pure rotation with unit θ shape;
            per unit length when the section's strip length is 1 m).
        frequency_hz: natural frequencies in still air (Hz).
        damping_ratio: structural damping ratios (–), in [0, 1); a scalar applies to every mode.
        mode_shapes: (n_nodes, 3, n_modes) mode shapes (y, z, θ) at nodes.
        weights: (n_nodes,) strip length of each node (m).
    """

    modal_mass: Float[Array, " modes"]
    frequency_hz: Float[Array, " modes"]
    damping_ratio: Float[Array, " modes"]
    mode_shapes: Float[Array, "nodes 3 modes"]
    weights: Float[Array, " nodes"]

    def __init__(self, modal_mass, frequency_hz, damping_ratio, mode_shapes, weights=None):
        self.modal_mass = jnp.asarray(modal_mass, dtype=float)
        self.frequency_hz = jnp.asarray(frequency_hz, dtype=float)
        zeta = jnp.asarray(damping_ratio, dtype=float)
        # a scalar damping ratio applies to every mode
        self.damping_ratio = jnp.broadcast_to(zeta, self.frequency_hz.shape) if zeta.ndim == 0 else zeta
        self.mode_shapes = jnp.asarray(mode_shapes, dtype=float)
        n_nodes = self.mode_shapes.shape[0] if self.mode_shapes.ndim == 3 else 1
        self.weights = jnp.ones(n_nodes) if weights is None else jnp.asarray(weights, dtype=float)

    def __check_init__(self):
        where = "ModalStructure."
        n = np.shape(self.modal_mass)[0] if np.ndim(self.modal_mass) == 1 else -1
        if n < 1:
            raise ValueError(f"{where}modal_mass: expected a 1-D array, got shape {np.shape(self.modal_mass)}")
        check_shape("frequency_hz", self.frequency_hz, (n,), where)
        check_shape("damping_ratio", self.damping_ratio, (n,), where)
        check_positive("modal_mass", self.modal_mass, where)
        check_positive("frequency_hz", self.frequency_hz, where)
        check_damping_ratio("damping_ratio", self.damping_ratio, where)
        _check_modes(where, self.mode_shapes, self.weights, n)

    @property
    def omega(self):
        return 2 * jnp.pi * self.frequency_hz

    def mass_matrix(self):
        return jnp.diag(self.modal_mass)

    def stiffness_matrix(self):
        return jnp.diag(self.modal_mass * self.omega**2)

    def damping_matrix(self):
        return jnp.diag(2 * self.damping_ratio * self.modal_mass * self.omega)

    def invalid_parameters(self):
        """A natural frequency or modal mass <= 0, or a non-finite one (the stiffness m ω² hides the sign of
        a negative frequency, so the fields are checked, not the matrices)."""
        ok = (jnp.all(self.frequency_hz > 0) & jnp.all(self.modal_mass > 0) & jnp.all(jnp.isfinite(self.frequency_hz))
              & jnp.all(jnp.isfinite(self.modal_mass)) & jnp.all(jnp.isfinite(self.damping_ratio)))
        return ~ok

    def still_air_unstable(self, tolerance: float = 1e-9):
        """Uncoupled modes grow in still air exactly when a damping ratio is negative (exact; traced-safe)."""
        del tolerance
        return jnp.any(self.damping_ratio < 0)


class MatrixStructure(AbstractStructure):
    """Full generalised matrices M, C, K (n_modes, n_modes) with mode shapes at nodes.

    Use it for coupled sections (mass-centre offset, see :func:`typical_section`) or matrices exported
    from a finite-element model.  M must be symmetric positive definite, K symmetric positive
    semi-definite and C positive semi-definite (its symmetric part); concrete matrices that are not raise
    ``ValueError`` naming the matrix and its smallest eigenvalue (traced ones, inside ``vmap``/``grad``,
    are reported by the flutter analyses as ``RESULTS.unstable_at_u_min`` when they make the still-air
    structure unstable).
    """

    mass: Float[Array, "modes modes"]
    damping: Float[Array, "modes modes"]
    stiffness: Float[Array, "modes modes"]
    mode_shapes: Float[Array, "nodes 3 modes"]
    weights: Float[Array, " nodes"]

    def __init__(self, mass, damping, stiffness, mode_shapes, weights=None):
        self.mass = jnp.asarray(mass, dtype=float)
        self.damping = jnp.asarray(damping, dtype=float)
        self.stiffness = jnp.asarray(stiffness, dtype=float)
        self.mode_shapes = jnp.asarray(mode_shapes, dtype=float)
        n_nodes = self.mode_shapes.shape[0] if self.mode_shapes.ndim == 3 else 1
        self.weights = jnp.ones(n_nodes) if weights is None else jnp.asarray(weights, dtype=float)

    def __check_init__(self):
        where = "MatrixStructure."
        if np.ndim(self.mass) != 2 or np.shape(self.mass)[0] != np.shape(self.mass)[1]:
            raise ValueError(f"{where}mass: expected a square matrix, got shape {np.shape(self.mass)}")
        n = np.shape(self.mass)[0]
        check_shape("damping", self.damping, (n, n), where)
        check_shape("stiffness", self.stiffness, (n, n), where)
        for name in ("mass", "damping", "stiffness"):
            check_finite(name, getattr(self, name), where)
        if is_concrete((self.mass, self.stiffness)):
            m = np.asarray(self.mass)
            if not np.allclose(m, m.T, rtol=1e-10, atol=0):
                raise ValueError(f"{where}mass must be symmetric")
            ev = np.linalg.eigvalsh(0.5 * (m + m.T))
            if ev.min() <= 0:
                raise ValueError(f"{where}mass must be positive definite; smallest eigenvalue {fmt_value(ev.min())}")
            k = np.asarray(self.stiffness)
            evk = np.linalg.eigvalsh(0.5 * (k + k.T))
            if evk.min() < -1e-12 * max(1.0, abs(evk).max()):
                raise ValueError(
                    f"{where}stiffness must be positive semi-definite; smallest eigenvalue {fmt_value(evk.min())}"
                )
        if is_concrete(self.damping):
            c = np.asarray(self.damping)
            evc = np.linalg.eigvalsh(0.5 * (c + c.T))
            if evc.min() < -1e-12 * max(1.0, abs(evc).max()):
                raise ValueError(
                    f"{where}damping must be positive semi-definite (a passive structure dissipates energy in "
                    f"every motion; a negative eigenvalue feeds energy into one); smallest eigenvalue of its "
                    f"symmetric part {fmt_value(evc.min())}"
                )
        _check_modes(where, self.mode_shapes, self.weights, n)

    def mass_matrix(self):
        return self.mass

    def damping_matrix(self):
        return self.damping

    def stiffness_matrix(self):
        return self.stiffness


#: A record for response statistics (σ, spectra) should span at least this many periods of the lowest
#: natural mode (the full-scale convention is a 10-min record, hundreds of periods of a deck mode).
MIN_RECORD_PERIODS = 10.0


def check_record_length(structure: AbstractStructure, duration, where: str = "") -> float:
    """Physical sanity of a record used for buffeting statistics: ``duration`` (s, after any discarded
    transient) against the longest natural period T₁ = 1/f₁ of ``structure`` (concrete only).

    * shorter than one period: ``ValueError`` (the record does not contain one oscillation of the lowest
      mode, so its σ and spectrum describe the start-up, not the response);
    * shorter than :data:`MIN_RECORD_PERIODS` periods: ``UserWarning`` (σ biased low, spectrum without
      the lowest mode's peak resolved).

    Returns the number of periods covered.
    """
    f = concrete_or_none(structure.natural_frequencies_hz())
    T = concrete_or_none(duration)
    if f is None or T is None or not np.all(np.isfinite(f)) or f.size == 0 or float(np.min(f)) <= 0:
        return float("nan")
    if not (np.isfinite(T) and T > 0):  # a non-positive or non-finite duration is the callers' own check
        return float("nan")
    T1 = 1.0 / float(np.min(f))
    n = float(T) / T1
    msg = (f"{where}a record of {float(T):.4g} s covers {n:.3g} period(s) of the lowest mode (f = {1 / T1:.4g} Hz, "
           f"period {T1:.4g} s); buffeting statistics need at least {MIN_RECORD_PERIODS:g} periods "
           f"(≥ {MIN_RECORD_PERIODS * T1:.4g} s; the full-scale convention is 600 s)")
    if n < 1.0:
        raise ValueError(msg)
    if n < MIN_RECORD_PERIODS:
        warnings.warn(msg, UserWarning, stacklevel=3)
    return n


def section_model(
    mass,
    inertia,
    frequency_hz,
    damping_ratio,
    dofs: str = "yzt",
    span: float = 1.0,
) -> ModalStructure:
    """Uncoupled section model with one mode per DOF (mode shapes are unit vectors).

    Args:
        mass: mass (kg, per unit length when ``span`` = 1) of the translational DOFs: a scalar for all,
            one value per translational DOF, or one per DOF in ``dofs`` order (the ``t`` entry ignored).
        inertia: mass moment of inertia about the rotation axis (kg·m², per unit length if span = 1).
        frequency_hz: natural frequency of each DOF in ``dofs`` order (Hz).
        damping_ratio: damping ratio of each DOF (scalar or sequence).
        dofs: which DOFs are present, a string over ``y``, ``z``, ``t`` (θ), e.g. ``"zt"``.
        span: strip length of the section (m): forces per unit length are multiplied by it.
    """
    index = {"y": 0, "z": 1, "t": 2}
    if not dofs or any(d not in index for d in dofs) or len(set(dofs)) != len(dofs):
        raise ValueError(f"section_model: dofs must be distinct letters from 'yzt', got {dofs!r}")
    masses, freq, zeta = _section_arrays(mass, inertia, frequency_hz, damping_ratio, dofs)
    shapes = np.zeros((1, 3, len(dofs)))
    for i, d in enumerate(dofs):
        shapes[0, index[d], i] = 1.0
    return ModalStructure(masses, freq, zeta, shapes, weights=jnp.asarray([span], dtype=float))


@functools.partial(jax.jit, static_argnames="dofs")
def _section_arrays(mass, inertia, frequency_hz, damping_ratio, dofs):
    """(modal masses, frequencies, damping ratios) of :func:`section_model`, in ``dofs`` order: one
    compiled program (a concrete call would otherwise dispatch a dozen one-operation programs)."""
    n = len(dofs)
    translational = [i for i, d in enumerate(dofs) if d != "t"]
    mass = jnp.atleast_1d(jnp.asarray(mass, dtype=float))
    if mass.shape[0] == 1:
        mass = jnp.broadcast_to(mass, (len(translational),))
    elif mass.shape[0] == n:
        mass = mass[np.array(translational, dtype=int)]
    elif mass.shape[0] != len(translational):
        raise ValueError(
            f"section_model: mass must be a scalar or one value per translational DOF "
            f"({len(translational)} for dofs={dofs!r}), got {mass.shape[0]} values"
        )
    it = iter(range(len(translational)))
    masses = jnp.stack([jnp.asarray(inertia, dtype=float) if d == "t" else mass[next(it)] for d in dofs])
    freq = jnp.atleast_1d(jnp.asarray(frequency_hz, dtype=float))
    if freq.shape != (n,):
        raise ValueError(f"section_model: frequency_hz: expected {n} values for dofs={dofs!r}, got {freq.shape[0]}")
    zeta = jnp.broadcast_to(jnp.asarray(damping_ratio, dtype=float), (n,))
    return masses, freq, zeta


def typical_section(
    mass,
    inertia_cg,
    frequency_z_hz,
    frequency_theta_hz,
    damping_ratio,
    offset: float = 0.0,
    span: float = 1.0,
) -> MatrixStructure:
    """Two-DOF (z, θ) typical section with the mass centre ``offset`` metres DOWNSTREAM of the rotation
    (elastic) axis.

    The mass centre moves by z − e θ (a nose-up rotation lowers downstream points), so the kinetic
    energy ½ m (ż − e θ̇)² + ½ I_cg θ̇² gives M = [[m, −m e], [−m e, I_cg + m e²]].  Stiffnesses are
    k_z = m ω_z², k_θ = (I_cg + m e²) ω_θ² (uncoupled-frequency definition about the elastic axis),
    damping C = diag(2 ζ m ω_z, 2 ζ I_ea ω_θ).  With ``offset`` = 0 this is the uncoupled section.
    """
    m = float(mass)
    e = float(offset)
    i_ea = float(inertia_cg) + m * e**2
    wz = 2 * np.pi * float(frequency_z_hz)
    wt = 2 * np.pi * float(frequency_theta_hz)
    zeta = np.broadcast_to(np.asarray(damping_ratio, dtype=float), (2,))
    check_positive("mass", m, "typical_section: ")
    check_positive("inertia_cg", float(inertia_cg), "typical_section: ")
    check_positive("frequency_z_hz", float(frequency_z_hz), "typical_section: ")
    check_positive("frequency_theta_hz", float(frequency_theta_hz), "typical_section: ")
    check_damping_ratio("damping_ratio", zeta, "typical_section: ")
    M = np.array([[m, -m * e], [-m * e, i_ea]])
    K = np.diag([m * wz**2, i_ea * wt**2])
    C = np.diag([2 * zeta[0] * m * wz, 2 * zeta[1] * i_ea * wt])
    shapes = np.zeros((1, 3, 2))
    shapes[0, 1, 0] = 1.0
    shapes[0, 2, 1] = 1.0
    return MatrixStructure(M, C, K, shapes, weights=np.array([float(span)]))


def span_model(
    modal_mass,
    frequency_hz,
    damping_ratio,
    mode_shapes,
    node_coordinates,
) -> ModalStructure:
    """Multimode span model: mode shapes (n_nodes, 3, n_modes) at span nodes x (m); strip weights by
    the trapezoid rule, so ``generalised_force`` integrates section forces along the span."""
    w = trapezoid_weights(node_coordinates)
    return ModalStructure(modal_mass, frequency_hz, damping_ratio, mode_shapes, weights=w)
