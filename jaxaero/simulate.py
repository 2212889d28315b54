"""The ``lax.scan`` time-domain driver: coupled aeroelastic runs and forced-motion runs.

Coupled run (structure + force model + wind):

    M η̈ + C η̇ + K η = Σ_n w_n Φ_nᵀ F_n(state, q_n, q̇_n, wind_n(t)),   ṡ = g(state, q, q̇, wind),

integrated with the classical fourth-order Runge–Kutta scheme at a fixed step ``dt`` (all force-model
evaluations inside the stages, internal aerodynamic states integrated together with the structure), then
the model's discrete ``update`` (latches) once per step.  Models that read section accelerations
(``kin.qddot``: ψ̇ of the D10 model, added-mass terms) receive at each stage the acceleration of the
previous stage — an explicit partitioned treatment that is accurate and stable while the aerodynamic
added mass is small next to the structural mass (always so for bridge decks, ρB²/m ~ 10⁻³; it would
not be for added mass comparable to the structure's).  Forced-motion run: prescribed q(t) and wind →
forces, with the internal aerodynamic states integrated the same way.

Both drivers step with the one integrator :func:`jaxaero.integrate.rk4_step` and hand the force model
the time ``t`` of each stage (protocol v2, :mod:`jaxaero.forces.base`); the wind is sampled once per
stage with its exact rates.

Divergence (a section displacement beyond ``divergence_limit`` or a non-finite state) and inputs outside
the model's domain are reported as a status, an item of :class:`jaxaero._results.RESULTS`
(``successful``, ``diverged``, ``nonfinite``, ``out_of_range``; ``throw=True`` raises instead); the
state is frozen at its last valid value, so a diverging sample in a ``vmap`` batch never poisons its
neighbours with NaN.  Everything is a pure function of its inputs: ``jax.jit``, ``jax.vmap``
and ``jax.grad`` work through both drivers (tests prove each).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, Int

from ._results import RESULTS, maybe_throw
from ._results import where as status_where
from .forces.base import AbstractForceModel, Kinematics, prepare
from .integrate import rk4_step
from .structure import AbstractStructure, ModalStructure
from .wind.deterministic import AbstractWind


class SimulationResult(eqx.Module):
    """Saved samples of a coupled run (every ``save_every`` steps, at the start of each saved step).

    Fields: ``t`` (n_save,) s; ``eta``/``eta_dot`` (n_save, n_modes) generalised coordinates and
    velocities; ``q`` (n_save, n_nodes, 3) section displacements (y, z, θ); ``forces`` (n_save, n_nodes, 3)
    section forces (D, L, M) per unit length; ``status`` a :class:`~jaxaero._results.RESULTS` item
    (``successful``, ``diverged``, ``nonfinite`` or ``out_of_range``; batched under ``vmap``);
    ``diverged_step`` step index at which the run diverged (−1 if it did not); ``final_eta``,
    ``final_eta_dot``, ``final_state`` the state after the last step.
    """

    t: Float[Array, " save"]
    eta: Float[Array, "save modes"]
    eta_dot: Float[Array, "save modes"]
    q: Float[Array, "save nodes 3"]
    forces: Float[Array, "save nodes 3"]
    status: RESULTS
    diverged_step: Int[Array, ""]
    final_eta: Float[Array, " modes"]
    final_eta_dot: Float[Array, " modes"]
    final_state: object

    @property
    def ok(self):
        """Bool array: the run finished with ``RESULTS.successful``."""
        return self.status == RESULTS.successful


class ForcedMotionResult(eqx.Module):
    """Saved samples of a forced-motion run: ``t`` (n_save,), ``q``/``qdot`` (n_save, 3) prescribed
    motion, ``forces`` (n_save, 3) section forces (D, L, M) per unit length, ``final_state``, and
    ``status`` (:class:`~jaxaero._results.RESULTS`: ``successful``, ``out_of_range`` if the model's inputs
    left its domain at some step, ``nonfinite`` if a force or state became non-finite; the first failure
    is kept; values are not frozen)."""

    t: Float[Array, " save"]
    q: Float[Array, "save 3"]
    qdot: Float[Array, "save 3"]
    forces: Float[Array, "save 3"]
    final_state: object
    status: RESULTS

    @property
    def ok(self):
        return self.status == RESULTS.successful


def _matvec(a, x):
    """a @ x; for tiny matrices a fused broadcast-multiply-sum, which XLA on CPU runs far faster than a
    dot call inside a scan step."""
    if a.size <= 1024:
        return jnp.sum(a * x[..., None, :], axis=-1)  # explicit: (m, n) * (1, n)
    return a @ x


def _check_run(n_steps, save_every, dt):
    if not isinstance(n_steps, int) or n_steps < 1:
        raise ValueError(f"n_steps must be a positive int, got {n_steps!r}")
    if not isinstance(save_every, int) or save_every < 1 or n_steps % save_every:
        raise ValueError(f"save_every must be a positive int dividing n_steps={n_steps}, got {save_every!r}")
    if not (float(dt) > 0):
        raise ValueError(f"dt must be > 0, got {dt!r}")


def _check_checkpoint(checkpoint, save_every):
    if checkpoint is None:
        return None
    if not isinstance(checkpoint, int) or isinstance(checkpoint, bool) or checkpoint < 1 or checkpoint % save_every:
        raise ValueError(f"checkpoint must be None or a positive int multiple of save_every={save_every} "
                         f"(time steps per checkpointed chunk), got {checkpoint!r}")
    return checkpoint


def _nested_scan(step, carry, n_steps, save_every, unroll=1, checkpoint=None):
    """Scan ``step`` n_steps times, saving its output every ``save_every`` steps (memory ∝ n_steps/save_every);
    ``unroll`` steps per loop iteration.

    ``checkpoint`` = c (time steps, a multiple of ``save_every``): the scan runs as an outer scan over
    ⌊n/c⌋ chunks of c steps (and one tail chunk of the remainder), each chunk wrapped in
    ``jax.checkpoint`` (no residual saved inside a chunk).  The forward pass is the same sequence of
    operations (same numbers); reverse mode then keeps only the carry at each chunk boundary and
    recomputes one chunk at a time, so the memory of ``jax.grad`` through the run grows as
    O(n/c · |carry| + c · |step residuals| + n/save_every · |outputs|) instead of O(n · |step residuals|)
    — ∝ √n for c ≈ √n (the saved outputs themselves, a few floats per saved sample, stay O(n)).
    """

    def block(c, _):
        c, out = step(c, None)
        if save_every > 1:
            c, _ = jax.lax.scan(lambda cc, __: (step(cc, None)[0], None), c, None, length=save_every - 1,
                                unroll=min(unroll, save_every - 1))
        return c, out

    n_blocks = n_steps // save_every
    block_unroll = unroll if save_every == 1 else 1
    if checkpoint is None or checkpoint >= n_steps:
        return jax.lax.scan(block, carry, None, length=n_blocks, unroll=block_unroll)

    per_chunk = checkpoint // save_every  # saved samples per chunk
    n_chunks, tail = divmod(n_blocks, per_chunk)

    def run_chunk(length):
        @jax.checkpoint
        def chunk(c):
            return jax.lax.scan(block, c, None, length=length, unroll=min(block_unroll, length))

        return chunk

    body = run_chunk(per_chunk)
    carry, outs = jax.lax.scan(lambda c, _: body(c), carry, None, length=n_chunks)
    outs = jax.tree_util.tree_map(lambda y: y.reshape((n_chunks * per_chunk,) + y.shape[2:]), outs)
    if tail:
        carry, rest = run_chunk(tail)(carry)
        outs = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a, b]), outs, rest)
    return carry, outs


class CoupledStep(eqx.Module):
    """The coupled RK4 step of :func:`simulate` as a reusable pair, for drivers that accumulate their
    own statistics in the scan carry (e.g. :mod:`jaxaero.ensemble`).

    ``carry = init(eta0, eta_dot0)``; ``carry, (eta, eta_dot, F) = step(carry)`` advances one step and
    returns the state and section forces at the *start* of the step.  The carry is
    ``((eta, eta_dot, aero_state), status, diverged_step, step_index, eta_ddot)`` with ``status`` a
    :class:`~jaxaero._results.RESULTS` item (the first failure is kept).  One classical RK4 step
    (:func:`jaxaero.integrate.rk4_step`); for a model with ``uses_acceleration`` the stage accelerations are
    chained (static branch), and a :class:`~jaxaero.structure.ModalStructure` takes the diagonal fast path.
    """

    structure: AbstractStructure
    model: AbstractForceModel
    wind: AbstractWind
    dt: float = eqx.field(static=True)
    divergence_limit: tuple = eqx.field(static=True)
    A: Array
    G: Array
    phi: Array
    stiffness_diag: Array | None  # ω² and 2ζω of a modal (diagonal) structure, else None
    damping_diag: Array | None

    def __init__(self, structure, model, wind, dt, divergence_limit):
        self.structure, self.model, self.wind = structure, prepare(model), wind
        self.dt = float(dt)
        self.divergence_limit = tuple(float(v) for v in divergence_limit)
        # Precomputed once, outside the scan: first-order form ẋ = A x + G F with x = (η, η̇) and F the
        # stacked section forces; section kinematics (q, q̇) = Φ (η, η̇).
        n_nodes, n_modes = structure.n_nodes, structure.n_modes
        self.A = structure.state_matrix()
        Minv = jnp.linalg.inv(structure.mass_matrix())
        self.phi = structure.mode_shapes.reshape(n_nodes * 3, n_modes)
        self.G = Minv @ (self.phi * jnp.repeat(structure.weights, 3)[:, None]).T  # (modes, 3·nodes)
        if isinstance(structure, ModalStructure):  # diagonal M, C, K: η̈ = −ω²η − 2ζωη̇ + G F, no matvec
            self.stiffness_diag = structure.omega**2
            self.damping_diag = 2 * structure.damping_ratio * structure.omega
        else:
            self.stiffness_diag = self.damping_diag = None

    def _parts(self):
        structure, n_modes, n_nodes = self.structure, self.structure.n_modes, self.structure.n_nodes
        dtype = structure.mode_shapes.dtype
        A, G, phi = self.A, self.G, self.phi  # tiny matrices: fused multiply–sum, not dot calls

        def kinematics(eta, eta_dot, eta_ddot):
            q = _matvec(phi, eta).reshape(n_nodes, 3)
            qd = _matvec(phi, eta_dot).reshape(n_nodes, 3)
            qdd = _matvec(phi, eta_ddot).reshape(n_nodes, 3)
            return Kinematics(q, qd, qdd)

        def sample(t):
            return self.wind.evaluate(t).broadcast((n_nodes,))

        def rhs(t, x, acc):
            """(ẋ, F, η̈) with the section accelerations handed to the model taken from ``acc``."""
            eta, eta_dot, s = x
            kin = kinematics(eta, eta_dot, acc)
            w = sample(t)
            F = self.model.forces(s, t, kin, w)
            if self.stiffness_diag is not None:
                k_d, c_d = (jnp.broadcast_to(a, eta.shape) for a in (self.stiffness_diag, self.damping_diag))
                free = -k_d * eta - c_d * eta_dot
            else:
                free = _matvec(A, jnp.concatenate([eta, eta_dot]))[n_modes:]
            eta_ddot = free + _matvec(G, F.reshape(-1))
            return (eta_dot, eta_ddot, self.model.state_derivative(s, t, kin, w)), F, eta_ddot

        return dtype, phi, kinematics, sample, rhs

    def init(self, eta0, eta_dot0):
        dtype, _, kinematics, sample, rhs = self._parts()
        t0 = jnp.asarray(0.0, dtype)
        acc = jnp.zeros_like(eta0)
        s0 = self.model.init(kinematics(eta0, eta_dot0, acc), sample(t0))
        for _ in range(2):  # fixed-point estimate of the initial acceleration (exact for q̈-free models)
            acc = rhs(t0, (eta0, eta_dot0, s0), acc)[2]
        return ((eta0, eta_dot0, s0), RESULTS.successful, jnp.asarray(-1), jnp.asarray(0), acc)

    def step(self, carry):
        dtype, phi, kinematics, sample, rhs = self._parts()
        n_nodes, dt = self.structure.n_nodes, self.dt
        limit = jnp.array([self.divergence_limit[0], self.divergence_limit[0], self.divergence_limit[1]], dtype)
        x, status, div_step, k, acc = carry
        t = (k * dt).astype(dtype)
        # Classical RK4 (jaxaero.integrate); a model that reads section accelerations gets, at each stage,
        # the modal acceleration of the previous stage (explicit, one-stage lag; exact for q̈-free models).
        if not self.model.uses_acceleration:  # static branch: no acceleration chain in the loop
            z = jnp.zeros_like(acc)
            new, F, _ = rk4_step(rhs, t, x, dt, z, chain=False)
            in_domain = self.model.valid(x[2], t, kinematics(x[0], x[1], z), sample(t))
            a4 = acc
        else:
            new, F, a4 = rk4_step(rhs, t, x, dt, acc, chain=True)
            in_domain = self.model.valid(x[2], t, kinematics(x[0], x[1], acc), sample(t))
        eta_n, eta_dot_n, s_n = new
        s_n = self.model.update(s_n, t + dt, kinematics(eta_n, eta_dot_n, a4), sample(t + dt))
        new = (eta_n, eta_dot_n, s_n)
        finite = jnp.all(jnp.stack([jnp.all(jnp.isfinite(leaf)) for leaf in jax.tree_util.tree_leaves(new)]))
        q_new = _matvec(phi, jnp.where(finite, eta_n, 0.0))
        within = jnp.all(jnp.abs(q_new.reshape(n_nodes, 3)) <= jnp.broadcast_to(limit, (n_nodes, 3)))
        fresh = status == RESULTS.successful
        new_status = status_where(
            fresh & ~in_domain,
            RESULTS.out_of_range,
            status_where(fresh & ~finite, RESULTS.nonfinite, status_where(fresh & ~within, RESULTS.diverged, status)),
        )
        bad = new_status != RESULTS.successful
        x_next = jax.tree_util.tree_map(lambda a, b: jnp.where(bad, a, b), x, new)
        div_step = jnp.where(fresh & bad, k, div_step)
        acc_next = jnp.where(bad, acc, a4)
        return (x_next, new_status, div_step, k + 1, acc_next), (x[0], x[1], F)


@eqx.filter_jit
def simulate(
    structure: AbstractStructure,
    model: AbstractForceModel,
    wind: AbstractWind,
    *,
    dt: float,
    n_steps: int,
    eta0=None,
    eta_dot0=None,
    save_every: int = 1,
    divergence_limit: tuple[float, float] = (50.0, 1.0),
    unroll: int = 1,
    checkpoint: int | None = None,
    throw: bool = False,
) -> SimulationResult:
    """Coupled aeroelastic run of ``structure`` under ``model`` forces in ``wind``.

    Args:
        structure: modal structure (section or span model).
        model: any force model following the protocol (``jaxaero.forces.base``).
        wind: wind input; fields of its samples broadcast to the structure's nodes.
        dt: fixed time step (s); RK4 damps a mode of circular frequency ω by ζ_num ≈ (ωΔt)⁵/144, which
            biases the response σ of a lightly damped mode by ≈ −ζ_num/(2ζ_total) (README, limits).
            n_steps: number of steps (static).
        eta0, eta_dot0: initial generalised displacements/velocities (default zero).
        save_every: keep every ``save_every``-th sample (static).
        divergence_limit: (translation [m], rotation [rad]) beyond which a section displacement is
            declared diverged.
        unroll: time steps per iteration of the compiled loop (static).  On CPU, 2–4 runs a long record
            10–15 % faster per step (fewer loop iterations) at the price of a longer compile; same result.
        checkpoint: None (default) or c, time steps per checkpointed chunk (static; a multiple of
            ``save_every``): the scan runs over chunks of c steps, each under ``jax.checkpoint``, so
            reverse-mode gradients through the run store only chunk boundaries and recompute one chunk
            at a time — memory ∝ n/c + c (∝ √n for c ≈ √n) instead of ∝ n, for ≈ one extra forward
            pass of compute.  Same numbers as without (forward and gradients).
        throw: if True, a non-successful status raises (``equinox.error_if``; an
            ``EquinoxRuntimeError`` naming the failure); default False returns it in the result (so a
            vmapped batch reports per-sample status).

    Returns:
        :class:`SimulationResult`.  ``jax.vmap`` over any array input (e.g. ``SteadyWind(U)``) works.
    """
    _check_run(n_steps, save_every, dt)
    if not isinstance(unroll, int) or unroll < 1:
        raise ValueError(f"unroll must be a positive int, got {unroll!r}")
    checkpoint = _check_checkpoint(checkpoint, save_every)
    wind.check_covers(n_steps * dt)
    n_modes = structure.n_modes
    dtype = structure.mode_shapes.dtype
    eta0 = jnp.zeros(n_modes, dtype) if eta0 is None else jnp.asarray(eta0, dtype)
    eta_dot0 = jnp.zeros(n_modes, dtype) if eta_dot0 is None else jnp.asarray(eta_dot0, dtype)
    stepper = CoupledStep(structure, model, wind, float(dt), tuple(float(v) for v in divergence_limit))
    carry0 = stepper.init(eta0, eta_dot0)
    (xf, status, div_step, _, _), (eta, eta_dot, F) = _nested_scan(
        lambda c, _: stepper.step(c), carry0, n_steps, save_every, unroll, checkpoint
    )
    t = (jnp.arange(n_steps // save_every) * (save_every * dt)).astype(dtype)
    q = jnp.einsum("nkm,sm->snk", structure.mode_shapes, eta)
    status = maybe_throw(status, throw, "simulate")
    return SimulationResult(t, eta, eta_dot, q, F, status, div_step, xf[0], xf[1], xf[2])


@eqx.filter_jit
def simulate_forced(
    model: AbstractForceModel,
    motion,
    wind: AbstractWind,
    *,
    dt: float,
    n_steps: int,
    save_every: int = 1,
    checkpoint: int | None = None,
    throw: bool = False,
) -> ForcedMotionResult:
    """Forced-motion run: prescribed section motion ``motion.evaluate(t) -> Kinematics`` (3,) and
    ``wind`` → forces (D, L, M) per unit length, internal aerodynamic states integrated by RK4
    (:func:`jaxaero.integrate.rk4_step`), the model's ``update`` once per step.  ``throw=True`` raises on
    a non-successful status (out of the model's domain, non-finite) instead of returning it.
    ``checkpoint`` (time steps per ``jax.checkpoint``-ed chunk, a multiple of ``save_every``): gradient
    memory ∝ n/c + c instead of ∝ n, same numbers (as in :func:`simulate`)."""
    _check_run(n_steps, save_every, dt)
    checkpoint = _check_checkpoint(checkpoint, save_every)
    wind.check_covers(n_steps * dt)
    t0 = jnp.asarray(0.0)
    model = prepare(model)

    def rhs(t, s, _):
        kin = motion.evaluate(t)
        w = wind.evaluate(t)
        return model.state_derivative(s, t, kin, w), (kin, w, model.forces(s, t, kin, w)), None

    s0 = model.init(motion.evaluate(t0), wind.evaluate(t0))

    def step(carry, _):
        s, k, status = carry
        t = k * dt
        s_n, (kin, w, F), _ = rk4_step(rhs, t, s, dt)
        s_n = model.update(s_n, t + dt, motion.evaluate(t + dt), wind.evaluate(t + dt))
        finite = jnp.all(jnp.isfinite(F))
        for leaf in jax.tree_util.tree_leaves(s_n):
            finite = finite & jnp.all(jnp.isfinite(leaf))
        fresh = status == RESULTS.successful
        status = status_where(fresh & ~model.valid(s, t, kin, w), RESULTS.out_of_range,
                              status_where(fresh & ~finite, RESULTS.nonfinite, status))
        return (s_n, k + 1, status), (t, kin.q, kin.qdot, F)

    (sf, _, status), (t, q, qd, F) = _nested_scan(step, (s0, jnp.asarray(0), RESULTS.successful), n_steps, save_every,
                                               checkpoint=checkpoint)
    status = maybe_throw(status, throw, "simulate_forced")
    return ForcedMotionResult(t, q, qd, F, sf, status)
