"""Univariate and bivariate polynomial fits of static coefficients, free or constrained (C22 §2.3).

Polynomials
-----------
* :class:`Polynomial1D`     ``C(θ) = Σ_j c_j θ^j``                         (θ in rad)
* :class:`BivariatePolynomial` ``P(β, θ) = Σ_{i≤n_β} Σ_{j≤n_θ} c_ij β^i θ^j`` (β, θ in rad; C22 eq. 15,
  "maximum degree" per variable: a β²θ² monomial belongs to degree (2, 2)).

The coefficient vector is ordered as C22 eq. 17 (``c00, c01, …, c10, …``, θ fastest), and the design
matrix ``A`` is C22 eq. 16; the data vector ``b`` is eq. 18.  Angles are in **radians** everywhere in
this module (names end in ``_rad``); degrees are refused (an angle beyond the admissible range raises
and suggests ``numpy.deg2rad``).

Least squares
-------------
``min ‖A x − b‖²`` subject to linear equality constraints ``C x = d`` (values and derivatives of P on
points or on whole β- or θ-lines, :class:`Constraint`; C22 Table 2 in :func:`costa2022_constraints`)
and optional inequalities ``G x ≥ h`` (e.g. P ≥ 0 on a grid, :func:`grid_inequalities`).

* ``method="nullspace"`` (default, exact): SVD of C gives a particular solution x_p = C⁺d and an
  orthonormal null-space basis Z; then z = argmin ‖A Z z − (b − A x_p)‖ by QR, x = x_p + Z z.  The
  equalities hold to machine precision.  Redundant (linearly dependent but consistent) constraints —
  e.g. Table 2's entries marked ᶜ, or a β-line and a θ-line constraint meeting at a corner — are
  detected by the SVD rank and absorbed (``redundant="drop"``) or refused (``redundant="error"``).
* ``method="kkt"`` (exact): the KKT system ``[[2AᵀA, Cᵀ], [C, 0]] [x; λ] = [2Aᵀb; d]`` on an independent
  subset of the constraint rows (QR with column pivoting of Cᵀ).
* ``method="optax"``: the same problem by gradient descent with the shared loop
  :func:`identification.fit.minimise` (Adam phase + L-BFGS) on the null-space coordinates z, with
  Jacobi (column) scaling; equalities are exact by construction (x = x_p + Z z).

Inequalities are handled by a penalised solve (quadratic exterior penalty μ‖max(0, h − Gx)‖² with a μ
continuation, through :func:`identification.fit.minimise`) followed by an exact active-set polish: the
near-active rows are added to the equalities, the KKT multipliers are checked (λ ≥ 0), rows with λ < 0
are released and violated rows added, until the KKT conditions hold — the result is then the exact QP
solution (compared against SciPy ``trust-constr`` in the tests).

Every solve is written in ``jax.numpy`` on top of host-side structural decisions (ranks, null spaces,
active sets), so a fit is differentiable with respect to the data ``b`` (and the data angles): e.g.
``jax.jacobian(lambda b: fit_bivariate(..., b, ...).polynomial.coefficients)``.

Errors (``ValueError`` naming the field and value): degree too high for the data (rank-deficient
A Z), inconsistent constraints, redundant constraints with ``redundant="error"``, angles outside
range or apparently in degrees, mismatched shapes, non-finite data.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
from jaxtyping import Array, Float

from jaxaero._repr import result_repr
from jaxaero._validate import check_float64

from .fit import minimise

__all__ = [
    "Polynomial1D",
    "BivariatePolynomial",
    "Constraint",
    "FitResult",
    "r_squared",
    "design_matrix",
    "constraint_matrix",
    "fit_univariate",
    "fit_bivariate",
    "constrained_lstsq",
    "grid_inequalities",
    "costa2022_constraints",
    "COSTA2022_TABLE2",
    "COEFFICIENTS_6",
    "COSTA2022_DEGREES",
    "SKEW_DOMAIN",
    "SKEW_DATA_HULL",
    "BoxBound",
    "bernstein_matrix",
    "bernstein_enclosure",
    "smoothness_matrix",
    "CrossValidation",
    "cross_validate_smoothness",
    "surface_range",
]

COEFFICIENTS_6 = ("Cx", "Cy", "Cz", "Crx", "Cry", "Crz")
#: C22 §2.3.4: the "max" degree of the constrained fits, 3 for C_x and 4 for the other five, used for
#: both variables (n_β, n_θ) (C22 eq. 15: a maximum degree per variable).
COSTA2022_DEGREES = {"Cx": (3, 3), "Cy": (4, 4), "Cz": (4, 4), "Crx": (4, 4), "Cry": (4, 4), "Crz": (4, 4)}
_HALF_PI = 0.5 * math.pi


# ------------------------------------------------------------------------------------------------
# Polynomials
# ------------------------------------------------------------------------------------------------


def _falling(n: int, k: int) -> float:
    """n (n−1) … (n−k+1): the factor of d^k/dx^k x^n (0 when k > n)."""
    if k > n:
        return 0.0
    out = 1.0
    for m in range(n, n - k, -1):
        out *= m
    return out


def _powers(x, n: int, d: int = 0):
    """Columns d^d/dx^d x^p for p = 0..n, shape x.shape + (n+1,); jnp, differentiable in x."""
    x = jnp.asarray(x, dtype=float)
    cols = []
    for p in range(n + 1):
        f = _falling(p, d)
        cols.append(jnp.zeros_like(x) if f == 0.0 else f * x ** (p - d))
    return jnp.stack(cols, axis=-1)


class Polynomial1D(eqx.Module):
    """``C(θ) = Σ_j c_j θ^j`` with θ in rad; ``coefficients`` (deg + 1,) ascending, per rad^j."""

    coefficients: Float[Array, " p"]

    def __init__(self, coefficients):
        self.coefficients = jnp.atleast_1d(jnp.asarray(coefficients, dtype=float))

    def __check_init__(self):
        if np.ndim(self.coefficients) != 1:
            raise ValueError(f"Polynomial1D.coefficients: expected 1-D, got shape {np.shape(self.coefficients)}")

    @property
    def degree(self) -> int:
        return self.coefficients.shape[0] - 1

    def __call__(self, theta_rad):
        return self.derivative(theta_rad, 0)

    def derivative(self, theta_rad, order: int = 1):
        """d^order C/dθ^order (per rad^order) at ``theta_rad``."""
        return _powers(theta_rad, self.degree, order) @ self.coefficients


class BivariatePolynomial(eqx.Module):
    """``P(β, θ) = Σ_ij c_ij β^i θ^j`` (C22 eq. 15), β and θ in rad.

    ``coefficients`` (n_β + 1, n_θ + 1): entry [i, j] multiplies β^i θ^j.  ``ravel()`` order is C22
    eq. 17.  Evaluation broadcasts ``beta_rad`` against ``theta_rad``.
    """

    coefficients: Float[Array, "nb nt"]

    def __init__(self, coefficients):
        self.coefficients = jnp.asarray(coefficients, dtype=float)

    def __check_init__(self):
        if np.ndim(self.coefficients) != 2:
            raise ValueError(
                f"BivariatePolynomial.coefficients: expected shape (n_beta+1, n_theta+1), got "
                f"{np.shape(self.coefficients)}"
            )

    @property
    def degree(self) -> tuple[int, int]:
        return self.coefficients.shape[0] - 1, self.coefficients.shape[1] - 1

    def __call__(self, beta_rad, theta_rad):
        return self.derivative(beta_rad, theta_rad, 0, 0)

    def derivative(self, beta_rad, theta_rad, d_beta: int = 0, d_theta: int = 0):
        """∂^{d_β+d_θ} P / ∂β^{d_β} ∂θ^{d_θ} at (β, θ) (per rad^{d_β+d_θ})."""
        nb, nt = self.degree
        b, t = jnp.broadcast_arrays(jnp.asarray(beta_rad, dtype=float), jnp.asarray(theta_rad, dtype=float))
        pb = _powers(b, nb, d_beta)
        pt = _powers(t, nt, d_theta)
        return jnp.einsum("...i,ij,...j->...", pb, self.coefficients, pt)

    def section(self, beta_rad) -> Polynomial1D:
        """The univariate polynomial θ ↦ P(β0, θ) at fixed ``beta_rad``."""
        return Polynomial1D(_powers(jnp.asarray(beta_rad, dtype=float), self.degree[0]) @ self.coefficients)


# ------------------------------------------------------------------------------------------------
# Constraints
# ------------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Constraint:
    """A linear constraint on ∂^{d_β+d_θ}P/∂β^{d_β}∂θ^{d_θ}:

    * both ``beta_rad`` and ``theta_rad`` given: at the point (β0, θ0);
    * ``beta_rad`` None: on the whole line θ = θ0 (for every β) — one equation per power of β;
    * ``theta_rad`` None: on the whole line β = β0 (for every θ).

    ``sense`` is ``"eq"`` (= value), ``"ge"`` (≥ value) or ``"le"`` (≤ value); inequalities must be
    point constraints.  ``label`` names it in error messages (e.g. ``"Table 2 No. 8"``).
    For a univariate fit only ``theta_rad`` / ``d_theta`` matter (``beta_rad`` must be None or 0).
    """

    beta_rad: float | None = None
    theta_rad: float | None = None
    value: float = 0.0
    d_beta: int = 0
    d_theta: int = 0
    sense: str = "eq"
    label: str = ""

    def __post_init__(self):
        where = f"Constraint{'(' + self.label + ')' if self.label else ''}."
        if self.sense not in ("eq", "ge", "le"):
            raise ValueError(f"{where}sense must be 'eq', 'ge' or 'le', got {self.sense!r}")
        for name in ("d_beta", "d_theta"):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or v < 0:
                raise ValueError(f"{where}{name} must be a non-negative int, got {v!r}")
        if self.beta_rad is None and self.theta_rad is None:
            raise ValueError(f"{where}give beta_rad, theta_rad or both (a constraint on the whole plane is "
                             "not a boundary condition)")
        if self.beta_rad is not None:
            _check_angle("beta_rad", self.beta_rad, math.pi, where)
        if self.theta_rad is not None:
            _check_angle("theta_rad", self.theta_rad, _HALF_PI, where)
        if not np.isfinite(self.value):
            raise ValueError(f"{where}value must be finite, got {self.value!r}")
        if self.sense != "eq" and (self.beta_rad is None or self.theta_rad is None):
            raise ValueError(f"{where}inequality constraints must be point constraints (give beta_rad and "
                             "theta_rad; use grid_inequalities for a region)")

    def describe(self) -> str:
        if self.label:
            return self.label
        b = "β" if self.beta_rad is None else f"{math.degrees(self.beta_rad):g}°"
        t = "θ" if self.theta_rad is None else f"{math.degrees(self.theta_rad):g}°"
        d = "" if self.d_beta == self.d_theta == 0 else f"∂^({self.d_beta},{self.d_theta})"
        op = {"eq": "=", "ge": "≥", "le": "≤"}[self.sense]
        return f"{d}P({b}, {t}) {op} {self.value:g}"


def _check_angle(name, value, limit, where):
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{where}{name}: non-finite angle {value!r}")
    bad = np.abs(arr) > limit * (1 + 1e-12)
    if bad.any():
        v = arr[bad].flat[0] if arr.ndim else float(arr)
        raise ValueError(
            f"{where}{name}: {v!r} is outside [−{limit:.6g}, {limit:.6g}] rad; angles are in radians here "
            "(did you pass degrees? use numpy.deg2rad)"
        )


def constraint_matrix(constraints: Sequence[Constraint], degree) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Rows (C, d) of the linear equations the constraints impose on the coefficient vector
    (C22 eq. 17 order), with one label per row.  ``degree`` is (n_β, n_θ), or an int n_θ for a
    univariate fit (n_β = 0).  Inequality constraints give rows with their sense flipped to ``≥``."""
    nb, nt = (0, int(degree)) if np.ndim(degree) == 0 else (int(degree[0]), int(degree[1]))
    n = (nb + 1) * (nt + 1)
    rows, vals, labels = [], [], []
    for c in constraints:
        sign = -1.0 if c.sense == "le" else 1.0
        # derivative factors of each monomial power
        if c.beta_rad is not None:
            fb = np.array([_falling(i, c.d_beta) * (c.beta_rad ** (i - c.d_beta) if i >= c.d_beta else 0.0)
                           for i in range(nb + 1)])
        if c.theta_rad is not None:
            ft = np.array([_falling(j, c.d_theta) * (c.theta_rad ** (j - c.d_theta) if j >= c.d_theta else 0.0)
                           for j in range(nt + 1)])
        if c.beta_rad is not None and c.theta_rad is not None:
            rows.append(sign * np.outer(fb, ft).ravel())
            vals.append(sign * c.value)
            labels.append(c.describe())
        elif c.beta_rad is None:  # line θ = θ0, all β: one equation per remaining power of β
            if nb == 0 and c.d_beta > 0:
                continue
            for i in range(c.d_beta, nb + 1):
                r = np.zeros((nb + 1, nt + 1))
                r[i] = _falling(i, c.d_beta) * ft
                rows.append(r.ravel())
                vals.append(c.value if i == c.d_beta else 0.0)
                labels.append(f"{c.describe()} [β^{i - c.d_beta} term]")
        else:  # line β = β0, all θ
            for j in range(c.d_theta, nt + 1):
                r = np.zeros((nb + 1, nt + 1))
                r[:, j] = fb * _falling(j, c.d_theta)
                rows.append(r.ravel())
                vals.append(c.value if j == c.d_theta else 0.0)
                labels.append(f"{c.describe()} [θ^{j - c.d_theta} term]")
    C = np.array(rows, dtype=float).reshape(len(rows), n)
    return C, np.array(vals, dtype=float), labels


