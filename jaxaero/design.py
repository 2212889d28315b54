"""Gradient-based aeroelastic design through the differentiable flutter solver.

* :class:`TMDStructure` — a modal structure with tuned mass dampers attached (the TMD degrees of freedom
  are added to the modal equations), differentiable in every TMD parameter;
* :func:`optimise_tmd` — maximise U_cr over the TMD parameters subject to box bounds and a mass budget,
  projected Adam (optax) on exact gradients of U_cr (implicit function theorem, :mod:`jaxaero.flutter`);
* :func:`grid_search_tmd` — the brute-force check: U_cr on a (μ, f, ζ) grid in one vmapped call;
* :func:`rbdo` — reliability-based design: minimise an objective of design variables subject to
  β(d) ≥ β_target, with β and dβ/dd from FORM (:func:`jaxaero.reliability.form`,
  :func:`jaxaero.reliability.beta_sensitivities`) in SciPy's SLSQP.

TMD model (vertical dampers).  TMD j of mass m_j = μ_j m_ref (kg, per metre for a section model),
frequency f_j (Hz) and damping ratio ζ_j is attached at span coordinate x_j (m) and lateral offset e_j
(m, downstream of the rotation axis, so a nose-up rotation θ lowers it: attachment displacement
z − e θ, as in :func:`jaxaero.structure.typical_section`).  With ψ_j (n_modes,) the attachment
displacement per unit modal coordinate (mode shapes interpolated linearly at x_j) and w_j the absolute
TMD displacement, the equations of (η, w) are

    M = [[M_s, 0], [0, diag m]],
    K = [[K_s + Ψᵀ diag(k) Ψ, −Ψᵀ diag(k)], [−diag(k) Ψ, diag(k)]],   k_j = m_j (2π f_j)²,
    C likewise with c_j = 2 ζ_j m_j (2π f_j),

and the TMD coordinates carry no aerodynamic force (zero mode shapes).  μ is relative to ``reference_mass``
(e.g. the deck mass per metre of a section, or a modal mass).
"""

from __future__ import annotations

import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
from jaxtyping import Array

from .flutter import flutter_speed
from .structure import AbstractStructure

__all__ = ["TMDDesign", "TMDStructure", "grid_search_tmd", "optimise_tmd", "project_budget", "rbdo",
           "with_tmds"]


