"""``jaxaero cases [--json]``: list the embedded reference cases (name and description);
``jaxaero cases export NAME DIR [--name NEW]``: copy an embedded case (its TOML and data files) out for
editing (:func:`jaxaero.io.save_case`)."""

from __future__ import annotations

import json
import sys

from ._common import CLIError

__all__ = ["add_subparser", "run"]


def add_subparser(subparsers):
    p = subparsers.add_parser("cases", help="list the embedded reference cases; 'cases export NAME DIR' copies one out")
    p.add_argument("action", nargs="?", choices=("list", "export"), default="list",
                   help="list (default) or export NAME DIR")
    p.add_argument("name", nargs="?", help="export: the embedded case (or a case file) to copy")
    p.add_argument("directory", nargs="?", help="export: the folder to write the case into")
    p.add_argument("--as", dest="new_name", default=None, help="export: the exported case's name (default: its own)")
    p.add_argument("--force", action="store_true", help="export: overwrite an existing case file")
    p.add_argument("--json", action="store_true", help="print a JSON list of {name, description}")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from ..io import list_cases

    if args.action == "export":
        return _export(args)
    if args.name is not None:
        raise CLIError(f"jaxaero cases {args.name}: unexpected argument (did you mean 'jaxaero cases export "
                       f"{args.name} DIR'?)")
    cases = list_cases()
    if args.json:
        print(json.dumps([{"name": n, "description": d} for n, d in cases], indent=2))
    else:
        width = max(len(n) for n, _ in cases)
        for n, d in cases:
            print(f"{n:<{width}}  {d}")
    return 0


def _export(args) -> int:
    from ..io import load_case, save_case

    if args.name is None or args.directory is None:
        raise CLIError("jaxaero cases export NAME DIR: give the case and the folder to write it into")
    try:
        case = load_case(args.name)
        path = save_case(case, args.directory, name=args.new_name, overwrite=args.force)
    except ValueError as e:
        raise CLIError(str(e)) from None
    except OSError as e:
        raise CLIError(f"jaxaero cases export {args.name} {args.directory}: {e.strerror or e}") from None
    if args.json:
        print(json.dumps({"case": case.name, "model": case.model_name, "path": str(path)}))
    else:
        print(f"wrote {path} (model {case.model_name}); edit it and run e.g. 'jaxaero simulate {path}'",
              file=sys.stdout)
    return 0