def grid_inequalities(beta_rad, theta_rad, bound: float = 0.0, sense: str = "ge", d_beta=0, d_theta=0,
                      label: str = "") -> list[Constraint]:
    """Point inequalities ∂P(β_k, θ_l) ≥ bound (or ≤) on the tensor grid ``beta_rad`` × ``theta_rad``."""
    out = []
    for b in np.atleast_1d(np.asarray(beta_rad, dtype=float)):
        for t in np.atleast_1d(np.asarray(theta_rad, dtype=float)):
            out.append(Constraint(float(b), float(t), bound, d_beta, d_theta, sense,
                                  label or f"P({math.degrees(b):.3g}°, {math.degrees(t):.3g}°) {sense} {bound:g}"))
    return out


# C22 Table 2: constraint numbers adopted per coefficient (a superscript ᶜ marks the redundant ones;
# they are kept, the solver absorbs redundancy).  Values in the local structural system.
COSTA2022_TABLE2 = {
    "Cx": (1, 4, 5, 9, 10),
    "Cy": (2, 3, 4, 5, 8, 10),
    "Cz": (3, 6, 7, 8, 9, 10),
    "Crx": (2, 3, 4, 5, 8, 10),
    "Cry": (1, 4, 5, 9, 10),
    "Crz": (1, 2, 3, 4, 5),
}


