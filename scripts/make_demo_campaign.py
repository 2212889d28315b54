"""Write the embedded demo campaign ``jaxaero/cases/diana-demo-campaign/``: synthetic forced-motion
records of the ``diana2010-section`` case's DIANA model (D10 eqs. 4-5 with the rheological element)
with white measurement noise of known level, so ``jaxaero fit`` can be checked against the generating
parameters (issue #27).

Records (U = 7 m/s, test mean angle 3.5 deg, the case's section model, B = 1 m): torsional forced motion
θ = A sin(2π f t) at f = 1 Hz (V* = 7) with A = 1, 2 and 3 deg — the 2 and 3 deg tests cross the element's
threshold ψ_threshold = θm + 1.3 deg, so c_M is seen — and a vertical test z = 0.03 sin(2π·1.2 t) m.  Each
record holds 4 s at 100 samples/s (401 rows); the first second is the start-up transient (discard_s = 1).
Noise: Gaussian, std 0.01 N/m on D, 0.05 N/m on L and 0.01 N·m/m on M (a few per cent of the force
amplitudes), seed 2027; the campaign states these levels.

Run ``python scripts/make_demo_campaign.py`` (from the repository root) to rewrite the files; the
output is deterministic.
"""

from __future__ import annotations

import math
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np

from jaxaero.io import load_case
from jaxaero.io.records import write_record_csv
from jaxaero.motion import HarmonicMotion
from jaxaero.simulate import simulate_forced
from jaxaero.wind.deterministic import SteadyWind

OUT = ROOT / "jaxaero" / "cases" / "diana-demo-campaign"
U, THETA_M_DEG, DT, DURATION, SEED = 7.0, 3.5, 0.01, 4.0, 2027
NOISE = np.array([0.01, 0.05, 0.01])  # D (N/m), L (N/m), M (N·m/m)
# (name, file, frequency Hz, amplitude (y m, z m, theta rad))
TESTS = [
    ("torsion 1 deg", "torsion-1deg.csv", 1.0, (0.0, 0.0, math.radians(1.0))),
    ("torsion 2 deg", "torsion-2deg.csv", 1.0, (0.0, 0.0, math.radians(2.0))),
    ("torsion 3 deg", "torsion-3deg.csv", 1.0, (0.0, 0.0, math.radians(3.0))),
    ("heave 30 mm", "heave-30mm.csv", 1.2, (0.0, 0.03, 0.0)),
]


def main() -> None:
    case = load_case("diana2010-section")
    model = case.force_model()
    offset = math.radians(THETA_M_DEG) - float(model.alpha0)  # record θ is about the test's mean angle
    rng = np.random.default_rng(SEED)
    n = int(round(DURATION / DT)) + 1
    OUT.mkdir(parents=True, exist_ok=True)
    entries = []
    for name, fname, f, amp in TESTS:
        motion = HarmonicMotion(f, np.asarray(amp), mean=(0.0, 0.0, offset))
        res = simulate_forced(model, motion, SteadyWind(U), dt=DT, n_steps=n, throw=True)
        t = np.arange(n) * DT
        q = np.asarray(res.q) - np.array([0.0, 0.0, offset])
        F = np.asarray(res.forces) + NOISE * rng.standard_normal((n, 3))
        cols = {"t": t, "D": F[:, 0], "L": F[:, 1], "M": F[:, 2]}
        for j, c in enumerate(("y", "z", "theta")):
            if amp[j] != 0.0:
                cols[c] = q[:, j]
        write_record_csv(OUT / fname, cols, comment=(
            f"{name}: synthetic forced-motion record of the diana2010-section DIANA model "
            f"(scripts/make_demo_campaign.py), U = {U} m/s, mean angle {THETA_M_DEG} deg, f = {f} Hz; "
            f"noise std D, L, M = {NOISE.tolist()}"))
        entries.append((name, fname, f))
    lines = [
        "# Demo campaign (issue #27): synthetic forced-motion records of the diana2010-section DIANA model with",
        "# known noise, written by scripts/make_demo_campaign.py. `jaxaero fit diana-demo-campaign --free ...`",
        "# recovers beta_M3 = -0.6, beta_M7 = -200 and c_M = 2 within their intervals.",
        "[campaign]",
        'name = "diana-demo-campaign"',
        'description = "D10 section model, torsional (1, 2, 3 deg) and heave (30 mm) forced motion at U = 7 m/s, '
        'mean angle 3.5 deg; synthetic (known DIANA parameters) with white noise"',
        'case = "diana2010-section"',
        "",
    ]
    for name, fname, f in entries:
        lines += ["[[record]]", f'file = "{fname}"', 'kind = "forced-motion"', f"U = {U}",
                  f"alpha0_deg = {THETA_M_DEG}", f'name = "{name}"', "B = 1.0", "rho = 1.225",
                  f"noise = {NOISE.tolist()}", "discard_s = 1.0", f"frequency_hz = {f}", ""]
    (OUT / "campaign.toml").write_text("\n".join(lines), encoding="utf-8")
    print(f"wrote {len(entries)} records and campaign.toml to {OUT}")


if __name__ == "__main__":
    main()
