"""Identification through the simulator: fit any force model (or structure + force model) to measured
time histories by differentiating the ``lax.scan`` of :func:`jaxaero.simulate.simulate_forced` (forced
motion and gust tests) or :func:`jaxaero.simulate.simulate` (coupled free-decay and buffeting records).

The closed forms of :mod:`identification.loops`, :mod:`identification.rheology` and
:mod:`identification.rational` remain the initial guesses and the checks; this module is the general
route, for any model the simulator runs (internal states, latches, turbulence included).

Problem
=======
Parameters are leaves of the fitted pytree (a force model, or a ``(structure, model)`` pair), chosen by
field paths (``"beta"``, ``"models[1].rfa.d"``, ``"1.element_damping"`` for the model of a pair) or by
``eqx.tree_at``-style callables, each with a domain transform (:mod:`identification.transforms`) and a
physical scale.  With records r = 1 … R, samples k in the used window (after ``discard``), components j:

    ρ_{r,k,j} = √w_r · (ŷ_{r,k,j}(p) − y_{r,k,j}) / σ_{r,j},

ŷ the simulated forces (:class:`ForcedMotionRecord`) or responses (:class:`ResponseRecord`), σ the
noise scale of each component (default: the RMS of the measured component in the window) and w the
record weight.  Records of identical structure (same length, step, static settings) are stacked and
``vmap``-ed; others are simulated side by side in the same compiled program.

Solvers: Levenberg–Marquardt or Gauss–Newton (optimistix) on ρ, optionally after an optax first-order
phase; a non-least-squares ``loss`` (e.g. Huber) is minimised by the optax/L-BFGS loop of
:func:`identification.fit.minimise`.  Restarts (perturbed initial guesses) are ``vmap``-ed and the best
successful one kept.  A start-up transient is handled by the ``discard`` window or, for coupled records,
by fitting the initial state (``fit_initial_state=True``).

Uncertainty: with J = ∂ρ/∂u at the optimum (u the unconstrained parameters), J = U S Vᵀ (SVD, never
inv(JᵀJ)), s² = ‖ρ‖²/(N − m), Cov(u) = s² V S⁻² Vᵀ, and Cov(p) = D Cov(u) Dᵀ with D = ∂p/∂u.  A
singular value below ``rank_rtol``·S_max marks the problem as not identifiable in that direction: the
affected standard deviations are ``inf`` and the fit says so.

Memory: ``checkpoint`` (steps per checkpointed chunk) is handed to the simulator, whose scan then
stores only chunk boundaries for the reverse pass (memory ∝ n/c + c, ∝ √n for c ≈ √n).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import re
from typing import Any, Callable, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
import optimistix as optx
from scipy.stats import norm

from jaxaero._results import RESULTS, status_name
from jaxaero._results import where as status_where
from jaxaero.simulate import simulate, simulate_forced
from jaxaero.wind.deterministic import AbstractWind

from .fit import minimise
from .transforms import AbstractTransform

__all__ = [
    "ForcedMotionRecord",
    "ResponseRecord",
    "RecordReport",
    "ReplicateFits",
    "SimulatorFit",
    "fit_replicates",
    "fit_through_simulator",
    "predict_record",
]


# --------------------------------------------------------------------------------------------------
# Records


def _check_array(where: str, name: str, a, ndim_min: int) -> np.ndarray:
    arr = np.asarray(a, dtype=float)
    if arr.ndim < ndim_min:
        raise ValueError(f"{where}.{name}: expected at least {ndim_min} dimensions, got shape {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"{where}.{name}: non-finite value {float(arr[idx])} at index {idx}")
    return arr


def _check_sampling(where: str, dt, n: int, discard: int, substeps: int, n_free_min: int = 2):
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"{where}.dt: must be a finite float > 0, got {dt!r}")
    if not (isinstance(substeps, int) and substeps >= 1):
        raise ValueError(f"{where}.substeps: must be an int >= 1, got {substeps!r}")
    if not (isinstance(discard, int) and 0 <= discard):
        raise ValueError(f"{where}.discard: must be an int >= 0 (samples), got {discard!r}")
    if n - discard < n_free_min:
        raise ValueError(f"{where}: only {n - discard} samples after discarding {discard} of {n}")


def _uniform_dt(where: str, t) -> float:
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"{where}.t: need a 1-D time vector of >= 2 samples, got shape {t.shape}")
    d = np.diff(t)
    dt = float(np.mean(d))
    if not np.all(np.isfinite(t)):
        i = int(np.argmax(~np.isfinite(t)))
        raise ValueError(f"{where}.t: non-finite time {t[i]!r} at index {i}")
    if np.any(d <= 0):  # issue #30: a decreasing or repeated time is not "non-uniform sampling"
        i = int(np.argmax(d <= 0))
        raise ValueError(f"{where}.t: must be strictly increasing, got t[{i}] = {t[i]!r} then t[{i + 1}] = "
                         f"{t[i + 1]!r}" + (" (the whole vector decreases: reversed?)" if np.all(d < 0) else ""))
    if not (dt > 0) or np.max(np.abs(d - dt)) > 1e-9 * max(dt, 1e-300) + 1e-12:
        i = int(np.argmax(np.abs(d - dt)))
        raise ValueError(f"{where}.t: non-uniform sampling (step {d[i]!r} at index {i}, mean {dt!r})")
    return dt


class ForcedMotionRecord(eqx.Module):
    """A forced-motion or gust test: prescribed section motion and wind, measured section forces.

    Fields: ``motion`` (``evaluate(t) -> Kinematics``, e.g. :class:`jaxaero.motion.HarmonicMotion`),
    ``wind`` (an :class:`~jaxaero.wind.deterministic.AbstractWind`), ``forces`` (n, 3) measured
    (D, L, M) per unit length at t_k = k·dt (N/m, N·m/m), ``components`` which of D, L, M enter the
    residual (static tuple of indices), ``dt`` sampling interval (s), ``substeps`` simulator steps per
    sample (static), ``discard`` leading samples left out (start-up transient), ``weight``, ``sigma``
    (3,) noise scale per component (default: the RMS of the measured component), ``name``,
    ``checkpoint`` None or simulator steps per ``jax.checkpoint``-ed chunk of the scan (static, a
    multiple of ``substeps``; gradient memory ∝ n/c + c instead of ∝ n, same numbers).
    Build from a time vector with :meth:`from_samples`.
    """

    motion: Any
    wind: AbstractWind
    forces: jax.Array
    weight: jax.Array
    sigma: jax.Array
    dt: float = eqx.field(static=True)
    substeps: int = eqx.field(static=True)
    discard: int = eqx.field(static=True)
    components: tuple = eqx.field(static=True)
    name: str = eqx.field(static=True)
    checkpoint: int | None = eqx.field(static=True, default=None)

    def __init__(self, motion, wind, forces, *, dt, components=(0, 1, 2), substeps=1, discard=0, weight=1.0,
                 sigma=None, name="record", checkpoint=None):
        where = f"ForcedMotionRecord {name!r}"
        F = _check_array(where, "forces", forces, 2)
        if F.shape[1:] != (3,):
            raise ValueError(f"{where}.forces: expected shape (n, 3) = (D, L, M), got {F.shape}")
        comps = tuple(int(c) for c in components)
        if not comps or any(c not in (0, 1, 2) for c in comps) or len(set(comps)) != len(comps):
            raise ValueError(f"{where}.components: expected distinct indices among 0, 1, 2 (D, L, M), "
                             f"got {components!r}")
        _check_sampling(where, dt, F.shape[0], discard, substeps)
        self.motion, self.wind, self.forces = motion, wind, jnp.asarray(F)
        self.dt, self.substeps, self.discard = float(dt), substeps, discard
        self.components, self.name = comps, str(name)
        self.checkpoint = _check_checkpoint_field(where, checkpoint, substeps)
        self.weight = jnp.asarray(_positive(where, "weight", weight))
        _check_not_all_zero(where, "forces", F[discard:], comps, ("D", "L", "M"), sigma)
        self.sigma = jnp.asarray(_sigma(where, F[discard:], sigma, comps))
        wind.check_covers(F.shape[0] * float(dt))

    @classmethod
    def from_samples(cls, t, motion, wind, forces, **kwargs):
        """Record from a time vector ``t`` (uniform, starting at 0: the simulator starts there)."""
        where = f"ForcedMotionRecord {kwargs.get('name', 'record')!r}"
        dt = _uniform_dt(where, t)
        n_f = np.shape(forces)[0] if np.ndim(forces) else 0
        if np.size(t) != n_f:  # issue #30: one time per force row
            raise ValueError(f"{where}.t: {np.size(t)} times for {n_f} rows of forces: give one time per row")
        if abs(float(np.asarray(t)[0])) > 1e-12 * dt:
            raise ValueError(f"{where}.t: must start at 0 (the run's origin), got t[0] = {float(np.asarray(t)[0])!r}")
        return cls(motion, wind, forces, dt=dt, **kwargs)

    @property
    def n_samples(self) -> int:
        return self.forces.shape[0]

    def measured(self):
        return self.forces[:, list(self.components)]

    def predict(self, model):
        """Simulated forces (n, len(components)) and the run's status."""
        res = simulate_forced(model, self.motion, self.wind, dt=self.dt / self.substeps,
                              n_steps=self.n_samples * self.substeps, save_every=self.substeps,
                              checkpoint=self.checkpoint)
        return res.forces[:, list(self.components)], res.status


