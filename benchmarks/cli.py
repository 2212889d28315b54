"""Benchmark: wall time of the ``jaxaero`` commands, cold (empty compilation cache) and warm (second run).

Each command of the README's tour on an embedded case is run as a user runs it — a fresh
``python -m jaxaero.cli …`` subprocess — three times against a fresh, empty compilation-cache
directory (``JAXAERO_CACHE_DIR``): the first run is *cold* (it compiles every XLA program and writes
the cache), the next ones *warm* (they load the compiled programs; tracing and imports remain).  The
best of the warm runs is reported, and as the baseline the same command with the cache switched off
(``JAXAERO_NO_CACHE=1``, what every run cost before the cache) in the same process.  Also reported:
the import time of the package alone (``python -c "import jaxaero.cli.flutter"``), the floor that no
cache removes, and the CPU time (user + system) of each run, which is what the machine spent whatever
else it was running.

Targets (issue #17, this 2-core CPU): ``jaxaero flutter`` ≤ 2.5 s warm and ≤ 6 s cold, the same order
for ``simulate`` and ``buffet``.

Run:  python benchmarks/cli.py [--repeats 2]

Last line: ``RESULT cli flutter_warm_seconds=… flutter_cold_seconds=… simulate_warm_seconds=…
buffet_warm_seconds=… …``.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time

COMMANDS = {
    "flutter": ["flutter"],
    "simulate": ["simulate", "diana2010-section", "--duration", "20"],
    "buffet": ["buffet", "kavrakov2017-cantilever", "--speeds", "40"],
}


def timed_run(argv, env) -> tuple[float, float, int]:
    """Wall and CPU seconds (user + system, children) of one subprocess run, and its exit code."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if proc.returncode not in (0, 1):  # 1 = a non-successful status, still a complete run
        raise RuntimeError(f"{' '.join(argv)} failed ({proc.returncode}):\n{proc.stderr[-2000:]}")
    return wall, cpu, proc.returncode


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=2, help="warm runs per command (best reported)")
    args = ap.parse_args()
    base_env = {k: v for k, v in os.environ.items() if not k.startswith(("JAXAERO_", "JAX_COMPILATION"))}
    py = [sys.executable, "-m", "jaxaero.cli"]

    imp = min(timed_run([sys.executable, "-c", "import jaxaero.cli.flutter"], base_env)[0] for _ in range(2))
    print(f"import jaxaero.cli.flutter: {imp:.2f} s (best of 2)")
    result = {"import_seconds": imp}
    print(f"{'command':<10} {'no cache':>10} {'cold':>8} {'warm':>8} {'warm CPU':>9}  speedup_warm_vs_no_cache")
    for name, argv in COMMANDS.items():
        with tempfile.TemporaryDirectory() as cache:
            env = dict(base_env, JAXAERO_CACHE_DIR=cache)
            cold, _, _ = timed_run(py + argv, env)
            warm_runs = [timed_run(py + argv, env) for _ in range(args.repeats)]
        warm, warm_cpu = min(w for w, _, _ in warm_runs), min(c for _, c, _ in warm_runs)
        nocache = timed_run(py + argv, dict(base_env, JAXAERO_NO_CACHE="1"))[0]
        print(f"{name:<10} {nocache:>9.2f}s {cold:>7.2f}s {warm:>7.2f}s {warm_cpu:>8.2f}s  {nocache / warm:.2f}")
        result.update({f"{name}_warm_seconds": warm, f"{name}_cold_seconds": cold,
                       f"{name}_nocache_seconds": nocache, f"{name}_warm_cpu_seconds": warm_cpu,
                       f"speedup_{name}_warm_vs_nocache": nocache / warm})
    keys = ["flutter_warm_seconds", "flutter_cold_seconds", "simulate_warm_seconds", "buffet_warm_seconds"]
    keys += [k for k in result if k not in keys]
    print("RESULT cli " + " ".join(f"{k}={result[k]:.3g}" for k in keys))


if __name__ == "__main__":
    main()
