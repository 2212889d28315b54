"""Tuned mass dampers attached to a modal structure (the TMD degrees of freedom added to the modal equations).

TMD model (vertical dampers).  TMD j of mass m_j = μ_j m_ref (kg; kg/m for a section model of unit strip),
frequency f_j (Hz) and damping ratio ζ_j is attached at span coordinate x_j (m) and lateral offset e_j
(m, downstream of the rotation axis, so a nose-up rotation θ lowers it: attachment displacement
z − e θ, as in :func:`jaxaero.structure.typical_section`).  With ψ_j (n_modes,) the attachment
displacement per unit modal coordinate and w_j the absolute TMD displacement (m), the equations of
(η, w) are

    M = [[M_s, 0], [0, diag m]],
    K = [[K_s + Ψᵀ diag(k) Ψ, −Ψᵀ diag(k)], [−diag(k) Ψ, diag(k)]],   k_j = m_j (2π f_j)²,
    C likewise with c_j = 2 ζ_j m_j (2π f_j),

(the energy ½ k_j (w_j − ψ_j·η)² and ½ c_j (ẇ_j − ψ_j·η̇)²) and the TMD coordinates carry no aerodynamic
force (zero mode shapes), so any flutter system or buffeting analysis of the structure sees them as
purely mechanical DOFs.  μ is relative to ``reference_mass`` (e.g. the deck mass per metre of a section, or
a modal mass).

Attachment along the span.  ψ_j = z(x_j) − e_j θ(x_j) with the mode shapes z, θ interpolated between the
span nodes.  ``interpolation="hermite"`` (default) is the piecewise cubic Hermite interpolant with nodal
slopes from the second-order three-point finite-difference formula on the (non-uniform) node grid: it is
C¹ in x, so ∂U_cr/∂x and ∂σ/∂x exist and are continuous (error O(Δx³) for smooth shapes);
``"linear"`` is piecewise linear (the gradient in x jumps at the nodes).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from ..structure import AbstractStructure

__all__ = ["INTERPOLATIONS", "TMDStructure", "hermite_interpolate", "nodal_slopes", "with_tmds"]

#: Interpolations of the mode shapes at a TMD position (module docstring).
INTERPOLATIONS = ("hermite", "linear")


def nodal_slopes(x, y):
    """dy/dx at the nodes ``x`` (n,) of ``y`` (n, ...): three-point second-order finite differences on a
    non-uniform grid (one-sided at the ends); the secant for two nodes."""
    x = jnp.asarray(x, dtype=float)
    y = jnp.asarray(y, dtype=float)
    if x.shape[0] == 2:
        s = (y[1] - y[0]) / (x[1] - x[0])
        return jnp.stack([s, s])
    ex = (slice(None),) + (None,) * (y.ndim - 1)
    h = jnp.diff(x)
    hl, hr = h[:-1][ex], h[1:][ex]
    inner = (-hr / (hl * (hl + hr)) * y[:-2] + (hr - hl) / (hl * hr) * y[1:-1]
             + hl / (hr * (hl + hr)) * y[2:])
    h0, h1 = h[0], h[1]
    first = (-(2 * h0 + h1) / (h0 * (h0 + h1)) * y[0] + (h0 + h1) / (h0 * h1) * y[1]
             - h0 / (h1 * (h0 + h1)) * y[2])
    g0, g1 = h[-1], h[-2]  # last and second-to-last intervals
    last = ((2 * g0 + g1) / (g0 * (g0 + g1)) * y[-1] - (g0 + g1) / (g0 * g1) * y[-2]
            + g0 / (g1 * (g0 + g1)) * y[-3])
    return jnp.concatenate([first[None], inner, last[None]], axis=0)


def hermite_interpolate(xq, x, y, dy=None):
    """Piecewise cubic Hermite interpolant of ``y`` (n, ...) with slopes ``dy`` (default
    :func:`nodal_slopes`) at nodes ``x`` (n,), evaluated at ``xq`` (k,): (k, ...).  C¹ and differentiable
    in ``xq``; points outside [x₀, x_{n−1}] use the end cubic."""
    x = jnp.asarray(x, dtype=float)
    y = jnp.asarray(y, dtype=float)
    dy = nodal_slopes(x, y) if dy is None else dy
    xq = jnp.asarray(xq, dtype=float)
    i = jnp.clip(jnp.searchsorted(x, xq, side="right") - 1, 0, x.shape[0] - 2)
    h = x[i + 1] - x[i]
    t = (xq - x[i]) / h
    ex = (slice(None),) + (None,) * (y.ndim - 1)
    t, hh = t[ex], h[ex]
    h00 = (1 + 2 * t) * (1 - t) ** 2
    h10 = t * (1 - t) ** 2
    h01 = t**2 * (3 - 2 * t)
    h11 = t**2 * (t - 1)
    return h00 * y[i] + h10 * hh * dy[i] + h01 * y[i + 1] + h11 * hh * dy[i + 1]


class TMDStructure(AbstractStructure):
    """``base`` modal structure + k vertical TMDs (module docstring); the modal coordinates are
    (η of ``base``, w₁ … w_k) with w_j the absolute TMD displacement (m).

    Fields (every array differentiable): ``mass_ratio`` μ (k,) (–, × ``reference_mass``), ``frequency_hz``
    (k,) (Hz), ``damping_ratio`` (k,) (–), ``position`` (k,) span coordinate x (m; ignored for a
    single-node section), ``offset`` (k,) lateral offset e (m, downstream positive), ``node_coordinates``
    (n_nodes,) (m), ``reference_mass`` (kg or kg/m); ``interpolation`` (static) one of
    :data:`INTERPOLATIONS`.
    """

    base: AbstractStructure
    mass_ratio: Array
    frequency_hz: Array
    damping_ratio: Array
    position: Array
    offset: Array
    node_coordinates: Array
    reference_mass: Array
    interpolation: str = eqx.field(static=True, default="hermite")

    def __init__(self, base, mass_ratio, frequency_hz, damping_ratio, position, offset, node_coordinates,
                 reference_mass, interpolation="hermite"):
        self.base = base
        self.mass_ratio, self.frequency_hz, self.damping_ratio = mass_ratio, frequency_hz, damping_ratio
        self.position, self.offset = position, offset
        self.node_coordinates, self.reference_mass = node_coordinates, reference_mass
        self.interpolation = interpolation

    def invalid_parameters(self):
        """The base structure's check, and a TMD mass ratio or frequency <= 0 or non-finite (issue #30)."""
        ok = (jnp.all(self.mass_ratio > 0) & jnp.all(self.frequency_hz > 0) & jnp.all(jnp.isfinite(self.mass_ratio))
              & jnp.all(jnp.isfinite(self.frequency_hz)) & jnp.all(jnp.isfinite(self.damping_ratio)))
        return self.base.invalid_parameters() | ~ok

    def __check_init__(self):
        if self.interpolation not in INTERPOLATIONS:
            raise ValueError(f"TMDStructure.interpolation: expected one of {INTERPOLATIONS}, "
                             f"got {self.interpolation!r}")

    @property
    def mode_shapes(self):
        phi = self.base.mode_shapes
        return jnp.concatenate([phi, jnp.zeros(phi.shape[:2] + (self.n_tmd,))], axis=-1)

    @property
    def weights(self):
        return self.base.weights

    @property
    def n_tmd(self) -> int:
        return self.mass_ratio.shape[0]

    def shapes_at(self, x):
        """(z, θ) mode shapes of ``base`` at span coordinates ``x`` (k,) (m): two (k, n_modes) arrays
        (m and rad per unit modal coordinate), interpolated as ``interpolation`` says."""
        phi = self.base.mode_shapes  # (nodes, 3, n)
        x = jnp.atleast_1d(jnp.asarray(x, dtype=float))
        if phi.shape[0] == 1:
            return (jnp.broadcast_to(phi[0, 1], (x.shape[0], phi.shape[2])),
                    jnp.broadcast_to(phi[0, 2], (x.shape[0], phi.shape[2])))
        xs = self.node_coordinates
        zt = phi[:, 1:3, :]
        if self.interpolation == "hermite":
            v = hermite_interpolate(x, xs, zt)
        else:
            v = jax.vmap(lambda col: jnp.interp(x, xs, col), in_axes=1, out_axes=1)(zt.reshape(zt.shape[0], -1))
            v = v.reshape(x.shape[0], 2, -1)
        return v[:, 0, :], v[:, 1, :]

    def attachment(self):
        """Ψ (k, n_modes): attachment displacement (m) per unit modal coordinate, ψ_j = z(x_j) − e_j θ(x_j)."""
        z, t = self.shapes_at(self.position)
        return z - self.offset[:, None] * t

    def deck_displacement(self, x, offset=0.0):
        """Row vector r (n_modes + k,) with r·(η, w) the vertical deck displacement (m) at span coordinate
        ``x`` (m, scalar) and lateral ``offset`` (m, downstream): z(x) − e θ(x); zero on the TMD DOFs."""
        z, t = self.shapes_at(jnp.atleast_1d(x))
        r = z[0] - jnp.asarray(offset, dtype=float) * t[0]
        return jnp.concatenate([r, jnp.zeros(self.n_tmd)])

    def stroke(self, j: int):
        """Row vector r (n_modes + k,) with r·(η, w) the stroke w_j − ψ_j·η (m) of TMD j (relative motion)."""
        P = self.attachment()
        return jnp.concatenate([-P[j], jnp.zeros(self.n_tmd).at[j].set(1.0)])

    def _tmd(self):
        m = self.mass_ratio * self.reference_mass
        w = 2 * jnp.pi * self.frequency_hz
        return m, m * w**2, 2 * self.damping_ratio * m * w

    def _couple(self, Ms, d):
        P = self.attachment()
        top = jnp.concatenate([Ms + P.T @ (d[:, None] * P), -(P.T * d[None, :])], axis=1)
        bot = jnp.concatenate([-(d[:, None] * P), jnp.diag(d)], axis=1)
        return jnp.concatenate([top, bot], axis=0)

    def mass_matrix(self):
        m, _, _ = self._tmd()
        n, k = self.base.n_modes, self.n_tmd
        Ms = self.base.mass_matrix()
        return jnp.block([[Ms, jnp.zeros((n, k))], [jnp.zeros((k, n)), jnp.diag(m)]])

    def stiffness_matrix(self):
        _, kk, _ = self._tmd()
        return self._couple(self.base.stiffness_matrix(), kk)

    def damping_matrix(self):
        _, _, c = self._tmd()
        return self._couple(self.base.damping_matrix(), c)