class ResponseRecord(eqx.Module):
    """A coupled record of a section or span model: wind, initial state, measured response.

    Fields: ``wind``; ``response`` (n, n_nodes, 3) measured section displacements q = (y, z, θ) at
    t_k = k·dt (m, m, rad); ``dofs`` which DOFs enter the residual (static indices into the last axis);
    ``eta0``/``eta_dot0`` initial generalised coordinates (fitted when ``fit_initial_state``);
    ``dt``, ``substeps``, ``discard``, ``weight``, ``sigma`` (3,), ``checkpoint`` as for
    :class:`ForcedMotionRecord`.
    """

    wind: AbstractWind
    response: jax.Array
    eta0: jax.Array
    eta_dot0: jax.Array
    weight: jax.Array
    sigma: jax.Array
    dt: float = eqx.field(static=True)
    substeps: int = eqx.field(static=True)
    discard: int = eqx.field(static=True)
    dofs: tuple = eqx.field(static=True)
    name: str = eqx.field(static=True)
    checkpoint: int | None = eqx.field(static=True, default=None)

    def __init__(self, wind, response, *, dt, eta0, eta_dot0=None, dofs=(0, 1, 2), substeps=1, discard=0,
                 weight=1.0, sigma=None, name="record", checkpoint=None):
        where = f"ResponseRecord {name!r}"
        q = _check_array(where, "response", response, 3)
        if q.shape[-1] != 3:
            raise ValueError(f"{where}.response: expected shape (n, n_nodes, 3), got {q.shape}")
        dofs = tuple(int(c) for c in dofs)
        if not dofs or any(c not in (0, 1, 2) for c in dofs) or len(set(dofs)) != len(dofs):
            raise ValueError(f"{where}.dofs: expected distinct indices among 0, 1, 2 (y, z, θ), got {dofs!r}")
        _check_sampling(where, dt, q.shape[0], discard, substeps)
        e0 = _check_array(where, "eta0", eta0, 1)
        ed0 = np.zeros_like(e0) if eta_dot0 is None else _check_array(where, "eta_dot0", eta_dot0, 1)
        if ed0.shape != e0.shape:
            raise ValueError(f"{where}.eta_dot0: shape {ed0.shape} differs from eta0 {e0.shape}")
        self.wind, self.response = wind, jnp.asarray(q)
        self.eta0, self.eta_dot0 = jnp.asarray(e0), jnp.asarray(ed0)
        self.dt, self.substeps, self.discard, self.dofs, self.name = float(dt), substeps, discard, dofs, str(name)
        self.checkpoint = _check_checkpoint_field(where, checkpoint, substeps)
        self.weight = jnp.asarray(_positive(where, "weight", weight))
        _check_not_all_zero(where, "response", q[discard:].reshape(-1, 3), dofs, ("y", "z", "theta"), sigma)
        self.sigma = jnp.asarray(_sigma(where, q[discard:].reshape(-1, 3), sigma, dofs))
        wind.check_covers(q.shape[0] * float(dt))

    @property
    def n_samples(self) -> int:
        return self.response.shape[0]

    def measured(self):
        return self.response[..., list(self.dofs)]

    def predict(self, target, eta0=None, eta_dot0=None):
        structure, model = target
        e0 = self.eta0 if eta0 is None else eta0
        ed0 = self.eta_dot0 if eta_dot0 is None else eta_dot0
        res = simulate(structure, model, self.wind, dt=self.dt / self.substeps,
                       n_steps=self.n_samples * self.substeps, save_every=self.substeps, eta0=e0, eta_dot0=ed0,
                       checkpoint=self.checkpoint)
        return res.q[..., list(self.dofs)], res.status


