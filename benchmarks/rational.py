"""Benchmark: Roger RFA of Theodorsen's function by variable projection vs a SciPy vector-fitting baseline.

Problem: C(k) ≈ c0 + Σ_n c_n ik/(ik + b_n), b_n > 0, on 400 log-spaced k ∈ [0.01, 10] (docs/reference-values.md#jones:
R.T. Jones' 2-lag approximation reaches max |C_fit − C| = 0.0145 there).

* ``identification.rational.fit_theodorsen``: poles by gradient descent (Adam via
  ``identification.fit.minimise``) on the projected loss, 4 vmapped restarts, linear coefficients by exact
  least squares; timed after compilation (best of ``--repeat``).
* Baseline: a small NumPy/SciPy vector fitting (Gustavsen & Semlyen 1999 pole relocation, 20
  iterations), restricted to real stable poles so that its model class equals the Roger form
  (c0 + Σ c_n p/(p + b_n) = d + Σ r_n/(p + b_n) with d = c0 + Σ c_n, r_n = −c_n b_n), at equal order.

* ``fit_theodorsen(..., norm="max")``: the minimax (Chebyshev) fit of the same model, Lawson iteratively
  reweighted variable projection started from the least-squares fit (``*_minimax`` keys).

Accuracy is the max error on a dense 3,000-point grid of the same k range.  Last line:
``RESULT rational max_err_2lag=… max_err_4lag=… baseline_max_err_4lag=… fit_seconds=…
max_err_2lag_minimax=… max_err_4lag_minimax=… fit_seconds_minimax=… baseline_seconds=…
baseline_over_minimax_max_err_4lag=…`` (times: best of ``--repeat`` after compilation; the last key is
the vector-fitting max error divided by the minimax one at 4 lags, > 1 when the minimax fit is better).

Run:  python benchmarks/rational.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

# This file is named like a module of the package it benchmarks: drop its own folder from the path.
_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or os.curdir) != _HERE]

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
import scipy.linalg  # noqa: E402

from identification.rational import fit_theodorsen  # noqa: E402
from jaxaero.aero.theodorsen import theodorsen  # noqa: E402

K_FIT = np.geomspace(0.01, 10.0, 400)
K_DENSE = np.geomspace(0.01, 10.0, 3000)


def vector_fit_real(s, H, n, iters=20):
    """Vector fitting with real poles: H(s) ≈ d + Σ r_n/(s − a_n), a_n < 0.  Returns (a, r, d)."""
    a = -np.geomspace(s.imag.min(), s.imag.max(), n + 2)[1:-1]
    for _ in range(iters):
        P = 1.0 / (s[:, None] - a[None, :])
        # σ(s) H(s) ≈ Σ r/(s − a) + d with σ = 1 + Σ r̃/(s − a):  [P, 1, −H P] [r; d; r̃] = H
        A = np.concatenate([P, np.ones((s.size, 1)), -H[:, None] * P], axis=1)
        Ar = np.concatenate([A.real, A.imag])
        br = np.concatenate([H.real, H.imag])
        x = np.linalg.lstsq(Ar, br, rcond=None)[0]
        rt = x[n + 1:]
        # zeros of σ: eigenvalues of diag(a) − 1 r̃ᵀ; keep real parts, flip unstable ones
        a = np.real(scipy.linalg.eigvals(np.diag(a) - np.outer(np.ones(n), rt)))
        a = -np.abs(a)
        a = np.where(np.abs(a) < 1e-8, -1e-8, a)
    P = 1.0 / (s[:, None] - a[None, :])
    A = np.concatenate([P, np.ones((s.size, 1))], axis=1)
    x = np.linalg.lstsq(np.concatenate([A.real, A.imag]), np.concatenate([H.real, H.imag]), rcond=None)[0]
    return a, x[:n], x[n]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    C_fit = np.asarray(theodorsen(K_FIT))
    C_dense = np.asarray(theodorsen(K_DENSE))

    errs, times = {}, {}
    for norm in ("l2", "max"):
        for n in (2, 4):
            fit_theodorsen(n, k=K_FIT, norm=norm)  # compile
            ts = []
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                fit, a, b = fit_theodorsen(n, k=K_FIT, norm=norm)
                ts.append(time.perf_counter() - t0)
            times[norm, n] = min(ts)
            errs[norm, n] = float(np.max(np.abs(np.asarray(fit(1j * K_DENSE)) - C_dense)))
            rms = float(np.sqrt(np.mean(np.abs(np.asarray(fit(1j * K_FIT)) - C_fit) ** 2)))
            print(f"jaxaero norm={norm} {n} lags: poles b = {np.round(b, 5)}, a = {np.round(a, 5)}, "
                  f"c0 = {float(fit.coefficients[0]):.5f}, max err {errs[norm, n]:.5f}, rms on fit grid {rms:.2e}, "
                  f"{times[norm, n]:.3f} s, stable {fit.certificate.stable}")

    ts = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        pa, r, d = vector_fit_real(1j * K_FIT, C_fit, 4)
        ts.append(time.perf_counter() - t0)
    H = d + np.sum(r[None, :] / (1j * K_DENSE[:, None] - pa[None, :]), axis=1)
    base = float(np.max(np.abs(H - C_dense)))
    Hf = d + np.sum(r[None, :] / (1j * K_FIT[:, None] - pa[None, :]), axis=1)
    base_rms = float(np.sqrt(np.mean(np.abs(Hf - C_fit) ** 2)))
    print(f"vector fitting 4 real poles: b = {np.round(np.sort(-pa), 5)}, max err {base:.5f}, "
          f"rms on fit grid {base_rms:.2e}, {min(ts):.3f} s")
    print("(norm=l2 minimises the rms error; vector fitting's pole relocation converges to a nearby, not "
          "L2-optimal, set of poles with a smaller max error; norm=max minimises the max error itself)")
    jones = 1 - 0.165 * 1j * K_DENSE / (1j * K_DENSE + 0.0455) - 0.335 * 1j * K_DENSE / (1j * K_DENSE + 0.3)
    print(f"R.T. Jones 2 lags (reference): max err {np.max(np.abs(jones - C_dense)):.5f}")
    print(f"RESULT rational max_err_2lag={errs['l2', 2]:.5f} max_err_4lag={errs['l2', 4]:.5f} "
          f"baseline_max_err_4lag={base:.5f} fit_seconds={times['l2', 4]:.3f} "
          f"max_err_2lag_minimax={errs['max', 2]:.5f} max_err_4lag_minimax={errs['max', 4]:.5f} "
          f"fit_seconds_minimax={times['max', 4]:.3f} baseline_seconds={min(ts):.4f} "
          f"baseline_over_minimax_max_err_4lag={base / errs['max', 4]:.2f}")


if __name__ == "__main__":
    main()
