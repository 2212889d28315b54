"""Benchmark: how long the *first* answer takes — fresh processes, each figure the minimum of ``--repeats`` runs.

What a user feels is the first answer of a fresh process, dominated by XLA compilation.  Measured here, each
in a new subprocess:

* ``first_flutter_s_2mode``: the README's Python example (``import jax``, float64, ``load_case("iabse-1.1a")``,
  ``DerivativeSystem``, the first ``flutter_speed``) from nothing (no compilation cache);
* ``first_flutter_s_2mode_cached``: the same after ``jaxaero.enable_cache(dir)`` in a process whose cache a
  previous process filled (the product's answer to compile latency for Python users);
* ``first_flutter_s_12mode`` (``…_cached``): the same on a 12-mode span model of the size of IABSE step 2a
  (12 sine modes — 4 lateral, 4 vertical, 4 torsional — on 31 nodes of a 1,200 m girder, flat-plate FDs);
* ``cli_flutter_cold_s`` / ``cli_flutter_warm_s``: ``jaxaero flutter`` with an empty / a filled cache;
* ``cli_buffet_warm_s``, ``cli_simulate_warm_s``: ``jaxaero buffet iabse-1.1a`` and ``jaxaero simulate
  diana2010-section`` (the DIANA model) with a filled cache;
* ``cli_reliability_10k_s``: ``jaxaero reliability iabse-1.1a`` with 10⁴ Monte Carlo samples, filled cache.

The load average before and after is printed, so that numbers from a busy machine can be recognised.

Run:  python benchmarks/latency.py [--repeats 3] [--skip-reliability]

Last line: ``RESULT latency first_flutter_s_2mode=… first_flutter_s_12mode=… cli_flutter_cold_s=…
cli_flutter_warm_s=… cli_buffet_warm_s=… cli_simulate_warm_s=… cli_reliability_10k_s=… …``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

SECTION = """
import jax; jax.config.update("jax_enable_x64", True)
{cache}
from jaxaero.io import load_case
from jaxaero.flutter import DerivativeSystem, flutter_speed
case = load_case("iabse-1.1a")
system = DerivativeSystem(case.structure, case.flutter_derivatives, case.B, case.rho)
res = flutter_speed(system, 150.0)
assert abs(float(res.U_cr) - 77.2) < 1.0, float(res.U_cr)
"""

SPAN = """
import jax; jax.config.update("jax_enable_x64", True)
{cache}
import numpy as np
from jaxaero.aero.derivatives import FlatPlateDerivatives
from jaxaero.flutter import DerivativeSystem, flutter_speed
from jaxaero.structure import span_model
L, n = 1200.0, 31
x = np.linspace(0.0, L, n)
phi = np.zeros((n, 3, 12))
freqs, masses = [], []
for k in range(4):
    s = np.sin((k + 1) * np.pi * x / L)
    for dof, f0, m in ((0, 0.05, 1.2e7), (1, 0.10, 1.2e7), (2, 0.28, 1.3e9)):
        j = 3 * k + dof
        phi[:, dof, j] = s
        freqs.append(f0 * (k + 1) ** (1.0 if dof else 1.5))
        masses.append(m)
st = span_model(masses, freqs, 0.005, phi, x)
system = DerivativeSystem(st, FlatPlateDerivatives(), 31.0, 1.22)
res = flutter_speed(system, 150.0)
assert np.isfinite(float(res.U_cr)) or str(res.status) != "", res
"""

RELIABILITY = ["reliability", "iabse-1.1a", "--wind", "gumbel:58,5", "--random",
               "f_t=normal:0.278,0.008@structure.frequency_hz[1]", "--samples", "10000", "--json"]


def load_average() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def run(argv, env) -> float:
    t0 = time.perf_counter()
    proc = subprocess.run(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(argv[:4])} … failed ({proc.returncode}):\n{proc.stderr[-2000:]}")
    return wall


def best(argv, env, repeats, fresh_cache=None) -> float:
    """Minimum wall time of ``repeats`` runs; ``fresh_cache(i)`` gives each run its own environment."""
    return min(run(argv, env if fresh_cache is None else fresh_cache(i)) for i in range(repeats))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--skip-reliability", action="store_true", help="leave out the 10⁴-sample reliability run")
    args = ap.parse_args()
    env = {k: v for k, v in os.environ.items() if not k.startswith(("JAXAERO_", "JAX_COMPILATION"))}
    cli = [sys.executable, "-m", "jaxaero.cli"]
    out = {}
    print(f"load average at start: {load_average()}")
    with tempfile.TemporaryDirectory() as tmp:
        for tag, script in (("2mode", SECTION), ("12mode", SPAN)):
            plain = [sys.executable, "-c", script.format(cache="")]
            out[f"first_flutter_s_{tag}"] = best(plain, dict(env, JAXAERO_NO_CACHE="1"), args.repeats)
            cache = os.path.join(tmp, f"py-{tag}")
            cached = [sys.executable, "-c", script.format(cache=f"import jaxaero; jaxaero.enable_cache({cache!r})")]
            run(cached, env)  # fills the cache
            out[f"first_flutter_s_{tag}_cached"] = best(cached, env, args.repeats)
            print(f"first flutter_speed, {tag}: {out[f'first_flutter_s_{tag}']:.2f} s without a cache, "
                  f"{out[f'first_flutter_s_{tag}_cached']:.2f} s with enable_cache()  (load {load_average()})")
        filled = os.path.join(tmp, "cli")
        out["cli_flutter_cold_s"] = best(cli + ["flutter"], env, args.repeats,
                                         lambda i: dict(env, JAXAERO_CACHE_DIR=os.path.join(tmp, f"cold{i}")))
        run(cli + ["flutter"], dict(env, JAXAERO_CACHE_DIR=filled))
        out["cli_flutter_warm_s"] = best(cli + ["flutter"], dict(env, JAXAERO_CACHE_DIR=filled), args.repeats)
        for name, argv in (("buffet", ["buffet", "iabse-1.1a"]), ("simulate", ["simulate", "diana2010-section"])):
            run(cli + argv, dict(env, JAXAERO_CACHE_DIR=filled))
            out[f"cli_{name}_warm_s"] = best(cli + argv, dict(env, JAXAERO_CACHE_DIR=filled), args.repeats)
        if not args.skip_reliability:
            run(cli + RELIABILITY, dict(env, JAXAERO_CACHE_DIR=filled))
            out["cli_reliability_10k_s"] = best(cli + RELIABILITY, dict(env, JAXAERO_CACHE_DIR=filled), args.repeats)
        for k in ("cli_flutter_cold_s", "cli_flutter_warm_s", "cli_buffet_warm_s", "cli_simulate_warm_s",
                  "cli_reliability_10k_s"):
            if k in out:
                print(f"{k}: {out[k]:.2f} s")
    print(f"load average at end: {load_average()}")
    print("RESULT latency " + " ".join(f"{k}={v:.3f}" for k, v in out.items()))


if __name__ == "__main__":
    main()
