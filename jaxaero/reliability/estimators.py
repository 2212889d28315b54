"""Estimators of P_f = P(g(u) < 0), u ~ N(0, I): vmapped Monte Carlo, FORM, SORM, importance sampling.

* :func:`monte_carlo` — n samples in ONE compiled call (``jax.lax.map`` over chunks of ``chunk`` samples,
  each chunk vmapped), every sample's outcome kept (safe / failure / undetermined, and the flutter status),
  P̂_f = n_fail / n_determined with the Wilson score interval, and the bounds that count every undetermined
  sample as safe or as failed.  The chunk is capped by :func:`lapack_inline_chunk` (below).
* :func:`form` — HL-RF iteration u_{k+1} = [(∇g·u_k − g)/|∇g|²] ∇g with exact gradients (through the
  implicit adjoint of the flutter root), with step halving when g is undetermined or the merit
  |u|² + c|g| does not decrease: reliability index β = |u*|, P_f ≈ Φ(−β), design point u* (and x*),
  α = −∇g/|∇g| (α = u*/β at convergence) and importance factors α_i².
* :func:`sorm` — principal curvatures κ_i of the limit-state surface at u* from the exact Hessian of g
  (rotated so that the last axis is α, scaled by 1/|∇g|; κ > 0 when the surface curves away from the
  origin): Breitung P_f ≈ Φ(−β) Π(1 + βκ_i)^{−1/2} and Tvedt's three-term formula.
* :func:`importance_sampling` — samples from N(u*, I), weights φ(u)/φ(u − u*) = exp(−u·u* + β²/2).
* :func:`beta_sensitivities` — dβ/dθ = (∂g/∂θ)(u*; θ) / |∇_u g(u*)| for every array θ of the limit
  state (distribution parameters, design variables in the system) — the envelope theorem applied to
  β = min |u| s.t. g(u; θ) = 0 — and dP_f/dθ = −φ(β) dβ/dθ.

Chunk size and the CPU LAPACK deadlock (jaxlib 0.10.x).  On the CPU backend every batched linear-algebra
op (``jnp.linalg.solve``/``eig``… → the ``lapack_*_ffi`` custom calls) is one call over the whole vmapped
batch.  jaxlib 0.10 splits such a call over the XLA intra-op thread pool (``jax::ParallelBatchMap``) when
its batch exceeds ⌈200 000 / w⌉ matrices, w = m·n·k the kernel's per-matrix work (n³ for an n × n
factorisation), and the calling thread — itself a pool worker — then *blocks* until its pieces are done.
XLA runs independent ops of the chunk body concurrently on the same pool, so when every pool worker
(2 on a 2-core machine) sits in such a wait, nobody is left to run the pieces: the process hangs with all
threads on a futex (native stacks: ``BlockingCounter::Wait ← ParallelBatchMap ← lapack_dtrsm_ffi``).  It
needs two concurrent split calls, hence "some chunkings, sometimes"; the 12-mode span model (eight 26 × 26
LU factorisations per sample) splits from 2 samples a chunk, the 2-mode section from 155.  Calls
whose batch is at most the threshold run inline on the calling thread and cannot deadlock, so
:func:`lapack_inline_chunk` lowers the vmapped limit state once (abstract shapes, nothing is run), reads
every ``lapack_*`` custom call's batch per sample and matrix shapes, and returns the largest chunk that
keeps all of them inline; :func:`evaluate_batch` (and so :func:`monte_carlo`, :func:`importance_sampling`)
never uses a larger chunk.  The flutter solves are LAPACK-bound, so the small chunk costs ~20 % (12-mode:
chunks of 1 and 4, 9.2 and 11.6 samples/s on a loaded 2-core machine, one process).  Other backends have
no ``lapack_*`` calls and keep the requested chunk.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import ndtr
from scipy import stats

from .._batching import LAPACK_INLINE_WORK, PROBE, max_inline_batch
from .._repr import result_repr
from .._results import RESULTS
from .limit_state import FAILURE, SAFE, UNDETERMINED

__all__ = [
    "FORMResult",
    "ISResult",
    "MCResult",
    "SORMResult",
    "beta_sensitivities",
    "form",
    "importance_sampling",
    "monte_carlo",
    "sorm",
    "wilson_interval",
]


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k/n."""
    if n <= 0:
        return (float("nan"), float("nan"))
    z = float(stats.norm.ppf(0.5 + confidence / 2))
    p = k / n
    den = 1 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, c - h), min(1.0, c + h))


