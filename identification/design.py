"""Design of experiments through the simulator: which tests identify the chosen parameters best (issue #27).

For a candidate test c (a :class:`~identification.simulator.ForcedMotionRecord` or
:class:`~identification.simulator.ResponseRecord` whose measured data are irrelevant: only its motion,
wind, sampling, components, noise scales σ and weight are used), the Fisher information of the free
physical parameter entries p (m of them) under white Gaussian noise is

    F_c = J_cᵀ J_c,    J_c = ∂ρ_c/∂p,    ρ_{c,k,j} = √w_c · ŷ_{c,k,j}(p) / σ_{c,j}   (k ≥ discard),

ŷ the simulated forces or responses (the same residual scaling as
:func:`~identification.simulator.fit_through_simulator`, so F⁻¹ is the covariance such a fit would state
for noise σ).  A campaign S of n tests (with optional ``base`` tests already done) has F_S = F_base +
Σ_{c∈S} F_c, and the design maximises

* ``criterion="D"``: log det F_S (D-optimal: the smallest joint confidence ellipsoid), or
* ``criterion="A"``: −trace F_S⁻¹ (A-optimal: the smallest sum of the parameter variances),

over subsets of the candidates (without repetition): exhaustively when the number of subsets is at most
``exhaustive_limit``, else by greedy forward selection followed by Fedorov exchange passes (swap a chosen
and an unchosen candidate while the criterion improves) — a local optimum.  Candidates of one pytree
structure (same length and sampling) are vmapped in one compiled Jacobian.

Parameters are named as for :func:`~identification.simulator.fit_through_simulator` (paths with an
optional transform whose ``mask`` selects entries; the transform's domain is irrelevant here: the design
is evaluated at the nominal ``target``, in physical units).
"""

from __future__ import annotations

import itertools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .simulator import ForcedMotionRecord, ResponseRecord, _anonymous, _groups, _params, _stack

__all__ = ["DesignResult", "fisher_information", "design_experiment", "design_criterion"]


class DesignResult(eqx.Module):
    """Outcome of :func:`design_experiment`: ``indices`` the chosen candidates (sorted), ``score`` the
    criterion there, ``fisher`` (m, m) the campaign's information F_S, ``candidate_fisher`` (N, m, m),
    ``names`` the free entries as (parameter, flat index), ``criterion``, ``exhaustive`` (whether every
    subset was scored)."""

    indices: tuple
    score: float
    fisher: np.ndarray
    candidate_fisher: np.ndarray
    names: list
    criterion: str = eqx.field(static=True)
    exhaustive: bool = eqx.field(static=True)

    @property
    def covariance(self) -> np.ndarray:
        """F_S⁻¹: the parameter covariance a fit of the designed campaign would state (noise σ)."""
        return np.linalg.inv(self.fisher)


def design_criterion(F, criterion: str = "D") -> float:
    """log det F (``"D"``) or −trace F⁻¹ (``"A"``); −inf where F is not positive definite."""
    F = np.asarray(F, dtype=float)
    sign, logdet = np.linalg.slogdet(F)
    if not sign > 0 or not math.isfinite(logdet):
        return -math.inf
    if criterion == "D":
        return float(logdet)
    if criterion == "A":
        return float(-np.trace(np.linalg.inv(F)))
    raise ValueError(f"design criterion = {criterion!r}: expected 'D' or 'A'")


def _coupled(records):
    kinds = {type(r) for r in records}
    if not kinds <= {ForcedMotionRecord, ResponseRecord} or len(kinds) != 1:
        raise ValueError("design: candidates must all be ForcedMotionRecord or all ResponseRecord, got "
                         f"{sorted(k.__name__ for k in kinds)}")
    return kinds == {ResponseRecord}


