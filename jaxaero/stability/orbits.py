"""Periodic orbits (limit cycles) by single shooting on the simulator's RK4 flow map, and their Floquet
multipliers.

Flow map.  φ(x0, T) integrates the coupled field (:class:`.field.VectorField`: the simulator's
right-hand side) over one period T with a fixed number N of classical RK4 steps of Δt = T/N
(:func:`jaxaero.integrate.rk4_step`, the model's discrete update after each step, as in
:func:`jaxaero.simulate.simulate`), so T is a differentiable unknown.  N is static (default
:data:`STEPS_PER_PERIOD`; RK4's phase error ∝ (ωΔt)⁴, ≈ 10⁻⁷ relative at N = 200).

Shooting.  Unknowns (x0, T), equations

    [φ(x0, T) − x0] / s = 0,        ⟨f̂_ref, (x0 − x_ref) / s⟩ = 0                (phase condition)

with s the state scales (η: 1, η̇: ω_ref, internal states: 1) and f̂_ref the unit field at a reference
point x_ref (a Poincaré section through x_ref, orthogonal to the flow), by Newton
(:func:`jaxaero._roots.newton_root`: optimistix, forward-mode Jacobian, LU).  Derivatives of the orbit
(x0, T, amplitude) with respect to U and every array of the structure and model come from the implicit
function theorem on the shooting equations (``jax.grad`` works through :func:`periodic_orbit`).

Floquet multipliers: the eigenvalues of the monodromy matrix ∂φ/∂x0 (``jax.jacfwd`` of the flow map).
For an autonomous field one of them is 1 (the flow direction; exactly so for the RK4 map up to its
backward-error terms, tested to 1e-8); the orbit is stable when every other multiplier has |μ| < 1.
Statuses (per orbit, ``vmap``-able): ``successful``; ``not_converged`` (Newton failed); ``nonfinite``;
``not_periodic`` (converged but the orbit collapsed on the equilibrium, no trivial multiplier near 1, or
a residual above tolerance); ``period_doubling`` (a real multiplier < −1: the orbit exists but has lost
stability through −1); ``diverged`` (an amplitude beyond ``divergence_limit``).

Amplitude per mode: half the peak-to-peak of η over one period (N samples, each extremum refined by the
parabola through its three neighbouring samples: error O((2π/N)⁴)); section DOFs follow from the mode
shapes (for a section model, η = (y, z, θ) in m and rad).
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Complex, Float

from .._results import RESULTS, first_failure
from .._roots import newton_root
from .field import VectorField

__all__ = ["PeriodicOrbit", "STEPS_PER_PERIOD", "flow_map", "floquet_multipliers", "half_peak_to_peak",
           "orbit_from_run", "periodic_orbit", "state_scales", "trajectory"]

#: RK4 steps per period of the flow map (static).
STEPS_PER_PERIOD = 200

#: A trivial Floquet multiplier farther than this from 1 flags the orbit ``not_periodic``.
TRIVIAL_TOLERANCE = 1e-5


def state_scales(structure, model, omega_ref):
    """The scales s of the flat state (module docstring): 1 for η and internal states, ω_ref (rad/s) for η̇."""
    n = structure.n_modes
    nx = VectorField(structure, model, 1.0).size
    s = jnp.ones(nx)
    return s.at[n:2 * n].set(jnp.asarray(omega_ref, dtype=float))


def flow_map(structure, model, U, x0, T, n_steps: int = STEPS_PER_PERIOD):
    """φ(x0, T): the flat state after time T (s) from ``x0`` in steady wind ``U`` (m/s), N RK4 steps."""
    return trajectory(structure, model, U, x0, T, n_steps)[0]


def trajectory(structure, model, U, x0, T, n_steps: int = STEPS_PER_PERIOD):
    """(x(T), states (N, n_x) at t = kT/N, k = 0 … N−1) of the flow map."""
    f = VectorField(structure, model, U)
    step = f.stepper()
    dt = T / n_steps

    def body(carry, _):
        x, k = carry
        return (step(k * dt, x, dt), k + 1), x

    (xT, _), xs = jax.lax.scan(body, (x0, jnp.zeros((), x0.dtype)), None, length=n_steps)
    return xT, xs


def floquet_multipliers(structure, model, U, x0, T, n_steps: int = STEPS_PER_PERIOD):
    """Eigenvalues (complex, sorted by decreasing modulus) of the monodromy matrix ∂φ/∂x0 at (x0, T)."""
    M = jax.jacfwd(lambda x: flow_map(structure, model, U, x, T, n_steps))(x0)
    mu = jnp.linalg.eigvals(M)
    return mu[jnp.argsort(-jnp.abs(mu))]


def half_peak_to_peak(y):
    """Half of (max − min) over one period of periodic samples ``y`` (N, ...) along axis 0, each extremum
    refined by the parabola through its neighbours (periodic wrap)."""

    def peak(z):
        k = jnp.argmax(z, axis=0)
        zp, zk, zn = (jnp.take_along_axis(jnp.roll(z, s, axis=0), k[None], axis=0)[0] for s in (1, 0, -1))
        curv = 2 * zk - zp - zn
        safe = jnp.where(curv > 0, curv, 1.0)
        return zk + jnp.where(curv > 0, (zn - zp) ** 2 / (8 * safe), 0.0)

    return 0.5 * (peak(y) + peak(-y))


class PeriodicOrbit(eqx.Module):
    """A periodic orbit at one speed (every field an array; ``vmap``-able).

    Fields: ``U`` (m/s); ``x0`` (n_x,) flat state on the orbit (η, η̇, s); ``period`` T (s);
    ``amplitude`` (n_modes,) half peak-to-peak of η over one period (units of η: m or rad for a section);
    ``multipliers`` (n_x,) Floquet multipliers (complex, decreasing modulus); ``trivial`` the multiplier
    nearest 1; ``stable`` every non-trivial |μ| < 1; ``status`` (module docstring); ``n_newton`` Newton
    steps.
    """

    U: Float[Array, ""]
    x0: Float[Array, " n"]
    period: Float[Array, ""]
    amplitude: Float[Array, " modes"]
    multipliers: Complex[Array, " n"]
    trivial: Complex[Array, ""]
    stable: Array
    status: RESULTS
    n_newton: Array


def _split_trivial(mu):
    i = jnp.argmin(jnp.abs(mu - 1.0))
    others = jnp.where(jnp.arange(mu.shape[0]) == i, 0.0, mu)
    return mu[i], others


def orbit_summary(structure, model, U, x0, T, newton_status, n_newton, *, n_steps=STEPS_PER_PERIOD,
                  divergence_limit=(50.0, 1.0), residual=None, tol=1e-6) -> PeriodicOrbit:
    """Amplitude, multipliers, stability and status of a converged (x0, T) (module docstring)."""
    n = structure.n_modes
    _, xs = trajectory(structure, model, U, x0, T, n_steps)
    amp = half_peak_to_peak(xs[:, :n])
    mu = floquet_multipliers(structure, model, U, x0, T, n_steps)
    trivial, others = _split_trivial(mu)
    stable = jnp.all(jnp.abs(others) < 1.0)
    pd = jnp.any((jnp.abs(jnp.imag(others)) <= 1e-9 * jnp.maximum(jnp.abs(others), 1.0)) & (jnp.real(others) < -1.0))
    q = jnp.einsum("nkm,sm->snk", structure.mode_shapes, xs[:, :n])
    qamp = jnp.max(jnp.abs(q), axis=0)  # (nodes, 3)
    lim = jnp.array([divergence_limit[0], divergence_limit[0], divergence_limit[1]])
    beyond = jnp.any(qamp > jnp.broadcast_to(lim, qamp.shape))
    finite = jnp.all(jnp.isfinite(x0)) & jnp.isfinite(T) & jnp.all(jnp.isfinite(mu))
    # an orbit that collapsed on the equilibrium (x0 stationary: any T solves the periodicity)
    collapsed = jnp.max(amp) <= 1e-10 * jnp.maximum(jnp.max(jnp.abs(x0[:n])), 1.0)
    bad_trivial = jnp.abs(trivial - 1.0) > TRIVIAL_TOLERANCE
    big_residual = jnp.asarray(False) if residual is None else residual > tol
    status = first_failure(
        (~finite | (newton_status == RESULTS.nonfinite), RESULTS.nonfinite),
        (newton_status != RESULTS.successful, RESULTS.not_converged),
        (beyond, RESULTS.diverged),
        (collapsed | bad_trivial | big_residual | (T <= 0), RESULTS.not_periodic),
        (pd, RESULTS.period_doubling),
    )
    return PeriodicOrbit(jnp.asarray(U, dtype=float), x0, T, amp, mu, trivial, stable, status, n_newton)


def _shooting_residual(y, args, *, n_steps):
    structure, model, U, x_ref, f_ref, s = args
    x0, T = y[:-1], y[-1]
    r = (flow_map(structure, model, U, x0, T, n_steps) - x0) / s
    phase = jnp.vdot(f_ref, (x0 - x_ref) / s)
    return jnp.concatenate([r, phase[None]])


def periodic_orbit(structure, model, U, x0, T0, *, n_steps: int = STEPS_PER_PERIOD, omega_ref=None,
                   max_steps: int = 30, rtol: float = 1e-10, atol: float = 1e-11,
                   divergence_limit=(50.0, 1.0)) -> PeriodicOrbit:
    """The periodic orbit near the guess (``x0`` flat state, ``T0`` s) at speed ``U`` (m/s) by shooting
    (module docstring).  The phase condition passes through the guess ``x0``.  ``omega_ref`` (rad/s,
    default 2π/T0) scales η̇.  Works under ``jit``/``vmap`` (one status per orbit); ``jax.grad`` of the
    amplitude or period with respect to U, the structure's or model's arrays is exact (implicit
    function theorem on the shooting equations)."""
    return _periodic_orbit(structure, model, jnp.asarray(U, dtype=float), jnp.asarray(x0, dtype=float),
                           jnp.asarray(T0, dtype=float), omega_ref, n_steps=n_steps, max_steps=max_steps,
                           rtol=rtol, atol=atol, divergence_limit=tuple(float(v) for v in divergence_limit))


@eqx.filter_jit
def _periodic_orbit(structure, model, U, x0, T0, omega_ref, *, n_steps, max_steps, rtol, atol, divergence_limit):
    x_ref = jax.lax.stop_gradient(x0)
    w = 2 * jnp.pi / jax.lax.stop_gradient(T0) if omega_ref is None else jnp.asarray(omega_ref, dtype=float)
    s = state_scales(structure, model, w)
    f_ref = VectorField(*jax.lax.stop_gradient((structure, model, U)))(x_ref) / s
    f_ref = f_ref / jnp.maximum(jnp.linalg.norm(f_ref), 1e-300)
    y0 = jnp.concatenate([x_ref, jax.lax.stop_gradient(T0)[None]])
    args = (structure, model, U, x_ref, f_ref, s)
    fn = functools.partial(_shooting_residual, n_steps=n_steps)
    sol = newton_root(fn, y0, args, rtol=rtol, atol=atol, max_steps=max_steps)
    res = jnp.max(jnp.abs(fn(jax.lax.stop_gradient(sol.value), jax.lax.stop_gradient(args))))
    return orbit_summary(structure, model, U, sol.value[:-1], sol.value[-1], sol.status, sol.n_steps,
                         n_steps=n_steps, divergence_limit=divergence_limit, residual=res, tol=1e3 * atol)


def orbit_from_run(structure, model, U, result, *, period_tolerance: float = 1e-2, n_periods: int = 6,
                   **kwargs) -> PeriodicOrbit:
    """A periodic orbit started from the end of a time-domain run (``result`` of
    :func:`jaxaero.simulate.simulate` at steady speed ``U``, saved at every step or close to it).

    The late record is tested for periodicity first: the mode with the largest late variance, its
    upward crossings of its mean over the last ``n_periods`` periods (linear interpolation in time) give
    the periods; if fewer than three crossings are found, the periods spread by more than
    ``period_tolerance`` (relative), or the state one period before the end differs from the end state
    by more than ``period_tolerance`` × the amplitude, the response is **not periodic** (a decaying
    transient, a quasi-periodic torus, a chaotic response) and the returned orbit has status
    ``not_periodic`` (x0 = the end state, period = the mean crossing interval, amplitude NaN).  Otherwise
    :func:`periodic_orbit` shoots from the end state (flat (η, η̇, s) of ``final_*``) with the estimated
    period.  Concrete inputs (host-side), one run at a time; ``kwargs`` go to :func:`periodic_orbit`.
    """
    import numpy as np
    from jax.flatten_util import ravel_pytree

    n = structure.n_modes
    t = np.asarray(result.t)
    eta = np.asarray(result.eta)
    nv = int(result.n_valid)
    t, eta = t[:nv], eta[:nv]
    x_end = ravel_pytree((result.final_eta, result.final_eta_dot, result.final_state))[0]
    x_end = jnp.asarray(x_end, dtype=float)

    def not_periodic(T):
        nx = x_end.shape[0]
        nan = jnp.full(n, jnp.nan)
        return PeriodicOrbit(jnp.asarray(U, dtype=float), x_end, jnp.asarray(T, dtype=float), nan,
                             jnp.full(nx, jnp.nan + 0j), jnp.asarray(jnp.nan + 0j), jnp.asarray(False),
                             RESULTS.not_periodic, jnp.asarray(0))

    half = eta[len(eta) // 2:]
    k = int(np.argmax(np.var(half, axis=0)))
    y = half[:, k] - half[:, k].mean()
    th = t[len(eta) // 2:]
    up = np.nonzero((y[:-1] < 0) & (y[1:] >= 0))[0]
    cross = th[up] - y[up] * (th[up + 1] - th[up]) / (y[up + 1] - y[up])
    if cross.size < 3:
        return not_periodic(np.nan)
    cross = cross[-(n_periods + 1):]
    periods = np.diff(cross)
    T = float(periods.mean())
    if np.ptp(periods) > period_tolerance * T:
        return not_periodic(T)
    dt = float(t[1] - t[0])
    j = int(round(T / dt))
    amp = 0.5 * np.ptp(y[-max(j, 1):]) if j < len(y) else 0.0
    if j >= len(eta) or amp <= 0 or np.max(np.abs(eta[-1] - eta[-1 - j])) > period_tolerance * amp * 2 + \
            abs(T / dt - j) * dt * np.max(np.abs(np.asarray(result.eta_dot)[nv - 1])):
        return not_periodic(T)
    return periodic_orbit(structure, model, U, x_end, T, **kwargs)
