"""The flutter point and the static divergence speed as differentiable roots.

Flutter speed (:func:`flutter_speed`): a velocity sweep (the system's ``seeding_sweep``: eigenvalues
tracked by eigenvector continuity, or p-k / CMBM branches) brackets the first zero crossing of a mode's
damping; then U_cr, ω_cr and the complex flutter mode v are the root of the bordered system

    E(U, ω) v = 0,    cᴴ v = 1          (c = seed mode; 2n + 2 real equations, 2n + 2 real unknowns)

solved by ``optimistix.root_find`` (Newton, LU; :func:`jaxaero._roots.newton_root`) from every seed
without derivatives, the lowest root then carrying the implicit-function derivatives
(:func:`jaxaero._roots.implicit_root`).  E is the system's ``impedance``: (A(U) − iωI)/ω_ref for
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

from .._repr import result_repr
from .._results import RESULTS, first_failure, maybe_throw, status_message
from .._roots import implicit_root, newton_root
from .._validate import check_float64, concrete_or_none, fmt_value, traced_violations_as_nan
from ..structure import AbstractStructure
from .sweeps import crossing_candidates, unstable_at_first_speed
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
        n_unresolved: how many damping sign changes of the seeding sweep below the reported U_cr (below U_max
            when none was found) seeded a Newton solve that failed. 0 in a clean analysis. Otherwise the first
            flutter point may lie at one of them, below the reported one: refine the sweep (``n_sweep``) or
            allow more Newton steps (``max_steps``). :meth:`message` says so.
    """

    U_cr: Array
    omega_cr: Array
    mode: Array
    branch: Array
    U_divergence: Array
    status: RESULTS
    B: Array
    n_unresolved: Array

    __repr__ = result_repr(units={"U_cr": "m/s", "omega_cr": "rad/s", "U_divergence": "m/s", "B": "m"},
                           extra={"f_cr": "Hz", "K_cr": "(-)"})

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
        """Human-readable status (concrete, unbatched results), with a warning when sweep crossings below
        the result were left unresolved (``n_unresolved``)."""
        return status_message(self.status) + unresolved_warning(self.n_unresolved)


def unresolved_warning(n_unresolved) -> str:
    """"" for 0, else the warning of :meth:`FlutterResult.message` about ``n_unresolved`` crossings."""
    n = int(n_unresolved)
    if n == 0:
        return ""
    return (f"; warning: {n} damping sign change(s) of the seeding sweep below this result did not converge "
            "in Newton's method, so the first flutter point may be lower (raise n_sweep or max_steps)")


def _unresolved_below(seeds, roots, U_kept):
    """Bracketed seeds (true damping sign changes of the sweep) below ``U_kept`` whose Newton solve did not
    converge (:attr:`FlutterResult.n_unresolved`)."""
    failed = roots.status._value != RESULTS.successful._value
    return jnp.sum(seeds.bracketed & seeds.exists & failed & (seeds.U < U_kept)).astype(jnp.int32)


class DivergenceResult(eqx.Module):
    """Static divergence speed ``U_divergence`` (m/s; NaN if none below U_max) and ``status``
    (successful, no_instability, not_converged or nonfinite)."""

    U_divergence: Array
    status: RESULTS

    __repr__ = result_repr(units={"U_divergence": "m/s"})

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


def _seed_vector(U0, om0, v0):
    """The unknown y = (U, ω, Re v, Im v) of the bordered system at a seed, and the border c (cᴴ v0 = 1)."""
    v0 = v0 / jnp.linalg.norm(v0)
    y0 = jnp.concatenate([jnp.stack([U0, om0]), jnp.real(v0), jnp.imag(v0)])
    return jax.lax.stop_gradient(y0), jax.lax.stop_gradient(v0)


