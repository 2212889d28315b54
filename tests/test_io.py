"""Case files (TOML + CSV): embedded cases against docs/reference-values.md, path loading, validation messages,
result CSV round trip."""

import math
import pathlib
import shutil

import jax.numpy as jnp
import numpy as np
import pytest

from jaxaero._results import RESULTS
from jaxaero.aero.derivatives import FlatPlateDerivatives, TabulatedFlutterDerivatives
from jaxaero.aero.static import LinearStaticCoefficients, TabulatedStaticCoefficients
from jaxaero.io import (
    list_cases,
    load_case,
    read_result_csv,
    result_summary,
    write_result_csv,
)
from jaxaero.structure import ModalStructure
from jaxaero.wind import HarmonicWind, TimeSeriesWind

DATA = pathlib.Path(__file__).parent / "data"
EMBEDDED = ["costa2022-skew", "diana2010-section", "diana2013-fullscale", "iabse-1.1a", "kavrakov2017-cantilever",
            "span-girder-demo",
            "tacoma-mataich2025"]


# ------------------------------------------------------------------------------------------------
# Embedded cases
# ------------------------------------------------------------------------------------------------


def test_list_cases_names_and_descriptions():
    cases = dict(list_cases())
    assert sorted(cases) == EMBEDDED
    assert all(len(d) > 20 for d in cases.values())


@pytest.mark.parametrize("name", EMBEDDED)
def test_embedded_case_loads_cites_source_and_runs(name):
    case = load_case(name)
    assert case.name == name  # invariant: [case] name equals the file stem
    assert len(case.source) > 20
    res = case.run(duration=200 * case.simulation.dt)  # 200 steps
    assert res.status == RESULTS.successful
    assert res.t.shape[0] == 200 // case.simulation.save_every
    assert np.all(np.isfinite(np.asarray(res.q)))


def test_iabse_structure_matches_reference():
    # docs/reference-values.md#iabse-1-1a: B = 31 m, rho = 1.22, m = 22740 kg/m, I = 2.47e6 kg m^2/m,
    # f = 0.100 / 0.278 Hz by eigen-analysis, zeta 0.3 %, C_L' = 2 pi, C_M' = pi/2, Theodorsen FDs.
    c = load_case("iabse-1.1a")
    assert (c.B, c.rho, c.alpha0) == (31.0, 1.22, 0.0)
    np.testing.assert_allclose(c.structure.natural_frequencies_hz(), [0.100, 0.278], rtol=1e-12)
    np.testing.assert_allclose(np.diag(c.structure.mass_matrix()), [22740.0, 2.47e6], rtol=1e-15)
    np.testing.assert_allclose(c.structure.damping_ratio, [0.003, 0.003])
    assert isinstance(c.static_coefficients, LinearStaticCoefficients)
    np.testing.assert_allclose(c.static_coefficients.derivative(0.0), [0.0, 2 * np.pi, np.pi / 2], rtol=1e-15)
    np.testing.assert_allclose(c.static_coefficients(0.0), [0.0, 0.0, 0.0])
    assert isinstance(c.flutter_derivatives, FlatPlateDerivatives)
    assert c.model_name == "LQS" and c.aero_centre == (0.0, 0.25, 0.0)


def test_diana2010_modal_data_match_table_1():
    c = load_case("diana2010-section")
    s = c.structure
    assert isinstance(s, ModalStructure)
    np.testing.assert_allclose(s.modal_mass, [68.0, 8.3, 68.0])
    np.testing.assert_allclose(s.natural_frequencies_hz(), [0.74, 0.99, 1.09], rtol=1e-12)
    np.testing.assert_allclose(s.damping_ratio, [0.0023, 0.0030, 0.0094])
    # mode shapes [y, z, theta] per mode (Table 1), stored as (nodes, 3, modes)
    np.testing.assert_allclose(s.mode_shapes[0].T, [[1, -0.15, 0.38], [0.025, 0.005, 1], [0, 1, 0.15]])
    np.testing.assert_allclose(s.weights, [2.91])
    assert c.B == 1.0 and math.isclose(c.alpha0, math.radians(3.5))
    # gust: w = U tan(0.5 deg) at 0.7 Hz (D10: "w/V = 0.5 deg"), the amplitude scales with U
    w = c.wind()
    assert isinstance(w, HarmonicWind)
    np.testing.assert_allclose(w.frequency_hz, [0.7])
    np.testing.assert_allclose(w.w_amplitude, [7.0 * math.tan(math.radians(0.5))], rtol=1e-14)
    np.testing.assert_allclose(c.wind(U=10.0).w_amplitude, [10.0 * math.tan(math.radians(0.5))], rtol=1e-14)
    # Fig. 5 shape (invariants of the qualitative table): C_D minimum at 1 deg, C_L maximum at 9 deg,
    # C_M > 0 at 0 deg with its maximum at 6 deg
    tab = c.static_coefficients
    assert isinstance(tab, TabulatedStaticCoefficients)
    a = np.rad2deg(np.asarray(tab.alpha))
    v = np.asarray(tab.values)
    assert a[np.argmin(v[:, 0])] == pytest.approx(1.0)
    assert a[np.argmax(v[:, 1])] == pytest.approx(9.0)
    assert a[np.argmax(v[:, 2])] == pytest.approx(6.0) and float(tab(0.0)[2]) > 0
    assert (a[0], a[-1]) == pytest.approx((-10.0, 12.0))


