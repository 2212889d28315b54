"""Outputs an engineer reads without asking (issue #31): the flutter mode named by its branch of origin,
readable statuses and results, CLI usage and suggestions, units and labels, docs that render.

Where the expected values come from:

* the flutter mode's name: an independent p-k sweep (``pk_sweep``) of the same system — the branch whose
  damping ratio changes sign is followed back to the lowest speed, where its frequency is a still-air
  frequency of the case (IABSE 1.1a: the torsional 0.278 Hz, not the heave 0.100 Hz);
* printed names and units: the definitions (the RESULTS item names, the SI units of each quantity);
* CSV integer columns: an integer written by ``str(int)`` has no decimal point.
"""

import json

import matplotlib
import numpy as np
import pytest

from jaxaero import flutter as fl
from jaxaero.cli import main
from jaxaero.io import load_case

matplotlib.use("Agg")


def _run(capsys, argv, code=0):
    assert main(argv) == code
    return capsys.readouterr()


# ---------------------------------------------------------------------------------------------------
# 1. the flutter mode named by its branch of origin
# ---------------------------------------------------------------------------------------------------


def test_flutter_mode_named_by_branch_of_origin(capsys, tmp_path):
    case = load_case("iabse-1.1a")
    system = fl.DerivativeSystem(case.structure, case.flutter_derivatives, case.B, case.rho)
    # independent: the p-k branch that goes unstable, followed back to its still-air frequency
    sw = fl.pk_sweep(system, np.linspace(2.0, 80.0, 40))
    zeta = np.asarray(sw.damping_ratio)
    assert np.all(zeta[0] > 0)
    k = int(np.argmax(np.any(zeta < 0, axis=1)))  # the first speed with a growing branch
    assert 77.24 < float(np.asarray(sw.U)[k]) < 80.0  # U_cr = 77.24 m/s (README)
    # of the branches negative there, the one continuous up to it (the heavily damped heave p-k root jumps
    # at 76 m/s and locks onto the torsional one: no p-k root of its own left)
    cand = np.flatnonzero(zeta[k] < 0)
    j = int(cand[np.argmin(np.abs(zeta[k - 1, cand] - zeta[k - 2, cand]))])
    f0 = float(np.asarray(sw.frequency_hz)[0, j])
    f_nat = {name: float(f) for name, f in zip(case.modes, np.asarray(case.structure.natural_frequencies_hz()))}
    origin = min(f_nat, key=lambda n: abs(f_nat[n] - f0))
    assert origin == "theta" and abs(f0 / 0.278 - 1) < 0.02

    plot = tmp_path / "vf.png"
    out = json.loads(_run(capsys, ["flutter", "--json", "--plot", str(plot)]).out)
    assert out["flutter_mode_name"] == origin
    share = out["mode_participation"]
    assert out["energy_dominant_mode"] == max(share, key=share.get) == "z"  # heave carries the energy at U_cr
    assert abs(out["flutter_mode_origin_hz"] - 0.278) < 1e-3
    assert set(out["mode_by_name"]) == {"z", "theta"}
    assert out["units"]["U_cr"] == "m/s" and out["units"]["f_cr"] == "Hz" and out["units"]["K_cr"] == "-"

    text = _run(capsys, ["flutter"]).out
    assert "flutter mode: theta" in text and "0.278 Hz" in text
    assert "z +0.99" in text and "theta -0.04" in text  # the mode vector labelled by mode name
    assert "kinetic-energy shares at U_cr: z 0.790, theta 0.210" in text


def test_flutter_diagram_names_the_flutter_mode():
    import matplotlib.pyplot as plt

    from jaxaero.plotting import plot_flutter_diagram

    U = np.linspace(1, 10, 5)
    f = np.tile([0.1, 0.3], (5, 1))
    z = np.stack([np.full(5, 0.01), np.linspace(0.02, -0.01, 5)], axis=1)
    fig = plot_flutter_diagram(U, f, z, U_cr=7.0, f_cr=0.3, flutter_branch=1, flutter_mode="theta",
                               mode_shares={"z": 0.79, "theta": 0.21}, labels=["z", "theta"])
    texts = [t.get_text() for a in fig.axes for t in a.get_legend().get_texts()]
    assert any("flutter (theta branch) U_cr = 7.00 m/s" in t for t in texts)
    assert any("flutter mode: theta\nenergy shares: z 0.79, theta 0.21" in t.get_text() for t in fig.axes[0].texts)
    assert [line.get_linewidth() for line in fig.axes[0].get_lines()[:2]] == [1.4, 2.2]
    plt.close(fig)


