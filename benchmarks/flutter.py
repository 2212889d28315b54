"""Flutter-speed benchmark: jaxaero.flutter vs a NumPy/SciPy velocity-stepping p-k baseline.

Problems (same aerodynamics and structure in both codes):

* 2-mode section: IABSE 1.1a flat plate (B = 31 m, f = 0.100/0.278 Hz, ζ = 0.3 %), Theodorsen flutter
  derivatives tabulated at 48 K points (cubic spline, not-a-knot, in both codes);
* 12-mode span model: 1200 m deck, 61 nodes, 6 vertical + 6 torsional modes, strip integration.

Baseline (the wawi approach): step U by 1 m/s from 5 m/s; at each speed, p-k iterate every mode
(``scipy.linalg.eig`` of the 2n state matrix, FDs at K = Bω/U, until |Δω| < 1e-6 ω, at most 30); when a mode's damping
turns negative, bisect U to 1e-4 m/s.  No derivatives.

jaxaero: ``flutter_speed`` (40-point CMBM seeding sweep + Newton on the bordered flutter determinant from
every seed, ``optimistix.root_find``; the kept root carries implicit-function derivatives,
``jaxaero._roots.implicit_root``), jitted, timed after compilation; U_cr + full gradient
(``filter_value_and_grad`` over every array of the system); a Hessian–vector product of U_cr over every
array (forward-over-reverse through the implicit-function rule); 1,000 designs (torsional frequency) by
``vmap``.

Last line: ``RESULT flutter speedup_vs_baseline=… grad_overhead=… vmap1000_seconds=… baseline_12mode_seconds=…``
(speedup: the smaller of the 2-mode and 12-mode ratios; grad_overhead: the larger ratio).
"""

from __future__ import annotations

import time

import jax

jax.config.update("jax_enable_x64", True)

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import scipy.interpolate
import scipy.linalg

from jaxaero import flutter as fl
from jaxaero.aero.derivatives import FlatPlateDerivatives, TabulatedFlutterDerivatives
from jaxaero.structure import section_model, span_model

B, RHO = 31.0, 1.22
M, I = 22740.0, 2.47e6
U_MAX = 120.0
KTAB = np.geomspace(0.08, 12.0, 48)


def table():
    return TabulatedFlutterDerivatives(KTAB, FlatPlateDerivatives()(KTAB))


def section():
    return section_model(M, I, (0.100, 0.278), 0.003, dofs="zt")


def span12():
    L = 1200.0
    x = np.linspace(0.0, L, 61)
    w = np.full(61, x[1] - x[0])
    w[[0, -1]] /= 2
    shapes = np.zeros((61, 3, 12))
    for k in range(6):
        shapes[:, 1, k] = np.sin((k + 1) * np.pi * x / L)
        shapes[:, 2, 6 + k] = np.sin((k + 1) * np.pi * x / L) * (1 + 0.3 * x / L)
    g = np.einsum("n,nim->m", w, shapes**2)
    mass = np.concatenate([M * g[:6], I * g[6:]])
    f = [0.100, 0.140, 0.200, 0.260, 0.330, 0.400, 0.278, 0.360, 0.450, 0.550, 0.660, 0.780]
    return span_model(mass, f, [0.003] * 12, shapes, x)


# ------------------------------------------------------------------------------------------- baseline


class Baseline:
    """NumPy/SciPy p-k velocity stepping with bisection (wawi-style)."""

    def __init__(self, structure, fd_table):
        self.M = np.asarray(structure.mass_matrix())
        self.C = np.asarray(structure.damping_matrix())
        self.K = np.asarray(structure.stiffness_matrix())
        self.Minv = np.linalg.inv(self.M)
        self.G = np.asarray(fl.strip_tensor(structure))
        self.n = self.M.shape[0]
        self.n_eig = 0
        self.spline = scipy.interpolate.CubicSpline(np.asarray(fd_table.K), np.asarray(fd_table.values), axis=0)
        self.Kmin, self.Kmax = float(fd_table.K[0]), float(fd_table.K[-1])
        S = np.array([B, B, B**2])
        T = np.array([1 / B, 1 / B, 1.0])
        self.ST = S[:, None] * T[None, :]
        # NumPy copy of the (S_FD, D_FD) arrangement of jaxaero.aero.rational
        self.rows = np.arange(3)[:, None]
        self.si = np.array([[4, 6, 3], [6, 4, 3], [6, 4, 3]]) - 1
        self.di = np.array([[1, 5, 2], [5, 1, 2], [5, 1, 2]]) - 1

    def state_matrix(self, U, om):
        K = np.clip(B * om / U, self.Kmin, self.Kmax)
        fd = self.spline(K)
        stiff, damp = fd[self.rows, self.si], fd[self.rows, self.di]
        Q = 0.5 * RHO * U**2 * K**2 * self.ST * (stiff + 1j * damp)
        Qm = np.einsum("ij,ijmk->mk", Q, self.G)
        Ka, Ca = Qm.real, Qm.imag / om
        n = self.n
        A = np.zeros((2 * n, 2 * n))
        A[:n, n:] = np.eye(n)
        A[n:, :n] = -self.Minv @ (self.K - Ka)
        A[n:, n:] = -self.Minv @ (self.C - Ca)
        return A

    def pk_mode(self, U, om, vref):
        lam, v = 1j * om, vref
        for _ in range(30):
            self.n_eig += 1
            w, V = scipy.linalg.eig(self.state_matrix(U, om))
            pos = w.imag > 0
            mac = np.abs(np.conj(vref[: self.n]) @ V[: self.n]) ** 2 / np.sum(np.abs(V[: self.n]) ** 2, axis=0)
            mac[~pos] = -1
            k = int(np.argmax(mac))
            lam, v = w[k], V[:, k]
            if abs(lam.imag - om) < 1e-6 * om:
                break
            om = lam.imag
        return lam, v

    def flutter_speed(self, U0=5.0, dU=1.0, tol=1e-4):
        n = self.n
        w, V = scipy.linalg.eig(self.state_matrix(U0, 1.0) * 0 + self._still())
        order = np.argsort(np.where(w.imag > 0, np.abs(w), np.inf))[:n]
        oms, vs = w[order].imag, [V[:, k] / np.linalg.norm(V[:n, k]) for k in order]
        U = U0
        prev = None
        while U <= U_MAX:
            out = [self.pk_mode(U, oms[j], vs[j]) for j in range(n)]
            zeta = np.array([-lam.real / abs(lam) for lam, _ in out])
            if (zeta < 0).any():
                j = int(np.argmax(zeta < 0))
                lo, hi = U - dU, U
                om, v = prev[j]
                while hi - lo > tol:
                    mid = 0.5 * (lo + hi)
                    lam, vv = self.pk_mode(mid, om, v)
                    if -lam.real > 0:
                        lo, om, v = mid, lam.imag, vv
                    else:
                        hi = mid
                return 0.5 * (lo + hi)
            prev = [(lam.imag, v) for lam, v in out]
            oms = [p[0] for p in prev]
            vs = [p[1] for p in prev]
            U += dU
        return float("nan")

    def _still(self):
        n = self.n
        A = np.zeros((2 * n, 2 * n))
        A[:n, n:] = np.eye(n)
        A[n:, :n] = -self.Minv @ self.K
        A[n:, n:] = -self.Minv @ self.C
        return A


