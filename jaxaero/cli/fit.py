"""``jaxaero fit CAMPAIGN [--case CASE] [--model NAME] --free P1,P2,… [--out DIR] [--json] [--plot FILE]``.

Fit a catalogue force model to the measured records of a campaign (:mod:`jaxaero.io.records`: CSV/HDF5
records listed in a campaign TOML) *through the simulator*
(:func:`identification.simulator.fit_through_simulator`): the model of ``--case`` (default: the
campaign's ``case``) is the initial guess, the entries named by ``--free`` are fitted, every other value
stays.  Forced-motion records fit the model's forces; free-decay and buffeting records fit the coupled
response of the case's section model (their initial modal states fitted too).

``--free`` names options of the model's catalogue schema (``jaxaero models NAME``: the option names are the
model's field names) or entries of them, comma separated, each optionally with a start value:
``beta[2,2]``, ``beta[2,6]=-100``, ``element_damping[2]=1``, ``psi_threshold``.  Each entry's domain comes
from the option's bounds (both finite: bounded; ``[0, …)``: positive; else free).

Printed: the parameter table (value, std, 95 % interval value ± 1.96 std, unit from the catalogue,
whether the direction is identified) with the numerical rank of the Jacobian, and per record the R² and
RMS residual of each fitted column.  ``--json``: ``{"parameters": {name: {"value", "std", "unit",
"interval", "identified"}}, "records": [{"name", "kind", "r2": {column: …}, "rms": {column: …}}], "rank",
"n_free", "status", …}``.

``--out DIR`` writes the fitted case (:func:`jaxaero.io.save_case`, name ``<case>-fit``): its ``[model]``
holds the fitted values and a ``[model.uncertainty]`` table (``names``, ``mean``, ``covariance`` of the
fitted entries, ``rank``, ``campaign``), so ``jaxaero flutter``/``simulate`` run the fitted model; plus
``fit.json`` (the ``--json`` object).  ``--plot FILE``: measured vs fitted time histories of every record
and the residual spectra (needs matplotlib).

``--derivatives`` (instead of ``--free``): the 18 flutter derivatives at each record's reduced frequency
K = Bω/U by harmonic least squares of the forced-motion records
(:func:`identification.derivatives.extract_flutter_derivatives`; each record needs ``frequency_hz``),
printed and written with ``--out DIR`` as the long table ``DIR/<campaign>-derivatives.csv`` (``derivative,
x, value, std``, x = K, scanlan-up) that ``[aero.flutter_derivatives] kind = "points"`` reads;
derivatives the records do not determine are left out (absent).

``CAMPAIGN`` is a campaign TOML path or the name of an embedded campaign (``diana-demo-campaign``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import pathlib
import re

from ._common import CLIError, add_set_argument, check_plot_path, finite_or_none

__all__ = ["add_subparser", "run", "parse_free", "campaign_path"]

Z95 = 1.959963984540054  # standard normal 97.5 % quantile


def add_subparser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("fit", help="fit a force model to wind-tunnel records through the simulator",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("campaign", help="campaign TOML file or embedded campaign name (diana-demo-campaign)")
    p.add_argument("--case", default=None, help="case name or TOML file (default: the campaign's case)")
    add_set_argument(p)
    p.add_argument("--model", default=None, help="catalogue model to fit (default: the case's [model])")
    p.add_argument("--free", default=None, metavar="P1,P2,…",
                   help="(required unless --derivatives) fitted option entries, e.g. "
                        "'beta[2,2],beta[2,6]=-100,element_damping[2]=1'")
    p.add_argument("--derivatives", action="store_true",
                   help="identify the 18 flutter derivatives per record speed instead (forced-motion records: "
                        "harmonic least squares) and write the long FD table (derivative,x,value,std)")
    p.add_argument("--out", default=None, metavar="DIR", help="write the fitted case (and fit.json) into DIR")
    p.add_argument("--max-steps", type=int, default=200, help="solver iterations (default 200)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--plot", default=None, metavar="FILE", help="measured vs fitted records and residual spectra")
    p.set_defaults(func=run)
    return p


def campaign_path(name_or_path) -> pathlib.Path:
    """A campaign file: an existing path, or ``jaxaero/cases/<name>/campaign.toml`` of an embedded one."""
    p = pathlib.Path(name_or_path)
    if p.is_file():
        return p
    import importlib.resources

    entry = importlib.resources.files("jaxaero.cases") / str(name_or_path) / "campaign.toml"
    if "/" not in str(name_or_path) and entry.is_file():
        return pathlib.Path(str(entry))
    raise CLIError(f"campaign {str(name_or_path)!r}: no such file nor embedded campaign (diana-demo-campaign)")


_ENTRY = re.compile(r"^\s*([A-Za-z_]\w*)\s*(?:\[\s*([0-9\s,]+)\])?\s*(?:=\s*(\S+))?\s*$")


def _split(text: str) -> list[str]:
    """Split on commas outside brackets (``beta[2,2],c`` → ``beta[2,2]``, ``c``)."""
    out, depth, cur = [], 0, ""
    for ch in text:
        depth += ch == "["
        depth -= ch == "]"
        if ch == "," and depth == 0:
            out.append(cur)
            cur = ""
        else:
            cur += ch
    out.append(cur)
    return [s for s in (x.strip() for x in out) if s]


def parse_free(text: str, model_name: str, model):
    """``--free`` → (entries, model with the start values): entries a list of (label, option name, index
    tuple, unit) in the order given; errors name the flag and the entry."""
    import equinox as eqx
    import jax.numpy as jnp
    import numpy as np

    from ..forces.registry import get

    spec = get(model_name)
    entries, starts = [], []
    for token in _split(text):
        m = _ENTRY.match(token)
        if not m:
            raise CLIError(f"--free {token!r}: expected NAME, NAME[i] or NAME[i,j], optionally =START")
        name, idx, start = m.group(1), m.group(2), m.group(3)
        try:
            opt = spec.option(name)
        except KeyError:
            floats = [o.name for o in spec.options if o.kind == "float"]
            raise CLIError(f"--free {token!r}: {name!r} is not an option of the {spec.name} model (its numeric "
                           f"options: {', '.join(floats) or 'none'})") from None
        if opt.kind != "float" or not hasattr(model, name) or not eqx.is_inexact_array(getattr(model, name)):
            raise CLIError(f"--free {token!r}: option {name!r} of {spec.name} is not a fitted array field "
                           f"(kind {opt.kind})")
        leaf = np.asarray(getattr(model, name), dtype=float)
        index = () if idx is None else tuple(int(x) for x in idx.split(",") if x.strip())
        if leaf.ndim == 0 and index:
            raise CLIError(f"--free {token!r}: {name} is a scalar (no index)")
        if index and (len(index) != leaf.ndim or any(not 0 <= i < n for i, n in zip(index, leaf.shape))):
            raise CLIError(f"--free {token!r}: index {list(index)} outside the shape {leaf.shape} of {name}")
        if not index and leaf.ndim:
            entries += [(f"{name}[{','.join(map(str, ix))}]", name, ix, opt.unit) for ix in np.ndindex(leaf.shape)]
        else:
            label = name + (f"[{','.join(map(str, index))}]" if index else "")
            entries.append((label, name, index, opt.unit))
        if start is not None:
            if not index and leaf.ndim:
                raise CLIError(f"--free {token!r}: a start value needs one entry (NAME[i,j]=START)")
            try:
                starts.append((name, index, float(start)))
            except ValueError:
                raise CLIError(f"--free {token!r}: start {start!r} is not a number") from None
    if not entries:
        raise CLIError("--free: name at least one option entry to fit")
    labels = [e[0] for e in entries]
    if len(set(labels)) != len(labels):
        dup = next(x for x in labels if labels.count(x) > 1)
        raise CLIError(f"--free: {dup} is named twice")
    for name, index, value in starts:
        leaf = jnp.asarray(getattr(model, name), dtype=float)
        new = leaf.at[index].set(value) if index else jnp.asarray(value, dtype=leaf.dtype)
        model = eqx.tree_at(lambda mm, n=name: getattr(mm, n), model, new)
    return entries, model


def _transforms(entries, model_name, model, prefix):
    """{path: transform} for fit_through_simulator: one masked transform per option."""
    import numpy as np

    from identification.transforms import Bounded, Free, Positive

    from ..forces.registry import get

    spec = get(model_name)
    params = {}
    for name in dict.fromkeys(e[1] for e in entries):
        opt = spec.option(name)
        leaf = np.asarray(getattr(model, name), dtype=float)
        mask = None
        if leaf.ndim:
            mask = np.zeros(leaf.shape, bool)
            for _, n, ix, _ in entries:
                if n == name:
                    mask[ix] = True
        lo, hi = opt.bounds if opt.bounds is not None else (None, None)
        if lo is not None and hi is not None:
            tr = Bounded(lo, hi, mask=mask)
        elif lo == 0.0 and hi is None:
            tr = Positive(mask=mask)
        else:
            tr = Free(mask=mask)
        params[prefix + name] = tr
    return params


def run(args) -> int:
    import numpy as np

    from identification.simulator import fit_through_simulator, predict_record

    from .._results import status_name
    from ..io import load_case, save_case
    from ..io.records import build_records, load_campaign
    from ._common import exit_code

    if args.plot:
        check_plot_path("--plot", args.plot)
    if args.max_steps < 1:
        raise CLIError(f"--max-steps {args.max_steps}: must be >= 1")
    camp = load_campaign(campaign_path(args.campaign))
    if args.derivatives:
        return _derivatives(args, camp)
    if not args.free:
        raise CLIError("--free: name the option entries to fit (e.g. 'beta[2,2],element_damping[2]'), or give "
                       "--derivatives")
    case_name = args.case or camp.case
    if case_name is None:
        raise CLIError(f"{camp.path.name}: no --case given and the campaign names no case ([campaign] case)")
    case = load_case(case_name, getattr(args, "set", None))
    model_name = (args.model or case.model_name).upper()
    if model_name != case.model_name:
        case = case.with_model(model_name)
    model = case.force_model()
    entries, model = parse_free(args.free, model_name, model)
    records, family = build_records(camp, case, model)
    coupled = family == "coupled"
    target = (case.structure, model) if coupled else model
    params = _transforms(entries, model_name, model, "1." if coupled else "")
    fit = fit_through_simulator(target, records, params, fit_initial_state=coupled, max_steps=args.max_steps)
    fitted = fit.target[1] if coupled else fit.target

    # the free entries in the fit's order: (path, flat index) -> label
    by_key = {}
    for label, name, ix, unit in entries:
        shape = np.shape(np.asarray(getattr(model, name)))
        flat = int(np.ravel_multi_index(ix, shape)) if ix else 0
        by_key[((("1." if coupled else "") + name), flat)] = (label, unit)
    labels = [by_key[k][0] for k in fit.names]
    cov = np.array(fit.covariance, dtype=float)  # a writable copy
    values, stds = [], []
    for (path, flat) in fit.names:
        values.append(float(np.asarray(fit.values[path]).reshape(-1)[flat]))
        stds.append(float(np.asarray(fit.std[path]).reshape(-1)[flat]))
    identified = [math.isfinite(s) for s in stds]
    for i, ok in enumerate(identified):  # unidentified directions: infinite variance, in the block too
        if not ok:
            cov[i, i] = math.inf
    parameters = {}
    for label, v, s, ok in zip(labels, values, stds, identified):
        unit = next(u for lab, u in by_key.values() if lab == label)
        parameters[label] = {"value": v, "std": s if ok else None, "unit": unit,
                             "interval": [v - Z95 * s, v + Z95 * s] if ok else None, "identified": ok}
    recs = []
    for spec, rec, rep in zip(camp.records, records, fit.reports):
        cols = spec.fitted_columns
        recs.append({"name": spec.name, "kind": spec.kind, "file": spec.file, "U": spec.U,
                     "alpha0_deg": math.degrees(spec.alpha0), "columns": list(cols),
                     "r2": {c: float(x) for c, x in zip(cols, np.asarray(rep.r2).reshape(-1))},
                     "rms": {c: float(x) for c, x in zip(cols, np.asarray(rep.rms).reshape(-1))},
                     "status": rep.status})
    status = status_name(fit.status)
    result = {"campaign": camp.name, "case": case.name, "model": model_name, "status": status,
              "status_code": exit_code(fit.status), "rank": int(fit.rank), "n_free": int(fit.n_free),
              "n_parameters": len(labels), "cost": float(fit.cost), "s2": float(fit.s2),
              "parameters": parameters, "records": recs, "fitted_case": None}
    if args.out:
        uncertainty = {"names": labels, "mean": values, "covariance": cov.tolist(), "rank": int(fit.rank),
                       "campaign": camp.name, "method": "Gauss-Newton (Laplace) covariance at the optimum, "
                       "scaled by the residual variance (identification.simulator)"}
        new = case.with_model(model_name, model=fitted, uncertainty=uncertainty)
        # the fitted model's own [models.NAME] table (the start, when --model named another model) is stale
        new = dataclasses.replace(new, other_model_options={k: v for k, v in new.other_model_options.items()
                                                            if k != model_name})
        out = pathlib.Path(args.out)
        path = save_case(new, out, name=f"{case.name}-fit", overwrite=True)
        result["fitted_case"] = str(path)
        (out / "fit.json").write_text(json.dumps(finite_or_none(result), indent=2) + "\n", encoding="utf-8")
    if args.plot:
        preds = [np.asarray(predict_record(fit.target, r)) for r in records]
        _plot(args.plot, camp, records, preds, fit.reports)
    if args.json:
        print(json.dumps(finite_or_none(result), indent=2))
    else:
        _print(result, fit, camp, case)
    return exit_code(fit.status)


def _derivatives(args, camp) -> int:
    """``--derivatives``: flutter derivatives by harmonic least squares of every forced-motion record
    (:func:`identification.derivatives.extract_flutter_derivatives`; harmonics at the same K = Bω/U pooled),
    printed and written as a points table (:mod:`jaxaero.io.fd_points`, x = K, scanlan-up) to
    ``DIR/<campaign>-derivatives.csv``; derivatives a record set does not determine are left out (absent)."""
    import numpy as np

    from identification.derivatives import ForcedMotionRecord, extract_flutter_derivatives

    from ..conventions import fd_names
    from ..io import load_case

    if args.free:
        raise CLIError("--derivatives identifies the flutter derivatives: --free does not apply")
    recs, B, rho = [], None, None
    case_name = args.case or camp.case
    case = load_case(case_name, getattr(args, "set", None)) if case_name else None
    for i, spec in enumerate(camp.records, start=1):
        where = f"{camp.path.name} [[record]] {i} ({spec.name})"
        if spec.kind != "forced-motion":
            raise CLIError(f"{where}: --derivatives takes forced-motion records (harmonic least squares); got "
                           f"{spec.kind!r}")
        if spec.frequency_hz is None:
            raise CLIError(f"{where}: --derivatives needs the excited frequency: add frequency_hz to the record")
        b = spec.B if spec.B is not None else (case.B if case is not None else None)
        r = spec.rho if spec.rho is not None else (case.rho if case is not None else None)
        if b is None or r is None:
            raise CLIError(f"{where}: --derivatives needs B and rho (in the record or from --case)")
        if (B is not None and b != B) or (rho is not None and r != rho):
            raise CLIError(f"{where}: B = {b}, rho = {r} differ from the other records' ({B}, {rho})")
        B, rho = b, r
        cols, n = spec.data.columns, spec.data.n
        q = np.stack([cols.get(c, np.zeros(n)) for c in ("y", "z", "theta")], axis=1)
        F = np.stack([cols.get(c, np.full(n, np.nan)) for c in ("D", "L", "M")], axis=1)
        if np.isnan(F).any():
            raise CLIError(f"{where}: --derivatives needs all three force columns D, L, M")
        recs.append(ForcedMotionRecord(cols["t"], q, F, spec.U, np.asarray(spec.frequency_hz)))
    t_start = max(s.discard_s for s in camp.records) or None
    ex = extract_flutter_derivatives(recs, B=B, rho=rho, convention="scanlan-up", t_start=t_start)
    names = fd_names("scanlan-up")
    K = np.asarray(ex.K)
    vals = np.asarray(ex.values).reshape(K.size, 18)
    stds = np.asarray(ex.std).reshape(K.size, 18)
    rows = [(names[j], float(K[i]), float(vals[i, j]), float(stds[i, j]))
            for j in range(18) for i in range(K.size) if np.isfinite(vals[i, j])]
    measured = sorted({r[0] for r in rows}, key=names.index)
    absent = [n for n in names if n not in measured]
    result = {"campaign": camp.name, "B": B, "rho": rho, "convention": "scanlan-up", "x": "K",
              "K": K.tolist(), "derivatives": [{"derivative": d, "K": k, "value": v, "std": sd}
                                               for d, k, v, sd in rows],
              "absent": absent, "file": None}
    if args.out:
        out = pathlib.Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        path = out / f"{camp.name}-derivatives.csv"
        lines = [f"# flutter derivatives identified by jaxaero fit --derivatives from campaign {camp.name} "
                 f"(harmonic least squares, B = {B} m, rho = {rho} kg/m^3)",
                 '# [aero.flutter_derivatives] kind = "points", convention = "scanlan-up", x = "K"',
                 "# absent (not determined by these records): " + (", ".join(absent) or "none"),
                 "derivative,x,value,std"]
        lines += [f"{d},{k!r},{v!r},{sd!r}" for d, k, v, sd in rows]
        path.write_text("\n".join(lines) + "\n", encoding="utf-8")
        result["file"] = str(path)
    if args.json:
        print(json.dumps(finite_or_none(result), indent=2))
        return 0
    print(f"flutter derivatives of campaign {camp.name} (scanlan-up, harmonic least squares, "
          f"{len(recs)} records): K = {', '.join(f'{k:.4g}' for k in K)}")
    for d, k, v, sd in rows:
        print(f"  {d:4s} K = {k:8.4g}  {v:12.5g} ± {sd:.3g}")
    print(f"  absent (not determined by these records): {', '.join(absent) or 'none'}")
    if result["file"]:
        print(f"  points table written to {result['file']}")
    return 0


def _print(result, fit, camp, case):
    print(f"fit of {result['model']} on {case.name} to campaign {camp.name} ({len(camp.records)} records): "
          f"status {result['status']}, rank {result['rank']} of {result['n_free']} free "
          f"({result['n_parameters']} model entries)")
    w = max(len(k) for k in result["parameters"])
    print(f"  {'parameter':<{w}}  {'value':>12}  {'std':>10}  {'95 % interval':>27}  unit    identified")
    for k, p in result["parameters"].items():
        if p["identified"]:
            lo, hi = p["interval"]
            print(f"  {k:<{w}}  {p['value']:>12.6g}  {p['std']:>10.3g}  [{lo:>11.6g}, {hi:>11.6g}]  "
                  f"{p['unit']:<6}  yes")
        else:
            print(f"  {k:<{w}}  {p['value']:>12.6g}  {'inf':>10}  {'(not identifiable)':>27}  {p['unit']:<6}  no")
    print("  records (R², RMS residual per fitted column):")
    for r in result["records"]:
        cols = ", ".join(f"{c}: R² {r['r2'][c]:.4f}, RMS {r['rms'][c]:.3g}" for c in r["columns"])
        print(f"    {r['name']} ({r['kind']}, U = {r['U']:g} m/s): {cols}")
    if result["fitted_case"]:
        print(f"  fitted case written to {result['fitted_case']}")


def _plot(path, camp, records, preds, reports):
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise CLIError("--plot needs matplotlib (pip install jaxaero[plot])") from None
    import numpy as np

    n = len(records)
    fig, axes = plt.subplots(n, 2, figsize=(11, 2.6 * n), squeeze=False)
    for i, (spec, rec, pred, rep) in enumerate(zip(camp.records, records, preds, reports)):
        t = np.arange(rec.n_samples) * rec.dt
        meas = np.asarray(rec.measured()).reshape(rec.n_samples, -1)
        pred = pred.reshape(rec.n_samples, -1)
        ax, sx = axes[i]
        for j, c in enumerate(spec.fitted_columns):
            ax.plot(t, meas[:, j], lw=0.8, label=f"{c} measured")
            ax.plot(t, pred[:, j], "--", lw=1.0, label=f"{c} fitted")
            sx.semilogy(rep.frequency_hz[1:], np.asarray(rep.residual_psd)[1:, j] + 1e-300, lw=0.8, label=c)
        ax.axvspan(0, rec.discard * rec.dt, color="0.9")
        ax.set_title(spec.name, fontsize=9)
        ax.set_xlabel("t (s)")
        ax.legend(fontsize=7, ncol=2)
        sx.set_title("residual spectrum", fontsize=9)
        sx.set_xlabel("f (Hz)")
        sx.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
