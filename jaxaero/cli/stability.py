"""``jaxaero stability CASE --speeds U… [--model M] [--u-max U] [--n-points N] [--json] [--plot FILE]``.

Nonlinear aeroelastic stability of a case with a (nonlinear) force model (:mod:`jaxaero.stability`):

* the Hopf speed U_H (the rightmost complex pair of the equilibrium's exact Jacobian crosses the
  imaginary axis; root by Newton, implicit derivatives) below ``--u-max``;
* the limit-cycle branch from it (pseudo-arclength continuation of periodic orbits found by shooting on
  the RK4 flow map, Floquet stability), its fold speed(s) and whether the Hopf bifurcation is
  supercritical or subcritical — **for a subcritical case the fold speed, not the Hopf speed, is the
  critical speed**: between the two a large enough disturbance triggers a limit cycle;
* per speed of ``--speeds``: the static equilibrium (per DOF), the rightmost eigenvalue, and every limit
  cycle of the branch at that speed (solved there by shooting): amplitude per DOF (half peak-to-peak, m
  or rad and deg), period, stable or not, status.

``--json`` prints ``hopf_speed``, ``hopf_frequency_hz``, ``fold_speed``, ``critical_speed``,
``criticality``, ``branches`` (each with ``U``, ``amplitude`` per DOF name, ``period``, ``stable``,
``status``), ``speeds`` (the per-speed report), ``model``, ``case``, ``dofs``/``units``.  ``--plot FILE``
draws the bifurcation diagram (amplitude vs U, stable solid, unstable dashed, Hopf and fold marked).

Exit code: 0 for an answer (also: no Hopf point below ``--u-max``, ``no_instability``); 1 if the Hopf
solve or a limit cycle at a requested speed did not converge; 2 for bad input.
"""

from __future__ import annotations

import argparse
import json
import math

import jax.numpy as jnp
import numpy as np

from .._results import RESULTS, status_name
from ..forces import registry
from ..io import load_case
from ..stability import continue_branch, equilibrium, hopf_speed, periodic_orbit
from ._common import CLIError, check_plot_path, check_positive, finite_or_none

__all__ = ["add_subparser", "run"]


