"""``jaxaero buffet CASE [--speeds U1 U2 …] [--samples N | --monte-carlo] [--model M] [--admittance A]
[--self-excited model|fd|none] [--json] [--out F.csv] [--plot F.png]``: buffeting of a case in turbulent wind.

**Frequency domain (default).**  For every mean speed the σ of (y, z, θ) at every node
(:func:`jaxaero.buffeting.buffeting_response`): the buffeting matrix of the force model linearised about
the mean state, the admittance, the self-excited forces (the model's motion terms, the case's flutter
derivatives or none), the turbulence spectra with spanwise coherence, integrated up to ``--fmax``
(default :data:`FMAX_FACTOR` × the highest natural frequency — the band the modes need).  The
aeroelastic system is checked for stability at every speed: above U_cr there is no stationary response
and the command prints ``UNSTABLE (U > U_cr ≈ …)`` (JSON ``status = "unstable"``, σ ``null``), never a
number.

**Monte Carlo (on request: ``--samples N`` or ``--monte-carlo``).**  The ensemble σ with its 95 %
interval (Student t over the members; :func:`jaxaero.ensemble.run_ensemble`): time-domain runs of the
force model itself (nonlinear if it is), no admittance (χ = 1), the model's own self-excited forces.
When the Monte Carlo σ leaves its interval around the frequency-domain value the output says so and
lists what differs between the two (nonlinearity, admittance, self-excited choice, start-up transient,
diverged members).

**Wind.**  From the case's ``[turbulence]`` (:mod:`jaxaero.io.turbulence`); the flags ``--speeds``,
``--intensity``, ``--length-scale``, ``--coherence`` and ``--spectrum`` override it.  Without a
``[turbulence]`` section the intensities and length scales must be given as flags (nothing is assumed),
and a span model needs ``--coherence``.  **Admittance** from ``[aero.admittance]`` or ``--admittance``
(one of them is required: ``unit``, ``sears``, ``davenport`` (D = |χ|²), ``davenport-amplitude`` /
``iabse`` (χ = D, IABSE TG3.1)).

Output: a line per speed (σ at node 0 of a section, or the largest σ along the span with its position
for a span model), ``--json`` (per node for span models, with the node coordinates), ``--out`` CSV (one
row per speed and node), ``--plot`` (σ along the span per speed; σ against U for a section).

Exit code (the policy of every command, ``jaxaero --help``): 0 when every speed has its answer (σ, or
``unstable`` above U_cr) and every Monte Carlo member succeeded; 1 for a non-finite response or failed
members; 2 for bad input.
"""

from __future__ import annotations

import json
import math

import equinox as eqx
import numpy as np

from .._results import RESULTS, status_code, status_name
from .._tables import write_table
from ..buffeting import (
    ADMITTANCE_NAMES,
    BuffetingAerodynamics,
    FlutterDerivativeSelfExcited,
    NoSelfExcited,
    TabulatedAdmittanceModel,
    UnitAdmittance,
    admittance_from_name,
    aeroelastic_eigenvalues,
    aeroelastic_system,
    buffeting_response,
)
from ..ensemble import run_ensemble
from ..flutter import flutter_speed
from ..forces import registry
from ..forces.base import AbstractLinearForceModel
from ..io import per_speed
from ..io.turbulence import COMPONENTS, SPECTRUM_KINDS, ComponentSpec, TurbulenceSpec
from ..wind import SpectralRepresentation
from ._common import CLIError, add_set_argument, check_output_path, check_plot_path, exit_code, load_case_with_overrides

__all__ = ["add_subparser", "run", "FMAX_FACTOR", "DEFAULT_MC_SAMPLES", "default_transient"]

#: Default upper frequency of the analysis: this many times the highest natural frequency (Hz).
FMAX_FACTOR = 5.0
#: Members per speed of ``--monte-carlo`` without ``--samples``.
DEFAULT_MC_SAMPLES = 32
#: Default discarded start-up of the Monte Carlo members: this many decay times 1/min(−Re λ) of the slowest
#: aeroelastic mode (the start from rest has then decayed to e⁻³ ≈ 5 %), and at least MIN_TRANSIENT s.
TRANSIENT_DECAY_TIMES = 3.0
MIN_TRANSIENT = 60.0
DOFS = ("y", "z", "theta")
UNITS = ("m", "m", "rad")
#: Human-readable text shows θ in degrees (JSON and CSV keep radians, with unit-bearing names).
_TEXT_SCALE = np.array([1.0, 1.0, 180.0 / np.pi])


