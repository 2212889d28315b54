"""The ``jaxaero`` command line (app layer), one module per command.

    jaxaero cases [--json]                                              (jaxaero.cli.cases)
    jaxaero simulate CASE [--model QS] [--U 40] [--duration S] [--dt S] [--save-every N] [--node 0]
                          [--out result.csv] [--plot result.png] [--json]    (jaxaero.cli.simulate)
    jaxaero flutter [CASE] [--method pk|state-space|rfa|mbm|cmbm|selberg] [--model M]
                          [--sensitivities] [--json] [--plot F]              (jaxaero.cli.flutter)
    jaxaero buffet CASE --samples N --speeds U1 U2 … [--model M] [--json]   (jaxaero.cli.buffet)

``CASE`` is an embedded case name (``jaxaero cases``) or a path to a case ``.toml`` file (format:
:mod:`jaxaero.io`).  ``--model`` takes any name of the force-model registry
(:mod:`jaxaero.forces.registry`), including models registered by the user before calling :func:`main`.
Input errors print a message to stderr and exit with code 2; a run that did not complete (a
non-successful :class:`jaxaero._results.RESULTS` status) exits with code 1.  JSON output carries the
status name (``"successful"``, ``"diverged"``, …) and its ``status_code``.

The command runs in float64: :func:`main` enables ``jax_enable_x64`` once, before any command runs
(never at import).

Adding a command: a module with ``add_subparser(subparsers)`` (which sets ``func=run``) and
``run(args) -> int``, appended to :data:`COMMANDS`.
"""

from __future__ import annotations

import argparse
import sys

import jax

from . import buffet, cases, flutter, simulate
from ._common import CLIError

__all__ = ["main", "build_parser", "COMMANDS", "CLIError"]

#: The command modules, in the order ``jaxaero --help`` lists them.
COMMANDS = (cases, simulate, flutter, buffet)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="jaxaero", description="Bridge-deck aerodynamics in JAX.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for command in COMMANDS:
        command.add_subparser(sub)
    return parser


def main(argv=None) -> int:
    """Entry point of the ``jaxaero`` command; returns the exit code."""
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
