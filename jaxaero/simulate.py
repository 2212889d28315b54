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

Divergence (a section displacement beyond ``divergence_limit`` or a non-finite state) is reported as a
status; the state is frozen at its last valid value, so a diverging sample in a ``vmap`` batch never
poisons its neighbours with NaN.  Everything is a pure function of its inputs: ``jax.jit``, ``jax.vmap``
and ``jax.grad`` work through both drivers (tests prove each).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, Int

from .forces.base import AbstractForceModel, Kinematics, prepare
from .structure import AbstractStructure, ModalStructure
from .wind.deterministic import AbstractWind

#: Status codes of a run.
SUCCESS = 0
DIVERGED = 1  # a displacement exceeded the divergence limit
NONFINITE = 2  # the integrator produced a non-finite state
OUT_OF_RANGE = 3  # the force model's inputs left its domain (e.g. angle of attack beyond a table)
STATUS_MESSAGES = {
    SUCCESS: "success",
    DIVERGED: "diverged (limit exceeded)",
    NONFINITE: "non-finite state",
    OUT_OF_RANGE: "model input out of range (e.g. angle of attack beyond the coefficient table)",
}


class SimulationResult(eqx.Module):
    """Saved samples of a coupled run (every ``save_every`` steps, at the start of each saved step).

    Fields: ``t`` (n_save,) s; ``eta``/``eta_dot`` (n_save, n_modes) generalised coordinates and
    velocities; ``q`` (n_save, n_nodes, 3) section displacements (y, z, θ); ``forces`` (n_save, n_nodes, 3)
    section forces (D, L, M) per unit length; ``status`` (SUCCESS, DIVERGED, NONFINITE or OUT_OF_RANGE);
    ``diverged_step`` step index at which the run diverged (−1 if it did not); ``final_eta``,
    ``final_eta_dot``, ``final_state`` the state after the last step.
    """

    t: Float[Array, " save"]
    eta: Float[Array, "save modes"]
    eta_dot: Float[Array, "save modes"]
    q: Float[Array, "save nodes 3"]
    forces: Float[Array, "save nodes 3"]
    status: Int[Array, ""]
    diverged_step: Int[Array, ""]
    final_eta: Float[Array, " modes"]
    final_eta_dot: Float[Array, " modes"]
    final_state: object

    @property
    def ok(self):
        return self.status == SUCCESS


class ForcedMotionResult(eqx.Module):
    """Saved samples of a forced-motion run: ``t`` (n_save,), ``q``/``qdot`` (n_save, 3) prescribed
    motion, ``forces`` (n_save, 3) section forces (D, L, M) per unit length, ``final_state``."""

    t: Float[Array, " save"]
    q: Float[Array, "save 3"]
    qdot: Float[Array, "save 3"]
    forces: Float[Array, "save 3"]
    final_state: object


def _tree_axpy(x, a, y):
    return jax.tree_util.tree_map(lambda xi, yi: xi + a * yi, x, y)


def _rk4(f, t, x, dt):
    """One classical RK4 step of ẋ = f(t, x) for a pytree x; also returns f's auxiliary output at (t, x)."""
    k1, aux = f(t, x)
    k2, _ = f(t + dt / 2, _tree_axpy(x, dt / 2, k1))
    k3, _ = f(t + dt / 2, _tree_axpy(x, dt / 2, k2))
    k4, _ = f(t + dt, _tree_axpy(x, dt, k3))
    new = jax.tree_util.tree_map(lambda xi, a, b, c, d: xi + dt / 6 * (a + 2 * b + 2 * c + d), x, k1, k2, k3, k4)
    return new, aux


def _matvec(a, x):
    """a @ x; for tiny matrices a fused broadcast-multiply-sum, which XLA on CPU runs far faster than a
    dot call inside a scan step."""
    if a.size <= 1024:
        return jnp.sum(a * x, axis=-1)
    return a @ x


