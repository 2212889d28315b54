"""Flutter-derivative tables at K → 0 (the ``"quasi-steady"`` policy), quasi-steady FDs, table order and
duplicates, and the reference axis of aerodynamic data in case files (issue #14 items 4, 5, 7, 9).

Where the expected numbers come from:

* the quasi-steady FDs are the LQS model written as FDs, so p-k flutter on them must give the LQS
  state-space flutter and divergence speeds exactly (two independent code paths);
* flat-plate quasi-steady limits from thin-aerofoil theory: K H1* → −C_L' = −2π, K² H3* → C_L' = 2π,
  K² A3* → C_M' = π/2 (about mid-chord), K H2* → C_L' m_L with m_L = 1/4 (three-quarter-chord point);
* static divergence of a z–θ section: det(K_s − U² K̄_a) = k_z (k_θ − ½ρU²B² C_M'), so
  U_div = sqrt(k_θ / (½ρB² C_M')) in closed form;
* the axis transform checked against FDs shifted by hand (the substitution z_O = z_E + ē B θ,
  M_E = M_O + ē B L written out entry by entry in NumPy), not by the library's matrix form.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxaero import flutter as fl
from jaxaero._results import status_name
from jaxaero.aero.derivatives import (
    FlatPlateDerivatives,
    QuasiSteadyFlutterDerivatives,
    TabulatedFlutterDerivatives,
    reduced_power,
)
from jaxaero.aero.static import LinearStaticCoefficients
from jaxaero.buffeting import FlutterDerivativeSelfExcited
from jaxaero.forces.quasi_steady import LinearQuasiSteady
from jaxaero.io import load_case
from jaxaero.io.tables import read_flutter_derivatives_csv, write_flutter_derivatives_csv
from jaxaero.structure import section_model

# IABSE 1.1a section (docs/reference-values.md#iabse-1-1a): B = 31 m, rho = 1.22, m = 22740 kg/m, I = 2.47e6 kg m²/m
B, RHO, M, I = 31.0, 1.22, 22740.0, 2.47e6
FZ, FT, ZETA = 0.100, 0.278, 0.003
KTAB = np.geomspace(0.08, 12.0, 48)
FLAT_QS = QuasiSteadyFlutterDerivatives([0.0, 0.0, 0.0], [0.0, 2 * math.pi, math.pi / 2], [0.0, 0.25, 0.25])


def _structure():
    return section_model(np.array([M, 0.0]), I, (FZ, FT), ZETA, dofs="zt")


def _flat(K):
    return np.asarray(FlatPlateDerivatives()(jnp.asarray(K)))


def _qs_table(K, **kw):
    return TabulatedFlutterDerivatives(K, _flat(K), "quasi-steady", quasi_steady=FLAT_QS, **kw)


# ------------------------------------------------------------------------------------------------
# Quasi-steady FDs and the quasi-steady policy
# ------------------------------------------------------------------------------------------------


def test_quasi_steady_fds_are_the_lqs_model():
    # p-k on the QS FDs and the LQS state space are the same equations (frequency-independent reduced
    # form): equal flutter and divergence speeds; a 3-DOF section with C_D, C_L, C_M != 0 exercises
    # every entry (drag row, y-dot terms, aerodynamic centres)
    st = section_model(np.array([M, M, 0.0]), I, (0.06, FZ, FT), ZETA, dofs="yzt")
    coeffs = LinearStaticCoefficients([0.08, -0.05, 0.01], [0.3, 2 * math.pi, math.pi / 2])
    ac = (0.1, 0.25, 0.0)
    qs = QuasiSteadyFlutterDerivatives.from_static(coeffs, 0.0, ac)
    pk = fl.flutter_speed(fl.DerivativeSystem(st, qs, B, RHO), 60.0)
    ss = fl.flutter_speed(fl.LinearModelSystem(st, LinearQuasiSteady(coeffs, B, RHO, 0.0, ac)), 60.0)
    assert status_name(pk.status) == status_name(ss.status) == "successful"
    np.testing.assert_allclose(float(pk.U_cr), float(ss.U_cr), rtol=1e-8)
    np.testing.assert_allclose(float(pk.f_cr), float(ss.f_cr), rtol=1e-8)
    # a constant reduced form: K^p FD does not depend on K
    P = reduced_power()
    np.testing.assert_allclose(np.asarray(qs(0.01)) * 0.01**P, np.asarray(qs(3.0)) * 3.0**P, rtol=1e-13,
                               atol=1e-15)


def test_quasi_steady_policy_limits_and_continuity():
    tab = _qs_table(KTAB[10:])  # starts at K0 ~ 0.24
    K0 = float(tab.K[0])
    P = reduced_power()
    R = np.asarray(tab(1e-9)) * 1e-9**P
    # thin-aerofoil quasi-steady limits (module docstring), about mid-chord
    np.testing.assert_allclose(R[1, 0], -2 * math.pi, rtol=1e-7)  # K H1*
    np.testing.assert_allclose(R[1, 1], 2 * math.pi * 0.25, rtol=1e-7)  # K H2* = C_L' m_L
    np.testing.assert_allclose(R[1, 2], 2 * math.pi, rtol=1e-7)  # K² H3*
    np.testing.assert_allclose(R[2, 2], math.pi / 2, rtol=1e-7)  # K² A3*
    np.testing.assert_allclose(R[2, 0], -math.pi / 2, rtol=1e-7)  # K A1*
    # continuous at the first knot, and equal to the table there
    np.testing.assert_allclose(tab(K0 * (1 - 1e-12)), tab(K0), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(tab(K0), _flat(K0), rtol=1e-12, atol=1e-12)
    # the derivative offered matches central differences, on both sides of the first knot
    for k in (0.3 * K0, 0.9 * K0, 1.5 * K0):
        h = 1e-6 * k
        fd = (np.asarray(tab(k + h)) - np.asarray(tab(k - h))) / (2 * h)
        np.testing.assert_allclose(tab.derivative(k), fd, rtol=1e-6, atol=1e-6 * np.abs(fd).max())
    # above the table: extrapolation_high (default "error")
    with pytest.raises(ValueError, match="K = 20.0 is above the tabulated range.*extrapolation_high"):
        tab(20.0)
    np.testing.assert_allclose(_qs_table(KTAB, extrapolation_high="clamp")(20.0), _flat(KTAB[-1]), rtol=1e-13)


def test_divergence_does_not_depend_on_where_the_table_starts():
    st = _structure()
    # closed form (module docstring): U_div = sqrt(k_theta / (1/2 rho B² C_M'))
    k_theta = I * (2 * math.pi * FT) ** 2
    U_exact = math.sqrt(k_theta / (0.5 * RHO * B**2 * math.pi / 2))
    Uds = []
    for start in (0, 12, 18):  # K0 = 0.08, ~0.27, ~0.47
        ds = fl.DerivativeSystem(st, _qs_table(KTAB[start:]), B, RHO)
        Ud, status = ds.divergence(200.0)
        assert status_name(status) == "successful"
        Uds.append(float(Ud))
    np.testing.assert_allclose(Uds, U_exact, rtol=1e-12)
    # the held-end ("clamp") reading of the same tables depends on the start (the defect this fixes)
    clamp = [float(fl.DerivativeSystem(st, TabulatedFlutterDerivatives(KTAB[s:], _flat(KTAB[s:]), "clamp"), B,
                                       RHO).divergence(2000.0)[0]) for s in (0, 12)]
    assert abs(clamp[1] / clamp[0] - 1) > 0.05


@pytest.mark.slow  # ≥ 15 s under load (compilation-bound); CI runs it in the slow pass
def test_flutter_speed_unchanged_by_truncating_the_low_K_end():
    # K_cr ≈ 0.49 (IABSE 1.1a) lies inside both tables: U_cr is the same and not flagged k_out_of_range
    st = _structure()
    full = fl.flutter_speed(fl.DerivativeSystem(st, _qs_table(KTAB), B, RHO), 120.0)
    short = fl.flutter_speed(fl.DerivativeSystem(st, _qs_table(KTAB[12:]), B, RHO), 120.0)
    assert status_name(full.status) == status_name(short.status) == "successful"
    assert float(short.K_cr) > float(KTAB[12])
    np.testing.assert_allclose(float(short.U_cr), float(full.U_cr), rtol=1e-6)
    # docs/reference-values.md#iabse-1-1a-flutter: Theodorsen flat plate, U_cr = 77.45 m/s (reported; within 0.5 %)
    assert abs(float(full.U_cr) / 77.45 - 1) < 5e-3


def test_buffeting_self_excited_forces_tend_to_lqs():
    # FlutterDerivativeSelfExcited on a quasi-steady-policy table → the LQS transfer as f → 0
    tab = _qs_table(KTAB[12:])
    K0 = float(tab.K[0])
    U = 40.0
    se = FlutterDerivativeSelfExcited(tab, B, RHO)
    lqs = LinearQuasiSteady(LinearStaticCoefficients([0.0, 0.0, 0.0], [0.0, 2 * math.pi, math.pi / 2]), B, RHO, 0.0,
                            (0.0, 0.25, 0.25)).state_space(U)
    errs = []
    for frac in (0.1, 0.01):
        f = frac * K0 * U / (2 * math.pi * B)
        Q = np.asarray(se.section_matrix(jnp.asarray(f), U))
        Q_lqs = np.asarray(lqs.transfer(jnp.asarray(2 * math.pi * f)))
        errs.append(np.abs(Q - Q_lqs).max() / np.abs(Q_lqs).max())
    assert errs[1] < errs[0] / 5 and errs[1] < 0.02  # first-order convergence in K/K0


def test_out_of_range_messages_name_file_K_and_policies():
    tab = TabulatedFlutterDerivatives(KTAB[10:], _flat(KTAB[10:]), source="deck-fd.csv")
    with pytest.raises(ValueError) as e:
        tab(np.array([0.5, 0.05]))
    msg = str(e.value)
    for part in ("deck-fd.csv", "K = 0.05", "outside the tabulated range", "'quasi-steady'", "'clamp'", "'linear'"):
        assert part in msg, (part, msg)
    # traced: a run-time error with the same file, range and policies (the K reached is not known at trace time)
    with pytest.raises(Exception, match=r"deck-fd\.csv.*policies available: 'quasi-steady'"):
        jax.block_until_ready(jax.jit(lambda k: tab(k))(jnp.array(0.05)))
    with pytest.raises(ValueError, match="extrapolation='quasi-steady' needs the deck's quasi-steady derivatives"):
        TabulatedFlutterDerivatives(KTAB, _flat(KTAB), "quasi-steady")


# ------------------------------------------------------------------------------------------------
# Table order and duplicates (CSV)
# ------------------------------------------------------------------------------------------------


def test_tables_in_K_or_vstar_in_either_order(tmp_path):
    K = KTAB[::3]
    canon = _flat(K)
    ref = read_flutter_derivatives_csv(_write(tmp_path / "a.csv", K, canon), "scanlan-up")
    from jaxaero.conventions import from_canonical

    z = np.asarray(from_canonical(canon, K, "zasso"))
    vstar = 2 * np.pi / K
    cases = [(K[::-1], canon[::-1], "scanlan-up", "K"), (vstar, z, "zasso", "vstar"),
             (vstar[::-1], z[::-1], "zasso", "vstar")]
    for i, (x, vals, conv, xk) in enumerate(cases):
        tab = read_flutter_derivatives_csv(_write(tmp_path / f"t{i}.csv", x, vals, conv), conv, x_kind=xk)
        np.testing.assert_allclose(tab.K, ref.K, rtol=1e-14)
        np.testing.assert_allclose(tab.values, ref.values, rtol=1e-12, atol=1e-12)
    x = np.concatenate([K, K[4:5]])
    with pytest.raises(ValueError) as e:
        read_flutter_derivatives_csv(_write(tmp_path / "dup.csv", x, _flat(x)), "scanlan-up")
    msg = str(e.value)
    assert "dup.csv" in msg and repr(float(K[4])) in msg and "more than once" in msg


def _write(path, x, values, convention="scanlan-up"):
    write_flutter_derivatives_csv(path, x, values, convention)
    return path


# ------------------------------------------------------------------------------------------------
# Reference axis of the aerodynamic data (case files)
# ------------------------------------------------------------------------------------------------

CASE = """[case]
source = "test: typical section, FDs about {axis}"
[deck]
B = 31.0
rho = 1.22
[structure]
kind = "typical-section"
mass = 22740.0
inertia_cg = 2.0e6
frequency_z_hz = 0.1
frequency_theta_hz = 0.278
damping_ratio = 0.003
offset = 1.5
{ea}
[aero.flutter_derivatives]
kind = "table"
file = "{file}"
convention = "scanlan-up"
{ref}
"""


def _hand_shift(K, fd, e):
    """FDs about an axis e·B downstream of theirs, written out entry by entry (module docstring)."""
    P, H, A = (fd[:, r, :].copy() for r in range(3))
    P2, H2, A2 = P.copy(), H.copy(), A.copy()
    # z_O = z_E + e B theta: the z-dot (index 1 for L, M; 5 for D) and z (4; 6 for D) terms feed theta
    P2[:, 1] += e * P[:, 4]
    P2[:, 2] += e * P[:, 5]
    for X, X2 in ((H, H2), (A, A2)):
        X2[:, 1] += e * X[:, 0]
        X2[:, 2] += e * X[:, 3]
    # M_E = M_O + e B L
    A2 += e * H2
    return np.stack([P2, H2, A2], axis=1)


def _case(tmp_path, name, axis, ea, ref, file):
    (tmp_path / name).write_text(CASE.format(axis=axis, ea=ea, ref=ref, file=file))
    return tmp_path / name


@pytest.mark.slow  # long reproduction (≈9 s on 2 cores): `pytest -m slow` in CI (#17)
def test_fds_about_mid_chord_equal_fds_shifted_by_hand(tmp_path):
    K = KTAB
    x_e = 3.0  # elastic axis 3 m downstream of mid-chord
    write_flutter_derivatives_csv(tmp_path / "mid.csv", K, _flat(K))
    write_flutter_derivatives_csv(tmp_path / "ea.csv", K, _hand_shift(K, _flat(K), x_e / 31.0))
    mid = load_case(_case(tmp_path, "mid.toml", "mid-chord", f"elastic_axis = {x_e}",
                          'reference_axis = "mid-chord"', "mid.csv"))
    ea = load_case(_case(tmp_path, "ea.toml", "the elastic axis", "", 'reference_axis = "elastic-axis"', "ea.csv"))
    with pytest.warns(UserWarning, match=r"silent\.toml: \[aero\.flutter_derivatives\] reference_axis is not stated"):
        silent = load_case(_case(tmp_path, "silent.toml", "?", "", "", "mid.csv"))

    def ucr(c):
        r = fl.flutter_speed(fl.DerivativeSystem(c.structure, c.flutter_derivatives, c.B, c.rho), 150.0)
        assert status_name(r.status) == "successful"
        return float(r.U_cr)

    u_mid, u_ea, u_silent = ucr(mid), ucr(ea), ucr(silent)
    np.testing.assert_allclose(u_mid, u_ea, rtol=1e-9)
    assert abs(u_silent / u_mid - 1) > 0.02  # the axis matters: ignoring it changes U_cr


def test_reference_axis_errors_and_static_shift(tmp_path):
    write_flutter_derivatives_csv(tmp_path / "mid.csv", KTAB, _flat(KTAB))
    with pytest.raises(ValueError) as e:
        load_case(_case(tmp_path, "noea.toml", "mid-chord", "", 'reference_axis = "mid-chord"', "mid.csv"))
    msg = str(e.value)
    assert "noea.toml" in msg and "[aero.flutter_derivatives] reference_axis" in msg and "elastic_axis" in msg
    with pytest.raises(ValueError, match=r"reference_axis = 'quarter'.*'elastic-axis', 'mid-chord'"):
        load_case(_case(tmp_path, "bad.toml", "?", "elastic_axis = 1.0", 'reference_axis = "quarter"', "mid.csv"))
    # static coefficients about mid-chord, elastic axis e·B downstream: C_M(EA) = C_M(mid) + e C_L
    text = CASE.format(axis="mid", ea="elastic_axis = 3.1", ref='reference_axis = "mid-chord"', file="mid.csv")
    text += ('[aero.static]\nkind = "linear"\nvalues = [0.1, 0.2, 0.03]\nslopes = [0.0, 6.0, 1.5]\n'
             'reference_axis = "mid-chord"\n')
    (tmp_path / "st.toml").write_text(text)
    c = load_case(tmp_path / "st.toml")
    e = 3.1 / 31.0
    np.testing.assert_allclose(c.static_coefficients(0.0), [0.1, 0.2, 0.03 + e * 0.2], rtol=1e-14)
    np.testing.assert_allclose(c.static_coefficients.derivative(0.0), [0.0, 6.0, 1.5 + e * 6.0], rtol=1e-14)


def test_case_quasi_steady_policy_needs_static_coefficients(tmp_path):
    write_flutter_derivatives_csv(tmp_path / "mid.csv", KTAB, _flat(KTAB))
    text = CASE.format(axis="ea", ea="", ref='extrapolation = "quasi-steady"', file="mid.csv").replace(
        "offset = 1.5", "offset = 0.0")
    (tmp_path / "q.toml").write_text(text)
    with pytest.raises(ValueError) as e:
        load_case(tmp_path / "q.toml")
    msg = str(e.value)
    assert "q.toml" in msg and "extrapolation = 'quasi-steady'" in msg and "[aero.static]" in msg
    # with [aero.static] (flat plate): the table's limits are those of thin-aerofoil theory
    (tmp_path / "q.toml").write_text(text + '[aero.static]\nkind = "linear"\nvalues = [0.0, 0.0, 0.0]\n'
                                     'slopes = [0.0, 6.283185307179586, 1.5707963267948966]\n')
    c = load_case(tmp_path / "q.toml")
    R = np.asarray(c.flutter_derivatives(1e-9)) * 1e-9 ** reduced_power()
    np.testing.assert_allclose([R[1, 2], R[2, 2], R[1, 0]], [2 * math.pi, math.pi / 2, -2 * math.pi], rtol=1e-7)



def test_case_range_check_and_cli_message_of_a_traced_table_error():
    # tacoma-mataich2025: table over K in [0.2, 12] with extrapolation = "error"; at 0.05 Hz and 30 m/s
    # K = 2π·0.05·B/U (B = 11.9 m) ≈ 0.125 < 0.2
    case = load_case("tacoma-mataich2025")
    B_t = case.B
    case.check_fd_range([0.5, 1.0], [10.0])  # inside: no error
    with pytest.raises(ValueError) as e:
        case.check_fd_range([0.05, 0.5], [30.0])
    msg = str(e.value)
    K_low = 2 * math.pi * 0.05 * B_t / 30.0
    for part in ("tacoma-mataich2025-derivatives.csv", "[aero.flutter_derivatives] file", "K = 2πfB/U",
                 f"{K_low:.4g}"[:5], "'quasi-steady'", "'clamp'", "'linear'"):
        assert part in msg, (part, msg)
    # inside jit the same table stops the run; the CLI prints only the check's message
    from jaxaero.cli import runtime_error_message

    tab = case.flutter_derivatives
    with pytest.raises(RuntimeError) as e:
        jax.block_until_ready(jax.jit(lambda k: tab(k))(jnp.array(0.1)))
    short = runtime_error_message(e.value)
    assert short.startswith("tacoma-mataich2025-derivatives.csv") and "policies available" in short
    assert "Traceback" not in short and "\n" not in short
    assert runtime_error_message(RuntimeError("something else")) is None
