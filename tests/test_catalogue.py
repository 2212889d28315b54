"""The force-model catalogue (issue #25): every model from a case file, option schemas, ``--set``,
``jaxaero models``, ``save_case`` / ``cases export`` round trips, and the seeds' cases running the seeds'
models.

References used below:
* the toy model's closed-form torsional flutter speed U_cr = c_θ / (½ρB³b) (tests/toy_force_model.py);
* the D10 notebook's own computation of the amplitude-driven jump (``diana2010_demonstration`` + a vmapped
  ``simulate``, committed number: θ RMS ratio 12.4 between the 1° and 0.5° gusts, D10 Figs. 9 and 21 ≈ 10×);
* bitwise equality of model pytree leaves after a save/load round trip (floats written by ``repr``).
"""

from __future__ import annotations

import json
import math
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from toy_force_model import ToyTorsion

from jaxaero import flutter as fl
from jaxaero._results import RESULTS
from jaxaero.cli import main
from jaxaero.cli.flutter import model_system
from jaxaero.forces import registry
from jaxaero.forces.base import AbstractLinearForceModel
from jaxaero.forces.hysteresis import diana2010_demonstration
from jaxaero.io import list_cases, load_case, read_result_csv, save_case
from jaxaero.simulate import simulate
from jaxaero.wind import HarmonicWind

EMBEDDED = [name for name, _ in list_cases()]


def leaves_equal(a, b) -> bool:
    la, lb = jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)
    same_structure = jax.tree_util.tree_structure(a) == jax.tree_util.tree_structure(b)
    return same_structure and len(la) == len(lb) and all(
        np.array_equal(np.asarray(x), np.asarray(y)) for x, y in zip(la, lb))


# ------------------------------------------------------------------------------------------------
# A case with every kind of data, so that every catalogue model can be built from it
# ------------------------------------------------------------------------------------------------

ALL_DATA = """\
[case]
name = "all-data"
source = "test-only: tests/test_catalogue.py (a section with every kind of aerodynamic data)"
[deck]
B = 20.0
rho = 1.25
alpha0_deg = 1.0
[structure]
kind = "section"
dofs = "yzt"
mass = [8000.0, 8000.0]
inertia = 4.0e5
frequency_hz = [0.15, 0.20, 0.50]
damping_ratio = 0.01
[aero.static]
kind = "polynomial"
CD = [0.08, 0.0, 1.0]
CL = [0.1, 4.0, -5.0]
CM = [0.02, 0.9, -2.0]
[aero.flutter_derivatives]
kind = "flat-plate"
[aero.skew]
kind = "points"
file = "skew.csv"
[model]
name = "QS"
[wind]
kind = "turbulent"
U = 15.0
intensity = [0.1, 0.08, 0.05]
length_scale = [100.0, 30.0, 10.0]
dt = 0.1
duration = 80.0
f_max = 2.0
seed = 1
[simulation]
dt = 0.05
duration = 2.0
"""

#: options each model gets in the test case (the required ones, and some given to exercise the schema)
OPTIONS = {
    "SUM": "self_excited = {name = \"RHEO\"}\nbuffeting = {name = \"LST\"}",
    "DIANA": "psi_threshold = 0.05\nelement_damping = [0.0, 0.0, 0.5]\nmode = \"smooth\"",
    "LU": "n_lags = 2",
    "SKEW-3D": "beta_rad = 0.5",
    "BS": "vstar = 12.0",
}


@pytest.fixture(scope="module")
def all_data_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("all-data")
    shutil.copyfile(load_case("costa2022-skew").path.parent / "costa2022-skew-coefficients.csv", d / "skew.csv")
    return d


def case_with(directory, name, extra=None):
    text = ALL_DATA.replace('[model]\nname = "QS"', f'[model]\nname = "{name}"\n' + (extra or OPTIONS.get(name, "")))
    path = directory / f"{name.lower()}.toml"
    path.write_text(text)
    return load_case(path)


