"""Band superposition (BS, D13 §3 Fig. 8) and hybrid nonlinear (HNL, K17 §2.5) force models, one scan.

The wind record is split once, at construction, into a low-frequency (LF) and a high-frequency (HF)
band at a cut-off ``f_cut`` (Hz; or a reduced-velocity threshold ``V* = U/(f B)``, D13: V* = 10–15) by the
zero-phase complementary filter of :func:`jaxaero.wind.filters.band_split`.  At every integrator stage

* **LF forces** — a (corrected) quasi-steady model (D13 eqs. 7–10, K17 eqs. 19–21) on the LF wind and
  the LF motion: the nonlinear CQS (:class:`~.corrected.CorrectedQuasiSteady`, the one CQS
  implementation) whose effective angle of component j uses ``W_rj = w_LF − ż_LF + m_j B θ̇_LF + n_j ẇ_LF``
  (``m_j = B1_j/B`` from FDs at high V*, ``n_j = B2_j/U`` (s) from the w-admittance phase,
  :func:`corrected_lf_model`).  It carries the static (mean) forces as well.
* **LF angle of attack** — ``α_LF = α0 + θ_LF + atan2(w_LF − ż_LF, U + u_LF − ẏ_LF)``.
* **HF forces** — BS (:class:`BandSuperposition`): the rheological self-excited model
  (:class:`~.band_superposition.RheologicalSelfExcited`, parameters at the instantaneous ``α_LF``) on the HF
  motion, plus, optionally, rheological buffeting transfers (``hf_buffeting``,
  :class:`~.band_superposition.RheologicalTransfer` of batch (3, 3): rows D, L, M,
  columns u/U, v/U, w/U, force ``½ρU²B (1, 1, B) Σ_c T_jc ĉ_c``) on the HF wind.  HNL
  (:class:`HybridNonlinear`): a :class:`~.unsteady.LinearUnsteady` model (self-excited RFA + its buffeting part,
  no static part) on the HF motion and HF wind, not modulated by α.
* **total** = LF + HF.

Motion split: ``motion_cutoff_hz=None`` (default) treats the whole deck motion as HF and the LF motion as
nil — D13 §4.3's assumption ("neglecting the deck motion terms that are assumed to be small for an
aerodynamically stable project") for the LF angle; the BS model is then exactly the HF model plus the
LF QS forces on the LF wind.  With ``motion_cutoff_hz=f_m`` the LF motion is the output of a causal
2nd-order Butterworth low-pass of the motion at ``f_m`` (states integrated in the scan) and the HF motion
is the remainder (complementary by construction; a causal filter, so the split is approximate near f_m).

The wind handed to the simulator supplies the mean speed ``U`` only; the fluctuations (and their time
derivatives, computed spectrally on the periodic record) come from the record given at construction and
are read at the time ``t`` the simulator passes in (protocol v2: the model has no clock of its own),
linearly interpolated.  The record must therefore cover the run and start at t = 0.

Everything is differentiable: ``jax.grad`` of a response statistic with respect to rheological
parameters flows through the scan.
"""

from __future__ import annotations

import abc
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from .._validate import is_concrete
from ..wind.deterministic import TimeSeriesWind
from ..wind.filters import cutoff_from_reduced_velocity, split_wind
from .band_superposition import RheologicalSelfExcited, RheologicalTransfer, _bcast_rate
from .base import AbstractForceModel, Kinematics, WindSample
from .corrected import CorrectedQuasiSteady, CorrectedStaticCoefficients, centres_and_lags
from .quasi_steady import _QuasiSteadyFamily
from .unsteady import LinearUnsteady

__all__ = ["BandSuperposition", "HybridNonlinear", "corrected_lf_model"]