def _check_checkpoint_field(where, checkpoint, substeps):
    """``checkpoint``: None or simulator steps per ``jax.checkpoint``-ed chunk (a multiple of ``substeps``)."""
    if checkpoint is None:
        return None
    if isinstance(checkpoint, bool) or not isinstance(checkpoint, int) or checkpoint < 1 or checkpoint % substeps:
        raise ValueError(f"{where}.checkpoint: must be None or a positive int multiple of substeps={substeps} "
                         f"(simulator steps per checkpointed chunk), got {checkpoint!r}")
    return checkpoint


def _positive(where, name, v):
    a = np.asarray(v, dtype=float)
    if a.ndim != 0 or not (np.isfinite(a) and a > 0):
        raise ValueError(f"{where}.{name}: must be a finite scalar > 0, got {v!r}")
    return a


def _check_something_to_fit(records) -> None:
    """A fit whose every record is zero in every fitted component has nothing to fit (issue #30 item 9),
    even with a stated ``sigma`` (which lets such a record exist, e.g. as a design candidate)."""
    recs = [records] if isinstance(records, (ForcedMotionRecord, ResponseRecord)) else list(records)
    data = []
    for r in recs:
        if isinstance(r, ForcedMotionRecord):
            data.append(np.asarray(r.forces)[..., list(r.components)])
        elif isinstance(r, ResponseRecord):
            data.append(np.asarray(r.response)[..., list(r.dofs)] if hasattr(r, "response") else np.ones(1))
    if data and not any(np.any(d != 0) for d in data):
        raise ValueError("fit_through_simulator: every record is zero in every fitted component: nothing to fit "
                         "(blank or disconnected channels?)")


def _check_not_all_zero(where, field, values, comps, labels, sigma):
    """A fitted record that is zero in every fitted component has nothing to fit (issue #30 item 9: such a
    fit 'succeeded' with an arbitrary parameter and R² NaN); one all-zero component has no default noise
    scale (its RMS is 0).  With ``sigma`` given the noise scale is stated and the record may be all zero: a
    candidate test of :func:`identification.design_experiment` (its values are placeholders; only the
    simulator's sensitivities count) or a measured null."""
    v = np.asarray(values, dtype=float)
    zero = [c for c in comps if not np.any(v[..., c] != 0)]
    if len(zero) == len(comps) and sigma is None:
        raise ValueError(f"{where}.{field}: every fitted component ({', '.join(labels[c] for c in comps)}) is zero "
                         "in every sample: nothing to fit (a blank or disconnected channel?)")
    if zero and sigma is None:
        raise ValueError(f"{where}.{field}: component(s) {', '.join(labels[c] for c in zero)} are zero in every "
                         "sample: leave them out of the fitted components, or give sigma for them")


def _sigma(where, values, sigma, comps):
    if sigma is None:
        rms = np.sqrt(np.mean(np.asarray(values) ** 2, axis=tuple(range(np.ndim(values) - 1))))
        s = np.where(rms > 0, rms, 1.0)
        return s
    s = np.broadcast_to(np.asarray(sigma, dtype=float), (3,)).copy()
    if not np.all(np.isfinite(s[list(comps)]) & (s[list(comps)] > 0)):
        raise ValueError(f"{where}.sigma: noise scales of the fitted components must be finite and > 0, got {sigma!r}")
    return s


def predict_record(target, record):
    """Simulated counterpart of ``record.measured()`` for ``target`` (model, or (structure, model))."""
    return record.predict(target)[0]


# --------------------------------------------------------------------------------------------------
# Parameter selection


_PATH_TOKEN = re.compile(r"([A-Za-z_]\w*)|\[(\d+)\]|(\d+)")