def add_subparser(subparsers):
    p = subparsers.add_parser("buffet", help="frequency-domain (and on request Monte Carlo) buffeting of a case")
    p.add_argument("case", help="embedded case name or path to a case .toml")
    p.add_argument("--speeds", type=float, nargs="+", default=None,
                   help="mean wind speeds (m/s); default the case's [turbulence] U or speeds")
    p.add_argument("--samples", type=int, default=None,
                   help="Monte Carlo members per speed (default 0: frequency domain only)")
    p.add_argument("--monte-carlo", action="store_true",
                   help=f"add the Monte Carlo ensemble ({DEFAULT_MC_SAMPLES} members unless --samples)")
    add_set_argument(p)
    p.add_argument("--model", default=None, help=f"force model, a registered name ({', '.join(registry.names())}; "
                   "per-speed models are built for each speed; default the case's)")
    p.add_argument("--duration", type=float, default=600.0, help="Monte Carlo record length after the transient (s)")
    p.add_argument("--transient", type=float, default=None,
                   help=f"discarded start-up of every member (s; default: {TRANSIENT_DECAY_TIMES:g} decay times of "
                   f"the slowest aeroelastic mode at the speeds run, at least {MIN_TRANSIENT:g} s)")
    p.add_argument("--dt", type=float, default=0.05, help="Monte Carlo time step (s)")
    p.add_argument("--fmax", type=float, default=None,
                   help=f"highest frequency of the analysis (Hz; default {FMAX_FACTOR:g} x the highest natural "
                   "frequency, also used for the simulated wind)")
    p.add_argument("--intensity", type=float, nargs=3, default=None, metavar=("IU", "IV", "IW"),
                   help="turbulence intensities (>= 0; 0 switches a component off); overrides [turbulence]")
    p.add_argument("--length-scale", type=float, nargs=3, default=None, metavar=("LU", "LV", "LW"),
                   help="integral length scales (m); overrides [turbulence]")
    p.add_argument("--coherence", type=float, default=None,
                   help="Davenport coherence decay coefficient for every component; overrides [turbulence]")
    p.add_argument("--spectrum", choices=SPECTRUM_KINDS, default=None,
                   help="spectrum kind of every component; overrides [turbulence] (default there: required; "
                   "without [turbulence]: von-karman)")
    p.add_argument("--admittance", choices=tuple(ADMITTANCE_NAMES), default=None,
                   help="aerodynamic admittance; overrides [aero.admittance] (davenport: D = |chi|^2; "
                   "davenport-amplitude = iabse: chi = D)")
    p.add_argument("--self-excited", choices=("model", "fd", "none"), default=None,
                   help="self-excited forces of the frequency-domain analysis (default [aero.self_excited] or model)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print results as JSON")
    p.add_argument("--out", default=None, help="write a CSV with one row per speed and node")
    p.add_argument("--plot", default=None, help="write a plot of sigma along the span (or against U for a section)")
    p.set_defaults(func=run)
    return p


# ------------------------------------------------------------------------------------------------
# Inputs
# ------------------------------------------------------------------------------------------------


#: Largest ``--samples`` (Monte Carlo members per speed), checked before anything is compiled.
MAX_MC_SAMPLES = 1_000_000
#: Members the ensemble runs at once (:func:`jaxaero.ensemble.run_ensemble`'s default ``chunk_size``).
_MC_CHUNK = 64


def _check_mc_length(args):
    """The Monte Carlo record length before anything is built (issue #30: a ``--duration`` that cannot fit
    in memory is refused naming the flags, not a ``RESOURCE_EXHAUSTED`` traceback from XLA)."""
    from ..simulate import MAX_STEPS

    # the default start-up (--transient not given) is decided later from the decay times; the record alone
    # already decides whether the run fits
    transient = 0.0 if args.transient is None else args.transient
    n_steps = (args.duration + transient) / args.dt
    if n_steps > MAX_STEPS:
        raise CLIError(f"--duration {args.duration:g} s + --transient {transient:g} s at --dt {args.dt:g} s = "
                       f"{n_steps:.3g} steps, more than the {MAX_STEPS} steps of one run")