def test_every_model_is_in_the_catalogue_with_documented_options():
    expected = {"ST", "LST", "QS", "LQS", "LU", "CQS", "MQS", "MBM", "CMBM", "DIANA", "RHEO", "BS", "HNL",
                "SKEW-2D", "SKEW-2D1D", "SKEW-COSINE", "SKEW-3D", "SUM"}
    assert expected <= set(registry.names())
    for name in registry.names():
        spec = registry.get(name)
        assert spec.summary and spec.reference, name
        for o in spec.options:
            assert o.unit and o.doc, (name, o.name)
        assert registry.describe(name).startswith(name)
    # option names are the model's own field names (fits and --set address them alike)
    diana = registry.get("DIANA")
    from jaxaero.forces.hysteresis import DianaHysteresis

    fields = set(DianaHysteresis.__dataclass_fields__)
    assert set(diana.option_names) <= fields


@pytest.mark.parametrize("name", sorted(set(registry.names())))
def test_each_model_builds_from_a_case_file_and_round_trips_bitwise(all_data_dir, tmp_path, name):
    case = case_with(all_data_dir, name)
    model = case.force_model(U=15.0)
    saved = save_case(case, tmp_path / "out")
    again = load_case(saved)
    assert again.model_name == name
    assert leaves_equal(model, again.force_model(U=15.0))


@pytest.mark.parametrize("name", ["DIANA", "SKEW-3D", "BS", "SUM", "RHEO"])
def test_new_models_run_in_simulate_from_a_case_file(all_data_dir, name):
    case = case_with(all_data_dir, name)
    # from a displaced deck, so that a self-excited-only model (RHEO) acts too
    res = case.run(duration=40 * case.simulation.dt, eta0=np.array([0.01, 0.01, 0.001]))
    assert res.status == RESULTS.successful, name
    assert np.all(np.isfinite(np.asarray(res.q)))
    assert float(np.max(np.abs(np.asarray(res.forces)))) > 0.0  # the model acted on the deck


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(set(registry.names())))
def test_each_model_runs_in_simulate_an_ensemble_and_flutter(all_data_dir, name):
    from jaxaero.ensemble import run_ensemble
    from jaxaero.wind import DavenportCoherence, SpectralRepresentation, VonKarmanSpectrum

    case = case_with(all_data_dir, name)
    res = case.run(duration=40 * case.simulation.dt)
    assert res.status == RESULTS.successful
    model = case.force_model(U=15.0)
    # a record of 70 s: the ensemble's statistics need ≥ 10 periods of the lowest mode (0.15 Hz)
    gen = SpectralRepresentation(VonKarmanSpectrum((0.1, 0.08, 0.05), (100.0, 30.0, 10.0)), DavenportCoherence(8.0),
                                 [0.0], dt=0.1, n_samples=705, f_max=2.0)
    ens = run_ensemble(case.structure, model, gen, [15.0], 2, dt=0.1, n_steps=704, nperseg=64)
    assert np.asarray(ens.stats.status == RESULTS.successful).all()
    assert np.all(np.isfinite(np.asarray(ens.stats.q_std)))
    if name in ("BS", "HNL"):
        return  # band-split models carry a wind record: no frozen-wind tangent (flutter of their LF/HF parts)
    linear = isinstance(model, AbstractLinearForceModel)
    systems = [model_system(case.structure, model)] + ([] if linear else [model_system(case.structure, model,
                                                                                        "equilibrium")])
    assert isinstance(systems[0], fl.LinearModelSystem if linear else fl.QuasiSteadySystem)
    for system in systems:
        eig = np.linalg.eigvals(np.asarray(system.state_matrix(10.0)))
        assert np.all(np.isfinite(eig))


