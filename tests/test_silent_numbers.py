"""Issue #30, "No silent numbers, round two": one regression test per item of the issue.

Every bad input either becomes a clear error (CLI: exit code 2 and a message naming the flag or field and
the value) or an explicit status.  Test names carry the issue item (``item01`` … ``item10`` for the silent
wrong numbers, ``status_*`` for the misleading statuses, tracebacks and hangs, ``paths_*`` for "case
files stay in their folder", ``unclear_*`` and ``accepted_*`` for the last two lists).  Tiny problems only.
"""

from __future__ import annotations

import math
import shutil

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxaero import flutter as fl
from jaxaero._results import status_name
from jaxaero.buffeting import BuffetingAerodynamics, admittance_from_name, buffeting_response
from jaxaero.cli import main
from jaxaero.io import load_case
from jaxaero.io.load import embedded_case_path


def _run(capsys, argv):
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def _refused(capsys, argv, *needles):
    code, _, err = _run(capsys, argv)
    assert code == 2, err
    for n in needles:
        assert n in err, err
    assert "Traceback" not in err
    return err


def _copy_case(tmp_path, name, extra=()):
    src = embedded_case_path(name)
    for f in extra:
        shutil.copy(src.parent / f, tmp_path / f)
    dst = tmp_path / f"{name}.toml"
    dst.write_text(src.read_text())
    return dst


def _edit(path, old, new):
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.fixture(scope="module")
def iabse():
    return load_case("iabse-1.1a")


@pytest.fixture(scope="module")
def iabse_aero(iabse):
    return BuffetingAerodynamics(iabse.force_model(None), iabse.B, admittance_from_name("unit"))


# ------------------------------------------------------------------------------------------------
# Silent wrong numbers (items 1-10)
# ------------------------------------------------------------------------------------------------


def test_item01_simulate_duration_shorter_than_one_step_is_refused(capsys):
    _refused(capsys, ["simulate", "iabse-1.1a", "--duration", "0.01"], "--duration 0.01", "shorter than one step")


def test_item02_buffet_fmax_below_the_natural_frequencies_is_refused(capsys):
    _refused(capsys, ["buffet", "iabse-1.1a", "--fmax", "0.01"], "--fmax 0.01", "resonance", "0.278 Hz")


def test_item03_buffeting_response_refuses_a_negative_speed(iabse, iabse_aero):
    with pytest.raises(ValueError, match=r"U = -20\.0: the mean speed must be finite and > 0"):
        buffeting_response(iabse.structure, iabse_aero, -20.0, iabse.turbulence.spectrum(), f_max=1.5)


def test_item04_reliability_duplicate_names_and_targets_are_errors(capsys):
    t1 = "f_t=normal:0.278,0.008@structure.frequency_hz[1]"
    _refused(capsys, ["reliability", "--wind", "gumbel:58,5", "--random", t1,
                      "--random", "f_t=normal:0.1,0.002@structure.frequency_hz[0]"], "'f_t' is given twice")
    _refused(capsys, ["reliability", "--wind", "gumbel:58,5", "--random", t1,
                      "--random", "g=normal:0.278,0.008@structure.frequency_hz[1]"],
             "target 'structure.frequency_hz[1]' already belongs to 'f_t'")


def test_item05_reliability_wind_and_wind_return_together_are_an_error(capsys):
    _refused(capsys, ["reliability", "--wind", "gumbel:58,5", "--wind-return", "40"],
             "--wind gumbel:58,5 and --wind-return 40", "not both")


def test_item06_implausible_admittance_table_value_is_refused(tmp_path):
    p = _copy_case(tmp_path, "kavrakov2017-cantilever", ["kavrakov2017-cantilever-static.csv"])
    _edit(p, 'kind = "unit"\n', 'kind = "table"\nfile = "adm.csv"\nx = "K"\nconvention = "amplitude"\n'
          'time_dependence = "exp(+iwt)"\nextrapolation = "clamp"\n')
    (tmp_path / "adm.csv").write_text("K,Lw_re,Lw_im\n0.1,1.0,0.0\n0.5,1e200,0.0\n1.0,0.5,0.0\n")
    with pytest.raises(ValueError, match=r"adm\.csv .*Lw_re/Lw_im: \|chi\| = 1e\+200 at K = 0\.5 .*not a plausible"):
        load_case(p)