def _check_mc_memory(st, samples, n_speeds, n_steps, n_active):
    """Refuse a Monte Carlo batch whose simulated wind (one chunk of members, 2 n_steps + 1 samples at dt/2,
    complex spectra) cannot fit in memory (:func:`jaxaero.simulate.check_record_size`)."""
    from ..simulate import check_record_size, record_bytes

    batch = min(samples * n_speeds, _MC_CHUNK)
    wind = batch * (2 * n_steps + 1) * st.n_nodes * max(n_active, 1) * 16
    try:
        check_record_size(wind + record_bytes(st, n_steps, 1, batch), None,
                          what=f"the Monte Carlo wind and states ({batch} members at once, {n_steps} steps of "
                               f"{st.n_nodes} node(s))",
                          hint="; shorten --duration, raise --dt or lower --samples")
    except ValueError as e:
        raise CLIError(str(e)) from None


def _check_admittance_range(adm, label, case, speeds, f_max, f_min=1e-3):
    """A tabulated admittance with ``extrapolation = "error"`` must cover every K = B 2πf/U the analysis
    reads (f in [f_min, f_max] at every speed): refused before the run, naming the table and both ranges."""
    if not isinstance(adm, TabulatedAdmittanceModel) or adm.table.extrapolation != "error":
        return
    Kt = np.asarray(adm.table.K, dtype=float)
    k_lo = 2 * math.pi * f_min * case.B / max(speeds)
    k_hi = 2 * math.pi * f_max * case.B / min(speeds)
    if k_lo < Kt[0] or k_hi > Kt[-1]:
        raise CLIError(f"{case.where}: [aero.admittance] {label}: the analysis reads K = B 2 pi f / U in "
                       f"[{k_lo:.4g}, {k_hi:.4g}] (f from {f_min:g} to {f_max:g} Hz at U = {min(speeds):g} … "
                       f"{max(speeds):g} m/s), outside the table's K range [{Kt[0]:.4g}, {Kt[-1]:.4g}] with "
                       "extrapolation = 'error': extend the table, lower --fmax, or set extrapolation = 'clamp' or "
                       "'linear'")


def _turbulence(case, args, n_nodes) -> TurbulenceSpec:
    spec = case.turbulence
    where = case.where
    if spec is None:
        missing = [f for f, v in (("--intensity", args.intensity), ("--length-scale", args.length_scale)) if v is None]
        if missing:
            raise CLIError(f"{where}: no [turbulence] section and no {' / '.join(missing)}: the turbulent wind is "
                           "not defined (add [turbulence] to the case, see jaxaero.io.turbulence, or give "
                           "--intensity IU IV IW --length-scale LU LV LW)")
        kind = args.spectrum or "von-karman"
        comps = tuple(ComponentSpec(kind, 0.0) for _ in COMPONENTS)
        spec = TurbulenceSpec(None, comps, True)
    for flag, vals in (("--intensity", args.intensity), ("--length-scale", args.length_scale)):
        if vals is None:
            continue
        for c, v in zip(COMPONENTS, vals):
            bad = not math.isfinite(v) or (v < 0 if flag == "--intensity" else v <= 0)
            if bad:
                raise CLIError(f"{flag}: {c} = {v!r}: must be finite and {'>= 0' if flag == '--intensity' else '> 0'}")
    if args.coherence is not None and not (math.isfinite(args.coherence) and args.coherence >= 0):
        raise CLIError(f"--coherence {args.coherence!r}: must be finite and >= 0")
    spec = spec.with_overrides(args.intensity, args.length_scale, args.coherence, args.spectrum)
    spec.check(where, n_nodes)
    if not spec.active:
        raise CLIError(f"{where}: every turbulence intensity is zero: nothing to respond to")
    return spec


