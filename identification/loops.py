"""Identification of Diana's hysteresis model (D10 eq. 5 + rheological element) from measured loops.

Data
====
A set of loops (forced torsional motion or gust tests), each a uniformly sampled record of time t (s),
the instantaneous angle of attack ψ (rad) — or the motion and wind from which D10 eq. 4 gives ψ — and
one or more force coefficients C_D, C_L, C_M in relative-wind axes (forces over ½ρU_T²B, moment over
½ρU_T²B², as :class:`jaxaero.forces.hysteresis.DianaHysteresis` defines them), the mean speed U (m/s)
and the reduced velocity V* = U/(fB).  :func:`prepare_loops` turns records into a padded batch
:class:`LoopSet`: it computes ψ̇* = ψ̇B/U (spectral derivative when ``periodic=True``, the record then
being a whole number of cycles; second-order finite differences otherwise) and the element's memory
ψ_peak by the force model's own update rule (ψ_peak ← ψ where ψ̇ ≥ 0, held while ψ̇ < 0; for periodic
records started from the wrapped cycle).  Bad input is a ``ValueError`` naming the loop and field:
non-finite values, mismatched lengths, non-uniform time, fewer samples than parameters, a record that
is not periodic when a periodic fit is asked.

CSV format (:func:`read_loops_csv`): comma separated, ``#`` comment lines, header with columns

    loop, t, U, vstar, psi_deg | theta_deg [, z, y, w, u], CD | CL | CM (at least one)

``loop`` is an integer label (rows of one loop contiguous), ``t`` in s, ``U`` in m/s (constant per
loop), ``vstar`` V* (constant per loop), ``psi_deg`` ψ in degrees; instead of ``psi_deg`` the motion
``theta_deg`` (absolute deck angle incl. the mean, degrees), ``z``, ``y`` (m) and the fluctuations ``w``,
``u`` (m/s) may be given and ψ = θ + atan((b*θ̇ − ż + w)/(U + u − ẏ)) is formed with b* = B/2 (D10
eq. 4), the rates by the same differentiation as ψ̇.  ``tests/data/loops_example.csv`` is an example.

Fit
===
Residual r_{l,k,j} = √(w_l/n_l) (C_model − C_meas)/σ_j over loops l, samples k, coefficients j, with
loop weights w_l (D10: more weight at low V*, :func:`vstar_weights`) and coefficient scales σ_j (default:
the standard deviation of each measured coefficient).  The polynomial part is linear in β, so
:func:`closed_form` gives the weighted least-squares β (``numpy.linalg.lstsq``), also for a fixed
threshold (then c_j is linear too).  :func:`fit_loops` profiles ψ_threshold on a grid by that closed form
(the initial guess), then runs the shared loop :func:`identification.fit.minimise` (Adam, then L-BFGS)
on all parameters — β, c_j and ψ_threshold of the smooth element — with the residual vmapped over
loops, in a preconditioned parametrisation (regressors scaled to unit RMS, ψ_threshold in units of the
gate width).  Uncertainty: Gauss–Newton s²(JᵀJ)⁻¹ (:func:`identification.fit.least_squares_covariance`),
exact for weights ∝ 1/σ²; per-loop fit quality: RMS residual and R² per coefficient.
"""

from __future__ import annotations

import math
from typing import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
from jaxtyping import Array, Float

from jaxaero._repr import result_repr
from jaxaero._tables import read_csv_columns
from jaxaero.aero.static import AbstractStaticCoefficients
from jaxaero.forces.hysteresis import N_BETA, DianaHysteresis, element_gate, polynomial_basis

from .fit import least_squares_covariance, minimise

__all__ = [
    "LoopRecord",
    "LoopSet",
    "LoopFitResult",
    "prepare_loops",
    "read_loops_csv",
    "write_loops_csv",
    "vstar_weights",
    "closed_form",
    "fit_loops",
    "predict",
    "COMPONENTS",
]

COMPONENTS = ("D", "L", "M")
_CSV_COEF = {"D": "CD", "L": "CL", "M": "CM"}


