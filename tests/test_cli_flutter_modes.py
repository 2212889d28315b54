"""``jaxaero flutter CASE --speeds … --json``: in-wind modes by the case's mode names, in case order
(issue #14 item 6), and the case-format items of #14 item 9 (quasi-steady FD kind, modal masses from the
masses per unit length, sparse mode-shape CSVs, p-k cases without [aero.static], named modes).

Where the expected numbers come from:

* a p-k root is a fixed point: λ is an eigenvalue of the p-k state matrix A(U, ω = Im λ) (the definition
  of the method), and a state-space mode is an eigenvalue of A(U) — both recomputed here with NumPy;
* U_cr does not depend on the order in which a case lists its modes (a permutation of the equations);
* the quasi-steady FD kind is the LQS model written as FDs: p-k on it equals LQS state space;
* modal masses: m∫φ² dx with φ = sin(jπx/L) is m L/2 (the trapezoid rule is exact for these on a
  uniform grid over whole half-waves); the library's strip integration is compared with numpy.trapezoid.
"""

import json
import math

import numpy as np
import pytest

from jaxaero import flutter as fl
from jaxaero.cli import main
from jaxaero.io import load_case

M, I, FZ, FT = 22740.0, 2.47e6, 0.100, 0.278

# IABSE 1.1a, modes listed torsion first, named as an FE export would
REORDERED = f"""[case]
source = "test: IABSE 1.1a section with its modes listed torsion first"
[deck]
B = 31.0
rho = 1.22
[structure]
kind = "modal"
modal_mass = [{I}, {M}]
frequency_hz = [{FT}, {FZ}]
damping_ratio = 0.003
mode_shapes = [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0]]
mode_names = ["TS1", "VS1"]
[aero.static]
kind = "linear"
values = [0.0, 0.0, 0.0]
slopes = [0.0, 6.283185307179586, 1.5707963267948966]
[aero.flutter_derivatives]
kind = "flat-plate"
[model]
name = "LQS"
aero_centre = [0.0, 0.25, 0.0]
"""


def _json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_in_wind_modes_in_case_order_by_name(tmp_path, capsys):
    path = tmp_path / "reordered.toml"
    path.write_text(REORDERED)
    case = load_case(path)
    speeds = [15.0, 30.0, 45.0]
    pk = _json(capsys, ["flutter", str(path), "--speeds", *map(str, speeds), "--json"])
    assert pk["mode_names"] == ["TS1", "VS1"]
    # invariant: U_cr of the reordered case equals the IABSE case's (same equations, permuted)
    iabse = load_case("iabse-1.1a")
    ref = fl.flutter_speed(fl.DerivativeSystem(iabse.structure, iabse.flutter_derivatives, iabse.B, iabse.rho), 150.0)
    np.testing.assert_allclose(pk["U_cr"], float(ref.U_cr), rtol=1e-8)
    # participation of the flutter mode: kinetic-energy shares M_ii |eta_i|^2 recomputed here
    eta = np.array([complex(a, b) for a, b in pk["mode"]])
    share = np.array([I, M]) * np.abs(eta) ** 2
    np.testing.assert_allclose(list(pk["mode_participation"].values()), share / share.sum(), rtol=1e-10)
    # the energy-dominant coordinate at U_cr is kept under its own key; the flutter mode is named by its
    # branch of origin (issue #31): the branch that crosses zero starts as the torsional still-air mode
    # (0.278 Hz falling to f_cr ~ 0.194 Hz), which this case calls TS1, although heave carries most of
    # the kinetic energy at U_cr (the test asserted the energy-dominant name before)
    assert pk["energy_dominant_mode"] == ["TS1", "VS1"][int(np.argmax(share))] == "VS1"
    assert pk["flutter_mode_name"] == "TS1"
    assert 0.15 < pk["f_cr"] < FT  # the torsional frequency falls towards the heave one
    assert pk["mode_by_name"] == dict(zip(["TS1", "VS1"], pk["mode"]))

    system = fl.DerivativeSystem(case.structure, case.flutter_derivatives, case.B, case.rho)
    rows = pk["in_wind_modes"]
    assert [r["U"] for r in rows] == speeds
    for row in rows:
        assert [m["name"] for m in row["modes"]] == ["TS1", "VS1"]
        for m in row["modes"]:
            f, z = m["frequency_hz"], m["damping_ratio"]
            lam = 2 * math.pi * f * complex(-z, math.sqrt(1 - z * z)) / math.sqrt(1 - z * z)
            A = np.asarray(system.pk_state_matrix(row["U"], 2 * math.pi * f))
            w, V = np.linalg.eig(A)
            k = int(np.argmin(np.abs(w - lam)))
            assert abs(w[k] - lam) < 1e-6 * abs(lam)  # a fixed point of the p-k iteration
            shape = np.array([complex(*m["shape"][n]) for n in ("TS1", "VS1")])
            ref_dof = int(np.argmax(np.array([I, M]) * np.abs(shape) ** 2))  # the normalised component
            v = V[:2, k] / V[ref_dof, k]
            np.testing.assert_allclose(v, shape, rtol=1e-6, atol=1e-6)
        # case order: the torsion-named mode is the torsional one (still-air 0.278 Hz, 0.100 Hz)
        np.testing.assert_allclose(row["modes"][0]["shape"]["TS1"], [1.0, 0.0], atol=1e-14)
    assert abs(rows[0]["modes"][0]["frequency_hz"] / FT - 1) < 0.03
    assert abs(rows[0]["modes"][1]["frequency_hz"] / FZ - 1) < 0.03



