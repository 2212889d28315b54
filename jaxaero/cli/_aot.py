"""Ahead-of-time programs for the CLI: trace an analysis once, keep it, call it on later runs.

JAX's persistent compilation cache (turned on by :func:`jaxaero.cli.main`) removes XLA compilation
from a repeated command, but every run still *traces* and lowers its programs — for the flutter solve of
``jaxaero flutter`` about as long as the rest of the start-up.  :func:`exported_call` removes that too:
the first run exports the jitted function with :mod:`jax.export` (StableHLO, JAX's own versioned
serialisation — no pickle) into the cache directory; later runs deserialise it and call it, and XLA
compilation of the deserialised module is again a hit of the persistent compilation cache.

An entry is keyed by everything the program depends on: a tag, the static part of the arguments (the
pytree structure with every non-array leaf and static field, as equinox's ``filter_jit`` sees it), the
shapes and dtypes of the array leaves, the options, JAX's precision and promotion settings, the
jax/jaxlib versions and backend, and a hash of the source of the ``jaxaero`` package (an edited
library never reuses a stale program).  A structure whose printed form is not faithful (e.g. an object
printed with its memory address) only misses the cache.  Anything unexpected while reading or writing
an entry falls back to the ordinary traced call.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import os
import pathlib
import tempfile

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._repr import result_repr

__all__ = ["HostFlutterResult", "exported_call", "flutter_solve", "flutter_speed"]


@functools.lru_cache(maxsize=1)
def _source_hash() -> str:
    """sha256 of every ``.py`` file of the jaxaero package (names and contents)."""
    root = pathlib.Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()


#: Programs already built in this process, by key (an in-process call of :func:`jaxaero.cli.main`, e.g. in
#: tests, neither re-traces nor re-compiles an analysis it ran before).
_IN_PROCESS: dict = {}


#: Whether :func:`jaxaero.cli.main` turned the CLI's caches on for this process (``--no-cache`` and
#: ``JAXAERO_NO_CACHE=1`` leave it off; a compilation cache set up by someone else, e.g. a test session,
#: does not turn it on).
ENABLED = False


def _directory() -> pathlib.Path | None:
    """Where the exported programs live: next to the compilation cache; None when the CLI's caches are off."""
    cache = jax.config.jax_compilation_cache_dir
    return None if not (ENABLED and cache) else pathlib.Path(cache) / "exported"


def _key(tag: str, static, treedef, leaves, options) -> str:
    sig = [(tuple(leaf.shape), str(leaf.dtype)) for leaf in leaves]
    settings = (jax.config.jax_enable_x64, jax.config.jax_numpy_rank_promotion,
                jax.config.jax_numpy_dtype_promotion, jax.default_backend(), jax.__version__,
                __import__("jaxlib").__version__)
    static_leaves, static_def = jax.tree_util.tree_flatten(static)
    text = repr((tag, str(static_def), [repr(v) for v in static_leaves], str(treedef), sig, repr(options), settings,
                 _source_hash()))
    return hashlib.sha256(text.encode()).hexdigest()[:40]


def _write(path: pathlib.Path, exported) -> None:
    """Keep ``exported`` at ``path``, atomically (a concurrent run never reads half a file); a failure
    (read-only cache, serialisation unavailable) only means the next run traces again."""
    tmp = None
    try:
        data = exported.serialize()
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
        tmp = None
    except (OSError, ImportError):
        pass
    finally:
        if tmp is not None:
            pathlib.Path(tmp).unlink(missing_ok=True)


#: XLA options of the flutter program of ``jaxaero flutter`` (on top of the CLI's process settings,
#: :func:`jaxaero.xla_config.configure_cpu`): a command solves once, so LLVM's optimisation passes cost
#: more than they save — the program compiles in 0.7 s less and one solve takes 7 instead of 4 ms; the
#: same U_cr to rounding (tests/test_cli_cache.py).
FLUTTER_COMPILER_OPTIONS = {"xla_backend_optimization_level": 0}


