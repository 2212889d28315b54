"""Measured records and campaign files (issue #27): ``jaxaero.io.records``.

References: every bad record must be refused with the file, column and line named; a cubic spline
with not-a-knot ends reproduces a cubic polynomial exactly (so :class:`SampledMotion` must return the
exact q, q̇, q̈ of a cubic motion); the second-difference noise estimate is unbiased for white noise on a
signal smooth at the sampling scale (Δ² of white noise of variance σ² has variance 6σ²); a record made
by the simulator from the case's own model and read back must be predicted by that model to the
rounding of the CSV digits.
"""

import math

import jax
import numpy as np
import pytest

from jaxaero.io import load_case
from jaxaero.io.records import (
    SampledMotion,
    build_records,
    estimate_noise,
    load_campaign,
    read_record,
    write_record_csv,
    write_record_hdf5,
)

jax.config.update("jax_enable_x64", True)


def _csv(path, text):
    path.write_text(text)
    return path


GOOD = "# a comment line\nt,theta,M\n0.0,0.0,1.0\n0.1,0.01,1.1\n0.2,0.02,1.2\n0.3,0.03,1.3\n"


def test_good_record_is_read_and_time_shifted(tmp_path):
    p = _csv(tmp_path / "r.csv", GOOD.replace("0.0,0.0", "5.0,0.0").replace("0.1,0.01", "5.1,0.01")
             .replace("0.2,0.02", "5.2,0.02").replace("0.3,0.03", "5.3,0.03"))
    rec = read_record(p, "forced-motion")
    np.testing.assert_allclose(rec.columns["t"], [0.0, 0.1, 0.2, 0.3], atol=1e-12)
    assert math.isclose(rec.dt, 0.1) and rec.n == 4


@pytest.mark.parametrize("kind,text,match", [
    ("forced-motion", "t,theta,Moment\n0,0,1\n0.1,0,1\n0.2,0,1\n", "unknown column 'Moment'"),
    ("free-decay", "t,theta,M\n0,0,1\n0.1,0,1\n0.2,0,1\n", "column 'M' is not used by a 'free-decay' record"),
    ("forced-motion", "time,theta,M\n0,0,1\n0.1,0,1\n0.2,0,1\n", "unknown column 'time'"),
    ("forced-motion", "theta,M\n0,1\n0,1\n0,1\n", "required column 't'"),
    ("forced-motion", "t,theta\n0,1\n0.1,1\n0.2,1\n", "needs at least one of the columns D, L, M"),
    ("buffeting", "t,theta\n0,1\n0.1,1\n0.2,1\n", "needs at least one of the columns u, v, w"),
    ("forced-motion", "t,theta,M\n0,0,1\n0.1,nan,1\n0.2,0,1\n", "column 'theta', line 3: nan is not a finite"),
    ("forced-motion", "t,theta,M\n0,0,1\n0.1,0,abc\n0.2,0,1\n", "column 'M', line 3: 'abc' is not a number"),
    ("forced-motion", "t,theta,M\n0,0,1\n0.1,0\n0.2,0,1\n", "line 3: expected 3 cells"),
    ("forced-motion", "t,theta,M\n0,0,1\n0.2,0,1\n0.1,0,1\n0.3,0,1\n", "column 't', line 4: time 0.1 s does not "),
    ("forced-motion", "t,theta,M\n0,0,1\n0.1,0,1\n0.2,0,1\n0.35,0,1\n0.4,0,1\n", "column 't', line 5: step"),
    ("forced-motion", "t,theta,M,M\n0,0,1,1\n0.1,0,1,1\n0.2,0,1,1\n", "column 'M' appears more than once"),
    ("forced-motion", "t,theta,M\n0,0,1\n0.1,0,1\n", "2 data rows"),
    ("forced-motion", "# only a comment\n", "no header line"),
])
def test_bad_records_name_file_column_and_line(tmp_path, kind, text, match):
    p = _csv(tmp_path / "bad.csv", text)
    with pytest.raises(ValueError, match=match) as e:
        read_record(p, kind, origin="from c.toml [[record]] 1")
    assert str(e.value).startswith("bad.csv (from c.toml [[record]] 1)")


