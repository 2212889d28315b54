"""The ``jaxaero`` command line (app layer), one module per command.

    jaxaero cases [--json]                                              (jaxaero.cli.cases)
    jaxaero simulate CASE [--model QS] [--U 40] [--duration S] [--dt S] [--save-every N] [--node 0]
                          [--out result.csv] [--plot result.png] [--json]    (jaxaero.cli.simulate)
    jaxaero flutter [CASE] [--method pk|state-space|rfa|mbm|cmbm|selberg] [--model M]
                          [--sensitivities] [--json] [--plot F]              (jaxaero.cli.flutter)
    jaxaero buffet CASE [--speeds U1 U2 …] [--samples N] [--model M] [--admittance A] [--json]
                       [--out F.csv] [--plot F.png]                  (jaxaero.cli.buffet)
    jaxaero reliability [CASE] --wind gumbel:45,5 [--random N=D:P1,P2@TARGET] [--samples N] [--json]
                       [--plot F.png]                                    (jaxaero.cli.reliability)

``CASE`` is an embedded case name (``jaxaero cases``) or a path to a case ``.toml`` file (format:
:mod:`jaxaero.io`).  ``--model`` takes any name of the force-model registry
(:mod:`jaxaero.forces.registry`), including models registered by the user before calling :func:`main`.
Exit codes, the same for every command (:func:`jaxaero.cli._common.exit_code`, printed by ``jaxaero
--help``): **0** the answer — success, or a physical outcome within the range asked (``no_instability`` up
to ``--u-max``, ``static_divergence``, ``unstable`` above U_cr in ``buffet``); **1** the numerics did not
deliver it (a run stopped early: ``diverged``/``nonfinite``/``out_of_range`` or a check inside the compiled
program; ``not_converged``, ``k_out_of_range``, ``unstable_at_u_min``, non-finite sensitivities, failed
Monte Carlo members); **2** bad input (a flag or case file, named in the message on stderr, no
traceback).  JSON output carries the status name (``"successful"``, ``"diverged"``, …) and its
``status_code``.

The command runs in float64: :func:`main` enables ``jax_enable_x64`` once, before any command runs
(never at import).

Start-up (issue #17): only the module of the command that runs is imported (``jaxaero --help`` imports
them all), and compiled XLA programs are kept in a persistent compilation cache, so a second run of the
same analysis skips XLA compilation.  The cache lives in ``$JAXAERO_CACHE_DIR`` or, by default,
``$XDG_CACHE_HOME/jaxaero`` (``~/.cache/jaxaero``), one sub-directory per jax/jaxlib version (JAX's own
cache keys also carry the versions, the backend and the compile options, so entries are never reused
across versions).  Opt out with ``--no-cache`` or ``JAXAERO_NO_CACHE=1``; a cache directory set by the
user through JAX's own ``JAX_COMPILATION_CACHE_DIR`` is respected.

Compilation (issue #17): when :func:`main` starts in a fresh process it applies jaxaero's XLA:CPU setting
(:func:`jaxaero.xla_config.configure_cpu`): XLA:CPU's elemental emitters instead of the MLIR fusion
emitters (the flutter program of ``jaxaero flutter`` compiles in 38 % less time and runs as fast). The
flutter program is also compiled without LLVM's optimisation passes
(:data:`jaxaero.cli._aot.FLUTTER_COMPILER_OPTIONS`). Results agree with the library's own programs under
XLA's defaults to rounding: the two emitters evaluate some transcendental functions differently in the
last bits. Settings of the user's own in ``XLA_FLAGS`` are kept. An in-process call of :func:`main` after
JAX has started (tests, notebooks) changes nothing.

Adding a command: a module with ``add_subparser(subparsers)`` (which sets ``func=run``) and
``run(args) -> int``, named in :data:`COMMANDS`.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pathlib
import sys

from ._common import EXIT_FAILED, EXIT_INPUT, EXIT_POLICY, CLIError, runtime_error_message
from ._parser import Parser

__all__ = ["main", "build_parser", "COMMANDS", "CLIError", "cache_directory", "runtime_error_message"]

#: The command names and their modules (``jaxaero.cli.<module>``), in the order ``jaxaero --help``
#: lists them.  A module is imported only when its command runs.
COMMANDS = {
    "cases": "cases",
    "models": "models",
    "import-wawi": "import_wawi",
    "simulate": "simulate",
    "flutter": "flutter",
    "buffet": "buffet",
    "reliability": "reliability",
    "stability": "stability",
    "fit": "fit",
}


def _command_module(name: str):
    return importlib.import_module(f"{__name__}.{COMMANDS[name]}")


def _requested_command(argv) -> str | None:
    """The command named on the command line (its first non-option word), if it is a known one."""
    for word in argv:
        if not word.startswith("-"):
            return word if word in COMMANDS else None
    return None


def build_parser(commands=None) -> argparse.ArgumentParser:
    """The argument parser with the sub-parsers of ``commands`` (default: every command)."""
    parser = Parser(prog="jaxaero", description="Bridge-deck aerodynamics in JAX.",
                                     epilog=EXIT_POLICY, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "--no-cache", action="store_true",
        help="do not use the persistent compilation cache (also: JAXAERO_NO_CACHE=1)",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMANDS if commands is None else commands:
        _command_module(name).add_subparser(sub)
    return parser


def cache_directory() -> pathlib.Path:
    """Where the CLI keeps compiled programs: ``$JAXAERO_CACHE_DIR`` or ``$XDG_CACHE_HOME/jaxaero``
    (default ``~/.cache/jaxaero``), in a sub-directory per jax/jaxlib version
    (:func:`jaxaero.xla_config.default_cache_directory`)."""
    from ..xla_config import default_cache_directory

    return default_cache_directory()


def _enable_compilation_cache(no_cache: bool) -> None:
    """Turn on JAX's persistent compilation cache for this process (every program, however small:
    the CLI's programs each compile in well under JAX's default 1 s threshold)."""
    import jax

    if no_cache or os.environ.get("JAXAERO_NO_CACHE", "").strip() not in ("", "0"):
        return
    if not jax.config.jax_compilation_cache_dir:  # the user's JAX_COMPILATION_CACHE_DIR wins
        path = cache_directory()
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError:  # a read-only home: run without the cache rather than fail
            return
        jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    from . import _aot

    _aot.ENABLED = True


def _set_compile_flags() -> None:
    """jaxaero's XLA:CPU setting for this process (:func:`jaxaero.xla_config.configure_cpu`), if XLA
    has not started yet; a no-op otherwise."""
    from ..xla_config import configure_cpu

    configure_cpu(strict=False)


def main(argv=None) -> int:
    """Entry point of the ``jaxaero`` command; returns the exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    _set_compile_flags()
    requested = _requested_command(argv)
    parser = build_parser(None if requested is None else [requested])
    args = parser.parse_args(argv)  # argparse exits with code 2 on usage errors

    import jax

    jax.config.update("jax_enable_x64", True)
    _enable_compilation_cache(args.no_cache)
    try:
        return int(args.func(args))
    except (CLIError, ValueError, FileNotFoundError) as e:
        print(f"jaxaero {args.command}: error: {e}", file=sys.stderr)
        return EXIT_INPUT
    except RuntimeError as e:  # a check inside jit (eqx.error_if) stopped the run: its message, not the trace
        msg = runtime_error_message(e)
        if msg is None:
            raise
        print(f"jaxaero {args.command}: run stopped: {msg}", file=sys.stderr)
        return EXIT_FAILED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
