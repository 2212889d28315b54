"""TMD design by projected Adam on exact gradients, and the brute-force grid that checks it.

* :func:`tune_tmds` — any differentiable objective of the :class:`~jaxaero.design.tmd.TMDStructure`
  (U_cr of a flutter system, a buffeting σ, a white-noise variance, …), minimised or maximised over
  μ, f, ζ (and x) of every TMD within box bounds and a total mass budget Σ μ_j ≤ μ_budget;
* :func:`optimise_tmd` — the flutter case: maximise U_cr of a flutter system (system-agnostic: any
  :class:`~jaxaero.flutter.systems.AbstractFlutterSystem` whose ``structure`` is a TMD structure);
* :func:`grid_search_tmd` — U_cr on a (μ, f, ζ) grid in one vmapped call.

Coordinates.  Each design variable v ∈ [lo, hi] is optimised as s = (v − lo)/(hi − lo) ∈ [0, 1]; after every
Adam step s is clipped to the box and μ projected onto {μ_j ≥ lo_j, Σ μ_j ≤ budget}
(:func:`project_budget`, the Euclidean projection).  The learning rate decays (cosine) to 5 % over the
steps; the best feasible iterate is returned.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from .._batching import inline_batch
from ..flutter import flutter_speed
from .tmd import TMDStructure

__all__ = ["DESIGN_VARIABLES", "TMDDesign", "TMDTuning", "grid_search_tmd", "optimise_tmd", "project_budget",
           "tune_tmds"]

#: TMD design variables (fields of :class:`~jaxaero.design.tmd.TMDStructure`) and their units.
DESIGN_VARIABLES = {"mass_ratio": "-", "frequency_hz": "Hz", "damping_ratio": "-", "position": "m"}


class TMDDesign(eqx.Module):
    """Outcome of :func:`optimise_tmd` / :func:`grid_search_tmd`: best ``mass_ratio``, ``frequency_hz``,
    ``damping_ratio``, ``position`` (k,), best ``U_cr`` (m/s), nominal ``U_cr0`` (no TMD), number of U_cr
    evaluations (gradient evaluations count once each), wall ``seconds`` (compilation included) and the
    ``history`` of U_cr."""

    mass_ratio: np.ndarray
    frequency_hz: np.ndarray
    damping_ratio: np.ndarray
    position: np.ndarray
    U_cr: float
    U_cr0: float
    n_evaluations: int
    seconds: float
    history: np.ndarray

    @property
    def gain(self) -> float:
        """Relative U_cr gain over the structure without TMD."""
        return self.U_cr / self.U_cr0 - 1.0


class TMDTuning(eqx.Module):
    """Outcome of :func:`tune_tmds`: best ``mass_ratio``, ``frequency_hz``, ``damping_ratio``, ``position``
    (k,), the best ``objective``, ``objective0`` (the objective without TMD, NaN unless requested),
    ``structure`` (the best :class:`~jaxaero.design.tmd.TMDStructure`), ``n_evaluations`` (value and
    gradient count once), wall ``seconds`` (compilation included) and the objective ``history``."""

    mass_ratio: np.ndarray
    frequency_hz: np.ndarray
    damping_ratio: np.ndarray
    position: np.ndarray
    objective: float
    objective0: float
    structure: TMDStructure
    n_evaluations: int
    seconds: float
    history: np.ndarray

    @property
    def reduction(self) -> float:
        """Relative change of the objective against no TMD (objective/objective0 − 1; < 0 is a reduction)."""
        return self.objective / self.objective0 - 1.0


def project_budget(mu, lo, budget):
    """Euclidean projection of μ onto {μ_i ≥ lo_i, Σ μ_i ≤ budget} (bisection on the shift τ of
    μ_i = max(μ_i − τ, lo_i))."""
    mu = np.maximum(np.asarray(mu, dtype=float), lo)
    if mu.sum() <= budget:
        return mu
    a, b = 0.0, float(mu.max())
    for _ in range(100):
        t = 0.5 * (a + b)
        if np.maximum(mu - t, lo).sum() > budget:
            a = t
        else:
            b = t
    return np.maximum(mu - b, lo)


def _replace(st: TMDStructure, p: dict) -> TMDStructure:
    position = jnp.broadcast_to(jnp.asarray(p["position"], dtype=float), st.position.shape)
    return eqx.tree_at(lambda s: (s.mass_ratio, s.frequency_hz, s.damping_ratio, s.position), st,
                       (p["mass_ratio"], p["frequency_hz"], p["damping_ratio"], position))


@dataclasses.dataclass(frozen=True)
class _Box:
    """Scaled coordinates s ∈ [0, 1] of the design variables ``keys`` and the feasible-set projection."""

    keys: tuple
    lo: dict
    hi: dict
    fixed_position: np.ndarray
    mass_budget: float

    def to_params(self, s):
        p = {k: jnp.asarray(self.lo[k]) + s[i] * jnp.asarray(self.hi[k] - self.lo[k]) for i, k in enumerate(self.keys)}
        if "position" not in self.keys:
            p["position"] = jnp.asarray(self.fixed_position)
        return p

    def project(self, s):
        s = np.clip(np.asarray(s), 0.0, 1.0)
        lo, hi = self.lo["mass_ratio"], self.hi["mass_ratio"]
        mu = project_budget(lo + s[0] * (hi - lo), lo, self.mass_budget)
        s[0] = (mu - lo) / (hi - lo)
        return jnp.asarray(s)

    def start(self, st):
        return self.project(np.stack([(np.asarray(getattr(st, k)) - self.lo[k]) / (self.hi[k] - self.lo[k])
                                      for k in self.keys]))


def _box(where, st, bounds, mass_budget, optimise_position):
    if not isinstance(st, TMDStructure):
        raise ValueError(f"{where}: needs a TMDStructure (jaxaero.design.with_tmds), got {type(st).__name__}")
    keys = ("mass_ratio", "frequency_hz", "damping_ratio") + (("position",) if optimise_position else ())
    import difflib

    valid = ("mass_ratio", "frequency_hz", "damping_ratio", "position")
    for k in bounds:  # issue #30: an unknown key (e.g. "stiffness") was ignored silently
        if k not in valid:
            close = difflib.get_close_matches(str(k), valid, n=1, cutoff=0.75)
            raise ValueError(f"{where}: bounds[{k!r}]: unknown key; valid: {', '.join(valid)}"
                             + (f" (did you mean {close[0]!r}?)" if close else ""))
        if k == "position" and not optimise_position:
            raise ValueError(f"{where}: bounds['position'] given but optimise_position=False: it would be ignored")
    missing = [k for k in keys if k not in bounds]
    if missing:
        raise ValueError(f"{where}: bounds needs (lo, hi) for {missing}")
    lo = {k: np.broadcast_to(np.asarray(bounds[k][0], float), (st.n_tmd,)) for k in keys}
    hi = {k: np.broadcast_to(np.asarray(bounds[k][1], float), (st.n_tmd,)) for k in keys}
    for k in keys:
        if np.any(hi[k] <= lo[k]):
            raise ValueError(f"{where}: bounds[{k!r}] must have lo < hi, got {bounds[k]!r}")
    if np.any(lo["mass_ratio"] <= 0) or np.any(lo["frequency_hz"] <= 0):
        raise ValueError(f"{where}: the lower bounds of mass_ratio and frequency_hz must be > 0, got "
                         f"{bounds['mass_ratio']!r}, {bounds['frequency_hz']!r}")
    if np.any(lo["damping_ratio"] < 0) or np.any(hi["damping_ratio"] >= 1):
        raise ValueError(f"{where}: bounds['damping_ratio'] must lie in [0, 1), got {bounds['damping_ratio']!r}")
    if optimise_position:
        xs = np.asarray(st.node_coordinates)
        if np.any(lo["position"] < xs[0]) or np.any(hi["position"] > xs[-1]):
            raise ValueError(f"{where}: bounds['position'] must lie on the span [{xs[0]}, {xs[-1]}] m, got "
                             f"{bounds['position']!r}")
    if not (np.isfinite(mass_budget) and mass_budget > 0):
        raise ValueError(f"{where}: mass_budget must be > 0, got {mass_budget!r}")
    if float(np.sum(lo["mass_ratio"])) > mass_budget:
        raise ValueError(f"{where}: the lower bounds of mass_ratio sum to {float(np.sum(lo['mass_ratio']))}, above "
                         f"mass_budget={mass_budget!r}: no feasible design")
    return _Box(keys, lo, hi, np.asarray(st.position), float(mass_budget))


def _adam(vg, box, s, steps, learning_rate, maximise):
    """Projected Adam (module docstring).  A step to a design where the objective or its gradient is not
    finite (no flutter point, no convergence, an unstable system) goes back to the best design with halved
    steps.  Returns (best s, best value, history, evaluations)."""
    sched = optax.cosine_decay_schedule(learning_rate, steps, alpha=0.05)
    opt = optax.adam(sched)
    state = opt.init(s)
    sign = 1.0 if maximise else -1.0  # internally maximise sign·objective
    best_u, best_s, hist = -np.inf, s, []
    n_eval = 0
    scale = 1.0
    for _ in range(steps):
        u, g = vg(s)
        n_eval += 1
        hist.append(float(u))
        u = sign * float(u)
        if not np.isfinite(u) or not np.all(np.isfinite(np.asarray(g))):
            s, scale, state = best_s, 0.5 * scale, opt.init(best_s)
            continue
        if u > best_u:
            best_u, best_s = u, s
        upd, state = opt.update(-sign * g, state, s)
        s = box.project(s + scale * (optax.apply_updates(s, upd) - s))
    return best_s, sign * best_u, np.asarray(hist), n_eval


def tune_tmds(structure, objective: Callable, *, bounds: dict, mass_budget: float,
              maximise: bool = False, steps: int = 60, learning_rate: float = 0.05, optimise_position: bool = False,
              baseline: bool = False) -> TMDTuning:
    """Optimise the TMDs of ``structure`` for a differentiable ``objective(structure) -> scalar``.

    Args:
        structure: a :class:`~jaxaero.design.tmd.TMDStructure`; its current TMD parameters are the start.
        objective: JAX-differentiable in the TMD fields, e.g. :func:`~jaxaero.design.response.buffeting_objective`,
            :func:`~jaxaero.design.response.white_noise_objective` or the U_cr of a flutter system built on it.
        bounds: ``{"mass_ratio": (lo, hi), "frequency_hz": (lo, hi) [Hz], "damping_ratio": (lo, hi),
            ["position": (lo, hi) [m]]}``; scalars or one value per TMD.
        mass_budget: Σ_j μ_j ≤ ``mass_budget`` (–, in units of ``reference_mass``).
        maximise: maximise instead of minimise.
        steps, learning_rate: projected Adam in scaled coordinates (module docstring).
        optimise_position: also optimise the span positions x_j (needs bounds["position"]; use the default
            C¹ ``interpolation="hermite"`` so the gradient in x is continuous).
        baseline: also evaluate the objective of ``structure.base`` (no TMD) as ``objective0``.
    """
    t0 = time.perf_counter()
    box = _box("tune_tmds", structure, bounds, mass_budget, optimise_position)
    vg = eqx.filter_jit(jax.value_and_grad(lambda s: jnp.asarray(objective(_replace(structure, box.to_params(s))))))
    best_s, best, hist, n_eval = _adam(vg, box, box.start(structure), steps, learning_rate, maximise)
    obj0 = float(objective(structure.base)) if baseline else float("nan")
    p = box.to_params(best_s)
    return TMDTuning(mass_ratio=np.asarray(p["mass_ratio"]), frequency_hz=np.asarray(p["frequency_hz"]),
                     damping_ratio=np.asarray(p["damping_ratio"]), position=np.asarray(p["position"]),
                     objective=float(best), objective0=obj0, structure=_replace(structure, p), n_evaluations=n_eval,
                     seconds=time.perf_counter() - t0, history=hist)


def optimise_tmd(system, U_max, *, bounds: dict, mass_budget: float, steps: int = 60, learning_rate: float = 0.05,
                 optimise_position: bool = False, flutter_kwargs=None,
                 baseline: bool = True) -> TMDDesign:
    """Maximise U_cr of ``system`` (any flutter system whose ``structure`` is a :class:`TMDStructure`; its
    current TMD parameters are the start) over μ, f, ζ (and x with ``optimise_position``) within
    ``bounds`` = {"mass_ratio": (lo, hi), "frequency_hz": (lo, hi), "damping_ratio": (lo, hi),
    ["position": (lo, hi)]} and Σ μ ≤ ``mass_budget``: Adam (optax) on the exact gradient of U_cr in
    coordinates scaled to the bounds, each step projected back (box, then budget); the best feasible
    iterate is returned.  A step to a design without a flutter point (NaN U_cr: no instability below U_max, no
    convergence) goes back to the best design with halved steps.  The learning rate decays (cosine) to 5 %
    over ``steps``; each step is one evaluation of U_cr and its gradient (cheap once compiled).
    ``baseline``: also compute U_cr without TMD (``U_cr0``; one more compilation)."""
    kw = dict(flutter_kwargs or {})
    st = system.structure
    t0 = time.perf_counter()
    box = _box("optimise_tmd", st, bounds, mass_budget, optimise_position)

    def ucr(s):
        return flutter_speed(eqx.tree_at(lambda t: t.structure, system, _replace(st, box.to_params(s))), U_max,
                             **kw).U_cr

    s0 = box.start(st)
    U0 = float(flutter_speed(eqx.tree_at(lambda t: t.structure, system, st.base), U_max, **kw).U_cr) \
        if baseline else float("nan")
    best_s, best_u, hist, n_eval = _adam(eqx.filter_jit(jax.value_and_grad(ucr)), box, s0, steps, learning_rate,
                                         maximise=True)
    p = box.to_params(best_s)
    return TMDDesign(mass_ratio=np.asarray(p["mass_ratio"]), frequency_hz=np.asarray(p["frequency_hz"]),
                     damping_ratio=np.asarray(p["damping_ratio"]), position=np.asarray(p["position"]),
                     U_cr=float(best_u), U_cr0=U0, n_evaluations=n_eval, seconds=time.perf_counter() - t0,
                     history=hist)


def grid_search_tmd(system, U_max, mass_ratio, frequency_hz, damping_ratio, *, chunk: int = 512,
                    flutter_kwargs=None) -> TMDDesign:
    """Brute-force U_cr over the grid ``mass_ratio`` × ``frequency_hz`` × ``damping_ratio`` (1-D arrays) for
    a single TMD (``system.structure`` a :class:`TMDStructure` with one TMD), in one compiled call: chunks of
    at most ``chunk`` points vmapped, fewer where a batched LAPACK call would otherwise leave the calling
    thread (:func:`jaxaero._batching.inline_batch`)."""
    kw = dict(flutter_kwargs or {})
    st = system.structure
    if not isinstance(st, TMDStructure):
        raise ValueError(f"grid_search_tmd: system.structure must be a TMDStructure, got {type(st).__name__}")
    if st.n_tmd != 1:
        raise ValueError(f"grid_search_tmd: needs a single TMD, got {st.n_tmd}")
    t0 = time.perf_counter()
    M, F, Z = np.meshgrid(np.asarray(mass_ratio, float), np.asarray(frequency_hz, float),
                          np.asarray(damping_ratio, float), indexing="ij")
    pts = jnp.asarray(np.stack([M.ravel(), F.ravel(), Z.ravel()], axis=1))

    def one(q):
        p = {"mass_ratio": q[0:1], "frequency_hz": q[1:2], "damping_ratio": q[2:3], "position": st.position}
        return flutter_speed(eqx.tree_at(lambda t: t.structure, system, _replace(st, p)), U_max, **kw).U_cr

    # the chunk is capped so that every batched LAPACK call runs inline (jaxaero._batching: larger batches can
    # deadlock the 2-core CPU runtime)
    chunk = inline_batch(one, pts[0], chunk)
    U = np.asarray(jax.block_until_ready(eqx.filter_jit(lambda P: jax.lax.map(one, P, batch_size=chunk))(pts)))
    i = int(np.nanargmax(U))
    U0 = float(flutter_speed(eqx.tree_at(lambda t: t.structure, system, st.base), U_max, **kw).U_cr)
    return TMDDesign(mass_ratio=np.asarray(pts[i, 0:1]), frequency_hz=np.asarray(pts[i, 1:2]),
                     damping_ratio=np.asarray(pts[i, 2:3]), position=np.asarray(st.position), U_cr=float(U[i]),
                     U_cr0=U0, n_evaluations=int(U.size), seconds=time.perf_counter() - t0,
                     history=U.reshape(M.shape))