def test_item07_in_wind_modes_above_divergence_or_outside_the_table_carry_a_status(capsys, iabse):
    system = fl.DerivativeSystem(iabse.structure, iabse.flutter_derivatives, iabse.B, iabse.rho)
    m = fl.in_wind_modes(system, [50.0, 100.0, 1e6], n_grid=10)
    assert m.status == ("successful", "static_divergence", "static_divergence")
    assert np.all(np.isnan(m.frequency_hz[1:])) and np.all(np.isfinite(m.frequency_hz[0]))
    rows = m.as_dict(iabse.modes)
    assert "static divergence speed U_d = 90.47 m/s" in rows[1]["message"]
    assert rows[1]["modes"][1]["frequency_hz"] is None  # never a copy of the z mode
    tac = load_case("tacoma-mataich2025")
    ts = fl.DerivativeSystem(tac.structure, tac.flutter_derivatives, tac.B, tac.rho)
    m = fl.in_wind_modes(ts, [1.0], n_grid=5)
    assert m.status == ("k_out_of_range",) and m.K_outside[0].all() and m.K_range == pytest.approx((0.2, 12.0))
    assert "outside the flutter-derivative table's range [0.2, 12]" in m.as_dict(tac.modes)[0]["message"]


def test_item08_fd_table_reads_outside_the_range_are_reported():
    from jaxaero.cli.flutter import table_range_report

    tac = load_case("tacoma-mataich2025")
    ts = fl.DerivativeSystem(tac.structure, tac.flutter_derivatives, tac.B, tac.rho)
    rep = table_range_report(ts, 30.0, 12, U_cr=19.0, U_divergence=142.5)
    assert rep["K_range"] == pytest.approx([0.2, 12.0])
    assert rep["speeds_outside"] and rep["speeds_outside"][0] == pytest.approx(2.5)
    assert rep["K_read"][1] > 12.0 and rep["U_divergence_from_table_end"]
    # analytic (flat-plate) derivatives have no range: nothing to report
    iab = load_case("iabse-1.1a")
    assert table_range_report(fl.DerivativeSystem(iab.structure, iab.flutter_derivatives, iab.B, iab.rho),
                              60.0, 12) is None


def test_item09_all_zero_force_record_is_refused():
    from identification.simulator import ForcedMotionRecord
    from jaxaero.motion import HarmonicMotion
    from jaxaero.wind.deterministic import SteadyWind

    motion = HarmonicMotion.torsional(1.0, 0.01)
    with pytest.raises(ValueError, match=r"'blank'\.forces: every fitted component \(D, L, M\) is zero"):
        ForcedMotionRecord(motion, SteadyWind(10.0), np.zeros((40, 3)), dt=0.01, name="blank")
    F = np.ones((40, 3))
    F[:, 2] = 0.0
    with pytest.raises(ValueError, match=r"component\(s\) M are zero in every sample"):
        ForcedMotionRecord(motion, SteadyWind(10.0), F, dt=0.01)
    # with sigma stated an all-zero record may exist (a design candidate), but a fit of it is refused
    from identification import Free, fit_through_simulator
    from jaxaero.aero.static import LinearStaticCoefficients
    from jaxaero.forces.quasi_steady import QuasiSteady

    blank = ForcedMotionRecord(motion, SteadyWind(10.0), np.zeros((40, 3)), dt=0.01, sigma=1.0, name="blank")
    model = QuasiSteady(LinearStaticCoefficients(np.zeros(3), np.array([0.0, 2 * np.pi, 1.5])), 1.0)
    with pytest.raises(ValueError, match="every record is zero in every fitted component: nothing to fit"):
        fit_through_simulator(model, [blank], {"rho": Free()})


def test_item10_sigma_gradient_above_flutter_is_nan(iabse, iabse_aero):
    spec = iabse.turbulence.spectrum()

    def sz(u):
        return buffeting_response(iabse.structure, iabse_aero, u, spec, f_max=1.5).node_std[0, 1]

    assert math.isfinite(float(jax.grad(sz)(20.0)))
    assert math.isnan(float(jax.grad(sz)(40.0)))  # LQS flutters near 24 m/s: σ and dσ/dU NaN


