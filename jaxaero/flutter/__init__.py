"""Flutter and divergence of bridge decks (docs/concepts/design.md#flutter): state-space eigen analysis, p-k /
flutter-determinant analysis with flutter derivatives, and differentiable roots U_cr, U_divergence.

Modules, along the concepts:

* :mod:`.systems` — the aeroelastic systems (structure + aerodynamics as functions of U) and their
  capabilities: :class:`LinearModelSystem` (any linear force model through its ``state_space(U)``),
  :class:`RationalSystem` (a Roger RFA), :class:`QuasiSteadySystem` (tangent of a memoryless model),
  :class:`DerivativeSystem` (18 flutter derivatives vs K); strip integration (:func:`strip_tensor`),
  reference-axis shifts (:class:`ShiftedFlutterDerivatives`, :func:`shift_structure`).
* :mod:`.sweeps` — velocity sweeps with explicit mode tracking: :func:`eigen_sweep`, :func:`pk_sweep`,
  :func:`pk_refine`, :func:`mode_wise_sweep` (:class:`EigenSweep` keeps every eigenvalue).
* :mod:`.roots` — :func:`flutter_speed` (bordered E(U, ω) v = 0 on optimistix, implicit derivatives
  exact to second order), :func:`divergence_speed`, :class:`FlutterResult` (status: an item of
  :class:`jaxaero._results.RESULTS`).
* :mod:`.modewise` — MBM/CMBM (K17 §2.4): :func:`mbm_flutter`, :func:`cmbm_flutter`, and the time-domain
  force models :func:`mode_by_mode`, :func:`complex_mode_by_mode`; :func:`selberg`.

Float64 is required for the eigen analysis and the roots (tests, CLI and notebooks enable x64; this
package does not flip the config).
"""

from .inwind import InWindModes, in_wind_modes
from .modewise import (
    cmbm_flutter,
    complex_mode_by_mode,
    mbm_flutter,
    mode_by_mode,
    mode_wise_aero,
    selberg,
)
from .roots import (
    DivergenceResult,
    FlutterResult,
    divergence_speed,
    flutter_speed,
    torsional_participation,
)
from .sweeps import EigenSweep, eigen_sweep, mode_wise_sweep, pk_refine, pk_sweep
from .systems import (
    AbstractFlutterSystem,
    AbstractSectionStateSpaceSystem,
    AbstractStateSpaceSystem,
    DerivativeSystem,
    LinearModelSystem,
    QuasiSteadySystem,
    RationalSystem,
    Seeding,
    ShiftedFlutterDerivatives,
    TangentSystem,
    modal_matrix,
    shift_structure,
    strip_tensor,
)

__all__ = [
    "AbstractFlutterSystem",
    "AbstractSectionStateSpaceSystem",
    "AbstractStateSpaceSystem",
    "DerivativeSystem",
    "DivergenceResult",
    "EigenSweep",
    "FlutterResult",
    "LinearModelSystem",
    "QuasiSteadySystem",
    "TangentSystem",
    "RationalSystem",
    "Seeding",
    "ShiftedFlutterDerivatives",
    "InWindModes",
    "in_wind_modes",
    "cmbm_flutter",
    "complex_mode_by_mode",
    "divergence_speed",
    "eigen_sweep",
    "flutter_speed",
    "mbm_flutter",
    "modal_matrix",
    "mode_by_mode",
    "mode_wise_aero",
    "mode_wise_sweep",
    "pk_refine",
    "pk_sweep",
    "selberg",
    "shift_structure",
    "strip_tensor",
    "torsional_participation",
]