class LoopRecord(eqx.Module):
    """One measured loop before preparation: ``t`` (n,) s uniform; ``psi`` (n,) rad; ``C`` (n, k)
    coefficients for ``components``; ``U`` (m/s); ``vstar``; optional ``rate`` (n,) ψ̇* if known."""

    t: np.ndarray
    psi: np.ndarray
    C: np.ndarray
    U: float
    vstar: float
    rate: np.ndarray | None = None


class LoopSet(eqx.Module):
    """Prepared, padded batch of L loops of up to n samples for k coefficients ``components``.

    Fields: ``psi``, ``rate`` (ψ̇*), ``peak`` (ψ_peak memory), ``mask`` (1 valid / 0 padding) (L, n);
    ``C`` (L, n, k); ``weight`` (L,); ``vstar``, ``U``, ``n`` (valid samples) (L,); ``components``.
    """

    psi: Float[Array, "L n"]
    rate: Float[Array, "L n"]
    peak: Float[Array, "L n"]
    mask: Float[Array, "L n"]
    C: Float[Array, "L n k"]
    weight: Float[Array, " L"]
    vstar: Float[Array, " L"]
    U: Float[Array, " L"]
    n: Float[Array, " L"]
    components: tuple = eqx.field(static=True)

    @property
    def n_loops(self) -> int:
        return self.psi.shape[0]


def vstar_weights(vstar, power: float = 1.0):
    """Loop weights decreasing with V* (D10 §4.2: higher weight at low V*): (min V*/V*)^power."""
    v = np.asarray(vstar, dtype=float)
    if v.ndim != 1 or not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise ValueError(f"vstar_weights: vstar must be a 1-D array of finite values > 0, got {v!r}")
    return (v.min() / v) ** power


def _derivative(t, x, periodic):
    n = x.shape[0]
    dt = t[1] - t[0]
    if periodic:
        k = np.fft.rfftfreq(n, d=dt) * 2 * np.pi
        X = np.fft.rfft(x, axis=0)
        if n % 2 == 0:
            X[-1] = 0.0
        return np.fft.irfft(1j * k[:, None] * X if x.ndim == 2 else 1j * k * X, n=n, axis=0)
    return np.gradient(x, dt, edge_order=2, axis=0)


def _memory(psi, rate, periodic):
    """ψ_peak by the force model's update rule; periodic records start from the wrapped cycle."""
    n = psi.shape[0]
    peak = np.empty(n)
    m = psi[0]
    if periodic:
        for k in range(n):  # one pass to set the memory at the start of the cycle
            if rate[k] >= 0:
                m = psi[k]
    for k in range(n):
        if rate[k] >= 0:
            m = psi[k]
        peak[k] = m
    return peak


def _check_record(i, rec, periodic, n_comp):
    where = f"loop {i}: "
    t = np.asarray(rec.t, dtype=float)
    psi = np.asarray(rec.psi, dtype=float)
    C = np.asarray(rec.C, dtype=float)
    if C.ndim == 1:
        C = C[:, None]
    for name, a in (("t", t), ("psi", psi), ("C", C)):
        bad = ~np.isfinite(a)
        if bad.any():
            idx = tuple(int(j) for j in np.argwhere(bad)[0])
            raise ValueError(f"{where}{name}: non-finite value {a[idx]!r} at index {idx}")
    if t.ndim != 1 or t.shape[0] < 4:
        raise ValueError(f"{where}t: need a 1-D record of at least 4 samples, got shape {t.shape}")
    n = t.shape[0]
    if psi.shape != (n,):
        raise ValueError(f"{where}psi: length {psi.shape} does not match t ({n} samples)")
    if C.shape != (n, n_comp):
        raise ValueError(f"{where}C: shape {C.shape} does not match t and the components (expected {(n, n_comp)})")
    d = np.diff(t)
    if np.any(d <= 0) or np.max(np.abs(d - d.mean())) > 1e-6 * d.mean():
        raise ValueError(f"{where}t: samples must be uniform and increasing (steps from {d.min()!r} to {d.max()!r})")
    for name in ("U", "vstar"):
        v = float(getattr(rec, name))
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{where}{name} must be a finite value > 0, got {v!r}")
    if periodic:
        step = np.max(np.abs(np.diff(psi)))
        jump = abs(psi[0] - psi[-1])
        if jump > 2.0 * step + 1e-12 * (1 + np.max(np.abs(psi))):
            raise ValueError(
                f"{where}psi is not periodic over the record (wrap-around jump {jump!r} rad vs largest sample "
                f"step {step!r} rad): give whole cycles or use periodic=False"
            )
    rate = None
    if rec.rate is not None:
        rate = np.asarray(rec.rate, dtype=float)
        if rate.shape != (n,) or not np.all(np.isfinite(rate)):
            raise ValueError(f"{where}rate: must be finite with length {n}, got shape {rate.shape}")
    return t, psi, C, rate


