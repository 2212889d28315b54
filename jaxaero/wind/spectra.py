"""Single-point turbulence spectra: von Kármán, Kaimal and the N400 "blunt" model (C22 eq. 1).

Conventions (explicit in every name):

* ``*_psd_hz`` functions and ``one_sided_psd_hz`` methods return the **one-sided** power spectral
  density in **Hz**, ``S(f)`` [(m/s)²/Hz] with ``∫_0^∞ S(f) df = σ²`` (f ≥ 0 in Hz).
* The two-sided density in circular frequency ``ω`` [rad/s] on ``(−∞, ∞)`` is
  ``S_ω(ω) = S(|ω|/2π) / (4π)`` (:func:`one_sided_hz_to_two_sided_omega`), so that
  ``∫_{−∞}^{∞} S_ω dω = σ²`` as well.
* Components are ordered (u, v, w): u along the mean wind, v horizontal across it (along the span of a
  deck normal to the wind), w vertical (up).  Turbulence intensities ``I_i = σ_i / U``; integral length
  scales ``L_i`` (m) along the mean wind (``L_{i,X_u}`` in C22); mean speed ``U`` (m/s).

Spectra (``f̂ = f L / U``):

* von Kármán (K17 §4 via its ref. [42]; IABSE TG3.1; D13 Table 8):
  u:    ``f S_u/σ_u² = 4 f̂ / (1 + 70.8 f̂²)^{5/6}``;
  v, w: ``f S/σ² = 4 f̂ (1 + 755.2 f̂²) / (1 + 283.2 f̂²)^{11/6}``.
  With the published constants (4, 70.8, 283.2, 755.2) both integrate to 0.99986 σ² (closed form with
  Beta functions, e.g. ``2 B(1/2, 1/3)/sqrt(70.8)``; tested against ``scipy.integrate.quad``).
* N400 "blunt" Kaimal-type model, C22 eq. 1: ``f S_i/σ_i² = A_i f̂ / (1 + 1.5 A_i f̂)^{5/3}`` with
  C22 Table 1 ``A_u = 6.8``, ``A_v = A_w = 9.4``; integrates to σ² exactly for any ``A_i > 0``
  (``∫ A/(1 + 1.5 A x)^{5/3} dx = 1``).
* Kaimal (1972) neutral surface-layer shapes with ``n = f z / U`` (z height above ground, m):
  ``f S_u ∝ 105 n/(1 + 33 n)^{5/3}``, ``f S_v ∝ 17 n/(1 + 9.5 n)^{5/3}``, ``f S_w ∝ 2 n/(1 + 5.3 n^{5/3})``,
  each scaled here so that it integrates to the given σ² (normalising integrals in closed form:
  105/33·3/2, 17/9.5·3/2 and 2·5.3^{−3/5}·(3π/5)/sin(3π/5)).

All spectra are ``eqx.Module``s whose parameters are differentiable fields; methods broadcast ``f``
against the component axis and return ``f.shape + (3,)`` for (u, v, w).
"""

from __future__ import annotations

import abc
import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._validate import check_nonnegative, check_positive, check_shape, is_concrete

COMPONENTS = ("u", "v", "w")


def ordered_components(components, where: str = "") -> tuple:
    """The turbulence components asked for, as distinct entries of :data:`COMPONENTS` in its order
    (``ValueError`` naming ``where`` otherwise)."""
    comps = tuple(components)
    if not comps or any(c not in COMPONENTS for c in comps) or len(set(comps)) != len(comps):
        raise ValueError(f"{where}components must be distinct entries of {COMPONENTS}, got {components!r}")
    return tuple(c for c in COMPONENTS if c in comps)

__all__ = [
    "COMPONENTS",
    "AbstractSpectrum",
    "VonKarmanSpectrum",
    "KaimalSpectrum",
    "N400Spectrum",
    "ComponentSpectra",
    "von_karman_psd_hz",
    "kaimal_psd_hz",
    "n400_psd_hz",
    "one_sided_hz_to_two_sided_omega",
    "two_sided_omega_to_one_sided_hz",
    "C22_TABLE1",
]


def _as3(name, value, where):
    arr = jnp.broadcast_to(jnp.asarray(value, dtype=float), (3,))
    return arr


def _check_f(f):
    if is_concrete(f):
        fa = np.asarray(f)
        if np.any(fa < 0) or not np.all(np.isfinite(fa)):
            raise ValueError("f: frequencies must be finite and >= 0 (Hz, one-sided)")
    return jnp.asarray(f, dtype=float)


def _check_U(U, where):
    check_positive("U", U, where)
    return jnp.asarray(U, dtype=float)


