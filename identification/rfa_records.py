"""Roger RFA of a linear-unsteady (LU) model fitted to forced-motion force records through the simulator.

The time-domain route a K17/M25 user takes: forced heave and pitch tests at several reduced frequencies
K = Bω/U (one tunnel speed U), the measured lift and moment histories, and the lag poles ``d`` and
matrices ``A`` of :class:`jaxaero.forces.unsteady.LinearUnsteady`'s Roger RFA

    F_se = ½ρU² S [A1 q̂ + (B/U) A2 q̂̇ + (B/U)² A3 q̂̈ + Σ_n A_{n+3} x_n],   ẋ_n = q̂̇ − (U/B) d_n x_n,

(q̂ = (y/B, z/B, θ), S = diag(B, B, B²); :mod:`jaxaero.aero.rational`) fitted by
:func:`identification.simulator.fit_through_simulator` — the lag states are integrated by the
simulator (start-up transient included), not eliminated by a steady-state harmonic analysis.  The
frequency-domain alternative fits the same RFA to the flutter-derivative table
(:func:`identification.rational.fit_flutter_derivatives`); for an exact Roger truth both routes return it.

Identifiability.  With n distinct poles and lag matrices that are not all zero, the Roger form
Q(p) = A1 + A2 p + A3 p² + Σ A_{n+3} p/(p + d_n) is unique up to the **order of the lags** (the lag
states x_n = p/(p + d_n) q̂ have a fixed normalisation — unit gain at p → ∞ — so there is no scaling
freedom between a lag state and its matrix).  :func:`canonical` sorts the lags by pole; the fit uses
``Positive()`` poles (stable: −(U/B) d_n < 0 for every U) started in ascending order, and a
Levenberg–Marquardt path does not exchange them (it would have to pass d_i = d_j, where the Jacobian is
rank-deficient).  Rows and columns that the tests do not excite or measure (drag, the sway column) are
left out of the fit by the mask of :func:`rfa_params`.

* :func:`harmonic_records` — the records of a synthetic campaign of harmonic heave/pitch tests
  simulated from a known LU model (noise-free reference data).
* :func:`rfa_params` — the parameter spec ``{"rfa.d": Positive(), "rfa.A": Free(mask=…)}``.
* :func:`initial_rfa` — a start: poles log-spread inside the tested K range
  (:func:`identification.rational.initial_poles`, the FD-table route's start), matrices zero.
* :func:`canonical` — the RFA with its lags sorted by pole.
"""

from __future__ import annotations

import math
from typing import Sequence

import jax.numpy as jnp
import numpy as np

from jaxaero.aero.rational import RationalFunctionApproximation
from jaxaero.forces.unsteady import LinearUnsteady
from jaxaero.motion import HarmonicMotion
from jaxaero.simulate import simulate_forced
from jaxaero.wind.deterministic import SteadyWind

from .rational import initial_poles
from .simulator import ForcedMotionRecord
from .transforms import AbstractTransform, Free, Positive

__all__ = ["canonical", "harmonic_records", "initial_rfa", "rfa_params"]

_DOF = {"y": 0, "z": 1, "theta": 2}


def harmonic_records(model: LinearUnsteady, K: Sequence[float] | np.ndarray, *, U: float, dt: float, n_samples: int,
                     dofs: Sequence[str] = ("z", "theta"), amplitude: float = 0.02, components=(1, 2),
                     **kwargs) -> list[ForcedMotionRecord]:
    """Forced harmonic tests q_d = a sin(ωt) at reduced frequencies ``K`` (ω = K U/B), one record per
    (K, DOF), forces of ``model`` simulated by :func:`jaxaero.simulate.simulate_forced` from rest in the
    steady wind ``U`` (m/s): ``n_samples`` samples at ``dt`` s.  ``dofs`` among "y", "z", "theta";
    ``amplitude`` a = amplitude·B for y, z (m) and amplitude rad for θ; ``components`` the force
    components fitted (default L, M).  Other keywords go to :class:`ForcedMotionRecord`."""
    if not isinstance(model, LinearUnsteady):
        raise ValueError(f"harmonic_records: model must be a LinearUnsteady, got {type(model).__name__}")
    K = np.atleast_1d(np.asarray(K, dtype=float))
    if K.ndim != 1 or not np.all(np.isfinite(K) & (K > 0)):
        raise ValueError(f"harmonic_records: K must be finite reduced frequencies > 0, got {K.tolist()}")
    bad = [d for d in dofs if d not in _DOF]
    if bad or not dofs:
        raise ValueError(f"harmonic_records: dofs must be among {tuple(_DOF)}, got {list(dofs)!r}")
    if "name" in kwargs:
        raise ValueError("harmonic_records: records are named by K and DOF; do not pass name")
    B = float(model.B)
    wind = SteadyWind(U)
    out = []
    for k in K:
        f = k * float(U) / (2 * math.pi * B)
        for dof in dofs:
            j = _DOF[dof]
            amp = np.zeros(3)
            amp[j] = amplitude * (B if j < 2 else 1.0)
            motion = HarmonicMotion(f, amp)
            F = simulate_forced(model, motion, wind, dt=dt, n_steps=n_samples, throw=True).forces
            out.append(ForcedMotionRecord(motion, wind, F, dt=dt, components=components, name=f"K={k:.4g}, {dof}",
                                          **kwargs))
    return out


