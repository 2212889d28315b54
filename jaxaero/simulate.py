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

Guards before compiling (concrete inputs; skipped for traced ones, i.e. inside a user's
``jit``/``vmap``/``grad``):

* the run: ``dt`` finite, > 0 and a normal float; ``n_steps`` a positive int below
  :data:`MAX_STEPS` (and, in float32, below the ≈ 4·10⁶ steps after which ``t = k·Δt`` no longer
  resolves a half step); ``save_every`` a positive int dividing ``n_steps`` (never silently lengthened);
* the record: :func:`record_bytes` (n_steps/save_every samples × (1 + 2 n_modes + 6 n_nodes) floats ×
  itemsize × ``batch``) against ``max_record_bytes`` (default half of the available memory,
  :func:`available_memory_bytes`); a refusal says how much and suggests ``save_every`` or the streaming
  statistics of :mod:`jaxaero.ensemble`;
* the step: :func:`step_stability` linearises the coupled right-hand side at the initial state
  (Jacobian of exactly what is integrated, aerodynamic states included) and compares every eigenvalue
  λ with RK4's stability region |R(λΔt)| ≤ 1 (boundary ≈ 2.785 on the negative real axis, 2√2 ≈ 2.828
  on the imaginary axis).  A physically stable mode (Re λ ≤ 0) pushed outside the region means the run
  would diverge *numerically*: ``stability="error"`` (default) refuses with the largest stable Δt,
  ``"warn"`` warns, ``"off"`` skips.  A mode with Re λ > 0 is a *physical* instability (flutter,
  galloping, divergence): the run goes ahead and its ``diverged`` status is physical.  A Δt so small
  that one period of the fastest mode takes more than :data:`MAX_STEPS` steps (or that a step would
  not change the state: max |λ|Δt below 100 machine epsilons) is refused too.
"""

from __future__ import annotations

import dataclasses
import math
import os
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree
from jaxtyping import Array, Float, Int

from ._repr import result_repr
from ._results import RESULTS, maybe_throw
from ._results import where as status_where
from ._validate import is_traced
from .forces.base import AbstractForceModel, Kinematics, prepare
from .integrate import rk4_step
from .kinematics import WindSample
from .structure import AbstractStructure, ModalStructure
from .wind.deterministic import AbstractWind


class SimulationResult(eqx.Module):
    """Saved samples of a coupled run (every ``save_every`` steps, at the start of each saved step).

    Fields: ``t`` (n_save,) s; ``eta``/``eta_dot`` (n_save, n_modes) generalised coordinates and
    velocities; ``q`` (n_save, n_nodes, 3) section displacements (y, z, θ); ``forces`` (n_save, n_nodes, 3)
    section forces (D, L, M) per unit length; ``status`` a :class:`~jaxaero._results.RESULTS` item
    (``successful``, ``diverged``, ``nonfinite`` or ``out_of_range``; batched under ``vmap``);
    ``diverged_step`` step index at which the run diverged (−1 if it did not); ``n_valid`` the number of
    saved samples taken before the failure (all of them for a successful run); ``final_eta``,
    ``final_eta_dot``, ``final_state`` the state after the last step.

    After a failure every per-step output is frozen the same way as the state: the samples after the
    first ``n_valid`` all repeat the state the run was frozen at (the last valid one, at
    ``diverged_step``) and the last finite section forces (zeros if the forces were never finite, e.g.
    a NaN wind speed), so a failed member of a batch holds finite numbers and its ``status`` says why;
    statistics should use the first ``n_valid`` samples (:func:`jaxaero.io.result_summary` does).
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
    n_valid: Int[Array, ""]

    __repr__ = result_repr(units={"t": "s", "q": "m, m, rad (y, z, θ)", "forces": "N/m, N/m, N·m/m (D, L, M)"},
                           skip=("final_state",))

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

    __repr__ = result_repr(units={"t": "s", "q": "m, m, rad (y, z, θ)", "qdot": "m/s, m/s, rad/s",
                                  "forces": "N/m, N/m, N·m/m (D, L, M)"}, skip=("final_state",))

    @property
    def ok(self):
        return self.status == RESULTS.successful


def _matvec(a, x):
    """a @ x; for tiny matrices a fused broadcast-multiply-sum, which XLA on CPU runs far faster than a
    dot call inside a scan step."""
    if a.size <= 1024:
        return jnp.sum(a * x[..., None, :], axis=-1)  # explicit: (m, n) * (1, n)
    return a @ x


#: Largest number of time steps of one run: the step counter and ``diverged_step`` are int32 in float32
#: runs, and 2³¹ RK4 steps take hours to days; chain runs (``final_eta`` → ``eta0``) for longer records.
MAX_STEPS = 2**31 - 1

#: Default share of the available memory a run's saved record may take (:func:`check_record_size`).
RECORD_MEMORY_FRACTION = 0.5

#: What :func:`simulate` does when Δt is outside RK4's stability region of the linearised system.
STABILITY_POLICIES = ("error", "warn", "off")


