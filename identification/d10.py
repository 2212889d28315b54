"""D10 (Diana's hysteresis model) tests as simulator records, and back as loops for the closed form.

The two identification routes of the D10 model read the same wind-tunnel test differently:

* :mod:`identification.simulator` fits the measured *forces* (D, L, M) per unit length of a forced
  test by running :func:`jaxaero.simulate.simulate_forced` (:class:`~identification.simulator.ForcedMotionRecord`);
* :mod:`identification.loops` fits the *coefficients* C_j(ψ, ψ̇*) of the loops by its closed form
  (linear least squares in β, c_j) profiled over ψ_threshold, then refined (:func:`~identification.loops.fit_loops`).

This module builds the records of the two D10 tests (Figs. 7–9 kind) — harmonic torsional forced motion
in steady wind, θ = θm + A sin ωt (D10 §4.1), and a deck held at θm in a harmonic vertical gust of
inflow angle ψ − α0 − θm = A sin ωt (the active turbulence generator of D10 §2.2) — at the frequency
f = U/(V* B), and maps any such record back to a :class:`~identification.loops.LoopRecord` of the
*same measured samples*: with the motion and the wind known, D10 eq. 4 gives ψ, its exact rate
ψ̇* = ψ̇B/U, the relative-wind angle φ and U_T², and the coefficients follow from the measured forces by

    F_D = D cos φ + L sin φ,   F_L = −D sin φ + L cos φ,
    C_D = F_D/(½ρU_T²B),   C_L = F_L/(½ρU_T²B),   C_M = M/(½ρU_T²B²)

(the inverse of :meth:`jaxaero.forces.hysteresis.DianaHysteresis.forces`).  So both routes can be run
on identical data (noise included) and compared (``tests/test_identification_d10_simulator.py``).

Units: angles in rad, U in m/s, forces N/m and N·m/m; ``model`` supplies only the geometry of eq. 4
(B, b*, α0) and ρ — fitted parameters (β, c_j, ψ_threshold) are not read by :func:`record_loop`.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxaero.experiments import HarmonicAngleGust
from jaxaero.forces.hysteresis import DianaHysteresis
from jaxaero.motion import HarmonicMotion
from jaxaero.simulate import simulate_forced

from .loops import LoopRecord
from .simulator import ForcedMotionRecord

__all__ = ["torsional_record", "gust_record", "record_loop", "records_to_loops"]


def _check_cycles(where, n_cycles, skip_cycles, samples_per_cycle):
    for name, v, lo in (("n_cycles", n_cycles, 1), ("skip_cycles", skip_cycles, 0),
                        ("samples_per_cycle", samples_per_cycle, 8)):
        if isinstance(v, bool) or not isinstance(v, int) or v < lo:
            raise ValueError(f"{where}: {name} must be an int >= {lo}, got {v!r}")


def _frequency(where, model, U, vstar):
    for name, v in (("U", U), ("vstar", vstar)):
        if not (math.isfinite(float(v)) and float(v) > 0):
            raise ValueError(f"{where}: {name} must be a finite value > 0, got {v!r}")
    return float(U) / (float(vstar) * float(model.B))


def _record(where, model, motion, wind, f, n_cycles, skip_cycles, samples_per_cycle, components, checkpoint, name):
    """Both tests use a :class:`~jaxaero.motion.HarmonicMotion` and a :class:`HarmonicAngleGust` (of zero
    amplitude for steady wind, of zero motion amplitude for the gust test), so records of both kinds with
    the same sampling have one pytree structure and ``fit_through_simulator`` stacks them in one vmap."""
    _check_cycles(where, n_cycles, skip_cycles, samples_per_cycle)
    dt = 1.0 / (f * samples_per_cycle)
    n = (n_cycles + skip_cycles) * samples_per_cycle
    res = simulate_forced(model, motion, wind, dt=dt, n_steps=n, checkpoint=checkpoint, throw=True)
    return ForcedMotionRecord(motion, wind, res.forces, dt=dt, components=components,
                              discard=skip_cycles * samples_per_cycle, checkpoint=checkpoint, name=name)


def torsional_record(
    model: DianaHysteresis,
    *,
    U,
    vstar,
    amplitude,
    theta_mean=0.0,
    n_cycles: int = 1,
    skip_cycles: int = 1,
    samples_per_cycle: int = 200,
    components=(0, 1, 2),
    checkpoint: int | None = None,
    name: str | None = None,
) -> ForcedMotionRecord:
    """Synthetic forced torsional-motion test of ``model``: θ = θm + A sin(2πft) (rad), f = U/(V*B), in
    steady wind U (m/s); ``skip_cycles + n_cycles`` cycles of ``samples_per_cycle`` samples, the first
    ``skip_cycles`` discarded (start-up of the element memory).  Noise-free "measured" forces (N/m)."""
    where = "torsional_record"
    f = _frequency(where, model, U, vstar)
    if not math.isfinite(float(amplitude)):
        raise ValueError(f"{where}: amplitude must be finite, got {amplitude!r}")
    motion = HarmonicMotion.torsional(f, float(amplitude), float(theta_mean))
    wind = HarmonicAngleGust(U, 0.0, f)  # steady wind U, written as a gust of zero amplitude (see _record)
    name = f"torsional V*={float(vstar):g} A={math.degrees(float(amplitude)):g} deg" if name is None else name
    return _record(where, model, motion, wind, f, n_cycles, skip_cycles, samples_per_cycle, components,
                   checkpoint, name)


def gust_record(
    model: DianaHysteresis,
    *,
    U,
    vstar,
    amplitude,
    theta_mean=0.0,
    n_cycles: int = 1,
    skip_cycles: int = 1,
    samples_per_cycle: int = 200,
    components=(0, 1, 2),
    checkpoint: int | None = None,
    name: str | None = None,
) -> ForcedMotionRecord:
    """Synthetic vertical-gust test of ``model``: deck held at θm, inflow angle A sin(2πft) (rad) of a
    :class:`~jaxaero.experiments.HarmonicAngleGust` of mean speed U at f = U/(V*B); cycles as
    :func:`torsional_record`."""
    where = "gust_record"
    f = _frequency(where, model, U, vstar)
    if not (math.isfinite(float(amplitude)) and 0 <= float(amplitude) < math.pi / 2):
        raise ValueError(f"{where}: amplitude must be in [0, pi/2) rad, got {amplitude!r}")
    motion = HarmonicMotion(f, jnp.zeros(3), mean=(0.0, 0.0, float(theta_mean)))
    wind = HarmonicAngleGust(U, float(amplitude), f)
    name = f"gust V*={float(vstar):g} A={math.degrees(float(amplitude)):g} deg" if name is None else name
    return _record(where, model, motion, wind, f, n_cycles, skip_cycles, samples_per_cycle, components,
                   checkpoint, name)


def _test_frequency(record: ForcedMotionRecord) -> float:
    amp = np.asarray(getattr(record.motion, "amplitude", np.zeros(1)))
    if np.any(amp != 0):
        return float(np.asarray(record.motion.frequency_hz)[0])
    f = getattr(record.wind, "frequency_hz", None)
    if f is None:
        raise ValueError(f"record {record.name!r}: cannot tell the test frequency (no harmonic motion and the wind "
                         f"{type(record.wind).__name__} has no frequency_hz); pass vstar")
    return float(np.asarray(f))


def record_loop(record: ForcedMotionRecord, model: DianaHysteresis, *, vstar=None) -> LoopRecord:
    """The loop of ``record``'s used window (samples from ``record.discard`` on): ψ and its exact rate
    ψ̇* from the record's motion and wind by D10 eq. 4 (``model``'s geometry B, b*, α0), and the
    coefficients C_j from the record's *measured* forces (module docstring).  ``vstar`` defaults to
    U/(fB) with f the frequency of the harmonic motion, or of the gust for a still deck."""
    if not isinstance(record, ForcedMotionRecord):
        raise ValueError(f"record_loop: expected a ForcedMotionRecord, got {type(record).__name__}")
    t = jnp.arange(record.discard, record.n_samples) * record.dt
    kin = jax.vmap(record.motion.evaluate)(t)
    ws = jax.vmap(record.wind.evaluate)(t)
    psi, rate, phi, UT2 = model.angle_of_attack(kin, ws)
    U = float(np.asarray(ws.U).reshape(-1)[0])
    if vstar is None:
        vstar = U / (_test_frequency(record) * float(model.B))
    F = jnp.asarray(record.forces)[record.discard:]
    c, s = jnp.cos(phi), jnp.sin(phi)
    q = 0.5 * model.rho * UT2 * model.B
    C = jnp.stack([(F[:, 0] * c + F[:, 1] * s) / q, (-F[:, 0] * s + F[:, 1] * c) / q, F[:, 2] / (q * model.B)],
                  axis=-1)
    return LoopRecord(np.asarray(t - t[0]), np.asarray(psi), np.asarray(C), U, float(vstar), rate=np.asarray(rate))


def records_to_loops(records, model: DianaHysteresis, *, components=("D", "L", "M")):
    """:func:`record_loop` of each record, coefficient columns ``components`` (for
    :func:`identification.loops.prepare_loops`, which then needs ``components=`` the same)."""
    cols = ["DLM".index(c) for c in components]
    out = []
    for r in records:
        lp = record_loop(r, model)
        out.append(LoopRecord(lp.t, lp.psi, lp.C[:, cols], lp.U, lp.vstar, rate=lp.rate))
    return out
