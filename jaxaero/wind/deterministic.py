"""Deterministic wind: mean speed plus harmonic gusts or a user-supplied time series.

Every wind is an ``eqx.Module`` that defines ``components(t) -> (U, u, v, w)`` (pure in the time ``t``
[s]); the concrete :meth:`AbstractWind.evaluate` turns it into a :class:`~jaxaero.kinematics.WindSample`
that always carries the rates u̇, v̇, ẇ, computed once, exactly, by forward-mode differentiation of
``components`` in t (``jax.jvp``: the exact derivative of a time series' interpolant, the analytic one of
a harmonic gust).  The simulator samples winds at Runge–Kutta stage times and can ``vmap`` over their
fields (e.g. mean speeds); a force model never needs a wrapper to see the rates.
Components: u along the mean wind, v along the span, w vertical (up), m/s.  A vertical gust expressed
as an angle uses w = U tan(angle): D10's "w/V = 1°" is an angle amplitude of 1°.
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._validate import check_finite, check_nonnegative, check_positive, check_shape
from ..kinematics import WindSample


class AbstractWind(eqx.Module):
    """Wind at the deck as a function of time."""

    @abc.abstractmethod
    def components(self, t) -> tuple[Array, Array, Array, Array]:
        """(U, u, v, w) in m/s at time ``t`` (s); each of shape () or (n_nodes,); differentiable in t."""

    def evaluate(self, t) -> WindSample:
        """The wind sample at time ``t`` (s) with its exact rates (u̇, v̇, ẇ) = d(u, v, w)/dt (m/s²),
        by one forward-mode JVP of :meth:`components` in t."""
        t = jnp.asarray(t, dtype=jnp.result_type(t, float))
        (U, u, v, w), (_, ud, vd, wd) = jax.jvp(self.components, (t,), (jnp.ones_like(t),))
        return WindSample(U, u, v, w, ud, vd, wd)

    def check_covers(self, t_end: float) -> None:
        """Raise if the wind is not defined on [0, t_end]; analytic winds are defined everywhere."""


class SteadyWind(AbstractWind):
    """Uniform mean wind ``U`` (m/s, ≥ 0; 0 is still air) along +y, no fluctuations."""

    U: Float[Array, ""]

    def __init__(self, U):
        self.U = jnp.asarray(U, dtype=float)

    def __check_init__(self):
        check_nonnegative("U", self.U, "SteadyWind.")

    def components(self, t):
        z = jnp.zeros_like(self.U)
        return self.U, z, z, z


class HarmonicWind(AbstractWind):
    """Mean wind plus a sum of harmonic gusts, uniform along the span (fully coherent):

        u(t) = Σ_k a_u,k cos(2π f_k t + φ_u,k),   w(t) = Σ_k a_w,k cos(2π f_k t + φ_w,k).

    Fields: ``U`` mean speed (m/s), ``frequency_hz`` (n,), ``u_amplitude``/``w_amplitude`` (n,) in m/s,
    ``u_phase``/``w_phase`` (n,) in rad.
    """

    U: Float[Array, ""]
    frequency_hz: Float[Array, " n"]
    u_amplitude: Float[Array, " n"]
    w_amplitude: Float[Array, " n"]
    u_phase: Float[Array, " n"]
    w_phase: Float[Array, " n"]

    def __init__(self, U, frequency_hz, u_amplitude=0.0, w_amplitude=0.0, u_phase=0.0, w_phase=0.0):
        self.U = jnp.asarray(U, dtype=float)
        self.frequency_hz = jnp.atleast_1d(jnp.asarray(frequency_hz, dtype=float))
        n = self.frequency_hz.shape
        self.u_amplitude = jnp.broadcast_to(jnp.asarray(u_amplitude, dtype=float), n)
        self.w_amplitude = jnp.broadcast_to(jnp.asarray(w_amplitude, dtype=float), n)
        self.u_phase = jnp.broadcast_to(jnp.asarray(u_phase, dtype=float), n)
        self.w_phase = jnp.broadcast_to(jnp.asarray(w_phase, dtype=float), n)

    @classmethod
    def vertical_gust(cls, U, angle_deg, frequency_hz, phase=0.0) -> "HarmonicWind":
        """Harmonic vertical gust of angle amplitude ``angle_deg`` (w = U tan(angle)), as in D10 Fig. 9."""
        w = jnp.asarray(U, dtype=float) * jnp.tan(jnp.deg2rad(jnp.asarray(angle_deg, dtype=float)))
        return cls(U, frequency_hz, w_amplitude=w, w_phase=phase)

    def __check_init__(self):
        where = "HarmonicWind."
        check_positive("U", self.U, where)
        check_positive("frequency_hz", self.frequency_hz, where)
        for name in ("u_amplitude", "w_amplitude", "u_phase", "w_phase"):
            check_finite(name, getattr(self, name), where)

    def components(self, t):
        arg = 2 * jnp.pi * self.frequency_hz * t
        u = jnp.sum(self.u_amplitude * jnp.cos(arg + self.u_phase))
        w = jnp.sum(self.w_amplitude * jnp.cos(arg + self.w_phase))
        return self.U, u, jnp.zeros_like(u), w


class TimeSeriesWind(AbstractWind):
    """User-supplied fluctuations sampled at t_k = k·dt (k = 0 … n−1), linearly interpolated in time.
    The rates of a sample are the exact derivative of the interpolant, (x_{k+1} − x_k)/dt on
    [t_k, t_{k+1}) (and on the closed last interval).

    Fields: ``U`` mean speed (m/s; scalar or (n_nodes,)), ``dt`` sample interval (s), ``u``, ``v``, ``w``
    arrays of shape (n,) or (n, n_nodes) in m/s.  Evaluating outside [0, (n−1)dt] is an error: the
    simulator checks coverage before a run (no silent extrapolation).
    """

    U: Float[Array, "..."]
    dt: float = eqx.field(static=True)
    u: Float[Array, "n ..."]
    v: Float[Array, "n ..."]
    w: Float[Array, "n ..."]

    def __init__(self, U, dt, u=None, v=None, w=None):
        arrays = [a for a in (u, v, w) if a is not None]
        if not arrays:
            raise ValueError("TimeSeriesWind: give at least one of u, v, w")
        shape = np.shape(arrays[0])
        self.U = jnp.asarray(U, dtype=float)
        self.dt = float(dt)
        self.u = jnp.zeros(shape) if u is None else jnp.asarray(u, dtype=float)
        self.v = jnp.zeros(shape) if v is None else jnp.asarray(v, dtype=float)
        self.w = jnp.zeros(shape) if w is None else jnp.asarray(w, dtype=float)

    def __check_init__(self):
        where = "TimeSeriesWind."
        check_positive("U", self.U, where)
        check_positive("dt", self.dt, where)
        shape = np.shape(self.u)
        if len(shape) < 1 or shape[0] < 2:
            raise ValueError(f"{where}u: need at least 2 samples along axis 0, got shape {shape}")
        for name in ("u", "v", "w"):
            check_shape(name, getattr(self, name), shape, where)
            check_finite(name, getattr(self, name), where)

    @property
    def duration(self) -> float:
        return (self.u.shape[0] - 1) * self.dt

    def check_covers(self, t_end: float) -> None:
        if t_end > self.duration * (1 + 1e-12) + 1e-12:
            raise ValueError(
                f"TimeSeriesWind: record covers [0, {self.duration}] s but the run needs t up to {t_end} s"
            )

    def components(self, t):
        n = self.u.shape[0]
        s = t / self.dt  # not clipped: the slope is exact up to and at the last sample (coverage is checked)
        i = jnp.clip(jnp.floor(s).astype(int), 0, n - 2)
        a = s - i

        def lerp(x):
            return (1 - a) * x[i] + a * x[i + 1]

        return self.U, lerp(self.u), lerp(self.v), lerp(self.w)


__all__ = ["AbstractWind", "SteadyWind", "HarmonicWind", "TimeSeriesWind"]
