"""The one input-validation module of jaxaero: ``ValueError``s naming the field and the value.

One signature convention for every check::

    check_xxx(name, value, [extra arguments,] where="", *, traced="skip") -> value

``name`` is the field as the user wrote it (``"B"``, ``"K (reduced frequency)"``), ``value`` the array
or scalar, ``where`` a prefix naming the owner (``"LinearUnsteady."``, ``"typical_section: "``), so
that a message reads ``"LinearUnsteady.B must be > 0; got -1.0"``.  Each check returns ``value``
(possibly wrapped, see below), so a call can be used inline: ``k = check_positive("k", k,
traced="error")``.

Concrete values (NumPy arrays, Python numbers, JAX arrays outside a trace) are inspected on the host
and a violation raises ``ValueError`` naming the field, the first offending value and its index.

Traced values (a JAX tracer: the check runs inside ``jit``/``vmap``/``grad``/``scan``) cannot be
inspected on the host.  ``traced`` says what happens then:

* ``"skip"`` (default, for ``__check_init__`` of modules): the check is skipped.  A module is built
  concretely by the user first (where the check runs), and rebuilt from traced leaves only by JAX
  transformations and by ``eqx.tree_at`` inside a fit, where the leaves are images of values that
  were already checked (or are checked as a status by the caller, e.g. a fit's result).
* ``"error"`` (for functions whose inputs are commonly traced, e.g. ``theodorsen(k)`` evaluated on
  a traced reduced frequency, or a table looked up out of range inside a compiled loop): the value is
  returned wrapped in ``equinox.error_if``, which raises at run time when the predicate holds (the
  message names the field; the value itself is not known when the message is built).

Shape checks (:func:`check_shape`) use static shapes and therefore run under traces as well.
"""

from __future__ import annotations

import contextlib
import contextvars
from collections.abc import Callable, Sequence
from typing import Union

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike

__all__ = [
    "ArrayInput",
    "TRACED_POLICIES",
    "as_float_array",
    "check_choice",
    "check_damping_ratio",
    "check_finite",
    "check_float64",
    "check_grid",
    "check_in_range",
    "check_increasing",
    "check_nonnegative",
    "check_positive",
    "check_same_length",
    "check_shape",
    "check_table",
    "concrete_or_none",
    "fmt_value",
    "is_concrete",
    "is_traced",
    "traced_violations_as_nan",
]

TRACED_POLICIES = ("skip", "error")

#: What constructors of tabulated/parametric data accept: arrays, scalars and (nested) Python sequences of
#: numbers, converted with ``jnp.asarray``.  (jaxtyping's ``ArrayLike`` excludes lists; user-facing
#: constructors take them, e.g. ``LinearStaticCoefficients([1.0, 0.1, 0.0], ...)``.)
ArrayInput = Union[ArrayLike, Sequence]


# ---------------------------------------------------------------------------------------------
# Inspection helpers
# ---------------------------------------------------------------------------------------------


def is_traced(x) -> bool:
    """True when any leaf of the pytree ``x`` is a JAX tracer (inside ``jit``/``vmap``/``grad``)."""
    return any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree_util.tree_leaves(x))


def is_concrete(x) -> bool:
    """True when ``x`` holds host-inspectable values (no JAX tracer among its leaves)."""
    return not is_traced(x)


def concrete_or_none(x) -> np.ndarray | None:
    """``numpy`` view of ``x`` when it is concrete, else ``None``."""
    if is_traced(x):
        return None
    try:
        return np.asarray(x)
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
        return None


def fmt_value(v) -> str:
    """repr of a (NumPy) scalar as a plain Python number: ``0.2`` rather than ``np.float64(0.2)``."""
    try:
        return repr(np.asarray(v).item())
    except (ValueError, TypeError):
        return repr(v)


