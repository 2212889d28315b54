"""The buffeting workflow through the CLI (issue 14 items 1–3, 8; issue 15 item 2): `jaxaero buffet CASE`
with the wind in `[turbulence]`, the admittance in `[aero.admittance]`, span models from a modes CSV,
frequency-domain by default, Monte Carlo on request with the comparison explained, UNSTABLE above U_cr.

Reference numbers: the IABSE TG3.1 step 1.1a benchmark RMS responses (docs/reference-values.md#iabse-1-1a-buffeting);
the state-space flutter speed of the K17 cantilever QS model (an independent computation:
``jaxaero flutter --method state-space``); the Monte Carlo interval (statistics); physical invariants
(mirror symmetry of σ along a symmetric girder, zero σ at simply supported ends).
"""

import json
import math
import pathlib
import shutil

import numpy as np
import pytest

from jaxaero.cli import main
from jaxaero.io import embedded_case_path, load_case

# docs/reference-values.md#iabse-1-1a-buffeting (IABSE TG3.1 superstructure benchmark, step 1.1a): benchmark RMS
# responses (frequency domain) at U = 15, 30, 45, 60, 75 m/s, "vertical 0.2603, 0.7780, 1.3404, 2.1601, 4.4848 m;
# torsional·B/2 0.0419, 0.2027, 0.4792, 0.9306, 2.8414 m", tolerance vertical 10 %, torsional 20 %.
IABSE_U = [15.0, 30.0, 45.0, 60.0, 75.0]
IABSE_Z = [0.2603, 0.7780, 1.3404, 2.1601, 4.4848]
IABSE_TB2 = [0.0419, 0.2027, 0.4792, 0.9306, 2.8414]
IABSE_B = 31.0


def _json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def _copy_case(tmp_path, name, extra_files=()):
    src = embedded_case_path(name)
    for f in extra_files:
        shutil.copy(src.parent / f, tmp_path / f)
    dst = tmp_path / f"{name}.toml"
    dst.write_text(src.read_text())
    return dst


def _error(capsys, argv):
    assert main(argv) == 2
    return capsys.readouterr().err


# ------------------------------------------------------------------------------------------------
# item 1: Davenport admittance in both readings, IABSE 1.1a through the CLI
# ------------------------------------------------------------------------------------------------


def test_iabse_11a_rms_within_benchmark_tolerances_through_the_cli(capsys):
    # the embedded case carries the benchmark's [turbulence] (I_w 5 %, L_w 20 m, I_u 0), the IABSE reading
    # of Davenport's admittance and the Theodorsen FDs as self-excited forces
    out = _json(capsys, ["buffet", "iabse-1.1a", "--json"])
    assert out["admittance"] == "iabse" and out["self_excited"] == "fd" and out["samples"] == 0
    assert [r["U"] for r in out["results"]] == IABSE_U
    for r, z_ref, t_ref in zip(out["results"], IABSE_Z, IABSE_TB2):
        assert r["status"] == "successful"
        _, z, theta = r["fd_std"]
        assert abs(z / z_ref - 1) <= 0.10, (r["U"], z, z_ref)
        assert abs(theta * IABSE_B / 2 / t_ref - 1) <= 0.20, (r["U"], theta * IABSE_B / 2, t_ref)


# ------------------------------------------------------------------------------------------------
# item 2: wind and admittance from the case file, no silent defaults, frequency domain by default
# ------------------------------------------------------------------------------------------------


def test_buffet_defaults_to_frequency_domain_and_flags_override_the_file(capsys):
    out = _json(capsys, ["buffet", "kavrakov2017-cantilever", "--json"])
    assert out["samples"] == 0 and all("mc_std" not in r for r in out["results"])
    assert [r["U"] for r in out["results"]] == [25.0, 50.0, 75.0]  # [turbulence] speeds
    assert out["f_max_hz"] == pytest.approx(5 * 0.913)  # 5 × the highest natural frequency (K17 §4: 0.913 Hz)
    assert "I_v = 0" in out["turbulence"] and "QS linearised" in out["fd_model"]
    base = ["buffet", "kavrakov2017-cantilever", "--speeds", "40", "--json"]
    ref = _json(capsys, base)["results"][0]["fd_std"]
    # I_u = 0: only w acts; the response drops (u forces every DOF) but stays finite and > 0
    w_only = _json(capsys, base + ["--intensity", "0", "0", "0.06"])["results"][0]["fd_std"]
    assert all(0 < a < b for a, b in zip(w_only, ref))
    # doubling every intensity doubles every σ (linear frequency-domain analysis: σ ∝ I)
    double = _json(capsys, base + ["--intensity", "0.24", "0", "0.12"])["results"][0]["fd_std"]
    np.testing.assert_allclose(double, 2 * np.asarray(ref), rtol=1e-9)


