"""Branch post-processing of velocity sweeps for V–f / V–ζ diagrams: where a branch stops being a
continuous, oscillatory mode, and which structural mode each branch is.

The sweeps (:mod:`.sweeps`) already order their eigenvalues branch by branch by eigenvector continuity
(MAC), so a branch is continuous *while it exists*.  What they cannot do is keep a branch that has
stopped existing: a p-k branch that becomes heavily damped has no oscillatory p-k root left (the p-k
iteration assumes near-harmonic motion, e = exp(iωt) with ζ small) and its iteration then wanders
(IABSE 1.1a heave near 76 m/s: f 0.087 → 0.053 → 0.095 Hz) and finally locks onto a neighbouring
branch (heave duplicates torsion beyond ≈ 95 m/s); a state-space conjugate pair that meets the real
axis becomes two real (non-oscillatory) roots.  :func:`track_branches` cuts each branch at the first
speed where one of these happens and says why, so that a diagram draws each branch continuously up to
there and marks the end:

* ``"non-oscillatory"`` — |Im λ| / 2π below ``f_floor_hz`` (a real root: aperiodic motion);
* ``"heavily damped"`` — ζ = −Re λ/|λ| ≥ ``zeta_max`` (default 0.9; for p-k a root that damped is
  outside the method's validity);
* ``"merged with <branch>"`` — the branch coincides (relative distance ≤ ``merge_rtol``) with another
  branch that was already there: it has locked onto that branch (the one of the pair whose last step
  was longer is cut);
* ``"jump"`` — a discontinuity: the step λ_k − λ_{k−1} departs from the linear extrapolation of the
  previous step by more than ``jump_rtol`` |λ_{k−1}| (smooth branches change by O(ΔU²) there); with
  ``branch_point=True`` the fast fall of |Im λ| towards a real-axis collision is not a jump.

Everything here is host-side NumPy post-processing of a finished sweep (no differentiation through it).
Frequencies in Hz, speeds in m/s, ζ dimensionless (negative = growing).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .inwind import _assign, participation
from .sweeps import still_air_modes

__all__ = ["TrackedBranches", "track_branches", "mode_names", "branch_modes", "branch_origin", "tracked_sweep"]

_DOF_NAMES = ("sway (y)", "heave (z)", "torsion (θ)")


@dataclasses.dataclass(frozen=True)
class TrackedBranches:
    """Branches of a sweep cut where they stop being continuous oscillatory modes.

    Fields: ``U`` (nU,) m/s; ``eigenvalues`` (nU, N) complex, NaN after each branch's end;
    ``end`` (N,) index of the last valid speed of each branch (nU − 1 if it never ends);
    ``reason`` (N,) why it ends ("" if it does not); ``labels`` (N,) names of the branches.
    """

    U: np.ndarray
    eigenvalues: np.ndarray
    end: np.ndarray
    reason: tuple
    labels: tuple

    @property
    def frequency_hz(self) -> np.ndarray:
        """|Im λ|/2π (Hz), NaN after the end of the branch."""
        return np.abs(self.eigenvalues.imag) / (2 * np.pi)

    @property
    def damping_ratio(self) -> np.ndarray:
        """ζ = −Re λ/|λ| (-), NaN after the end of the branch."""
        return -self.eigenvalues.real / np.abs(self.eigenvalues)

    def ended(self, j: int) -> bool:
        return bool(self.reason[j])

    def end_speed(self, j: int) -> float:
        """Last speed (m/s) at which branch ``j`` is valid."""
        return float(self.U[self.end[j]])


def _zeta(lam):
    return -lam.real / np.maximum(np.abs(lam), 1e-300)


def track_branches(U, eigenvalues, *, labels=None, zeta_max: float = 0.9, f_floor_hz: float = 1e-4,
                   merge_rtol: float = 1e-6, jump_rtol: float = 0.15, branch_point: bool = False) -> TrackedBranches:
    """Cut the branches (columns) of ``eigenvalues`` (nU, N) complex along ``U`` (nU,) m/s, increasing,
    at their first non-oscillatory, heavily damped, merged or discontinuous point (module docstring).

    ``labels`` (N,) names of the branches (default ``"branch j"``).  ``branch_point=True`` (exact
    eigenvalues, e.g. a state-space sweep) accepts the fast fall of |Im λ| of a pair approaching the
    real axis (Im λ ~ √(U* − U)) as continuous, so the branch is cut where it becomes non-oscillatory
    rather than where it starts to fall.  Bad input → ``ValueError``."""
    U = np.asarray(U, dtype=float)
    lam = np.array(eigenvalues, dtype=complex)
    where = "track_branches: "
    if lam.ndim != 2 or lam.shape[0] != U.shape[0] or U.ndim != 1:
        raise ValueError(f"{where}eigenvalues: expected shape (len(U), n_branches) = ({U.shape[0]}, N), "
                         f"got {lam.shape}")
    if U.size > 1 and np.any(np.diff(U) <= 0):
        raise ValueError(f"{where}U: speeds must increase strictly, got {U.tolist()}")
    for name, v in (("zeta_max", zeta_max), ("merge_rtol", merge_rtol), ("jump_rtol", jump_rtol)):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{where}{name} must be positive and finite, got {v!r}")
    nU, N = lam.shape
    labels = tuple(labels) if labels is not None else tuple(f"branch {j}" for j in range(N))
    if len(labels) != N:
        raise ValueError(f"{where}labels: need {N} names, got {len(labels)}")
    alive = np.ones(N, bool)
    end = np.full(N, nU - 1)
    reason = [""] * N

    def cut(j, k, why):
        alive[j] = False
        end[j] = k - 1
        reason[j] = why

    for k in range(nU):
        # merging first: two live branches at the same eigenvalue; cut the one that moved further
        live = np.flatnonzero(alive)
        for a_i, a in enumerate(live):
            for b in live[a_i + 1:]:
                if k == 0 or not (alive[a] and alive[b]):
                    continue
                if abs(lam[k, a] - lam[k, b]) <= merge_rtol * max(abs(lam[k, a]), abs(lam[k, b])):
                    da, db = abs(lam[k, a] - lam[k - 1, a]), abs(lam[k, b] - lam[k - 1, b])
                    lost, kept = (a, b) if da >= db else (b, a)
                    cut(lost, k, f"merged with {labels[kept]}")
        for j in np.flatnonzero(alive):
            x = lam[k, j]
            if not np.isfinite(x):
                cut(j, k, "non-finite")
            elif abs(x.imag) / (2 * np.pi) < f_floor_hz:
                cut(j, k, "non-oscillatory")
            elif _zeta(x) >= zeta_max:
                cut(j, k, "heavily damped")
            elif k >= 2:
                step, prev = x - lam[k - 1, j], lam[k - 1, j] - lam[k - 2, j]
                h, hp = U[k] - U[k - 1], U[k - 1] - U[k - 2]
                dev = step - prev * h / hp
                # approaching the real axis: near a branch point Im λ ~ √(U* − U) changes fast (legitimate
                # for exact eigenvalues); accepted when |Im λ| shrinks and Re λ stays smooth
                towards_axis = branch_point and abs(x.imag) < abs(lam[k - 1, j].imag) and (
                    abs(dev.real) <= jump_rtol * abs(lam[k - 1, j]))
                if abs(dev) > jump_rtol * abs(lam[k - 1, j]) and not towards_axis:
                    cut(j, k, "jump")
    masked = lam.copy()
    for j in range(N):
        masked[end[j] + 1:, j] = np.nan + 1j * np.nan
    return TrackedBranches(U, masked, end, tuple(reason), labels)


def mode_names(structure, B: float | None = None) -> tuple:
    """Names of the structural modes, e.g. ``"heave (z), 0.100 Hz"``: the dominant DOF of each mode
    shape by Σ_n w_n φ_{n,d}² with θ scaled by B/2 (m) when the chord ``B`` (m) is given, and the
    still-air natural frequency of the mode (the still-air root it dominates, by participation)."""
    phi = np.asarray(structure.mode_shapes, dtype=float)  # (nodes, 3, modes)
    w = np.asarray(structure.weights, dtype=float)
    scale = np.array([1.0, 1.0, 0.5 * B if B else 1.0])
    energy = np.einsum("n,ndm->dm", w, (phi * scale[None, :, None]) ** 2)
    # the still-air frequency of each mode: the still-air roots (ascending) assigned to the modes by
    # participation (the structure's mode order need not be ascending in frequency)
    lam, V = still_air_modes(structure)
    n = phi.shape[-1]
    f = np.empty(n)
    f[_assign(participation(structure, np.asarray(V)[:n].T))] = np.abs(np.asarray(lam).imag) / (2 * np.pi)
    return tuple(f"{_DOF_NAMES[int(np.argmax(energy[:, m]))]}, {f[m]:.3f} Hz" for m in range(phi.shape[-1]))


def branch_modes(sweep, structure=None) -> np.ndarray:
    """Structural mode index of each branch of an :class:`~jaxaero.flutter.EigenSweep`: the mode that
    dominates the branch's eigenvector at the first speed, by the kinetic-energy participation
    ``M_ii |η_i|²`` of :func:`jaxaero.flutter.inwind.participation` when ``structure`` is given (else by
    |η_i|²).  For a p-k sweep (one branch per structural mode, ordered by still-air frequency, which need
    not be the structure's order) the assignment is one-to-one (greedy, largest participation first); for
    a state-space sweep each branch takes its dominant mode (conjugates and lag roots included)."""
    n = sweep.n_modes
    eta = np.asarray(sweep.eigenvectors)[0, :n].T  # (branches, modes)
    if structure is not None:
        P = participation(structure, eta)
    else:
        P = np.abs(eta) ** 2
        P = P / np.maximum(P.sum(axis=-1, keepdims=True), 1e-300)
    if sweep.K_outside is not None:  # p-k: one branch per structural mode
        return _assign(P)
    return np.argmax(P, axis=1)


def branch_origin(system, U_cr, omega_cr, n_speeds: int = 40) -> int:
    """Index (in the structure's mode order) of the still-air mode whose branch goes unstable at the
    flutter point (``U_cr`` m/s, ``omega_cr`` rad/s): the name an engineer gives the flutter mode ("the
    torsional branch goes unstable"), whatever the kinetic-energy shares of the flutter eigenvector are.

    A sweep of ``n_speeds`` speeds from U_cr/n_speeds to U_cr (p-k for a flutter-derivative system,
    eigenvalues of A(U) otherwise), cut by :func:`tracked_sweep` where a branch stops being a continuous
    oscillatory mode (a heavily damped p-k branch that wanders and locks onto the flutter branch is cut
    there); of the branches alive at U_cr the one nearest λ = iω_cr is the flutter branch, and
    :func:`branch_modes` says which structural mode it starts from.  Host-side (no differentiation)."""
    from .sweeps import eigen_sweep, pk_sweep
    from .systems import DerivativeSystem

    U_cr, omega_cr = float(U_cr), float(omega_cr)
    if not (np.isfinite(U_cr) and np.isfinite(omega_cr) and U_cr > 0):
        raise ValueError(f"branch_origin: needs a finite flutter point, got U_cr = {U_cr!r}, ω_cr = {omega_cr!r}")
    Us = np.linspace(U_cr / n_speeds, U_cr, n_speeds)
    sw = pk_sweep(system, Us) if isinstance(system, DerivativeSystem) else eigen_sweep(system, Us)
    tracked = tracked_sweep(sw, None)
    lam = tracked.eigenvalues[-1]
    alive = np.isfinite(lam)
    if not np.any(alive):  # every branch cut: fall back on the raw sweep
        lam, alive = np.asarray(sw.eigenvalues)[-1][np.asarray(sw.eigenvalues)[0].imag > 0], None
    dist = np.where(np.isfinite(lam), np.abs(lam - 1j * omega_cr), np.inf)
    j = int(np.argmin(dist))
    sel = np.flatnonzero(np.asarray(sw.eigenvalues)[0].imag > 0)
    return int(branch_modes(sw, system.structure)[sel][j])


def tracked_sweep(sweep, structure=None, B: float | None = None, **kwargs) -> TrackedBranches:
    """:func:`track_branches` of an :class:`~jaxaero.flutter.EigenSweep`, keeping one branch of each
    oscillatory conjugate pair (Im λ > 0 at the first speed), labelled with :func:`mode_names` of
    ``structure`` when given.  ``kwargs`` go to :func:`track_branches`; by default ``zeta_max`` is 0.9
    for a p-k sweep (beyond, the p-k root is outside the method's validity) and 1 (off: the exact
    eigenvalues of a state-space sweep are followed until they become real) otherwise."""
    pk = sweep.K_outside is not None
    kwargs.setdefault("zeta_max", 0.9 if pk else 1.0)
    kwargs.setdefault("branch_point", not pk)
    lam = np.asarray(sweep.eigenvalues)
    sel = np.flatnonzero(lam[0].imag > 0)
    labels = None
    if structure is not None:
        names = mode_names(structure, B)
        modes = branch_modes(sweep, structure)[sel]
        labels = [names[m] for m in modes]
        # two branches dominated by the same mode (strong coupling): number them
        for m in set(modes.tolist()):
            idx = [i for i, mm in enumerate(modes) if mm == m]
            if len(idx) > 1:
                for c, i in enumerate(idx):
                    labels[i] = f"{labels[i]} #{c + 1}"
    return track_branches(np.asarray(sweep.U), lam[:, sel], labels=labels, **kwargs)
