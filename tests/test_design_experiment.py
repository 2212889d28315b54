"""D-/A-optimal design of forced-motion tests through the simulator (issue #27, ``identification.design``).

References: the Fisher information of white Gaussian noise is JᵀJ of the σ-scaled simulated forces, so
it must equal the product of central finite differences of the simulator's forces (the DIANA forces are
linear in the element damping c_M, so the difference is exact to rounding); a torsional test whose angle
of attack never reaches the element's threshold (ψ amplitude ≈ A·√(1 + (b*ω/U)²) = 1.10·A < 1.3° above
the mean for A ≤ 1°) carries exactly zero information on c_M, so no D-optimal campaign can consist of such
tests only; and the exhaustive search is the definition of the optimum, so greedy + exchange must not
beat it and here (five candidates) reaches it.
"""

import math

import jax
import numpy as np
import pytest

from identification.design import design_criterion, design_experiment, fisher_information
from identification.simulator import ForcedMotionRecord, predict_record
from identification.transforms import Free
from jaxaero.io import load_case
from jaxaero.motion import HarmonicMotion
from jaxaero.wind.deterministic import SteadyWind

jax.config.update("jax_enable_x64", True)

SIGMA = np.array([0.01, 0.05, 0.01])
MASK_B = np.zeros((3, 7), bool)
MASK_B[2, 2] = MASK_B[2, 6] = True
PARAMS = {"beta": Free(mask=MASK_B), "element_damping": Free(mask=np.array([False, False, True]))}


@pytest.fixture(scope="module")
def setup():
    model = load_case("diana2010-section").force_model()
    off = math.radians(3.5) - float(model.alpha0)
    n = 301
    cands = []
    for a_deg in (0.5, 1.0, 2.0, 3.0):
        cands.append(ForcedMotionRecord(HarmonicMotion(1.0, [0.0, 0.0, math.radians(a_deg)], mean=(0.0, 0.0, off)),
                                        SteadyWind(7.0), np.zeros((n, 3)), dt=0.01, discard=100, sigma=SIGMA,
                                        name=f"torsion {a_deg}"))
    cands.append(ForcedMotionRecord(HarmonicMotion(1.2, [0.0, 0.03, 0.0], mean=(0.0, 0.0, off)), SteadyWind(7.0),
                                    np.zeros((n, 3)), dt=0.01, discard=100, sigma=SIGMA, name="heave"))
    F, names = fisher_information(model, cands, PARAMS)
    return model, cands, F, names


def test_fisher_equals_finite_differences_of_the_simulator(setup):
    import equinox as eqx

    model, cands, F, names = setup
    assert names == [("beta", 16), ("beta", 20), ("element_damping", 2)]
    rec = cands[3]
    h = 1e-3

    def forces(c):
        m = eqx.tree_at(lambda mm: mm.element_damping, model, model.element_damping.at[2].set(c))
        return np.asarray(predict_record(m, rec))[rec.discard:] / SIGMA

    c0 = float(model.element_damping[2])
    J = ((forces(c0 + h) - forces(c0 - h)) / (2 * h)).reshape(-1)
    np.testing.assert_allclose(F[3, 2, 2], J @ J, rtol=1e-7)


def test_sub_threshold_tests_carry_no_element_information(setup):
    _, _, F, _ = setup
    assert F[0, 2, 2] == 0.0 and F[1, 2, 2] == 0.0  # 0.5 and 1 deg: psi never reaches the threshold
    assert F[2, 2, 2] > 0 and F[3, 2, 2] > 0 and F[4, 2, 2] > 0
    # a campaign of sub-threshold tests only cannot identify c_M: singular information
    assert design_criterion(F[0] + F[1], "D") == -math.inf


