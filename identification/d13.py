"""D13 rheological HF model identified from time-domain forced-motion loops at several mean angles.

The model is :class:`jaxaero.forces.band_superposition.RheologicalSelfExcited`: nine parallel
order-0/1/2 rheological transfers ``T_ij(p; α)`` (rows D, L, M; columns y/B, z/B, θ) whose element
parameters are C² splines over a grid of mean angles α_a (D13 Fig. 10, eqs. 15–16).  The closed-form
route (:func:`identification.rheology.fit_rheological_transfer`) fits one transfer at a time to measured
transfer functions ``T*(iK; α_a)``; this module prepares the **time-domain** route, where the same
parameters are fitted by :func:`identification.simulator.fit_through_simulator` to the force histories of
forced-motion tests (harmonic torsion θ = Σ a sin(ωt + φ), heave z, …) run at each mean angle:

* :func:`mean_angle_wind` — the wind of a test at mean angle α_m.  The model reads the **LF angle**
  from the wind sample, ``α_LF = alpha_static + arctan(w/(U + u))`` (the motion is the HF input), so a
  test at α_m is a steady wind with ``w = U tan(α_m − alpha_static)``; the reduced time ``s = tU/B`` and
  the force scale ½ρU²B use ``U``.
* :func:`forced_motion_record` — a :class:`~identification.simulator.ForcedMotionRecord` of measured
  forces of one such test; :func:`simulated_records` — the records of a synthetic campaign (forces
  simulated from a known model: the noise-free check of the route).
* :func:`rheological_params` — the parameter spec of chosen transfers ``(row, col)`` at all (or some)
  angles: gains ``k0, c0, m0, k1, m2`` :class:`~identification.transforms.Free` (signed, physical
  scale = their magnitude); poles through the model's own unconstrained storage ``d1_raw, k2_raw,
  r2_raw`` (``d1 = softplus(d1_raw)`` …), :class:`Free` with unit scale — every iterate is a stable
  sub-system at every α, exactly as in :mod:`identification.rheology`.
* :func:`entry` / :func:`with_entry` — one transfer of the (3, 3) bank as a scalar
  :class:`RheologicalTransfer` (to compare with, or start from, a transfer-function fit) and back.

Regularisation: :func:`identification.rheology.fit_rheological_transfer` may add an α-smoothness and a
D13 rate-limit penalty.  With records at every grid angle the parameters at α_a are determined by the
records at α_a alone (the spline interpolates its knots), so no penalty is needed or used here
(``fit_through_simulator`` minimises the record residuals only); between grid angles the fitted model
follows the C² spline, as the transfer-function route's does.
"""

from __future__ import annotations

import math
from typing import Sequence

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from jaxaero.forces.band_superposition import RheologicalSelfExcited, RheologicalTransfer
from jaxaero.simulate import simulate_forced
from jaxaero.wind.deterministic import TimeSeriesWind

from .simulator import ForcedMotionRecord
from .transforms import Free

__all__ = [
    "GAIN_FIELDS",
    "POLE_FIELDS",
    "entry",
    "forced_motion_record",
    "mean_angle_wind",
    "rheological_params",
    "simulated_records",
    "with_entry",
]

#: Signed element gains of :class:`RheologicalTransfer` (order 0: k0, c0, m0; order 1: k1; order 2: m2).
GAIN_FIELDS = ("k0", "c0", "m0", "k1", "m2")
#: Unconstrained pole storage (d1 = softplus(d1_raw), k2 = softplus(k2_raw), r2 = softplus(r2_raw)).
POLE_FIELDS = ("d1_raw", "k2_raw", "r2_raw")
_ALL = GAIN_FIELDS + POLE_FIELDS


