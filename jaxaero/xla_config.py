"""XLA:CPU settings for jaxaero's workloads: quicker compilation and less compilation memory.

XLA reads the ``XLA_FLAGS`` environment variable once, when JAX creates its first backend (at the first
operation that makes an array). :func:`configure_cpu` adds jaxaero's setting to that variable, so it has
to run before that point: first thing in a script or notebook, after the imports. ``import jax`` and
``jax.config.update`` do not start a backend. A setting the user already put in ``XLA_FLAGS`` is kept.
The ``jaxaero`` command applies it to its own process (:mod:`jaxaero.cli`). The test session applies it
too (``tests/conftest.py``). Importing ``jaxaero`` never does.

The setting: ``--xla_cpu_use_fusion_emitters=false``
    This selects XLA:CPU's elemental emitters instead of its MLIR fusion emitters.
    - The flutter program compiles in 2.1 s instead of 3.4 s, and runs as fast.
    - Compile-bound tests run faster: ``tests/test_flutter.py`` and ``tests/test_ensemble.py`` take 50 s
      instead of 75 s from an empty compilation cache. Whole default runs vary more with the machine
      (5:56–8:38 over four runs, 6:20 in the last fresh-clone CI run, against 7:30–8:12
      before).
    - A 1,000-member ensemble's peak memory drops from 0.57 to 0.43 GiB (``benchmarks/ensemble.py``); the
      difference is compilation memory.
    - Results agree with XLA's defaults to rounding. The emitters evaluate some transcendental functions
      differently in the last bits (``tests/test_xla_config.py``).

Not used: ``--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=N``.
    It makes XLA:CPU compile a whole ``lax.scan`` loop as one function instead of dispatching its
    30–40 kernels at every step. The single-trajectory QS simulation of ``benchmarks/simulate.py`` then
    runs at 0.6 µs per step instead of 1.4 µs, faster than the numba loop. But under jaxlib 0.10.2 the
    option gives wrong results: a vmapped ensemble whose mean speed is a runtime array (``run_ensemble``
    in ``tests/test_registry.py``) differs from the same members run one by one by 1e-5 relative, and the
    difference is not rounding. So jaxaero does not set it, and the benchmark reports it only as a
    diagnostic (``ratio_vs_numba_small_loops``).

Example::

    import jaxaero.xla_config
    jaxaero.xla_config.configure_cpu()   # before the first JAX computation
    from jaxaero.simulate import simulate
"""

from __future__ import annotations

import os
import shlex

__all__ = ["CPU_FLAGS", "configure_cpu", "xla_flags_with", "backend_started", "enable_cache", "default_cache_directory"]

#: jaxaero's XLA:CPU flags (name → value), added by :func:`configure_cpu` (module docstring).
CPU_FLAGS = {"xla_cpu_use_fusion_emitters": "false"}


def _tokens(flags: str) -> list[str]:
    try:
        return shlex.split(flags)
    except ValueError as e:  # an unbalanced quote: XLA would not parse it either
        raise ValueError(f"XLA_FLAGS={flags!r} is not a valid flag list: {e}") from None


def xla_flags_with(flags: str = "") -> str:
    """The ``XLA_FLAGS`` string ``flags`` with :data:`CPU_FLAGS` added. A flag that the string already sets,
    to any value, is left as it is. A pure function of its argument; it sets nothing."""
    tokens = _tokens(flags)
    names = {t.lstrip("-").split("=", 1)[0] for t in tokens}
    tokens += [f"--{name}={value}" for name, value in CPU_FLAGS.items() if name not in names]
    return " ".join(shlex.quote(t) for t in tokens)


def backend_started() -> bool:
    """Whether JAX has created its backends in this process (after which ``XLA_FLAGS`` is not read again).
    ``False`` where this jax version does not say (then setting the variable is harmless)."""
    try:
        from jax._src import xla_bridge

        return bool(xla_bridge.backends_are_initialized())
    except (ImportError, AttributeError):
        return False


def configure_cpu(*, strict: bool = True) -> str:
    """Add :data:`CPU_FLAGS` to ``os.environ["XLA_FLAGS"]`` for this process; returns the new value.

    Call before the first JAX computation (module docstring). Once JAX has started, the setting can no
    longer take effect. If it is already in the environment, the call returns the current value (calling
    twice is harmless). Otherwise it raises ``RuntimeError`` (``strict``, the default) or returns the
    current value unchanged (``strict=False``, what the CLI does for in-process calls). GPU and TPU
    backends ignore these CPU flags.
    """
    current = os.environ.get("XLA_FLAGS", "")
    wanted = xla_flags_with(current)
    if wanted == " ".join(shlex.quote(t) for t in _tokens(current)):
        return current
    if backend_started():
        if strict:
            raise RuntimeError(
                "jaxaero.xla_config.configure_cpu() was called after JAX started its backends, so XLA will not "
                f"read the setting any more (XLA_FLAGS={current!r}). Call it before the first JAX computation, "
                f"or start Python with XLA_FLAGS={wanted!r}")
        return current
    os.environ["XLA_FLAGS"] = wanted
    return wanted


def default_cache_directory():
    """Where jaxaero keeps compiled programs: ``$JAXAERO_CACHE_DIR`` or ``$XDG_CACHE_HOME/jaxaero`` (default
    ``~/.cache/jaxaero``), in a sub-directory per jax/jaxlib version (a program compiled by one version is never
    offered to another)."""
    import pathlib

    import jax
    import jaxlib

    root = os.environ.get("JAXAERO_CACHE_DIR")
    if not root:
        xdg = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        root = os.path.join(xdg, "jaxaero")
    return pathlib.Path(root) / f"xla-jax{jax.__version__}-jaxlib{jaxlib.__version__}"


def enable_cache(directory=None, *, min_compile_time_s: float = 0.0):
    """Opt in to JAX's persistent compilation cache for this process, as the ``jaxaero`` command does: every
    program compiled from now on (however quick to compile, by default) is written to ``directory``
    (default :func:`default_cache_directory`) and a later process with the same program, shapes, options and
    versions loads it instead of compiling — the first ``flutter_speed`` of a fresh Python process then costs
    its run time, not its compile time.  A cache directory the user already gave JAX
    (``JAX_COMPILATION_CACHE_DIR``) is kept unless ``directory`` is given.  Returns the directory, or None when
    it cannot be created (a read-only home: no cache, no error).  ``import jaxaero`` never calls this."""
    import pathlib

    import jax

    if not min_compile_time_s >= 0:
        raise ValueError(f"enable_cache: min_compile_time_s = {min_compile_time_s!r}: must be >= 0 (s)")
    if directory is None and jax.config.jax_compilation_cache_dir:
        path = pathlib.Path(jax.config.jax_compilation_cache_dir)
    else:
        path = pathlib.Path(directory) if directory is not None else default_cache_directory()
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError:
            return None
        jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", float(min_compile_time_s))
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return path