def corrected_lf_model(coefficients, fd, K, B, rho=1.225, alpha0=0.0, chi_w=None, U=None,
                       k_star: bool = False) -> CorrectedQuasiSteady:
    """The D13 LF model (a nonlinear :class:`~.corrected.CorrectedQuasiSteady`) from scanlan-up FDs
    ``fd`` (3, 6) at a high-V* reduced frequency ``K`` (D13: V* > 15, i.e. K < 0.42): ``m_j`` by
    :func:`~.corrected.aerodynamic_centres` (D13 eq. 11) and, when the w-admittances ``chi_w`` (3,) complex
    at K and the mean speed ``U`` are given, ``n_j`` (s) by :func:`~.corrected.phase_lag_coefficient`
    (D13 eq. 12 / K17 eq. 21).  ``k_star=True`` also applies Diana's correction coefficients K*_j (K17
    eqs. 9–10) from the FDs at K to the static coefficients (:class:`~.corrected.CorrectedStaticCoefficients`
    about α0); K*_j → 1 as V* → ∞ for a quasi-steady-consistent deck, so the default (False) is the plain
    QS LF model of K17 eq. 19."""
    a0 = jnp.asarray(alpha0, dtype=float)
    fd = jnp.asarray(fd, dtype=float)
    m, n = centres_and_lags(coefficients, fd, K, B, a0, chi_w, U, "corrected_lf_model")
    if k_star:
        coefficients = CorrectedStaticCoefficients.from_derivatives(coefficients, a0, fd, K)
    return CorrectedQuasiSteady(coefficients, B, rho=rho, alpha0=a0, aero_centre=m, phase_lag=n)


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


def _band_records(lf_model, wind, f_cut, vstar, width, where):
    """(records (n, ..., 5, 3), dt, f_cut) of ``wind`` split at ``f_cut`` Hz or at ``vstar``."""
    if not isinstance(wind, TimeSeriesWind):
        raise ValueError(f"{where}: wind must be a TimeSeriesWind, got {type(wind).__name__}")
    if (f_cut is None) == (vstar is None):
        raise ValueError(f"{where}: give exactly one of f_cut (Hz) or vstar")
    if f_cut is None:
        U = float(np.max(np.asarray(wind.U)))
        f_cut = cutoff_from_reduced_velocity(U, float(lf_model.B), vstar)
    lf, hf = split_wind(wind, float(f_cut), width)
    dt = wind.dt
    stack = lambda tw: np.stack([np.asarray(tw.u), np.asarray(tw.v), np.asarray(tw.w)], axis=-1)  # noqa: E731
    L, H = stack(lf), stack(hf)
    rec = np.stack([L, _spectral_rate(L, dt), H, _spectral_rate(H, dt), _spectral_rate(H, dt, 2)], axis=-2)
    return jnp.asarray(rec), float(dt), jnp.asarray(float(f_cut))