@functools.lru_cache(maxsize=None)  # one callable per path: equal static problems hit the jit cache
def _where_from_path(path: str) -> Callable:
    tokens = []
    for part in path.split("."):
        pos = 0
        for m in _PATH_TOKEN.finditer(part):
            if m.start() != pos:
                raise ValueError(f"fit parameter path {path!r}: cannot parse {part!r}")
            pos = m.end()
            if m.group(1) is not None:
                tokens.append(("attr", m.group(1)))
            else:
                tokens.append(("item", int(m.group(2) or m.group(3))))
        if pos != len(part):
            raise ValueError(f"fit parameter path {path!r}: cannot parse {part!r}")

    def where(tree):
        node = tree
        for kind, key in tokens:
            if kind == "attr":
                if not hasattr(node, key):
                    raise ValueError(f"fit parameter path {path!r}: {type(node).__name__} has no field {key!r}")
                node = getattr(node, key)
            else:
                node = node[key]
        return node

    return where


@dataclasses.dataclass(frozen=True, eq=False)
class _Param:
    name: str
    where: Callable
    transform: AbstractTransform
    scale: np.ndarray
    shape: tuple
    free: np.ndarray  # flat indices of the free entries
    p0: jax.Array

    # Value equality and hashing (the _Param tuple is static data of the compiled problem): two fits with
    # the same parameter specification reuse one compiled program instead of recompiling.
    def _key(self):
        def arr(a):
            a = np.asarray(a)
            return (a.dtype.str, a.shape, a.tobytes())

        tr_leaves, tr_def = jax.tree_util.tree_flatten(self.transform)
        return (self.name, self.where, type(self.transform), tr_def, tuple(arr(v) for v in tr_leaves),
                arr(self.scale), self.shape, arr(self.free), arr(self.p0))

    def __eq__(self, other):
        return isinstance(other, _Param) and self._key() == other._key()

    def __hash__(self):
        return hash(self._key())


def _params(target, spec) -> list[_Param]:
    if not spec:
        raise ValueError("fit_through_simulator: params is empty; name at least one field to fit")
    out = []
    for key, transform in spec.items():
        if isinstance(transform, type):
            transform = transform()
        if not isinstance(transform, AbstractTransform):
            raise ValueError(f"fit parameter {key!r}: expected a transform (Free(), Positive(), …), got {transform!r}")
        where = _where_from_path(key) if isinstance(key, str) else key
        name = key if isinstance(key, str) else getattr(key, "__name__", repr(key))
        leaf = where(target)
        if not eqx.is_inexact_array(leaf):
            raise ValueError(f"fit parameter {name!r}: expected a float array leaf, got {type(leaf).__name__}")
        p0 = np.asarray(leaf, dtype=float)
        if not np.all(np.isfinite(p0)):
            raise ValueError(f"fit parameter {name!r}: initial value is not finite: {p0.tolist()}")
        scale = transform.default_scale(p0) if transform.scale is None else np.broadcast_to(
            np.asarray(transform.scale, dtype=float), p0.shape)
        if not np.all(np.isfinite(scale) & (scale > 0)):
            raise ValueError(f"fit parameter {name!r}: scale must be finite and > 0, got {scale!r}")
        if transform.mask is not None:
            m = np.asarray(transform.mask)
            try:
                np.broadcast_to(m, p0.shape)
            except ValueError:
                raise ValueError(f"fit parameter {name!r}: mask has shape {m.shape}, the parameter {p0.shape}: "
                                 "give one True/False per entry of the parameter") from None
            if m.dtype != bool:
                raise ValueError(f"fit parameter {name!r}: mask must be booleans (True = fitted), got dtype "
                                 f"{m.dtype}")
        mask = (np.ones(p0.shape, bool) if transform.mask is None
                else np.broadcast_to(np.asarray(transform.mask, bool), p0.shape))
        free = np.flatnonzero(mask.reshape(-1))
        if free.size == 0:
            raise ValueError(f"fit parameter {name!r}: mask frees no entry")
        out.append(_Param(name, where, transform, np.asarray(scale, float), p0.shape, free, jnp.asarray(p0)))
    return out


def _unconstrained0(params) -> jax.Array:
    pieces = []
    for p in params:
        u = p.transform.to_unconstrained(np.asarray(p.p0), p.scale, p.name)
        pieces.append(jnp.asarray(u).reshape(-1)[p.free])
    return jnp.concatenate(pieces)


def _physical_leaves(params, u) -> list[jax.Array]:
    leaves, i = [], 0
    for p in params:
        k = p.free.size
        full_u = jnp.asarray(p.transform.to_unconstrained(np.asarray(p.p0), p.scale, p.name)).reshape(-1)
        full_u = full_u.at[p.free].set(u[i : i + k]).reshape(p.shape)
        i += k
        phys = p.transform.to_physical(full_u, jnp.asarray(p.scale))
        if k < int(np.prod(p.shape, dtype=int)):
            mask = np.zeros(int(np.prod(p.shape, dtype=int)), bool)
            mask[p.free] = True
            phys = jnp.where(mask.reshape(p.shape), phys, p.p0)
        leaves.append(phys)
    return leaves


def _apply(target, params, u):
    leaves = _physical_leaves(params, u)
    wheres = [p.where for p in params]
    return eqx.tree_at(lambda t: [w(t) for w in wheres], target, leaves)


# --------------------------------------------------------------------------------------------------
# Residuals