def test_flutter_cli_tangent_at_the_equilibrium_is_the_library_tangent_system(capsys):
    # the CLI's --tangent equilibrium is TangentSystem (same program, same number)
    case = load_case("diana2010-section")
    ref = float(fl.flutter_speed(fl.TangentSystem(case.structure, case.force_model()), 150.0).U_cr)
    assert main(["flutter", "diana2010-section", "--tangent", "equilibrium", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["model"] == "DIANA" and out["U_cr"] == pytest.approx(ref, rel=1e-9)


def test_tangent_system_of_a_linear_model_is_its_own_realisation(all_data_dir):
    # invariant: the tangent of a linear model at any equilibrium is the model itself
    case = case_with(all_data_dir, "LQS")
    m = case.force_model()
    a = np.asarray(fl.TangentSystem(case.structure, m).state_matrix(20.0))
    b = np.asarray(fl.QuasiSteadySystem(case.structure, m).state_matrix(20.0))
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)


# ------------------------------------------------------------------------------------------------
# Schema errors and --set
# ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("extra, parts", [
    ("psi_treshold = 0.1", ["[model] DIANA", "psi_treshold", "unknown option", "did you mean 'psi_threshold'"]),
    ("beta = [1.0, 2.0]", ["[model] DIANA", "beta", "expected shape (3, 7)"]),
    ("mode = \"smoth\"", ["[model] DIANA", "mode", "'sharp', 'smooth'", "did you mean 'smooth'"]),
    ("sharpness = -1.0", ["[model] DIANA", "sharpness", "must be >="]),
    ("psi_threshold = nan", ["[model] DIANA", "psi_threshold", "must be finite"]),
])
def test_bad_options_name_the_model_option_and_value(all_data_dir, extra, parts):
    with pytest.raises(ValueError) as e:
        case_with(all_data_dir, "DIANA", extra)
    for p in parts:
        assert p in str(e.value), (p, str(e.value))


def test_missing_data_names_the_section(tmp_path, all_data_dir):
    text = ALL_DATA.replace('[aero.skew]\nkind = "points"\nfile = "skew.csv"\n', "").replace(
        'name = "QS"', 'name = "SKEW-3D"')
    (tmp_path / "a.toml").write_text(text)
    with pytest.raises(ValueError, match=r"SKEW-3D model needs skew-wind coefficient surfaces: add an \[aero.skew\]"):
        load_case(tmp_path / "a.toml")
    text = ALL_DATA.replace('kind = "turbulent"', 'kind = "steady"').replace('name = "QS"', 'name = "BS"')
    text = text.split("intensity = [0.1")[0] + "[simulation]" + text.split("[simulation]")[1]
    (all_data_dir / "b.toml").write_text(text)
    with pytest.raises(ValueError, match=r"the BS model splits a wind record into bands: give \[wind\] kind"):
        load_case(all_data_dir / "b.toml")
    with pytest.raises(ValueError, match=r"\[model.self_excited\] name = None"):
        case_with(all_data_dir, "SUM", 'self_excited = {n = "MQS"}\nbuffeting = {name = "LST"}')


def test_set_overrides_are_validated_like_the_file():
    c = load_case("diana2010-section", ["model.psi_threshold=0.09", "model.mode=smooth"])
    assert float(c.force_model().psi_threshold) == 0.09 and c.force_model().mode == "smooth"
    with pytest.raises(ValueError, match="did you mean 'psi_threshold'"):
        load_case("diana2010-section", ["model.psi_treshold=0.09"])
    with pytest.raises(ValueError, match="expected SECTION.KEY=VALUE"):
        load_case("diana2010-section", ["psi_threshold"])
    # switching the model drops the file model's options and takes the [models.NAME] ones
    q = load_case("diana2010-section", ["model.name=QS"])
    assert q.model_name == "QS" and np.array_equal(np.asarray(q.force_model().aero_centre), [0.0, 0.5, 0.0])