class _AbstractBandSplit(AbstractForceModel):
    """Shared machinery of :class:`BandSuperposition` and :class:`HybridNonlinear`: the band-split wind
    record read at the time t, the LF/HF motion split, the LF angle and the LF forces.  Concrete classes
    declare the fields ``lf_model``, ``hf_model``, ``records``, ``dt``, ``f_cut``, ``motion_cutoff_hz``."""

    def _check_common(self, where):
        if not isinstance(self.lf_model, _QuasiSteadyFamily):
            raise ValueError(f"{where}lf_model must be a quasi-steady family model, got {type(self.lf_model).__name__}")
        if self.records.ndim < 3 or self.records.shape[-2:] != (5, 3) or self.records.shape[0] < 2:
            raise ValueError(f"{where}records: expected shape (n >= 2, ..., 5, 3), got {tuple(self.records.shape)}")
        if self.motion_cutoff_hz is not None and not (float(self.motion_cutoff_hz) > 0):
            raise ValueError(f"{where}motion_cutoff_hz must be > 0 or None, got {self.motion_cutoff_hz!r}")

    @property
    def duration(self) -> float:
        return (self.records.shape[0] - 1) * self.dt

    def _record(self, t):
        n = self.records.shape[0]
        s = jnp.clip(t / self.dt, 0.0, n - 1.0)
        i = jnp.clip(jnp.floor(s).astype(int), 0, n - 2)
        a = s - i
        return (1 - a) * self.records[i] + a * self.records[i + 1]  # (..., 5, 3)

    def _split(self, state, t, kin: Kinematics, wind: WindSample):
        """(LF kinematics, HF kinematics, LF wind, HF wind, HF wind rates, HF wind accelerations); the LF
        and HF wind samples carry the record's (spectral) rates."""
        r = self._record(t)
        lead = kin.q.shape[:-1]
        r = jnp.broadcast_to(r, lead + r.shape[-2:])
        U = jnp.broadcast_to(jnp.asarray(wind.U), lead)
        lfw = WindSample(U, r[..., 0, 0], r[..., 0, 1], r[..., 0, 2], r[..., 1, 0], r[..., 1, 1], r[..., 1, 2])
        hfw = WindSample(U, r[..., 2, 0], r[..., 2, 1], r[..., 2, 2], r[..., 3, 0], r[..., 3, 1], r[..., 3, 2])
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

    def _init_motion(self, kin):
        st = {}
        if self.motion_cutoff_hz is not None:
            st["mq"] = kin.q
            st["mv"] = jnp.zeros_like(kin.q)
        return st

    def _motion_derivative(self, klf):
        return {"mq": klf.qdot, "mv": klf.qddot} if self.motion_cutoff_hz is not None else {}

    @abc.abstractmethod
    def force_parts(self, state, t, kin: Kinematics, wind: WindSample):
        """(LF forces, HF forces), each (..., 3); ``forces`` is their sum."""

    def forces(self, state, t, kin: Kinematics, wind: WindSample):
        F_lf, F_hf = self.force_parts(state, t, kin, wind)
        return F_lf + F_hf

    def valid(self, state, t, kin, wind):
        klf, _, lfw, _, _, _ = self._split(state, t, kin, wind)
        return self.lf_model.valid(None, t, klf, lfw)

    def lf_wind_history(self, U, t):
        """LF angle of attack from the LF wind alone (LF motion neglected), α0 + atan2(w_LF, U + u_LF),
        at times ``t`` (m,) s for mean speed ``U``: (m, ...) rad (for plots, D13 Fig. 21)."""
        r = jax.vmap(self._record)(jnp.asarray(t, dtype=float))
        return self.lf_model.alpha0 + jnp.arctan2(r[..., 0, 2], U + r[..., 0, 0])


