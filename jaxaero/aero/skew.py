"""Skew-wind static coefficients C_i(β, θ) in the local structural system (C22 §2.2–2.3).

Axes and angles (C22 Fig. 3, eqs. 3–7)
--------------------------------------
Local structural system Ls (x, y, z), right-handed: x along the girder axis, y horizontal normal to it,
z up.  The mean wind has yaw β (from the y axis, in the horizontal plane) and inclination θ (from the
horizontal, positive upward) with unit vector

    e_u = (−cos θ sin β,  cos θ cos β,  sin θ)          (so β = atan2(−U_x, U_y), θ = arcsin(U_z/U)).

β = 0 is wind normal to the girder blowing towards +y.  The six coefficients (C_x, C_y, C_z, C_rx,
C_ry, C_rz) are the forces along x, y, z and the moments about x, y, z (right-hand rule) per unit
length, normalised as C22 eq. 7:  f = ½ρU² diag(B, B, B, B², B², B²) C.  With wind along +y the
upstream edge is at −y, so a positive r_x moment is **nose-down**: jaxaero's nose-up moment is
M = −m_rx, and jaxaero's θ (nose-up) is −r_x (C22 eq. 5: θ_yz = −r_x).

Symmetry (C22 eq. 14, Fig. 10)
------------------------------
Data exist for β ∈ [0°, 90°].  Two reflections extend them to β ∈ (−180°, 180°]:

* x → −x (any prismatic section, constant along x): β → −β; polar forces flip x, axial moments flip
  r_y, r_z:  C(−β, θ) = T_a C(β, θ),  T_a = diag(−1, 1, 1, 1, −1, −1).
* y → −y (section with a vertical xz symmetry plane): β → 180° − β:
  C(180° − β, θ) = T_b C(β, θ),  T_b = diag(1, −1, 1, −1, 1, −1).

Hence C(β, θ) = T_sym C(β*, θ) with β* ∈ [0°, 90°] the smallest angle between U_xy and the y axis:

    β ∈ [0°, 90°]:     β* = β,          T = I
    β ∈ [−90°, 0°):    β* = −β,         T = T_a
    β ∈ (90°, 180°]:   β* = 180° − β,   T = T_b
    β ∈ (−180°, −90°): β* = 180° + β,   T = T_a T_b = diag(−1, −1, 1, −1, −1, 1)

(Fig. 10 of the seed is lost in the text copy; the table above is derived from the two reflections and
reproduces every symmetry entry of C22 Table 2: e.g. T_a forces C_x = C_ry = C_rz = 0 at β = 0 and
T_b forces C_y = C_rx = C_rz = 0 at β = 90°.)  The extension is continuous at β = 0°, ±90°, ±180° iff
those zeros hold, and C¹ iff the even components have zero β-slope there (Table 2 Nos. 8, 9).

Approximations from β = 0 data only (C22 eqs. 12–13), defined on the quadrant and extended by eq. 14:

* 2D approach:  C_i^2D(β, θ) = C_i(0, θ_yz) U_yz²/U²  (i = y, z, rx; 0 otherwise), with
  θ_yz = arcsin(sin θ/√(1 − sin²β cos²θ)) (eq. 6) and U_yz/U = √(1 − sin²β cos²θ) (eq. 11);
* cosine rule:  C_i^cos(β, θ) = C_i(0, θ) cos²β  (i = y, z, rx; 0 otherwise).

All angles in radians (names ``_rad``); tables in degrees (names ``_deg``).
"""

from __future__ import annotations

import abc
import csv
import dataclasses
import math
import pathlib

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

__all__ = [
    "SKEW_COEFFICIENTS",
    "SkewCoefficientData",
    "load_bjornafjord",
    "read_skew_csv",
    "wind_unit_vectors",
    "theta_yz",
    "U_yz_ratio",
    "symmetry_transform",
    "AbstractSkewCoefficients",
    "PolynomialSkewCoefficients",
    "NormalSectionCoefficients",
    "TwoDSkewCoefficients",
    "CosineRuleSkewCoefficients",
    "T_A",
    "T_B",
    "B_NORMALISATION_POWERS",
]

