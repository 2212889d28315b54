"""``jaxaero simulate CASE [--model M] [--U U] [--duration S] [--dt S] [--save-every N] [--node I]
[--stability error|warn|off] [--max-record-mb MB] [--out result.csv] [--plot result.png] [--json]``: a
coupled time-domain run of a case.

Optionally writes the result CSV (columns ``t [s], eta_1 … eta_n, y [m], z [m], theta [rad], D [N/m],
L [N/m], M [N·m/m]`` of node 0, or ``--node``) and a figure, and prints a short summary (or one JSON
object with ``--json``; its ``status`` is the :class:`jaxaero._results.RESULTS` name, with
``status_code``).  The summary and the figure cover the DOFs the structure has (a z–θ section: z and θ,
with L and M), each with its mean, σ about the mean and largest |value|; θ in degrees in the text and
the figure, in radians in JSON (``units``) and CSV.  ``--model`` takes any
name of the force-model registry (:func:`jaxaero.forces.registry.names`); per-speed models (CQS, MQS,
MBM, CMBM) are built for the run's mean speed.  A run that did not complete (status diverged,
nonfinite, or out_of_range — e.g. an angle of attack outside a table with ``extrapolation = "error"``)
still writes its outputs up to that point and exits with code 1.

Before anything is compiled every flag is checked (exit code 2 naming the flag): ``--dt`` and
``--duration`` finite and > 0, ``--U`` finite and >= 0, ``--save-every`` an integer >= 1 (one that does
not divide the run shortens it to the last multiple, and says so: never silently longer), ``--node``
a node of the structure, ``--out``/``--plot`` writable (and a figure format matplotlib knows), the
number of steps (≤ :data:`jaxaero.simulate.MAX_STEPS`) and the size of the saved record (at most half
of the available memory, or ``--max-record-mb``).  The step is checked against RK4's stability region
of the system linearised at the initial state (:func:`jaxaero.simulate.step_stability`): a ``--dt``
that would make a physically stable system diverge numerically is refused with the largest stable step
(``--stability warn`` runs anyway, ``off`` skips the check).  A diverged run says what kind of
divergence it is — ``physical`` (the linearised system is unstable: flutter, galloping), ``numerical``
(dt beyond RK4's region) or ``nonlinear`` (linearly stable; amplitude- or time-dependent growth) — in
the summary and as ``divergence`` in JSON, with ``diverged_step``/``diverged_time``; the RMS and maxima
are over the samples before the divergence (``n_valid``; the frozen tail is excluded).
"""

from __future__ import annotations

import json
import math
import sys
import time
import warnings

import jax

from ..forces import registry
from ..io import result_summary, structure_dofs, write_result_csv
from ..plotting import save_result_plot
from ..simulate import MAX_STEPS, STABILITY_POLICIES, check_record_size, check_step_stability, record_bytes
from ._common import (
    EXIT_FAILED,
    CLIError,
    add_set_argument,
    check_nonnegative,
    check_output_path,
    check_plot_path,
    check_positive,
    check_positive_int,
    exit_code,
    finite_or_none,
    load_case_with_overrides,
    runtime_error_message,
)

__all__ = ["add_subparser", "run"]

UNITS = {"y": "m", "z": "m", "theta": "rad"}


def add_subparser(subparsers):
    p = subparsers.add_parser("simulate", help="coupled time-domain run of a case")
    p.add_argument("case", help="embedded case name or path to a case .toml file")
    add_set_argument(p)
    p.add_argument("--model", default=None,
                   help=f"force model, a registered name ({', '.join(registry.names())}; per-speed models are "
                        "built for the run's mean speed; default: the case's)")
    p.add_argument("--U", type=float, default=None, help="mean wind speed in m/s (default: the case's)")
    p.add_argument("--duration", type=float, default=None, help="duration in s (default: the case's)")
    p.add_argument("--dt", type=float, default=None, help="time step in s (default: the case's)")
    p.add_argument("--save-every", type=int, default=None, help="keep every N-th step (default: the case's)")
    p.add_argument("--node", type=int, default=0, help="span node reported in the summary and CSV (default 0)")
    p.add_argument("--out", default=None, help="write the result as CSV to this path")
    p.add_argument("--plot", default=None, help="write a figure to this path (needs matplotlib: jaxaero[plot])")
    p.add_argument("--stability", choices=STABILITY_POLICIES, default="error",
                   help="dt outside RK4's stability region of the linearised system: refuse (error, default), "
                        "warn and run, or skip the check (off)")
    p.add_argument("--max-record-mb", type=float, default=None,
                   help="largest saved record in MB (default: half of the available memory; inf: no limit)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the summary")
    p.set_defaults(func=run)
    return p


