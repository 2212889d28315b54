"""Issue #15 (items 1, 5-flutter, 7, 8): no silent numbers from non-physical structures, float32, bad flags.

Every expected value comes from theory (the still-air eigenvalues of an uncoupled mode are
λ = ω(−ζ ± i√(1−ζ²)), so ζ < 0 grows from U = 0), an invariant (a batch member is the unbatched run) or
the published IABSE 1.1a flutter speed (docs/reference-values.md#iabse-1-1a-flutter: U_cr ≈ 77.45 m/s, so a sweep
that starts at 85 m/s starts above the instability).
"""

import functools
import json
import math
import pathlib
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxaero import flutter as fl
from jaxaero._results import RESULTS, status_name
from jaxaero.aero.derivatives import FlatPlateDerivatives, TabulatedFlutterDerivatives
from jaxaero.aero.rational import flat_plate_jones
from jaxaero.structure import (
    MIN_RECORD_PERIODS,
    MatrixStructure,
    ModalStructure,
    check_record_length,
    section_model,
    typical_section,
)

# IABSE 1.1a (docs/reference-values.md#iabse-1-1a)
B, RHO, M, I = 31.0, 1.22, 22740.0, 2.47e6
FZ, FT, ZETA = 0.100, 0.278, 0.003
U_MAX = 120.0
KTAB = np.geomspace(0.08, 12.0, 48)
SHAPES = np.eye(3)[None, :, 1:]  # (1, 3, 2): z of mode 0, θ of mode 1


@functools.lru_cache(maxsize=None)
def healthy():
    return section_model(M, I, (FZ, FT), ZETA, dofs="zt")


@functools.lru_cache(maxsize=None)
def negative_heave_damping():
    """ζ_z = −0.003: refused at construction (below), so built by ``eqx.tree_at`` (no ``__check_init__``), as a
    traced value inside ``vmap`` reaches the analyses."""
    return eqx.tree_at(lambda s: s.damping_ratio, healthy(), jnp.array([-ZETA, ZETA]))


@functools.lru_cache(maxsize=None)
def flat_table():
    K = jnp.asarray(KTAB)
    return TabulatedFlutterDerivatives(KTAB, eqx.filter_jit(FlatPlateDerivatives().__call__)(K))


# ------------------------------------------------------------------------- item 1: unstable at U_min


def test_negative_damping_is_refused_at_construction_naming_field_and_value():
    with pytest.raises(ValueError, match=r"ModalStructure\.damping_ratio must be in \[0, 1\); got -0\.003"):
        section_model(M, I, (FZ, FT), (-ZETA, ZETA), dofs="zt")
    base = typical_section(M, I, FZ, FT, ZETA)
    C = np.asarray(base.damping).copy()
    C[0, 0] = -C[0, 0]  # a negative dissipation in heave: C not positive semi-definite
    with pytest.raises(ValueError, match=r"MatrixStructure\.damping must be positive semi-definite.*-8\d\.\d"):
        MatrixStructure(base.mass, C, base.stiffness, base.mode_shapes)
    with pytest.raises(ValueError, match=r"ModalStructure\.modal_mass must be > 0; got -1\.0"):
        ModalStructure([-1.0, I], [FZ, FT], ZETA, SHAPES)
    with pytest.raises(ValueError, match=r"MatrixStructure\.mass must be positive definite"):
        MatrixStructure(-np.asarray(base.mass), base.damping, base.stiffness, base.mode_shapes)


def test_still_air_instability_flag_is_theory():
    # theory: uncoupled mode, Re λ = −ζω → grows exactly when ζ < 0; a coupled C with a negative
    # eigenvalue along a mode of M⁻¹K (here the heave DOF of an uncoupled section) grows the same way
    assert not bool(healthy().still_air_unstable())
    assert bool(negative_heave_damping().still_air_unstable())
    base = typical_section(M, I, FZ, FT, ZETA)
    bad = eqx.tree_at(lambda s: s.damping, base, base.damping * jnp.array([[-1.0, 1.0], [1.0, 1.0]]))
    assert not bool(base.still_air_unstable()) and bool(bad.still_air_unstable())


