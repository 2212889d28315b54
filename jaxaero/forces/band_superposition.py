"""Band superposition (D13 §3): the α-modulated rheological model of the high-frequency (HF) forces.

This module holds the **rheological HF part** (D13 Fig. 10, eqs. 15–16): every self-excited and
buffeting transfer is represented by mechanical elements of order 2, 1 and 0 placed in parallel and
driven at their base by the HF input ``c`` (a normalised motion ``y/B``, ``z/B``, ``θ`` or gust
``u/U``, ``w/U``); the force needed to impose ``c`` is the aerodynamic force coefficient.  The element
parameters are smooth functions of the low-frequency (LF) angle of attack α (D13 Fig. 12).  The full
LF/HF band-superposition model (corrected quasi-steady LF part, band split) is built on top of this.

Reduced time ``s = tU/B`` and reduced Laplace variable ``p = s_Laplace B/U`` (``p = iK`` for harmonic
input, ``K = Bω/U = 2π f*``, ``f* = fB/U = 1/V*``).  With primes for d/ds, the elements are

* **order 0** (spring ``k0``, dashpot ``c0``, mass ``m0`` moved with the base):
  ``F = k0 c + c0 c' + m0 c''``,                         ``T0 = k0 + c0 p + m0 p²``;
* **order 1** (spring ``k1`` in series with a dashpot, relaxation rate ``d1 > 0``; internal node x):
  ``x' = d1 (c − x)``, ``F = k1 (c − x)``,                 ``T1 = k1 p / (p + d1)``;
* **order 2** (mass ``m2`` on spring ``k2 > 0`` and dashpot ``r2 > 0`` per unit mass; mass position x):
  ``x'' = k2 (c − x) + r2 (c' − x')``, ``F = m2 x''``,      ``T2 = m2 p² (k2 + r2 p) / (p² + r2 p + k2)``.

At fixed α the model is linear time-invariant with the exact transfer function

    T*(f*, α) = T0 + Σ_i T1,i + Σ_j T2,j     at p = 2πi f*           (D13 eq. 16),

e.g. for the moment due to torsion ``M_se = ½ρU²B² T*_Mθ(α, f*) θ_HF`` with, in our conventions,
``T*_Mθ = K²(A3* + i A2*)`` (scanlan-up) ``= a3* − i (2π/V*) a2*`` (Zasso; :mod:`jaxaero.conventions`).

**Stability by construction**: the pole parameters ``d1``, ``k2``, ``r2`` are stored as unconstrained
raw values ``ρ`` and used as ``softplus(ρ(α))`` > 0 for every α (the sub-systems' poles ``−d1`` and the
roots of ``p² + r2 p + k2`` lie in the open left half-plane); the gains ``k0, c0, m0, k1, m2`` are signed
(a transfer may be a negative stiffness or damping).  Each parameter's α-dependence is the C² cubic
spline (not-a-knot; linear for two points, constant for one) through its values on a strictly increasing
α grid, held constant beyond it (``extrapolation="clamp"``) unless ``"linear"`` is chosen.  The
interpolation is on the raw values, so positivity holds everywhere.

Time-varying α (the LF angle) makes the model linear time-varying: the states are integrated with the
parameters at the instantaneous α, which produces the sub/super-harmonics ``f_HF ± f_LF`` of the HF
force (D13 §4.1).  All arrays may carry a batch shape (e.g. (3, 3) for the 9 self-excited transfers).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from jaxaero._validate import check_finite, is_concrete
from jaxaero.aero._spline import cubic_spline_eval
from jaxaero.aero.rational import matrices_to_fd
from jaxaero.forces.base import AbstractForceModel

__all__ = [
    "RheologicalParameters",
    "RheologicalSelfExcited",
    "RheologicalTransfer",
    "softplus_inverse",
    "quasi_steady_transfer",
    "quasi_steady_buffeting_transfer",
]

_GAINS = ("k0", "c0", "m0", "k1", "m2")
_POLES = ("d1", "k2", "r2")


def softplus_inverse(y: ArrayLike) -> Array:
    """Inverse of ``softplus`` for ``y > 0``: ``log(expm1(y))`` evaluated stably."""
    y = jnp.asarray(y, dtype=jnp.result_type(float))
    return y + jnp.log(-jnp.expm1(-y))


class RheologicalParameters(eqx.Module):
    """Element parameters at one angle of attack (physical values, poles already positive).

    Shapes ``(*lead, *batch)`` for ``k0, c0, m0`` and ``(*lead, *batch, n1)`` / ``(*lead, *batch, n2)`` for
    the order-1 (``k1``, ``d1``) / order-2 (``m2``, ``k2``, ``r2``) elements.
    """

    k0: Array
    c0: Array
    m0: Array
    k1: Array
    d1: Array
    m2: Array
    k2: Array
    r2: Array

    def transfer(self, p: ArrayLike) -> Array:
        """``T(p)`` for complex ``p`` broadcast against the batch (``p`` of shape ``(..., 1...)``)."""
        p = jnp.asarray(p)
        # explicit broadcasting of p and the parameters to one shape (no implicit rank promotion)
        shape = jnp.broadcast_shapes(p.shape, self.k0.shape)
        k0, c0, m0, p = (jnp.broadcast_to(a, shape) for a in (self.k0, self.c0, self.m0, p))
        k1, d1 = (jnp.broadcast_to(a, shape + self.k1.shape[-1:]) for a in (self.k1, self.d1))
        m2, k2, r2 = (jnp.broadcast_to(a, shape + self.m2.shape[-1:]) for a in (self.m2, self.k2, self.r2))
        T = k0 + c0 * p + m0 * p**2
        pe = p[..., None]
        T = T + jnp.sum(k1 * pe / (pe + d1), axis=-1)
        T = T + jnp.sum(m2 * pe**2 * (k2 + r2 * pe) / (pe**2 + r2 * pe + k2), axis=-1)
        return T


class RheologicalTransfer(eqx.Module):
    """Parallel order-0/1/2 rheological elements with α-dependent parameters (see module docstring).

    Fields (``na`` α points, batch shape ``b``; gains signed, ``*_raw`` unconstrained):
        alpha: (na,) strictly increasing mean angles of attack [rad].
        k0, c0, m0: (na, *b) order-0 spring, dashpot, mass (dimensionless, reduced time).
        k1: (na, *b, n1) order-1 spring; d1_raw: (na, *b, n1) with ``d1 = softplus(d1_raw)`` the rate.
        m2: (na, *b, n2) order-2 mass; k2_raw, r2_raw: (na, *b, n2) with ``k2 = softplus(k2_raw)``,
            ``r2 = softplus(r2_raw)`` the stiffness and damping per unit mass.
        extrapolation: ``"clamp"`` (default) or ``"linear"`` beyond the α grid.

    Build from physical values with :meth:`from_physical` (which rejects non-positive poles).
    """

    alpha: Float[Array, " na"]
    k0: Array
    c0: Array
    m0: Array
    k1: Array
    d1_raw: Array
    m2: Array
    k2_raw: Array
    r2_raw: Array
    extrapolation: str = eqx.field(static=True, default="clamp")

    def __check_init__(self):
        where = "RheologicalTransfer."
        if self.extrapolation not in ("clamp", "linear"):
            raise ValueError(f"{where}extrapolation must be 'clamp' or 'linear', got {self.extrapolation!r}")
        a = self.alpha
        if a.ndim != 1 or a.shape[0] < 1:
            raise ValueError(f"{where}alpha must be a non-empty 1-D grid; got shape {tuple(a.shape)}")
        na = a.shape[0]
        b = self.k0.shape[1:]
        for name in ("k0", "c0", "m0"):
            v = getattr(self, name)
            if v.shape != (na, *b):
                raise ValueError(f"{where}{name}: expected shape {(na, *b)}, got {tuple(v.shape)}")
        for group in (("k1", "d1_raw"), ("m2", "k2_raw", "r2_raw")):
            shp = getattr(self, group[0]).shape
            for name in group:
                v = getattr(self, name)
                if v.ndim != len(b) + 2 or v.shape[:-1] != (na, *b) or v.shape != shp:
                    raise ValueError(
                        f"{where}{name}: expected shape {(na, *b, 'n')} (same n as {group[0]}), got {tuple(v.shape)}"
                    )
        for name in ("alpha", "k0", "c0", "m0", "k1", "d1_raw", "m2", "k2_raw", "r2_raw"):
            check_finite(name, getattr(self, name), where)
        if is_concrete(a) and na > 1:
            ac = np.asarray(a)
            d = np.diff(ac)
            if np.any(d <= 0):
                i = int(np.argmax(d <= 0))
                raise ValueError(
                    f"{where}alpha grid must be strictly increasing: alpha[{i}] = {ac[i]!r}, "
                    f"alpha[{i + 1}] = {ac[i + 1]!r}"
                )

    @classmethod
    def from_physical(
        cls,
        alpha,
        *,
        k0=None,
        c0=None,
        m0=None,
        k1=None,
        d1=None,
        m2=None,
        k2=None,
        r2=None,
        batch_shape=(),
        extrapolation: str = "clamp",
    ) -> RheologicalTransfer:
        """Build from physical parameter values on the α grid.

        ``alpha`` (na,) (a scalar means one α: constant parameters); ``k0, c0, m0`` broadcast to
        (na, *batch_shape) (default 0); ``k1, d1`` to (na, *batch_shape, n1) and ``m2, k2, r2`` to
        (na, *batch_shape, n2) (n from the arrays' last axis; omit for no element of that order).
        Non-positive ``d1``, ``k2`` or ``r2`` (an unstable or marginal sub-system) raise ``ValueError``.
        """
        alpha = jnp.atleast_1d(jnp.asarray(alpha, dtype=float))
        na = alpha.shape[0]
        b = tuple(batch_shape)

        def gain(v):
            return jnp.broadcast_to(jnp.asarray(0.0 if v is None else v, dtype=float), (na, *b))

        def elem(vals, names):
            arrs = [None if v is None else jnp.asarray(v, dtype=float) for v in vals]
            if all(v is None for v in arrs):
                return [jnp.zeros((na, *b, 0)) for _ in vals]
            if any(v is None for v in arrs):
                raise ValueError(f"give all of {names} or none of them")
            n = max(int(v.shape[-1]) if v.ndim else 1 for v in arrs)
            return [jnp.broadcast_to(v if v.ndim else v[None], (na, *b, n)) for v in arrs]

        k1_, d1_ = elem((k1, d1), ("k1", "d1"))
        m2_, k2_, r2_ = elem((m2, k2, r2), ("m2", "k2", "r2"))
        for name, v in (("d1", d1_), ("k2", k2_), ("r2", r2_)):
            if is_concrete(v) and v.size:
                vc = np.asarray(v)
                bad = ~(vc > 0)
                if bad.any():
                    idx = tuple(int(i) for i in np.argwhere(bad)[0])
                    raise ValueError(
                        f"RheologicalTransfer: {name} must be > 0 for a stable sub-system, got "
                        f"{vc[idx]!r} at index {idx}"
                    )
        return cls(
            alpha, gain(k0), gain(c0), gain(m0), k1_, softplus_inverse(d1_), m2_, softplus_inverse(k2_),
            softplus_inverse(r2_), extrapolation,
        )

    # -- parameters -------------------------------------------------------------------------------

    @property
    def n1(self) -> int:
        return self.k1.shape[-1]

    @property
    def n2(self) -> int:
        return self.m2.shape[-1]

    @property
    def batch_shape(self) -> tuple:
        return tuple(self.k0.shape[1:])

    def _interp(self, y, alpha):
        alpha = jnp.asarray(alpha, dtype=y.dtype)
        if self.alpha.shape[0] == 1:
            return jnp.broadcast_to(y[0], alpha.shape + y.shape[1:])
        return cubic_spline_eval(self.alpha, y, alpha, extrapolation=self.extrapolation, name="alpha")

    def at(self, alpha) -> RheologicalParameters:
        """Physical parameters at angle(s) of attack ``alpha`` (shape ``lead``): arrays ``lead + batch (+ n)``."""
        names = (*_GAINS, *(n + "_raw" for n in _POLES))
        fields = [getattr(self, n) for n in names]
        na = self.alpha.shape[0]
        # one spline evaluation for all parameters (stacked along a flat trailing axis)
        flat = jnp.concatenate([f.reshape(na, -1) for f in fields], axis=1)
        vals = self._interp(flat, alpha)
        out, i = {}, 0
        lead = vals.shape[:-1]
        for n, f in zip(names, fields):
            size = int(np.prod(f.shape[1:], dtype=int))
            v = vals[..., i : i + size].reshape(lead + f.shape[1:])
            i += size
            out[n] = jax.nn.softplus(v) if n.endswith("_raw") else v
        return RheologicalParameters(**{(n.removesuffix("_raw")): v for n, v in out.items()})

    def transfer(self, K: ArrayLike, alpha) -> Array:
        """Exact transfer ``T(iK; α)`` (complex), ``K`` of any shape, ``alpha`` a scalar: returns
        ``K.shape + batch``.  D13's ``T*(f*, α)`` is ``transfer(2π f*, α)``."""
        K = jnp.asarray(K, dtype=float)
        prm = self.at(jnp.asarray(alpha, dtype=float))
        p = (1j * K).reshape(K.shape + (1,) * len(self.batch_shape))
        return prm.transfer(p)

    # -- time domain -------------------------------------------------------------------------------

    def init_state(self, c) -> dict:
        """Equilibrium state for a constant input ``c`` (shape ``lead + batch``): x1 = x2 = c, v2 = 0."""
        c = jnp.asarray(c)
        return {
            "x1": jnp.broadcast_to(c[..., None], c.shape + (self.n1,)),
            "x2": jnp.broadcast_to(c[..., None], c.shape + (self.n2,)),
            "v2": jnp.zeros(c.shape + (self.n2,), c.dtype),
        }

    def state_derivative(self, state: dict, c, c_s, alpha, rate) -> dict:
        """d(state)/dt in **physical** time for input ``c`` and its reduced-time derivative
        ``c_s = dc/ds`` at angle ``alpha`` (shape ``lead``); ``rate = U/B`` (1/s), ``ds/dt``, a scalar or broadcastable
        against ``lead + batch + (n,)``."""
        prm = self.at(alpha)
        rate = jnp.asarray(rate)
        ce, cse = jnp.asarray(c)[..., None], jnp.asarray(c_s)[..., None]
        x1, x2, v2 = state["x1"], state["x2"], state["v2"]
        dx1 = prm.d1 * (ce - x1)
        dv2 = prm.k2 * (ce - x2) + prm.r2 * (cse - v2)
        return {"x1": rate * dx1, "x2": rate * v2, "v2": rate * dv2}

    def output(self, state: dict, c, c_s, c_ss, alpha) -> Array:
        """Force coefficient realised by the elements (shape ``lead + batch``) for input ``c`` with
        reduced-time derivatives ``c_s``, ``c_ss`` at angle ``alpha``."""
        prm = self.at(alpha)
        c, c_s, c_ss = jnp.asarray(c), jnp.asarray(c_s), jnp.asarray(c_ss)
        ce, cse = c[..., None], c_s[..., None]
        x1, x2, v2 = state["x1"], state["x2"], state["v2"]
        F = prm.k0 * c + prm.c0 * c_s + prm.m0 * c_ss
        F = F + jnp.sum(prm.k1 * (ce - x1), axis=-1)
        F = F + jnp.sum(prm.m2 * (prm.k2 * (ce - x2) + prm.r2 * (cse - v2)), axis=-1)
        return F


def _bcast_rate(rate, ndim_extra):
    rate = jnp.asarray(rate)
    return rate.reshape(rate.shape + (1,) * ndim_extra)


class RheologicalSelfExcited(AbstractForceModel):
    """Self-excited HF forces from the 9 rheological transfers (rows D, L, M; columns y/B, z/B, θ):

        F̂_i = Σ_j T_ij(p; α_LF) q̂_j,   F = ½ρU²B (F̂_D, F̂_L, B F̂_M),   q̂ = (y/B, z/B, θ),

    integrated in time with the parameters at the instantaneous LF angle of attack
    ``α_LF = alpha_static + arctan(w/(U + u))``: the wind sample handed to this model is read as the
    **LF wind** (it sets α; it does not drive these transfers) and the kinematics as the **HF motion**.
    With a steady wind the model is the LTI model of transfer ``T(iK; alpha_static)`` (exact harmonic
    response; :meth:`flutter_derivatives`).

    Fields: ``transfer`` (:class:`RheologicalTransfer` with batch shape (3, 3)); ``B`` chord (m);
    ``rho`` air density (kg/m³); ``alpha_static`` mean angle [rad].
    """

    transfer: RheologicalTransfer
    B: float
    rho: float = 1.25
    alpha_static: float = 0.0

    def __check_init__(self):
        if self.transfer.batch_shape != (3, 3):
            raise ValueError(
                f"RheologicalSelfExcited.transfer must have batch shape (3, 3), got {self.transfer.batch_shape}"
            )
        for name in ("B", "rho"):
            v = getattr(self, name)
            if is_concrete(v) and not (np.isfinite(float(v)) and float(v) > 0):
                raise ValueError(f"RheologicalSelfExcited.{name} must be > 0, got {v!r}")

    def _alpha(self, wind):
        return self.alpha_static + jnp.arctan2(wind.w, wind.U + wind.u)

    def _inputs(self, kin, wind):
        scale = jnp.array([self.B, self.B, 1.0], dtype=kin.q.dtype).reshape((1,) * (kin.q.ndim - 1) + (3,))
        rate = wind.U / self.B
        r = rate[..., None]
        qh = kin.q / scale
        qs = kin.qdot / scale / r
        qss = kin.qddot / scale / r**2
        expand = lambda v: jnp.broadcast_to(v[..., None, :], v.shape[:-1] + (3, 3))
        return expand(qh), expand(qs), expand(qss), rate

    def init(self, kin, wind):
        c, _, _, _ = self._inputs(kin, wind)
        return self.transfer.init_state(c)

    def state_derivative(self, state, t, kin, wind):
        c, cs, _, rate = self._inputs(kin, wind)
        return self.transfer.state_derivative(state, c, cs, self._alpha(wind), _bcast_rate(rate, 3))

    def forces(self, state, t, kin, wind):
        c, cs, css, _ = self._inputs(kin, wind)
        Fh = jnp.sum(self.transfer.output(state, c, cs, css, self._alpha(wind)), axis=-1)
        norm = 0.5 * self.rho * wind.U**2 * self.B
        scale = jnp.array([1.0, 1.0, self.B], dtype=Fh.dtype).reshape((1,) * (Fh.ndim - 1) + (3,))
        return Fh * norm[..., None] * scale

    def flutter_derivatives(self, K: ArrayLike, alpha=None) -> Array:
        """Scanlan-up FDs ``K.shape + (3, 6)`` of the model at fixed α (default ``alpha_static``):
        ``T(iK; α) = K² (S_FD + i D_FD)``."""
        alpha = self.alpha_static if alpha is None else alpha
        K = jnp.asarray(K, dtype=float)
        T = self.transfer.transfer(K, alpha)
        K2 = (K**2)[..., None, None]
        return matrices_to_fd(jnp.real(T) / K2, jnp.imag(T) / K2)


def quasi_steady_transfer(coefficients, alpha_grid, centre=0.25, lag=(0.3, 0.6)) -> RheologicalTransfer:
    """A self-excited transfer bank (rows D, L, M; columns y/B, z/B, θ) consistent with quasi-steady theory
    at K → 0 on the angle-of-attack grid ``alpha_grid`` (rad): at each α the LQS stiffness (C′ on the θ
    column) and damping (−2C on the y column, −S on z, ``centre``·S on θ, with S = (C_D′ − C_L, C_L′ + C_D,
    C_M′)) plus an order-1 lag on the θ column of L and M with gain ``−lag[0]·C′`` and rate ``lag[1]``
    (reduced time).  A qualitative HF model for band superposition where no measured rheological
    parameters exist (the construction of the D13 reproduction notebook)."""
    a = jnp.atleast_1d(jnp.asarray(alpha_grid, dtype=float))
    C, dC = coefficients(a), coefficients.derivative(a)
    S = jnp.stack([dC[:, 0] - C[:, 1], dC[:, 1] + C[:, 0], dC[:, 2]], -1)
    k0 = jnp.zeros((a.size, 3, 3)).at[:, :, 2].set(dC)
    c0 = jnp.zeros((a.size, 3, 3)).at[:, :, 0].set(-2 * C).at[:, :, 1].set(-S).at[:, :, 2].set(centre * S)
    k1 = jnp.zeros((a.size, 3, 3, 1)).at[:, 1:, 2, 0].set(-lag[0] * dC[:, 1:])
    d1 = jnp.full((a.size, 3, 3, 1), lag[1])
    return RheologicalTransfer.from_physical(a, k0=k0, c0=c0, k1=k1, d1=d1, batch_shape=(3, 3))


def quasi_steady_buffeting_transfer(coefficients, alpha_grid) -> RheologicalTransfer:
    """Buffeting transfers (rows D, L, M; columns u/U, v/U, w/U) of quasi-steady theory at each α of
    ``alpha_grid`` (rad): 2C on u, (C_D′ − C_L, C_L′ + C_D, C_M′) on w (K17 eq. 6's buffeting matrix)."""
    a = jnp.atleast_1d(jnp.asarray(alpha_grid, dtype=float))
    C, dC = coefficients(a), coefficients.derivative(a)
    k0 = jnp.zeros((a.size, 3, 3)).at[:, :, 0].set(2 * C)
    k0 = k0.at[:, :, 2].set(jnp.stack([dC[:, 0] - C[:, 1], dC[:, 1] + C[:, 0], dC[:, 2]], -1))
    return RheologicalTransfer.from_physical(a, k0=k0, batch_shape=(3, 3))