class TMDStructure(AbstractStructure):
    """``base`` modal structure + k vertical TMDs (module docstring).

    Fields: ``mass_ratio`` μ (k,) (–, × ``reference_mass``), ``frequency_hz`` (k,) (Hz), ``damping_ratio``
    (k,) (–), ``position`` (k,) span coordinate x (m; ignored for a single-node section), ``offset`` (k,)
    lateral offset e (m, downstream positive), ``node_coordinates`` (n_nodes,) (m), ``reference_mass``
    (kg or kg/m).
    """

    base: AbstractStructure
    mass_ratio: Array
    frequency_hz: Array
    damping_ratio: Array
    position: Array
    offset: Array
    node_coordinates: Array
    reference_mass: Array

    def __init__(self, base, mass_ratio, frequency_hz, damping_ratio, position, offset, node_coordinates,
                 reference_mass):
        self.base = base
        self.mass_ratio, self.frequency_hz, self.damping_ratio = mass_ratio, frequency_hz, damping_ratio
        self.position, self.offset = position, offset
        self.node_coordinates, self.reference_mass = node_coordinates, reference_mass

    @property
    def mode_shapes(self):
        phi = self.base.mode_shapes
        return jnp.concatenate([phi, jnp.zeros(phi.shape[:2] + (self.n_tmd,))], axis=-1)

    @property
    def weights(self):
        return self.base.weights

    @property
    def n_tmd(self) -> int:
        return self.mass_ratio.shape[0]

    def attachment(self):
        """Ψ (k, n_modes): attachment displacement (m) per unit modal coordinate."""
        phi = self.base.mode_shapes  # (nodes, 3, n)
        if phi.shape[0] == 1:
            z, t = phi[0, 1][None, :], phi[0, 2][None, :]
            z = jnp.broadcast_to(z, (self.n_tmd, z.shape[1]))
            t = jnp.broadcast_to(t, (self.n_tmd, t.shape[1]))
        else:
            x = self.node_coordinates
            interp = jax.vmap(lambda col: jnp.interp(self.position, x, col), in_axes=1, out_axes=1)
            z, t = interp(phi[:, 1, :]), interp(phi[:, 2, :])
        return z - self.offset[:, None] * t

    def _tmd(self):
        m = self.mass_ratio * self.reference_mass
        w = 2 * jnp.pi * self.frequency_hz
        return m, m * w**2, 2 * self.damping_ratio * m * w

    def _couple(self, Ms, d):
        P = self.attachment()
        top = jnp.concatenate([Ms + P.T @ (d[:, None] * P), -(P.T * d[None, :])], axis=1)
        bot = jnp.concatenate([-(d[:, None] * P), jnp.diag(d)], axis=1)
        return jnp.concatenate([top, bot], axis=0)

    def mass_matrix(self):
        m, _, _ = self._tmd()
        n, k = self.base.n_modes, self.n_tmd
        Ms = self.base.mass_matrix()
        return jnp.block([[Ms, jnp.zeros((n, k))], [jnp.zeros((k, n)), jnp.diag(m)]])

    def stiffness_matrix(self):
        _, kk, _ = self._tmd()
        return self._couple(self.base.stiffness_matrix(), kk)

    def damping_matrix(self):
        _, _, c = self._tmd()
        return self._couple(self.base.damping_matrix(), c)


def with_tmds(base: AbstractStructure, mass_ratio, frequency_hz, damping_ratio, *, offset=0.0, position=0.0,
              node_coordinates=None, reference_mass=None) -> TMDStructure:
    """``base`` with TMDs attached (arrays of one entry per TMD; scalars broadcast).  ``reference_mass``
    defaults to the first modal mass of ``base``; ``node_coordinates`` (m) are needed for span models."""
    mu = jnp.atleast_1d(jnp.asarray(mass_ratio, dtype=float))
    k = mu.shape[0]

    def arr(name, v):
        a = jnp.broadcast_to(jnp.asarray(v, dtype=float), (k,))
        if not np.all(np.isfinite(np.asarray(a))):
            raise ValueError(f"with_tmds: {name} must be finite, got {np.asarray(a).tolist()}")
        return a

    f, z, e, x = arr("frequency_hz", frequency_hz), arr("damping_ratio", damping_ratio), arr("offset", offset), \
        arr("position", position)
    for name, a in (("mass_ratio", mu), ("frequency_hz", f)):
        if np.any(np.asarray(a) <= 0):
            raise ValueError(f"with_tmds: {name} must be > 0, got {np.asarray(a).tolist()}")
    if np.any(np.asarray(z) < 0) or np.any(np.asarray(z) >= 1):
        raise ValueError(f"with_tmds: damping_ratio must be in [0, 1), got {np.asarray(z).tolist()}")
    n_nodes = base.mode_shapes.shape[0]
    if node_coordinates is None:
        if n_nodes > 1:
            raise ValueError("with_tmds: node_coordinates (m) are required for a span model (n_nodes > 1)")
        xs = jnp.zeros(1)
    else:
        xs = jnp.asarray(node_coordinates, dtype=float)
        if xs.shape != (n_nodes,):
            raise ValueError(f"with_tmds: node_coordinates: expected shape ({n_nodes},), got {xs.shape}")
        if np.any(np.asarray(x) < float(xs[0])) or np.any(np.asarray(x) > float(xs[-1])):
            raise ValueError(f"with_tmds: position must lie on the span [{float(xs[0])}, {float(xs[-1])}] m, "
                             f"got {np.asarray(x).tolist()}")
    mref = jnp.asarray(base.mass_matrix()[0, 0] if reference_mass is None else reference_mass, dtype=float)
    if not float(mref) > 0:
        raise ValueError(f"with_tmds: reference_mass must be > 0, got {float(mref)!r}")
    return TMDStructure(base, mu, f, z, x, e, xs, mref)