def _speeds(case, args, turb):
    speeds = args.speeds if args.speeds is not None else turb.speeds
    if speeds is None:
        raise CLIError(f"{case.where}: no mean wind speed: give --speeds U1 U2 … or U / speeds in [turbulence]")
    if not speeds or any(not math.isfinite(u) or not u > 0 for u in speeds):
        raise CLIError(f"--speeds must be finite and > 0, got {list(speeds)}")
    return [float(u) for u in speeds]


def _admittance(case, args):
    if args.admittance is not None:
        return admittance_from_name(args.admittance), args.admittance, args.admittance
    if case.admittance is not None:
        return case.admittance.admittance, case.admittance.label, case.admittance.kind
    raise CLIError(f"{case.where}: no aerodynamic admittance given: add [aero.admittance] kind = … to the case "
                   f"or pass --admittance {{{', '.join(ADMITTANCE_NAMES)}}}")


def _self_excited(case, args):
    kind = args.self_excited or case.self_excited or "model"
    if kind == "fd":
        if case.flutter_derivatives is None:
            raise CLIError(f"{case.where}: self-excited = 'fd' but the case has no [aero.flutter_derivatives]: use "
                           "--self-excited model|none")
        return FlutterDerivativeSelfExcited(case.flutter_derivatives, case.B, case.rho), kind
    if kind == "none":
        return NoSelfExcited(), kind
    return None, kind


def _fd_label(model_name, model, se_kind, adm_label):
    lin = isinstance(model, AbstractLinearForceModel)
    what = (f"linear {model_name} (exact)" if lin else f"{model_name} linearised about the mean state (tangent)")
    se = {"model": f"the motion terms of {model_name}", "fd": "the case's flutter derivatives",
          "none": "none"}[se_kind]
    return f"frequency domain: {what}; self-excited forces: {se}; admittance: {adm_label}"


def _mc_label(model_name, model):
    lin = isinstance(model, AbstractLinearForceModel)
    return (f"time-domain Monte Carlo: {model_name} ({'linear' if lin else 'nonlinear'}) as integrated, its own "
            "self-excited forces, no admittance (chi = 1)")


# ------------------------------------------------------------------------------------------------
# Run
# ------------------------------------------------------------------------------------------------