def _split(y, n):
    return y[0], y[1], y[2 : 2 + n] + 1j * y[2 + n :]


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
    n_seeds: int = 4,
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
       Else every branch seeds the root finder: its first damping sign change (U, ω by linear
       interpolation, v the sweep vector; the ``n_seeds`` lowest brackets) and its lowest dip, a local
       damping minimum whose interpolating parabola crosses zero between two speeds (an instability window
       narrower than the sweep step).  With an approximate sweep (CMBM) the exact p-k damping of the three
       least damped branches is also followed over a window of 7 speeds from 0.88× its lowest crossing
       up to it (:meth:`~.systems.AbstractFlutterSystem.exact_sweep`), and its crossings are seeds too:
       where several modes interact (e.g. a TMD tuned near the flutter frequency) CMBM can put a coupled
       crossing several m/s late, and two crossings can share one sweep interval.
    3. Solve E(U, ω) v = 0, cᴴv = 1 by Newton from every seed (optimistix, vmapped, no derivatives; at
       most ``max_steps`` steps, tolerances ``rtol``/``atol`` on the step and ``atol`` on the scaled
       residual).  Every converged root (ω > 0, U ≥ U_min) is an exact zero-damping point, so the lowest
       is the first flutter crossing; its derivatives (every order) come from the implicit function theorem
       at that root (:func:`jaxaero._roots.implicit_root`: no second solve, and nothing of it in a program
       that is not differentiated).  If no seed converges, the status is that of the Newton solve from
       the lowest seed.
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
    _check_sweep_arguments("flutter_speed", U_max, U_min, n_sweep, n_seeds)
    with traced_violations_as_nan():  # a failed traced check becomes a status, not a run-time error
        r = _flutter_speed(system, U_max, U_min, n_sweep=n_sweep, n_iter=n_iter, seed=seed, n_seeds=n_seeds,
                           max_steps=max_steps, rtol=rtol, atol=atol, check_divergence=check_divergence)
    return eqx.tree_at(lambda r: r.status, r, maybe_throw(r.status, throw, "flutter_speed"))


def _check_sweep_arguments(where, U_max, U_min, n_sweep, n_seeds=1):
    """Concrete sweep arguments: ValueError naming the argument (traced speeds are left to the status:
    a non-positive traced U_max gives ``nonfinite``/``no_instability``)."""
    if isinstance(n_sweep, bool) or not isinstance(n_sweep, (int, np.integer)) or n_sweep < 2:
        raise ValueError(f"{where}: n_sweep must be an integer >= 2 (speeds in the seeding sweep), got {n_sweep!r}")
    if isinstance(n_seeds, bool) or not isinstance(n_seeds, (int, np.integer)) or n_seeds < 1:
        raise ValueError(f"{where}: n_seeds must be an integer >= 1 (damping crossings solved), got {n_seeds!r}")
    u_max = concrete_or_none(U_max)
    if u_max is not None and not (np.all(np.isfinite(u_max)) and np.all(u_max > 0)):
        raise ValueError(f"{where}: U_max must be finite and > 0 (m/s), got {fmt_value(u_max)}")
    u_min = None if U_min is None else concrete_or_none(U_min)
    if u_min is not None:
        if not (np.all(np.isfinite(u_min)) and np.all(u_min >= 0)):
            raise ValueError(f"{where}: U_min must be finite and >= 0 (m/s), got {fmt_value(u_min)}")
        if u_max is not None and not np.all(u_min < u_max):
            raise ValueError(f"{where}: U_min = {fmt_value(u_min)} must be below U_max = {fmt_value(u_max)} (m/s)")


#: Dips (predicted crossings between two sweep speeds) seeded in addition to the brackets.
N_DIPS = 1

#: Verification window below the lowest root found from an approximate (CMBM) sweep: its width (a fraction
#: of that root), its number of speeds and how many of the least damped branches it follows (exact p-k).
WINDOW = 0.12
N_WINDOW = 7
N_WINDOW_BRANCHES = 3


