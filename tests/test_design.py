"""Gradient-based design (jaxaero.design): TMD structure, exact TMD gradients, TMD optimum vs a brute-force
grid, span positions, buffeting / white-noise objectives, section parameters, augmented Lagrangian, RBDO.

References: the TMD matrices against matrices written from the energy ½k(w − z + eθ)² (independent
construction); attachment interpolation against the analytic mode shape (interpolation error bounds);
the budget projection against its KKT conditions; RBDO on a linear normal limit state against the
closed-form optimum; U_cr, σ and position gradients against central finite differences; the TMD optimum
against a grid search over (μ, f, ζ); a TMD at a mode's node leaves U_cr unchanged (invariant); the
white-noise variance against σ² = S₀/(4kc) and scipy quadrature; the white-noise TMD optimum against
Warburton (1982); U_cr under a K-shift of the FD curves against the similarity U_cr e^s; the augmented
Lagrangian against closed-form KKT points and a Brent root of the flutter constraint.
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


@pytest.mark.slow  # ≥ 15 s under load (compilation-bound); CI runs it in the slow pass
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


# ------------------------------------------------------------------ span position (C¹ mode-shape interpolation)

L_SPAN = 1000.0


def test_hermite_interpolation_is_c1_and_accurate():
    x = np.linspace(0, L_SPAN, 41)
    y = np.sin(np.pi * x / L_SPAN)
    xq = np.linspace(0, L_SPAN, 997)
    got = np.asarray(jax.jit(dz.hermite_interpolate)(xq, x, y))
    # theory: Hermite basis error h⁴|φ''''|/384 plus slope errors ≤ h²|φ'''|/3 (one-sided ends) times the
    # slope basis (≤ 4h/27): well below h³ max|φ'''|; here h = 25 m
    h = x[1] - x[0]
    assert np.max(np.abs(got - np.sin(np.pi * xq / L_SPAN))) < h**3 * (np.pi / L_SPAN) ** 3
    # C¹: the derivative is continuous across a node (left/right limits agree) and matches cos to O(h²)
    d = jax.jit(jax.grad(lambda t: dz.hermite_interpolate(jnp.atleast_1d(t), x, y)[0]))
    xi = float(x[13])
    left, right = float(d(xi - 1e-9)), float(d(xi + 1e-9))
    assert left == pytest.approx(right, abs=1e-10)
    assert left == pytest.approx(np.pi / L_SPAN * np.cos(np.pi * xi / L_SPAN), abs=h**2 * (np.pi / L_SPAN) ** 3)
    # the nodal values are reproduced exactly, and the "linear" option is jnp.interp
    np.testing.assert_allclose(np.asarray(jax.jit(dz.hermite_interpolate)(x, x, y)), y, atol=1e-15)
    shapes = np.zeros((41, 3, 1))
    shapes[:, 1, 0] = y
    sp = span_model([1e6], [0.2], 0.005, shapes, x)
    lin = dz.with_tmds(sp, 0.01, 0.2, 0.05, position=333.0, node_coordinates=x, interpolation="linear")
    assert float(lin.attachment()[0, 0]) == pytest.approx(float(np.interp(333.0, x, y)), rel=1e-14)
    with pytest.raises(ValueError, match="interpolation"):
        dz.with_tmds(sp, 0.01, 0.2, 0.05, node_coordinates=x, interpolation="cubic")


def _antisymmetric_span():
    # two modes of shape sin(2πx/L) (heave 0.100 Hz, torsion 0.278 Hz) with the generalised masses of the
    # section (M L/2, I L/2): the strip-integrated aerodynamics equal the section's (∫ sin² = L/2)
    x = np.linspace(0, L_SPAN, 41)
    sh = np.zeros((41, 3, 2))
    sh[:, 1, 0] = sh[:, 2, 1] = np.sin(2 * np.pi * x / L_SPAN)
    return span_model([M * L_SPAN / 2, I * L_SPAN / 2], [0.100, 0.278], 0.003, sh, x), x


@pytest.fixture(scope="module")
def span_tmd():
    sp, x = _antisymmetric_span()
    ts = dz.with_tmds(sp, 0.02, 0.17, 0.08, offset=12.0, position=0.3 * L_SPAN, node_coordinates=x,
                      reference_mass=M * L_SPAN / 2)
    system = fl.RationalSystem(ts, flat_plate_jones(), B, RHO)

    def ucr(p):  # p = (μ, f, ζ, x)
        s = eqx.tree_at(lambda t: (t.structure.mass_ratio, t.structure.frequency_hz, t.structure.damping_ratio,
                                   t.structure.position), system, (p[0:1], p[1:2], p[2:3], p[3:4]))
        return fl.flutter_speed(s, 150.0, **KW).U_cr

    return jax.jit(jax.value_and_grad(ucr)), sp


@pytest.mark.slow  # compiles the U_cr gradient of a span model with a TMD (~15 s on 2 loaded cores)
def test_span_position_gradient_vs_fd_and_node_invariant(span_tmd):
    vg, sp = span_tmd
    p0 = jnp.array([0.02, 0.17, 0.08, 0.3 * L_SPAN])
    u0, g = vg(p0)
    h = 1e-2  # m
    e = jnp.zeros(4).at[3].set(h)
    fd = (float(vg(p0 + e)[0]) - float(vg(p0 - e)[0])) / (2 * h)
    assert float(g[3]) != 0.0
    assert float(g[3]) == pytest.approx(fd, rel=1e-4)
    # invariant: at midspan both modes have a node (sin 2π·½ = 0), the TMD is decoupled, so U_cr is the bare
    # structure's whatever the TMD parameters, and its gradient in μ, f, ζ vanishes
    bare = float(fl.flutter_speed(fl.RationalSystem(sp, flat_plate_jones(), B, RHO), 150.0, **KW).U_cr)
    for mu, f in ((0.02, 0.17), (0.05, 0.2)):
        un, gn = vg(jnp.array([mu, f, 0.08, 0.5 * L_SPAN]))
        assert float(un) == pytest.approx(bare, rel=1e-9)
        np.testing.assert_allclose(np.asarray(gn[:3]), 0.0, atol=1e-8)
    assert float(u0) > bare + 1.0  # off the node the same TMD raises U_cr


# ------------------------------------------------------------------ white-noise variance and Warburton's optimum

MP, FS = 1000.0, 0.5  # primary: 1000 kg, 0.5 Hz, undamped


def test_white_noise_variance_closed_form_and_quadrature():
    # theory: m ẍ + c ẋ + k x = w, w white of one-sided PSD S₀ per Hz: σ² = S₀/(4 k c)
    s1 = section_model(MP, 1.0, (FS,), 0.02, dofs="z")
    k, c = MP * (2 * np.pi * FS) ** 2, 2 * 0.02 * MP * 2 * np.pi * FS
    assert float(dz.white_noise_variance(s1, [1.0], [1.0], 3.0)) == pytest.approx(3.0 / (4 * k * c), rel=1e-12)
    # 2-DOF primary + TMD: Lyapunov variance = ∫ S₀ |r H(f) p|² df by scipy.integrate.quad (independent)
    import scipy.integrate

    ts = dz.with_tmds(section_model(MP, 1.0, (FS,), 0.01, dofs="z"), 0.05, 0.48, 0.1)
    Mm, Cm, Km = (np.asarray(a) for a in (ts.mass_matrix(), ts.damping_matrix(), ts.stiffness_matrix()))
    p, r = np.array([1.0, 0.0]), np.array([-1.0, 1.0])  # force on the deck, TMD stroke as output
    def dens(f):
        w = 2 * np.pi * f
        return abs(r @ np.linalg.solve(Km - w**2 * Mm + 1j * w * Cm, p)) ** 2

    bands = ((0, 0.4), (0.4, 0.6), (0.6, np.inf))
    ref = sum(scipy.integrate.quad(dens, a, b, limit=400, epsabs=0)[0] for a, b in bands)
    assert float(dz.white_noise_variance(ts, p, ts.stroke(0))) == pytest.approx(ref, rel=1e-7)


def test_white_noise_tmd_reaches_warburton_optimum():
    # Warburton (1982, EESD 10:381, Table I): force-excited undamped primary, white noise, primary displacement
    # variance minimised: f/f_s = sqrt(1+μ/2)/(1+μ), ζ = sqrt(μ(1+3μ/4)/(4(1+μ)(1+μ/2)))
    mu = 0.05
    fr, zo = (float(v) for v in dz.warburton_optimum(mu))
    st0 = section_model(MP, 1.0, (FS,), 0.0, dofs="z")
    obj = dz.white_noise_objective([1.0, 0.0], dz.modal_output(0))

    ts = dz.with_tmds(st0, mu, 0.5, 0.1)

    @jax.jit
    def at(p):
        return obj(eqx.tree_at(lambda t: (t.frequency_hz, t.damping_ratio), ts, (p[0:1], p[1:2])))

    # the closed form is a stationary point (gradient zero to round-off) and a minimum (Hessian PD)
    pw = jnp.array([fr * FS, zo])
    g, H = jax.jit(jax.grad(at))(pw), jax.jit(jax.hessian(at))(pw)
    assert np.max(np.abs(np.asarray(g) * np.asarray(pw))) < 1e-12 * float(at(pw))
    assert np.all(np.linalg.eigvalsh(np.asarray(H)) > 0)
    # projected Adam under the budget Σμ ≤ 0.05 from a detuned start: μ at the budget, (f, ζ) → Warburton
    r = dz.tune_tmds(dz.with_tmds(st0, 0.02, 0.45, 0.05), obj, mass_budget=mu, steps=150, learning_rate=0.02,
                     bounds={"mass_ratio": (0.01, 0.08), "frequency_hz": (0.35, 0.6), "damping_ratio": (0.01, 0.4)})
    assert r.mass_ratio[0] == pytest.approx(mu, rel=1e-12)
    assert r.frequency_hz[0] / FS == pytest.approx(fr, rel=1e-4)
    assert r.damping_ratio[0] == pytest.approx(zo, rel=1e-3)
    assert float(at(pw)) * (1 - 1e-12) <= r.objective <= float(at(pw)) * (1 + 1e-6)  # σ is flat at the optimum


def test_white_noise_span_position_goes_to_antinode_with_warburton_tuning():
    # one heave mode sin(πx/L), modal mass = reference mass, φ(L/2) = 1.  A TMD at x acts as one of mass
    # μ φ(x)² at the antinode with the same f and ζ (substitute w → w/φ), so under the budget the optimum is
    # x = L/2 with Warburton's (f, ζ) for μ = budget, and the variance equals the 2-DOF optimum (invariant + theory)
    mu = 0.05
    x = np.linspace(0, L_SPAN, 41)
    sh = np.zeros((41, 3, 1))
    sh[:, 1, 0] = np.sin(np.pi * x / L_SPAN)
    sp = span_model([MP], [FS], 0.0, sh, x)
    ts = dz.with_tmds(sp, 0.02, 0.46, 0.06, position=0.3 * L_SPAN, node_coordinates=x, reference_mass=MP)
    obj = dz.white_noise_objective([1.0, 0.0], dz.modal_output(0))
    bounds = {"mass_ratio": (0.002, 0.08), "frequency_hz": (0.35, 0.6), "damping_ratio": (0.01, 0.3),
              "position": (0.1 * L_SPAN, 0.9 * L_SPAN)}
    r = dz.tune_tmds(ts, obj, bounds=bounds, mass_budget=mu, steps=200, learning_rate=0.03, optimise_position=True)
    fr, zo = (float(v) for v in dz.warburton_optimum(mu))
    assert r.mass_ratio[0] == pytest.approx(mu, rel=1e-12)
    assert r.position[0] == pytest.approx(0.5 * L_SPAN, abs=1e-3 * L_SPAN)
    assert r.frequency_hz[0] / FS == pytest.approx(fr, rel=1e-4)
    assert r.damping_ratio[0] == pytest.approx(zo, rel=1e-3)
    sec = dz.with_tmds(section_model(MP, 1.0, (FS,), 0.0, dofs="z"), mu, fr * FS, zo)
    assert r.objective == pytest.approx(float(obj(sec)), rel=1e-6)


def test_white_noise_two_tmds_share_the_budget():
    # two heave modes sin(πx/L) (0.5 Hz) and sin(2πx/L) (1.25 Hz) under equal white-noise forces; two TMDs tuned
    # near each: the total mass budget is active (more mass always helps: invariant), both TMDs stay near their
    # mode's antinode (L/2, L/4; the cross-coupling moves them slightly) and σ falls
    x = np.linspace(0, L_SPAN, 41)
    sh = np.zeros((41, 3, 2))
    sh[:, 1, 0] = np.sin(np.pi * x / L_SPAN)
    sh[:, 1, 1] = np.sin(2 * np.pi * x / L_SPAN)
    sp = span_model([MP, MP], [FS, 2.5 * FS], 0.0, sh, x)
    ts = dz.with_tmds(sp, [0.01, 0.01], [0.46, 1.2], [0.08, 0.08], position=[0.35 * L_SPAN, 0.15 * L_SPAN],
                      node_coordinates=x, reference_mass=MP)

    def obj(st):  # σ of (η₁, 2.5² η₂) combined: both modes weighted by their acceleration scale
        wn = [dz.white_noise_variance(st, jnp.zeros(st.n_modes).at[j].set(1.0), dz.modal_output(j)(st))
              for j in (0, 1)]
        return jnp.sqrt(wn[0] + 2.5**4 * wn[1])

    bounds = {"mass_ratio": (0.002, 0.05), "frequency_hz": ([0.35, 1.0], [0.6, 1.5]), "damping_ratio": (0.01, 0.3),
              "position": ([0.2 * L_SPAN, 0.05 * L_SPAN], [0.8 * L_SPAN, 0.45 * L_SPAN])}
    r = dz.tune_tmds(ts, obj, bounds=bounds, mass_budget=0.03, steps=150, learning_rate=0.03,
                     optimise_position=True, baseline=False)
    assert r.mass_ratio.sum() == pytest.approx(0.03, rel=1e-9)
    assert abs(r.position[0] - 0.5 * L_SPAN) < 0.05 * L_SPAN
    assert abs(r.position[1] - 0.25 * L_SPAN) < 0.05 * L_SPAN
    assert r.objective < 0.9 * float(obj(ts))


# ------------------------------------------------------------------ buffeting σ (frequency domain) as objective


def test_buffeting_sigma_gradient_vs_fd_and_tmd_reduces_it():
    from jaxaero.aero.derivatives import FlatPlateDerivatives
    from jaxaero.aero.static import LinearStaticCoefficients
    from jaxaero.buffeting import BuffetingAerodynamics, DavenportAdmittance, FlutterDerivativeSelfExcited
    from jaxaero.forces.quasi_steady import LinearSteady
    from jaxaero.wind import VonKarmanSpectrum

    # IABSE-1.1a-like section at 40 m/s (below its flutter speed 76.7 m/s, so the response is stationary)
    aero = BuffetingAerodynamics(LinearSteady(LinearStaticCoefficients.flat_plate(), B, rho=RHO), B,
                                 DavenportAdmittance(), FlutterDerivativeSelfExcited(FlatPlateDerivatives(), B, RHO))
    spec = VonKarmanSpectrum((0.10, 0.08, 0.05), (150.0, 50.0, 20.0))
    f = np.geomspace(0.02, 1.2, 300)
    # σ of the deck's vertical displacement 12 m downstream (heave + torsion)
    obj = dz.buffeting_objective(aero, 40.0, spec, f=f, output=dz.deck_output(0.0, offset=12.0),
                                 check_stability=False)
    ts = dz.with_tmds(_section(), 0.01, 0.27, 0.06, offset=12.0)

    def sig(p):
        return obj(eqx.tree_at(lambda t: (t.mass_ratio, t.frequency_hz, t.damping_ratio, t.offset), ts,
                               (p[0:1], p[1:2], p[2:3], p[3:4])))

    vg = jax.jit(jax.value_and_grad(sig))
    p0 = jnp.array([0.01, 0.27, 0.06, 12.0])
    s0, g = vg(p0)
    for i, h in enumerate((1e-6, 1e-6, 1e-6, 1e-4)):
        e = jnp.zeros(4).at[i].set(h)
        fd = (float(vg(p0 + e)[0]) - float(vg(p0 - e)[0])) / (2 * h)
        assert float(g[i]) == pytest.approx(fd, rel=1e-5)
    # invariant: a damped TMD on the deck lowers the resonant torsional response (σ below the bare deck's)
    assert float(s0) < float(obj(_section()))


# ------------------------------------------------------------------ section parameters and constrained design


@pytest.mark.slow  # compiles the U_cr gradient of a flutter-derivative (CMBM) system: ~10 s alone, 35 s on loaded cores
def test_design_section_gradients_vs_fd_and_similarity():
    from jaxaero.aero.derivatives import FlatPlateDerivatives, TabulatedFlutterDerivatives

    K = np.geomspace(0.08, 12.0, 48)
    system = fl.DerivativeSystem(_section(), TabulatedFlutterDerivatives(K, FlatPlateDerivatives()(K)), B, RHO)

    def ucr(p):  # (f_θ Hz, inertia factor, A2* scale, H1* scale, ln-K shift)
        s = dz.design_section(system, frequency_hz=jnp.stack([jnp.asarray(0.1), p[0]]),
                              mass_factor=jnp.stack([jnp.asarray(1.0), p[1]]), fd_scale={"A2*": p[2], "H1*": p[3]},
                              log_k_shift=p[4])
        return fl.flutter_speed(s, 150.0, n_sweep=20, U_min=30.0).U_cr

    vg = jax.jit(jax.value_and_grad(ucr))
    p0 = jnp.array([0.278, 1.0, 1.0, 1.0, 0.0])
    u0, g = vg(p0)
    assert float(u0) == pytest.approx(77.45, abs=0.3)  # docs/reference-values.md#iabse-1-1a-flutter: 77.45 m/s
    for i in range(4):
        e = jnp.zeros(5).at[i].set(1e-6)
        fd = (float(vg(p0 + e)[0]) - float(vg(p0 - e)[0])) / 2e-6
        assert float(g[i]) == pytest.approx(fd, rel=1e-6)
    # similarity (theory): the aerodynamic matrices depend on U only through K = Bω/U, so FD(K e^s) gives
    # U_cr' = U_cr e^s exactly: dU_cr/ds = U_cr, and U_cr(s) = U_cr e^s
    assert float(g[4]) == pytest.approx(float(u0), rel=1e-9)
    assert float(vg(p0.at[4].set(0.1))[0]) == pytest.approx(float(u0) * np.exp(0.1), rel=1e-9)
    # stiffer torsion raises U_cr, more inertia (fixed frequency) raises it too (more mass, less aero per mass)
    assert float(g[0]) > 0 and float(g[1]) > 0
    with pytest.raises(ValueError, match="unknown flutter derivative"):
        dz.design_section(system, fd_scale={"Z9": 1.0})


def test_augmented_lagrangian_kkt_closed_form():
    # min (x−2)² + (y−1)² s.t. x + y ≤ 2, 0.8 ≤ y ≤ 3: closed form x = 1.2, y = 0.8 (both active),
    # λ = 2(2 − x) = 1.6 for the constraint, μ_lo = λ + 2(y − 1) = 1.2 for y's lower bound
    r = dz.augmented_lagrangian(lambda v: (v[0] - 2) ** 2 + (v[1] - 1) ** 2, lambda v: jnp.array([v[0] + v[1] - 2.0]),
                                jnp.array([0.0, 2.0]), bounds=[(-5.0, 5.0), (0.8, 3.0)], tol=1e-7)
    assert r.success
    np.testing.assert_allclose(r.x, [1.2, 0.8], atol=1e-6)
    assert r.multipliers[0] == pytest.approx(1.6, abs=1e-5)
    np.testing.assert_allclose(r.bound_multipliers, [[0.0, 0.0], [1.2, 0.0]], atol=1e-5)
    # KKT: feasibility, λ ≥ 0, complementarity, stationarity ∇f + λ∇g − μ_lo e_y = 0
    assert r.constraints[0] <= 1e-7 and np.all(r.multipliers >= 0)
    grad = np.array([2 * (r.x[0] - 2), 2 * (r.x[1] - 1)]) + r.multipliers[0] - np.array([0, r.bound_multipliers[1, 0]])
    np.testing.assert_allclose(grad, 0.0, atol=1e-5)
    with pytest.raises(ValueError, match="bounds"):
        dz.augmented_lagrangian(lambda v: v[0], lambda v: v, jnp.zeros(1), bounds=[(1.0, 0.0)])


@pytest.mark.slow  # BFGS over a flutter solve inside the augmented Lagrangian: one long compilation (~20 s)
def test_augmented_lagrangian_flutter_minimum_torsional_frequency():
    # minimise the torsional frequency (stiffness) s.t. U_cr ≥ 70 m/s: the constraint is active and f_θ* solves
    # U_cr(f_θ) = 70 (independent: Brent's root of the same flutter solve); KKT: λ = (dJ/df)/(−dg/df) > 0
    from scipy.optimize import brentq

    system = fl.RationalSystem(_section(), flat_plate_jones(), B, RHO)

    def ucr(ft):
        return fl.flutter_speed(dz.design_section(system, frequency_hz=jnp.stack([jnp.asarray(0.1), ft])), 150.0,
                                **KW).U_cr

    r = dz.augmented_lagrangian(lambda v: v[0] / 0.278, lambda v: jnp.atleast_1d(1 - ucr(v[0]) / 70.0),
                                jnp.array([0.278]), bounds=[(0.15, 0.4)])
    uj = jax.jit(ucr)
    fstar = brentq(lambda f: float(uj(jnp.asarray(f))) - 70.0, 0.2, 0.278, xtol=1e-13)
    assert r.success
    assert r.x[0] == pytest.approx(fstar, rel=1e-5)
    dg = -float(jax.jit(jax.grad(ucr))(jnp.asarray(r.x[0]))) / 70.0
    assert r.multipliers[0] > 0
    assert r.multipliers[0] == pytest.approx((1 / 0.278) / -dg, rel=1e-4)
    assert abs(r.constraints[0]) < 1e-6


def test_design_validation():
    st = dz.with_tmds(_section(), 0.02, 0.17, 0.08)
    obj = dz.white_noise_objective([1.0, 0.0, 0.0], dz.modal_output(0))
    ok = {"mass_ratio": (0.01, 0.05), "frequency_hz": (0.1, 0.3), "damping_ratio": (0.01, 0.3)}
    with pytest.raises(ValueError, match="mass_budget"):
        dz.tune_tmds(st, obj, bounds=ok, mass_budget=-1.0)
    with pytest.raises(ValueError, match="no feasible design"):
        dz.tune_tmds(st, obj, bounds=ok, mass_budget=0.005)
    with pytest.raises(ValueError, match="damping_ratio"):
        dz.tune_tmds(st, obj, bounds={**ok, "damping_ratio": (0.0, 1.5)}, mass_budget=0.02)
    with pytest.raises(ValueError, match="position"):
        dz.tune_tmds(st, obj, bounds=ok, mass_budget=0.02, optimise_position=True)
    with pytest.raises(ValueError, match="TMDStructure"):
        dz.tune_tmds(_section(), obj, bounds=ok, mass_budget=0.02)
    with pytest.raises(ValueError, match="output"):
        dz.white_noise_variance(st, [1.0, 0.0, 0.0], [1.0, 0.0])


def test_buffeting_objective_with_its_stability_check_is_differentiable():
    # the stability check (still-air modes: eigenvectors, whose derivatives JAX does not provide) is a status,
    # not differentiated; the gradient of σ through the stable system is checked against central differences
    from jaxaero.aero.derivatives import FlatPlateDerivatives
    from jaxaero.aero.static import LinearStaticCoefficients
    from jaxaero.buffeting import BuffetingAerodynamics, DavenportAdmittance, FlutterDerivativeSelfExcited
    from jaxaero.forces.quasi_steady import LinearSteady
    from jaxaero.wind import VonKarmanSpectrum

    st = _section()
    aero = BuffetingAerodynamics(LinearSteady(LinearStaticCoefficients.flat_plate(), B, rho=RHO), B,
                                 DavenportAdmittance(), FlutterDerivativeSelfExcited(FlatPlateDerivatives(), B, RHO))
    obj = dz.buffeting_objective(aero, 40.0, VonKarmanSpectrum((0.10, 0.08, 0.05), (150.0, 50.0, 20.0)),
                                 f=np.geomspace(0.02, 1.2, 200), output=dz.modal_output(1), check_stability=True)
    ts = dz.with_tmds(st, 0.01, 0.2, 0.06, offset=12.0)

    def g(fr):
        return obj(eqx.tree_at(lambda t: t.frequency_hz, ts, jnp.reshape(fr, (1,))))

    h = 1e-5
    fd = (g(0.2 + h) - g(0.2 - h)) / (2 * h)
    assert np.isfinite(float(g(0.2)))
    assert float(jax.grad(g)(0.2)) == pytest.approx(float(fd), rel=1e-5)