def _table2_constraint(no: int) -> Constraint:
    h = _HALF_PI
    lab = f"C22 Table 2 No. {no}"
    return {
        1: Constraint(0.0, None, 0.0, label=lab + ": P(0°, θ) = 0"),
        2: Constraint(h, None, 0.0, label=lab + ": P(90°, θ) = 0"),
        3: Constraint(h, 0.0, 0.0, label=lab + ": P(90°, 0°) = 0"),
        4: Constraint(None, -h, 0.0, label=lab + ": P(β, −90°) = 0"),
        5: Constraint(None, h, 0.0, label=lab + ": P(β, 90°) = 0"),
        6: Constraint(None, -h, -1.9, label=lab + ": P(β, −90°) = −1.9"),
        7: Constraint(None, h, 1.9, label=lab + ": P(β, 90°) = 1.9"),
        8: Constraint(0.0, None, 0.0, d_beta=1, label=lab + ": ∂P/∂β(0°, θ) = 0"),
        9: Constraint(h, None, 0.0, d_beta=1, label=lab + ": ∂P/∂β(90°, θ) = 0"),
        10: Constraint(h, 0.0, 0.0, d_beta=1, label=lab + ": ∂P/∂β(90°, 0°) = 0"),
    }[no]


def costa2022_constraints(name: str) -> list[Constraint]:
    """The C22 Table 2 boundary constraints of coefficient ``name`` (one of Cx, Cy, Cz, Crx, Cry, Crz)
    on the domain β ∈ [0°, 90°], θ ∈ [−90°, 90°], for a section with a vertical (xz) symmetry plane."""
    if name not in COSTA2022_TABLE2:
        raise ValueError(f"name: unknown coefficient {name!r}; choose one of {list(COSTA2022_TABLE2)}")
    return [_table2_constraint(no) for no in COSTA2022_TABLE2[name]]


# ------------------------------------------------------------------------------------------------
# Least squares
# ------------------------------------------------------------------------------------------------


def r_squared(values, predicted):
    """Coefficient of determination R² = 1 − Σ(b − b̂)² / Σ(b − mean b)²."""
    b = jnp.asarray(values, dtype=float)
    r = b - jnp.asarray(predicted, dtype=float)
    return 1.0 - jnp.sum(r**2) / jnp.sum((b - jnp.mean(b)) ** 2)


def design_matrix(degree, theta_rad, beta_rad=None):
    """C22 eq. 16: rows (β_k^i θ_k^j) in eq. 17 order; univariate (θ_k^j) when ``beta_rad`` is None."""
    if beta_rad is None:
        return _design_1d(int(degree), jnp.asarray(theta_rad, dtype=float))
    return _design_2d((int(degree[0]), int(degree[1])), jnp.asarray(theta_rad, dtype=float),
                      jnp.asarray(beta_rad, dtype=float))


@functools.partial(jax.jit, static_argnums=0)
def _design_1d(n, theta_rad):
    return _powers(theta_rad, n)


@functools.partial(jax.jit, static_argnums=0)
def _design_2d(degree, theta_rad, beta_rad):
    nb, nt = degree
    pb = _powers(beta_rad, nb)
    pt = _powers(theta_rad, nt)
    return (pb[..., :, None] * pt[..., None, :]).reshape(pb.shape[:-1] + ((nb + 1) * (nt + 1),))


@jax.jit
def _nullspace_solve(A, b, d, pinv, Z):
    xp = pinv @ d
    Q, R = jnp.linalg.qr(A @ Z)
    z = jax.scipy.linalg.solve_triangular(R, Q.T @ (b - A @ xp))
    return xp + Z @ z


