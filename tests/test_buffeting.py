"""Frequency-domain buffeting (jaxaero.buffeting).

Reference numbers: single-DOF response variances by ``scipy.integrate.quad`` of the closed-form
receptance (independent computation; Sears function from ``scipy.special.hankel2``), the quasi-steady
limit of the Theodorsen flat-plate FDs (theory: K²H3* → C_L′ = 2π), fully coherent span loading
(theory: generalised force = (Σ w φ)·section force), Davenport's peak-factor formula, finite differences.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate
import scipy.special

from jaxaero._results import RESULTS
from jaxaero.aero.derivatives import FlatPlateDerivatives
from jaxaero.aero.static import LinearStaticCoefficients
from jaxaero.buffeting import (
    BuffetingAerodynamics,
    DavenportAdmittance,
    DavenportAmplitudeAdmittance,
    FlutterDerivativeSelfExcited,
    LinearisedSelfExcited,
    NoSelfExcited,
    admittance_from_name,
    aeroelastic_growth_rate,
    buffeting_response,
    davenport_peak_factor,
)
from jaxaero.forces.quasi_steady import LinearQuasiSteady, LinearSteady
from jaxaero.structure import section_model, span_model
from jaxaero.wind import DavenportCoherence, VonKarmanSpectrum

B, RHO, U = 31.0, 1.22, 30.0
MASS, FZ, ZETA = 22740.0, 0.10, 0.005
CL_SLOPE, CD, CL = 2 * math.pi, 0.1, 0.05
SPEC = VonKarmanSpectrum((0.10, 0.08, 0.05), (150.0, 50.0, 20.0))
F_MIN, F_MAX = 1e-3, 1.0


def _coeffs():
    return LinearStaticCoefficients([CD, CL, 0.0], [0.0, CL_SLOPE, 0.5 * math.pi])


def _vk_numpy(f, c):
    # von Kármán (u: c = 0; w: c = 2) written out independently in plain Python
    sigma, L = float(SPEC.intensity[c]) * U, float(SPEC.length_scale[c])
    x = f * L / U
    if c == 0:
        return sigma**2 * 4 * L / U / (1 + 70.8 * x**2) ** (5 / 6)
    return sigma**2 * 4 * L / U * (1 + 755.2 * x**2) / (1 + 283.2 * x**2) ** (11 / 6)


def _sears_sq(k):
    return abs(2 / (math.pi * k * (scipy.special.hankel2(0, k) - 1j * scipy.special.hankel2(1, k)))) ** 2


def _davenport_sq(fh):
    x = 7 * fh
    return 2 * (x - 1 + math.exp(-x)) / x**2


@pytest.mark.parametrize(
    "kind,adm", [("LST-unit", "unit"), ("LQS-unit", "unit"), ("LQS-davenport", "davenport"), ("LQS-sears", "sears"),
                 ("LQS-davenport-amplitude", "davenport-amplitude"), ("LQS-iabse", "iabse")]
)
def test_sdof_vertical_variance_matches_quadrature(kind, adm):
    # closed form: L = ½ρUB[2C_L u + (C_L′ + C_D)(w − ż)] (K17 eq. 6); σ_z² = ∫ |H|²(|χ|² b_u² S_u + |χ|² b_w² S_w) df
    st = section_model(MASS, 1.0, [FZ], ZETA, dofs="z")
    model = (LinearSteady if kind.startswith("LST") else LinearQuasiSteady)(_coeffs(), B, rho=RHO)
    admittance = admittance_from_name(adm)
    res = buffeting_response(st, BuffetingAerodynamics(model, B, admittance), U, SPEC, f_max=F_MAX, f_min=F_MIN)
    k_s = MASS * (2 * math.pi * FZ) ** 2
    c = 2 * ZETA * MASS * 2 * math.pi * FZ + (0.5 * RHO * U * B * (CL_SLOPE + CD) if kind.startswith("LQS") else 0)
    bu, bw = RHO * U * B * CL, 0.5 * RHO * U * B * (CL_SLOPE + CD)

    def integrand(f):
        w = 2 * math.pi * f
        h2 = 1 / ((k_s - MASS * w**2) ** 2 + (c * w) ** 2)
        # the two readings of Davenport's D: |χ|² = D ("davenport"), or χ = D so |χ|² = D² ("davenport-amplitude",
        # alias "iabse", the IABSE TG3.1 benchmark's)
        D = _davenport_sq(f * B / U) if f > 0 else 1.0
        chi2 = {"unit": 1.0, "davenport": D, "davenport-amplitude": D**2, "iabse": D**2,
                "sears": _sears_sq(math.pi * f * B / U)}[adm]
        return h2 * chi2 * (bu**2 * _vk_numpy(f, 0) + bw**2 * _vk_numpy(f, 2))

    ref = scipy.integrate.quad(integrand, F_MIN, F_MAX, points=[FZ], limit=500, epsrel=1e-10)[0]
    assert float(res.node_std[0, 1]) ** 2 == pytest.approx(ref, rel=2e-3)
    assert float(res.node_std[0, 0]) == 0.0 and float(res.node_std[0, 2]) == 0.0


def test_flat_plate_fd_self_excited_tends_to_quasi_steady():
    # theory: Theodorsen FDs → quasi-steady flat plate as K → 0: Q_Lθ/(½ρU²B) = K²H3* → 2π, Q_Mθ/(½ρU²B²) → π/2
    se = FlutterDerivativeSelfExcited(FlatPlateDerivatives(), B, RHO)
    K = 1e-4
    f = K * U / (2 * math.pi * B)
    Q = np.asarray(se.section_matrix(f, U))
    q = 0.5 * RHO * U**2
    assert Q[1, 2].real / (q * B) == pytest.approx(2 * math.pi, rel=1e-3)
    assert Q[2, 2].real / (q * B**2) == pytest.approx(math.pi / 2, rel=1e-3)
    # and the LQS linearisation of the flat plate (aerodynamic centre at ¾ chord) has the same θ stiffness
    lqs = LinearQuasiSteady(LinearStaticCoefficients.flat_plate(), B, rho=RHO, aero_centre=(0, 0.25, 0.25))
    Ql = np.asarray(LinearisedSelfExcited(lqs).section_matrix(f, U))
    np.testing.assert_allclose(Q[1:, 2].real, Ql[1:, 2].real, rtol=1e-3)


def test_fd_buffeting_runs_with_two_dof_flat_plate_and_davenport():
    # IABSE-1.1a-like set-up (docs/reference-values.md#iabse-1-1a): FDs + Davenport admittance + vertical
    # turbulence only; invariants: aerodynamic damping from FDs lowers σ_z relative to no self-excited forces;
    # finite output
    st = section_model(22740.0, 2.47e6, [0.100, 0.278], 0.003, dofs="zt")
    lst = LinearSteady(LinearStaticCoefficients.flat_plate(), B, rho=RHO)
    spec_w = VonKarmanSpectrum((1e-6, 1e-6, 0.05), (1.0, 1.0, 20.0))
    fd = BuffetingAerodynamics(lst, B, DavenportAdmittance(),
                               FlutterDerivativeSelfExcited(FlatPlateDerivatives(), B, RHO))
    none = BuffetingAerodynamics(lst, B, DavenportAdmittance(), NoSelfExcited())
    r_fd = buffeting_response(st, fd, 40.0, spec_w, f_max=2.0)
    r_no = buffeting_response(st, none, 40.0, spec_w, f_max=2.0)
    assert np.isfinite(np.asarray(r_fd.node_std)).all()
    assert float(r_fd.node_std[0, 1]) < 0.5 * float(r_no.node_std[0, 1])
    assert np.all(np.asarray(r_fd.modal_std) > 0)


def test_span_model_fully_coherent_equals_scaled_section():
    # theory: with coherence 1 along the span and one mode φ(x), the generalised buffeting force is
    # (Σ w_n φ_n)·(section force per unit length), so σ_η equals the σ of a section with mass M_gen and
    # force multiplied by Σ w φ, i.e. σ_span,η = (Σ w φ)·σ_section(M_gen)
    L_span, n = 400.0, 9
    x = np.linspace(0, L_span, n)
    phi = np.zeros((n, 3, 1))
    phi[:, 1, 0] = np.sin(np.pi * x / L_span)
    m_gen = MASS * L_span / 2
    st = span_model([m_gen], [FZ], [ZETA], phi, x)
    model = LinearSteady(_coeffs(), B, rho=RHO)
    aero = BuffetingAerodynamics(model, B)
    coh = DavenportCoherence(0.0)
    r_span = buffeting_response(st, aero, U, SPEC, coh, node_coordinates=x, f_max=F_MAX)
    sec = section_model(m_gen, 1.0, [FZ], ZETA, dofs="z")
    r_sec = buffeting_response(sec, aero, U, SPEC, f_max=F_MAX)
    wphi = float(np.sum(np.asarray(st.weights) * phi[:, 1, 0]))
    assert float(r_span.modal_std[0]) == pytest.approx(wphi * float(r_sec.node_std[0, 1]), rel=1e-9)
    # partial coherence reduces the response (invariant), mid-span node std = φ(L/2)·σ_η
    r_dav = buffeting_response(st, aero, U, SPEC, DavenportCoherence(8.0), node_coordinates=x, f_max=F_MAX)
    assert float(r_dav.modal_std[0]) < float(r_span.modal_std[0])
    assert float(r_dav.node_std[n // 2, 1]) == pytest.approx(float(r_dav.modal_std[0]), rel=1e-9)


def test_peak_factor_and_upcrossing_rate():
    # theory: a lightly damped SDOF is narrow band, ν = sqrt(m2/m0) ≈ f_n (background lowers it a little);
    # Davenport's formula g = sqrt(2 ln νT) + 0.5772/sqrt(2 ln νT) written out by hand
    st = section_model(MASS, 1.0, [FZ], ZETA, dofs="z")
    res = buffeting_response(st, BuffetingAerodynamics(LinearSteady(_coeffs(), B, rho=RHO), B), U, SPEC, f_max=F_MAX)
    nu = float(res.zero_upcrossing_rate()[0, 1])
    assert 0.8 * FZ < nu < 1.05 * FZ
    a = math.sqrt(2 * math.log(nu * 600.0))
    assert float(res.peak_factor(600.0)[0, 1]) == pytest.approx(a + 0.5772156649 / a, rel=1e-9)
    assert float(davenport_peak_factor(0.1, 600.0)) == pytest.approx(
        math.sqrt(2 * math.log(60)) + 0.5772156649 / math.sqrt(2 * math.log(60)), rel=1e-12)


def test_davenport_peak_factor_warns_below_its_range_and_not_for_still_dofs():
    # νT = 0.001 Hz · 600 s = 0.6 < e: the asymptote does not apply, the clip is said, not silent
    a = math.sqrt(2.0)
    with pytest.warns(UserWarning, match=r"nu\*T = 0.6 < e"):
        g = float(davenport_peak_factor(0.001, 600.0))
    assert g == pytest.approx(a + 0.5772156649 / a, rel=1e-12)  # the νT = e value, 2 ln e = 2
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        davenport_peak_factor(np.array([0.0, 0.1]), 600.0)  # a still DOF (ν = 0) and νT = 60: no warning


def test_gradient_of_rms_wrt_frequency_matches_finite_differences():
    # jax.grad through the frequency-domain analysis vs central finite differences
    model = LinearQuasiSteady(_coeffs(), B, rho=RHO)
    aero = BuffetingAerodynamics(model, B)
    f = np.geomspace(F_MIN, F_MAX, 1500)

    def sigma(fz):
        st = section_model(MASS, 1.0, jnp.atleast_1d(fz), ZETA, dofs="z")
        return buffeting_response(st, aero, U, SPEC, f=f).node_std[0, 1]

    g = float(jax.grad(sigma)(FZ))
    h = 1e-6
    fd = (float(sigma(FZ + h)) - float(sigma(FZ - h))) / (2 * h)
    assert g == pytest.approx(fd, rel=1e-5)


def test_buffeting_bad_input():
    st = section_model(MASS, 1.0, [FZ], ZETA, dofs="z")
    aero = BuffetingAerodynamics(LinearSteady(_coeffs(), B, rho=RHO), B)
    with pytest.raises(ValueError, match="strictly increasing"):
        buffeting_response(st, aero, U, SPEC, f=np.array([0.1, 0.05, 0.2]))
    x = np.linspace(0, 100, 3)
    phi = np.zeros((3, 3, 1))
    phi[:, 1, 0] = 1.0
    span = span_model([1e5], [FZ], [ZETA], phi, x)
    with pytest.raises(ValueError, match="node_coordinates required"):
        buffeting_response(span, aero, U, SPEC, DavenportCoherence(8.0))
    with pytest.raises(ValueError, match="coherence model is required"):
        buffeting_response(span, aero, U, SPEC, node_coordinates=x)
    with pytest.raises(ValueError, match="sorted"):
        buffeting_response(span, aero, U, SPEC, DavenportCoherence(8.0), node_coordinates=[0.0, 50.0, 20.0])
    with pytest.raises(ValueError, match="B must be > 0"):
        BuffetingAerodynamics(LinearSteady(_coeffs(), B, rho=RHO), -1.0)


def test_davenport_readings_by_name():
    # the two readings of D(f̂) = 2(7f̂ − 1 + e^{−7f̂})/(7f̂)² written out by hand: χ = sqrt(D) and χ = D
    f, Uu, Bb = np.array([0.01, 0.1, 0.5]), 30.0, 31.0
    D = np.array([_davenport_sq(v * Bb / Uu) for v in f])
    pw = np.asarray(DavenportAdmittance()(f, Uu, Bb))
    amp = np.asarray(DavenportAmplitudeAdmittance()(f, Uu, Bb))
    np.testing.assert_allclose(pw[:, 1, 2].real, np.sqrt(D), rtol=1e-12)
    np.testing.assert_allclose(amp[:, 1, 2].real, D, rtol=1e-12)
    assert isinstance(admittance_from_name("iabse"), DavenportAmplitudeAdmittance)
    assert isinstance(admittance_from_name("davenport"), DavenportAdmittance)
    assert not isinstance(admittance_from_name("davenport"), DavenportAmplitudeAdmittance)
    assert admittance_from_name("sears").forces == "LM" and admittance_from_name("davenport", "LM").forces == "LM"
    with pytest.raises(ValueError, match="admittance 'davenprt': unknown; valid: 'unit'"):
        admittance_from_name("davenprt")


def _iabse_section():
    # IABSE 1.1a (docs/reference-values.md#iabse-1-1a): B = 31 m, m = 22 740 kg/m, I = 2.47e6 kg m²/m, 0.100/0.278 Hz,
    # ζ = 0.3 %, Theodorsen FDs; reported flutter speed 77.45 m/s
    st = section_model(22740.0, 2.47e6, [0.100, 0.278], 0.003, dofs="zt")
    lst = LinearSteady(LinearStaticCoefficients.flat_plate(), B, rho=RHO)
    aero = BuffetingAerodynamics(lst, B, DavenportAmplitudeAdmittance(),
                                 FlutterDerivativeSelfExcited(FlatPlateDerivatives(), B, RHO))
    return st, aero


@pytest.mark.slow  # ≥ 15 s under load (compilation-bound); CI runs it in the slow pass
def test_buffeting_above_flutter_is_unstable_not_a_number():
    # issue 15.2: below the benchmark's U_cr = 77.45 m/s a finite σ, above it status unstable and σ NaN
    # (the formal integral is finite on any grid); vmapped over U, each speed gets its own status
    st, aero = _iabse_section()
    spec_w = VonKarmanSpectrum((0.0, 0.0, 0.05), (1.0, 1.0, 20.0))
    below = buffeting_response(st, aero, 75.0, spec_w, f_max=1.5)
    above = buffeting_response(st, aero, 80.0, spec_w, f_max=1.5)
    assert below.status == RESULTS.successful and np.isfinite(np.asarray(below.node_std)).all()
    assert float(below.growth_rate) < 0 < float(above.growth_rate)
    assert above.status == RESULTS.unstable and np.isnan(np.asarray(above.node_std)).all()
    assert np.isnan(np.asarray(above.modal_std)).all()
    g = jax.vmap(lambda u: aeroelastic_growth_rate(st, aero, u))(jnp.array([75.0, 80.0]))
    np.testing.assert_allclose(np.asarray(g), [float(below.growth_rate), float(above.growth_rate)], rtol=1e-9)
    # state-space route (LQS, memoryless tangent): its eigenvalues are those of the flutter package's system
    lqs = LinearQuasiSteady(_coeffs(), B, rho=RHO)
    aero_q = BuffetingAerodynamics(lqs, B)
    from jaxaero.flutter import LinearModelSystem

    lam = np.linalg.eigvals(np.asarray(LinearModelSystem(st, lqs).state_matrix(30.0)))
    assert float(aeroelastic_growth_rate(st, aero_q, 30.0)) == pytest.approx(lam.real.max(), rel=1e-12)