def prepare_loops(
    records: Sequence,
    *,
    B: float,
    components: Sequence[str] = COMPONENTS,
    periodic: bool = True,
    weights=None,
) -> LoopSet:
    """Validate and batch loop records (:class:`LoopRecord`, or :class:`jaxaero.experiments.Loop` whose C
    columns are picked by ``components``) into a :class:`LoopSet` (see the module docstring).

    ``weights``: (L,) loop weights (default 1); ``periodic``: records are whole cycles (spectral ψ̇,
    wrapped memory) — checked.  ψ̇* = ψ̇B/U is computed from ψ unless the record gives ``rate``."""
    components = tuple(components)
    for c in components:
        if c not in COMPONENTS:
            raise ValueError(f"components: unknown coefficient {c!r}; choose from {COMPONENTS}")
    if len(set(components)) != len(components) or not components:
        raise ValueError(f"components: need distinct entries from {COMPONENTS}, got {components!r}")
    if not (float(B) > 0):
        raise ValueError(f"B must be > 0, got {B!r}")
    if len(records) == 0:
        raise ValueError("records: need at least one loop")
    cols = [COMPONENTS.index(c) for c in components]
    prepared = []
    for i, rec in enumerate(records):
        if not isinstance(rec, LoopRecord):  # a jaxaero.experiments.Loop
            rec = LoopRecord(np.asarray(rec.t), np.asarray(rec.psi), np.asarray(rec.C)[:, cols],
                             float(rec.U), float(rec.vstar))
        t, psi, C, rate = _check_record(i, rec, periodic, len(components))
        if rate is None:
            rate = _derivative(t, psi, periodic) * float(B) / float(rec.U)
        peak = _memory(psi, rate, periodic)
        prepared.append((psi, rate, peak, C, float(rec.U), float(rec.vstar)))
    L = len(prepared)
    n_max = max(p[0].shape[0] for p in prepared)
    k = len(components)
    arr = {name: np.zeros((L, n_max)) for name in ("psi", "rate", "peak", "mask")}
    Cs = np.zeros((L, n_max, k))
    for i, (psi, rate, peak, C, _, _) in enumerate(prepared):
        n = psi.shape[0]
        arr["psi"][i, :n], arr["rate"][i, :n], arr["peak"][i, :n] = psi, rate, peak
        arr["mask"][i, :n] = 1.0
        Cs[i, :n] = C
        # padding repeats the last valid sample (finite, masked out)
        for name, src in (("psi", psi), ("rate", rate), ("peak", peak)):
            arr[name][i, n:] = src[-1]
        Cs[i, n:] = C[-1]
    w = np.ones(L) if weights is None else np.asarray(weights, dtype=float)
    if w.shape != (L,) or not np.all(np.isfinite(w)) or np.any(w < 0) or not np.any(w > 0):
        raise ValueError(f"weights: need {L} finite values >= 0 (not all zero), got {weights!r}")
    return LoopSet(
        jnp.asarray(arr["psi"]), jnp.asarray(arr["rate"]), jnp.asarray(arr["peak"]), jnp.asarray(arr["mask"]),
        jnp.asarray(Cs), jnp.asarray(w), jnp.asarray([p[5] for p in prepared]), jnp.asarray([p[4] for p in prepared]),
        jnp.asarray(arr["mask"].sum(axis=1)), components,
    )


