"""The ``jaxaero`` command line.

    jaxaero cases [--json]
    jaxaero flutter [CASE] [--method pk|state-space|rfa|mbm|cmbm|selberg] [--sensitivities] [--json] [--plot F]
    jaxaero buffet CASE --samples N --speeds U1 U2 … [--json]
    jaxaero simulate CASE [--model QS] [--U 40] [--duration S] [--dt S] [--save-every N]
                          [--node 0]
                          [--out result.csv] [--plot result.png] [--json]

``CASE`` is an embedded case name (``jaxaero cases``) or a path to a case ``.toml`` file (format:
:mod:`jaxaero.io`).  ``simulate`` runs a coupled time-domain simulation, optionally writes the result CSV
(columns ``t, eta_1 … eta_n, y, z, theta, D, L, M`` of node 0, or ``--node``) and a figure, and prints a short summary
(or one JSON object with ``--json``).  Input errors print a message to stderr and exit with code 2;
a run that did not complete (status diverged, non-finite, or model input out of range — e.g. an angle
of attack outside a table with ``extrapolation = "error"``) still writes its outputs up to that point
and exits with code 1.

The command runs in float64 (``jax_enable_x64`` is enabled in :func:`main`, never at import).

Adding a subcommand: write ``_register_<name>(subparsers)`` that adds its parser and sets
``func=<handler(args) -> int>``, and append it to :data:`SUBCOMMANDS`.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

__all__ = ["main", "SUBCOMMANDS"]


class CLIError(Exception):
    """An input problem reported to the user without a traceback (exit code 2)."""


# ---------------------------------------------------------------------------------------------
# cases
# ---------------------------------------------------------------------------------------------


def _register_cases(sub):
    p = sub.add_parser("cases", help="list the embedded reference cases")
    p.add_argument("--json", action="store_true", help="print a JSON list of {name, description}")
    p.set_defaults(func=_cmd_cases)


def _cmd_cases(args) -> int:
    from .io import list_cases

    cases = list_cases()
    if args.json:
        print(json.dumps([{"name": n, "description": d} for n, d in cases], indent=2))
    else:
        width = max(len(n) for n, _ in cases)
        for n, d in cases:
            print(f"{n:<{width}}  {d}")
    return 0


# ---------------------------------------------------------------------------------------------
# simulate
# ---------------------------------------------------------------------------------------------


def _register_simulate(sub):
    p = sub.add_parser("simulate", help="coupled time-domain run of a case")
    p.add_argument("case", help="embedded case name or path to a case .toml file")
    p.add_argument("--model", default=None, help="force model: ST, LST, QS, LQS, LU, or (built for the run's mean speed from the case's FDs) CQS, MQS, MBM, CMBM (default: the case's)")
    p.add_argument("--U", type=float, default=None, help="mean wind speed in m/s (default: the case's)")
    p.add_argument("--duration", type=float, default=None, help="duration in s (default: the case's)")
    p.add_argument("--dt", type=float, default=None, help="time step in s (default: the case's)")
    p.add_argument("--save-every", type=int, default=None, help="keep every N-th step (default: the case's)")
    p.add_argument("--node", type=int, default=0, help="span node reported in the summary and CSV (default 0)")
    p.add_argument("--out", default=None, help="write the result as CSV to this path")
    p.add_argument("--plot", default=None, help="write a figure to this path (needs matplotlib: jaxaero[plot])")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the summary")
    p.set_defaults(func=_cmd_simulate)


def _cmd_simulate(args) -> int:
    import jax

    from .io import load_case, result_summary, write_result_csv

    if args.plot is not None:
        try:
            from .plotting import require_matplotlib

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
        print(f"jaxaero simulate: run stopped: {_runtime_message(msg)}", file=sys.stderr)
        return 1
    wall = time.perf_counter() - t0
    if not 0 <= args.node < case.structure.n_nodes:
        raise CLIError(f"--node {args.node}: the structure has nodes 0 … {case.structure.n_nodes - 1}")
    summary = result_summary(result, node=args.node)
    if args.out:
        comment = f"jaxaero simulate {case.name}: model {model_name}, U = {U} m/s, dt = {dt} s, status {summary['status']}"
        try:
            write_result_csv(args.out, result, comment=comment, node=args.node)
        except OSError as e:
            raise CLIError(f"--out {args.out}: {e}") from None
    if args.plot:
        from .plotting import save_result_plot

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
        print(f"status: {summary['status']}")
        units = {"y": "m", "z": "m", "theta": "rad"}
        for k in ("y", "z", "theta"):
            print(f"  {k:<5}  rms {summary['rms'][k]:.6g} {units[k]:<3}  max |.| {summary['max'][k]:.6g} {units[k]}")
        print(f"wall time: {wall:.2f} s")
        if args.out:
            print(f"wrote {args.out}")
        if args.plot:
            print(f"wrote {args.plot}")
    if summary["status_code"] != 0:
        print(f"jaxaero simulate: run stopped early: {summary['status']}", file=sys.stderr)
        return 1
    return 0


def _runtime_message(lines):
    """The informative line of a run-time error raised inside jit (equinox prints a long preamble)."""
    for line in reversed(lines):
        if "RuntimeError:" in line:
            return line.split("RuntimeError:", 1)[1].strip()
    for line in lines:
        if "outside" in line:
            return line.strip()
    return lines[0].strip() if lines else "unknown error"


# ---------------------------------------------------------------------------------------------
# Subcommand registry (each feature module owns its parser: flutter_cli, buffet_cli)
# ---------------------------------------------------------------------------------------------


def _register_flutter(sub):
    from . import flutter_cli

    flutter_cli.add_subparser(sub)


def _register_buffet(sub):
    from . import buffet_cli

    buffet_cli.add_subparser(sub)


SUBCOMMANDS = [
    _register_cases,
    _register_simulate,
    _register_flutter,
    _register_buffet,
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="jaxaero", description="Bridge-deck aerodynamics in JAX.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for register in SUBCOMMANDS:
        register(sub)
    return parser


def main(argv=None) -> int:
    """Entry point of the ``jaxaero`` command; returns the exit code."""
    import jax

    jax.config.update("jax_enable_x64", True)
    parser = build_parser()
    args = parser.parse_args(argv)  # argparse exits with code 2 on usage errors
    try:
        return int(args.func(args))
    except (CLIError, ValueError, FileNotFoundError) as e:
        print(f"jaxaero {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