def _rank(s: np.ndarray, shape) -> int:
    if s.size == 0 or s[0] == 0:
        return 0
    tol = max(shape) * np.finfo(float).eps * s[0] * 10
    return int(np.sum(s > tol))


class _EqualityStructure(eqx.Module):
    """Host-side decomposition of C x = d: particular-solution map and null-space basis."""

    pinv: np.ndarray = eqx.field(static=True)  # (n, k): x_p = pinv @ d
    Z: np.ndarray = eqx.field(static=True)  # (n, n − r) orthonormal null space
    rank: int = eqx.field(static=True)


def _equality_structure(C, d, labels, where, redundant):
    n = C.shape[1]
    if C.shape[0] == 0:
        return np.zeros((n, 0)), np.eye(n), 0
    U, s, Vt = np.linalg.svd(C, full_matrices=True)
    r = _rank(s, C.shape)
    pinv = Vt[:r].T @ np.diag(1 / s[:r]) @ U[:, :r].T
    xp = pinv @ d
    mis = C @ xp - d
    scale = 1.0 + np.abs(d).max(initial=0.0) + np.abs(C).max() * np.abs(xp).max(initial=0.0)
    if np.abs(mis).max(initial=0.0) > 1e-9 * scale:
        k = int(np.argmax(np.abs(mis)))
        raise ValueError(
            f"{where}constraints are inconsistent: no polynomial of this degree satisfies them all; the "
            f"closest fails {labels[k]!r} by {mis[k]:.3e} (rank {r} of {C.shape[0]} rows)"
        )
    if r < C.shape[0] and redundant == "error":
        raise ValueError(
            f"{where}constraints are redundant (rank-deficient): {C.shape[0]} equations of rank {r}; "
            "remove the dependent ones or pass redundant='drop'"
        )
    return pinv, Vt[r:].T, r


def constrained_lstsq(A, b, C=None, d=None, *, labels=None, method="nullspace", redundant="drop",
                      where="constrained_lstsq: ", optax_steps=200, lbfgs_steps=500):
    """Solve min ‖A x − b‖² s.t. C x = d (see module docstring for ``method``).  Returns (x, info).

    ``A`` (m, n), ``b`` (m,), ``C`` (k, n), ``d`` (k,).  ``info``: dict with ``rank`` (of C),
    ``n_constraints``, ``converged``.  Differentiable w.r.t. ``A``, ``b`` and ``d``."""
    A = jnp.asarray(A, dtype=float)
    b = jnp.asarray(b, dtype=float)
    n = A.shape[1]
    C = np.zeros((0, n)) if C is None else np.asarray(C, dtype=float).reshape(-1, n)
    d = jnp.zeros(C.shape[0]) if d is None else jnp.asarray(d, dtype=float)
    # traced constraint values (differentiating w.r.t. d): structure from C alone, consistency unchecked
    d_host = np.asarray(d) if _concrete(d) else None
    labels = labels or [f"row {i}" for i in range(C.shape[0])]
    if method not in ("nullspace", "kkt", "optax"):
        raise ValueError(f"{where}method must be 'nullspace', 'kkt' or 'optax', got {method!r}")
    if redundant not in ("drop", "error"):
        raise ValueError(f"{where}redundant must be 'drop' or 'error', got {redundant!r}")
    if d_host is None:
        d_host = np.zeros(C.shape[0])  # traced constraint values: structure from C alone
    pinv, Z, r = _equality_structure(C, d_host, labels, where, redundant)
    # identifiability of the reduced problem
    if _concrete(A):
        AZ_host = np.asarray(A) @ Z
        if Z.shape[1] > 0:
            s = np.linalg.svd(AZ_host, compute_uv=False)
            rz = _rank(s, AZ_host.shape)
            if rz < Z.shape[1]:
                raise ValueError(
                    f"{where}degree too high for the data: after the {r} independent constraints, "
                    f"{Z.shape[1]} polynomial coefficients remain free but the data determine only {rz} "
                    f"({A.shape[0]} data points); lower the degree or add data/constraints"
                )
    info = {"rank": r, "n_constraints": C.shape[0], "converged": True}
    xp = jnp.asarray(pinv) @ d
    if Z.shape[1] == 0:
        return xp, info
    Zj = jnp.asarray(Z)
    if method == "nullspace":
        return _nullspace_solve(A, b, d, jnp.asarray(pinv), Zj), info
    AZ = A @ Zj
    rhs = b - A @ xp
    if method == "kkt":
        if r:
            # independent subset of constraint rows by QR with column pivoting of Cᵀ
            import scipy.linalg

            _, _, piv = scipy.linalg.qr(C.T, pivoting=True, mode="economic")
            keep = np.sort(piv[:r])
        else:
            keep = np.zeros(0, dtype=int)
        Ck = jnp.asarray(C[keep])
        dk = d[keep]
        H = 2 * A.T @ A
        K = jnp.block([[H, Ck.T], [Ck, jnp.zeros((len(keep), len(keep)))]])
        sol = jnp.linalg.solve(K, jnp.concatenate([2 * A.T @ b, dk]))
        return sol[:n], info
    # optax: gradient descent on the scaled null-space coordinates through the shared loop
    scale = 1.0 / jnp.linalg.norm(AZ, axis=0)
    M = AZ * scale[None, :]
    norm = jnp.sum(rhs**2) + 1e-300

    def loss(s, M, rhs):
        return jnp.sum((M @ s - rhs) ** 2) / norm

    res = minimise(loss, jnp.zeros(M.shape[1]), args=(M, rhs), optimiser=optax.adam(1e-2), steps=optax_steps,
                   lbfgs_steps=lbfgs_steps, gtol=1e-15, ftol=0.0)
    info["converged"] = res.converged
    info["n_steps"] = res.n_steps
    return xp + Zj @ (scale * res.params), info


def _concrete(x) -> bool:
    return not any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree_util.tree_leaves(x))


