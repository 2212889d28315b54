"""The qualitative old-Tacoma case (M25) with its SYNTHETIC H-section-like flutter derivatives and the
LU (Roger RFA) model built from a case file.

Where the numbers come from:
* B = 12.3 m, m = 5758 kg/m, I = m (0.4 B)², f = 0.2684 / 0.5873 Hz, ζ = 0.5 %, C_L' = 3.0, C_M' = 1.12:
  M25 Tables 1–2 and the case file (inertia assumed, docs/reference-values.md#m25).
* The FD formula (scaled Theodorsen flat plate + ΔQ_Mθ(p) = c0 p + c1 p/(p + 0.3) + c2 p/(p + 2)) and
  its constants c0, c1, c2: the CSV header / scripts/tacoma_derivatives.py, calibrated there to
  U_cr = 19.0 m/s (the speed observed at the collapse, M25) with A2* changing sign near V_r = 2.2.
"""

import pathlib
import shutil

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.interpolate
import scipy.optimize
import scipy.special

from jaxaero import flutter as fl
from jaxaero._results import RESULTS
from jaxaero.io import load_case, read_csv_columns

jax.config.update("jax_enable_x64", True)

CASES = pathlib.Path(__file__).resolve().parent.parent / "jaxaero" / "cases"
CSV = CASES / "tacoma-mataich2025-derivatives.csv"
B, RHO, M, I = 12.3, 1.225, 5758.0, 5758.0 * (0.4 * 12.3) ** 2   # M25 Table 1, r = 0.4 B assumed
F = np.array([0.2684, 0.5873])                                     # M25 Table 2 (VS1, TS1)
ZETA = 0.005
C = (-0.569365, 0.297081, 4.48362)                                  # CSV header constants
U_CR = 19.0                                                         # calibration target (CSV header)


@pytest.fixture(scope="module")
def case():
    return load_case("tacoma-mataich2025")


@pytest.fixture(scope="module")
def table_result(case):
    system = fl.DerivativeSystem(case.structure, case.flutter_derivatives, case.B, case.rho)
    return system, fl.flutter_speed(system, 40.0)


def _table():
    names = [f"{r}{j}*" for r in "PHA" for j in range(1, 7)]
    cols = read_csv_columns(CSV, ["x", *names])
    return cols["x"], np.stack([cols[n] for n in names], axis=-1).reshape(-1, 3, 6)


def _independent_fd(K):
    """The documented formula in plain numpy/SciPy: Theodorsen C(k) = H1⁽²⁾/(H1⁽²⁾ + i H0⁽²⁾), k = K/2,
    flat plate about mid-chord (z, L up; θ, M nose-up), Q(p) = Q_nc + C(k) W, p = iK; rows scaled by
    3.0/(2π) (lift) and 1.12/(π/2) (moment), plus ΔQ_Mθ; FDs = (Re Q, Im Q)/K² (scanlan-up)."""
    k = K / 2
    h1, h0 = scipy.special.hankel2(1, k), scipy.special.hankel2(0, k)
    Ck = h1 / (h1 + 1j * h0)
    p = 1j * K
    pi = np.pi
    QLz = -(pi / 2) * p**2 + Ck * 2 * pi * (-p)
    QLt = (pi / 2) * p + Ck * 2 * pi * (1 + p / 4)
    QMz = Ck * (pi / 2) * (-p)
    QMt = -(pi / 8) * p - (pi / 64) * p**2 + Ck * (pi / 2) * (1 + p / 4)
    sL, sM = 3.0 / (2 * pi), 1.12 / (pi / 2)
    QLz, QLt, QMz, QMt = sL * QLz, sL * QLt, sM * QMz, sM * QMt
    QMt = QMt + C[0] * p + C[1] * p / (p + 0.3) + C[2] * p / (p + 2.0)
    fd = np.zeros(K.shape + (3, 6))
    # stiffness arrangement: H4 (z), H3 (θ); damping: H1 (z), H2 (θ); same for A
    for row, Qz, Qt in ((1, QLz, QLt), (2, QMz, QMt)):
        fd[:, row, 3], fd[:, row, 2] = Qz.real / K**2, Qt.real / K**2
        fd[:, row, 0], fd[:, row, 1] = Qz.imag / K**2, Qt.imag / K**2
    return fd