def _is_int(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


def _check_run(n_steps, save_every, dt, dtype=None):
    """Validate the run length, decimation and step (ValueError naming the argument and value)."""
    if not _is_int(n_steps) or n_steps < 1:
        raise ValueError(f"n_steps must be a positive int, got {n_steps!r}")
    if n_steps > MAX_STEPS:
        raise ValueError(f"n_steps = {n_steps:.3g} exceeds the limit of {MAX_STEPS} steps per run (int32 step "
                         "counter; hours to days of RK4 steps): raise dt or chain runs (final_eta -> eta0)")
    if not _is_int(save_every) or save_every < 1:
        raise ValueError(f"save_every must be a positive int, got {save_every!r}")
    if n_steps % save_every:
        lo, hi = n_steps - n_steps % save_every, n_steps - n_steps % save_every + save_every
        alt = f"n_steps = {lo} or {hi}" if lo else f"n_steps = {hi}"
        raise ValueError(f"save_every = {save_every} does not divide n_steps = {n_steps} (the run is never silently "
                         f"lengthened or shortened): use {alt}, or a divisor of {n_steps}")
    try:
        h = float(dt)
    except (TypeError, ValueError):
        raise ValueError(f"dt must be a real number of seconds, got {dt!r}") from None
    if not math.isfinite(h) or not h > 0:
        raise ValueError(f"dt must be finite and > 0 (s), got {dt!r}")
    finfo = np.finfo(np.dtype(dtype) if dtype is not None else np.float64)
    if h < float(finfo.tiny):
        raise ValueError(f"dt = {h!r} s is below the smallest normal {finfo.dtype} number ({finfo.tiny}): "
                         "the stage times t + dt/2 would not be resolved")
    # t = k·Δt is held in the run's dtype: it must resolve the half step Δt/2 up to the end of the run
    if n_steps * float(finfo.eps) >= 0.5:
        raise ValueError(f"n_steps = {n_steps} is too many for {finfo.dtype} time: t = k*dt no longer resolves the "
                         f"half step after {int(0.5 / float(finfo.eps))} steps; run in float64 or raise dt")


def available_memory_bytes(device=None) -> int:
    """Memory a run can still allocate, in bytes: the free memory of an accelerator (``bytes_limit −
    bytes_in_use`` of ``device``, default the first JAX device) when JAX reports it, else the host's
    available memory (``MemAvailable`` of /proc/meminfo, else ``os.sysconf`` available pages × page size)."""
    dev = jax.devices()[0] if device is None else device
    if dev.platform != "cpu":
        try:
            stats = dev.memory_stats() or {}
            if "bytes_limit" in stats:
                return int(stats["bytes_limit"]) - int(stats.get("bytes_in_use", 0))
        except Exception:  # noqa: BLE001 — backends without memory statistics
            pass
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):  # pragma: no cover - non-POSIX
        return 2**63 - 1


