"""Aerodynamic data of a deck: static coefficients, flutter derivatives, admittance.

Conventions: see :mod:`jaxaero.conventions` (z, L up; theta, M nose-up; y, D along wind; angles in
rad; flutter derivatives canonical in ``"scanlan-up"``, shape ``(..., 3, 6)``).
"""

from jaxaero.aero.admittance import (
    TabulatedAdmittance,
    davenport_admittance_squared,
    liepmann_sears_squared,
    sears,
    sears_squared,
)
from jaxaero.aero.derivatives import (
    AbstractFlutterDerivatives,
    FlatPlateDerivatives,
    TabulatedFlutterDerivatives,
    flat_plate_derivatives_simiu,
)
from jaxaero.aero.special import (
    EXTRAPOLATION_POLICIES,
    bessel_j0,
    bessel_j1,
    bessel_y0,
    bessel_y1,
    hankel2_0,
    hankel2_1,
    theodorsen,
    theodorsen_FG,
)
from jaxaero.aero.static import (
    AbstractStaticCoefficients,
    LinearStaticCoefficients,
    PolynomialStaticCoefficients,
    TabulatedStaticCoefficients,
)

__all__ = [
    "AbstractStaticCoefficients",
    "TabulatedStaticCoefficients",
    "PolynomialStaticCoefficients",
    "LinearStaticCoefficients",
    "AbstractFlutterDerivatives",
    "FlatPlateDerivatives",
    "TabulatedFlutterDerivatives",
    "flat_plate_derivatives_simiu",
    "TabulatedAdmittance",
    "sears",
    "sears_squared",
    "liepmann_sears_squared",
    "davenport_admittance_squared",
    "theodorsen",
    "theodorsen_FG",
    "bessel_j0",
    "bessel_j1",
    "bessel_y0",
    "bessel_y1",
    "hankel2_0",
    "hankel2_1",
    "EXTRAPOLATION_POLICIES",
]