def test_missing_file_and_bad_kind(tmp_path):
    with pytest.raises(ValueError, match="file not found"):
        read_record(tmp_path / "nope.csv", "free-decay")
    with pytest.raises(ValueError, match="kind = 'forced'"):
        read_record(_csv(tmp_path / "r.csv", GOOD), "forced")


def test_hdf5_record_and_its_errors(tmp_path):
    h5py = pytest.importorskip("h5py")
    with h5py.File(tmp_path / "r.h5", "w") as fh:
        fh["t"] = np.arange(5) * 0.1
        fh["theta"] = np.zeros(5)
        fh["M"] = np.ones(5)
    rec = read_record(tmp_path / "r.h5", "forced-motion")
    assert rec.n == 5
    # the writer and the CSV route read the same record
    cols = {"t": np.arange(6) * 0.1 + 2.0, "z": np.linspace(0, 0.01, 6), "L": np.cos(np.arange(6.0))}
    write_record_hdf5(tmp_path / "w.h5", cols, comment="test")
    write_record_csv(tmp_path / "w.csv", cols)
    a, b = read_record(tmp_path / "w.h5", "forced-motion"), read_record(tmp_path / "w.csv", "forced-motion")
    for c in ("t", "z", "L"):
        np.testing.assert_allclose(a.columns[c], b.columns[c], rtol=1e-9, atol=1e-12)
    with h5py.File(tmp_path / "bad.h5", "w") as fh:
        fh["t"] = np.arange(5) * 0.1
        fh["M"] = np.ones(4)
        fh["theta"] = np.zeros(5)
    with pytest.raises(ValueError, match="column 'M' has 4 rows but column 't' has 5"):
        read_record(tmp_path / "bad.h5", "forced-motion")
    with h5py.File(tmp_path / "nan.h5", "w") as fh:
        fh["t"] = np.arange(5) * 0.1
        fh["M"] = np.array([1.0, 1.0, np.nan, 1.0, 1.0])
        fh["theta"] = np.zeros(5)
    with pytest.raises(ValueError, match="column 'M', row 3"):
        read_record(tmp_path / "nan.h5", "forced-motion")


def test_sampled_motion_is_exact_for_a_cubic():
    dt = 0.05
    t = np.arange(40) * dt
    a = np.array([[0.01, 0.2, -0.3, 0.05], [0.0, 0.0, 0.0, 0.0], [0.02, -0.1, 0.04, 0.01]])  # q = a0 + a1 t + …

    def q(tt):
        return np.stack([np.polyval(r[::-1], tt) for r in a], axis=-1)

    m = SampledMotion(q(t), dt)
    tq = np.array([0.013, 0.5, 1.234, 1.95, 2.0])  # inside, at a knot, last interval and up to n·dt
    for tt in tq:
        kin = m.evaluate(tt)
        np.testing.assert_allclose(np.asarray(kin.q), q(tt), atol=1e-12)
        qd = np.array([np.polyval(np.polyder(r[::-1]), tt) for r in a])
        qdd = np.array([np.polyval(np.polyder(r[::-1], 2), tt) for r in a])
        np.testing.assert_allclose(np.asarray(kin.qdot), qd, atol=1e-11)
        np.testing.assert_allclose(np.asarray(kin.qddot), qdd, atol=1e-9)


def test_noise_estimate_recovers_white_noise_level():
    rng = np.random.default_rng(0)
    t = np.arange(4000) * 0.01
    x = 3.0 * np.sin(2 * np.pi * 1.0 * t) + 0.02 * rng.standard_normal(t.size)
    assert abs(estimate_noise(x) / 0.02 - 1) < 0.05  # 4000 samples: sampling error of the MAD ~ 2 %


CAMPAIGN = """[campaign]
name = "c"
{head}
[[record]]
file = "r.csv"
kind = "{kind}"
U = 7.0
alpha0_deg = 3.5
{extra}
"""


