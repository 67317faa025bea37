"""``workbench simulate``: trial-to-trial ILC against a plant, saved in a run folder."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .. import defaults, interrupt
from ._common import add_json_flag, add_plant_options, print_json

__all__ = ["register", "run", "JSON_KEYS", "DESIGNS"]

#: The keys of ``--json`` (scripts rely on them).
JSON_KEYS = (
    "rms",
    "rms_measured",
    "max_abs_e",
    "max_abs_u",
    "saturated",
    "trials_to_threshold",
    "run_dir",
)

#: The designs a run can use: (ii) and (iii) of the paper.
DESIGNS = ("hinf-bounded", "proposed")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate",
        help="run ILC trials against a plant (Section V)",
        description="Design L, then run K trials of the ILC law (23)-(25) with the inner loop "
        "of Fig. 2 against a plant, with the disturbances of Section V; every trial is saved "
        "in a run folder (config.json, designs.json, trials.h5, trials.mat).",
    )
    p.add_argument(
        "--design",
        choices=DESIGNS,
        default=defaults.TRIAL_DESIGN,
        help=f"ILC design (default {defaults.TRIAL_DESIGN})",
    )
    p.add_argument(
        "--backend",
        choices=("cvxpy", "casadi"),
        default=defaults.DESIGN_BACKEND,
        help="design backend",
    )
    p.add_argument(
        "--trials",
        type=int,
        default=defaults.TRIALS,
        help=f"number of trials (default {defaults.TRIALS})",
    )
    add_plant_options(p)
    p.add_argument(
        "--map", default=None, metavar="MAP", help="map file (TOML) of an fmu:PATH plant"
    )
    p.add_argument(
        "--noise",
        type=float,
        default=defaults.NOISE_STD,
        help=f"measurement noise std, K (default {defaults.NOISE_STD:g})",
    )
    p.add_argument("--reference", default=None, help="CSV file of the reference (K per sample)")
    p.add_argument("--u-min", type=float, default=None, help="lower limit of the heat flow, W")
    p.add_argument("--u-max", type=float, default=None, help="upper limit of the heat flow, W")
    p.add_argument(
        "--disturbance-heat-flow",
        type=float,
        default=defaults.DISTURBANCE_HEAT_FLOW,
        help=f"heat flow of Peltier {defaults.DISTURBANCE_SEGMENT} once on, W "
        f"(default {defaults.DISTURBANCE_HEAT_FLOW:g})",
    )
    p.add_argument(
        "--disturbance-from-trial",
        type=int,
        default=defaults.DISTURBANCE_FROM_TRIAL,
        help=f"first trial with it (default {defaults.DISTURBANCE_FROM_TRIAL})",
    )
    p.add_argument(
        "--disturbance-start",
        type=float,
        default=defaults.DISTURBANCE_START,
        help=f"time in the trial at which it comes on, s (default {defaults.DISTURBANCE_START:g})",
    )
    p.add_argument(
        "--ambient-rise",
        type=float,
        default=defaults.AMBIENT_RISE,
        help=f"rise of the ambient temperature over the run, K (default {defaults.AMBIENT_RISE:g})",
    )
    p.add_argument(
        "--threshold",
        type=float,
        default=defaults.RMS_THRESHOLD,
        help=f"RMS error that counts as converged, K (default {defaults.RMS_THRESHOLD:g})",
    )
    p.add_argument(
        "--out",
        default=None,
        help=f"run folder (default: a new folder in ./{defaults.RUNS_DIR})",
    )
    add_json_flag(p)
    p.set_defaults(func=run)


def _progress(trial, total: int) -> None:
    sys.stderr.write(
        f"  trial {trial.k:2d}/{total}: RMS {trial.rms:.4f} K "
        f"(measured {trial.rms_measured:.4f} K), max|u| {trial.max_abs_u:.1f} W"
        + (f", {trial.saturated} saturated" if trial.saturated else "")
        + "\n"
    )
    sys.stderr.flush()


def _give_back(store, made: bool, reason: str, status: str = "failed") -> None:
    """End a run that may have produced nothing: a folder this command made and that holds
    no trial is taken back; otherwise the status records the reason."""
    if made and not store.trials_completed:
        store.discard()
    else:
        store.close(status, reason)


def run(args: argparse.Namespace) -> int:
    from ..analysis import design_model
    from ..design import DesignProblem, DesignSettings, solve
    from ..disturbances import DisturbanceSettings
    from ..innerloop import InnerLoop
    from ..plants import make_plant
    from ..reference import default_reference, load_reference
    from ..runstore import RunStore, new_run_dir
    from ..trials import TrialSettings, limit_work, run_bytes, run_to_folder

    settings = TrialSettings(
        trials=args.trials, threshold=args.threshold, u_min=args.u_min, u_max=args.u_max
    )
    disturbances = DisturbanceSettings(
        heat_flow=args.disturbance_heat_flow,
        from_trial=args.disturbance_from_trial,
        start=args.disturbance_start,
        ambient_rise=args.ambient_rise,
        noise_std=args.noise,
        seed=args.seed,
    )
    ts = defaults.SAMPLE_TIME
    reference = (
        default_reference() if args.reference is None else load_reference(args.reference, ts)
    )
    # the plant, then the run folder (owned, probed) before the design, which takes seconds
    limit_work(settings.trials, reference.samples)
    plant = make_plant(args.plant, sample_time=ts, map_path=args.map)
    store = None
    try:
        if args.out is not None:
            made = not Path(args.out).exists()
            store = RunStore(args.out, reserve=run_bytes(settings.trials, reference.samples))
        else:
            made = True
            store = RunStore(
                new_run_dir(defaults.RUNS_DIR, "simulate"),
                reserve=run_bytes(settings.trials, reference.samples),
            )
        out = store.path
        say = sys.stderr.write
        say("workbench simulate: design model and inner loop ... ")
        loop = InnerLoop.design(design_model())
        say(f"N = {loop.N:.4f}\n")
        say(f"workbench simulate: design {args.design} with {args.backend} ... ")
        problem = DesignProblem.from_loop(loop, DesignSettings(method=args.design))
        result = solve(problem, args.backend)
        if not result.success:
            say(f"failed: {result.status}\n")
            _give_back(store, made, f"the design failed: {result.status}")
            return 1
        say(f"H-inf norm {result.hinf:.3f}, max|L| {result.max_abs_L:.2f}\n")
        say(f"workbench simulate: {settings.trials} trials on plant {args.plant} -> {out}\n")
        trial_run = run_to_folder(
            store,
            plant,
            loop,
            problem.qfilter,
            result.learning_filter,
            reference,
            disturbances,
            settings,
            config={
                "command": "simulate",
                "design": args.design,
                "backend": args.backend,
                "seed": args.seed,
            },
            designs={args.design: result.as_dict()},
            progress=_progress,
        )
    except KeyboardInterrupt:
        interrupt.clear()  # in flight; the clean-up below must not raise it again
        if store is not None:
            _give_back(store, made, "interrupted before the first trial", "interrupted")
        raise
    except BaseException as exc:
        if store is not None:
            _give_back(store, made, f"{type(exc).__name__}: {exc}")
        raise
    finally:
        plant.stop()  # idempotent; run_to_folder stops it too
    summary = trial_run.summary()
    doc = {key: summary[key] for key in JSON_KEYS if key in summary}
    doc["run_dir"] = str(trial_run.run_dir)
    if args.json:
        print_json({key: doc[key] for key in JSON_KEYS})
        return 0
    print(
        f"{'trial':>5s} {'RMS e':>9s} {'RMS e_meas':>11s} {'max|e|':>8s} {'max|u|':>8s} {'sat':>5s}"
    )
    for k, row in enumerate(zip(*(doc[key] for key in JSON_KEYS[:5]), strict=True), start=1):
        rms, rms_m, max_e, max_u, sat = row
        print(f"{k:5d} {rms:7.4f} K {rms_m:9.4f} K {max_e:6.3f} K {max_u:6.1f} W {sat:5d}")
    k_thr = doc["trials_to_threshold"]
    print(
        f"RMS < {settings.threshold:g} K "
        + (f"from trial {k_thr}" if k_thr is not None else "not reached")
        + f"; run folder {doc['run_dir']}"
    )
    return 0
