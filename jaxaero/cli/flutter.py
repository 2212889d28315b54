"""``jaxaero flutter [CASE] [--u-max U] [--method …] [--model M] [--sensitivities] [--json] [--plot FILE]``.

Flutter speed of a case (default: the embedded IABSE 1.1a flat plate).  Methods:

* ``pk`` (default when the case has flutter derivatives): p-k sweep + flutter-determinant root
  (:class:`jaxaero.flutter.DerivativeSystem`);
* ``state-space``: eigen analysis of a force model of the case (``--model``, default the case's; any
  registered name, per-speed models are not allowed): a linear model
  (:class:`jaxaero.forces.base.AbstractLinearForceModel`, e.g. LU with its RFA lag states) through its
  realisation, a nonlinear one through its tangent about the undeflected deck or, with ``--tangent
  equilibrium``, at the static equilibrium of each speed (sections);
* ``rfa``: state space with a rational (Roger) approximation — available for flat-plate cases
  (R.T. Jones' two-lag approximation of Theodorsen);
* ``mbm`` / ``cmbm``: mode-by-mode / complex mode-by-mode (K17 §2.4) on the flutter derivatives;
* ``selberg``: Selberg's formula (2-DOF z, θ section models).

``--sensitivities`` adds dU_cr/dp for the case's structural arrays, B and ρ (implicit function theorem,
``pk``/``state-space``/``rfa`` only).  ``--json`` prints ``U_cr, f_cr, K_cr, status, status_code,
method, sensitivities, …`` as JSON; ``status`` is the :class:`jaxaero._results.RESULTS` name
(``successful``, ``no_instability``, …; ``estimate`` for Selberg's formula).  ``--plot FILE`` writes
the V–f and V–ζ diagrams.  ``--speeds U1 U2 …`` adds the in-wind modes at those speeds
(:func:`jaxaero.flutter.in_wind_modes`: frequency, damping ratio and modal shape of every mode, p-k for
``pk``, eigenvalues of A(U) for ``state-space``/``rfa``), in the case's mode order and by its mode names
(``[structure] mode_names``); the JSON also names the case modes (``mode_names``) and says which of them
make up the flutter mode: ``flutter_mode_name`` is the mode the flutter branch starts from in still air
(its branch of origin: IABSE 1.1a flutters on the torsional branch, 0.278 Hz falling to 0.194 Hz, so
"theta"), ``mode_participation`` the kinetic-energy shares of the flutter eigenvector at U_cr,
``energy_dominant_mode`` the largest of them, ``mode_by_name`` the mode vector by mode name; ``branch``
is the index of the seeding sweep's branch whose seed converged to U_cr, ordered by still-air frequency,
which can be a neighbouring branch that reached the same root).

Exit code (the policy of every command, ``jaxaero --help``): 0 for an answer — U_cr found
(``successful``), no flutter up to ``--u-max`` (``no_instability``), static divergence first
(``static_divergence``), Selberg's ``estimate``; 1 where the numerics did not deliver one
(``not_converged``, ``k_out_of_range``, ``unstable_at_u_min``, ``nonfinite`` sensitivities); 2 for bad input.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .. import flutter as fl
from .._results import RESULTS, status_code, status_name
from ..aero.derivatives import FlatPlateDerivatives
from ..aero.rational import flat_plate_jones
from ..aero.static import LinearStaticCoefficients
from ..conventions import reduced_frequency
from ..flutter.inwind import _assign, participation
from ..flutter.roots import unresolved_warning
from ..flutter.tracking import branch_modes, branch_origin, tracked_sweep
from ..forces import registry
from ..forces.base import AbstractLinearForceModel
from ..plotting import plot_flutter_diagram, save_figure
from . import _aot
from ._common import (
    MAX_SWEEP,
    CLIError,
    add_set_argument,
    check_plot_path,
    check_size,
    exit_code,
    load_case_with_overrides,
)

__all__ = ["METHODS", "add_subparser", "model_system", "run"]

METHODS = ("pk", "state-space", "rfa", "mbm", "cmbm", "selberg")
STRUCTURE_FIELDS = ("modal_mass", "frequency_hz", "damping_ratio", "mass", "damping", "stiffness")


def add_subparser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("flutter", help="flutter speed U_cr (and sensitivities) of a case",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("case", nargs="?", default="iabse-1.1a", help="case name or TOML file (default iabse-1.1a)")
    p.add_argument("--u-max", type=float, default=150.0, help="largest wind speed searched, m/s (default 150)")
    p.add_argument("--method", choices=METHODS, default=None, help="flutter method (default: pk if the case "
                   "has flutter derivatives, else state-space)")
    add_set_argument(p)
    p.add_argument("--model", default=None, help="force model of --method state-space (a registered name: "
                   f"{', '.join(registry.names())}; default: the case's)")
    p.add_argument("--n-sweep", type=int, default=40, help="speeds in the seeding sweep (default 40)")
    p.add_argument("--sensitivities", action="store_true", help="also print dU_cr/dp")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--speeds", type=float, nargs="+", metavar="U", default=None,
                   help="also report the in-wind modes (frequency, damping ratio, mode shape of every mode, in "
                   "case order and by the case's mode names) at these speeds, m/s (pk, state-space, rfa)")
    p.add_argument("--plot", metavar="FILE", default=None, help="write V-f and V-zeta diagrams to FILE")
    p.add_argument("--tangent", choices=("undeflected", "equilibrium"), default="undeflected",
                   help="state space of a nonlinear model: its tangent about the undeflected deck (default) or at "
                        "the static equilibrium of each speed (sections)")
    p.set_defaults(func=run)
    return p


#: What the ``"model"`` of the JSON output says for the methods that run no catalogue force model.
METHOD_AERODYNAMICS = {"pk": "flutter derivatives (p-k)", "mbm": "MBM (p-k mode by mode)",
                       "cmbm": "CMBM (complex mode by mode)", "rfa": "R.T. Jones RFA (state space)",
                       "selberg": "Selberg's formula"}


def model_system(structure, model, tangent: str = "undeflected"):
    """The flutter system of ``structure`` with the force ``model``: a linear model's own state-space
    realisation (lag states included) when it has one; a nonlinear model through its tangent about the
    undeflected deck (:class:`jaxaero.flutter.QuasiSteadySystem`, ``tangent="undeflected"``, the default) or
    at the static equilibrium of every speed (:class:`jaxaero.flutter.TangentSystem`,
    ``tangent="equilibrium"``, sections)."""
    if isinstance(model, AbstractLinearForceModel):
        return fl.LinearModelSystem(structure, model)
    if tangent == "equilibrium":
        return fl.TangentSystem(structure, model)
    return fl.QuasiSteadySystem(structure, model)


def _system(case, method, model_name=None, tangent="undeflected"):
    if method in ("pk", "mbm", "cmbm"):
        if case.flutter_derivatives is None:
            raise ValueError(f"case {case.name!r} has no flutter derivatives: use --method state-space")
        return fl.DerivativeSystem(case.structure, case.flutter_derivatives, case.B, case.rho)
    if method == "state-space":
        name = (model_name or case.model_name).upper()
        if registry.get(name).per_speed:
            raise ValueError(f"--model {name}: built for one mean speed; state-space flutter needs a model "
                             "valid at every speed (e.g. LQS, LU)")
        return model_system(case.structure, case.force_model(name), tangent)
    if method == "rfa":
        if not isinstance(case.flutter_derivatives, FlatPlateDerivatives):
            raise ValueError("--method rfa needs a flat-plate case (R.T. Jones approximation of Theodorsen)")
        return fl.RationalSystem(case.structure, flat_plate_jones(), case.B, case.rho)
    raise ValueError(method)


def _sensitivities(system, u_max, n_sweep):
    def ucr(s):
        return fl.flutter_speed(s, u_max, n_sweep=n_sweep).U_cr

    g = eqx.filter_grad(ucr)(system)
    out = {}
    st = g.structure
    names = {f.name for f in dataclasses.fields(st)}
    for name in STRUCTURE_FIELDS:
        if name in names:
            arr = np.asarray(getattr(st, name))
            for idx in np.ndindex(arr.shape):
                out[f"structure.{name}[{','.join(map(str, idx))}]"] = float(arr[idx])
    fields = {f.name for f in dataclasses.fields(g)}
    # chord and air density: fields of the system (FD, RFA systems) or of its force model (state space)
    model_fields = {f.name for f in dataclasses.fields(g.model)} if "model" in fields else set()
    for name in ("B", "rho"):
        if name in fields:
            out[name] = float(np.asarray(getattr(g, name)))
        elif name in model_fields:
            out[name] = float(np.asarray(getattr(g.model, name)))
    if isinstance(system, (fl.QuasiSteadySystem, fl.LinearModelSystem)):
        coefficients = {f.name: getattr(g.model, f.name) for f in dataclasses.fields(g.model)}.get("coefficients")
        if isinstance(coefficients, LinearStaticCoefficients):  # the quasi-steady family's slopes
            for i, lab in enumerate(("C_D'", "C_L'", "C_M'")):
                out[f"slope {lab}"] = float(np.asarray(coefficients.slopes)[i])
    return out


#: Units of the JSON's numbers (``"units"`` map; sensitivities: ``sensitivities_units``).
FLUTTER_UNITS = {"U_max": "m/s", "U_cr": "m/s", "f_cr": "Hz", "K_cr": "-", "U_divergence": "m/s",
                 "flutter_mode_origin_hz": "Hz", "mode": "modal coordinates [re, im], unit norm",
                 "mode_participation": "-", "in_wind_modes": "U m/s, frequency_hz Hz, damping_ratio -"}

#: Units of dU_cr/dp by parameter field (m/s per unit of the parameter).
SENSITIVITY_UNITS = {"frequency_hz": "(m/s)/Hz", "damping_ratio": "m/s (per unit ζ)",
                     "modal_mass": "(m/s)/(unit of the modal mass)", "mass": "(m/s)/(unit of the mass entry)",
                     "damping": "(m/s)/(unit of the damping entry)", "stiffness": "(m/s)/(unit of the stiffness entry)",
                     "B": "(m/s)/m", "rho": "(m/s)/(kg/m³)", "slope": "(m/s)·rad"}


def sensitivity_unit(key: str, structure=None) -> str:
    """The unit of the sensitivity ``key`` (``structure.frequency_hz[1]`` → ``(m/s)/Hz``); for the modal
    masses of a section model (one node: ``structure`` given) per kg/m (y, z modes) or kg·m²/m (θ modes)."""
    field = key.split("[", 1)[0].split(" ", 1)[0].rsplit(".", 1)[-1]
    if field == "modal_mass" and structure is not None and hasattr(structure, "mode_shapes"):
        phi = np.asarray(structure.mode_shapes, dtype=float)
        if phi.shape[0] == 1:
            m = int(key.split("[", 1)[1].rstrip("]"))
            return "(m/s)/(kg·m²/m)" if int(np.argmax(np.abs(phi[0, :, m]))) == 2 else "(m/s)/(kg/m)"
    return SENSITIVITY_UNITS.get(field, "")


def _diagram(system, u_max, n_sweep, path, out, case_name=""):
    """V–f / V–ζ diagram: branches named after the structural modes, tracked by continuity and cut where
    they stop being oscillatory (:func:`jaxaero.flutter.tracking.tracked_sweep`), U_cr, f_cr, U_d."""
    Us = jnp.linspace(u_max / n_sweep, u_max, max(n_sweep, 60))
    sw = fl.pk_sweep(system, Us) if isinstance(system, fl.DerivativeSystem) else fl.eigen_sweep(system, Us)
    B = getattr(system, "B", None) or getattr(getattr(system, "model", None), "B", None)  # chord, for mode names
    tracked = tracked_sweep(sw, system.structure, None if B is None else float(B))
    b = None
    if out.get("flutter_mode_name") in out.get("mode_names", ()):  # the flutter branch (its mode of origin)
        origin = out["mode_names"].index(out["flutter_mode_name"])
        sel = np.flatnonzero(np.asarray(sw.eigenvalues)[0].imag > 0)
        hits = np.flatnonzero(branch_modes(sw, system.structure)[sel] == origin)
        b = int(hits[0]) if hits.size else None
    fig = plot_flutter_diagram(None, tracked=tracked, U_cr=out.get("U_cr"), f_cr=out.get("f_cr"),
                               U_divergence=out.get("U_divergence"), flutter_branch=b,
                               flutter_mode=out.get("flutter_mode_name"), mode_shares=out.get("mode_participation"),
                               title=f"{case_name}: V–f / V–ζ ({out.get('method')})")
    save_figure(fig, path)


def _still_air_hz(structure) -> np.ndarray:
    """Still-air frequency (Hz) of each structural mode, in the structure's mode order."""
    lam, V = fl.sweeps.still_air_modes(structure)
    n = structure.n_modes
    f = np.empty(n)
    f[_assign(participation(structure, np.asarray(V)[:n].T))] = np.abs(np.asarray(lam).imag) / (2 * np.pi)
    return f


