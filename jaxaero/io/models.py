"""Force models of a case, through the catalogue (:mod:`jaxaero.forces.registry`).

:func:`force_model` builds a catalogue model from a case's :class:`~jaxaero.forces.registry.ModelContext`.
:func:`modewise` is what a case hands the catalogue's MBM and CMBM builders (``ctx.modewise``): the
mode-wise self-excited models need the flutter eigen-analysis, which sits above ``forces`` in the core,
so the case (app layer) supplies them:

* ``MBM`` — mode-by-mode: the FDs frozen at the still-air frequency of the mode that moves each
  section DOF most (no aerodynamic coupling between modes), K17 §2.4;
* ``CMBM`` — complex mode-by-mode: the FDs frozen at the complex in-wind (p-k) modes at the run's
  mean speed, K17 §2.4.

Both carry self-excited forces only; the catalogue completes them with the LST static and buffeting
forces, as in K17.
"""

from __future__ import annotations

import numpy as np

from ..forces.registry import ModelContext, build_model, get

__all__ = ["force_model", "per_speed", "modewise"]


def force_model(case, name: str | None = None, U: float | None = None, options=None):
    """The catalogue force model ``name`` (default: ``case.model_name``) built from
    ``case.model_context(U, name, options)`` (``U`` in m/s, default the case's; used by per-speed models;
    ``options``: the model's options, default the case's own when ``name`` is the case's model)."""
    name = (name or case.model_name).upper()
    return build_model(name, case.model_context(U, name=name, options=options))


def per_speed(name: str) -> bool:
    """Whether the catalogue model ``name`` is built for one mean speed (one model per speed)."""
    return get(name).per_speed


def modewise(kind: str, ctx: ModelContext):
    """The mode-wise self-excited model ``kind`` ("MBM" or "CMBM") of ``ctx`` (FDs, section structure, U)."""
    from ..flutter import DerivativeSystem, complex_mode_by_mode, mode_by_mode

    st = ctx.structure
    if kind == "MBM":
        f = np.asarray(st.natural_frequencies_hz())
        # each section DOF takes the still-air frequency of the mode that moves it most
        phi = np.abs(np.asarray(st.mode_shapes)[0])  # (3, modes)
        f_dof = np.where(phi.max(axis=1) > 0, f[np.argmax(phi, axis=1)], 1.0)
        return mode_by_mode(ctx.flutter_derivatives, float(ctx.U), f_dof, ctx.B, ctx.rho, coupled=False)
    if kind == "CMBM":
        system = DerivativeSystem(ctx.structure, ctx.flutter_derivatives, ctx.B, ctx.rho)
        return complex_mode_by_mode(system, float(ctx.U))
    raise ValueError(f"modewise: kind = {kind!r}: expected 'MBM' or 'CMBM'")