# ----------------------------------------------------------------------------------------------------
# CSV
# ----------------------------------------------------------------------------------------------------


def read_loops_csv(path, *, B: float, periodic: bool = True, weights=None, b_star: float | None = None) -> LoopSet:
    """Read loops from a CSV file (format in the module docstring) and :func:`prepare_loops` them."""
    coef_cols = ["CD", "CL", "CM"]
    data = read_csv_columns(
        path, required=["loop", "t", "U", "vstar"],
        optional=["psi_deg", "theta_deg", "z", "y", "w", "u", *coef_cols],
    )
    name = str(path)
    present = [c for c in coef_cols if c in data]
    if not present:
        raise ValueError(f"{name}: need at least one coefficient column among {coef_cols}")
    if ("psi_deg" in data) == ("theta_deg" in data):
        raise ValueError(f"{name}: give exactly one of the columns 'psi_deg' or 'theta_deg'")
    components = tuple(c[1] for c in present)
    b_star = float(B) / 2 if b_star is None else float(b_star)
    labels = data["loop"]
    records = []
    starts = np.flatnonzero(np.r_[True, labels[1:] != labels[:-1]])
    ends = np.r_[starts[1:], labels.shape[0]]
    seen = set()
    for s, e in zip(starts, ends):
        lab = labels[s]
        if lab in seen:
            raise ValueError(f"{name}: rows of loop {lab:g} are not contiguous")
        seen.add(lab)
        sl = slice(s, e)
        U = data["U"][sl]
        vs = data["vstar"][sl]
        for col, v in (("U", U), ("vstar", vs)):
            if np.ptp(v) > 1e-9 * abs(v[0]):
                raise ValueError(f"{name}: column {col!r} must be constant within loop {lab:g}")
        t = data["t"][sl]
        if "psi_deg" in data:
            psi = np.radians(data["psi_deg"][sl])
        else:
            if t.shape[0] < 4:
                raise ValueError(f"{name}: loop {lab:g} has fewer than 4 samples")
            th = np.radians(data["theta_deg"][sl])
            zero = np.zeros_like(th)
            z, y = data.get("z", zero)[sl] if "z" in data else zero, data["y"][sl] if "y" in data else zero
            w, u = data["w"][sl] if "w" in data else zero, data["u"][sl] if "u" in data else zero
            d = lambda x: _derivative(t, x, periodic)  # noqa: E731
            psi = th + np.arctan2(b_star * d(th) - d(z) + w, U[0] + u - d(y))
        C = np.stack([data[c][sl] for c in present], axis=-1)
        records.append(LoopRecord(t, psi, C, float(U[0]), float(vs[0])))
    return prepare_loops(records, B=B, components=components, periodic=periodic, weights=weights)


def write_loops_csv(path, loops, *, components: Sequence[str] = COMPONENTS, header: str = "") -> None:
    """Write :class:`jaxaero.experiments.Loop` (or :class:`LoopRecord` with all three C columns) records as a
    loops CSV (ψ form)."""
    cols = [COMPONENTS.index(c) for c in components]
    lines = [f"# {h}" for h in header.splitlines()] if header else []
    lines.append(",".join(["loop", "t", "U", "vstar", "psi_deg"] + [_CSV_COEF[c] for c in components]))
    for i, lp in enumerate(loops):
        t, psi, C = np.asarray(lp.t), np.degrees(np.asarray(lp.psi)), np.asarray(lp.C)
        for k in range(t.shape[0]):
            vals = [f"{i}", f"{t[k]:.10g}", f"{float(lp.U):.10g}", f"{float(lp.vstar):.10g}", f"{psi[k]:.12g}"]
            vals += [f"{C[k, c]:.12g}" for c in cols]
            lines.append(",".join(vals))
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("\n".join(lines) + "\n")