def _run_length(case, args):
    """(n_steps, dt, save_every, note): the run's steps from the flags or [simulation]; a save_every that
    does not divide the run shortens it to the last multiple (``note`` says so), never lengthens it."""
    sim = case.simulation
    dt = args.dt if args.dt is not None else (sim.dt if sim else None)
    duration = args.duration if args.duration is not None else (sim.duration if sim else None)
    save_every = args.save_every if args.save_every is not None else (sim.save_every if sim else 1)
    if dt is None or duration is None:
        raise CLIError(f"{case.where} has no [simulation] section: give --dt and --duration")
    dt_flag = "--dt" if args.dt is not None else f"{case.where}: [simulation] dt"
    dur_flag = "--duration" if args.duration is not None else f"{case.where}: [simulation] duration"
    se_flag = "--save-every" if args.save_every is not None else f"{case.where}: [simulation] save_every"
    ratio = float(duration) / float(dt)
    if not math.isfinite(ratio) or ratio > MAX_STEPS:
        raise CLIError(f"{dur_flag} {duration:g} s / {dt_flag} {dt:g} s = {ratio:.3g} steps, more than the "
                       f"{MAX_STEPS} steps of one run: raise the step or shorten the run")
    if ratio < 1 - 1e-9:  # issue #30 item 1: a run shorter than one step is not a run of that duration
        raise CLIError(f"{dur_flag} {duration:g} s: shorter than one step ({dt_flag} {dt:g} s): give a duration "
                       "of at least one step, or a smaller step")
    n = max(1, int(round(ratio)))
    if abs(n * float(dt) - float(duration)) > 1e-9 * max(float(duration), float(dt)):
        rounded = (f"{dur_flag} {duration:g} s is not a whole number of steps of {dt:g} s: running {n} steps "
                   f"({n * float(dt):g} s)")
    else:
        rounded = None
    note = None
    if n % save_every:
        if save_every > n:
            raise CLIError(f"{se_flag} {save_every}: longer than the whole run ({n} steps of {dt:g} s): "
                           f"use at most {n}")
        m = n - n % save_every
        note = (f"{se_flag} {save_every} does not divide the {n} steps of the run: running {m} steps "
                f"({m * dt:g} s instead of {n * dt:g} s)")
        n = m
    if rounded is not None:
        note = rounded if note is None else f"{rounded}; {note}"
    return n, float(dt), int(save_every), note


#: A growth rate whose e-folding time exceeds this many run durations is neutral stability (the system at
#: its stability limit, e.g. at U_cr), not a divergence the run can show.
NEUTRAL_EFOLDINGS = 100.0


def _neutral(rep, duration) -> bool:
    return duration is not None and rep.growth_rate * duration * NEUTRAL_EFOLDINGS < 1.0


def _divergence_text(kind, rep, duration=None):
    if kind == "physical" and _neutral(rep, duration):
        return (f"neutrally stable: the linearised system is at its stability limit (growth rate "
                f"{rep.growth_rate:.3g} 1/s, e-folding time {1 / rep.growth_rate:.3g} s, more than "
                f"{NEUTRAL_EFOLDINGS:g} times the {duration:g} s run; e.g. U at U_cr)")
    if kind == "physical":
        return (f"physical: the linearised system is unstable (growth rate {rep.growth_rate:.4g} 1/s, "
                f"e-folding time {1 / rep.growth_rate:.4g} s)")
    if kind == "numerical":
        return (f"numerical: dt = {rep.dt:g} s is beyond RK4's stability limit {rep.dt_limit:.4g} s of the "
                "linearised system")
    return ("nonlinear: the linearised system is stable at the initial state and dt is inside RK4's region; "
            "the growth is amplitude- or time-dependent")


