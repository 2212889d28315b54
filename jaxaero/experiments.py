"""Forced-motion experiments: aerodynamic hysteresis loops (forced-motion and gust loop generators), loop
area and work per cycle — the numerical counterpart of the wind-tunnel forced-oscillation and
active-gust tests (the prescribed motions themselves are in :mod:`jaxaero.motion`).  Fitting models to
such loops is :mod:`identification.loops`.

A *loop* is the closed curve traced by a force coefficient against the instantaneous angle of attack
ψ (D10 eq. 4) — or against θ — over one steady-state cycle of a harmonic excitation (D10 Figs. 10–12,
14, 20).  The generators run :func:`jaxaero.simulate.simulate_forced` with

* :func:`torsional_loop`: harmonic torsional motion θ = θm + A sin ωt of the deck in steady wind
  (the forced-motion test, D10 §4.1);
* :func:`gust_loop`: the deck held at θm in a harmonic inflow-angle gust ψ − θm = A sin ωt
  (:class:`HarmonicAngleGust`, the active turbulence generator of D10 §2.2), or any other wind;

and return :class:`Loop` records holding ψ, ψ̇* = ψ̇B/U and the coefficients C_j = F_j/(½ρU_T²B) in
relative-wind axes as the force model defines them (moment over ½ρU_T²B²).  The frequency follows from
the reduced velocity V* = U/(fB).  :class:`MotionEquivalentGust` produces, on a fixed deck, exactly the ψ
history a moving deck sees — the test of D10's premise that loops depend on ψ only (Fig. 11).

Work and area (signs: D10 §4.1): for a closed curve (x_k, y_k), ``loop_work(x, y)`` = ∮ y dx by the
closed trapezoid rule and ``loop_area(x, y)`` the shoelace signed area (counter-clockwise positive); they
are exactly opposite, ∮ y dx = −area.  With y a force coefficient and x the angle it works through,
∮ C dθ > 0 (a clockwise loop) is energy pumped into the structure, < 0 (anticlockwise) dissipation.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._validate import check_finite, check_nonnegative, check_positive, is_concrete
from .conventions import frequency_from_reduced_velocity
from .forces.hysteresis import DianaHysteresis
from .motion import HarmonicMotion
from .simulate import simulate_forced
from .wind.deterministic import AbstractWind, SteadyWind

__all__ = [
    "Loop",
    "HarmonicAngleGust",
    "MotionEquivalentGust",
    "torsional_loop",
    "gust_loop",
    "forced_loop",
    "loop_work",
    "loop_area",
    "energy_sign",
    "time_work",
    "first_harmonic",
]


class Loop(eqx.Module):
    """One steady-state cycle (or several) of a loop, sampled uniformly in time.

    Fields: ``t`` (n,) s; ``psi`` (n,) rad; ``rate`` (n,) ψ̇* = ψ̇B/U; ``theta`` (n,) deck rotation
    (absolute, α0 + θ, rad); ``C`` (n, 3) coefficients (C_D, C_L, C_M) in relative-wind axes;
    ``forces`` (n, 3) (D, L, M) per unit length; ``U`` mean speed (m/s), ``vstar`` reduced velocity.
    """

    t: Float[Array, " n"]
    psi: Float[Array, " n"]
    rate: Float[Array, " n"]
    theta: Float[Array, " n"]
    C: Float[Array, "n 3"]
    forces: Float[Array, "n 3"]
    U: Float[Array, ""]
    vstar: Float[Array, ""]


class HarmonicAngleGust(AbstractWind):
    """Vertical gust of exactly harmonic inflow angle on a fixed deck: w = U tan(A sin(2πft + φ)).

    Fields: ``U`` (m/s), ``amplitude`` A (rad, |A| < π/2), ``frequency_hz`` f, ``phase`` φ (rad)."""

    U: Float[Array, ""]
    amplitude: Float[Array, ""]
    frequency_hz: Float[Array, ""]
    phase: Float[Array, ""]

    def __init__(self, U, amplitude, frequency_hz, phase=0.0):
        self.U = jnp.asarray(U, dtype=float)
        self.amplitude = jnp.asarray(amplitude, dtype=float)
        self.frequency_hz = jnp.asarray(frequency_hz, dtype=float)
        self.phase = jnp.asarray(phase, dtype=float)

    def __check_init__(self):
        where = "HarmonicAngleGust."
        check_positive("U", self.U, where)
        check_positive("frequency_hz", self.frequency_hz, where)
        check_finite("phase", self.phase, where)
        check_nonnegative("amplitude", self.amplitude, where)
        a = np.asarray(self.amplitude) if is_concrete(self.amplitude) else None
        if a is not None and np.any(a >= np.pi / 2):
            raise ValueError(f"{where}amplitude must be < pi/2 rad, got {a!r}")

    def components(self, t):
        w = self.U * jnp.tan(self.amplitude * jnp.sin(2 * jnp.pi * self.frequency_hz * t + self.phase))
        z = jnp.zeros_like(w)
        return self.U, z, z, w


class MotionEquivalentGust(AbstractWind):
    """Vertical gust that gives a deck held at θ = ``motion.mean[2]`` the same ψ history (D10 eq. 4)
    that ``motion`` gives in steady wind ``U``:  w = U tan(θ(t) − θm + atan((b*θ̇ − ż)/(U − ẏ))).

    Fields: ``U`` (m/s), ``motion`` (any motion with ``evaluate(t) -> Kinematics``), ``b_star`` (m)."""

    U: Float[Array, ""]
    motion: HarmonicMotion
    b_star: Float[Array, ""]

    def __init__(self, U, motion, b_star):
        self.U = jnp.asarray(U, dtype=float)
        self.motion = motion
        self.b_star = jnp.asarray(b_star, dtype=float)

    def __check_init__(self):
        check_positive("U", self.U, "MotionEquivalentGust.")
        check_positive("b_star", self.b_star, "MotionEquivalentGust.")

    def components(self, t):
        k = self.motion.evaluate(t)
        ang = k.q[2] - self.motion.mean[2] + jnp.arctan2(self.b_star * k.qdot[2] - k.qdot[1], self.U - k.qdot[0])
        w = self.U * jnp.tan(ang)
        z = jnp.zeros_like(w)
        return self.U, z, z, w


def _check_loop_args(U, vstar, n_cycles, skip_cycles, samples_per_cycle):
    check_positive("U", U, "loop: ")
    check_positive("vstar", vstar, "loop: ")
    counts = (("n_cycles", n_cycles, 1), ("skip_cycles", skip_cycles, 0), ("samples_per_cycle", samples_per_cycle, 8))
    for name, v, lo in counts:
        if not isinstance(v, int) or v < lo:
            raise ValueError(f"loop: {name} must be an int >= {lo}, got {v!r}")


def forced_loop(
    model: DianaHysteresis,
    motion,
    wind: AbstractWind,
    *,
    U,
    vstar,
    n_cycles: int = 1,
    skip_cycles: int = 1,
    samples_per_cycle: int = 200,
) -> Loop:
    """Run ``simulate_forced`` for ``skip_cycles + n_cycles`` cycles of the frequency f = U/(V* B) and
    return the last ``n_cycles`` as a :class:`Loop` (ψ and ψ̇* recomputed exactly at the saved times
    from the motion's analytic kinematics and the wind's exact rates, which every wind sample carries)."""
    _check_loop_args(U, vstar, n_cycles, skip_cycles, samples_per_cycle)
    f = frequency_from_reduced_velocity(float(vstar), float(U), float(model.B))  # f = U / (V* B)
    dt = 1.0 / (f * samples_per_cycle)
    return _forced_loop(
        model, motion, wind, jnp.asarray(U, dtype=float), jnp.asarray(vstar, dtype=float), dt,
        (n_cycles + skip_cycles) * samples_per_cycle, skip_cycles * samples_per_cycle,
    )


@eqx.filter_jit
def _forced_loop(model, motion, rw, U, vstar, dt, n_total, n_skip):
    res = simulate_forced(model, motion, rw, dt=dt, n_steps=n_total)
    t = res.t[n_skip:]
    kin = jax.vmap(motion.evaluate)(t)
    ws = jax.vmap(rw.evaluate)(t)
    psi, rate, phi, UT2 = model.angle_of_attack(kin, ws)
    F = res.forces[n_skip:]
    c, s = jnp.cos(phi), jnp.sin(phi)
    FD = F[:, 0] * c + F[:, 1] * s  # back to relative-wind axes
    FL = -F[:, 0] * s + F[:, 1] * c
    q = 0.5 * model.rho * UT2 * model.B
    C = jnp.stack([FD / q, FL / q, F[:, 2] / (q * model.B)], axis=-1)
    theta = model.alpha0 + kin.q[:, 2]
    return Loop(t, psi, rate, theta, C, F, U, vstar)


def torsional_loop(
    model: DianaHysteresis,
    *,
    U,
    vstar,
    amplitude,
    theta_mean=0.0,
    n_cycles: int = 1,
    skip_cycles: int = 1,
    samples_per_cycle: int = 200,
) -> Loop:
    """Loop of harmonic torsional forced motion θ = θm + A sin ωt (rad) in steady wind U at V*."""
    check_finite("amplitude", amplitude, "torsional_loop: ")
    f = frequency_from_reduced_velocity(float(vstar), float(U), float(model.B))  # f = U / (V* B)
    motion = HarmonicMotion.torsional(f, amplitude, theta_mean)
    return forced_loop(
        model, motion, SteadyWind(U), U=U, vstar=vstar, n_cycles=n_cycles, skip_cycles=skip_cycles,
        samples_per_cycle=samples_per_cycle,
    )


def gust_loop(
    model: DianaHysteresis,
    *,
    U,
    vstar,
    amplitude,
    theta_mean=0.0,
    n_cycles: int = 1,
    skip_cycles: int = 1,
    samples_per_cycle: int = 200,
    wind: AbstractWind | None = None,
) -> Loop:
    """Loop of a deck held at θm in a harmonic vertical gust of inflow-angle amplitude ``amplitude``
    (rad; :class:`HarmonicAngleGust`, so ψ − α0 − θm = A sin ωt exactly), or in ``wind`` if given."""
    f = frequency_from_reduced_velocity(float(vstar), float(U), float(model.B))  # f = U / (V* B)
    if wind is None:
        wind = HarmonicAngleGust(U, amplitude, f)
    motion = HarmonicMotion(f, jnp.zeros(3), mean=(0.0, 0.0, theta_mean))
    return forced_loop(
        model, motion, wind, U=U, vstar=vstar, n_cycles=n_cycles, skip_cycles=skip_cycles,
        samples_per_cycle=samples_per_cycle,
    )


# ----------------------------------------------------------------------------------------------------
# Work and area
# ----------------------------------------------------------------------------------------------------


def loop_work(x, y):
    """∮ y dx over the closed curve (x_k, y_k), k = 0…n−1 (the last point joins the first): closed
    trapezoid rule Σ ½(y_k + y_{k+1})(x_{k+1} − x_k).  Accepts leading batch dimensions (…, n)."""
    x = jnp.asarray(x)
    y = jnp.asarray(y)
    x1, y1 = jnp.roll(x, -1, axis=-1), jnp.roll(y, -1, axis=-1)
    return 0.5 * jnp.sum((y + y1) * (x1 - x), axis=-1)


def loop_area(x, y):
    """Signed (shoelace) area of the closed polygon (x_k, y_k): positive when counter-clockwise."""
    x = jnp.asarray(x)
    y = jnp.asarray(y)
    x1, y1 = jnp.roll(x, -1, axis=-1), jnp.roll(y, -1, axis=-1)
    return 0.5 * jnp.sum(x * y1 - x1 * y, axis=-1)


def energy_sign(x, y):
    """+1 where ∮ y dx > 0 (clockwise loop: energy pumped in, D10 '+' circles), −1 (dissipation), 0."""
    return jnp.sign(loop_work(x, y))


def time_work(t, y, xdot):
    """∫ y ẋ dt over a uniformly sampled whole number of periods (rectangle rule, which is spectrally
    accurate for periodic integrands): the work ∮ y dx computed in time."""
    t = jnp.asarray(t)
    dt = t[1] - t[0]
    return jnp.sum(jnp.asarray(y) * jnp.asarray(xdot), axis=-1) * dt


def first_harmonic(t, y, frequency_hz):
    """(mean, a_sin, a_cos) of y ≈ mean + a_sin sin ωt + a_cos cos ωt over whole periods (Fourier
    projection, exact for uniformly sampled whole periods)."""
    t = jnp.asarray(t)
    y = jnp.asarray(y)
    w = 2 * jnp.pi * frequency_hz * t
    return jnp.mean(y, axis=-1), 2 * jnp.mean(y * jnp.sin(w), axis=-1), 2 * jnp.mean(y * jnp.cos(w), axis=-1)
