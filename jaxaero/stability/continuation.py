"""Limit-cycle branches by pseudo-arclength continuation in U from a Hopf point, through folds.

Unknowns Z = (x0 / (a s), T / T_H, U / U_H) (scaled: ``a`` the amplitude scale, s the state scales of
:func:`.orbits.state_scales`, T_H = 2π/ω_H and U_H the Hopf period and speed).  Each point solves

    [φ(x0, T; U) − x0] / s = 0                  (periodicity, RK4 flow map of :mod:`.orbits`)
    ⟨f̂(x_p), (x0 − x_p) / s⟩ = 0                (phase: Poincaré section through the predicted point)
    ⟨τ, Z − Z_p⟩ = 0                             (pseudo-arclength: Z_p = Z_k + Δs τ, τ the secant)

by Newton (:func:`jaxaero._roots.newton_root`).  The first point starts from the Hopf point itself,
x0 = x_H + ε a Re v (v the critical eigenvector of :func:`.hopf.hopf_speed`, ε = Δs), with τ along Re v:
the branch leaves the equilibrium along the critical mode at constant U to first order.  The step adapts
(halved on failure down to ``ds_min``, grown by 1.5 after an easy corrector), so folds (turning points
in U) are passed without special treatment; a fold speed is the extremum of the quadratic U(A) through
the three points around a turn of U.

Criticality: the Hopf crossing goes from stable (U < U_H) to unstable; if the branch starts towards
U > U_H it is *supercritical* (a small stable cycle grows continuously from U_H); towards U < U_H it is
*subcritical*: the small cycle is unstable and exists below U_H, down to a fold where it meets the stable
large-amplitude cycle.  Below the fold no limit cycle exists, so for a subcritical case **the fold speed,
not the Hopf speed, is the engineer's critical speed**: between them a large enough disturbance
(:mod:`.triggering`) drives the deck onto the large cycle.
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._results import RESULTS, status_name
from .._roots import newton_root
from .field import VectorField
from .hopf import HopfPoint
from .orbits import STEPS_PER_PERIOD, flow_map, orbit_summary, state_scales

__all__ = ["Branch", "continue_branch", "continue_orbit", "fold_speed", "fold_speeds"]


class Branch(eqx.Module):
    """A limit-cycle branch (NumPy arrays, one entry per point, in continuation order).

    Fields: ``U`` (P,) m/s; ``amplitude`` (P, n_modes) half peak-to-peak of η (units of η); ``period``
    (P,) s; ``stable`` (P,) bool; ``status`` (P,) status names (``"successful"``, ``"not_converged"``,
    ``"diverged"``, ``"not_periodic"``, ``"period_doubling"``, …); ``multipliers`` (P, n_x) Floquet
    multipliers; ``x0`` (P, n_x) flat states on the orbits; ``hopf_speed``/``hopf_omega`` of the Hopf
    point the branch starts from; ``fold_speeds`` (speeds of the turning points, m/s); ``criticality``
    ``"supercritical"``, ``"subcritical"`` or ``"unknown"``; ``stop`` why the continuation ended.
    """

    U: np.ndarray
    amplitude: np.ndarray
    period: np.ndarray
    stable: np.ndarray
    status: np.ndarray
    multipliers: np.ndarray
    x0: np.ndarray
    hopf_speed: float
    hopf_omega: float
    fold_speeds: tuple
    criticality: str
    stop: str
    fold_points: tuple = ()  # (Z at the refined fold, index of the pinned component) per fold
    scale: np.ndarray | None = None  # the state scales a·s of Z (module docstring)
    settings: dict = eqx.field(static=True, default_factory=dict)  # n_steps, tolerances of the corrector

    @property
    def fold_speed(self) -> float:
        """The lowest fold speed (m/s), NaN if the branch has no fold."""
        return float(min(self.fold_speeds)) if self.fold_speeds else float("nan")

    @property
    def critical_speed(self) -> float:
        """The engineer's critical speed: the fold speed of a subcritical branch, else the Hopf speed."""
        if self.criticality == "subcritical" and self.fold_speeds:  # (NaN Hopf speed: branch from an orbit)
            return min(self.fold_speed, self.hopf_speed)
        return self.hopf_speed

    @property
    def ok(self) -> np.ndarray:
        return self.status == "successful"


