"""``jaxaero models [NAME] [--json]``: the force-model catalogue (:mod:`jaxaero.forces.registry`) — every
model with its summary, reference, the data it needs and its options (unit, shape, default, bounds)."""

from __future__ import annotations

import json

import numpy as np

from ._common import CLIError

__all__ = ["add_subparser", "run"]


def add_subparser(subparsers):
    p = subparsers.add_parser("models", help="list the force models (the catalogue) and their options")
    p.add_argument("name", nargs="?", default=None, help="one model to describe in full (case-insensitive)")
    p.add_argument("--json", action="store_true", help="print the catalogue (or one model) as JSON")
    p.set_defaults(func=run)
    return p


def _jsonable(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, float) and not np.isfinite(v):
        return str(v)
    return v if isinstance(v, (str, int, float, bool, type(None), list, tuple)) else repr(v)


def _entry(spec):
    from ..forces.registry import NEED_SOURCES, REQUIRED

    return {
        "name": spec.name, "summary": spec.summary, "reference": spec.reference, "per_speed": spec.per_speed,
        "needs": {n: NEED_SOURCES.get(n, n) for n in sorted(spec.needs)},
        "options": [{"name": o.name, "unit": o.unit, "kind": o.kind,
                     "shape": None if o.shape is None else list(o.shape),
                     "default": "required" if o.default is REQUIRED else _jsonable(o.default),
                     "bounds": None if o.bounds is None else [_jsonable(b) for b in o.bounds],
                     "choices": list(o.choices), "doc": o.doc} for o in spec.options],
    }


def run(args) -> int:
    from ..forces import registry

    if args.name is not None:
        try:
            spec = registry.get(args.name)
        except ValueError as e:
            raise CLIError(str(e)) from None
        print(json.dumps(_entry(spec), indent=2) if args.json else registry.describe(spec.name))
        return 0
    if args.json:
        print(json.dumps([_entry(registry.get(n)) for n in registry.names()], indent=2))
        return 0
    width = max(len(n) for n in registry.names())
    for n in registry.names():
        spec = registry.get(n)
        opts = ", ".join(f"{o.name} [{o.unit}]" for o in spec.options) or "no options"
        print(f"{n:<{width}}  {spec.summary} ({spec.reference}); options: {opts}")
    print("\n'jaxaero models NAME' describes one model; options go in the case file's [model] table or "
          "--set model.OPTION=VALUE")
    return 0