# ------------------------------------------------------------------------------------------------
# Misleading statuses, tracebacks, hangs
# ------------------------------------------------------------------------------------------------


def test_status_cut_fd_table_is_k_out_of_range_not_unstable_at_u_min(tmp_path, capsys):
    p = _copy_case(tmp_path, "tacoma-mataich2025")
    src = embedded_case_path("tacoma-mataich2025").parent / "tacoma-mataich2025-derivatives.csv"
    lines, out, header = src.read_text().splitlines(), [], False
    for line in lines:
        if line.startswith("#") or not line.strip() or not header:
            header = header or not (line.startswith("#") or not line.strip())
            out.append(line)
        elif 0.2 <= float(line.split(",")[0]) <= 0.5:
            out.append(line)
    (tmp_path / src.name).write_text("\n".join(out) + "\n")
    code, text, _ = _run(capsys, ["flutter", str(p), "--n-sweep", "12", "--u-max", "60"])
    assert code == 1
    assert "status: k_out_of_range" in text and "the sweep starts outside the flutter-derivative table" in text


def test_status_simulate_still_air_is_successful(capsys):
    code, text, err = _run(capsys, ["simulate", "iabse-1.1a", "--U", "0", "--duration", "1"])
    assert code == 0, err
    assert "status: successful" in text


def test_status_traced_nonpositive_frequency_is_invalid_input(iabse):
    system = fl.DerivativeSystem(iabse.structure, iabse.flutter_derivatives, iabse.B, iabse.rho)

    def ucr(f1):
        s = eqx.tree_at(lambda s: s.structure.frequency_hz, system,
                        jnp.stack([f1, system.structure.frequency_hz[1]]))
        return fl.flutter_speed(s, 120.0, n_sweep=10)

    r = jax.vmap(ucr)(jnp.array([0.1, -0.1, 0.0]))
    assert list(status_name(r.status)) == ["successful", "invalid_input", "invalid_input"]
    assert np.isnan(np.asarray(r.U_cr)[1:]).all()


def test_status_buffet_monte_carlo_memory_is_guarded(capsys):
    _refused(capsys, ["buffet", "iabse-1.1a", "--samples", "100000", "--duration", "1e7"],
             "Monte Carlo wind and states", "shorten --duration")


def test_status_size_flags_are_bounded_before_compiling(capsys):
    _refused(capsys, ["flutter", "--n-sweep", "100000000"], "--n-sweep 100000000", "[2, 10000]")
    _refused(capsys, ["reliability", "--wind", "gumbel:45,5", "--n-sweep", "100000000"], "--n-sweep 100000000")
    _refused(capsys, ["reliability", "--wind", "gumbel:45,5", "--samples", "100000000000"], "--samples")


@pytest.mark.parametrize("argv", [
    ["flutter", "--plot", "/nonexistent/dir/p.png"],
    ["flutter", "--speeds", "-5"],
    ["buffet", "iabse-1.1a", "--plot", "/nonexistent/dir/p.png"],
    ["buffet", "iabse-1.1a", "--out", "/nonexistent/dir/r.csv"],
    ["simulate", "iabse-1.1a", "--out", "/nonexistent/dir/r.csv"],
    ["reliability", "--wind", "gumbel:45,5", "--plot", "/nonexistent/dir/p.png"],
])
def test_status_output_paths_are_checked_first(capsys, argv):
    _refused(capsys, argv, argv[-2])


# ------------------------------------------------------------------------------------------------
# Case files stay in their folder
# ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["../../../../../../etc/passwd", "/etc/passwd"])
def test_paths_data_files_outside_the_case_folder_are_refused(tmp_path, name, capsys):
    p = _copy_case(tmp_path, "tacoma-mataich2025", ["tacoma-mataich2025-derivatives.csv"])
    _edit(p, 'file = "tacoma-mataich2025-derivatives.csv"', f'file = "{name}"')
    with pytest.raises(ValueError) as e:
        load_case(p)
    msg = str(e.value)
    assert name in msg and "[aero.flutter_derivatives] file" in msg and "JAXAERO_DATA_PATH" in msg
    assert "root:" not in msg  # never the file's contents
    err = _refused(capsys, ["flutter", str(p)], name)
    assert "root:" not in err


