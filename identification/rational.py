"""Identification of Roger rational-function approximations (RFA) by variable projection.

Model (dimensionless Laplace variable ``p = iK``; :mod:`jaxaero.aero.rational`)::

    H(p) ≈ Σ_{j ∈ terms} C_j p^j + Σ_n C_{3+n} p/(p + d_n),      d_n > 0,

fitted to complex data ``H(iK_m)`` of any trailing shape (a scalar such as Theodorsen's function, a
(3, 3) aerodynamic matrix Q(iK) = K²(S_FD + i D_FD), an admittance vector).  The coefficients ``C`` are
real.  For given poles the model is linear in ``C``, so the coefficients are solved *exactly* by
weighted linear least squares (normal equations of the column-scaled, real-stacked basis
[Re Φ; Im Φ]); only the poles are found by
gradient descent on the projected loss (variable projection, Golub–Pereyra).  Poles are parametrised as
``d = softplus(x)`` (positive by construction) and optimised with the shared loop
:func:`identification.fit.minimise` (Adam → L-BFGS); several restarts from perturbed log-spaced initial
poles run in one ``jax.vmap`` call and the best is kept.

Minimax option (``norm="max"``): the worst-case error max_{k,e} w_k |fit − Y| is minimised by Lawson's
iteratively reweighted least squares on top of variable projection.  By convex duality,
(min_C max_{k,e} |r_ke|)² = max_{W ≥ 0, ΣW = 1} min_C Σ W_ke |r_ke|², so for given poles the Chebyshev
fit is the weighted least-squares fit at the worst-case weights W*, and (Danskin) the gradient of the
squared minimax error w.r.t. the poles is the gradient of the W*-weighted projected loss.  Each Lawson
iteration therefore (i) re-fits the poles on the W-weighted projected loss (L-BFGS, warm-started from the
previous poles; per-entry weights, coefficients still solved exactly) and (ii) updates
W_ke ← W_ke w_k |r_ke| / Σ (W w |r|) (W = λ w², λ the dual simplex weights); its fixed points are
minimax-stationary in both the coefficients and the poles.  It starts from the best least-squares restart
(fitted with weights w², the L2 analogue of max w|r|; the minimax poles lie close to the L2 ones) and
keeps the iterate with the smallest max error.  The best Chebyshev fit equioscillates: its largest residual
peaks are equal.

Lags are *shared* across all entries (one set of lag states, as used in a state-space model) or
*per term* (each entry its own poles; :meth:`RationalFit.to_rfa` then realises the union of poles with
zero coefficients elsewhere, still an exact Roger form).

Stability certificate: the lag states obey ẋ_n = q̇ − (U/B) d_n x_n, Hurwitz iff every d_n > 0; the
certificate also reports the smallest pole, the smallest relative pole separation and the condition
number of the weighted basis (a near-duplicate pair of poles is ill-conditioned, not unstable).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
from jaxtyping import Array

from jaxaero._validate import check_finite, check_float64, check_positive
from jaxaero.aero.rational import (
    AdmittanceRFA,
    RationalFunctionApproximation,
    fd_to_matrices,
    rational_basis,
    solve_rational_coefficients,
)
from jaxaero.aero.theodorsen import theodorsen

from .fit import minimise

__all__ = [
    "RationalFit",
    "StabilityCertificate",
    "fit_rational",
    "fit_theodorsen",
    "fit_admittance",
    "fit_flutter_derivatives",
    "initial_poles",
    "projected_loss",
]


def _softplus_inv(d):
    d = np.asarray(d, dtype=float)
    return np.where(d > 30.0, d, np.log(np.expm1(np.minimum(d, 30.0))))


def initial_poles(K, n_lags: int) -> np.ndarray:
    """Robust initial poles: log-spaced across the interior of the data range [K_min, K_max] (a lag
    p/(p + d) has its phase peak at K = d), excluding the end points."""
    K = np.asarray(K, dtype=float)
    lo, hi = float(np.min(K)), float(np.max(K))
    lo = max(lo, hi * 1e-4)
    return np.geomspace(lo, hi, n_lags + 2)[1:-1]


def projected_loss(x, p, Y, w, terms, shared: bool = True):
    """Variable-projection loss: ½ Σ_m w_m Σ_e |fit − Y|² / Σ w (coefficients eliminated exactly).
    ``x`` are the unconstrained pole parameters, d = softplus(x): (n,) shared or (e, n) per term."""
    d = jax.nn.softplus(x)
    if shared:
        _, r = solve_rational_coefficients(p, d, Y, w, terms)
        return 0.5 * jnp.sum(w[:, None] * jnp.abs(r) ** 2) / jnp.sum(w)
    r = jax.vmap(
        lambda de, ye: solve_rational_coefficients(p, de, ye[:, None], w, terms)[1][:, 0], in_axes=(0, 1), out_axes=1
    )(d, Y)
    return 0.5 * jnp.sum(w[:, None] * jnp.abs(r) ** 2) / jnp.sum(w)


def _entry_residuals(x, p, Y, W, terms, shared):
    """Residuals fit − Y (m, e) with per-entry weighted least-squares coefficients: W (m, e) ≥ 0, one
    solve per entry (poles x (n,) shared or (e, n) per entry).  Returns (coefficients (nb, e), residuals)."""
    d = jax.nn.softplus(x)
    if shared:
        c, r = jax.vmap(
            lambda ye, we: solve_rational_coefficients(p, d, ye[:, None], we, terms), in_axes=(1, 1), out_axes=(1, 1)
        )(Y, W)
    else:
        c, r = jax.vmap(
            lambda de, ye, we: solve_rational_coefficients(p, de, ye[:, None], we, terms),
            in_axes=(0, 1, 1),
            out_axes=(1, 1),
        )(d, Y, W)
    return c[:, :, 0], r[:, :, 0]


def _weighted_loss(x, p, Y, W, terms, shared):
    """Projected loss with per-entry weights: ½ Σ_{k,e} W_ke |r_ke|² (the Lawson inner problem)."""
    _, r = _entry_residuals(x, p, Y, W, terms, shared)
    return 0.5 * jnp.sum(W * jnp.abs(r) ** 2)


_NORMS = ("l2", "max")
_LAWSON_INNER_STEPS = 30  # warm-started L-BFGS iterations on the poles per Lawson iteration
_LAWSON_FLOOR = 1e-12  # smallest Lawson weight relative to the largest


class StabilityCertificate(eqx.Module):
    """Stability of the lag-state realisation: ``stable`` iff all poles d_n > 0 (the lag-state matrix
    −(U/B) diag(d) is then Hurwitz for every U > 0).  ``min_pole``; ``min_separation`` the smallest
    relative gap |d_i − d_j| / max(d_i, d_j) (1 for a single lag); ``condition`` of the weighted basis."""

    stable: bool
    min_pole: float
    min_separation: float
    condition: float


class RationalFit(eqx.Module):
    """Result of :func:`fit_rational`.

    Fields:
        terms: polynomial powers of p included (e.g. (0, 1, 2) for Roger's A1, A2, A3).
        poles: (n,) shared or (e, n) per-term dimensionless poles, ascending.
        coefficients: (n_terms + n, *shape) real; polynomial terms first, then lags (shared case) —
            for per-term poles (n_terms + n, *shape) with lag n of entry e at ``coefficients[nt + n, e]``.
        shared: whether the poles are shared by all entries.
        K, data, weights: the data fitted (data complex (m, *shape)).
        residuals: complex fit − data at the data points, (m, *shape).
        loss: final projected loss (``norm="l2"``) or max_k w_k |r_k| (``norm="max"``), both in units of
            the data's weighted RMS; restart_losses: (n_restarts,) of every restart (for ``norm="max"``
            the max error of each least-squares restart, the Lawson iteration starting from the best).
        certificate: :class:`StabilityCertificate`.
        norm: the error norm minimised, ``"l2"`` (weighted least squares) or ``"max"`` (minimax).
    """

    terms: tuple = eqx.field(static=True)
    poles: Array
    coefficients: Array
    shared: bool = eqx.field(static=True)
    K: Array
    data: Array
    weights: Array
    residuals: Array
    loss: Array
    restart_losses: Array
    certificate: StabilityCertificate
    norm: str = eqx.field(static=True, default="l2")

    @property
    def n_lags(self) -> int:
        return self.poles.shape[-1]

    @property
    def max_error(self) -> float:
        return float(jnp.max(jnp.abs(self.residuals)))

    def __call__(self, p) -> Array:
        """Fitted H(p), shape p.shape + data shape[1:]."""
        p = jnp.asarray(p, dtype=complex)
        flat = p.reshape(-1)
        shape = self.data.shape[1:]
        C = self.coefficients.reshape(self.coefficients.shape[0], -1)
        if self.shared:
            out = rational_basis(flat, self.poles, self.terms) @ C
        else:
            out = jax.vmap(lambda de, ce: rational_basis(flat, de, self.terms) @ ce, in_axes=(0, 1), out_axes=1)(
                self.poles, C
            )
        return out.reshape(p.shape + shape)

    def to_rfa(self) -> RationalFunctionApproximation:
        """The Roger RFA (3 + N, 3, 3) of a fit of a (3, 3) aerodynamic matrix with terms ⊆ (0, 1, 2).
        Per-term poles are realised with the union of all poles (zero coefficients elsewhere)."""
        if self.data.shape[1:] != (3, 3):
            raise ValueError(f"RationalFit.to_rfa: data shape must be (m, 3, 3), got {tuple(self.data.shape)}")
        if any(j not in (0, 1, 2) for j in self.terms):
            raise ValueError(f"RationalFit.to_rfa: terms must be within (0, 1, 2), got {self.terms}")
        nt = len(self.terms)
        poly = jnp.zeros((3, 3, 3))
        for i, j in enumerate(self.terms):
            poly = poly.at[j].set(self.coefficients[i])
        if self.shared:
            return RationalFunctionApproximation(jnp.concatenate([poly, self.coefficients[nt:]]), self.poles)
        n = self.n_lags
        e = 9
        lagA = jnp.zeros((e * n, 9))
        for k in range(e):
            lagA = lagA.at[k * n:(k + 1) * n, k].set(self.coefficients[nt:, k // 3, k % 3])
        return RationalFunctionApproximation(
            jnp.concatenate([poly, lagA.reshape(e * n, 3, 3)]), self.poles.reshape(-1)
        )


def _check_inputs(K, H, weights, n_lags, terms, init):
    K = np.asarray(K, dtype=float)
    if K.ndim != 1:
        raise ValueError(f"fit_rational: K must be 1-D, got shape {K.shape}")
    check_positive("K", K, "fit_rational: ")
    H = np.asarray(H)
    if H.shape[:1] != K.shape:
        raise ValueError(f"fit_rational: data must have leading dimension len(K) = {K.size}, got {H.shape}")
    check_finite("data", H, "fit_rational: ")
    if not isinstance(n_lags, (int, np.integer)) or n_lags < 1:
        raise ValueError(f"fit_rational: n_lags must be an integer >= 1, got {n_lags!r}")
    if len(set(terms)) != len(terms) or any(int(j) != j or j < 0 for j in terms):
        raise ValueError(f"fit_rational: terms must be distinct non-negative powers, got {terms!r}")
    need = len(terms) + n_lags + 1
    if K.size < need:
        raise ValueError(
            f"fit_rational: {K.size} K values are too few for {len(terms)} polynomial terms + {n_lags} lags "
            f"(need at least {need})"
        )
    w = np.ones_like(K) if weights is None else np.asarray(weights, dtype=float)
    if w.shape != K.shape or not np.all(np.isfinite(w)) or np.any(w < 0) or not np.any(w > 0):
        raise ValueError(f"fit_rational: weights must be finite, >= 0, not all zero, shape {K.shape}")
    if init is not None:
        init = np.asarray(init, dtype=float)
        if init.shape[-1] != n_lags or not np.all(np.isfinite(init)) or np.any(init <= 0):
            raise ValueError(f"fit_rational: init_poles must be {n_lags} finite values > 0, got {init}")
    return K, H, w, init


def fit_rational(
    K,
    H,
    n_lags: int,
    *,
    terms=(0, 1, 2),
    weights=None,
    shared: bool = True,
    init_poles=None,
    n_restarts: int = 4,
    seed: int = 0,
    steps: int = 2000,
    lbfgs_steps: int = 0,
    learning_rate: float = 0.05,
    pole_floor: float | None = None,
    norm: str = "l2",
    minimax_iterations: int = 60,
    allow_float32: bool = False,
) -> RationalFit:
    """Fit ``H(iK) ≈ Σ_j C_j (iK)^j + Σ_n C_n iK/(iK + d_n)`` by variable projection.

    Args:
        K: (m,) reduced frequencies > 0 (same units as the poles; K = Bω/U for Roger's form).
        H: complex data (m, *shape).
        n_lags: number of lag poles.
        terms: polynomial powers of p kept (Roger: (0, 1, 2); Theodorsen/admittance: (0,)).
        weights: (m,) non-negative weights over K (default uniform): Σ w |r|² for ``norm="l2"``,
            max w |r| for ``norm="max"`` (e.g. w = 1/K² targets the FD error K⁻²|ΔQ| in the minimax
            fit, w = 1/K⁴ in the least-squares one).
        shared: one set of poles for all entries (True) or per entry (False).
        init_poles: (n,) initial poles (default :func:`initial_poles`); restarts perturb them.
        n_restarts: restarts (vmapped): the first from the initial poles, the others log-normally
            perturbed by a factor e^{N(0, 0.7²)}.
        steps, lbfgs_steps, learning_rate: the :func:`identification.fit.minimise` phases (Adam → L-BFGS).
            The default is Adam only: on this smooth projected loss (a handful of poles) it reaches the
            same optimum as an added L-BFGS polish (Theodorsen: identical max error to 1e-8) at a
            fraction of the compile time; pass ``lbfgs_steps`` > 0 to polish to a tight gradient.
        pole_floor: a fitted pole at or below this (default 1e-6 min K) raises ValueError (poles driven
            to zero: a lag degenerating into a constant, the order is too high for the data).
        norm: ``"l2"`` (default): weighted least squares Σ_k w_k Σ_e |fit − H|².  ``"max"``: minimax
            (Chebyshev) fit of the worst-case error max_{k,e} w_k |fit − H| (weights then scale the
            error; zero weights exclude points) by Lawson iteratively reweighted variable projection
            started from the least-squares restarts (module docstring).  Same model, same stability
            certificate; typically a smaller max error and a larger RMS error than ``"l2"``.
        minimax_iterations: Lawson iterations of ``norm="max"`` (each a warm-started L-BFGS pole
            re-fit); the iterate with the smallest max error is returned.
        allow_float32: fit in single precision when x64 is off (default: ``ValueError``; the projected
            least-squares problem is ill-conditioned, cond ≫ 1e7, and loses the poles in float32).

    Returns:
        :class:`RationalFit` (poles ascending).
    """
    check_float64("fit_rational", "rational-function fitting", allow_float32=allow_float32)
    terms = tuple(int(j) for j in terms)
    K, H, w, init = _check_inputs(K, H, weights, n_lags, terms, init_poles)
    if n_restarts < 1:
        raise ValueError(f"fit_rational: n_restarts must be >= 1, got {n_restarts}")
    if not isinstance(norm, str) or norm not in _NORMS:
        raise ValueError(f"fit_rational: norm must be one of {_NORMS}, got norm={norm!r}")
    if norm == "max" and (not isinstance(minimax_iterations, (int, np.integer)) or minimax_iterations < 1):
        raise ValueError(f"fit_rational: minimax_iterations must be an integer >= 1, got {minimax_iterations!r}")
    user_w = jnp.asarray(w)
    if norm == "max":
        # the least-squares start minimises Σ (w |r|)², the L2 analogue of the weighted max norm max w |r|
        w = w**2
    shape = H.shape[1:]
    Y = jnp.asarray(H.reshape(K.size, -1), dtype=complex)
    e = Y.shape[1]
    p = jnp.asarray(1j * K)
    wj = jnp.asarray(w)
    d0 = initial_poles(K, n_lags) if init is None else init
    rng = np.random.default_rng(seed)
    starts = [np.asarray(d0, dtype=float)]
    for _ in range(n_restarts - 1):
        starts.append(np.asarray(d0) * np.exp(0.7 * rng.standard_normal(n_lags)))
    starts = np.stack(starts)  # (r, n)
    if not shared:
        starts = np.broadcast_to(starts[:, None, :], (n_restarts, e, n_lags)) if starts.ndim == 2 else starts
    x0 = jnp.asarray(_softplus_inv(starts))

    # normalise so that the loss is O(1) (scale-free tolerances)
    ynorm = float(np.sqrt(np.sum(w[:, None] * np.abs(np.asarray(Y)) ** 2) / np.sum(w))) or 1.0
    Yn = Y / ynorm

    xs, losses = _run_restarts(x0, p, Yn, wj, terms, shared, int(steps), int(lbfgs_steps), float(learning_rate))
    losses = jnp.where(jnp.isfinite(losses), losses, jnp.inf)
    best = int(jnp.argmin(losses))
    if norm == "max":
        # Chebyshev weights per (k, e): the user weights scale the error; points with w = 0 drop out.
        # Lawson from the best least-squares restart (the minimax poles lie close to the L2 ones);
        # restart_losses become the max errors of the least-squares restarts, loss the minimax error.
        U = jnp.broadcast_to(user_w[:, None], Yn.shape)
        losses = _restart_max_errors(xs, p, Yn, U, terms, shared)
        xs, Ws, mm = _run_lawson(xs[best:best + 1], p, Yn, U, terms, shared, int(minimax_iterations))
        if not bool(jnp.isfinite(mm[0])):
            raise ValueError("fit_rational: the minimax (Lawson) iteration failed (non-finite error)")
        best = 0
        mm_loss = mm[0]
    d = np.asarray(jax.nn.softplus(xs[best]))
    floor = 1e-6 * float(np.min(K)) if pole_floor is None else float(pole_floor)
    if not np.all(np.isfinite(d)) or np.any(d <= floor):
        raise ValueError(
            f"fit_rational: poles driven non-positive (d = {d}, floor {floor:g}); reduce n_lags or add data"
        )
    if norm == "max":
        # coefficients: the weighted least squares at the Lawson weights of the best iterate (= its
        # Chebyshev coefficients); sort the poles with their weights unaffected (weights are per entry)
        d = np.sort(d, axis=-1)
        xb = jnp.asarray(_softplus_inv(d))
        c, r = _entry_residuals(xb, p, Yn, Ws[best], terms, shared)
        c, r = c * ynorm, r * ynorm
        if shared:
            conds = [_cond(rational_basis(p, jnp.asarray(d), terms), w)]
        else:
            conds = [_cond(rational_basis(p, jnp.asarray(d[k]), terms), w) for k in range(e)]
    elif shared:
        d = np.sort(d)
        c, r = solve_rational_coefficients(p, jnp.asarray(d), Y, wj, terms)
        Phi = rational_basis(p, jnp.asarray(d), terms)
        conds = [_cond(Phi, w)]
    else:
        d = np.sort(d, axis=-1)
        cs, rs, conds = [], [], []
        for k in range(e):
            ck, rk = solve_rational_coefficients(p, jnp.asarray(d[k]), Y[:, k:k + 1], wj, terms)
            cs.append(ck[:, 0])
            rs.append(rk[:, 0])
            conds.append(_cond(rational_basis(p, jnp.asarray(d[k]), terms), w))
        c, r = jnp.stack(cs, axis=1), jnp.stack(rs, axis=1)
    cert = _certificate(d, max(conds))
    return RationalFit(
        terms=terms,
        poles=jnp.asarray(d),
        coefficients=jnp.asarray(c).reshape((c.shape[0],) + shape),
        shared=shared,
        K=jnp.asarray(K),
        data=jnp.asarray(H, dtype=complex),
        weights=user_w,
        residuals=jnp.asarray(r).reshape(H.shape),
        loss=mm_loss if norm == "max" else losses[best],
        restart_losses=losses,
        certificate=cert,
        norm=norm,
    )


@eqx.filter_jit
def _restarts_impl(x0, p, Y, w, terms, shared, steps, lbfgs_steps, learning_rate):
    def run(x):
        res = minimise(
            projected_loss,
            x,
            args=(p, Y, w, terms, shared),
            optimiser=optax.adam(learning_rate),
            steps=steps,
            lbfgs_steps=lbfgs_steps,
            gtol=1e-9,
            ftol=1e-13,
        )
        return res.params, res.loss

    return jax.vmap(run)(x0)


def _run_restarts(x0, p, Y, w, terms, shared, steps, lbfgs_steps, learning_rate):
    return _restarts_impl(x0, p, Y, w, terms, shared, steps, lbfgs_steps, learning_rate)


@eqx.filter_jit
def _lawson_impl(x0, p, Y, U, terms, shared, iterations):
    """Lawson iterations from each restart x0 (r, ...): returns the best iterate's poles, its weights
    (r, m, e) and its max error max U|r| (r,)."""

    def one(x):
        def body(carry, _):
            x, W, xb, Wb, eb = carry
            # pole re-fit on the W-weighted projected loss, scaled to O(1) by the current max error
            res = minimise(
                _weighted_loss,
                x,
                args=(p, Y, W, terms, shared),
                steps=0,
                lbfgs_steps=_LAWSON_INNER_STEPS,
                gtol=1e-10,
                ftol=1e-13,
            )
            xn = jnp.where(jnp.all(jnp.isfinite(res.params)), res.params, x)
            _, r = _entry_residuals(xn, p, Y, W, terms, shared)
            a = U * jnp.abs(r)
            err = jnp.max(a)
            ok = jnp.isfinite(err)
            better = ok & (err < eb)
            xb, Wb, eb = jnp.where(better, xn, xb), jnp.where(better, W, Wb), jnp.where(better, err, eb)
            # Lawson update, normalised so that the next inner loss is O(1)
            Wn = W * a / jnp.maximum(err, 1e-300)
            # floor (relative 1e-12, only where U > 0): keeps every entry's solve non-singular, e.g. an
            # all-zero entry fitted exactly (r = 0 would zero its weights); negligible at the fixed point
            Wn = jnp.where(U > 0, jnp.maximum(Wn, _LAWSON_FLOOR * jnp.max(Wn)), 0.0)
            Wn = Wn / (jnp.sum(Wn) * jnp.maximum(err, 1e-300) ** 2)
            Wn = jnp.where(ok & jnp.all(jnp.isfinite(Wn)), Wn, W)
            return (jnp.where(ok, xn, x), Wn, xb, Wb, eb), err

        # initial weights: those of the least-squares start (U², uniform dual weights), scaled as in the loop
        _, r0 = _entry_residuals(x, p, Y, U**2, terms, shared)
        e0 = jnp.max(U * jnp.abs(r0))
        W0 = U**2 / (jnp.sum(U**2) * e0**2)
        carry = (x, W0, x, W0, e0)
        (_, _, xb, Wb, eb), _ = jax.lax.scan(body, carry, None, length=iterations)
        return xb, Wb, eb

    return jax.vmap(one)(x0)


@eqx.filter_jit
def _restart_max_errors(xs, p, Y, U, terms, shared):
    """max U|r| of each least-squares restart (coefficients with their weights U²)."""
    e = jax.vmap(lambda x: jnp.max(U * jnp.abs(_entry_residuals(x, p, Y, U**2, terms, shared)[1])))(xs)
    return jnp.where(jnp.isfinite(e), e, jnp.inf)


def _run_lawson(x0, p, Y, U, terms, shared, iterations):
    return _lawson_impl(x0, p, Y, U, terms, shared, iterations)


def _cond(Phi, w):
    sw = np.sqrt(np.asarray(w))[:, None]
    A = np.concatenate([sw * np.asarray(Phi).real, sw * np.asarray(Phi).imag])
    A = A / np.where(np.linalg.norm(A, axis=0) > 0, np.linalg.norm(A, axis=0), 1.0)
    return float(np.linalg.cond(A))


def _certificate(d, cond):
    d = np.asarray(d, dtype=float)
    flat = d.reshape(-1, d.shape[-1])
    sep = 1.0
    for row in flat:
        if row.size > 1:
            s = np.sort(row)
            sep = min(sep, float(np.min(np.diff(s) / s[1:])))
    return StabilityCertificate(
        stable=bool(np.all(d > 0)), min_pole=float(np.min(d)), min_separation=sep, condition=cond
    )


def fit_theodorsen(n_lags: int, k=None, *, allow_float32: bool = False, **kw
                   ) -> tuple[RationalFit, np.ndarray, np.ndarray]:
    """Fit Theodorsen's ``C(k) ≈ c0 + Σ c_n ik/(ik + b_n)`` on ``k`` (default 400 log-spaced points in
    [0.01, 10]); the variable here is ``ik`` (poles b_n in k).  Returns (fit, amplitudes a_n = −c_n,
    poles b_n) — the R.T. Jones form ``1 − Σ a_n ik/(ik + b_n)`` when c0 ≈ 1.

    For given poles the coefficients come from the core's linear solve
    (:func:`jaxaero.aero.rational.solve_rational_coefficients`), the one behind
    :func:`jaxaero.aero.rational.fit_theodorsen_lags` (fixed poles, c0 fixed at 1); here the poles are
    optimised as well (variable projection) and c0 is free.  Float64 required unless ``allow_float32``."""
    check_float64("fit_theodorsen", "rational-function fitting", allow_float32=allow_float32)
    k = np.geomspace(0.01, 10.0, 400) if k is None else np.asarray(k, dtype=float)
    C = np.asarray(theodorsen(k))
    fit = fit_rational(k, C, n_lags, terms=(0,), allow_float32=allow_float32, **kw)
    return fit, -np.asarray(fit.coefficients[1:]), np.asarray(fit.poles)


def fit_flutter_derivatives(K, fd, n_lags: int, *, shared: bool = True, relative: bool = True, **kw) -> RationalFit:
    """Roger fit of the aerodynamic matrix ``Q(iK) = K²(S_FD + i D_FD)`` from scanlan-up FDs (m, 3, 6)
    at reduced frequencies K = Bω/U (m,).  With ``relative`` each entry is scaled by its largest |Q| so
    that every FD counts equally (the scaling is undone in the returned coefficients); all-zero entries
    (e.g. an unmeasured drag row) are fitted as zero.  ``fit.to_rfa()`` gives the RFA."""
    check_float64("fit_flutter_derivatives", "rational-function fitting", allow_float32=kw.get("allow_float32", False))
    K = np.asarray(K, dtype=float)
    fd = np.asarray(fd, dtype=float)
    if fd.shape != K.shape + (3, 6):
        raise ValueError(f"fit_flutter_derivatives: fd must have shape {K.shape + (3, 6)}, got {fd.shape}")
    if not np.all(np.isfinite(fd)):
        raise ValueError("fit_flutter_derivatives: fd contains non-finite values")
    S, D = (np.asarray(a) for a in fd_to_matrices(fd))
    Q = (K**2)[:, None, None] * (S + 1j * D)
    if not relative:
        return fit_rational(K, Q, n_lags, shared=shared, **kw)
    s = np.max(np.abs(Q), axis=0)
    s = np.where(s > 0, s, 1.0)
    fit = fit_rational(K, Q / s, n_lags, shared=shared, **kw)
    return eqx.tree_at(
        lambda f: (f.coefficients, f.data, f.residuals),
        fit,
        (fit.coefficients * s[None], fit.data * s[None], fit.residuals * s[None]),
    )


def fit_admittance(K, chi, n_lags: int, **kw) -> tuple[AdmittanceRFA, RationalFit]:
    """Admittance RFA ``χ_jc(p) ≈ C0_jc + Σ_n C_{n,jc} p/(p + e_n)`` with poles shared by all entries,
    fitted to complex admittances ``chi`` (m, 3, 3) (rows D, L, M; columns u, v, w) at K = ωB/U (m,).
    Returns (:class:`~jaxaero.aero.rational.AdmittanceRFA`, the :class:`RationalFit`)."""
    check_float64("fit_admittance", "rational-function fitting", allow_float32=kw.get("allow_float32", False))
    chi = np.asarray(chi)
    if chi.shape[1:] != (3, 3):
        raise ValueError(f"fit_admittance: chi must have shape (m, 3, 3), got {chi.shape}")
    fit = fit_rational(K, chi, n_lags, terms=(0,), **kw)
    return AdmittanceRFA(fit.coefficients, fit.poles), fit
