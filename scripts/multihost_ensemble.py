"""One Monte Carlo buffeting ensemble sharded over several processes (hosts) — a launcher and a check.

Every process runs this script with the same arguments and its own ``--process-id``; they meet at the
coordinator address (``jax.distributed.initialize``), after which ``jax.devices()`` lists the devices of
every process and :func:`jaxaero.ensemble.run_ensemble` shards each chunk of members over all of them
(a 1-D mesh over the batch axis) and gathers the statistics to every process.

On one machine (what the test suite does) two processes with two virtual CPU devices each::

    python scripts/multihost_ensemble.py --launch 2 --devices-per-process 2 --out stats.npz

launches both processes itself (``--launch N``: N children on localhost, free port) and, with
``--check``, runs the same ensemble in one process on one device afterwards and compares the
statistics (they must agree to rounding: the members are the same computations, only placed on other
devices).  On a cluster, start one process per host yourself::

    python scripts/multihost_ensemble.py --coordinator HOST0:PORT --num-processes N --process-id I

(on GPU hosts leave out ``--devices-per-process``; each process sees its local GPUs).  The ensemble is a
small K17-like 3-DOF section in LQS buffeting (12 members × 2 speeds, 30 s of turbulence), enough to
show the statistics are identical; replace :func:`ensemble` by your own case.
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys

import numpy as np


def ensemble(devices):
    """The ensemble every process runs: the per-member σ of the node displacements and whether each
    member succeeded (its status)."""
    from jaxaero.aero.static import LinearStaticCoefficients
    from jaxaero.ensemble import run_ensemble
    from jaxaero.forces.quasi_steady import LinearQuasiSteady
    from jaxaero.structure import section_model
    from jaxaero.wind import DavenportCoherence, SpectralRepresentation, VonKarmanSpectrum

    structure = section_model(28710.0, 2.992e6, [0.401, 0.444, 0.913], 0.01)
    model = LinearQuasiSteady(LinearStaticCoefficients([0.8, -0.2, 0.05], [0.5, 4.0, 1.0]), 33.15, rho=1.225,
                              aero_centre=(0.0, 0.25, 0.25))
    wind = SpectralRepresentation(VonKarmanSpectrum((0.12, 0.1, 0.06), (140.0, 50.0, 56.0)),
                                  DavenportCoherence(8.0), [0.0], dt=0.05, n_samples=601, f_max=3.0,
                                  components=("u", "w"))
    res = run_ensemble(structure, model, wind, [30.0, 40.0], 12, seed=7, nperseg=64, chunk_size=8,
                       devices=devices)
    return np.asarray(res.stats.q_std), np.asarray(res.ok)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _cpu_env(devices_per_process: int | None) -> dict:
    env = dict(os.environ)
    if devices_per_process:
        env["JAX_PLATFORMS"] = "cpu"
        env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={devices_per_process}")
    return env


def launch(n: int, devices_per_process: int | None, out: str, check: bool) -> int:
    """Start ``n`` processes of this script on localhost; process 0 writes ``out``."""
    address = f"127.0.0.1:{_free_port()}"
    env = _cpu_env(devices_per_process)
    procs = [
        subprocess.Popen([sys.executable, __file__, "--coordinator", address, "--num-processes", str(n),
                          "--process-id", str(i), "--out", out], env=env)
        for i in range(n)
    ]
    codes = [p.wait(timeout=600) for p in procs]
    if any(codes):
        print(f"multihost_ensemble: process exit codes {codes}", file=sys.stderr)
        return 1
    if check:  # the same ensemble in this one process, one device
        import jax

        jax.config.update("jax_enable_x64", True)
        sigma, status = ensemble(devices=None)
        ref = np.load(out)
        same_status = np.array_equal(ref["status"], status)
        err = float(np.max(np.abs(ref["sigma"] - sigma) / np.maximum(np.abs(sigma), 1e-300)))
        print(f"multihost_ensemble: {n} processes × {ref['devices_per_process']} devices vs one device: "
              f"max relative σ difference {err:.2e}, statuses equal: {same_status}")
        if not (same_status and err < 1e-9):
            return 1
    return 0


def worker(coordinator: str, num_processes: int, process_id: int, out: str | None) -> int:
    import jax

    jax.config.update("jax_enable_x64", True)
    if jax.config.jax_platforms == "cpu" or os.environ.get("JAX_PLATFORMS") == "cpu":
        jax.config.update("jax_cpu_collectives_implementation", "gloo")  # cross-process collectives on CPU
    jax.distributed.initialize(coordinator_address=coordinator, num_processes=num_processes, process_id=process_id)
    n_local, n_all = jax.local_device_count(), jax.device_count()
    sigma, status = ensemble(devices="all")
    print(f"process {process_id}: {n_local} local of {n_all} devices, "
          f"σ_z(U=40, member 0) = {sigma[1, 0, 0, 1]:.6e}", flush=True)
    if out and process_id == 0:
        np.savez(out, sigma=sigma, status=status, devices_per_process=n_local, processes=num_processes)
    jax.distributed.shutdown()
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--launch", type=int, metavar="N", help="start N processes on localhost")
    ap.add_argument("--devices-per-process", type=int, help="virtual CPU devices per process (CPU only)")
    ap.add_argument("--check", action="store_true", help="compare with a one-process, one-device run")
    ap.add_argument("--coordinator", help="HOST:PORT of process 0")
    ap.add_argument("--num-processes", type=int)
    ap.add_argument("--process-id", type=int)
    ap.add_argument("--out", help="where process 0 writes the statistics (.npz)")
    a = ap.parse_args(argv)
    if a.launch:
        return launch(a.launch, a.devices_per_process, a.out or "multihost_stats.npz", a.check)
    if a.coordinator is None or a.num_processes is None or a.process_id is None:
        ap.error("give --launch N, or --coordinator, --num-processes and --process-id")
    return worker(a.coordinator, a.num_processes, a.process_id, a.out)


if __name__ == "__main__":
    sys.exit(main())
