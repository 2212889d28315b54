"""Variable-projection RFA identification (identification.rational).

Sources of the expected numbers: docs/reference-values.md#jones (R.T. Jones' two-lag
approximation has max |C_fit − C| = 0.0145 on k ∈ [0.01, 10]; issue 4 acceptance 0.015 / 0.002),
finite differences (gradient), the generating parameters of synthetic data, and invariants.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from identification.rational import (
    fit_flutter_derivatives,
    fit_rational,
    fit_theodorsen,
    projected_loss,
)
from jaxaero.aero.derivatives import FlatPlateDerivatives
from jaxaero.aero.rational import fit_theodorsen_lags, rational_basis, solve_rational_coefficients
from jaxaero.aero.theodorsen import theodorsen

K_DENSE = np.geomspace(0.01, 10.0, 3000)


def _theodorsen_err(fit):
    return float(np.max(np.abs(np.asarray(fit(1j * K_DENSE)) - np.asarray(theodorsen(K_DENSE)))))


def test_theodorsen_two_lags_jones_like():
    # docs/reference-values.md#jones: Jones' 2-lag fit reaches 0.0145; acceptance ≤ 0.015 on k ∈ [0.01, 10].
    fit, a, b = fit_theodorsen(2, k=np.geomspace(0.01, 10.0, 200), n_restarts=2)
    assert _theodorsen_err(fit) <= 0.015
    # Jones-like: C(0) = c0 + 0 ≈ 1 and C(∞) = c0 − Σa ≈ 1/2 (theory), poles of the Jones order 0.05–0.3
    assert abs(float(fit.coefficients[0]) - 1.0) < 0.03
    assert abs(float(fit.coefficients[0]) - a.sum() - 0.5) < 0.03
    assert 0.02 < b[0] < 0.15 and 0.15 < b[1] < 0.6
    assert fit.certificate.stable and fit.certificate.min_pole > 0


def test_theodorsen_four_lags():
    # issue acceptance: 4 lags ≤ 0.002 on k ∈ [0.01, 10]
    fit, _, _ = fit_theodorsen(4, k=np.geomspace(0.01, 10.0, 200), n_restarts=2)
    assert _theodorsen_err(fit) <= 0.002
    assert np.all(np.diff(np.asarray(fit.poles)) > 0)


def test_flat_plate_fd_matrix_shared_lags():
    # Flat-plate FD matrix (Theodorsen, exact) with 4 shared lags over K = 0.05–3: the stated accuracy is
    # every FD within 1 % of that FD's largest magnitude on the range (measured 0.37 %).
    K = np.geomspace(0.05, 3.0, 40)
    fd = np.asarray(FlatPlateDerivatives()(K))
    fit = fit_flutter_derivatives(K, fd, 4, n_restarts=2)
    rfa = fit.to_rfa()
    assert rfa.n_lags == 4
    fr = np.asarray(rfa.flutter_derivatives(K))
    rows = slice(1, 3)  # the 8 non-zero flat-plate FDs (H1–H4, A1–A4); the drag row is zero
    err = np.max(np.abs(fr - fd)[:, rows], axis=0)
    scale = np.max(np.abs(fd[:, rows]), axis=0)
    nz = scale > 0
    assert nz.sum() == 8
    assert np.max(err[nz] / scale[nz]) < 0.01
    # invariant: quasi-steady limit of the fitted RFA (Q(0) = A1): lift slope 2π, moment slope π/2
    assert abs(float(rfa.A[0, 1, 2]) - 2 * np.pi) < 0.02 * 2 * np.pi
    # invariant: the residuals returned are the fit minus the data
    Q = np.asarray(rfa(1j * K))
    assert np.allclose(np.asarray(fit.residuals), Q - np.asarray(fit.data), atol=1e-9)


def test_gradient_wrt_poles_matches_finite_differences():
    # independent: central finite differences of the projected loss
    K = np.geomspace(0.02, 5.0, 50)
    Y = jnp.asarray(np.asarray(theodorsen(K))[:, None])
    p = jnp.asarray(1j * K)
    w = jnp.ones(K.size)
    x = jnp.asarray([-2.0, -0.5, 0.7])
    loss = jax.jit(projected_loss, static_argnums=(4, 5))
    g = np.asarray(jax.jit(jax.grad(projected_loss), static_argnums=(4, 5))(x, p, Y, w, (0,), True))
    h = 1e-6
    for i in range(3):
        e = jnp.zeros(3).at[i].set(h)
        fd = (loss(x + e, p, Y, w, (0,), True) - loss(x - e, p, Y, w, (0,), True)) / (2 * h)
        assert abs(g[i] - float(fd)) <= 1e-6 * max(1.0, abs(g).max())


def test_recovers_known_poles_from_noisy_data():
    # synthetic: H = 0.5 + 1.0 p/(p + 0.1) − 0.7 p/(p + 1.2), p = iK, plus complex noise σ = 1e-3
    K = np.geomspace(0.01, 10.0, 200)  # same shapes as the 2-lag Theodorsen fit: one compilation
    p = 1j * K
    H = 0.5 + 1.0 * p / (p + 0.1) - 0.7 * p / (p + 1.2)
    rng = np.random.default_rng(1)
    sigma = 1e-3
    Hn = H + sigma * (rng.standard_normal(K.size) + 1j * rng.standard_normal(K.size)) / np.sqrt(2)
    fit = fit_rational(K, Hn, 2, terms=(0,), n_restarts=2)
    d = np.asarray(fit.poles)
    assert np.allclose(d, [0.1, 1.2], rtol=0.03)
    assert np.allclose(np.asarray(fit.coefficients), [0.5, 1.0, -0.7], atol=0.02)
    # invariant: residual RMS ≈ noise σ (5 fitted parameters out of 400 real equations)
    rms = float(np.sqrt(np.mean(np.abs(np.asarray(fit.residuals)) ** 2)))
    assert 0.8 * sigma < rms < 1.2 * sigma


def test_bad_input():
    K = np.geomspace(0.1, 2.0, 5)
    H = np.ones(5, complex)
    with pytest.raises(ValueError, match="too few"):
        fit_rational(K, H, 4, terms=(0, 1, 2))
    with pytest.raises(ValueError, match=r"fit_rational: data: non-finite value \(nan\+0j\) at data\[2\]"):
        fit_rational(K, np.array([1, 2, np.nan, 1, 1], complex), 1, terms=(0,))
    with pytest.raises(ValueError, match=r"fit_rational: K must be > 0; got -0\.1 at K\[0\]"):
        fit_rational(-K, H, 1, terms=(0,))
    with pytest.raises(ValueError, match="init_poles"):
        fit_rational(K, H, 1, terms=(0,), init_poles=[-0.3])
    with pytest.raises(ValueError, match="n_lags"):
        fit_rational(K, H, 0, terms=(0,))
    with pytest.raises(ValueError, match="fd must have shape"):
        fit_flutter_derivatives(K, np.zeros((5, 3, 5)), 1)


def test_per_term_poles_recover_each_entry():
    # synthetic: two entries with different single poles, H_e = c0_e + c_e p/(p + d_e); per-term lags
    # must recover each entry's own pole (shared lags cannot: one pole for both)
    K = np.geomspace(0.01, 10.0, 200)
    p = 1j * K
    H = np.stack([0.2 + p / (p + 0.1), 1.0 - 0.5 * p / (p + 2.0)], axis=-1)
    fit = fit_rational(K, H, 1, terms=(0,), shared=False, n_restarts=2)
    assert np.allclose(np.asarray(fit.poles)[:, 0], [0.1, 2.0], rtol=1e-5)
    assert fit.max_error < 1e-8
    assert np.allclose(np.asarray(fit(p)), H, atol=1e-8)
    # invariant: the shared fit of the same data is worse (one pole for two time scales)
    shared = fit_rational(K, H, 1, terms=(0,), n_restarts=2)
    assert shared.max_error > 100 * fit.max_error


def test_poles_below_floor_raise():
    # the true pole 0.1 lies below the requested floor: the fit reports the degenerate pole
    K = np.geomspace(0.01, 10.0, 200)
    p = 1j * K
    with pytest.raises(ValueError, match="poles driven non-positive"):
        fit_rational(K, 0.5 + p / (p + 0.1), 1, terms=(0,), n_restarts=2, pole_floor=0.5)


def _vector_fitting_max_err(k, n):
    """Max error (dense grid) of the small real-pole vector-fitting baseline of benchmarks/rational.py at
    equal order, on the same fit grid (loaded from its file: benchmarks/ is not a package)."""
    import importlib.util
    import pathlib

    path = pathlib.Path(__file__).resolve().parents[1] / "benchmarks" / "rational.py"
    spec = importlib.util.spec_from_file_location("_bench_rational", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    a, r, d = mod.vector_fit_real(1j * k, np.asarray(theodorsen(k)), n)
    H = d + np.sum(r[None, :] / (1j * K_DENSE[:, None] - a[None, :]), axis=1)
    return float(np.max(np.abs(H - np.asarray(theodorsen(K_DENSE)))))


def _peaks(a):
    """Local maxima of |residual| along K (end points included), descending, relative to the largest."""
    a = np.asarray(a)
    left = np.concatenate([[True], a[1:] >= a[:-1]])
    right = np.concatenate([a[:-1] >= a[1:], [True]])
    pk = np.sort(a[left & right])[::-1]
    return pk / pk[0]


@pytest.mark.slow  # long reproduction (≈6 s on 2 cores): `pytest -m slow` in CI (#17)
def test_minimax_theodorsen_beats_least_squares_and_vector_fitting():
    # 4 lags: the minimax fit's max error is below the least-squares fit's (same model, same data) and
    # below the real-pole vector-fitting baseline at equal order (benchmarks/rational.py; 0.00085 on the
    # benchmark's 400-point grid, computed here on this grid).  Measured: L2 0.00109, VF 0.00084, max 0.00049.
    k = np.geomspace(0.01, 10.0, 200)
    ls, _, _ = fit_theodorsen(4, k=k, n_restarts=2)
    mm, _, b = fit_theodorsen(4, k=k, n_restarts=2, norm="max")
    err_ls, err_mm = _theodorsen_err(ls), _theodorsen_err(mm)
    assert err_mm <= err_ls
    assert err_mm <= min(_vector_fitting_max_err(k, 4), 0.00085)
    assert mm.norm == "max" and ls.norm == "l2"
    assert mm.certificate.stable and mm.certificate.min_pole > 0 and np.all(np.diff(b) > 0)
    # invariant: the minimax fit trades RMS for max error (least squares has the smallest RMS)
    def rms(f):
        return float(np.sqrt(np.mean(np.abs(np.asarray(f.residuals)) ** 2)))

    assert rms(mm) >= rms(ls)
    # invariant: loss is the max error in units of the data RMS, restart losses those of the L2 restarts
    ynorm = float(np.sqrt(np.mean(np.abs(np.asarray(theodorsen(k))) ** 2)))
    assert abs(float(mm.loss) * ynorm - mm.max_error) < 1e-12
    assert float(mm.loss) < float(np.min(mm.restart_losses))
    # equioscillation (best Chebyshev approximation): the n_lags + 1 largest residual peaks are equal to
    # 10 % (measured: 6 peaks within 0.7 %), unlike the least-squares fit's (second peak ≈ 0.5 of the first)
    assert np.all(_peaks(np.abs(np.asarray(mm.residuals)))[:5] >= 0.9)
    assert _peaks(np.abs(np.asarray(ls.residuals)))[1] < 0.7


@pytest.mark.slow  # long reproduction (≈8 s on 2 cores): `pytest -m slow` in CI (#17)
def test_minimax_theodorsen_two_lags_beats_jones():
    # docs/reference-values.md#jones: Jones' 2 lags reach 0.0145 on k ∈ [0.01, 10]; the minimax 2-lag fit (measured
    # 0.0068) is well below it and below the least-squares one (0.0109); its 3 largest peaks equioscillate.
    # Shared poles with a second, all-zero entry (an unmeasured FD row): it is fitted exactly (r = 0) and
    # must neither break the per-entry Lawson weights nor change the Theodorsen entry's fit.
    k = np.geomspace(0.01, 10.0, 200)
    ls, _, _ = fit_theodorsen(2, k=k, n_restarts=2)
    C = np.asarray(theodorsen(k))
    mm = fit_rational(k, np.stack([C, np.zeros_like(C)], axis=-1), 2, terms=(0,), n_restarts=2, norm="max")
    err = float(np.max(np.abs(np.asarray(mm(1j * K_DENSE))[:, 0] - np.asarray(theodorsen(K_DENSE)))))
    assert err <= min(_theodorsen_err(ls), 0.0075)
    assert np.all(_peaks(np.abs(np.asarray(mm.residuals[:, 0])))[:3] >= 0.9)
    assert np.allclose(np.asarray(mm.coefficients[:, 1]), 0.0) and np.allclose(np.asarray(mm.residuals[:, 1]), 0.0)
    assert mm.certificate.stable and mm.data.shape == (200, 2)


def test_minimax_bad_input():
    K = np.geomspace(0.1, 2.0, 5)
    H = np.ones(5, complex)
    with pytest.raises(ValueError, match=r"norm must be one of .*got norm='linf'"):
        fit_rational(K, H, 1, terms=(0,), norm="linf")
    # a wrong type: ValueError from the library's own check, or TypeError from the jaxtyping/beartype
    # runtime check of the annotation ``norm: str`` when JAXAERO_STRICT is on (tests/conftest.py)
    with pytest.raises((ValueError, TypeError), match="norm"):
        fit_theodorsen(2, norm=None)
    with pytest.raises(ValueError, match="minimax_iterations"):
        fit_rational(K, H, 1, terms=(0,), norm="max", minimax_iterations=0)


def test_linear_solve_matches_numpy_lstsq():
    # Independent computation: numpy.linalg.lstsq (SVD) on the explicit real-stacked, weighted basis
    # [1, p, p/(p + d_n)] built here by hand, for given poles; the core solve is the one every fit uses.
    rng = np.random.default_rng(3)
    K = np.geomspace(0.05, 4.0, 60)
    p = 1j * K
    d = np.array([0.2, 1.5])
    Y = rng.normal(size=(60, 2)) + 1j * rng.normal(size=(60, 2))
    w = rng.uniform(0.5, 2.0, size=60)
    Phi = np.stack([np.ones_like(p), p, p / (p + d[0]), p / (p + d[1])], axis=1)
    np.testing.assert_allclose(np.asarray(rational_basis(jnp.asarray(p), jnp.asarray(d), (0, 1))), Phi, rtol=1e-15)
    sw = np.sqrt(w)[:, None]
    A = np.concatenate([sw * Phi.real, sw * Phi.imag])
    ref = np.linalg.lstsq(A, np.concatenate([sw * Y.real, sw * Y.imag]), rcond=None)[0]
    c, r = solve_rational_coefficients(jnp.asarray(p), jnp.asarray(d), jnp.asarray(Y), jnp.asarray(w), (0, 1))
    np.testing.assert_allclose(np.asarray(c), ref, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(np.asarray(r), Phi @ ref - Y, rtol=1e-10, atol=1e-12)


def test_fixed_pole_theodorsen_lags_match_numpy_lstsq():
    # Independent computation: the Jones-form amplitudes of C(k) ≈ 1 − Σ a_n ik/(ik + b_n) for fixed poles
    # (constant fixed at C(0) = 1) by numpy.linalg.lstsq, on the default grid of fit_theodorsen_lags.
    for poles in ((0.02, 0.08, 0.25, 0.8), (0.03, 0.25)):
        b = np.asarray(poles)
        k = np.geomspace(0.01, 5.0, 200)
        C = np.asarray(theodorsen(k))
        basis = -(1j * k[:, None]) / (1j * k[:, None] + b[None, :])
        ref = np.linalg.lstsq(np.concatenate([basis.real, basis.imag]), np.concatenate([(C - 1).real, (C - 1).imag]),
                              rcond=None)[0]
        a, b_out = fit_theodorsen_lags(poles)
        np.testing.assert_allclose(a, ref, rtol=1e-12)
        np.testing.assert_array_equal(b_out, b)
    with pytest.raises(ValueError, match=r"fit_theodorsen_lags: poles_k must be > 0; got -0\.1 at poles_k\[1\]"):
        fit_theodorsen_lags((0.02, -0.1))

