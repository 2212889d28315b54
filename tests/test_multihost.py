"""Several hosts (issue #17): two processes on localhost, two virtual CPU devices each, joined by
``jax.distributed.initialize`` (gloo collectives), run one sharded Monte Carlo ensemble through
``scripts/multihost_ensemble.py``; its statistics equal the one-process, one-device run (the reference:
the same member computations placed on other devices — equal to rounding)."""

import pathlib
import re
import subprocess
import sys

SCRIPT = pathlib.Path(__file__).resolve().parents[1] / "scripts" / "multihost_ensemble.py"


def test_two_process_sharded_ensemble_equals_single_process(tmp_path):
    r = subprocess.run(
        [sys.executable, str(SCRIPT), "--launch", "2", "--devices-per-process", "2", "--check",
         "--out", str(tmp_path / "stats.npz")],
        capture_output=True, text=True, timeout=600,
    )
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-4000:]
    # both processes saw the 4 devices of the pair and computed the same member
    lines = re.findall(r"process (\d): 2 local of 4 devices, σ_z\(U=40, member 0\) = ([-+0-9.e]+\d)", r.stdout)
    assert sorted(p for p, _ in lines) == ["0", "1"] and lines[0][1] == lines[1][1], r.stdout
    m = re.search(r"max relative σ difference (\S+), statuses equal: True", r.stdout)
    assert m and float(m.group(1)) < 1e-9, r.stdout
