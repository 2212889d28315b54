"""Monte Carlo buffeting ensembles: time-domain runs vmapped over PRNG keys and mean speeds with the
statistics accumulated in the scan carry (memory independent of the record length).

One ensemble member = one turbulent field and one coupled aeroelastic run with any force model.  The
field is either a record materialised before the run (:class:`jaxaero.wind.SpectralRepresentation`, key in
→ record out; memory ∝ record length) or generated block by block inside the scan
(:class:`jaxaero.wind.streaming.StreamingTurbulence`: one FFT block of filtered white noise per Welch
half-segment; memory independent of the record length).  The run is integrated exactly as
:func:`jaxaero.simulate.simulate` does (classical RK4 at a fixed step, internal aerodynamic states
integrated with the structure, the model's discrete ``update`` once per step, divergence/non-finite
status with the state frozen at its last valid value).  Instead of saving the trajectory the scan
carries, per output channel (node displacements q = (y, z, θ) at every node, and the generalised
coordinates η),

* count, mean and the sum of squared deviations (Chan–Welford block updates; numerically stable in
  float32), hence standard deviation σ and RMS;
* running maximum and minimum;
* the Welch PSD of q (one-sided, Hz; periodic Hann window, 50 % overlap, constant detrend per segment —
  identical to ``scipy.signal.welch(x, fs=1/dt, nperseg=nperseg)``), accumulated segment by segment.

The first ``discard_steps`` steps (start-up transient from rest) are excluded from the statistics.

``run_ensemble`` vmaps members over (key, U), runs the batch in chunks (one compilation, a progress
bar), and can shard every chunk over all visible devices with ``jax.sharding`` (a 1-D mesh over the
batch axis).  Several hosts: call ``jax.distributed.initialize()`` on every process first; then
``jax.devices()`` lists the devices of all hosts and the same mesh spans them (each process must call
``run_ensemble`` with identical arguments; the results are gathered to every host).

Members reuse the simulator's own coupled step (:class:`jaxaero.simulate.CoupledStep`), so ensemble
and single runs integrate identically; only the carry differs (statistics instead of stored records).
For a linear time-invariant model with a streamed wind, ``run_ensemble`` takes that step through its exact
affine form instead (:mod:`jaxaero.linear_step`: the Jacobians of the same step, 32 steps per matrix
product; the same numbers to rounding), chosen automatically only where it is exact (``linear_step``).
"""

from __future__ import annotations

import math
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec
from jaxtyping import Array, Float, Int

from ._repr import result_repr
from ._results import RESULTS, maybe_throw, status_name
from .forces.base import AbstractForceModel
from .linear_step import EXACT_RTOL, AffineStepMap, affine_eligible, checked_map
from .simulate import CoupledStep, _matvec, _nested_scan
from .structure import AbstractStructure, check_record_length
from .wind.deterministic import AbstractWind
from .wind.stochastic import SpectralRepresentation
from .wind.streaming import StreamingTurbulence, TurbulenceStream

__all__ = [
    "MemberStatistics",
    "EnsembleResult",
    "streaming_statistics",
    "member_statistics",
    "run_ensemble",
    "welch_frequencies",
    "TIME_DOMAIN_STATUSES",
]

#: The statuses a time-domain member can end with (names of :class:`jaxaero._results.RESULTS` items).
TIME_DOMAIN_STATUSES = ("successful", "diverged", "nonfinite", "out_of_range")


class MemberStatistics(eqx.Module):
    """Streaming statistics of one run (or, with leading batch axes, of many).

    Fields (q channels are (nodes, 3) = (y [m], z [m], θ [rad]); η channels (modes,)):
        count: number of samples in the statistics (after the discarded transient).
        q_mean, q_std, q_max, q_min: (…, nodes, 3).  ``q_std`` uses 1/count (population variance).
        eta_mean, eta_std, eta_max, eta_min: (…, modes).
        q_psd: (…, nodes, 3, nperseg//2 + 1) one-sided Welch PSD in Hz of q [m²/Hz, rad²/Hz].
        n_segments: Welch segments averaged.
        status: a :class:`~jaxaero._results.RESULTS` item (``successful``, ``diverged``, ``nonfinite``,
            ``out_of_range``; batched with the leading axes); diverged_step (−1 if none).
    """

    count: Int[Array, "..."]
    q_mean: Float[Array, "... nodes 3"]
    q_std: Float[Array, "... nodes 3"]
    q_max: Float[Array, "... nodes 3"]
    q_min: Float[Array, "... nodes 3"]
    eta_mean: Float[Array, "... modes"]
    eta_std: Float[Array, "... modes"]
    eta_max: Float[Array, "... modes"]
    eta_min: Float[Array, "... modes"]
    q_psd: Float[Array, "... nodes 3 nf"]
    n_segments: Int[Array, "..."]
    status: RESULTS
    diverged_step: Int[Array, "..."]

    @property
    def q_rms(self):
        """Root mean square of q about zero, sqrt(σ² + mean²)."""
        return jnp.sqrt(self.q_std**2 + self.q_mean**2)