def table_range_report(system, u_max, n_sweep, U_cr=None, U_divergence=None):
    """Where a flutter-derivative system read its table outside the tabulated K range (issue #30 item 8):
    None for analytic derivatives, else ``{"K_range", "speeds_outside" (the speeds of the seeding sweep, up
    to U_cr when found, at which a branch's K = B ω / U is outside the range), "K_read" (the smallest and
    largest K read there), "U_divergence_from_table_end" (U_divergence uses the static limit K → 0, read
    at the table's smallest K unless the table has the quasi-steady policy)}``."""
    if not isinstance(system, fl.DerivativeSystem):
        return None
    Kmin, Kmax = (float(np.asarray(v)) for v in system.k_range())
    if Kmin <= 0 and not math.isfinite(Kmax):
        return None
    Us = jnp.linspace(u_max / n_sweep, 1.1 * u_max, n_sweep)  # the seeding sweep's speeds
    sw = fl.pk_sweep(system, Us)
    U = np.asarray(sw.U)
    K = np.asarray(reduced_frequency(np.abs(np.imag(np.asarray(sw.eigenvalues))), U[:, None], float(system.B)))
    outside = np.asarray(sw.K_outside)
    used = U <= (U_cr if U_cr is not None and math.isfinite(U_cr) else u_max) * (1 + 1e-12)
    rows = np.flatnonzero(outside.any(axis=1) & used)
    return {"K_range": [Kmin, Kmax],
            "speeds_outside": [float(U[i]) for i in rows],
            "K_read": [float(K[used].min()), float(K[used].max())] if used.any() else None,
            "first_speed_outside": bool(outside[0].any()),
            "U_divergence_from_table_end": bool(U_divergence is not None and math.isfinite(U_divergence)
                                                and Kmin > 0 and system.derivatives.quasi_steady_limit() is None)}


