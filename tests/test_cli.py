"""The `jaxaero` command, called in-process: cases listing, simulate with JSON/CSV output, error exits."""

import json
import pathlib
import sys

import numpy as np
import pytest

from jaxaero._results import RESULTS, status_code
from jaxaero.cli import main
from jaxaero.io import list_cases, read_result_csv

DATA = pathlib.Path(__file__).parent / "data"


def test_cases_lists_every_embedded_case(capsys):
    assert main(["cases"]) == 0
    out = capsys.readouterr().out
    for name, _ in list_cases():
        assert name in out


def test_cases_json(capsys):
    assert main(["cases", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [d["name"] for d in data] == [n for n, _ in list_cases()]
    assert all(d["description"] for d in data)


def test_simulate_json_and_csv(tmp_path, capsys):
    out = tmp_path / "x.csv"
    rc = main(["simulate", "iabse-1.1a", "--duration", "20", "--json", "--out", str(out)])
    assert rc == 0
    res = json.loads(capsys.readouterr().out)
    assert res["case"] == "iabse-1.1a" and res["model"] == "LQS" and res["U"] == 20.0
    assert res["status"] == "successful" and res["status_code"] == 0 and res["n_steps"] == 400  # 20 s / 0.05 s
    assert res["csv"] == str(out)
    cols = read_result_csv(out)
    assert list(cols) == ["t", "eta_1", "eta_2", "y", "z", "theta", "D", "L", "M"]
    assert cols["t"].size == 400
    np.testing.assert_allclose(np.diff(cols["t"]), 0.05, rtol=1e-12)
    # initial_eta of the case file at t = 0; section z = eta_1, theta = eta_2 (unit mode shapes)
    assert (cols["z"][0], cols["theta"][0]) == pytest.approx((0.1, 0.002))
    np.testing.assert_array_equal(cols["z"], cols["eta_1"])
    assert np.all(cols["y"] == 0.0)  # "zt" section: no lateral DOF
    # the JSON statistics are those of the CSV columns (independent recomputation); only the DOFs the
    # structure has are reported (issue #31: no "y rms 0 m" for a z-theta section; this loop ran over y too)
    assert res["dofs"] == ["z", "theta"] and "y" not in res["rms"]
    for k in res["dofs"]:
        assert res["mean"][k] == pytest.approx(np.mean(cols[k]), rel=1e-12, abs=1e-300)
        assert res["std"][k] == pytest.approx(np.std(cols[k]), rel=1e-12, abs=1e-300)
        assert res["rms"][k] == pytest.approx(np.sqrt(np.mean(cols[k] ** 2)), rel=1e-12, abs=1e-300)
        assert res["max"][k] == pytest.approx(np.max(np.abs(cols[k])), rel=1e-12, abs=1e-300)


def test_simulate_human_summary_with_overrides(capsys):
    rc = main(["simulate", str(DATA / "example-deck.toml"), "--model", "qs", "--U", "12", "--duration", "1",
               "--node", "2"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "status: successful" in out and "model QS" in out and "U = 12 m/s" in out
    assert "mean" in out and "σ" in out  # mean and σ separately (issue #31; "rms" included the static mean)


def test_bad_case_name_exits_2(capsys):
    assert main(["simulate", "no-such-case"]) == 2
    err = capsys.readouterr().err
    assert "no-such-case" in err and "iabse-1.1a" in err and "Traceback" not in err


def test_bad_case_file_exits_2(tmp_path, capsys):
    bad = tmp_path / "broken.toml"
    bad.write_text('[case]\nsource = "x"\n[deck]\nB = -1.0\n[structure]\nkind = "section"\n[aero.static]\n'
                   'kind = "linear"\nvalues = [0, 0, 0]\nslopes = [0, 0, 0]\n')
    assert main(["simulate", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "broken.toml" in err and "[deck] B" in err and "-1.0" in err


def test_runtime_table_range_error_exits_1(tmp_path, capsys):
    # initial rotation of 2 deg outside a table spanning [-1, 1] deg with extrapolation = "error"
    (tmp_path / "s.csv").write_text("alpha_deg,CD,CL,CM\n-1,0.1,-0.1,0\n0,0.1,0,0\n1,0.1,0.1,0\n")
    (tmp_path / "c.toml").write_text(
        '[case]\nsource = "test"\n[deck]\nB = 1.0\n[structure]\nkind = "section"\ndofs = "zt"\nmass = 10.0\n'
        'inertia = 1.0\nfrequency_hz = [1.0, 2.0]\ndamping_ratio = 0.01\n[aero.static]\nkind = "table"\n'
        'file = "s.csv"\n[wind]\nU = 5.0\n[simulation]\ndt = 0.01\nduration = 0.1\n'
        "initial_eta = [0.0, 0.0349]\n"
    )
    # the run stops with the per-sample status RESULTS.out_of_range (not an exception) and exit code 1
    assert main(["simulate", str(tmp_path / "c.toml")]) == 1
    captured = capsys.readouterr()
    assert "status: out_of_range (a model input left its domain" in captured.out
    assert "run stopped early: out_of_range" in captured.err
    assert main(["simulate", str(tmp_path / "c.toml"), "--json"]) == 1
    res = json.loads(capsys.readouterr().out)
    assert res["status"] == "out_of_range" and res["status_code"] == status_code(RESULTS.out_of_range)


def test_plot_written(tmp_path, capsys):
    png = tmp_path / "x.png"
    assert main(["simulate", "iabse-1.1a", "--duration", "10", "--plot", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_without_matplotlib_is_a_clear_error(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib -> ImportError
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    rc = main(["simulate", "iabse-1.1a", "--duration", "1", "--plot", str(tmp_path / "x.png")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "matplotlib" in err and "jaxaero[plot]" in err
    assert not (tmp_path / "x.png").exists()


def test_usage_error_exits_2(capsys):
    with pytest.raises(SystemExit) as info:
        main(["simulate"])
    assert info.value.code == 2


def test_importing_the_app_layer_leaves_jax_config_alone():
    # the library (app layer included) never flips global JAX config at import; main() enables x64
    import subprocess

    code = ("import jax, jaxaero, jaxaero.io, jaxaero.cli, jaxaero.cases, jaxaero.plotting\n"
            "print(jax.config.jax_enable_x64)\n"
            "jaxaero.cli.main(['cases'])\n"
            "print(jax.config.jax_enable_x64)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out[0] == "False" and out[-1] == "True"


def test_flutter_model_flag_errors_exit_2(capsys):
    assert main(["flutter", "--model", "LQS"]) == 2  # pk is the default method for the IABSE case
    assert "--model LQS: only used by --method state-space" in capsys.readouterr().err
    assert main(["flutter", "--method", "state-space", "--model", "CQS"]) == 2
    assert "built for one mean speed" in capsys.readouterr().err
    assert main(["flutter", "--method", "state-space", "--model", "XYZ"]) == 2
    assert "model 'XYZ': unknown; valid: ST, LST, QS, LQS, LU" in capsys.readouterr().err


@pytest.mark.slow  # long reproduction (≈15 s on 2 cores): `pytest -m slow` in CI (#17)
def test_state_space_sensitivities_include_chord_and_density(capsys):
    """For a state-space system built from a linear force model (Tacoma: LU with RFA lag states), B and ρ
    are fields of the model, not of the system: dU_cr/dB and dU_cr/dρ must still be reported, and they
    must equal the implicit-function-theorem gradient taken directly through the model."""
    import equinox as eqx

    from jaxaero import flutter as fl
    from jaxaero.cli.flutter import _system
    from jaxaero.io import load_case

    assert main(["flutter", "tacoma-mataich2025", "--method", "state-space", "--json", "--sensitivities"]) == 0
    sens = json.loads(capsys.readouterr().out)["sensitivities"]
    case = load_case("tacoma-mataich2025")
    system = _system(case, "state-space")
    assert isinstance(system, fl.LinearModelSystem)
    g = eqx.filter_grad(lambda s: fl.flutter_speed(s, 150.0, n_sweep=40).U_cr)(system)
    np.testing.assert_allclose(sens["B"], float(g.model.B), rtol=1e-8)
    np.testing.assert_allclose(sens["rho"], float(g.model.rho), rtol=1e-8)


# ------------------------------------------------------------------------------------------------
# Issue #15: clean exits for bad flags and files, checks before the run, divergence reporting
# ------------------------------------------------------------------------------------------------

# A 3-DOF section with QS torsional negative damping (C_M' m_M > 0): diverges within ~20 s at 15 m/s
DIVERGING = """[case]
source = "test: the diverging LQS run of tests/test_simulate.py"
[deck]
B = 1.0
rho = 1.22
[structure]
kind = "section"
dofs = "yzt"
mass = [68.0, 68.0]
inertia = 8.3
frequency_hz = [0.74, 1.09, 0.99]
damping_ratio = [0.0023, 0.0094, 0.0030]
[aero.static]
kind = "polynomial"
CD = [0.9, 0.0, 2.0]
CL = [0.1, 4.0, -20.0]
CM = [0.03, 1.0, -5.0]
[model]
name = "LQS"
aero_centre = [0.0, 0.25, 2.0]
[wind]
U = 15.0
[simulation]
dt = 0.01
duration = 40.0
initial_eta = [0.0, 0.0, 0.01]
"""


@pytest.fixture
def no_run(monkeypatch):
    """Fail if the compiled driver is reached: these flags must be refused before any run."""
    import jaxaero.simulate as sim

    def refuse(*a, **k):
        raise AssertionError("the run started although the input should have been refused first")

    monkeypatch.setattr(sim, "_simulate", refuse)


@pytest.mark.parametrize("argv, needle", [
    (["simulate", "iabse-1.1a", "--dt", "nan"], "--dt nan: must be finite and > 0"),
    (["simulate", "iabse-1.1a", "--dt", "0"], "--dt 0.0: must be finite and > 0"),
    (["simulate", "iabse-1.1a", "--duration", "0"], "--duration 0.0: must be finite and > 0"),
    (["simulate", "iabse-1.1a", "--duration", "inf"], "--duration inf: must be finite"),
    (["simulate", "iabse-1.1a", "--U", "-3"], "--U -3.0: must be finite and >= 0"),
    (["simulate", "iabse-1.1a", "--save-every", "0"], "--save-every 0: must be an integer >= 1"),
    (["simulate", "iabse-1.1a", "--save-every", "100000"], "--save-every 100000: longer than the whole run"),
    (["simulate", "iabse-1.1a", "--node", "3"], "--node 3: the structure has nodes 0 … 0"),
    (["simulate", "iabse-1.1a", "--dt", "1e-300"], "= 3e+302 steps, more than the 2147483647 steps"),
    # 300 s / 0.05 s = 6000 samples x (t, 2 eta, 2 eta_dot, 3 q, 3 F) x 8 bytes = 0.528 MB
    (["simulate", "iabse-1.1a", "--max-record-mb", "0.01"], "would need 0.528 MB, more than max_record_bytes = 0.01"),
    (["simulate", "iabse-1.1a", "--out", "/no/such/folder/x.csv"], "--out '/no/such/folder/x.csv': folder"),
    (["simulate", "iabse-1.1a", "--plot", "x.nosuchformat"], "unknown figure format 'nosuchformat'"),
    (["simulate", "iabse-1.1a", "--dt", "2"], "diverge numerically (RK4 instability), not physically; use dt <= 1.66"),
    (["buffet", "iabse-1.1a", "--dt", "0", "--speeds", "20"], "--dt 0.0: must be finite and > 0"),
    (["buffet", "iabse-1.1a", "--dt", "nan", "--speeds", "20"], "--dt nan: must be finite and > 0"),
    (["buffet", "iabse-1.1a", "--transient", "-1", "--speeds", "20"], "--transient -1.0: must be finite and >= 0"),
    (["buffet", "iabse-1.1a", "--duration", "0", "--speeds", "20"], "--duration 0.0: must be finite and > 0"),
])
def test_bad_flags_exit_2_naming_the_flag_before_any_run(argv, needle, capsys, no_run):
    # each was a raw numpy/XLA error, a ZeroDivisionError, a huge allocation or an error after the run
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err, err
    assert "Traceback" not in err


def test_save_every_not_dividing_the_run_shortens_it_and_says_so(capsys):
    # 1 s at 0.05 s = 20 steps; --save-every 3 runs 18 steps (was: silently raised to 21)
    assert main(["simulate", "iabse-1.1a", "--duration", "1", "--save-every", "3", "--json"]) == 0
    cap = capsys.readouterr()
    res = json.loads(cap.out)
    assert res["n_steps"] == 18 and res["n_saved"] == 6 and res["duration"] == pytest.approx(0.9)
    assert "running 18 steps (0.9 s instead of 1 s)" in cap.err and res["notes"]


@pytest.mark.parametrize("content, needle", [
    ("utf16", "not a UTF-8 text file"),
    ("binary", "not a UTF-8 text file"),
    ("typo", "[structure] frequncy_hz = [0.1, 0.278]: unknown key (did you mean 'frequency_hz'?)"),
])
def test_unreadable_or_misspelt_case_files_exit_2_naming_the_file(tmp_path, capsys, content, needle):
    src = (pathlib.Path(__file__).parents[1] / "jaxaero" / "cases" / "iabse-1.1a.toml").read_text(encoding="utf-8")
    path = tmp_path / "deck.toml"
    if content == "utf16":
        path.write_bytes(src.encode("utf-16"))
    elif content == "binary":
        path.write_bytes(bytes(range(256)) * 4)
    else:
        path.write_text(src.replace("frequency_hz", "frequncy_hz"), encoding="utf-8")
    assert main(["simulate", str(path)]) == 2
    err = capsys.readouterr().err
    assert "deck.toml" in err and needle in err and "Traceback" not in err


def test_diverged_run_reports_step_kind_and_statistics_before_the_divergence(tmp_path, capsys):
    case = tmp_path / "diverging.toml"
    case.write_text(DIVERGING)
    out = tmp_path / "run.csv"
    assert main(["simulate", str(case), "--json", "--out", str(out)]) == 1
    cap = capsys.readouterr()
    res = json.loads(cap.out)
    assert res["status"] == "diverged" and res["divergence"] == "physical"
    assert "physical: the linearised system is unstable" in cap.err
    k, nv = res["diverged_step"], res["n_valid"]
    assert 0 < k < 4000 and nv == k + 1 and res["diverged_time"] == pytest.approx(k * 0.01)
    assert res["stability"]["physically_stable"] is False and res["stability"]["growth_rate"] > 0
    cols = read_result_csv(out)
    assert cols["t"].size == 4000
    # the statistics exclude the frozen tail: recomputed from the CSV rows before the divergence
    for q in res["dofs"]:  # the structure's DOFs only (issue #31)
        assert res["rms"][q] == pytest.approx(np.sqrt(np.mean(cols[q][:nv] ** 2)), rel=1e-12, abs=1e-300)
        assert res["max"][q] == pytest.approx(np.max(np.abs(cols[q][:nv])), rel=1e-12, abs=1e-300)
    np.testing.assert_array_equal(cols["theta"][nv:], cols["theta"][nv - 1])
    header = [line for line in out.read_text().splitlines() if line.startswith("#")]
    assert any(f"diverged_step {k} (t = " in line for line in header)
    # the human summary says the same
    assert main(["simulate", str(case)]) == 1
    text = capsys.readouterr().out
    assert f"statistics over the {nv} samples before the divergence" in text and "physical" in text


def test_numerical_divergence_is_named_as_such_when_forced(capsys):
    # --dt 2 is beyond RK4's limit (1.66 s) for the stable IABSE section: refused by default (see above);
    # with --stability warn the run diverges, and the output calls it numerical, not physical
    rc = main(["simulate", "iabse-1.1a", "--dt", "2", "--stability", "warn", "--json"])
    cap = capsys.readouterr()
    res = json.loads(cap.out)
    assert "warning: dt = 2 s" in cap.err and "diverge numerically" in cap.err
    assert rc == 1 and res["status"] == "diverged" and res["divergence"] == "numerical"
    assert res["stability"]["numerically_stable"] is False and res["stability"]["physically_stable"] is True


# ------------------------------------------------------------------------------------------------
# Issue #17 review: one exit-code policy for every command (jaxaero.cli._common), printed by --help
# ------------------------------------------------------------------------------------------------


def test_exit_code_policy_classifies_every_status():
    from jaxaero.cli._common import ANSWER_STATUSES, FAILED_STATUSES, exit_code

    assert ANSWER_STATUSES.isdisjoint(FAILED_STATUSES)
    # every RESULTS item (and Selberg's "estimate") is classified: a new status cannot slip through
    assert set(RESULTS._name_to_item) | {"estimate"} == ANSWER_STATUSES | FAILED_STATUSES
    assert exit_code("successful", "no_instability", "static_divergence", "unstable", "estimate") == 0
    for name in sorted(FAILED_STATUSES):
        assert exit_code("successful", name) == 1, name
    assert exit_code() == 0
    assert exit_code(RESULTS.not_converged) == 1 and exit_code(RESULTS.successful) == 0  # concrete items too
    with pytest.raises(ValueError, match="neither ANSWER_STATUSES nor FAILED_STATUSES"):
        exit_code("no_such_status")


def test_help_epilog_states_the_exit_codes(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    assert "exit codes (every command):" in out
    for line in ("0  the answer: success, or a physical outcome", "1  the numerics did not deliver it",
                 "2  bad input"):
        assert line in out, out


@pytest.mark.slow  # ≥ 15 s under load (compilation-bound); CI runs it in the slow pass
def test_flutter_exit_code_follows_the_status(capsys, monkeypatch):
    # IABSE 1.1a (docs/reference-values.md#iabse-1-1a-flutter): U_cr ≈ 77.2 m/s, static divergence ≈ 90 m/s; the p-k
    # sweep starts at U_max / n_sweep. All three runs share one compiled program (only U_max changes).
    from jaxaero.cli import _aot

    def flutter(*flags):
        rc = main(["flutter", "--json", *flags])
        return rc, json.loads(capsys.readouterr().out)

    monkeypatch.setattr(_aot, "_IN_PROCESS", {})
    rc, res = flutter()
    assert (rc, res["status"]) == (0, "successful") and 77.0 < res["U_cr"] < 77.5
    # stable up to 50 m/s: a physical answer, exit 0
    rc, res = flutter("--u-max", "50")
    assert (rc, res["status"], res["U_cr"]) == (0, "no_instability", None)
    # the sweep starts at 4000 / 40 = 100 m/s, above U_cr: already unstable there, no flutter speed, exit 1
    rc, res = flutter("--u-max", "4000")
    assert (rc, res["status"], res["U_cr"]) == (1, "unstable_at_u_min", None)
    # in one process the three runs built one program (a second call neither traces nor compiles again)
    assert len(_aot._IN_PROCESS) == 1


def test_buffet_exit_code_follows_the_rows():
    from jaxaero.cli.buffet import _exit_code

    stable = {"status": "successful"}
    above = {"status": "unstable"}  # above U_cr: no stationary response, a physical answer
    assert _exit_code([stable, above]) == 0
    assert _exit_code([stable, {"status": "nonfinite"}]) == 1
    mc_ok = dict(stable, mc_status={"successful": 8, "diverged": 0, "nonfinite": 0, "out_of_range": 0})
    mc_bad = dict(stable, mc_status={"successful": 7, "diverged": 1, "nonfinite": 0, "out_of_range": 0})
    assert _exit_code([mc_ok]) == 0 and _exit_code([mc_ok, mc_bad]) == 1


def test_a_check_inside_jit_stops_the_command_with_exit_1_and_its_message(capsys, monkeypatch):
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    import jaxaero.cli.cases as cases_cli
    from jaxaero.cli import runtime_error_message

    def failing_run(args):
        f = jax.jit(lambda x: eqx.error_if(x, x < 0, "x must be >= 0 (a check inside jit)"))
        return jax.block_until_ready(f(jnp.asarray(-1.0)))

    monkeypatch.setattr(cases_cli, "run", failing_run)
    assert main(["cases"]) == 1
    err = capsys.readouterr().err
    assert err.strip() == "jaxaero cases: run stopped: x must be >= 0 (a check inside jit)"
    # one helper reads the message from the exception and from its text (the simulate path)
    with pytest.raises(RuntimeError) as e:
        failing_run(None)
    assert runtime_error_message(e.value) == runtime_error_message(str(e.value)) == \
        "x must be >= 0 (a check inside jit)"
    assert runtime_error_message("RuntimeError: something else\nsecond line") is None