def test_case_loads_with_lu_and_synthetic_fd_table(case):
    assert case.model_name == "LU" and case.n_lags == 3
    assert "SYNTHETIC" in case.source and "19.0 m/s" in case.source
    assert "NOT measured" in CSV.read_text().splitlines()[0]
    K, fd = _table()
    np.testing.assert_allclose(np.asarray(case.flutter_derivatives(K)), fd, rtol=0, atol=1e-12)
    # the table is exactly the documented formula (independent Theodorsen via SciPy's Hankel functions)
    np.testing.assert_allclose(fd, _independent_fd(K), rtol=1e-8, atol=1e-8)
    # quasi-steady limits of the formula (K → 0) = the case's static slopes C_M', C_L' (M25 Table 1)
    lim = _independent_fd(np.array([1e-7]))[0]
    assert abs(1e-14 * lim[2, 2] - 1.12) < 1e-4 and abs(1e-14 * lim[1, 2] - 3.0) < 1e-4


def test_a2_changes_sign_where_documented(case):
    # CSV header: A2* < 0 (stable, flat-plate-like) at low V_r, > 0 above V_r ≈ 2.2
    a2 = lambda vr: float(case.flutter_derivatives(jnp.asarray(2 * np.pi / vr))[2, 1])
    vr0 = scipy.optimize.brentq(a2, 1.5, 3.0)
    assert 2.1 < vr0 < 2.3, vr0
    assert a2(1.0) < 0 and a2(1.8) < 0
    assert all(a2(v) > 0 for v in (2.5, 3.0, 5.0, 10.0, 25.0))


def test_flutter_point_is_torsional_and_independently_a_root(case, table_result):
    r = table_result[1]
    assert r.status == RESULTS.successful
    assert abs(float(r.U_cr) - U_CR) < 0.01            # calibration target
    assert float(fl.torsional_participation(case.structure, r)) > 0.95
    # independent: root of the 2×2 complex flutter determinant in plain numpy, FDs by SciPy's
    # not-a-knot cubic spline of the CSV columns (the library's default table interpolation)
    K, fd = _table()
    spl = scipy.interpolate.CubicSpline(K, fd.reshape(K.size, 18), axis=0)
    Mm, Km = np.diag([M, I]), np.diag([M, I]) * (2 * np.pi * F) ** 2
    Cm = np.diag([M, I]) * 2 * ZETA * 2 * np.pi * F

    def det(x):
        U, w = x
        Kr = B * w / U
        H1, H2, H3, H4, A1, A2, A3, A4 = (spl(Kr).reshape(3, 6)[r_, j] for r_, j in
                                          ((1, 0), (1, 1), (1, 2), (1, 3), (2, 0), (2, 1), (2, 2), (2, 3)))
        q = 0.5 * RHO * U**2 * Kr**2
        Q = q * np.array([[H4 + 1j * H1, B * (H3 + 1j * H2)], [B * (A4 + 1j * A1), B**2 * (A3 + 1j * A2)]])
        d = np.linalg.det((-(w**2) * Mm + 1j * w * Cm + Km - Q) / np.diag(Km)[:, None])
        return [d.real, d.imag]

    U, w = scipy.optimize.fsolve(det, [18.0, 3.5], xtol=1e-13)
    assert abs(U / float(r.U_cr) - 1) < 1e-7 and abs(w / float(r.omega_cr) - 1) < 1e-7
    # single-DOF torsional energy criterion: 2Iζω0 = ½ρB⁴ω A2*(K_cr)  ⇔  A2* = 4Iζω0/(ρB⁴ω);
    # the weak heave coupling (participation 0.98) moves it by a few per cent only
    a2 = float(case.flutter_derivatives(r.K_cr)[2, 1])
    target = 4 * I * ZETA * (2 * np.pi * F[1]) / (RHO * B**4 * float(r.omega_cr))
    assert abs(a2 / target - 1) < 0.05, (a2, target)