def run(args) -> int:
    samples = args.samples if args.samples is not None else (DEFAULT_MC_SAMPLES if args.monte_carlo else 0)
    if samples < 0:
        raise CLIError(f"--samples must be >= 0, got {samples}")
    if samples > MAX_MC_SAMPLES:
        raise CLIError(f"--samples {samples}: more than {MAX_MC_SAMPLES} Monte Carlo members per speed")
    for flag, v in (("--dt", args.dt), ("--duration", args.duration)):
        if not (math.isfinite(v) and v > 0):
            raise CLIError(f"{flag} {v!r}: must be finite and > 0 (s)")
    if args.transient is not None and not (math.isfinite(args.transient) and args.transient >= 0):
        raise CLIError(f"--transient {args.transient!r}: must be finite and >= 0 (s)")
    if args.fmax is not None and not (math.isfinite(args.fmax) and args.fmax > 0):
        raise CLIError(f"--fmax {args.fmax!r}: must be finite and > 0 (Hz)")
    check_output_path("--out", args.out)
    check_plot_path("--plot", args.plot)
    if samples:
        _check_mc_length(args)

    case = load_case_with_overrides(args)
    st = case.structure
    n_nodes = st.n_nodes
    x = case.node_coordinates
    if n_nodes > 1 and x is None:
        raise CLIError(f"{case.where}: a span model ({n_nodes} nodes) needs node coordinates: give the structure as "
                       "kind = 'modal' with mode_shapes_file (column x)")
    turb = _turbulence(case, args, n_nodes)
    speeds = _speeds(case, args, turb)
    adm, adm_label, adm_kind = _admittance(case, args)
    se, se_kind = _self_excited(case, args)
    model_name = args.model.upper() if args.model else case.model_name
    by_speed = per_speed(args.model or case.model_name)
    models = [case.force_model(args.model, U=u) for u in speeds] if by_speed else [case.force_model(args.model)]
    model_at = (lambda i: models[i]) if by_speed else (lambda i: models[0])
    spec, coh = turb.spectrum(), turb.coherence()
    f_all = np.asarray(_natural_frequencies_hz(st), dtype=float)
    f_nat = float(np.max(f_all))
    f_max = FMAX_FACTOR * f_nat if args.fmax is None else float(args.fmax)
    if args.fmax is not None and f_max <= f_nat:  # issue #30 item 2: the integral would miss a resonance
        missed = ", ".join(f"{case.modes[i] if i < len(case.modes) else i + 1} {f_all[i]:.4g} Hz"
                           for i in np.flatnonzero(f_all >= f_max))
        raise CLIError(f"--fmax {args.fmax:g} Hz: not above every natural frequency (the response integral would "
                       f"miss the resonance of {missed}); give --fmax above {f_nat:.4g} Hz (default "
                       f"{FMAX_FACTOR:g} x the highest natural frequency = {FMAX_FACTOR * f_nat:.4g} Hz)")
    dt = float(args.dt)
    if samples and f_max > 1.0 / dt * (1 - 1e-12):
        raise CLIError(f"--fmax {f_max:g} Hz exceeds the Nyquist frequency 1/dt = {1 / dt:g} Hz of the simulated "
                       "wind (sampled at dt/2 for RK4): lower --fmax or --dt")

    _check_admittance_range(adm, adm_label, case, speeds, f_max)
    aeros = [BuffetingAerodynamics(model_at(i), case.B, adm, se) for i in range(len(speeds))]
    coords = x if n_nodes > 1 else None
    fd = [buffeting_response(st, aeros[i], u, spec, coh if n_nodes > 1 else None, node_coordinates=coords,
                             f_max=f_max) for i, u in enumerate(speeds)]
    fd_status = [status_name(r.status) for r in fd]
    u_cr = _critical_speeds(st, aeros, speeds, fd_status)

    ens = None
    t_decay = [_decay_time(st, aeros[i], u) if fd_status[i] == "successful" else None for i, u in enumerate(speeds)]
    if args.transient is None:  # the default start-up: 3 decay times of the slowest mode
        args.transient = default_transient(t_decay)
    if samples:
        sigma, half, counts = _monte_carlo(st, models, by_speed, speeds, spec, coh, x, turb, samples, args, f_max)
        ens = True
    fd_label = _fd_label(model_name, model_at(0), se_kind, adm_label)
    mc_label = _mc_label(model_name, model_at(0)) if samples else None

    rows = []
    for i, u in enumerate(speeds):
        std = np.asarray(fd[i].node_std)  # (nodes, 3)
        ok = fd_status[i] == "successful"
        row = {"U": u, "status": fd_status[i], "status_code": status_code(fd[i].status),
               "fd_std": _shape(std, n_nodes) if ok else None,
               "fd_peak_factor": _shape(np.asarray(_peak_factor(fd[i], args.duration)), n_nodes) if ok else None,
               "growth_rate": _finite_or_none(float(fd[i].growth_rate))}
        # "spectral" names the frequency-domain (spectral) analysis; the fd_* keys are kept for compatibility
        # ("FD" means flutter derivatives everywhere else in jaxaero)
        row["spectral_std"], row["spectral_peak_factor"] = row["fd_std"], row["fd_peak_factor"]
        if fd_status[i] == "unstable":
            row["U_cr"] = u_cr.get(i)
            row["message"] = _unstable_text(u_cr.get(i))
        if ens is not None:
            row["mc_std"] = _shape(sigma[i], n_nodes)
            row["mc_ci95"] = _shape(half[i], n_nodes)
            row["mc_status"] = counts[i]
            row["comparison"] = _compare(std if ok else None, sigma[i], half[i], model_at(i), adm, se_kind,
                                         counts[i], samples, args, t_decay[i] if ok else None)
        rows.append(row)

    if args.out is not None:
        _write_csv(args.out, case, speeds, fd, fd_status, x, n_nodes, sigma if ens else None, half if ens else None)
    if args.plot is not None:
        _plot(args.plot, case, speeds, fd, fd_status, x, n_nodes, sigma if ens else None)

    if args.json:
        out = {"case": case.name, "samples": samples, "dofs": list(DOFS), "units": list(UNITS),
               "model": model_name, "fd_model": fd_label, "spectral_model": fd_label, "mc_model": mc_label,
               "admittance": adm_kind,
               "self_excited": se_kind, "turbulence": turb.describe(), "f_max_hz": f_max,
               "transient_s": args.transient if samples else None,
               "results": rows}
        if n_nodes > 1:
            out["node_x"] = np.asarray(x).tolist()
        print(json.dumps(out))
        return _exit_code(rows)
    print(f"case {case.name}: sigma of (y [m], z [m], theta [deg]); wind {turb.describe()}; f_max {f_max:g} Hz")
    print(f"  spectral = {fd_label}")
    if samples:
        print(f"  MC = {mc_label}; {samples} members per speed, 95 % interval (Student t); start-up of "
              f"{args.transient:g} s discarded")
    for i, row in enumerate(rows):
        print(_text_row(row, fd[i], x, n_nodes, samples))
    return _exit_code(rows)


