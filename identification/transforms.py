"""Parameter domains of a fit: maps between an unconstrained vector u and a physical parameter p.

Every fitted leaf of a model gets a transform; the optimiser works on u ∈ ℝⁿ, the model sees
p = T(u).  ``scale`` is the parameter's physical scale (its unit of change), so that u is O(1) and the
least-squares problem is well conditioned whatever the units (N/m, rad, 1/s …).

* :class:`Free`        p = s·u                                   (any real value)
* :class:`Positive`    p = s·softplus(u)                         (p > 0: stiffnesses, poles d > 0 of a
                                                                  stable RFA, damping of an element)
* :class:`Bounded`     p = lo + (hi − lo)·sigmoid(u)              (lo < p < hi: a gate threshold)
* :class:`Increasing`  p₀ = s·u₀, p_i = p_{i−1} + s·softplus(u_i) (monotone thresholds or poles along the
                                                                  last axis)

``mask`` (optional, boolean, the leaf's shape) frees only some entries; the others stay at their
initial value.  Inverse maps raise a ``ValueError`` naming the parameter when the initial value lies
outside the domain (no silent clipping).
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np


def _softplus_inverse(y):
    # log(exp(y) − 1), stable for large y
    return y + jnp.log(-jnp.expm1(-y))


class AbstractTransform(eqx.Module):
    """Map between unconstrained u and physical p (same shape as the leaf)."""

    scale: object = None
    mask: object = None

    def default_scale(self, p0) -> np.ndarray:
        a = np.abs(np.asarray(p0, dtype=float))
        return np.where(a > 0, a, 1.0)

    @abc.abstractmethod
    def to_physical(self, u, s):
        """Physical value p = T(u) for unconstrained ``u`` and scale ``s`` (traceable)."""

    @abc.abstractmethod
    def to_unconstrained(self, p, s, name: str):
        """Inverse map u = T⁻¹(p) of a concrete initial value; ValueError naming ``name`` outside the domain."""


class Free(AbstractTransform):
    """Unconstrained parameter, p = s·u."""

    def to_physical(self, u, s):
        return s * u

    def to_unconstrained(self, p, s, name):
        return p / s


class Positive(AbstractTransform):
    """Strictly positive parameter, p = s·softplus(u)."""

    def to_physical(self, u, s):
        return s * jax.nn.softplus(u)

    def to_unconstrained(self, p, s, name):
        p = np.asarray(p, dtype=float)
        if not np.all(p > 0):
            raise ValueError(f"fit parameter {name}: Positive() needs an initial value > 0, got {p.tolist()}")
        return _softplus_inverse(jnp.asarray(p / s))


class Bounded(AbstractTransform):
    """Parameter inside (lower, upper), p = lo + (hi − lo)·sigmoid(u); ``scale`` is unused."""

    lower: float = -np.inf
    upper: float = np.inf

    def __init__(self, lower, upper, *, mask=None):
        self.lower, self.upper, self.mask, self.scale = float(lower), float(upper), mask, None

    def __check_init__(self):
        if not (np.isfinite(self.lower) and np.isfinite(self.upper) and self.lower < self.upper):
            raise ValueError(f"Bounded: need finite lower < upper, got ({self.lower}, {self.upper})")

    def default_scale(self, p0):
        return np.ones(np.shape(p0))

    def to_physical(self, u, s):
        return self.lower + (self.upper - self.lower) * jax.nn.sigmoid(u)

    def to_unconstrained(self, p, s, name):
        p = np.asarray(p, dtype=float)
        if not np.all((p > self.lower) & (p < self.upper)):
            raise ValueError(
                f"fit parameter {name}: Bounded({self.lower}, {self.upper}) needs an initial value strictly "
                f"inside the bounds, got {p.tolist()}"
            )
        x = (p - self.lower) / (self.upper - self.lower)
        return jnp.asarray(np.log(x) - np.log1p(-x))


class Increasing(AbstractTransform):
    """Strictly increasing along the last axis: p₀ = s·u₀, p_i = p_{i−1} + s·softplus(u_i)."""

    def default_scale(self, p0):
        p0 = np.asarray(p0, dtype=float)
        if p0.shape[-1] > 1:
            return np.full(p0.shape, float(np.mean(np.diff(p0, axis=-1))) or 1.0)
        return super().default_scale(p0)

    def to_physical(self, u, s):
        steps = jnp.concatenate([u[..., :1], jax.nn.softplus(u[..., 1:])], axis=-1)
        return jnp.cumsum(s * steps, axis=-1)

    def to_unconstrained(self, p, s, name):
        p = np.asarray(p, dtype=float)
        d = np.diff(p, axis=-1)
        if self.mask is not None:
            raise ValueError(f"fit parameter {name}: Increasing() does not take a mask")
        if not np.all(d > 0):
            raise ValueError(f"fit parameter {name}: Increasing() needs a strictly increasing initial value, "
                             f"got {p.tolist()}")
        s = np.asarray(s, dtype=float)
        u0 = p[..., :1] / s[..., :1]
        rest = _softplus_inverse(jnp.asarray(d / s[..., 1:]))
        return jnp.concatenate([jnp.asarray(u0), rest], axis=-1)


__all__ = ["AbstractTransform", "Free", "Positive", "Bounded", "Increasing"]