def record_bytes(structure: AbstractStructure, n_steps: int, save_every: int = 1, batch: int = 1) -> int:
    """Bytes of the saved record of a coupled run: n_steps/save_every samples × (1 + 2 n_modes + 6 n_nodes)
    values (t, η, η̇, q, F) × the structure's itemsize × ``batch`` (members of a vmapped batch)."""
    per_sample = 1 + 2 * structure.n_modes + 6 * structure.n_nodes
    itemsize = np.dtype(structure.mode_shapes.dtype).itemsize
    return (int(n_steps) // int(save_every)) * per_sample * itemsize * int(batch)


def _gb(n) -> str:
    return f"{n / 1e9:.3g} GB" if n >= 1e8 else f"{n / 1e6:.3g} MB"


def check_record_size(n_bytes: int, max_record_bytes=None, *, what="the saved record", hint="") -> None:
    """Refuse (ValueError saying how much) a record of ``n_bytes`` above ``max_record_bytes`` (default
    :data:`RECORD_MEMORY_FRACTION` × :func:`available_memory_bytes`; ``math.inf`` disables the guard)."""
    if max_record_bytes is None:
        limit = RECORD_MEMORY_FRACTION * available_memory_bytes()
        whose = f"{RECORD_MEMORY_FRACTION:.0%} of the available memory ({_gb(limit / RECORD_MEMORY_FRACTION)})"
    else:
        limit = float(max_record_bytes)
        if not limit > 0:
            raise ValueError(f"max_record_bytes must be > 0 (bytes; math.inf disables the guard), "
                             f"got {max_record_bytes!r}")
        whose = "max_record_bytes"
    if n_bytes > limit:
        raise ValueError(f"{what} would need {_gb(n_bytes)}, more than {whose} = {_gb(limit)}{hint}")


def _check_checkpoint(checkpoint, save_every):
    if checkpoint is None:
        return None
    if not isinstance(checkpoint, int) or isinstance(checkpoint, bool) or checkpoint < 1 or checkpoint % save_every:
        raise ValueError(f"checkpoint must be None or a positive int multiple of save_every={save_every} "
                         f"(time steps per checkpointed chunk), got {checkpoint!r}")
    return checkpoint


#: XLA:CPU runs a loop body's kernels one after the other in the calling thread only when the body is
#: short (≤ 8 kernels) or every buffer it touches is at most this many bytes; otherwise each iteration
#: goes through its dataflow executor (dependency counting, tasks handed to a thread pool), which costs
#: more than the arithmetic of a small model's step.  :func:`_grouped_scan` keeps a step's per-iteration
#: output buffers under it by saving samples in small groups.
XLA_CPU_SMALL_BUFFER_BYTES = 512


def _group_size(f, carry, length: int) -> int:
    """Iterations per saved group for :func:`_grouped_scan`: the most whose stacked outputs (the largest
    leaf of ``f``'s per-iteration output × the group) stay within :data:`XLA_CPU_SMALL_BUFFER_BYTES`,
    preferring a divisor of ``length`` (no tail) of at least half of it."""
    out = jax.eval_shape(lambda c: f(c, None)[1], carry)
    sizes = [math.prod(o.shape) * np.dtype(o.dtype).itemsize for o in jax.tree_util.tree_leaves(out)]
    if not sizes or max(sizes) == 0:
        return 1
    g = max(1, min(XLA_CPU_SMALL_BUFFER_BYTES // max(sizes), length))
    for d in range(g, max(1, g // 2) - 1, -1):
        if length % d == 0:
            return d
    return g


def _grouped_scan(f, carry, length: int, unroll: int = 1, group: int | None = 1):
    """``jax.lax.scan(f, carry, None, length=length, unroll=unroll)`` with the same carry and stacked
    outputs (the same operations in the same order, hence the same numbers), run as an outer scan over
    groups of ``group`` iterations (``None``: :func:`_group_size`) and a tail of the remainder.

    Why: the inner loop then writes each iteration's outputs into small per-group buffers, so XLA:CPU
    executes its body sequentially (:data:`XLA_CPU_SMALL_BUFFER_BYTES`), and the outer loop writes one
    group per iteration — ≈ 1.5× faster per step for a section model than one flat scan writing every
    step into the full record.
    """
    if group is None:
        group = _group_size(f, carry, length)
    if group <= 1 or length < 2 * group:
        return jax.lax.scan(f, carry, None, length=length, unroll=unroll)
    n_groups, tail = divmod(length, group)

    def outer(c, _):
        return jax.lax.scan(f, c, None, length=group, unroll=min(unroll, group))

    carry, ys = jax.lax.scan(outer, carry, None, length=n_groups)
    ys = jax.tree_util.tree_map(lambda y: y.reshape((n_groups * group,) + y.shape[2:]), ys)
    if tail:
        carry, rest = jax.lax.scan(f, carry, None, length=tail, unroll=min(unroll, tail))
        ys = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a, b]), ys, rest)
    return carry, ys


def _nested_scan(step, carry, n_steps, save_every, unroll=1, checkpoint=None, group=1):
    """Scan ``step`` n_steps times, saving its output every ``save_every`` steps (memory ∝ n_steps/save_every);
    ``unroll`` steps per loop iteration.

    ``group`` (saved samples per group, None for automatic; default 1: one flat scan): the saved samples
    are written group by group (:func:`_grouped_scan`; same numbers, faster on CPU for small models).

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
        return _grouped_scan(block, carry, n_blocks, block_unroll, group)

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


#: Up to this many elements :func:`_bitwise_or_all` ORs them one by one (one fused kernel).
_OR_CHAIN_ELEMENTS = 32


def _bitwise_or_all(flags):
    """Bitwise OR of every element of a list of int32 arrays: for a few elements an explicit chain of
    ORs (one fused kernel; XLA would split a reduction of a concatenation into one reduction per
    array), else one reduction."""
    if sum(f.size for f in flags) <= _OR_CHAIN_ELEMENTS:
        out = jnp.int32(0)
        for f in flags:
            for v in jnp.ravel(f):
                out = out | v
        return out
    return jax.lax.reduce(jnp.concatenate([jnp.ravel(f) for f in flags]), np.int32(0), jax.lax.bitwise_or, (0,))


class CoupledStep(eqx.Module):
    """The coupled RK4 step of :func:`simulate` as a reusable pair, for drivers that accumulate their
    own statistics in the scan carry (e.g. :mod:`jaxaero.ensemble`).

    ``carry = init(eta0, eta_dot0)``; ``carry, (eta, eta_dot, F) = step(carry)`` advances one step and
    returns the state and section forces at the *start* of the step.  The carry is
    ``((eta, eta_dot, aero_state), status, diverged_step, step_index, eta_ddot)`` with ``status`` a
    :class:`~jaxaero._results.RESULTS` item (the first failure is kept).  One classical RK4 step
    (:func:`jaxaero.integrate.rk4_step`); for a model with ``uses_acceleration`` the stage accelerations are
    chained (static branch), and a :class:`~jaxaero.structure.ModalStructure` takes the diagonal fast path.

    ``one`` (optional): a *runtime* array equal to 1 (an argument of the compiled function, never a
    constant).  With it the step is compiled without redundant work (what :func:`simulate` uses): the
    wind samples of the three stage times (stacked, one kernel per wind component) and each stage's
    section forces are divided by ``one`` — exact (x / 1 = x for every float), but division is an
    "expensive" operation to XLA's fusion pass, so XLA computes each of them once instead of
    re-evaluating their cosines and sines inside every kernel that reads them (XLA counts cos/sin as
    cheap and duplicates them freely: ≈ 5× the trigonometric calls of the step before); and the
    finiteness, divergence-limit and force checks are one fused OR.  The arithmetic is the same; only
    its grouping into kernels changes, which moves results by a few ulp where XLA contracts a
    multiply–add into an FMA differently (≤ 1e-13 relative over 6,000 steps).  Without ``one`` (default)
    the step is the plain formulation.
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
    one: Array | None

    def __init__(self, structure, model, wind, dt, divergence_limit, one=None):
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
        self.one = None if one is None else jnp.asarray(one, structure.mode_shapes.dtype)

    def _keep(self, v):
        """``v`` (a pytree) divided by the runtime ``one``: computed once by XLA (class docstring)."""
        return v if self.one is None else jax.tree_util.tree_map(lambda a: a / self.one, v)

    def _parts(self):
        structure, n_modes, n_nodes = self.structure, self.structure.n_modes, self.structure.n_nodes
        dtype = structure.mode_shapes.dtype
        A, G, phi = self.A, self.G, self.phi  # tiny matrices: fused multiply–sum, not dot calls

        def phi_mv(v):
            return _matvec(phi, v)

        def kinematics(eta, eta_dot, eta_ddot):
            q = phi_mv(eta).reshape(n_nodes, 3)
            qd = phi_mv(eta_dot).reshape(n_nodes, 3)
            qdd = phi_mv(eta_ddot).reshape(n_nodes, 3)
            return Kinematics(q, qd, qdd)

        def sample(t):
            return self.wind.evaluate(t).broadcast((n_nodes,))

        def rhs(t, x, acc, w=None):
            """(ẋ, F, η̈) with the section accelerations handed to the model taken from ``acc`` and the wind
            sample ``w`` (default: sampled at ``t``)."""
            eta, eta_dot, s = x
            kin = kinematics(eta, eta_dot, acc)
            w = sample(t) if w is None else w
            F = self._keep(self.model.forces(s, t, kin, w))
            if self.stiffness_diag is not None:
                k_d, c_d = (jnp.broadcast_to(a, eta.shape) for a in (self.stiffness_diag, self.damping_diag))
                free = -k_d * eta - c_d * eta_dot
            else:
                free = _matvec(A, jnp.concatenate([eta, eta_dot]))[n_modes:]
            eta_ddot = free + _matvec(G, F.reshape(-1))
            return (eta_dot, eta_ddot, self.model.state_derivative(s, t, kin, w)), F, eta_ddot

        return dtype, phi_mv, kinematics, sample, rhs

    def _stage_samples(self, sample, t):
        """Wind samples at the RK4 stage times (t, t + Δt/2, t + Δt), the fluctuations of the three times
        stacked and kept together (one kernel per component; the mean speed U is time-independent)."""
        dt = self.dt
        ws = [sample(t), sample(t + dt / 2), sample(t + dt)]
        names = [f.name for f in dataclasses.fields(WindSample) if f.name != "U"]
        kept = self._keep({n: jnp.stack([getattr(w, n) for w in ws]) for n in names})
        return [dataclasses.replace(w, **{n: kept[n][i] for n in names}) for i, w in enumerate(ws)]

    def init(self, eta0, eta_dot0):
        dtype, _, kinematics, sample, rhs = self._parts()
        t0 = jnp.asarray(0.0, dtype)
        acc = jnp.zeros_like(eta0)
        s0 = self.model.init(kinematics(eta0, eta_dot0, acc), sample(t0))
        for _ in range(2):  # fixed-point estimate of the initial acceleration (exact for q̈-free models)
            acc = rhs(t0, (eta0, eta_dot0, s0), acc)[2]
        return ((eta0, eta_dot0, s0), RESULTS.successful, jnp.asarray(-1), jnp.asarray(0), acc)

    def step(self, carry):
        """One step: ``(carry_next, (eta, eta_dot, F))`` (class docstring)."""
        return self.checked_step(carry)[:2]

    def checked_step(self, carry):
        """:meth:`step` plus a bool: whether the returned section forces ``F`` are all finite."""
        if self.one is not None:
            return self._fused_step(carry)
        dtype, phi_mv, kinematics, sample, rhs = self._parts()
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
        q_new = phi_mv(jnp.where(finite, eta_n, 0.0))
        within = jnp.all(jnp.abs(q_new.reshape(n_nodes, 3)) <= jnp.broadcast_to(limit, (n_nodes, 3)))
        carry = _advance(status, in_domain, finite, within, x, new, div_step, k, acc, a4)
        return carry, (x[0], x[1], F), jnp.all(jnp.isfinite(F))

    def _fused_step(self, carry):
        """:meth:`checked_step` compiled for few kernels (``one`` given; class docstring): the same RK4
        stages, model calls and status rules as the plain step."""
        dtype, phi_mv, kinematics, sample, rhs = self._parts()
        n_nodes, dt = self.structure.n_nodes, self.dt
        limit = jnp.array([self.divergence_limit[0], self.divergence_limit[0], self.divergence_limit[1]], dtype)
        x, status, div_step, k, acc = carry
        t = (k * dt).astype(dtype)
        w0, wh, w1 = self._stage_samples(sample, t)
        stage_wind = (w0, wh, wh, w1)
        if not self.model.uses_acceleration:  # static branch: no acceleration chain in the loop
            acc_in = jnp.zeros_like(acc)
            new, F, _ = rk4_step(rhs, t, x, dt, acc_in, chain=False, stage_data=stage_wind)
            a4 = acc
        else:
            acc_in = acc
            new, F, a4 = rk4_step(rhs, t, x, dt, acc, chain=True, stage_data=stage_wind)
        in_domain = self.model.valid(x[2], t, kinematics(x[0], x[1], acc_in), w0)
        eta_n, eta_dot_n, s_n = new
        s_n = self.model.update(s_n, t + dt, kinematics(eta_n, eta_dot_n, a4), w1)
        new = (eta_n, eta_dot_n, s_n)
        # one reduction for all checks: bit 1 a non-finite new state, bit 0 a section displacement beyond
        # the limit (or NaN), bit 2 non-finite forces at the start of the step
        flags = [2 * (~jnp.isfinite(jnp.ravel(leaf))).astype(jnp.int32) for leaf in jax.tree_util.tree_leaves(new)]
        q_new = phi_mv(eta_n).reshape(n_nodes, 3)
        flags.append((~(jnp.abs(q_new) <= jnp.broadcast_to(limit, q_new.shape))).astype(jnp.int32).ravel())
        flags.append(4 * (~jnp.isfinite(F)).astype(jnp.int32).ravel())
        code = _bitwise_or_all(flags)
        finite, within, F_finite = (code & 2) == 0, (code & 1) == 0, (code & 4) == 0
        carry = _advance(status, in_domain, finite, within, x, new, div_step, k, acc, a4)
        return carry, (x[0], x[1], F), F_finite


def _advance(status, in_domain, finite, within, x, new, div_step, k, acc, a4):
    """The next carry of a checked step: the first failure of this step (out of range, then non-finite, then
    beyond the divergence limit) is recorded once, at step ``k``; a failed sample keeps its state ``x`` and
    acceleration ``acc`` (frozen), a successful one takes ``new`` and ``a4``."""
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
    return (x_next, new_status, div_step, k + 1, acc_next)


# ------------------------------------------------------------------------------------------------
# Step-size check: numerical vs physical instability
# ------------------------------------------------------------------------------------------------


def _rk4_abs(z):
    return np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)


def _rk4_ray_limit(direction: complex) -> float:
    """Largest r such that |R(r·d)| ≤ 1 on [0, r] along the unit direction ``d`` (Re d ≤ 0) of RK4's
    amplification factor R(z) = 1 + z + z²/2 + z³/6 + z⁴/24 (2.785… on the negative real axis, 2√2 on
    the imaginary axis)."""
    r = np.linspace(1e-6, 3.0, 3001)  # the region lies inside |z| < 3
    out = np.nonzero(_rk4_abs(r * direction) > 1 + 1e-12)[0]
    if out.size == 0:
        return 3.0
    lo, hi = r[max(out[0] - 1, 0)], r[out[0]]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _rk4_abs(mid * direction) <= 1 + 1e-12 else (lo, mid)
    return float(lo)


@dataclasses.dataclass(frozen=True)
class StepStability:
    """RK4 step check of a coupled run (:func:`step_stability`).

    Fields: ``dt`` (s); ``eigenvalues`` (1/s) of the coupled right-hand side linearised at the initial
    state (structure, aerodynamic forces and internal aerodynamic states); ``max_abs_lambda_dt`` = max
    |λ|Δt; ``dt_limit`` (s): the largest Δt keeping every physically stable eigenvalue (Re λ ≤ 0) inside
    RK4's stability region (inf if none constrains it); ``numerically_stable``: Δt ≤ ``dt_limit``;
    ``physically_stable``: no eigenvalue with Re λ > 0; ``growth_rate`` (1/s): max Re λ;
    ``resolved``: max |λ|Δt ≥ max(100 ε, 2π/:data:`MAX_STEPS`) — a step changes the state, and one
    period of the fastest mode fits in the steps of one run.
    """

    dt: float
    eigenvalues: np.ndarray
    max_abs_lambda_dt: float
    dt_limit: float
    numerically_stable: bool
    physically_stable: bool
    growth_rate: float
    resolved: bool

    __repr__ = result_repr(units={"dt": "s", "eigenvalues": "1/s", "dt_limit": "s", "growth_rate": "1/s"})

    @property
    def divergence(self) -> str | None:
        """What a divergence of this run would be: ``"numerical"`` (Δt beyond RK4's region),
        ``"physical"`` (an unstable eigenvalue), or None (the linearised system and the step are stable;
        a divergence would be nonlinear, amplitude-dependent)."""
        if not self.numerically_stable:
            return "numerical"
        if not self.physically_stable:
            return "physical"
        return None

    def suggested_dt(self) -> float:
        """A step for the run: half of ``dt_limit`` (RK4 then damps a lightly damped mode by
        ζ_num ≈ (ωΔt)⁵/144, a few per cent at ωΔt ≈ 1.4; use ωΔt ≲ 0.5 where σ must be accurate)."""
        return 0.5 * self.dt_limit

    def describe(self) -> str:
        """One sentence for messages."""
        lam = self.eigenvalues[np.argmax(np.abs(self.eigenvalues))] if self.eigenvalues.size else 0j
        txt = (f"dt = {self.dt:g} s: max |lambda| dt = {self.max_abs_lambda_dt:.3g} (lambda = {lam:.4g} 1/s of the "
               f"linearised system); RK4 is stable for dt <= {self.dt_limit:.4g} s")
        if not self.physically_stable:
            txt += f"; the linearised system is physically unstable (growth rate {self.growth_rate:.4g} 1/s)"
        return txt


def _jacobian(structure, model, wind, eta0, eta_dot0):
    # the right-hand side does not depend on the step (dt = 1 here): one compilation serves every dt
    stepper = CoupledStep(structure, model, wind, 1.0, (math.inf, math.inf))
    x0, _, _, _, acc = stepper.init(eta0, eta_dot0)
    rhs = stepper._parts()[4]
    v0, unravel = ravel_pytree(x0)
    f = lambda v: ravel_pytree(rhs(jnp.zeros((), v.dtype), unravel(v), acc)[0])[0]
    return jax.jacfwd(f)(v0)


_jacobian_jit = eqx.filter_jit(_jacobian)


def step_stability(structure: AbstractStructure, model: AbstractForceModel, wind: AbstractWind, dt: float,
                   eta0=None, eta_dot0=None) -> StepStability:
    """Check the RK4 step ``dt`` (s) against the linearised coupled system at the initial state.

    The Jacobian of exactly the right-hand side :func:`simulate` integrates (generalised coordinates,
    velocities and every internal aerodynamic state; the model's forces at t = 0 in ``wind``) is taken
    at (``eta0``, ``eta_dot0``) (default rest) and its eigenvalues λ compared with RK4's stability region
    |R(λΔt)| ≤ 1, R(z) = 1 + z + z²/2 + z³/6 + z⁴/24 (:func:`jaxaero.integrate.rk4_amplification`).
    Concrete inputs only (a ValueError for traced ones).  Returns :class:`StepStability`.
    """
    if is_traced((structure, model, wind, eta0, eta_dot0)):
        raise ValueError("step_stability needs concrete inputs (it is skipped inside jit/vmap/grad)")
    n, dtype = structure.n_modes, structure.mode_shapes.dtype
    eta0 = jnp.zeros(n, dtype) if eta0 is None else jnp.asarray(eta0, dtype)
    eta_dot0 = jnp.zeros(n, dtype) if eta_dot0 is None else jnp.asarray(eta_dot0, dtype)
    J = np.asarray(_jacobian_jit(structure, model, wind, eta0, eta_dot0), dtype=float)
    h = float(dt)
    if not np.all(np.isfinite(J)):
        lam = np.full(J.shape[0], np.nan + 0j)
        return StepStability(h, lam, math.nan, math.nan, True, True, math.nan, True)
    lam = np.linalg.eigvals(J).astype(complex)
    mag = np.abs(lam)
    scale = float(mag.max()) if mag.size else 0.0
    tol = 1e-9 * scale
    stable_modes = (lam.real <= tol) & (mag > 1e-12 * max(scale, 1e-300))
    limits = [_rk4_ray_limit(complex(min(l.real, 0.0), l.imag) / abs(l)) / abs(l) for l in lam[stable_modes]]
    dt_limit = min(limits) if limits else math.inf
    eps = float(np.finfo(np.dtype(dtype)).eps)
    return StepStability(
        dt=h, eigenvalues=lam, max_abs_lambda_dt=scale * h, dt_limit=float(dt_limit),
        numerically_stable=bool(h <= dt_limit), physically_stable=bool(not np.any(lam.real > tol)),
        growth_rate=float(lam.real.max()) if lam.size else 0.0,
        resolved=bool(scale == 0.0 or scale * h >= max(100 * eps, 2 * math.pi / MAX_STEPS)),
    )


def check_step_stability(structure, model, wind, dt, eta0=None, eta_dot0=None, policy: str = "error"):
    """:func:`step_stability` with a policy: ``"error"`` raises ValueError when the step is outside RK4's
    stability region of a physically stable system (the run would diverge numerically) or too small to
    change the state; ``"warn"`` issues a ``RuntimeWarning`` instead; ``"off"`` does nothing (returns
    None).  Returns the :class:`StepStability` (None when skipped, also for traced inputs)."""
    if policy not in STABILITY_POLICIES:
        raise ValueError(f"stability must be one of {', '.join(map(repr, STABILITY_POLICIES))}, got {policy!r}")
    if policy == "off" or is_traced((structure, model, wind, eta0, eta_dot0)):
        return None
    rep = step_stability(structure, model, wind, dt, eta0, eta_dot0)
    msg = None
    if not rep.numerically_stable:
        what = ("a run would diverge numerically (RK4 instability), not physically" if rep.physically_stable else
                "its physically stable modes would also diverge numerically (RK4 instability)")
        msg = f"{rep.describe()}: {what}; use dt <= {rep.dt_limit:.4g} s (e.g. dt = {rep.suggested_dt():.3g} s)"
    elif not rep.resolved:
        msg = (f"dt = {rep.dt:g} s is absurdly small: max |lambda| dt = {rep.max_abs_lambda_dt:.3g}, so one period of "
               f"the fastest mode would take more than the {MAX_STEPS} steps of a run (or a step would not change "
               f"the state); use dt ~ {rep.suggested_dt() / 10:.3g} s")
    if msg is not None:
        if policy == "error":
            raise ValueError(msg + " (or stability='warn'/'off')")
        warnings.warn(msg, RuntimeWarning, stacklevel=3)
    return rep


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
    stability: str = "error",
    max_record_bytes: float | None = None,
    batch: int = 1,
    _lower: bool = False,
) -> SimulationResult:
    """Coupled aeroelastic run of ``structure`` under ``model`` forces in ``wind``.

    Args:
        structure: modal structure (section or span model).
        model: any force model following the protocol (``jaxaero.forces.base``).
        wind: wind input; fields of its samples broadcast to the structure's nodes.
        dt: fixed time step (s; finite, > 0); RK4 damps a mode of circular frequency ω by
            ζ_num ≈ (ωΔt)⁵/144, which biases the response σ of a lightly damped mode by
            ≈ −ζ_num/(2ζ_total) (README, limits).
        n_steps: number of steps (static; ≤ :data:`MAX_STEPS`).
        eta0, eta_dot0: initial generalised displacements/velocities (default zero).
        save_every: keep every ``save_every``-th sample (static; must divide ``n_steps``).
        divergence_limit: (translation [m], rotation [rad]) beyond which a section displacement is
            declared diverged.
        unroll: time steps per iteration of the compiled loop (static; same result).  On CPU the default
            1 is about the fastest: the saved samples are written in small groups, so a small model's loop
            body runs its kernels back to back (:func:`_grouped_scan`), and unrolling only lengthens the
            compile (``benchmarks/simulate.py`` times 1, 2, 4, 8).
        checkpoint: None (default) or c, time steps per checkpointed chunk (static; a multiple of
            ``save_every``): the scan runs over chunks of c steps, each under ``jax.checkpoint``, so
            reverse-mode gradients through the run store only chunk boundaries and recompute one chunk
            at a time — memory ∝ n/c + c (∝ √n for c ≈ √n) instead of ∝ n, for ≈ one extra forward
            pass of compute.  Same numbers as without (forward and gradients).
        throw: if True, a non-successful status raises (``equinox.error_if``; an
            ``EquinoxRuntimeError`` naming the failure); default False returns it in the result (so a
            vmapped batch reports per-sample status).
        stability: ``"error"`` (default), ``"warn"`` or ``"off"``: what happens when ``dt`` lies outside
            RK4's stability region of the system linearised at the initial state (the run would
            diverge numerically; :func:`check_step_stability`).  Concrete inputs only (skipped inside a
            user's ``jit``/``vmap``/``grad``).
        max_record_bytes: largest saved record allowed (bytes; default half of the available memory,
            ``math.inf`` disables the guard, :func:`check_record_size`).
        batch: members the caller will ``vmap`` this call over (only multiplies the record size of the
            memory guard, which sees one member).

    Returns:
        :class:`SimulationResult`.  ``jax.vmap`` over any array input (e.g. ``SteadyWind(U)``) works.
    """
    dtype = structure.mode_shapes.dtype
    _check_run(n_steps, save_every, dt, dtype)
    if not _is_int(unroll) or unroll < 1:
        raise ValueError(f"unroll must be a positive int, got {unroll!r}")
    _check_checkpoint(checkpoint, save_every)
    if not _is_int(batch) or batch < 1:
        raise ValueError(f"batch must be a positive int, got {batch!r}")
    check_record_size(record_bytes(structure, n_steps, save_every, batch), max_record_bytes,
                      what=f"the saved record of {n_steps // save_every} samples"
                           + (f" x {batch} members" if batch > 1 else ""),
                      hint="; raise save_every, shorten the run, or use the streaming statistics of "
                           "jaxaero.ensemble (streaming_statistics: memory independent of the record length)")
    for nm, v in (("eta0", eta0), ("eta_dot0", eta_dot0)):  # issue #30: a clear message, not a broadcast error
        if v is not None and tuple(np.shape(v))[-1:] != (structure.n_modes,):
            raise ValueError(f"simulate: {nm} has shape {tuple(np.shape(v))}: expected ({structure.n_modes},), one "
                             f"generalised coordinate per mode of the structure ({structure.n_modes} modes)")
    check_step_stability(structure, model, wind, dt, eta0, eta_dot0, stability)
    # ``one``: a runtime 1 for the step's exact x / 1 kernel boundaries (CoupledStep); a NumPy array, so an
    # argument of the compiled program (inside a caller's jit it becomes a constant and the boundaries
    # fold away: same results, the plain kernel layout)
    kwargs = dict(dt=float(dt), n_steps=int(n_steps), eta0=eta0, eta_dot0=eta_dot0, save_every=int(save_every),
                  divergence_limit=divergence_limit, unroll=int(unroll), checkpoint=checkpoint, throw=throw,
                  one=np.ones((), dtype))
    if _lower:
        return _simulate.lower(structure, model, wind, **kwargs)
    return _simulate(structure, model, wind, **kwargs)


