"""Benchmark: identification of Diana's hysteresis model from 12 loops × 2,000 samples.

Synthetic "measured" loops (stated as such): forced torsional motion of the model
(``jaxaero.experiments.torsional_loop``) with known β (3 × 7), element damping c_j and threshold ψ_th, at
V* = 7, 10, 20, 50 and amplitudes 1°, 1.75°, 2.5° (one cycle of 2,000 samples each), plus 2 % noise.
Timed (after compilation, best of ``--repeat``):

* ``identification.loops.fit_loops``: closed-form profile of ψ_th (initial guess), Adam + L-BFGS through
  ``identification.fit.minimise`` on all 26 parameters, and the Gauss–Newton covariance;
* ``scipy.optimize.least_squares`` (trust-region reflective) on the *same* residual vector, from the
  *same* initial guess (profile time not charged to scipy), with the residual and its exact Jacobian
  given as jit-compiled JAX functions (the strongest fair scipy baseline: only the optimiser differs).

Both must reach the same optimum (cost within 1e-8 relative).

Simulator route (issue #13): 8 D10 tests (4 forced torsional motion, 4 vertical gust; V* = 4–25 at one
test frequency f = 1 Hz, so V* is set by the speed), 4,000 samples each (1,000 per cycle, the first
cycle discarded), 1 % noise on the measured forces.  Timed after compilation:

* ``identification.simulator.fit_through_simulator``: Levenberg–Marquardt (optimistix, rtol = atol =
  1e-8) on all 25 parameters (β 3 × 7, c_j, ψ_threshold) through ``simulate_forced`` (vmapped over
  the 8 records), with the Gauss–Newton covariance;
* ``scipy.optimize.least_squares`` (trf, 2-point finite-difference Jacobian, ftol = xtol = 1e-8) through
  a NumPy step-loop simulator of the same model (D10 eqs. 4–5, smooth element, memory update once per
  step, classical RK4 of the internal state), vectorised over the 8 records, same data, same start.

Both must reach the same parameters (max |Δ|/sd printed).  Gradient memory: ``memory_analysis()`` of
the compiled ``jax.grad`` of the record cost through ``simulate_forced`` at n = 10⁴, 10⁵, 10⁶ steps,
unchecked and with ``checkpoint`` c = √n (the law is printed).  Last line:
``RESULT identification fit_seconds=… speedup_vs_scipy=… sim_fit_seconds=… sim_speedup_vs_scipy=…
grad_mem_gib_1e6=… cli_fit_seconds=… design_scatter_ratio=…`` (``cli_fit_seconds``: ``jaxaero fit`` on the
embedded demo campaign, warm, in-process: :func:`cli_fit`; ``design_scatter_ratio``: designed over naive
replicate std of the ψ threshold, :func:`design_scatter`).

Run:  python benchmarks/identification.py [--repeat 3] [--quick]  (``--quick``: 1,000 samples per record
and n ≤ 10⁵ for the memory table — for smoke runs only; the issue's numbers are the full run)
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

from identification.d10 import gust_record, torsional_record  # noqa: E402
from identification.loops import LoopRecord, _setup_problem, fit_loops, prepare_loops, vstar_weights  # noqa: E402
from identification.simulator import ForcedMotionRecord, fit_through_simulator  # noqa: E402
from identification.transforms import Bounded, Free  # noqa: E402
from jaxaero.aero.static import PolynomialStaticCoefficients  # noqa: E402
from jaxaero.experiments import torsional_loop  # noqa: E402
from jaxaero.forces.hysteresis import DianaHysteresis  # noqa: E402
from jaxaero.motion import HarmonicMotion  # noqa: E402
from jaxaero.simulate import simulate_forced  # noqa: E402
from jaxaero.wind.deterministic import SteadyWind  # noqa: E402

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


# --------------------------------------------------------------------------------------------------
# Simulator route


F_TEST = 1.0  # Hz
SIM_CASES = [("t", 4.0, 1.5), ("t", 8.0, 3.0), ("t", 12.0, 4.0), ("t", 20.0, 2.5),
             ("g", 5.0, 2.5), ("g", 10.0, 3.5), ("g", 16.0, 1.5), ("g", 25.0, 3.0)]
SIM_PARAMS = {"beta": Free(), "psi_threshold": Bounded(A0, A0 + 0.1), "element_damping": Free()}


def sim_start():
    return DianaHysteresis(STATIC, B, beta=BETA * 1.2 + 0.01, rho=RHO, alpha0=A0, psi_threshold=A0 + math.radians(1.2),
                           element_damping=(0.05, 0.2, 1.0), mode="smooth", sharpness=5.0)


def sim_data(samples_per_cycle=1000, n_cycles=3, noise=0.01, seed=1):
    recs = []
    rng = np.random.default_rng(seed)
    for kind, vstar, amp in SIM_CASES:
        make = torsional_record if kind == "t" else gust_record
        r = make(TRUE, U=vstar * F_TEST * B, vstar=vstar, amplitude=math.radians(amp), n_cycles=n_cycles,
                 samples_per_cycle=samples_per_cycle)
        # noise scale per component (floored so that noise-free checks get a valid sigma)
        s = max(noise, 1e-3) * np.sqrt(np.mean(np.asarray(r.forces) ** 2, axis=0))
        F = np.asarray(r.forces) + (noise > 0) * s * rng.standard_normal(r.forces.shape)
        recs.append(ForcedMotionRecord(r.motion, r.wind, F, dt=r.dt, discard=r.discard, sigma=s, name=r.name))
    return recs


def numpy_simulator(records):
    """NumPy step loop of the D10 model (eqs. 4–5, smooth element) + classical RK4 of its internal state,
    vectorised over records of one sampling: returns f(theta) -> residual vector, theta = (β (21), c (3), ψ_th)."""
    dt, n, disc = records[0].dt, records[0].n_samples, records[0].discard
    f = np.array([float(r.motion.frequency_hz[0]) for r in records])
    amp_th = np.array([float(r.motion.amplitude[0, 2]) for r in records])
    mean_th = np.array([float(r.motion.mean[2]) for r in records])
    Ug = np.array([float(r.wind.U) for r in records])
    amp_g = np.array([float(r.wind.amplitude) for r in records])
    meas = np.stack([np.asarray(r.forces) for r in records])  # (R, n, 3)
    sig = np.stack([np.asarray(r.sigma) for r in records])  # (R, 3)
    coef = np.asarray(STATIC.coefficients)  # (3, 4) polynomial static curve, C = Σ a_k α^k
    Bm, bs, a0, rho, pref = B, B / 2, A0, RHO, A0
    pw, rw, sharp = math.radians(1.0), 0.01, 5.0
    w = 2 * np.pi * f

    def aoa(t):
        th = mean_th + amp_th * np.sin(w * t)
        thd = amp_th * w * np.cos(w * t)
        thdd = -amp_th * w**2 * np.sin(w * t)
        arg = amp_g * np.sin(w * t)
        wg = Ug * np.tan(arg)
        wgd = Ug * amp_g * w * np.cos(w * t) / np.cos(arg) ** 2
        Ur, Wr = Ug, wg + bs * thd
        Wrd = wgd + bs * thdd
        UT2 = Ur**2 + Wr**2
        phi = np.arctan2(Wr, Ur)
        psi = a0 + th + phi
        rate = (thd + Ur * Wrd / UT2) * Bm / Ug
        return psi, rate, phi, UT2

    def sigmoid(x):
        return 0.5 * (1 + np.tanh(0.5 * x))

    def forces(theta, peak, t):
        beta, c, pth = theta[:21].reshape(3, 7), theta[21:24], theta[24]
        psi, rate, phi, UT2 = aoa(t)
        d = psi - pref
        basis = np.stack([np.ones_like(d), d, rate, d**2, d * rate, d**3, d**2 * rate], axis=-1)  # (R, 7)
        Cst = sum(coef[:, k][None, :] * psi[:, None] ** k for k in range(coef.shape[1]))
        gh = sigmoid(sharp * (peak - pth) / pw) * rate * sigmoid(-sharp * rate / rw)
        C = Cst + basis @ beta.T + gh[:, None] * c[None, :]
        q = 0.5 * rho * UT2 * Bm
        FD, FL, FM = q * C[:, 0], q * C[:, 1], q * Bm * C[:, 2]
        return np.stack([FD * np.cos(phi) - FL * np.sin(phi), FD * np.sin(phi) + FL * np.cos(phi), FM], axis=-1)

    def state_derivative(peak):
        return np.zeros_like(peak)  # ψ_peak changes only in the once-per-step update

    def residuals(theta):
        out = np.empty((len(records), n, 3))
        peak = aoa(0.0)[0]
        for k in range(n):
            t = k * dt
            out[:, k] = forces(theta, peak, t)  # forces at the start of the step (stage 1)
            k1 = state_derivative(peak)
            k2 = state_derivative(peak + dt / 2 * k1)
            k3 = state_derivative(peak + dt / 2 * k2)
            k4 = state_derivative(peak + dt * k3)
            peak = peak + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            psi, rate, _, _ = aoa(t + dt)
            peak = np.where(rate >= 0, psi, peak)
        return ((out - meas) / sig[:, None, :])[:, disc:].reshape(-1)

    return residuals


def sim_fit(recs):
    return fit_through_simulator(sim_start(), recs, SIM_PARAMS, rtol=1e-8, atol=1e-8)


def theta_of(values):
    return np.concatenate([np.ravel(values["beta"]), np.ravel(values["element_damping"]),
                           [float(values["psi_threshold"])]])


def grad_memory(n, checkpoint):
    """Bytes (temp, total) of the compiled gradient of a record's cost through simulate_forced, n steps."""
    f = 0.25
    motion = HarmonicMotion.torsional(f, math.radians(3.0))
    dt = 1 / (f * 1000)
    target = np.zeros((n, 3))

    def loss(p):
        m = eqx.tree_at(lambda x: (x.beta, x.element_damping, x.psi_threshold), TRUE, p)
        F = simulate_forced(m, motion, SteadyWind(U), dt=dt, n_steps=n, checkpoint=checkpoint).forces
        return 0.5 * jnp.sum((F - target) ** 2)

    p = (TRUE.beta, TRUE.element_damping, TRUE.psi_threshold)
    ma = jax.jit(jax.grad(loss)).lower(p).compile().memory_analysis()
    return ma.temp_size_in_bytes, ma.temp_size_in_bytes + ma.argument_size_in_bytes + ma.output_size_in_bytes