def mean_angle_wind(U: float, alpha: float, duration: float, *, alpha_static: float = 0.0) -> TimeSeriesWind:
    """Steady wind of a forced-motion test at mean angle ``alpha`` (rad) for a model with
    ``alpha_static`` (rad): ``U`` (m/s, > 0) along +y and the constant vertical component
    ``w = U tan(alpha − alpha_static)`` (m/s), defined on [0, ``duration``] s (a two-sample
    :class:`~jaxaero.wind.deterministic.TimeSeriesWind`; its rates are zero)."""
    U, alpha, duration, alpha_static = float(U), float(alpha), float(duration), float(alpha_static)
    if not (math.isfinite(U) and U > 0):
        raise ValueError(f"mean_angle_wind: U must be a finite float > 0, got {U!r}")
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"mean_angle_wind: duration must be a finite float > 0, got {duration!r}")
    rel = alpha - alpha_static
    if not (math.isfinite(rel) and abs(rel) < math.pi / 2):
        raise ValueError(f"mean_angle_wind: alpha − alpha_static must lie in (−π/2, π/2), got alpha = {alpha!r}, "
                         f"alpha_static = {alpha_static!r}")
    w = U * math.tan(rel)
    return TimeSeriesWind(U, duration, w=np.full(2, w))


def forced_motion_record(motion, forces, *, U: float, alpha: float, dt: float, alpha_static: float = 0.0,
                         **kwargs) -> ForcedMotionRecord:
    """Record of one forced-motion test at mean angle ``alpha`` (rad): ``motion`` the prescribed HF
    motion (``evaluate(t) -> Kinematics``, e.g. :class:`jaxaero.motion.HarmonicMotion`), ``forces``
    (n, 3) measured (D, L, M) per unit length at t_k = k·dt (N/m, N·m/m), ``U`` tunnel speed (m/s).
    Other keywords (``components``, ``discard``, ``sigma``, ``weight``, ``substeps``, ``name``) are
    those of :class:`~identification.simulator.ForcedMotionRecord`."""
    n = int(np.shape(forces)[0])
    wind = mean_angle_wind(U, alpha, n * float(dt), alpha_static=alpha_static)
    return ForcedMotionRecord(motion, wind, forces, dt=dt, **kwargs)


def simulated_records(model: RheologicalSelfExcited, cases: Sequence, *, U: float, dt: float, n_samples: int,
                      **kwargs) -> list[ForcedMotionRecord]:
    """Records of a synthetic campaign: for each ``(alpha, motion, components)`` in ``cases`` the forces
    of ``model`` simulated by :func:`jaxaero.simulate.simulate_forced` (``n_samples`` samples at ``dt``
    s, one RK4 step per sample, from the model's equilibrium at t = 0) at mean angle ``alpha`` (rad).
    Noise-free: the reference data of the route's exact-recovery check."""
    if not isinstance(model, RheologicalSelfExcited):
        raise ValueError(f"simulated_records: model must be a RheologicalSelfExcited, got {type(model).__name__}")
    if "name" in kwargs:
        raise ValueError("simulated_records: records are named by their angle and case index; do not pass name")
    out = []
    for i, case in enumerate(cases):
        if len(case) != 3:
            raise ValueError(f"simulated_records: cases[{i}] must be (alpha, motion, components), got {case!r}")
        alpha, motion, comps = case
        wind = mean_angle_wind(U, alpha, n_samples * float(dt), alpha_static=float(model.alpha_static))
        F = simulate_forced(model, motion, wind, dt=dt, n_steps=n_samples, throw=True).forces
        name = f"alpha={math.degrees(float(alpha)):.3g} deg, case {i}"
        out.append(ForcedMotionRecord(motion, wind, F, dt=dt, components=comps, name=name, **kwargs))
    return out


def _check_entries(entries, where):
    ent = [tuple(int(x) for x in e) for e in entries]
    if not ent or any(len(e) != 2 or not (0 <= e[0] < 3 and 0 <= e[1] < 3) for e in ent) or len(set(ent)) != len(ent):
        raise ValueError(f"{where}: entries must be distinct (row, col) pairs with row, col in 0, 1, 2 "
                         f"(rows D, L, M; columns y/B, z/B, θ), got {entries!r}")
    return ent


