"""Identification of Diana's model from hysteresis loops (identification.loops)."""

import math
import pathlib

import jax.numpy as jnp
import numpy as np
import pytest
from hysteresis_fixtures import A0, BETA, RHO, STATIC, B, U  # noqa: E402

from identification.loops import (
    LoopRecord,
    closed_form,
    fit_loops,
    predict,
    prepare_loops,
    read_loops_csv,
    vstar_weights,
    write_loops_csv,
)
from jaxaero.experiments import torsional_loop
from jaxaero.forces.hysteresis import DianaHysteresis

TH_TRUE = A0 + math.radians(1.6)
C_TRUE = np.array([0.0, 0.3, 1.5])
SHARP = 5.0
TRUE = DianaHysteresis(STATIC, B, beta=BETA, rho=RHO, alpha0=A0, psi_threshold=TH_TRUE,
                       element_damping=C_TRUE, mode="smooth", sharpness=SHARP)
VSTARS = (7.0, 10.0, 50.0)
AMPS_DEG = (1.0, 1.5, 2.0, 2.5)
NOISE = 0.02  # 2 % of each coefficient's standard deviation over the data set
DATA = pathlib.Path(__file__).parent / "data" / "loops_example.csv"


@pytest.fixture(scope="module")
def clean_loops():
    return [torsional_loop(TRUE, U=U, vstar=v, amplitude=math.radians(a), samples_per_cycle=128)
            for v in VSTARS for a in AMPS_DEG]


@pytest.fixture(scope="module")
def noisy(clean_loops):
    sd = np.array([np.std(np.concatenate([np.asarray(lp.C[:, j]) for lp in clean_loops])) for j in range(3)])
    rng = np.random.default_rng(42)
    recs = [LoopRecord(np.asarray(lp.t), np.asarray(lp.psi),
                       np.asarray(lp.C) + NOISE * sd * rng.normal(size=lp.C.shape),
                       U, float(lp.vstar)) for lp in clean_loops]
    return prepare_loops(recs, B=B), sd


def test_gradient_fit_reaches_closed_form_on_polynomial_problem(noisy):
    # Acceptance: Adam + L-BFGS from β = 0 reaches the weighted least-squares β to 1e-6 relative.  The
    # reference is built independently here with numpy.linalg.lstsq on an explicit design matrix.
    data, _ = noisy
    w = vstar_weights(np.asarray(data.vstar))
    data = prepare_loops_like(data, w)
    res = fit_loops(data, STATIC, B=B, psi_ref=A0, fit_element=False, initial="zeros", steps=300)
    psi, rate, C = np.asarray(data.psi), np.asarray(data.rate), np.asarray(data.C)
    d = psi - A0
    X = np.stack([np.ones_like(d), d, rate, d**2, d * rate, d**3, d**2 * rate], axis=-1)
    sw = np.sqrt(w / np.asarray(data.n))[:, None]
    y = C - np.asarray(STATIC(jnp.asarray(psi)))
    ref = np.stack([np.linalg.lstsq((X * sw[..., None]).reshape(-1, 7), (y[..., j] * sw).reshape(-1), rcond=None)[0]
                    for j in range(3)])
    np.testing.assert_allclose(res.beta_closed_form, ref, rtol=1e-9)
    np.testing.assert_allclose(res.beta, ref, rtol=1e-6)
    assert bool(res.converged)


def prepare_loops_like(data, weights):
    """Same loops with other weights (no re-differentiation: the rate is carried over)."""
    recs = []
    for i in range(data.n_loops):
        n = int(data.n[i])
        recs.append(LoopRecord(np.arange(n) * 1.0, np.asarray(data.psi[i, :n]), np.asarray(data.C[i, :n]),
                               float(data.U[i]), float(data.vstar[i]), rate=np.asarray(data.rate[i, :n])))
    return prepare_loops(recs, B=B, weights=weights)


def test_fit_recovers_known_parameters_within_uncertainty_and_predicts_held_out(noisy, clean_loops):
    # Synthetic loops from known β, c, ψ_th plus 2 % noise: every estimate within 4 reported standard
    # deviations of the truth; residual RMS ≈ the noise level (correct model); and the fitted model
    # predicts a held-out loop (V* = 20, A = 1.75°) far better than the noise level.
    data, sd = noisy
    res = fit_loops(data, STATIC, B=B, psi_ref=A0, sharpness=SHARP)
    assert bool(res.converged)
    z_beta = (np.asarray(res.beta) - BETA) / np.asarray(res.beta_sd)
    assert np.max(np.abs(z_beta)) < 4.0, z_beta
    z_c = (np.asarray(res.element_damping) - C_TRUE) / np.asarray(res.element_damping_sd)
    assert np.max(np.abs(z_c)) < 4.0, z_c
    assert abs(float(res.psi_threshold) - TH_TRUE) < 4.0 * float(res.psi_threshold_sd)
    assert float(res.psi_threshold_sd) < math.radians(0.05)
    np.testing.assert_allclose(np.asarray(res.rms), np.broadcast_to(NOISE * sd, res.rms.shape), rtol=0.25)
    assert np.min(np.asarray(res.r2)) > 0.95
    held = torsional_loop(TRUE, U=U, vstar=20.0, amplitude=math.radians(1.75), samples_per_cycle=128)
    hd = prepare_loops([held], B=B)
    pred = np.asarray(predict(res.model, hd))[0]
    err = np.sqrt(np.mean((pred - np.asarray(held.C)) ** 2, axis=0))
    assert np.all(err < 0.25 * NOISE * sd), (err, NOISE * sd)
    # the polynomial model alone (D10 Fig. 20a) cannot: its held-out moment error is far larger
    beta_poly, _, _ = closed_form(data, STATIC, psi_ref=A0)
    poly = DianaHysteresis(STATIC, B, beta=beta_poly, alpha0=A0, psi_threshold=10.0, mode="smooth", sharpness=SHARP)
    err0 = np.sqrt(np.mean((np.asarray(predict(poly, hd))[0] - np.asarray(held.C)) ** 2, axis=0))
    assert err0[2] > 5 * err[2]