def _residual(z, args, *, n_steps):
    structure, model, scale, TH, UH, x_p, f_p, tau, z_p = args
    nx = x_p.shape[0]
    x0, T, U = z[:nx] * scale, z[nx] * TH, z[nx + 1] * UH
    r = (flow_map(structure, model, U, x0, T, n_steps) - x0) / scale
    phase = jnp.vdot(f_p, (x0 - x_p) / scale)
    arc = jnp.vdot(tau, z - z_p)
    return jnp.concatenate([r, phase[None], arc[None]])


def _corrector(structure, model, scale, TH, UH, z_p, tau, **kw):
    """One corrector solve from the predicted point ``z_p`` (T and U scales as arrays: one compilation
    serves every branch of the same shapes)."""
    return _corrector_jit(structure, model, scale, jnp.asarray(TH, dtype=float), jnp.asarray(UH, dtype=float), z_p,
                          tau, **kw)


@eqx.filter_jit
def _corrector_jit(structure, model, scale, TH, UH, z_p, tau, *, n_steps, max_steps, rtol, atol, divergence_limit):
    nx = z_p.shape[0] - 2
    x_p, U_p = z_p[:nx] * scale, z_p[nx + 1] * UH
    f_p = VectorField(structure, model, U_p)(x_p) / scale
    f_p = f_p / jnp.maximum(jnp.linalg.norm(f_p), 1e-300)
    args = (structure, model, scale, TH, UH, x_p, f_p, tau, z_p)
    fn = functools.partial(_residual, n_steps=n_steps)
    sol = newton_root(fn, z_p, args, rtol=rtol, atol=atol, max_steps=max_steps)
    z = sol.value
    res = jnp.max(jnp.abs(fn(z, args)))
    orbit = orbit_summary(structure, model, z[nx + 1] * UH, z[:nx] * scale, z[nx] * TH, sol.status, sol.n_steps,
                          n_steps=n_steps, divergence_limit=divergence_limit, residual=res, tol=1e3 * atol)
    return z, orbit


def fold_speeds(U, amplitude) -> list[float]:
    """Speeds of the turning points of a branch (U (P,), a scalar amplitude measure (P,)): where the
    increments of U change sign, the extremum of the quadratic U(A) through the three points around it
    (the point itself if the quadratic is degenerate)."""
    U, A = np.asarray(U, float), np.asarray(amplitude, float)
    out = []
    dU = np.diff(U)
    for k in range(1, len(U) - 1):
        if dU[k - 1] * dU[k] < 0:
            a, u = A[k - 1:k + 2], U[k - 1:k + 2]
            try:
                c = np.polyfit(a, u, 2)
                ext = c[2] - c[1] ** 2 / (4 * c[0]) if c[0] != 0 else u[1]
                out.append(float(ext) if np.isfinite(ext) and abs(ext - u[1]) < 2 * np.ptp(u) + 1e-12 else float(u[1]))
            except (np.linalg.LinAlgError, ValueError):
                out.append(float(u[1]))
    return out


