"""identification: fitting jaxaero models to measured data by gradient descent, through the simulator.

Submodules (one problem each, all built on the shared optimisation loop of :mod:`identification.fit`):

* :mod:`identification.loops` — Diana β-polynomial and rheological parameters from hysteresis loops (D10);
* :mod:`identification.polynomials` — constrained uni-/bivariate static-coefficient polynomials (C22);
* :mod:`identification.fit` — ``minimise`` (optax Adam → L-BFGS) and Gauss–Newton covariances.
"""

from . import fit, loops, polynomials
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
from .polynomials import (
    BivariatePolynomial,
    Constraint,
    Polynomial1D,
    costa2022_constraints,
    fit_bivariate,
    fit_univariate,
)

__all__ = [
    "fit",
    "loops",
    "polynomials",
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
]