def _table_text(rep) -> str | None:
    if rep is None or not (rep["speeds_outside"] or rep["U_divergence_from_table_end"]):
        return None
    lo, hi = rep["K_range"]
    parts = []
    if rep["speeds_outside"]:
        us = rep["speeds_outside"]
        parts.append(f"the sweep read the flutter-derivative table outside its K range [{lo:.4g}, {hi:.4g}] at "
                     f"{len(us)} speed(s) from {min(us):.4g} to {max(us):.4g} m/s (K read "
                     f"{rep['K_read'][0]:.4g} … {rep['K_read'][1]:.4g}; end values held or extrapolated there)")
    if rep["U_divergence_from_table_end"]:
        parts.append(f"U_divergence uses the static limit K -> 0, read at the table's smallest K = {lo:.4g} "
                     "(extrapolation = 'quasi-steady' gives the exact limit)")
    return "warning: " + "; ".join(parts)


def _status(item) -> dict:
    return {"status": status_name(item), "status_code": status_code(item)}


def _check_flags(args):
    """Flag values checked before any work (CLIError → exit 2 naming the flag)."""
    if not (math.isfinite(args.u_max) and args.u_max > 0):
        raise CLIError(f"--u-max must be a finite speed > 0 (m/s), got {args.u_max!r}")
    if args.n_sweep < 2:
        raise CLIError(f"--n-sweep must be an integer >= 2 (speeds in the seeding sweep), got {args.n_sweep}")
    check_size("--n-sweep", args.n_sweep, 2, MAX_SWEEP, "speeds in the seeding sweep")
    if args.speeds is not None:
        bad = [u for u in args.speeds if not (math.isfinite(u) and u > 0)]
        if bad:
            raise CLIError(f"--speeds {bad[0]!r}: every speed must be finite and > 0 (m/s)")
    check_plot_path("--plot", args.plot)
    if args.sensitivities and args.method in ("mbm", "cmbm", "selberg"):
        raise CLIError(f"--sensitivities: dU_cr/dp needs the differentiable flutter root (--method pk, state-space "
                       f"or rfa), not --method {args.method}")