SKEW_COEFFICIENTS = ("Cx", "Cy", "Cz", "Crx", "Cry", "Crz")
B_NORMALISATION_POWERS = (1, 1, 1, 2, 2, 2)  # f_i = ½ρU² B^p_i C_i
T_A = np.array([-1.0, 1.0, 1.0, 1.0, -1.0, -1.0])
T_B = np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
_DATA = pathlib.Path(__file__).resolve().parent.parent / "data" / "skew_wind_coefficients_bjornafjord.csv"


@dataclasses.dataclass(frozen=True)
class SkewCoefficientData:
    """Measured skew-wind coefficients (C22 Appendix, Tables A1–A7).

    Fields: ``beta_deg``, ``theta_deg`` (m,) tested angles in degrees (β, θ as defined in the module
    docstring); ``values`` (m, 6) coefficients in :data:`SKEW_COEFFICIENTS` order; ``uncertain`` (m, 6)
    True where the source flags a value as uncertain (a note "Cz reconstructed …"; none in the shipped
    full-precision file, which comes from the C22 author's published data rather than the printed
    tables); ``forced_zero`` (m, 6) True where the value is 0 by symmetry (β = 0: C_x, C_ry, C_rz);
    ``notes`` the per-row note strings; ``source`` a citation.
    """

    beta_deg: np.ndarray
    theta_deg: np.ndarray
    values: np.ndarray
    uncertain: np.ndarray
    forced_zero: np.ndarray
    notes: tuple
    source: str

    @property
    def beta_rad(self) -> np.ndarray:
        return np.deg2rad(self.beta_deg)

    @property
    def theta_rad(self) -> np.ndarray:
        return np.deg2rad(self.theta_deg)

    def column(self, name: str) -> np.ndarray:
        if name not in SKEW_COEFFICIENTS:
            raise ValueError(f"name: unknown coefficient {name!r}; choose one of {SKEW_COEFFICIENTS}")
        return self.values[:, SKEW_COEFFICIENTS.index(name)]

    def at_beta0(self) -> np.ndarray:
        """Boolean mask of the rows measured normal to the girder (β = 0)."""
        return self.beta_deg == 0.0


def load_bjornafjord() -> SkewCoefficientData:
    """The 30 measured (β, θ) points × 6 coefficients of the Bjørnafjord girder (C22 Appendix) at full
    precision (the C22 author's published data file; the printed tables round to 3 significant
    figures), from the package data ``jaxaero/data/skew_wind_coefficients_bjornafjord.csv``."""
    return read_skew_csv(_DATA)


def read_skew_csv(path) -> SkewCoefficientData:
    """Skew-wind coefficients from a CSV: optional ``#`` comment lines first (the first one is kept as the
    source), then the header ``beta_deg,theta_deg,Cx,Cy,Cz,Crx,Cry,Crz`` and an optional ``note`` column
    (angles in degrees, coefficients as :data:`SKEW_COEFFICIENTS`).  A ``ValueError`` names the file, the
    column and the row of a missing column or a value that is not a finite number."""
    with open(path, newline="", encoding="utf-8") as fh:
        lines = fh.readlines()
    name = pathlib.Path(path).name
    source = lines[0].lstrip("# ").strip() if lines and lines[0].startswith("#") else ""
    rows = list(csv.DictReader([ln for ln in lines if not ln.startswith("#")]))
    need = ("beta_deg", "theta_deg", *SKEW_COEFFICIENTS)
    missing = [c for c in need if not rows or c not in rows[0]]
    if missing:
        raise ValueError(f"{name}: column {missing[0]!r} missing (need {', '.join(need)}; optional: note)")

    def num(r, c, k):
        try:
            v = float(r[c])
        except (TypeError, ValueError):
            v = math.nan
        if not math.isfinite(v):
            raise ValueError(f"{name}: column {c!r}, data row {k + 1}: {r[c]!r} is not a finite number")
        return v

    beta = np.array([num(r, "beta_deg", k) for k, r in enumerate(rows)])
    theta = np.array([num(r, "theta_deg", k) for k, r in enumerate(rows)])
    values = np.array([[num(r, c, k) for c in SKEW_COEFFICIENTS] for k, r in enumerate(rows)])
    notes = tuple(r.get("note") or "" for r in rows)
    uncertain = np.zeros_like(values, dtype=bool)
    forced = np.zeros_like(values, dtype=bool)
    for k, note in enumerate(notes):
        if "Cz reconstructed" in note:
            uncertain[k, SKEW_COEFFICIENTS.index("Cz")] = True
        if "forced to 0" in note or "exactly 0 by symmetry" in note:
            for c in ("Cx", "Cry", "Crz"):
                forced[k, SKEW_COEFFICIENTS.index(c)] = True
    return SkewCoefficientData(beta, theta, values, uncertain, forced, notes, source)