class _Seeds(eqx.Module):
    """Seeds (U, ω, v) of the bordered Newton solve, with the sweep index ``k``, ``branch``, whether a
    damping sign change brackets it (``bracketed``) and whether it is defined (``exists``)."""

    U: Array
    omega: Array
    v: Array
    k: Array
    branch: Array
    bracketed: Array
    exists: Array


class _Roots(eqx.Module):
    """Newton solutions from every seed: the solution vector ``y`` = (U, ω, Re v, Im v) of the bordered
    system, its border ``c``, the solver's ``status`` and ``ok`` (a usable root: converged, ω > 0,
    U ≥ U_min)."""

    y: Array
    c: Array
    status: RESULTS
    ok: Array

    @property
    def U(self):
        return self.y[:, 0]


def _seeds(Us, eigenvalues, vectors, cand, branches, m, U_max, w_ref) -> _Seeds:
    """The ``m`` lowest brackets and the ``N_DIPS`` lowest dips
    (:func:`~jaxaero.flutter.sweeps.crossing_candidates`) of a sweep as seeds: U and ω interpolated
    (linearly in the bracket, along the sweep for a dip), v the sweep vector at the end of the bracket
    (at the dip's middle speed); ``branches`` maps the sweep's columns to the reported branch indices.
    Candidates that do not exist get benign finite seeds."""
    N = cand.speed.shape[0] // 2  # brackets, then dips (one of each per branch)
    order = jnp.concatenate([jnp.argsort(cand.speed[:N])[: min(m, N)], N + jnp.argsort(cand.speed[N:])[:N_DIPS]])
    ck, ct, cb = cand.k[order], cand.t[order], cand.branch[order]
    c_br, c_ex = cand.bracketed[order], cand.exists[order]
    im = jnp.imag(eigenvalues)
    U_seed = jnp.where(c_ex, cand.speed[order], U_max)
    om_br = (1 - ct) * im[ck, cb] + ct * im[ck + 1, cb]
    om_dip = jax.vmap(lambda u, j: jnp.interp(u, Us, im[:, j]))(U_seed, cb)
    om = jnp.where(c_br, om_br, om_dip)
    om = jnp.where(c_ex & (om > 0), om, w_ref)
    v = jnp.where(c_br[:, None], vectors[ck + 1, :, cb], vectors[ck, :, cb])
    v_ok = jnp.all(jnp.isfinite(v), axis=1) & (jnp.linalg.norm(v, axis=1) > 0)
    v = jnp.where(v_ok[:, None], v, jnp.ones_like(v))
    return _Seeds(U_seed, om, v, ck, branches[cb], c_br, c_ex)


def _solve_seeds(system, seeds: _Seeds, U_lo, max_steps, rtol, atol) -> _Roots:
    """Newton from every seed (vmapped, without derivatives: ``system`` is the stop-gradient one)."""

    def solve(U0, om0, v0):
        y0, c = _seed_vector(U0, om0, v0)
        sol = newton_root(_bordered_residual, y0, (system, c), rtol=rtol, atol=atol, max_steps=max_steps)
        return sol.value, c, sol.status

    y, c, status = jax.vmap(solve)(seeds.U, seeds.omega, seeds.v)
    U, om = y[:, 0], y[:, 1]
    ok = (status._value == RESULTS.successful._value) & jnp.isfinite(U) & (om > 0) & (U >= U_lo * (1 - 1e-9)) \
        & seeds.exists
    return _Roots(y, c, status, ok)