def run(args) -> int:
    U_flag = check_nonnegative("--U", args.U, "m/s")
    check_positive("--duration", args.duration, "s")
    check_positive("--dt", args.dt, "s")
    check_positive_int("--save-every", args.save_every)
    if args.node < 0:
        raise CLIError(f"--node {args.node}: must be >= 0")
    max_bytes = None
    if args.max_record_mb is not None:
        if not args.max_record_mb > 0:  # NaN, 0 and negatives; inf disables the guard
            raise CLIError(f"--max-record-mb {args.max_record_mb!r}: must be > 0 (MB; inf: no limit)")
        max_bytes = args.max_record_mb * 1e6
    check_output_path("--out", args.out)
    check_plot_path("--plot", args.plot)
    case = load_case_with_overrides(args)
    st = case.structure
    if not args.node < st.n_nodes:
        raise CLIError(f"--node {args.node}: the structure has nodes 0 … {st.n_nodes - 1}")
    model_name = (args.model or case.model_name).upper()
    U = U_flag if U_flag is not None else case.U
    if U is None:
        raise CLIError(f"case {case.name!r} has no [wind] section: give --U")
    n_steps, dt, save_every, note = _run_length(case, args)
    if note:
        print(f"jaxaero simulate: note: {note}", file=sys.stderr)
    try:
        check_record_size(record_bytes(st, n_steps, save_every), max_bytes,
                          what=f"the saved record ({n_steps // save_every} samples of {st.n_modes} modes and "
                               f"{st.n_nodes} node(s))",
                          hint="; raise --save-every, shorten --duration, raise --max-record-mb, or use "
                               "`jaxaero buffet` (streaming ensemble statistics, memory independent of the length)")
    except ValueError as e:
        raise CLIError(str(e)) from None
    model = case.force_model(model_name, U=U)
    wind = case.wind(U)
    sim = case.simulation
    eta0 = None if sim is None or sim.initial_eta is None else jax.numpy.asarray(sim.initial_eta)
    try:
        with warnings.catch_warnings(record=True) as caught:  # --stability warn: print, do not raise
            warnings.simplefilter("always", RuntimeWarning)
            rep = check_step_stability(st, model, wind, dt, eta0, policy=args.stability)
        for w in caught:
            print(f"jaxaero simulate: warning: {w.message} (running anyway: --stability warn)", file=sys.stderr)
    except ValueError as e:
        raise CLIError(f"--dt {dt:g}: {e}".replace(" (or stability='warn'/'off')", "") +
                       " (or --stability warn to run anyway)") from None
    if rep is not None and not rep.physically_stable:
        if _neutral(rep, n_steps * dt):
            print(f"jaxaero simulate: note: {_divergence_text('physical', rep, n_steps * dt)} at U = {U:g} m/s: "
                  "oscillations neither grow nor decay measurably in this run", file=sys.stderr)
        else:
            print(f"jaxaero simulate: note: {_divergence_text('physical', rep)} at U = {U:g} m/s: a divergence of "
                  "this run is physical", file=sys.stderr)
    t0 = time.perf_counter()
    try:
        result = case.run(model=model, U=U, duration=n_steps * dt, dt=dt, save_every=save_every,
                          stability="off", max_record_bytes=math.inf)
        jax.block_until_ready(result.q)
    except ValueError:
        raise
    except Exception as e:  # run-time checks inside jit (eqx.error_if): the run stopped (exit code 1)
        lines = str(e).strip().splitlines()
        msg = runtime_error_message(e) or (lines[0].strip() if lines else type(e).__name__)
        print(f"jaxaero simulate: run stopped: {msg}", file=sys.stderr)
        return EXIT_FAILED
    wall = time.perf_counter() - t0
    summary = result_summary(result, node=args.node)
    dofs = structure_dofs(st)  # only the DOFs the structure has (a z–θ section: no y row, no D panel)
    ok = summary["status"] == "successful"  # on the host (no XLA program for the comparison)
    div_step = summary["diverged_step"]
    div_time = div_step * dt if div_step >= 0 else None
    divergence = None
    if summary["status"] == "diverged" and rep is not None:
        divergence = rep.divergence or "nonlinear"
    shown = summary["status"] if ok else f"{summary['status']} ({summary['status_message']})"
    if divergence is not None:
        shown += f" — {_divergence_text(divergence, rep)}"
    partial = summary["n_valid"] < summary["n_saved"]
    if args.out:
        comment = (f"jaxaero simulate {case.name}: model {model_name}, U = {U} m/s, dt = {dt} s, "
                   f"status {summary['status']}, diverged_step {div_step}")
        if partial:
            comment += (f" (t = {div_time:g} s; the {summary['n_saved'] - summary['n_valid']} samples after row "
                        f"{summary['n_valid']} repeat the frozen state)")
        try:
            write_result_csv(args.out, result, comment=comment, node=args.node)
        except OSError as e:
            raise CLIError(f"--out {args.out}: {e}") from None
    if args.plot:
        try:
            save_result_plot(result, args.plot, title=f"{case.name}: {model_name}, U = {U:g} m/s", node=args.node,
                             dofs=dofs)
        except (OSError, ValueError) as e:
            raise CLIError(f"--plot {args.plot}: {e}") from None
    if args.json:
        out = {
            "case": case.name,
            "model": model_name,
            "U": float(U),
            "status": summary["status"],
            "status_code": summary["status_code"],
            "diverged_step": div_step,
            "diverged_time": div_time,
            "divergence": divergence,
            "dofs": list(dofs),
            "rms": {k: summary["rms"][k] for k in dofs},
            "mean": {k: summary["mean"][k] for k in dofs},
            "std": {k: summary["std"][k] for k in dofs},
            "max": {k: summary["max"][k] for k in dofs},
            "units": {k: UNITS[k] for k in dofs},
            "node": args.node,
            "n_steps": n_steps,
            "dt": dt,
            "duration": n_steps * dt,
            "save_every": save_every,
            "n_saved": summary["n_saved"],
            "n_valid": summary["n_valid"],
            "stability": None if rep is None else {
                "max_abs_lambda_dt": rep.max_abs_lambda_dt, "dt_limit": rep.dt_limit,
                "growth_rate": rep.growth_rate, "physically_stable": rep.physically_stable,
                "numerically_stable": rep.numerically_stable},
            "notes": [note] if note else [],
            "wall_time_s": wall,
            "csv": args.out,
            "plot": args.plot,
        }
        print(json.dumps(finite_or_none(out)))
    else:
        print(f"case {case.name}: model {model_name}, U = {U:g} m/s, {n_steps} steps of {dt:g} s")
        print(f"status: {shown}")
        if partial:
            print(f"  statistics over the {summary['n_valid']} samples before the divergence at t = {div_time:g} s "
                  "(the frozen tail is excluded)")
        for k in dofs:  # θ in degrees in the text (rad in JSON and CSV)
            c, u = (180.0 / math.pi, "deg") if k == "theta" else (1.0, UNITS[k])
            print(f"  {k:<5}  mean {c * summary['mean'][k]:.6g} {u:<3}  σ {c * summary['std'][k]:.6g} {u:<3}  "
                  f"max |.| {c * summary['max'][k]:.6g} {u}")
        print(f"wall time: {wall:.2f} s")
        if args.out:
            print(f"wrote {args.out}")
        if args.plot:
            print(f"wrote {args.plot}")
    if not ok:
        print(f"jaxaero simulate: run stopped early: {shown}", file=sys.stderr)
    return exit_code(summary["status"])  # 0 successful; 1 diverged, nonfinite, out_of_range