class MCResult(eqx.Module):
    """Monte Carlo outcome (concrete NumPy arrays): ``pf`` (n_fail/n_determined), ``ci`` (Wilson,
    ``confidence``), ``pf_bounds`` (undetermined counted safe / failed), counts, per-sample ``g``,
    ``capacity`` (U_cr etc., m/s), ``demand`` (m/s), ``status`` (flutter status codes), ``outcome``,
    ``seconds`` (wall time, compilation included) and ``chunk`` (samples vmapped together)."""

    pf: float
    ci: tuple
    pf_bounds: tuple
    n: int
    n_fail: int
    n_undetermined: int
    status_counts: dict
    g: np.ndarray
    capacity: np.ndarray
    demand: np.ndarray
    status: np.ndarray
    outcome: np.ndarray
    seconds: float
    chunk: int

    __repr__ = result_repr(units={"capacity": "m/s", "demand": "m/s", "seconds": "s"}, extra={"beta": "(-)"},
                           skip=("outcome",))

    @property
    def beta(self) -> float:
        """Generalised reliability index −Φ⁻¹(P̂_f)."""
        return float(-stats.norm.ppf(self.pf)) if 0 < self.pf < 1 else float("nan")


#: Default upper bound of the chunk (samples vmapped together).
DEFAULT_CHUNK = 2048


def lapack_inline_chunk(limit_state, cap: int = DEFAULT_CHUNK) -> int:
    """Largest chunk (≤ ``cap``) for which every batched LAPACK call of the vmapped ``limit_state.evaluate``
    runs inline on the CPU backend, i.e. cannot enter jaxlib's blocking ``ParallelBatchMap`` (module
    docstring).  The limit state is lowered for a probe batch of abstract shapes (nothing is computed).
    A call with per-matrix work w and b matrices per sample admits chunks c with c·b ≤ ⌈200 000 / w⌉;
    w = m·n·k for a triangular solve A (k × k) · X = B (m × n), else m·n·max(m, n) of its largest operand
    (the kernels' own estimate for square matrices, an upper bound otherwise).  Calls whose batch does not
    grow with the samples do not limit the chunk.  At least 1; ``cap`` when there is no LAPACK call (other
    backends)."""
    cap = int(cap)
    if cap < 1:
        raise ValueError(f"lapack_inline_chunk: cap must be >= 1, got {cap!r}")
    params, static = eqx.partition(limit_state, eqx.is_array)
    abstract = jax.tree_util.tree_map(lambda x: jax.ShapeDtypeStruct(jnp.shape(x), jnp.result_type(x)), params)
    u = jax.ShapeDtypeStruct((PROBE, limit_state.dim), jnp.result_type(float))

    def batch(p, uu):
        return jax.vmap(eqx.combine(p, static).evaluate)(uu)

    return max_inline_batch(jax.jit(batch).lower(abstract, u).as_text(), cap)


@eqx.filter_jit
def _evaluate_chunks(limit_state, u, chunk: int):
    return jax.lax.map(limit_state.evaluate, u, batch_size=min(int(chunk), u.shape[0]))


#: Blocks of a sampling run with a progress bar (each block one call of the same compiled program).
PROGRESS_BLOCKS = 20


