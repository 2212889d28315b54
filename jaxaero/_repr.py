"""Short, readable ``repr`` of result objects: values with their units, the status by name, arrays
summarised (shape and range; the values themselves when there are at most four).

    class FlutterResult(eqx.Module):
        ...
        __repr__ = result_repr(units={"U_cr": "m/s", "omega_cr": "rad/s"}, extra={"f_cr": "Hz"})

Concrete values only are shown; under a trace a field reads ``traced``.
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

__all__ = ["format_value", "result_repr"]


def _status_text(v) -> str | None:
    from ._results import RESULTS, _describe

    if getattr(v, "_enumeration", None) is RESULTS:
        return _describe(v)
    return None


def format_value(v, unit: str = "") -> str:
    """One value for a repr: numbers with ``unit``, status items by name, arrays summarised."""
    u = f" {unit}" if unit else ""
    status = _status_text(v)
    if status is not None:
        return status
    if isinstance(v, jax.core.Tracer):
        return "traced"
    if isinstance(v, (str, bool)) or v is None:
        return repr(v)
    if isinstance(v, dict):
        items = list(v.items())
        text = ", ".join(f"{k}: {format_value(x)}" for k, x in items[:4])
        return "{" + text + (", …" if len(items) > 4 else "") + "}"
    if isinstance(v, tuple) and all(np.isscalar(x) for x in v):
        return "(" + ", ".join(_num(x) for x in v) + ")" + u
    try:
        a = np.asarray(v)
    except Exception:  # noqa: BLE001 - a module or other pytree: its class name
        return type(v).__name__
    if a.dtype == object:
        return type(v).__name__
    if a.ndim == 0:
        return _num(a.item()) + u
    if a.size <= 4:
        return "[" + ", ".join(_num(x) for x in a.ravel().tolist()) + "]" + u
    if np.issubdtype(a.dtype, np.complexfloating):
        fin = np.abs(a[np.isfinite(a)])
        rng = f"|·| {_num(fin.min())}…{_num(fin.max())}" if fin.size else "all non-finite"
    elif np.issubdtype(a.dtype, np.number) or a.dtype == bool:
        fin = a[np.isfinite(a)] if np.issubdtype(a.dtype, np.floating) else a
        rng = f"{_num(fin.min())}…{_num(fin.max())}" if fin.size else "all non-finite"
    else:
        return f"array{a.shape}"
    return f"array{a.shape} {rng}{u}"


def _num(x) -> str:
    if isinstance(x, (bool, np.bool_)):
        return str(bool(x))
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if isinstance(x, complex):
        return f"{x.real:.5g}{x.imag:+.5g}i"
    try:
        return f"{float(x):.6g}"
    except (TypeError, ValueError):
        return str(x)


def result_repr(units: dict | None = None, extra: dict | None = None, skip: tuple = ()):
    """A ``__repr__`` for a dataclass/equinox result: each field (but ``skip``) as ``name=value unit``
    with the unit from ``units``, then the properties named in ``extra`` (name → unit)."""
    units = dict(units or {})
    extra = dict(extra or {})

    def __repr__(self) -> str:
        parts = []
        for f in dataclasses.fields(self):
            if f.name in skip:
                continue
            parts.append(f"{f.name}={format_value(getattr(self, f.name), units.get(f.name, ''))}")
        for name, unit in extra.items():
            try:
                parts.append(f"{name}={format_value(getattr(self, name), unit)}")
            except Exception:  # noqa: BLE001 - a derived value that cannot be formed (e.g. batched)
                continue
        return f"{type(self).__name__}(" + ", ".join(parts) + ")"

    return __repr__