def test_no_wind_and_no_admittance_are_clear_errors(capsys, tmp_path):
    # tacoma-mataich2025 has neither [turbulence] nor [aero.admittance]: nothing is assumed
    err = _error(capsys, ["buffet", "tacoma-mataich2025", "--speeds", "10"])
    assert "no [turbulence] section and no --intensity / --length-scale" in err
    err = _error(capsys, ["buffet", "tacoma-mataich2025", "--speeds", "10", "--intensity", "0.1", "0", "0.05",
                          "--length-scale", "100", "1", "30"])
    assert "no aerodynamic admittance given" in err and "--admittance" in err
    err = _error(capsys, ["buffet", "kavrakov2017-cantilever", "--intensity", "0", "0", "0"])
    assert "every turbulence intensity is zero" in err
    err = _error(capsys, ["buffet", "kavrakov2017-cantilever", "--intensity", "0.1", "-0.1", "0.05"])
    assert "--intensity: v = -0.1" in err
    p = _copy_case(tmp_path, "kavrakov2017-cantilever", ["kavrakov2017-cantilever-static.csv"])
    text = p.read_text().replace("speeds = [25.0, 50.0, 75.0]\n", "")
    p.write_text(text)
    err = _error(capsys, ["buffet", str(p)])
    assert "no mean wind speed" in err and "--speeds" in err


def _case_with(tmp_path, old, new):
    p = _copy_case(tmp_path, "kavrakov2017-cantilever", ["kavrakov2017-cantilever-static.csv"])
    text = p.read_text()
    assert old in text
    p.write_text(text.replace(old, new))
    return p


@pytest.mark.parametrize(
    "old,new,message",
    [
        ("[turbulence.v]\nintensity = 0.0\n", "", "[turbulence.v]: required section is missing"),
        ("intensity = 0.12\nlength_scale = 140.0\n", "intensity = 0.12\n",
         "[turbulence.u] length_scale = None: required for a von-karman component with intensity > 0"),
        ("speeds = [25.0, 50.0, 75.0]\n", "speeds = [25.0, 50.0]\nU = 30.0\n", "U / speeds: give one of them"),
        ("speeds = [25.0, 50.0, 75.0]\n", "speeds = [25.0, -50.0]\n",
         "[turbulence] speeds = [25.0, -50.0]: must be > 0"),
        ("[turbulence.v]\nintensity = 0.0\n", "[turbulence.v]\nintensity = -0.1\n", "[turbulence.v] intensity = -0.1"),
        ("spectrum = \"von-karman\"\n", "spectrum = \"karman\"\n", "[turbulence] spectrum = 'karman': unknown value"),
        ("decay = 8.0\n\n[turbulence.v]", "decay = 8.0\nlenght_scale = 3.0\n\n[turbulence.v]",
         "[turbulence.u] lenght_scale = 3.0: unknown key"),
        ('kind = "unit"\n', 'kind = "davenport-amplitud"\n', "[aero.admittance] kind = 'davenport-amplitud': unknown"),
        ('kind = "unit"\n', 'kind = "sears"\nforces = "LX"\n', "[aero.admittance] forces = 'LX'"),
    ],
)
def test_turbulence_and_admittance_errors_name_file_field_and_value(tmp_path, old, new, message):
    p = _case_with(tmp_path, old, new)
    with pytest.raises(ValueError) as e:
        load_case(p)
    assert "kavrakov2017-cantilever.toml" in str(e.value) and message in str(e.value), str(e.value)