def _check_run(n_steps, save_every, dt):
    if not isinstance(n_steps, int) or n_steps < 1:
        raise ValueError(f"n_steps must be a positive int, got {n_steps!r}")
    if not isinstance(save_every, int) or save_every < 1 or n_steps % save_every:
        raise ValueError(f"save_every must be a positive int dividing n_steps={n_steps}, got {save_every!r}")
    if not (float(dt) > 0):
        raise ValueError(f"dt must be > 0, got {dt!r}")


def _nested_scan(step, carry, n_steps, save_every, unroll=1):
    """Scan ``step`` n_steps times, saving its output every ``save_every`` steps (memory ∝ n_steps/save_every);
    ``unroll`` steps per loop iteration."""

    def block(c, _):
        c, out = step(c, None)
        if save_every > 1:
            c, _ = jax.lax.scan(lambda cc, __: (step(cc, None)[0], None), c, None, length=save_every - 1,
                                unroll=min(unroll, save_every - 1))
        return c, out

    return jax.lax.scan(block, carry, None, length=n_steps // save_every, unroll=unroll if save_every == 1 else 1)


class CoupledStep(eqx.Module):
    """The coupled RK4 step of :func:`simulate` as a reusable pair, for drivers that accumulate their
    own statistics in the scan carry (e.g. :mod:`jaxaero.ensemble`).

    ``carry = init(eta0, eta_dot0)``; ``carry, (eta, eta_dot, F) = step(carry)`` advances one step and
    returns the state and section forces at the *start* of the step.  The carry is
    ``((eta, eta_dot, aero_state), status, diverged_step, step_index, eta_ddot)``.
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
            F = self.model.forces(s, kin, w)
            if self.stiffness_diag is not None:
                free = -self.stiffness_diag * eta - self.damping_diag * eta_dot
            else:
                free = _matvec(A, jnp.concatenate([eta, eta_dot]))[n_modes:]
            eta_ddot = free + _matvec(G, F.reshape(-1))
            return (eta_dot, eta_ddot, self.model.state_derivative(s, kin, w)), F, eta_ddot

        return dtype, phi, kinematics, sample, rhs

    def init(self, eta0, eta_dot0):
        dtype, _, kinematics, sample, rhs = self._parts()
        t0 = jnp.asarray(0.0, dtype)
        acc = jnp.zeros_like(eta0)
        s0 = self.model.init(kinematics(eta0, eta_dot0, acc), sample(t0))
        for _ in range(2):  # fixed-point estimate of the initial acceleration (exact for q̈-free models)
            acc = rhs(t0, (eta0, eta_dot0, s0), acc)[2]
        return ((eta0, eta_dot0, s0), jnp.asarray(SUCCESS), jnp.asarray(-1), jnp.asarray(0), acc)

    def step(self, carry):
        dtype, phi, kinematics, sample, rhs = self._parts()
        n_nodes, dt = self.structure.n_nodes, self.dt
        limit = jnp.array([self.divergence_limit[0], self.divergence_limit[0], self.divergence_limit[1]], dtype)
        x, status, div_step, k, acc = carry
        t = (k * dt).astype(dtype)
        # Classical RK4; a model that reads section accelerations gets, at each stage, the modal
        # acceleration of the previous stage (explicit, one-stage lag; exact for q̈-free models).
        if not self.model.uses_acceleration:  # static branch: no acceleration chain in the loop
            z = jnp.zeros_like(acc)
            k1, F, _ = rhs(t, x, z)
            in_domain = self.model.valid(x[2], kinematics(x[0], x[1], z), sample(t))
            k2, _, _ = rhs(t + dt / 2, _tree_axpy(x, dt / 2, k1), z)
            k3, _, _ = rhs(t + dt / 2, _tree_axpy(x, dt / 2, k2), z)
            k4, _, _ = rhs(t + dt, _tree_axpy(x, dt, k3), z)
            a4 = acc
        else:
            k1, F, a1 = rhs(t, x, acc)
            in_domain = self.model.valid(x[2], kinematics(x[0], x[1], acc), sample(t))
            k2, _, a2 = rhs(t + dt / 2, _tree_axpy(x, dt / 2, k1), a1)
            k3, _, a3 = rhs(t + dt / 2, _tree_axpy(x, dt / 2, k2), a2)
            k4, _, a4 = rhs(t + dt, _tree_axpy(x, dt, k3), a3)
        new = jax.tree_util.tree_map(
            lambda xi, a, b, c, d: xi + dt / 6 * (a + 2 * b + 2 * c + d), x, k1, k2, k3, k4
        )
        eta_n, eta_dot_n, s_n = new
        s_n = self.model.update(s_n, kinematics(eta_n, eta_dot_n, a4), sample(t + dt), dt)
        new = (eta_n, eta_dot_n, s_n)
        finite = jnp.all(jnp.stack([jnp.all(jnp.isfinite(leaf)) for leaf in jax.tree_util.tree_leaves(new)]))
        q_new = _matvec(phi, jnp.where(finite, eta_n, 0.0))
        within = jnp.all(jnp.abs(q_new.reshape(n_nodes, 3)) <= limit)
        fresh = status == SUCCESS
        new_status = jnp.where(
            fresh & ~in_domain,
            OUT_OF_RANGE,
            jnp.where(fresh & ~finite, NONFINITE, jnp.where(fresh & ~within, DIVERGED, status)),
        )
        bad = new_status != SUCCESS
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

    Returns:
        :class:`SimulationResult`.  ``jax.vmap`` over any array input (e.g. ``SteadyWind(U)``) works.
    """
    _check_run(n_steps, save_every, dt)
    if not isinstance(unroll, int) or unroll < 1:
        raise ValueError(f"unroll must be a positive int, got {unroll!r}")
    wind.check_covers(n_steps * dt)
    n_modes = structure.n_modes
    dtype = structure.mode_shapes.dtype
    eta0 = jnp.zeros(n_modes, dtype) if eta0 is None else jnp.asarray(eta0, dtype)
    eta_dot0 = jnp.zeros(n_modes, dtype) if eta_dot0 is None else jnp.asarray(eta_dot0, dtype)
    stepper = CoupledStep(structure, model, wind, float(dt), tuple(float(v) for v in divergence_limit))
    carry0 = stepper.init(eta0, eta_dot0)
    (xf, status, div_step, _, _), (eta, eta_dot, F) = _nested_scan(
        lambda c, _: stepper.step(c), carry0, n_steps, save_every, unroll
    )
    t = (jnp.arange(n_steps // save_every) * (save_every * dt)).astype(dtype)
    q = jnp.einsum("nkm,sm->snk", structure.mode_shapes, eta)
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
) -> ForcedMotionResult:
    """Forced-motion run: prescribed section motion ``motion.evaluate(t) -> Kinematics`` (3,) and
    ``wind`` → forces (D, L, M) per unit length, internal aerodynamic states integrated by RK4."""
    _check_run(n_steps, save_every, dt)
    wind.check_covers(n_steps * dt)
    t0 = jnp.asarray(0.0)
    model = prepare(model)

    def rhs(t, s):
        kin = motion.evaluate(t)
        w = wind.evaluate(t)
        return model.state_derivative(s, kin, w), (kin, model.forces(s, kin, w))

    s0 = model.init(motion.evaluate(t0), wind.evaluate(t0))

    def step(carry, _):
        s, k = carry
        t = k * dt
        s_n, (kin, F) = _rk4(rhs, t, s, dt)
        s_n = model.update(s_n, motion.evaluate(t + dt), wind.evaluate(t + dt), dt)
        return (s_n, k + 1), (t, kin.q, kin.qdot, F)

    (sf, _), (t, q, qd, F) = _nested_scan(step, (s0, jnp.asarray(0)), n_steps, save_every)
    return ForcedMotionResult(t, q, qd, F, sf)
