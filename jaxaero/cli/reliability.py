"""``jaxaero reliability [CASE] --wind … [--random …] [--samples N] [--is-samples N] [--json] [--plot FILE]``.

Probability of flutter P_f = P(U_cr < U_wind) of a case with random structural parameters and a random
extreme wind (:mod:`jaxaero.reliability`): FORM (β, design point, importance factors α_i²), SORM
(Breitung, Tvedt; exact Hessian), vmapped Monte Carlo (``--samples``, Wilson 95 % interval, every
sample's flutter status counted) and importance sampling around the design point (``--is-samples``).
The flutter system is the case's flutter-derivative system (p-k / flutter determinant).  ``--plot FILE``
writes the histogram and empirical CDF of the Monte Carlo flutter speeds
(:func:`jaxaero.plotting.plot_ucr_distribution`; the instability speed of each sample, flutter or static
divergence; samples without instability below ``--u-max`` are censored, i.e. counted in the CDF as
beyond the range; needs matplotlib, ``pip install jaxaero[plot]``).

Random inputs, from flags or from a ``[reliability]`` section of the case file (flags win):

* ``--wind gumbel:MEAN,STD`` (m/s; Gumbel of the 10-min mean over the reference period), also
  ``normal:…``, ``lognormal:MEAN,STD``, ``weibull:SCALE,SHAPE``; or ``--wind-return U_T`` with
  ``--return-period T`` (years, default 50), ``--cov`` (annual maxima, default 0.12) and ``--years``
  (reference period, default 50): :func:`jaxaero.reliability.extreme_wind`;
* ``--random NAME=DIST:P1,P2@TARGET`` (repeatable), e.g. ``f_t=normal:0.278,0.008@structure.frequency_hz[1]``
  (Hz) or ``m=lognormal:1,0.05@structure.modal_mass*`` (a random factor); TARGET paths as in
  :class:`jaxaero.reliability.FlutterLimitState`.  Without any ``--random`` (and no section), every
  natural frequency is Normal with a 2 % coefficient of variation.

TOML::

    [reliability]
    wind = { distribution = "gumbel", mean = 45.0, std = 5.0 }
    # or: wind = { U_return = 40.0, T_return = 50.0, cov = 0.12, years = 50.0 }
    samples = 10000
    correlation = [[1.0, 0.3], [0.3, 1.0]]                       # optional, normal scores, in the order below
    [reliability.random.f_t]
    distribution = "normal"
    mean = 0.278
    std = 0.008
    units = "Hz"
    target = "structure.frequency_hz[1]"

``--from-fit`` (a case written by ``jaxaero fit --out``): the fitted entries of ``[model.uncertainty]``
are Normal random inputs with the fit's correlations (its Laplace posterior), set into the state-space
flutter system of the fitted model (``jaxaero flutter --method state-space``), alongside ``--random``
inputs and the wind (the default random frequencies are then not added).

``--fd-field LENGTH`` (a case whose flutter derivatives are a measured points table,
:mod:`jaxaero.io.fd_points`): each measured derivative with point stds is perturbed by a Gaussian random
field over K (:class:`jaxaero.reliability.FlutterDerivativeField`, absolute scale the RMS of its point
stds, squared-exponential correlation of length LENGTH in ln K), alongside the other random inputs.

``--json`` prints ``{"form": {"beta", "pf", "design_point", "importance"}, "sorm": {…}, "monte_carlo":
{"pf", "ci", "n", "status_counts", …}, "importance_sampling": {…}}``.
"""

from __future__ import annotations

import argparse
import json
import math
import re

import tomllib

from ..forces import registry
from ._common import (
    MAX_SAMPLES,
    MAX_SWEEP,
    CLIError,
    add_set_argument,
    check_plot_path,
    check_positive,
    check_positive_int,
    check_size,
    load_case_with_overrides,
)

__all__ = ["add_subparser", "parse_distribution", "run"]


