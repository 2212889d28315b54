"""``jaxaero fit`` (issue #27): wind-tunnel records → fitted model with its uncertainty → a case file.

References: the embedded demo campaign ``diana-demo-campaign`` is synthetic, made by
``scripts/make_demo_campaign.py`` from the ``diana2010-section`` DIANA model — β_M3 = −0.6, β_M7 = −200,
c_M = 2 (the case file's values) — with white noise of known level, so the fit started elsewhere must
return those values within its stated 95 % intervals (a 5 % event per parameter; the slow test checks
the coverage over noise replicates).  The CLI is a front end of ``fit_through_simulator``: the same
records and parameters through the Python API must give the same numbers, and the written case must
load back with exactly the fitted model and its ``[model.uncertainty]``.
"""

import json
import math
import pathlib

import jax
import numpy as np
import pytest

from jaxaero.cli import main
from jaxaero.io import load_case

jax.config.update("jax_enable_x64", True)

TRUTH = {"beta[2,2]": -0.6, "beta[2,6]": -200.0, "element_damping[2]": 2.0}
FREE = "beta[2,2]=-0.3,beta[2,6]=-100,element_damping[2]=1"


@pytest.fixture(scope="module")
def demo_fit(tmp_path_factory):
    out = tmp_path_factory.mktemp("fit")
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["fit", "diana-demo-campaign", "--free", FREE, "--out", str(out / "fitted"), "--json",
                     "--plot", str(out / "fit.png")])
    return code, json.loads(buf.getvalue()), out


def test_demo_fit_recovers_the_generating_parameters_within_their_intervals(demo_fit):
    code, res, _ = demo_fit
    assert code == 0 and res["status"] == "successful"
    assert res["rank"] == res["n_free"] == 3
    assert set(res["parameters"]) == set(TRUTH)
    for name, truth in TRUTH.items():
        p = res["parameters"][name]
        lo, hi = p["interval"]
        assert lo < truth < hi, (name, p)
        np.testing.assert_allclose([lo, hi], [p["value"] - 1.959964 * p["std"], p["value"] + 1.959964 * p["std"]],
                                   rtol=1e-6)
        assert p["identified"] and p["unit"] == "-"
    assert [r["name"] for r in res["records"]] == ["torsion 1 deg", "torsion 2 deg", "torsion 3 deg", "heave 30 mm"]
    for r in res["records"]:
        assert set(r["r2"]) == {"D", "L", "M"}
        assert r["r2"]["M"] > 0.99 and r["r2"]["L"] > 0.99
        # the residual RMS is the generating noise (0.01, 0.05, 0.01): 300 samples, ±15 % is > 3 sd
        np.testing.assert_allclose([r["rms"][c] for c in "DLM"], [0.01, 0.05, 0.01], rtol=0.15)


def test_plot_and_fit_json_are_written(demo_fit):
    _, res, out = demo_fit
    assert (out / "fit.png").stat().st_size > 1000
    saved = json.loads((out / "fitted" / "fit.json").read_text())
    assert saved["parameters"] == res["parameters"]