def _evaluate_with_progress(limit_state, u, chunk: int, progress: bool, desc: str):
    """:func:`_evaluate_chunks` of ``u``, in host-side blocks of whole chunks (equal shapes: one compiled
    program, the last block padded) when a progress bar is drawn (:mod:`jaxaero._progress`); one call
    otherwise.  Each sample is evaluated on its own (vmapped), so the split does not change outcomes."""
    from .._progress import progress_bar, wanted

    n = u.shape[0]
    if not wanted(progress) or n <= chunk:
        return jax.block_until_ready(_evaluate_chunks(limit_state, u, chunk))
    block = chunk * max(1, -(-n // (chunk * PROGRESS_BLOCKS)))
    parts = []
    with progress_bar(n, desc, progress, unit="sample") as bar:
        for start in range(0, n, block):
            ub = u[start:start + block]
            m = ub.shape[0]
            if m < block:
                ub = jnp.concatenate([ub, jnp.repeat(ub[-1:], block - m, axis=0)])
            out = jax.block_until_ready(_evaluate_chunks(limit_state, ub, chunk))
            parts.append(jax.tree_util.tree_map(lambda a, m=m: np.asarray(a)[:m], out))
            bar.update(m)
    return jax.tree_util.tree_map(lambda *a: np.concatenate(a), *parts)


def evaluate_batch(limit_state, u, chunk: int | None = None):
    """Outcomes of ``limit_state`` at the rows of u (n, dim) in one compiled call: ``jax.lax.map`` over
    chunks of rows, each chunk vmapped (every sample keeps its own status).  The chunk is
    ``min(chunk, lapack_inline_chunk(limit_state))`` (``chunk`` default 2048): large enough to vectorise,
    small enough that no batched LAPACK call can deadlock the CPU runtime (module docstring)."""
    return _evaluate_chunks(limit_state, u, _chunk(limit_state, chunk, "evaluate_batch"))


def _chunk(limit_state, chunk, where):
    cap = DEFAULT_CHUNK if chunk is None else int(chunk)
    if cap < 1:
        raise ValueError(f"{where}: chunk must be >= 1, got {chunk!r}")
    return lapack_inline_chunk(limit_state, cap)


def monte_carlo(limit_state, n: int, key=None, *, chunk: int | None = None, confidence: float = 0.95,
                progress: bool = False) -> MCResult:
    """Crude Monte Carlo of P(g < 0) with ``n`` samples of u ~ N(0, I) in one compiled call (chunks of at
    most ``chunk`` samples vmapped, :func:`evaluate_batch`); ``key`` a ``jax.random`` key (default
    ``PRNGKey(0)``).  ``progress=True`` draws a progress bar on a terminal (the samples then run in
    :data:`PROGRESS_BLOCKS` calls of the same compiled program)."""
    import time

    if int(n) < 1:
        raise ValueError(f"monte_carlo: n must be >= 1, got {n!r}")
    key = jax.random.PRNGKey(0) if key is None else key
    t0 = time.perf_counter()
    u = jax.random.normal(key, (int(n), limit_state.dim))
    c = _chunk(limit_state, chunk, "monte_carlo")
    out = _evaluate_with_progress(limit_state, u, c, progress, "Monte Carlo")
    seconds = time.perf_counter() - t0
    outcome = np.asarray(out.outcome)
    n_fail = int(np.sum(outcome == FAILURE))
    n_und = int(np.sum(outcome == UNDETERMINED))
    n_det = int(n) - n_und
    pf = n_fail / n_det if n_det else float("nan")
    codes = np.asarray(out.status)
    names = {int(it._value): name for name, it in RESULTS._name_to_item.items()}
    counts = {names.get(int(c), str(int(c))): int(np.sum(codes == c)) for c in np.unique(codes)}
    return MCResult(pf=pf, ci=wilson_interval(n_fail, n_det, confidence),
                    pf_bounds=(n_fail / int(n), (n_fail + n_und) / int(n)), n=int(n), n_fail=n_fail,
                    n_undetermined=n_und, status_counts=counts, g=np.asarray(out.g),
                    capacity=np.asarray(out.capacity), demand=np.asarray(out.demand), status=codes,
                    outcome=outcome, seconds=seconds, chunk=min(c, int(n)))


# --------------------------------------------------------------------------------------------- FORM


class FORMResult(eqx.Module):
    """FORM outcome: ``beta``, ``pf`` = Φ(−β), design point ``u_star`` (standard normal) and ``x_star``
    (physical values), ``alpha`` (unit vector −∇g/|∇g| at u*), ``importance`` α_i² (sum 1),
    ``grad_norm`` |∇g(u*)|, ``g_star`` (g at u*, ≈ 0), ``n_iter``, ``n_evaluations`` (g + ∇g), ``converged``."""

    beta: float
    pf: float
    u_star: np.ndarray
    x_star: dict
    alpha: np.ndarray
    importance: np.ndarray
    grad_norm: float
    g_star: float
    n_iter: int
    n_evaluations: int
    converged: bool
    history: np.ndarray

    __repr__ = result_repr(skip=("history",))


@eqx.filter_jit
def _value_and_grad(limit_state, u):
    return jax.value_and_grad(limit_state)(u)


def form(limit_state, u0=None, *, tol: float = 1e-6, max_iter: int = 50) -> FORMResult:
    """First-order reliability method by HL-RF with exact gradients (module docstring).  Converged when
    the step |Δu| < tol (1 + |u|) and |g| < tol (1 + |g(u0)|)."""
    n = limit_state.dim
    u = jnp.zeros(n) if u0 is None else jnp.asarray(u0, dtype=float)
    g, dg = _value_and_grad(limit_state, u)
    if not np.isfinite(float(g)):
        raise ValueError("form: the limit state is undetermined at the starting point (g is NaN); "
                         "check the flutter search range (U_max) and the nominal system")
    g0 = abs(float(g))
    n_eval = 1
    hist = [np.asarray(u)]
    converged = False
    c = 2.0 * float(jnp.linalg.norm(u) / max(float(jnp.linalg.norm(dg)), 1e-300)) + 10.0
    it = 0
    for it in range(1, max_iter + 1):
        gn2 = float(dg @ dg)
        if not gn2 > 0:
            raise ValueError("form: zero gradient of the limit state (e.g. no instability below U_max)")
        target = ((float(dg @ u) - float(g)) / gn2) * dg
        step = target - u
        c = max(c, 2.0 * float(jnp.linalg.norm(u)) / math.sqrt(gn2))
        merit0 = 0.5 * float(u @ u) + c * abs(float(g))
        t = 1.0
        for _ in range(12):
            un = u + t * step
            gn, dgn = _value_and_grad(limit_state, un)
            n_eval += 1
            if np.isfinite(float(gn)) and 0.5 * float(un @ un) + c * abs(float(gn)) <= merit0 + 1e-12 * (1 + merit0):
                break
            t *= 0.5
        du = float(jnp.linalg.norm(un - u))
        u, g, dg = un, gn, dgn
        hist.append(np.asarray(u))
        if du < tol * (1 + float(jnp.linalg.norm(u))) and abs(float(g)) < tol * (1 + g0):
            converged = True
            break
    gnorm = float(jnp.linalg.norm(dg))
    alpha = -np.asarray(dg) / gnorm
    beta = float(np.sign(float(alpha @ np.asarray(u))) * jnp.linalg.norm(u))
    x_star = {k: float(v) for k, v in limit_state.physical(u).items()}
    return FORMResult(beta=beta, pf=float(ndtr(-beta)), u_star=np.asarray(u), x_star=x_star, alpha=alpha,
                      importance=alpha**2, grad_norm=gnorm, g_star=float(g), n_iter=it, n_evaluations=n_eval,
                      converged=converged, history=np.stack(hist))


# --------------------------------------------------------------------------------------------- SORM


class SORMResult(eqx.Module):
    """SORM outcome: principal ``curvatures`` κ_i (1/unit of u), ``pf_breitung``, ``pf_tvedt`` and the
    generalised indices ``beta_breitung``, ``beta_tvedt`` = −Φ⁻¹(P_f); NaN where 1 + βκ_i ≤ 0."""

    beta_form: float
    curvatures: np.ndarray
    pf_breitung: float
    pf_tvedt: float
    beta_breitung: float
    beta_tvedt: float

    __repr__ = result_repr()


@eqx.filter_jit
def _hessian(limit_state, u):
    return jax.hessian(limit_state)(u)


def principal_curvatures(hessian, grad):
    """Principal curvatures of {g = 0} at a point with gradient ``grad`` and Hessian ``hessian``: the
    eigenvalues of the Hessian / |∇g| restricted to the tangent plane (module docstring)."""
    H = np.asarray(hessian, dtype=float)
    gr = np.asarray(grad, dtype=float)
    n = gr.shape[0]
    alpha = -gr / np.linalg.norm(gr)
    e = np.zeros(n)
    e[-1] = 1.0
    v = alpha - e
    R = np.eye(n) if np.linalg.norm(v) < 1e-14 else np.eye(n) - 2.0 * np.outer(v, v) / (v @ v)  # R α = e_n
    A = R @ H @ R.T / np.linalg.norm(gr)
    A = 0.5 * (A + A.T)
    return np.linalg.eigvalsh(A[: n - 1, : n - 1]) if n > 1 else np.zeros(0)


def sorm_probabilities(beta: float, kappa) -> tuple[float, float]:
    """(Breitung, Tvedt) failure probabilities for index β and principal curvatures κ (NaN where
    1 + βκ ≤ 0)."""
    kappa = np.asarray(kappa, dtype=float)
    if np.any(1 + beta * kappa <= 0) or np.any(1 + (beta + 1) * kappa <= 0):
        return float("nan"), float("nan")
    Phi = stats.norm.cdf(-beta)
    phi = stats.norm.pdf(beta)
    p1 = np.prod((1 + beta * kappa) ** -0.5)
    breitung = Phi * p1
    a2 = (beta * Phi - phi) * (p1 - np.prod((1 + (beta + 1) * kappa) ** -0.5))
    a3 = (beta + 1) * (beta * Phi - phi) * (p1 - np.real(np.prod((1 + (beta + 1j) * kappa.astype(complex)) ** -0.5)))
    return float(breitung), float(breitung + a2 + a3)


def sorm(limit_state, form_result: FORMResult) -> SORMResult:
    """SORM at the FORM design point from the exact Hessian of g (module docstring)."""
    u = jnp.asarray(form_result.u_star)
    H = _hessian(limit_state, u)
    _, dg = _value_and_grad(limit_state, u)
    kappa = principal_curvatures(H, dg)
    b = form_result.beta
    pb, pt = sorm_probabilities(b, kappa)

    def idx(p):
        return float(-stats.norm.ppf(p)) if np.isfinite(p) and 0 < p < 1 else float("nan")

    return SORMResult(beta_form=b, curvatures=kappa, pf_breitung=pb, pf_tvedt=pt, beta_breitung=idx(pb),
                      beta_tvedt=idx(pt))


# -------------------------------------------------------------------------------- importance sampling


class ISResult(eqx.Module):
    """Importance sampling outcome: ``pf``, coefficient of variation ``cov``, ``ci`` (normal approx.),
    ``n``, ``n_undetermined`` (weights of undetermined samples counted as safe), ``seconds``."""

    pf: float
    cov: float
    ci: tuple
    n: int
    n_undetermined: int
    seconds: float

    __repr__ = result_repr(units={"seconds": "s"})


def importance_sampling(limit_state, center, n: int, key=None, *, chunk: int | None = None,
                        confidence: float = 0.95, progress: bool = False) -> ISResult:
    """P(g < 0) by importance sampling from N(center, I) (``center`` e.g. the FORM design point);
    ``progress`` as in :func:`monte_carlo`."""
    import time

    key = jax.random.PRNGKey(1) if key is None else key
    t0 = time.perf_counter()
    center = jnp.asarray(center, dtype=float)
    u = jax.random.normal(key, (int(n), limit_state.dim)) + center[None, :]
    out = _evaluate_with_progress(limit_state, u, _chunk(limit_state, chunk, "importance_sampling"), progress,
                                  "importance sampling")
    seconds = time.perf_counter() - t0
    outcome = np.asarray(out.outcome)
    w = np.exp(np.asarray(-u @ center + 0.5 * center @ center))
    y = np.where(outcome == FAILURE, w, 0.0)
    pf = float(y.mean())
    sd = float(y.std(ddof=1) / math.sqrt(n)) if n > 1 else float("nan")
    z = float(stats.norm.ppf(0.5 + confidence / 2))
    return ISResult(pf=pf, cov=sd / pf if pf > 0 else float("nan"), ci=(max(0.0, pf - z * sd), pf + z * sd),
                    n=int(n), n_undetermined=int(np.sum(outcome == UNDETERMINED)), seconds=seconds)


# ----------------------------------------------------------------------------------------- sensitivity


def beta_sensitivities(limit_state, form_result: FORMResult):
    """dβ/dθ for every inexact array θ of ``limit_state`` (a pytree like it; distribution parameters in
    ``limit_state.variables``, design variables in ``limit_state.system``): (∂g/∂θ)(u*)/|∇_u g(u*)|
    (module docstring).  Multiply by −φ(β) for dP_f/dθ."""
    u = jnp.asarray(form_result.u_star)
    grads = _param_grad(limit_state, u)
    # β = α·u* with α = −∇g/|∇g|: the limit-state plane moves by (∂g/∂θ) dθ/|∇g| along α (either sign of β)
    return jax.tree_util.tree_map(lambda d: d / form_result.grad_norm, grads)


@eqx.filter_jit
def _param_grad(limit_state, u):
    return eqx.filter_grad(lambda ls: ls(u))(limit_state)


__all__ += ["evaluate_batch", "lapack_inline_chunk", "LAPACK_INLINE_WORK", "DEFAULT_CHUNK", "SAFE", "FAILURE",
            "UNDETERMINED", "principal_curvatures", "sorm_probabilities"]