def _campaign(tmp_path, extra="", kind="forced-motion", head="", text=GOOD):
    _csv(tmp_path / "r.csv", text)
    p = tmp_path / "c.toml"
    p.write_text(CAMPAIGN.format(extra=extra, kind=kind, head=head))
    return p


@pytest.mark.parametrize("extra,match", [
    ("speed = 3", r"\[record #1\] speed = 3: unknown key"),
    ("noise = [0.1, 0.2]", "noise = \\[0.1, 0.2\\]: expected \"estimate\", a number or 1 numbers"),
    ("noise = -1.0", "noise levels must be finite and > 0"),
    ("noise = \"guess\"", "noise"),
    ("discard_s = 0.3", "discard_s = 0.3: leaves 1 of the record's 4 samples"),
    ("B = -1.0", "B = -1.0: must be > 0"),
    ("weight = 0", "weight = 0.0: must be > 0"),
])
def test_bad_campaign_entries_name_the_record_and_key(tmp_path, extra, match):
    with pytest.raises(ValueError, match=match) as e:
        load_campaign(_campaign(tmp_path, extra))
    assert str(e.value).startswith("c.toml")


def test_campaign_level_errors(tmp_path):
    p = _campaign(tmp_path)
    p.write_text(p.read_text().replace('kind = "forced-motion"', 'kind = "forced"'))
    with pytest.raises(ValueError, match="kind = 'forced': unknown value"):
        load_campaign(p)
    p.write_text("[campaign]\nname = 'x'\n")
    with pytest.raises(ValueError, match="no \\[\\[record\\]\\] tables"):
        load_campaign(p)
    p.write_text("[campain]\nname = 'x'\n")
    with pytest.raises(ValueError, match="\\[campain\\]: unknown section"):
        load_campaign(p)
    p = _campaign(tmp_path, "U = -2")
    p.write_text(p.read_text().replace("U = 7.0\n", ""))
    with pytest.raises(ValueError, match="U = -2.0: must be > 0"):
        load_campaign(p)
    p = _campaign(tmp_path)
    p.write_text(p.read_text() + p.read_text().split("\n", 2)[2].replace("[campaign]", ""))
    with pytest.raises(ValueError, match="two records have this name"):
        load_campaign(p)
    # the record file's own errors come through, naming where it was listed
    p = _campaign(tmp_path, text="t,theta,M\n0,0,1\n0.1,nan,1\n0.2,0,1\n")
    with pytest.raises(ValueError, match=r"r.csv \(from c.toml \[\[record\]\] 1\): column 'theta', line 3"):
        load_campaign(p)


def test_noise_levels_given_and_estimated(tmp_path):
    rec = load_campaign(_campaign(tmp_path, "noise = 0.5")).records[0]
    assert rec.noise_levels() == {"M": 0.5}
    rec = load_campaign(_campaign(tmp_path)).records[0]
    assert rec.noise is None and rec.noise_levels()["M"] > 0  # a straight line: Δ² = 0 → the RMS is used


def test_build_records_checks_geometry_and_families(tmp_path):
    case = load_case("diana2010-section")
    with pytest.raises(ValueError, match="B = 2.0 m but the case 'diana2010-section' has B = 1.0"):
        build_records(load_campaign(_campaign(tmp_path, "B = 2.0")), case)
    free = "t,theta\n" + "".join(f"{0.1 * k},{0.01 * math.cos(k)}\n" for k in range(10))
    with pytest.raises(ValueError, match="alpha0_deg = 2 but the case's deck angle is 3.5"):
        build_records(_mixed(tmp_path, free, alpha="2.0"), case)
    with pytest.raises(ValueError, match="mixes forced-motion records with free-decay"):
        build_records(_mixed(tmp_path, free, both=True), case)