def _anonymous(record):
    """``record`` with an empty ``name``: names label reports, they must not split vmapped groups or
    the compilation cache (``name`` is a static field, hence part of the pytree structure)."""
    if record.name == "":
        return record
    new = object.__new__(type(record))
    for f in dataclasses.fields(record):
        object.__setattr__(new, f.name, getattr(record, f.name))
    object.__setattr__(new, "name", "")
    return new


def _groups(records):
    """Indices of records with identical pytree structure and leaf shapes (stackable for vmap);
    ``records`` are anonymous (see :func:`_anonymous`)."""
    groups: dict = {}
    for i, r in enumerate(records):
        leaves, treedef = jax.tree_util.tree_flatten(r)
        key = (treedef, tuple(np.shape(leaf) for leaf in leaves))
        groups.setdefault(key, []).append(i)
    return list(groups.values())


def _stack(records):
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *records)


class _Problem(eqx.Module):
    target: Any
    params: tuple = eqx.field(static=True)
    groups: tuple = eqx.field(static=True)
    stacked: tuple
    init_states: bool = eqx.field(static=True)
    n_records: int = eqx.field(static=True)

    def split(self, u):
        """(parameter part, per-record initial states or None)."""
        if not self.init_states:
            return u, None
        n_modes = self.stacked[0].eta0.shape[-1]
        k = 2 * n_modes * self.n_records
        return u[:-k], u[-k:].reshape(self.n_records, 2, n_modes)

    def record_residuals(self, u):
        """Per group: (weighted normalised residual (R_g, n, k), status per record)."""
        pu, x0 = self.split(u)
        target = _apply(self.target, list(self.params), pu)
        out = []
        for idx, rec in zip(self.groups, self.stacked):
            if x0 is None:
                pred, status = jax.vmap(lambda r: r.predict(target))(rec)
            else:
                init = x0[np.asarray(idx)] * rec.sigma.max(axis=-1)[:, None, None]
                pred, status = jax.vmap(lambda r, e: r.predict(target, e[0], e[1]))(rec, init)
            meas = jax.vmap(lambda r: r.measured())(rec)
            comps = rec.components if isinstance(rec, ForcedMotionRecord) else rec.dofs
            sig = rec.sigma[:, list(comps)]
            sig = sig.reshape(sig.shape[:1] + (1,) * (meas.ndim - 2) + sig.shape[1:])
            n = meas.shape[1]
            mask = (jnp.arange(n) >= rec.discard).astype(meas.dtype)
            mask = mask.reshape((1, n) + (1,) * (meas.ndim - 2))
            w = jnp.sqrt(rec.weight).reshape((-1,) + (1,) * (meas.ndim - 1))
            out.append((w * mask * (pred - meas) / sig, status))
        return out

    def residuals(self, u, args=None):
        return jnp.concatenate([r.reshape(-1) for r, _ in self.record_residuals(u)])

    def statuses(self, u):
        """Worst (first failed) simulation status over all records at ``u``."""
        out = RESULTS.successful
        for _, st in self.record_residuals(u):
            failed = st != RESULTS.successful
            first = jnp.argmax(failed)
            worst = eqx.tree_at(lambda x: x._value, RESULTS.successful, st._value[first])
            out = status_where((out == RESULTS.successful) & jnp.any(failed), worst, out)
        return out

    def data(self):
        """The measured arrays, one (R_g, n, …) per group."""
        return tuple(r.forces if isinstance(r, ForcedMotionRecord) else r.response for r in self.stacked)

    def with_data(self, data):
        """The same problem with other measured arrays (e.g. noise replicates)."""
        def put(rec, d):
            field = "forces" if isinstance(rec, ForcedMotionRecord) else "response"
            return eqx.tree_at(lambda r: getattr(r, field), rec, d)

        return eqx.tree_at(lambda p: p.stacked, self, tuple(put(r, d) for r, d in zip(self.stacked, data)))


# --------------------------------------------------------------------------------------------------
# Fit


class RecordReport(eqx.Module):
    """Fit quality of one record: ``rms`` residual per fitted component (units of the data), ``r2``
    coefficient of determination per component, ``frequency_hz``/``residual_psd`` the one-sided
    periodogram of the residual per component (units²/Hz), ``status`` of the simulation at the optimum."""

    name: str = eqx.field(static=True)
    rms: np.ndarray
    r2: np.ndarray
    frequency_hz: np.ndarray
    residual_psd: np.ndarray
    status: str = eqx.field(static=True)


class SimulatorFit(eqx.Module):
    """Outcome of :func:`fit_through_simulator`.

    ``target`` the fitted model (or (structure, model)); ``values``/``std`` dicts name → physical value
    and standard deviation (``inf`` where not identifiable); ``covariance`` (m, m) of the free physical
    entries in ``names`` order; ``names`` list of (parameter, flat index); ``cost`` ½‖ρ‖²; ``s2`` the
    residual variance factor; ``rank``/``n_free`` numerical rank of J and number of free entries;
    ``status`` (:class:`~jaxaero._results.RESULTS`), ``n_steps`` solver iterations, ``reports`` one
    :class:`RecordReport` per record, ``initial_states`` fitted (eta0, eta_dot0) per record or None.
    """

    target: Any
    values: dict
    std: dict
    covariance: np.ndarray
    names: list
    cost: float
    s2: float
    rank: int
    n_free: int
    status: Any
    n_steps: int
    reports: list
    initial_states: Any

    @property
    def ok(self) -> bool:
        return bool(self.status == RESULTS.successful)

    def interval(self, name: str, level: float = 0.95):
        """Two-sided normal confidence interval (lo, hi) of parameter ``name`` at ``level``."""
        z = float(norm.ppf(0.5 + level / 2))
        v, s = np.asarray(self.values[name]), np.asarray(self.std[name])
        return v - z * s, v + z * s


