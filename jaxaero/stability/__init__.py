"""Nonlinear aeroelastic stability above :func:`jaxaero.simulate.simulate`: equilibria and their
eigenvalues, Hopf speeds, limit cycles by shooting, Floquet multipliers, branches by pseudo-arclength
continuation (folds, super/subcritical Hopf) and the triggering amplitude of a subcritical instability.

Modules, along the concepts:

* :mod:`.field` — the autonomous field ẋ = f(x; U) of the coupled system (the simulator's right-hand
  side, internal aerodynamic states included) and its RK4 step;
* :mod:`.equilibrium` — :func:`equilibrium` (static state, exact Jacobian, eigenvalues, rightmost pair);
* :mod:`.hopf` — :func:`hopf_speed` (bordered Newton, implicit derivatives);
* :mod:`.orbits` — :func:`periodic_orbit` (shooting on the RK4 flow map), Floquet multipliers, amplitudes;
* :mod:`.continuation` — :func:`continue_branch` (pseudo-arclength from the Hopf point, folds) and
  :func:`continue_orbit` (from a known orbit, e.g. of a time-domain run);
* :mod:`.triggering` — :func:`triggering_amplitude` (bisection on time-domain runs);
* :mod:`.toy` — :class:`PolynomialTorsionalDamping`, a model with closed-form (averaging) answers.

Float64 is required (tests, CLI and notebooks enable x64; this package does not flip the config).
"""

from .continuation import Branch, continue_branch, continue_orbit, fold_speed, fold_speeds
from .equilibrium import Equilibrium, equilibrium, jacobian, rightmost_pair
from .field import VectorField, state_size
from .hopf import HopfPoint, growth_sweep, hopf_speed
from .orbits import (
    PeriodicOrbit,
    floquet_multipliers,
    flow_map,
    half_peak_to_peak,
    orbit_from_run,
    periodic_orbit,
    state_scales,
    trajectory,
)
from .toy import PolynomialTorsionalDamping
from .triggering import TriggeringResult, triggering_amplitude

__all__ = [
    "Branch",
    "Equilibrium",
    "HopfPoint",
    "PeriodicOrbit",
    "PolynomialTorsionalDamping",
    "TriggeringResult",
    "VectorField",
    "continue_branch",
    "continue_orbit",
    "equilibrium",
    "floquet_multipliers",
    "flow_map",
    "fold_speed",
    "fold_speeds",
    "growth_sweep",
    "half_peak_to_peak",
    "hopf_speed",
    "jacobian",
    "orbit_from_run",
    "periodic_orbit",
    "rightmost_pair",
    "state_scales",
    "state_size",
    "trajectory",
    "triggering_amplitude",
]