def welch_frequencies(nperseg: int, dt: float) -> np.ndarray:
    """Frequencies (Hz) of the Welch PSD bins: k / (nperseg dt), k = 0 … nperseg/2."""
    return np.fft.rfftfreq(int(nperseg), d=float(dt))


# ------------------------------------------------------------------------------------------------
# Streaming accumulators
# ------------------------------------------------------------------------------------------------


def _moments_merge(acc, block, axis=0):
    """Chan et al. merge of (count, mean, M2, max, min) with a block (b, ch) (``axis=0``) or (ch, b)
    (``axis=1``)."""
    n, mean, m2, mx, mn = acc
    b = block.shape[axis]
    bmean = jnp.mean(block, axis=axis)
    bm2 = jnp.sum((block - jnp.expand_dims(bmean, axis)) ** 2, axis=axis)
    tot = n + b
    delta = bmean - mean
    mean_new = mean + delta * (b / tot)
    m2_new = m2 + bm2 + delta**2 * (n * b / tot)
    return (tot, mean_new, m2_new, jnp.maximum(mx, block.max(axis=axis)), jnp.minimum(mn, block.min(axis=axis)))


def _check_int(name, v, minimum):
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}, got {v!r}")
    return int(v)


def _streamed_layout(dt, wind_dt, where):
    """(samples per step r, steps per sample q) with one of them 1: the wind of a
    :class:`~jaxaero.wind.streaming.StreamingTurbulence` must be sampled at dt/r or q·dt."""
    ratio = float(dt) / float(wind_dt)
    for r_, q_ in ((round(ratio), 1), (1, round(1 / ratio))):
        if r_ >= 1 and q_ >= 1 and abs(r_ / q_ - ratio) <= 1e-9 * max(ratio, 1.0):
            return int(r_), int(q_)
    raise ValueError(f"{where}the wind sample interval {wind_dt} s must be dt/r or q·dt (r, q integers) for "
                     f"dt = {dt} s")


def _block_runner(stepper, observe, wind, dt, unroll, checkpoint, n_steps_layout):
    """``run(c, length) -> (c, outputs (length, channels))`` for ``length`` steps from carry
    ``c = (simulation carry, wind state)``; a fixed wind (``AbstractWind``) is evaluated inside the
    step, a :class:`~jaxaero.wind.streaming.TurbulenceStream` generates its next block first (one FFT
    convolution) and hands each step the piecewise-linear wind of its own interval."""

    def one(sim, w):
        st = stepper if w is None else eqx.tree_at(lambda s: s.wind, stepper, w)
        sim, out = st.step(sim)
        return sim, observe(out)

    if not isinstance(wind, TurbulenceStream):
        def run(c, length):
            sim, ws = c
            sim, outs = jax.lax.scan(lambda cc, _: one(cc, None), sim, None, length=length,
                                     unroll=min(unroll, length))
            return (sim, ws), outs
    else:
        r, q = n_steps_layout
        dt_w = wind.dt
        hop_m, hop_fft = None, None

        def run(c, length):
            sim, ws = c
            a = ws[2]
            if r >= 1 and q == 1:  # r wind samples per step
                m = length * r
                ws_new, W = wind.block(ws, m, hop_fft if m == hop_m else None)
                xs = (W[:-1].reshape((length, r) + W.shape[1:]), W[r::r])

                def body(cc, x):
                    S = jnp.concatenate([x[0], x[1][None]], axis=0)
                    t0 = (cc[3] * dt).astype(S.dtype)
                    return one(cc, wind.window_wind(S, t0))

                sim, outs = jax.lax.scan(body, sim, xs, unroll=min(unroll, length))
                return (sim, ws_new), outs
            J, e = divmod(length, q)  # q steps per wind sample interval
            m = J + (1 if e else 0)
            ws_new, W = wind.block(ws, m, hop_fft if m == hop_m else None)

            def interval(cc, x, n):
                S = jnp.stack([x[0], x[1]])
                w = wind.window_wind(S, ((a + x[2]) * dt_w).astype(S.dtype))
                return jax.lax.scan(lambda c2, _: one(c2, w), cc, None, length=n, unroll=min(unroll, n))

            outs = []
            if J:
                sim, o = jax.lax.scan(lambda cc, x: interval(cc, x, q), sim, (W[:J], W[1 : J + 1], jnp.arange(J)))
                outs.append(o.reshape((J * q,) + o.shape[2:]))
            if e:
                sim, o = interval(sim, (W[J], W[J + 1], jnp.asarray(J)), e)
                outs.append(o)
            return (sim, ws_new), jnp.concatenate(outs) if len(outs) > 1 else outs[0]

        def set_hop(m, fft):
            nonlocal hop_m, hop_fft
            hop_m, hop_fft = m, fft

        run.set_hop = set_hop

    return _checkpointed(run) if checkpoint else run


def _checkpointed(base):
    """``run(c, length)`` of a block runner under ``jax.checkpoint`` (memory ∝ one block for gradients),
    keeping its ``set_hop`` hook when it has one."""

    def run(c, length):
        return jax.checkpoint(lambda cc: base(cc, length))(c)

    if hasattr(base, "set_hop"):
        run.set_hop = base.set_hop
    return run


