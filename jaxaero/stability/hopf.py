"""The Hopf speed: where the rightmost complex pair of the equilibrium's Jacobian crosses the imaginary
axis, as a differentiable root.

Unknowns y = (η_s, U, ω, Re v, Im v) and equations

    r_s(η_s; U) = 0                                 (static equilibrium, :mod:`.equilibrium`)
    (J(x_s(η_s), U) − iω I) v / ω_ref = 0           (purely imaginary eigenvalue iω of the exact Jacobian)
    cᴴ v − 1 = 0                                    (normalisation, c = the seed eigenvector)

(n_modes + 2 n_x + 2 real equations and unknowns), solved by Newton (:func:`jaxaero._roots.newton_root`)
from a seed bracketed on a speed sweep (the first sign change of Re λ of the rightmost pair).  As for
:func:`jaxaero.flutter.flutter_speed`, the derivatives of U_H with respect to every array of the structure
and the model come from the implicit function theorem on these equations (``jax.grad`` works through
:func:`hopf_speed`; nothing is differentiated through the sweep or the iterations).  The static
deflection's dependence on U is part of the system, so a nonlinear model's Hopf speed is that of its
tangent at the deflected equilibrium; for a linear model it is the flutter speed of its state-space
realisation (``tests/test_stability.py`` checks 1e-8 agreement with ``flutter_speed``).

Requires float64.  Models whose internal states have no dynamics (the sharp D10 latch) give a singular
equilibrium Jacobian in those rows; the Hopf analysis is meant for smooth models (use the smooth mode).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Complex, Float

from .._results import RESULTS, first_failure, maybe_throw
from .._roots import newton_root
from .._validate import check_float64
from .equilibrium import _static_residual, equilibrium, rightmost_pair
from .field import VectorField

__all__ = ["HopfPoint", "hopf_speed", "growth_sweep"]


class HopfPoint(eqx.Module):
    """Outcome of :func:`hopf_speed`.

    Fields: ``U`` Hopf speed (m/s; NaN if no crossing in the range); ``omega`` (rad/s) the frequency of the
    critical pair at U (period 2π/ω); ``eta`` (n_modes,) the equilibrium there; ``x`` its flat state;
    ``mode`` (n_x,) complex critical eigenvector of the flat state (J v = iω v, unit norm, largest entry
    real); ``status`` successful, no_instability (no crossing below U_max), unstable_at_u_min,
    no_equilibrium, not_converged or nonfinite.
    """

    U: Float[Array, ""]
    omega: Float[Array, ""]
    eta: Float[Array, " modes"]
    x: Float[Array, " n"]
    mode: Complex[Array, " n"]
    status: RESULTS

    @property
    def period(self):
        return 2 * jnp.pi / self.omega


def _hopf_residual(y, args):
    structure, model, c, w_ref = args
    n = structure.n_modes
    nx = c.shape[0]
    eta, U, om = y[:n], y[n], y[n + 1]
    v = y[n + 2:n + 2 + nx] + 1j * y[n + 2 + nx:]
    r_s = _static_residual(eta, (structure, model, U))
    f = VectorField(structure, model, U)
    J = jax.jacfwd(f)(f.rest_state(eta))
    r = (J @ v - 1j * om * v) / w_ref
    b = jnp.vdot(c, v) - 1.0
    return jnp.concatenate([r_s, jnp.real(r), jnp.imag(r), jnp.real(b)[None], jnp.imag(b)[None]])


def growth_sweep(structure, model, Us):
    """Equilibria at the speeds ``Us`` (vmapped :func:`.equilibrium.equilibrium`): an
    :class:`~.equilibrium.Equilibrium` batched over ``Us``."""
    return jax.vmap(lambda U: equilibrium(structure, model, U))(jnp.asarray(Us, dtype=float))


def hopf_speed(structure, model, U_max, *, U_min=None, n_sweep: int = 24, max_steps: int = 40, rtol: float = 1e-12,
               atol: float = 1e-12, throw: bool = False) -> HopfPoint:
    """The lowest Hopf speed of ``structure`` + ``model`` in [U_min, U_max] (m/s; module docstring).

    ``n_sweep`` speeds (default U_min = U_max / n_sweep) bracket the first sign change of the rightmost
    pair's real part; Newton then solves the bordered Hopf system.  Works under ``jit``/``vmap``;
    ``jax.grad`` of ``.U`` with respect to the model's or structure's arrays is exact (implicit
    function theorem).  ``throw=True`` raises unless a Hopf point was found.
    """
    check_float64("hopf_speed")
    U_max = jnp.asarray(U_max, dtype=float)
    U_lo = U_max / n_sweep if U_min is None else jnp.asarray(U_min, dtype=float)
    r = _hopf(structure, model, U_lo, U_max, n_sweep=n_sweep, max_steps=max_steps, rtol=rtol, atol=atol)
    return eqx.tree_at(lambda h: h.status, r, maybe_throw(r.status, throw, "hopf_speed"))


@eqx.filter_jit
def _hopf(structure, model, U_lo, U_max, *, n_sweep, max_steps, rtol, atol):
    st_ng, m_ng = jax.lax.stop_gradient((structure, model))
    Us = U_lo + (U_max - U_lo) * jnp.linspace(0.0, 1.0, n_sweep)
    sw = growth_sweep(st_ng, m_ng, Us)
    g = jnp.real(sw.rightmost)
    ok = sw.status._value == RESULTS.successful._value
    cross = (g[:-1] < 0) & (g[1:] >= 0) & ok[:-1] & ok[1:]
    found = jnp.any(cross)
    k = jnp.argmax(cross)
    t = g[k] / (g[k] - g[k + 1])
    U0 = Us[k] + t * (Us[k + 1] - Us[k])
    om0 = (1 - t) * jnp.imag(sw.rightmost[k]) + t * jnp.imag(sw.rightmost[k + 1])
    # the seed eigenvector: the rightmost pair's eigenvector at the bracket's upper speed
    J1 = sw.jacobian[k + 1]
    lam, V = jnp.linalg.eig(J1)
    i = jnp.argmin(jnp.abs(lam - sw.rightmost[k + 1]))
    v0 = V[:, i] / jnp.linalg.norm(V[:, i])
    n = structure.n_modes
    eta0 = (1 - t) * sw.eta[k] + t * sw.eta[k + 1]
    w_ref = jnp.where(found & (om0 > 0), om0, 1.0)
    y0 = jnp.concatenate([eta0, jnp.stack([U0, om0]), jnp.real(v0), jnp.imag(v0)])
    y0 = jnp.where(found, y0, jnp.ones_like(y0))
    c = jax.lax.stop_gradient(jnp.where(found, v0, jnp.ones_like(v0) / jnp.sqrt(v0.shape[0])))
    sol = newton_root(_hopf_residual, jax.lax.stop_gradient(y0), (structure, model, c, jax.lax.stop_gradient(w_ref)),
                      rtol=rtol, atol=atol, max_steps=max_steps)
    y = sol.value
    nx = c.shape[0]
    U, om = y[n], y[n + 1]
    v = y[n + 2:n + 2 + nx] + 1j * y[n + 2 + nx:]
    j = jnp.argmax(jnp.abs(v))
    v = v * jnp.conj(v[j]) / jnp.abs(v[j])
    v = v / jnp.linalg.norm(v)
    unstable0 = ok[0] & (g[0] >= 0)
    conv = (sol.status == RESULTS.successful) & jnp.isfinite(U) & (om > 0)
    status = first_failure(
        (~ok[0], RESULTS.no_equilibrium),
        (unstable0, RESULTS.unstable_at_u_min),
        (~found, RESULTS.no_instability),
        (sol.status == RESULTS.nonfinite, RESULTS.nonfinite),
        (~conv, RESULTS.not_converged),
    )
    good = status == RESULTS.successful
    nan = jnp.asarray(jnp.nan)
    eta = y[:n]
    x = VectorField(structure, model, U).rest_state(eta)
    return HopfPoint(jnp.where(good, U, nan), jnp.where(good, om, nan), eta, x, v, status)


def hopf_growth(structure, model, U):
    """Real part (1/s) of the rightmost complex pair at speed ``U`` (positive: the equilibrium oscillates
    unstably)."""
    return jnp.real(rightmost_pair(equilibrium(structure, model, U).eigenvalues))