@eqx.filter_jit
def _flutter_speed(
    system: AbstractFlutterSystem,
    U_max,
    U_min,
    *,
    n_sweep: int,
    n_iter: int,
    seed: str,
    n_seeds: int,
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
    # every branch's first sign change (and a predicted one between two speeds, a dip) seeds a Newton
    # solve (no derivatives); the lowest converged root is the first flutter point
    w_ref = sys_ng.reference_omega()
    cand = crossing_candidates(Us, zeta, seeding.valid)
    c1 = _seeds(Us, sw.eigenvalues, V, cand, jnp.arange(zeta.shape[1]), n_seeds, U_max, w_ref)
    if not seeding.exact:
        # an approximate (CMBM) sweep can put a coupled mode's crossing too late: the exact damping of the
        # least damped branches in a window below its lowest crossing, whose crossings seed Newton too
        U1 = jnp.min(jnp.where(cand.bracketed, cand.speed, U_hi))
        Ua = jnp.maximum(U_lo, (1 - WINDOW) * U1)
        start = jnp.clip(jnp.searchsorted(Us, Ua, side="right") - 1, 0, n_sweep - 1)
        k1 = jnp.searchsorted(Us, U1)
        inside = (jnp.arange(n_sweep) >= start) & (jnp.arange(n_sweep) <= k1)
        zmin = jnp.min(jnp.where(inside[:, None] & jnp.isfinite(zeta), zeta, jnp.inf), axis=0)
        branches = jnp.argsort(jnp.where(seeding.valid, zmin, jnp.inf))[: min(N_WINDOW_BRANCHES, zeta.shape[1])]
        Uw = Ua + (U1 - Ua) * jnp.linspace(0.0, 1.0, N_WINDOW)
        ex = sys_ng.exact_sweep(Uw, seeding, start, branches, n_iter=n_iter)
        cw = _seeds(Uw, ex.sweep.eigenvalues, ex.vectors, crossing_candidates(Uw, ex.sweep.damping_ratio, ex.valid),
                    branches, 2, U_max, w_ref)
        c1 = jax.tree.map(lambda x, y: jnp.concatenate([x, y]), c1, cw)
    r1 = _solve_seeds(sys_ng, c1, U_lo, max_steps, rtol, atol)
    any_conv = jnp.any(r1.ok)
    i = jnp.where(any_conv, jnp.argmin(jnp.where(r1.ok, r1.U, jnp.inf)), 0)  # none: the lowest seed (plain Newton)
    found = jnp.any(c1.bracketed) | any_conv
    k, b = c1.k[i], c1.branch[i]
    # the chosen root as the implicit function of the system: its value is the Newton solution, its
    # derivatives (every order) come from the implicit function theorem; no second solve
    y = implicit_root(_bordered_residual, r1.y[i], (system, r1.c[i]))
    U_cr, om_cr, v = _split(y, c1.v.shape[1])
    U0 = jnp.where(found, jnp.where(any_conv, r1.U[i], c1.U[i]), U_max)
    conv = (r1.status._value[i] == RESULTS.successful._value) & jnp.isfinite(U_cr) & (U_cr > 0) & (om_cr > 0)
    found = found & ~(conv & (U_cr > U_max))
    n_unresolved = _unresolved_below(c1, r1, jnp.where(any_conv, jnp.minimum(r1.U[i], U_max), U_max))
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
    invalid = sys_ng.structure.invalid_parameters()  # issue #30: a traced f <= 0 is no physical outcome
    status = first_failure(
        (invalid, RESULTS.invalid_input),
        (~finite_sweep, RESULTS.nonfinite),
        (unstable0, RESULTS.unstable_at_u_min),
        (div_first, RESULTS.static_divergence),
        (~found, RESULTS.no_instability),
        (~conv, RESULTS.not_converged),
        (k_out, RESULTS.k_out_of_range),
    )
    good = found & conv & finite_sweep & ~unstable0 & ~invalid
    nan = jnp.asarray(jnp.nan)
    Ud = jnp.where(invalid, nan, Ud)
    return FlutterResult(
        U_cr=jnp.where(good, U_cr, nan),
        omega_cr=jnp.where(good, om_cr, nan),
        mode=jnp.where(good, mode, nan),
        branch=b,
        U_divergence=Ud,
        status=status,
        B=jnp.asarray(system.chord(), dtype=float),
        n_unresolved=n_unresolved,
    )