def rheological_params(transfer: RheologicalTransfer, entries, *, fields: Sequence[str] = _ALL,
                       alpha_mask=None, prefix: str = "transfer.") -> dict:
    """Parameter spec for :func:`~identification.simulator.fit_through_simulator` freeing the element
    parameters of the transfers ``entries`` (list of (row, col)) of a (3, 3) ``transfer`` bank.

    ``fields`` the parameters freed (default all of :data:`GAIN_FIELDS` and :data:`POLE_FIELDS`; fields
    whose element order is absent, e.g. ``k1`` with n1 = 0, are skipped); ``alpha_mask`` (na,) bool the
    grid angles freed (default all); ``prefix`` the path of the bank in the fitted target (``"transfer."``
    for a :class:`RheologicalSelfExcited`).  Gains: ``Free()`` (scale: |initial value|, 1 where 0);
    raw poles: ``Free(scale=1.0)`` (stable by construction, module docstring)."""
    where = "rheological_params"
    if not isinstance(transfer, RheologicalTransfer):
        raise ValueError(f"{where}: transfer must be a RheologicalTransfer, got {type(transfer).__name__}")
    if transfer.batch_shape != (3, 3):
        raise ValueError(f"{where}: transfer must have batch shape (3, 3), got {transfer.batch_shape}")
    bad = [f for f in fields if f not in _ALL]
    if bad or not fields:
        raise ValueError(f"{where}: fields must be a non-empty subset of {_ALL}, got {list(fields)!r}")
    ent = _check_entries(entries, where)
    na = transfer.alpha.shape[0]
    am = np.ones(na, bool) if alpha_mask is None else np.asarray(alpha_mask, bool)
    if am.shape != (na,) or not am.any():
        raise ValueError(f"{where}: alpha_mask must be ({na},) bool with at least one True, got {alpha_mask!r}")
    base = np.zeros((na, 3, 3), bool)
    for r, c in ent:
        base[:, r, c] = True
    base &= am[:, None, None]
    spec = {}
    for f in fields:
        leaf = getattr(transfer, f)
        if leaf.size == 0:
            continue
        mask = base if leaf.ndim == 3 else np.broadcast_to(base[..., None], leaf.shape)
        spec[prefix + f] = Free(mask=mask) if f in GAIN_FIELDS else Free(mask=mask, scale=1.0)
    return spec


def entry(transfer: RheologicalTransfer, row: int, col: int) -> RheologicalTransfer:
    """Transfer ``(row, col)`` of a (3, 3) bank as a scalar (batch shape ()) :class:`RheologicalTransfer`
    on the same α grid (the form :mod:`identification.rheology` fits)."""
    (row, col), = _check_entries([(row, col)], "entry")
    if transfer.batch_shape != (3, 3):
        raise ValueError(f"entry: transfer must have batch shape (3, 3), got {transfer.batch_shape}")
    vals = {f: getattr(transfer, f)[:, row, col] for f in _ALL}
    return RheologicalTransfer(transfer.alpha, **vals, extrapolation=transfer.extrapolation)


def with_entry(transfer: RheologicalTransfer, row: int, col: int, scalar: RheologicalTransfer) -> RheologicalTransfer:
    """The bank ``transfer`` with entry ``(row, col)`` replaced by the scalar transfer ``scalar`` (same α
    grid and element counts), e.g. a transfer-function fit used as the start of the time-domain fit."""
    (row, col), = _check_entries([(row, col)], "with_entry")
    if transfer.batch_shape != (3, 3) or scalar.batch_shape != ():
        raise ValueError(f"with_entry: need a (3, 3) bank and a scalar transfer, got batch shapes "
                         f"{transfer.batch_shape} and {scalar.batch_shape}")
    a_s, a_b = np.asarray(scalar.alpha), np.asarray(transfer.alpha)
    if a_s.shape != a_b.shape or not np.allclose(a_s, a_b, rtol=0, atol=1e-12):
        raise ValueError(f"with_entry: scalar.alpha {np.asarray(scalar.alpha)!r} differs from the bank's "
                         f"{np.asarray(transfer.alpha)!r}")
    if (scalar.n1, scalar.n2) != (transfer.n1, transfer.n2):
        raise ValueError(f"with_entry: scalar has (n1, n2) = {(scalar.n1, scalar.n2)}, "
                         f"the bank {(transfer.n1, transfer.n2)}")
    new = [jnp.asarray(getattr(transfer, f)).at[:, row, col].set(getattr(scalar, f)) for f in _ALL]
    return eqx.tree_at(lambda t: [getattr(t, f) for f in _ALL], transfer, new)
