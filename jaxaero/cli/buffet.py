"""``jaxaero buffet CASE --samples N --speeds U1 U2 … [--model M] [--json]``: buffeting of a case in
turbulent wind.

For every mean speed: the frequency-domain σ of (y, z, θ) (:func:`jaxaero.buffeting.buffeting_response`,
the case's force model linearised, unit or Davenport/Sears admittance, self-excited forces from the
model's motion terms or — ``--self-excited fd`` — from the case's flutter derivatives) and the Monte Carlo
ensemble σ with its 95 % interval and per-member statuses (:func:`jaxaero.ensemble.run_ensemble`; in
JSON ``status`` is ``{RESULTS name: count}``).  ``--model`` takes any registered force model
(:func:`jaxaero.forces.registry.names`); per-speed models (CQS, MQS, MBM, CMBM) are built once per
speed.  Turbulence: von Kármán with intensities/length scales from the flags (defaults K17 §4: I_u 12 %,
I_w 6 %, L_u 140 m, L_w 56 m), Davenport coherence.  Section cases only (one node) for the ensemble.
"""

from __future__ import annotations

import json
import math

import numpy as np

from ..buffeting import (
    BuffetingAerodynamics,
    DavenportAdmittance,
    FlutterDerivativeSelfExcited,
    NoSelfExcited,
    SearsAdmittance,
    UnitAdmittance,
    buffeting_response,
)
from ..ensemble import run_ensemble
from ..forces import registry
from ..io import load_case, per_speed
from ..wind import DavenportCoherence, SpectralRepresentation, VonKarmanSpectrum

__all__ = ["add_subparser", "run"]


def add_subparser(subparsers):
    p = subparsers.add_parser("buffet", help="frequency-domain and Monte Carlo buffeting of a case")
    p.add_argument("case", help="embedded case name or path to a case .toml")
    p.add_argument("--samples", type=int, default=32, help="ensemble members per speed (0: frequency domain only)")
    p.add_argument("--speeds", type=float, nargs="+", required=True, help="mean wind speeds (m/s)")
    p.add_argument("--model", default=None, help=f"force model, a registered name ({', '.join(registry.names())}; "
                   "per-speed models are built for each speed; default the case's)")
    p.add_argument("--duration", type=float, default=600.0, help="record length after the transient (s)")
    p.add_argument("--transient", type=float, default=60.0, help="discarded start-up (s)")
    p.add_argument("--dt", type=float, default=0.05, help="time step (s)")
    p.add_argument("--fmax", type=float, default=None, help="highest simulated frequency (Hz; default Nyquist)")
    p.add_argument("--intensity", type=float, nargs=3, default=(0.12, 0.09, 0.06), metavar=("IU", "IV", "IW"))
    p.add_argument("--length-scale", type=float, nargs=3, default=(140.0, 50.0, 56.0), metavar=("LU", "LV", "LW"))
    p.add_argument("--coherence", type=float, default=8.0, help="Davenport decay coefficient")
    p.add_argument("--admittance", choices=("unit", "sears", "davenport"), default="unit")
    p.add_argument("--self-excited", choices=("model", "fd", "none"), default="model")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print results as JSON")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    if args.samples < 0:
        raise ValueError(f"--samples must be >= 0, got {args.samples}")
    if not args.speeds or any(not (u > 0) or not math.isfinite(u) for u in args.speeds):
        raise ValueError(f"--speeds must be finite and > 0, got {args.speeds}")
    case = load_case(args.case)
    by_speed = per_speed(args.model or case.model_name)  # built for one mean speed
    models = [case.force_model(args.model, U=u) for u in args.speeds] if by_speed else [case.force_model(args.model)]
    st = case.structure
    spec = VonKarmanSpectrum(args.intensity, args.length_scale)
    coh = DavenportCoherence(args.coherence)
    adm = {"unit": UnitAdmittance(), "sears": SearsAdmittance(), "davenport": DavenportAdmittance()}[args.admittance]
    if args.self_excited == "fd":
        if case.flutter_derivatives is None:
            raise ValueError(f"case {case.name!r} has no flutter derivatives: use --self-excited model|none")
        se = FlutterDerivativeSelfExcited(case.flutter_derivatives, case.B, case.rho)
    elif args.self_excited == "none":
        se = NoSelfExcited()
    else:
        se = None
    aeros = [BuffetingAerodynamics(m, case.B, adm, se) for m in models]
    dt = float(args.dt)
    n_disc = int(round(args.transient / dt))
    n_steps = int(round(args.duration / dt)) + n_disc
    f_max = 0.5 / dt if args.fmax is None else float(args.fmax)
    if st.n_nodes != 1 and args.samples:
        raise ValueError("buffet: the Monte Carlo ensemble of the CLI supports section cases (one node)")
    nper = min(4096, 2 * ((n_steps - n_disc) // 4))
    out = []
    fd = [buffeting_response(st, aeros[i if by_speed else 0], u, spec, f_max=f_max) for i, u in enumerate(args.speeds)]
    ens = None
    if args.samples:
        gen = SpectralRepresentation(spec, coh, [0.0], dt=dt / 2, n_samples=2 * n_steps + 1, f_max=f_max,
                                     components=("u", "v", "w"))
        groups = [(m, [u]) for m, u in zip(models, args.speeds)] if by_speed else [(models[0], list(args.speeds))]
        sig, hal, counts = [], [], []
        for m, us in groups:
            ens = run_ensemble(st, m, gen, us, args.samples, seed=args.seed, dt=dt, n_steps=n_steps,
                               discard_steps=n_disc, nperseg=nper, progress=not args.json)
            s_, h_ = ens.q_std()
            sig.append(s_)
            hal.append(h_)
            counts += ens.status_counts()
        sigma, half = np.concatenate(sig), np.concatenate(hal)
    for i, u in enumerate(args.speeds):
        row = {"U": u, "fd_std": np.asarray(fd[i].node_std)[0].tolist(),
               "fd_peak_factor": np.asarray(fd[i].peak_factor(args.duration))[0].tolist()}
        if ens is not None:
            row["mc_std"] = sigma[i, 0].tolist()
            row["mc_ci95"] = half[i, 0].tolist()
            row["status"] = counts[i]
        out.append(row)
    if args.json:
        print(json.dumps({"case": case.name, "samples": args.samples, "dofs": ["y", "z", "theta"], "results": out}))
    else:
        print(f"case {case.name}: sigma of (y [m], z [m], theta [rad]); {args.samples} members per speed")
        for row in out:
            line = f"U = {row['U']:6.2f} m/s  FD " + " ".join(f"{v:.4g}" for v in row["fd_std"])
            if "mc_std" in row:
                line += "  MC " + " ".join(f"{v:.4g}±{h:.2g}" for v, h in zip(row["mc_std"], row["mc_ci95"]))
                line += f"  ok {row['status']['successful']}/{args.samples}"
            print(line)
    return 0