def test_traced_non_psd_damping_or_high_u_min_in_vmap_is_a_status_not_a_flutter_speed():
    # today's main: a heave damping of −c_z (C not positive semi-definite, traced so not refused) gives
    # "flutter at 76.57 m/s, successful" although the deck grows from U = 0 (the flat plate's aerodynamic heave
    # damping hides it only above ~1 m/s); a sweep from U_min = 85 m/s > U_cr ≈ 77 m/s (IABSE 1.1a; U_d ≈
    # 90 m/s above it) gave "static divergence".  Neither has a flutter onset to bracket.
    base = typical_section(M, I, FZ, FT, ZETA)

    def design(heave_sign, u_min):
        C = base.damping * jnp.stack([jnp.stack([heave_sign, 1.0]), jnp.ones(2)])
        st = MatrixStructure(base.mass, C, base.stiffness, base.mode_shapes)
        return fl.flutter_speed(fl.RationalSystem(st, flat_plate_jones(), B, RHO), U_MAX, U_min=u_min,
                                check_divergence=False)

    u_lo = U_MAX / 40  # the default first speed U_max/n_sweep
    out = jax.vmap(design)(jnp.array([1.0, -1.0, 1.0, 1.0]), jnp.array([u_lo, u_lo, 85.0, u_lo]))
    assert list(status_name(out.status)) == ["successful", "unstable_at_u_min", "unstable_at_u_min", "successful"]
    assert np.all(np.isnan(np.asarray(out.U_cr[1:3]))) and np.all(np.isnan(np.asarray(out.omega_cr[1:3])))
    # invariant: identical designs give identical results whatever their neighbours in the batch
    assert float(out.U_cr[0]) == float(out.U_cr[3])
    assert abs(float(out.U_cr[0]) / 77.45 - 1) < 0.01  # docs/reference-values.md#iabse-1-1a-flutter: within ~1 %
    assert "already unstable at the lowest speed" in RESULTS[RESULTS.unstable_at_u_min]


def test_eigen_pk_and_mode_wise_sweeps_report_the_unstable_start():
    Us = jnp.linspace(3.0, 100.0, 12)
    good_rs = fl.RationalSystem(healthy(), flat_plate_jones(), B, RHO)
    bad_rs = fl.RationalSystem(negative_heave_damping(), flat_plate_jones(), B, RHO)
    assert fl.eigen_sweep(good_rs, Us).status == RESULTS.successful
    sw = fl.eigen_sweep(bad_rs, Us)
    assert sw.status == RESULTS.unstable_at_u_min
    # at U[0] = 3 m/s the flat plate's aerodynamic heave damping (≈ 1.2 %) exceeds −ζ_z = −0.3 %: the sweep's
    # own eigenvalues look stable there, only the still-air check (theory: Re λ = +ζω > 0) sees the instability
    assert float(jnp.max(jnp.real(sw.eigenvalues[0]))) < 0
    bad_ds = fl.DerivativeSystem(negative_heave_damping(), flat_table(), B, RHO)
    good_ds = fl.DerivativeSystem(healthy(), flat_table(), B, RHO)
    assert fl.pk_sweep(good_ds, Us).status == RESULTS.successful
    assert fl.pk_sweep(bad_ds, Us).status == RESULTS.unstable_at_u_min
    # MBM/CMBM: today's main returns a crossing; the onset cannot be bracketed → NaN, the sweep says why
    U_c, _, sw_c = fl.cmbm_flutter(bad_ds, U_MAX, n_sweep=40)
    assert np.isnan(float(U_c)) and sw_c.status == RESULTS.unstable_at_u_min
    U_good, _, sw_good = fl.cmbm_flutter(good_ds, U_MAX, n_sweep=40)
    assert sw_good.status == RESULTS.successful and math.isfinite(float(U_good))
    # (flutter_speed of a DerivativeSystem seeds with this same CMBM sweep; its status logic is the one tested
    # on the state-space route above, kept out of here to keep the test short)


def test_concrete_sweep_arguments_are_refused():
    rs = fl.RationalSystem(healthy(), flat_plate_jones(), B, RHO)
    with pytest.raises(ValueError, match=r"flutter_speed: U_max must be finite and > 0 \(m/s\), got -5\.0"):
        fl.flutter_speed(rs, -5.0)
    for n in (0, 1):
        with pytest.raises(ValueError, match=rf"flutter_speed: n_sweep must be an integer >= 2.*got {n}"):
            fl.flutter_speed(rs, U_MAX, n_sweep=n)
    with pytest.raises(ValueError, match=r"U_min = 130\.0 must be below U_max = 120\.0"):
        fl.flutter_speed(rs, U_MAX, U_min=130.0)
    ds = fl.DerivativeSystem(healthy(), flat_table(), B, RHO)
    with pytest.raises(ValueError, match=r"mbm_flutter: n_sweep must be an integer >= 2, got 1"):
        fl.mbm_flutter(ds, U_MAX, n_sweep=1)
    with pytest.raises(ValueError, match=r"cmbm_flutter: U_max must be finite and > 0"):
        fl.cmbm_flutter(ds, float("nan"))