def continue_branch(structure, model, hopf: HopfPoint, *, n_points: int = 40, ds: float = 0.05,
                    ds_min: float = 1e-4, ds_max: float = 0.25, amplitude_scale=0.05, U_range=None,
                    amplitude_max=None, n_steps: int = STEPS_PER_PERIOD, max_steps: int = 12,
                    rtol: float = 1e-10, atol: float = 1e-10,
                    divergence_limit=(50.0, 1.0), refine_folds: bool = True) -> Branch:
    """The limit-cycle branch from the Hopf point ``hopf`` (:func:`.hopf.hopf_speed`; module docstring).

    ``n_points`` orbits at most; ``ds`` the first arclength step (scaled units; the first orbit has
    amplitude ≈ ds × ``amplitude_scale`` along the critical mode), adapted within [ds_min, ds_max];
    ``amplitude_scale`` (units of η; scalar or per mode) the size at which amplitudes count as one in
    the arclength metric; the continuation stops outside ``U_range`` (m/s, default 0.5–2 U_H), past
    ``amplitude_max`` (units of η, default 20 × amplitude_scale), at a point that fails
    (``not_converged`` at ds_min) or that ``diverged``/is ``not_periodic``.  Host-side loop over a
    compiled corrector (one compilation per branch).  ``refine_folds``: each turning point of U is
    refined (:func:`_refine_fold`: U as a function of the orbit's largest state component, its
    extremum by successive parabolas, each evaluation a shooting solve).
    """
    if not bool(hopf.status == RESULTS.successful):
        raise ValueError(f"continue_branch: the Hopf point has status {status_name(hopf.status)!r}; "
                         "no branch to follow")
    n = structure.n_modes
    nx = hopf.x.shape[0]
    UH, wH = float(hopf.U), float(hopf.omega)
    TH = 2 * np.pi / wH
    a = jnp.broadcast_to(jnp.asarray(amplitude_scale, dtype=float), (n,))
    if not bool(jnp.all(a > 0)):
        raise ValueError(f"continue_branch: amplitude_scale must be > 0 (units of eta), got {amplitude_scale!r}")
    s = state_scales(structure, model, wH)
    scale = s * jnp.concatenate([a, a, jnp.ones(nx - 2 * n)])
    lo, hi = (0.5 * UH, 2.0 * UH) if U_range is None else (float(U_range[0]), float(U_range[1]))
    amp_max = 20 * np.asarray(a) if amplitude_max is None else np.broadcast_to(np.asarray(amplitude_max, float), (n,))
    kw = dict(n_steps=n_steps, max_steps=max_steps, rtol=rtol, atol=atol,
              divergence_limit=tuple(float(v) for v in divergence_limit))

    zH = jnp.concatenate([hopf.x / scale, jnp.array([1.0, 1.0])])
    v = jnp.real(hopf.mode) / scale
    tau = jnp.concatenate([v / jnp.linalg.norm(v), jnp.zeros(2)])
    return _trace(structure, model, zH, tau, scale, TH, UH, a, (lo, hi), amp_max, kw, n_points=n_points, ds=ds,
                  ds_min=ds_min, ds_max=ds_max, refine_folds=refine_folds, hopf=(UH, wH))


def continue_orbit(structure, model, orbit, *, direction: int = 1, n_points: int = 40, ds: float = 0.05,
                   ds_min: float = 1e-4, ds_max: float = 0.25, amplitude_scale=0.05, U_range=None,
                   amplitude_max=None, n_steps: int = STEPS_PER_PERIOD, max_steps: int = 12,
                   rtol: float = 1e-10, atol: float = 1e-10, divergence_limit=(50.0, 1.0),
                   refine_folds: bool = True) -> Branch:
    """The limit-cycle branch through a known orbit (a :class:`.orbits.PeriodicOrbit`, e.g. from
    :func:`.orbits.orbit_from_run` of a time-domain run): cycles that are not born at a Hopf point
    (amplitude-driven instabilities).  The first step changes U alone (``direction`` +1: up, −1: down),
    then pseudo-arclength as in :func:`continue_branch` (same arguments; U and T are scaled by the orbit's;
    default ``U_range`` 0.5–2 × its U).  ``hopf_speed`` of the result is NaN and ``criticality``
    ``"unknown"``; folds are found and refined the same way."""
    if not bool(orbit.status == RESULTS.successful):
        raise ValueError(f"continue_orbit: the orbit has status {status_name(orbit.status)!r}; nothing to follow")
    if direction not in (1, -1):
        raise ValueError(f"continue_orbit: direction must be +1 or -1, got {direction!r}")
    n = structure.n_modes
    nx = orbit.x0.shape[0]
    U0, T0 = float(orbit.U), float(orbit.period)
    a = jnp.broadcast_to(jnp.asarray(amplitude_scale, dtype=float), (n,))
    if not bool(jnp.all(a > 0)):
        raise ValueError(f"continue_orbit: amplitude_scale must be > 0 (units of eta), got {amplitude_scale!r}")
    scale = state_scales(structure, model, 2 * np.pi / T0) * jnp.concatenate([a, a, jnp.ones(nx - 2 * n)])
    lo, hi = (0.5 * U0, 2.0 * U0) if U_range is None else (float(U_range[0]), float(U_range[1]))
    amp_max = 20 * np.asarray(a) if amplitude_max is None else np.broadcast_to(np.asarray(amplitude_max, float), (n,))
    kw = dict(n_steps=n_steps, max_steps=max_steps, rtol=rtol, atol=atol,
              divergence_limit=tuple(float(v) for v in divergence_limit))
    z0 = jnp.concatenate([orbit.x0 / scale, jnp.array([1.0, 1.0])])
    tau = jnp.zeros(nx + 2).at[nx + 1].set(float(direction))
    return _trace(structure, model, z0, tau, scale, T0, U0, a, (lo, hi), amp_max, kw, n_points=n_points, ds=ds,
                  ds_min=ds_min, ds_max=ds_max, refine_folds=refine_folds, hopf=None)


