"""Benchmark: Monte Carlo buffeting ensembles with streaming statistics (jaxaero.ensemble).

Set-up: K17-like 3-DOF section (B = 33.15 m, 0.401/0.444/0.913 Hz, ζ = 1 %), LQS forces with aerodynamic
centre B/4, von Kármán turbulence (I_u = 12 %, I_w = 6 %, L_u = 140 m, L_w = 56 m), U = 40 m/s, field by
the spectral representation up to 3 Hz, classical RK4.

1. Throughput sweep: trajectory-steps/s (members × steps / wall time, compile excluded) for batch
   sizes 1 … 1024 on a short record (``--sweep-duration``).
2. NumPy baseline in the same run: the same RK4 time-step loop written in NumPy, vectorised over the
   batch (the practice of the field), on the same wind records; checked against jaxaero first.
3. The acceptance case: ``--members`` (1,000) members × ``--duration`` (600 s) at Δt = ``--dt`` (0.01 s)
   with statistics in the scan carry, chunked; peak resident memory from ``resource.getrusage``.

Last line: ``RESULT ensemble speedup_vs_numpy=… peak_mem_gib=… steps_per_second=…`` (1,000-member case;
speed-up = its steps/s over the NumPy loop's steps/s).

Run:  python benchmarks/ensemble.py [--members 1000 --duration 600 --dt 0.01 --batches 1,16,256,1024]
"""

from __future__ import annotations

import argparse
import resource
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from jaxaero.aero.static import LinearStaticCoefficients  # noqa: E402
from jaxaero.ensemble import run_ensemble  # noqa: E402
from jaxaero.forces.base import linearise  # noqa: E402
from jaxaero.forces.quasi_steady import LinearQuasiSteady  # noqa: E402
from jaxaero.structure import section_model  # noqa: E402
from jaxaero.wind import DavenportCoherence, SpectralRepresentation, VonKarmanSpectrum  # noqa: E402

B, U = 33.15, 40.0
STRUCT = section_model(28710.0, 2.992e6, [0.401, 0.444, 0.913], 0.01)
MODEL = LinearQuasiSteady(LinearStaticCoefficients([0.8, -0.2, 0.05], [0.5, 4.0, 1.0]), B, rho=1.225,
                          aero_centre=(0.0, 0.25, 0.25))
SPEC = VonKarmanSpectrum((0.12, 0.10, 0.06), (140.0, 50.0, 56.0))
COH = DavenportCoherence(8.0)


def generator(duration, dt):
    return SpectralRepresentation(SPEC, COH, [0.0], dt=dt, n_samples=int(round(duration / dt)) + 1, f_max=3.0,
                                  components=("u", "w"))


def peak_mem_gib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # ru_maxrss in KiB on Linux