def as_float_array(x) -> jax.Array:
    """``jnp.asarray`` promoting integers/bools to the default float dtype (keeps float32/float64
    and complex)."""
    x = jnp.asarray(x)
    if not jnp.issubdtype(x.dtype, jnp.inexact):
        x = x.astype(jnp.result_type(float))
    return x


def _index(name: str, idx: tuple) -> str:
    return f"{name}[{', '.join(map(str, idx))}]" if idx else name


def _first_bad(arr, bad) -> tuple[tuple, object]:
    idx = tuple(int(i) for i in np.argwhere(bad)[0]) if arr.ndim else ()
    return idx, arr[idx] if idx else arr.reshape(())


def _check_traced_policy(traced: str) -> None:
    if traced not in TRACED_POLICIES:
        raise ValueError(f"traced={traced!r} is not a valid policy; valid: 'skip', 'error'.")


def _elementwise(name, value, where, traced, ok_np, ok_jnp, requirement, finite=True):
    """Shared body of the elementwise checks: ``ok_np``/``ok_jnp`` return the mask of valid entries;
    with ``finite`` a non-finite entry is reported as such first (concrete values)."""
    _check_traced_policy(traced)
    arr = concrete_or_none(value)
    if arr is not None:
        if finite:
            check_finite(name, arr, where)
        bad = ~ok_np(arr)
        if np.any(bad):
            idx, v = _first_bad(arr, bad)
            at = f" at {_index(name, idx)}" if idx else ""
            raise ValueError(f"{where}{name} must be {requirement}; got {fmt_value(v)}{at}.")
        return value
    if traced == "error":
        fin = "finite and " if finite else ""
        return _traced_error_if(
            value, ~ok_jnp(value), f"{where}{name} must be {fin}{requirement} (a traced value was not)."
        )
    return value


# ---------------------------------------------------------------------------------------------
# Traced violations: raise at run time, or (inside status-reporting solvers) NaN
# ---------------------------------------------------------------------------------------------

#: How a ``traced="error"`` check reports a violation: ``"raise"`` (``eqx.error_if``, a run-time
#: error) or ``"nan"`` (the checked value becomes NaN).  Set only by :func:`traced_violations_as_nan`.
_TRACED_VIOLATIONS: contextvars.ContextVar[str] = contextvars.ContextVar("jaxaero_traced_violations", default="raise")


@contextlib.contextmanager
def traced_violations_as_nan():
    """While tracing inside this context, a failed ``traced="error"`` check turns the checked value
    into NaN instead of raising at run time.

    For solvers whose contract is a status, not an exception (``flutter_speed``, ``divergence_speed``):
    a NaN reaches their result and becomes the ``nonfinite``/``not_converged`` status, per design inside
    ``vmap``, and the compiled program carries no host callback, so JAX's persistent compilation cache can
    keep it (programs with callbacks are never written to it).  Affects tracing only: a program traced
    outside the context keeps raising."""
    token = _TRACED_VIOLATIONS.set("nan")
    try:
        yield
    finally:
        _TRACED_VIOLATIONS.reset(token)


def _traced_error_if(value, pred, msg: str):
    """``eqx.error_if(value, pred, msg)``, or NaN where ``pred`` inside :func:`traced_violations_as_nan`."""
    if _TRACED_VIOLATIONS.get() == "nan" and jnp.issubdtype(jnp.result_type(value), jnp.inexact):
        return jnp.where(pred, jnp.nan, value)
    return eqx.error_if(value, pred, msg)


# ---------------------------------------------------------------------------------------------
# Elementwise value checks
# ---------------------------------------------------------------------------------------------