def lower_simulate(structure, model, wind, **kwargs):
    """The lowered (``jax.stages.Lowered``-like) program that :func:`simulate` runs for these arguments
    (same keywords, same validation), for performance work: ``lower_simulate(...).compile()`` gives the
    compiled program, whose optimised HLO text (``.compiled.as_text()``) shows the kernels of a time
    step (``benchmarks/simulate.py`` counts them)."""
    return simulate(structure, model, wind, _lower=True, **kwargs)


def _pack(outs):
    """One step's outputs (a tuple of arrays) as one flat vector when they share a dtype (one record
    write per step instead of one per array; :func:`_unpack` restores them), else unchanged."""
    if len({a.dtype for a in outs}) != 1:
        return outs
    return jnp.concatenate([jnp.ravel(a) for a in outs])


def _unpack(record, shapes):
    """The per-array records of a record of :func:`_pack`-ed steps (``shapes``: the shapes of one step's
    outputs)."""
    if isinstance(record, tuple):
        return record
    out, i = [], 0
    for shape in shapes:
        n = math.prod(shape)
        out.append(record[:, i:i + n].reshape((record.shape[0],) + tuple(shape)))
        i += n
    return tuple(out)


@eqx.filter_jit
def _simulate(structure, model, wind, *, dt, n_steps, eta0, eta_dot0, save_every, divergence_limit, unroll,
              checkpoint, throw, one=None) -> SimulationResult:
    """The compiled body of :func:`simulate` (inputs already validated)."""
    checkpoint = _check_checkpoint(checkpoint, save_every)
    wind.check_covers(n_steps * dt)
    n_modes, n_nodes = structure.n_modes, structure.n_nodes
    dtype = structure.mode_shapes.dtype
    eta0 = jnp.zeros(n_modes, dtype) if eta0 is None else jnp.asarray(eta0, dtype)
    eta_dot0 = jnp.zeros(n_modes, dtype) if eta_dot0 is None else jnp.asarray(eta_dot0, dtype)
    stepper = CoupledStep(structure, model, wind, float(dt), tuple(float(v) for v in divergence_limit), one=one)

    def step(c, _):
        # the recorded forces are frozen like the state: once the run failed (or where they are not
        # finite) the sample repeats the last finite forces of a successful step
        inner, F_last = c
        ok_before = inner[1] == RESULTS.successful
        inner, (eta, eta_dot, F), F_finite = stepper.checked_step(inner)
        F = jnp.where(ok_before & F_finite, F, F_last)
        return (inner, F), _pack((eta, eta_dot, F))

    carry0 = (stepper.init(eta0, eta_dot0), jnp.zeros((n_nodes, 3), dtype))
    ((xf, status, div_step, _, _), _), record = _nested_scan(
        step, carry0, n_steps, save_every, unroll, checkpoint, group=None
    )
    eta, eta_dot, F = _unpack(record, [(n_modes,), (n_modes,), (n_nodes, 3)])
    n_save = n_steps // save_every
    t = (jnp.arange(n_save) * (save_every * dt)).astype(dtype)
    q = jnp.einsum("nkm,sm->snk", structure.mode_shapes, eta)
    n_valid = jnp.where(div_step < 0, n_save, div_step // save_every + 1)
    status = maybe_throw(status, throw, "simulate")
    return SimulationResult(t, eta, eta_dot, q, F, status, div_step, xf[0], xf[1], xf[2], n_valid)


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
    max_record_bytes: float | None = None,
) -> ForcedMotionResult:
    """Forced-motion run: prescribed section motion ``motion.evaluate(t) -> Kinematics`` (3,) and
    ``wind`` → forces (D, L, M) per unit length, internal aerodynamic states integrated by RK4
    (:func:`jaxaero.integrate.rk4_step`), the model's ``update`` once per step.  ``throw=True`` raises on
    a non-successful status (out of the model's domain, non-finite) instead of returning it.
    ``checkpoint`` (time steps per ``jax.checkpoint``-ed chunk, a multiple of ``save_every``): gradient
    memory ∝ n/c + c instead of ∝ n, same numbers (as in :func:`simulate`).  ``dt``, ``n_steps`` and
    ``save_every`` are validated and the record (10 values per saved sample) is guarded as in
    :func:`simulate` (``max_record_bytes``)."""
    _check_run(n_steps, save_every, dt)
    check_record_size((n_steps // save_every) * 10 * 8, max_record_bytes,
                      what=f"the saved record of {n_steps // save_every} samples", hint="; raise save_every")
    return _simulate_forced(model, motion, wind, dt=float(dt), n_steps=int(n_steps), save_every=int(save_every),
                            checkpoint=checkpoint, throw=throw)


@eqx.filter_jit
def _simulate_forced(model, motion, wind, *, dt, n_steps, save_every, checkpoint, throw) -> ForcedMotionResult:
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
