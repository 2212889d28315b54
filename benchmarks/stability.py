"""Limit-cycle branch benchmark: pseudo-arclength continuation vs a vmapped brute-force grid of long runs.

Problem: the 1-DOF torsional section with polynomial aerodynamic damping (Van der Pol form,
:class:`jaxaero.stability.PolynomialTorsionalDamping`, d1 = 0.5, d3 = −20; f = 0.5 Hz, ζ = 0.5 %,
U_H = 7.45 m/s, supercritical).

* Continuation: :func:`jaxaero.stability.hopf_speed` + :func:`jaxaero.stability.continue_branch`, 40
  orbits from the Hopf point (shooting on the RK4 flow map, 200 steps per period, Floquet multipliers
  of every orbit), wall time including compilation.
* Brute force (what an engineer does without it): the same speeds (all branch points but the first
  :data:`SKIP`, next to U_H) × 3 initial amplitudes (0.005, 0.02, 0.05 rad), all runs at once
  (``jax.vmap`` of :func:`jaxaero.simulate.simulate`, Δt = 0.02 s), each long enough for the transient to
  fall below 0.1 % at the slowest speed (exp(−μ t): 8/μ s), then two periods recorded at every step and
  the late amplitude taken as half the peak-to-peak (parabola-refined extrema); the median of the three
  amplitudes per speed (they agree: the cycle is the only attractor).

Both timed after compilation (a second call; the first, with compilation, is printed too).
Accuracy: the brute-force amplitudes against the branch's at the same speeds, max relative difference.

Last line: ``RESULT stability continuation_s=… bruteforce_s=… speedup_vs_bruteforce=… max_rel_diff=…``.
"""

from __future__ import annotations

import math
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from jaxaero.simulate import simulate  # noqa: E402
from jaxaero.stability import PolynomialTorsionalDamping, continue_branch, half_peak_to_peak, hopf_speed  # noqa: E402
from jaxaero.structure import section_model  # noqa: E402
from jaxaero.wind.deterministic import SteadyWind  # noqa: E402

I_T, F_HZ, ZETA, B, RHO, D1, D3 = 2.0e6, 0.5, 0.005, 30.0, 1.25, 0.5, -20.0
#: Branch points left out of the brute-force grid: the first lies within 0.15 % of U_H, where the
#: transient decays so slowly (μ → 0) that each run would need 10⁷ steps.
SKIP = 1


def main():
    st = section_model(1.0, I_T, [F_HZ], ZETA, dofs="t")
    model = PolynomialTorsionalDamping(B, RHO, D1, D3)
    def continuation():
        h = hopf_speed(st, model, 30.0)
        return h, continue_branch(st, model, h, n_points=40, amplitude_scale=0.01, ds=0.05, ds_max=0.25,
                                  U_range=(0.5 * float(h.U), 10 * float(h.U)))

    t0 = time.perf_counter()
    continuation()
    t_cont_compile = time.perf_counter() - t0
    t0 = time.perf_counter()
    h, br = continuation()
    t_cont = time.perf_counter() - t0
    assert len(br.U) == 40 and np.all(br.status == "successful"), (len(br.U), br.stop)
    UH = float(h.U)
    print(f"continuation: U_H = {UH:.6g} m/s, 40 orbits U = {br.U[0]:.4g} … {br.U[-1]:.4g} m/s, "
          f"amplitude {br.amplitude[0, 0]:.3g} … {br.amplitude[-1, 0]:.3g} rad, {t_cont:.2f} s "
          f"({t_cont_compile:.2f} s with compilation)")

    # brute force
    dt = 0.02
    Us = br.U[SKIP:]
    A0 = np.array([0.005, 0.02, 0.05])
    c_s = 2 * ZETA * I_T * 2 * math.pi * F_HZ
    mu_min = (0.5 * RHO * Us[0] * B**3 * D1 - c_s) / I_T
    n_long = int(math.ceil(8 / mu_min / dt / 1000)) * 1000
    n_short = int(round(2 / F_HZ / dt))

    def late_amplitude(U, a0):
        w = SteadyWind(U)
        r = simulate(st, model, w, dt=dt, n_steps=n_long, eta0=jnp.array([a0]), save_every=1000, stability="off")
        r2 = simulate(st, model, w, dt=dt, n_steps=n_short, eta0=r.final_eta, eta_dot0=r.final_eta_dot,
                      stability="off")
        return half_peak_to_peak(r2.eta[:, 0])

    grid = jax.jit(jax.vmap(jax.vmap(late_amplitude, in_axes=(None, 0)), in_axes=(0, None)))
    t0 = time.perf_counter()
    jax.block_until_ready(grid(jnp.asarray(Us), jnp.asarray(A0)))
    t_bf_compile = time.perf_counter() - t0
    t0 = time.perf_counter()
    amps = np.asarray(grid(jnp.asarray(Us), jnp.asarray(A0)))
    t_bf = time.perf_counter() - t0
    spread = np.max(np.ptp(amps, axis=1) / np.mean(amps, axis=1))
    A_bf = np.median(amps, axis=1)
    print(f"brute force: {Us.size} x {A0.size} runs of {n_long + n_short} steps ({(n_long + n_short) * dt:.0f} s), "
          f"{t_bf:.2f} s ({t_bf_compile:.2f} s with compilation); spread over initial amplitudes {spread:.2e}")
    rel = np.abs(A_bf / br.amplitude[SKIP:, 0] - 1)
    print(f"max |A_bruteforce / A_continuation - 1| = {rel.max():.2e}")
    print(f"RESULT stability continuation_s={t_cont:.3f} bruteforce_s={t_bf:.3f} "
          f"speedup_vs_bruteforce={t_bf / t_cont:.1f} max_rel_diff={rel.max():.2e}")


if __name__ == "__main__":
    main()