def test_closed_form_with_known_threshold_is_exact_on_clean_loops(clean_loops):
    # Noise-free loops, threshold known: β and c are linear, so least squares returns them exactly.
    data = prepare_loops(clean_loops, B=B)
    beta, c, rss = closed_form(data, STATIC, psi_ref=A0,
                               element=(TH_TRUE, SHARP, "smooth", math.radians(1.0), 0.01))
    np.testing.assert_allclose(beta, BETA, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(c, C_TRUE, atol=1e-8)
    assert rss < 1e-18


def test_loops_csv_round_trip_and_motion_form(tmp_path, clean_loops):
    # Writing and reading back reproduces the batch; the example file (ψ from motion, eq. 4) reads too.
    p = tmp_path / "loops.csv"
    write_loops_csv(p, clean_loops[:3], header="synthetic loops (model output), test")
    data = read_loops_csv(p, B=B)
    ref = prepare_loops(clean_loops[:3], B=B)
    np.testing.assert_allclose(data.psi, ref.psi, rtol=1e-11)
    np.testing.assert_allclose(data.C, ref.C, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(data.rate, ref.rate, rtol=1e-8, atol=1e-12)
    # Motion form: θ and w columns → ψ (D10 eq. 4) must match the generator's ψ.
    lp = clean_loops[0]
    th = np.degrees(np.asarray(lp.theta))
    rows = ["loop,t,U,vstar,theta_deg,CM"] + [f"0,{t:.15g},{U},{float(lp.vstar)},{a:.15g},{c:.15g}"
                                              for t, a, c in zip(np.asarray(lp.t), th, np.asarray(lp.C[:, 2]))]
    q = tmp_path / "motion.csv"
    q.write_text("\n".join(rows) + "\n")
    dm = read_loops_csv(q, B=B)
    assert dm.components == ("M",)
    np.testing.assert_allclose(dm.psi[0], lp.psi, atol=1e-12)
    ex = read_loops_csv(DATA, B=B)
    assert ex.n_loops == 2 and ex.components == ("D", "L", "M")


def test_bad_loop_input_raises_clear_errors(clean_loops):
    lp = clean_loops[0]
    t, psi, C = np.asarray(lp.t), np.asarray(lp.psi), np.asarray(lp.C)
    bad = C.copy()
    bad[5, 1] = np.nan
    with pytest.raises(ValueError, match=r"loop 0: C: non-finite"):
        prepare_loops([LoopRecord(t, psi, bad, U, 10.0)], B=B)
    with pytest.raises(ValueError, match=r"loop 0: psi: length"):
        prepare_loops([LoopRecord(t, psi[:-3], C, U, 10.0)], B=B)
    with pytest.raises(ValueError, match=r"not periodic"):
        n = int(0.7 * t.shape[0])
        prepare_loops([LoopRecord(t[:n], psi[:n], C[:n], U, 10.0)], B=B)
    ok = prepare_loops([LoopRecord(t[:90], psi[:90], C[:90], U, 10.0)], B=B, periodic=False)
    assert ok.n_loops == 1
    few = prepare_loops([LoopRecord(t[:6], psi[:6], C[:6], U, 10.0)], B=B, periodic=False)
    with pytest.raises(ValueError, match="parameters"):
        fit_loops(few, STATIC, B=B, psi_ref=A0, fit_element=False)
    t2 = t.copy()
    t2[10] += 1e-3
    with pytest.raises(ValueError, match="uniform"):
        prepare_loops([LoopRecord(t2, psi, C, U, 10.0)], B=B)
    with pytest.raises(ValueError, match="vstar"):
        prepare_loops([LoopRecord(t, psi, C, U, -1.0)], B=B)
    with pytest.raises(ValueError, match="weights"):
        prepare_loops([LoopRecord(t, psi, C, U, 10.0)], B=B, weights=[np.nan])
    with pytest.raises(ValueError, match="components"):
        prepare_loops([lp], B=B, components=("X",))
    with pytest.raises(ValueError, match="vstar"):
        vstar_weights([7.0, 0.0])
    np.testing.assert_allclose(vstar_weights([7.0, 14.0, 70.0]), [1.0, 0.5, 0.1])