@pytest.mark.parametrize("criterion", ["D", "A"])
def test_exhaustive_design_is_the_optimum_and_exchange_reaches_it(setup, criterion):
    model, cands, F, _ = setup
    ex = design_experiment(model, cands, PARAMS, 2, criterion=criterion)
    assert ex.exhaustive and len(ex.indices) == 2
    scores = {idx: design_criterion(F[list(idx)].sum(axis=0), criterion)
              for idx in [(i, j) for i in range(5) for j in range(i + 1, 5)]}
    assert ex.score == max(scores.values()) and scores[ex.indices] == ex.score
    assert set(ex.indices) & {2, 3, 4}  # at least one test crosses the element's threshold
    gr = design_experiment(model, cands, PARAMS, 2, criterion=criterion, exhaustive_limit=0)
    assert not gr.exhaustive and gr.score <= ex.score + 1e-12 * abs(ex.score)
    assert gr.indices == ex.indices
    np.testing.assert_allclose(ex.covariance, np.linalg.inv(ex.fisher), rtol=1e-12)


def test_design_input_errors(setup):
    model, cands, _, _ = setup
    with pytest.raises(ValueError, match="n = 6"):
        design_experiment(model, cands, PARAMS, 6)
    with pytest.raises(ValueError, match="criterion = 'E'"):
        design_experiment(model, cands, PARAMS, 2, criterion="E")


@pytest.mark.slow  # two vmapped replicate fits of 30 noise replicates (≈ 40 s on 2 cores)
def test_designed_campaign_has_smaller_threshold_scatter_than_the_naive_one():
    """D10's weakly identified ψ threshold (smooth gates), with β_M3 and c_M: 3 of 8 torsional tests
    (A = 0.75 … 3.5°) chosen D-optimally versus the naive evenly spread {1°, 2°, 3°}; 30 noise replicates
    of each campaign fitted through the simulator (Monte Carlo, not the Fisher matrix): the designed
    campaign's replicate std of ψ_threshold is clearly smaller (measured 9.5e-6 vs 2.1e-5 rad; the
    Fisher matrices predict 8.8e-6 vs 2.4e-5).  The bound 0.7 leaves room for the ±13 % sampling error of
    a 30-replicate std."""
    import equinox as eqx

    from identification.simulator import fit_replicates
    from identification.transforms import Bounded
    from jaxaero.simulate import simulate_forced

    truth = load_case("diana2010-section", ['model.mode="smooth"']).force_model()
    off = math.radians(3.5) - float(truth.alpha0)
    n, amps = 301, [0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 3.5]

    def rec(a, forces=None):
        mot = HarmonicMotion(1.0, [0.0, 0.0, math.radians(a)], mean=(0.0, 0.0, off))
        return ForcedMotionRecord(mot, SteadyWind(7.0), np.zeros((n, 3)) if forces is None else forces, dt=0.01,
                                  discard=100, sigma=SIGMA, name=f"A{a}")

    mask = np.zeros((3, 7), bool)
    mask[2, 2] = True
    th = float(truth.psi_threshold)
    params = {"beta": Free(mask=mask), "element_damping": Free(mask=np.array([False, False, True])),
              "psi_threshold": Bounded(th - 0.02, th + 0.02)}
    design = design_experiment(truth, [rec(a) for a in amps], params, 3)
    naive = [amps.index(a) for a in (1.0, 2.0, 3.0)]
    assert design.score > design_criterion(design.candidate_fisher[naive].sum(axis=0), "D")
    start = eqx.tree_at(lambda m: m.psi_threshold, truth, truth.psi_threshold + 0.003)
    rng = np.random.default_rng(5)
    scatter = {}
    for label, idx in (("naive", naive), ("design", list(design.indices))):
        recs, data = [], []
        for i in idx:
            clean = np.asarray(simulate_forced(truth, rec(amps[i]).motion, SteadyWind(7.0), dt=0.01, n_steps=n).forces)
            recs.append(rec(amps[i], clean))
            data.append(clean[None] + SIGMA * rng.standard_normal((30, n, 3)))
        reps = fit_replicates(start, recs, params, data)
        scatter[label] = float(np.std(reps.values["psi_threshold"]))
    print("designed", [amps[i] for i in design.indices], scatter)
    assert scatter["design"] < 0.7 * scatter["naive"]