_OPTX_STATUS = {
    "successful": RESULTS.successful,
    "nonfinite": RESULTS.nonfinite,
    "nonfinite_input": RESULTS.nonfinite,
}


def _map_optx(result):
    out = RESULTS.not_converged
    for name, item in _OPTX_STATUS.items():
        out = status_where(result == optx.RESULTS._name_to_item[name], item, out)
    return out


class _Settings(eqx.Module):
    """Static solver settings of one fit."""

    solver: str = eqx.field(static=True)
    rtol: float = eqx.field(static=True)
    atol: float = eqx.field(static=True)
    max_steps: int = eqx.field(static=True)
    adam_steps: int = eqx.field(static=True)
    learning_rate: float = eqx.field(static=True)
    loss: Any = eqx.field(static=True)
    rank_rtol: float = eqx.field(static=True)


def _solve_one(problem, u0, cfg: _Settings):
    """(u*, cost, status, n_steps) from one start."""
    if cfg.loss is not None or cfg.solver == "adam":
        lossf = (lambda r: 0.5 * jnp.sum(r**2)) if cfg.loss is None else cfg.loss
        res = minimise(lambda u: lossf(problem.residuals(u)), u0, optimiser=optax.adam(cfg.learning_rate),
                       steps=cfg.adam_steps, lbfgs_steps=cfg.max_steps, gtol=cfg.atol)
        status = status_where(res.converged & jnp.isfinite(res.loss), RESULTS.successful, RESULTS.not_converged)
        return res.params, res.loss, status, res.n_steps
    if cfg.adam_steps:
        u0 = minimise(lambda u: 0.5 * jnp.sum(problem.residuals(u) ** 2), u0, optimiser=optax.adam(cfg.learning_rate),
                      steps=cfg.adam_steps, lbfgs_steps=0).params
    ls = (optx.LevenbergMarquardt if cfg.solver == "lm" else optx.GaussNewton)(rtol=cfg.rtol, atol=cfg.atol)
    sol = optx.least_squares(lambda u, a: problem.residuals(u), ls, u0, max_steps=cfg.max_steps, throw=False)
    r = problem.residuals(sol.value)
    return sol.value, 0.5 * jnp.sum(r**2), _map_optx(sol.result), sol.stats["num_steps"]


class _Core(eqx.Module):
    u: jax.Array
    cost: jax.Array
    status: Any
    n_steps: jax.Array
    covariance: jax.Array  # physical, free entries
    std: jax.Array  # physical, free entries (inf where not identifiable)
    rank: jax.Array
    s2: jax.Array


def _core(problem, starts, cfg: _Settings, n_res: int):
    """Solve from every start, keep the best successful one, and its Gauss–Newton covariance."""
    U, cost, status, nsteps = jax.vmap(lambda s: _solve_one(problem, s, cfg))(starts)
    ok = (status == RESULTS.successful) & jnp.isfinite(cost)
    best = jnp.where(jnp.any(ok), jnp.argmin(jnp.where(ok, cost, jnp.inf)),
                     jnp.argmin(jnp.where(jnp.isfinite(cost), cost, jnp.inf)))
    u = U[best]
    status_b = eqx.tree_at(lambda x: x._value, RESULTS.successful, status._value[best])
    sim = problem.statuses(u)
    final = status_where(sim == RESULTS.successful, status_b, sim)  # a failed run is not a fit
    r = problem.residuals(u)
    J = jax.jacfwd(problem.residuals)(u)
    _, S, Vt = jnp.linalg.svd(J, full_matrices=False)
    keep = S > cfg.rank_rtol * S[0]
    m = u.shape[0]
    s2 = jnp.sum(r**2) / (n_res - m)
    inv_s2 = jnp.where(keep, 1.0 / jnp.where(keep, S, 1.0) ** 2, 0.0)
    cov_u = s2 * (Vt.T * inv_s2[None, :]) @ Vt
    pu, _ = problem.split(u)
    n_p = pu.shape[0]
    params = list(problem.params)
    flat_phys = lambda v: jnp.concatenate(  # noqa: E731
        [leaf.reshape(-1)[p.free] for leaf, p in zip(_physical_leaves(params, v), params)])
    D = jax.jacfwd(flat_phys)(pu)
    cov_p = D @ cov_u[:n_p, :n_p] @ D.T
    std = jnp.sqrt(jnp.clip(jnp.diag(cov_p), 0.0, None))
    # directions outside the row space of J are not identified: unbounded variance there
    null = Vt.T[:n_p] * (~keep)[None, :]
    affected = jnp.max(jnp.abs(D @ null), axis=1) > 1e-12 * jnp.maximum(jnp.max(jnp.abs(D)), 1e-300)
    std = jnp.where(affected, jnp.inf, std)
    return _Core(u, cost[best], final, nsteps[best], cov_p, std, jnp.sum(keep), s2)


_core_jit = eqx.filter_jit(_core)


@eqx.filter_jit
def _core_replicates(problem, starts, cfg, n_res, data):
    return jax.vmap(lambda d: _core(problem.with_data(d), starts, cfg, n_res))(data)


