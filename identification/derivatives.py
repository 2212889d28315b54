"""Transfer-function extraction from forced-motion and gust records (wind-tunnel post-processing).

Two steps, the standard procedure before any model fit:

1. **Harmonic fit** of every channel of a record (:func:`harmonic_fit`): ordinary least squares of

       x(t) = x̄ + Σ_k [a_k cos(ω_k t) + b_k sin(ω_k t)],      X_k = a_k − i b_k,

   so that the harmonic at ``ω_k`` is ``Re(X_k e^{iω_k t})``.  Over an integer number of periods of
   every excited frequency this is the DFT at exact bins; on any other window it is still unbiased
   (the regressors are exact).  Standard deviations of ``Re X_k``/``Im X_k`` come from the residual
   variance, ``s² (AᵀA)⁻¹`` (:func:`identification.fit.least_squares_covariance`).

2. **Transfer estimation** per reduced frequency ``K = Bω/U``: all harmonics (over all records) at the
   same ``K`` give complex equations ``F̂_i = Σ_j H_ij Q̂_j`` that are solved, force row by force row, by
   weighted linear least squares (weights 1/σ of the force amplitudes, so the covariance of ``H`` is the
   propagated ``(AᵀWA)⁻¹``; the motion/gust amplitudes are taken as exact).  Three records whose motion
   amplitude vectors at that ``K`` are independent (e.g. one y-, one z-, one θ-test, or multi-DOF runs
   with different amplitude/phase combinations) determine all 18 flutter derivatives.

Normalisation (:mod:`jaxaero.aero.rational`, :mod:`jaxaero.conventions`): with ``q̂ = (y/B, z/B, θ)`` and
``F̂ = (D/(½ρU²B), L/(½ρU²B), M/(½ρU²B²))``, harmonic motion gives ``F̂ = Q(iK) q̂`` with
``Q(iK) = K² (S_FD + i D_FD)`` in the scanlan-up convention (:func:`jaxaero.aero.rational.fd_to_matrices`).
The FDs are then converted exactly to the requested convention (``"scanlan-up"``, ``"simiu-scanlan"``,
``"zasso"``).  Gust records (deck fixed) give the gust transfer ``G_ic = F_i/ŵ_c`` (physical units,
N/m per m/s, rows D, L, M, columns u, v, w) and, given the quasi-steady buffeting matrix ``B_w``
(:func:`jaxaero.forces.base.linearise`), the complex admittance ``χ_ic = G_ic / B_w,ic`` of
:mod:`jaxaero.buffeting` (``F_b = (B_w ∘ χ) ŵ``); entries with ``B_w,ic = 0`` are NaN.

DOFs not excited at some ``K`` (all their amplitudes below ``rtol_excited`` × the largest) leave the
corresponding FDs undetermined: they are returned as NaN (value and standard deviation).

Everything here runs on concrete arrays (host-side post-processing); inputs are validated with
``ValueError`` messages naming the field and the offending value.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Complex, Float

from identification.fit import least_squares_covariance
from jaxaero._validate import check_finite, check_positive
from jaxaero.aero.rational import matrices_to_fd
from jaxaero.conventions import K_to_vstar, check_convention, from_canonical, reduced_frequency

__all__ = [
    "ExtractedAdmittances",
    "ExtractedFlutterDerivatives",
    "ForcedMotionRecord",
    "GustRecord",
    "HarmonicFit",
    "extract_admittances",
    "extract_flutter_derivatives",
    "harmonic_fit",
]


# ---------------------------------------------------------------------------------------------
# Validation helpers
# ---------------------------------------------------------------------------------------------


def _as_np(name: str, x, ndim: int | None = None, last: int | None = None) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if ndim is not None and arr.ndim != ndim:
        raise ValueError(f"{name} must be {ndim}-D; got shape {arr.shape}")
    if last is not None and arr.shape[-1] != last:
        raise ValueError(f"{name} must have a trailing dimension {last}; got shape {arr.shape}")
    return check_finite(name, arr)


def _positive_scalar(name: str, x) -> float:
    return float(check_positive(name, float(np.asarray(x))))


def _check_time(t: np.ndarray, rtol: float = 1e-6) -> float:
    if t.shape[0] < 4:
        raise ValueError(f"t needs at least 4 samples; got {t.shape[0]}")
    dt = np.diff(t)
    dt0 = (t[-1] - t[0]) / (t.shape[0] - 1)
    if not dt0 > 0:
        raise ValueError(f"t must increase; t[0] = {t[0]!r}, t[-1] = {t[-1]!r}")
    dev = np.abs(dt - dt0)
    i = int(np.argmax(dev))
    if dev[i] > rtol * dt0:
        raise ValueError(
            f"t must be uniformly sampled: step t[{i + 1}] - t[{i}] = {dt[i]!r} differs from the mean "
            f"step {dt0!r} by more than {rtol:g} relative"
        )
    return dt0


def _check_frequencies(f: np.ndarray, duration: float, dt: float, min_cycles: float) -> None:
    if f.ndim != 1 or f.shape[0] < 1:
        raise ValueError(f"frequency_hz must be a non-empty 1-D array; got shape {f.shape}")
    check_positive("frequency_hz", f)
    nyq = 0.5 / dt
    if f.max() >= nyq:
        i = int(np.argmax(f))
        raise ValueError(f"frequency_hz[{i}] = {f[i]!r} Hz is at or above the Nyquist frequency {nyq!r} Hz")
    i = int(np.argmin(f))
    if f[i] * duration < min_cycles:
        raise ValueError(
            f"record too short for frequency_hz[{i}] = {f[i]!r} Hz: duration {duration!r} s holds "
            f"{f[i] * duration:.3g} cycles, need at least {min_cycles:g}"
        )
    if f.shape[0] > 1:
        fs = np.sort(f)
        gap = np.diff(fs)
        j = int(np.argmin(gap))
        if gap[j] * duration < 1.0:
            raise ValueError(
                f"frequency_hz: {fs[j]!r} and {fs[j + 1]!r} Hz are not resolved by a {duration!r} s record "
                f"(separation × duration = {gap[j] * duration:.3g} < 1)"
            )


# ---------------------------------------------------------------------------------------------
# Step 1: harmonic least-squares fit
# ---------------------------------------------------------------------------------------------


class HarmonicFit(eqx.Module):
    """Result of :func:`harmonic_fit` for a record with ``n_ch`` channels and ``nf`` frequencies.

    Fields: ``frequency_hz`` (nf,); ``amplitude`` (nf, n_ch) complex ``X_k`` (harmonic
    ``Re(X_k e^{iω_k t})``, time origin of the record's ``t``); ``std`` (nf, n_ch) complex whose real and
    imaginary parts are the standard deviations of ``Re X_k`` and ``Im X_k``; ``mean`` (n_ch,);
    ``residual_rms`` (n_ch,) RMS of the residual (noise plus unmodelled harmonics).
    """

    frequency_hz: Float[Array, " nf"]
    amplitude: Complex[Array, "nf ch"]
    std: Complex[Array, "nf ch"]
    mean: Float[Array, " ch"]
    residual_rms: Float[Array, " ch"]


def harmonic_fit(
    t, x, frequency_hz, *, t_start: float | None = None, min_cycles: float = 2.0
) -> HarmonicFit:
    """Least-squares fit of a mean plus harmonics at ``frequency_hz`` to each channel of ``x``.

    Args:
        t: (n,) uniformly spaced sample times (s).
        x: (n,) or (n, n_ch) samples.
        frequency_hz: (nf,) frequencies (Hz) of the harmonics (the excited frequencies), distinct and
            resolved by the record (separation × duration ≥ 1), below Nyquist.
        t_start: discard samples with ``t < t_start`` (start-up transient); default keep all.
        min_cycles: the (kept) record must hold at least this many cycles of the lowest frequency.

    Returns:
        :class:`HarmonicFit`.  Bad input (non-uniform or too short ``t``, NaN, frequencies above Nyquist
        or unresolved) raises ``ValueError``.
    """
    t = _as_np("t", t, ndim=1)
    x = _as_np("x", x)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] != t.shape[0]:
        raise ValueError(f"x must have shape (n,) or (n, n_ch) with n = len(t) = {t.shape[0]}; got {x.shape}")
    if t_start is not None:
        keep = t >= float(t_start)
        t, x = t[keep], x[keep]
        if t.shape[0] < 4:
            raise ValueError(f"t_start = {t_start!r} leaves {t.shape[0]} samples; need at least 4")
    dt = _check_time(t)
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    duration = t[-1] - t[0] + dt
    _check_frequencies(f, duration, dt, min_cycles)
    nf = f.shape[0]
    if t.shape[0] <= 2 * nf + 1:
        raise ValueError(f"t: {t.shape[0]} samples cannot fit {2 * nf + 1} harmonic coefficients")

    tt = t - t[0]  # conditioned regressors; phases are shifted back to the record's origin below
    w = 2 * math.pi * f
    A = np.concatenate([np.ones((t.shape[0], 1)), np.cos(np.outer(tt, w)), np.sin(np.outer(tt, w))], axis=1)
    Aj = jnp.asarray(A)
    coef, *_ = np.linalg.lstsq(A, x, rcond=None)  # (2nf+1, ch)
    stds = []
    for c in range(x.shape[1]):
        xc = jnp.asarray(x[:, c])
        sd, _ = least_squares_covariance(lambda p, A=Aj, xc=xc: A @ p - xc, jnp.asarray(coef[:, c]))
        stds.append(np.asarray(sd))
    sd = np.stack(stds, axis=1)
    resid = x - A @ coef
    a, b = coef[1 : nf + 1], coef[nf + 1 :]
    X = a - 1j * b
    # shift the phase reference from t[0] to t = 0: Re(X e^{iω(t - t0)}) = Re(X e^{-iω t0} e^{iωt})
    rot = np.exp(-1j * w * t[0])[:, None]
    X = X * rot
    # std of Re/Im after a rotation: a, b are (nearly) uncorrelated with (nearly) equal variances,
    # so the rotation maps the pair's standard deviations to sqrt((s_a² c² + s_b² s²)) etc.
    sa, sb = sd[1 : nf + 1], sd[nf + 1 :]
    c2, s2 = np.real(rot) ** 2, np.imag(rot) ** 2
    std = np.sqrt(sa**2 * c2 + sb**2 * s2) + 1j * np.sqrt(sa**2 * s2 + sb**2 * c2)
    return HarmonicFit(
        jnp.asarray(f),
        jnp.asarray(X),
        jnp.asarray(std),
        jnp.asarray(coef[0]),
        jnp.asarray(np.sqrt(np.mean(resid**2, 0))),
    )


# ---------------------------------------------------------------------------------------------
# Records
# ---------------------------------------------------------------------------------------------


class ForcedMotionRecord(eqx.Module):
    """A forced-motion record: ``t`` (n,) s, ``q`` (n, 3) motion (y [m], z [m] up, θ [rad] nose-up),
    ``forces`` (n, 3) section forces (D, L, M) per unit length, mean speed ``U`` (m/s) and the excited
    ``frequency_hz`` (nf,) of the motion.  E.g. from :func:`jaxaero.simulate.simulate_forced`
    (:meth:`from_forced_result`) or from a wind-tunnel test."""

    t: Float[Array, " n"]
    q: Float[Array, "n 3"]
    forces: Float[Array, "n 3"]
    U: float
    frequency_hz: Float[Array, " nf"]

    def __init__(self, t, q, forces, U, frequency_hz):
        self.t = _as_np("t", t, ndim=1)
        self.q = _as_np("q", q, ndim=2, last=3)
        self.forces = _as_np("forces", forces, ndim=2, last=3)
        self.U = _positive_scalar("U", U)
        self.frequency_hz = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
        for name in ("q", "forces"):
            if getattr(self, name).shape[0] != self.t.shape[0]:
                raise ValueError(
                    f"{name} has {getattr(self, name).shape[0]} samples but t has {self.t.shape[0]}"
                )

    @classmethod
    def from_forced_result(cls, result, U, frequency_hz) -> ForcedMotionRecord:
        """Wrap a :class:`jaxaero.simulate.ForcedMotionResult`."""
        return cls(result.t, result.q, result.forces, U, frequency_hz)


class GustRecord(eqx.Module):
    """A gust record on a fixed deck: ``t`` (n,) s, ``wind`` (n, 3) fluctuations (u, v, w) in m/s,
    ``forces`` (n, 3) (D, L, M) per unit length, mean speed ``U`` (m/s), excited ``frequency_hz`` (nf,)."""

    t: Float[Array, " n"]
    wind: Float[Array, "n 3"]
    forces: Float[Array, "n 3"]
    U: float
    frequency_hz: Float[Array, " nf"]

    def __init__(self, t, wind, forces, U, frequency_hz):
        self.t = _as_np("t", t, ndim=1)
        self.wind = _as_np("wind", wind, ndim=2, last=3)
        self.forces = _as_np("forces", forces, ndim=2, last=3)
        self.U = _positive_scalar("U", U)
        self.frequency_hz = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
        for name in ("wind", "forces"):
            if getattr(self, name).shape[0] != self.t.shape[0]:
                raise ValueError(
                    f"{name} has {getattr(self, name).shape[0]} samples but t has {self.t.shape[0]}"
                )


# ---------------------------------------------------------------------------------------------
# Step 2: transfer estimation per reduced frequency
# ---------------------------------------------------------------------------------------------


def _group_by_K(Ks: np.ndarray, rtol: float) -> list[np.ndarray]:
    order = np.argsort(Ks)
    groups, cur = [], [order[0]]
    for i in order[1:]:
        if abs(Ks[i] - Ks[cur[0]]) <= rtol * Ks[cur[0]]:
            cur.append(i)
        else:
            groups.append(np.array(cur))
            cur = [i]
    groups.append(np.array(cur))
    return groups


def _solve_transfer(Qin: np.ndarray, Fout: np.ndarray, Fstd: np.ndarray, rtol_excited: float, what: str, K: float):
    """Weighted complex LSQ of ``F[r, i] = Σ_j H[i, j] Q[r, j]`` over harmonics r.

    Returns (H (n_out, n_in) complex, H_std (n_out, n_in) complex (std of Re, Im)); columns of
    unexcited inputs are NaN.
    """
    n_out, n_in = Fout.shape[1], Qin.shape[1]
    scale = np.max(np.abs(Qin))
    excited = np.max(np.abs(Qin), axis=0) > rtol_excited * scale
    cols = np.flatnonzero(excited)
    m = cols.shape[0]
    Qe = Qin[:, cols]
    # real form: unknowns (Re h, Im h) of one output row
    A = np.concatenate(
        [np.concatenate([Qe.real, -Qe.imag], 1), np.concatenate([Qe.imag, Qe.real], 1)], 0
    )  # (2R, 2m)
    if np.linalg.matrix_rank(A, tol=1e-10 * np.linalg.norm(A)) < 2 * m:
        raise ValueError(
            f"{what} at K = {K!r}: the {Qin.shape[0]} harmonics do not determine the transfer of the "
            f"{m} excited inputs (amplitude vectors linearly dependent); add independent records"
        )
    H = np.full((n_out, n_in), np.nan + 1j * np.nan)
    Hs = np.full((n_out, n_in), np.nan + 1j * np.nan)
    for i in range(n_out):
        sig = np.concatenate([Fstd[:, i].real, Fstd[:, i].imag])
        sig = np.where(sig > 0, sig, np.max(sig) if np.max(sig) > 0 else 1.0)
        wgt = 1.0 / sig
        b = np.concatenate([Fout[:, i].real, Fout[:, i].imag])
        Aw = A * wgt[:, None]
        x, *_ = np.linalg.lstsq(Aw, b * wgt, rcond=None)
        cov = np.linalg.pinv(Aw.T @ Aw)
        s = np.sqrt(np.maximum(np.diag(cov), 0.0))
        H[i, cols] = x[:m] + 1j * x[m:]
        Hs[i, cols] = s[:m] + 1j * s[m:]
    return H, Hs


class ExtractedFlutterDerivatives(eqx.Module):
    """Flutter derivatives extracted at the excited reduced frequencies.

    Fields: ``K`` (nK,) increasing reduced frequencies ``Bω/U``; ``values`` (nK, 3, 6) FDs in
    ``convention`` (rows D, L, M; NaN where a DOF was not excited); ``std`` (nK, 3, 6) their standard
    deviations (propagated from the force-amplitude uncertainty); ``transfer`` (nK, 3, 3) complex
    normalised transfer ``Q(iK)`` (rows D̂, L̂, M̂; columns y/B, z/B, θ) and ``transfer_std`` (std of Re,
    Im as a complex number); ``n_harmonics`` (nK,) number of record harmonics used at each K.
    """

    K: Float[Array, " nK"]
    values: Float[Array, "nK 3 6"]
    std: Float[Array, "nK 3 6"]
    transfer: Complex[Array, "nK 3 3"]
    transfer_std: Complex[Array, "nK 3 3"]
    n_harmonics: np.ndarray
    convention: str = eqx.field(static=True)

    @property
    def vstar(self):
        """Zasso reduced velocity ``V* = 2π/K``."""
        return K_to_vstar(self.K)


def _fit_records(records, channels, B, t_start, min_cycles):
    Ks, inp, out, out_std, Us = [], [], [], [], []
    for r, rec in enumerate(records):
        x = np.concatenate([np.asarray(getattr(rec, channels)), np.asarray(rec.forces)], axis=1)
        try:
            hf = harmonic_fit(rec.t, x, rec.frequency_hz, t_start=t_start, min_cycles=min_cycles)
        except ValueError as e:
            raise ValueError(f"records[{r}]: {e}") from None
        X, S = np.asarray(hf.amplitude), np.asarray(hf.std)
        for k, fk in enumerate(np.asarray(hf.frequency_hz)):
            Ks.append(float(reduced_frequency(2 * math.pi * fk, rec.U, B)))
            inp.append(X[k, :3])
            out.append(X[k, 3:])
            out_std.append(S[k, 3:])
            Us.append(rec.U)
    return np.array(Ks), np.array(inp), np.array(out), np.array(out_std), np.array(Us)


def extract_flutter_derivatives(
    records: Sequence[ForcedMotionRecord],
    *,
    B: float,
    rho: float,
    convention: str = "scanlan-up",
    t_start: float | None = None,
    min_cycles: float = 2.0,
    rtol_K: float = 1e-6,
    rtol_excited: float = 1e-8,
) -> ExtractedFlutterDerivatives:
    """The 18 flutter derivatives at every excited reduced frequency, with standard deviations.

    Args:
        records: forced-motion records (single- or multi-frequency, any DOFs, any mean speeds).  Harmonics
            of all records with the same ``K = B·2πf/U`` (relative tolerance ``rtol_K``) are pooled.
        B: deck chord (m); rho: air density (kg/m³).
        convention: output convention (``"scanlan-up"``, ``"simiu-scanlan"``, ``"zasso"``).
        t_start: discard samples before this time in every record (start-up transient).
        min_cycles: minimum number of cycles of each record's lowest frequency.
        rtol_excited: a DOF is "excited" at a K if its largest amplitude exceeds this fraction of the
            largest motion amplitude there; FDs of unexcited DOFs are NaN.

    Returns:
        :class:`ExtractedFlutterDerivatives` (sorted by K).
    """
    check_convention(convention)
    B = _positive_scalar("B", B)
    rho = _positive_scalar("rho", rho)
    if len(records) == 0:
        raise ValueError("records must hold at least one ForcedMotionRecord; got none")
    for r, rec in enumerate(records):
        if not isinstance(rec, ForcedMotionRecord):
            raise ValueError(f"records[{r}] must be a ForcedMotionRecord, got {type(rec).__name__}")  # noqa: TRY004
    Ks, Q, F, Fs, Us = _fit_records(records, "q", B, t_start, min_cycles)
    # normalise: q̂ = (y/B, z/B, θ), F̂ = (D, L)/(½ρU²B), M/(½ρU²B²)
    Q = Q / np.array([B, B, 1.0])
    norm = (0.5 * rho * Us**2 * B)[:, None] * np.array([1.0, 1.0, B])
    F, Fs = F / norm, Fs / norm
    Kout, vals, stds, Ts, Tss, nh = [], [], [], [], [], []
    for g in _group_by_K(Ks, rtol_K):
        K = float(np.mean(Ks[g]))
        H, Hs = _solve_transfer(Q[g], F[g], Fs[g], rtol_excited, "flutter derivatives", K)
        fd = np.asarray(matrices_to_fd(H.real / K**2, H.imag / K**2))
        fd_s = np.asarray(matrices_to_fd(Hs.real / K**2, Hs.imag / K**2))
        Kout.append(K)
        vals.append(fd)
        stds.append(fd_s)
        Ts.append(H)
        Tss.append(Hs)
        nh.append(len(g))
    Kout = np.array(Kout)
    vals, stds = np.array(vals), np.array(stds)
    # the conversion is, at fixed K, a signed permutation with K-dependent scales: it maps
    # standard deviations through its absolute value
    vals_c = np.asarray(from_canonical(jnp.asarray(vals), jnp.asarray(Kout), convention))
    stds_c = np.abs(np.asarray(from_canonical(jnp.asarray(stds), jnp.asarray(Kout), convention)))
    return ExtractedFlutterDerivatives(
        jnp.asarray(Kout), jnp.asarray(vals_c), jnp.asarray(stds_c), jnp.asarray(np.array(Ts)),
        jnp.asarray(np.array(Tss)), np.array(nh), convention,
    )


class ExtractedAdmittances(eqx.Module):
    """Gust transfers and complex admittances at the excited reduced frequencies.

    Fields: ``K`` (nK,); ``gust_transfer`` (nK, 3, 3) complex ``G_ic = F_i/ŵ_c`` (N/m per m/s; N·m/m per
    m/s for M; rows D, L, M, columns u, v, w; NaN for unexcited components) at the mean speed ``U`` of the
    records (all records in a K group must share U for ``G`` to be meaningful; χ is normalised per
    record); ``gust_transfer_std``; ``admittance`` (nK, 3, 3) complex ``χ = G/B_w`` (NaN where no
    ``buffeting_matrix`` was given or ``B_w,ic = 0``) and ``admittance_std``.
    """

    K: Float[Array, " nK"]
    gust_transfer: Complex[Array, "nK 3 3"]
    gust_transfer_std: Complex[Array, "nK 3 3"]
    admittance: Complex[Array, "nK 3 3"]
    admittance_std: Complex[Array, "nK 3 3"]
    n_harmonics: np.ndarray


def extract_admittances(
    records: Sequence[GustRecord],
    *,
    B: float,
    buffeting_matrix=None,
    t_start: float | None = None,
    min_cycles: float = 2.0,
    rtol_K: float = 1e-6,
    rtol_excited: float = 1e-8,
) -> ExtractedAdmittances:
    """Gust transfer ``G`` and complex admittance ``χ`` (``F = (B_w ∘ χ) ŵ``) at each excited K.

    Args:
        records: gust records on a fixed deck; harmonics with equal ``K = B·2πf/U`` are pooled.
        B: deck chord (m), for ``K``.
        buffeting_matrix: quasi-steady ``B_w`` (3, 3) (rows D, L, M, columns u, v, w) at the records'
            mean speed (e.g. ``linearise(model, U).buffeting``), or a callable ``U -> B_w`` when the
            records have different speeds; ``None`` returns the gust transfer only.
        t_start, min_cycles, rtol_K, rtol_excited: as in :func:`extract_flutter_derivatives`.
    """
    B = _positive_scalar("B", B)
    if len(records) == 0:
        raise ValueError("records must hold at least one GustRecord; got none")
    for r, rec in enumerate(records):
        if not isinstance(rec, GustRecord):
            raise ValueError(f"records[{r}] must be a GustRecord, got {type(rec).__name__}")  # noqa: TRY004
    Ks, W, F, Fs, Us = _fit_records(records, "wind", B, t_start, min_cycles)
    if buffeting_matrix is None:
        Bw = None
    else:
        getB = buffeting_matrix if callable(buffeting_matrix) else (lambda U: buffeting_matrix)
        Bw = np.array([_as_np("buffeting_matrix", getB(U)) for U in Us])
        if Bw.shape[1:] != (3, 3):
            raise ValueError(f"buffeting_matrix must have shape (3, 3); got {Bw.shape[1:]}")
    Kout, G, Gs, X, Xs, nh = [], [], [], [], [], []
    nan3 = np.full((3, 3), np.nan + 1j * np.nan)
    for g in _group_by_K(Ks, rtol_K):
        K = float(np.mean(Ks[g]))
        H, Hs = _solve_transfer(W[g], F[g], Fs[g], rtol_excited, "admittances", K)
        Kout.append(K)
        G.append(H)
        Gs.append(Hs)
        nh.append(len(g))
        if Bw is None:
            X.append(nan3)
            Xs.append(nan3)
        else:
            # normalise each record's equations by its own B_w: χ is speed-independent at fixed K
            Wn = W[g][:, None, :] * Bw[g]  # (R, out, comp): F_i = Σ_c χ_ic (B_w,ic ŵ_c)
            chi, chis = nan3.copy(), nan3.copy()
            for i in range(3):
                if not np.any(Wn[:, i, :]):
                    continue  # no quasi-steady coupling of this force to any excited component
                hi, hsi = _solve_transfer(
                    Wn[:, i, :], F[g][:, i : i + 1], Fs[g][:, i : i + 1], rtol_excited, "admittances", K
                )
                chi[i], chis[i] = hi[0], hsi[0]
            X.append(chi)
            Xs.append(chis)
    return ExtractedAdmittances(
        jnp.asarray(np.array(Kout)), jnp.asarray(np.array(G)), jnp.asarray(np.array(Gs)),
        jnp.asarray(np.array(X)), jnp.asarray(np.array(Xs)), np.array(nh),
    )