# ----------------------------------------------------------------------------------------------------
# Model evaluation on a LoopSet
# ----------------------------------------------------------------------------------------------------


def _static_part(static, data: LoopSet):
    cols = jnp.asarray([COMPONENTS.index(c) for c in data.components])
    return static(data.psi)[..., cols]  # (L, n, k)


def _element(data_psi_peak, rate, psi_threshold, sharpness, mode, psi_width, rate_width):
    latch = (data_psi_peak > psi_threshold).astype(rate.dtype)
    return element_gate(data_psi_peak, rate, latch, psi_threshold, sharpness, mode, psi_width, rate_width)


@eqx.filter_jit
def predict(model: DianaHysteresis, data: LoopSet):
    """Coefficients (L, n, k) predicted by ``model`` for the loops' ψ, ψ̇* and memory ψ_peak."""
    cols = jnp.asarray([COMPONENTS.index(c) for c in data.components])

    def one(psi, rate, peak):
        return model.coefficients(psi, rate, peak)[:, cols]

    return jax.vmap(one)(data.psi, data.rate, data.peak)


class _Problem(eqx.Module):
    """Everything the residual needs besides the parameters (data are arrays, settings static).

    Preconditioning: the optimiser works on p = R·(β_j, c_j) per coefficient, R the triangular factor
    of the weighted design matrix (polynomial regressors and the element regressor at the initial
    threshold), and on ψ_th in units of the gate width, so the linear part has an identity Hessian."""

    y: Array  # (L, n, k) C − C_static
    basis: Array  # (L, n, 7)
    rate: Array
    peak: Array
    sw: Array  # (L, n) √(w_l/n_l)·mask
    inv_sigma: Array  # (k,)
    Rinv: Array  # (m, m) inverse triangular factor, m = 7 (+1 with the element)
    psi_ref: Array
    sharpness: Array
    mode: str = eqx.field(static=True)
    psi_width: float = eqx.field(static=True)
    rate_width: float = eqx.field(static=True)
    fit_element: bool = eqx.field(static=True)

    def unscale(self, p):
        """Preconditioned parameters → physical {"beta": (k, 7)[, "c": (k,), "psi_th": ()]}."""
        coef = p["coef"] @ self.Rinv.T  # (k, m)
        out = {"beta": coef[:, :N_BETA]}
        if self.fit_element:
            out["c"] = coef[:, N_BETA]
            out["psi_th"] = self.psi_ref + self.psi_width * p["psi_th"]
        return out

    def residuals_physical(self, q):
        beta = q["beta"]

        def one(y, basis, rate, peak, sw):
            model = basis @ beta.T
            if self.fit_element:
                gh = _element(peak, rate, q["psi_th"], self.sharpness, self.mode, self.psi_width, self.rate_width)
                model = model + gh[:, None] * q["c"][None, :]
            return (model - y) * sw[:, None] * self.inv_sigma[None, :]

        return jax.vmap(one)(self.y, self.basis, self.rate, self.peak, self.sw)

    def residuals(self, p):
        return self.residuals_physical(self.unscale(p))


def _loss(p, problem: _Problem):
    r = problem.residuals(p)
    return 0.5 * jnp.sum(r**2)


class LoopFitResult(eqx.Module):
    """Outcome of :func:`fit_loops`.

    Fields: ``beta`` (3, 7) (rows of unfitted components are zero), ``element_damping`` (3,),
    ``psi_threshold`` (rad), their standard deviations ``beta_sd``, ``element_damping_sd``,
    ``psi_threshold_sd``; ``covariance`` of the flattened (scaled) parameters; ``beta_closed_form``
    (3, 7), the closed-form initial guess; ``loss``, ``converged``, ``n_steps``; per loop × coefficient
    ``rms`` residual and ``r2``; ``model`` the fitted :class:`DianaHysteresis`; ``components``.
    """

    beta: Array
    element_damping: Array
    psi_threshold: Array
    beta_sd: Array
    element_damping_sd: Array
    psi_threshold_sd: Array
    covariance: Array
    beta_closed_form: Array
    loss: Array
    converged: Array
    n_steps: Array
    rms: Array
    r2: Array
    model: DianaHysteresis
    components: tuple = eqx.field(static=True)

    __repr__ = result_repr(units={"psi_threshold": "rad", "psi_threshold_sd": "rad"},
                           skip=("covariance", "beta_closed_form", "model"))


