"""Shared D10-like test deck for the hysteresis and loop-identification tests (values chosen, smooth)."""

import math

import jax.numpy as jnp
import numpy as np

from jaxaero.aero.static import PolynomialStaticCoefficients

B, RHO, U = 1.0, 1.225, 7.0
A0 = math.radians(3.5)
# A smooth static curve (cubic in α, rad) with D10-like slopes: C_L′ ≈ 4.5, C_M′ ≈ 0.8 per rad.
STATIC = PolynomialStaticCoefficients(
    jnp.array([[0.09, 0.3, 2.0, 0.0], [0.1, 4.5, -3.0, -30.0], [0.03, 0.8, 1.0, -20.0]])
)
BETA = np.array(
    [
        [0.01, 0.1, -0.05, 2.0, 0.5, 10.0, -5.0],
        [-0.02, -0.5, -1.0, -5.0, 3.0, -20.0, 20.0],
        [0.005, -0.2, -0.6, -3.0, 2.0, -30.0, -80.0],
    ]
)
