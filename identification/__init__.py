"""identification: fitting jaxaero models to measured data by gradient descent, through the simulator.

Submodules (one problem each, all built on the shared optimisation loop of :mod:`identification.fit`):

* :mod:`identification.loops` — Diana β-polynomial and rheological parameters from hysteresis loops (D10);
* :mod:`identification.polynomials` — constrained uni-/bivariate static-coefficient polynomials (C22);
* :mod:`identification.derivatives` — flutter derivatives and admittances from forced-motion / gust records;
* :mod:`identification.rheology` — α-dependent rheological oscillators fitted to transfer functions (D13);
* :mod:`identification.rational` — Roger RFA poles by variable projection (Theodorsen, FD matrices,
  admittances), stability certificate;
* :mod:`identification.fit` — ``minimise`` (optax Adam → L-BFGS) and Gauss–Newton covariances.
"""

from . import derivatives, fit, loops, polynomials, rational, rheology
from .derivatives import extract_admittances, extract_flutter_derivatives, harmonic_fit
from .fit import MinimiseResult, least_squares_covariance, minimise
from .loops import (
    LoopFitResult,
    LoopRecord,
    LoopSet,
    closed_form,
    fit_loops,
    predict,
    prepare_loops,
    read_loops_csv,
    vstar_weights,
    write_loops_csv,
)
from .rational import (
    RationalFit,
    StabilityCertificate,
    fit_admittance,
    fit_flutter_derivatives,
    fit_rational,
    fit_theodorsen,
)
from .polynomials import (
    BivariatePolynomial,
    Constraint,
    Polynomial1D,
    costa2022_constraints,
    fit_bivariate,
    fit_univariate,
)
from .rheology import fit_rheological_transfer

__all__ = [
    "fit",
    "loops",
    "polynomials",
    "rational",
    "RationalFit",
    "StabilityCertificate",
    "fit_admittance",
    "fit_flutter_derivatives",
    "fit_rational",
    "fit_theodorsen",
    "MinimiseResult",
    "least_squares_covariance",
    "minimise",
    "LoopFitResult",
    "LoopRecord",
    "LoopSet",
    "closed_form",
    "fit_loops",
    "predict",
    "prepare_loops",
    "read_loops_csv",
    "vstar_weights",
    "write_loops_csv",
    "BivariatePolynomial",
    "Constraint",
    "Polynomial1D",
    "costa2022_constraints",
    "fit_bivariate",
    "fit_univariate",
    "derivatives",
    "rheology",
    "extract_admittances",
    "extract_flutter_derivatives",
    "harmonic_fit",
    "fit_rheological_transfer",
]
