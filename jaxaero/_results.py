"""The one status enumeration of jaxaero (docs/concepts/design.md#errors).

Every run mode reports its outcome as an item of :class:`RESULTS`, an :class:`equinox.Enumeration`
(as diffrax and optimistix do): time-domain runs (:func:`jaxaero.simulate.simulate`, ensembles),
flutter and divergence roots, frequency-domain buffeting and identification fits.  An item is a pytree
(an integer array inside), so it is ``vmap``-able: a batch carries one status per sample, and a bad
sample never poisons its neighbours.

    res.status == RESULTS.successful          # Bool array, traced or concrete, batched or not
    RESULTS[res.status]                       # the message (concrete only)
    status_name(res.status)                   # "successful", "diverged", … (concrete; arrays → array of str)
    status_code(res.status)                   # the integer code (for CSV/JSON)

Entry points that can fail take ``throw=``: with ``throw=True`` a non-successful status raises (inside
``jit`` through :func:`equinox.error_if`, i.e. an ``EquinoxRuntimeError`` with the message); with
``throw=False`` (the default, so vmapped batches report per-sample status) the status is returned.
"""

from __future__ import annotations

import equinox as eqx
import equinox._enum  # noqa: F401  (EnumerationItem, for the repr below)
import jax
import jax.numpy as jnp
import numpy as np


class RESULTS(eqx.Enumeration):
    """Outcome of a run, a root find, a buffeting evaluation or a fit."""

    successful = ""
    diverged = "a section displacement exceeded the divergence limit"
    nonfinite = "non-finite state, input or result"
    out_of_range = "a model input left its domain (e.g. angle of attack beyond the coefficient table)"
    no_instability = "no flutter (no damping crossing) in the speed range"
    static_divergence = "static (torsional) divergence occurs before flutter"
    not_converged = "the root finder did not converge"
    k_out_of_range = "the reduced frequency left the flutter-derivative table"
    unstable = (
        "the aeroelastic system is unstable at this mean speed (above flutter or divergence): no stationary "
        "response"
    )
    unstable_at_u_min = (
        "already unstable at the lowest speed of the sweep (a mode with negative damping at U_min: a "
        "non-physical structure, e.g. negative damping, or U_min above the instability); no flutter speed"
    )
    no_equilibrium = "no static equilibrium found at this mean speed (Newton failed, or the rest is not stationary)"
    not_periodic = "the response is not periodic (quasi-periodic or chaotic), or the shooting residual stayed large"
    period_doubling = "a Floquet multiplier left the unit circle through -1 (period-doubling bifurcation)"
    invalid_input = (
        "a physical input of this sample is outside its domain (a natural frequency, modal mass or mass "
        "<= 0, or a non-finite structural parameter): no analysis"
    )


# ``print(res.status)`` shows the status by name.  The items are equinox EnumerationItems (a class shared by
# every eqx.Enumeration, and part of the pytree structure, so no subclass); its repr is extended here for
# the items of RESULTS only (others keep equinox's).
_EQX_REPR = eqx._enum.EnumerationItem.__repr__


def _describe(item) -> str:
    """``successful`` for a scalar item; ``successful ×3, diverged ×1`` for a batch; ``traced`` in a trace."""
    v = item._value
    if isinstance(v, jax.core.Tracer):
        return "traced"
    v = np.asarray(v)
    names = {int(it._value): name for name, it in RESULTS._name_to_item.items()}
    if v.ndim == 0:
        return names.get(int(v), f"code {int(v)}")
    codes, counts = np.unique(v, return_counts=True)
    return f"shape {v.shape}: " + ", ".join(f"{names.get(int(c), f'code {int(c)}')} ×{n}"
                                              for c, n in zip(codes, counts))


def _repr(self):
    if self._enumeration is not RESULTS:
        return _EQX_REPR(self)
    text = _describe(self)
    v = self._value
    if not isinstance(v, jax.core.Tracer) and np.ndim(v) == 0 and RESULTS[self]:
        text += f" ({RESULTS[self]})"
    return f"RESULTS.{text}" if np.ndim(v) == 0 and text != "traced" else f"RESULTS[{text}]"


def _str(self):
    return _describe(self) if self._enumeration is RESULTS else _EQX_REPR(self)


eqx._enum.EnumerationItem.__repr__ = _repr
eqx._enum.EnumerationItem.__str__ = _str


def status_code(item) -> np.ndarray | int:
    """The integer code(s) of a concrete status item (an int for a scalar item, else an int array)."""
    v = np.asarray(item._value)
    return int(v) if v.ndim == 0 else v.astype(int)


def status_name(item):
    """The name(s) of a concrete status item: ``"successful"``, ``"diverged"``, … (a str for a scalar
    item, else an array of str of the item's shape)."""
    names = {int(it._value): name for name, it in RESULTS._name_to_item.items()}
    v = np.asarray(item._value)
    if v.ndim == 0:
        return names[int(v)]
    return np.vectorize(lambda c: names[int(c)])(v)


def status_message(item) -> str:
    """A human-readable message of a concrete scalar status item ("success" for the successful one)."""
    msg = RESULTS[item]
    return msg if msg else "success"


def from_name(name: str):
    """The item of ``RESULTS`` called ``name`` (ValueError naming the valid ones otherwise)."""
    try:
        return RESULTS._name_to_item[name]
    except KeyError:
        raise ValueError(f"unknown status {name!r}; expected one of {sorted(RESULTS._name_to_item)}") from None


def where(pred, a, b):
    """Elementwise ``pred ? a : b`` for status items (``RESULTS.where`` accepts only a scalar
    predicate; this one broadcasts, for batched statuses)."""
    value = jnp.where(jnp.asarray(pred), a._value, b._value)
    return eqx.tree_at(lambda s: s._value, a, value)


def first_failure(*conditions):
    """The status of the first of ``(bool_array, item)`` pairs whose condition holds, else
    ``RESULTS.successful``; broadcasts over batched conditions (jit/vmap-safe)."""
    out = RESULTS.successful
    for cond, item in reversed(conditions):
        out = where(cond, item, out)
    return out


def maybe_throw(status, throw: bool, where: str = ""):
    """Raise (``eqx.error_if``; works under ``jit``) when ``throw`` and ``status`` is not successful;
    returns ``status``.  With ``throw=False`` it returns ``status`` unchanged."""
    return _throw(status, where) if throw else status


def _throw(status, where):
    # One error_if per failure kind so that the message names it (error_if's message is static).
    v = status._value
    for name, item in RESULTS._name_to_item.items():
        if name == "successful":
            continue
        msg = f"{where}: {RESULTS[item]}" if where else RESULTS[item]
        v = eqx.error_if(v, jnp.any(status == item), msg)
    return eqx.tree_at(lambda s: s._value, status, v)