def _design(data: LoopSet, static, psi_ref):
    y = np.asarray(data.C - _static_part(static, data))
    basis = np.asarray(polynomial_basis(data.psi - psi_ref, data.rate))
    sw = np.sqrt(np.asarray(data.weight)[:, None] / np.asarray(data.n)[:, None]) * np.asarray(data.mask)
    return y, basis, sw


def _count_check(data: LoopSet, n_params: int):
    n_valid = int(np.asarray(data.mask).sum())
    if n_valid <= n_params:
        raise ValueError(
            f"loops: {n_valid} samples per coefficient is not more than the {n_params} parameters to fit"
        )


def closed_form(
    data: LoopSet,
    static: AbstractStaticCoefficients,
    *,
    psi_ref,
    sigma=None,
    element=None,
):
    """Weighted least-squares β (k, 7) of the polynomial part (``numpy.linalg.lstsq``, per coefficient).

    ``element`` = (psi_threshold, sharpness, mode, psi_width, rate_width) adds the element regressor
    (c_j then solved too); returns (beta (k, 7), c (k,) or None, weighted residual sum of squares)."""
    _count_check(data, N_BETA + (element is not None))
    y, basis, sw = _design(data, static, float(psi_ref))
    X = basis
    if element is not None:
        psi_th, s, mode, pw, rw = element
        gh = np.asarray(_element(data.peak, data.rate, jnp.asarray(psi_th), jnp.asarray(s), mode, pw, rw))
        X = np.concatenate([basis, gh[..., None]], axis=-1)
    m = np.asarray(data.mask) > 0
    Xw = (X * sw[..., None])[m]
    k = y.shape[-1]
    sig = np.ones(k) if sigma is None else np.asarray(sigma)
    sol = np.zeros((k, X.shape[-1]))
    rss = 0.0
    for j in range(k):
        yw = (y[..., j] * sw)[m]
        sol[j], *_ = np.linalg.lstsq(Xw, yw, rcond=None)
        rss += float(np.sum(((Xw @ sol[j]) - yw) ** 2) / sig[j] ** 2)
    if element is None:
        return sol, None, rss
    return sol[:, :N_BETA], sol[:, N_BETA], rss


