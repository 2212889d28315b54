"""Identification of the α-dependent rheological HF model (D13 §3.3, Figs. 11–12).

Fit the element parameters of a :class:`jaxaero.forces.band_superposition.RheologicalTransfer` to measured
transfer functions ``T*(iK; α_a)`` at several mean angles ``α_a`` (e.g. ``K²(A3* + iA2*)`` from
:func:`identification.derivatives.extract_flutter_derivatives` for the moment due to torsion) by gradient
descent (:func:`identification.fit.minimise`: Adam, then L-BFGS).

* **Stability by construction**: the poles ``d1, k2, r2`` are softplus of free parameters, so every
  iterate is a stable sub-system at every α (no constraint handling in the loop).
* **Loss**: per α the relative squared error ``Σ_K w |T − T*|² / Σ_K w |T*|²``, averaged over α, plus

  - ``smoothness · mean_a,params ((θ_{a+1} − θ_a)/(α_{a+1} − α_a))²`` on the free parameters θ (raw poles,
    gains scaled by their RMS over the grid): penalises α-variation (interpolation between tested α is
    the model's C² spline, :class:`RheologicalTransfer`);
  - ``rate_weight · mean(relu(|Δp|/(p̄ Δα°) − max_rate)²)`` on the physical parameters p (p̄ the larger
    magnitude of the pair plus 10⁻³ of the field's largest initial magnitude): D13's rule that a
    parameter changes by at most ``max_rate`` (10 %/°) between neighbouring angles (a soft penalty,
    active only above the rate).

* **Initial guess** (when none is given): poles spread log-uniformly over the K range (order 1:
  ``d1 = K``; order 2: ``k2 = K²``, ``r2 = K`` i.e. ζ = 0.5), the same at every α, and the gains from the
  linear least-squares problem they leave (the transfer is linear in the gains): a variable-projection
  start.
* **Report** (:func:`fit_quality`, cf. D13 Fig. 11): magnitude and phase of model and target, maximum
  relative magnitude error, maximum phase error (degrees) and RMS relative complex error per α.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
from jaxtyping import Array, Float

from identification.fit import MinimiseResult, minimise
from jaxaero._validate import check_grid, check_nonnegative, check_positive, check_table
from jaxaero.forces.band_superposition import RheologicalParameters, RheologicalTransfer

__all__ = ["RheologyFit", "RheologyFitQuality", "fit_quality", "fit_rheological_transfer", "initial_transfer"]

_FIELDS = ("k0", "c0", "m0", "k1", "d1_raw", "m2", "k2_raw", "r2_raw")
_ORDER0 = ("k0", "c0", "m0")


# ---------------------------------------------------------------------------------------------
# Validation
# ---------------------------------------------------------------------------------------------


def _check_inputs(K, alpha, target, weights):
    K = np.asarray(K, dtype=float)
    if K.ndim != 1 or K.shape[0] < 1:
        raise ValueError(f"K must be a non-empty 1-D array; got shape {K.shape}")
    check_positive("K", K)
    alpha = np.atleast_1d(np.asarray(alpha, dtype=float))
    check_grid("alpha", alpha, min_points=1)
    target = np.asarray(target, dtype=complex)
    if target.shape != (alpha.shape[0], K.shape[0]):
        raise ValueError(
            f"target must have shape (len(alpha), len(K)) = {(alpha.shape[0], K.shape[0])}; got {target.shape}"
        )
    check_table("target", target, (K.shape[0],), describe=lambda i: f"alpha index {i[0]}, K index {i[1]}")
    if np.any(np.sum(np.abs(target) ** 2, axis=1) == 0):
        i = int(np.argmax(np.sum(np.abs(target) ** 2, axis=1) == 0))
        raise ValueError(f"target at alpha[{i}] = {alpha[i]!r} is identically zero")
    if weights is None:
        weights = np.ones_like(K)
    weights = np.broadcast_to(np.asarray(weights, dtype=float), K.shape)
    if np.any(~np.isfinite(weights)) or np.any(weights < 0) or not np.any(weights > 0):
        raise ValueError(f"weights must be finite, >= 0 and not all zero; got {weights!r}")
    return K, alpha, target, weights


# ---------------------------------------------------------------------------------------------
# Initial guess
# ---------------------------------------------------------------------------------------------


def initial_transfer(K, alpha, target, *, n1: int, n2: int, order0=_ORDER0, weights=None) -> RheologicalTransfer:
    """Variable-projection initial guess: log-spread poles over the K range, gains by linear least squares
    at each α (see module docstring).  ``order0`` names the free order-0 terms (others held at 0)."""
    K, alpha, target, weights = _check_inputs(K, alpha, target, weights)
    na = alpha.shape[0]
    lo, hi = float(K.min()), float(K.max())
    spread = lambda n: np.geomspace(lo, hi, n + 2)[1:-1] if n else np.zeros(0)
    d1 = spread(n1)
    w2 = spread(n2)
    k2, r2 = w2**2, w2
    p = 1j * K
    cols = []
    names = []
    for nm, basis in (("k0", np.ones_like(p)), ("c0", p), ("m0", p**2)):
        if nm in order0:
            cols.append(basis)
            names.append((nm, None))
    for i in range(n1):
        cols.append(p / (p + d1[i]))
        names.append(("k1", i))
    for j in range(n2):
        cols.append(p**2 * (k2[j] + r2[j] * p) / (p**2 + r2[j] * p + k2[j]))
        names.append(("m2", j))
    A = np.stack(cols, axis=1)  # (nK, m)
    sw = np.sqrt(weights)[:, None]
    gains = {
        "k0": np.zeros(na),
        "c0": np.zeros(na),
        "m0": np.zeros(na),
        "k1": np.zeros((na, n1)),
        "m2": np.zeros((na, n2)),
    }
    Ar = np.concatenate([(A * sw).real, (A * sw).imag], 0)
    for a in range(na):
        b = np.concatenate([(target[a] * sw[:, 0]).real, (target[a] * sw[:, 0]).imag])
        x, *_ = np.linalg.lstsq(Ar, b, rcond=None)
        for (nm, i), v in zip(names, x):
            if i is None:
                gains[nm][a] = v
            else:
                gains[nm][a, i] = v
    return RheologicalTransfer.from_physical(
        alpha, k0=gains["k0"], c0=gains["c0"], m0=gains["m0"],
        k1=gains["k1"] if n1 else None, d1=np.broadcast_to(d1, (na, n1)) if n1 else None,
        m2=gains["m2"] if n2 else None, k2=np.broadcast_to(k2, (na, n2)) if n2 else None,
        r2=np.broadcast_to(r2, (na, n2)) if n2 else None,
    )


# ---------------------------------------------------------------------------------------------
# Fit quality
# ---------------------------------------------------------------------------------------------


class RheologyFitQuality(eqx.Module):
    """Fit quality per α (cf. D13 Fig. 11).  Arrays (na, nK): ``model_magnitude``, ``target_magnitude``,
    ``model_phase_deg``, ``target_phase_deg``; per α (na,): ``max_magnitude_error`` (max over K of
    ``| |T| − |T*| | / |T*|``), ``max_phase_error_deg`` (max wrapped phase difference, degrees),
    ``rms_relative_error`` (``sqrt(Σ|T − T*|² / Σ|T*|²)``)."""

    alpha: Float[Array, " na"]
    K: Float[Array, " nK"]
    model_magnitude: Array
    target_magnitude: Array
    model_phase_deg: Array
    target_phase_deg: Array
    max_magnitude_error: Array
    max_phase_error_deg: Array
    rms_relative_error: Array

    def summary(self) -> str:
        lines = ["alpha [deg]   max |mag| rel err   max phase err [deg]   rms rel err"]
        for a, m, p, r in zip(np.asarray(self.alpha), np.asarray(self.max_magnitude_error),
                              np.asarray(self.max_phase_error_deg), np.asarray(self.rms_relative_error)):
            lines.append(f"{math.degrees(a):10.3f}   {m:17.3e}   {p:19.3e}   {r:11.3e}")
        return "\n".join(lines)


def fit_quality(transfer: RheologicalTransfer, K, alpha, target) -> RheologyFitQuality:
    """Magnitude/phase comparison of ``transfer`` (scalar batch) with ``target`` (na, nK) at ``alpha``."""
    K, alpha, target, _ = _check_inputs(K, alpha, target, None)
    T = np.asarray(jax.vmap(lambda a: transfer.transfer(jnp.asarray(K), a))(jnp.asarray(alpha)))
    mt, mm = np.abs(target), np.abs(T)
    dphi = np.angle(T / target)  # wrapped difference in (-π, π]
    return RheologyFitQuality(
        jnp.asarray(alpha), jnp.asarray(K), jnp.asarray(mm), jnp.asarray(mt),
        jnp.asarray(np.degrees(np.angle(T))), jnp.asarray(np.degrees(np.angle(target))),
        jnp.asarray(np.max(np.abs(mm - mt) / mt, axis=1)), jnp.asarray(np.degrees(np.max(np.abs(dphi), axis=1))),
        jnp.asarray(np.sqrt(np.sum(np.abs(T - target) ** 2, 1) / np.sum(mt**2, 1))),
    )


# ---------------------------------------------------------------------------------------------
# Fit
# ---------------------------------------------------------------------------------------------


class RheologyFit(eqx.Module):
    """Result of :func:`fit_rheological_transfer`: ``transfer`` (fitted :class:`RheologicalTransfer`),
    ``quality`` (:class:`RheologyFitQuality`), ``data_loss`` (the relative data misfit alone),
    ``optimisation`` (:class:`identification.fit.MinimiseResult` of the total loss)."""

    transfer: RheologicalTransfer
    quality: RheologyFitQuality
    data_loss: Array
    optimisation: MinimiseResult


def _split(tr: RheologicalTransfer, free0):
    return {n: getattr(tr, n) for n in _FIELDS if n not in _ORDER0 or n in free0}


def _build(params, template: RheologicalTransfer):
    vals = {n: params.get(n, jnp.zeros_like(getattr(template, n))) for n in _FIELDS}
    return RheologicalTransfer(template.alpha, **vals, extrapolation=template.extrapolation)


def fit_rheological_transfer(
    K,
    alpha,
    target,
    *,
    n1: int = 1,
    n2: int = 1,
    order0=_ORDER0,
    init=None,
    weights=None,
    smoothness: float = 1e-4,
    max_rate: float | None = None,
    rate_weight: float = 1.0,
    steps: int = 300,
    lbfgs_steps: int = 500,
    learning_rate: float = 1e-2,
    gtol: float = 1e-12,
) -> RheologyFit:
    """Fit an α-dependent rheological transfer to targets ``T*(iK; α)``.

    Args:
        K: (nK,) reduced frequencies ``Bω/U`` (> 0) of the target (``K = 2π f*``).
        alpha: (na,) strictly increasing mean angles of attack [rad] (the model's α grid).
        target: (na, nK) complex measured transfer functions (D13 eq. 16 normalisation).
        n1, n2: numbers of order-1 and order-2 elements (ignored when ``init`` is given).
        order0: free order-0 terms among ``("k0", "c0", "m0")``; the others are held at 0.
        init: initial :class:`RheologicalTransfer` on the same α grid, or a dict of physical parameters
            for :meth:`RheologicalTransfer.from_physical` (non-positive poles raise ``ValueError``);
            default :func:`initial_transfer`.
        weights: (nK,) non-negative weights of the frequencies.
        smoothness: weight of the quadratic α-variation penalty (see module docstring).
        max_rate: D13 rate limit (relative change per degree, e.g. 0.1) or ``None`` for none;
            rate_weight its penalty weight.
        steps, lbfgs_steps, learning_rate, gtol: of :func:`identification.fit.minimise` (Adam phase with
            ``learning_rate``, then L-BFGS).

    Returns:
        :class:`RheologyFit`.
    """
    K, alpha, target, weights = _check_inputs(K, alpha, target, weights)
    for name, v in (("n1", n1), ("n2", n2)):
        if not isinstance(v, (int, np.integer)) or v < 0:
            raise ValueError(f"{name} must be a non-negative int, got {v!r}")
    bad = [o for o in order0 if o not in _ORDER0]
    if bad:
        raise ValueError(f"order0 entries must be among {_ORDER0}, got {bad!r}")
    check_nonnegative("smoothness", smoothness)
    check_nonnegative("rate_weight", rate_weight)
    if max_rate is not None:
        check_positive("max_rate (or None)", max_rate)
    if init is None:
        init = initial_transfer(K, alpha, target, n1=n1, n2=n2, order0=order0, weights=weights)
    elif isinstance(init, dict):
        init = RheologicalTransfer.from_physical(alpha, **init)
    if not isinstance(init, RheologicalTransfer):
        raise ValueError(f"init must be a RheologicalTransfer, a dict or None; got {type(init).__name__}")  # noqa: TRY004
    if init.batch_shape != ():
        raise ValueError(f"init must be a scalar transfer (batch shape ()), got batch shape {init.batch_shape}")
    if init.alpha.shape != alpha.shape or not np.allclose(np.asarray(init.alpha), alpha, rtol=0, atol=1e-12):
        raise ValueError(f"init.alpha {np.asarray(init.alpha)!r} must equal the target alpha grid {alpha!r}")

    Kj, aj, Tj = jnp.asarray(K), jnp.asarray(alpha), jnp.asarray(target)
    wj = jnp.broadcast_to(jnp.asarray(weights), Tj.shape)  # explicit (nK,) -> (na, nK)
    tnorm = jnp.sum(wj * jnp.abs(Tj) ** 2, axis=1)
    params0 = _split(init, order0)
    gain_names = [n for n in params0 if not n.endswith("_raw")]
    gscale = {n: jnp.sqrt(jnp.mean(params0[n] ** 2, axis=0)) + 1e-3 for n in gain_names}
    # floor of the relative-rate reference: 1e-3 of the field's largest initial magnitude (a relative
    # rate between two near-zero values is meaningless)
    pfloor = {
        n: 1e-3 * jnp.max(jnp.abs(jax.nn.softplus(v) if n.endswith("_raw") else v), initial=0.0) + 1e-12
        for n, v in params0.items()
    }
    dalpha = jnp.diff(aj)
    dalpha_deg = jnp.rad2deg(dalpha)

    def data_loss(params):
        # at the grid angles the spline interpolates the stored values exactly: use them directly
        tr = _build(params, init)
        prm = RheologicalParameters(
            tr.k0, tr.c0, tr.m0, tr.k1, jax.nn.softplus(tr.d1_raw), tr.m2, jax.nn.softplus(tr.k2_raw),
            jax.nn.softplus(tr.r2_raw),
        )
        T = jax.vmap(lambda pr: pr.transfer(1j * Kj))(prm)
        return jnp.mean(jnp.sum(wj * jnp.abs(T - Tj) ** 2, axis=1) / tnorm)

    def loss(params):
        total = data_loss(params)
        if alpha.shape[0] > 1:
            if smoothness > 0:
                terms = []
                for n, v in params.items():
                    v = v / gscale[n] if n in gscale else v
                    dv = jnp.diff(v, axis=0) / dalpha.reshape((-1,) + (1,) * (v.ndim - 1))
                    terms.append(jnp.ravel(dv**2))
                total = total + smoothness * jnp.mean(jnp.concatenate(terms))
            if max_rate is not None and rate_weight > 0:
                terms = []
                for n, v in params.items():
                    phys = jax.nn.softplus(v) if n.endswith("_raw") else v
                    ref = jnp.maximum(jnp.abs(phys[1:]), jnp.abs(phys[:-1])) + pfloor[n]
                    rate = jnp.abs(jnp.diff(phys, axis=0)) / ref / dalpha_deg.reshape((-1,) + (1,) * (v.ndim - 1))
                    terms.append(jnp.ravel(jax.nn.relu(rate - max_rate) ** 2))
                total = total + rate_weight * jnp.mean(jnp.concatenate(terms))
        return total

    res = jax.jit(
        lambda p: minimise(
            loss, p, optimiser=optax.adam(learning_rate), steps=steps, lbfgs_steps=lbfgs_steps, gtol=gtol
        )
    )(params0)
    fitted = _build(res.params, init)
    return RheologyFit(fitted, fit_quality(fitted, K, alpha, target), data_loss(res.params), res)