class BandSuperposition(_AbstractBandSplit):
    """BS force model (D13 §3, module docstring): LF quasi-steady forces plus the rheological HF
    self-excited forces (parameters at the instantaneous LF angle) and, optionally, rheological HF
    buffeting.  Build with :meth:`from_record`.

    Fields:
        lf_model: quasi-steady family model of the LF band (a :class:`~.corrected.CorrectedQuasiSteady`
            from :func:`corrected_lf_model`, or QS/LQS…).
        hf_model: :class:`RheologicalSelfExcited` or None (LF forces and HF buffeting only).
        hf_buffeting: :class:`RheologicalTransfer` of batch (3, 3) or None.
        records: (n, ..., 5, 3) stacked [LF, dLF/dt, HF, dHF/dt, d²HF/dt²] of (u, v, w) at t_k = k dt.
        dt: record sample interval (s); f_cut: LF/HF cut-off (Hz); motion_cutoff_hz: motion split or None.
        modulate: if False the HF parameters stay at α0 (the linear reference model).
    """

    lf_model: _QuasiSteadyFamily
    hf_model: AbstractForceModel | None  # a RheologicalSelfExcited; __check_init__ says so by ValueError
    hf_buffeting: RheologicalTransfer | None
    records: Array
    dt: float = eqx.field(static=True)
    f_cut: Array  # Hz (a traced scalar: runs at other cut-offs reuse the compiled scan)
    motion_cutoff_hz: float | None = eqx.field(static=True, default=None)
    modulate: bool = eqx.field(static=True, default=True)

    def __check_init__(self):
        where = "BandSuperposition."
        self._check_common(where)
        if self.hf_model is not None and not isinstance(self.hf_model, RheologicalSelfExcited):
            raise ValueError(f"{where}hf_model must be a RheologicalSelfExcited or None, got "
                             f"{type(self.hf_model).__name__} (a LinearUnsteady HF model is the HybridNonlinear model)")
        if self.hf_buffeting is not None:
            if not isinstance(self.hf_buffeting, RheologicalTransfer) or self.hf_buffeting.batch_shape != (3, 3):
                raise ValueError(f"{where}hf_buffeting must be a RheologicalTransfer of batch shape (3, 3)")
        if self.hf_model is not None:
            hf, lf = self.hf_model, self.lf_model
            pairs = ((hf.B, lf.B, "B"), (hf.alpha_static, lf.alpha0, "alpha"))
            for a, b, name in pairs:
                if not (is_concrete(a) and is_concrete(b)):
                    continue
                if not math.isclose(float(a), float(b), rel_tol=1e-12, abs_tol=1e-15):
                    raise ValueError(f"{where}hf_model and lf_model disagree on {name}: {float(a)} vs {float(b)}")

    @classmethod
    def from_record(cls, lf_model, hf_model, wind: TimeSeriesWind, *, f_cut: float | None = None,
                    vstar: float | None = None, width: float = 0.0, hf_buffeting=None,
                    motion_cutoff_hz: float | None = None, modulate: bool = True) -> "BandSuperposition":
        """Split ``wind`` (a :class:`TimeSeriesWind`, periodic record) at ``f_cut`` Hz, or at the reduced
        velocity ``vstar`` (``f_cut = U/(V* B)``, B of ``lf_model``), and build the model.  A cut-off
        outside the record's band [1/(n dt), Nyquist] raises ``ValueError``."""
        rec, dt, fc = _band_records(lf_model, wind, f_cut, vstar, width, "BandSuperposition.from_record")
        return cls(lf_model, hf_model, hf_buffeting, rec, dt, fc, motion_cutoff_hz, modulate)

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

    def init(self, kin0: Kinematics, wind0: WindSample):
        st = self._init_motion(kin0)
        klf, khf, lfw, hfw, hrate, hacc = self._split(st, jnp.zeros((), kin0.q.dtype), kin0, wind0)
        if self.hf_model is not None:
            c, _, _, _ = self.hf_model._inputs(khf, hfw)
            st["se"] = self.hf_model.transfer.init_state(c)
        if self.hf_buffeting is not None:
            c, _, _ = self._gust_inputs(hfw, hrate, hacc)
            st["bf"] = self.hf_buffeting.init_state(c)
        return st

    def state_derivative(self, state, t, kin: Kinematics, wind: WindSample):
        klf, khf, lfw, hfw, hrate, hacc = self._split(state, t, kin, wind)
        out = self._motion_derivative(klf)
        alpha = self._hf_alpha(klf, lfw)
        if self.hf_model is not None:
            c, cs, _, rate = self.hf_model._inputs(khf, hfw)
            out["se"] = self.hf_model.transfer.state_derivative(state["se"], c, cs, alpha, _bcast_rate(rate, 3))
        if self.hf_buffeting is not None:
            c, cs, _ = self._gust_inputs(hfw, hrate, hacc)
            rate = hfw.U / self.lf_model.B
            out["bf"] = self.hf_buffeting.state_derivative(state["bf"], c, cs, alpha, _bcast_rate(rate, 3))
        return out

    def force_parts(self, state, t, kin: Kinematics, wind: WindSample):
        klf, khf, lfw, hfw, hrate, hacc = self._split(state, t, kin, wind)
        F_lf = self.lf_model.forces(None, t, klf, lfw)
        F_hf = jnp.zeros_like(F_lf)
        alpha = self._hf_alpha(klf, lfw)
        U = hfw.U
        scale = jnp.array([1.0, 1.0, 1.0], dtype=F_lf.dtype).at[2].set(self.lf_model.B)
        q = 0.5 * self.lf_model.rho * U**2 * self.lf_model.B
        norm = q[..., None] * scale.reshape((1,) * jnp.ndim(q) + (3,))
        if self.hf_model is not None:
            c, cs, css, _ = self.hf_model._inputs(khf, hfw)
            F_hf = F_hf + norm * jnp.sum(self.hf_model.transfer.output(state["se"], c, cs, css, alpha), axis=-1)
        if self.hf_buffeting is not None:
            c, cs, css = self._gust_inputs(hfw, hrate, hacc)
            F_hf = F_hf + norm * jnp.sum(self.hf_buffeting.output(state["bf"], c, cs, css, alpha), axis=-1)
        return F_lf, F_hf