def fisher_information(target, records, params) -> tuple[np.ndarray, list]:
    """(F (N, m, m), names): the Fisher information of each record (module docstring) at ``target`` for
    the free entries of ``params`` (``{path: transform}`` as for ``fit_through_simulator``), and the
    entries as (parameter, flat index)."""
    records = [records] if isinstance(records, (ForcedMotionRecord, ResponseRecord)) else list(records)
    if not records:
        raise ValueError("fisher_information: no records")
    coupled = _coupled(records)
    if coupled and not (isinstance(target, tuple) and len(target) == 2):
        raise ValueError("fisher_information: response records need target = (structure, model)")
    plist = _params(target, params)
    names = [(p.name, int(j)) for p in plist for j in p.free]
    p0 = jnp.concatenate([jnp.asarray(p.p0).reshape(-1)[p.free] for p in plist])
    wheres = [p.where for p in plist]

    def apply(pvec):
        leaves, i = [], 0
        for p in plist:
            k = p.free.size
            leaves.append(jnp.asarray(p.p0).reshape(-1).at[p.free].set(pvec[i:i + k]).reshape(p.shape))
            i += k
        return eqx.tree_at(lambda t: [w(t) for w in wheres], target, leaves)

    def scaled(rec, pvec):
        pred, _ = rec.predict(apply(pvec))
        comps = rec.components if isinstance(rec, ForcedMotionRecord) else rec.dofs
        sig = rec.sigma[jnp.asarray(comps)]
        sig = sig.reshape((1,) * (pred.ndim - 1) + sig.shape)
        n = pred.shape[0]
        mask = (jnp.arange(n) >= rec.discard).astype(pred.dtype).reshape((n,) + (1,) * (pred.ndim - 1))
        return (jnp.sqrt(rec.weight) * mask * pred / sig).reshape(-1)

    @eqx.filter_jit
    def group_fisher(stacked):
        def one(rec):
            J = jax.jacfwd(lambda pv: scaled(rec, pv))(p0)
            return J.T @ J
        return jax.vmap(one)(stacked)

    anonymous = [_anonymous(r) for r in records]
    F = np.zeros((len(records), p0.size, p0.size))
    for g in _groups(anonymous):
        F[np.asarray(g)] = np.asarray(group_fisher(_stack([anonymous[i] for i in g])))
    return F, names


def design_experiment(target, candidates, params, n: int, *, criterion: str = "D", base=None,
                      exhaustive_limit: int = 20000, max_passes: int = 20) -> DesignResult:
    """Choose ``n`` of ``candidates`` (records; module docstring) maximising the ``criterion`` ("D" or
    "A") of the Fisher information of the free entries of ``params`` at ``target``, with the information
    of the ``base`` records (tests already in the campaign) added.  Exhaustive over the subsets when
    there are at most ``exhaustive_limit`` of them, else greedy + exchange (at most ``max_passes``)."""
    candidates = list(candidates)
    if not (isinstance(n, int) and 1 <= n <= len(candidates)):
        raise ValueError(f"design_experiment: n = {n!r}: expected an int in 1 … {len(candidates)} (the candidates)")
    design_criterion(np.eye(1), criterion)  # checks the criterion's name
    Fc, names = fisher_information(target, candidates, params)
    m = Fc.shape[1]
    F0 = np.zeros((m, m))
    if base:
        F0 = fisher_information(target, list(base), params)[0].sum(axis=0)

    def score(idx):
        return design_criterion(F0 + Fc[list(idx)].sum(axis=0), criterion)

    N = len(candidates)
    exhaustive = math.comb(N, n) <= exhaustive_limit
    if exhaustive:
        best, best_s = None, -math.inf
        for idx in itertools.combinations(range(N), n):
            s = score(idx)
            if s > best_s or best is None:
                best, best_s = idx, s
        chosen = list(best)
    else:
        chosen = []
        for _ in range(n):  # greedy: a tiny ridge ranks the first picks while F is still singular
            ridge = 1e-12 * max(float(np.max(np.abs(Fc))), 1e-300) * np.eye(m)
            rest = [c for c in range(N) if c not in chosen]
            chosen.append(max(rest, key=lambda c: design_criterion(F0 + ridge + Fc[chosen + [c]].sum(axis=0),
                                                                   criterion)))
        best_s = score(chosen)
        for _ in range(max_passes):  # Fedorov exchange
            improved = False
            for i in range(n):
                for c in range(N):
                    if c in chosen:
                        continue
                    trial = chosen[:i] + [c] + chosen[i + 1:]
                    s = score(trial)
                    if s > best_s + 1e-12 * max(1.0, abs(best_s)):
                        chosen, best_s, improved = trial, s, True
            if not improved:
                break
    idx = tuple(sorted(int(c) for c in chosen))
    return DesignResult(idx, float(best_s), F0 + Fc[list(idx)].sum(axis=0), Fc, names, criterion, bool(exhaustive))