def _trace(structure, model, z_start, tau, scale, TH, UH, a, U_range, amp_max, kw, *, n_points, ds, ds_min, ds_max,
           refine_folds, hopf):
    """The continuation loop shared by :func:`continue_branch` and :func:`continue_orbit` (module
    docstring); ``hopf`` = (U_H, ω_H) or None."""
    n = structure.n_modes
    nx = z_start.shape[0] - 2
    lo, hi = U_range
    z_prev, z_cur = None, z_start
    pts = []
    step = float(ds)
    stop = "n_points"
    while len(pts) < n_points:
        z_p = z_cur + step * tau
        z, orb = _corrector(structure, model, scale, TH, UH, z_p, tau, **kw)
        name = status_name(orb.status)
        moved = float(jnp.linalg.norm(z - z_cur))
        if name in ("not_converged", "nonfinite", "not_periodic") or moved < 0.1 * step:
            if step / 2 >= ds_min:
                step /= 2
                continue
            pts.append((z, orb, name if name != "successful" else "not_converged"))
            stop = f"corrector failed at ds = {step:.3g} ({pts[-1][2]})"
            break
        pts.append((z, orb, name))
        if name == "diverged":
            stop = "amplitude beyond the divergence limit"
            break
        U = float(z[nx + 1]) * UH
        if not lo <= U <= hi:
            stop = f"U left the range [{lo:.4g}, {hi:.4g}] m/s"
            break
        if np.any(np.asarray(orb.amplitude) > amp_max):
            stop = "amplitude above amplitude_max"
            break
        z_prev, z_cur = z_cur, z
        d = z_cur - z_prev
        tau = d / jnp.linalg.norm(d)
        if int(orb.n_newton) <= 4:
            step = min(1.5 * step, ds_max)
    Us = np.array([float(z[nx + 1]) * UH for z, _, _ in pts])
    amps = np.array([np.asarray(o.amplitude) for _, o, _ in pts]).reshape(len(pts), n)
    rel = np.max(amps / np.asarray(a)[None, :], axis=1) if len(pts) else np.zeros(0)
    folds = fold_speeds(Us, rel)
    fold_points = ()
    if refine_folds:
        refined = [_refine_fold(structure, model, scale, TH, UH, [z for z, _, _ in pts], Us, k, kw)
                   for k in range(1, len(Us) - 1) if (Us[k] - Us[k - 1]) * (Us[k + 1] - Us[k]) < 0]
        if refined:
            folds = [u for u, _ in refined]
            fold_points = tuple(fp for _, fp in refined)
    if hopf is not None and len(pts) and pts[0][2] == "successful":
        crit = "supercritical" if Us[0] > UH else "subcritical"
    else:
        crit = "unknown"
    UHb, wHb = hopf if hopf is not None else (float("nan"), float("nan"))
    return Branch(
        U=Us, amplitude=amps, period=np.array([float(o.period) for _, o, _ in pts]),
        stable=np.array([bool(o.stable) for _, o, _ in pts], dtype=bool), status=np.array([nm for *_, nm in pts]),
        multipliers=np.array([np.asarray(o.multipliers) for _, o, _ in pts]).reshape(len(pts), nx),
        x0=np.array([np.asarray(o.x0) for _, o, _ in pts]).reshape(len(pts), nx),
        hopf_speed=UHb, hopf_omega=wHb, fold_speeds=tuple(folds), criticality=crit, stop=stop,
        fold_points=fold_points, scale=np.asarray(scale), settings=dict(kw, TH=TH, UH=UH),
    )


