"""The triggering amplitude of a subcritical instability, by bisection on time-domain runs.

Between the fold and the Hopf speed of a subcritical branch (:mod:`.continuation`) the stable equilibrium
and a stable large limit cycle coexist; the unstable cycle between them is the boundary of the basin of
the equilibrium.  Along an initial displacement direction d (modal, η̇ = 0), the critical amplitude A_c
separates the initial states η_s + A d that decay back to η_s from those that grow onto the large
cycle.  :func:`triggering_amplitude` finds it from :func:`jaxaero.simulate.simulate` alone: each round runs
``n_grid`` amplitudes of the current bracket at once (``jax.vmap`` over ``eta0``), classifies each run by
its late-time amplitude (the largest |η − η_s| over the last ``window`` of the record, grown beyond the
initial amplitude or not) and keeps the sub-interval where the outcome flips.  For a single-mode
section the result is the unstable orbit's amplitude (where its θ̇ = 0), the independent check of the
shooting answer (``tests/test_stability.py``).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._results import RESULTS
from ..simulate import simulate
from ..wind.deterministic import SteadyWind
from .equilibrium import equilibrium

__all__ = ["TriggeringResult", "triggering_amplitude"]


class TriggeringResult(eqx.Module):
    """``amplitude`` (the bracket's midpoint, units of η along the unit direction), ``bracket`` (lo, hi)
    with lo decaying and hi growing, ``found`` (a flip was bracketed), ``n_runs`` simulations used."""

    amplitude: float
    bracket: tuple
    found: bool
    n_runs: int


def triggering_amplitude(structure, model, U, lo, hi, *, direction=None, dt: float, duration: float,
                         window: float | None = None, n_grid: int = 8, n_rounds: int = 4,
                         save_every: int = 1) -> TriggeringResult:
    """The critical initial amplitude along ``direction`` (modal, normalised; default the last mode) in
    [``lo``, ``hi``] (units of η) at speed ``U`` (m/s; module docstring).  ``dt``/``duration`` (s) of each
    run; ``window`` (s, default a quarter of ``duration``) the late part of the record that is judged;
    ``n_grid`` runs per round and ``n_rounds`` rounds (the bracket shrinks by ≈ (n_grid − 1)^n_rounds)."""
    lo, hi = float(lo), float(hi)
    if not 0 <= lo < hi:
        raise ValueError(f"triggering_amplitude: need 0 <= lo < hi (units of eta), got lo={lo!r}, hi={hi!r}")
    n = structure.n_modes
    d = np.zeros(n) if direction is None else np.asarray(direction, float)
    if direction is None:
        d[-1] = 1.0
    d = d / np.linalg.norm(d)
    eq = equilibrium(structure, model, U)
    eta_s = np.asarray(eq.eta)
    n_steps = int(round(duration / dt))
    n_steps -= n_steps % save_every
    win = duration / 4 if window is None else float(window)
    n_win = max(1, int(round(win / (dt * save_every))))
    wind = SteadyWind(U)

    def late(A):
        r = simulate(structure, model, wind, dt=dt, n_steps=n_steps, eta0=jnp.asarray(eta_s) + A * jnp.asarray(d),
                     save_every=save_every, stability="off")
        tail = r.eta[-n_win:] - jnp.asarray(eta_s)[None, :]
        grew = (jnp.max(jnp.abs(tail)) > A) | (r.status != RESULTS.successful)
        return grew

    run = eqx.filter_jit(jax.vmap(late))
    runs = 0
    found = False
    for _ in range(n_rounds):
        As = np.linspace(lo, hi, n_grid)
        grew = np.asarray(run(jnp.asarray(As)))
        runs += n_grid
        flips = np.nonzero(~grew[:-1] & grew[1:])[0]
        if flips.size == 0:
            break
        found = True
        j = int(flips[0])
        lo, hi = float(As[j]), float(As[j + 1])
    return TriggeringResult(0.5 * (lo + hi), (lo, hi), found, runs)