def _setup(target, records, params, fit_initial_state, restarts, restart_scale, key, solver):
    records = [records] if isinstance(records, (ForcedMotionRecord, ResponseRecord)) else list(records)
    if not records:
        raise ValueError("fit_through_simulator: records is empty")
    kinds = {type(r) for r in records}
    if len(kinds) != 1 or not kinds <= {ForcedMotionRecord, ResponseRecord}:
        raise ValueError("fit_through_simulator: records must all be ForcedMotionRecord or all ResponseRecord, "
                         f"got {sorted(k.__name__ for k in kinds)}")
    coupled = kinds == {ResponseRecord}
    if coupled and not (isinstance(target, tuple) and len(target) == 2):
        raise ValueError("fit_through_simulator: response records need target = (structure, model)")
    if fit_initial_state and not coupled:
        raise ValueError("fit_through_simulator: fit_initial_state applies to response records only")
    if solver not in ("lm", "gn", "adam"):
        raise ValueError(f"fit_through_simulator: solver must be 'lm', 'gn' or 'adam', got {solver!r}")
    if not (isinstance(restarts, int) and restarts >= 0):
        raise ValueError(f"fit_through_simulator: restarts must be an int >= 0, got {restarts!r}")
    if coupled and len({tuple(r.eta0.shape) for r in records}) != 1:
        raise ValueError("fit_through_simulator: records' eta0 shapes differ: "
                         f"{sorted({tuple(r.eta0.shape) for r in records})}")
    plist = _params(target, params)
    anonymous = [_anonymous(r) for r in records]
    groups = _groups(anonymous)
    stacked = tuple(_stack([anonymous[i] for i in g]) for g in groups)
    problem = _Problem(target, tuple(plist), tuple(tuple(g) for g in groups), stacked, fit_initial_state, len(records))
    u0 = _unconstrained0(plist)
    if fit_initial_state:
        x0 = np.stack([np.stack([np.asarray(r.eta0), np.asarray(r.eta_dot0)]) / float(np.max(np.asarray(r.sigma)))
                       for r in records])
        u0 = jnp.concatenate([u0, jnp.asarray(x0).reshape(-1)])
    n_res = sum(int(np.prod(np.shape(r.measured())[1:])) * (r.n_samples - r.discard) for r in records)
    m = int(u0.shape[0])
    if n_res <= m:
        raise ValueError(f"fit_through_simulator: {n_res} residuals for {m} free parameters; need more data")
    starts = u0[None]
    if restarts:
        key = jax.random.PRNGKey(0) if key is None else key
        starts = jnp.concatenate([starts, u0 + restart_scale * jax.random.normal(key, (restarts, m), u0.dtype)])
    return records, plist, problem, starts, n_res


def _unflatten(plist, flat_values, flat_std):
    values, std, names, i = {}, {}, [], 0
    for p in plist:
        k = p.free.size
        v = np.array(np.asarray(p.p0), dtype=float).reshape(-1)
        sd = np.zeros_like(v)
        v[p.free] = flat_values[i : i + k]
        sd[p.free] = flat_std[i : i + k]
        values[p.name], std[p.name] = v.reshape(p.shape), sd.reshape(p.shape)
        names += [(p.name, int(j)) for j in p.free]
        i += k
    return values, std, names


def fit_through_simulator(
    target,
    records: Sequence,
    params: dict,
    *,
    solver: str = "lm",
    rtol: float = 1e-8,
    atol: float = 1e-8,
    max_steps: int = 200,
    adam_steps: int = 0,
    learning_rate: float = 1e-2,
    loss: Callable | None = None,
    restarts: int = 0,
    restart_scale: float = 0.3,
    key=None,
    fit_initial_state: bool = False,
    rank_rtol: float = 1e-10,
    throw: bool = False,
) -> SimulatorFit:
    """Fit the leaves ``params`` of ``target`` to ``records`` by differentiating the simulator.

    Args:
        target: a force model (for :class:`ForcedMotionRecord`\\ s) or ``(structure, model)`` (for
            :class:`ResponseRecord`\\ s); its other leaves stay fixed.
        records: one or more records of the same kind (different lengths, speeds and sampling allowed).
        params: ``{path or where-callable: transform}``, e.g. ``{"beta": Free(), "psi_threshold":
            Bounded(0.0, 0.2), "element_damping": Positive(scale=1.0)}``.
        solver: ``"lm"`` (Levenberg–Marquardt), ``"gn"`` (Gauss–Newton), or ``"adam"`` (the optax
            first-order phase + L-BFGS of :func:`identification.fit.minimise`, also used when ``loss``
            is given).
        rtol, atol, max_steps: solver tolerances (optimistix, on the parameter and cost changes) and
            iteration cap.
        adam_steps, learning_rate: an optional optax Adam phase before the least-squares solver (or the
            first-order phase of ``"adam"``).
        loss: a scalar function of the residual vector ρ (non-least-squares fits, e.g. Huber); default
            ½‖ρ‖².
        restarts, restart_scale, key: extra vmapped starts u0 + restart_scale·N(0, 1) (unconstrained
            units); the lowest-cost successful one is kept.
        fit_initial_state: for response records, also fit each record's (eta0, eta_dot0).
        rank_rtol: relative singular-value threshold for the identifiability of the covariance.
        throw: raise ``ValueError`` if the fit does not end successfully (else the status says so).

    Returns:
        :class:`SimulatorFit`.
    """
    _check_something_to_fit(records)
    records, plist, problem, starts, n_res = _setup(target, records, params, fit_initial_state, restarts,
                                                    restart_scale, key, solver)
    cfg = _Settings(solver, float(rtol), float(atol), int(max_steps), int(adam_steps), float(learning_rate), loss,
                    float(rank_rtol))
    core = _core_jit(problem, starts, cfg, n_res)
    pu, x0 = problem.split(core.u)
    values, std, names = _unflatten(plist, np.asarray(jnp.concatenate(
        [leaf.reshape(-1)[p.free] for leaf, p in zip(_physical_leaves(plist, pu), plist)])), np.asarray(core.std))
    if throw and not bool(core.status == RESULTS.successful):
        raise ValueError(f"fit_through_simulator: fit ended with status {status_name(core.status)!r}: "
                         f"{RESULTS[core.status]}")
    init_states = None
    if x0 is not None:
        scale = np.array([float(np.max(np.asarray(r.sigma))) for r in records])[:, None, None]
        init_states = np.asarray(x0) * scale
    return SimulatorFit(_apply(target, plist, pu), values, std, np.asarray(core.covariance), names,
                        float(0.5 * np.sum(np.asarray(problem.residuals(core.u)) ** 2)), float(core.s2),
                        int(core.rank), int(core.u.shape[0]), core.status, int(core.n_steps),
                        _reports(problem, core.u, records), init_states)