def test_in_wind_modes_state_space(tmp_path, capsys):
    path = tmp_path / "reordered.toml"
    path.write_text(REORDERED)
    case = load_case(path)
    ss = _json(capsys, ["flutter", str(path), "--method", "state-space", "--speeds", "15", "30", "--json"])
    A_sys = fl.LinearModelSystem(case.structure, case.force_model("LQS"))
    for row in ss["in_wind_modes"]:
        w = np.linalg.eigvals(np.asarray(A_sys.state_matrix(row["U"])))
        assert [m["name"] for m in row["modes"]] == ["TS1", "VS1"]
        for m in row["modes"]:
            f, z = m["frequency_hz"], m["damping_ratio"]
            lam = 2 * math.pi * f * complex(-z, math.sqrt(1 - z * z)) / math.sqrt(1 - z * z)
            assert np.min(np.abs(w - lam)) < 1e-8 * abs(lam)
    # LQS with m_L = 1/4 flutters near 24.1 m/s (iabse-1.1a.toml): torsion damped at 15, negative at 30
    zeta_ts1 = [r["modes"][0]["damping_ratio"] for r in ss["in_wind_modes"]]
    assert zeta_ts1[0] > 0 > zeta_ts1[1]


def test_speeds_needs_an_eigen_method(capsys):
    assert main(["flutter", "iabse-1.1a", "--method", "mbm", "--speeds", "20"]) == 2
    assert "--speeds" in capsys.readouterr().err


def test_quasi_steady_fd_kind_equals_lqs(tmp_path, capsys):
    text = REORDERED.replace('kind = "flat-plate"', 'kind = "quasi-steady"')
    (tmp_path / "qs.toml").write_text(text)
    pk = _json(capsys, ["flutter", str(tmp_path / "qs.toml"), "--method", "pk", "--u-max", "60", "--json"])
    ss = _json(capsys, ["flutter", str(tmp_path / "qs.toml"), "--method", "state-space", "--u-max", "60", "--json"])
    assert pk["status"] == ss["status"] == "successful"
    np.testing.assert_allclose(pk["U_cr"], ss["U_cr"], rtol=1e-7)
    assert 20.0 < pk["U_cr"] < 30.0  # iabse-1.1a.toml: LQS with m_L = 1/4 flutters near 24.1 m/s
    # the FDs take [model] aero_centre unless the section states its own
    c = load_case(tmp_path / "qs.toml")
    np.testing.assert_allclose(c.flutter_derivatives.aero_centre, [0.0, 0.25, 0.0])
    (tmp_path / "qs2.toml").write_text(text.replace('kind = "quasi-steady"',
                                                    'kind = "quasi-steady"\naero_centre = [0.0, 0.2, 0.1]'))
    np.testing.assert_allclose(load_case(tmp_path / "qs2.toml").flutter_derivatives.aero_centre, [0.0, 0.2, 0.1])
    # without [aero.static] the kind has nothing to be built from
    no_static = text.split("[aero.static]")[0] + '[aero.flutter_derivatives]\nkind = "quasi-steady"\n'
    (tmp_path / "qs3.toml").write_text(no_static)
    with pytest.raises(ValueError, match=r"qs3\.toml: \[aero\.flutter_derivatives\] kind = 'quasi-steady'.*"
                                         r"\[aero\.static\]"):
        load_case(tmp_path / "qs3.toml")