def _mixed(tmp_path, free_text, alpha="3.5", both=False):
    _csv(tmp_path / "f.csv", free_text)
    _csv(tmp_path / "r.csv", GOOD)
    text = "[campaign]\nname='m'\n"
    if both:
        text += '[[record]]\nfile="r.csv"\nkind="forced-motion"\nU=7.0\nalpha0_deg=3.5\n'
    text += f'[[record]]\nfile="f.csv"\nkind="free-decay"\nU=7.0\nalpha0_deg={alpha}\n'
    (tmp_path / "m.toml").write_text(text)
    return load_campaign(tmp_path / "m.toml")


def test_forced_record_round_trip_through_csv_is_predicted_by_its_model(tmp_path):
    """A forced torsional test of the case's DIANA model written as a record CSV and read back: the
    model's prediction through the record (spline motion, θ about the test's mean angle) equals the
    written forces to the spline's interpolation error: the rate θ̇ of the not-a-knot spline is exact to
    O((ω dt)³) ≈ 2.5e-4 relative at 100 samples per cycle (largest at the record's ends), far below the
    demo campaign's noise (≈ 0.3 % of the force amplitudes)."""
    from identification.simulator import predict_record
    from jaxaero.motion import HarmonicMotion
    from jaxaero.simulate import simulate_forced
    from jaxaero.wind.deterministic import SteadyWind

    case = load_case("diana2010-section")
    model = case.force_model()
    off = math.radians(3.5) - float(model.alpha0)
    n, dt = 201, 0.01
    res = simulate_forced(model, HarmonicMotion.torsional(1.0, math.radians(2.0), off), SteadyWind(7.0), dt=dt,
                          n_steps=n)
    F = np.asarray(res.forces)
    write_record_csv(tmp_path / "r.csv", {"t": np.arange(n) * dt, "theta": np.asarray(res.q)[:, 2] - off,
                                          "D": F[:, 0], "L": F[:, 1], "M": F[:, 2]})
    (tmp_path / "c.toml").write_text('[[record]]\nfile = "r.csv"\nkind = "forced-motion"\nU = 7.0\n'
                                     'alpha0_deg = 3.5\nnoise = [0.01, 0.05, 0.01]\n')
    (rec,), family = build_records(load_campaign(tmp_path / "c.toml"), case)
    assert family == "forced" and rec.components == (0, 1, 2)
    pred = np.asarray(predict_record(model, rec))
    scale = np.max(np.abs(F), axis=0)
    assert np.max(np.abs(pred - F) / scale) < 1e-4  # measured 4.6e-5 (first sample)


def test_free_decay_record_builds_the_initial_state_from_the_first_samples(tmp_path):
    """Free decay of the case's structure with the QS model from an initial twist: the record read back
    gives η0 by least squares on the mode shapes (3 modes, 3 DOFs: exact) and η̇0 from a one-sided
    second-order difference, so the coupled prediction matches the record to O(dt²)."""
    from identification.simulator import predict_record
    from jaxaero.simulate import simulate
    from jaxaero.wind.deterministic import SteadyWind

    case = load_case("diana2010-section")
    model = case.force_model("QS")
    st = case.structure
    eta0 = np.array([0.0, 0.02, 0.0])
    n, dt = 151, 0.01
    res = simulate(st, model, SteadyWind(7.0), dt=dt, n_steps=n, eta0=eta0)
    q = np.asarray(res.q)[:, 0, :]
    write_record_csv(tmp_path / "f.csv", {"t": np.arange(n) * dt, "y": q[:, 0], "z": q[:, 1], "theta": q[:, 2]})
    (tmp_path / "c.toml").write_text('[[record]]\nfile = "f.csv"\nkind = "free-decay"\nU = 7.0\nalpha0_deg = 3.5\n')
    (rec,), family = build_records(load_campaign(tmp_path / "c.toml"), case, model)
    assert family == "coupled"
    np.testing.assert_allclose(np.asarray(rec.eta0), eta0, atol=1e-9)
    pred = np.asarray(predict_record((st, model), rec))[:, 0, :]
    assert np.max(np.abs(pred - q)) < 1e-3 * np.max(np.abs(q))
