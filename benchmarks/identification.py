"""Benchmark: identification of Diana's hysteresis model from 12 loops × 2,000 samples.

Synthetic "measured" loops (stated as such): forced torsional motion of the model
(``jaxaero.loops.torsional_loop``) with known β (3 × 7), element damping c_j and threshold ψ_th, at
V* = 7, 10, 20, 50 and amplitudes 1°, 1.75°, 2.5° (one cycle of 2,000 samples each), plus 2 % noise.
Timed (after compilation, best of ``--repeat``):

* ``identification.loops.fit_loops``: closed-form profile of ψ_th (initial guess), Adam + L-BFGS through
  ``identification.fit.minimise`` on all 26 parameters, and the Gauss–Newton covariance;
* ``scipy.optimize.least_squares`` (trust-region reflective) on the *same* residual vector, from the
  *same* initial guess (profile time not charged to scipy), with the residual and its exact Jacobian
  given as jit-compiled JAX functions (the strongest fair scipy baseline: only the optimiser differs).

Both must reach the same optimum (cost within 1e-8 relative).  Last line:
``RESULT identification fit_seconds=… speedup_vs_scipy=…``.

Run:  python benchmarks/identification.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

# This file is named like the package it benchmarks: drop its own folder from the import path.
_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or os.curdir) != _HERE]

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import scipy.optimize  # noqa: E402
from jax.flatten_util import ravel_pytree  # noqa: E402

from identification.loops import LoopRecord, _setup_problem, fit_loops, prepare_loops, vstar_weights  # noqa: E402
from jaxaero.aero.static import PolynomialStaticCoefficients  # noqa: E402
from jaxaero.forces.hysteresis import DianaHysteresis  # noqa: E402
from jaxaero.loops import torsional_loop  # noqa: E402

B, RHO, U = 1.0, 1.225, 7.0
A0 = math.radians(3.5)
STATIC = PolynomialStaticCoefficients(
    jnp.array([[0.09, 0.3, 2.0, 0.0], [0.1, 4.5, -3.0, -30.0], [0.03, 0.8, 1.0, -20.0]])
)
BETA = np.array(
    [
        [0.01, 0.1, -0.05, 2.0, 0.5, 10.0, -5.0],
        [-0.02, -0.5, -1.0, -5.0, 3.0, -20.0, 20.0],
        [0.005, -0.2, -0.6, -3.0, 2.0, -30.0, -80.0],
    ]
)
TRUE = DianaHysteresis(STATIC, B, beta=BETA, rho=RHO, alpha0=A0, psi_threshold=A0 + math.radians(1.6),
                       element_damping=(0.0, 0.3, 1.5), mode="smooth", sharpness=5.0)


def make_data(n_samples=2000, seed=0):
    loops = [torsional_loop(TRUE, U=U, vstar=v, amplitude=math.radians(a), samples_per_cycle=n_samples)
             for v in (7.0, 10.0, 20.0, 50.0) for a in (1.0, 1.75, 2.5)]
    sd = np.array([np.std(np.concatenate([np.asarray(lp.C[:, j]) for lp in loops])) for j in range(3)])
    rng = np.random.default_rng(seed)
    recs = [LoopRecord(np.asarray(lp.t), np.asarray(lp.psi), np.asarray(lp.C) + 0.02 * sd * rng.normal(size=lp.C.shape),
                       U, float(lp.vstar)) for lp in loops]
    vs = np.array([float(lp.vstar) for lp in loops])
    return prepare_loops(recs, B=B, weights=vstar_weights(vs, power=0.5))


def fit(data):
    return fit_loops(data, STATIC, B=B, psi_ref=A0, sharpness=5.0)


def scipy_fit(data):
    problem, p0, _, m = _setup_problem(data, STATIC, A0, True, None, 5.0, "smooth", math.radians(1.0), 0.01, None,
                                       "closed-form")
    flat0, unravel = ravel_pytree(p0)
    idx = jnp.asarray(np.flatnonzero(m.reshape(-1)))

    @eqx.filter_jit
    def r(x, pr):
        res = pr.residuals(unravel(x))
        return res.reshape(-1, res.shape[-1])[idx].reshape(-1)

    jac = eqx.filter_jit(jax.jacfwd(r))
    fun = lambda x: np.asarray(r(jnp.asarray(x), problem))  # noqa: E731
    jf = lambda x: np.asarray(jac(jnp.asarray(x), problem))  # noqa: E731
    fun(np.asarray(flat0)), jf(np.asarray(flat0))  # compile
    t0 = time.perf_counter()
    sol = scipy.optimize.least_squares(fun, np.asarray(flat0), jac=jf, method="trf", xtol=1e-12, ftol=1e-12, gtol=1e-12)
    return time.perf_counter() - t0, sol, problem, unravel


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--samples", type=int, default=2000)
    args = ap.parse_args()
    t0 = time.perf_counter()
    data = make_data(args.samples)
    print(f"data: {data.n_loops} loops x {int(data.n[0])} samples x {len(data.components)} coefficients "
          f"(generated in {time.perf_counter() - t0:.1f} s)")
    t0 = time.perf_counter()
    res = fit(data)
    jax.block_until_ready(res.beta)
    print(f"first fit (includes compilation): {time.perf_counter() - t0:.2f} s")
    times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        res = fit(data)
        jax.block_until_ready(res.beta)
        times.append(time.perf_counter() - t0)
    t_jax = min(times)
    t_sp = []
    for _ in range(args.repeat):
        ts, sol, problem, unravel = scipy_fit(data)
        t_sp.append(ts)
    t_scipy = min(t_sp)
    cost_jax = float(res.loss)
    cost_sp = float(sol.cost)
    q = problem.unscale(unravel(jnp.asarray(sol.x)))
    print(f"jaxaero fit: {t_jax:.3f} s, loss {cost_jax:.10e}, steps {int(res.n_steps)}, converged {bool(res.converged)}")
    print(f"scipy least_squares: {t_scipy:.3f} s, cost {cost_sp:.10e}, nfev {sol.nfev}, njev {sol.njev}")
    print(f"max |beta_jax - beta_scipy| / sd = {float(np.max(np.abs(np.asarray(res.beta[:, :]) - np.asarray(q['beta'])) / np.asarray(res.beta_sd))):.2e}")
    print(f"psi_th: jax {math.degrees(float(res.psi_threshold)):.5f} deg, scipy {math.degrees(float(q['psi_th'])):.5f} deg, "
          f"true {math.degrees(float(TRUE.psi_threshold)):.5f} deg (sd {math.degrees(float(res.psi_threshold_sd)):.5f})")
    if abs(cost_jax - cost_sp) > 1e-8 * cost_sp:
        print(f"WARNING: optima differ: {cost_jax} vs {cost_sp}")
    print(f"RESULT identification fit_seconds={t_jax:.3f} speedup_vs_scipy={t_scipy / t_jax:.2f}")


if __name__ == "__main__":
    main()