class ReplicateFits(eqx.Module):
    """Fits of many replicates of the same records (noise seeds, bootstrap), one compiled vmapped call:
    ``values``/``std`` dicts name → (n_replicates, *shape); ``covariance`` (n_rep, m, m) of the free
    physical entries (``names`` order); ``status`` batched; ``n_steps`` (n_rep,)."""

    values: dict
    std: dict
    covariance: np.ndarray
    names: list
    status: Any
    n_steps: np.ndarray
    cost: np.ndarray


def fit_replicates(target, records, params, data, **kwargs) -> ReplicateFits:
    """:func:`fit_through_simulator` over replicates of the measured data, vmapped in one compiled call.

    ``data`` is a list, one entry per record, of arrays with a leading replicate axis and the record's
    measured shape (``forces`` (R, n, 3) or ``response`` (R, n, nodes, 3)); noise scales ``sigma`` stay
    those of ``records``.  For coverage studies of the intervals and parametric bootstraps.
    """
    solver = kwargs.pop("solver", "lm")
    records, plist, problem, starts, n_res = _setup(target, records, params, kwargs.pop("fit_initial_state", False),
                                                    kwargs.pop("restarts", 0), kwargs.pop("restart_scale", 0.3),
                                                    kwargs.pop("key", None), solver)
    cfg = _Settings(solver, float(kwargs.pop("rtol", 1e-8)), float(kwargs.pop("atol", 1e-8)),
                    int(kwargs.pop("max_steps", 200)), int(kwargs.pop("adam_steps", 0)),
                    float(kwargs.pop("learning_rate", 1e-2)), kwargs.pop("loss", None),
                    float(kwargs.pop("rank_rtol", 1e-10)))
    if kwargs:
        raise ValueError(f"fit_replicates: unknown options {sorted(kwargs)}")
    if len(data) != len(records):
        raise ValueError(f"fit_replicates: data has {len(data)} entries for {len(records)} records")
    n_rep = {int(np.shape(d)[0]) for d in data}
    if len(n_rep) != 1:
        raise ValueError(f"fit_replicates: replicate counts differ between records: {sorted(n_rep)}")
    for i, (d, r) in enumerate(zip(data, records)):
        expected = tuple((r.forces if isinstance(r, ForcedMotionRecord) else r.response).shape)
        if tuple(np.shape(d)[1:]) != expected:
            raise ValueError(f"fit_replicates: data[{i}] ({r.name!r}) has shape {np.shape(d)}, "
                             f"expected (R, *{expected})")
        _check_array(f"fit_replicates data[{i}] ({r.name!r})", "data", d, 2)
    grouped = tuple(jnp.stack([jnp.asarray(data[i]) for i in g], axis=1) for g in problem.groups)
    core = _core_replicates(problem, starts, cfg, n_res, grouped)
    params_list = list(plist)
    phys = jax.vmap(lambda u: jnp.concatenate(
        [leaf.reshape(-1)[p.free] for leaf, p in zip(_physical_leaves(params_list, problem.split(u)[0]), params_list)]
    ))(core.u)
    vals, stds, names = [], [], []
    for k in range(int(np.shape(phys)[0])):
        v, s, names = _unflatten(plist, np.asarray(phys[k]), np.asarray(core.std[k]))
        vals.append(v)
        stds.append(s)
    values = {n: np.stack([v[n] for v in vals]) for n in vals[0]}
    std = {n: np.stack([s[n] for s in stds]) for n in stds[0]}
    return ReplicateFits(values, std, np.asarray(core.covariance), names, core.status, np.asarray(core.n_steps),
                         np.asarray(core.cost))


def _reports(problem, u, records):
    pu, x0 = problem.split(u)
    target = _apply(problem.target, list(problem.params), pu)
    out = []
    for i, rec in enumerate(records):
        if x0 is None:
            pred, status = rec.predict(target)
        else:
            e = np.asarray(x0[i]) * float(np.max(np.asarray(rec.sigma)))
            pred, status = rec.predict(target, jnp.asarray(e[0]), jnp.asarray(e[1]))
        meas = np.asarray(rec.measured())[rec.discard :]
        res = (np.asarray(pred)[rec.discard :] - meas).reshape(meas.shape[0], -1)
        m2 = meas.reshape(meas.shape[0], -1)
        rms = np.sqrt(np.mean(res**2, axis=0))
        ss_tot = np.sum((m2 - m2.mean(axis=0)) ** 2, axis=0)
        r2 = 1 - np.sum(res**2, axis=0) / np.where(ss_tot > 0, ss_tot, np.nan)
        spec = np.fft.rfft(res - res.mean(axis=0), axis=0)
        f = np.fft.rfftfreq(res.shape[0], rec.dt)
        psd = 2 * rec.dt / res.shape[0] * np.abs(spec) ** 2
        out.append(RecordReport(rec.name, rms, r2, f, psd, str(status_name(status))))
    return out