def _affine_runner(amap: AffineStepMap, matrices, wind, block_steps, unroll, checkpoint):
    """``run(c, length)`` as :func:`_block_runner` for a streamed wind, with the steps taken by the exact
    affine map ``amap`` (:mod:`jaxaero.linear_step`) in blocks of ``block_steps`` steps (one matrix product
    each; ``matrices[L]`` the block matrix of L steps, precomputed outside the loops); the outputs
    (q, η) of every step are returned channel-major, (channels, length)."""
    r, q = amap.layout
    hop_m, hop_fft = None, None

    def run(c, length):
        sim, ws = c
        m = length * r if q == 1 else -(-length // q)
        ws_new, W = wind.block(ws, m, hop_fft if m == hop_m else None)
        Wf = W.reshape(W.shape[0], -1)  # (m + 1, n_w)
        z = amap.ravel(sim)
        status, div, k = sim[1], sim[2], sim[3]
        L = block_steps
        n_full, rem = divmod(length, L)
        per = L * r if q == 1 else L // q  # samples a block advances
        outs = []
        if n_full:
            z, status, div, Z = amap.advance_blocks(matrices[L], L, n_full, z, Wf[: n_full * per + 1], status, div, k)
            k = k + n_full * L
            outs.append(Z)
        if rem:
            S = Wf[n_full * per : n_full * per + amap.n_samples(rem)]
            z, status, div, Z = amap.advance(matrices[rem], rem, z, S, status, div, k)
            k = k + rem
            outs.append(amap.channels(Z))
        ch = jnp.concatenate(outs, axis=1) if len(outs) > 1 else outs[0]  # (n_q + modes, length)
        sim = amap.unravel_into(z, (sim[0], status, div, k, sim[4]))
        return (sim, ws_new), ch

    def set_hop(m, fft):
        nonlocal hop_m, hop_fft
        hop_m, hop_fft = m, fft

    run.set_hop = set_hop
    return _checkpointed(run) if checkpoint else run


def streaming_statistics(
    structure: AbstractStructure,
    model: AbstractForceModel,
    wind: AbstractWind | TurbulenceStream,
    *,
    dt: float,
    n_steps: int,
    discard_steps: int = 0,
    nperseg: int = 1024,
    eta0=None,
    eta_dot0=None,
    divergence_limit: tuple[float, float] = (50.0, 1.0),
    checkpoint: bool = False,
    unroll: int = 1,
    throw: bool = False,
    step_map: AffineStepMap | None = None,
    block_steps: int = 32,
) -> MemberStatistics:
    """One coupled run (as :func:`jaxaero.simulate.simulate`) returning streaming statistics of the
    samples k = discard_steps … n_steps − 1 instead of the trajectory.  Pure: ``jit``, ``vmap`` and
    ``grad`` (through the scan) apply.  ``nperseg`` (even) is the Welch segment length in samples; the
    statistics window must hold at least one segment.  ``checkpoint=True`` runs every Welch half-segment
    block (nperseg/2 steps, and the discarded start in chunks of that length) under ``jax.checkpoint``:
    reverse-mode memory O(n/nperseg + nperseg) instead of O(n), same numbers.  ``unroll``: time steps
    per iteration of the compiled loops (static; same numbers).  ``throw=True`` raises on a
    non-successful status (``equinox.error_if``) instead of returning it.

    ``wind`` is any :class:`~jaxaero.wind.AbstractWind` (e.g. a record of
    :class:`~jaxaero.wind.SpectralRepresentation`) or a :class:`~jaxaero.wind.streaming.TurbulenceStream`
    (``StreamingTurbulence.stream(key, U)``): the turbulence is then generated block by block inside the
    scan, one block per Welch half-segment, so memory does not grow with ``n_steps``.  Its sample interval
    must be dt/r or q·dt; with q > 1, nperseg/2 and ``discard_steps`` must be multiples of q (the
    wind between samples is linear in time, as for a ``TimeSeriesWind``).

    ``step_map``: an :class:`~jaxaero.linear_step.AffineStepMap` of the same structure, model, mean speed,
    ``dt``, wind layout and divergence limit (built by :func:`run_ensemble` for a linear time-invariant
    model, :func:`jaxaero.linear_step.affine_exact`): the steps are then taken ``block_steps`` at a time
    (a multiple of the steps per wind sample) by one matrix product each — the same numbers as the generic
    step to rounding.  Streamed winds only."""
    if not (float(dt) > 0):
        raise ValueError(f"dt must be > 0, got {dt!r}")
    n_steps = _check_int("n_steps", n_steps, 1)
    discard_steps = _check_int("discard_steps", discard_steps, 0)
    nperseg = _check_int("nperseg", nperseg, 2)
    unroll = _check_int("unroll", unroll, 1)
    if nperseg % 2:
        raise ValueError(f"nperseg must be even, got {nperseg}")
    n_stat = n_steps - discard_steps
    if n_stat < nperseg:
        raise ValueError(
            f"the statistics window n_steps - discard_steps = {n_stat} samples is shorter than one Welch "
            f"segment (nperseg = {nperseg})"
        )
    hop = nperseg // 2
    streamed = isinstance(wind, TurbulenceStream)
    layout = None
    if streamed:
        layout = _streamed_layout(dt, wind.dt, "streaming_statistics: ")
        q = layout[1]
        if hop % q or discard_steps % q:
            raise ValueError(
                f"streaming_statistics: with wind samples every q = {q} steps, nperseg/2 = {hop} and "
                f"discard_steps = {discard_steps} must be multiples of q"
            )
    else:
        wind.check_covers(n_steps * dt)
        if step_map is not None:
            raise ValueError("streaming_statistics: step_map needs a streamed wind (a TurbulenceStream)")
    n_blocks = n_stat // hop
    rest = n_stat - n_blocks * hop
    dtype = structure.mode_shapes.dtype
    n_modes, n_nodes = structure.n_modes, structure.n_nodes
    eta0 = jnp.zeros(n_modes, dtype) if eta0 is None else jnp.asarray(eta0, dtype)
    eta_dot0 = jnp.zeros(n_modes, dtype) if eta_dot0 is None else jnp.asarray(eta_dot0, dtype)
    n_ch = 3 * n_nodes + n_modes
    n_q = 3 * n_nodes
    phi = structure.mode_shapes.reshape(n_q, n_modes)

    def observe(out):
        eta = out[0]
        return jnp.concatenate([_matvec(phi, eta), eta])

    limit = tuple(float(v) for v in divergence_limit)
    if streamed:
        ws = wind.init()
        x0 = wind.first_sample(ws)
        w0 = wind.window_wind(jnp.stack([x0, x0]), 0.0)
        stepper = CoupledStep(structure, model, w0, float(dt), limit)
        r, q = layout
        hop_m = hop * r // q
        if step_map is None:
            run = _block_runner(stepper, observe, wind, dt, unroll, checkpoint, layout)
        else:
            block_steps = min(_check_int("block_steps", block_steps, 1), hop)
            if step_map.layout != layout or block_steps % q:
                raise ValueError(f"streaming_statistics: step_map layout {step_map.layout} and block_steps "
                                 f"{block_steps} must match the wind layout {layout} (block_steps a multiple of "
                                 f"{q})")
            # every block length the runs below use, and its remainder, precomputed outside the loops
            lengths = {hop, discard_steps % hop, n_stat % hop}
            sizes = {n for ln in lengths if ln for n in ({min(block_steps, ln)} | ({ln % block_steps} - {0}))}
            matrices = {n: step_map.block_matrix(n) for n in sorted(sizes)}
            run = _affine_runner(step_map, matrices, wind, block_steps, unroll, checkpoint)
        run.set_hop(hop_m, wind.filter_spectrum(ws, hop_m))
    else:
        ws = None
        stepper = CoupledStep(structure, model, wind, float(dt), limit)
        run = _block_runner(stepper, observe, wind, dt, unroll, checkpoint, None)
    carry = (stepper.init(eta0, eta_dot0), ws)

    # The discarded start: a fixed wind runs it as one scan; a stream runs its remainder modulo nperseg/2
    # first and its whole half-segments inside the statistics scan below, with the statistics masked (one
    # compiled copy of the step for all of them).
    n_pre = discard_steps // hop if streamed else 0
    if discard_steps:
        if streamed:
            tail = discard_steps - n_pre * hop
            if tail:
                carry, _ = run(carry, tail)
        else:
            sim, _ = _nested_scan(lambda c, _: (stepper.step(c)[0], None), carry[0], discard_steps, 1,
                                  unroll=unroll, checkpoint=hop if checkpoint else None)
            carry = (sim, ws)

    window = (0.5 - 0.5 * jnp.cos(2 * jnp.pi * jnp.arange(nperseg) / nperseg)).astype(dtype)
    scale = dt / jnp.sum(window**2)
    nf = hop + 1
    onesided = jnp.full(nf, 2.0, dtype).at[0].set(1.0).at[-1].set(1.0)

    big = jnp.asarray(jnp.inf, dtype)
    mom0 = (jnp.asarray(0, dtype), jnp.zeros(n_ch, dtype), jnp.zeros(n_ch, dtype),
            jnp.full(n_ch, -big), jnp.full(n_ch, big))
    psd0 = jnp.zeros((n_q, nf), dtype)
    ax = 0 if step_map is None else 1  # time axis of the runner's blocks: (length, ch) or (ch, length)
    prev0 = jnp.zeros((hop, n_q) if ax == 0 else (n_q, hop), dtype)

    def outer(c, i):
        # half-segment i: its samples enter the moments from i = n_pre on, and the Welch segment (previous
        # half + this one) from i = n_pre + 1 on (selects: the same arithmetic as unmasked updates)
        sim, mom, prev, psd = c
        sim, blk = run(sim, hop)
        merged = _moments_merge(mom, blk, ax)
        mom = jax.tree_util.tree_map(lambda a, b: jnp.where(i >= n_pre, a, b), merged, mom)
        if ax == 0:
            seg = jnp.concatenate([prev, blk[:, :n_q]], axis=0)  # (nperseg, n_q)
            seg = seg - jnp.mean(seg, axis=0, keepdims=True)
            X = jnp.fft.rfft(seg * window[:, None], axis=0)
            psd = jnp.where(i >= n_pre + 1, psd + (jnp.abs(X) ** 2).T * scale * onesided[None, :], psd)
            return (sim, mom, blk[:, :n_q], psd), None
        seg = jnp.concatenate([prev, blk[:n_q]], axis=1)  # (n_q, nperseg): FFT along the contiguous axis
        seg = seg - jnp.mean(seg, axis=1, keepdims=True)
        X = jnp.fft.rfft(seg * window[None, :], axis=1)
        psd = jnp.where(i >= n_pre + 1, psd + (X.real**2 + X.imag**2) * scale * onesided[None, :], psd)
        return (sim, mom, blk[:n_q], psd), None

    (carry, mom, _, psd), _ = jax.lax.scan(outer, (carry, mom0, prev0, psd0), jnp.arange(n_pre + n_blocks))
    if rest:
        carry, blk = run(carry, rest)
        mom = _moments_merge(mom, blk, ax)
    n_seg = n_blocks - 1
    psd = psd / n_seg
    _, status, div_step, _, _ = carry[0]
    status = maybe_throw(status, throw, "streaming_statistics")
    count, mean, m2, mx, mn = mom
    std = jnp.sqrt(m2 / count)
    q_ = lambda a: a[:n_q].reshape(n_nodes, 3)  # noqa: E731
    e_ = lambda a: a[n_q:]  # noqa: E731
    return MemberStatistics(
        count=jnp.asarray(n_stat), q_mean=q_(mean), q_std=q_(std), q_max=q_(mx), q_min=q_(mn),
        eta_mean=e_(mean), eta_std=e_(std), eta_max=e_(mx), eta_min=e_(mn),
        q_psd=psd.reshape(n_nodes, 3, nf), n_segments=jnp.asarray(n_seg), status=status, diverged_step=div_step,
    )


def _default_steps(generator, dt, where):
    if isinstance(generator, StreamingTurbulence):
        raise ValueError(f"{where}n_steps is required with a StreamingTurbulence generator (it has no record "
                         "length)")
    return int(math.floor((generator.n_samples - 1) * generator.dt / dt + 1e-9))


def _check_generator(generator, where):
    if not isinstance(generator, (SpectralRepresentation, StreamingTurbulence)):
        raise ValueError(f"{where}generator must be a SpectralRepresentation or a StreamingTurbulence, got "
                         f"{type(generator).__name__}")


def member_statistics(
    structure: AbstractStructure,
    model: AbstractForceModel,
    generator: SpectralRepresentation | StreamingTurbulence,
    key,
    U,
    *,
    n_steps: int | None = None,
    dt: float | None = None,
    discard_steps: int = 0,
    nperseg: int = 1024,
    divergence_limit: tuple[float, float] = (50.0, 1.0),
    checkpoint: bool = False,
    unroll: int = 1,
    throw: bool = False,
    step_map: AffineStepMap | None = None,
    block_steps: int = 32,
) -> MemberStatistics:
    """One ensemble member: the field of ``generator`` for (key, U) then :func:`streaming_statistics`.
    A :class:`~jaxaero.wind.SpectralRepresentation` materialises its record (``generator.sample``); a
    :class:`~jaxaero.wind.streaming.StreamingTurbulence` is generated block by block inside the scan
    (``generator.stream``; memory independent of ``n_steps``, which is then required).  ``dt`` defaults
    to the generator's; ``n_steps`` to the whole record.  Vmappable over key, U and any array in
    structure/model (designs); differentiable w.r.t. them with the key held fixed (common random
    numbers).  ``step_map``/``block_steps``: the exact affine step of a linear model
    (:func:`streaming_statistics`; streamed generators only)."""
    _check_generator(generator, "member_statistics: ")
    dt = generator.dt if dt is None else float(dt)
    if n_steps is None:
        n_steps = _default_steps(generator, dt, "member_statistics: ")
    if isinstance(generator, StreamingTurbulence):
        wind = generator.stream(key, U)
    else:
        wind = generator.sample(key, U)
    return streaming_statistics(structure, model, wind, dt=dt, n_steps=n_steps, discard_steps=discard_steps,
                                nperseg=nperseg, divergence_limit=divergence_limit, checkpoint=checkpoint,
                                unroll=unroll, throw=throw, step_map=step_map, block_steps=block_steps)


# ------------------------------------------------------------------------------------------------
# Ensemble driver
# ------------------------------------------------------------------------------------------------


class EnsembleResult(eqx.Module):
    """Per-member statistics of an ensemble over mean speeds × samples.

    Fields: ``U`` (n_U,) mean speeds (m/s); ``stats`` a :class:`MemberStatistics` whose arrays have
    leading axes (n_U, n_samples); ``f`` (nf,) Welch frequencies (Hz); ``wall_seconds``.
    """

    U: np.ndarray
    stats: MemberStatistics
    f: np.ndarray
    wall_seconds: float = eqx.field(static=True)

    __repr__ = result_repr(units={"U": "m/s", "f": "Hz", "wall_seconds": "s"})

    @property
    def ok(self) -> np.ndarray:
        """(n_U, n_samples) True where the member finished with ``RESULTS.successful``."""
        return np.asarray(self.stats.status == RESULTS.successful)

    def status_names(self) -> np.ndarray:
        """(n_U, n_samples) array of status names ("successful", "diverged", …)."""
        return np.asarray(status_name(self.stats.status))

    def status_counts(self) -> list[dict]:
        """Per speed, the number of members with each time-domain status, keyed by name
        (:data:`TIME_DOMAIN_STATUSES`)."""
        names = self.status_names()
        return [{n: int((row == n).sum()) for n in TIME_DOMAIN_STATUSES} for row in names]

    def q_std(self, z: float = 1.96):
        """Ensemble σ of q per speed over successful members, ``sqrt(mean_i σ_i²)``, and its Monte Carlo
        half-width ``z · SE`` (delta method: SE(σ) = SE(σ²)/(2σ)); each (n_U, nodes, 3)."""
        s2 = np.asarray(self.stats.q_std) ** 2
        ok = self.ok[..., None, None]
        n = ok.sum(axis=1)
        n_safe = np.maximum(n, 1)
        mean = np.where(ok, s2, 0).sum(axis=1) / n_safe
        var = np.where(ok, (s2 - mean[:, None]) ** 2, 0).sum(axis=1) / np.maximum(n - 1, 1)
        sigma = np.sqrt(mean)
        half = z * np.sqrt(var / n_safe) / (2 * np.maximum(sigma, np.finfo(float).tiny))
        sigma = np.where(n > 0, sigma, np.nan)
        return sigma, np.where(n > 1, half, np.nan)

    def q_psd(self):
        """Ensemble-averaged Welch PSD of q over successful members, (n_U, nodes, 3, nf)."""
        ok = self.ok[..., None, None, None]
        p = np.asarray(self.stats.q_psd)
        return np.where(ok, p, 0).sum(axis=1) / np.maximum(ok.sum(axis=1), 1)

    def q_extremes(self):
        """Mean over successful members of the record maxima and minima of q, each (n_U, nodes, 3)."""
        ok = self.ok[..., None, None]
        n = np.maximum(ok.sum(axis=1), 1)
        return (np.where(ok, np.asarray(self.stats.q_max), 0).sum(axis=1) / n,
                np.where(ok, np.asarray(self.stats.q_min), 0).sum(axis=1) / n)


class _Progress:
    """The ensemble's bar (:func:`jaxaero._progress.progress_bar`: tqdm, on a terminal only), advanced
    per chunk of members."""

    def __init__(self, total, enabled, stream=None):
        from ._progress import progress_bar

        self.total, self.done = total, 0
        self.bar = progress_bar(total, "ensemble", enabled, unit="member", stream=stream)

    def update(self, n):
        self.done += n
        self.bar.update(n)
        if self.done >= self.total:
            self.bar.close()


#: Members vmapped together on one CPU device (:func:`run_ensemble`'s ``tile``).  Larger vmapped batches run
#: slower per member: from ≈ 1,000 members XLA:CPU hands the step's small multiply–reduce (the modal
#: matrix–vector products) to a separate library kernel, which breaks the step's fusion (2–3× slower), and
#: each member's wind and Welch blocks leave the cache (benchmarks/ensemble.py).
_CPU_TILE = 256


def _to_host(a) -> np.ndarray:
    """The whole array on this host: a batch sharded over the devices of several processes
    (``jax.distributed``) is gathered from all of them first (every process gets every member)."""
    if isinstance(a, jax.Array) and not a.is_fully_addressable:
        from jax.experimental import multihost_utils

        return np.asarray(multihost_utils.process_allgather(a, tiled=True))
    return np.asarray(a)


def _resolve_devices(devices):
    if devices is None:
        return None
    if devices == "all":
        devs = jax.devices()
        return devs if len(devs) > 1 else None
    return list(devices)


@eqx.filter_jit
def _batched_members(structure, model, generator, key_data, U, options, step_map=None):
    """vmap of :func:`member_statistics` over (raw key data, U); module level so that repeated ensembles
    with the same shapes and options reuse one compilation.  ``step_map``: the exact affine step shared by
    the members (:mod:`jaxaero.linear_step`; all members then have its mean speed)."""
    n_steps, dt_run, discard_steps, nperseg, limit, checkpoint, unroll, tile, block_steps = options

    def member(kd, u):
        return member_statistics(structure, model, generator, jax.random.wrap_key_data(kd), u, n_steps=n_steps,
                                 dt=dt_run, discard_steps=discard_steps, nperseg=nperseg, divergence_limit=limit,
                                 checkpoint=checkpoint, unroll=unroll, step_map=step_map, block_steps=block_steps)

    b = U.shape[0]
    if tile is None or b <= tile:
        return jax.vmap(member)(key_data, U)
    # cache blocking: sub-batches of ``tile`` members one after another (lax.map), so the working set of a
    # step stays in cache; the members' arithmetic is unchanged
    n_t = -(-b // tile)
    pad = n_t * tile - b
    kd = jnp.concatenate([key_data, jnp.repeat(key_data[-1:], pad, axis=0)]) if pad else key_data
    uu = jnp.concatenate([U, jnp.repeat(U[-1:], pad)]) if pad else U
    out = jax.lax.map(lambda a: jax.vmap(member)(*a), (kd.reshape((n_t, tile) + kd.shape[1:]), uu.reshape(n_t, tile)))
    return jax.tree_util.tree_map(lambda a: a.reshape((n_t * tile,) + a.shape[2:])[:b], out)


def _use_affine(linear_step, model, generator) -> bool:
    """Whether :func:`run_ensemble` tries the exact affine step (its ``linear_step`` rule, typed half; the
    numerical half, :func:`jaxaero.linear_step.map_error`, is evaluated with the first chunk)."""
    if linear_step is not None and not isinstance(linear_step, bool):
        raise ValueError(f"linear_step must be None, True or False, got {linear_step!r}")
    if linear_step is False:
        return False
    why = None
    if not isinstance(generator, StreamingTurbulence):
        why = "the generator is not a StreamingTurbulence"
    elif not affine_eligible(model):
        why = f"{type(model).__name__} is not a linear force model without domain checks or latches"
    if why is not None and linear_step:
        raise ValueError(f"run_ensemble: linear_step=True but {why}")
    return why is None


def run_ensemble(
    structure: AbstractStructure,
    model: AbstractForceModel,
    generator: SpectralRepresentation | StreamingTurbulence,
    U,
    n_samples: int,
    *,
    seed: int = 0,
    keys=None,
    n_steps: int | None = None,
    dt: float | None = None,
    discard_steps: int = 0,
    nperseg: int = 1024,
    chunk_size: int = 64,
    devices="all",
    progress: bool = False,
    divergence_limit: tuple[float, float] = (50.0, 1.0),
    checkpoint: bool = False,
    unroll: int = 1,
    tile: int | None = None,
    throw: bool = False,
    linear_step: bool | None = None,
    block_steps: int = 32,
) -> EnsembleResult:
    """Monte Carlo ensemble of ``n_samples`` members at every mean speed in ``U``.

    Members are vmapped over (key, U); keys default to ``jax.random.split(jax.random.key(seed),
    n_samples)`` and are reused at every speed (common random numbers across speeds).  The flattened
    batch runs in chunks of ``chunk_size`` (rounded up to a multiple of the device count; the last chunk
    padded and trimmed), each chunk sharded over ``devices`` ("all": every visible device when there are
    several; None: default device; or a list).  Statistics per member; a diverging member (e.g. beyond
    flutter) gets its own status without affecting the others.  Returns :class:`EnsembleResult`;
    ``throw=True`` instead raises ``ValueError`` (after the whole batch ran) when any member did not
    succeed, with the per-speed status counts.

    ``generator``: a :class:`~jaxaero.wind.SpectralRepresentation` (each member's record materialised,
    memory ∝ chunk × record) or a :class:`~jaxaero.wind.streaming.StreamingTurbulence` (turbulence
    generated in blocks inside the scan, memory ∝ chunk × (states + one block), independent of the
    record; ``n_steps`` required).  ``checkpoint`` and ``unroll`` are passed to
    :func:`streaming_statistics` (gradient memory per Welch block; steps per loop iteration).  ``tile``:
    members vmapped together inside a chunk, the sub-batches of a larger chunk running one after another
    (cache blocking; default 256 on a single CPU device — larger vmapped batches run slower per member,
    :data:`_CPU_TILE` — else the whole chunk); same results.

    ``linear_step``: run the steps through the exact affine map of a linear time-invariant system
    (:mod:`jaxaero.linear_step`: ``block_steps`` steps per matrix product, the same numbers as the generic
    RK4 step to rounding, several times faster).  ``None`` (default): automatically, exactly when it is
    exact — a streamed generator, an :class:`~jaxaero.forces.base.AbstractLinearForceModel` without domain
    checks or latches, and :func:`~jaxaero.linear_step.affine_exact` passing on these inputs at every speed
    (never for a nonlinear model); ``True``: require it (ValueError when not exact); ``False``: the generic
    step.  Chunks then hold members of one speed each.
    """
    n_samples = _check_int("n_samples", n_samples, 1)
    chunk_size = _check_int("chunk_size", chunk_size, 1)
    unroll = _check_int("unroll", unroll, 1)
    _check_generator(generator, "run_ensemble: ")
    U = np.atleast_1d(np.asarray(U, dtype=float))
    if U.ndim != 1 or not np.all(np.isfinite(U)) or (U <= 0).any():
        raise ValueError(f"U: mean speeds must be finite and > 0 (m/s), got {U!r}")
    if keys is None:
        keys = jax.random.split(jax.random.key(seed), n_samples)
    keys = jnp.asarray(keys) if not isinstance(keys, jax.Array) else keys
    if jnp.issubdtype(keys.dtype, jax.dtypes.prng_key):
        key_data = np.asarray(jax.random.key_data(keys))
    else:
        key_data = np.asarray(keys, dtype=np.uint32)
    if key_data.shape[0] != n_samples:
        raise ValueError(f"keys: expected {n_samples} keys, got {key_data.shape[0]}")
    dt_run = generator.dt if dt is None else float(dt)
    if n_steps is None:
        n_steps = _default_steps(generator, dt_run, "run_ensemble: ")
    check_record_length(structure, (n_steps - discard_steps) * dt_run, "run_ensemble: ")  # issue #15, item 8

    n_U = U.shape[0]
    flat_U = np.repeat(U, n_samples)
    flat_k = np.tile(key_data, (n_U,) + (1,) * (key_data.ndim - 1))
    total = flat_U.shape[0]
    devs = _resolve_devices(devices)
    n_dev = 1 if devs is None else len(devs)
    chunk = -(-min(chunk_size, total) // n_dev) * n_dev
    dtype = structure.mode_shapes.dtype

    if tile is None:
        platform = (jax.devices()[0] if devs is None else devs[0]).platform
        tile = _CPU_TILE if (devs is None and platform == "cpu") else None
    elif devs is not None:
        raise ValueError("tile: sub-batches are for a single device (devices=None); got a device list too")
    else:
        tile = _check_int("tile", tile, 1)
    limit = tuple(float(v) for v in divergence_limit)
    block_steps = _check_int("block_steps", block_steps, 1)
    affine = _use_affine(linear_step, model, generator)
    if affine:
        q = _streamed_layout(dt_run, generator.dt, "run_ensemble: ")[1]
        block_steps = -(-block_steps // q) * q  # a whole number of wind sample intervals
    options = (n_steps, dt_run, discard_steps, nperseg, limit, bool(checkpoint), unroll, tile, block_steps)
    common = dict(flat_k=flat_k, flat_U=flat_U, U=U, n_samples=n_samples, chunk=chunk, total=total, devs=devs,
                  dtype=dtype, progress=progress)
    outs = None
    if affine:
        outs = _run_chunks(structure, model, generator, options, affine=True, **common)
        if outs is None:  # the map is not exact for these inputs (a time-varying linear model)
            if linear_step:
                raise ValueError(f"run_ensemble: linear_step=True but the affine map of {type(model).__name__} "
                                 "does not reproduce its generic step on these inputs (time-varying?)")
    if outs is None:
        outs = _run_chunks(structure, model, generator, options, affine=False, **common)
    outs, wall = outs
    stats = jax.tree_util.tree_map(lambda a: a.reshape((n_U, n_samples) + a.shape[1:]), outs)
    result = EnsembleResult(U, stats, welch_frequencies(nperseg, dt_run), wall)
    if throw and not result.ok.all():
        raise ValueError(f"run_ensemble: not every member succeeded; status counts per speed {result.status_counts()}")
    return result


def _run_chunks(structure, model, generator, options, *, affine, flat_k, flat_U, U, n_samples, chunk, total, devs,
                dtype, progress):
    """The chunk loop of :func:`run_ensemble`: (per-member statistics (total, …), wall s), or None when the
    affine map proves inexact (its error is checked with every chunk, before the chunk's results are kept)."""
    n_U = U.shape[0]

    maps = {}

    def batched(kd, uu, u_map):
        return _batched_members(structure, model, generator, kd, uu.astype(dtype), options,
                                None if u_map is None else maps[u_map])

    if devs is not None:
        mesh = Mesh(np.asarray(devs), ("batch",))
        sharding = NamedSharding(mesh, PartitionSpec("batch"))
    bar = _Progress(total, progress)
    outs = None
    t0 = time.perf_counter()
    if affine:  # chunks of one speed each (the map is built per speed)
        ranges = [(i * n_samples + s0, min(i * n_samples + s0 + chunk, (i + 1) * n_samples), U[i])
                  for i in range(n_U) for s0 in range(0, n_samples, chunk)]
    else:
        ranges = [(start, min(start + chunk, total), None) for start in range(0, total, chunk)]
    for start, stop, u_map in ranges:
        kd = flat_k[start:stop]
        uu = flat_U[start:stop]
        pad = chunk - (stop - start)
        if pad:
            kd = np.concatenate([kd, np.repeat(kd[-1:], pad, axis=0)])
            uu = np.concatenate([uu, np.repeat(uu[-1:], pad)])
        kd, uu = jnp.asarray(kd), jnp.asarray(uu)
        if devs is not None:
            kd, uu = jax.device_put(kd, sharding), jax.device_put(uu, sharding)
        if affine and u_map not in maps:  # the map of this speed, proved exact before it is used
            amap, err = checked_map(structure, model, jnp.asarray(u_map, dtype), options[1], generator.dt,
                                    generator.components, generator.n_nodes, options[4], jax.random.key(0))
            err = float(err)
            if not (np.isfinite(err) and err <= EXACT_RTOL):
                return None
            maps[u_map] = amap
        res = batched(kd, uu, u_map)
        if outs is None:  # preallocated once: per-member results are written in place, chunk by chunk
            outs = jax.tree_util.tree_map(lambda a: np.empty((total,) + a.shape[1:], a.dtype), res)

        def put(dst, a, start=start, stop=stop):
            dst[start:stop] = _to_host(a)[: stop - start]
            return dst

        outs = jax.tree_util.tree_map(put, outs, res)
        del res
        bar.update(stop - start)
    return outs, time.perf_counter() - t0
