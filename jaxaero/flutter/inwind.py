"""In-wind modal properties: frequency, damping ratio and complex mode shape of every structural mode at
given mean wind speeds, reported in the structure's own mode order (the numbers engineers tabulate next
to U_cr).

Two routes, as for the flutter speed:

* :class:`~jaxaero.flutter.systems.DerivativeSystem` — p-k: a sweep from still air up to the largest speed
  (:func:`~jaxaero.flutter.sweeps.pk_sweep`), refined at each requested speed to the p-k root
  λ = eig(A(U, K = B Im λ / U)) (:func:`~jaxaero.flutter.sweeps.pk_refine`);
* state-space systems — the eigenvalues of A(U) along the same kind of sweep
  (:func:`~jaxaero.flutter.sweeps.eigen_sweep`), one of each oscillatory conjugate pair.

**Which branch is which mode.**  The sweeps order their branches by still-air frequency (p-k) or by
|λ| at the first speed (state space).  Each branch is assigned to the structural mode that dominates
its eigenvector at the start of the sweep, by the kinetic-energy participation ``p_i = M_ii |η_i|²`` of
the modal coordinates (units-consistent for physical DOFs such as a typical section's z and θ), with a
greedy one-to-one assignment.  Mode shapes are the modal part η of the eigenvector, scaled so that the
component with the largest participation is 1 (real).  Frequencies in Hz, damping ratio ζ = −Re λ/|λ|
(negative = growing), speeds in m/s.  Host-side (NumPy) post-processing; not differentiable.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from .sweeps import eigen_sweep, pk_refine, pk_sweep, still_air_modes
from .systems import DerivativeSystem

__all__ = ["InWindModes", "in_wind_modes", "participation"]


@dataclasses.dataclass(frozen=True)
class InWindModes:
    """In-wind modes at the requested speeds, in the structure's mode order.

    Fields: ``U`` (nS,) m/s (as requested); ``frequency_hz`` (nS, n); ``damping_ratio`` (nS, n);
    ``shapes`` (nS, n, n) complex, ``shapes[s, j]`` = modal vector η of mode j at speed s (normalised,
    module docstring); ``eigenvalues`` (nS, n) complex λ (1/s); ``method`` ("pk" or "state-space");
    ``status`` (nS,) a :class:`jaxaero._results.RESULTS` name per speed (issue #30 item 7):
    ``successful``; ``static_divergence`` — the speed is at or above the static divergence speed
    ``U_divergence`` (no oscillatory in-wind modes there: the numbers are NaN); ``k_out_of_range`` — a
    mode's reduced frequency K = B ω / U lies outside the flutter-derivative table's ``K_range`` (the
    numbers rest on extrapolated or held values, ``K_outside`` says which modes); ``nonfinite``.
    ``K`` (nS, n): the reduced frequency of each mode (p-k only, else None).
    """

    U: np.ndarray
    frequency_hz: np.ndarray
    damping_ratio: np.ndarray
    shapes: np.ndarray
    eigenvalues: np.ndarray
    method: str
    status: tuple = ()
    K: np.ndarray | None = None
    K_outside: np.ndarray | None = None
    K_range: tuple | None = None
    U_divergence: float | None = None

    def as_dict(self, names) -> list[dict]:
        """JSON-ready list, one entry per speed: ``{"U", "modes": [{"name", "frequency_hz",
        "damping_ratio", "shape": {name: [re, im]}}]}`` with the modes in structure order."""
        names = list(names)
        out = []
        for s, u in enumerate(self.U):
            modes = []
            for j, name in enumerate(names):
                v = self.shapes[s, j]
                modes.append({"name": name, "frequency_hz": _num(self.frequency_hz[s, j]),
                              "damping_ratio": _num(self.damping_ratio[s, j]),
                              "shape": {nk: [_num(c.real), _num(c.imag)] for nk, c in zip(names, v)}})
            row = {"U": float(u), "modes": modes}
            if self.status:
                row["status"] = self.status[s]
            if self.K is not None:
                for j, m in enumerate(modes):
                    m["K"] = _num(self.K[s, j])
                    m["K_outside_table"] = bool(self.K_outside[s, j])
                row["K_range"] = [_num(v) for v in self.K_range]
            if self.status and self.status[s] == "static_divergence":
                row["message"] = (f"at or above the static divergence speed U_d = {self.U_divergence:.4g} m/s: "
                                  "no in-wind modes")
            elif self.status and self.status[s] == "k_out_of_range":
                bad = [names[j] for j in np.flatnonzero(self.K_outside[s])]
                row["message"] = (f"K of mode(s) {', '.join(bad)} outside the flutter-derivative table's range "
                                  f"[{self.K_range[0]:.4g}, {self.K_range[1]:.4g}]: extrapolated or held values")
            out.append(row)
        return out


def _num(x):
    x = float(x)
    return x if np.isfinite(x) else None


def participation(structure, eta) -> np.ndarray:
    """Kinetic-energy participation ``M_ii |η_i|² / Σ_k M_kk |η_k|²`` of the modal coordinates in the modal
    vector(s) ``eta`` (..., n)."""
    m = np.abs(np.diag(np.asarray(structure.mass_matrix(), dtype=float)))
    p = m * np.abs(np.asarray(eta)) ** 2
    return p / np.maximum(p.sum(axis=-1, keepdims=True), 1e-300)


def _assign(P) -> np.ndarray:
    """Greedy one-to-one assignment: ``mode[b]`` = the structural mode of branch b, maximising P[b, mode]."""
    P = np.array(P, dtype=float)
    nb, nm = P.shape
    mode = np.full(nb, -1)
    for _ in range(min(nb, nm)):
        b, j = np.unravel_index(np.argmax(P), P.shape)
        mode[b] = j
        P[b, :] = -np.inf
        P[:, j] = -np.inf
    return mode


def _normalise(structure, eta):
    p = participation(structure, eta)
    k = int(np.argmax(p))
    return eta / eta[k] if abs(eta[k]) > 0 else eta


def _check_speeds(speeds) -> np.ndarray:
    U = np.atleast_1d(np.asarray(speeds, dtype=float))
    if U.ndim != 1 or U.size == 0 or not np.all(np.isfinite(U)) or np.any(U <= 0):
        raise ValueError(f"in_wind_modes: speeds must be a non-empty list of finite speeds > 0 (m/s), got "
                         f"{np.asarray(speeds).tolist()}")
    return U


def in_wind_modes(system, speeds, n_grid: int = 60) -> InWindModes:
    """Frequency, damping ratio and mode shape of every structural mode of ``system`` at ``speeds`` (m/s),
    in the structure's mode order (module docstring).  ``n_grid``: speeds of the tracking sweep from
    ``max(speeds)/n_grid`` to ``max(speeds)`` (the requested speeds are added to it)."""
    U = _check_speeds(speeds)
    if not (isinstance(n_grid, int) and n_grid >= 2):
        raise ValueError(f"in_wind_modes: n_grid must be an int >= 2, got {n_grid!r}")
    st = system.structure
    n = st.n_modes
    umax = float(U.max())
    grid = np.unique(np.concatenate([np.linspace(umax / n_grid, umax, n_grid), U]))
    idx = np.searchsorted(grid, U)
    if isinstance(system, DerivativeSystem):
        sw = pk_sweep(system, jnp.asarray(grid))
        _, V0 = still_air_modes(st)
        mode_of_branch = _assign(participation(st, np.asarray(V0)[:n].T))
        lam_s = np.asarray(sw.eigenvalues)[idx]  # (nS, n)
        vec_s = np.asarray(sw.eigenvectors)[idx]  # (nS, 2n, n) columns = branches
        lam_r, vec_r = [], []
        for s, u in enumerate(U):
            lam, V, _ = pk_refine(system, jnp.asarray(float(u)), jnp.asarray(lam_s[s].imag), jnp.asarray(vec_s[s]))
            lam_r.append(np.asarray(lam))
            vec_r.append(np.asarray(V)[:n])
        lam_b, vec_b = np.stack(lam_r), np.stack(vec_r)
        method = "pk"
    else:
        sw = eigen_sweep(system, jnp.asarray(grid))
        lam_all = np.asarray(sw.eigenvalues)
        sel = np.flatnonzero(lam_all[0].imag > 0)
        V_all = np.asarray(sw.eigenvectors)
        P = participation(st, V_all[0][:n, sel].T)  # (branches, modes)
        # the structural branches: the n oscillatory ones with the largest structural share
        struct = np.linalg.norm(V_all[0][:n, sel], axis=0) / np.maximum(np.linalg.norm(V_all[0][:, sel], axis=0),
                                                                         1e-300)
        if sel.size < n:
            raise ValueError(f"in_wind_modes: at U = {grid[0]:.4g} m/s only {sel.size} of the {n} structural modes "
                             "are oscillatory; start the sweep lower or check the structure")
        keep = np.sort(np.argsort(-struct)[:n])
        sel, P = sel[keep], P[keep]
        mode_of_branch = _assign(P)
        lam_b = lam_all[idx][:, sel]
        vec_b = V_all[idx][:, :n, :][:, :, sel]
        method = "state-space"
    order = np.argsort(mode_of_branch)  # branch of each structural mode, in structure order
    lam = lam_b[:, order]
    shapes = np.stack([[_normalise(st, vec_b[s][:, b]) for b in order] for s in range(U.size)])
    freq = np.abs(lam.imag) / (2 * np.pi)
    zeta = -lam.real / np.maximum(np.abs(lam), 1e-300)
    # issue #30 item 7: speeds above static divergence, and modes read outside the table, are statuses
    Ud = float(np.asarray(system.divergence(umax)[0]))
    Ud_ok = np.isfinite(Ud)
    K = K_out = K_range = None
    if method == "pk":
        Kmin, Kmax = (float(np.asarray(v)) for v in system.k_range())
        K = float(np.asarray(system.B)) * 2 * np.pi * freq / U[:, None]
        K_out = ~((K >= Kmin) & (K <= Kmax))
        K_range = (Kmin, Kmax)
    status = []
    for s, u in enumerate(U):
        if Ud_ok and u >= Ud:
            status.append("static_divergence")
            freq[s] = zeta[s] = np.nan
            lam[s] = np.nan
            shapes[s] = np.nan
            if K is not None:
                K[s] = np.nan
                K_out[s] = False
        elif not (np.all(np.isfinite(lam[s])) and np.all(np.isfinite(shapes[s]))):
            status.append("nonfinite")
        elif K_out is not None and K_out[s].any():
            status.append("k_out_of_range")
        else:
            status.append("successful")
    return InWindModes(U, freq, zeta, shapes, lam, method, tuple(status), K, K_out, K_range,
                       Ud if Ud_ok else None)