def test_paths_data_path_env_and_size_limit(tmp_path, monkeypatch):
    data = tmp_path / "data"
    case = tmp_path / "cases"
    data.mkdir()
    case.mkdir()
    p = _copy_case(case, "tacoma-mataich2025")
    shutil.copy(embedded_case_path("tacoma-mataich2025").parent / "tacoma-mataich2025-derivatives.csv", data)
    _edit(p, 'file = "tacoma-mataich2025-derivatives.csv"', 'file = "../data/tacoma-mataich2025-derivatives.csv"')
    with pytest.raises(ValueError, match="leaves the allowed folders"):
        load_case(p)
    monkeypatch.setenv("JAXAERO_DATA_PATH", str(data))
    assert load_case(p).flutter_derivatives is not None  # a folder named explicitly
    monkeypatch.setenv("JAXAERO_MAX_DATA_MB", "0.001")
    with pytest.raises(ValueError, match=r"larger than the limit of 0\.001 MiB .*JAXAERO_MAX_DATA_MB"):
        load_case(p)


# ------------------------------------------------------------------------------------------------
# Unclear errors made clear
# ------------------------------------------------------------------------------------------------


def test_unclear_utf8_bom_in_a_case_file_is_accepted(tmp_path):
    p = _copy_case(tmp_path, "iabse-1.1a")
    p.write_bytes(b"\xef\xbb\xbf" + p.read_bytes())
    assert load_case(p).name == "iabse-1.1a"


def test_unclear_frequency_count_versus_mode_shape_columns(tmp_path):
    p = _copy_case(tmp_path, "span-girder-demo", ["span-girder-demo-modes.csv", "span-girder-demo-derivatives.csv"])
    _edit(p, "frequency_hz = [0.12, 0.20, 0.28, 0.45, 0.50]", "frequency_hz = [0.12, 0.20, 0.28, 0.45, 0.50, 0.6]")
    _edit(p, "modal_mass = [6.822e6, 6.822e6, 6.822e6, 7.41e8, 6.822e6]",
          "modal_mass = [6.822e6, 6.822e6, 6.822e6, 7.41e8, 6.822e6, 6.822e6]")
    with pytest.raises(ValueError, match=r"mode 6 \('mode6'\) has no column.*; \[structure\] frequency_hz has 6 "
                                         r"value\(s\) \(6 modes\) and span-girder-demo-modes\.csv has columns for 5 "
                                         r"mode\(s\)"):
        load_case(p)


def test_unclear_reliability_samples_type_and_unknown_keys(tmp_path, capsys):
    p = _copy_case(tmp_path, "iabse-1.1a")
    p.write_text("[reliability]\nsamples = \"many\"\n" + p.read_text())
    _refused(capsys, ["reliability", str(p), "--wind", "gumbel:45,5"], "[reliability] samples = 'many'",
             "integer >= 0")


def test_unclear_admittance_table_range_names_the_file_and_k(tmp_path, capsys):
    p = _copy_case(tmp_path, "kavrakov2017-cantilever", ["kavrakov2017-cantilever-static.csv"])
    _edit(p, 'kind = "unit"\n', 'kind = "table"\nfile = "adm.csv"\nx = "K"\nconvention = "squared"\n')
    (tmp_path / "adm.csv").write_text("K,Lw\n1.0,0.5\n1.5,0.4\n2.0,0.3\n")
    _refused(capsys, ["buffet", str(p)], "adm.csv", "outside the table's K range [1, 2]", "extrapolation")


def test_unclear_return_period_below_one_year(capsys):
    err = _refused(capsys, ["reliability", "--wind-return", "40", "--return-period", "0.5"],
                   "--return-period 0.5", "> 1")
    assert "-0.5" not in err


def test_unclear_eta0_shape(iabse):
    from jaxaero.simulate import simulate

    with pytest.raises(ValueError, match=r"eta0 has shape \(3,\): expected \(2,\)"):
        simulate(iabse.structure, iabse.force_model(None), iabse.wind(20.0), dt=0.05, n_steps=4, eta0=jnp.zeros(3))