def _finite_sensitivities(r, system, u_max, n_sweep):
    """(sensitivities, status name): dU_cr/dp only where a flutter speed exists (else None and the flutter
    status); a non-finite derivative becomes None (JSON null) with status ``nonfinite``."""
    if status_name(r.status) not in ("successful", "k_out_of_range"):  # FlutterResult.ok, on the host
        return None, status_name(r.status)
    sens = _sensitivities(system, u_max, n_sweep)
    bad = [k for k, v in sens.items() if not math.isfinite(v)]
    return {k: (None if k in bad else v) for k, v in sens.items()}, ("nonfinite" if bad else "successful")


def run(args) -> int:
    _check_flags(args)
    try:
        case = load_case_with_overrides(args)
    except (ValueError, OSError) as e:
        print(f"jaxaero flutter: {e}", file=sys.stderr)
        return 2
    method = args.method or ("pk" if case.flutter_derivatives is not None else "state-space")
    model_name = (args.model or case.model_name).upper() if method == "state-space" else None
    out = {"case": case.name, "method": method,
           "model": model_name if model_name is not None else METHOD_AERODYNAMICS.get(method, method),
           "U_max": args.u_max, "sensitivities": None, "mode_names": list(case.modes)}
    try:
        if args.model is not None and method != "state-space":
            raise ValueError(f"--model {args.model}: only used by --method state-space (got --method {method})")
        if method == "selberg":
            st = case.structure
            m = np.asarray(st.mass_matrix())
            f = np.asarray(st.natural_frequencies_hz())
            if m.shape != (2, 2):
                raise ValueError("--method selberg needs a 2-DOF (z, theta) section")
            U = float(fl.selberg(case.B, float(m[0, 0]), float(m[1, 1]), float(f[0]), float(f[1]), case.rho))
            out.update(U_cr=U, f_cr=None, K_cr=None, status="estimate", U_divergence=None, mode=None)
            system = None
        else:
            system = _system(case, method, args.model, args.tangent)
            if method in ("mbm", "cmbm"):
                fn = fl.mbm_flutter if method == "mbm" else fl.cmbm_flutter
                U, b, sw = fn(system, args.u_max)
                U = float(U)
                found = math.isfinite(U)
                k = int(np.argmin(np.abs(np.asarray(sw.U) - U))) if found else 0
                fcr = float(np.asarray(sw.frequency_hz)[k, int(b)]) if found else float("nan")
                K_cr = float(reduced_frequency(2 * math.pi * fcr, U, case.B)) if found else None
                sweep_ok = bool(sw.status == RESULTS.successful)  # else e.g. unstable_at_u_min
                out.update(U_cr=U, f_cr=fcr, K_cr=K_cr,
                           **_status(RESULTS.successful if found else
                                     RESULTS.no_instability if sweep_ok else sw.status),
                           U_divergence=None, mode=None)
            else:
                r = _aot.flutter_speed(system, args.u_max, n_sweep=args.n_sweep)  # kept program (cli._aot)
                mode = np.asarray(r.mode)
                out.update(
                    U_cr=float(r.U_cr), f_cr=float(r.f_cr), K_cr=float(r.K_cr), **_status(r.status),
                    U_divergence=float(r.U_divergence), branch=int(r.branch),
                    unresolved_crossings_below=int(r.n_unresolved),
                    mode=[[float(v.real), float(v.imag)] for v in mode] if np.all(np.isfinite(mode)) else None,
                )
                if np.all(np.isfinite(mode)):  # which of the case's modes the flutter mode is made of
                    share = participation(case.structure, mode)
                    out["mode_participation"] = {nm: float(x) for nm, x in zip(case.modes, share)}
                    out["mode_by_name"] = {nm: [float(v.real), float(v.imag)] for nm, v in zip(case.modes, mode)}
                    # the flutter mode is named by its branch of origin (the still-air mode it continues
                    # from); the energy-dominant modal coordinate at U_cr is extra information
                    origin = branch_origin(system, float(r.U_cr), float(r.omega_cr))
                    out["flutter_mode_name"] = case.modes[origin]
                    out["flutter_mode_origin_hz"] = float(_still_air_hz(case.structure)[origin])
                    out["energy_dominant_mode"] = case.modes[int(np.argmax(share))]
                rep = table_range_report(system, args.u_max, args.n_sweep, out["U_cr"], out["U_divergence"])
                if rep is not None:
                    out["fd_table"] = rep
                    if out["status"] == "unstable_at_u_min" and rep["first_speed_outside"]:
                        # issue #30: not a structure unstable at U_min, a table that does not reach the sweep
                        out.update(**_status(RESULTS.k_out_of_range))
                        out["message"] = (f"the sweep starts outside the flutter-derivative table (K range "
                                          f"[{rep['K_range'][0]:.4g}, {rep['K_range'][1]:.4g}], K read "
                                          f"{rep['K_read'][0]:.4g} … {rep['K_read'][1]:.4g}): extend the table "
                                          "or give extrapolation")
                if args.sensitivities:
                    out["sensitivities"], out["sensitivities_status"] = _finite_sensitivities(
                        r, system, args.u_max, args.n_sweep)
                    if out["sensitivities"]:
                        out["sensitivities_units"] = {k: sensitivity_unit(k, case.structure)
                                                      for k in out["sensitivities"]}
        if args.speeds is not None:
            if system is None or method in ("mbm", "cmbm"):
                raise ValueError("--speeds: in-wind modes need --method pk, state-space or rfa "
                                 f"(got --method {method})")
            out["in_wind_modes"] = fl.in_wind_modes(system, args.speeds).as_dict(case.modes)
    except ValueError as e:
        print(f"jaxaero flutter: {e}", file=sys.stderr)
        return 2
    if args.plot and system is not None:
        _diagram(system, args.u_max, args.n_sweep, args.plot, out, case.name)
    out["units"] = {k: u for k, u in FLUTTER_UNITS.items() if k in out}
    clean = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in out.items()}
    if args.json:
        print(json.dumps(clean, indent=2))
    else:
        print(f"case {case.name}: method {method}, model {out['model']}"
              + (" (tangent at the static equilibrium of each speed)" if isinstance(system, fl.TangentSystem)
                 else " (tangent about the undeflected deck)" if isinstance(system, fl.QuasiSteadySystem) else ""))
        if clean["U_cr"] is None:
            print(f"  status: {out['status']}  (searched up to U_max = {args.u_max:g} m/s)")
        else:
            print(f"  U_cr = {out['U_cr']:.4f} m/s   status: {out['status']}")
            if clean.get("f_cr") is not None:
                print(f"  f_cr = {out['f_cr']:.5f} Hz   K_cr = {out['K_cr']:.5f}")
        if out.get("message"):
            print(f"  {out['message']}")
        if _table_text(out.get("fd_table")):
            print("  " + _table_text(out["fd_table"]))
        if clean.get("unresolved_crossings_below"):
            print("  " + unresolved_warning(out["unresolved_crossings_below"]).lstrip("; "))
        if clean.get("U_divergence") is not None:
            print(f"  static divergence at U = {out['U_divergence']:.4f} m/s")
        if clean.get("flutter_mode_name"):
            f0 = clean.get("flutter_mode_origin_hz")
            print(f"  flutter mode: {out['flutter_mode_name']} (the branch that starts as still-air mode "
                  f"{out['flutter_mode_name']}{', %.3f Hz' % f0 if f0 else ''})")
            print("  kinetic-energy shares at U_cr: "
                  + ", ".join(f"{k} {v:.3f}" for k, v in out["mode_participation"].items())
                  + f"  (largest: {out['energy_dominant_mode']})")
        if clean.get("mode"):
            names = clean.get("mode_by_name") or {f"q{i}": ab for i, ab in enumerate(clean["mode"])}
            print("  flutter mode vector (modal coordinates, unit norm): "
                  + ", ".join(f"{k} {a:+.4f}{b:+.4f}i" for k, (a, b) in names.items()))
        if out["sensitivities"]:
            print("  sensitivities dU_cr/dp:")
            for k, v in out["sensitivities"].items():
                print(f"    {k:32s} {v:+.6e} {out['sensitivities_units'][k]}" if v is not None
                      else f"    {k:32s} (non-finite)")
        elif "sensitivities_status" in out:
            print(f"  sensitivities: none (status {out['sensitivities_status']})")
        if args.plot and system is not None:
            print(f"  wrote {args.plot}")
        for row in out.get("in_wind_modes", []):
            print(f"  in-wind modes at U = {row['U']:g} m/s ({method})" +
                  (f": status {row['status']} ({row['message']})" if row.get("message") else ":"))
            if row.get("status") == "static_divergence":
                continue
            for m in row["modes"]:
                f, z = m["frequency_hz"], m["damping_ratio"]
                shape = ", ".join(f"{k} {a:+.3f}{b:+.3f}i" for k, (a, b) in m["shape"].items()
                                  if a is not None and b is not None)
                print(f"    {m['name']:>10s}  f = {f if f is not None else float('nan'):.5f} Hz  "
                      f"zeta = {z if z is not None else float('nan'):+.5f}  shape: {shape}")
    # exit code (jaxaero.cli._common): 0 for an answer (successful, no_instability, static_divergence, Selberg's
    # estimate), 1 where the numerics did not deliver one (not_converged, k_out_of_range, unstable_at_u_min,
    # non-finite sensitivities, ...)
    in_wind = [row["status"] for row in out.get("in_wind_modes", []) if "status" in row]
    return exit_code(out["status"], *([out["sensitivities_status"]] if "sensitivities_status" in out else []),
                     *in_wind)