def _setup_problem(data, static, psi_ref, fit_element, threshold_grid, sharpness, mode, psi_width, rate_width,
                   sigma, initial):
    """Validation, closed-form initial guess and the preconditioned problem of :func:`fit_loops`.
    Returns (problem, p0, beta_closed_form (k, 7), mask (L, n) bool)."""
    if mode not in ("smooth", "sharp"):
        raise ValueError(f"mode must be 'smooth' or 'sharp', got {mode!r}")
    if fit_element and mode == "sharp":
        raise ValueError("mode='sharp' has no gradient in psi_threshold: fit with mode='smooth'")
    if initial not in ("closed-form", "zeros"):
        raise ValueError(f"initial must be 'closed-form' or 'zeros', got {initial!r}")
    if not (float(sharpness) > 0):
        raise ValueError(f"sharpness must be > 0, got {sharpness!r}")
    k = len(data.components)
    n_params = N_BETA + (2 if fit_element else 0)
    _count_check(data, n_params)
    psi_ref = float(psi_ref)
    C = np.asarray(data.C)
    m = np.asarray(data.mask) > 0
    if sigma is None:
        sigma = np.array([np.std(C[..., j][m]) for j in range(k)])
        sigma = np.where(sigma > 0, sigma, 1.0)
    sigma = np.asarray(sigma, dtype=float)
    if sigma.shape != (k,) or not np.all(np.isfinite(sigma)) or np.any(sigma <= 0):
        raise ValueError(f"sigma: need {k} finite values > 0, got {sigma!r}")
    y, basis, sw = _design(data, static, psi_ref)

    # --- initial guess by the closed form (profiled over the threshold when the element is fitted)
    if fit_element:
        peaks = np.asarray(data.peak)[m]
        grid = (np.linspace(peaks.min(), peaks.max(), 41) if threshold_grid is None
                else np.asarray(threshold_grid, float))
        # profile: for each candidate threshold, the element regressor is projected on the orthogonal
        # complement of the polynomial regressors (thin QR once); rss(ψ_th) follows in O(N) per point.
        Xw = (basis * sw[..., None])[m]
        Yw = (y * sw[..., None])[m] / sigma
        Q1, _ = np.linalg.qr(Xw)
        Yp = Yw - Q1 @ (Q1.T @ Yw)
        best_rss, th0 = np.inf, grid[0]
        for th in grid:
            g = (np.asarray(_element(data.peak, data.rate, jnp.asarray(th), jnp.asarray(sharpness), mode,
                                     psi_width, rate_width)) * sw)[m]
            gp = g - Q1 @ (Q1.T @ g)
            gg = float(gp @ gp)
            rss = float(np.sum(Yp**2)) - (float(np.sum((gp @ Yp) ** 2)) / gg if gg > 0 else 0.0)
            if rss < best_rss:
                best_rss, th0 = rss, th
        beta0, c0, _ = closed_form(data, static, psi_ref=psi_ref, sigma=sigma,
                                   element=(th0, sharpness, mode, psi_width, rate_width))
        gh0 = np.asarray(_element(data.peak, data.rate, jnp.asarray(th0), jnp.asarray(sharpness), mode,
                                  psi_width, rate_width))
        X = np.concatenate([basis, gh0[..., None]], axis=-1)
        coef0 = np.concatenate([beta0, c0[:, None]], axis=1)
    else:
        beta0, _, _ = closed_form(data, static, psi_ref=psi_ref, sigma=sigma)
        th0, X, coef0 = None, basis, beta0
    beta_cf = beta0.copy()
    if initial == "zeros":
        coef0 = np.zeros_like(coef0)
    R = np.linalg.qr((X * sw[..., None])[m], mode="r")
    R = R * np.sign(np.diag(R))[:, None]
    if np.min(np.abs(np.diag(R))) <= 1e-12 * np.max(np.abs(np.diag(R))):
        raise ValueError("loops: the regressors are linearly dependent (too few distinct amplitudes/V* or no "
                         "sample activates the element); cannot identify all parameters")
    Rinv = np.linalg.inv(R)

    problem = _Problem(
        jnp.asarray(y), jnp.asarray(basis), data.rate, data.peak, jnp.asarray(sw), jnp.asarray(1.0 / sigma),
        jnp.asarray(Rinv), jnp.asarray(psi_ref), jnp.asarray(float(sharpness)),
        mode, float(psi_width), float(rate_width), bool(fit_element),
    )
    p0 = {"coef": jnp.asarray(coef0 @ R.T)}
    if fit_element:
        p0["psi_th"] = jnp.asarray((th0 - psi_ref) / psi_width)
    return problem, p0, beta_cf, m


