"""A test-only force model: the whole of what adding a model to jaxaero takes is this file plus one
``registry.register(...)`` line (done in tests/test_registry.py).

``ToyTorsion`` is linear: a torsional aerodynamic stiffness and (negative) damping plus quasi-steady-like
buffeting by the vertical gust w (signs of :mod:`jaxaero.conventions`: z and L up, θ and M nose-up):

    D = 0,
    L = ½ρUB · c_w · w,
    M = ½ρU²B² · a · θ + ½ρUB³ · b · θ̇ + ½ρUB² · m_w · w.

On an uncoupled (z, θ) section with torsional inertia I, stiffness k_θ = I ω_θ² and damping
c_θ = 2 ζ_θ I ω_θ, the θ equation is a damped oscillator I θ̈ + (c_θ − ½ρUB³b) θ̇ + (k_θ − ½ρU²B²a) θ = M_w:
single-degree-of-freedom torsional flutter at exactly U_cr = c_θ / (½ρB³b) (b > 0), static divergence
at U_div = sqrt(k_θ / (½ρB²a)) (a > 0).  These closed forms are what the tests check against.
"""

from __future__ import annotations

from typing import ClassVar

import jax.numpy as jnp

from jaxaero.forces.base import AbstractLinearForceModel, SectionStateSpace


class ToyTorsion(AbstractLinearForceModel):
    """See the module docstring.  ``B`` (m), ``rho`` (kg/m³); ``a``, ``b``, ``c_w``, ``m_w`` dimensionless."""

    B: float
    rho: float
    a: float
    b: float
    c_w: float
    m_w: float
    uses_acceleration: ClassVar[bool] = False

    def forces(self, state, t, kin, wind):
        h = 0.5 * self.rho * wind.U * self.B  # ½ρUB
        theta, theta_dot = kin.q[..., 2], kin.qdot[..., 2]
        lift = h * self.c_w * wind.w
        moment = h * self.B * (self.a * wind.U * theta + self.b * self.B * theta_dot + self.m_w * wind.w)
        return jnp.stack([jnp.zeros_like(lift), lift, moment], axis=-1)

    def state_space(self, U) -> SectionStateSpace:
        h = 0.5 * self.rho * jnp.asarray(U, dtype=float) * self.B
        z = jnp.zeros((3, 3), h.dtype)
        return SectionStateSpace(
            jnp.zeros(3, h.dtype),
            stiffness=z.at[2, 2].set(h * self.B * self.a * U),
            damping=z.at[2, 2].set(h * self.B**2 * self.b),
            buffeting=z.at[1, 2].set(h * self.c_w).at[2, 2].set(h * self.B * self.m_w),
        )