def test_kavrakov_diana2013_tacoma_structures():
    k = load_case("kavrakov2017-cantilever")  # K17: 28.71 t/m, 2992 t m^2/m, 0.401/0.444/0.913 Hz, 1 %
    assert k.B == 33.15
    np.testing.assert_allclose(k.structure.modal_mass, [28710.0, 28710.0, 2.992e6])
    np.testing.assert_allclose(k.structure.natural_frequencies_hz(), [0.401, 0.444, 0.913], rtol=1e-12)
    np.testing.assert_allclose(k.structure.damping_ratio, 0.01)
    # K17 Fig. 4 shape: the moment slope vanishes near +6 deg (small against the slope at 0 deg)
    dcm = k.static_coefficients.derivative(jnp.deg2rad(jnp.array([0.0, 6.0])))[:, 2]
    assert abs(float(dcm[1])) < 0.05 * abs(float(dcm[0]))

    d = load_case("diana2013-fullscale")  # D13 Table 7
    np.testing.assert_allclose(d.structure.modal_mass, [6.7e3, 6.7e3, 4.7e6])
    np.testing.assert_allclose(d.structure.natural_frequencies_hz(), [0.0927, 0.1977, 0.2418], rtol=1e-12)
    assert d.B == 60.4 and d.U == 60.0

    t = load_case("tacoma-mataich2025")  # M25 Table 1/2
    m = 5350.0 + 408.0
    np.testing.assert_allclose(t.structure.modal_mass, [m, m * (0.4 * 12.3) ** 2], rtol=1e-6)
    np.testing.assert_allclose(t.structure.natural_frequencies_hz(), [0.2684, 0.5873], rtol=1e-12)
    np.testing.assert_allclose(t.static_coefficients(0.0), [1.0, 0.1, 0.02])
    np.testing.assert_allclose(t.static_coefficients.derivative(0.0), [0.0, 3.0, 1.12])


def test_iabse_default_run_is_below_lqs_flutter_and_decays():
    # Invariant: the case's default speed (20 m/s) lies below the LQS flutter speed (all eigenvalues of the
    # linearised system in the left half-plane), so the free decay from initial_eta shrinks.
    from jaxaero.forces.base import linearise

    c = load_case("iabse-1.1a")
    lin = linearise(c.force_model(), c.U)
    Phi = c.structure.mode_shapes[0]
    A = c.structure.state_matrix(Phi.T @ lin.stiffness @ Phi, Phi.T @ lin.damping @ Phi)
    assert np.max(np.linalg.eigvals(np.asarray(A)).real) < 0
    res = c.run(duration=20.0)  # 400 steps, as in the CLI test (one compilation)
    z = np.abs(np.asarray(res.q[:, 0, 1]))
    assert z[0] == pytest.approx(0.1) and z[-100:].max() < 0.8 * z[0]


# ------------------------------------------------------------------------------------------------
# Loading by path (tests/data)
# ------------------------------------------------------------------------------------------------