def add_subparser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("stability", help="Hopf and fold speeds, limit-cycle branches of a nonlinear model",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("case", help="case name or TOML file")
    p.add_argument("--speeds", type=float, nargs="+", metavar="U", required=True,
                   help="mean wind speeds (m/s) at which to report the equilibrium and the limit cycles")
    p.add_argument("--model", default=None, help="force model (a registered name: "
                   f"{', '.join(registry.names())}; default: the case's)")
    p.add_argument("--u-max", type=float, default=None,
                   help="largest speed searched for the Hopf point, m/s (default 1.5 x the largest --speeds)")
    p.add_argument("--n-points", type=int, default=40, help="limit cycles on the branch at most (default 40)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--plot", metavar="FILE", default=None, help="write the bifurcation diagram to FILE")
    p.set_defaults(func=run)
    return p


def _dofs(structure, names):
    """(name, unit) per mode: rad where the mode shape is dominated by θ (B-weighted), else m."""
    phi = np.asarray(structure.mode_shapes)
    amp = np.max(np.abs(phi), axis=0)  # (3, m)
    return [(n, "rad" if amp[2, i] * 10.0 > max(amp[0, i], amp[1, i]) else "m") for i, n in enumerate(names)]


def _amp_dict(amp, dofs):
    return {n: float(a) for (n, _), a in zip(dofs, amp)}


def _cycles_at(structure, model, branch, U, hopf_omega):
    """Limit cycles of the branch at speed U: every crossing of U by consecutive branch points, the
    interpolated orbit solved by shooting at U."""
    out = []
    for k in range(len(branch.U) - 1):
        u0, u1 = branch.U[k], branch.U[k + 1]
        if not (min(u0, u1) <= U <= max(u0, u1)) or u0 == u1:
            continue
        t = (U - u0) / (u1 - u0)
        x = (1 - t) * branch.x0[k] + t * branch.x0[k + 1]
        T = (1 - t) * branch.period[k] + t * branch.period[k + 1]
        o = periodic_orbit(structure, model, U, jnp.asarray(x), T, omega_ref=hopf_omega)
        out.append(o)
    return out


def run(args) -> int:
    speeds = [check_positive("--speeds", u, "m/s") for u in args.speeds]
    u_max = check_positive("--u-max", args.u_max, "m/s") or 1.5 * max(speeds)
    if args.n_points < 2:
        raise CLIError(f"--n-points {args.n_points}: must be an integer >= 2")
    check_plot_path("--plot", args.plot)
    case = load_case(args.case)
    name = (args.model or case.model_name).upper()
    if registry.get(name).per_speed:
        raise CLIError(f"--model {name}: built for one mean speed; the stability analysis follows U (use e.g. QS)")
    model = case.force_model(name)
    st = case.structure
    dofs = _dofs(st, case.modes)
    hopf = hopf_speed(st, model, u_max, n_sweep=40)
    h_status = status_name(hopf.status)
    branch = None
    if hopf.status == RESULTS.successful:
        scale = [0.05 if u == "rad" else 0.5 for _, u in dofs]
        branch = continue_branch(st, model, hopf, n_points=args.n_points, amplitude_scale=scale,
                                 U_range=(0.5 * float(hopf.U), max(1.05 * max(speeds), 1.2 * float(hopf.U))),
                                 amplitude_max=[1.0 if u == "rad" else 50.0 for _, u in dofs])
    per_speed, failed = [], h_status not in ("successful", "no_instability")
    for U in speeds:
        eq = equilibrium(st, model, U)
        lam = complex(eq.rightmost)
        cycles = []
        if branch is not None:
            for o in _cycles_at(st, model, branch, U, branch.hopf_omega):
                s = status_name(o.status)
                failed |= s != "successful"
                cycles.append({"amplitude": _amp_dict(np.asarray(o.amplitude), dofs), "period": float(o.period),
                               "stable": bool(o.stable), "status": s})
        per_speed.append({"U": U, "equilibrium": _amp_dict(np.asarray(eq.eta), dofs), "status": status_name(eq.status),
                          "rightmost_eigenvalue": {"re": lam.real, "im": lam.imag},
                          "equilibrium_stable": bool(eq.stable), "limit_cycles": cycles})
    out = {
        "case": case.name, "model": name, "dofs": [n for n, _ in dofs], "units": {n: u for n, u in dofs},
        "hopf_speed": float(hopf.U), "hopf_frequency_hz": float(hopf.omega) / (2 * math.pi), "hopf_status": h_status,
        "fold_speed": None if branch is None else branch.fold_speed,
        "fold_speeds": [] if branch is None else list(branch.fold_speeds),
        "criticality": None if branch is None else branch.criticality,
        "critical_speed": float(hopf.U) if branch is None else branch.critical_speed,
        "branches": [] if branch is None else [{
            "U": branch.U.tolist(),
            "amplitude": {n: branch.amplitude[:, i].tolist() for i, (n, _) in enumerate(dofs)},
            "period": branch.period.tolist(), "stable": branch.stable.tolist(), "status": branch.status.tolist(),
            "stop": branch.stop}],
        "speeds": per_speed,
    }
    if args.plot:
        _plot(out, dofs, args.plot)
    if args.json:
        print(json.dumps(finite_or_none(out), indent=1))
    else:
        print(_text(out, dofs))
    return 1 if failed else 0


def _fmt_amp(amp, dofs):
    parts = []
    for n, u in dofs:
        a = amp[n]
        parts.append(f"{n} {a:.4g} rad ({math.degrees(a):.3g} deg)" if u == "rad" else f"{n} {a:.4g} m")
    return ", ".join(parts)


def _text(out, dofs) -> str:
    lines = [f"case {out['case']}, model {out['model']}"]
    if out["hopf_status"] == "successful":
        lines.append(f"Hopf speed U_H = {out['hopf_speed']:.4g} m/s (f = {out['hopf_frequency_hz']:.4g} Hz)")
    else:
        lines.append(f"Hopf speed: none ({out['hopf_status']})")
    if out["criticality"]:
        lines.append(f"Hopf bifurcation: {out['criticality']}")
    if out["fold_speeds"]:
        lines.append("fold speed(s): " + ", ".join(f"{u:.4g} m/s" for u in out["fold_speeds"]))
    if out["criticality"] == "subcritical":
        lines.append(f"subcritical: the fold speed {out['critical_speed']:.4g} m/s, not the Hopf speed, is the "
                     "critical speed (between them a large enough disturbance triggers a limit cycle)")
    for s in out["speeds"]:
        lam = s["rightmost_eigenvalue"]
        lines.append(f"U = {s['U']:g} m/s: equilibrium {_fmt_amp(s['equilibrium'], dofs)} ({s['status']}); "
                     f"rightmost eigenvalue {lam['re']:.4g} {lam['im']:+.4g}j 1/s "
                     f"({'stable' if s['equilibrium_stable'] else 'unstable'})")
        if not s["limit_cycles"]:
            lines.append("  no limit cycle on the branch at this speed")
        for c in s["limit_cycles"]:
            lines.append(f"  limit cycle: amplitude {_fmt_amp(c['amplitude'], dofs)}, period {c['period']:.4g} s, "
                         f"{'stable' if c['stable'] else 'unstable'} ({c['status']})")
    return "\n".join(lines)


def _plot(out, dofs, path):
    from ..plotting import _figure, save_figure

    fig = _figure((6.5, 2.4 * len(dofs)))
    axes = fig.subplots(len(dofs), 1, squeeze=False)[:, 0]
    for ax, (n, u) in zip(axes, dofs):
        for b in out["branches"]:
            U, A, stable = np.array(b["U"]), np.array(b["amplitude"][n]), np.array(b["stable"])
            A = np.degrees(A) if u == "rad" else A
            for k in range(len(U) - 1):
                ax.plot(U[k:k + 2], A[k:k + 2], "C0-" if stable[k] and stable[k + 1] else "C0--")
        if out["hopf_status"] == "successful":
            ax.axvline(out["hopf_speed"], color="C3", lw=0.8, label="Hopf")
        for f in out["fold_speeds"]:
            ax.axvline(f, color="C2", lw=0.8, ls=":", label="fold")
        ax.set_ylabel(f"{n} amplitude ({'deg' if u == 'rad' else 'm'})")
    axes[0].set_title(f"{out['case']} ({out['model']}): limit cycles (solid stable, dashed unstable)")
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("U (m/s)")
    save_figure(fig, path)
