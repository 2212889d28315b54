"""Limit states g(u) in standard normal space: failure is g < 0.

* :class:`LimitState` — any differentiable function of the physical values, g = fn(x) with
  x = ``variables.transform(u)`` (theory checks, user models).
* :class:`FlutterLimitState` — g = U_capacity(x) − U_wind(x) with U_capacity the flutter speed of a
  flutter system whose arrays are set from the random values (``targets``), optionally with a random
  field of flutter-derivative curves (:class:`~jaxaero.reliability.fields.FlutterDerivativeField`), and
  U_wind a random variable (e.g. :func:`~jaxaero.reliability.distributions.extreme_wind`) or a fixed
  speed.  P_f = P(U_cr < U_wind).

Per-sample outcome (:class:`Outcome`): the flutter status is mapped to a capacity, never dropped:

* flutter (``successful``, ``k_out_of_range``): capacity U_cr (exact derivatives, implicit function theorem);
* ``static_divergence``: capacity U_divergence (the divergence speed is reported by ``flutter_speed``
  without derivatives);
* ``no_instability``: nothing below U_max, capacity U_max (a lower bound: the sample is *safe* when
  U_wind < U_max, otherwise undetermined);
* unstable at the lowest sweep speed (the status item whose name starts with ``unstable``, when the
  status enumeration has one): capacity U_min (the sweep start), a failure for any U_wind above it;
* ``not_converged``, ``nonfinite``: undetermined (g = NaN), counted separately by the estimators.

``targets`` maps a random variable name to a path in the system: ``"structure.frequency_hz[1]"`` sets
entry 1 of that array to the value (``"model.beta[2,6]"``: an entry of a 2-D array); a trailing ``*``
(``"structure.modal_mass*"``) multiplies the array (or the indexed entry) by the value instead (a random
factor).  Units are those of the target field
(Hz, kg or kg·m² per metre for a section, damping ratio –, …).
"""

from __future__ import annotations

import abc
import re

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array

from .._results import RESULTS
from ..flutter import flutter_speed
from .distributions import RandomVector
from .fields import FlutterDerivativeField

__all__ = ["AbstractLimitState", "FlutterLimitState", "LimitState", "Outcome", "OUTCOME_NAMES"]

#: Outcome classes of one sample.
SAFE, FAILURE, UNDETERMINED = 0, 1, 2
OUTCOME_NAMES = ("safe", "failure", "undetermined")

_UNSTABLE_AT_MIN = tuple(item for name, item in RESULTS._name_to_item.items() if name.startswith("unstable"))


class Outcome(eqx.Module):
    """One evaluation: ``g`` (m/s for flutter), ``capacity`` and ``demand`` (m/s), ``status`` (the flutter
    status code, int) and ``outcome`` (0 safe, 1 failure, 2 undetermined)."""

    g: Array
    capacity: Array
    demand: Array
    status: Array
    outcome: Array


class AbstractLimitState(eqx.Module):
    """g(u) on standard normal u (``dim``,); ``__call__`` gives g, ``evaluate`` the :class:`Outcome`."""

    variables: eqx.AbstractVar[RandomVector]

    @property
    def dim(self) -> int:
        return self.variables.dim

    def physical(self, u) -> dict:
        return self.variables.transform(u[: self.variables.dim])

    @abc.abstractmethod
    def evaluate(self, u) -> Outcome:
        """The :class:`Outcome` (g, the flutter status, …) at the standard-normal point u."""

    def __call__(self, u) -> Array:
        return self.evaluate(u).g


class LimitState(AbstractLimitState):
    """g = ``fn(x)`` with x the dict of physical values (``fn`` differentiable, static)."""

    variables: RandomVector
    fn: object = eqx.field(static=True)

    def evaluate(self, u):
        g = jnp.asarray(self.fn(self.physical(u)), dtype=float)
        finite = jnp.isfinite(g)
        out = jnp.where(finite, jnp.where(g < 0, FAILURE, SAFE), UNDETERMINED)
        return Outcome(g, jnp.nan * g, jnp.nan * g, jnp.where(finite, 0, 1), out)


_PATH = re.compile(r"^([A-Za-z_][\w.]*?)(?:\[(\d+(?:\s*,\s*\d+)*)\])?(\*)?$")


def _parse_target(name, path):
    m = _PATH.match(path)
    if m is None:
        raise ValueError(f"FlutterLimitState.targets[{name!r}]: cannot parse path {path!r} "
                         "(expected e.g. 'structure.frequency_hz[1]' or 'structure.modal_mass*')")
    attrs = tuple(m.group(1).split("."))
    index = None if m.group(2) is None else tuple(int(i) for i in m.group(2).split(","))
    if index is not None and len(index) == 1:
        index = index[0]
    return attrs, index, m.group(3) == "*"


def _get(obj, attrs):
    for a in attrs:
        obj = getattr(obj, a)
    return obj


