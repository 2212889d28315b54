"""``jaxaero stability``, called in-process (tests/test_cli.py style)."""

import json

import pytest

from jaxaero.cli import main


@pytest.fixture(scope="module")
def k17(tmp_path_factory):
    """K17 cantilever with QS at 150 (below flutter) and 165 m/s (past it): JSON and the figure."""
    import contextlib
    import io

    plot = tmp_path_factory.mktemp("stab") / "bif.png"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["stability", "kavrakov2017-cantilever", "--model", "QS", "--speeds", "150", "165",
                   "--u-max", "200", "--n-points", "8", "--json", "--plot", str(plot)])
    return rc, json.loads(buf.getvalue()), plot


def test_k17_qs_limit_cycles_past_flutter(k17):
    rc, out, plot = k17
    assert rc == 0 and out["model"] == "QS" and plot.stat().st_size > 0
    for key in ("hopf_speed", "fold_speed", "branches", "criticality", "critical_speed", "speeds"):
        assert key in out
    # the Hopf point of QS at the deflected equilibrium lies near the still-deck linear flutter speed
    # (154.0 m/s from flutter_speed on QuasiSteadySystem; the static twist is ~0.1 deg, so within 1 %)
    assert out["hopf_speed"] == pytest.approx(154.0, rel=0.01)
    assert out["criticality"] == "supercritical" and out["fold_speed"] is None
    br = out["branches"][0]
    assert set(br["amplitude"]) == {"y", "z", "theta"} and len(br["U"]) == len(br["period"]) == len(br["stable"])
    assert all(s == "successful" for s in br["status"])
    below, above = out["speeds"]
    # below the Hopf speed: stable equilibrium and no limit cycle; past it: unstable equilibrium, one stable
    # cycle whose torsional amplitude grows with U from zero at U_H (K17: LCOs past flutter)
    assert below["equilibrium_stable"] and below["rightmost_eigenvalue"]["re"] < 0 and not below["limit_cycles"]
    assert not above["equilibrium_stable"] and above["rightmost_eigenvalue"]["re"] > 0
    (cyc,) = above["limit_cycles"]
    assert cyc["stable"] and cyc["status"] == "successful" and cyc["amplitude"]["theta"] > 0.01
    # the cycle's period is near that of the critical pair, 2π/Im λ (within 5 %)
    assert cyc["period"] == pytest.approx(1 / out["hopf_frequency_hz"], rel=0.05)


def test_stability_rejects_bad_input(capsys):
    assert main(["stability", "kavrakov2017-cantilever", "--speeds", "-3"]) == 2
    assert "--speeds" in capsys.readouterr().err
