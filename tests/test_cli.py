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
    # the JSON statistics are those of the CSV columns (independent recomputation)
    for k in ("y", "z", "theta"):
        assert res["rms"][k] == pytest.approx(np.sqrt(np.mean(cols[k] ** 2)), rel=1e-12, abs=1e-300)
        assert res["max"][k] == pytest.approx(np.max(np.abs(cols[k])), rel=1e-12, abs=1e-300)


def test_simulate_human_summary_with_overrides(capsys):
    rc = main(["simulate", str(DATA / "example-deck.toml"), "--model", "qs", "--U", "12", "--duration", "1",
               "--node", "2"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "status: successful" in out and "model QS" in out and "U = 12 m/s" in out and "rms" in out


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
