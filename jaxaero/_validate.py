"""Input validation shared by the modules: clear ``ValueError``s naming the field and the value.

Checks run only on concrete values; when a field is a JAX tracer (the module is being built inside
``jit``/``vmap``/``grad``) they are skipped, since validation happened when the concrete inputs were
first built and traced values cannot be inspected on the host.
"""

from __future__ import annotations

import jax
import numpy as np


def is_concrete(x) -> bool:
    """True when ``x`` holds host-inspectable values (not a JAX tracer)."""
    leaves = jax.tree_util.tree_leaves(x)
    return not any(isinstance(leaf, jax.core.Tracer) for leaf in leaves)


def _first_bad(arr: np.ndarray, mask: np.ndarray):
    idx = tuple(int(i) for i in np.argwhere(mask)[0])
    return idx, arr[idx]


def check_finite(name: str, value, where: str = "") -> None:
    if not is_concrete(value):
        return
    arr = np.asarray(value)
    bad = ~np.isfinite(arr)
    if bad.any():
        idx, v = _first_bad(arr, bad)
        raise ValueError(f"{where}{name}: non-finite value {v!r} at index {idx}")


def check_positive(name: str, value, where: str = "") -> None:
    if not is_concrete(value):
        return
    check_finite(name, value, where)
    arr = np.asarray(value)
    bad = ~(arr > 0)
    if bad.any():
        idx, v = _first_bad(arr, bad)
        raise ValueError(f"{where}{name} must be > 0, got {v!r} at index {idx}")


def check_nonnegative(name: str, value, where: str = "") -> None:
    if not is_concrete(value):
        return
    check_finite(name, value, where)
    arr = np.asarray(value)
    bad = ~(arr >= 0)
    if bad.any():
        idx, v = _first_bad(arr, bad)
        raise ValueError(f"{where}{name} must be >= 0, got {v!r} at index {idx}")


def check_damping_ratio(name: str, value, where: str = "") -> None:
    """Damping ratios must lie in [0, 1): an overdamped mode is not a bridge mode."""
    if not is_concrete(value):
        return
    check_finite(name, value, where)
    arr = np.asarray(value)
    bad = ~((arr >= 0) & (arr < 1))
    if bad.any():
        idx, v = _first_bad(arr, bad)
        raise ValueError(f"{where}{name} must be in [0, 1), got {v!r} at index {idx}")


def check_shape(name: str, value, expected: tuple, where: str = "") -> None:
    shape = tuple(np.shape(value))
    if shape != tuple(expected):
        raise ValueError(f"{where}{name}: expected shape {tuple(expected)}, got {shape}")


def check_increasing(name: str, value, where: str = "") -> None:
    if not is_concrete(value):
        return
    arr = np.asarray(value)
    d = np.diff(arr)
    if (d <= 0).any():
        i = int(np.argwhere(d <= 0)[0][0])
        raise ValueError(
            f"{where}{name} must be strictly increasing; {arr[i]!r} (index {i}) is followed by "
            f"{arr[i + 1]!r} (index {i + 1})"
        )