def check_finite(
    name: str, value, where: str = "", *, traced: str = "skip", describe: Callable[[tuple], str] | None = None
):
    """Every entry finite (no NaN, no ±inf); ``describe(index) -> str`` names an entry in messages."""
    _check_traced_policy(traced)
    arr = concrete_or_none(value)
    if arr is not None:
        bad = ~np.isfinite(arr)
        if np.any(bad):
            idx, v = _first_bad(arr, bad)
            at = f" at {_index(name, idx)}" if idx else ""
            at += f" ({describe(idx)})" if describe is not None else ""
            raise ValueError(f"{where}{name}: non-finite value {fmt_value(v)}{at}.")
        return value
    if traced == "error":
        return _traced_error_if(value, ~jnp.isfinite(value), f"{where}{name}: non-finite value (traced).")
    return value


def check_positive(name: str, value, where: str = "", *, traced: str = "skip"):
    """Every entry finite and > 0 (a non-finite entry is reported as such)."""
    return _elementwise(
        name, value, where, traced,
        lambda a: np.isfinite(a) & (a > 0), lambda a: jnp.isfinite(a) & (a > 0), "> 0",
    )


def check_nonnegative(name: str, value, where: str = "", *, traced: str = "skip"):
    """Every entry finite and >= 0 (a non-finite entry is reported as such)."""
    return _elementwise(
        name, value, where, traced,
        lambda a: np.isfinite(a) & (a >= 0), lambda a: jnp.isfinite(a) & (a >= 0), ">= 0",
    )


def check_damping_ratio(name: str, value, where: str = "", *, traced: str = "skip"):
    """Damping ratios in [0, 1): an overdamped mode is not a bridge mode."""
    return _elementwise(
        name, value, where, traced,
        lambda a: (a >= 0) & (a < 1), lambda a: (a >= 0) & (a < 1), "in [0, 1)", finite=False,
    )


def check_in_range(
    name: str,
    value,
    lo,
    hi,
    where: str = "",
    *,
    traced: str = "skip",
    what: str = "the allowed range",
    hint: str = "",
):
    """Every entry in the closed interval ``[lo, hi]`` (``lo``/``hi`` scalars, possibly traced).

    ``what`` names the interval (``"the tabulated range"``), ``hint`` is appended to the message
    (e.g. how to allow extrapolation).  Concrete only when ``value``, ``lo`` and ``hi`` all are.
    """
    _check_traced_policy(traced)
    arr, lo_c, hi_c = concrete_or_none(value), concrete_or_none(lo), concrete_or_none(hi)
    if arr is not None and lo_c is not None and hi_c is not None:
        bad = ~((arr >= lo_c) & (arr <= hi_c))
        if np.any(bad):
            _, v = _first_bad(arr, bad)
            raise ValueError(
                f"{where}{name} = {fmt_value(v)} is outside {what} [{fmt_value(lo_c)}, {fmt_value(hi_c)}]{hint}."
            )
        return value
    if traced == "error":
        return _traced_error_if(value, ~((value >= lo) & (value <= hi)), f"{where}{name} is outside {what}{hint}.")
    return value


def check_choice(name: str, value, choices: Sequence, where: str = "", *, what: str = "value"):
    """``value`` is one of ``choices`` (static options: strings, ints)."""
    if value not in tuple(choices):
        raise ValueError(
            f"{where}{name}={value!r} is not a valid {what}; valid: {', '.join(map(repr, choices))}."
        )
    return value


# ---------------------------------------------------------------------------------------------
# Precision
# ---------------------------------------------------------------------------------------------


def check_float64(where: str, what: str = "flutter analysis", *, allow_float32: bool | None = None) -> None:
    """``ValueError`` naming ``where`` unless JAX's default float is float64 (``jax_enable_x64``).

    The one float32 refusal of jaxaero's eigen analyses, roots and fits (the library never flips the
    global config; tests, the CLI and notebooks enable x64).  ``allow_float32``: ``None`` — the entry point
    offers no opt-out; ``False`` — it does (the message names ``allow_float32=True``); ``True`` — accept.
    """
    if allow_float32 or jnp.zeros(()).dtype == jnp.float64:
        return
    optout = " (or pass allow_float32=True to accept single-precision results)" if allow_float32 is not None else ""
    raise ValueError(
        f"{where}: {what} needs float64; enable it with "
        f"jax.config.update('jax_enable_x64', True) before creating arrays{optout}"
    )


