"""The force-model registry: a new model is one file plus one registry line, and then works everywhere.

The new model is the test-only :class:`toy_force_model.ToyTorsion` (tests/toy_force_model.py), registered
here with one ``register`` line.  On an uncoupled (z, θ) section its θ equation is a damped oscillator
with aerodynamic stiffness and damping, so the expected numbers are closed forms (theory):

    I θ̈ + (c_θ − ½ρUB³b) θ̇ + (k_θ − ½ρU²B²a) θ = ½ρUB²m_w w,
    torsional flutter at U_cr = c_θ / (½ρB³b), frequency ω_cr = sqrt((k_θ − ½ρU_cr²B²a)/I),
    free decay θ(t) = θ0 e^{σt} (cos ω_d t − (σ/ω_d) sin ω_d t), σ = −(c_θ − ½ρUB³b)/(2I).

It then runs through ``simulate`` (against the exact free decay), an ensemble (members against
``simulate`` runs of the same wind realisations, and diverging above the analytic U_cr), the CLI
``--model`` flag (``simulate`` and ``flutter --method state-space``) and flutter (U_cr and f_cr
against the closed forms).
"""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from toy_force_model import ToyTorsion

from jaxaero import flutter as fl
from jaxaero._results import RESULTS
from jaxaero.aero.static import LinearStaticCoefficients
from jaxaero.cli import main
from jaxaero.cli.flutter import model_system
from jaxaero.ensemble import run_ensemble
from jaxaero.forces import registry
from jaxaero.forces.base import AbstractLinearForceModel, Kinematics, WindSample
from jaxaero.io import load_case
from jaxaero.simulate import simulate
from jaxaero.structure import section_model
from jaxaero.wind import DavenportCoherence, SpectralRepresentation, SteadyWind, VonKarmanSpectrum

# the section (uncoupled z, θ) and the toy model's coefficients
M, I, F_HZ, ZETA, B, RHO = 100.0, 10.0, (1.0, 2.0), 0.02, 1.0, 1.25
A, BB, CW, MW = 0.5, 0.5, 2.0, 0.1
W_T = 2 * math.pi * F_HZ[1]
C_T, K_T = 2 * ZETA * I * W_T, I * W_T**2  # modal damping and stiffness of θ
U_CR = C_T / (0.5 * RHO * B**3 * BB)  # theory: zero net torsional damping (16.08 m/s)
U_DIV = math.sqrt(K_T / (0.5 * RHO * B**2 * A))  # theory: zero net torsional stiffness (71.1 m/s)
ZERO_STATIC = LinearStaticCoefficients(np.zeros(3), np.zeros(3))  # the toy model ignores them

CASE = f"""\
[case]
source = "test-only: tests/test_registry.py"
[deck]
B = {B}
rho = {RHO}
[structure]
kind = "section"
dofs = "zt"
mass = {M}
inertia = {I}
frequency_hz = [{F_HZ[0]}, {F_HZ[1]}]
damping_ratio = {ZETA}
[aero.static]
kind = "linear"
values = [0.0, 0.0, 0.0]
slopes = [0.0, 0.0, 0.0]
[model]
name = "TOY"
[wind]
U = 10.0
[simulation]
dt = 0.002
duration = 3.0
initial_eta = [0.0, 0.01]
"""


def build_toy(ctx: registry.ModelContext) -> ToyTorsion:
    return ToyTorsion(ctx.B, ctx.rho, A, BB, CW, MW)


@pytest.fixture
def toy():
    registry.register("TOY", build_toy, summary="test-only linear torsion model")  # the one registry line
    yield
    registry.unregister("TOY")


@pytest.fixture
def case_file(tmp_path, toy):
    path = tmp_path / "toy.toml"
    path.write_text(CASE)
    return path


def structure():
    return section_model(M, I, F_HZ, ZETA, dofs="zt")


def toy_model():
    ctx = registry.ModelContext(static_coefficients=ZERO_STATIC, B=B, rho=RHO)
    return registry.build_model("toy", ctx)  # names are case-insensitive


def exact_free_decay(t, U, theta0):
    sigma = -(C_T - 0.5 * RHO * U * B**3 * BB) / (2 * I)
    wd = math.sqrt((K_T - 0.5 * RHO * U**2 * B**2 * A) / I - sigma**2)
    return theta0 * np.exp(sigma * t) * (np.cos(wd * t) - sigma / wd * np.sin(wd * t))


# ------------------------------------------------------------------------------------------------
# The registry itself
# ------------------------------------------------------------------------------------------------