def _solve_with_inequalities(A, b, C, d, labels, G, h, glabels, where, redundant, max_iter=50):
    """Exact QP min ‖Ax − b‖², Cx = d, Gx ≥ h: penalised warm start (shared loop) + active-set polish."""
    A_h, b_h = np.asarray(A), np.asarray(b)
    pinv, Z, _ = _equality_structure(C, np.asarray(d), labels, where, redundant)
    xp = pinv @ np.asarray(d)
    AZ = A_h @ Z
    col = 1.0 / np.linalg.norm(AZ, axis=0)
    M = jnp.asarray(AZ * col)
    rhs = jnp.asarray(b_h - A_h @ xp)
    GZ = jnp.asarray(G @ Z * col)
    gres = jnp.asarray(h - G @ xp)
    norm = float(np.sum(np.asarray(rhs) ** 2)) + 1e-300
    gscale = 1.0 / max(np.abs(h).max(initial=0.0), np.abs(b_h).max(), 1e-12)

    def loss(s, mu):
        viol = jax.nn.relu(gres - GZ @ s) * gscale
        return jnp.sum((M @ s - rhs) ** 2) / norm + mu * jnp.sum(viol**2)

    @jax.jit
    def continuation(s0):  # μ continuation, one compiled loop (warm starts)
        def body(s, mu):
            return minimise(loss, s, args=(mu,), lbfgs_steps=300, gtol=1e-13, ftol=0.0).params, None

        return jax.lax.scan(body, s0, jnp.array([1e0, 1e2, 1e4, 1e6, 1e8]))[0]

    s = continuation(jnp.zeros(M.shape[1]))
    x = xp + Z @ (col * np.asarray(s))
    slack = G @ x - h
    tol = 1e-8 * (1 + np.abs(h).max(initial=0.0))
    active = set(np.flatnonzero(slack < tol).tolist())
    for _ in range(max_iter):
        act = sorted(active)
        Cw = np.vstack([C, G[act]]) if act else C
        dw = np.concatenate([d, h[act]]) if act else np.asarray(d)
        x, _ = constrained_lstsq(A_h, b_h, Cw, dw, labels=list(labels) + [glabels[i] for i in act],
                                 where=where, redundant="drop")
        x = np.asarray(x)
        # multipliers: 2Aᵀ(Ax − b) = Cᵀν + G_wᵀλ  (λ ≥ 0 at a minimum with Gx ≥ h)
        grad = 2 * A_h.T @ (A_h @ x - b_h)
        mult = np.linalg.lstsq(Cw.T, grad, rcond=None)[0] if Cw.shape[0] else np.zeros(0)
        lam = mult[C.shape[0]:]
        slack = G @ x - h
        viol = np.flatnonzero(slack < -tol)
        neg = [act[k] for k in np.flatnonzero(lam < -1e-9 * (1 + np.abs(lam).max(initial=0.0)))]
        if not len(viol) and not neg:
            break
        if neg:
            active.discard(neg[int(np.argmin([lam[act.index(i)] for i in neg]))])
        for i in viol:
            active.add(int(i))
    else:
        raise ValueError(f"{where}inequality active-set iteration did not converge in {max_iter} iterations")
    act = sorted(active)
    Cw = np.vstack([C, G[act]]) if act else C
    dw = jnp.concatenate([jnp.asarray(d), jnp.asarray(h[act])]) if act else jnp.asarray(d)
    x, info = constrained_lstsq(A, b, Cw, dw, where=where, redundant="drop")
    info["active_inequalities"] = [glabels[i] for i in act]
    return x, info


class FitResult(eqx.Module):
    """A fitted polynomial with its diagnostics.

    Fields: ``polynomial`` (:class:`Polynomial1D` or :class:`BivariatePolynomial`); ``r2`` (R² on the
    fitted data); ``residuals`` (b − P at the data); ``constraint_violation`` (max |C x − d| of the
    equalities, and of max(0, h − Gx) of the inequalities); ``n_constraints``/``constraint_rank``
    (equation rows and their rank); ``method``; ``converged``; ``active_inequalities`` (labels).
    """

    polynomial: eqx.Module
    r2: Float[Array, ""]
    residuals: Float[Array, " m"]
    constraint_violation: Float[Array, ""]
    n_constraints: int = eqx.field(static=True)
    constraint_rank: int = eqx.field(static=True)
    method: str = eqx.field(static=True)
    converged: object = True
    active_inequalities: tuple = eqx.field(static=True, default=())

    __repr__ = result_repr(units={"r2": "(-)"}, skip=("residuals",))

    def __call__(self, *args):
        return self.polynomial(*args)


def _check_data(where, values, *angles):
    v = np.asarray(jax.lax.stop_gradient(values)) if _concrete(values) else None
    if v is not None:
        if v.ndim != 1:
            raise ValueError(f"{where}values: expected a 1-D array, got shape {v.shape}")
        if not np.all(np.isfinite(v)):
            i = int(np.flatnonzero(~np.isfinite(v))[0])
            raise ValueError(f"{where}values: non-finite value {v[i]!r} at index {i}")
    for name, a, lim in angles:
        if np.shape(a) != np.shape(values):
            raise ValueError(f"{where}{name}: shape {np.shape(a)} differs from values {np.shape(values)}")
        if _concrete(a):
            _check_angle(name, np.asarray(a), lim, where)


def _check_degree(where, name, deg):
    if not isinstance(deg, (int, np.integer)) or deg < 0:
        raise ValueError(f"{where}{name} must be a non-negative int, got {deg!r}")


def _finish(where, poly, A, b, x, C, d, G, h, info, method):
    pred = A @ x
    viol = jnp.asarray(0.0)
    if C.shape[0]:
        viol = jnp.max(jnp.abs(jnp.asarray(C) @ x - d))
    if G is not None and G.shape[0]:
        viol = jnp.maximum(viol, jnp.max(jax.nn.relu(jnp.asarray(h) - jnp.asarray(G) @ x)))
    return FitResult(poly, r_squared(b, pred), b - pred, viol, info["n_constraints"], info["rank"], method,
                     info.get("converged", True), tuple(info.get("active_inequalities", ())))