def fit_loops(
    data: LoopSet,
    static: AbstractStaticCoefficients,
    *,
    B: float,
    psi_ref,
    alpha0=None,
    rho: float = 1.225,
    fit_element: bool = True,
    threshold_grid=None,
    sharpness: float = 5.0,
    mode: str = "smooth",
    psi_width: float = math.radians(1.0),
    rate_width: float = 0.01,
    sigma=None,
    initial: str = "closed-form",
    steps: int = 50,
    lbfgs_steps: int = 500,
    learning_rate: float = 1e-2,
    gtol: float = 1e-10,
    ftol: float = 0.0,
) -> LoopFitResult:
    """Fit β (per coefficient) and the rheological element (c_j, ψ_threshold) to the loops.

    Args:
        data: prepared loops (:func:`prepare_loops`, :func:`read_loops_csv`).
        static: the static coefficient curve C^static(ψ) (known, not fitted).
        B: chord (m); psi_ref: expansion angle of the polynomial (rad); alpha0, rho: stored in the
            returned model (alpha0 defaults to psi_ref).
        fit_element: fit c_j and ψ_threshold (smooth gates of ``sharpness``, gate widths ``psi_width``
            rad and ``rate_width``); False fits the polynomial alone.
        threshold_grid: candidate ψ_threshold values (rad) profiled by the closed form for the initial
            guess (default: 41 points spanning the loops' peaks).
        sigma: (k,) coefficient scales σ_j (default: std of each measured coefficient).
        initial: ``"closed-form"`` (default) or ``"zeros"`` (β = 0, c = 0; ψ_th from the grid).
        steps, learning_rate: Adam phase; lbfgs_steps, gtol, ftol: L-BFGS phase of ``minimise``
            (ftol = 0: stop on the gradient norm only).
    """
    problem, p0, beta_cf, m = _setup_problem(data, static, float(psi_ref), fit_element, threshold_grid, sharpness,
                                             mode, psi_width, rate_width, sigma, initial)
    C = np.asarray(data.C)
    res = _run(p0, problem, steps, lbfgs_steps, learning_rate, gtol, ftol)
    q = problem.unscale(res.params)
    sd, cov = _covariance(q, problem, jnp.asarray(np.flatnonzero(m.reshape(-1))))
    beta_s = q["beta"]

    cols = jnp.asarray([COMPONENTS.index(c) for c in data.components])
    beta_full = jnp.zeros((3, N_BETA)).at[cols].set(beta_s)
    beta_sd_full = jnp.zeros((3, N_BETA)).at[cols].set(sd["beta"])
    beta_cf_full = jnp.zeros((3, N_BETA)).at[cols].set(jnp.asarray(beta_cf))
    if fit_element:
        c_full = jnp.zeros(3).at[cols].set(q["c"])
        c_sd_full = jnp.zeros(3).at[cols].set(sd["c"])
        th, th_sd = q["psi_th"], sd["psi_th"]
    else:
        c_full, c_sd_full = jnp.zeros(3), jnp.zeros(3)
        th, th_sd = jnp.asarray(1e3), jnp.asarray(jnp.nan)
    model = DianaHysteresis(
        static, B, beta=beta_full, psi_threshold=th, element_damping=c_full, sharpness=sharpness, rho=rho,
        alpha0=psi_ref if alpha0 is None else alpha0, psi_ref=psi_ref, mode="smooth",
        psi_width=psi_width, rate_width=rate_width,
    )
    # per-loop quality (unweighted)
    pred = np.asarray(predict(model, data))
    err = (pred - C) * m[..., None]
    n = m.sum(axis=1)[:, None]
    rms = np.sqrt(np.sum(err**2, axis=1) / n)
    mean = np.sum(C * m[..., None], axis=1) / n
    var = np.sum(((C - mean[:, None, :]) * m[..., None]) ** 2, axis=1) / n
    r2 = 1.0 - rms**2 / np.where(var > 0, var, np.inf)
    return LoopFitResult(
        beta_full, c_full, jnp.asarray(th), beta_sd_full, c_sd_full, jnp.asarray(th_sd), cov,
        beta_cf_full, res.loss, res.converged, res.n_steps, jnp.asarray(rms), jnp.asarray(r2), model,
        data.components,
    )


@eqx.filter_jit
def _covariance(p, problem, idx):
    def resid(q, pr):
        r = pr.residuals_physical(q)
        return r.reshape(-1, r.shape[-1])[idx]

    return least_squares_covariance(resid, p, problem)


@eqx.filter_jit
def _run(p0, problem, steps, lbfgs_steps, learning_rate, gtol, ftol):
    return minimise(
        _loss, p0, args=(problem,), optimiser=optax.adam(learning_rate), steps=steps,
        lbfgs_steps=lbfgs_steps, gtol=gtol, ftol=ftol,
    )