def simulator_route(repeat, quick):
    spc = 250 if quick else 1000
    t0 = time.perf_counter()
    recs = sim_data(samples_per_cycle=spc)
    print(f"\nsimulator route: {len(recs)} records x {recs[0].n_samples} samples (first {recs[0].discard} discarded), "
          f"generated in {time.perf_counter() - t0:.1f} s")
    t0 = time.perf_counter()
    fit = sim_fit(recs)
    print(f"first simulator fit (includes compilation): {time.perf_counter() - t0:.2f} s")
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fit = sim_fit(recs)
        times.append(time.perf_counter() - t0)
    t_sim = min(times)
    th_true = theta_of({"beta": BETA, "element_damping": np.asarray(TRUE.element_damping),
                        "psi_threshold": float(TRUE.psi_threshold)})
    sd = theta_of(fit.std)
    th_jax = theta_of(fit.values)
    print(f"fit_through_simulator: {t_sim:.3f} s, status {fit.ok}, LM steps {fit.n_steps}, cost {fit.cost:.10e}, "
          f"max |p - truth|/sd = {np.max(np.abs(th_jax - th_true) / sd):.2f}")
    resid = numpy_simulator(recs)
    p0 = theta_of({"beta": np.asarray(sim_start().beta), "element_damping": np.asarray(sim_start().element_damping),
                   "psi_threshold": float(sim_start().psi_threshold)})
    t0 = time.perf_counter()
    r0 = resid(th_jax)
    t_eval = time.perf_counter() - t0
    print(f"NumPy step-loop simulator: one residual evaluation {t_eval:.2f} s; cost at the jaxaero optimum "
          f"{0.5 * float(r0 @ r0):.10e} (jaxaero {fit.cost:.10e})")
    t0 = time.perf_counter()
    sol = scipy.optimize.least_squares(resid, p0, jac="2-point", method="trf", ftol=1e-8, xtol=1e-8, gtol=1e-8,
                                       x_scale="jac")
    t_sp = time.perf_counter() - t0
    print(f"scipy least_squares (2-point FD through NumPy): {t_sp:.1f} s, cost {sol.cost:.10e}, nfev {sol.nfev}, "
          f"njev {sol.njev}, status {sol.status}")
    dev = np.max(np.abs(sol.x - th_jax) / sd)
    print(f"same parameters: max |p_scipy - p_jax| / sd = {dev:.2e}")
    if dev > 1e-2:
        print("WARNING: the two simulator fits reached different parameters")
    # gradient memory
    print("\ngradient memory of a record's cost through simulate_forced (compiled jax.grad, memory_analysis):")
    sizes = (10**4, 10**5) if quick else (10**4, 10**5, 10**6)
    rows = []
    for n in sizes:
        c = int(round(math.sqrt(n)))
        plain = grad_memory(n, None) if n <= 10**5 else None
        ck = grad_memory(n, c)
        rows.append((n, c, plain, ck))
        out = 24 * n  # the saved forces (n, 3) float64: O(n) by nature of the record
        print(f"  n = {n:>8d}: unchecked temp {plain[0] / 2**20 if plain else float('nan'):8.2f} MiB | "
              f"checkpoint c = {c:4d}: temp {ck[0] / 2**20:8.2f} MiB, of which beyond the 24 B/step of saved "
              f"forces {(ck[0] - out) / 2**20:7.3f} MiB")
    ns = np.array([r[0] for r in rows], float)
    extra = np.array([max(r[3][0] - 24 * r[0], 1) for r in rows], float)
    slope_ck = np.polyfit(np.log(ns), np.log(extra), 1)[0]
    pl = [(r[0], r[2][0]) for r in rows if r[2] is not None]
    slope_pl = np.polyfit(np.log([a for a, _ in pl]), np.log([b for _, b in pl]), 1)[0] if len(pl) > 1 else float("nan")
    print(f"  law: unchecked temp ∝ n^{slope_pl:.2f} ({pl[-1][1] / pl[-1][0]:.0f} B/step); checkpointed = 24 B/step "
          f"(the saved forces) + a part ∝ n^{slope_ck:.2f} (c = √n: O(n/c + c) = O(√n))")
    mem = rows[-1][3][1] / 2**30
    print(f"gradient memory, {rows[-1][0]:.0e}-step record with checkpoint={rows[-1][1]}: {mem:.4f} GiB")
    return t_sim, t_sp, mem