_KAIMAL_NORM = (
    105.0 / 33.0 * 1.5,
    17.0 / 9.5 * 1.5,
    2.0 * 5.3 ** (-0.6) * (0.6 * math.pi) / math.sin(0.6 * math.pi),
)


# ------------------------------------------------------------------------------------------------
# Function API: one component, one-sided, Hz
# ------------------------------------------------------------------------------------------------


def _component_index(component) -> int:
    if component in COMPONENTS:
        return COMPONENTS.index(component)
    if component in (0, 1, 2):
        return int(component)
    raise ValueError(f"component must be one of {COMPONENTS}, got {component!r}")


def von_karman_psd_hz(f: ArrayLike, U, sigma, length_scale, component="u") -> Float[Array, "..."]:
    """One-sided von Kármán PSD ``S(f)`` [(m/s)²/Hz] of one component at frequencies ``f`` (Hz ≥ 0);
    ``U`` mean speed (m/s), ``sigma`` standard deviation (m/s), ``length_scale`` L (m).  S(0) = 4σ²L/U."""
    where = "von_karman_psd_hz: "
    c = _component_index(component)
    U = _check_U(U, where)
    check_positive("sigma", sigma, where)
    check_positive("length_scale", length_scale, where)
    f = _check_f(f)
    L = jnp.asarray(length_scale, dtype=float)
    x = f * L / U
    if c == 0:
        g = 4.0 / (1.0 + 70.8 * x**2) ** (5.0 / 6.0)
    else:
        g = 4.0 * (1.0 + 755.2 * x**2) / (1.0 + 283.2 * x**2) ** (11.0 / 6.0)
    return jnp.asarray(sigma, dtype=float) ** 2 * g * L / U


def n400_psd_hz(f: ArrayLike, U, sigma, length_scale, A) -> Float[Array, "..."]:
    """One-sided N400 PSD (C22 eq. 1) ``S(f) = σ² (L/U) A / (1 + 1.5 A f L/U)^{5/3}`` [(m/s)²/Hz];
    f in Hz; ``A`` the dimensionless frequency-distribution parameter (C22 Table 1: 6.8 u, 9.4 v, w)."""
    where = "n400_psd_hz: "
    U = _check_U(U, where)
    check_positive("sigma", sigma, where)
    check_positive("length_scale", length_scale, where)
    check_positive("A", A, where)
    f = _check_f(f)
    L = jnp.asarray(length_scale, dtype=float)
    A = jnp.asarray(A, dtype=float)
    x = f * L / U
    return jnp.asarray(sigma, dtype=float) ** 2 * (L / U) * A / (1.0 + 1.5 * A * x) ** (5.0 / 3.0)


def kaimal_psd_hz(f: ArrayLike, U, sigma, height, component="u") -> Float[Array, "..."]:
    """One-sided Kaimal (1972) PSD normalised to variance σ² [(m/s)²/Hz]; f in Hz, ``height`` z (m)
    above ground, ``n = f z/U``.  The shapes are those of the module docstring."""
    where = "kaimal_psd_hz: "
    c = _component_index(component)
    U = _check_U(U, where)
    check_positive("sigma", sigma, where)
    check_positive("height", height, where)
    f = _check_f(f)
    z = jnp.asarray(height, dtype=float)
    n = f * z / U
    if c == 0:
        g = 105.0 / (1.0 + 33.0 * n) ** (5.0 / 3.0) / _KAIMAL_NORM[0]
    elif c == 1:
        g = 17.0 / (1.0 + 9.5 * n) ** (5.0 / 3.0) / _KAIMAL_NORM[1]
    else:
        g = 2.0 / (1.0 + 5.3 * n ** (5.0 / 3.0)) / _KAIMAL_NORM[2]
    return jnp.asarray(sigma, dtype=float) ** 2 * g * z / U


def one_sided_hz_to_two_sided_omega(S_one_sided_hz):
    """``S_ω(ω) = S(f)/(4π)`` at ``ω = 2πf``: two-sided density in rad/s from a one-sided one in Hz."""
    return jnp.asarray(S_one_sided_hz) / (4.0 * math.pi)


def two_sided_omega_to_one_sided_hz(S_two_sided_omega):
    """Inverse of :func:`one_sided_hz_to_two_sided_omega`: ``S(f) = 4π S_ω(2πf)``."""
    return jnp.asarray(S_two_sided_omega) * (4.0 * math.pi)


# ------------------------------------------------------------------------------------------------
# Module API: all three components, parameterised by turbulence intensity
# ------------------------------------------------------------------------------------------------