# ---------------------------------------------------------------------------------------------------
# 2. statuses and result objects print their values, units and status names
# ---------------------------------------------------------------------------------------------------


def test_status_prints_its_name():
    import jax
    import jax.numpy as jnp

    from jaxaero._results import RESULTS, where

    assert str(RESULTS.successful) == "successful"
    assert repr(RESULTS.successful) == "RESULTS.successful"
    assert repr(RESULTS.diverged) == f"RESULTS.diverged ({RESULTS[RESULTS.diverged]})"
    batch = where(jnp.array([True, False, True]), RESULTS.diverged, RESULTS.successful)
    assert str(batch) == "shape (3,): successful ×1, diverged ×2"
    seen = []
    jax.jit(lambda s: seen.append(str(s)) or s)(RESULTS.successful)
    assert seen == ["traced"]


def test_result_reprs_show_values_units_and_status():
    import jax.numpy as jnp

    from jaxaero._results import RESULTS
    from jaxaero.flutter.roots import FlutterResult
    from jaxaero.reliability.estimators import MCResult
    from jaxaero.simulate import SimulationResult

    r = FlutterResult(U_cr=jnp.asarray(77.24), omega_cr=jnp.asarray(1.2163), mode=jnp.array([1.0 + 0j, -0.05j]),
                      branch=jnp.asarray(1), U_divergence=jnp.asarray(90.47), status=RESULTS.successful,
                      B=jnp.asarray(31.0), n_unresolved=jnp.asarray(0))
    text = repr(r)
    for piece in ("U_cr=77.24 m/s", "omega_cr=1.2163 rad/s", "U_divergence=90.47 m/s", "status=successful",
                  "B=31 m", "f_cr=0.19358 Hz"):  # f = ω/2π = 1.2163/2π
        assert piece in text
    n = 1000
    sim = SimulationResult(t=jnp.linspace(0, 9.99, n), eta=jnp.zeros((n, 2)), eta_dot=jnp.zeros((n, 2)),
                           q=jnp.zeros((n, 1, 3)), forces=jnp.ones((n, 1, 3)), status=RESULTS.diverged,
                           diverged_step=jnp.asarray(5), final_eta=jnp.zeros(2), final_eta_dot=jnp.zeros(2),
                           final_state=None, n_valid=jnp.asarray(5))
    text = repr(sim)
    assert "t=array(1000,) 0…9.99 s" in text and "status=diverged" in text and "final_state" not in text
    assert "q=array(1000, 1, 3) 0…0 m, m, rad (y, z, θ)" in text
    assert len(text) < 600
    mc = MCResult(pf=0.01, ci=(0.005, 0.02), pf_bounds=(0.01, 0.01), n=1000, n_fail=10, n_undetermined=0,
                  status_counts={"successful": 1000}, g=np.ones(1000), capacity=np.full(1000, 80.0),
                  demand=np.full(1000, 40.0), status=np.zeros(1000, int), outcome=np.zeros(1000, int),
                  seconds=1.5, chunk=256)
    text = repr(mc)
    assert "capacity=array(1000,) 80…80 m/s" in text and "seconds=1.5 s" in text and "beta=2.32635 (-)" in text


# ---------------------------------------------------------------------------------------------------
# 3. CLI: usage and suggestions, plain-text help, units
# ---------------------------------------------------------------------------------------------------


def test_misspelt_flag_gets_subcommand_usage_and_suggestion(capsys):
    with pytest.raises(SystemExit) as e:
        main(["flutter", "--sensitivites"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("usage: jaxaero flutter")
    assert "did you mean --sensitivities?" in err
    with pytest.raises(SystemExit):
        main(["flutter", "--method", "statespace"])
    assert "did you mean 'state-space'?" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["fluter"])
    assert "did you mean 'flutter'?" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["cases", "simulate", "flutter", "buffet", "reliability"])