def _fit(where, A, b, degree, constraints, method, redundant, bounds=(), penalty=None):
    """``penalty`` (p, n) rows L appended to the least squares (‖Ax − b‖² + ‖Lx‖²); ``bounds`` BoxBound."""
    eqs = [c for c in constraints if c.sense == "eq"]
    ineqs = [c for c in constraints if c.sense != "eq"]
    C, d, labels = constraint_matrix(eqs, degree)
    if penalty is not None:
        A = jnp.concatenate([A, jnp.asarray(penalty)])
        b = jnp.concatenate([b, jnp.zeros(penalty.shape[0])])
    if ineqs or bounds:
        if method != "nullspace":
            raise ValueError(f"{where}method: inequality constraints use the penalised/active-set solver; "
                             f"leave method='nullspace', got {method!r}")
        G, h, glabels = constraint_matrix(ineqs, degree) if ineqs else (np.zeros((0, C.shape[1])), np.zeros(0), [])
        for bd in bounds:
            Gb, hb, lb = bd.rows(degree)
            G, h, glabels = np.vstack([G, Gb]), np.concatenate([h, hb]), glabels + lb
        x, info = _solve_with_inequalities(A, b, C, d, labels, G, h, glabels, where, redundant)
        return x, C, d, G, h, info
    x, info = constrained_lstsq(A, b, C, d, labels=labels, method=method, redundant=redundant, where=where)
    return x, C, d, None, None, info


def fit_univariate(theta_rad, values, degree: int, constraints: Sequence[Constraint] = (), *,
                   method: str = "nullspace", redundant: str = "drop", allow_float32: bool = False) -> FitResult:
    """Least-squares C(θ) = Σ_j c_j θ^j of ``degree`` to ``values`` at ``theta_rad`` (rad), optionally
    constrained (:class:`Constraint` with ``theta_rad``/``d_theta``).  Used for the C22 2D approach and
    the cosine rule (the five β = 0 points).  Float64 required unless ``allow_float32`` (the
    Vandermonde-type design matrix is ill-conditioned; rank decisions need double precision)."""
    where = "fit_univariate: "
    check_float64("fit_univariate", "polynomial fitting", allow_float32=allow_float32)
    _check_degree(where, "degree", degree)
    _check_data(where, values, ("theta_rad", theta_rad, _HALF_PI))
    for c in constraints:
        if c.beta_rad not in (None, 0.0) or c.d_beta:
            raise ValueError(f"{where}constraints: {c.describe()!r} involves β; a univariate fit has only θ")
    A = design_matrix(degree, theta_rad)
    b = jnp.asarray(values, dtype=float)
    x, C, d, G, h, info = _fit(where, A, b, degree, constraints, method, redundant)
    return _finish(where, Polynomial1D(x), A, b, x, C, d, G, h, info, method)


def fit_bivariate(beta_rad, theta_rad, values, degree, constraints: Sequence[Constraint] = (), *,
                  method: str = "nullspace", redundant: str = "drop", allow_float32: bool = False,
                  bounds: Sequence[BoxBound] = (), smoothness: float = 0.0, smoothness_domain=None) -> FitResult:
    """Least-squares P(β, θ) of maximum degree ``degree = (n_β, n_θ)`` (C22 eqs. 15–18) to ``values``
    at (``beta_rad``, ``theta_rad``), free or constrained (e.g. ``costa2022_constraints("Cz")``).
    β ∈ [−π, π] and θ ∈ [−π/2, π/2] in rad.  Float64 required unless ``allow_float32``.

    Options for the surface away from the data: ``bounds`` (:class:`BoxBound`: sign / positivity / box
    conditions guaranteed on a whole (β, θ) box by Bernstein coefficients) and ``smoothness`` λ ≥ 0,
    the weight of the Tikhonov penalty λ xᵀR x with R the thin-plate energy of P on
    ``smoothness_domain`` (default :data:`SKEW_DOMAIN`; :func:`smoothness_matrix`); choose λ by
    :func:`cross_validate_smoothness`.  ``r2`` and ``residuals`` are those of the data alone."""
    where = "fit_bivariate: "
    if not (np.isfinite(smoothness) and smoothness >= 0):
        raise ValueError(f"{where}smoothness must be a non-negative finite weight, got {smoothness!r}")
    for bd in bounds:
        if not isinstance(bd, BoxBound):
            raise ValueError(f"{where}bounds: expected BoxBound items, got {bd!r}")
    check_float64("fit_bivariate", "polynomial fitting", allow_float32=allow_float32)
    if np.ndim(degree) != 1 or len(degree) != 2:
        raise ValueError(f"{where}degree must be a pair (n_beta, n_theta), got {degree!r}")
    _check_degree(where, "degree[0] (n_beta)", degree[0])
    _check_degree(where, "degree[1] (n_theta)", degree[1])
    _check_data(where, values, ("beta_rad", beta_rad, math.pi), ("theta_rad", theta_rad, _HALF_PI))
    A = design_matrix(degree, theta_rad, beta_rad)
    b = jnp.asarray(values, dtype=float)
    penalty = None
    if smoothness > 0:
        penalty = _penalty_rows(smoothness_matrix(degree, *(smoothness_domain or SKEW_DOMAIN)), smoothness)
    x, C, d, G, h, info = _fit(where, A, b, tuple(degree), constraints, method, redundant, tuple(bounds), penalty)
    coeffs = jnp.reshape(jnp.asarray(x), (degree[0] + 1, degree[1] + 1))
    return _finish(where, BivariatePolynomial(coeffs), A, b, x, C, d, G, h, info, method)


# ------------------------------------------------------------------------------------------------
# Whole-domain conditions (Bernstein enclosure), smoothness regularisation, cross-validation, range
# ------------------------------------------------------------------------------------------------

#: The C22 application domain of the skew-wind fits: β ∈ [0°, 90°], θ ∈ [−10°, 10°] (rad).
SKEW_DOMAIN = ((0.0, _HALF_PI), (-math.radians(10.0), math.radians(10.0)))
#: The hull of the C22 wind-tunnel data: β ≤ 50°, |θ| ≤ 3° (rad).
SKEW_DATA_HULL = ((0.0, math.radians(50.0)), (-math.radians(3.0), math.radians(3.0)))


def _interval(name, r, where):
    a, b = (float(v) for v in r)
    if not (np.isfinite(a) and np.isfinite(b) and a < b):
        raise ValueError(f"{where}{name}: expected an interval (lo, hi) with lo < hi, got {r!r}")
    return a, b


