"""Probabilistic flutter: random inputs, limit states and reliability estimators.

* :mod:`.distributions` — :class:`Normal`, :class:`LogNormal`, :class:`Gumbel`, :class:`Weibull` marginals
  (with units), :class:`RandomVector` (Gaussian-copula/Nataf correlation), :func:`extreme_wind` (Gumbel of
  the 10-min mean at a site for a return period and a reference period);
* :mod:`.fields` — :class:`FlutterDerivativeField`, FD curves as a Gaussian random field over K;
* :mod:`.limit_state` — :class:`FlutterLimitState` (g = U_cr − U_wind, per-sample status kept),
  :class:`LimitState` (any differentiable g(x));
* :mod:`.estimators` — :func:`monte_carlo` (vmapped, chunked, Wilson interval), :func:`form` (HL-RF with
  exact gradients), :func:`sorm` (Breitung, Tvedt from the exact Hessian), :func:`importance_sampling`,
  :func:`beta_sensitivities` (dβ/dθ).

Float64 is required for the flutter roots (tests, CLI and notebooks enable x64).
"""

from .distributions import Gumbel, LogNormal, Normal, RandomVector, Weibull, extreme_wind, gumbel_return_value
from .estimators import (
    FORMResult,
    ISResult,
    MCResult,
    SORMResult,
    beta_sensitivities,
    form,
    importance_sampling,
    monte_carlo,
    principal_curvatures,
    sorm,
    sorm_probabilities,
    wilson_interval,
)
from .fields import FlutterDerivativeField
from .limit_state import FlutterLimitState, LimitState, Outcome

__all__ = [
    "FORMResult",
    "FlutterDerivativeField",
    "FlutterLimitState",
    "Gumbel",
    "ISResult",
    "LimitState",
    "LogNormal",
    "MCResult",
    "Normal",
    "Outcome",
    "RandomVector",
    "SORMResult",
    "Weibull",
    "beta_sensitivities",
    "extreme_wind",
    "form",
    "gumbel_return_value",
    "importance_sampling",
    "monte_carlo",
    "principal_curvatures",
    "sorm",
    "sorm_probabilities",
    "wilson_interval",
]