# ------------------------------------------------------------------------------ item 7: float32


def test_float32_is_refused_by_eigen_analyses_and_fits_unless_asked():
    from identification.polynomials import fit_bivariate, fit_univariate
    from identification.rational import fit_flutter_derivatives, fit_rational, fit_theodorsen

    rs = fl.RationalSystem(healthy(), flat_plate_jones(), B, RHO)
    ds = fl.DerivativeSystem(healthy(), flat_table(), B, RHO)
    Us = jnp.linspace(5.0, 100.0, 4)
    K = np.geomspace(0.1, 3.0, 8)
    theta = np.linspace(-0.2, 0.2, 9)
    calls = {
        "eigen_sweep": lambda: fl.eigen_sweep(rs, Us),
        "pk_sweep": lambda: fl.pk_sweep(ds, Us),
        "mode_wise_sweep": lambda: fl.mode_wise_sweep(ds, Us, cmbm=True),
        "divergence_speed": lambda: fl.divergence_speed(rs, U_MAX),
        "flutter_speed": lambda: fl.flutter_speed(rs, U_MAX),
        "mbm_flutter": lambda: fl.mbm_flutter(ds, U_MAX),
        "cmbm_flutter": lambda: fl.cmbm_flutter(ds, U_MAX),
        "fit_theodorsen": lambda: fit_theodorsen(2),
        "fit_rational": lambda: fit_rational(K, 1 / (1 + 1j * K), 1, terms=(0,)),
        "fit_flutter_derivatives": lambda: fit_flutter_derivatives(K, np.zeros((8, 3, 6)), 1),
        "fit_univariate": lambda: fit_univariate(theta, 1 + 2 * theta, 1),
        "fit_bivariate": lambda: fit_bivariate(0 * theta, theta, 1 + 2 * theta, (0, 1)),
    }
    with jax.enable_x64(False):
        for name, call in calls.items():
            with pytest.raises(ValueError, match=rf"^{name}: .* needs float64; enable it with "
                                                 r"jax\.config\.update\('jax_enable_x64', True\)"):
                call()
        # asked explicitly: the polynomial fit runs in single precision (exact data 1 + 2θ, theory)
        fit = fit_univariate(theta.astype(np.float32), (1 + 2 * theta).astype(np.float32), 1, allow_float32=True)
        np.testing.assert_allclose(np.asarray(fit.polynomial.coefficients), [1.0, 2.0], rtol=1e-5)
    # the opt-out is named in the message where it exists
    with jax.enable_x64(False), pytest.raises(ValueError, match="allow_float32=True"):
        fl.eigen_sweep(rs, Us)


# ------------------------------------------------------------------------- item 8: physical sanity