def test_turbulence_per_component_kinds_and_directional_coherence(tmp_path):
    # a Kaimal v next to von Kármán u and w; a per-direction decay gives the exponential model of C22 eq. 2a
    from jaxaero.wind import ExponentialCoherence, KaimalSpectrum, VonKarmanSpectrum

    p = _case_with(tmp_path, "[turbulence.v]\nintensity = 0.0\n",
                   "[turbulence.v]\nintensity = 0.08\nspectrum = \"kaimal\"\nheight = 60.0\ndecay = [3.0, 6.5, 6.5]\n")
    turb = load_case(p).turbulence
    spec, coh = turb.spectrum(), turb.coherence()
    assert isinstance(coh, ExponentialCoherence)
    np.testing.assert_allclose(np.asarray(coh.decay)[1], [3.0, 6.5, 6.5])
    np.testing.assert_allclose(np.asarray(coh.decay)[0], [8.0, 8.0, 8.0])  # Davenport: same C in every direction
    f = np.array([0.05, 0.3])
    S = np.asarray(spec.one_sided_psd_hz(f, 40.0))
    vk = np.asarray(VonKarmanSpectrum((0.12, 0.0, 0.06), (140.0, 1.0, 56.0)).one_sided_psd_hz(f, 40.0))
    ka = np.asarray(KaimalSpectrum((0.0, 0.08, 0.0), 60.0).one_sided_psd_hz(f, 40.0))
    np.testing.assert_allclose(S[:, [0, 2]], vk[:, [0, 2]], rtol=1e-14)
    np.testing.assert_allclose(S[:, 1], ka[:, 1], rtol=1e-14)
    np.testing.assert_allclose(np.asarray(spec.intensity), [0.12, 0.08, 0.06])


def test_tabulated_admittance_conventions(tmp_path):
    # amplitude table in exp(-iωt) is conjugated on read; a squared table is applied as sqrt(|χ|²); pairs
    # without columns are quasi-steady (χ = 1); x = "fhat" is converted to K = 2π f̂
    p = _case_with(tmp_path, 'kind = "unit"\n',
                   'kind = "table"\nfile = "adm.csv"\nx = "fhat"\nconvention = "amplitude"\n'
                   'time_dependence = "exp(-iwt)"\nextrapolation = "clamp"\n')
    (tmp_path / "adm.csv").write_text("# test table\nfhat,Lw_re,Lw_im\n0.01,1.0,0.1\n0.1,0.8,0.2\n0.5,0.5,0.3\n"
                                      "1.0,0.3,0.2\n")
    spec = load_case(p).admittance
    assert spec.kind == "table" and spec.pairs == ("Lw",)
    chi = np.asarray(spec.admittance(np.array([0.1 * 40.0 / 33.15]), 40.0, 33.15))  # f̂ = 0.1 exactly
    assert chi[0, 1, 2] == pytest.approx(0.8 - 0.2j, rel=1e-12)
    assert chi[0, 2, 2] == 1.0 and chi[0, 1, 0] == 1.0
    p2 = _case_with(tmp_path, 'kind = "unit"\n', 'kind = "table"\nfile = "adm2.csv"\nx = "K"\nconvention = "squared"\n')
    (tmp_path / "adm2.csv").write_text("K,Mw\n0.1,1.0\n0.5,0.64\n1.0,0.25\n2.0,0.09\n")
    chi = np.asarray(load_case(p2).admittance.admittance(np.array([0.5 * 40.0 / (2 * math.pi * 33.15)]), 40.0, 33.15))
    assert chi[0, 2, 2] == pytest.approx(0.8, rel=1e-12)
    (tmp_path / "adm2.csv").write_text("K,Mw\n0.1,1.0\n0.5,-0.64\n1.0,0.25\n2.0,0.09\n")
    with pytest.raises(ValueError, match=r"adm2.csv .*column 'Mw': \|chi\|\^2 must be >= 0, got -0.64 at K = 0.5"):
        load_case(p2)
    # (the same file name: rewrite the amplitude case)
    p = _case_with(tmp_path, 'kind = "unit"\n', 'kind = "table"\nfile = "adm.csv"\nx = "fhat"\n'
                   'convention = "amplitude"\ntime_dependence = "exp(+iwt)"\n')
    (tmp_path / "adm.csv").write_text("fhat,Lw_re\n0.01,1.0\n0.1,0.8\n0.5,0.5\n1.0,0.3\n")
    with pytest.raises(ValueError, match="give both columns Lw_re and Lw_im"):
        load_case(p)


# ------------------------------------------------------------------------------------------------
# item 3: span models
# ------------------------------------------------------------------------------------------------


