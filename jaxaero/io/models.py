"""Force models of a case, through the registry (:mod:`jaxaero.forces.registry`).

:func:`force_model` builds a registered model from a case's :class:`~jaxaero.forces.registry.ModelContext`.
This module also registers the two K17 models whose builders need the flutter eigen-analysis and so
cannot live in ``forces`` (which sits below ``flutter`` in the core):

* ``MBM`` — mode-by-mode: the FDs frozen at the still-air frequency of the mode that moves each
  section DOF most (no aerodynamic coupling between modes), K17 §2.4;
* ``CMBM`` — complex mode-by-mode: the FDs frozen at the complex in-wind (p-k) modes at the run's
  mean speed, K17 §2.4.

Both carry self-excited forces only and are completed with the LST static and buffeting forces
(:func:`jaxaero.forces.registry.self_excited_plus_lst`), as in K17; both need a one-node structure.
"""

from __future__ import annotations

import numpy as np

from ..flutter import DerivativeSystem, complex_mode_by_mode, mode_by_mode
from ..forces.registry import ModelContext, build_model, get, register, self_excited_plus_lst

__all__ = ["force_model", "per_speed"]


def force_model(case, name: str | None = None, U: float | None = None):
    """The registered force model ``name`` (default: ``case.model_name``) built from
    ``case.model_context(U)`` (``U`` in m/s, default the case's; used by per-speed models)."""
    return build_model(name or case.model_name, case.model_context(U))


def per_speed(name: str) -> bool:
    """Whether the registered model ``name`` is built for one mean speed (one model per speed)."""
    return get(name).per_speed


def _mbm_self_excited(ctx: ModelContext):
    st = ctx.structure
    f = np.asarray(st.natural_frequencies_hz())
    # each section DOF takes the still-air frequency of the mode that moves it most
    phi = np.abs(np.asarray(st.mode_shapes)[0])  # (3, modes)
    f_dof = np.where(phi.max(axis=1) > 0, f[np.argmax(phi, axis=1)], 1.0)
    return mode_by_mode(ctx.flutter_derivatives, float(ctx.U), f_dof, ctx.B, ctx.rho, coupled=False)


def _cmbm_self_excited(ctx: ModelContext):
    system = DerivativeSystem(ctx.structure, ctx.flutter_derivatives, ctx.B, ctx.rho)
    return complex_mode_by_mode(system, float(ctx.U))


register("MBM", self_excited_plus_lst(_mbm_self_excited),
         summary="mode-by-mode FDs at the still-air modes (K17 2.4) + LST",
         needs=("flutter_derivatives", "section"), per_speed=True, build_on_load=False)
register("CMBM", self_excited_plus_lst(_cmbm_self_excited),
         summary="complex mode-by-mode FDs at the in-wind p-k modes (K17 2.4) + LST",
         needs=("flutter_derivatives", "section"), per_speed=True, build_on_load=False)