DEMO_FREE = "beta[2,2]=-0.3,beta[2,6]=-100,element_damping[2]=1"


def cli_fit(repeat):
    """``jaxaero fit`` on the embedded demo campaign (4 forced-motion records × 401 samples, 3 DIANA
    entries; issue #27), in this process: the first call compiles, the best of ``repeat`` warm calls is
    returned (s) — the whole command: campaign and record files read, case loaded, fit, table printed."""
    import contextlib
    import io

    from jaxaero.cli import main as cli

    argv = ["fit", "diana-demo-campaign", "--free", DEMO_FREE]
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()):
        assert cli(argv) == 0
    print(f"jaxaero fit (demo campaign), first call (compiles): {time.perf_counter() - t0:.2f} s")
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()):
            assert cli(argv) == 0
        times.append(time.perf_counter() - t0)
    print(f"jaxaero fit (demo campaign), warm: {min(times):.2f} s")
    return min(times)


def design_scatter(n_replicates=30):
    """Designed over naive replicate std of D10's ψ threshold (issue #27): the diana2010-section DIANA
    model with smooth gates, β_M3, c_M and ψ_threshold free; 3 of 8 torsional tests (A = 0.75 … 3.5°,
    U = 7 m/s, f = 1 Hz, 301 samples) chosen by ``identification.design_experiment`` (D-optimal) versus
    the evenly spread {1°, 2°, 3°}; ``n_replicates`` noise replicates of each fitted through the
    simulator (``fit_replicates``).  Returns std(designed)/std(naive) (< 1: the design helps)."""
    from identification.design import design_experiment
    from identification.simulator import fit_replicates
    from jaxaero.io import load_case

    truth = load_case("diana2010-section", ['model.mode="smooth"']).force_model()
    off = math.radians(3.5) - float(truth.alpha0)
    n, amps, sig = 301, [0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 3.5], np.array([0.01, 0.05, 0.01])

    def rec(a, forces=None):
        mot = HarmonicMotion(1.0, [0.0, 0.0, math.radians(a)], mean=(0.0, 0.0, off))
        return ForcedMotionRecord(mot, SteadyWind(7.0), np.zeros((n, 3)) if forces is None else forces, dt=0.01,
                                  discard=100, sigma=sig, name=f"A{a}")

    mask = np.zeros((3, 7), bool)
    mask[2, 2] = True
    th = float(truth.psi_threshold)
    params = {"beta": Free(mask=mask), "element_damping": Free(mask=np.array([False, False, True])),
              "psi_threshold": Bounded(th - 0.02, th + 0.02)}
    design = design_experiment(truth, [rec(a) for a in amps], params, 3)
    start = eqx.tree_at(lambda m: m.psi_threshold, truth, truth.psi_threshold + 0.003)
    rng = np.random.default_rng(5)
    scatter = {}
    for label, idx in (("naive", [1, 4, 6]), ("designed", list(design.indices))):
        recs, data = [], []
        for i in idx:
            clean = np.asarray(simulate_forced(truth, rec(amps[i]).motion, SteadyWind(7.0), dt=0.01, n_steps=n).forces)
            recs.append(rec(amps[i], clean))
            data.append(clean[None] + sig * rng.standard_normal((n_replicates, n, 3)))
        scatter[label] = float(np.std(fit_replicates(start, recs, params, data).values["psi_threshold"]))
    ratio = scatter["designed"] / scatter["naive"]
    print(f"design of experiments: designed tests {[amps[i] for i in design.indices]} deg vs naive [1, 2, 3] deg; "
          f"replicate std of psi_threshold {scatter['designed']:.3g} vs {scatter['naive']:.3g} rad "
          f"(ratio {ratio:.3f}, {n_replicates} replicates)")
    return ratio


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--samples", type=int, default=2000)
    ap.add_argument("--quick", action="store_true")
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
    print(f"jaxaero fit: {t_jax:.3f} s, loss {cost_jax:.10e}, steps {int(res.n_steps)}, "
          f"converged {bool(res.converged)}")
    print(f"scipy least_squares: {t_scipy:.3f} s, cost {cost_sp:.10e}, nfev {sol.nfev}, njev {sol.njev}")
    beta_dev = float(np.max(np.abs(np.asarray(res.beta[:, :]) - np.asarray(q['beta'])) / np.asarray(res.beta_sd)))
    print(f"max |beta_jax - beta_scipy| / sd = {beta_dev:.2e}")
    print(f"psi_th: jax {math.degrees(float(res.psi_threshold)):.5f} deg, "
          f"scipy {math.degrees(float(q['psi_th'])):.5f} deg, "
          f"true {math.degrees(float(TRUE.psi_threshold)):.5f} deg "
          f"(sd {math.degrees(float(res.psi_threshold_sd)):.5f})")
    if abs(cost_jax - cost_sp) > 1e-8 * cost_sp:
        print(f"WARNING: optima differ: {cost_jax} vs {cost_sp}")
    t_sim, t_sp_sim, mem = simulator_route(args.repeat, args.quick)
    t_cli = cli_fit(args.repeat)
    ratio = design_scatter()
    print(f"RESULT identification fit_seconds={t_jax:.3f} speedup_vs_scipy={t_scipy / t_jax:.2f} "
          f"sim_fit_seconds={t_sim:.3f} sim_speedup_vs_scipy={t_sp_sim / t_sim:.2f} grad_mem_gib_1e6={mem:.4f} "
          f"cli_fit_seconds={t_cli:.3f} design_scatter_ratio={ratio:.3f}")


if __name__ == "__main__":
    main()