class HybridNonlinear(_AbstractBandSplit):
    """HNL force model (K17 §2.5, module docstring): LF quasi-steady forces plus a
    :class:`~.unsteady.LinearUnsteady` model (self-excited RFA and its buffeting part; its static part is
    carried by the LF model) on the HF motion and HF wind, not modulated by α.  Build with
    :meth:`from_record`.

    Fields: ``lf_model`` (quasi-steady family), ``hf_model`` (:class:`~.unsteady.LinearUnsteady`),
    ``records``, ``dt``, ``f_cut``, ``motion_cutoff_hz`` as for :class:`BandSuperposition`.
    """

    lf_model: _QuasiSteadyFamily
    hf_model: AbstractForceModel  # a LinearUnsteady; __check_init__ says so by ValueError
    records: Array
    dt: float = eqx.field(static=True)
    f_cut: Array
    motion_cutoff_hz: float | None = eqx.field(static=True, default=None)

    def __check_init__(self):
        where = "HybridNonlinear."
        self._check_common(where)
        if not isinstance(self.hf_model, LinearUnsteady):
            raise ValueError(f"{where}hf_model must be a LinearUnsteady, got {type(self.hf_model).__name__}")

    @classmethod
    def from_record(cls, lf_model, hf_model, wind: TimeSeriesWind, *, f_cut: float | None = None,
                    vstar: float | None = None, width: float = 0.0,
                    motion_cutoff_hz: float | None = None) -> "HybridNonlinear":
        """As :meth:`BandSuperposition.from_record`, with the LU model as the HF model."""
        rec, dt, fc = _band_records(lf_model, wind, f_cut, vstar, width, "HybridNonlinear.from_record")
        return cls(lf_model, hf_model, rec, dt, fc, motion_cutoff_hz)

    def init(self, kin0: Kinematics, wind0: WindSample):
        st = self._init_motion(kin0)
        _, khf, _, hfw, _, _ = self._split(st, jnp.zeros((), kin0.q.dtype), kin0, wind0)
        st["se"] = self.hf_model.init(khf, hfw)
        return st

    def state_derivative(self, state, t, kin: Kinematics, wind: WindSample):
        klf, khf, _, hfw, _, _ = self._split(state, t, kin, wind)
        out = self._motion_derivative(klf)
        out["se"] = self.hf_model.state_derivative(state["se"], t, khf, hfw)
        return out

    def force_parts(self, state, t, kin: Kinematics, wind: WindSample):
        klf, khf, lfw, hfw, _, _ = self._split(state, t, kin, wind)
        F_lf = self.lf_model.forces(None, t, klf, lfw)
        F_hf = self.hf_model.self_excited(state["se"], t, khf, hfw) + self.hf_model.buffeting(state["se"], t, khf, hfw)
        return F_lf, F_hf
