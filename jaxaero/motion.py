"""Prescribed section motion for forced-motion runs (the wind-tunnel forced-oscillation test).

A motion is an ``eqx.Module`` with ``evaluate(t) -> Kinematics`` giving q, q̇, q̈ exactly (analytic
derivatives), so forced-motion forces and aerodynamic states are integrated without differencing noise.
DOFs (y [m], z [m] up, θ [rad] nose-up).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._validate import check_finite, check_positive
from .kinematics import Kinematics


class HarmonicMotion(eqx.Module):
    """Sum of harmonics per DOF:  q_d(t) = mean_d + Σ_k a_{k,d} sin(2π f_k t + φ_{k,d}).

    Fields: ``frequency_hz`` (n,), ``amplitude`` (n, 3) in (m, m, rad), ``phase`` (n, 3) rad,
    ``mean`` (3,) in (m, m, rad).
    """

    frequency_hz: Float[Array, " n"]
    amplitude: Float[Array, "n 3"]
    phase: Float[Array, "n 3"]
    mean: Float[Array, " 3"]

    def __init__(self, frequency_hz, amplitude, phase=0.0, mean=(0.0, 0.0, 0.0)):
        self.frequency_hz = jnp.atleast_1d(jnp.asarray(frequency_hz, dtype=float))
        n = self.frequency_hz.shape[0]
        self.amplitude = jnp.broadcast_to(jnp.asarray(amplitude, dtype=float), (n, 3))
        self.phase = jnp.broadcast_to(jnp.asarray(phase, dtype=float), (n, 3))
        self.mean = jnp.broadcast_to(jnp.asarray(mean, dtype=float), (3,))

    @classmethod
    def torsional(cls, frequency_hz, amplitude_rad, mean_rad=0.0) -> "HarmonicMotion":
        return cls(frequency_hz, jnp.array([0.0, 0.0, amplitude_rad]), mean=(0.0, 0.0, mean_rad))

    @classmethod
    def vertical(cls, frequency_hz, amplitude_m, mean_rad=0.0) -> "HarmonicMotion":
        return cls(frequency_hz, jnp.array([0.0, amplitude_m, 0.0]), mean=(0.0, 0.0, mean_rad))

    def __check_init__(self):
        check_positive("frequency_hz", self.frequency_hz, "HarmonicMotion.")
        for name in ("amplitude", "phase", "mean"):
            check_finite(name, getattr(self, name), "HarmonicMotion.")

    def evaluate(self, t) -> Kinematics:
        w = 2 * jnp.pi * self.frequency_hz[:, None]
        arg = w * t + self.phase
        q = self.mean + jnp.sum(self.amplitude * jnp.sin(arg), axis=0)
        qd = jnp.sum(self.amplitude * w * jnp.cos(arg), axis=0)
        qdd = -jnp.sum(self.amplitude * w**2 * jnp.sin(arg), axis=0)
        return Kinematics(q, qd, qdd)