class FlutterLimitState(AbstractLimitState):
    """g = U_capacity − U_wind (m/s) of a flutter system with random parameters (module docstring).

    Args:
        system: the nominal flutter system (e.g. :class:`~jaxaero.flutter.DerivativeSystem`).
        variables: the random variables (:class:`RandomVector`).
        targets: {variable name: path in ``system``} (module docstring).
        wind: name of the random wind-speed variable (m/s), or a fixed wind speed (float, m/s).
        field: optional :class:`FlutterDerivativeField` replacing ``system.derivatives`` (its ξ follow the
            named variables in u).
        U_max: upper end of the flutter search (m/s); ``flutter_kwargs``: further keywords of
            :func:`~jaxaero.flutter.flutter_speed` (``n_sweep``, ``U_min``, ``seed`` …).
    """

    system: eqx.Module
    variables: RandomVector
    field: FlutterDerivativeField | None
    U_max: float = eqx.field(static=True)
    U_wind: float | None = eqx.field(static=True)
    wind: str | None = eqx.field(static=True)
    targets: tuple = eqx.field(static=True)
    flutter_kwargs: tuple = eqx.field(static=True)

    def __init__(self, system, variables, targets, wind, *, U_max, field=None, **flutter_kwargs):
        self.system = system
        self.variables = variables
        self.field = field
        self.U_max = float(U_max)
        if isinstance(wind, str):
            if wind not in variables.names:
                raise ValueError(f"FlutterLimitState.wind: {wind!r} is not a random variable ({variables.names})")
            self.wind, self.U_wind = wind, None
        else:
            self.wind, self.U_wind = None, float(wind)
            if not self.U_wind > 0:
                raise ValueError(f"FlutterLimitState.wind: a fixed wind speed must be > 0 m/s, got {wind!r}")
        parsed = []
        for name, path in dict(targets).items():
            if name not in variables.names:
                raise ValueError(f"FlutterLimitState.targets: {name!r} is not a random variable ({variables.names})")
            attrs, index, scale = _parse_target(name, path)
            try:
                leaf = _get(system, attrs)
            except AttributeError:
                raise ValueError(f"FlutterLimitState.targets[{name!r}]: {type(system).__name__} has no "
                                 f"{'.'.join(attrs)!r}") from None
            shape = jnp.shape(leaf)
            in_range = index is None or ((0 <= index < jnp.size(leaf)) if isinstance(index, int) else (
                len(index) == len(shape) and all(0 <= i < n for i, n in zip(index, shape))))
            if not in_range:
                raise ValueError(f"FlutterLimitState.targets[{name!r}]: index {index} out of range for "
                                 f"{'.'.join(attrs)} of shape {jnp.shape(leaf)}")
            parsed.append((name, attrs, index, scale))
        self.targets = tuple(parsed)
        if field is not None and not hasattr(system, "derivatives"):
            raise ValueError("FlutterLimitState.field: the system has no flutter derivatives to replace")
        self.flutter_kwargs = tuple(sorted(flutter_kwargs.items()))

    @property
    def dim(self) -> int:
        return self.variables.dim + (0 if self.field is None else self.field.dim)

    @property
    def U_min(self) -> float:
        kw = dict(self.flutter_kwargs)
        n_sweep = kw.get("n_sweep", 40)
        return float(kw["U_min"]) if kw.get("U_min") is not None else self.U_max / n_sweep

    def system_at(self, u):
        """The flutter system at standard normal u (random values set into the nominal system)."""
        x = self.physical(u)
        s = self.system
        for name, attrs, index, scale in self.targets:
            old = _get(s, attrs)
            v = jnp.asarray(x[name], dtype=float)
            if index is None:
                new = old * v if scale else jnp.broadcast_to(v, jnp.shape(old)).astype(float)
            else:
                new = old.at[index].multiply(v) if scale else old.at[index].set(v)
            s = eqx.tree_at(lambda t, attrs=attrs: _get(t, attrs), s, new)
        if self.field is not None:
            xi = u[self.variables.dim:]
            s = eqx.tree_at(lambda t: t.derivatives, s, self.field.sample_table(xi))
        return s

    def demand(self, u):
        if self.wind is None:
            return jnp.asarray(self.U_wind)
        return self.physical(u)[self.wind]

    def evaluate(self, u) -> Outcome:
        r = flutter_speed(self.system_at(u), self.U_max, **dict(self.flutter_kwargs))
        demand = self.demand(u)
        st = r.status
        flutter = r.ok
        div = st == RESULTS.static_divergence
        none = st == RESULTS.no_instability
        low = jnp.zeros((), bool)
        for item in _UNSTABLE_AT_MIN:
            low = low | (st == item)
        nan = jnp.asarray(jnp.nan)
        cap = jnp.where(flutter, r.U_cr, jnp.where(div, r.U_divergence, jnp.where(
            none, self.U_max, jnp.where(low, self.U_min, nan))))
        g = cap - demand
        determined = flutter | div | low | (none & (demand < self.U_max))
        g = jnp.where(determined, g, nan)
        outcome = jnp.where(determined, jnp.where(g < 0, FAILURE, SAFE), UNDETERMINED)
        return Outcome(g, cap, demand, st._value, outcome)
