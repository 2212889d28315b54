"""The flutter point and the static divergence speed as differentiable roots.

Flutter speed (:func:`flutter_speed`): a velocity sweep (the system's ``seeding_sweep``: eigenvalues
tracked by eigenvector continuity, or p-k / CMBM branches) brackets the first zero crossing of a mode's
damping; then U_cr, ω_cr and the complex flutter mode v are the root of the bordered system

    E(U, ω) v = 0,    cᴴ v = 1          (c = seed mode; 2n + 2 real equations, 2n + 2 real unknowns)

solved by ``optimistix.root_find`` (Newton, LU) with ``optimistix.ImplicitAdjoint``
(:func:`jaxaero._roots.newton_root`).  E is the system's ``impedance``: (A(U) − iωI)/ω_ref for
state-space systems, [−ω²M + iωC + K_s − Q_modal(U, ω)]/diag(K_s) with flutter derivatives.  Derivatives
of U_cr come from the implicit function theorem, dy/dθ = −(∂r/∂y)⁻¹ ∂r/∂θ at the root, written in
differentiable operations of the root, so **second derivatives are exact too** (Hessian–vector products
are tested against finite differences of the gradient); nothing differentiates through the sweep or the
Newton iterations.  ``jax.grad``/``jax.hessian`` work with respect to every array in the system (masses,
frequencies, damping ratios, mode-shape entries, FD table values, static-coefficient slopes, RFA
matrices …); ``jax.vmap`` over a batch of systems works and a failed design gets its own status without
breaking the batch.

Outcomes (``FlutterResult.status``, items of :class:`jaxaero._results.RESULTS`):

* ``successful`` — flutter: an oscillatory mode loses damping first;
* ``unstable_at_u_min`` — a root already grows at the first speed of the sweep (``U_min``): no damping
  crossing can be bracketed and no flutter speed exists (``U_cr`` = NaN).  Produced by a non-physical
  structure (negative damping ratio, a damping matrix that is not positive semi-definite — refused at
  construction when concrete, so this status is how a traced one inside ``vmap``/``grad`` is reported) or
  by a ``U_min`` above the instability;
* ``static_divergence`` — a static divergence (``U_divergence``) comes first;
* ``no_instability`` — nothing below ``U_max`` (``U_cr`` = NaN);
* ``not_converged`` — the root finder failed (``throw=False``: reported, never raised inside ``jit``);
* ``nonfinite`` — NaN/inf in the system (e.g. NaN flutter derivatives or a singular mass matrix inside
  ``vmap``);
* ``k_out_of_range`` — flutter found, but K_cr lies outside a flutter-derivative table (the table is read
  with held end values; :mod:`.systems`).

Float64 is required (tests, CLI and notebooks enable x64; this module does not flip the config).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from .._results import RESULTS, first_failure, maybe_throw, status_message
from .._roots import newton_root
from .._validate import check_float64, concrete_or_none, fmt_value, traced_violations_as_nan
from ..structure import AbstractStructure
from .sweeps import first_crossing, unstable_at_first_speed
from .systems import AbstractFlutterSystem

__all__ = ["DivergenceResult", "FlutterResult", "divergence_speed", "flutter_speed", "torsional_participation"]


class FlutterResult(eqx.Module):
    """Outcome of a flutter analysis (every field an array, so results ``vmap``).

    Fields:
        U_cr: flutter speed (m/s); NaN unless a flutter crossing exists below U_max.
        omega_cr: flutter circular frequency (rad/s); f_cr = omega_cr/2π (Hz); K_cr = B ω_cr/U_cr.
        mode: complex flutter mode in modal coordinates (n_modes,), normalised to unit norm with its largest
            entry real.
        branch: index of the sweep branch that goes unstable (p-k: the structural mode it started from).
        U_divergence: static divergence speed (m/s), NaN if none below U_max.
        status: a :class:`~jaxaero._results.RESULTS` item (module docstring): successful (flutter),
            unstable_at_u_min, static_divergence, no_instability, not_converged, nonfinite or
            k_out_of_range.
        B: chord (for K_cr).
    """

    U_cr: Array
    omega_cr: Array
    mode: Array
    branch: Array
    U_divergence: Array
    status: RESULTS
    B: Array

    @property
    def f_cr(self):
        """Flutter frequency (Hz)."""
        return self.omega_cr / (2 * jnp.pi)

    @property
    def K_cr(self):
        """Reduced flutter frequency B ω_cr / U_cr."""
        return self.B * self.omega_cr / self.U_cr

    @property
    def ok(self):
        """Flutter found (also when K_cr left the FD table)."""
        return (self.status == RESULTS.successful) | (self.status == RESULTS.k_out_of_range)

    def message(self) -> str:
        """Human-readable status (concrete, unbatched results)."""
        return status_message(self.status)


class DivergenceResult(eqx.Module):
    """Static divergence speed ``U_divergence`` (m/s; NaN if none below U_max) and ``status``
    (successful, no_instability, not_converged or nonfinite)."""

    U_divergence: Array
    status: RESULTS

    def message(self) -> str:
        return status_message(self.status)


def torsional_participation(structure: AbstractStructure, result: FlutterResult):
    """Share of |mode|² of the flutter mode in torsion-dominated modes (|θ|·B larger than |y|, |z| at the
    node of largest motion): ≈ 1 for torsional (single-mode) flutter, clearly below 1 for coupled flutter."""
    mode, B = result.mode, result.B
    phi = structure.mode_shapes  # (nodes, 3, m)
    scale = jnp.stack([1.0, 1.0, B])
    amp = jnp.max(jnp.abs(phi) * scale[None, :, None], axis=0)  # (3, m)
    torsional = (amp[2] > amp[0]) & (amp[2] > amp[1])
    w = jnp.abs(mode) ** 2
    return jnp.sum(jnp.where(torsional, w, 0.0)) / jnp.sum(w)


# ----------------------------------------------------------------------------------------------------
# Divergence
# ----------------------------------------------------------------------------------------------------


def divergence_speed(system: AbstractFlutterSystem, U_max, *, throw: bool = False) -> DivergenceResult:
    """Static divergence speed (m/s) of ``system`` below ``U_max``, with its status.

    Each system says how (its ``divergence`` capability): a :class:`~.systems.DerivativeSystem` in
    closed form (K_s − U² K̄_a0 singular, U_div = 1/√λ_max of K_s⁻¹ K̄_a0); a state-space system as the
    root of det A(U) = 0 (a real eigenvalue through zero), bracketed on a 200-point sweep and solved by
    Newton (optimistix, implicit derivatives).  ``throw=True`` raises (``eqx.error_if``) unless a
    divergence speed was found.
    """
    check_float64("divergence_speed")
    with traced_violations_as_nan():
        Ud, status = _divergence(system, jnp.asarray(U_max, dtype=float))
    return DivergenceResult(Ud, maybe_throw(status, throw, "divergence_speed"))


@eqx.filter_jit
def _divergence(system, U_max):
    return system.divergence(U_max)


# ----------------------------------------------------------------------------------------------------
# Flutter point
# ----------------------------------------------------------------------------------------------------


def _bordered_residual(y, args):
    """r(y) of E(U, ω) v = 0, cᴴ v = 1 with y = (U, ω, Re v, Im v); 2n + 2 real equations."""
    system, c = args
    n = c.shape[0]
    U, om = y[0], y[1]
    v = y[2 : 2 + n] + 1j * y[2 + n :]
    r = system.impedance(U, om) @ v
    r2 = jnp.vdot(c, v) - 1.0
    return jnp.concatenate([jnp.real(r), jnp.imag(r), jnp.real(r2)[None], jnp.imag(r2)[None]])


def _flutter_root(system, U0, om0, v0, max_steps, rtol, atol):
    """Newton on the bordered system from the seed (U0, ω0, v0) (all without derivatives); the root's
    derivatives w.r.t. ``system`` by the implicit function theorem.  Returns (U, ω, v, status)."""
    n = v0.shape[0]
    v0 = v0 / jnp.linalg.norm(v0)
    c = jax.lax.stop_gradient(v0)  # cᴴ v0 = 1
    y0 = jax.lax.stop_gradient(jnp.concatenate([jnp.stack([U0, om0]), jnp.real(v0), jnp.imag(v0)]))
    sol = newton_root(_bordered_residual, y0, (system, c), rtol=rtol, atol=atol, max_steps=max_steps)
    y = sol.value
    return y[0], y[1], y[2 : 2 + n] + 1j * y[2 + n :], sol.status


def _normalise_mode(v):
    i = jnp.argmax(jnp.abs(v))
    v = v * jnp.conj(v[i]) / jnp.abs(v[i])
    return v / jnp.linalg.norm(v)


def flutter_speed(
    system: AbstractFlutterSystem,
    U_max,
    *,
    n_sweep: int = 40,
    U_min=None,
    n_iter: int = 3,
    seed: str = "cmbm",
    max_steps: int = 40,
    rtol: float = 1e-11,
    atol: float = 1e-11,
    check_divergence: bool = True,
    throw: bool = False,
) -> FlutterResult:
    """Differentiable flutter speed of ``system`` below ``U_max`` (m/s).

    1. Sweep ``n_sweep`` speeds in [U_min, 1.1 U_max] (default U_min = U_max/n_sweep) with the system's
       ``seeding_sweep``: :func:`~jaxaero.flutter.sweeps.eigen_sweep` for state-space systems; for a
       :class:`~jaxaero.flutter.systems.DerivativeSystem` by default (``seed="cmbm"``) one eigen solution
       per speed and iteration with each mode's aerodynamic column at that mode's in-wind frequency
       (``n_iter`` iterations, warm-started), or ``seed="pk"`` (:func:`~jaxaero.flutter.sweeps.pk_sweep`).
       Either only brackets the crossing: the root below is the exact flutter point.
    2. If a root already grows at the first speed, stop: ``unstable_at_u_min`` (no onset to bracket).
       Else take the first speed interval where a valid branch's damping ratio changes sign; seed
       (U, ω, v) by linear interpolation.
    3. Solve E(U, ω) v = 0, cᴴv = 1 by Newton (optimistix; at most ``max_steps`` steps, tolerances
       ``rtol``/``atol`` on the step and ``atol`` on the scaled residual); derivatives of every order by
       the implicit function theorem.
    4. Static divergence (the system's ``divergence``; ``check_divergence``) and the status (module
       docstring).  ``throw=True`` raises (``eqx.error_if``, also under ``jit``) unless the status is
       successful; ``throw=False`` (default) returns it, so a vmapped batch reports per design.

    ``jax.grad``/``jax.hessian``/``jax.vmap`` of ``flutter_speed(sys, U_max).U_cr`` work over the system's
    arrays (and U_max, U_min); integers (``n_sweep`` …) are static.
    """
    U_max = jnp.asarray(U_max, dtype=float)
    U_min = None if U_min is None else jnp.asarray(U_min, dtype=float)
    if seed not in ("cmbm", "pk"):
        raise ValueError(f"flutter_speed: seed must be 'cmbm' or 'pk', got {seed!r}")
    check_float64("flutter_speed")
    _check_sweep_arguments("flutter_speed", U_max, U_min, n_sweep)
    with traced_violations_as_nan():  # a failed traced check becomes a status, not a run-time error
        r = _flutter_speed(system, U_max, U_min, n_sweep=n_sweep, n_iter=n_iter, seed=seed,
                           max_steps=max_steps, rtol=rtol, atol=atol, check_divergence=check_divergence)
    return eqx.tree_at(lambda r: r.status, r, maybe_throw(r.status, throw, "flutter_speed"))


def _check_sweep_arguments(where, U_max, U_min, n_sweep):
    """Concrete sweep arguments: ValueError naming the argument (traced speeds are left to the status:
    a non-positive traced U_max gives ``nonfinite``/``no_instability``)."""
    if isinstance(n_sweep, bool) or not isinstance(n_sweep, (int, np.integer)) or n_sweep < 2:
        raise ValueError(f"{where}: n_sweep must be an integer >= 2 (speeds in the seeding sweep), got {n_sweep!r}")
    u_max = concrete_or_none(U_max)
    if u_max is not None and not (np.all(np.isfinite(u_max)) and np.all(u_max > 0)):
        raise ValueError(f"{where}: U_max must be finite and > 0 (m/s), got {fmt_value(u_max)}")
    u_min = None if U_min is None else concrete_or_none(U_min)
    if u_min is not None:
        if not (np.all(np.isfinite(u_min)) and np.all(u_min >= 0)):
            raise ValueError(f"{where}: U_min must be finite and >= 0 (m/s), got {fmt_value(u_min)}")
        if u_max is not None and not np.all(u_min < u_max):
            raise ValueError(f"{where}: U_min = {fmt_value(u_min)} must be below U_max = {fmt_value(u_max)} (m/s)")


@eqx.filter_jit
def _flutter_speed(
    system: AbstractFlutterSystem,
    U_max,
    U_min,
    *,
    n_sweep: int,
    n_iter: int,
    seed: str,
    max_steps: int,
    rtol: float,
    atol: float,
    check_divergence: bool,
) -> FlutterResult:
    U_lo = U_max / n_sweep if U_min is None else U_min
    # the seeding sweep runs 10 % past U_max so that a crossing just below U_max is bracketed even where
    # the seeding approximation crosses a little later; roots above U_max are reported as no instability
    U_hi = 1.1 * U_max
    Us = U_lo + (U_hi - U_lo) * jnp.linspace(0.0, 1.0, n_sweep)
    sys_ng = jax.lax.stop_gradient(system)
    seeding = sys_ng.seeding_sweep(Us, seed=seed, n_iter=n_iter)
    sw, V = seeding.sweep, seeding.vectors
    zeta = sw.damping_ratio
    unstable0 = unstable_at_first_speed(sw.eigenvalues) | sys_ng.structure.still_air_unstable()
    found, k, b = first_crossing(zeta, seeding.valid)
    z0, z1 = zeta[k, b], zeta[k + 1, b]
    t = jnp.clip(z0 / jnp.where(z0 - z1 == 0, 1.0, z0 - z1), 0.0, 1.0)
    U0 = Us[k] + t * (Us[k + 1] - Us[k])
    om0 = (1 - t) * jnp.imag(sw.eigenvalues[k, b]) + t * jnp.imag(sw.eigenvalues[k + 1, b])
    v0 = V[k + 1, :, b]
    # a benign seed when no crossing (vmap evaluates every branch): keep the arithmetic finite
    U0 = jnp.where(found, U0, U_max)
    om0 = jnp.where(found & (om0 > 0), om0, sys_ng.reference_omega())
    v0 = jnp.where(jnp.all(jnp.isfinite(v0)) & (jnp.linalg.norm(v0) > 0), v0, jnp.ones_like(v0))
    U_cr, om_cr, v, root_status = _flutter_root(system, U0, om0, v0, max_steps, rtol, atol)
    conv = (root_status == RESULTS.successful) & jnp.isfinite(U_cr) & (U_cr > 0) & (om_cr > 0)
    found = found & ~(conv & (U_cr > U_max))
    # non-finite values matter up to the bracket (after a crossing, branches may legitimately degenerate)
    upto = jnp.arange(n_sweep) <= jnp.where(found, k + 1, n_sweep)
    finite_sweep = jnp.all(jnp.isfinite(sw.eigenvalues) | ~upto[:, None])
    if check_divergence:  # reported, not differentiated (use divergence_speed for dU_d/dp)
        Ud, _ = sys_ng.divergence(U_max, sw)
    else:
        Ud = jnp.asarray(jnp.nan)
    mode = _normalise_mode(system.flutter_mode(v))
    div_first = jnp.isfinite(Ud) & (~found | (Ud < jnp.where(conv, U_cr, U0)))
    k_out = system.k_out_of_range(U_cr, om_cr)
    status = first_failure(
        (~finite_sweep, RESULTS.nonfinite),
        (unstable0, RESULTS.unstable_at_u_min),
        (div_first, RESULTS.static_divergence),
        (~found, RESULTS.no_instability),
        (~conv, RESULTS.not_converged),
        (k_out, RESULTS.k_out_of_range),
    )
    good = found & conv & finite_sweep & ~unstable0
    nan = jnp.asarray(jnp.nan)
    return FlutterResult(
        U_cr=jnp.where(good, U_cr, nan),
        omega_cr=jnp.where(good, om_cr, nan),
        mode=jnp.where(good, mode, nan),
        branch=b,
        U_divergence=Ud,
        status=status,
        B=jnp.asarray(system.chord(), dtype=float),
    )
