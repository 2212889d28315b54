"""Multi-point turbulence generated block by block inside the time-stepping scan (memory independent of
the record length).

**Method** (digital filtering of white noise by FFT blocks; the "hybrid DFT / digital filter" idea of
Li & Kareem 1993, here with a zero-phase matrix filter).  For each turbulence component c ∈ (u, v, w)
(mutually uncorrelated, C22 eq. 2b) and n nodes the field at node j and sample i (time ``i · dt``) is

    x_j[i] = Σ_m Σ_{τ=0}^{P−1} h_jm[τ] ξ_m[i − τ],       ξ_m[i] ~ N(0, 1) i.i.d.,

a finite impulse response (FIR) filter bank of P taps driven by independent unit white noise: a
stationary Gaussian process whose one-sided cross-spectral density in Hz is exactly

    G_x(f) = 2 dt · H(f) H(f)ᴴ,      H(f) = Σ_τ h[τ] e^{−2πi f τ dt}          (n × n).

**Filter design.**  On the design grid f_k = k/(P dt), k = 0 … P/2, the target CSD
``G(f) = S_c(f) coh_c(f, x_j − x_k)`` (one-sided, Hz) is factorised by its *symmetric* positive
semi-definite square root ``R = V sqrt(max(Λ, 0)) Vᵀ`` (negative eigenvalues of a non-positive-definite
coherence model clipped, the nearest PSD matrix, Higham 1988 — as in
:func:`jaxaero.wind.stochastic.factorise_psd_matrix`).  Unlike a Cholesky or an eigenvector factor it is
unique and continuous in f, so the taps ``h = roll(irfft(R / sqrt(2 dt)), P/2)`` (real, symmetric about
τ = P/2, i.e. zero phase up to a delay) are compact in time.  Above ``f_max`` the filter is zero.  Hence

* at every design frequency f_k the realised CSD equals the target exactly, ``G_x(f_k) = G(f_k)``
  (between them it is the band-limited interpolation of the taps, accurate when P·dt is long against
  the turbulence time scale L/U — :meth:`StreamingTurbulence.realised_cross_spectrum` evaluates it
  exactly for any f);
* the variance of every sample is ``Σ_m Σ_τ h_jm[τ]²`` = the trapezoid rule of ∫_0^{f_max} S df on the
  design grid (:meth:`StreamingTurbulence.variance`; Parseval).

**Blocks (overlap-save).**  A block of m new samples needs the last P − 1 noise samples before it: the
stream carries a noise history of P samples, draws m new samples (key ``fold_in(key, block number)``),
and one FFT convolution of length N = P + m gives the m + 1 wind samples [a, a + m] of the block
(consecutive blocks share their end sample).  Memory per member: the taps (n_c · n² · P floats), the
history (n_c · n · P) and one block (n_c · n · N) — independent of the record length.  Cost per sample:
two FFTs of length N per component and node over m samples, O(log N) (plus n² complex products).

Units: f in Hz (one-sided spectra, :mod:`jaxaero.wind.spectra`), dt in s, velocities in m/s.  The
realisation is a pure function of (key, U, block layout): ``vmap`` over keys and mean speeds and ``jit``
apply.  The same key with a different block layout gives a different (equally valid) realisation.
Compared with :class:`jaxaero.wind.stochastic.SpectralRepresentation` (a whole record materialised,
exactly ergodic over its period) this generator never holds the record; use it in
:func:`jaxaero.ensemble.run_ensemble` for long records and large batches.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, PRNGKeyArray

from .._validate import check_positive
from .coherence import AbstractCoherence, node_positions
from .deterministic import AbstractWind
from .spectra import COMPONENTS, AbstractSpectrum, ordered_components

__all__ = ["StreamingTurbulence", "TurbulenceStream", "BlockWind", "symmetric_psd_sqrt"]


def symmetric_psd_sqrt(G: Float[Array, "... n n"]) -> Float[Array, "... n n"]:
    """Symmetric PSD square root ``R = V sqrt(max(Λ, 0)) Vᵀ`` of real symmetric matrices (..., n, n):
    ``R Rᵀ = R² = proj_PSD(G)`` (negative eigenvalues clipped; exact for PSD input).  Unique and
    continuous in G, unlike an eigenvector factor (whose column signs are arbitrary)."""
    G = jnp.asarray(G)
    if G.shape[-1] == 1:
        return jnp.sqrt(jnp.maximum(G, 0.0))
    Gs = 0.5 * (G + jnp.swapaxes(G, -1, -2))
    lam, V = jnp.linalg.eigh(Gs)
    return (V * jnp.sqrt(jnp.maximum(lam, 0.0))[..., None, :]) @ jnp.swapaxes(V, -1, -2)


class BlockWind(AbstractWind):
    """Piecewise-linear wind through samples ``samples[i]`` at times ``t0 + i · dt`` (s), i = 0 … s − 1:
    the wind of one time step (or one sample interval) handed to the coupled step inside the scan.
    ``samples`` is (s, n_active, n_nodes) for the active components ``components`` (the others are
    zero); rates are the exact slopes of the interpolant (as :class:`TimeSeriesWind`)."""

    U: Float[Array, ""]
    t0: Float[Array, ""]
    samples: Float[Array, "s c nodes"]
    dt: float = eqx.field(static=True)
    components_active: tuple = eqx.field(static=True)

    def components(self, t):
        S = self.samples
        s = (t - self.t0) / self.dt
        if S.shape[0] == 2:
            a = s
            lo, hi = S[0], S[1]
        else:
            i = jnp.clip(jnp.floor(s).astype(int), 0, S.shape[0] - 2)
            a = s - i
            lo = jax.lax.dynamic_index_in_dim(S, i, 0, keepdims=False)
            hi = jax.lax.dynamic_index_in_dim(S, i + 1, 0, keepdims=False)
        x = lo + a * (hi - lo)  # (c, nodes)
        z = jnp.zeros_like(x[0])
        out = {c: z for c in COMPONENTS}
        for idx, c in enumerate(self.components_active):
            out[c] = x[idx]
        return self.U, out["u"], out["v"], out["w"]


class StreamingTurbulence(eqx.Module):
    """Generator of multi-point turbulence in blocks (module docstring).

    Fields:
        spectrum: single-point spectra of (u, v, w) (:mod:`jaxaero.wind.spectra`).
        coherence: co-coherence model (:mod:`jaxaero.wind.coherence`).
        positions: (n_nodes, 3) node positions in wind axes (m), or span coordinates (n,) (sorted,
            distinct) of a straight deck normal to the wind.
        dt: sample interval (s) of the generated wind.
        n_taps: P, filter length in samples (even, ≥ 4); the design frequency step is 1/(P dt).  Long
            against the turbulence time scale: the default is the power of two ≥ ``filter_seconds / dt``.
        f_max: highest simulated frequency (Hz), ≤ the Nyquist frequency 1/(2 dt) (default).
        components: which of "u", "v", "w" are simulated; the others are zero.
    """

    spectrum: AbstractSpectrum
    coherence: AbstractCoherence
    positions: Float[Array, "nodes 3"]
    dt: float = eqx.field(static=True)
    n_taps: int = eqx.field(static=True)
    f_max: float = eqx.field(static=True)
    components: tuple = eqx.field(static=True)

    def __init__(self, spectrum, coherence, node_coordinates, *, dt: float, n_taps: int | None = None,
                 filter_seconds: float = 160.0, f_max: float | None = None, components=("u", "v", "w")):
        where = "StreamingTurbulence: "
        if not isinstance(spectrum, AbstractSpectrum):
            raise ValueError(f"{where}spectrum must be an AbstractSpectrum, got {type(spectrum).__name__}")
        if not isinstance(coherence, AbstractCoherence):
            raise ValueError(f"{where}coherence must be an AbstractCoherence, got {type(coherence).__name__}")
        self.spectrum, self.coherence = spectrum, coherence
        self.positions = jnp.asarray(node_positions(node_coordinates))
        check_positive("dt", dt, where)
        self.dt = float(dt)
        check_positive("filter_seconds", filter_seconds, where)
        if n_taps is None:
            n_taps = max(4, 1 << math.ceil(math.log2(float(filter_seconds) / self.dt)))
        if isinstance(n_taps, bool) or not isinstance(n_taps, (int, np.integer)) or n_taps < 4 or n_taps % 2:
            raise ValueError(f"{where}n_taps must be an even int >= 4, got {n_taps!r}")
        self.n_taps = int(n_taps)
        nyquist = 0.5 / self.dt
        f_max = nyquist if f_max is None else f_max
        if not (float(f_max) > 0) or not math.isfinite(float(f_max)):
            raise ValueError(f"{where}f_max must be > 0 (Hz), got {f_max!r}")
        if float(f_max) > nyquist * (1 + 1e-12):
            raise ValueError(
                f"{where}dt = {self.dt} s is too coarse for the requested band: f_max = {f_max} Hz exceeds "
                f"the Nyquist frequency 1/(2 dt) = {nyquist} Hz; use dt <= {0.5 / float(f_max)} s or lower f_max"
            )
        self.f_max = float(f_max)
        self.components = ordered_components(components, where)

    @property
    def n_nodes(self) -> int:
        return self.positions.shape[0]

    @property
    def df(self) -> float:
        """Design frequency step 1/(P dt) (Hz)."""
        return 1.0 / (self.n_taps * self.dt)

    def design_frequencies(self) -> np.ndarray:
        """f_k = k/(P dt), k = 0 … P/2 (Hz)."""
        return np.arange(self.n_taps // 2 + 1) * self.df

    def _active(self):
        return [COMPONENTS.index(c) for c in self.components]

    def taps(self, U) -> Float[Array, "c nodes nodes P"]:
        """FIR taps h_jm[τ] (m/s per unit noise), (n_active, n, n, P), active components in (u, v, w)
        order."""
        dtype = self.positions.dtype
        f = jnp.asarray(self.design_frequencies(), dtype)
        U = jnp.asarray(U, dtype)
        S = self.spectrum.one_sided_psd_hz(f, U)[:, jnp.array(self._active())]  # (K, c)
        sep = self.positions[:, None, :] - self.positions[None, :, :]
        coh = self.coherence(f[:, None, None], U, sep)[..., jnp.array(self._active())]  # (K, n, n, c)
        coh = jnp.moveaxis(coh, -1, 0)  # (c, K, n, n)
        R = symmetric_psd_sqrt(coh) * jnp.sqrt(S.T / (2 * self.dt))[:, :, None, None]
        R = jnp.where((f <= self.f_max * (1 + 1e-12))[None, :, None, None], R, 0.0)
        h = jnp.fft.irfft(R.astype(jnp.result_type(dtype, jnp.complex64)), n=self.n_taps, axis=1)  # (c, P, n, n)
        h = jnp.roll(h, self.n_taps // 2, axis=1)
        return jnp.moveaxis(h, 1, -1).astype(dtype)

    def variance(self, U) -> Float[Array, "c nodes"]:
        """Exact variance of every sample (m²/s²), (n_active, n): Σ_m Σ_τ h_jm[τ]² (trapezoid rule of
        ∫_0^{f_max} S df on the design grid)."""
        h = self.taps(U)
        return jnp.sum(h**2, axis=(2, 3))

    def realised_cross_spectrum(self, f, U) -> Array:
        """Exact one-sided CSD (Hz) of the generated process at frequencies f (K,): (n_active, K, n, n),
        ``2 dt H(f) H(f)ᴴ`` with H the DTFT of the taps (complex; its imaginary part is zero to rounding)."""
        h = self.taps(U)  # (c, n, n, P)
        f = jnp.asarray(f, h.dtype)
        tau = jnp.arange(self.n_taps, dtype=h.dtype)
        E = jnp.exp(-2j * jnp.pi * f[:, None] * tau[None, :] * self.dt)  # (K, P)
        H = jnp.einsum("cjmp,kp->ckjm", h, E)
        return 2 * self.dt * jnp.einsum("ckjm,cklm->ckjl", H, jnp.conj(H))

    def stream(self, key: PRNGKeyArray, U) -> "TurbulenceStream":
        """A realisation bound to (key, U), consumed block by block (:class:`TurbulenceStream`)."""
        return TurbulenceStream(self, key, jnp.asarray(U, self.positions.dtype))

    def sample_array(self, key: PRNGKeyArray, U, n_samples: int, block: int = 1024) -> Float[Array, "3 s nodes"]:
        """A record of ``n_samples`` samples (3, n_samples, n_nodes) (u, v, w) in m/s at t = i·dt, made of
        blocks of ``block`` samples (for tests and plots; the ensemble never materialises it)."""
        st = self.stream(key, U)
        state = st.init()
        n_blocks = -(-(n_samples - 1) // block)
        state, first = st.block(state, block)
        parts = [first]
        if n_blocks > 1:
            def body(s, _):
                s, W = st.block(s, block)
                return s, W[1:]
            state, rest = jax.lax.scan(body, state, None, length=n_blocks - 1)
            parts.append(rest.reshape((-1,) + rest.shape[2:]))
        x = jnp.concatenate(parts)[:n_samples]  # (s, c, n)
        out = jnp.zeros((3, n_samples, self.n_nodes), x.dtype)
        return out.at[jnp.array(self._active())].set(jnp.moveaxis(x, 1, 0))


class TurbulenceStream(eqx.Module):
    """One realisation of :class:`StreamingTurbulence` bound to a key and a mean speed U (m/s).

    ``state = init()``; ``state, W = block(state, m)`` returns the next m + 1 samples W (m + 1, n_active,
    n_nodes) (W[0] is the previous block's last sample) — overlap-save FFT convolution of length P + m.
    ``state = (noise history (c, n, P), block counter, index a of W[0])``.
    """

    generator: StreamingTurbulence
    key: PRNGKeyArray
    U: Float[Array, ""]

    @property
    def dt(self) -> float:
        return self.generator.dt

    @property
    def components_active(self) -> tuple:
        return self.generator.components

    def init(self, taps=None):
        g = self.generator
        c, n, P = len(g.components), g.n_nodes, g.n_taps
        dtype = g.positions.dtype
        hist = jax.random.normal(jax.random.fold_in(self.key, 0x7FFFFFFF), (c, n, P), dtype)
        h = g.taps(self.U) if taps is None else taps
        return (hist, jnp.asarray(0, jnp.int32), jnp.asarray(0, jnp.int32), h)

    def first_sample(self, state) -> Float[Array, "c nodes"]:
        """The sample x[a] at the stream's current index (direct convolution with the history)."""
        hist, _, _, h = state
        return jnp.einsum("cjmp,cmp->cj", h, hist[..., ::-1])

    def filter_spectrum(self, state, m: int):
        """rfft of the taps at the FFT length P + m of a block of m samples (reusable across blocks)."""
        return jnp.fft.rfft(state[3], n=self.generator.n_taps + m, axis=-1)

    def block(self, state, m: int, filter_spectrum=None):
        g = self.generator
        hist, count, a, h = state
        P = g.n_taps
        N = P + m
        c, n = hist.shape[0], hist.shape[1]
        new = jax.random.normal(jax.random.fold_in(self.key, count), (c, n, m), hist.dtype)
        seg = jnp.concatenate([hist, new], axis=-1)  # (c, n, N): noise [a − P + 1, a + m]
        Xi = jnp.fft.rfft(seg, axis=-1)  # (c, n, N/2+1)
        Hf = jnp.fft.rfft(h, n=N, axis=-1) if filter_spectrum is None else filter_spectrum  # (c, j, m, N/2+1)
        if n == 1:
            Y = Hf[:, :, 0, :] * Xi
        else:
            Y = jnp.einsum("cjmk,cmk->cjk", Hf, Xi)
        y = jnp.fft.irfft(Y, n=N, axis=-1)[..., P - 1:]  # (c, n, m + 1): samples [a, a + m]
        W = jnp.moveaxis(y, -1, 0).astype(hist.dtype)  # (m + 1, c, n)
        return (seg[..., m:], count + 1, a + m, h), W

    def window_wind(self, samples, t0) -> BlockWind:
        """:class:`BlockWind` through ``samples`` (s, c, n) starting at time ``t0`` (s)."""
        return BlockWind(self.U, jnp.asarray(t0, samples.dtype), samples, self.generator.dt,
                         self.generator.components)