@pytest.mark.slow  # ≥ 15 s under load (compilation-bound); CI runs it in the slow pass
def test_span_case_keeps_node_coordinates_and_reports_sigma_per_node(capsys, tmp_path):
    case = load_case("span-girder-demo")
    x = np.linspace(0.0, 600.0, 21)  # the x column of span-girder-demo-modes.csv
    np.testing.assert_allclose(case.node_coordinates, x)
    csv_path, png = tmp_path / "sigma.csv", tmp_path / "sigma.png"
    out = _json(capsys, ["buffet", "span-girder-demo", "--speeds", "30", "--json", "--out", str(csv_path),
                         "--plot", str(png)])
    np.testing.assert_allclose(out["node_x"], x)
    std = np.asarray(out["results"][0]["fd_std"])
    assert std.shape == (21, 3) and out["results"][0]["status"] == "successful"
    # invariants: simply supported ends do not move; the girder, its modes and the homogeneous wind are
    # mirror-symmetric about mid-span, so σ(x) = σ(L − x) (symmetric/antisymmetric mode cross-spectra vanish)
    assert np.abs(std[[0, -1]]).max() < 1e-12 * std.max()
    np.testing.assert_allclose(std, std[::-1], rtol=1e-6, atol=1e-12 * std.max())
    assert np.all(std[10] > 0)
    rows = np.loadtxt(csv_path, delimiter=",", comments="#", skiprows=3)
    assert rows.shape == (21, 7)
    np.testing.assert_allclose(rows[:, 2], x)
    np.testing.assert_allclose(rows[:, 4:7], std, rtol=1e-12)
    assert png.stat().st_size > 1000


@pytest.mark.slow  # ~50 s CPU: the 21-node double-indexed wind field (per member) and the ensemble compile
def test_span_case_monte_carlo_agrees_with_frequency_domain_through_the_cli(capsys):
    # acceptance (issue 14): the time-domain ensemble of the linear LQS span case (χ = 1 both ways) has the
    # frequency-domain σ inside its Monte Carlo interval at every node and DOF that responds.  8 members of
    # 120 s after a 120 s start-up (≈ 2.4 decay times of the slowest mode, ζ = 2 % at 0.12 Hz).  The test
    # allows 3.5 standard errors (a 95 % interval is 1.96 SE: with 57 correlated node/DOF values tested at
    # once some would leave a 95 % band by chance); the CLI's own 95 % verdict is reported alongside.
    argv = ["buffet", "span-girder-demo", "--speeds", "30", "--samples", "8", "--duration", "120", "--transient", "120",
            "--dt", "0.1", "--fmax", "1.5", "--admittance", "unit", "--json"]
    r = _json(capsys, argv)["results"][0]
    fd, mc, half = (np.asarray(r[k]) for k in ("fd_std", "mc_std", "mc_ci95"))
    assert r["mc_status"]["successful"] == 8
    moving = fd > 1e-9 * fd.max(axis=0)
    assert moving.sum() == 19 * 3
    assert np.all(np.abs(mc - fd)[moving] <= (3.5 / 1.96) * half[moving])
    assert np.all(half[moving] / mc[moving] < 0.15)  # the interval is informative (not trivially wide)
    assert isinstance(r["comparison"]["all_within"], bool)


# ------------------------------------------------------------------------------------------------
# item 8: what each number is; issue 15.2: UNSTABLE above U_cr
# ------------------------------------------------------------------------------------------------


@pytest.mark.slow  # long reproduction (≈8 s on 2 cores): `pytest -m slow` in CI (#17)
def test_monte_carlo_outside_its_interval_is_explained(capsys):
    # K17 cantilever, QS model: the frequency-domain σ_θ is the linearised model's, the Monte Carlo the
    # nonlinear QS model's (README tour: −25 % at 40 m/s, far outside the interval); the output says so,
    # with the labels of both numbers.  (Like with like — LQS on both sides — agrees: tests/test_ensemble.py;
    # the verdict logic for every reason: test_comparison_names_every_difference_between_the_two_numbers.)
    base = ["buffet", "kavrakov2017-cantilever", "--speeds", "40", "--samples", "4", "--duration", "100"]
    out = _json(capsys, base + ["--json"])
    assert "QS linearised about the mean state" in out["fd_model"] and "nonlinear" in out["mc_model"]
    r = out["results"][0]
    cmp = r["comparison"]
    assert cmp["within_interval"][2] is False and not cmp["all_within"]
    assert r["mc_std"][2] < 0.85 * r["fd_std"][2]
    assert any(reason.startswith("nonlinearity") for reason in cmp["reasons"])
    assert main(base) == 0
    text = capsys.readouterr().out
    # the frequency-domain line is called "spectral" (issue #31: "FD" means flutter derivatives elsewhere)
    assert "spectral = frequency domain: QS linearised" in text
    assert "MC = time-domain Monte Carlo: QS (nonlinear)" in text
    assert "MC outside its interval around the spectral σ" in text and "nonlinearity" in text