def rfa_params(rfa: RationalFunctionApproximation, *, rows=(1, 2), cols=(1, 2), matrices=None,
               poles: AbstractTransform | None = None, prefix: str = "rfa.") -> dict:
    """Parameter spec of the Roger RFA of a :class:`LinearUnsteady` for ``fit_through_simulator``.

    ``rows`` (force components measured: 0 D, 1 L, 2 M) × ``cols`` (DOFs excited: 0 y/B, 1 z/B, 2 θ)
    select the entries freed in every matrix A_k, k in ``matrices`` (default all 3 + n_lags: A1, A2,
    A3 and the lag matrices); the other entries keep their initial value.  ``poles`` the transform of
    ``d`` (default ``Positive()``: stable by construction; the poles are always fitted with the
    matrices).  ``prefix`` the path of the RFA in the target."""
    if not isinstance(rfa, RationalFunctionApproximation):
        raise ValueError(f"rfa_params: rfa must be a RationalFunctionApproximation, got {type(rfa).__name__}")
    for name, sel in (("rows", rows), ("cols", cols)):
        s = [int(i) for i in sel]
        if not s or any(i not in (0, 1, 2) for i in s) or len(set(s)) != len(s):
            raise ValueError(f"rfa_params: {name} must be distinct indices among 0, 1, 2, got {sel!r}")
    nk = rfa.A.shape[0]
    mats = list(range(nk)) if matrices is None else [int(k) for k in matrices]
    if not mats or any(k < 0 or k >= nk for k in mats):
        raise ValueError(f"rfa_params: matrices must be indices in [0, {nk}), got {matrices!r}")
    mask = np.zeros(rfa.A.shape, bool)
    for k in mats:
        mask[k][np.ix_(list(rows), list(cols))] = True
    spec = {prefix + "A": Free(mask=mask)}
    if rfa.n_lags:
        spec[prefix + "d"] = Positive() if poles is None else poles
    return spec


def initial_rfa(K: Sequence[float] | np.ndarray, n_lags: int) -> RationalFunctionApproximation:
    """Start of a fit: ``n_lags`` poles log-spread inside [min K, max K] of the tests
    (:func:`identification.rational.initial_poles`: a lag p/(p + d) has its phase peak at K = d),
    all matrices zero (the model is linear in them: the first Levenberg–Marquardt step solves them
    for the start poles)."""
    if not isinstance(n_lags, (int, np.integer)) or n_lags < 1:
        raise ValueError(f"initial_rfa: n_lags must be an int >= 1, got {n_lags!r}")
    K = np.asarray(K, dtype=float)
    if K.size < 1 or not np.all(np.isfinite(K) & (K > 0)):
        raise ValueError(f"initial_rfa: K must be finite reduced frequencies > 0, got {K.tolist()}")
    return RationalFunctionApproximation(np.zeros((3 + n_lags, 3, 3)), initial_poles(K, n_lags))


def canonical(rfa: RationalFunctionApproximation) -> RationalFunctionApproximation:
    """The same RFA with its lags (poles and lag matrices together) in ascending pole order."""
    d = np.asarray(rfa.d)
    order = np.argsort(d, kind="stable")
    A = jnp.concatenate([rfa.A[:3], rfa.A[3:][order]])
    return RationalFunctionApproximation(A, d[order])
