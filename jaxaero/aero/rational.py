"""Roger rational-function approximation (RFA) of the self-excited section forces and its lag states.

Non-dimensional form (K17 eqs. 7–8, M25 eqs. 5–8).  With
``q̂ = (y/B, z/B, θ)`` the section motion and ``F̂ = (D/(½ρU²B), L/(½ρU²B), M/(½ρU²B²))`` the forces
(signs of :mod:`jaxaero.conventions`: y along wind, z and L up, θ and M nose-up), the self-excited forces
in the Laplace domain of the dimensionless time ``τ = tU/B`` are

    F̂(p) = Q(p) q̂(p),      Q(p) = A1 + A2 p + A3 p² + Σ_n A_{n+3} p / (p + d_n),

``A_k`` real (3, 3) matrices (rows D, L, M; columns y/B, z/B, θ) and ``d_n > 0`` the dimensionless lag
poles.  For harmonic motion ``p = iK`` (``K = Bω/U``), and the relation to the scanlan-up flutter
derivatives is ``Q(iK) = K² (S_FD + i D_FD)`` with ``S_FD``/``D_FD`` the "stiffness"/"damping" arrangement
of the 18 FDs (:func:`fd_to_matrices`)::

    S_FD = [[P4, P6, P3], [H6, H4, H3], [A6, A4, A3]],    D_FD = [[P1, P5, P2], [H5, H1, H2], [A5, A1, A2]].

State-space realisation in physical time: lag states ``x_n = p/(p + d_n) q̂`` obey
``ẋ_n = q̂̇ − (U/B) d_n x_n`` and ``F̂ = A1 q̂ + (B/U) A2 q̂̇ + (B/U)² A3 q̂̈ + Σ A_{n+3} x_n``.
:mod:`jaxaero.flutter` builds the modal system matrix from these terms.

The flat plate with R.T. Jones' two-lag approximation of Theodorsen's function is
:func:`flat_plate_jones` (exact algebra from Theodorsen's lift and moment about mid-chord).
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Complex, Float

from jaxaero._validate import ArrayInput, check_finite, check_positive
from jaxaero.aero.derivatives import AbstractFlutterDerivatives
from jaxaero.aero.theodorsen import theodorsen

__all__ = [
    "AdmittanceRFA",
    "JONES_COEFFICIENTS",
    "RationalFlutterDerivatives",
    "RationalFunctionApproximation",
    "fd_to_matrices",
    "fit_theodorsen_lags",
    "flat_plate_fitted",
    "flat_plate_jones",
    "flat_plate_rational",
    "matrices_to_fd",
    "rational_basis",
    "solve_rational_coefficients",
]

#: R.T. Jones' two-lag approximation C(k) ≈ 1 − 0.165 ik/(ik + 0.0455) − 0.335 ik/(ik + 0.3)
#: (NACA Report 681; docs/reference-values.md#jones), as (amplitudes, poles in k).
JONES_COEFFICIENTS = ((0.165, 0.335), (0.0455, 0.3))

# (row, column) -> FD index (1-based) of the stiffness and damping arrangements.
_STIFF_IDX = np.array([[4, 6, 3], [6, 4, 3], [6, 4, 3]]) - 1
_DAMP_IDX = np.array([[1, 5, 2], [5, 1, 2], [5, 1, 2]]) - 1


def fd_to_matrices(fd: Float[ArrayLike, "*s 3 6"]) -> tuple[Array, Array]:
    """Scanlan-up FDs (..., 3, 6) → (S_FD, D_FD), each (..., 3, 3) with columns (y, z, θ)."""
    fd = jnp.asarray(fd)
    rows = np.arange(3)[:, None]
    return fd[..., rows, _STIFF_IDX], fd[..., rows, _DAMP_IDX]


def matrices_to_fd(stiff: Float[ArrayLike, "*s 3 3"], damp: Float[ArrayLike, "*s 3 3"]) -> Array:
    """Inverse of :func:`fd_to_matrices`: (S_FD, D_FD) → scanlan-up FDs (..., 3, 6)."""
    stiff = jnp.asarray(stiff)
    damp = jnp.asarray(damp)
    out = jnp.zeros(stiff.shape[:-2] + (3, 6), jnp.result_type(stiff, damp))
    rows = np.arange(3)[:, None] * np.ones((1, 3), int)
    out = out.at[..., rows, _STIFF_IDX].set(stiff)
    out = out.at[..., rows, _DAMP_IDX].set(damp)
    return out


class RationalFunctionApproximation(eqx.Module):
    """Roger RFA ``Q(p) = A1 + A2 p + A3 p² + Σ_n A_{n+3} p/(p + d_n)`` (see module docstring).

    Fields:
        A: (3 + n_lags, 3, 3) real coefficient matrices (dimensionless; rows D, L, M; columns y/B, z/B, θ).
        d: (n_lags,) dimensionless poles ``d_n > 0`` (in ``p = sB/U``).
    """

    A: Float[Array, "k 3 3"]
    d: Float[Array, " lags"]

    def __init__(self, A: ArrayInput, d: ArrayInput):
        self.A = jnp.asarray(A, dtype=float)
        self.d = jnp.asarray(d, dtype=float).reshape(-1)

    def __check_init__(self):
        if self.A.ndim != 3 or self.A.shape[1:] != (3, 3) or self.A.shape[0] < 3:
            raise ValueError(
                f"RationalFunctionApproximation.A: expected shape (3 + n_lags, 3, 3), got {tuple(self.A.shape)}"
            )
        if self.A.shape[0] != 3 + self.d.shape[0]:
            raise ValueError(
                f"RationalFunctionApproximation: A has {self.A.shape[0] - 3} lag matrices but d has "
                f"{self.d.shape[0]} poles"
            )
        check_finite("A", self.A, "RationalFunctionApproximation.")
        if self.d.shape[0]:
            check_positive("d", self.d, "RationalFunctionApproximation.")

    @property
    def n_lags(self) -> int:
        return self.d.shape[0]

    def __call__(self, p: ArrayLike) -> Array:
        """Complex Q(p) of shape p.shape + (3, 3)."""
        p = jnp.asarray(p)
        pe = p[..., None, None]
        shape = p.shape + (3, 3)
        A0, A1, A2 = (jnp.broadcast_to(a, shape) for a in self.A[:3])
        pe = jnp.broadcast_to(pe, shape)
        Q = A0 + A1 * pe + A2 * pe**2
        if self.n_lags:
            pl = jnp.broadcast_to(p[..., None], p.shape + self.d.shape)
            frac = pl / (pl + jnp.broadcast_to(self.d, pl.shape))  # (..., lags)
            Q = Q + jnp.einsum("...n,nij->...ij", frac, self.A[3:])
        return Q

    def flutter_derivatives(self, K: ArrayLike) -> Array:
        """Scanlan-up FDs (K.shape + (3, 6)) of the RFA for harmonic motion, ``Q(iK) = K²(S + iD)``."""
        K = jnp.asarray(K, dtype=float)
        Q = self(jax.lax.complex(jnp.zeros_like(K), K))  # p = iK
        K2 = (K**2)[..., None, None]
        return matrices_to_fd(jnp.real(Q) / K2, jnp.imag(Q) / K2)


class RationalFlutterDerivatives(AbstractFlutterDerivatives):
    """Flutter derivatives of an RFA, ``fd(K) = rfa.flutter_derivatives(K)`` (exact for harmonic motion):
    the frequency-domain view of the same aerodynamics as the state-space (lag-state) route."""

    rfa: RationalFunctionApproximation

    def __call__(self, K: ArrayLike) -> Array:
        return self.rfa.flutter_derivatives(K)


def flat_plate_rational(amplitudes, poles_k) -> RationalFunctionApproximation:
    """Thin flat plate (rotation about mid-chord) with Theodorsen's function approximated by
    ``C(k) ≈ 1 − Σ a_n ik/(ik + b_n)``.

    Theodorsen's lift and moment (b = B/2, a = 0), written with z and L up and θ nose-up and
    non-dimensionalised as in the module docstring, are ``Q(p) = Q_nc(p) + C(p) W(p)`` with

        Q_nc[L] = (0, −(π/2)p², (π/2)p),   Q_nc[M] = (0, 0, −(π/8)p − (π/64)p²),
        W[L] = 2π (0, −p, 1 + p/4),        W[M] = (π/2)(0, −p, 1 + p/4),

    and ``ik/(ik + b) = p/(p + 2b)``.  Writing W = W0 + W1 p and using
    ``p/(p + d)(W0 + W1 p) = W1 p + (W0 − d W1) p/(p + d)`` gives the Roger form exactly:
    A1 = W0, A2 = Q_nc,1 + (1 − Σa_n) W1, A3 = Q_nc,2, A_{n+3} = −a_n (W0 − d_n W1), d_n = 2 b_n.
    Quasi-steady limit: A1[L, θ] = 2π = C_L′, A1[M, θ] = π/2 = C_M′.
    """
    a = np.asarray(amplitudes, dtype=float).reshape(-1)
    d = 2.0 * np.asarray(poles_k, dtype=float).reshape(-1)
    pi = math.pi
    W0 = np.zeros((3, 3))
    W1 = np.zeros((3, 3))
    W0[1, 2], W1[1, 1], W1[1, 2] = 2 * pi, -2 * pi, 2 * pi / 4
    W0[2, 2], W1[2, 1], W1[2, 2] = pi / 2, -pi / 2, (pi / 2) / 4
    Qnc1 = np.zeros((3, 3))
    Qnc2 = np.zeros((3, 3))
    Qnc1[1, 2] = pi / 2
    Qnc2[1, 1] = -pi / 2
    Qnc1[2, 2] = -pi / 8
    Qnc2[2, 2] = -pi / 64
    A = [W0, Qnc1 + (1.0 - a.sum()) * W1, Qnc2]
    A += [-an * (W0 - dn * W1) for an, dn in zip(a, d)]
    return RationalFunctionApproximation(np.stack(A), d)


def flat_plate_jones() -> RationalFunctionApproximation:
    """Flat plate with R.T. Jones' two-lag approximation of Theodorsen's C(k) (two lag poles)."""
    return flat_plate_rational(*JONES_COEFFICIENTS)


def rational_basis(p: Array, d: Array, terms: tuple[int, ...] = ()) -> Complex[Array, "m nb"]:
    """Complex basis of the rational form ``Σ_{j ∈ terms} C_j p^j + Σ_n C_n p/(p + d_n)``.

    ``p`` (m,) complex Laplace variable (``p = iK`` for harmonic data), ``d`` (n,) poles > 0, ``terms``
    the polynomial powers kept (Roger: (0, 1, 2); Theodorsen/admittance: (0,); a fixed constant: ()).
    Returns (m, len(terms) + n): the polynomial columns first, then the lag columns ``p/(p + d_n)``.
    """
    cols = [p**j for j in terms]
    poly = jnp.stack(cols, axis=-1) if cols else jnp.zeros(p.shape + (0,), p.dtype)
    lag = p[:, None] / (p[:, None] + d[None, :].astype(p.dtype))
    return jnp.concatenate([poly, lag], axis=-1)


def solve_rational_coefficients(
    p: Array, d: Array, Y: Array, w: Array, terms: tuple[int, ...] = ()
) -> tuple[Float[Array, "nb e"], Complex[Array, "m e"]]:
    """Real coefficients of :func:`rational_basis` fitted to complex data for *given* poles.

    Weighted linear least squares ``min_C Σ_m w_m |Φ(p_m) C − Y_m|²`` over real ``C`` (the real and
    imaginary parts stacked, ``[Re Φ; Im Φ] C ≈ [Re Y; Im Y]``), solved by the normal equations of the
    column-scaled basis (Cholesky; columns such as p² and p/(p + d) differ by orders of magnitude).
    Cheap and smoothly differentiable with respect to the poles (variable projection in
    :mod:`identification.rational` differentiates through it).

    Args:
        p: (m,) complex Laplace variable; d: (n,) poles; Y: (m, e) complex data; w: (m,) weights ≥ 0.
        terms: polynomial powers kept.

    Returns:
        (coefficients (len(terms) + n, e), residuals fit − Y (m, e)).
    """
    Phi = rational_basis(p, d, terms)
    sw = jnp.sqrt(w)[:, None]
    Ar = jnp.concatenate([sw * Phi.real, sw * Phi.imag], axis=0)
    br = jnp.concatenate([sw * Y.real, sw * Y.imag], axis=0)
    scale = jnp.sqrt(jnp.sum(Ar**2, axis=0))
    scale = jnp.where(scale > 0, scale, 1.0)
    As = Ar / scale[None, :]
    L = jnp.linalg.cholesky(As.T @ As)
    c = jax.scipy.linalg.cho_solve((L, True), As.T @ br) / scale[:, None]
    return c, Phi @ c - Y


def fit_theodorsen_lags(poles_k=(0.02, 0.08, 0.25, 0.8), k=None) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares amplitudes a_n of ``C(k) ≈ 1 − Σ a_n ik/(ik + b_n)`` for given poles ``b_n`` (in k),
    fitted to Theodorsen's C(k) (:func:`jaxaero.aero.theodorsen.theodorsen`) on ``k`` (default 200
    log-spaced points in [0.01, 5]).

    The constant is fixed at C(0) = 1 (the quasi-steady limit), so the problem is linear in the real
    a_n: :func:`solve_rational_coefficients` with ``terms=()`` on the data ``C(k) − 1`` (``p = ik``).
    The same solve, with the poles optimised too, is :func:`identification.rational.fit_theodorsen`.
    Returns (a, b) for :func:`flat_plate_rational`.  Computed in JAX's default precision: float64 when
    x64 is enabled (tests, CLI, notebooks); with float32 the amplitudes are good to ~1e-5 relative.
    """
    b = np.asarray(poles_k, dtype=float).reshape(-1)
    check_positive("poles_k", b, "fit_theodorsen_lags: ")
    k = np.geomspace(0.01, 5.0, 200) if k is None else np.asarray(k, dtype=float)
    check_positive("k", k, "fit_theodorsen_lags: ")
    C = np.asarray(theodorsen(k))
    p = jnp.asarray(1j * k)
    c, _ = solve_rational_coefficients(p, jnp.asarray(b), jnp.asarray((C - 1.0)[:, None]), jnp.ones(k.shape), ())
    return -np.asarray(c[:, 0]), b