def _exit_code(rows) -> int:
    """0 when every speed has its answer (σ, or ``unstable`` above U_cr) and every Monte Carlo member
    succeeded; 1 for a non-finite frequency-domain response or failed members (:mod:`jaxaero.cli._common`)."""
    statuses = [row["status"] for row in rows]
    for row in rows:
        statuses += [name for name, n in row.get("mc_status", {}).items() if n > 0]
    return exit_code(*statuses)


#: ``structure.natural_frequencies_hz()`` (Hz) as one compiled program, not one per array operation.
_natural_frequencies_hz = eqx.filter_jit(lambda structure: structure.natural_frequencies_hz())
#: ``response.peak_factor(duration)`` as one compiled program (``duration`` a Python float: static, s).
_peak_factor = eqx.filter_jit(lambda response, duration: response.peak_factor(float(duration)))


def _finite_or_none(v):
    """Nested lists with non-finite numbers replaced by None (valid JSON, never a bare NaN)."""
    if isinstance(v, list):
        return [_finite_or_none(x) for x in v]
    return v if isinstance(v, bool) or math.isfinite(v) else None


def _shape(a, n_nodes):
    a = np.asarray(a, dtype=float)
    return _finite_or_none(a[0].tolist() if n_nodes == 1 else a.tolist())


def _critical_speeds(st, aeros, speeds, fd_status):
    """U_cr of the aeroelastic system (:func:`jaxaero.flutter.flutter_speed`) for every unstable speed
    (None where no damping crossing is found below it: unstable from the start or static divergence)."""
    out, cache = {}, {}
    for i, u in enumerate(speeds):
        if fd_status[i] != "unstable":
            continue
        system = aeroelastic_system(st, aeros[i])
        key = id(aeros[i].model)
        if key not in cache or cache[key][0] < u:
            res = flutter_speed(system, u) if system is not None else None
            ucr = float(res.U_cr) if res is not None and res.status == RESULTS.successful else None
            cache[key] = (u, ucr)
        out[i] = cache[key][1]
    return out


def _unstable_text(u_cr):
    if u_cr is None:
        return "UNSTABLE (the aeroelastic system has an eigenvalue with Re >= 0; no flutter crossing below this speed)"
    return f"UNSTABLE (U > U_cr ≈ {u_cr:.4g} m/s)"