def _bernstein_1d(n: int, a: float, b: float, m: int) -> np.ndarray:
    """(m+1, n+1) map from monomial coefficients in x ∈ [a, b] to the degree-m (m ≥ n) Bernstein
    coefficients in u = (x − a)/(b − a) ∈ [0, 1]: x^i = Σ_k C(i,k) a^{i−k} (b−a)^k u^k, then
    b_k = Σ_{i ≤ min(k, n)} C(k, i)/C(m, i) a_i (the degree-elevated Bernstein form)."""
    S = np.zeros((n + 1, n + 1))  # u-coefficients from x-coefficients
    for i in range(n + 1):
        for k in range(i + 1):
            S[k, i] = math.comb(i, k) * a ** (i - k) * (b - a) ** k
    E = np.zeros((m + 1, n + 1))
    for k in range(m + 1):
        for i in range(min(k, n) + 1):
            E[k, i] = math.comb(k, i) / math.comb(m, i)
    return E @ S


def bernstein_matrix(degree, beta_range=SKEW_DOMAIN[0], theta_range=SKEW_DOMAIN[1], elevation: int = 0) -> np.ndarray:
    """Rows mapping the coefficient vector (C22 eq. 17 order) of a degree-(n_β, n_θ) polynomial to its
    tensor-product Bernstein coefficients of degree (n_β + e, n_θ + e) on the box ``beta_range`` ×
    ``theta_range`` (rad), e = ``elevation``.  Convex-hull property: on the box,
    min_k b_k ≤ P ≤ max_k b_k — so ``b ≥ lo`` (``≤ hi``) is a *sufficient* condition for P ≥ lo
    (≤ hi) everywhere in the box (not only at grid points), and the enclosure tightens as O(1/e)
    with the elevation.  The corner coefficients are the corner values of P."""
    where = "bernstein_matrix: "
    nb, nt = int(degree[0]), int(degree[1])
    if not isinstance(elevation, (int, np.integer)) or elevation < 0:
        raise ValueError(f"{where}elevation must be a non-negative int, got {elevation!r}")
    a, b = _interval("beta_range", beta_range, where)
    c, d = _interval("theta_range", theta_range, where)
    return np.kron(_bernstein_1d(nb, a, b, nb + elevation), _bernstein_1d(nt, c, d, nt + elevation))


def bernstein_enclosure(polynomial, beta_range=SKEW_DOMAIN[0], theta_range=SKEW_DOMAIN[1], elevation: int = 8):
    """Certified (lo, hi) with lo ≤ P(β, θ) ≤ hi on the whole box (min/max Bernstein coefficient)."""
    x = np.asarray(polynomial.coefficients, dtype=float).ravel()
    bern = bernstein_matrix(polynomial.degree, beta_range, theta_range, elevation) @ x
    return float(bern.min()), float(bern.max())


@dataclasses.dataclass(frozen=True)
class BoxBound:
    """``lower ≤ P(β, θ) ≤ upper`` on the whole box ``beta_rad`` × ``theta_rad`` (rad, intervals;
    default the C22 domain β ∈ [0°, 90°], θ ∈ [−10°, 10°]), imposed through the sufficient condition
    lower ≤ b_k ≤ upper on the Bernstein coefficients of degree elevation ``elevation``
    (:func:`bernstein_matrix`): guaranteed over the continuum, slightly conservative (the gap closes
    as the elevation grows).  Either bound may be None (a sign condition: ``upper=0`` for P ≤ 0)."""

    lower: float | None = None
    upper: float | None = None
    beta_rad: tuple = SKEW_DOMAIN[0]
    theta_rad: tuple = SKEW_DOMAIN[1]
    elevation: int = 4
    label: str = ""

    def __post_init__(self):
        where = f"BoxBound{'(' + self.label + ')' if self.label else ''}."
        if self.lower is None and self.upper is None:
            raise ValueError(f"{where}give lower, upper or both")
        for name in ("lower", "upper"):
            v = getattr(self, name)
            if v is not None and not np.isfinite(v):
                raise ValueError(f"{where}{name} must be finite, got {v!r}")
        if self.lower is not None and self.upper is not None and not self.lower < self.upper:
            raise ValueError(f"{where}lower must be < upper, got {self.lower!r} ≥ {self.upper!r}")
        a, b = _interval("beta_rad", self.beta_rad, where)
        c, d = _interval("theta_rad", self.theta_rad, where)
        _check_angle("beta_rad", np.array([a, b]), math.pi, where)
        _check_angle("theta_rad", np.array([c, d]), _HALF_PI, where)
        if not isinstance(self.elevation, (int, np.integer)) or self.elevation < 0:
            raise ValueError(f"{where}elevation must be a non-negative int, got {self.elevation!r}")

    def rows(self, degree):
        """(G, h, labels) with G x ≥ h the Bernstein conditions."""
        Bm = bernstein_matrix(degree, self.beta_rad, self.theta_rad, self.elevation)
        lab = self.label or (f"{self.lower}" if self.lower is not None else "") + " ≤ P ≤ " + (
            f"{self.upper}" if self.upper is not None else "")
        G, h, labels = [], [], []
        if self.lower is not None:
            G.append(Bm)
            h.append(np.full(Bm.shape[0], self.lower))
            labels += [f"{lab} [Bernstein {k} ≥ {self.lower:g}]" for k in range(Bm.shape[0])]
        if self.upper is not None:
            G.append(-Bm)
            h.append(np.full(Bm.shape[0], -self.upper))
            labels += [f"{lab} [Bernstein {k} ≤ {self.upper:g}]" for k in range(Bm.shape[0])]
        return np.vstack(G), np.concatenate(h), labels


def smoothness_matrix(degree, beta_range=SKEW_DOMAIN[0], theta_range=SKEW_DOMAIN[1]) -> np.ndarray:
    """R (n, n), symmetric positive semi-definite, with xᵀR x = ∫∫ (P_uu² + 2 P_uv² + P_vv²) du dv the
    thin-plate bending energy of P over the box in normalised coordinates u = (β − β_a)/(β_b − β_a),
    v = (θ − θ_a)/(θ_b − θ_a) ∈ [0, 1] (so the two angles weigh alike although the θ range is ~9×
    narrower).  Exact: Gauss–Legendre quadrature with n_β + 1 × n_θ + 1 nodes integrates the squared
    second derivatives exactly.  Its null space is the planes a + bβ + cθ."""
    where = "smoothness_matrix: "
    nb, nt = int(degree[0]), int(degree[1])
    a, b = _interval("beta_range", beta_range, where)
    c, d = _interval("theta_range", theta_range, where)
    gu, wu = np.polynomial.legendre.leggauss(nb + 1)
    gv, wv = np.polynomial.legendre.leggauss(nt + 1)
    u, v = 0.5 * (gu + 1), 0.5 * (gv + 1)
    W = np.outer(0.5 * wu, 0.5 * wv).ravel()
    bb, tt = np.meshgrid(a + (b - a) * u, c + (d - c) * v, indexing="ij")
    R = np.zeros(((nb + 1) * (nt + 1),) * 2)
    for db, dt, wgt in ((2, 0, 1.0), (1, 1, 2.0), (0, 2, 1.0)):
        rows = np.asarray(_design_derivative((nb, nt), bb.ravel(), tt.ravel(), db, dt))
        rows = rows * (b - a) ** db * (d - c) ** dt  # chain rule to the normalised coordinates
        R += wgt * rows.T @ (W[:, None] * rows)
    return 0.5 * (R + R.T)