def test_fitted_case_round_trips_and_matches_the_python_fit(demo_fit):
    from identification.simulator import fit_through_simulator
    from identification.transforms import Free
    from jaxaero.cli.fit import campaign_path, parse_free
    from jaxaero.io.records import build_records, load_campaign

    _, res, out = demo_fit
    path = out / "fitted" / "diana2010-section-fit.toml"
    assert res["fitted_case"] == str(path)
    case = load_case(path)
    unc = case.model_options["uncertainty"]
    assert unc["names"] == list(TRUTH)
    np.testing.assert_array_equal(unc["mean"], [res["parameters"][n]["value"] for n in TRUTH])
    cov = np.asarray(unc["covariance"])
    np.testing.assert_allclose(np.sqrt(np.diag(cov)), [res["parameters"][n]["std"] for n in TRUTH], rtol=1e-12)
    np.testing.assert_allclose(cov, cov.T, rtol=1e-12)
    model = case.force_model()
    assert float(model.beta[2, 2]) == res["parameters"]["beta[2,2]"]["value"]
    assert float(model.element_damping[2]) == res["parameters"]["element_damping[2]"]["value"]
    # every other option is the original case's
    orig = load_case("diana2010-section").force_model()
    assert float(model.psi_threshold) == float(orig.psi_threshold)
    np.testing.assert_array_equal(np.asarray(model.beta)[:2], np.asarray(orig.beta)[:2])
    # the Python fit of the same records and parameters
    base = load_case("diana2010-section")
    _, start = parse_free(FREE, "DIANA", base.force_model())
    records, _ = build_records(load_campaign(campaign_path("diana-demo-campaign")), base, start)
    mask_b = np.zeros((3, 7), bool)
    mask_b[2, 2] = mask_b[2, 6] = True
    fit = fit_through_simulator(start, records, {"beta": Free(mask=mask_b),
                                                 "element_damping": Free(mask=np.array([False, False, True]))})
    np.testing.assert_allclose(np.asarray(fit.target.beta), np.asarray(model.beta), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(np.asarray(fit.target.element_damping), np.asarray(model.element_damping), rtol=1e-10)
    np.testing.assert_allclose(fit.covariance, cov, rtol=1e-6, atol=1e-14)
    # saving the loaded fitted case again keeps the uncertainty block (a second round trip)
    from jaxaero.io import save_case

    again = load_case(save_case(case, out / "again"))
    np.testing.assert_array_equal(np.asarray(again.model_options["uncertainty"]["covariance"]), cov)


def test_parse_free_entries_and_start_values():
    from jaxaero.cli.fit import parse_free

    model = load_case("diana2010-section").force_model()
    entries, start = parse_free("beta[2,2]=-0.3, element_damping, psi_threshold=0.09", "DIANA", model)
    assert [e[0] for e in entries] == ["beta[2,2]", "element_damping[0]", "element_damping[1]",
                                       "element_damping[2]", "psi_threshold"]
    assert entries[-1][3] == "rad"
    assert float(start.beta[2, 2]) == -0.3 and float(start.psi_threshold) == 0.09
    assert float(start.beta[2, 6]) == -200.0  # untouched


@pytest.mark.parametrize("free,match", [
    ("betta[2,2]", "'betta' is not an option of the DIANA model"),
    ("beta[3,0]", "index \\[3, 0\\] outside the shape \\(3, 7\\)"),
    ("beta[2]", "outside the shape"),
    ("psi_threshold[0]", "psi_threshold is a scalar"),
    ("mode", "not a fitted array field"),
    ("beta[2,2],beta[2,2]", "beta\\[2,2\\] is named twice"),
    ("beta=1", "a start value needs one entry"),
    ("beta[2,2]=abc", "start 'abc' is not a number"),
    ("beta[2,2", "expected NAME"),
])
def test_bad_free_flags_are_input_errors(free, match, capsys):
    code = main(["fit", "diana-demo-campaign", "--free", free])
    assert code == 2
    assert __import__("re").search(match, capsys.readouterr().err)


def test_bad_campaign_and_case_are_input_errors(tmp_path, capsys):
    assert main(["fit", str(tmp_path / "none.toml"), "--free", "beta[2,2]"]) == 2
    assert "no such file nor embedded campaign" in capsys.readouterr().err
    (tmp_path / "r.csv").write_text("t,theta,M\n0,0,1\n0.1,0.01,1\n0.2,0.02,1\n")
    (tmp_path / "c.toml").write_text('[[record]]\nfile = "r.csv"\nkind = "forced-motion"\nU = 7.0\nalpha0_deg = 3.5\n')
    assert main(["fit", str(tmp_path / "c.toml"), "--free", "beta[2,2]"]) == 2
    assert "names no case" in capsys.readouterr().err


@pytest.mark.slow  # 40 noise replicates in one vmapped fit (≈ 1 min on 2 cores)
def test_interval_coverage_over_noise_replicates():
    """The stated 95 % intervals cover the generating values in about 95 % of noise replicates: 40
    replicates × 3 parameters, coverage ≥ 85 % (binomial: P(X < 102 of 120 | p = 0.95) < 1e-3)."""
    from identification.simulator import fit_replicates
    from identification.transforms import Free
    from jaxaero.cli.fit import campaign_path, parse_free
    from jaxaero.io.records import build_records, load_campaign
    from jaxaero.simulate import simulate_forced

    case = load_case("diana2010-section")
    truth_model = case.force_model()
    _, start = parse_free(FREE, "DIANA", truth_model)
    records, _ = build_records(load_campaign(campaign_path("diana-demo-campaign")), case, start)
    noise = np.array([0.01, 0.05, 0.01])
    rng = np.random.default_rng(11)
    data = []
    for r in records:
        clean = np.asarray(simulate_forced(truth_model, r.motion, r.wind, dt=r.dt, n_steps=r.n_samples).forces)
        data.append(clean[None] + noise * rng.standard_normal((40, *clean.shape)))
    mask_b = np.zeros((3, 7), bool)
    mask_b[2, 2] = mask_b[2, 6] = True
    reps = fit_replicates(start, records, {"beta": Free(mask=mask_b),
                                          "element_damping": Free(mask=np.array([False, False, True]))}, data)
    est = np.stack([reps.values["beta"][:, 2, 2], reps.values["beta"][:, 2, 6], reps.values["element_damping"][:, 2]],
                   axis=1)
    sd = np.stack([reps.std["beta"][:, 2, 2], reps.std["beta"][:, 2, 6], reps.std["element_damping"][:, 2]], axis=1)
    covered = np.abs(est - np.array(list(TRUTH.values()))) < 1.959964 * sd
    print("coverage", covered.mean(axis=0))
    assert covered.mean() >= 0.85
    assert math.isfinite(float(np.max(sd)))


@pytest.mark.slow  # the coupled simulator with fitted initial states: ≈ 1 min CPU, several minutes under load
def test_free_decay_campaign_fit_recovers_the_parameters(tmp_path, capsys):
    """Free decay of the diana2010-section model (its DIANA parameters, from the static equilibrium at
    U = 7 m/s plus a heave kick) with white noise of 1e-5 m / 1e-6 rad: the coupled fit (model entries and
    each record's initial modal state) returns β_M3 = −0.6 and c_M = 2 within the 95 % intervals."""
    from jaxaero.io.records import write_record_csv
    from jaxaero.simulate import simulate
    from jaxaero.wind.deterministic import SteadyWind

    case = load_case("diana2010-section")
    model, st = case.force_model(), case.structure
    eta_eq = np.asarray(case.simulation.initial_eta)
    rng = np.random.default_rng(1)
    n, dt = 201, 0.02
    res = simulate(st, model, SteadyWind(7.0), dt=dt, n_steps=n, eta0=eta_eq + np.array([0.0, 0.03, 0.0]))
    q = np.asarray(res.q)[:, 0, :] + rng.standard_normal((n, 3)) * np.array([1e-5, 1e-5, 1e-6])
    write_record_csv(tmp_path / "r.csv", {"t": np.arange(n) * dt, "y": q[:, 0], "z": q[:, 1], "theta": q[:, 2]})
    (tmp_path / "c.toml").write_text('[campaign]\ncase = "diana2010-section"\n[[record]]\nfile = "r.csv"\n'
                                     'kind = "free-decay"\nU = 7.0\nalpha0_deg = 3.5\nnoise = [1e-5, 1e-5, 1e-6]\n')
    code = main(["fit", str(tmp_path / "c.toml"), "--free", "beta[2,2]=-0.4,element_damping[2]=1.5", "--json"])
    res = json.loads(capsys.readouterr().out)
    assert code == 0 and res["status"] == "successful"
    for name in ("beta[2,2]", "element_damping[2]"):
        lo, hi = res["parameters"][name]["interval"]
        assert lo < TRUTH[name] < hi, (name, res["parameters"][name])


def test_from_fit_inputs_are_the_fitted_gaussian(demo_fit, capsys):
    """``jaxaero reliability --from-fit``: the fitted entries become Normal inputs with the fit's means,
    stds and correlations (cov / (σ σᵀ)), targeting the fitted model in its flutter system."""
    from jaxaero.cli.reliability import _from_fit

    _, res, out = demo_fit
    case = load_case(out / "fitted" / "diana2010-section-fit.toml")
    variables, targets, R = _from_fit(case)
    assert list(variables) == list(TRUTH) and targets["beta[2,6]"] == "model.beta[2,6]"
    cov = np.asarray(case.model_options["uncertainty"]["covariance"])
    sd = np.sqrt(np.diag(cov))
    np.testing.assert_allclose(R, cov / np.outer(sd, sd), rtol=1e-12)
    assert np.all(np.diag(R) == 1.0) and np.all(np.abs(R) <= 1.0 + 1e-12)
    for n in TRUTH:
        assert float(variables[n].mean_) == res["parameters"][n]["value"]
        np.testing.assert_allclose(float(variables[n].std_), res["parameters"][n]["std"], rtol=1e-12)
    # a case without [model.uncertainty] is an input error
    assert main(["reliability", "diana2010-section", "--from-fit", "--wind", "normal:6.5,0.3"]) == 2
    assert "has no [model.uncertainty]" in capsys.readouterr().err


@pytest.mark.slow  # a state-space FORM of the DIANA linearisation: ≈ 35 s CPU
def test_reliability_from_fit_runs_form_on_the_fitted_model(demo_fit, capsys):
    """FORM with the fitted Gaussian and a Normal(6.5, 0.3) m/s wind: the fitted stds are tiny, so the
    wind carries the importance and β = (U_cr − 6.5)/0.3 at the design point, whose U_wind is the fitted
    model's U_cr (the generating model's is 7.2085 m/s, ``jaxaero flutter diana2010-section``)."""
    _, _, out = demo_fit
    code = main(["reliability", str(out / "fitted" / "diana2010-section-fit.toml"), "--from-fit", "--wind",
                 "normal:6.5,0.3", "--samples", "0", "--is-samples", "0", "--no-sorm", "--u-max", "20",
                 "--n-sweep", "20", "--json"])
    res = json.loads(capsys.readouterr().out)
    assert code == 0 and res["form"]["converged"]
    u_star = res["form"]["design_point"]["U_wind"]
    assert abs(u_star - 7.2085) < 0.01
    assert abs(res["form"]["beta"] - (u_star - 6.5) / 0.3) < 1e-3
    assert res["form"]["importance"]["U_wind"] > 0.99


def test_derivatives_mode_recovers_quasi_steady_derivatives_and_writes_a_points_table(tmp_path, capsys):
    """``jaxaero fit --derivatives``: forced records of the linear quasi-steady model (LQS) of the
    diana2010-section deck — torsion at f = 0.8, 1.5 Hz, heave at 1.0, 1.8 Hz, U = 7 m/s, so the pitch and
    heave derivatives sit on different K grids — must give the exact quasi-steady derivatives
    (``QuasiSteadyFlutterDerivatives.from_static``; harmonic least squares over whole cycles is exact for a
    memoryless linear model), leave the derivatives no test excites out (absent), and the written table
    must load as ``kind = "points"``."""
    from jaxaero.aero.derivatives import QuasiSteadyFlutterDerivatives
    from jaxaero.conventions import fd_names
    from jaxaero.io.fd_points import points_report
    from jaxaero.io.records import write_record_csv
    from jaxaero.motion import HarmonicMotion
    from jaxaero.simulate import simulate_forced
    from jaxaero.wind.deterministic import SteadyWind

    case = load_case("diana2010-section")
    lqs = case.force_model("LQS")
    dt, n = 0.005, 1001
    lines = ['[campaign]\nname = "lqs"\ncase = "diana2010-section"\n']
    for i, (f, amp, col) in enumerate([(0.8, (0, 0, 0.02), "theta"), (1.5, (0, 0, 0.02), "theta"),
                                       (1.0, (0, 0.02, 0), "z"), (1.8, (0, 0.02, 0), "z")]):
        res = simulate_forced(lqs, HarmonicMotion(f, amp), SteadyWind(7.0), dt=dt, n_steps=n)
        F, q = np.asarray(res.forces), np.asarray(res.q)
        j = 1 if col == "z" else 2
        write_record_csv(tmp_path / f"r{i}.csv", {"t": np.arange(n) * dt, col: q[:, j], "D": F[:, 0], "L": F[:, 1],
                                                   "M": F[:, 2]})
        lines.append(f'[[record]]\nfile = "r{i}.csv"\nkind = "forced-motion"\nU = 7.0\nalpha0_deg = 3.5\n'
                     f"frequency_hz = {f}\n")
    (tmp_path / "c.toml").write_text("\n".join(lines))
    code = main(["fit", str(tmp_path / "c.toml"), "--derivatives", "--out", str(tmp_path / "fd"), "--json"])
    res = json.loads(capsys.readouterr().out)
    assert code == 0
    qs = QuasiSteadyFlutterDerivatives.from_static(case.static_coefficients, case.alpha0, case.aero_centre)
    names = fd_names()
    for row in res["derivatives"]:
        j = names.index(row["derivative"])
        exact = float(np.asarray(qs(np.array(row["K"])))[j // 6, j % 6])
        assert abs(row["value"] - exact) < 1e-6 * max(1.0, abs(exact)), row
    np.testing.assert_allclose(sorted(res["K"]), 2 * np.pi * np.array([0.8, 1.0, 1.5, 1.8]) / 7.0, rtol=1e-12)
    # the points table: loads as a case's FDs; the derivatives no test excites (y: P1*, P4*, H5*, …) are absent
    src = (tmp_path / "fd" / "lqs-derivatives.csv").read_text()
    assert src.startswith("# flutter derivatives identified") and "derivative,x,value,std" in src
    toml = (pathlib.Path(__file__).parent / "test_fd_points.py").read_text().split('CASE = """')[1].split('"""')[0]
    (tmp_path / "fd" / "points.csv").write_text(src)
    (tmp_path / "fd" / "case.toml").write_text(toml.format(x="K", extra=""))
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        pcase = load_case(tmp_path / "fd" / "case.toml")
    rep = points_report(pcase.flutter_derivatives)
    assert set(rep.absent) == set(res["absent"]) and "P1*" in rep.absent
    np.testing.assert_allclose(rep.K_range, 2 * np.pi * np.array([1.0, 1.5]) / 7.0, rtol=1e-12)


def test_derivatives_mode_input_errors(tmp_path, capsys):
    (tmp_path / "r.csv").write_text("t,theta,D,L,M\n" + "".join(f"{0.1 * k},{0.01 * math.sin(k)},0,0,0\n"
                                                                 for k in range(40)))
    (tmp_path / "c.toml").write_text('[campaign]\ncase = "diana2010-section"\n[[record]]\nfile = "r.csv"\n'
                                     'kind = "forced-motion"\nU = 7.0\nalpha0_deg = 3.5\n')
    assert main(["fit", str(tmp_path / "c.toml"), "--derivatives"]) == 2
    assert "needs the excited frequency: add frequency_hz" in capsys.readouterr().err
    assert main(["fit", str(tmp_path / "c.toml"), "--derivatives", "--free", "beta[2,2]"]) == 2
    assert "--free does not apply" in capsys.readouterr().err
    assert main(["fit", str(tmp_path / "c.toml")]) == 2
    assert "--free: name the option entries" in capsys.readouterr().err


def test_unidentifiable_parameter_is_reported_and_not_sampled(tmp_path, capsys):
    """The sharp latch of the case's DIANA model makes the forces piecewise constant in ψ_threshold (the
    switching instants move with it only through the discrete latch), so its Jacobian column is zero:
    the fit must say "not identifiable" (std inf, no interval), keep β_M3 identified, write an infinite
    variance, and ``reliability --from-fit`` must refuse to sample it."""
    code = main(["fit", "diana-demo-campaign", "--free", "beta[2,2],psi_threshold", "--out", str(tmp_path), "--json"])
    res = json.loads(capsys.readouterr().out)
    assert code == 0 and res["rank"] == 1 and res["n_free"] == 2
    p = res["parameters"]["psi_threshold"]
    assert not p["identified"] and p["std"] is None and p["interval"] is None and p["unit"] == "rad"
    assert res["parameters"]["beta[2,2]"]["identified"]
    case = load_case(tmp_path / "diana2010-section-fit.toml")
    assert math.isinf(np.asarray(case.model_options["uncertainty"]["covariance"])[1, 1])
    assert main(["reliability", str(tmp_path / "diana2010-section-fit.toml"), "--from-fit", "--wind",
                 "normal:6.5,0.3"]) == 2
    assert "psi_threshold: std inf (the fit did not identify it)" in capsys.readouterr().err
