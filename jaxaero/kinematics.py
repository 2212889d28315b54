"""What a force model sees at one instant: the section kinematics and the local wind sample.

Core module with no jaxaero dependencies: both :mod:`jaxaero.wind` (which produces wind samples) and
:mod:`jaxaero.forces` (which consumes them) import it, so neither imports the other for these types.

Units and signs (:mod:`jaxaero.conventions`): q = (y [m] along the mean wind, z [m] up, θ [rad]
nose-up); wind components U (mean speed), u (along wind), v (along span), w (vertical, up) in m/s and
their time derivatives u̇, v̇, ẇ in m/s².
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

__all__ = ["Kinematics", "WindSample"]


class Kinematics(eqx.Module):
    """Section kinematics at one instant: displacement ``q``, velocity ``qdot`` and acceleration
    ``qddot``, each (..., 3) = (y [m], z [m], θ [rad]) and their rates."""

    q: Float[Array, "... 3"]
    qdot: Float[Array, "... 3"]
    qddot: Float[Array, "... 3"]

    @classmethod
    def still(cls, shape=(), dtype=float) -> "Kinematics":
        """A deck at rest in its reference position (all zeros), nodes of shape ``shape``."""
        z = jnp.zeros((*shape, 3), dtype=dtype)
        return cls(z, z, z)


class WindSample(eqx.Module):
    """Local wind at one instant, always with its rates.

    Fields (each of shape (...), one value per node): ``U`` mean speed, ``u`` (along wind), ``v`` (along
    span), ``w`` (vertical, up) fluctuations in m/s; ``u_dot``, ``v_dot``, ``w_dot`` their time
    derivatives in m/s².  Winds produce samples through
    :meth:`jaxaero.wind.deterministic.AbstractWind.evaluate`, which differentiates the wind's
    ``components(t)`` exactly in t (forward-mode AD), so a model that reads the rates (Diana's ψ̇, the CQS
    phase lag n_j ẇ, the band-superposition LF model) can never silently see zero rates in turbulence.
    The mean speed is taken as constant: its rate is not carried.
    """

    U: Float[Array, "..."]
    u: Float[Array, "..."]
    v: Float[Array, "..."]
    w: Float[Array, "..."]
    u_dot: Float[Array, "..."]
    v_dot: Float[Array, "..."]
    w_dot: Float[Array, "..."]

    @classmethod
    def frozen(cls, U: ArrayLike, u: ArrayLike = 0.0, v: ArrayLike = 0.0, w: ArrayLike = 0.0) -> "WindSample":
        """A sample of a wind frozen at this instant (u̇ = v̇ = ẇ = 0): for evaluating a model at one
        point (linearisation, static equilibrium, tests).  Time-domain runs never use it."""
        U, u, v, w = (jnp.asarray(a, dtype=jnp.result_type(a, float)) for a in (U, u, v, w))
        return cls(U, u, v, w, jnp.zeros_like(u), jnp.zeros_like(v), jnp.zeros_like(w))

    def broadcast(self, shape) -> "WindSample":
        """Every field broadcast to ``shape`` (e.g. the node shape of a structure)."""
        return jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, shape), self)