def test_user_case_by_path_resolves_csv_relative_to_toml(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # relative CSV paths must not depend on the working directory
    c = load_case(DATA / "example-deck.toml")
    assert c.name == "example-deck" and c.B == 20.0 and c.rho == 1.25
    assert math.isclose(c.alpha0, math.radians(1.0))
    # span model: trapezoid strip weights of x = 0, 25, ..., 100 m; modes sin(pi x / L)
    np.testing.assert_allclose(c.structure.weights, [12.5, 25, 25, 25, 12.5])
    x = np.linspace(0, 100, 5)
    np.testing.assert_allclose(c.structure.mode_shapes[:, 1, 0], np.sin(np.pi * x / 100), atol=1e-15)
    np.testing.assert_allclose(c.structure.mode_shapes[:, 2, 1], np.sin(np.pi * x / 100), atol=1e-15)
    # static table: exact cubics, reproduced exactly by the not-a-knot spline between knots (theory)
    a = jnp.deg2rad(jnp.array([-9.3, -1.0, 0.7, 5.5]))
    expected = np.stack([0.1 + 0.5 * a**2, 0.05 + 4 * a - 2 * a**3, 0.01 + a + 0.3 * a**2], axis=-1)
    np.testing.assert_allclose(c.static_coefficients(a), expected, rtol=1e-12, atol=1e-14)
    # flutter derivatives: Simiu-Scanlan flat-plate table converted exactly to scanlan-up on read
    fd = c.flutter_derivatives
    assert isinstance(fd, TabulatedFlutterDerivatives)
    np.testing.assert_allclose(fd(fd.K), FlatPlateDerivatives()(fd.K), rtol=1e-12, atol=1e-12)
    # time series wind: samples reproduced at t_k, dt from the t column
    w = c.wind()
    assert isinstance(w, TimeSeriesWind) and w.dt == pytest.approx(0.1)
    tk = 2.3
    assert float(w.evaluate(tk).w) == pytest.approx(0.5 * np.sin(2 * np.pi * 0.2 * tk), abs=1e-12)
    res = c.run(duration=1.0)
    assert res.status == RESULTS.successful and res.t.shape[0] == 10  # 1 s / 0.05 s, save_every = 2


def test_load_case_by_string_path_and_unknown_name():
    assert load_case(str(DATA / "example-deck.toml")).name == "example-deck"
    with pytest.raises(ValueError, match="unknown case 'no-such-case'"):
        load_case("no-such-case")
    with pytest.raises(ValueError, match="missing.toml"):
        load_case("somewhere/missing.toml")


def test_result_csv_round_trip(tmp_path):
    c = load_case("iabse-1.1a")
    res = c.run(duration=10.0)
    path = tmp_path / "r.csv"
    write_result_csv(path, res, comment="test")
    cols = read_result_csv(path)
    assert list(cols) == ["t", "eta_1", "eta_2", "y", "z", "theta", "D", "L", "M"]
    np.testing.assert_array_equal(cols["t"], np.asarray(res.t))
    np.testing.assert_array_equal(cols["theta"], np.asarray(res.q[:, 0, 2]))
    np.testing.assert_array_equal(cols["L"], np.asarray(res.forces[:, 0, 1]))
    s = result_summary(res)
    assert (s["status"], s["status_code"], s["status_message"]) == ("successful", 0, "success")
    assert s["rms"]["z"] == pytest.approx(np.sqrt(np.mean(cols["z"] ** 2)), rel=1e-14)
    assert s["max"]["theta"] == pytest.approx(np.max(np.abs(cols["theta"])), rel=1e-14)


# ------------------------------------------------------------------------------------------------
# Validation: every error names the file, the field and the value
# ------------------------------------------------------------------------------------------------

BASE = """\
[case]
name = "bad"
source = "test"

[deck]
B = 31.0
rho = 1.22

[structure]
kind = "section"
dofs = "zt"
mass = 22740.0
inertia = 2.47e6
frequency_hz = [0.1, 0.278]
damping_ratio = 0.003

[aero.static]
kind = "table"
file = "static.csv"

[aero.flutter_derivatives]
kind = "table"
file = "fd.csv"
convention = "simiu-scanlan"

[model]
name = "QS"

[wind]
U = 10.0

[simulation]
dt = 0.05
duration = 1.0
"""


def _write_case(tmp_path, text=BASE, static=None, fd=None):
    shutil.copy(DATA / "example-static.csv", tmp_path / "static.csv")
    shutil.copy(DATA / "example-fd.csv", tmp_path / "fd.csv")
    if static is not None:
        (tmp_path / "static.csv").write_text(static)
    if fd is not None:
        (tmp_path / "fd.csv").write_text(fd)
    path = tmp_path / "deck.toml"
    path.write_text(text)
    return path


def _error(tmp_path, **kw):
    with pytest.raises(ValueError) as info:
        load_case(_write_case(tmp_path, **kw))
    return str(info.value)


def test_base_case_is_valid(tmp_path):
    c = load_case(_write_case(tmp_path))
    assert c.name == "bad" and c.structure.n_modes == 2


def _assert_names(msg, *parts):
    for p in parts:
        assert p in msg, f"{p!r} not in message: {msg}"


@pytest.mark.parametrize(
    "old, new, parts",
    [
        ("B = 31.0\n", "", ["deck.toml", "[deck] B", "missing"]),  # missing required field
        ('source = "test"\n', "", ["deck.toml", "[case] source", "missing"]),
        ("B = 31.0", 'B = "31"', ["deck.toml", "[deck] B", "'31'", "number"]),  # wrong type
        ('kind = "section"', 'kind = "sectoin"',
         ["deck.toml", "[structure] kind", "'sectoin'", "'section'", "'modal'"]),
        ('kind = "table"\nfile = "static.csv"', 'kind = "spline"\nfile = "static.csv"',
         ["deck.toml", "[aero.static] kind", "'spline'", "'polynomial'"]),
        ('convention = "simiu-scanlan"', 'convention = "scanlan"',
         ["deck.toml", "[aero.flutter_derivatives] convention", "'scanlan'", "'zasso'"]),
        ("mass = 22740.0", "mass = -22740.0", ["deck.toml", "[structure] mass", "-22740.0", "> 0"]),
        ("frequency_hz = [0.1, 0.278]", "frequency_hz = [0.1, -0.278]",
         ["deck.toml", "[structure] frequency_hz", "-0.278", "> 0"]),
        ("damping_ratio = 0.003", "damping_ratio = 1.5", ["deck.toml", "[structure] damping_ratio", "1.5", "[0, 1)"]),
        ("frequency_hz = [0.1, 0.278]", "frequency_hz = [0.1, 0.2, 0.278]",
         ["deck.toml", "[structure] frequency_hz", "[0.1, 0.2, 0.278]", "expected 2"]),
        ("[model]\n", "[modle]\n", ["deck.toml", "[modle]", "unknown"]),  # unknown top-level key
        ("dofs = \"zt\"", "dofs = \"zt\"\nfrequncy_hz = 1.0",
         ["deck.toml", "[structure] frequncy_hz", "1.0", "unknown key"]),
        ('name = "QS"', 'name = "XQS"', ["deck.toml", "[model] name", "'XQS'", "'LQS'"]),
        ("duration = 1.0", "duration = nan", ["deck.toml", "[simulation] duration", "nan", "finite"]),
    ],
)
def test_bad_toml_fields(tmp_path, old, new, parts):
    assert old in BASE
    _assert_names(_error(tmp_path, text=BASE.replace(old, new, 1)), *parts)


@pytest.mark.parametrize(
    "model, parts",
    [
        # the [model] keys come from the registry: each model declares the ones it reads
        ('name = "QS"\nn_lags = 2', ["deck.toml", "[model] QS", "n_lags = 2", "unknown option", "aero_centre"]),
        ('name = "LU"\naero_centre = [0, 0.25, 0]',
         ["deck.toml", "[model] LU", "aero_centre", "unknown option", "n_lags"]),
        ('name = "LU"\nn_lags = 0', ["deck.toml", "[model] LU", "n_lags = 0", ">= 1"]),
        # a misspelt name gets the closest catalogue name
        ('name = "CMBN"', ["deck.toml", "[model] name", "'CMBN'", "unknown model", "did you mean 'CMBM'"]),
    ],
)
def test_model_section_follows_the_registry(tmp_path, model, parts):
    _assert_names(_error(tmp_path, text=BASE.replace('name = "QS"', model, 1)), *parts)


def test_lu_without_flutter_derivatives_is_a_load_error(tmp_path):
    fd_section = '[aero.flutter_derivatives]\nkind = "table"\nfile = "fd.csv"\nconvention = "simiu-scanlan"\n'
    assert fd_section in BASE
    text = BASE.replace(fd_section, "")
    text = text.replace('name = "QS"', 'name = "LU"')
    _assert_names(_error(tmp_path, text=text), "deck.toml", "[model] name", "'LU'", "flutter derivatives",
                  "[aero.flutter_derivatives]")


def _static_rows(rows):
    return "alpha_deg,CD,CL,CM\n" + "\n".join(rows) + "\n"


def test_nan_in_csv(tmp_path):
    msg = _error(tmp_path, static=_static_rows(["-2,0.1,0.0,0.0", "0,0.1,nan,0.0", "2,0.1,0.1,0.0"]))
    _assert_names(msg, "static.csv", "deck.toml", "[aero.static] file", "'CL'", "'nan'", "line 3")


def test_non_monotone_alpha(tmp_path):
    msg = _error(tmp_path, static=_static_rows(["-2,0.1,0.0,0.0", "2,0.1,0.1,0.0", "1,0.1,0.0,0.0"]))
    _assert_names(msg, "static.csv", "'alpha_deg'", "strictly increasing", "1.0", "2.0")


def test_csv_column_missing(tmp_path):
    msg = _error(tmp_path, static="alpha_deg,CD,CL\n0,0.1,0.0\n1,0.1,0.1\n")
    _assert_names(msg, "static.csv", "deck.toml", "'CM'", "missing")


def test_K_grid_in_any_order_is_sorted_and_duplicates_are_errors(tmp_path):
    # issue #14 item 7: rows out of order are sorted on read (the same table as the sorted file);
    # a repeated abscissa is an error naming the file and the value
    lines = (DATA / "example-fd.csv").read_text().splitlines()
    data = [i for i, line in enumerate(lines) if line and not line.startswith("#")]
    h, r1, r2 = data[0], data[1], data[2]
    assert lines[h].startswith("x,P1*")
    (tmp_path / "ref").mkdir()
    (tmp_path / "swapped").mkdir()
    ref = load_case(_write_case(tmp_path / "ref", fd="\n".join(lines) + "\n")).flutter_derivatives
    swapped = list(lines)
    swapped[r1], swapped[r2] = swapped[r2], swapped[r1]  # K = 0.2 before 0.1
    got = load_case(_write_case(tmp_path / "swapped", fd="\n".join(swapped) + "\n")).flutter_derivatives
    np.testing.assert_array_equal(np.asarray(got.K), np.asarray(ref.K))
    np.testing.assert_array_equal(np.asarray(got.values), np.asarray(ref.values))
    dup = list(lines)
    dup.insert(r2 + 1, lines[r1])  # K = 0.1 twice
    msg = _error(tmp_path, fd="\n".join(dup) + "\n")
    _assert_names(msg, "fd.csv", "[aero.flutter_derivatives] file", "'x'", "0.1", "more than once")


def test_unknown_csv_column_is_an_error(tmp_path):
    msg = _error(tmp_path, static="alpha_deg,CD,Cl,CM\n0,0.1,0.0,0.0\n1,0.1,0.1,0.0\n")
    _assert_names(msg, "static.csv", "'Cl'", "unknown column")


def test_timeseries_must_be_uniform(tmp_path):
    (tmp_path / "wind.csv").write_text("t,w\n0,0\n0.1,0.1\n0.25,0.0\n")
    text = BASE.replace("[wind]\nU = 10.0", '[wind]\nkind = "timeseries"\nU = 10.0\nfile = "wind.csv"')
    msg = _error(tmp_path, text=text)
    _assert_names(msg, "wind.csv", "[wind] file", "'t'", "uniform", "0.25")


def test_library_constructor_errors_get_the_file_name(tmp_path):
    text = BASE.replace(
        'kind = "section"\ndofs = "zt"\nmass = 22740.0\ninertia = 2.47e6\nfrequency_hz = [0.1, 0.278]\n'
        "damping_ratio = 0.003",
        'kind = "matrix"\nmass = [[1.0, 0.5], [0.0, 1.0]]\ndamping = [[0.0, 0.0], [0.0, 0.0]]\n'
        "stiffness = [[1.0, 0.0], [0.0, 1.0]]\nmode_shapes = [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]",
    )
    msg = _error(tmp_path, text=text)
    _assert_names(msg, "deck.toml", "[structure]", "mass", "symmetric")


def test_invalid_toml_syntax(tmp_path):
    msg = _error(tmp_path, text=BASE.replace("B = 31.0", "B = = 31.0"))
    _assert_names(msg, "deck.toml", "invalid TOML")