def _monte_carlo(st, models, by_speed, speeds, spec, coh, x, turb, samples, args, f_max):
    dt = float(args.dt)
    n_disc = int(round(args.transient / dt))
    n_steps = int(round(args.duration / dt)) + n_disc
    nper = min(4096, 2 * ((n_steps - n_disc) // 4))
    if nper < 2:
        raise CLIError(f"--duration {args.duration:g} s at --dt {dt:g} s gives fewer than 4 samples for statistics")
    _check_mc_memory(st, samples, 1 if by_speed else len(speeds), n_steps, len(turb.active))
    coords = np.asarray(x) if st.n_nodes > 1 else [0.0]
    gen = SpectralRepresentation(spec, coh, coords, dt=dt / 2, n_samples=2 * n_steps + 1, f_max=f_max,
                                 components=turb.active)
    groups = [(m, [u]) for m, u in zip(models, speeds)] if by_speed else [(models[0], list(speeds))]
    sig, hal, counts = [], [], []
    for m, us in groups:
        ens = run_ensemble(st, m, gen, us, samples, seed=args.seed, dt=dt, n_steps=n_steps,
                           discard_steps=n_disc, nperseg=nper, progress=not args.json)
        s_, h_ = ens.q_std(z=_t_quantile(samples))
        sig.append(s_)
        hal.append(h_)
        counts += ens.status_counts()
    return np.concatenate(sig), np.concatenate(hal), counts


def default_transient(decay_times) -> float:
    """The default discarded start-up (s): :data:`TRANSIENT_DECAY_TIMES` × the longest of ``decay_times``
    (s; None entries, unstable speeds, ignored), rounded up to whole seconds, at least :data:`MIN_TRANSIENT`."""
    slowest = max([t for t in decay_times if t is not None], default=0.0)
    return float(max(MIN_TRANSIENT, math.ceil(TRANSIENT_DECAY_TIMES * slowest)))


def _decay_time(st, aero, U):
    """Decay time 1/min(−Re λ) (s) of the slowest oscillatory aeroelastic mode of the time-domain model
    at U (its own self-excited forces: what the Monte Carlo integrates)."""
    lam = np.asarray(aeroelastic_eigenvalues(st, BuffetingAerodynamics(aero.model, aero.B), U))
    rate = -lam.real[lam.imag > 0]
    rate = rate[rate > 0]
    return float(1.0 / rate.min()) if rate.size else None


def _t_quantile(n):
    """Two-sided 95 % Student-t factor for the mean of n members (n − 1 degrees of freedom): the honest
    interval for few members (1.96 only as n → ∞)."""
    import scipy.stats

    return float(scipy.stats.t.ppf(0.975, max(n - 1, 1)))


def _compare(fd_std, mc, half, model, adm, se_kind, counts, samples, args, t_decay):
    """Whether the Monte Carlo σ lies within its 95 % interval of the frequency-domain σ, per node and
    DOF, and the reasons the two can differ when it does not."""
    if fd_std is None:
        return {"within_interval": None, "reasons": ["the frequency-domain response does not exist (unstable)"]}
    mc, half = np.asarray(mc), np.asarray(half)
    scale = np.max(np.abs(fd_std), axis=0, keepdims=True)
    relevant = np.abs(fd_std) > 1e-6 * np.maximum(scale, np.finfo(float).tiny)  # DOFs with a response
    inside = np.where(relevant, np.abs(mc - fd_std) <= half, True)
    reasons = []
    if not inside.all():
        if not isinstance(model, AbstractLinearForceModel):
            reasons.append("nonlinearity: the Monte Carlo integrates the nonlinear model, the frequency domain its "
                           "linearisation about the mean state (a linear model, e.g. --model LQS, compares like with "
                           "like)")
        if not isinstance(adm, UnitAdmittance):
            reasons.append("admittance: the frequency domain applies it, the time-domain model has chi = 1 "
                           "(--admittance unit compares like with like)")
        if se_kind != "model":
            reasons.append(f"self-excited forces: the frequency domain uses '{se_kind}', the Monte Carlo the model's "
                           "own motion terms (--self-excited model compares like with like)")
        if t_decay is not None and args.transient < TRANSIENT_DECAY_TIMES * t_decay * (1 - 1e-9):
            reasons.append(f"transient: the discarded start-up ({args.transient:g} s) is shorter than "
                           f"{TRANSIENT_DECAY_TIMES:g} decay times of the slowest aeroelastic mode "
                           f"({TRANSIENT_DECAY_TIMES * t_decay:.3g} s): the start from rest lowers the "
                           "Monte Carlo σ (--transient)")
        if counts.get("successful", samples) < samples:
            reasons.append(f"only {counts.get('successful', 0)} of {samples} members succeeded")
        if not reasons:
            reasons.append("chance: a 95 % interval misses 1 time in 20 per value (more members narrow it)")
    within = inside.tolist() if inside.shape[0] > 1 else inside[0].tolist()
    return {"within_interval": within, "all_within": bool(inside.all()), "reasons": reasons}


def _text_row(row, res, x, n_nodes, samples):
    head = f"U = {row['U']:6.2f} m/s  "
    if row["status"] != "successful":
        return head + (row.get("message") or f"spectral status {row['status']}: {RESULTS[res.status]}")
    std = np.asarray(res.node_std) * _TEXT_SCALE  # θ in degrees in the text (rad in JSON and CSV)
    if n_nodes == 1:
        line = head + "spectral " + " ".join(f"{v:.4g}" for v in std[0])
    else:
        k = np.argmax(std, axis=0)
        line = head + "spectral max along span " + " ".join(f"{std[k[j], j]:.4g} (x={float(x[k[j]]):g})"
                                                            for j in range(3))
    if samples:
        mc = np.asarray(row["mc_std"], dtype=float) * _TEXT_SCALE  # None → NaN
        h = np.asarray(row["mc_ci95"], dtype=float) * _TEXT_SCALE
        if n_nodes == 1:
            line += "  MC " + " ".join(f"{v:.4g}±{e:.2g}" for v, e in zip(mc, h))
        else:
            line += "  MC " + " ".join(f"{mc[k[j], j]:.4g}±{h[k[j], j]:.2g}" for j in range(3))
        line += f"  ok {row['mc_status']['successful']}/{samples}"
        cmp = row["comparison"]
        if not cmp["all_within"]:
            line += "\n    MC outside its interval around the spectral σ; differences: " + "; ".join(cmp["reasons"])
    return line


def _write_csv(path, case, speeds, fd, fd_status, x, n_nodes, sigma, half):
    unit = dict(zip(DOFS, UNITS))
    header = ["U [m/s]", "node", "x [m]", "status_code", *(f"spectral_std_{d} [{unit[d]}]" for d in DOFS)]
    if sigma is not None:
        header += [f"mc_std_{d} [{unit[d]}]" for d in DOFS] + [f"mc_ci95_{d} [{unit[d]}]" for d in DOFS]
    data = []
    xs = np.asarray(x) if n_nodes > 1 else np.zeros(1)
    for i, u in enumerate(speeds):
        std = np.asarray(fd[i].node_std)
        for n in range(n_nodes):
            r = [u, n, xs[n], status_code(fd[i].status), *std[n]]
            if sigma is not None:
                r += [*sigma[i, n], *half[i, n]]
            data.append(r)
    codes = ", ".join(f"{status_code(it)} = {name}" for name, it in RESULTS._name_to_item.items())
    write_table(path, header, np.asarray(data, dtype=float), integer_columns=("node", "status_code"),
                comment=f"jaxaero buffet {case.name}: sigma of y [m], z [m], theta [rad] per speed and node\n"
                        f"status codes: {codes} (unstable rows have NaN sigma)")


def _plot(path, case, speeds, fd, fd_status, x, n_nodes, sigma):
    from ..plotting import plot_sigma_along_span, save_figure

    labels, units = ("y", "z", "θ"), ("m", "m", "deg")  # θ in degrees in figures (rad in JSON and CSV)
    sc = _TEXT_SCALE
    if n_nodes > 1:
        curves = {f"spectral U = {u:g} m/s": np.asarray(fd[i].node_std) * sc for i, u in enumerate(speeds)
                  if fd_status[i] == "successful"}
        if sigma is not None:
            curves.update({f"MC U = {u:g} m/s": sigma[i] * sc for i, u in enumerate(speeds)})
        if not curves:
            raise CLIError("--plot: no stable speed to plot")
        fig = plot_sigma_along_span(np.asarray(x), curves, labels, units, title=f"{case.name}: σ along the span")
    else:
        ok = [i for i in range(len(speeds)) if fd_status[i] == "successful"]
        if not ok:
            raise CLIError("--plot: no stable speed to plot")
        curves = {"spectral (frequency domain)": np.asarray([np.asarray(fd[i].node_std)[0] for i in ok]) * sc}
        xs = np.asarray([speeds[i] for i in ok])
        ref = {"Monte Carlo": (np.asarray(speeds), sigma[:, 0] * sc)} if sigma is not None else None
        fig = plot_sigma_along_span(xs, curves, labels, units, reference=ref, xlabel="mean wind speed U [m/s]",
                                    title=f"{case.name}: σ against U")
    save_figure(fig, path)