def numpy_rk4_loop(winds, dt, n_steps):
    """Plain NumPy RK4 loop of the LQS section, vectorised over the batch: winds (b, 3, n, 1) at dt.
    Returns (std of q over the run (b, 3), wall seconds)."""
    lin = linearise(MODEL, U)
    F0, Ka, Ca, Bw = (np.asarray(a) for a in (lin.static, lin.stiffness, lin.damping, lin.buffeting))
    M = np.asarray(STRUCT.mass_matrix())
    Minv = np.linalg.inv(M)
    K = np.asarray(STRUCT.stiffness_matrix())
    C = np.asarray(STRUCT.damping_matrix())
    uvw = winds[..., 0]  # (b, 3, n)
    b = uvw.shape[0]
    x = np.zeros((b, 6))

    def wind_at(k, half):
        if half:
            return 0.5 * (uvw[:, :, k] + uvw[:, :, k + 1])
        return uvw[:, :, k]

    def rhs(x, w):
        q, qd = x[:, :3], x[:, 3:]
        F = F0 + q @ Ka.T + qd @ Ca.T + w @ Bw.T
        qdd = (F - q @ K.T - qd @ C.T) @ Minv.T
        return np.concatenate([qd, qdd], axis=1)

    s1 = np.zeros((b, 3))
    s2 = np.zeros((b, 3))
    t0 = time.perf_counter()
    for k in range(n_steps):
        w0, wh, w1 = wind_at(k, False), wind_at(k, True), wind_at(k + 1, False)
        k1 = rhs(x, w0)
        k2 = rhs(x + 0.5 * dt * k1, wh)
        k3 = rhs(x + 0.5 * dt * k2, wh)
        k4 = rhs(x + dt * k3, w1)
        s1 += x[:, :3]
        s2 += x[:, :3] ** 2
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    wall = time.perf_counter() - t0
    mean = s1 / n_steps
    return np.sqrt(np.maximum(s2 / n_steps - mean**2, 0)), wall


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", type=int, default=1000)
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--dt", type=float, default=0.01)
    ap.add_argument("--batches", default="1,16,256,1024")
    ap.add_argument("--sweep-duration", type=float, default=20.0)
    ap.add_argument("--numpy-batch", type=int, default=64)
    ap.add_argument("--chunk", type=int, default=256)
    args = ap.parse_args()
    dt = args.dt
    print(f"devices: {jax.devices()}")

    # 1. throughput sweep
    gen_s = generator(args.sweep_duration, dt)
    n_s = gen_s.n_samples - 1
    nper = 512 if n_s >= 1024 else 2 * (n_s // 4)
    print(f"sweep: {args.sweep_duration} s records ({n_s} steps at dt = {dt} s)")
    print(f"{'batch':>7} {'steps/s':>12} {'wall s':>8}")
    sweep = {}
    for b in [int(v) for v in args.batches.split(",")]:
        kw = dict(nperseg=nper, chunk_size=b, devices=None)
        run_ensemble(STRUCT, MODEL, gen_s, [U], b, seed=1, **kw)  # compile
        t0 = time.perf_counter()
        run_ensemble(STRUCT, MODEL, gen_s, [U], b, seed=2, **kw)
        wall = time.perf_counter() - t0
        sweep[b] = b * n_s / wall
        print(f"{b:>7d} {sweep[b]:>12.4g} {wall:>8.3f}")

    # 2. NumPy baseline on the same wind records, checked against jaxaero first
    nb = args.numpy_batch
    keys = jax.random.split(jax.random.key(3), nb)
    winds = np.asarray(jax.jit(jax.vmap(lambda k: gen_s.sample_array(k, U)))(keys))
    std_np, wall_np = numpy_rk4_loop(winds, dt, n_s)
    ref = run_ensemble(STRUCT, MODEL, gen_s, [U], nb, keys=keys, nperseg=nper, chunk_size=nb, devices=None)
    std_jax = np.asarray(ref.stats.q_std)[0, :, 0, :]
    err = np.max(np.abs(std_np - std_jax) / np.abs(std_jax).max(axis=0))
    print(f"numpy loop: batch {nb}, {n_s} steps, {wall_np:.2f} s -> {nb * n_s / wall_np:.4g} steps/s "
          f"(max rel. difference of sigma vs jaxaero {err:.1e})")
    assert err < 1e-6, "NumPy baseline disagrees with jaxaero"
    np_rate = nb * n_s / wall_np

    # 3. the acceptance case
    gen = generator(args.duration, dt)
    n = gen.n_samples - 1
    print(f"ensemble: {args.members} members x {args.duration} s at dt = {dt} s ({n} steps each), chunk {args.chunk}")
    t0 = time.perf_counter()
    res = run_ensemble(STRUCT, MODEL, gen, [U], args.members, seed=0, discard_steps=min(6000, n // 10),
                       nperseg=4096 if n >= 8192 else 2 * (n // 4), chunk_size=args.chunk, progress=True)
    wall = time.perf_counter() - t0
    rate = args.members * n / wall
    sigma, half = res.q_std()
    print(f"wall {wall:.1f} s (incl. compile), {rate:.4g} steps/s; sigma (y, z, theta) = {sigma[0, 0]} "
          f"+- {half[0, 0]} (95 %); statuses {res.status_counts()[0]}")
    mem = peak_mem_gib()
    print(f"peak resident memory {mem:.3f} GiB")
    print(f"RESULT ensemble speedup_vs_numpy={rate / np_rate:.3g} peak_mem_gib={mem:.3f} steps_per_second={rate:.4g}")


if __name__ == "__main__":
    main()