def _design_derivative(degree, beta_rad, theta_rad, d_beta, d_theta):
    nb, nt = degree
    pb = _powers(jnp.asarray(beta_rad), nb, d_beta)
    pt = _powers(jnp.asarray(theta_rad), nt, d_theta)
    return (pb[..., :, None] * pt[..., None, :]).reshape(pb.shape[:-1] + ((nb + 1) * (nt + 1),))


def _penalty_rows(R, weight):
    """L with LᵀL = weight R (symmetric square root), so the penalty is an appended least-squares block."""
    w, V = np.linalg.eigh(R)
    return np.sqrt(weight * np.clip(w, 0.0, None))[:, None] * V.T


@dataclasses.dataclass(frozen=True)
class CrossValidation:
    """Leave-one-out cross-validation of the smoothness weight (:func:`cross_validate_smoothness`).

    ``weights`` (n_w,) candidate weights; ``cv_rms`` (n_w,) RMS leave-one-out prediction error;
    ``fit_rms`` (n_w,) RMS residual of the full fit; ``best_weight`` the minimiser of ``cv_rms``."""

    weights: np.ndarray
    cv_rms: np.ndarray
    fit_rms: np.ndarray
    best_weight: float


def cross_validate_smoothness(beta_rad, theta_rad, values, degree, constraints: Sequence[Constraint] = (),
                              weights=None, *, domain=SKEW_DOMAIN) -> CrossValidation:
    """Choose the weight λ of the smoothness penalty λ xᵀR x (:func:`smoothness_matrix` on ``domain``)
    by leave-one-out cross-validation of the equality-constrained fit: for each λ in ``weights``
    (default 0 and 10^−8 … 10^0), refit without point k and predict it, for every k.  The equality
    constraints are exact in every fold (same null space); inequality/box conditions are not part of
    the CV (apply them at the chosen weight).  Returns :class:`CrossValidation`."""
    where = "cross_validate_smoothness: "
    _check_data(where, values, ("beta_rad", beta_rad, math.pi), ("theta_rad", theta_rad, _HALF_PI))
    weights = np.concatenate([[0.0], np.logspace(-8, 0, 17)]) if weights is None else np.asarray(weights, float)
    if weights.ndim != 1 or weights.size == 0 or np.any(weights < 0) or not np.all(np.isfinite(weights)):
        raise ValueError(f"{where}weights: expected non-negative finite values, got {weights!r}")
    degree = (int(degree[0]), int(degree[1]))
    eqs = [c for c in constraints if c.sense == "eq"]
    if len(eqs) != len(constraints):
        raise ValueError(f"{where}constraints: only equalities take part in the cross-validation")
    C, d, labels = constraint_matrix(eqs, degree)
    pinv, Z, _ = _equality_structure(C, d, labels, where, "drop")
    xp = pinv @ d
    A = np.asarray(design_matrix(degree, theta_rad, beta_rad))
    b = np.asarray(values, dtype=float)
    R = smoothness_matrix(degree, *domain)
    m = A.shape[0]
    cv, fr = np.zeros(weights.size), np.zeros(weights.size)
    for i, lam in enumerate(weights):
        L = _penalty_rows(R, lam) @ Z
        rhs_pen = -_penalty_rows(R, lam) @ xp

        def solve(keep):
            M = np.vstack([A[keep] @ Z, L])
            r = np.concatenate([b[keep] - A[keep] @ xp, rhs_pen])
            return xp + Z @ np.linalg.lstsq(M, r, rcond=None)[0]

        errs = np.empty(m)
        for k in range(m):
            keep = np.arange(m) != k
            errs[k] = b[k] - A[k] @ solve(keep)
        cv[i] = np.sqrt(np.mean(errs**2))
        fr[i] = np.sqrt(np.mean((b - A @ solve(np.ones(m, bool))) ** 2))
    return CrossValidation(weights, cv, fr, float(weights[int(np.argmin(cv))]))


def surface_range(polynomial, beta_range=SKEW_DOMAIN[0], theta_range=SKEW_DOMAIN[1], *, exclude=None, n: int = 91,
                  elevation: int = 8) -> dict:
    """Range of P over a box (rad): ``grid_min``/``grid_max`` on a dense n × n grid (optionally only the
    points outside the box ``exclude`` = (β-interval, θ-interval), e.g. :data:`SKEW_DATA_HULL` for the
    range *outside the data hull*), with ``argmin``/``argmax`` (β°, θ°), and the certified Bernstein
    enclosure ``certified`` = (lo, hi) of the whole box (:func:`bernstein_enclosure`)."""
    bg = np.linspace(*beta_range, n)
    tg = np.linspace(*theta_range, n)
    bb, tt = np.meshgrid(bg, tg, indexing="ij")
    vals = np.asarray(polynomial(bb, tt))
    mask = np.ones_like(vals, bool)
    if exclude is not None:
        (b0, b1), (t0, t1) = exclude
        mask = ~((bb >= b0) & (bb <= b1) & (tt >= t0) & (tt <= t1))
    v = np.where(mask, vals, np.nan)
    kmin, kmax = np.nanargmin(v), np.nanargmax(v)
    deg = lambda k: (float(np.degrees(bb.flat[k])), float(np.degrees(tt.flat[k])))  # noqa: E731
    return {"grid_min": float(v.flat[kmin]), "grid_max": float(v.flat[kmax]), "argmin_deg": deg(kmin),
            "argmax_deg": deg(kmax), "certified": bernstein_enclosure(polynomial, beta_range, theta_range, elevation)}