# ------------------------------------------------------------------------------------------ optimisation


class TMDDesign(eqx.Module):
    """Outcome of :func:`optimise_tmd` / :func:`grid_search_tmd`: best ``mass_ratio``, ``frequency_hz``,
    ``damping_ratio``, ``position`` (k,), best ``U_cr`` (m/s), nominal ``U_cr0`` (no TMD), number of U_cr
    evaluations (gradient evaluations count once each), wall ``seconds`` (compilation included) and the
    ``history`` of U_cr."""

    mass_ratio: np.ndarray
    frequency_hz: np.ndarray
    damping_ratio: np.ndarray
    position: np.ndarray
    U_cr: float
    U_cr0: float
    n_evaluations: int
    seconds: float
    history: np.ndarray

    @property
    def gain(self) -> float:
        """Relative U_cr gain over the structure without TMD."""
        return self.U_cr / self.U_cr0 - 1.0


def project_budget(mu, lo, budget):
    """Euclidean projection of μ onto {μ_i ≥ lo_i, Σ μ_i ≤ budget} (bisection on the shift τ of
    μ_i = max(μ_i − τ, lo_i))."""
    mu = np.maximum(np.asarray(mu, dtype=float), lo)
    if mu.sum() <= budget:
        return mu
    a, b = 0.0, float(mu.max())
    for _ in range(100):
        t = 0.5 * (a + b)
        if np.maximum(mu - t, lo).sum() > budget:
            a = t
        else:
            b = t
    return np.maximum(mu - b, lo)


def _tmd_system(system, p):
    position = jnp.broadcast_to(jnp.asarray(p["position"], dtype=float), system.structure.position.shape)
    return eqx.tree_at(lambda s: (s.structure.mass_ratio, s.structure.frequency_hz, s.structure.damping_ratio,
                                  s.structure.position), system,
                       (p["mass_ratio"], p["frequency_hz"], p["damping_ratio"], position))


