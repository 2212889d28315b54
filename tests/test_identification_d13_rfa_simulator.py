"""Issue 13, item 2: the D13 α-dependent rheological HF model and the Roger RFA of an LU model, both
fitted to forced-motion force histories through the simulator, checked against the closed-form
(frequency-domain) routes on the same truth.

Reference values: the records are simulated from a known truth (the same RK4 simulator the fit runs),
so a noise-free fit must return the truth to round-off (issue criterion ≤ 1e-6 relative).  The
frequency-domain routes (identification.rheology on exact transfer functions, identification.rational on
the exact FD table) fit the continuous-time transfer of the same truth; both routes are exact for this
model class, so they must agree with each other to the accuracy of the less tightly converged one.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from identification.d13 import (
    entry,
    forced_motion_record,
    mean_angle_wind,
    rheological_params,
    simulated_records,
    with_entry,
)
from identification.rational import fit_flutter_derivatives
from identification.rfa_records import canonical, harmonic_records, initial_rfa, rfa_params
from identification.rheology import fit_rheological_transfer
from identification.simulator import fit_through_simulator
from jaxaero.aero.rational import RationalFunctionApproximation, flat_plate_jones
from jaxaero.forces.band_superposition import RheologicalSelfExcited, RheologicalTransfer
from jaxaero.forces.unsteady import LinearUnsteady
from jaxaero.motion import HarmonicMotion

U, B, RHO = 10.0, 1.0, 1.25
ALPHA = np.array([-0.1, 0.0, 0.1])  # mean-angle grid [rad] (±5.7°)
M_THETA, L_Z = (2, 2), (1, 1)


def _bank(gain=1.0, pole=1.0):
    """(3, 3) bank whose moment-due-to-torsion (fitted below) and lift-due-to-heave transfers vary
    with α (order 0, one order-1 and one order-2 element each; poles d1, r2 ≥ 0.36, k2 ≥ 0.64: decay
    ≥ 1.8 /s at U/B = 10 /s); the seven others are a nonzero constant.  ``gain``/``pole`` scale the
    two α-dependent entries (a start off the truth)."""
    a = ALPHA
    na = a.size
    k0, c0, m0 = (np.full((na, 3, 3), v) for v in (0.3, -0.2, 0.01))
    k1, m2 = np.full((na, 3, 3, 1), 0.4), np.full((na, 3, 3, 1), 0.2)
    d1, k2, r2 = np.full((na, 3, 3, 1), 1.0), np.full((na, 3, 3, 1), 1.0), np.full((na, 3, 3, 1), 1.0)
    r, c = M_THETA
    k0[:, r, c], c0[:, r, c], m0[:, r, c] = gain * (1.2 + 2 * a), gain * (-0.5 + a), gain * (0.05 + 0.1 * a)
    k1[:, r, c, 0], d1[:, r, c, 0] = gain * (0.8 - a), pole * 0.4 * (1 + a)
    m2[:, r, c, 0], k2[:, r, c, 0], r2[:, r, c, 0] = gain * (-0.6 + a), pole * 1.5 * (1 + 2 * a), pole * 0.9 * (1 - a)
    r, c = L_Z
    k0[:, r, c], c0[:, r, c], m0[:, r, c] = gain * 0.1 * (1 + a), gain * (-3.0 + 2 * a), gain * (-0.7 + 0.5 * a)
    k1[:, r, c, 0], d1[:, r, c, 0] = gain * (1.1 + a), pole * 0.6 * (1 - a)
    m2[:, r, c, 0], k2[:, r, c, 0], r2[:, r, c, 0] = gain * (0.5 + a), pole * 0.8 * (1 + a), pole * 1.2 * (1 + a)
    return RheologicalTransfer.from_physical(a, k0=k0, c0=c0, m0=m0, k1=k1, d1=d1, m2=m2, k2=k2, r2=r2,
                                             batch_shape=(3, 3))


def _multisine(dof, K, amplitude):
    """Multi-sine motion of one DOF at reduced frequencies K (ω = K U/B), spread phases."""
    f = np.asarray(K) * U / (2 * math.pi * B)
    amp = np.zeros((f.size, 3))
    amp[:, dof] = amplitude
    ph = np.zeros((f.size, 3))
    ph[:, dof] = 1.3 * np.arange(f.size)
    return HarmonicMotion(f, amp, ph)


K_TESTS = np.array([0.15, 0.4, 1.0, 2.5])  # reduced frequencies of every forced-motion run


@pytest.mark.slow  # long reproduction (≈28 s on 2 cores): `pytest -m slow` in CI (#17)
def test_d13_rheology_from_time_domain_loops_at_three_mean_angles():
    """T_Mθ at three mean angles (3 angles × 8 element parameters = 24, their α-variation included)
    from three multi-sine forced torsion records (K = 0.15 … 2.5, 8 s each, start-up transient
    included), started 15 % (gains) and 20 % (poles) off.  Exact recovery ≤ 1e-6 (issue criterion);
    the transfer-function route (identification.rheology on the exact T(iK; α) of the same truth, no
    regularisation: data at every grid angle need none) must give the same parameters.  (Torsion
    records see only the θ column, so the seven other transfers of the bank — held here at another
    value — do not enter; heave records identify T_Lz in the same way, at twice the compile time:
    a second record group.)"""
    truth = RheologicalSelfExcited(_bank(), B=B, rho=RHO)
    cases = [(a, _multisine(2, K_TESTS, 0.02), (2,)) for a in ALPHA]  # torsion → M = T_Mθ θ (y = z = 0)
    recs = simulated_records(truth, cases, U=U, dt=0.02, n_samples=400)
    start = RheologicalSelfExcited(_bank(gain=1.15, pole=1.2), B=B, rho=RHO)
    params = rheological_params(start.transfer, [M_THETA])
    fit = fit_through_simulator(start, recs, params)
    assert fit.ok, fit.status
    assert fit.rank == fit.n_free == 24  # every element parameter at every angle identified
    tt, ft = truth.transfer, fit.target.transfer
    r, c = M_THETA
    for name in params:
        field = name.split(".")[1]
        np.testing.assert_allclose(np.asarray(getattr(ft, field))[:, r, c], np.asarray(getattr(tt, field))[:, r, c],
                                   rtol=1e-6, atol=1e-9, err_msg=name)
    for rep in fit.reports:
        np.testing.assert_array_less(1 - 1e-12, rep.r2)

    # transfer-function route on 30 K in [0.1, 3] of the exact T(iK; α), from the same start as the
    # time-domain fit (from its default variable-projection start it stops in another local minimum
    # here: observed at α = 0.1 with m0 free, k0 2.5 % off)
    KG = np.geomspace(0.1, 3.0, 30)
    true_entry, sim_entry = entry(tt, *M_THETA), entry(ft, *M_THETA)
    target = np.asarray(jax.vmap(lambda a: true_entry.transfer(jnp.asarray(KG), a))(jnp.asarray(ALPHA)))
    tf = fit_rheological_transfer(KG, ALPHA, target, n1=1, n2=1, smoothness=0.0, steps=0,
                                  init=entry(start.transfer, *M_THETA))
    assert bool(tf.optimisation.converged)
    pt, ps, pf = (e.at(jnp.asarray(ALPHA)) for e in (true_entry, sim_entry, tf.transfer))
    for n in ("k0", "c0", "m0", "k1", "d1", "m2", "k2", "r2"):
        t_, s_, f_ = (np.asarray(getattr(p, n)) for p in (pt, ps, pf))
        # simulator route: round-off (observed ≤ 1e-11); transfer route: its L-BFGS stop (gtol 1e-12
        # on the relative loss; observed data loss 8e-23, parameters ≤ 1.1e-9 from the simulator
        # route's); agreement stated at 1e-7 relative
        np.testing.assert_allclose(s_, t_, rtol=1e-9, atol=1e-12, err_msg=f"{n} simulator")
        np.testing.assert_allclose(f_, s_, rtol=1e-7, atol=1e-10, err_msg=f"{n} transfer route")
    # between the grid angles both follow the same C² spline of the same knots
    np.testing.assert_allclose(np.asarray(sim_entry.transfer(jnp.asarray(KG), 0.05)),
                               np.asarray(true_entry.transfer(jnp.asarray(KG), 0.05)), rtol=1e-9)


@pytest.mark.slow  # long reproduction (≈17 s on 2 cores): `pytest -m slow` in CI (#17)
def test_lu_rfa_from_forced_loops_matches_fd_table_route():
    """Poles and matrices of R.T. Jones' two-lag flat-plate RFA (jaxaero.aero.rational.flat_plate_jones)
    from 8 forced heave/pitch records (K = 0.1 … 2, one speed, 6 s each), started from the FD route's
    default start (poles log-spread in the K range) with all matrices zero.  Exact recovery ≤ 1e-6;
    the FD-table route (identification.rational on the exact FDs of the same truth) gives the same
    poles, the same matrices and the same Q(iK) (both parametrisations canonical: lags sorted)."""
    Bs = 0.5  # section chord (m): U/B = 20 /s, lag decay rates 1.8 and 12 /s
    truth = LinearUnsteady(flat_plate_jones(), Bs, RHO)
    K = np.array([0.1, 0.3, 0.8, 2.0])
    recs = harmonic_records(truth, K, U=U, dt=0.015, n_samples=400)
    start = LinearUnsteady(initial_rfa(K, 2), Bs, RHO)
    params = rfa_params(start.rfa)  # rows L, M × columns z, θ of A1 … A5, and d
    fit = fit_through_simulator(start, recs, params)
    assert fit.ok, fit.status
    assert fit.rank == fit.n_free == 5 * 4 + 2
    sim = canonical(fit.target.rfa)
    At, dt_ = np.asarray(truth.rfa.A), np.asarray(truth.rfa.d)
    np.testing.assert_allclose(np.asarray(sim.d), dt_, rtol=1e-6)  # issue criterion (observed 1.4e-11)
    np.testing.assert_allclose(np.asarray(sim.A), At, rtol=0, atol=1e-6 * np.max(np.abs(At)))  # (9e-13)
    np.testing.assert_array_equal(np.asarray(sim.A)[:, 0, :], 0.0)  # drag row and sway column not fitted
    np.testing.assert_array_equal(np.asarray(sim.A)[:, :, 0], 0.0)

    # FD-table route: 25 K in [0.05, 3] of the exact FDs, variable projection from its default start
    KG = np.geomspace(0.05, 3.0, 25)
    fd = np.asarray(truth.rfa.flutter_derivatives(jnp.asarray(KG)))
    tab = canonical(fit_flutter_derivatives(KG, fd, 2).to_rfa())
    # both routes are exact for this truth (observed: FD route 5e-16 from the truth, simulator route
    # 1.4e-11 in d and 9e-13 in A, Q(iK) 2.5e-13 apart); stated at 1e-9 (poles, matrices) and 1e-10 (Q)
    np.testing.assert_allclose(np.asarray(tab.d), np.asarray(sim.d), rtol=1e-9)
    np.testing.assert_allclose(np.asarray(tab.A), np.asarray(sim.A), rtol=0, atol=1e-9 * np.max(np.abs(At)))
    Qs, Qt = np.asarray(sim(1j * KG)), np.asarray(tab(1j * KG))
    assert np.max(np.abs(Qs - Qt)) <= 1e-10 * np.max(np.abs(Qt))


def test_canonical_orders_lags_and_keeps_q():
    """canonical() permutes lags with their matrices: Q(p) unchanged (the only non-uniqueness)."""
    rfa = flat_plate_jones()
    swapped = RationalFunctionApproximation(np.concatenate([rfa.A[:3], rfa.A[3:][::-1]]), np.asarray(rfa.d)[::-1])
    back = canonical(swapped)
    np.testing.assert_array_equal(np.asarray(back.d), np.asarray(rfa.d))
    np.testing.assert_array_equal(np.asarray(back.A), np.asarray(rfa.A))
    p = 1j * np.geomspace(0.05, 3.0, 7)
    np.testing.assert_allclose(np.asarray(swapped(p)), np.asarray(rfa(p)), rtol=1e-14)


def test_helpers_bad_input_and_entry_round_trip():
    bank = _bank()
    with pytest.raises(ValueError, match=r"mean_angle_wind: U must be"):
        mean_angle_wind(0.0, 0.0, 1.0)
    with pytest.raises(ValueError, match=r"alpha − alpha_static must lie"):
        mean_angle_wind(10.0, 2.0, 1.0)
    with pytest.raises(ValueError, match=r"entries must be distinct"):
        rheological_params(bank, [(2, 3)])
    with pytest.raises(ValueError, match=r"fields must be a non-empty subset"):
        rheological_params(bank, [(2, 2)], fields=("d1",))
    with pytest.raises(ValueError, match=r"alpha_mask must be \(3,\)"):
        rheological_params(bank, [(2, 2)], alpha_mask=[True, False])
    with pytest.raises(ValueError, match=r"rows must be distinct"):
        rfa_params(flat_plate_jones(), rows=(1, 1))
    with pytest.raises(ValueError, match=r"n_lags must be an int"):
        initial_rfa([0.1, 1.0], 0)
    rec = forced_motion_record(_multisine(2, [0.5], 0.01), np.ones((20, 3)), U=U, alpha=0.05, dt=0.01,
                               alpha_static=0.02, components=(2,))
    ws = rec.wind.evaluate(0.13)
    np.testing.assert_allclose(math.atan2(float(ws.w), float(ws.U)), 0.03, rtol=1e-12)  # α_LF − alpha_static
    # entry/with_entry are inverse: the bank rebuilt from its own entry is unchanged
    e = entry(bank, *M_THETA)
    assert e.batch_shape == ()
    back = with_entry(bank, *M_THETA, e)
    for f in ("k0", "k1", "d1_raw", "r2_raw"):
        np.testing.assert_array_equal(np.asarray(getattr(back, f)), np.asarray(getattr(bank, f)))
    # the mask frees exactly the named entries at every angle: 3 angles × 8 parameters
    spec = rheological_params(bank, [M_THETA])
    assert sum(int(np.sum(t.mask)) for t in spec.values()) == 24