def test_help_is_plain_text(command, capsys):
    with pytest.raises(SystemExit):
        main([command, "--help"])
    text = capsys.readouterr().out
    assert text.startswith(f"usage: jaxaero {command}")
    for markup in ("`", ":class:", ":func:", ":mod:", ":data:", "**"):
        assert markup not in text, markup


def test_plain_text_strips_roles():
    from jaxaero.cli._parser import plain_text

    assert plain_text(":func:`jaxaero.flutter.in_wind_modes`") == "jaxaero.flutter.in_wind_modes"
    assert plain_text(":class:`~jaxaero._results.RESULTS` ``successful`` **0**") == "RESULTS successful 0"


def test_units_of_sensitivities_and_reliability_inputs():
    from jaxaero.cli.flutter import sensitivity_unit
    from jaxaero.cli.reliability import target_unit

    st = load_case("iabse-1.1a").structure  # modes (z, theta): modal masses per kg/m and kg·m²/m
    assert sensitivity_unit("structure.frequency_hz[1]", st) == "(m/s)/Hz"
    assert sensitivity_unit("structure.modal_mass[0]", st) == "(m/s)/(kg/m)"
    assert sensitivity_unit("structure.modal_mass[1]", st) == "(m/s)/(kg·m²/m)"
    assert sensitivity_unit("rho") == "(m/s)/(kg/m³)" and sensitivity_unit("B") == "(m/s)/m"
    assert target_unit("structure.frequency_hz[1]") == "Hz"
    assert target_unit("structure.damping_ratio[0]") == "-"


# ---------------------------------------------------------------------------------------------------
# 4./5. buffet says "spectral" (not "FD"); CSV integers and units; simulate on a z–θ section
# ---------------------------------------------------------------------------------------------------


def test_buffet_spectral_names_integer_columns_and_units(capsys, tmp_path):
    csv = tmp_path / "b.csv"
    text = _run(capsys, ["buffet", "iabse-1.1a", "--speeds", "30", "--out", str(csv)]).out
    assert "FD" not in text  # FD means flutter derivatives
    assert "spectral = frequency domain" in text and "theta [deg]" in text
    rows = [r for r in csv.read_text().splitlines() if not r.startswith("#")]
    header = rows[0].split(",")
    assert header[:4] == ["U [m/s]", "node", "x [m]", "status_code"]
    assert header[4:] == ["spectral_std_y [m]", "spectral_std_z [m]", "spectral_std_theta [rad]"]
    cells = rows[1].split(",")
    assert cells[1] == "0" and cells[3] == "0"  # integers, written without a decimal point
    out = json.loads(_run(capsys, ["buffet", "iabse-1.1a", "--speeds", "30", "--json"]).out)
    r = out["results"][0]
    assert r["spectral_std"] == r["fd_std"] and out["spectral_model"] == out["fd_model"]  # old keys kept
    # text σ_θ in degrees = JSON σ_θ in rad × 180/π
    sigma_deg = float(text.split("spectral ")[-1].split()[2])
    assert sigma_deg == pytest.approx(np.degrees(r["spectral_std"][2]), rel=1e-3)


def test_simulate_z_theta_section_reports_only_its_dofs(capsys, tmp_path):
    import matplotlib.pyplot as plt

    from jaxaero.io import read_result_csv
    from jaxaero.plotting import plot_result

    csv = tmp_path / "t.csv"
    argv = ["simulate", "tacoma-mataich2025", "--duration", "2", "--out", str(csv)]
    text = _run(capsys, argv).out
    assert "  y " not in text and "rms" not in text
    assert "  z      mean" in text and "deg" in text
    out = json.loads(_run(capsys, [*argv, "--json"]).out)
    assert out["dofs"] == ["z", "theta"] and set(out["std"]) == {"z", "theta"}
    assert out["units"] == {"z": "m", "theta": "rad"}
    cols = read_result_csv(csv)
    # σ about the mean and the mean separately: rms² = mean² + σ² (an identity)
    for k in out["dofs"]:
        assert out["rms"][k] ** 2 == pytest.approx(out["mean"][k] ** 2 + out["std"][k] ** 2, rel=1e-9)
        assert out["std"][k] == pytest.approx(np.std(cols[k]), rel=1e-12)
    # θ in the text in degrees: the JSON's radians × 180/π
    theta_line = next(line for line in text.splitlines() if line.strip().startswith("theta"))
    assert float(theta_line.split("σ")[1].split()[0]) == pytest.approx(np.degrees(out["std"]["theta"]), rel=1e-5)
    assert csv.read_text().splitlines()[1].startswith("t [s],eta_1,eta_2,y [m],z [m],theta [rad],D [N/m]")

    class R:  # a tiny stand-in record
        t = np.linspace(0, 1, 5)
        q = np.zeros((5, 1, 3))
        forces = np.ones((5, 1, 3))

    fig = plot_result(R(), dofs=("z", "theta"))
    labels = [a.get_ylabel() for a in fig.axes]
    assert labels == ["z [m]", "L [N/m]", "θ [deg]", "M [N·m/m]"]
    assert all(a.get_xlabel() in ("", "t [s]") for a in fig.axes)
    plt.close(fig)


