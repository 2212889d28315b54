"""Generate ``jaxaero/cases/tacoma-mataich2025-derivatives.csv``: SYNTHETIC "H-section-like" flutter
derivatives for the qualitative old-Tacoma case (M25).  NOT measured data.

No measured Tacoma flutter-derivative table is available to us.  The table is built from

1. Theodorsen's flat plate (rotation about mid-chord, scanlan-up convention,
   :class:`jaxaero.aero.derivatives.FlatPlateDerivatives`) with the lift row scaled by
   C_L'/(2π) = 3.0/(2π) and the moment row by C_M'/(π/2) = 1.12/(π/2), so that the quasi-steady limits
   K²H3* → C_L' and K²A3* → C_M' equal the case's static slopes (M25 Table 1); drag row zero;
2. plus an exactly rational extra moment-due-to-rotation term (p = iK, Roger form, zero at p = 0 so
   that the static slope is unchanged)

       ΔQ_Mθ(p) = c0 p + c1 p/(p + d1) + c2 p/(p + d2),     d1 = 0.3, d2 = 2.0,

   which adds ΔA2* = Im ΔQ_Mθ(iK)/K² and ΔA3* = Re ΔQ_Mθ(iK)/K² (all other FDs unchanged).  The
   coefficients c0, c1, c2 are the least-squares fit (in A2* over K ∈ [0.3, 8]) of A2* to a target
   that is linear in V_r = U/(fB) = 2π/K, A2*_target = s (V_r − 2.0), with the slope s tuned so that
   the case structure (r = 0.4 B inertia, ζ = 0.5 %) has pure torsional flutter at U_cr = 19.0 m/s
   (the speed observed at the collapse, M25).  A2* then changes sign from negative (flat-plate-like,
   stable) to positive (torsional negative damping) at V_r ≈ 2.2, qualitatively like Scanlan & Tomko's
   (1971) measurements on the Tacoma H section.

The single-DOF torsional criterion in this convention: M = ½ρU²B²(K A2* Bθ̇/U + K² A3* θ) gives the
net damping 2Iζω − ½ρB⁴ω A2*, zero at A2* = 4Iζ/(ρB⁴) (= 0.0994 for this case), as in Scanlan's form.

Run ``python scripts/tacoma_derivatives.py`` to rewrite the CSV from the constants below;
``python scripts/tacoma_derivatives.py --calibrate`` re-derives c0, c1, c2 (prints them).
"""

from __future__ import annotations

import pathlib
import sys

import numpy as np

# scaled-flat-plate factors (M25 Table 1 slopes)
CL_SLOPE, CM_SLOPE = 3.0, 1.12
LIFT_SCALE = CL_SLOPE / (2 * np.pi)
MOMENT_SCALE = CM_SLOPE / (np.pi / 2)
# poles of the extra moment term (its coefficients COEFFS: below, from calibrate(), 6 significant digits)
POLES = (0.3, 2.0)
VR0 = 2.0                      # zero of the linear A2* target (V_r)
K_TABLE = np.geomspace(0.2, 12.0, 81)
K_FIT = np.geomspace(0.3, 8.0, 300)
CSV = pathlib.Path(__file__).resolve().parent.parent / "jaxaero" / "cases" / "tacoma-mataich2025-derivatives.csv"


def base_derivatives(K):
    """Scaled flat plate, scanlan-up (..., 3, 6)."""
    import jax

    jax.config.update("jax_enable_x64", True)
    from jaxaero.aero.derivatives import FlatPlateDerivatives

    fd = np.array(FlatPlateDerivatives()(np.asarray(K, dtype=float)))
    fd[..., 0, :] = 0.0
    fd[..., 1, :] *= LIFT_SCALE
    fd[..., 2, :] *= MOMENT_SCALE
    return fd


def extra_moment(K, coeffs, poles=POLES):
    """ΔQ_Mθ(iK) (complex)."""
    p = 1j * np.asarray(K, dtype=float)
    out = coeffs[0] * p
    for c, d in zip(coeffs[1:], poles):
        out = out + c * p / (p + d)
    return out


