"""A torsional force model with a closed-form limit-cycle answer: polynomial aerodynamic damping.

    D = L = 0,   M = ½ρU²B² (d1 θ̇* + d3 θ̇*³ + d5 θ̇*⁵),   θ̇* = θ̇ B / U   (nose-up positive),

a quasi-steady-like moment whose linear part d1 > 0 is *negative* aerodynamic damping (energy into the
deck, the A2*-type term of torsional flutter) and whose cubic/quintic parts bound or feed the motion.
On a torsional oscillator I θ̈ + c_s θ̇ + k θ = M it is a Rayleigh / Van der Pol-type equation,

    θ̈ − μ θ̇ − ν3 θ̇³ − ν5 θ̇⁵ + ω² θ = 0,   μ = (½ρUB³ d1 − c_s)/I,  ν3 = ½ρB⁵ d3/(U I),  ν5 = ½ρB⁷ d5/(U³ I),

whose first-order averaging (θ = A cos ωt, the work of the damping over a cycle set to zero) gives with
V = Aω:  μ/2 + (3/8) ν3 V² + (5/16) ν5 V⁴ = 0.  Hopf at μ = 0 (U_H = c_s/(½ρB³ d1)); d3 < 0, d5 = 0:
supercritical, A = (2/ω) √(μ/(3|ν3|)); d3 > 0, d5 < 0: subcritical with a fold at μ = −(9/40) ν3²/|ν5|.
Used by the stability tests, benchmark and how-to (units: B m, ρ kg/m³; d1, d3, d5 dimensionless).
"""

from __future__ import annotations

from typing import ClassVar

import jax.numpy as jnp
from jaxtyping import Array, Float

from ..forces.base import AbstractForceModel

__all__ = ["PolynomialTorsionalDamping"]


class PolynomialTorsionalDamping(AbstractForceModel):
    """See the module docstring: ``B`` (m), ``rho`` (kg/m³), ``d1``, ``d3``, ``d5`` (dimensionless)."""

    B: Float[Array, ""]
    rho: Float[Array, ""]
    d1: Float[Array, ""]
    d3: Float[Array, ""]
    d5: Float[Array, ""]
    uses_acceleration: ClassVar[bool] = False

    def __init__(self, B, rho, d1, d3, d5=0.0):
        self.B, self.rho, self.d1, self.d3, self.d5 = (jnp.asarray(v, dtype=float) for v in (B, rho, d1, d3, d5))

    def forces(self, state, t, kin, wind):
        rate = kin.qdot[..., 2] * self.B / wind.U
        m = 0.5 * self.rho * wind.U**2 * self.B**2 * (self.d1 * rate + self.d3 * rate**3 + self.d5 * rate**5)
        z = jnp.zeros_like(m)
        return jnp.stack([z, z, m], axis=-1)