# ------------------------------------------------------------------------------------------------
# Geometry
# ------------------------------------------------------------------------------------------------


def wind_unit_vectors(beta_rad, theta_rad=0.0):
    """Unit vectors (e_u, e_v, e_w) of the mean-wind axes (X_u, Y_v, Z_w) in Ls coordinates, each of
    shape (..., 3): e_u along the mean wind, e_v horizontal across it, e_w = e_u × e_v (upward
    component cos θ ≥ 0).  At β = θ = 0: e_u = +y, e_v = −x, e_w = +z."""
    b = jnp.asarray(beta_rad, dtype=float)
    t = jnp.asarray(theta_rad, dtype=float)
    b, t = jnp.broadcast_arrays(b, t)
    cb, sb, ct, st = jnp.cos(b), jnp.sin(b), jnp.cos(t), jnp.sin(t)
    z = jnp.zeros_like(b)
    e_u = jnp.stack([-ct * sb, ct * cb, st], axis=-1)
    e_v = jnp.stack([-cb, -sb, z], axis=-1)
    e_w = jnp.stack([st * sb, -st * cb, ct], axis=-1)
    return e_u, e_v, e_w


def U_yz_ratio(beta_rad, theta_rad):
    """U_yz/U = √(1 − sin²β cos²θ) (C22 eq. 11)."""
    b, t = jnp.asarray(beta_rad, dtype=float), jnp.asarray(theta_rad, dtype=float)
    return jnp.sqrt(1.0 - jnp.sin(b) ** 2 * jnp.cos(t) ** 2)


def theta_yz(beta_rad, theta_rad):
    """yz-plane projection of the inclination (C22 eq. 6), θ_yz = atan2(sin θ, |cos θ cos β|) — equal to
    arcsin(sin θ/√(1 − sin²β cos²θ)) and defined also at β = 90° (θ_yz = ±90° for θ ≠ 0)."""
    b, t = jnp.asarray(beta_rad, dtype=float), jnp.asarray(theta_rad, dtype=float)
    return jnp.arctan2(jnp.sin(t), jnp.abs(jnp.cos(t) * jnp.cos(b)))


def symmetry_transform(beta_rad):
    """(β*, T_sym) of C22 eq. 14 for yaw angles ``beta_rad`` (any real; wrapped to (−π, π]):
    β* (...) in [0, π/2] and the diagonal of T_sym (..., 6).  See the module docstring."""
    b = jnp.asarray(beta_rad, dtype=float)
    b = jnp.arctan2(jnp.sin(b), jnp.cos(b))  # wrap to (−π, π]
    a = jnp.abs(b)
    upper = a > 0.5 * math.pi
    beta_star = jnp.where(upper, math.pi - a, a)
    ta = jnp.where((b < 0)[..., None], jnp.asarray(T_A), 1.0)
    tb = jnp.where(upper[..., None], jnp.asarray(T_B), 1.0)
    return beta_star, ta * tb


# ------------------------------------------------------------------------------------------------
# Coefficient functions on the whole (β, θ) domain
# ------------------------------------------------------------------------------------------------