def test_explicit_rfa_gives_the_lu_model_of_that_rfa(all_data_dir):
    from jaxaero.aero.rational import flat_plate_jones

    rfa = flat_plate_jones()
    table = f"rfa = {{d = {np.asarray(rfa.d).tolist()}, A = {np.asarray(rfa.A).tolist()}}}"
    lu = case_with(all_data_dir, "LU", table).force_model()
    np.testing.assert_array_equal(np.asarray(lu.rfa.A), np.asarray(rfa.A))  # exactly the matrices given
    with pytest.raises(ValueError, match=r"\[model.rfa\] d: required key missing"):  # at load
        case_with(all_data_dir, "LU", "rfa = {A = [[[0.0]]]}")


# ------------------------------------------------------------------------------------------------
# A new model: one file (tests/toy_force_model.py) plus one register line, with two options
# ------------------------------------------------------------------------------------------------

TOY_CASE = """\
[case]
source = "test-only: tests/test_catalogue.py"
[deck]
B = 1.0
rho = 1.25
[structure]
kind = "section"
dofs = "zt"
mass = 100.0
inertia = 10.0
frequency_hz = [1.0, 2.0]
damping_ratio = 0.02
[aero.static]
kind = "linear"
values = [0.0, 0.0, 0.0]
slopes = [0.0, 0.0, 0.0]
[model]
name = "TOY2"
b = 0.5
[wind]
U = 10.0
[simulation]
dt = 0.002
duration = 0.1
"""


@pytest.fixture
def toy2():
    opts = (registry.Option("a", "-", (), 0.5, (None, None), "torsional aerodynamic stiffness coefficient"),
            registry.Option("b", "-", (), REQUIRED, (0.0, None), "torsional aerodynamic damping coefficient"))
    registry.register("TOY2", lambda ctx: ToyTorsion(ctx.B, ctx.rho, ctx.options["a"], ctx.options["b"], 2.0, 0.1),
                      summary="test-only torsion model with two options", reference="tests/toy_force_model.py",
                      options=opts)  # the one line (split for width)
    yield
    registry.unregister("TOY2")


REQUIRED = registry.REQUIRED


def test_a_registered_toy_model_works_from_file_set_models_and_save_case(tmp_path, toy2, capsys):
    path = tmp_path / "toy.toml"
    path.write_text(TOY_CASE)
    # closed form: U_cr = c_θ / (½ρB³b), c_θ = 2ζ I ω_θ  (tests/toy_force_model.py)
    c_t = 2 * 0.02 * 10.0 * 2 * math.pi * 2.0
    for b in (0.5, 0.25):
        assert main(["flutter", str(path), "--method", "state-space", "--u-max", "40", "--set", f"model.b={b}",
                     "--json"]) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["model"] == "TOY2"
        assert out["U_cr"] == pytest.approx(c_t / (0.5 * 1.25 * b), rel=1e-6)
    assert main(["models", "toy2"]) == 0
    text = capsys.readouterr().out
    assert "TOY2" in text and "b [-]" in text and "required" in text
    assert main(["simulate", str(path), "--set", "model.b=-1"]) == 2
    assert "[model] TOY2: b = -1: must be >= 0.0" in capsys.readouterr().err
    case = load_case(path).with_model(b=0.3)
    again = load_case(save_case(case, tmp_path / "saved"))
    assert again.model_options["b"] == 0.3 and leaves_equal(case.force_model(), again.force_model())


# ------------------------------------------------------------------------------------------------
# Round trips of the embedded cases, cases export, and the seeds' models from the CLI
# ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", EMBEDDED)
def test_embedded_cases_round_trip_bitwise(tmp_path, name):
    case = load_case(name)
    again = load_case(save_case(case, tmp_path))
    assert again.model_name == case.model_name
    assert leaves_equal(case.structure, again.structure)
    assert leaves_equal(case.static_coefficients, again.static_coefficients)
    assert leaves_equal(case.flutter_derivatives, again.flutter_derivatives)
    if registry.get(case.model_name).build_on_load:  # models that fit or draw something: in the CLI test
        assert leaves_equal(case.force_model(), again.force_model())