class AbstractSpectrum(eqx.Module):
    """Single-point spectra of the three turbulence components (u, v, w).

    Concrete spectra are parameterised by turbulence intensities ``intensity`` = (I_u, I_v, I_w) (so the
    same object serves every mean speed: σ_i = I_i U) and component length scales.
    """

    intensity: eqx.AbstractVar[Float[Array, " 3"]]

    def sigma(self, U) -> Float[Array, "... 3"]:
        """Standard deviations σ_i = I_i U (m/s), shape ``U.shape + (3,)``."""
        U = jnp.asarray(U, dtype=float)
        return U[..., None] * jnp.broadcast_to(self.intensity, U.shape + (3,))

    def variance(self, U) -> Float[Array, "... 3"]:
        """Variances σ_i² (m²/s²) = ∫_0^∞ S_i df, shape ``U.shape + (3,)``."""
        return self.sigma(U) ** 2

    @abc.abstractmethod
    def one_sided_psd_hz(self, f: ArrayLike, U) -> Float[Array, "... 3"]:
        """One-sided PSD in Hz [(m/s)²/Hz] of (u, v, w) at ``f`` (Hz ≥ 0), shape ``f.shape + (3,)``;
        ``U`` a scalar mean speed (m/s)."""

    def two_sided_psd_omega(self, omega: ArrayLike, U) -> Float[Array, "... 3"]:
        """Two-sided PSD in rad/s [(m/s)²·s/rad] on ω ∈ (−∞, ∞): ``S(|ω|/2π)/(4π)``."""
        f = jnp.abs(jnp.asarray(omega, dtype=float)) / (2 * math.pi)
        return one_sided_hz_to_two_sided_omega(self.one_sided_psd_hz(f, U))

    def normalised_psd(self, f: ArrayLike, U) -> Float[Array, "... 3"]:
        """``f S_i(f) / σ_i²`` (dimensionless), as plotted in C22 Fig. 4."""
        f = jnp.asarray(f, dtype=float)
        S = self.one_sided_psd_hz(f, U)
        return f[..., None] * S / jnp.broadcast_to(self.variance(U), S.shape)


def _check_spectrum_fields(obj, where, names):
    for name in names:
        value = getattr(obj, name)
        check_shape(name, value, (3,), where)
        if name == "intensity":  # a zero intensity switches an unused component off (σ = 0, S = 0)
            check_nonnegative(name, value, where)
        else:
            check_positive(name, value, where)


class VonKarmanSpectrum(AbstractSpectrum):
    """von Kármán spectra of (u, v, w) (module docstring), one-sided in Hz.

    Fields: ``intensity`` (I_u, I_v, I_w) (–, > 0); ``length_scale`` (L_u, L_v, L_w) (m, > 0), integral
    length scales along the mean wind.  Example, K17 §4: I = (0.12, ·, 0.06), L = (140, ·, 56) m.
    """

    intensity: Float[Array, " 3"]
    length_scale: Float[Array, " 3"]

    def __init__(self, intensity, length_scale):
        self.intensity = _as3("intensity", intensity, "VonKarmanSpectrum.")
        self.length_scale = _as3("length_scale", length_scale, "VonKarmanSpectrum.")

    def __check_init__(self):
        _check_spectrum_fields(self, "VonKarmanSpectrum.", ("intensity", "length_scale"))

    def one_sided_psd_hz(self, f, U):
        U = _check_U(U, "VonKarmanSpectrum.one_sided_psd_hz: ")
        f = _check_f(f)[..., None]
        L = jnp.broadcast_to(self.length_scale, f.shape[:-1] + (3,))  # explicit (3,) -> f.shape + (3,)
        x = f * L / U
        g_u = 4.0 / (1.0 + 70.8 * x**2) ** (5.0 / 6.0)
        g_vw = 4.0 * (1.0 + 755.2 * x**2) / (1.0 + 283.2 * x**2) ** (11.0 / 6.0)
        g = jnp.where(jnp.broadcast_to(jnp.arange(3) == 0, x.shape), g_u, g_vw)
        return jnp.broadcast_to(self.variance(U), x.shape) * g * L / U


