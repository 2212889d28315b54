"""The ``[aero.skew]`` section of a case: skew-wind coefficient surfaces C(β, θ) for the SKEW-* models.

    [aero.skew]
    kind = "points"                        # measured points, fitted on load by constrained least squares
    file = "deck-skew.csv"                 # beta_deg, theta_deg, Cx, Cy, Cz, Crx, Cry, Crz [, note]
    constraints = "costa2022"              # C22 Table 2 symmetry/continuity conditions | "none"
    [aero.skew.degrees]                    # maximum degrees (n_β, n_θ) per coefficient (default C22's:
    Cx = [3, 3]                            # 3 for C_x, 4 for the other five)

or the fitted polynomials themselves (e.g. from ``identification.polynomials.fit_bivariate``), exactly:

    [aero.skew]
    kind = "polynomial"
    [aero.skew.coefficients]               # per coefficient: c[i][j] multiplies beta^i theta^j (rad)
    Cx = [[0.0, …], …]                     # all six: Cx, Cy, Cz, Crx, Cry, Crz

The polynomials are bivariate in (β, θ) on the quadrant β ∈ [0°, 90°] and extended to every yaw angle by
the section's symmetry (C22 eqs. 14–18; :class:`jaxaero.aero.skew.PolynomialSkewCoefficients`).
"""

from __future__ import annotations

import numpy as np

from ..aero.skew import SKEW_COEFFICIENTS, PolynomialSkewCoefficients, read_skew_csv
from .schema import Section, did_you_mean

__all__ = ["load_skew", "SKEW_KINDS"]

SKEW_KINDS = ("points", "polynomial")


def load_skew(file, base, table):
    """The :class:`~jaxaero.aero.skew.PolynomialSkewCoefficients` of an ``[aero.skew]`` table."""
    from identification.polynomials import COSTA2022_DEGREES, costa2022_constraints, fit_bivariate

    sec = Section(file, "aero.skew", table)
    kind = sec.string("kind", default="points", choices=SKEW_KINDS)
    if kind == "polynomial":
        return _polynomials(file, sec, table)
    fname = sec.string("file")
    constraints = sec.string("constraints", default="costa2022", choices=("costa2022", "none"))
    degrees = dict(COSTA2022_DEGREES)
    if sec.has("degrees"):
        given = table["degrees"]
        if not isinstance(given, dict):
            sec.fail("degrees", given, "expected a table {Cx = [n_beta, n_theta], …}")
        for k, v in given.items():
            if k not in SKEW_COEFFICIENTS:
                raise ValueError(f"{file}: [aero.skew.degrees] {k} = {v!r}: unknown coefficient (valid: "
                                 f"{', '.join(SKEW_COEFFICIENTS)})" + did_you_mean(k, SKEW_COEFFICIENTS))
            if (not isinstance(v, list) or len(v) != 2 or not all(isinstance(x, int) and not isinstance(x, bool)
                                                                  and 0 <= x <= 8 for x in v)):
                raise ValueError(f"{file}: [aero.skew.degrees] {k} = {v!r}: expected [n_beta, n_theta], "
                                 "integers in 0..8")
            degrees[k] = tuple(v)
    sec.finish()
    path = base / fname
    if not path.is_file():
        sec.fail("file", fname, f"not found next to {file}")
    data = read_skew_csv(path)
    polys = []
    for k, name in enumerate(SKEW_COEFFICIENTS):
        cons = costa2022_constraints(name) if constraints == "costa2022" else ()
        fit = fit_bivariate(data.beta_rad, data.theta_rad, data.values[:, k], degrees[name], cons)
        polys.append(fit.polynomial)
    if not all(np.all(np.isfinite(np.asarray(p.coefficients))) for p in polys if hasattr(p, "coefficients")):
        sec.fail("file", fname, "the polynomial fit is not finite (too few points for the degrees?)")
    return PolynomialSkewCoefficients(polys)


def _polynomials(file, sec, table):
    from identification.polynomials import BivariatePolynomial

    given = table.get("coefficients") if sec.has("coefficients") else None
    sec.finish(" for kind = 'polynomial'")
    if not isinstance(given, dict):
        raise ValueError(f"{file}: [aero.skew.coefficients]: required table missing (one matrix per coefficient: "
                         f"{', '.join(SKEW_COEFFICIENTS)})")
    polys = []
    for name in SKEW_COEFFICIENTS:
        if name not in given:
            raise ValueError(f"{file}: [aero.skew.coefficients] {name}: missing (give all six: "
                             f"{', '.join(SKEW_COEFFICIENTS)})")
        try:
            c = np.asarray(given[name], dtype=float)
        except (TypeError, ValueError):
            c = np.asarray([np.nan])
        if c.ndim != 2 or not np.all(np.isfinite(c)):
            raise ValueError(f"{file}: [aero.skew.coefficients] {name} = {given[name]!r}: expected a finite matrix "
                             "(n_beta + 1) × (n_theta + 1)")
        polys.append(BivariatePolynomial(c))
    unknown = sorted(set(given) - set(SKEW_COEFFICIENTS))
    if unknown:
        raise ValueError(f"{file}: [aero.skew.coefficients] {unknown[0]}: unknown coefficient"
                         + did_you_mean(unknown[0], SKEW_COEFFICIENTS))
    return PolynomialSkewCoefficients(polys)
