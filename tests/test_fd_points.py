"""Flutter derivatives as measured (issue #27): ``[aero.flutter_derivatives] kind = "points"``.

References: the abscissa conversions are exact definitions (K = Bω/U = 2π/V* = 1/V̂ = 2k with b = B/2),
so the same points written in any of the four abscissae must give the same case to rounding; the
smoothing is defined as the least-squares polynomial in K of K^p·X* (p = 1 damping, 2 stiffness terms),
so it must equal ``numpy.polyfit`` of the same points; absent derivatives are zero by definition.
"""

import math
import warnings

import jax
import numpy as np
import pytest

from jaxaero.conventions import fd_names
from jaxaero.io import load_case
from jaxaero.io.fd_points import points_report, read_fd_points, smoothing_power, to_K

jax.config.update("jax_enable_x64", True)

CASE = """[case]
name = "points-demo"
source = "synthetic points (tests/test_fd_points.py)"
[deck]
B = 10.0
[structure]
kind = "section"
dofs = "zt"
mass = 5000.0
inertia = 60000.0
frequency_hz = [0.2, 0.5]
damping_ratio = 0.005
[aero.flutter_derivatives]
kind = "points"
file = "points.csv"
convention = "scanlan-up"
x = "{x}"
{extra}
"""

# Heave derivatives measured at one set of K, pitch derivatives at another (a campaign's two test kinds);
# the values are smooth functions of K (a flat-plate-like shape), with a repeated point of H1*.
K_HEAVE = np.array([0.3, 0.5, 0.8, 1.2, 1.8, 2.5])
K_PITCH = np.array([0.35, 0.6, 0.9, 1.4, 2.0, 2.4])
TRUE = {"H1*": lambda K: -2 * np.pi / K * (1 - 0.1 * K), "H4*": lambda K: 0.3 * np.ones_like(K),
        "A1*": lambda K: 0.5 / K, "A4*": lambda K: -0.1 + 0.02 * K,
        "H2*": lambda K: 0.2 / K, "H3*": lambda K: -6.0 / K**2 * (1 - 0.2 * K),
        "A2*": lambda K: -0.3 / K + 0.1, "A3*": lambda K: 1.5 / K**2}
HEAVE, PITCH = ("H1*", "H4*", "A1*", "A4*"), ("H2*", "H3*", "A2*", "A3*")


def _rows(x_kind, std=True, repeat=True):
    rows = []
    for names, Ks in ((HEAVE, K_HEAVE), (PITCH, K_PITCH)):
        for n in names:
            for K in Ks:
                x = {"K": K, "Vstar": 2 * np.pi / K, "Vhat": 1 / K, "k": K / 2}[x_kind]
                rows.append((n, x, float(TRUE[n](np.array([K]))[0]), 0.05))
    if repeat:  # H1* repeated at K = 0.8: +-0.2 around the value -> mean the same, scatter 0.2828
        K = 0.8
        x = {"K": K, "Vstar": 2 * np.pi / K, "Vhat": 1 / K, "k": K / 2}[x_kind]
        v = float(TRUE["H1*"](np.array([K]))[0])
        rows = [r for r in rows if not (r[0] == "H1*" and abs(r[2] - v) < 1e-12)]
        rows += [("H1*", x, v + 0.2, 0.05), ("H1*", x, v - 0.2, 0.05)]
    return rows


def _write(tmp_path, rows, x_kind="K", extra="", std=True, header=None):
    lines = [header or ("derivative,x,value,std" if std else "derivative,x,value")]
    for n, x, v, s in rows:
        lines.append(f"{n},{float(x)!r},{float(v)!r}" + (f",{float(s)!r}" if std else ""))
    (tmp_path / "points.csv").write_text("# synthetic\n" + "\n".join(lines) + "\n")
    path = tmp_path / "case.toml"
    path.write_text(CASE.format(x=x_kind, extra=extra))
    return path