# ---------------------------------------------------------------------------------------------------
# 6. defaults consistent with the tool's own checks; neutral-stability wording
# ---------------------------------------------------------------------------------------------------


def test_default_transient_is_three_decay_times_of_the_slowest_mode():
    import argparse

    from jaxaero.buffeting import BuffetingAerodynamics, UnitAdmittance, aeroelastic_eigenvalues
    from jaxaero.cli.buffet import _compare, default_transient

    case = load_case("kavrakov2017-cantilever")
    model = case.force_model(None)
    # independent: the slowest decay 1/min(-Re λ) of the oscillatory aeroelastic eigenvalues at each speed
    taus = []
    for u in (30.0, 40.0, 50.0):
        lam = np.asarray(aeroelastic_eigenvalues(case.structure, BuffetingAerodynamics(model, case.B), u))
        taus.append(1.0 / np.min(-lam.real[lam.imag > 0]))
    t = default_transient([*taus, None])
    assert t == np.ceil(3 * max(taus)) and t >= 3 * max(taus)  # ~111 s, not the old 60 s
    assert default_transient([5.0]) == 60.0  # never below 60 s
    # with the default the tool's own transient check stays quiet
    fd, half = np.array([[1.0, 2.0, 3.0]]), np.array([[0.1, 0.1, 0.1]])
    out = _compare(fd, fd * 0.8, half, model, UnitAdmittance(), "model", {"successful": 8}, 8,
                   argparse.Namespace(transient=t), max(taus))
    assert not any(r.startswith("transient") for r in out["reasons"])
    out = _compare(fd, fd * 0.8, half, model, UnitAdmittance(), "model", {"successful": 8}, 8,
                   argparse.Namespace(transient=60.0), max(taus))
    assert any(r.startswith("transient") for r in out["reasons"])


def test_growth_rate_at_the_stability_limit_reads_as_neutral():
    from types import SimpleNamespace

    from jaxaero.cli.simulate import _divergence_text

    rep = SimpleNamespace(growth_rate=4.253e-09, dt=0.05, dt_limit=1.0)
    text = _divergence_text("physical", rep, 600.0)  # e-folding 2.4e8 s against a 600 s run
    assert text.startswith("neutrally stable") and "stability limit" in text
    grows = _divergence_text("physical", SimpleNamespace(growth_rate=0.1, dt=0.05, dt_limit=1.0), 600.0)
    assert grows.startswith("physical: the linearised system is unstable")


# ---------------------------------------------------------------------------------------------------
# 7. progress bars: on a terminal only, per chunk
# ---------------------------------------------------------------------------------------------------


def test_progress_bar_only_on_a_terminal():
    import io

    from jaxaero._progress import progress_bar, wanted

    class TTY(io.StringIO):
        def isatty(self):
            return True

    pipe, tty = io.StringIO(), TTY()
    assert not wanted(True, pipe) and wanted(True, tty) and not wanted(False, tty)  # --json: enabled=False
    with progress_bar(4, "Monte Carlo", True, unit="sample", stream=pipe) as bar:
        bar.update(4)
    assert pipe.getvalue() == ""  # piped output stays clean
    with progress_bar(4, "Monte Carlo", True, unit="sample", stream=tty) as bar:
        bar.update(2)
        bar.update(2)
    assert "Monte Carlo" in tty.getvalue() and "/4 [" in tty.getvalue()  # drawn (tqdm redraws at its own rate)