class N400Spectrum(AbstractSpectrum):
    """N400 "blunt" Kaimal-type spectra, C22 eq. 1:  ``f S_i/σ_i² = A_i f̂/(1 + 1.5 A_i f̂)^{5/3}``,
    ``f̂ = f L_i/U``; one-sided in Hz.

    Fields: ``intensity`` (I_u, I_v, I_w); ``length_scale`` (L_u, L_v, L_w) (m) along the mean wind;
    ``A`` (A_u, A_v, A_w) (–).  :meth:`costa2022` builds C22 Table 1.
    """

    intensity: Float[Array, " 3"]
    length_scale: Float[Array, " 3"]
    A: Float[Array, " 3"]

    def __init__(self, intensity, length_scale, A=(6.8, 9.4, 9.4)):
        self.intensity = _as3("intensity", intensity, "N400Spectrum.")
        self.length_scale = _as3("length_scale", length_scale, "N400Spectrum.")
        self.A = _as3("A", A, "N400Spectrum.")

    def __check_init__(self):
        _check_spectrum_fields(self, "N400Spectrum.", ("intensity", "length_scale", "A"))

    @classmethod
    def costa2022(cls) -> "N400Spectrum":
        """C22 Table 1 (Bjørnafjord, Z = 14.5 m, U = 33.4 m/s): A = (6.8, 9.4, 9.4),
        L = (111.8, 27.9, 9.3) m, I = (0.137, 0.115, 0.082)."""
        t = C22_TABLE1
        return cls(t["intensity"], t["length_scale"], t["A"])

    def one_sided_psd_hz(self, f, U):
        U = _check_U(U, "N400Spectrum.one_sided_psd_hz: ")
        f = _check_f(f)[..., None]
        # explicit broadcasting of the (3,) fields to f.shape + (3,)
        L, A, var = (jnp.broadcast_to(a, f.shape[:-1] + (3,)) for a in (self.length_scale, self.A, self.variance(U)))
        x = f * L / U
        return var * (L / U) * A / (1.0 + 1.5 * A * x) ** (5.0 / 3.0)


class KaimalSpectrum(AbstractSpectrum):
    """Kaimal (1972) spectra normalised to σ_i² = (I_i U)² (module docstring), one-sided in Hz.

    Fields: ``intensity`` (I_u, I_v, I_w); ``height`` z above ground (m, > 0), a scalar.
    """

    intensity: Float[Array, " 3"]
    height: Float[Array, ""]

    def __init__(self, intensity, height):
        self.intensity = _as3("intensity", intensity, "KaimalSpectrum.")
        self.height = jnp.asarray(height, dtype=float)

    def __check_init__(self):
        _check_spectrum_fields(self, "KaimalSpectrum.", ("intensity",))
        check_shape("height", self.height, (), "KaimalSpectrum.")
        check_positive("height", self.height, "KaimalSpectrum.")

    def one_sided_psd_hz(self, f, U):
        U = _check_U(U, "KaimalSpectrum.one_sided_psd_hz: ")
        f = _check_f(f)
        n = f * self.height / U
        g = jnp.stack(
            [
                105.0 / (1.0 + 33.0 * n) ** (5.0 / 3.0) / _KAIMAL_NORM[0],
                17.0 / (1.0 + 9.5 * n) ** (5.0 / 3.0) / _KAIMAL_NORM[1],
                2.0 / (1.0 + 5.3 * n ** (5.0 / 3.0)) / _KAIMAL_NORM[2],
            ],
            axis=-1,
        )
        return jnp.broadcast_to(self.variance(U), g.shape) * g * self.height / U


class ComponentSpectra(AbstractSpectrum):
    """Spectra of different kinds per component: component i ∈ (u, v, w) of ``spectra[i]``
    (e.g. von Kármán u and w with a Kaimal v).  ``intensity`` is (spectra[0].I_u, spectra[1].I_v,
    spectra[2].I_w); one-sided in Hz like its members."""

    spectra: tuple

    def __init__(self, spectra):
        self.spectra = tuple(spectra)

    def __check_init__(self):
        if len(self.spectra) != 3 or not all(isinstance(s, AbstractSpectrum) for s in self.spectra):
            raise ValueError("ComponentSpectra.spectra: expected three AbstractSpectrum objects (u, v, w)")

    @property
    def intensity(self):
        return jnp.stack([jnp.asarray(s.intensity)[i] for i, s in enumerate(self.spectra)])

    def one_sided_psd_hz(self, f, U):
        return jnp.stack([s.one_sided_psd_hz(f, U)[..., i] for i, s in enumerate(self.spectra)], axis=-1)


#: C22 Table 1: wind-simulation parameters of the Bjørnafjord case (Z = 14.5 m).  ``decay[i][j]`` is
#: K_{i, j} for component i ∈ (u, v, w) and direction j ∈ (X_u, Y_v, Z_w).
C22_TABLE1 = {
    "A": (6.8, 9.4, 9.4),
    "length_scale": (111.8, 27.9, 9.3),
    "decay": ((3.0, 10.0, 10.0), (6.0, 6.5, 6.5), (3.0, 6.5, 3.0)),
    "intensity": (0.137, 0.115, 0.082),
    "U": 33.4,
    "height": 14.5,
}