@pytest.mark.slow  # long reproduction (≈11 s on 2 cores): `pytest -m slow` in CI (#17)
def test_lu_rfa_fit_reproduces_table_and_flutter(case, table_result):
    fit = case.rational_fit()
    K, fd = _table()
    rfa = fit.to_rfa()
    assert fit.certificate.stable and rfa.n_lags == 3
    # measured: max |Q_fit − Q| / max |Q| ≈ 9e-5 over the table; A2* error ≈ 2e-3 for K in [1, 5]
    assert float(np.max(np.abs(fit.residuals)) / np.max(np.abs(fit.data))) < 5e-4
    err = np.abs(np.asarray(rfa.flutter_derivatives(K)) - fd)
    sel = (K > 1) & (K < 5)          # the torsional mode's K between ≈ 9 and 45 m/s
    assert err[sel, 2, 1].max() < 0.01 and err[sel, 2, 2].max() < 0.01
    model = case.force_model()
    assert type(model).__name__ == "LinearUnsteady" and model.rfa.n_lags == 3
    r = fl.flutter_speed(fl.LinearModelSystem(case.structure, model), 40.0)
    assert abs(float(r.U_cr) / float(table_result[1].U_cr) - 1) < 0.005      # measured 0.03 %


def _peak_growth(t, x, t0):
    """Growth rate (1/s) from half peak-to-peak amplitudes of successive maxima and minima after t0
    (insensitive to the static twist of the mean moment C_M and to slow lag-state transients)."""
    sel = t[1:-1] > t0
    imax = np.where((x[1:-1] > x[:-2]) & (x[1:-1] >= x[2:]) & sel)[0] + 1
    imin = np.where((x[1:-1] < x[:-2]) & (x[1:-1] <= x[2:]) & sel)[0] + 1
    n = min(imax.size, imin.size)
    amp = 0.5 * np.abs(x[imax[:n]] - x[imin[:n]])
    tm = 0.5 * (t[imax[:n]] + t[imin[:n]])
    return np.polyfit(tm, np.log(amp), 1)[0]


@pytest.mark.parametrize("ratio", [0.8, 1.1])
def test_time_domain_growth_equals_state_space_eigenvalue(case, table_result, ratio):
    U = ratio * float(table_result[1].U_cr)
    model = case.force_model()
    A = np.asarray(fl.LinearModelSystem(case.structure, model).state_matrix(U))
    lam = np.linalg.eigvals(A)
    lam = lam[np.imag(lam) > 2.0]           # the torsional branch (≈ 3.5 rad/s; heave ≈ 1.7 rad/s)
    re = float(np.real(lam[np.argmax(np.real(lam))]))
    res = case.run(model=model, U=U, duration=80.0, dt=0.02, eta0=np.array([0.0, 0.01]))
    assert res.status == RESULTS.successful
    th = np.asarray(res.q)[:, 0, 2]
    g = _peak_growth(np.asarray(res.t), th, 15.0)   # after the heave transient
    assert (g > 0) == (ratio > 1) and (re > 0) == (ratio > 1)
    assert abs(g - re) < 0.03 * abs(re) + 2e-4, (g, re)