def derivatives(K, coeffs=None):
    coeffs = COEFFS if coeffs is None else coeffs
    K = np.asarray(K, dtype=float)
    fd = base_derivatives(K)
    dQ = extra_moment(K, coeffs)
    fd[..., 2, 1] += dQ.imag / K**2   # A2*
    fd[..., 2, 2] += dQ.real / K**2   # A3*
    return fd


def fit_coefficients(s):
    """Least squares (in A2*) of the extra term to A2*_target = s (V_r − VR0) on K_FIT."""
    K = K_FIT
    a2 = base_derivatives(K)[:, 2, 1]
    p = 1j * K[:, None]
    phi = np.concatenate([p, p / (p + np.asarray(POLES))], axis=1).imag / K[:, None] ** 2
    return np.linalg.lstsq(phi, s * (2 * np.pi / K - VR0) - a2, rcond=None)[0]


def flutter_of(coeffs):
    import jax

    jax.config.update("jax_enable_x64", True)
    from jaxaero import flutter as fl
    from jaxaero.aero.derivatives import TabulatedFlutterDerivatives
    from jaxaero.io import load_case

    case = load_case(pathlib.Path(CSV).with_name("tacoma-mataich2025.toml"))
    table = TabulatedFlutterDerivatives(K_TABLE, derivatives(K_TABLE, coeffs))
    return fl.flutter_speed(fl.DerivativeSystem(case.structure, table, case.B, case.rho), 40.0)


def calibrate(U_target=19.0):
    from scipy.optimize import brentq

    s = brentq(lambda s: float(flutter_of(fit_coefficients(s)).U_cr) - U_target, 0.15, 0.35, xtol=1e-10)
    return s, fit_coefficients(s)


# calibrated constants (from calibrate(); see __main__ --calibrate)
SLOPE = 0.242731
COEFFS = (-0.569365, 0.297081, 4.48362)


def comment() -> str:
    c0, c1, c2 = COEFFS
    d1, d2 = POLES
    return "\n".join([
        "SYNTHETIC 'H-section-like' flutter derivatives for the qualitative old-Tacoma case (M25): NOT measured data.",
        "scanlan-up convention (z, L up; theta, M nose-up), x = K = B omega / U; B = 12.3 m.",
        "Formula: Theodorsen flat plate about mid-chord (jaxaero FlatPlateDerivatives) with the lift row scaled by",
        "C_L'/(2 pi) = 3.0/(2 pi) and the moment row by C_M'/(pi/2) = 1.12/(pi/2) (M25 Table 1 slopes), drag row zero,",
        f"plus dQ_Mtheta(p) = c0 p + c1 p/(p + {d1:g}) + c2 p/(p + {d2:g}), p = iK, "
        f"c0 = {c0!r}, c1 = {c1!r}, c2 = {c2!r}:",
        "A2* += Im dQ(iK)/K^2, A3* += Re dQ(iK)/K^2 (dQ(0) = 0: static slope unchanged).",
        f"c_i: least squares of A2* on K in [0.3, 8] to A2*_target = s (V_r - {VR0:g}), V_r = 2 pi/K, s = {SLOPE!r},",
        "s calibrated so that the case structure (inertia r = 0.4 B, zeta 0.5 %) flutters in torsion at 19.0 m/s.",
        "A2* changes sign (negative -> positive with increasing V_r) near V_r = 2.2, "
        "qualitatively as Scanlan & Tomko (1971).",
        "Generated by scripts/tacoma_derivatives.py.",
    ])


def write(path=CSV):
    from jaxaero.io import write_flutter_derivatives_csv

    write_flutter_derivatives_csv(path, K_TABLE, derivatives(K_TABLE), "scanlan-up", comment=comment())


if __name__ == "__main__":
    if "--calibrate" in sys.argv:
        s, c = calibrate()
        r = flutter_of(c)
        print(f"SLOPE = {s:.6g}\nCOEFFS = ({', '.join(f'{x:.6g}' for x in c)})")
        print(f"U_cr = {float(r.U_cr):.6f} m/s, f_cr = {float(r.f_cr):.5f} Hz, status {int(r.status)}")
    else:
        write()
        print(f"wrote {CSV}")
