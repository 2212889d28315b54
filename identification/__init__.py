"""identification: fitting jaxaero models to measured data by gradient descent, through the simulator.

The general route — any force model, any subset of its fields, fitted to time histories by
differentiating the simulator's ``lax.scan``:

* :mod:`identification.simulator` — ``fit_through_simulator`` (forced-motion/gust records through
  ``simulate_forced``, free-decay/buffeting records through ``simulate``; Levenberg–Marquardt/Gauss–Newton
  on optimistix, optax phases, vmapped restarts, SVD covariances, per-record reports) and
  ``fit_replicates`` (noise replicates vmapped in one call);
* :mod:`identification.transforms` — parameter domains (Free, Positive, Bounded, Increasing);
* :mod:`identification.d10`, :mod:`identification.d13`, :mod:`identification.rfa_records`,
  :mod:`identification.free_decay` — records and parameter specs of the seeds' models (D10 loops and
  gusts, D13 rheological HF model, LU RFA from forced motion, flutter derivatives from free decay with the
  Ibrahim time-domain / MITD baseline in NumPy).

Closed forms and special-purpose fits (initial guesses and checks of the general route), all built on the
shared optimisation loop of :mod:`identification.fit`:

* :mod:`identification.loops` — Diana β-polynomial and rheological parameters from hysteresis loops (D10);
* :mod:`identification.polynomials` — constrained uni-/bivariate static-coefficient polynomials (C22);
* :mod:`identification.derivatives` — flutter derivatives and admittances from forced-motion / gust records;
* :mod:`identification.rheology` — α-dependent rheological oscillators fitted to transfer functions (D13);
* :mod:`identification.rational` — Roger RFA poles by variable projection (Theodorsen, FD matrices,
  admittances), stability certificate;
* :mod:`identification.fit` — ``minimise`` (optax Adam → L-BFGS) and Gauss–Newton covariances.
"""

from . import (
    d10,
    d13,
    derivatives,
    design,
    fit,
    free_decay,
    loops,
    polynomials,
    rational,
    rfa_records,
    rheology,
    simulator,
    transforms,
)
from .derivatives import extract_admittances, extract_flutter_derivatives, harmonic_fit
from .design import DesignResult, design_experiment, fisher_information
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
from .rational import (
    RationalFit,
    StabilityCertificate,
    fit_admittance,
    fit_flutter_derivatives,
    fit_rational,
    fit_theodorsen,
)
from .rheology import fit_rheological_transfer
from .simulator import (
    ForcedMotionRecord,
    ReplicateFits,
    ResponseRecord,
    SimulatorFit,
    fit_replicates,
    fit_through_simulator,
)
from .transforms import Bounded, Free, Increasing, Positive

__all__ = [
    "DesignResult",
    "design_experiment",
    "fisher_information",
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
    "design",
    "rheology",
    "extract_admittances",
    "extract_flutter_derivatives",
    "harmonic_fit",
    "fit_rheological_transfer",
    "simulator",
    "transforms",
    "d10",
    "d13",
    "rfa_records",
    "free_decay",
    "ForcedMotionRecord",
    "ResponseRecord",
    "SimulatorFit",
    "ReplicateFits",
    "fit_through_simulator",
    "fit_replicates",
    "Free",
    "Positive",
    "Bounded",
    "Increasing",
]
