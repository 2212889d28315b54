"""The frequency-independent K17 models built from a case file (CQS, MQS, MBM, CMBM) and SumOfForces.

Expected numbers: the Tacoma case's tabulated-FD flutter speed (independent route, jaxaero.flutter on
the FD table; 19.0 m/s by the table's calibration) and invariants (a sum of models forces the sum of
their forces; CMBM carries the p-k complex modes, so its damping vanishes at the FD flutter speed).
"""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxaero import flutter as fl
from jaxaero._results import RESULTS
from jaxaero.cli import main
from jaxaero.forces.base import Kinematics, LinearSumOfForces, SumOfForces, WindSample
from jaxaero.forces.corrected import CorrectedQuasiSteady
from jaxaero.forces.quasi_steady import LinearSteady, QuasiSteady
from jaxaero.io import load_case


@pytest.fixture(scope="module")
def tacoma():
    case = load_case("tacoma-mataich2025")
    dsys = fl.DerivativeSystem(case.structure, case.flutter_derivatives, case.B, case.rho)
    return case, float(fl.flutter_speed(dsys, 40.0).U_cr)


def _max_growth(case, name, U):
    sys_ = fl.QuasiSteadySystem(case.structure, case.force_model(name, U=U))
    lam = np.linalg.eigvals(np.asarray(sys_.state_matrix(U)))
    return float(np.max(lam.real))


def test_cmbm_and_mbm_from_the_case_flutter_where_the_fds_do(tacoma):
    case, Ucr = tacoma
    # CMBM: exact complex modes → zero net damping at the FD flutter speed, negative just below
    assert abs(_max_growth(case, "CMBM", Ucr)) < 1e-6
    assert _max_growth(case, "CMBM", 0.97 * Ucr) < 0
    # MBM (FDs at the still-air frequencies, no coupling): this flutter is torsional, so MBM brackets
    # it closely; the still-air vs in-wind frequency (≈ 3 % apart) shifts it by a few per cent
    assert _max_growth(case, "MBM", 0.9 * Ucr) < 0 < _max_growth(case, "MBM", 1.1 * Ucr)


def test_frequency_models_run_from_the_case_with_static_and_buffeting_forces(tacoma):
    case, Ucr = tacoma
    U = 0.8 * Ucr
    for name in ("CQS", "MQS", "MBM", "CMBM"):
        model = case.force_model(name, U=U)
        if name == "CQS":
            assert type(model) is CorrectedQuasiSteady  # the nonlinear CQS (LinearCorrectedQuasiSteady is the other)
        else:  # linear self-excited forces + LST: a linear sum (flutter-ready through state_space)
            assert isinstance(model, LinearSumOfForces) and isinstance(model.models[1], LinearSteady)
        res = case.run(model=model, U=U, duration=20.0, dt=0.02)
        assert res.status == RESULTS.successful and np.all(np.isfinite(np.asarray(res.q)))
    with pytest.raises(ValueError, match="flutter derivatives"):
        load_case("diana2010-section").force_model("MQS", U=20.0)
    with pytest.raises(ValueError, match="valid: .*CMBM"):
        case.force_model("XYZ")
    with pytest.raises(ValueError, match="give U > 0"):
        case.force_model("CMBM", U=-1.0)


def test_sum_of_forces_is_the_sum():
    # invariant: forces, state and validity of a SumOfForces are those of its members
    from jaxaero.aero.static import LinearStaticCoefficients

    c = LinearStaticCoefficients(np.array([1.0, 0.1, 0.02]), np.array([0.0, 3.0, 1.1]))
    a, b = QuasiSteady(c, 12.3, aero_centre=(0, 0.25, 0)), LinearSteady(c, 12.3)
    s = SumOfForces(a, b)
    kin = Kinematics(jnp.array([0.0, 0.1, 0.02]), jnp.array([0.0, 0.3, 0.01]), jnp.zeros(3))
    w = WindSample.frozen(20.0, 1.0, 0.0, -0.5)
    t = jnp.asarray(0.3)
    st = s.init(kin, w)
    expected = a.forces(None, t, kin, w) + b.forces(None, t, kin, w)
    np.testing.assert_allclose(s.forces(st, t, kin, w), expected, rtol=1e-14)
    assert not s.uses_acceleration and bool(s.valid(st, t, kin, w))
    with pytest.raises(ValueError, match="SumOfForces"):
        SumOfForces()
    jax.tree_util.tree_map(np.asarray, s)  # a pytree like any model


def test_cli_runs_the_frequency_models(capsys):
    assert main(["simulate", "tacoma-mataich2025", "--model", "CMBM", "--duration", "20", "--json"]) == 0
    assert json.loads(capsys.readouterr().out.splitlines()[-1])["model"] == "CMBM"
    # the case has no [turbulence]/[aero.admittance]: the wind and the admittance are given as flags
    assert main(["buffet", "tacoma-mataich2025", "--model", "MQS", "--speeds", "8", "12", "--intensity", "0.12", "0.09",
                 "0.06", "--length-scale", "140", "50", "56", "--admittance", "unit", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [r["U"] for r in out["results"]] == [8.0, 12.0]
    assert all(np.isfinite(r["fd_std"]).all() for r in out["results"])