def test_pk_case_without_static_coefficients(tmp_path, capsys):
    text = REORDERED.split("[aero.static]")[0] + '[aero.flutter_derivatives]\nkind = "flat-plate"\n'
    (tmp_path / "fd.toml").write_text(text)
    case = load_case(tmp_path / "fd.toml")
    assert case.static_coefficients is None
    out = _json(capsys, ["flutter", str(tmp_path / "fd.toml"), "--json"])
    assert out["method"] == "pk" and out["status"] == "successful"
    # the same p-k problem as the reordered case with static coefficients (they do not enter p-k)
    (tmp_path / "with.toml").write_text(REORDERED)
    c2 = load_case(tmp_path / "with.toml")
    ref = fl.flutter_speed(fl.DerivativeSystem(c2.structure, c2.flutter_derivatives, c2.B, c2.rho), 150.0)
    np.testing.assert_allclose(out["U_cr"], float(ref.U_cr), rtol=1e-10)
    assert main(["flutter", str(tmp_path / "fd.toml"), "--method", "state-space"]) == 2
    err = capsys.readouterr().err
    assert "fd.toml" in err and "[aero.static]" in err
    (tmp_path / "model.toml").write_text(text + '[model]\nname = "LQS"\n')
    with pytest.raises(ValueError, match=r"model\.toml: \[model\]: every force model needs static coefficients"):
        load_case(tmp_path / "model.toml")


SPAN = """[case]
source = "test: two-mode span model from a sparse mode-shape CSV"
[deck]
B = 20.0
[structure]
kind = "modal"
frequency_hz = [0.2, 0.5]
damping_ratio = 0.005
mode_shapes_file = "modes.csv"
mode_names = ["VS1", "TS1"]
{masses}
[aero.flutter_derivatives]
kind = "flat-plate"
"""


def test_modal_masses_from_masses_per_length_and_sparse_csv(tmp_path):
    L, n = 300.0, 61
    x = np.linspace(0.0, L, n)
    z1, t2 = np.sin(np.pi * x / L), np.sin(2 * np.pi * x / L)
    rows = "\n".join(f"{float(a)!r},{float(b)!r},{float(c)!r}" for a, b, c in zip(x, z1, t2))
    (tmp_path / "modes.csv").write_text("# only the non-zero DOF of each mode\nx,z1,theta2\n" + rows + "\n")
    m, inertia = 15000.0, 1.2e6
    (tmp_path / "span.toml").write_text(SPAN.format(masses=f"mass_per_length = {m}\ninertia_per_length = {inertia}"))
    c = load_case(tmp_path / "span.toml")
    assert c.modes == ("VS1", "TS1")
    st = c.structure
    # m∫φ_z² dx and I∫φ_θ² dx: numpy.trapezoid, and m L/2, I L/2 (exact on this grid)
    np.testing.assert_allclose(st.modal_mass, [m * np.trapezoid(z1**2, x), inertia * np.trapezoid(t2**2, x)],
                               rtol=1e-12)
    np.testing.assert_allclose(st.modal_mass, [m * L / 2, inertia * L / 2], rtol=1e-12)
    phi = np.asarray(st.mode_shapes)  # (nodes, 3, modes): absent columns are zero
    np.testing.assert_allclose(phi[:, 1, 0], z1, rtol=0, atol=0)
    np.testing.assert_allclose(phi[:, 2, 1], t2, rtol=0, atol=0)
    assert not phi[:, 0, :].any() and not phi[:, 2, 0].any() and not phi[:, 1, 1].any()
    # errors: a mode without any column; modal masses given twice; torsion mode without inertia
    only_z = "\n".join(f"{float(a)!r},{float(b)!r}" for a, b in zip(x, z1))
    (tmp_path / "modes.csv").write_text("x,z1\n" + only_z + "\n")
    with pytest.raises(ValueError, match=r"modes\.csv.*mode 2 \('TS1'\) has no column.*'theta2'"):
        load_case(tmp_path / "span.toml")
    (tmp_path / "modes.csv").write_text("x,z1,theta2\n" + rows + "\n")
    (tmp_path / "span.toml").write_text(SPAN.format(masses=f"modal_mass = [1.0, 2.0]\nmass_per_length = {m}"))
    with pytest.raises(ValueError, match=r"span\.toml: \[structure\] modal_mass / mass_per_length.*not both"):
        load_case(tmp_path / "span.toml")
    (tmp_path / "span.toml").write_text(SPAN.format(masses=f"mass_per_length = {m}"))
    with pytest.raises(ValueError, match=r"span\.toml: \[structure\] modal mass of mode 2.*inertia_per_length"):
        load_case(tmp_path / "span.toml")
    (tmp_path / "span.toml").write_text(SPAN.format(masses='modal_mass = [1.0, 2.0]\nmode_names = ["A", "A"]')
                                        .replace('mode_names = ["VS1", "TS1"]\n', ""))
    with pytest.raises(ValueError, match=r"span\.toml: \[structure\] mode_names = \['A', 'A'\]: name 'A' is used"):
        load_case(tmp_path / "span.toml")
