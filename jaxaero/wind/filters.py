"""Low-/high-frequency band split of wind records (for band superposition, D13 §3, K17 eq. 19).

The split is a zero-phase FFT filter applied to the whole record (treated as periodic, which the
spectral-representation fields are): a transfer function ``W_LF(f)`` equal to 1 below
``f_cut − width/2``, 0 above ``f_cut + width/2`` and a raised-cosine transition in between (``width = 0``:
an ideal brick-wall filter), with ``W_HF = 1 − W_LF``.  The two bands are therefore complementary:
``low + high == x`` to rounding, for every record.  Frequencies f in **Hz**; the cut-off can be given as a
reduced velocity ``V* = U/(f B)`` (D13: V* = 10–15) through :func:`cutoff_from_reduced_velocity`.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
from jaxtyping import Array, Float

from ..conventions import frequency_from_reduced_velocity
from .deterministic import TimeSeriesWind

__all__ = ["band_split", "split_wind", "cutoff_from_reduced_velocity", "lowpass_transfer"]


def cutoff_from_reduced_velocity(U, B, vstar) -> float:
    """Cut-off frequency ``f = U / (V* B)`` (Hz) for a reduced-velocity threshold V* (–), U (m/s), B (m)."""
    for name, v in (("U", U), ("B", B), ("vstar", vstar)):
        if not (float(v) > 0) or not math.isfinite(float(v)):
            raise ValueError(f"cutoff_from_reduced_velocity: {name} must be > 0, got {v!r}")
    return float(frequency_from_reduced_velocity(float(vstar), float(U), float(B)))


def _check_cut(f_cut, width, dt, n):
    nyq = 0.5 / dt
    df = 1.0 / (n * dt)
    if not (float(width) >= 0) or not math.isfinite(float(width)):
        raise ValueError(f"band split: width must be >= 0 (Hz), got {width!r}")
    lo, hi = float(f_cut) - 0.5 * float(width), float(f_cut) + 0.5 * float(width)
    if not (lo > 0 and hi < nyq) or not (float(f_cut) >= df):
        raise ValueError(
            f"band split: cut-off {f_cut} Hz (transition width {width} Hz) lies outside the record's band "
            f"[{df:.6g}, {nyq:.6g}] Hz (1/record length … Nyquist 1/(2 dt))"
        )


def lowpass_transfer(f, f_cut, width=0.0) -> Float[Array, "..."]:
    """Low-band weight ``W_LF(f)`` (f in Hz): 1 below f_cut − width/2, 0 above f_cut + width/2, raised
    cosine between (width = 0: 1 for f < f_cut, ½ at f_cut, 0 above)."""
    f = jnp.abs(jnp.asarray(f, dtype=float))
    if float(width) == 0.0:
        return jnp.where(f < f_cut, 1.0, jnp.where(f == f_cut, 0.5, 0.0))
    s = jnp.clip((f - (f_cut - 0.5 * width)) / width, 0.0, 1.0)
    return 0.5 * (1.0 + jnp.cos(jnp.pi * s))


def band_split(x, dt: float, f_cut: float, width: float = 0.0, axis: int = 0) -> tuple[Array, Array]:
    """Split a record ``x`` sampled at ``dt`` (s) along ``axis`` into (low, high) bands at ``f_cut`` (Hz).

    Zero-phase, complementary (``low + high == x``); the mean of the record stays in the low band.
    Raises ``ValueError`` when the cut-off is outside the record's band (between 1/(n dt) and the Nyquist
    frequency)."""
    x = jnp.asarray(x)
    n = x.shape[axis]
    if not (float(dt) > 0):
        raise ValueError(f"band split: dt must be > 0, got {dt!r}")
    _check_cut(f_cut, width, float(dt), n)
    X = jnp.fft.rfft(x, axis=axis)
    f = jnp.fft.rfftfreq(n, d=float(dt))
    W = lowpass_transfer(f, float(f_cut), float(width))
    shape = [1] * x.ndim
    shape[axis] = W.shape[0]
    low = jnp.fft.irfft(X * W.reshape(shape), n=n, axis=axis).astype(x.dtype)
    return low, x - low


def split_wind(wind: TimeSeriesWind, f_cut: float, width: float = 0.0) -> tuple[TimeSeriesWind, TimeSeriesWind]:
    """Split the fluctuations of a :class:`TimeSeriesWind` into LF and HF winds at ``f_cut`` (Hz).

    Both carry the mean speed ``U`` (the LF/HF models both need it); the total fluctuation is
    ``lf.u + hf.u`` (likewise v, w)."""
    parts = [band_split(a, wind.dt, f_cut, width, axis=0) for a in (wind.u, wind.v, wind.w)]
    lf = TimeSeriesWind(wind.U, wind.dt, u=parts[0][0], v=parts[1][0], w=parts[2][0])
    hf = TimeSeriesWind(wind.U, wind.dt, u=parts[0][1], v=parts[1][1], w=parts[2][1])
    return lf, hf
