"""Aerodynamic data of a deck: static coefficients, flutter derivatives, admittance.

Modules, one concept each: :mod:`~jaxaero.aero.static` (C_D, C_L, C_M vs alpha),
:mod:`~jaxaero.aero.derivatives` (flutter derivatives vs K), :mod:`~jaxaero.aero.admittance` (Sears,
Liepmann, Davenport, tabulated), :mod:`~jaxaero.aero.rational` (Roger RFA, Jones/fitted Theodorsen lags),
:mod:`~jaxaero.aero.skew` (yawed wind), :mod:`~jaxaero.aero.theodorsen` (C(k)); private kernels
:mod:`~jaxaero.aero._bessel` (J0, J1, Y0, Y1, Hankel) and :mod:`~jaxaero.aero._spline` (C^2 cubic-spline
tables with an explicit out-of-range policy).  Input validation: :mod:`jaxaero._validate`.

Conventions: see :mod:`jaxaero.conventions` (z, L up; theta, M nose-up; y, D along wind; angles in
rad; flutter derivatives canonical in ``"scanlan-up"``, shape ``(..., 3, 6)``).
"""

from jaxaero.aero._bessel import bessel_j0, bessel_j1, bessel_y0, bessel_y1, hankel2_0, hankel2_1
from jaxaero.aero._spline import EXTRAPOLATION_POLICIES, SPLINE_BC_TYPES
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
from jaxaero.aero.static import (
    AbstractStaticCoefficients,
    LinearStaticCoefficients,
    PolynomialStaticCoefficients,
    TabulatedStaticCoefficients,
)
from jaxaero.aero.theodorsen import theodorsen, theodorsen_FG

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
    "SPLINE_BC_TYPES",
]