def exported_call(tag: str, fn, args, options=(), compiler_options=None):
    """``fn(args)`` through a kept ahead-of-time program (module docstring).

    ``fn(args)`` must return a tuple of arrays; ``args`` is any pytree (equinox modules included): its
    array leaves are the program's inputs, everything else is baked into the program (and the key).
    ``options`` (hashable by ``repr``) must hold every other value ``fn`` closes over; ``compiler_options``
    (a dict of XLA options) are passed to the compilation (JAX's compilation cache keys them).
    """
    dyn, static = eqx.partition(args, eqx.is_array)
    leaves, treedef = jax.tree_util.tree_flatten(dyn)

    def kept_program(*xs):
        return tuple(fn(eqx.combine(jax.tree_util.tree_unflatten(treedef, xs), static)))

    directory = _directory()
    key = _key(tag, static, treedef, leaves, options)
    if directory is not None and key in _NOT_EXPORTABLE:
        directory = None
    if directory is None:  # no cache: one jitted program per key and process (a second call reuses it)
        program = _IN_PROCESS.get(("jit", key, repr(compiler_options)))
        if program is None:
            program = jax.jit(kept_program, compiler_options=compiler_options)
            _IN_PROCESS[("jit", key, repr(compiler_options))] = program
        return program(*leaves)
    path = directory / f"{tag}-{key}.jaxexport"
    exported = _IN_PROCESS.get(("exported", str(path)))
    if exported is None and path.exists():
        try:
            exported = jax.export.deserialize(bytearray(path.read_bytes()))
        except Exception:  # a damaged or foreign entry: export afresh
            exported = None
    if exported is None:
        shapes = [jax.ShapeDtypeStruct(leaf.shape, leaf.dtype) for leaf in leaves]
        try:
            exported = jax.export.export(jax.jit(kept_program))(*shapes)
        except NotImplementedError:  # a program with host callbacks (e.g. a Newton solve's error check
            _NOT_EXPORTABLE.add(key)  # inside a tangent system) cannot be serialised: jit it in process
            return exported_call(tag, fn, args, options=options, compiler_options=compiler_options)
        _write(path, exported)
    _IN_PROCESS[("exported", str(path))] = exported
    call = _IN_PROCESS.get(("call", str(path), repr(compiler_options)))
    if call is None:
        def call_exported(*xs):
            return exported.call(*xs)

        call = _IN_PROCESS[("call", str(path), repr(compiler_options))] = jax.jit(
            call_exported, compiler_options=compiler_options)
    return call(*leaves)


#: Keys of programs that jax.export cannot serialise (host callbacks); they run jitted, not kept.
_NOT_EXPORTABLE: set = set()


def flutter_solve(n_sweep: int):
    """The function :func:`flutter_speed` keeps: ``(system, U_max) -> (U_cr, ω_cr, mode, branch, U_d, status
    code, B, n_unresolved)`` of :func:`jaxaero.flutter.flutter_speed` with default options (trace it inside
    :func:`jaxaero._validate.traced_violations_as_nan`, as :func:`flutter_speed` does: no host callback)."""
    from .. import flutter as fl

    def solve(args):
        s, u = args
        r = fl.flutter_speed(s, u, n_sweep=n_sweep)
        return r.U_cr, r.omega_cr, r.mode, r.branch, r.U_divergence, r.status._value, r.B, r.n_unresolved

    return solve


def flutter_speed(system, U_max, *, n_sweep: int):
    """:func:`jaxaero.flutter.flutter_speed` (default options) through :func:`exported_call`, as a
    :class:`HostFlutterResult`."""
    from .. import flutter as fl
    from .._results import RESULTS
    from .._validate import traced_violations_as_nan

    # the arguments are checked as flutter_speed checks them, before any program is looked up
    fl.roots._check_sweep_arguments("flutter_speed", U_max, None, n_sweep)
    with traced_violations_as_nan():
        outs = exported_call(
            "flutter_speed", flutter_solve(n_sweep), (system, jnp.asarray(U_max, dtype=float)), options=(n_sweep,),
            compiler_options=FLUTTER_COMPILER_OPTIONS)
    U_cr, om, mode, branch, Ud, code, B, n_unresolved = (np.asarray(x) for x in outs)
    return HostFlutterResult(U_cr=U_cr, omega_cr=om, mode=mode, branch=branch, U_divergence=Ud, B=B,
                             status=eqx.tree_at(lambda item: item._value, RESULTS.successful, code),
                             n_unresolved=n_unresolved)


@dataclasses.dataclass(frozen=True)
class HostFlutterResult:
    """The fields of a :class:`jaxaero.flutter.FlutterResult` as concrete NumPy values (``status`` the
    :class:`jaxaero._results.RESULTS` item), with its derived values computed on the host: f_cr and K_cr
    are one IEEE division or product each, the same numbers as JAX's, without an XLA program each."""

    U_cr: np.ndarray
    omega_cr: np.ndarray
    mode: np.ndarray
    branch: np.ndarray
    U_divergence: np.ndarray
    B: np.ndarray
    status: object
    n_unresolved: np.ndarray

    __repr__ = result_repr(units={"U_cr": "m/s", "omega_cr": "rad/s", "U_divergence": "m/s", "B": "m"},
                           extra={"f_cr": "Hz", "K_cr": "(-)"})

    @property
    def f_cr(self):
        """Flutter frequency (Hz), as :attr:`jaxaero.flutter.FlutterResult.f_cr`."""
        with np.errstate(all="ignore"):
            return self.omega_cr / (2 * np.pi)

    @property
    def K_cr(self):
        """Reduced flutter frequency B ω_cr / U_cr, as :attr:`jaxaero.flutter.FlutterResult.K_cr`."""
        with np.errstate(all="ignore"):
            return self.B * self.omega_cr / self.U_cr
