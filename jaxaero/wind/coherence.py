"""Spatial coherence of turbulence: Davenport and the multi-directional exponential model of C22 eq. 2a.

The functions return the **normalised co-spectrum** (real part of the cross-spectral density divided by
the single-point spectrum; quadrature spectrum zero), i.e.

    Re S_ii(f, Δ) / S_i(f) = coh_i(f, Δ),       S_{i1 i2} = 0 for i1 ≠ i2   (C22 eqs. 2a–2b),

for each turbulence component i ∈ (u, v, w).  ``f`` is in **Hz** (the same for one- and two-sided
spectra, since the coherence is a ratio); ``U`` the mean speed (m/s); the separation ``Δ = (ΔX_u, ΔY_v,
ΔZ_w)`` (m) is expressed in the global *wind* axes (X_u along the mean wind, Y_v horizontal across it,
Z_w up).  For a straight deck normal to the mean wind, span separations are along Y_v.

* Davenport (1961; K17 §4 "lateral coherence coefficient 8"):  ``coh_i = exp(−C_i f |Δ| / U)`` with
  one decay coefficient per component.
* C22 eq. 2a:  ``coh_i = exp(−sqrt(Σ_j (K_{i,j} f Δ_j / U)²))`` with a (3 components × 3 directions)
  decay matrix (C22 Table 1, :meth:`ExponentialCoherence.costa2022`).

Both kernels are positive definite in the separation (exponential of a norm), but at low frequency the
coherence matrix of closely spaced nodes tends to the rank-one all-ones matrix, so a Cholesky
factorisation breaks down numerically; :mod:`jaxaero.wind.stochastic` factorises by eigen-decomposition
with clipping.
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._validate import check_nonnegative, check_positive, check_shape
from .spectra import C22_TABLE1

__all__ = [
    "AbstractCoherence",
    "DavenportCoherence",
    "ExponentialCoherence",
    "davenport_coherence",
    "exponential_coherence",
    "node_positions",
    "coherence_matrix",
]


def davenport_coherence(f: ArrayLike, distance: ArrayLike, U, decay) -> Float[Array, "..."]:
    """Davenport co-coherence ``exp(−C f d / U)``: f (Hz), distance d (m, ≥ 0), U (m/s), decay C (–)."""
    where = "davenport_coherence: "
    check_positive("U", U, where)
    check_nonnegative("decay", decay, where)
    check_nonnegative("distance", distance, where)
    f = jnp.asarray(f, dtype=float)
    return jnp.exp(-jnp.asarray(decay, float) * jnp.abs(f) * jnp.asarray(distance, float) / U)


def exponential_coherence(f: ArrayLike, separation: ArrayLike, U, decay) -> Float[Array, "..."]:
    """C22 eq. 2a for one component: ``exp(−sqrt(Σ_j (K_j f Δ_j/U)²))``; separation (..., 3) in wind
    axes (m), decay ``K_j`` (3,) for directions (X_u, Y_v, Z_w)."""
    where = "exponential_coherence: "
    check_positive("U", U, where)
    check_nonnegative("decay", decay, where)
    f = jnp.asarray(f, dtype=float)
    d = jnp.asarray(separation, dtype=float)
    a = jnp.broadcast_to(jnp.asarray(decay, float), d.shape) * d * (jnp.abs(f)[..., None] / U)
    return jnp.exp(-_safe_norm(a))


def _safe_norm(a):
    """Euclidean norm over the last axis with a finite gradient at 0."""
    s = jnp.sum(a * a, axis=-1)
    pos = s > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, s, 1.0)), 0.0)


class AbstractCoherence(eqx.Module):
    """Co-coherence of the three components as a function of frequency (Hz), mean speed and separation."""

    @abc.abstractmethod
    def __call__(self, f: ArrayLike, U, separation: ArrayLike) -> Float[Array, "... 3"]:
        """Normalised co-spectra of (u, v, w): ``f`` (...) in Hz, ``separation`` (..., 3) in wind axes (m)
        broadcast against ``f``; returns ``broadcast(f, separation[..., 0]).shape + (3,)``."""


class DavenportCoherence(AbstractCoherence):
    """Davenport coherence ``exp(−C_i f |Δ| / U)``, one decay coefficient per component.

    Fields: ``decay`` (C_u, C_v, C_w) (–, ≥ 0).  A scalar is used for all components (K17: 8).
    """

    decay: Float[Array, " 3"]

    def __init__(self, decay=8.0):
        self.decay = jnp.broadcast_to(jnp.asarray(decay, dtype=float), (3,))

    def __check_init__(self):
        check_shape("decay", self.decay, (3,), "DavenportCoherence.")
        check_nonnegative("decay", self.decay, "DavenportCoherence.")

    def __call__(self, f, U, separation):
        check_positive("U", U, "DavenportCoherence: ")
        d = _safe_norm(jnp.asarray(separation, dtype=float))
        f, d = jnp.broadcast_arrays(jnp.abs(jnp.asarray(f, dtype=float)), d)  # explicit: f (...) vs pairs
        x = (f * d / U)[..., None]
        return jnp.exp(-jnp.broadcast_to(self.decay, x.shape[:-1] + (3,)) * x)


class ExponentialCoherence(AbstractCoherence):
    """Multi-directional exponential coherence of C22 eq. 2a.

    Fields: ``decay`` (3, 3): ``decay[i, j] = K_{i, j}`` for component i ∈ (u, v, w) and direction
    j ∈ (X_u, Y_v, Z_w) (–, ≥ 0).  :meth:`costa2022` gives C22 Table 1.
    """

    decay: Float[Array, "3 3"]

    def __init__(self, decay):
        self.decay = jnp.asarray(decay, dtype=float)

    def __check_init__(self):
        check_shape("decay", self.decay, (3, 3), "ExponentialCoherence.")
        check_nonnegative("decay", self.decay, "ExponentialCoherence.")

    @classmethod
    def costa2022(cls) -> "ExponentialCoherence":
        """C22 Table 1 decay coefficients K_{i,j}."""
        return cls(C22_TABLE1["decay"])

    def __call__(self, f, U, separation):
        check_positive("U", U, "ExponentialCoherence: ")
        d = jnp.asarray(separation, dtype=float)[..., None, :]  # (..., 1 comp, 3 dirs)
        f = jnp.abs(jnp.asarray(f, dtype=float))[..., None, None]
        batch = jnp.broadcast_shapes(d.shape[:-2], f.shape[:-2])  # explicit broadcasting to one rank
        decay = jnp.broadcast_to(self.decay, batch + (3, 3))
        d, f = jnp.broadcast_to(d, batch + (1, 3)), jnp.broadcast_to(f, batch + (1, 1))
        return jnp.exp(-_safe_norm(decay * d * f / U))


def node_positions(coordinates) -> np.ndarray:
    """Node positions (n, 3) in wind axes (m) from span coordinates (n,) of a straight deck normal to
    the wind (placed on the Y_v axis) or from positions (n, 3).  Concrete input only; nodes must be
    distinct, and 1-D span coordinates strictly increasing (the node order of the structure)."""
    x = np.asarray(coordinates, dtype=float)
    if x.ndim == 0:
        x = x[None]
    if x.ndim == 1:
        if not np.all(np.isfinite(x)):
            raise ValueError("node coordinates must be finite")
        d = np.diff(x)
        if (d == 0).any():
            i = int(np.argwhere(d == 0)[0][0])
            raise ValueError(f"node coordinates: duplicated node {x[i]!r} at indices {i} and {i + 1}")
        if (d < 0).any():
            i = int(np.argwhere(d < 0)[0][0])
            raise ValueError(
                f"node coordinates must be sorted (strictly increasing); {x[i]!r} (index {i}) is followed "
                f"by {x[i + 1]!r}"
            )
        pos = np.zeros((x.size, 3))
        pos[:, 1] = x
        return pos
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"node positions: expected shape (n,) or (n, 3), got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("node positions must be finite")
    dist = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=-1)
    np.fill_diagonal(dist, np.inf)
    if (dist == 0).any():
        i, j = (int(v) for v in np.argwhere(dist == 0)[0])
        raise ValueError(f"node positions: nodes {i} and {j} coincide at {x[i].tolist()}")
    return x


def coherence_matrix(coherence: AbstractCoherence, f: ArrayLike, U, positions) -> Float[Array, "... 3 n n"]:
    """Co-coherence matrices ``(f.shape..., 3, n, n)`` of the three components between all node pairs;
    ``positions`` (n, 3) in wind axes (m), f in Hz."""
    p = jnp.asarray(positions, dtype=float)
    sep = p[:, None, :] - p[None, :, :]  # (n, n, 3)
    f = jnp.asarray(f, dtype=float)
    c = coherence(f[..., None, None], U, sep)  # (..., n, n, 3)
    return jnp.moveaxis(c, -1, -3)