def test_lu_needs_flutter_derivatives(tmp_path):
    shutil.copy(CSV, tmp_path / CSV.name)  # next to the case: data files stay in the case's folder (issue #30)
    text = (CASES / "tacoma-mataich2025.toml").read_text()
    start = text.index("[aero.flutter_derivatives]")
    bad = text[:start] + text[text.index("[model]"):]
    (tmp_path / "nofd.toml").write_text(bad)
    with pytest.raises(ValueError, match=r"nofd\.toml: \[model\] name = 'LU'.*\[aero\.flutter_derivatives\]"):
        load_case(tmp_path / "nofd.toml")
    (tmp_path / "lags.toml").write_text(text.replace("n_lags = 3", "n_lags = 0"))
    with pytest.raises(ValueError, match=r"lags\.toml: \[model\] LU: n_lags = 0: must be >= 1"):
        load_case(tmp_path / "lags.toml")
    (tmp_path / "qs.toml").write_text(text.replace('name = "LU"', 'name = "QS"'))
    with pytest.raises(ValueError, match=r"qs\.toml: \[model\] QS: n_lags = 3: unknown option of the QS model"):
        load_case(tmp_path / "qs.toml")
    (tmp_path / "ac.toml").write_text(text.replace("n_lags = 3", "aero_centre = [0.0, 0.25, 0.0]"))
    with pytest.raises(ValueError, match=r"ac\.toml: \[model\] LU: aero_centre = .*unknown option of the LU model"):
        load_case(tmp_path / "ac.toml")


def test_dUcr_dzeta_matches_central_differences(table_result):
    system = table_result[0]
    get = lambda s: s.structure.damping_ratio

    def ucr(z):
        return fl.flutter_speed(eqx.tree_at(get, system, get(system).at[1].set(z)), 40.0).U_cr

    g = float(jax.grad(ucr)(ZETA))
    h = 1e-5
    fd = float((ucr(ZETA + h) - ucr(ZETA - h)) / (2 * h))
    assert g > 0 and abs(g / fd - 1) < 1e-5, (g, fd)


def test_cli_flutter_and_default_simulate(capsys, tmp_path):
    import json

    from jaxaero.cli import main
    from jaxaero.io import read_result_csv

    assert main(["flutter", "tacoma-mataich2025", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["status"] == "successful" and abs(out["U_cr"] - U_CR) < 0.01   # tabulated-FD root
    # default run: LU at 15 m/s (≈ 0.8 U_cr) from a 0.02 rad twist (case file) — bounded and decaying
    csv = tmp_path / "run.csv"
    assert main(["simulate", "tacoma-mataich2025", "--out", str(csv), "--json"]) == 0
    res = read_result_csv(csv)
    late = res["t"] > res["t"][-1] - 10.0
    assert json.loads(capsys.readouterr().out.splitlines()[-1])["model"] == "LU"
    assert np.max(np.abs(res["theta"][late])) < 0.25 * 0.02   # Re λ ≈ −0.018 1/s: e^(−0.018·110) ≈ 0.14


def test_lu_lag_states_are_kept_by_the_state_space_and_buffeting_routes(case, capsys):
    # the LU model is not memoryless: the CLI's state-space flutter uses its RFA lag-state system (same
    # U_cr as the tabulated FDs within the RFA fit error, 0.5 %), QuasiSteadySystem refuses it, and the
    # frequency-domain buffeting takes the FDs of its RFA as self-excited forces
    import json

    from jaxaero.aero.rational import RationalFlutterDerivatives
    from jaxaero.buffeting import BuffetingAerodynamics, FlutterDerivativeSelfExcited, StateSpaceSelfExcited
    from jaxaero.cli import main

    assert main(["flutter", "tacoma-mataich2025", "--method", "state-space", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["status"] == "successful" and abs(out["U_cr"] / U_CR - 1) < 5e-3
    lu = case.force_model("LU")
    with pytest.raises(ValueError, match="lag states"):
        fl.QuasiSteadySystem(case.structure, lu)
    se = BuffetingAerodynamics(lu, case.B).self_excited
    assert isinstance(se, StateSpaceSelfExcited)  # the LU realisation, lag states included
    # its section matrix is exactly the flutter derivatives of the RFA (Roger form, same rational function)
    fd_route = FlutterDerivativeSelfExcited(RationalFlutterDerivatives(lu.rfa), lu.B, lu.rho)
    f = np.linspace(0.05, 1.0, 7)
    ref = np.asarray(fd_route.section_matrix(f, 5.0))
    np.testing.assert_allclose(np.asarray(se.section_matrix(f, 5.0)), ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