def test_monte_carlo_blocks_with_progress_give_the_same_outcomes(monkeypatch):
    import jax
    import jax.numpy as jnp

    import jaxaero._progress as prog
    from jaxaero.reliability import estimators as est

    calls = []

    def evaluate(u):  # a tiny limit state: g = 3 − u0, one outcome per sample
        g = 3.0 - u[0]
        return {"g": g, "outcome": jnp.where(g < 0, 1, 0)}

    ls = type("L", (), {"dim": 1, "evaluate": staticmethod(evaluate)})()
    u = jax.random.normal(jax.random.PRNGKey(0), (1000, 1))
    one = est._evaluate_chunks(ls, u, 64)
    monkeypatch.setattr(prog, "wanted", lambda enabled, stream=None: bool(enabled))
    orig = est._evaluate_chunks
    monkeypatch.setattr(est, "_evaluate_chunks", lambda ls_, ub, c: calls.append(ub.shape) or orig(ls_, ub, c))
    blocks = est._evaluate_with_progress(ls, u, 64, True, "test")
    np.testing.assert_array_equal(np.asarray(blocks["g"]), np.asarray(one["g"]))
    assert len(calls) == 16 and len(set(calls)) == 1  # 16 equal blocks of 64 (one compiled shape)


# ---------------------------------------------------------------------------------------------------
# 8. docs: roles rendered, the getting-started tour generated from the README
# ---------------------------------------------------------------------------------------------------

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]
RAW_ROLE = r":(?:py:)?(?:func|class|mod|meth|attr|data|obj|exc|const):"


def test_roles_hook_renders_sphinx_roles():
    import importlib.util

    spec = importlib.util.spec_from_file_location("docs_hooks", ROOT / "docs" / "hooks.py")
    hooks = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hooks)
    assert hooks.render_roles(":func:<code>strip_tensor</code>") == "<code>strip_tensor</code>"
    assert hooks.render_roles(":class:<code>~jaxaero._results.RESULTS</code>") == "<code>RESULTS</code>"
    assert hooks.render_roles("(:func:`jaxaero.structure.span_model`)") == "(jaxaero.structure.span_model)"
    assert hooks.render_roles("core and :mod:identification)") == "core and identification)"


def test_docs_site_has_no_raw_roles(tmp_path):
    import re
    import subprocess
    import sys

    pytest.importorskip("mkdocs")
    pytest.importorskip("mkdocstrings")
    site = tmp_path / "site"
    run = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-d", str(site)], cwd=ROOT,
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-2000:]
    pages = list((site / "api").rglob("*.html"))
    nav_api = re.findall(r"^\s*- [^:]+: api/(\w+)\.md\s*$", (ROOT / "mkdocs.yml").read_text(), re.M)
    assert len(pages) == len(nav_api) >= 10  # every API page of the nav was built
    raw = {str(p.relative_to(site)): len(re.findall(RAW_ROLE, p.read_text(encoding="utf-8")))
           for p in site.rglob("*.html")}
    assert sum(raw.values()) == 0, {k: v for k, v in raw.items() if v}
    assert "<code>strip_tensor</code>" in (site / "api" / "flutter" / "index.html").read_text(encoding="utf-8")


def test_getting_started_tour_is_the_readme_tour():
    import importlib.util

    spec = importlib.util.spec_from_file_location("sync_tour", ROOT / "scripts" / "sync_tour.py")
    sync = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(sync)
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    doc = (ROOT / "docs" / "getting-started.md").read_text(encoding="utf-8")
    tour = sync.readme_tour(readme)
    assert tour.startswith("```bash\njaxaero cases") and "```python" in tour
    assert tour in doc and sync.generated(doc, tour) == doc  # run scripts/sync_tour.py after editing the README


# ---------------------------------------------------------------------------------------------------
# 9. figures: loop legend, colours, coefficient names; units on the axes
# ---------------------------------------------------------------------------------------------------