@pytest.mark.slow  # ≥ 15 s under load (compilation-bound); CI runs it in the slow pass
def test_buffet_above_flutter_prints_unstable(capsys):
    # issue 15.2: K17 cantilever QS (linearised) flutters at U_cr ≈ 154 m/s (state space); 150 m/s is a
    # stationary response, 200 m/s is not: status unstable, σ null, the CLI prints UNSTABLE (U > U_cr ≈ …)
    from jaxaero.flutter import QuasiSteadySystem, flutter_speed

    case = load_case("kavrakov2017-cantilever")
    u_cr = float(flutter_speed(QuasiSteadySystem(case.structure, case.force_model()), 300.0).U_cr)
    assert u_cr == pytest.approx(154.0, abs=0.5)  # issue 15: "U_cr 154 m/s state space"
    out = _json(capsys, ["buffet", "kavrakov2017-cantilever", "--speeds", "150", "200", "--json"])
    r150, r200 = out["results"]
    assert r150["status"] == "successful" and all(math.isfinite(v) for v in r150["fd_std"])
    assert r200["status"] == "unstable" and r200["fd_std"] is None and r200["growth_rate"] > 0
    assert r200["U_cr"] == pytest.approx(u_cr, rel=1e-6)
    assert main(["buffet", "kavrakov2017-cantilever", "--speeds", "200"]) == 0
    assert f"UNSTABLE (U > U_cr ≈ {u_cr:.4g} m/s)" in capsys.readouterr().out


def test_output_paths_are_checked_before_the_run(capsys, tmp_path):
    err = _error(capsys, ["buffet", "kavrakov2017-cantilever", "--out", str(tmp_path / "nope" / "x.csv")])
    assert "--out" in err and "does not exist" in err


def test_modal_case_without_file_has_no_coordinates():
    # the section cases have no node coordinates (one node); only mode_shapes_file gives them
    assert load_case("kavrakov2017-cantilever").node_coordinates is None
    assert pathlib.Path(embedded_case_path("span-girder-demo")).with_name("span-girder-demo-modes.csv").is_file()


def test_comparison_names_every_difference_between_the_two_numbers():
    # the verdict logic on given numbers: inside → no reasons; outside → each difference that applies
    import argparse

    from jaxaero.buffeting import SearsAdmittance, UnitAdmittance
    from jaxaero.cli.buffet import _compare

    case = load_case("kavrakov2017-cantilever")
    qs, lqs = case.force_model("QS"), case.force_model("LQS")
    fd = np.array([[1.0, 2.0, 3.0]])
    half = np.array([[0.1, 0.1, 0.1]])
    args = argparse.Namespace(transient=60.0)
    ok = {"successful": 8}
    inside = _compare(fd, fd + 0.05, half, lqs, UnitAdmittance(), "model", ok, 8, args, 10.0)
    assert inside == {"within_interval": [True, True, True], "all_within": True, "reasons": []}
    out = _compare(fd, fd * 0.8, half, qs, SearsAdmittance(), "fd", {"successful": 6}, 8, args, 100.0)
    assert out["within_interval"] == [False, False, False]
    kinds = [r.split(":")[0] for r in out["reasons"]]
    assert kinds == ["nonlinearity", "admittance", "self-excited forces", "transient", "only 6 of 8 members succeeded"]
    chance = _compare(fd, fd * 0.8, half, lqs, UnitAdmittance(), "model", ok, 8, args, 10.0)
    assert chance["reasons"][0].startswith("chance")
    # a DOF without response (σ_FD = 0, e.g. y of a z-θ section) is not judged
    zero = _compare(np.array([[0.0, 2.0, 3.0]]), np.array([[1e-3, 2.0, 3.0]]), half, lqs, UnitAdmittance(), "model",
                    ok, 8, args, 10.0)
    assert zero["all_within"]
