"""Multi-point, multi-component turbulent wind by the spectral representation method.

Shinozuka–Deodatis spectral representation with **double-indexed frequencies** (Deodatis 1996), FFT
based.  For each turbulence component c ∈ (u, v, w) (components mutually uncorrelated, C22 eq. 2b) and
n nodes, the one-sided cross-spectral matrix in Hz is

    G_c(f)_{jk} = S_c(f) · coh_c(f, x_j − x_k)          (homogeneous field; C22 eqs. 1, 2a)

and with a factorisation ``G_c(f) = H_c(f) H_c(f)ᵀ`` the field at node j is

    x_j(t) = Σ_{m=1}^{n} Σ_{l=0}^{N−1} sqrt(2 Δf) H_jm(f_ml) cos(2π f_ml t + φ_ml),
    f_ml = l Δf + m Δf / n,                                (double indexing)

with independent phases φ_ml ~ U(0, 2π).  The frequencies are all distinct, so the simulated field is
ergodic in mean and correlation over one period ``n · n_fft · dt`` (every sample function has the target
cross-correlation exactly, not only the ensemble), and the sum is evaluated by one FFT per m:
``x_j(p dt) = Re Σ_m exp(2πi m p / (n n_fft)) · FFT⁻¹_l[c_jml](p mod n_fft) · n_fft``.

**Factorisation.**  Instead of a Cholesky decomposition (which fails when ``G_c`` is not numerically
positive definite: at low frequency all nodes are almost fully coherent and the matrix approaches rank
one; measured or fitted coherence models need not be positive definite at all) ``coh_c = V Λ Vᵀ`` is
eigen-decomposed and negative eigenvalues are clipped to zero, ``H = sqrt(S) V sqrt(max(Λ, 0))``:
``H Hᵀ`` is then the nearest positive semi-definite matrix to ``G`` in the Frobenius norm (Higham 1988),
equal to ``G`` whenever G is positive semi-definite (:func:`factorise_psd_matrix`).

Units: f and Δf in Hz (one-sided spectra, see :mod:`jaxaero.wind.spectra`), t and dt in s, velocities in
m/s.  A PRNG key in, a field out: :meth:`SpectralRepresentation.sample` is a pure function of
``(key, U)``, so ``jax.vmap`` over keys and mean speeds and ``jax.jit`` apply; the same key gives the same
field bit for bit.  The output is a :class:`~jaxaero.wind.deterministic.TimeSeriesWind` with arrays
(n_samples, n_nodes), ready for :func:`jaxaero.simulate.simulate`.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int, PRNGKeyArray

from .._validate import check_positive
from .coherence import AbstractCoherence, coherence_matrix, node_positions
from .deterministic import TimeSeriesWind
from .spectra import COMPONENTS, AbstractSpectrum, ordered_components

__all__ = ["SpectralRepresentation", "factorise_psd_matrix"]


def factorise_psd_matrix(G: Float[Array, "... n n"]) -> tuple[Array, Array]:
    """Robust factor ``H`` with ``H Hᴴ = proj_PSD(G)`` of Hermitian matrices G (..., n, n).

    Eigen-decomposition of the Hermitian part, eigenvalues below zero clipped to zero,
    ``H = V diag(sqrt(max(λ, 0)))``.  Returns ``(H, lambda_min)`` with ``lambda_min`` (...) the
    smallest eigenvalue before clipping (negative values flag a non-positive-definite input).  Unlike a
    Cholesky factor, H is not triangular; it exists for every Hermitian input and is exact when G is
    positive semi-definite.
    """
    G = jnp.asarray(G)
    Gh = 0.5 * (G + jnp.conj(jnp.swapaxes(G, -1, -2)))
    if G.shape[-1] == 1:  # one node: the factor is the clipped square root (no eigen-solver call)
        lam = jnp.real(Gh[..., 0, :])
        return jnp.sqrt(jnp.maximum(lam, 0.0))[..., None, :].astype(Gh.dtype), lam[..., 0]
    lam, V = jnp.linalg.eigh(Gh)
    H = V * jnp.sqrt(jnp.maximum(lam, 0.0))[..., None, :]
    return H, lam[..., 0]


class SpectralRepresentation(eqx.Module):
    """Generator of multi-point turbulent wind fields at span nodes (module docstring).

    Fields:
        spectrum: single-point spectra of (u, v, w) (:mod:`jaxaero.wind.spectra`).
        coherence: co-coherence model (:mod:`jaxaero.wind.coherence`).
        positions: (n_nodes, 3) node positions in wind axes (m), built from span coordinates (n,) of a
            straight deck normal to the wind (nodes on the Y_v axis) or given as (n, 3).  Must be distinct
            (and sorted when given as span coordinates).
        dt: sample interval (s) of the output.
        n_samples: number of output samples (record ``n_samples · dt`` s).
        f_max: highest simulated frequency (Hz), ≤ the Nyquist frequency ``1/(2 dt)`` (default).
        n_fft: FFT length = samples of the base period (≥ n_samples by default, ≥ 2N); Δf = 1/(n_fft dt).
        components: which of "u", "v", "w" are simulated; the others are returned as zeros.

    Static fields are ``dt``, ``n_samples``, ``f_max``, ``n_fft``, ``components``; the spectrum, coherence
    and positions are differentiable.
    """

    spectrum: AbstractSpectrum
    coherence: AbstractCoherence
    positions: Float[Array, "nodes 3"]
    dt: float = eqx.field(static=True)
    n_samples: int = eqx.field(static=True)
    f_max: float = eqx.field(static=True)
    n_fft: int = eqx.field(static=True)
    components: tuple = eqx.field(static=True)

    def __init__(
        self,
        spectrum: AbstractSpectrum,
        coherence: AbstractCoherence,
        node_coordinates,
        *,
        dt: float,
        n_samples: int,
        f_max: float | None = None,
        n_fft: int | None = None,
        components=("u", "v", "w"),
    ):
        where = "SpectralRepresentation: "
        if not isinstance(spectrum, AbstractSpectrum):
            raise ValueError(f"{where}spectrum must be an AbstractSpectrum, got {type(spectrum).__name__}")
        if not isinstance(coherence, AbstractCoherence):
            raise ValueError(f"{where}coherence must be an AbstractCoherence, got {type(coherence).__name__}")
        self.spectrum = spectrum
        self.coherence = coherence
        self.positions = jnp.asarray(node_positions(node_coordinates))
        check_positive("dt", dt, where)
        self.dt = float(dt)
        if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)) or n_samples < 2:
            raise ValueError(f"{where}n_samples must be an int >= 2, got {n_samples!r}")
        self.n_samples = int(n_samples)
        nyquist = 0.5 / self.dt
        if f_max is None:
            f_max = nyquist
        if not (float(f_max) > 0) or not math.isfinite(float(f_max)):
            raise ValueError(f"{where}f_max must be > 0 (Hz), got {f_max!r}")
        if float(f_max) > nyquist * (1 + 1e-12):
            raise ValueError(
                f"{where}dt = {self.dt} s is too coarse for the requested band: f_max = {f_max} Hz exceeds "
                f"the Nyquist frequency 1/(2 dt) = {nyquist} Hz; use dt <= {0.5 / float(f_max)} s or lower f_max"
            )
        self.f_max = float(f_max)
        if n_fft is None:
            import scipy.fft  # here: importing SciPy's FFT costs every command ~0.2 s of start-up

            n_fft = scipy.fft.next_fast_len(self.n_samples + (self.n_samples % 2))
        if isinstance(n_fft, bool) or not isinstance(n_fft, (int, np.integer)) or n_fft < 2:
            raise ValueError(f"{where}n_fft must be an int >= 2, got {n_fft!r}")
        self.n_fft = int(n_fft)
        n_freq = self.n_frequencies
        if n_freq < 1:
            raise ValueError(
                f"{where}f_max = {f_max} Hz is below the frequency step 1/(n_fft dt) = {self.df} Hz: "
                "nothing to simulate; lengthen the record (n_samples or n_fft) or raise f_max"
            )
        if 2 * n_freq > self.n_fft:
            raise ValueError(f"{where}n_fft = {n_fft} too short for {n_freq} frequencies (need >= {2 * n_freq})")
        if self.n_samples > self.n_nodes * self.n_fft:
            raise ValueError(
                f"{where}n_samples = {n_samples} exceeds the period n_nodes·n_fft = {self.n_nodes * self.n_fft} "
                "samples of the double-indexed field; raise n_fft"
            )
        self.components = ordered_components(components, where)

    # --- grid ------------------------------------------------------------------------------------
    @property
    def n_nodes(self) -> int:
        return self.positions.shape[0]

    @property
    def df(self) -> float:
        """Frequency step Δf = 1/(n_fft dt) (Hz)."""
        return 1.0 / (self.n_fft * self.dt)

    @property
    def n_frequencies(self) -> int:
        """N: number of l-indices, the largest with (N − 1)Δf + Δf ≤ f_max (all f_ml ≤ f_max)."""
        return int(math.floor(self.f_max / self.df * (1 + 1e-12)))

    @property
    def period(self) -> float:
        """Period of the double-indexed field, n_nodes · n_fft · dt (s)."""
        return self.n_nodes * self.n_fft * self.dt

    def frequencies_hz(self) -> Float[Array, "nodes N"]:
        """Double-indexed frequencies f_ml = l Δf + m Δf/n (Hz), m = 1…n (rows), l = 0…N−1."""
        n = self.n_nodes
        m = jnp.arange(1, n + 1, dtype=self.positions.dtype)[:, None]
        l = jnp.arange(self.n_frequencies, dtype=self.positions.dtype)[None, :]
        return (l + m / n) * self.df

    def target_cross_spectrum(self, f, U) -> Float[Array, "... 3 n n"]:
        """Target one-sided CSD matrices in Hz, (f.shape..., 3, n, n) [(m/s)²/Hz] (components (u, v, w),
        uncorrelated with each other)."""
        S = self.spectrum.one_sided_psd_hz(f, U)  # (..., 3)
        return S[..., :, None, None] * coherence_matrix(self.coherence, f, U, self.positions)

    # --- amplitudes ------------------------------------------------------------------------------
    def _column_amplitudes(self, U, m_index, comp: int | Int[Array, ""]):
        """sqrt(2Δf)·H_{:, m}(f_{m, :}) for component ``comp``: (N, n_nodes) and min eigenvalue (N,)."""
        n = self.n_nodes
        dtype = self.positions.dtype
        l = jnp.arange(self.n_frequencies, dtype=dtype)
        f = (l + (m_index + 1.0) / n) * self.df  # (N,)
        S = self.spectrum.one_sided_psd_hz(f, U)[:, comp]  # (N,)
        sep = self.positions[:, None, :] - self.positions[None, :, :]
        coh = self.coherence(f[:, None, None], U, sep)[..., comp]  # (N, n, n)
        H, lam_min = factorise_psd_matrix(coh)
        col = jnp.take(H, m_index, axis=-1)  # (N, n)
        return jnp.sqrt(2.0 * self.df * S)[:, None] * col, lam_min

    def min_coherence_eigenvalue(self, U) -> Float[Array, " 3"]:
        """Smallest eigenvalue of the coherence matrices over all simulated frequencies, per component
        (negative: the coherence model is not positive definite there and was clipped)."""
        out = []
        for c in range(3):
            lam = jax.lax.map(lambda m: self._column_amplitudes(U, m, c)[1].min(), jnp.arange(self.n_nodes))
            out.append(lam.min())
        return jnp.stack(out)

    # --- sampling --------------------------------------------------------------------------------
    def _component(self, key, U, comp: int | Int[Array, ""]):
        n, N, M = self.n_nodes, self.n_frequencies, self.n_fft
        dtype = self.positions.dtype
        phases = jax.random.uniform(key, (n, N), dtype=dtype, maxval=2 * jnp.pi)
        p = jnp.arange(self.n_samples)
        p_mod = p % M
        cdtype = jnp.result_type(dtype, jnp.complex64)

        def one_m(acc, m):
            amp, _ = self._column_amplitudes(U, m, comp)  # (N, n)
            c = amp.T.astype(cdtype) * jnp.exp(1j * phases[m])[None, :]  # (n_j, N)
            g = jnp.fft.ifft(c, n=M, axis=-1) * M  # (n_j, M): Σ_l c_l e^{2πi l p/M}
            shift = jnp.exp(2j * jnp.pi * (m + 1.0) * p.astype(dtype) / (n * M))
            acc = acc + jnp.real(g[:, p_mod] * shift[None, :]).T
            return acc, None

        acc0 = jnp.zeros((self.n_samples, n), dtype)
        acc, _ = jax.lax.scan(one_m, acc0, jnp.arange(n))
        return acc

    def sample_array(self, key: PRNGKeyArray, U) -> Float[Array, "3 samples nodes"]:
        """One realisation: (3, n_samples, n_nodes) fluctuations (u, v, w) in m/s at t = k·dt."""
        U = jnp.asarray(U, dtype=self.positions.dtype)
        keys = jax.random.split(key, 3)
        active = [c for c, name in enumerate(COMPONENTS) if name in self.components]
        # Components are generated one after another (lax.map, a sequential loop), never as independent
        # branches: XLA:CPU may run independent branches on its two-thread intra-op pool, and a batched
        # eigen-solver (or FFT) that then fans out into the same, fully occupied pool deadlocks.
        fields = jax.lax.map(lambda kc: self._component(kc[0], U, kc[1]),
                             (keys[jnp.array(active)], jnp.array(active)))
        out = jnp.zeros((3, self.n_samples, self.n_nodes), self.positions.dtype)
        return out.at[jnp.array(active)].set(fields)

    def sample(self, key: PRNGKeyArray, U) -> TimeSeriesWind:
        """One realisation as a :class:`TimeSeriesWind` (mean speed U, arrays (n_samples, n_nodes))."""
        uvw = self.sample_array(key, U)
        return TimeSeriesWind(U, self.dt, u=uvw[0], v=uvw[1], w=uvw[2])

    def discrete_variance(self, U) -> Float[Array, "3 nodes"]:
        """Exact temporal variance of every realisation over one full period (m²/s²), (3, n_nodes):
        ``Σ_m Σ_l Δf H_jm(f_ml)²`` — the discretised target ∫_0^{f_max} S df (invariant used in tests)."""
        out = []
        for c in range(3):
            def body(acc, m, c=c):
                amp, _ = self._column_amplitudes(U, m, c)
                return acc + 0.5 * jnp.sum(amp**2, axis=0), None

            acc, _ = jax.lax.scan(body, jnp.zeros(self.n_nodes, self.positions.dtype), jnp.arange(self.n_nodes))
            out.append(acc)
        return jnp.stack(out)