def optimise_tmd(system, U_max, *, bounds: dict, mass_budget: float, steps: int = 60, learning_rate: float = 0.05,
                 optimise_position: bool = False, flutter_kwargs=None,
                 baseline: bool = True) -> TMDDesign:
    """Maximise U_cr of ``system`` (a flutter system whose ``structure`` is a :class:`TMDStructure`; its
    current TMD parameters are the start) over μ, f, ζ (and x with ``optimise_position``) within
    ``bounds`` = {"mass_ratio": (lo, hi), "frequency_hz": (lo, hi), "damping_ratio": (lo, hi),
    ["position": (lo, hi)]} and Σ μ ≤ ``mass_budget``: Adam (optax) on the exact gradient of U_cr in
    coordinates scaled to the bounds, each step projected back (box, then budget); the best feasible
    iterate is returned.  A step to a design without a flutter point (NaN U_cr: no instability below U_max, no
    convergence) goes back to the best design with halved steps.  The learning rate decays (cosine) to 5 %
    over ``steps``; each step is one evaluation of U_cr and its gradient (cheap once compiled).
    ``baseline``: also compute U_cr without TMD (``U_cr0``; one more compilation)."""
    kw = dict(flutter_kwargs or {})
    keys = ["mass_ratio", "frequency_hz", "damping_ratio"] + (["position"] if optimise_position else [])
    st = system.structure
    lo = {k: np.broadcast_to(np.asarray(bounds[k][0], float), (st.n_tmd,)) for k in keys}
    hi = {k: np.broadcast_to(np.asarray(bounds[k][1], float), (st.n_tmd,)) for k in keys}
    for k in keys:
        if np.any(hi[k] <= lo[k]):
            raise ValueError(f"optimise_tmd: bounds[{k!r}] must have lo < hi, got {bounds[k]!r}")
    if not mass_budget > 0:
        raise ValueError(f"optimise_tmd: mass_budget must be > 0, got {mass_budget!r}")
    t0 = time.perf_counter()
    fixed_pos = np.asarray(st.position)

    def to_p(s):
        p = {k: jnp.asarray(lo[k]) + s[i] * jnp.asarray(hi[k] - lo[k]) for i, k in enumerate(keys)}
        if not optimise_position:
            p["position"] = jnp.asarray(fixed_pos)
        return p

    def ucr(s):
        return flutter_speed(_tmd_system(system, to_p(s)), U_max, **kw).U_cr

    vg = eqx.filter_jit(jax.value_and_grad(ucr))

    def project(s):
        s = np.clip(np.asarray(s), 0.0, 1.0)
        mu = lo["mass_ratio"] + s[0] * (hi["mass_ratio"] - lo["mass_ratio"])
        mu = project_budget(mu, lo["mass_ratio"], mass_budget)
        s[0] = (mu - lo["mass_ratio"]) / (hi["mass_ratio"] - lo["mass_ratio"])
        return jnp.asarray(s)

    s = project(np.stack([(np.asarray(getattr(st, k)) - lo[k]) / (hi[k] - lo[k]) for k in keys]))
    U0 = float(flutter_speed(eqx.tree_at(lambda t: t.structure, system, st.base), U_max, **kw).U_cr) \
        if baseline else float("nan")
    sched = optax.cosine_decay_schedule(learning_rate, steps, alpha=0.05)
    opt = optax.adam(sched)
    state = opt.init(s)
    best_u, best_s, hist = -np.inf, s, []
    n_eval = 0
    scale = 1.0
    for _ in range(steps):
        u, g = vg(s)
        n_eval += 1
        u = float(u)
        hist.append(u)
        if not np.isfinite(u) or not np.all(np.isfinite(np.asarray(g))):
            # no flutter point here (or no convergence): back to the best design with shorter steps
            s, scale, state = best_s, 0.5 * scale, opt.init(best_s)
            continue
        if u > best_u:
            best_u, best_s = u, s
        upd, state = opt.update(-g, state, s)
        s = project(s + scale * (optax.apply_updates(s, upd) - s))
    p = to_p(best_s)
    return TMDDesign(mass_ratio=np.asarray(p["mass_ratio"]), frequency_hz=np.asarray(p["frequency_hz"]),
                     damping_ratio=np.asarray(p["damping_ratio"]), position=np.asarray(p["position"]),
                     U_cr=best_u, U_cr0=U0, n_evaluations=n_eval, seconds=time.perf_counter() - t0,
                     history=np.asarray(hist))