def best_time(fn, repeats):
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(fn())
        ts.append(time.perf_counter() - t)
    return min(ts)


def main():
    rows = {}
    for name, st in (("2-mode", section()), ("12-mode", span12())):
        system = fl.DerivativeSystem(st, table(), B, RHO)
        ucr = eqx.filter_jit(lambda s: fl.flutter_speed(s, U_MAX).U_cr)
        vg = eqx.filter_jit(eqx.filter_value_and_grad(lambda s: fl.flutter_speed(s, U_MAX).U_cr))
        params, static = eqx.partition(system, eqx.is_inexact_array)
        f_p = lambda p: fl.flutter_speed(eqx.combine(p, static), U_MAX).U_cr  # noqa: B023, E731
        hvp = jax.jit(lambda p, t: jax.jvp(jax.grad(f_p), (p,), (t,))[1])
        u = float(ucr(system))
        jax.block_until_ready(vg(system))
        jax.block_until_ready(hvp(params, params))
        t_u = best_time(lambda: ucr(system), 20)  # noqa: B023 (called inside the loop body)
        t_g = best_time(lambda: vg(system), 20)  # noqa: B023
        t_h = best_time(lambda: hvp(params, params), 10)  # noqa: B023
        base = Baseline(st, table())
        t0 = time.perf_counter()
        ub = base.flutter_speed()
        t_b = time.perf_counter() - t0
        rows[name] = (u, ub, t_u, t_g, t_b)
        print(f"{name:8s} baseline: {base.n_eig} eigen solutions, {t_b / base.n_eig * 1e6:.0f} us each")
        print(f"{name:8s} U_cr jaxaero {u:.5f} m/s  baseline {ub:.5f} m/s")
        print(f"{name:8s} time per U_cr {t_u * 1e3:8.3f} ms | U_cr + gradient {t_g * 1e3:8.3f} ms "
              f"(x{t_g / t_u:.2f}) | baseline {t_b * 1e3:9.2f} ms (speedup x{t_b / t_u:.1f})")
        print(f"{name:8s} Hessian-vector product of U_cr (all arrays) {t_h * 1e3:8.3f} ms (x{t_h / t_u:.2f})")

    sys2 = fl.DerivativeSystem(section(), table(), B, RHO)

    def design(ft):
        s = eqx.tree_at(lambda s: s.structure.frequency_hz, sys2, jnp.stack([jnp.asarray(0.1), ft]))
        return fl.flutter_speed(s, U_MAX).U_cr

    batch = jax.jit(jax.vmap(design))
    fts = jnp.linspace(0.2, 0.4, 1000)
    out = batch(fts)
    jax.block_until_ready(out)
    t_v = best_time(lambda: batch(fts), 3)
    ok = int(jnp.sum(jnp.isfinite(out)))
    print(f"vmap     1000 designs (f_theta 0.2-0.4 Hz): {t_v:.3f} s, {ok} with flutter below {U_MAX} m/s")

    speedup = min(rows[k][4] / rows[k][2] for k in rows)
    overhead = max(rows[k][3] / rows[k][2] for k in rows)
    print(f"RESULT flutter speedup_vs_baseline={speedup:.1f} grad_overhead={overhead:.2f} "
          f"vmap1000_seconds={t_v:.3f} baseline_12mode_seconds={rows['12-mode'][4]:.3f}")


if __name__ == "__main__":
    main()