def test_registry_names_errors_and_replacement(toy):
    assert registry.names()[:7] == ("ST", "LST", "QS", "LQS", "LU", "CQS", "MQS")
    assert {"MBM", "CMBM", "TOY"} <= set(registry.names())  # MBM/CMBM are in the catalogue itself
    assert registry.get("toy").name == "TOY" and not registry.get("TOY").per_speed
    with pytest.raises(ValueError, match="already registered"):
        registry.register("Toy", build_toy)
    with pytest.raises(ValueError, match=r"model 'NOPE': unknown; valid: ST, LST, .*TOY"):
        registry.get("NOPE")
    with pytest.raises(ValueError, match="needs.*unknown"):
        registry.register("TOY2", build_toy, needs=("wind_tunnel",))
    with pytest.raises(ValueError, match="callable"):
        registry.register("TOY2", "not a function")
    spec = registry.register("TOY", build_toy, per_speed=True, replace=True)
    assert spec.per_speed and "U" in spec.needs  # per-speed models need a mean speed
    with pytest.raises(ValueError, match="give U > 0"):
        registry.build_model("TOY", registry.ModelContext(static_coefficients=ZERO_STATIC, B=B, rho=RHO))


def test_needs_are_checked_before_building():
    flat_plate = LinearStaticCoefficients(np.zeros(3), np.array([0.0, 2 * np.pi, np.pi / 2]))
    ctx = registry.ModelContext(static_coefficients=flat_plate, B=31.0, where="deck.toml")
    with pytest.raises(ValueError,
                       match=r"deck.toml: model 'LU' needs \[aero.flutter_derivatives\] .* "
                             r"or an explicit \[model.rfa\]"):
        registry.build_model("LU", ctx)
    with pytest.raises(ValueError, match="deck.toml: model 'CQS' needs flutter derivatives"):
        registry.build_model("CQS", ctx)
    assert isinstance(registry.build_model("LQS", ctx), AbstractLinearForceModel)


def test_toy_forces_are_its_state_space_realisation(toy):
    # the AbstractLinearForceModel contract: forces == SectionStateSpace output (exact, linear model),
    # checked by forward-mode derivatives of forces and one random evaluation
    m, U = toy_model(), 13.0
    ss = m.state_space(U)

    def F(q, qd, uvw):
        return m.forces(None, 0.0, Kinematics(q, qd, jnp.zeros(3)), WindSample.frozen(U, *uvw))

    z = jnp.zeros(3)
    K, C, Bw = jax.jacfwd(F, argnums=(0, 1, 2))(z, z, z)
    np.testing.assert_allclose(K, ss.stiffness, rtol=1e-14)
    np.testing.assert_allclose(C, ss.damping, rtol=1e-14)
    np.testing.assert_allclose(Bw, ss.buffeting, rtol=1e-14)
    q, qd, uvw = jnp.array([0.1, -0.2, 0.03]), jnp.array([0.4, 0.5, -0.06]), jnp.array([1.0, 0.5, -2.0])
    np.testing.assert_allclose(F(q, qd, uvw), ss.output(q, qd, z, jnp.zeros((0, 3)), uvw, z), rtol=1e-13)


# ------------------------------------------------------------------------------------------------
# … and the registered model works in simulate, ensembles, flutter and the CLI
# ------------------------------------------------------------------------------------------------


def test_simulate_reproduces_the_exact_free_decay(toy):
    U, theta0, dt = 10.0, 0.01, 0.002
    res = simulate(structure(), toy_model(), SteadyWind(U), dt=dt, n_steps=1500, eta0=jnp.array([0.0, theta0]))
    assert res.status == RESULTS.successful
    t = np.asarray(res.t)
    # RK4 at ω Δt = 0.025: global error ~ ω t (ω Δt)^4 / 120 ≈ 1e-7 of θ0 (theory)
    np.testing.assert_allclose(np.asarray(res.q[:, 0, 2]), exact_free_decay(t, U, theta0), atol=1e-6 * theta0)
    assert np.all(np.asarray(res.q[:, 0, 1]) == 0.0)  # steady wind, uncoupled z: no heave at all


