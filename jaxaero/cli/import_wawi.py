"""``jaxaero import-wawi FOLDER OUT_DIR [--section S] [--fd-table F.csv] [--damping-ratio Z] [--rho R]``:
turn a wawi model folder's plain-text files into a jaxaero case (:func:`jaxaero.io.wawi.import_wawi`); its
pickled derivative functions are never loaded."""

from __future__ import annotations

import json

from ._common import CLIError

__all__ = ["add_subparser", "run"]


def add_subparser(subparsers):
    p = subparsers.add_parser("import-wawi", help="make a jaxaero case from a wawi model folder (modal, element and "
                              "aero-section JSON; pickles are never loaded)")
    p.add_argument("folder", help="the wawi model folder (modal.json, element.json, aero_sections.json)")
    p.add_argument("out_dir", help="folder to write the case into")
    p.add_argument("--name", default=None, help="the case's name (default: the folder's)")
    p.add_argument("--section", default=None, help="the aero section to take (default: the only one)")
    p.add_argument("--fd-table", default=None, help="flutter-derivative CSV to copy into the case (wide table)")
    p.add_argument("--fd-convention", default="scanlan-up", help="convention of --fd-table (default scanlan-up)")
    p.add_argument("--damping-ratio", type=float, default=None, help="modal damping ratio if modal.json has none")
    p.add_argument("--rho", type=float, default=1.225, help="air density, kg/m^3 (default 1.225)")
    p.add_argument("--theta-sign", type=float, choices=(1.0, -1.0), default=1.0,
                   help="theta = sign * r_x (default +1)")
    p.add_argument("--force", action="store_true", help="overwrite an existing case file")
    p.add_argument("--json", action="store_true", help="print {case, path} as JSON")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from ..io.wawi import import_wawi

    try:
        path = import_wawi(args.folder, args.out_dir, name=args.name, section=args.section, rho=args.rho,
                           damping_ratio=args.damping_ratio, fd_table=args.fd_table, fd_convention=args.fd_convention,
                           theta_sign=args.theta_sign, overwrite=args.force)
    except ValueError as e:
        raise CLIError(str(e)) from None
    print(json.dumps({"path": str(path)}) if args.json else f"wrote {path}")
    return 0