def with_tmds(base: AbstractStructure, mass_ratio, frequency_hz, damping_ratio, *, offset=0.0, position=0.0,
              node_coordinates=None, reference_mass=None, interpolation: str = "hermite") -> TMDStructure:
    """``base`` with TMDs attached (arrays of one entry per TMD; scalars broadcast).

    Args:
        base: the modal structure (section: one node; span: nodes at ``node_coordinates``).
        mass_ratio: μ_j > 0 (–), TMD mass / ``reference_mass``.
        frequency_hz: f_j > 0 (Hz), the TMD's own frequency sqrt(k_j/m_j)/(2π).
        damping_ratio: ζ_j in [0, 1) (–), c_j / (2 m_j 2π f_j).
        offset: e_j (m), lateral attachment offset downstream of the rotation axis.
        position: x_j (m), span coordinate on [x₀, x_{n−1}] (ignored for a section model).
        node_coordinates: span coordinates (m) of the nodes of ``base``; required for a span model.
        reference_mass: kg (or kg/m); default the first modal mass of ``base``.
        interpolation: ``"hermite"`` (C¹, default) or ``"linear"`` (module docstring).
    """
    mu = jnp.atleast_1d(jnp.asarray(mass_ratio, dtype=float))
    if mu.ndim != 1:
        raise ValueError(f"with_tmds: mass_ratio must be a scalar or a 1-D array (one per TMD), got shape {mu.shape}")
    if not np.all(np.isfinite(np.asarray(mu))):  # issue #30: NaN > 0 is False, so NaN passed the sign check
        raise ValueError(f"with_tmds: mass_ratio must be finite, got {np.asarray(mu).tolist()}")
    k = mu.shape[0]

    def arr(name, v):
        a0 = jnp.asarray(v, dtype=float)
        if a0.ndim > 1 or (a0.ndim == 1 and a0.shape[0] not in (1, k)):  # issue #30: name the mismatch
            raise ValueError(f"with_tmds: {name} has {a0.shape[0] if a0.ndim == 1 else a0.shape} values for {k} "
                             f"TMD(s) (mass_ratio has {k}): give one per TMD or a scalar")
        a = jnp.broadcast_to(a0, (k,))
        if not np.all(np.isfinite(np.asarray(a))):
            raise ValueError(f"with_tmds: {name} must be finite, got {np.asarray(a).tolist()}")
        return a

    f, z, e, x = arr("frequency_hz", frequency_hz), arr("damping_ratio", damping_ratio), arr("offset", offset), \
        arr("position", position)
    for name, a in (("mass_ratio", mu), ("frequency_hz", f)):
        if np.any(np.asarray(a) <= 0):
            raise ValueError(f"with_tmds: {name} must be > 0, got {np.asarray(a).tolist()}")
    if np.any(np.asarray(z) < 0) or np.any(np.asarray(z) >= 1):
        raise ValueError(f"with_tmds: damping_ratio must be in [0, 1), got {np.asarray(z).tolist()}")
    if interpolation not in INTERPOLATIONS:
        raise ValueError(f"with_tmds: interpolation must be one of {INTERPOLATIONS}, got {interpolation!r}")
    n_nodes = base.mode_shapes.shape[0]
    if node_coordinates is None:
        if n_nodes > 1:
            raise ValueError("with_tmds: node_coordinates (m) are required for a span model (n_nodes > 1)")
        xs = jnp.zeros(1)
    else:
        xs = jnp.asarray(node_coordinates, dtype=float)
        if xs.shape != (n_nodes,):
            raise ValueError(f"with_tmds: node_coordinates: expected shape ({n_nodes},), got {xs.shape}")
        if n_nodes > 1 and np.any(np.diff(np.asarray(xs)) <= 0):
            raise ValueError("with_tmds: node_coordinates must be strictly increasing")
        if np.any(np.asarray(x) < float(xs[0])) or np.any(np.asarray(x) > float(xs[-1])):
            raise ValueError(f"with_tmds: position must lie on the span [{float(xs[0])}, {float(xs[-1])}] m, "
                             f"got {np.asarray(x).tolist()}")
    mref = jnp.asarray(base.mass_matrix()[0, 0] if reference_mass is None else reference_mass, dtype=float)
    if not float(mref) > 0:
        raise ValueError(f"with_tmds: reference_mass must be > 0, got {float(mref)!r}")
    return TMDStructure(base, mu, f, z, x, e, xs, mref, interpolation)
