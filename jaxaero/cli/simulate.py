"""``jaxaero simulate CASE [--model M] [--U U] [--duration S] [--dt S] [--save-every N] [--node I]
[--out result.csv] [--plot result.png] [--json]``: a coupled time-domain run of a case.

Optionally writes the result CSV (columns ``t, eta_1 … eta_n, y, z, theta, D, L, M`` of node 0, or
``--node``) and a figure, and prints a short summary (or one JSON object with ``--json``; its
``status`` is the :class:`jaxaero._results.RESULTS` name, with ``status_code``).  ``--model`` takes any
name of the force-model registry (:func:`jaxaero.forces.registry.names`); per-speed models (CQS, MQS,
MBM, CMBM) are built for the run's mean speed.  A run that did not complete (status diverged,
nonfinite, or out_of_range — e.g. an angle of attack outside a table with ``extrapolation = "error"``)
still writes its outputs up to that point and exits with code 1.
"""

from __future__ import annotations

import json
import sys
import time

import jax

from ..forces import registry
from ..io import is_successful, load_case, result_summary, write_result_csv
from ..plotting import require_matplotlib, save_result_plot
from ._common import CLIError, runtime_message

__all__ = ["add_subparser", "run"]

UNITS = {"y": "m", "z": "m", "theta": "rad"}


def add_subparser(subparsers):
    p = subparsers.add_parser("simulate", help="coupled time-domain run of a case")
    p.add_argument("case", help="embedded case name or path to a case .toml file")
    p.add_argument("--model", default=None,
                   help=f"force model, a registered name ({', '.join(registry.names())}; per-speed models are "
                        "built for the run's mean speed; default: the case's)")
    p.add_argument("--U", type=float, default=None, help="mean wind speed in m/s (default: the case's)")
    p.add_argument("--duration", type=float, default=None, help="duration in s (default: the case's)")
    p.add_argument("--dt", type=float, default=None, help="time step in s (default: the case's)")
    p.add_argument("--save-every", type=int, default=None, help="keep every N-th step (default: the case's)")
    p.add_argument("--node", type=int, default=0, help="span node reported in the summary and CSV (default 0)")
    p.add_argument("--out", default=None, help="write the result as CSV to this path")
    p.add_argument("--plot", default=None, help="write a figure to this path (needs matplotlib: jaxaero[plot])")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the summary")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    if args.plot is not None:
        try:
            require_matplotlib()
        except ImportError as e:
            raise CLIError(f"--plot: {e}") from None
    case = load_case(args.case)
    model_name = (args.model or case.model_name).upper()
    U = args.U if args.U is not None else case.U
    if U is None:
        raise CLIError(f"case {case.name!r} has no [wind] section: give --U")
    n_steps, dt, save_every = case.n_steps(args.duration, args.dt, args.save_every)
    model = case.force_model(model_name, U=U)
    t0 = time.perf_counter()
    try:
        result = case.run(model=model, U=U, duration=n_steps * dt, dt=dt, save_every=save_every)
        jax.block_until_ready(result.q)
    except ValueError:
        raise
    except Exception as e:  # run-time checks inside jit (eqx.error_if)
        msg = str(e).strip().splitlines()
        print(f"jaxaero simulate: run stopped: {runtime_message(msg)}", file=sys.stderr)
        return 1
    wall = time.perf_counter() - t0
    if not 0 <= args.node < case.structure.n_nodes:
        raise CLIError(f"--node {args.node}: the structure has nodes 0 … {case.structure.n_nodes - 1}")
    summary = result_summary(result, node=args.node)
    ok = is_successful(result.status)
    shown = summary["status"] if ok else f"{summary['status']} ({summary['status_message']})"
    if args.out:
        comment = (f"jaxaero simulate {case.name}: model {model_name}, U = {U} m/s, dt = {dt} s, "
                   f"status {summary['status']}")
        try:
            write_result_csv(args.out, result, comment=comment, node=args.node)
        except OSError as e:
            raise CLIError(f"--out {args.out}: {e}") from None
    if args.plot:
        try:
            save_result_plot(result, args.plot, title=f"{case.name}: {model_name}, U = {U:g} m/s")
        except (OSError, ValueError) as e:
            raise CLIError(f"--plot {args.plot}: {e}") from None
    if args.json:
        out = {
            "case": case.name,
            "model": model_name,
            "U": float(U),
            "status": summary["status"],
            "status_code": summary["status_code"],
            "rms": summary["rms"],
            "max": summary["max"],
            "node": args.node,
            "n_steps": n_steps,
            "dt": dt,
            "duration": n_steps * dt,
            "n_saved": summary["n_saved"],
            "wall_time_s": wall,
            "csv": args.out,
            "plot": args.plot,
        }
        print(json.dumps(out))
    else:
        print(f"case {case.name}: model {model_name}, U = {U:g} m/s, {n_steps} steps of {dt:g} s")
        print(f"status: {shown}")
        for k in ("y", "z", "theta"):
            print(f"  {k:<5}  rms {summary['rms'][k]:.6g} {UNITS[k]:<3}  max |.| {summary['max'][k]:.6g} {UNITS[k]}")
        print(f"wall time: {wall:.2f} s")
        if args.out:
            print(f"wrote {args.out}")
        if args.plot:
            print(f"wrote {args.plot}")
    if not ok:
        print(f"jaxaero simulate: run stopped early: {shown}", file=sys.stderr)
        return 1
    return 0