def _refine_fold(structure, model, scale, TH, UH, zs, Us, k, kw, n_iter: int = 6):
    """The fold speed near the turn at point ``k``: the orbits are parametrised by p, the component of Z
    that moved most between the neighbours of the turn (the corrector's arclength equation with τ = e_p
    pins it), U(p) is evaluated by shooting and its extremum found by successive parabolas through the
    three best points.  Falls back to the parabola through the branch points if a solve fails."""
    z0, z1, z2 = zs[k - 1], zs[k], zs[k + 1]
    nx = z1.shape[0] - 2
    i = int(jnp.argmax(jnp.abs(z2[:nx] - z0[:nx])))
    e = jnp.zeros_like(z1).at[i].set(1.0)
    P = [float(z0[i]), float(z1[i]), float(z2[i])]
    V = [float(Us[k - 1]), float(Us[k]), float(Us[k + 1])]
    Z = [z0, z1, z2]
    sign = 1.0 if V[1] > V[0] else -1.0  # +1: a maximum of U, -1: a minimum
    for _ in range(n_iter):
        c = np.polyfit(P, V, 2)
        if c[0] == 0 or not np.isfinite(c).all():
            break
        p_star = -c[1] / (2 * c[0])
        if not min(P) - np.ptp(P) <= p_star <= max(P) + np.ptp(P):
            break
        j = int(np.argmin(np.abs(np.array(P) - p_star)))
        z_p = Z[j].at[i].set(p_star)
        z, orb = _corrector(structure, model, scale, TH, UH, z_p, e, **kw)
        if status_name(orb.status) != "successful":
            break
        u = float(z[nx + 1]) * UH
        worst = int(np.argmin(sign * np.array(V)))  # drop the point farthest from the extremum
        P[worst], V[worst], Z[worst] = p_star, u, z
        if np.ptp(P) < 1e-10 * max(1.0, max(abs(x) for x in P)):
            break
    j = int(np.argmax(sign * np.array(V)))
    return float(V[j]), (np.asarray(Z[j]), i)


def fold_speed(structure, model, branch: Branch, which: int = 0):
    """The fold speed (m/s) of fold ``which`` of ``branch`` as a differentiable function of the structure's
    and the model's arrays.  At a fold U(p) is extremal in the branch parameter p (the pinned component
    of :func:`_refine_fold`), so dU_fold/dθ = ∂U/∂θ at fixed p (the envelope theorem): the orbit at the
    refined fold is solved again by Newton with p held, and its U carries implicit-function derivatives
    (``jax.grad`` works; the value equals ``branch.fold_speeds[which]``)."""
    if not branch.fold_points:
        raise ValueError("fold_speed: the branch has no refined fold (subcritical branch with refine_folds=True)")
    z, i = branch.fold_points[which]
    kw = dict(branch.settings)
    TH, UH = kw.pop("TH"), kw.pop("UH")
    kw.pop("divergence_limit", None)
    e = jnp.zeros(z.shape[0]).at[i].set(1.0)
    return _fold_solve(structure, model, jnp.asarray(branch.scale), jnp.asarray(TH, dtype=float),
                       jnp.asarray(UH, dtype=float), jnp.asarray(z), e, **kw)


@functools.partial(eqx.filter_jit)
def _fold_solve(structure, model, scale, TH, UH, z_p, e, *, n_steps, max_steps, rtol, atol):
    nx = z_p.shape[0] - 2
    ng = jax.lax.stop_gradient((structure, model))
    x_p = z_p[:nx] * scale
    f_p = VectorField(ng[0], ng[1], z_p[nx + 1] * UH)(x_p) / scale
    f_p = f_p / jnp.maximum(jnp.linalg.norm(f_p), 1e-300)
    args = (structure, model, scale, TH, UH, x_p, f_p, e, z_p)
    fn = functools.partial(_residual, n_steps=n_steps)
    sol = newton_root(fn, z_p, args, rtol=rtol, atol=atol, max_steps=max_steps)
    return sol.value[nx + 1] * UH