def grid_search_tmd(system, U_max, mass_ratio, frequency_hz, damping_ratio, *, chunk: int = 512,
                    flutter_kwargs=None) -> TMDDesign:
    """Brute-force U_cr over the grid ``mass_ratio`` × ``frequency_hz`` × ``damping_ratio`` (1-D arrays) for
    a single TMD (``system.structure`` a :class:`TMDStructure` with one TMD), in one vmapped call."""
    kw = dict(flutter_kwargs or {})
    st = system.structure
    if st.n_tmd != 1:
        raise ValueError(f"grid_search_tmd: needs a single TMD, got {st.n_tmd}")
    t0 = time.perf_counter()
    M, F, Z = np.meshgrid(np.asarray(mass_ratio, float), np.asarray(frequency_hz, float),
                          np.asarray(damping_ratio, float), indexing="ij")
    pts = jnp.asarray(np.stack([M.ravel(), F.ravel(), Z.ravel()], axis=1))

    def one(q):
        p = {"mass_ratio": q[0:1], "frequency_hz": q[1:2], "damping_ratio": q[2:3], "position": st.position}
        return flutter_speed(_tmd_system(system, p), U_max, **kw).U_cr

    U = np.asarray(jax.block_until_ready(eqx.filter_jit(lambda P: jax.lax.map(one, P, batch_size=chunk))(pts)))
    i = int(np.nanargmax(U))
    U0 = float(flutter_speed(eqx.tree_at(lambda t: t.structure, system, st.base), U_max, **kw).U_cr)
    return TMDDesign(mass_ratio=np.asarray(pts[i, 0:1]), frequency_hz=np.asarray(pts[i, 1:2]),
                     damping_ratio=np.asarray(pts[i, 2:3]), position=np.asarray(st.position), U_cr=float(U[i]),
                     U_cr0=U0, n_evaluations=int(U.size), seconds=time.perf_counter() - t0,
                     history=U.reshape(M.shape))


# ------------------------------------------------------------------------------------------------- RBDO


class RBDOResult(eqx.Module):
    """Outcome of :func:`rbdo`: ``design`` (d*), ``objective``, ``beta`` (FORM at d*), ``pf``, iterations
    (``n_form`` FORM analyses), ``success`` (SciPy's flag) and ``message``."""

    design: np.ndarray
    objective: float
    beta: float
    pf: float
    n_form: int
    success: bool
    message: str


def rbdo(build, objective, d0, beta_target, *, bounds=None, tol=1e-6, max_iter=30) -> RBDOResult:
    """Reliability-based design: minimise ``objective(d)`` (JAX-differentiable) subject to
    β(d) ≥ ``beta_target`` (P_f ≤ Φ(−β_target)) by SLSQP, where ``build(d)`` returns the limit state
    (:class:`~jaxaero.reliability.FlutterLimitState` or any limit state) at design d (an array, differentiable),
    β(d) comes from FORM (warm-started at the last design point) and dβ/dd = (∂g/∂d)(u*)/|∇_u g(u*)|
    (the envelope theorem): :func:`~jaxaero.reliability.beta_sensitivities` of the limit state (every
    parameter, one compiled gradient) pulled back through ``build`` by its vector–Jacobian product."""
    from scipy.optimize import minimize

    from .reliability import beta_sensitivities, form

    cache = {}
    count = [0]
    u_last = [None]

    def analyse(d):
        key = tuple(np.round(np.asarray(d, float), 14))
        if key not in cache:
            ls, pullback = eqx.filter_vjp(build, jnp.asarray(d, dtype=float))
            f = form(ls, u_last[0])
            count[0] += 1
            u_last[0] = f.u_star
            # dβ/dd = (dβ/dθ) · ∂θ/∂d: the limit state's parameter sensitivities pulled back through build
            (gd,) = pullback(beta_sensitivities(ls, f))
            cache[key] = (f.beta, np.asarray(gd), f)
        return cache[key]

    obj = jax.jit(jax.value_and_grad(lambda d: jnp.asarray(objective(d), dtype=float)))
    res = minimize(lambda d: float(obj(jnp.asarray(d))[0]), np.asarray(d0, float),
                   jac=lambda d: np.asarray(obj(jnp.asarray(d))[1]), method="SLSQP", bounds=bounds,
                   constraints=[{"type": "ineq", "fun": lambda d: analyse(d)[0] - beta_target,
                                 "jac": lambda d: analyse(d)[1]}],
                   options={"ftol": tol, "maxiter": max_iter})
    beta, _, f = analyse(res.x)
    return RBDOResult(design=np.asarray(res.x), objective=float(obj(jnp.asarray(res.x))[0]), beta=float(beta),
                      pf=float(f.pf), n_form=count[0], success=bool(res.success), message=str(res.message))


__all__ += ["RBDOResult"]
