"""Band superposition (BS, D13 §3 Fig. 8) and hybrid nonlinear (HNL, K17 §2.5) force models, one scan.

The wind record is split once, at construction, into a low-frequency (LF) and a high-frequency (HF)
band at a cut-off ``f_cut`` (Hz; or a reduced-velocity threshold ``V* = U/(f B)``, D13: V* = 10–15) by the
zero-phase complementary filter of :func:`jaxaero.wind.filters.band_split`.  At every integrator stage

* **LF forces** — a (corrected) quasi-steady model (D13 eqs. 7–10, K17 eqs. 19–21) on the LF wind and
  the LF motion: :class:`CorrectedQuasiSteadyLF` is the nonlinear QS model whose effective angle of
  component j uses ``W_rj = w_LF − ż_LF + m_j B θ̇_LF + n_j ẇ_LF`` (``m_j = B1_j/B`` from FDs at high V*,
  ``n_j = B2_j/U`` (s) from the w-admittance phase, :func:`corrected_lf_model`).  It carries the static
  (mean) forces as well.
* **LF angle of attack** — ``α_LF = α0 + θ_LF + atan2(w_LF − ż_LF, U + u_LF − ẏ_LF)``.
* **HF forces** — BS: the rheological self-excited model (:class:`~.band_superposition.RheologicalSelfExcited`,
  parameters at the instantaneous ``α_LF``) on the HF motion, plus, optionally, rheological buffeting
  transfers (``hf_buffeting``, :class:`~.band_superposition.RheologicalTransfer` of batch (3, 3): rows
  D, L, M, columns u/U, v/U, w/U, force ``½ρU²B (1, 1, B) Σ_c T_jc ĉ_c``) on the HF wind.  HNL: a
  :class:`~.unsteady.LinearUnsteady` model (self-excited RFA + its buffeting part, no static part) on the
  HF motion and HF wind, not modulated by α.
* **total** = LF + HF.

Motion split: ``motion_cutoff_hz=None`` (default) treats the whole deck motion as HF and the LF motion as
nil — D13 §4.3's assumption ("neglecting the deck motion terms that are assumed to be small for an
aerodynamically stable project") for the LF angle; the BS model is then exactly the HF model plus the
LF QS forces on the LF wind.  With ``motion_cutoff_hz=f_m`` the LF motion is the output of a causal
2nd-order Butterworth low-pass of the motion at ``f_m`` (states integrated in the scan) and the HF motion
is the remainder (complementary by construction; a causal filter, so the split is approximate near f_m).

The wind handed to the simulator supplies the mean speed ``U`` only; the fluctuations (and their time
derivatives, computed spectrally on the periodic record) come from the record given at construction and
are read at the model's clock state ``t`` (dt/dt = 1, exact under RK4), linearly interpolated.  The record
must therefore cover the run and start at t = 0.

Everything is differentiable: ``jax.grad`` of a response statistic with respect to rheological
parameters flows through the scan.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from .._validate import check_finite, is_concrete
from ..wind.deterministic import TimeSeriesWind
from ..wind.filters import cutoff_from_reduced_velocity, split_wind
from .band_superposition import RheologicalSelfExcited, RheologicalTransfer, _bcast_rate
from .base import AbstractForceModel, Kinematics, WindSample
from .corrected import CorrectedStaticCoefficients, centres_and_lags
from .quasi_steady import QuasiSteady, _QuasiSteadyFamily
from .unsteady import LinearUnsteady

__all__ = ["BandSuperposition", "CorrectedQuasiSteadyLF", "WindWithRate", "corrected_lf_model"]


class WindWithRate(WindSample):
    """A :class:`WindSample` that also carries the vertical-gust rate ``wdot`` (m/s²), for the n_j ẇ term."""

    wdot: Array


class CorrectedQuasiSteadyLF(QuasiSteady):
    """Nonlinear corrected QS model of the LF band (D13 eqs. 7–10): QS forces with aerodynamic centres
    ``aero_centre = m_j = B1_j/B`` and phase-lag times ``phase_lag = n_j = B2_j/U`` (s, (3,)), the latter
    acting on ``ẇ`` when the wind sample is a :class:`WindWithRate` (ignored otherwise)."""

    phase_lag: Array

    def __init__(self, coefficients, B, rho=1.225, alpha0=0.0, aero_centre=(0.0, 0.0, 0.0), phase_lag=(0.0, 0.0, 0.0)):
        super().__init__(coefficients, B, rho=rho, alpha0=alpha0, aero_centre=aero_centre)
        self.phase_lag = jnp.broadcast_to(jnp.asarray(phase_lag, dtype=float), (3,))

    def __check_init__(self):
        check_finite("phase_lag", self.phase_lag, "CorrectedQuasiSteadyLF.")

    def _relative_wind(self, kin, wind, moving):
        U_r, W, theta = super()._relative_wind(kin, wind, moving)
        wdot = getattr(wind, "wdot", None)
        if wdot is not None:
            W = W + self.phase_lag * jnp.asarray(wdot)[..., None]
        return U_r, W, theta


def corrected_lf_model(coefficients, fd, K, B, rho=1.225, alpha0=0.0, chi_w=None, U=None,
                       k_star: bool = False) -> CorrectedQuasiSteadyLF:
    """The D13 LF model from scanlan-up FDs ``fd`` (3, 6) at a high-V* reduced frequency ``K`` (D13:
    V* > 15, i.e. K < 0.42): ``m_j`` by :func:`~.corrected.aerodynamic_centres` (D13 eq. 11) and, when the
    w-admittances ``chi_w`` (3,) complex at K and the mean speed ``U`` are given, ``n_j`` (s) by
    :func:`~.corrected.phase_lag_coefficient` (D13 eq. 12 / K17 eq. 21).  ``k_star=True`` also applies
    Diana's correction coefficients K*_j (K17 eqs. 9–10) from the FDs at K to the static coefficients
    (:class:`~.corrected.CorrectedStaticCoefficients` about α0); K*_j → 1 as V* → ∞ for a
    quasi-steady-consistent deck, so the default (False) is the plain QS LF model of K17 eq. 19."""
    a0 = jnp.asarray(alpha0, dtype=float)
    fd = jnp.asarray(fd, dtype=float)
    m, n = centres_and_lags(coefficients, fd, K, B, a0, chi_w, U, "corrected_lf_model")
    if k_star:
        coefficients = CorrectedStaticCoefficients.from_derivatives(coefficients, a0, fd, K)
    return CorrectedQuasiSteadyLF(coefficients, B, rho=rho, alpha0=a0, aero_centre=m, phase_lag=n)


def _spectral_rate(x, dt, order=1):
    """d^order x/dt^order of a periodic record along axis 0 (Nyquist bin dropped)."""
    n = x.shape[0]
    X = np.fft.rfft(x, axis=0)
    om = 2 * np.pi * np.fft.rfftfreq(n, dt)
    if n % 2 == 0:
        om = om.copy()
        X[-1] = 0.0
    fac = (1j * om) ** order
    return np.fft.irfft(X * fac.reshape((-1,) + (1,) * (x.ndim - 1)), n=n, axis=0)


class BandSuperposition(AbstractForceModel):
    """BS / HNL force model (module docstring).  Build with :meth:`from_record`.

    Fields:
        lf_model: quasi-steady family model of the LF band (:class:`CorrectedQuasiSteadyLF`, or QS/LQS…).
        hf_model: :class:`RheologicalSelfExcited` (BS) or :class:`LinearUnsteady` (HNL) or None.
        hf_buffeting: :class:`RheologicalTransfer` of batch (3, 3) or None (BS only; HNL uses the LU's).
        records: (n, ..., 5, 3) stacked [LF, dLF/dt, HF, dHF/dt, d²HF/dt²] of (u, v, w) at t_k = k dt.
        dt: record sample interval (s); f_cut: LF/HF cut-off (Hz); motion_cutoff_hz: motion split or None.
        modulate: if False the HF parameters stay at α0 (the linear reference model).
    """

    lf_model: _QuasiSteadyFamily
    hf_model: RheologicalSelfExcited | LinearUnsteady | None
    hf_buffeting: RheologicalTransfer | None
    records: Array
    dt: float = eqx.field(static=True)
    f_cut: Array  # Hz (a traced scalar: runs at other cut-offs reuse the compiled scan)
    motion_cutoff_hz: float | None = eqx.field(static=True, default=None)
    modulate: bool = eqx.field(static=True, default=True)

    def __check_init__(self):
        where = "BandSuperposition."
        if not isinstance(self.lf_model, _QuasiSteadyFamily):
            raise ValueError(f"{where}lf_model must be a quasi-steady family model, got {type(self.lf_model).__name__}")
        if self.hf_model is not None and not isinstance(self.hf_model, (RheologicalSelfExcited, LinearUnsteady)):
            raise ValueError(f"{where}hf_model must be RheologicalSelfExcited, LinearUnsteady or None")
        if self.hf_buffeting is not None:
            if not isinstance(self.hf_buffeting, RheologicalTransfer) or self.hf_buffeting.batch_shape != (3, 3):
                raise ValueError(f"{where}hf_buffeting must be a RheologicalTransfer of batch shape (3, 3)")
            if isinstance(self.hf_model, LinearUnsteady):
                raise ValueError(f"{where}hf_buffeting is for the BS model; the HNL model uses the LU's buffeting")
        if isinstance(self.hf_model, RheologicalSelfExcited):
            for a, b, name in ((self.hf_model.B, self.lf_model.B, "B"), (self.hf_model.alpha_static, self.lf_model.alpha0, "alpha")):
                if is_concrete(a) and is_concrete(b) and not math.isclose(float(a), float(b), rel_tol=1e-12, abs_tol=1e-15):
                    raise ValueError(f"{where}hf_model and lf_model disagree on {name}: {float(a)} vs {float(b)}")
        if self.records.ndim < 3 or self.records.shape[-2:] != (5, 3) or self.records.shape[0] < 2:
            raise ValueError(f"{where}records: expected shape (n >= 2, ..., 5, 3), got {tuple(self.records.shape)}")
        if self.motion_cutoff_hz is not None and not (float(self.motion_cutoff_hz) > 0):
            raise ValueError(f"{where}motion_cutoff_hz must be > 0 or None, got {self.motion_cutoff_hz!r}")

    # -- construction -----------------------------------------------------------------------------
    @classmethod
    def from_record(
        cls,
        lf_model,
        hf_model,
        wind: TimeSeriesWind,
        *,
        f_cut: float | None = None,
        vstar: float | None = None,
        width: float = 0.0,
        hf_buffeting=None,
        motion_cutoff_hz: float | None = None,
        modulate: bool = True,
    ) -> BandSuperposition:
        """Split ``wind`` (a :class:`TimeSeriesWind`, periodic record) at ``f_cut`` Hz, or at the reduced
        velocity ``vstar`` (``f_cut = U/(V* B)``, B of ``lf_model``), and build the model.  A cut-off
        outside the record's band [1/(n dt), Nyquist] raises ``ValueError``."""
        if not isinstance(wind, TimeSeriesWind):
            raise ValueError(f"BandSuperposition.from_record: wind must be a TimeSeriesWind, got {type(wind).__name__}")
        if (f_cut is None) == (vstar is None):
            raise ValueError("BandSuperposition.from_record: give exactly one of f_cut (Hz) or vstar")
        if f_cut is None:
            U = float(np.max(np.asarray(wind.U)))
            f_cut = cutoff_from_reduced_velocity(U, float(lf_model.B), vstar)
        lf, hf = split_wind(wind, float(f_cut), width)
        dt = wind.dt
        stack = lambda tw: np.stack([np.asarray(tw.u), np.asarray(tw.v), np.asarray(tw.w)], axis=-1)  # noqa: E731
        L, H = stack(lf), stack(hf)
        rec = np.stack([L, _spectral_rate(L, dt), H, _spectral_rate(H, dt), _spectral_rate(H, dt, 2)], axis=-2)
        return cls(lf_model, hf_model, hf_buffeting, jnp.asarray(rec), float(dt), jnp.asarray(float(f_cut)), motion_cutoff_hz, modulate)

    # -- helpers ------------------------------------------------------------------------------------
    @property
    def duration(self) -> float:
        return (self.records.shape[0] - 1) * self.dt

    def _record(self, t):
        n = self.records.shape[0]
        s = jnp.clip(t / self.dt, 0.0, n - 1.0)
        i = jnp.clip(jnp.floor(s).astype(int), 0, n - 2)
        a = s - i
        return (1 - a) * self.records[i] + a * self.records[i + 1]  # (..., 5, 3)

    def _split(self, state, kin: Kinematics, wind: WindSample):
        """(LF kinematics, HF kinematics, LF wind (with rate), HF wind, HF wind rates)."""
        r = self._record(state["t"])
        lead = kin.q.shape[:-1]
        r = jnp.broadcast_to(r, lead + r.shape[-2:])
        U = jnp.broadcast_to(jnp.asarray(wind.U), lead)
        lfw = WindWithRate(U, r[..., 0, 0], r[..., 0, 1], r[..., 0, 2], r[..., 1, 2])
        hfw = WindSample(U, r[..., 2, 0], r[..., 2, 1], r[..., 2, 2])
        if self.motion_cutoff_hz is None:
            z = jnp.zeros_like(kin.q)
            klf = Kinematics(z, z, z)
        else:
            om = 2 * jnp.pi * self.motion_cutoff_hz
            qlf, vlf = state["mq"], state["mv"]
            alf = om**2 * (kin.q - qlf) - math.sqrt(2.0) * om * vlf
            klf = Kinematics(qlf, vlf, alf)
        khf = Kinematics(kin.q - klf.q, kin.qdot - klf.qdot, kin.qddot - klf.qddot)
        return klf, khf, lfw, hfw, r[..., 3, :], r[..., 4, :]

    def lf_angle(self, klf: Kinematics, lfw: WindSample):
        """α_LF = α0 + θ_LF + atan2(w_LF − ż_LF, U + u_LF − ẏ_LF) (rad)."""
        return (
            self.lf_model.alpha0
            + klf.q[..., 2]
            + jnp.arctan2(lfw.w - klf.qdot[..., 1], lfw.U + lfw.u - klf.qdot[..., 0])
        )

    def _hf_alpha(self, klf, lfw):
        if self.modulate:
            return self.lf_angle(klf, lfw)
        return jnp.broadcast_to(self.lf_model.alpha0, klf.q.shape[:-1])

    def _gust_inputs(self, hfw, hrate, hacc):
        U = hfw.U[..., None]
        c = jnp.stack([hfw.u, hfw.v, hfw.w], axis=-1) / U
        cs = hrate / U * (self.lf_model.B / U)
        css = hacc / U * (self.lf_model.B / U) ** 2
        ex = lambda v: jnp.broadcast_to(v[..., None, :], v.shape[:-1] + (3, 3))  # noqa: E731
        return ex(c), ex(cs), ex(css)

    # -- protocol -----------------------------------------------------------------------------------
    def init(self, kin: Kinematics, wind: WindSample):
        dtype = kin.q.dtype
        st = {"t": jnp.zeros((), dtype)}
        if self.motion_cutoff_hz is not None:
            st["mq"] = kin.q
            st["mv"] = jnp.zeros_like(kin.q)
        klf, khf, lfw, hfw, hrate, hacc = self._split(st, kin, wind)
        if isinstance(self.hf_model, RheologicalSelfExcited):
            c, _, _, _ = self.hf_model._inputs(khf, hfw)
            st["se"] = self.hf_model.transfer.init_state(c)
        elif isinstance(self.hf_model, LinearUnsteady):
            st["se"] = self.hf_model.init(khf, hfw)
        if self.hf_buffeting is not None:
            c, _, _ = self._gust_inputs(hfw, hrate, hacc)
            st["bf"] = self.hf_buffeting.init_state(c)
        return st

    def state_derivative(self, state, kin: Kinematics, wind: WindSample):
        klf, khf, lfw, hfw, hrate, hacc = self._split(state, kin, wind)
        out = {"t": jnp.ones_like(state["t"])}
        if self.motion_cutoff_hz is not None:
            out["mq"] = klf.qdot
            out["mv"] = klf.qddot
        alpha = self._hf_alpha(klf, lfw)
        if isinstance(self.hf_model, RheologicalSelfExcited):
            c, cs, _, rate = self.hf_model._inputs(khf, hfw)
            out["se"] = self.hf_model.transfer.state_derivative(state["se"], c, cs, alpha, _bcast_rate(rate, 3))
        elif isinstance(self.hf_model, LinearUnsteady):
            out["se"] = self.hf_model.state_derivative(state["se"], khf, hfw)
        if self.hf_buffeting is not None:
            c, cs, _ = self._gust_inputs(hfw, hrate, hacc)
            rate = hfw.U / self.lf_model.B
            out["bf"] = self.hf_buffeting.state_derivative(state["bf"], c, cs, alpha, _bcast_rate(rate, 3))
        return out

    def force_parts(self, state, kin: Kinematics, wind: WindSample):
        """(LF forces, HF forces), each (..., 3); ``forces`` is their sum."""
        klf, khf, lfw, hfw, hrate, hacc = self._split(state, kin, wind)
        F_lf = self.lf_model.forces(None, klf, lfw)
        F_hf = jnp.zeros_like(F_lf)
        alpha = self._hf_alpha(klf, lfw)
        U = hfw.U
        scale = jnp.array([1.0, 1.0, 1.0], dtype=F_lf.dtype).at[2].set(self.lf_model.B)
        norm = (0.5 * self.lf_model.rho * U**2 * self.lf_model.B)[..., None] * scale
        if isinstance(self.hf_model, RheologicalSelfExcited):
            c, cs, css, _ = self.hf_model._inputs(khf, hfw)
            F_hf = F_hf + norm * jnp.sum(self.hf_model.transfer.output(state["se"], c, cs, css, alpha), axis=-1)
        elif isinstance(self.hf_model, LinearUnsteady):
            F_hf = F_hf + self.hf_model.self_excited(state["se"], khf, hfw) + self.hf_model.buffeting(state["se"], khf, hfw)
        if self.hf_buffeting is not None:
            c, cs, css = self._gust_inputs(hfw, hrate, hacc)
            F_hf = F_hf + norm * jnp.sum(self.hf_buffeting.output(state["bf"], c, cs, css, alpha), axis=-1)
        return F_lf, F_hf

    def forces(self, state, kin: Kinematics, wind: WindSample):
        F_lf, F_hf = self.force_parts(state, kin, wind)
        return F_lf + F_hf

    def valid(self, state, kin, wind):
        klf, _, lfw, _, _, _ = self._split(state, kin, wind)
        return self.lf_model.valid(None, klf, lfw)

    def lf_wind_history(self, U, t):
        """LF angle of attack from the LF wind alone (LF motion neglected), α0 + atan2(w_LF, U + u_LF),
        at times ``t`` (m,) s for mean speed ``U``: (m, ...) rad (for plots, D13 Fig. 21)."""
        r = jax.vmap(self._record)(jnp.asarray(t, dtype=float))
        return self.lf_model.alpha0 + jnp.arctan2(r[..., 0, 2], U + r[..., 0, 0])