def flat_plate_fitted(poles_k=(0.02, 0.08, 0.25, 0.8)) -> RationalFunctionApproximation:
    """Flat plate with a least-squares multi-lag fit of Theodorsen's C(k) (:func:`fit_theodorsen_lags`)."""
    return flat_plate_rational(*fit_theodorsen_lags(poles_k))


class AdmittanceRFA(eqx.Module):
    """Rational approximation of the buffeting admittances (M25 eq. 12), one per (force, wind component):

        χ_jc(p) = C0_jc + Σ_n C_{n, jc} p/(p + e_n),     p = iK = iωB/U,  e_n > 0 shared poles,

    rows j = (D, L, M), columns c = (u, v, w).  The buffeting force is F_b,j = Σ_c Bw_jc χ_jc ∗ c with
    Bw the quasi-steady buffeting matrix (K17 eq. 8).  Realisation without wind derivatives: with
    low-pass states ż_{n,c} = (U/B) e_n (c − z_{n,c}), p/(p + e_n) c = c − z_{n,c}.

    Fields: ``C`` (1 + n, 3, 3) real; ``e`` (n,) poles > 0.  ``AdmittanceRFA.unit()`` is χ ≡ 1.
    """

    C: Float[Array, "k 3 3"]
    e: Float[Array, " lags"]

    def __init__(self, C: ArrayInput, e: ArrayInput):
        self.C = jnp.asarray(C, dtype=float)
        self.e = jnp.asarray(e, dtype=float).reshape(-1)

    def __check_init__(self):
        if self.C.ndim != 3 or self.C.shape[1:] != (3, 3) or self.C.shape[0] != 1 + self.e.shape[0]:
            raise ValueError(
                f"AdmittanceRFA.C: expected shape (1 + n_lags, 3, 3) = ({1 + self.e.shape[0]}, 3, 3), "
                f"got {tuple(self.C.shape)}"
            )
        check_finite("C", self.C, "AdmittanceRFA.")
        if self.e.shape[0]:
            check_positive("e", self.e, "AdmittanceRFA.")

    @classmethod
    def unit(cls) -> "AdmittanceRFA":
        return cls(jnp.ones((1, 3, 3)), jnp.zeros((0,)))

    @property
    def n_lags(self) -> int:
        return self.e.shape[0]

    def __call__(self, p: ArrayLike) -> Array:
        """Complex χ(p), shape p.shape + (3, 3)."""
        p = jnp.asarray(p)
        shape = p.shape + (3, 3)
        out = jnp.broadcast_to(self.C[0], shape) + 0j * jnp.broadcast_to(p[..., None, None], shape)
        if self.n_lags:
            pl = jnp.broadcast_to(p[..., None], p.shape + self.e.shape)
            frac = pl / (pl + jnp.broadcast_to(self.e, pl.shape))
            out = out + jnp.einsum("...n,nij->...ij", frac, self.C[1:])
        return out