class AbstractSkewCoefficients(eqx.Module):
    """C(β, θ) (..., 6) in Ls for all yaw angles, from a quadrant function on β ∈ [0, π/2] and the
    symmetry transformation (C22 eq. 14).  Subclasses implement :meth:`quadrant`."""

    @abc.abstractmethod
    def quadrant(self, beta_star_rad, theta_rad) -> Float[Array, "... 6"]:
        """C(β*, θ) for β* ∈ [0, π/2] (rad), θ (rad); shape broadcast(β*, θ) + (6,)."""

    def __call__(self, beta_rad, theta_rad) -> Float[Array, "... 6"]:
        beta_star, T = symmetry_transform(beta_rad)
        return T * self.quadrant(beta_star, jnp.asarray(theta_rad, dtype=float))


class PolynomialSkewCoefficients(AbstractSkewCoefficients):
    """Six bivariate polynomials P_i(β, θ) (``identification.polynomials.BivariatePolynomial`` or any
    module with ``__call__(beta_rad, theta_rad)``), fitted on the quadrant, extended by symmetry."""

    polynomials: tuple

    def __init__(self, polynomials):
        polynomials = tuple(getattr(p, "polynomial", p) for p in polynomials)  # accept FitResults
        if len(polynomials) != 6:
            raise ValueError(f"PolynomialSkewCoefficients.polynomials: need 6 (Cx … Crz), got {len(polynomials)}")
        self.polynomials = polynomials

    def quadrant(self, beta_star_rad, theta_rad):
        return jnp.stack([p(beta_star_rad, theta_rad) for p in self.polynomials], axis=-1)


class NormalSectionCoefficients(eqx.Module):
    """Coefficients measured normal to the girder (β = 0) as functions of θ (rad): (C_y, C_z, C_rx)
    from three univariate callables (e.g. ``identification.polynomials.Polynomial1D``)."""

    functions: tuple

    def __init__(self, functions):
        functions = tuple(getattr(f, "polynomial", f) for f in functions)
        if len(functions) != 3:
            raise ValueError(f"NormalSectionCoefficients.functions: need 3 (Cy, Cz, Crx), got {len(functions)}")
        self.functions = functions

    @classmethod
    def from_skew(cls, coefficients: AbstractSkewCoefficients) -> "NormalSectionCoefficients":
        """The β = 0 section θ ↦ (C_y, C_z, C_rx)(0, θ) of a full coefficient set."""
        return cls(tuple(_Section(coefficients, i) for i in (1, 2, 3)))

    def __call__(self, theta_rad) -> Float[Array, "... 3"]:
        return jnp.stack([f(theta_rad) for f in self.functions], axis=-1)


class _Section(eqx.Module):
    coefficients: AbstractSkewCoefficients
    index: int = eqx.field(static=True)

    def __call__(self, theta_rad):
        return self.coefficients(jnp.zeros_like(jnp.asarray(theta_rad, dtype=float)), theta_rad)[..., self.index]


def _embed_normal(c3, scale):
    z = jnp.zeros_like(c3[..., 0])
    return jnp.stack([z, c3[..., 0], c3[..., 1], c3[..., 2], z, z], axis=-1) * scale[..., None]


class TwoDSkewCoefficients(AbstractSkewCoefficients):
    """C^2D(β, θ) = C(0, θ_yz) U_yz²/U² for y, z, rx; 0 for x, ry, rz (C22 eq. 12), extended by eq. 14.
    Discontinuous at β = ±90° for θ ≠ 0 (C_y, C_rx), as C22 §2.3.2 notes."""

    normal: NormalSectionCoefficients

    def quadrant(self, beta_star_rad, theta_rad):
        b, t = jnp.broadcast_arrays(jnp.asarray(beta_star_rad, dtype=float), jnp.asarray(theta_rad, dtype=float))
        return _embed_normal(self.normal(theta_yz(b, t)), U_yz_ratio(b, t) ** 2)


class CosineRuleSkewCoefficients(AbstractSkewCoefficients):
    """C^cos(β, θ) = C(0, θ) cos²β for y, z, rx; 0 for x, ry, rz (C22 eq. 13), extended by eq. 14."""

    normal: NormalSectionCoefficients

    def quadrant(self, beta_star_rad, theta_rad):
        b, t = jnp.broadcast_arrays(jnp.asarray(beta_star_rad, dtype=float), jnp.asarray(theta_rad, dtype=float))
        return _embed_normal(self.normal(t), jnp.cos(b) ** 2)