def _load(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return load_case(path)


def test_abscissa_conversions_are_the_definitions():
    x = np.array([0.5, 2.0])
    np.testing.assert_allclose(to_K(x, "Vstar"), 2 * np.pi / x)
    np.testing.assert_allclose(to_K(x, "Vhat"), 1 / x)
    np.testing.assert_allclose(to_K(x, "k"), 2 * x)
    np.testing.assert_allclose(to_K(x, "K"), x)


@pytest.mark.parametrize("x_kind", ["Vstar", "Vhat", "k"])
def test_every_abscissa_gives_the_same_case(tmp_path, x_kind):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    ref = _load(_write(tmp_path / "a", _rows("K"), "K"))
    other = _load(_write(tmp_path / "b", _rows(x_kind), x_kind))
    fa, fb = ref.flutter_derivatives, other.flutter_derivatives
    np.testing.assert_allclose(np.asarray(fb.K), np.asarray(fa.K), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(fb.values), np.asarray(fa.values), rtol=1e-12, atol=1e-12)
    K = np.linspace(0.4, 2.3, 7)
    np.testing.assert_allclose(np.asarray(fb(K)), np.asarray(fa(K)), rtol=1e-10, atol=1e-12)


def test_absent_derivatives_are_zero_and_reported(tmp_path):
    path = _write(tmp_path, _rows("K"))
    with pytest.warns(UserWarning, match="not measured, taken as zero: P1\\*, P2\\*"):
        case = load_case(path)
    rep = points_report(case.flutter_derivatives)
    absent = set(fd_names()) - set(HEAVE) - set(PITCH)
    assert set(rep.absent) == absent and len(rep.absent) == 10
    assert set(rep.measured) == set(HEAVE + PITCH)
    vals = np.asarray(case.flutter_derivatives(np.array([0.5, 1.0, 2.0])))
    names = fd_names()
    for n in absent:
        j = names.index(n)
        assert np.all(vals[:, j // 6, j % 6] == 0.0)
    assert "absent (taken as zero)" in rep.summary()


def test_repeats_averaged_with_their_scatter_and_the_common_range(tmp_path):
    case = _load(_write(tmp_path, _rows("K")))
    rep = points_report(case.flutter_derivatives)
    K, mean, std, count = rep.points["H1*"]
    i = int(np.flatnonzero(np.isclose(K, 0.8))[0])
    v = float(TRUE["H1*"](np.array([0.8]))[0])
    assert count[i] == 2
    np.testing.assert_allclose(mean[i], v, rtol=1e-14)
    np.testing.assert_allclose(std[i], np.std([v + 0.2, v - 0.2], ddof=1), rtol=1e-14)  # 0.2·√2
    assert std[0] == 0.05  # a single point keeps its std cell
    # the table's range: where every measured derivative is measured, [max of minima, min of maxima]
    assert rep.K_range == (0.35, 2.4)
    fd = case.flutter_derivatives
    assert float(fd.K[0]) == 0.35 and float(fd.K[-1]) == 2.4
    with pytest.raises(ValueError, match="out"):
        fd.check_K(np.array([0.3]))
    # measured knots of a pitch derivative are reproduced exactly (linear interpolation between own points)
    j = fd_names().index("A3*")
    np.testing.assert_allclose(np.asarray(fd(np.array([0.6, 1.4])))[:, j // 6, j % 6], 1.5 / np.array([0.6, 1.4])**2,
                               rtol=1e-12)


def test_polynomial_smoothing_equals_numpy_polyfit(tmp_path):
    rng = np.random.default_rng(3)
    rows = [(n, x, v + 0.01 * rng.standard_normal(), s) for n, x, v, s in _rows("Vhat")]
    extra = 'smoothing = { kind = "polynomial", degree = 2, "A3*" = { degree = 3 }, "H4*" = { kind = "none" } }'
    case = _load(_write(tmp_path, rows, "Vhat", extra))
    rep = points_report(case.flutter_derivatives)
    assert "H4*" not in rep.smoothing and rep.smoothing["A3*"]["degree"] == 3
    fd = case.flutter_derivatives
    names = fd_names()
    for n in ("H1*", "A2*", "H3*", "A3*"):
        K = np.array([1.0 / x for d, x, _, _ in rows if d == n])
        X = np.array([v for d, _, v, _ in rows if d == n])
        p = 1 if n in ("H1*", "A2*") else 2
        assert smoothing_power(n) == p
        deg = 3 if n == "A3*" else 2
        coef = np.polyfit(K, K**p * X, deg)
        np.testing.assert_allclose(rep.smoothing[n]["coefficients"], coef, rtol=1e-12)
        resid = X - np.polyval(coef, K) / K**p
        np.testing.assert_allclose(rep.smoothing[n]["rms_residual"], np.sqrt(np.mean(resid**2)), rtol=1e-12)
        j = names.index(n)
        knots = np.asarray(fd.K)
        np.testing.assert_allclose(np.asarray(fd.values)[:, j // 6, j % 6], np.polyval(coef, knots) / knots**p,
                                   rtol=1e-10)


def test_points_table_runs_flutter(tmp_path):
    """The points case goes through p-k flutter like a wide table (a smoke check of the hook)."""
    from jaxaero.cli import main

    path = _write(tmp_path, _rows("K"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        code = main(["flutter", str(path), "--json"])
    assert code in (0, 1)


@pytest.mark.parametrize("header,rows,extra,match", [
    ("derivative,x,value,sigma", [("H1*", 1.0, 1.0, 0.1)] * 2, "", "unknown column 'sigma'"),
    ("derivative,value", [], "", "required column 'x'"),
    (None, [("H9*", 1.0, 1.0, 0.1), ("H1*", 2.0, 1.0, 0.1)], "", "line 3: 'H9\\*' is not a flutter-derivative"),
    (None, [("H1*", 1.0, float("nan"), 0.1), ("H1*", 2.0, 1.0, 0.1)], "", "column 'value', line 3"),
    (None, [("H1*", -1.0, 1.0, 0.1), ("H1*", 2.0, 1.0, 0.1)], "", "column 'x', line 3: -1.0: must be > 0"),
    (None, [("H1*", 1.0, 1.0, -0.1), ("H1*", 2.0, 1.0, 0.1)], "", "column 'std', line 3"),
    (None, [("H1*", 1.0, 1.0, 0.1)], "", "H1\\*: one distinct x"),
    (None, [("H1*", 1.0, 1.0, 0.1), ("H1*", 2.0, 1.0, 0.1), ("A2*", 3.0, 1.0, 0.1), ("A2*", 4.0, 1.0, 0.1)], "",
     "do not overlap"),
    (None, [("H1*", 1.0, 1.0, 0.1), ("H1*", 2.0, 1.0, 0.1)], 'smoothing = { kind = "polynomial", degree = 2 }',
     "2 distinct x for a polynomial of degree 2"),
    (None, [("H1*", 1.0, 1.0, 0.1), ("H1*", 2.0, 1.0, 0.1)], 'smoothing = { kind = "spline" }', "kind = 'spline'"),
    (None, [("H1*", 1.0, 1.0, 0.1), ("H1*", 2.0, 1.0, 0.1)], 'smoothing = { degre = 2 }', "did you mean 'degree'"),
    (None, [("H1*", 1.0, 1.0, 0.1), ("H1*", 2.0, 1.0, 0.1)], 'extrapolation = "quasi-steady"', "extrapolation"),
    (None, [("H1*", 1.0, 1.0, 0.1), ("H1*", 2.0, 1.0, 0.1)], 'bogus = 1', "bogus = 1: unknown key"),
])
def test_bad_points_tables_name_file_line_and_column(tmp_path, header, rows, extra, match):
    path = _write(tmp_path, rows, "K", extra, header=header)
    with pytest.raises(ValueError, match=match) as e:
        _load(path)
    assert "points.csv" in str(e.value) or "case.toml" in str(e.value)


def test_bad_abscissa_kind_is_named(tmp_path):
    path = _write(tmp_path, _rows("K"), "Vr")
    with pytest.raises(ValueError, match="x = 'Vr'"):
        _load(path)
    with pytest.raises(ValueError, match="x = 'V'"):
        read_fd_points(tmp_path / "points.csv", "scanlan-up", "V")


def test_std_column_is_optional(tmp_path):
    case = _load(_write(tmp_path, _rows("K", repeat=False), std=False))
    rep = points_report(case.flutter_derivatives)
    assert np.all(np.isnan(rep.points["A1*"][2]))
    assert math.isclose(rep.K_range[1], 2.4)


def test_point_stds_feed_the_reliability_fd_field(tmp_path, capsys):
    """``jaxaero reliability --fd-field``: every measured derivative enters the FD random field with the
    RMS of its point stds (H1*: five points of std 0.05 and the repeated point's scatter 0.2√2, so
    √((5·0.05² + 0.08)/6) = 0.12416), and the field moves the flutter system's capacity."""
    import json

    import jax.numpy as jnp

    from jaxaero import flutter as fl
    from jaxaero import reliability as rl
    from jaxaero.cli import main
    from jaxaero.cli.reliability import _fd_field

    path = _write(tmp_path, _rows("K"), extra='extrapolation = "clamp"')
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        code = main(["reliability", str(path), "--fd-field", "0.5", "--wind", "normal:70,5", "--samples", "0",
                     "--is-samples", "0", "--no-sorm", "--u-max", "120", "--n-sweep", "40", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    f = out["fd_field"]
    assert f["derivatives"] == ["H1*", "H2*", "H3*", "H4*", "A1*", "A2*", "A3*", "A4*"]
    np.testing.assert_allclose(f["std"][0], math.sqrt((5 * 0.05**2 + 0.08) / 6), rtol=1e-12)
    np.testing.assert_allclose(f["std"][1:], 0.05, rtol=1e-12)
    case = _load(path)
    system = fl.DerivativeSystem(case.structure, case.flutter_derivatives, case.B, case.rho)
    field = _fd_field(case, system, 0.5)
    ls = rl.FlutterLimitState(system, rl.RandomVector({"U_wind": rl.Normal(70.0, 5.0, "m/s")}), {}, "U_wind",
                              U_max=120.0, n_sweep=40, field=field)
    nominal = float(ls.evaluate(jnp.zeros(ls.dim)).capacity)
    shifted = float(ls.evaluate(jnp.zeros(ls.dim).at[1:].set(-3.0)).capacity)
    assert abs(shifted - nominal) > 1.0  # measured 79.45 → 45.49 m/s
    # a case whose FDs are not a points table is an input error
    assert main(["reliability", "iabse-1.1a", "--fd-field", "0.5", "--wind", "normal:40,5"]) == 2
    assert "not a points table" in capsys.readouterr().err