def test_cases_export_gives_the_same_cli_numbers(tmp_path, capsys):
    assert main(["cases", "export", "iabse-1.1a", str(tmp_path)]) == 0
    capsys.readouterr()
    outs = []
    for where in ("iabse-1.1a", str(tmp_path / "iabse-1.1a.toml")):
        assert main(["flutter", where, "--json"]) == 0
        d = json.loads(capsys.readouterr().out)
        outs.append(d)
    assert outs[0] == outs[1]  # every number, bit for bit
    assert main(["cases", "export", "iabse-1.1a", str(tmp_path)]) == 2  # no silent overwrite
    assert "exists" in capsys.readouterr().err


def test_d10_jump_from_the_cli_equals_the_notebook(tmp_path, capsys):
    # the notebook's computation (notebooks/diana2010_hysteresis.ipynb): demonstration model, vmapped runs
    case = load_case("diana2010-section")
    demo, eta_s = diana2010_demonstration(case)
    assert leaves_equal(demo, case.force_model())  # the case's [model] IS the notebook's model
    np.testing.assert_array_equal(np.asarray(eta_s), np.asarray(case.simulation.initial_eta))
    S = case.structure
    run = jax.vmap(lambda ang: simulate(S, demo, HarmonicWind.vertical_gust(7.0, ang, 0.7), dt=0.01,
                                        n_steps=6000, eta0=eta_s, save_every=5))
    th = np.degrees(np.asarray(run(jnp.array([0.5, 1.0])).q[:, -600:, 0, 2]))
    ratio_notebook = th[1].std() / th[0].std()
    # the CLI: the embedded case at both gust amplitudes
    rms = []
    for ang in ("0.5", "1.0"):
        csv = tmp_path / f"run{ang}.csv"
        assert main(["simulate", "diana2010-section", "--set", f"wind.w_angle_deg={ang}", "--out", str(csv),
                     "--json"]) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["model"] == "DIANA"
        theta = read_result_csv(csv)["theta"]  # rad
        rms.append(np.degrees(theta[-600:]).std())
    ratio_cli = rms[1] / rms[0]
    assert ratio_cli == pytest.approx(ratio_notebook, rel=1e-9)
    assert ratio_cli == pytest.approx(12.4, abs=0.05)  # the notebook's committed number (12.4)
    assert 5.0 < ratio_cli < 20.0  # D10 Figs. 9 and 21: about 10×


# ------------------------------------------------------------------------------------------------
# Coming from wawi
# ------------------------------------------------------------------------------------------------