def test_ensemble_members_are_simulate_runs_and_diverge_above_the_analytic_flutter_speed(toy):
    st, model = structure(), toy_model()
    dt, n_steps = 0.02, 1000
    gen = SpectralRepresentation(VonKarmanSpectrum((0.1, 0.08, 0.1), (50.0, 30.0, 20.0)), DavenportCoherence(8.0),
                                 [0.0], dt=dt / 2, n_samples=2 * n_steps + 1, components=("u", "v", "w"))
    keys = jax.random.split(jax.random.key(7), 2)
    U_low, U_high = 0.6 * U_CR, 3.0 * U_CR  # U_high < U_DIV: dynamic (flutter) growth, e^{0.5 t}
    assert U_high < U_DIV
    ens = run_ensemble(st, model, gen, [U_low, U_high], 2, keys=keys, dt=dt, n_steps=n_steps, discard_steps=100,
                       nperseg=256)
    names = ens.status_names()
    assert list(names[0]) == ["successful", "successful"] and list(names[1]) == ["diverged", "diverged"]
    # independent path: simulate the same wind realisations and take the population σ with NumPy
    for i in range(2):
        r = simulate(st, model, gen.sample(keys[i], U_low), dt=dt, n_steps=n_steps)
        q = np.asarray(r.q[100:, 0, :])
        np.testing.assert_allclose(np.asarray(ens.stats.q_std[0, i, 0]), q.std(axis=0), rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(np.asarray(ens.stats.q_max[0, i, 0]), q.max(axis=0), rtol=1e-12)


def test_flutter_of_the_registered_model_is_the_closed_form(toy):
    system = model_system(structure(), toy_model())
    assert isinstance(system, fl.LinearModelSystem)
    r = fl.flutter_speed(system, 40.0)
    assert r.status == RESULTS.successful
    w_cr = math.sqrt((K_T - 0.5 * RHO * U_CR**2 * B**2 * A) / I)
    np.testing.assert_allclose(float(r.U_cr), U_CR, rtol=1e-8)
    np.testing.assert_allclose(float(r.f_cr), w_cr / (2 * math.pi), rtol=1e-8)


def test_cli_model_flag_runs_the_registered_model(case_file, capsys):
    # the case file names the registered model, and --model selects it by name
    case = load_case(case_file)
    assert case.model_name == "TOY" and isinstance(case.force_model(), ToyTorsion)
    assert main(["simulate", str(case_file), "--model", "toy", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["model"] == "TOY" and out["status"] == "successful" and out["n_steps"] == 1500
    t = np.arange(1500) * 0.002
    theta = exact_free_decay(t, 10.0, 0.01)  # theory, sampled as the CLI's run
    assert out["rms"]["theta"] == pytest.approx(np.sqrt(np.mean(theta**2)), rel=1e-5)
    assert out["max"]["theta"] == pytest.approx(0.01, rel=1e-12) and out["max"]["z"] == 0.0
    argv = ["flutter", str(case_file), "--method", "state-space", "--model", "TOY", "--u-max", "40", "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["status"] == "successful" and out["status_code"] == 0
    assert out["U_cr"] == pytest.approx(U_CR, rel=1e-8)
    # above U_cr the free decay grows until the divergence limit: exit code 1 and the status name
    assert main(["simulate", str(case_file), "--U", str(3.0 * U_CR), "--duration", "40", "--dt", "0.01"]) == 1
    captured = capsys.readouterr()
    assert "status: diverged" in captured.out and "run stopped early: diverged" in captured.err


def test_case_file_keys_follow_the_registered_model(tmp_path, toy):
    # the toy model declares no [model] options, so aero_centre is an unknown key for it
    path = tmp_path / "toy.toml"
    path.write_text(CASE.replace('name = "TOY"', 'name = "TOY"\naero_centre = [0.0, 0.25, 0.0]'))
    with pytest.raises(ValueError,
                       match=r"toy.toml: \[model\] TOY: aero_centre = .*unknown option of the TOY model "
                             r"\(its options: none\)"):
        load_case(path)


def test_per_speed_models_are_built_for_the_speed_of_the_run(case_file):
    case = load_case(case_file)  # loaded while TOY is an ordinary model (per-speed ones are run-time choices)
    seen = []
    registry.register("TOY", lambda ctx: seen.append(ctx.U) or build_toy(ctx), per_speed=True, replace=True)
    assert isinstance(case.force_model("TOY", U=12.0), ToyTorsion) and seen == [12.0]
    res = case.run(model="TOY", U=7.0, duration=0.02)
    assert seen == [12.0, 7.0] and res.status == RESULTS.successful
    with pytest.raises(ValueError, match="toy.toml: model 'TOY' is built for one mean speed: give U > 0"):
        case.force_model("TOY", U=0.0)