def add_subparser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("reliability", help="probability of flutter P_f and β (FORM, SORM, Monte Carlo)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("case", nargs="?", default="iabse-1.1a", help="case name or TOML file (default iabse-1.1a)")
    add_set_argument(p)
    p.add_argument("--model", default=None,
                   help="force model of the flutter limit state, a catalogue name (state space; default: the case's "
                        "flutter derivatives by p-k, else the case's model)")
    p.add_argument("--wind", default=None, help="wind-speed distribution DIST:P1,P2 (m/s), e.g. gumbel:45,5")
    p.add_argument("--wind-return", type=float, default=None, help="T-year return value of the 10-min mean (m/s)")
    p.add_argument("--return-period", type=float, default=50.0, help="T of --wind-return, years (default 50)")
    p.add_argument("--cov", type=float, default=0.12, help="coefficient of variation of annual maxima (0.12)")
    p.add_argument("--years", type=float, default=50.0, help="reference period of --wind-return, years (50)")
    p.add_argument("--random", action="append", default=None, metavar="NAME=DIST:P1,P2@TARGET",
                   help="a random structural input (repeatable)")
    p.add_argument("--from-fit", action="store_true",
                   help="sample the fitted model parameters of the case's [model.uncertainty] (written by jaxaero "
                        "fit): a correlated Gaussian, on the state-space flutter system of the fitted model")
    p.add_argument("--fd-field", type=float, default=None, metavar="LENGTH",
                   help="a case whose FDs are a points table: perturb every measured derivative by a Gaussian "
                        "random field over K with the RMS of its point stds and correlation length LENGTH in ln K")
    p.add_argument("--samples", type=int, default=None, help="Monte Carlo samples (default 10000; 0: none)")
    p.add_argument("--is-samples", type=int, default=2000, help="importance samples (default 2000; 0: none)")
    p.add_argument("--no-sorm", action="store_true", help="skip SORM (no Hessian)")
    p.add_argument("--u-max", type=float, default=150.0, help="largest speed of the flutter search, m/s")
    p.add_argument("--n-sweep", type=int, default=30, help="speeds in the seeding sweep (default 30)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--plot", metavar="FILE", default=None,
                   help="write the U_cr histogram and CDF of the Monte Carlo samples to FILE (.png, .pdf, …)")
    p.set_defaults(func=run)
    return p


_DIST = re.compile(r"^\s*([A-Za-z]+)\s*:\s*([^,]+)\s*,\s*([^,]+)\s*$")


def parse_distribution(text: str, flag: str, units: str = ""):
    """``DIST:P1,P2`` → a marginal (normal/lognormal: mean, std; gumbel: mean, std; weibull: scale, shape)."""
    m = _DIST.match(text)
    if m is None:
        raise CLIError(f"{flag} {text!r}: expected DIST:P1,P2, e.g. gumbel:45,5")
    kind = m.group(1).lower()
    try:
        p1, p2 = float(m.group(2)), float(m.group(3))
    except ValueError:
        raise CLIError(f"{flag} {text!r}: parameters must be numbers") from None
    return _marginal(kind, p1, p2, flag, text, units)


def _marginal(kind, p1, p2, flag, text, units):
    from .. import reliability as rl

    try:
        if kind == "normal":
            return rl.Normal(p1, p2, units)
        if kind == "lognormal":
            return rl.LogNormal(p1, p2, units)
        if kind == "gumbel":
            return rl.Gumbel.from_moments(p1, p2, units)
        if kind == "weibull":
            return rl.Weibull(p1, p2, units)
    except ValueError as e:
        raise CLIError(f"{flag} {text!r}: {e}") from None
    from ._parser import suggest

    close = suggest(kind, ("normal", "lognormal", "gumbel", "weibull"))
    hint = f" (did you mean {close!r}?)" if close else ""
    raise CLIError(f"{flag} {text!r}: unknown distribution {kind!r}{hint}; valid: normal, lognormal, gumbel, weibull")


#: Keys of a case file's ``[reliability]`` table.
SECTION_KEYS = ("wind", "samples", "correlation", "random")
#: Keys of ``[reliability] wind`` given as a return value.
RETURN_WIND_KEYS = ("U_return", "T_return", "cov", "years")


def _section(case_arg):
    """The [reliability] table of a case file (embedded cases have none); unknown keys are errors."""
    import pathlib

    from ..io.paths import read_toml
    from ..io.schema import did_you_mean

    p = pathlib.Path(case_arg)
    if not p.is_file():
        return {}
    try:
        sec = read_toml(p, p.name).get("reliability", {})
    except tomllib.TOMLDecodeError as e:
        raise CLIError(f"{p.name}: invalid TOML: {e}") from None
    if not isinstance(sec, dict):
        raise CLIError(f"{p.name}: [reliability]: must be a table")
    for k in sec:
        if k not in SECTION_KEYS:
            raise CLIError(f"{p.name}: [reliability] {k}: unknown key; valid: {', '.join(SECTION_KEYS)}"
                           + did_you_mean(k, SECTION_KEYS))
    if "samples" in sec:
        v = sec["samples"]
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise CLIError(f"{p.name}: [reliability] samples = {v!r}: must be an integer >= 0")
    return sec


def _from_table(name, t, file):
    where = f"{file}: [reliability.random.{name}]" if name else f"{file}: [reliability] wind"
    t = dict(t)
    kind = str(t.pop("distribution", "")).lower()
    target = t.get("target")
    units = str(t.pop("units", "m/s" if not name else target_unit(str(target or ""))))
    target = t.pop("target", None)
    keys = {"normal": ("mean", "std"), "lognormal": ("mean", "std"), "gumbel": ("mean", "std"),
            "weibull": ("scale", "shape")}
    if kind not in keys:
        raise CLIError(f"{where}: distribution = {kind!r}: valid: normal, lognormal, gumbel, weibull")
    a, b = keys[kind]
    for k in t:
        if k not in (a, b):
            raise CLIError(f"{where}: {k} = {t[k]!r}: unknown key; valid: distribution, units, target, {a}, {b}")
    if a not in t or b not in t:
        raise CLIError(f"{where}: needs {a} and {b}")
    return _marginal(kind, float(t[a]), float(t[b]), where, f"{kind}:{t[a]},{t[b]}", units), target


#: The unit of each target field of a flutter system (a random input's unit when none is given).
TARGET_UNITS = {"frequency_hz": "Hz", "damping_ratio": "-", "B": "m", "rho": "kg/m³", "mass": "kg/m",
                "inertia": "kg·m²/m"}


def target_unit(target: str) -> str:
    """The unit of the system field a ``target`` path names (``structure.frequency_hz[1]`` → Hz), or
    ``"as the target"`` where the field's unit depends on the case (modal masses, matrices)."""
    field = re.split(r"[.\[]", target.strip())
    names = [f for f in field if f and not f[0].isdigit() and not f.endswith("]")]
    for name in reversed(names):
        if name in TARGET_UNITS:
            return TARGET_UNITS[name]
    return "as the target"


def _from_fit(case):
    """The fitted parameters of ``case``'s ``[model.uncertainty]`` (issue #27) as random inputs: Normal
    marginals (mean, std from the covariance's diagonal), their correlation matrix and their targets
    ``model.<entry>`` in the fitted model's flutter system."""
    import numpy as np

    from .. import reliability as rl
    from ..forces.registry import get

    unc = case.model_options.get("uncertainty")
    if unc is None:
        raise CLIError(f"--from-fit: case {case.name!r} has no [model.uncertainty] table (write a fitted case with "
                       "jaxaero fit … --out DIR)")
    names, mean = list(unc["names"]), np.asarray(unc["mean"], dtype=float)
    cov = np.asarray(unc["covariance"], dtype=float)
    std = np.sqrt(np.diag(cov))
    spec = get(case.model_name)
    variables, targets = {}, {}
    for n, m, sd in zip(names, mean, std):
        if not (math.isfinite(sd) and sd > 0):
            raise CLIError(f"--from-fit: {n}: std {float(sd)!r} (the fit did not identify it): cannot sample it")
        base = n.split("[")[0]
        unit = spec.option(base).unit if base in spec.option_names else ""
        variables[n] = rl.Normal(float(m), float(sd), unit)
        targets[n] = f"model.{n}"
    R = cov / np.outer(std, std)
    np.fill_diagonal(R, 1.0)
    return variables, targets, R


def _fd_field(case, system, length):
    """``--fd-field LENGTH``: the FD random field of a points table (issue #27): every measured derivative
    with point stds, its scale the RMS of those stds (absolute), SE correlation length ``length`` in ln K,
    4 Karhunen–Loève terms (or the number of knots)."""
    from .. import reliability as rl
    from ..io.fd_points import points_report

    check_positive("--fd-field", length)
    rep = points_report(case.flutter_derivatives)
    if rep is None:
        raise CLIError(f"--fd-field: case {case.name!r}: the flutter derivatives are not a points table "
                       "([aero.flutter_derivatives] kind = \"points\" with a std column or repeated points)")
    if rep.convention == "zasso":
        raise CLIError("--fd-field: a zasso-convention points table (K-scaled stds) is not supported; use "
                       "scanlan-up or simiu-scanlan")
    if getattr(system, "derivatives", None) is not case.flutter_derivatives or hasattr(case.flutter_derivatives,
                                                                                       "base"):
        raise CLIError("--fd-field: the table is moved to another reference axis; the field needs it on the "
                       "rotation axis (reference_axis = the elastic axis)")
    std = rep.field_std()
    if not std:
        raise CLIError(f"--fd-field: {rep.source}: no point has a std (give a std column or repeated points)")
    table = case.flutter_derivatives
    return rl.FlutterDerivativeField(table, tuple(std), tuple(std.values()), length=length,
                                     n_terms=min(4, int(table.K.shape[0])), relative=False)


def _inputs(args, case, fit=None):
    from .. import reliability as rl

    sec = _section(args.case)
    file = str(args.case)
    variables, targets = {}, {}
    if fit is not None:  # --from-fit: the fitted parameters first (their correlation block), then the others
        variables.update(fit[0])
        targets.update(fit[1])
    if args.random:
        for spec in args.random:
            m = re.match(r"^\s*([A-Za-z_]\w*)\s*=\s*([^@]+)@(.+)$", spec)
            if m is None:
                raise CLIError(f"--random {spec!r}: expected NAME=DIST:P1,P2@TARGET")
            name, target = m.group(1), m.group(3).strip()
            if name in variables:  # issue #30 item 4: never drop one silently
                raise CLIError(f"--random {spec!r}: the name {name!r} is given twice (--random "
                               f"{name}=…@{targets[name]}); every random input needs its own name")
            _check_target(targets, name, target, f"--random {spec!r}")
            variables[name] = parse_distribution(m.group(2), f"--random {name}", target_unit(target))
            targets[name] = target
    elif "random" in sec:
        for name, t in sec["random"].items():
            marg, target = _from_table(name, t, file)
            if target is None:
                raise CLIError(f"{file}: [reliability.random.{name}]: needs target (e.g. 'structure.frequency_hz[1]')")
            _check_target(targets, name, str(target), f"{file}: [reliability.random.{name}] target")
            variables[name], targets[name] = marg, target
    elif fit is None:
        f = [float(v) for v in case.structure.natural_frequencies_hz()]
        for i, fi in enumerate(f):
            variables[f"f{i + 1}"] = rl.Normal(fi, 0.02 * fi, "Hz")
            targets[f"f{i + 1}"] = f"structure.frequency_hz[{i}]"
    if args.wind is not None and args.wind_return is not None:  # issue #30 item 5: one of them, never one ignored
        raise CLIError(f"--wind {args.wind} and --wind-return {args.wind_return:g}: give one wind distribution, "
                       "not both")
    if args.wind is not None:
        wind = parse_distribution(args.wind, "--wind", "m/s")
    elif args.wind_return is not None:
        check_positive("--wind-return", args.wind_return, "m/s")
        if not (math.isfinite(args.return_period) and args.return_period > 1):
            raise CLIError(f"--return-period {args.return_period!r}: must be finite and > 1 (years; a return "
                           "period is the mean time between exceedances of annual maxima)")
        for flag, v in (("--cov", args.cov), ("--years", args.years)):
            check_positive(flag, v)
        wind = rl.extreme_wind(args.wind_return, args.return_period, args.cov, args.years)
    elif "wind" in sec:
        w = dict(sec["wind"])
        if "U_return" in w:
            from ..io.schema import did_you_mean

            for k in w:
                if k not in RETURN_WIND_KEYS:
                    raise CLIError(f"{file}: [reliability] wind {k}: unknown key; valid: {', '.join(RETURN_WIND_KEYS)}"
                                   + did_you_mean(k, RETURN_WIND_KEYS))
            if not float(w.get("T_return", 50.0)) > 1:
                raise CLIError(f"{file}: [reliability] wind T_return = {w['T_return']!r}: must be > 1 (years)")
            wind = rl.extreme_wind(float(w["U_return"]), float(w.get("T_return", 50.0)), float(w.get("cov", 0.12)),
                                   float(w.get("years", 50.0)))
        else:
            wind, _ = _from_table("", w, file)
    else:
        raise CLIError("no wind distribution: give --wind DIST:P1,P2, --wind-return U_T or a [reliability] wind")
    if "U_wind" in variables:
        raise CLIError("--random U_wind: the name U_wind is reserved for the wind speed")
    variables["U_wind"] = wind
    corr = sec.get("correlation") if not args.random else None
    m = 0 if fit is None else len(fit[0])
    if corr is not None or m:
        import numpy as np

        n = len(variables)
        R = np.eye(n)
        if m:
            R[:m, :m] = fit[2]
        if corr is not None:
            c = np.asarray(corr, dtype=float)
            if c.shape != (n - 1 - m, n - 1 - m):
                raise CLIError(f"{file}: [reliability] correlation: expected a {n - 1 - m}×{n - 1 - m} matrix (the "
                               f"random structural inputs, in order), got shape {c.shape}")
            R[m: n - 1, m: n - 1] = c
        return rl.RandomVector(variables, R), targets
    return rl.RandomVector(variables), targets


def _check_target(targets, name, target, where):
    """Two random inputs on one target: the second would overwrite the first (issue #30 item 4)."""
    norm = re.sub(r"\s+", "", target)
    for other, t in targets.items():
        if re.sub(r"\s+", "", str(t)) == norm:
            raise CLIError(f"{where}: target {target!r} already belongs to {other!r}; one random input per target")


def run(args) -> int:
    import jax
    import numpy as np

    from .. import flutter as fl
    from .. import reliability as rl

    check_positive("--u-max", args.u_max, "m/s")
    check_positive_int("--n-sweep", args.n_sweep)
    check_size("--n-sweep", args.n_sweep, 1, MAX_SWEEP, "speeds in the seeding sweep")
    for flag, v in (("--samples", args.samples), ("--is-samples", args.is_samples)):
        check_size(flag, v, 0, MAX_SAMPLES, "samples")
    samples = 10000 if args.samples is None else args.samples
    sec = _section(args.case)
    if args.samples is None and "samples" in sec:
        samples = int(sec["samples"])
    if samples < 0 or args.is_samples < 0:
        raise CLIError("--samples/--is-samples must be >= 0")
    if args.plot is not None and samples == 0:
        raise CLIError("--plot: the U_cr distribution needs Monte Carlo samples (--samples > 0)")
    check_plot_path("--plot", args.plot)
    case = load_case_with_overrides(args)
    fit = None
    model_name = None
    if args.from_fit:  # the fitted model's own flutter system (its parameters are the random inputs)
        from .flutter import model_system

        fit = _from_fit(case)
        model_name = case.model_name
        system = model_system(case.structure, case.force_model())
    elif args.model is None and case.flutter_derivatives is not None:
        system = fl.DerivativeSystem(case.structure, case.flutter_derivatives, case.B, case.rho)
    else:
        from .flutter import model_system

        model_name = (args.model or case.model_name).upper()
        try:
            if registry.get(model_name).per_speed:
                raise ValueError(f"--model {model_name}: built for one mean speed; a flutter limit state needs a "
                                 "model valid at every speed (e.g. LQS, LU, DIANA)")
            system = model_system(case.structure, case.force_model(model_name))
        except ValueError as e:
            raise CLIError(str(e)) from None
    rv, targets = _inputs(args, case, fit)
    field = None if args.fd_field is None else _fd_field(case, system, args.fd_field)
    ls = rl.FlutterLimitState(system, rv, targets, "U_wind", U_max=args.u_max, n_sweep=args.n_sweep, field=field)
    f = rl.form(ls)
    out = {"case": case.name, "model": model_name or "flutter derivatives (p-k)", "variables": rv.describe(),
           "targets": targets,
           "fd_field": None if field is None else {
               "derivatives": list(field.derivatives), "std": [float(x) for x in field.std],
               "length": args.fd_field, "n_terms": int(field.basis.shape[1]),
               "variance_retained": field.variance_retained()},
           "form": {"beta": f.beta, "pf": f.pf, "converged": f.converged, "iterations": f.n_iter,
                    "design_point": f.x_star, "importance": dict(zip(rv.names, map(float, f.importance)))},
           "units": {name: getattr(m, "units", "") for name, m in zip(rv.names, rv.marginals)}}
    if not args.no_sorm:
        s = rl.sorm(ls, f)
        out["sorm"] = {"pf_breitung": s.pf_breitung, "beta_breitung": s.beta_breitung, "pf_tvedt": s.pf_tvedt,
                       "beta_tvedt": s.beta_tvedt, "curvatures": [float(k) for k in s.curvatures]}
    if samples:
        mc = rl.monte_carlo(ls, samples, jax.random.PRNGKey(args.seed), progress=not args.json)
        out["monte_carlo"] = {"pf": mc.pf, "beta": mc.beta, "ci95": list(mc.ci), "n": mc.n, "n_fail": mc.n_fail,
                              "n_undetermined": mc.n_undetermined, "pf_bounds": list(mc.pf_bounds),
                              "status_counts": mc.status_counts, "seconds": mc.seconds,
                              "U_cr_mean": float(np.nanmean(np.where(mc.status == 0, mc.capacity, np.nan)))}
        if args.plot is not None:
            _plot(mc, args.plot, case.name, args.u_max)
            out["plot"] = args.plot
    if args.is_samples:
        is_ = rl.importance_sampling(ls, f.u_star, args.is_samples, jax.random.PRNGKey(args.seed + 1),
                                     progress=not args.json)
        out["importance_sampling"] = {"pf": is_.pf, "cov": is_.cov, "ci95": list(is_.ci), "n": is_.n,
                                      "n_undetermined": is_.n_undetermined}
    if args.json:
        print(json.dumps(out, indent=2, default=float))
        return 0 if f.converged else 1
    print(f"case {case.name}: P_f = P(U_cr < U_wind)")
    for name, d in rv.describe().items():
        print(f"  {name:10s} {d}" + (f"  -> {targets[name]}" if name in targets else ""))

    def b(p):
        return -_ppf(p)

    print(f"FORM   beta = {f.beta:.4f}  P_f = {f.pf:.4e}  ({'converged' if f.converged else 'NOT converged'}, "
          f"{f.n_iter} iterations)")
    unit = dict(zip(rv.names, (getattr(m, "units", "") for m in rv.marginals)))
    print("       design point: " + ", ".join(f"{k} = {v:.5g} {unit.get(k, '')}".rstrip()
                                              for k, v in f.x_star.items()))
    print("       importance alpha^2: " + ", ".join(f"{k} {v:.3f}" for k, v in zip(rv.names, f.importance)))
    if "sorm" in out:
        s = out["sorm"]
        print(f"SORM   Breitung P_f = {s['pf_breitung']:.4e} (beta {s['beta_breitung']:.4f}); "
              f"Tvedt P_f = {s['pf_tvedt']:.4e} (beta {s['beta_tvedt']:.4f})")
    if "monte_carlo" in out:
        m = out["monte_carlo"]
        print(f"MC     P_f = {m['pf']:.4e}  95% CI [{m['ci95'][0]:.4e}, {m['ci95'][1]:.4e}]  beta = {b(m['pf']):.4f}  "
              f"({m['n']} samples, {m['n_fail']} failures, {m['n_undetermined']} undetermined; "
              f"statuses {m['status_counts']})")
    if "importance_sampling" in out:
        m = out["importance_sampling"]
        print(f"IS     P_f = {m['pf']:.4e}  c.o.v. {m['cov']:.3f}  ({m['n']} samples around the design point)")
    if "plot" in out:
        print(f"  wrote {out['plot']}")
    return 0 if f.converged else 1


def _plot(mc, path, name, u_max):
    """U_cr distribution of the Monte Carlo samples: the instability speed of every sample (m/s); samples
    without instability below ``u_max`` or undetermined ones are non-finite (censored in the CDF)."""
    import numpy as np

    from .._results import RESULTS
    from ..plotting import plot_ucr_distribution, save_figure

    ucr = np.where(mc.status == int(RESULTS.no_instability._value), np.inf, mc.capacity)
    fig = plot_ucr_distribution(ucr, title=f"{name}: U_cr of {mc.n} Monte Carlo samples (U_max {u_max:g} m/s)")
    save_figure(fig, path)


def _ppf(p):
    from scipy import stats

    return float(stats.norm.ppf(p)) if 0 < p < 1 else math.nan
