"""``jaxaero cases [--json]``: list the embedded reference cases (name and description)."""

from __future__ import annotations

import json

from ..io import list_cases

__all__ = ["add_subparser", "run"]


def add_subparser(subparsers):
    p = subparsers.add_parser("cases", help="list the embedded reference cases")
    p.add_argument("--json", action="store_true", help="print a JSON list of {name, description}")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    cases = list_cases()
    if args.json:
        print(json.dumps([{"name": n, "description": d} for n, d in cases], indent=2))
    else:
        width = max(len(n) for n, _ in cases)
        for n, d in cases:
            print(f"{n:<{width}}  {d}")
    return 0