def _legend_texts(fig):
    return [t.get_text() for a in fig.axes if a.get_legend() for t in a.get_legend().get_texts()]


def test_loop_fit_legend_distinct_labels_and_colours():
    import types

    import matplotlib.colors as mcolors
    import matplotlib.pyplot as plt

    from jaxaero.plotting import plot_loop_fit

    # 12 loops: 4 amplitudes × 3 mean angles at V* = 7 (a D10-like batch), components D, L, M
    t = np.linspace(0, 2 * np.pi, 40)
    psi = np.deg2rad(np.stack([m + a * np.sin(t) for m in (0.0, 2.0, 4.0) for a in (0.5, 1.0, 1.5, 2.0)]))
    C = np.stack([np.stack([0.1 * p, 2 * p, 0.5 * p], -1) for p in psi])
    data = types.SimpleNamespace(psi=psi, C=C, n=np.full(12, 40), vstar=np.full(12, 7.0), components=("D", "L", "M"))
    fig = plot_loop_fit(data, C)
    labels = [t for t in _legend_texts(fig)[: 12 + 2] if t.startswith("V*")]
    assert len(labels) == 12 and len(set(labels)) == 12  # no repeated "V* = 7"
    assert "V* = 7, ψ = 2° ± 1.5°" in labels  # mean angle and amplitude (deg) tell them apart
    colours = {mcolors.to_hex(line.get_color()) for line in fig.axes[0].lines[:24:2]}
    assert len(colours) == 12
    assert [a.get_ylabel() for a in fig.axes] == ["C_D [-]", "C_L [-]", "C_M [-]"]  # not "D [-]"
    assert all(a.get_xlabel() == "angle of attack ψ [deg]" for a in fig.axes)
    plt.close(fig)


def test_sigma_figures_show_theta_in_degrees(capsys, tmp_path):
    import matplotlib.pyplot as plt

    import jaxaero.plotting as plotting

    seen = {}
    orig = plotting.plot_sigma_along_span

    def spy(x, sigma, labels, units=None, **kw):
        seen.update(units=tuple(units), sigma=sigma)
        return orig(x, sigma, labels, units, **kw)

    plotting.plot_sigma_along_span = spy
    try:
        out = json.loads(_run(capsys, ["buffet", "iabse-1.1a", "--speeds", "20", "30", "--json",
                                       "--plot", str(tmp_path / "s.png")]).out)
    finally:
        plotting.plot_sigma_along_span = orig
    assert seen["units"] == ("m", "m", "deg")
    curve = next(iter(seen["sigma"].values()))
    np.testing.assert_allclose(curve[:, 2], np.degrees([r["spectral_std"][2] for r in out["results"]]), rtol=1e-12)
    plt.close("all")


def test_misspelt_values_get_suggestions(capsys):
    assert main(["flutter", "--method", "state-space", "--model", "lqss"]) == 2
    assert "(did you mean 'LQS'?)" in capsys.readouterr().err
    assert main(["reliability", "--wind", "gumbell:45,5", "--samples", "0"]) == 2
    assert "(did you mean 'gumbel'?)" in capsys.readouterr().err


def test_reliability_text_prints_units_of_inputs_and_design_point(capsys, monkeypatch):
    from types import SimpleNamespace

    import jaxaero.reliability as rl

    # the FORM search itself is tested in tests/test_reliability.py; here only what is printed of it
    monkeypatch.setattr(rl, "FlutterLimitState", lambda *a, **k: None)
    fake = SimpleNamespace(beta=3.5752, pf=1.75e-4, converged=True, n_iter=7, u_star=np.zeros(2),
                           x_star={"f_t": 0.27314, "U_wind": 75.705}, importance=np.array([0.029, 0.971]))
    monkeypatch.setattr(rl, "form", lambda ls: fake)
    argv = ["reliability", "--wind", "gumbel:45,5", "--random", "f_t=normal:0.278,0.008@structure.frequency_hz[1]",
            "--samples", "0", "--is-samples", "0", "--no-sorm"]
    text = _run(capsys, argv).out
    assert "Normal(mean=0.278, std=0.008) [Hz]" in text and "[]" not in text
    assert "design point: f_t = 0.27314 Hz, U_wind = 75.705 m/s" in text