class _Trap:  # a pickle that leaves a marker file if anything ever unpickles it
    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def test_import_wawi_folder_gives_the_same_structure_and_never_unpickles(tmp_path, capsys):
    import pickle

    # a wawi folder in its own layout: the IABSE 1.1c section as the wawi tests write it (two nodes 1 m apart,
    # modes y, z, r_x; modal masses m and stiffnesses k; drag normalised by the depth D)
    src = tmp_path / "wawi_model"
    src.mkdir()
    m, k = [22740.0, 22740.0, 2.47e6], [2427.4868409376295, 8977.39216323088, 7536093.564553846]
    phi = np.zeros((12, 3))
    for node in range(2):
        phi[6 * node + 1, 0] = phi[6 * node + 2, 1] = phi[6 * node + 3, 2] = 1.0
    (src / "modal.json").write_text(json.dumps({"local": False, "phi": {"full": phi.tolist()}, "m": m, "k": k,
                                                "c": [0.0, 0.0, 0.0]}))
    (src / "element.json").write_text(json.dumps({"element_matrix": [[1, 1, 2]],
                                                  "node_matrix": [[1, 0.0, 0.0, 0.0], [2, 1.0, 0.0, 0.0]]}))
    (src / "aero_sections.json").write_text(json.dumps({"girder0": {
        "B": 31, "D": 4, "Cd": 0.59675, "dCd": 2.0925, "Cl": 0.067, "dCl": 4.37, "Cm": 0.028, "dCm": 1.17,
        "elements": [1]}}))
    marker = tmp_path / "UNPICKLED"
    (src / "AD_funs.pkl").write_bytes(pickle.dumps(_Trap(marker)))
    out = tmp_path / "case"
    assert main(["import-wawi", str(src), str(out), "--name", "iabse11c"]) == 0
    assert "wrote" in capsys.readouterr().out
    assert not marker.exists()  # the pickle was never loaded
    text = (out / "iabse11c.toml").read_text()
    assert "NOT loaded" in text and "AD_funs.pkl" in text
    case = load_case(out / "iabse11c.toml")
    # f = √(k/m)/2π (exact) — 0.0520, 0.1000, 0.2778 Hz, the IABSE 1.1 frequencies
    np.testing.assert_allclose(np.asarray(case.structure.natural_frequencies_hz()),
                               np.sqrt(np.array(k) / np.array(m)) / (2 * np.pi), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(case.structure.natural_frequencies_hz())[1:], [0.1, 0.278], rtol=2e-3)
    np.testing.assert_array_equal(np.asarray(case.structure.modal_mass), m)
    q = np.asarray(case.structure.node_displacements(jnp.array([0.0, 0.0, 1.0])))
    np.testing.assert_array_equal(q, [[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])  # r_x → θ on both deck nodes
    # drag re-normalised to B: C_D = Cd·D/B = 0.077 (IABSE 1.1c's drag coefficient on B)
    C = np.asarray(case.static_coefficients(jnp.asarray(0.0)))
    np.testing.assert_allclose(C, [0.59675 * 4 / 31, 0.067, 0.028], rtol=1e-12)
    assert case.model_name == "LQS"
    assert main(["import-wawi", str(tmp_path / "nope"), str(out)]) == 2
    assert "not a folder" in capsys.readouterr().err


def test_skew_surfaces_from_polynomial_coefficients_equal_the_fit_from_points(all_data_dir, tmp_path):
    # the surfaces fitted on load from the points, written as coefficient matrices, give the same model exactly
    case = case_with(all_data_dir, "SKEW-3D")
    polys = case.skew_coefficients.polynomials
    names = ("Cx", "Cy", "Cz", "Crx", "Cry", "Crz")
    block = "[aero.skew]\nkind = \"polynomial\"\n[aero.skew.coefficients]\n" + "".join(
        f"{n} = {np.asarray(p.coefficients).tolist()!r}\n" for n, p in zip(names, polys))
    text = ALL_DATA.replace('[aero.skew]\nkind = "points"\nfile = "skew.csv"\n', block).replace(
        'name = "QS"', 'name = "SKEW-3D"\nbeta_rad = 0.5')
    (tmp_path / "poly.toml").write_text(text)
    again = load_case(tmp_path / "poly.toml")
    assert leaves_equal(case.force_model(), again.force_model())
    with pytest.raises(ValueError, match=r"\[aero.skew.coefficients\] Crz: missing"):
        (tmp_path / "bad.toml").write_text(text.replace("Crz = ", "Crq = "))
        load_case(tmp_path / "bad.toml")


def test_with_mode_equals_the_case_file_option():
    # DianaHysteresis.with_mode rebuilds the model (mode is static): the same leaves as mode set in the file
    sharp = load_case("diana2010-section").force_model()
    smooth = load_case("diana2010-section", ["model.mode=smooth", "model.sharpness=20.0"]).force_model()
    assert smooth.mode == "smooth" and leaves_equal(sharp.with_mode("smooth", 20.0), smooth)
    assert leaves_equal(smooth.with_mode("sharp", 10.0), sharp)