def test_unclear_decreasing_time_vector_and_length_mismatch():
    from identification.simulator import ForcedMotionRecord
    from jaxaero.motion import HarmonicMotion
    from jaxaero.wind.deterministic import SteadyWind

    motion, F = HarmonicMotion.torsional(1.0, 0.01), np.ones((40, 3))
    with pytest.raises(ValueError, match=r"\.t: must be strictly increasing.*reversed"):
        ForcedMotionRecord.from_samples(np.arange(40)[::-1] * 0.01, motion, SteadyWind(10.0), F)
    with pytest.raises(ValueError, match=r"\.t: 30 times for 40 rows of forces"):  # silently accepted before
        ForcedMotionRecord.from_samples(np.arange(30) * 0.01, motion, SteadyWind(10.0), F)


def test_unclear_free_mask_length():
    from identification.simulator import _params
    from identification.transforms import Free
    from jaxaero.aero.static import LinearStaticCoefficients

    target = LinearStaticCoefficients([0.1, 0.2, 0.0], [0.0, 4.0, 1.0])
    with pytest.raises(ValueError, match=r"mask has shape \(2,\), the parameter \(3,\)"):
        _params(target, {"slopes": Free(mask=[True, False])})


def test_unclear_and_accepted_with_tmds_and_optimise_tmd_bounds():
    from jaxaero import design as dz
    from jaxaero.structure import section_model

    st = section_model(22740.0, 2.47e6, [0.100, 0.278], 0.003, dofs="zt")
    with pytest.raises(ValueError, match=r"frequency_hz has 3 values for 2 TMD\(s\)"):
        dz.with_tmds(st, [0.01, 0.01], [0.1, 0.2, 0.3], 0.05)
    with pytest.raises(ValueError, match=r"mass_ratio must be finite"):  # NaN was accepted silently
        dz.with_tmds(st, float("nan"), 0.1, 0.05)
    ts = dz.with_tmds(st, 0.02, 0.17, 0.08)
    bounds = {"mass_ratio": (0.002, 0.05), "frequency_hz": (0.1, 0.26), "damping_ratio": (0.04, 0.35),
              "stiffness": (1.0, 2.0)}
    from jaxaero.aero.rational import flat_plate_jones

    system = fl.RationalSystem(ts, flat_plate_jones(), 31.0, 1.22)
    with pytest.raises(ValueError, match=r"bounds\['stiffness'\]: unknown key"):
        dz.optimise_tmd(system, 150.0, bounds=bounds, mass_budget=0.02, steps=2)


def test_unclear_jit_buffeting_response_without_f_or_f_max(iabse, iabse_aero):
    spec = iabse.turbulence.spectrum()
    with pytest.raises(ValueError, match="give f .* or f_max"):
        jax.jit(lambda st: buffeting_response(st, iabse_aero, 20.0, spec).node_std)(iabse.structure)


# ------------------------------------------------------------------------------------------------
# Silently accepted
# ------------------------------------------------------------------------------------------------


def test_accepted_reliability_unknown_key_gets_did_you_mean(tmp_path, capsys):
    p = _copy_case(tmp_path, "iabse-1.1a")
    p.write_text("[reliability]\nsampels = 100\n" + p.read_text())
    _refused(capsys, ["reliability", str(p), "--wind", "gumbel:45,5"], "[reliability] sampels: unknown key",
             "did you mean 'samples'?")


@pytest.mark.parametrize("old,new,needle", [
    ("[aero.static]", "[aero.statc]", "did you mean 'static'?"),
    ("[turbulence.u]", "[turbulence.uu]", "[turbulence.uu]: unknown section"),
])
def test_accepted_unknown_keys_in_case_tables(tmp_path, old, new, needle):
    p = _copy_case(tmp_path, "kavrakov2017-cantilever", ["kavrakov2017-cantilever-static.csv"])
    _edit(p, old, new)
    with pytest.raises(ValueError, match=needle.replace("[", r"\[").replace("]", r"\]").replace("?", r"\?")):
        load_case(p)
