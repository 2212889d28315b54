"""Gradient-based design (jaxaero.design): TMD structure, exact TMD gradients, TMD optimum vs a brute-force
grid, RBDO.

References: the TMD matrices against matrices written from the energy ½k(w − z + eθ)² (independent
construction); attachment interpolation against the analytic mode shape; the budget projection against
its KKT conditions; RBDO on a linear normal limit state against the closed-form optimum; U_cr gradients
against central finite differences; the TMD optimum against a grid search over (μ, f, ζ).
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxaero import design as dz
from jaxaero import flutter as fl
from jaxaero import reliability as rl
from jaxaero.aero.rational import flat_plate_jones
from jaxaero.structure import section_model, span_model

M, I, B, RHO = 22740.0, 2.47e6, 31.0, 1.22


def _section():
    return section_model(M, I, (0.100, 0.278), 0.003, dofs="zt")


def test_tmd_matrices_from_energy():
    st = _section()
    mu, f, zeta, e = 0.02, 0.17, 0.08, 12.0
    ts = dz.with_tmds(st, mu, f, zeta, offset=e)
    m = mu * M
    k = m * (2 * np.pi * f) ** 2
    c = 2 * zeta * m * 2 * np.pi * f
    psi = np.array([1.0, -e])  # attachment z − e θ
    Kb, Cb = np.asarray(st.stiffness_matrix()), np.asarray(st.damping_matrix())
    for got, base, s in ((ts.stiffness_matrix(), Kb, k), (ts.damping_matrix(), Cb, c)):
        ref = np.zeros((3, 3))
        ref[:2, :2] = base + s * np.outer(psi, psi)
        ref[:2, 2] = ref[2, :2] = -s * psi
        ref[2, 2] = s
        np.testing.assert_allclose(np.asarray(got), ref, rtol=1e-13)
    np.testing.assert_allclose(np.asarray(ts.mass_matrix()), np.diag([M, I, m]), rtol=1e-13)
    assert ts.mode_shapes.shape == (1, 3, 3) and float(jnp.abs(ts.mode_shapes[..., 2]).sum()) == 0.0
    # classic 2-DOF absorber (e = 0, heave only): (K + k − Mω²)(k − mω²) = k² (theory)
    z = section_model(M, I, (0.100,), 0.0, dofs="z")
    t0 = dz.with_tmds(z, mu, 0.1, 0.0)
    w = 2 * np.pi * np.asarray(t0.natural_frequencies_hz())
    K = M * (2 * np.pi * 0.1) ** 2
    np.testing.assert_allclose((K + k0(mu) - M * w**2) * (k0(mu) - mu * M * w**2), k0(mu) ** 2, rtol=1e-8)


def k0(mu):
    return mu * M * (2 * np.pi * 0.1) ** 2


def test_tmd_span_attachment_and_validation():
    L = 1000.0
    x = np.linspace(0, L, 101)
    shapes = np.zeros((101, 3, 2))
    shapes[:, 1, 0] = np.sin(np.pi * x / L)
    shapes[:, 2, 1] = np.sin(2 * np.pi * x / L)
    sp = span_model([1e6, 1e8], [0.2, 0.5], 0.005, shapes, x)
    ts = dz.with_tmds(sp, [0.01, 0.01], [0.2, 0.5], 0.05, offset=[0.0, 10.0], position=[503.0, 251.0],
                      node_coordinates=x)
    P = np.asarray(ts.attachment())
    # linear interpolation of sin between nodes 10 m apart: error ≤ (Δx)² max|φ''|/8 (theory)
    np.testing.assert_allclose(P[0], [np.sin(np.pi * 0.503), 0.0], atol=(10.0**2) * (np.pi / L) ** 2 / 8)
    np.testing.assert_allclose(P[1], [np.sin(np.pi * 0.251), -10 * np.sin(2 * np.pi * 0.251)],
                               atol=10 * (10.0**2) * (2 * np.pi / L) ** 2 / 8)
    with pytest.raises(ValueError, match="mass_ratio must be > 0"):
        dz.with_tmds(sp, -0.01, 0.2, 0.05, node_coordinates=x)
    with pytest.raises(ValueError, match="node_coordinates"):
        dz.with_tmds(sp, 0.01, 0.2, 0.05)
    with pytest.raises(ValueError, match="position must lie on the span"):
        dz.with_tmds(sp, 0.01, 0.2, 0.05, position=1200.0, node_coordinates=x)
    with pytest.raises(ValueError, match="damping_ratio"):
        dz.with_tmds(sp, 0.01, 0.2, 1.5, node_coordinates=x)


def test_project_budget_kkt():
    mu = np.array([0.03, 0.01, 0.002])
    lo = np.full(3, 0.001)
    p = dz.project_budget(mu, lo, 0.02)
    assert p.sum() == pytest.approx(0.02, abs=1e-12)
    # KKT of min ½|p − μ|² s.t. p ≥ lo, Σp ≤ b: p = max(μ − τ, lo) with one τ ≥ 0
    tau = (mu - p)[p > lo + 1e-12]
    np.testing.assert_allclose(tau, tau[0], atol=1e-12)
    np.testing.assert_allclose(dz.project_budget([0.005, 0.005], lo[:2], 0.02), [0.005, 0.005])


def test_rbdo_linear_closed_form():
    # minimise the mean resistance d s.t. β(d) ≥ 3 with R ~ N(d, 1.5), S ~ N(5, 1): d* = 5 + 3 √(1.5² + 1²)
    def build(d):
        rv = rl.RandomVector({"R": rl.Normal(d[0], 1.5), "S": rl.Normal(5.0, 1.0)})
        return rl.LimitState(rv, lambda x: x["R"] - x["S"])

    res = dz.rbdo(build, lambda d: d[0], np.array([12.0]), 3.0, bounds=[(5.0, 20.0)])
    assert res.success
    assert res.design[0] == pytest.approx(5 + 3 * np.sqrt(1.5**2 + 1.0), rel=1e-6)
    assert res.beta == pytest.approx(3.0, abs=1e-6)


@pytest.fixture(scope="module")
def tmd_system():
    ts = dz.with_tmds(_section(), 0.02, 0.17, 0.08, offset=12.0)
    return fl.RationalSystem(ts, flat_plate_jones(), B, RHO)


KW = dict(n_sweep=30, U_min=30.0, check_divergence=False)


def test_tmd_gradient_vs_fd(tmd_system):
    def ucr(p):
        s = eqx.tree_at(lambda t: (t.structure.frequency_hz, t.structure.damping_ratio, t.structure.mass_ratio),
                        tmd_system, (p[0:1], p[1:2], p[2:3]))
        return fl.flutter_speed(s, 150.0, **KW).U_cr

    vg = jax.jit(jax.value_and_grad(ucr))
    p0 = jnp.array([0.17, 0.08, 0.02])
    u0, g = vg(p0)
    # a TMD tuned near the flutter frequency (0.19 Hz) raises U_cr above the bare section's 76.7 m/s
    assert 77.0 < float(u0) < 90.0
    for i, h in enumerate((1e-5, 1e-5, 1e-6)):
        e = jnp.zeros(3).at[i].set(h)
        fd = (float(vg(p0 + e)[0]) - float(vg(p0 - e)[0])) / (2 * h)
        assert float(g[i]) == pytest.approx(fd, rel=1e-4, abs=1e-3)


@pytest.mark.slow  # two compilations (Adam loop, vmapped grid of 135 flutter solves), ~1-2 min on 2 cores
def test_tmd_optimum_matches_grid(tmd_system):
    bounds = {"mass_ratio": (0.002, 0.05), "frequency_hz": (0.1, 0.26), "damping_ratio": (0.04, 0.35)}
    d = dz.optimise_tmd(tmd_system, 150.0, bounds=bounds, mass_budget=0.02, steps=150, learning_rate=0.02,
                        flutter_kwargs=KW, baseline=False)
    fs, zs = np.linspace(0.13, 0.20, 15), np.linspace(0.04, 0.20, 9)
    g = dz.grid_search_tmd(tmd_system, 150.0, [0.012, 0.016, 0.02], fs, zs, flutter_kwargs=KW)
    assert d.n_evaluations < g.n_evaluations / 2
    # the gradient optimum lies within one grid step of the grid optimum and is at least as good
    assert abs(d.frequency_hz[0] - g.frequency_hz[0]) <= fs[1] - fs[0]
    assert abs(d.damping_ratio[0] - g.damping_ratio[0]) <= zs[1] - zs[0]
    assert abs(d.mass_ratio[0] - g.mass_ratio[0]) <= 0.004
    assert d.U_cr >= g.U_cr - 0.2