def test_all_zero_mode_shape_is_refused():
    shapes = np.zeros((3, 3, 2))
    shapes[:, 1, 0] = [0.5, 1.0, 0.5]  # mode 1 has no motion anywhere
    with pytest.raises(ValueError, match=r"mode_shapes\[:, :, 1\] is zero at every node: mode 1 has no motion"):
        ModalStructure([1e5, 1e6], [0.2, 0.5], 0.01, shapes, weights=[1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match=r"MatrixStructure\.mode_shapes\[:, :, 0\] is zero"):
        MatrixStructure(np.eye(2), np.eye(2), np.eye(2), np.zeros((1, 3, 2)))


def test_buffeting_record_shorter_than_the_lowest_period_is_refused():
    from jaxaero.aero.static import LinearStaticCoefficients
    from jaxaero.ensemble import run_ensemble
    from jaxaero.forces.quasi_steady import LinearQuasiSteady
    from jaxaero.wind import DavenportCoherence, SpectralRepresentation, VonKarmanSpectrum

    st = healthy()  # lowest mode 0.1 Hz: period 10 s (theory: T = 1/f)
    assert check_record_length(st, 600.0) == pytest.approx(60.0)
    with pytest.raises(ValueError, match=r"a record of 1 s covers 0\.1 period\(s\) of the lowest mode \(f = 0\.1 Hz"):
        check_record_length(st, 1.0)
    with pytest.warns(UserWarning, match=rf"at least {MIN_RECORD_PERIODS:g} periods"):
        check_record_length(st, 50.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_record_length(st, 100.0)  # 10 periods: no warning
    # the Monte Carlo driver refuses before compiling anything (a 1 s record after a 2 s transient)
    model = LinearQuasiSteady(LinearStaticCoefficients([0.0, 0.0, 0.0], [0.0, 2 * math.pi, math.pi / 2]), B, RHO)
    gen = SpectralRepresentation(VonKarmanSpectrum((0.1, 0.08, 0.05), (100.0, 40.0, 30.0)), DavenportCoherence(8.0),
                                 [0.0], dt=0.05, n_samples=61, components=("u", "w"))
    with pytest.raises(ValueError, match=r"run_ensemble: a record of 1 s covers 0\.1 period"):
        run_ensemble(st, model, gen, [20.0], 2, dt=0.05, n_steps=60, discard_steps=40, nperseg=16)


def _case_with(tmp_path, old, new):
    src = pathlib.Path(__file__).parent / "data"
    for f in src.iterdir():
        (tmp_path / f.name).write_bytes(f.read_bytes())
    p = tmp_path / "example-deck.toml"
    text = p.read_text()
    assert old in text
    p.write_text(text.replace(old, new))
    return p


@pytest.mark.parametrize("alpha", ["90.0", "-45.0"])
def test_mean_incidence_beyond_a_deck_incidence_is_refused(tmp_path, alpha):
    from jaxaero.io import load_case

    p = _case_with(tmp_path, "alpha0_deg = 1.0", f"alpha0_deg = {alpha}")
    with pytest.raises(ValueError, match=rf"example-deck\.toml: \[deck\] alpha0_deg = {alpha}: a mean wind "
                                         r"incidence beyond ±30° is not a bridge-deck incidence"):
        load_case(p)


def test_mean_incidence_outside_the_static_table_is_refused(tmp_path):
    from jaxaero.io import load_case

    rows = [ln for ln in (pathlib.Path(__file__).parent / "data" / "example-static.csv").read_text().splitlines()
            if ln.strip() and not ln.startswith("#")]
    alpha_deg = [float(r.split(",")[0]) for r in rows[1:]]  # after the header alpha_deg,CD,CL,CM
    beyond = max(alpha_deg) + 1.0  # degrees, still within ±30°
    assert abs(beyond) <= 30
    p = _case_with(tmp_path, "alpha0_deg = 1.0", f"alpha0_deg = {beyond}")
    with pytest.raises(ValueError, match=r"alpha0_deg = .*outside the static-coefficient table"):
        load_case(p)


# --------------------------------------------------------------------------- item 5: flutter CLI


def test_flutter_cli_rejects_bad_speed_range_and_sweep_size(capsys):
    from jaxaero.cli import main

    assert main(["flutter", "--u-max", "-5"]) == 2
    err = capsys.readouterr().err
    assert "--u-max must be a finite speed > 0 (m/s), got -5.0" in err and "Traceback" not in err
    assert main(["flutter", "--u-max", "nan"]) == 2
    assert "--u-max" in capsys.readouterr().err
    for n in ("0", "1"):
        assert main(["flutter", "--n-sweep", n]) == 2
        assert f"--n-sweep must be an integer >= 2 (speeds in the seeding sweep), got {n}" in capsys.readouterr().err
    # sensitivities were silently dropped for the non-differentiable methods: refused, naming the flag
    assert main(["flutter", "--method", "mbm", "--sensitivities"]) == 2
    assert "--sensitivities: dU_cr/dp needs the differentiable flutter root" in capsys.readouterr().err


def test_flutter_cli_sensitivities_without_flutter_are_null_with_a_status(capsys):
    from jaxaero.cli import main

    # IABSE 1.1a: U_cr ≈ 77 m/s, U_d ≈ 90 m/s (docs/reference-values.md#iabse-1-1a-flutter) → nothing below 50 m/s
    assert main(["flutter", "--u-max", "50", "--sensitivities", "--json"]) == 0
    text = capsys.readouterr().out

    def no_nan(token):
        raise AssertionError(f"invalid JSON constant {token}")

    res = json.loads(text, parse_constant=no_nan)  # strict JSON: a bare NaN fails here
    assert res["status"] == "no_instability" and res["U_cr"] is None
    assert res["sensitivities"] is None and res["sensitivities_status"] == "no_instability"