# ---------------------------------------------------------------------------------------------
# Shapes, grids and tables
# ---------------------------------------------------------------------------------------------


def check_shape(name: str, value, expected: tuple, where: str = ""):
    """``value.shape == expected`` exactly (static, so checked under traces too)."""
    shape = tuple(np.shape(value))
    if shape != tuple(expected):
        raise ValueError(f"{where}{name}: expected shape {tuple(expected)}, got {shape}")
    return value


def check_increasing(name: str, value, where: str = "", *, traced: str = "skip"):
    """A 1-D sequence strictly increasing (``x[i+1] > x[i]``)."""
    _check_traced_policy(traced)
    arr = concrete_or_none(value)
    if arr is not None:
        d = np.diff(arr)
        if np.any(~(d > 0)):
            i = int(np.argwhere(~(d > 0))[0][0]) + 1
            raise ValueError(
                f"{where}{name} must be strictly increasing; {name}[{i}] = {fmt_value(arr[i])} <= "
                f"{name}[{i - 1}] = {fmt_value(arr[i - 1])}."
            )
        return value
    if traced == "error":
        return _traced_error_if(value, ~jnp.all(jnp.diff(value) > 0), f"{where}{name} must be strictly increasing.")
    return value


def check_grid(name: str, value, where: str = "", *, min_points: int = 2):
    """A tabulation grid: 1-D, at least ``min_points`` points, finite, strictly increasing.

    Concrete only (a traced grid is skipped: tables are built concretely before any fit traces them).
    """
    arr = concrete_or_none(value)
    if arr is None:
        return value
    if arr.ndim != 1:
        raise ValueError(f"{where}{name} must be 1-D; got shape {arr.shape}.")
    if arr.shape[0] < min_points:
        raise ValueError(f"{where}{name} needs at least {min_points} points; got {arr.shape[0]}.")
    check_finite(name, arr, where)
    check_increasing(name, arr, where)
    return value


def check_table(
    name: str,
    value,
    trailing: tuple,
    where: str = "",
    *,
    describe: Callable[[tuple], str] | None = None,
):
    """A table of shape ``(n, *trailing)`` with finite entries (real or complex).

    ``trailing`` may contain ``None`` for free dimensions.  ``describe(index) -> str`` names an entry
    in messages (e.g. ``"C_L at alpha index 4"``).  Concrete only (traced tables are skipped).
    """
    arr = concrete_or_none(value)
    if arr is None:
        return value
    trail = arr.shape[1:]
    ok = arr.ndim == 1 + len(trailing) and all(e is None or e == g for e, g in zip(trailing, trail))
    if not ok:
        exp = ", ".join("n" if e is None else str(e) for e in (None,) + tuple(trailing))
        raise ValueError(f"{where}{name} must have shape ({exp}); got {tuple(arr.shape)}.")
    bad = ~np.isfinite(arr)
    if np.any(bad):
        idx, v = _first_bad(arr, bad)
        desc = f" ({describe(idx)})" if describe is not None else ""
        raise ValueError(f"{where}{_index(name, idx)}{desc} is not finite: {fmt_value(v)}.")
    return value


def check_same_length(name: str, value, ref_name: str, ref, where: str = ""):
    """``value`` has one row per point of the 1-D grid ``ref`` (leading dimensions equal)."""
    arr, ref_c = concrete_or_none(value), concrete_or_none(ref)
    if arr is None or ref_c is None:
        return value
    if arr.ndim == 0 or arr.shape[0] != ref_c.shape[0]:
        raise ValueError(
            f"{where}{name} must have one row per {ref_name} point: expected leading dimension "
            f"{ref_c.shape[0]}, got shape {tuple(arr.shape)}."
        )
    return value
