"""``workbench simulate``: trial-to-trial ILC against a plant, saved in a run folder."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .. import defaults
from ..errors import OptionError
from ._common import add_json_flag, print_json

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
        "--design", choices=DESIGNS, default="proposed", help="ILC design (default proposed)"
    )
    p.add_argument(
        "--backend",
        choices=("cvxpy", "casadi"),
        default=defaults.DESIGN_BACKEND,
        help="design backend",
    )
    p.add_argument(
        "--trials", type=int, default=defaults.TRIALS, help="number of trials (default 10)"
    )
    p.add_argument(
        "--plant",
        default=defaults.PLANT,
        help="design | midr:M | pde | fmu:PATH (default pde: not the design model)",
    )
    p.add_argument(
        "--map", default=None, metavar="MAP", help="map file (TOML) of an fmu:PATH plant"
    )
    p.add_argument("--seed", type=int, default=defaults.SEED, help="seed of the noise (default 1)")
    p.add_argument(
        "--noise", type=float, default=defaults.NOISE_STD, help="measurement noise std, K (0.1)"
    )
    p.add_argument("--reference", default=None, help="CSV file of the reference (K per sample)")
    p.add_argument("--u-min", type=float, default=None, help="lower limit of the heat flow, W")
    p.add_argument("--u-max", type=float, default=None, help="upper limit of the heat flow, W")
    p.add_argument(
        "--disturbance-heat-flow",
        type=float,
        default=defaults.DISTURBANCE_HEAT_FLOW,
        help="heat flow of Peltier 3 once on, W (default 10)",
    )
    p.add_argument(
        "--disturbance-from-trial",
        type=int,
        default=defaults.DISTURBANCE_FROM_TRIAL,
        help="first trial with it (default 5)",
    )
    p.add_argument(
        "--disturbance-start",
        type=float,
        default=defaults.DISTURBANCE_START,
        help="time in the trial at which it comes on, s (default 300)",
    )
    p.add_argument(
        "--ambient-rise",
        type=float,
        default=defaults.AMBIENT_RISE,
        help="rise of the ambient temperature over the run, K (default 3)",
    )
    p.add_argument(
        "--threshold",
        type=float,
        default=defaults.RMS_THRESHOLD,
        help="RMS error that counts as converged, K (default 0.1)",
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


def run(args: argparse.Namespace) -> int:
    from ..analysis import design_model
    from ..design import DesignProblem, DesignSettings, solve
    from ..disturbances import DisturbanceSettings
    from ..innerloop import InnerLoop
    from ..plants import make_plant
    from ..reference import default_reference, load_reference
    from ..runstore import new_run_dir
    from ..trials import TrialSettings, run_to_folder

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
    out = Path(args.out) if args.out else None
    if out is not None and (out / "trials.h5").exists():
        raise OptionError("out", "a folder without an earlier run in it", str(out))
    plant = make_plant(args.plant, sample_time=ts, map_path=args.map)
    say = sys.stderr.write
    say("workbench simulate: design model and inner loop ... ")
    loop = InnerLoop.design(design_model())
    say(f"N = {loop.N:.4f}\n")
    say(f"workbench simulate: design {args.design} with {args.backend} ... ")
    problem = DesignProblem.from_loop(loop, DesignSettings(method=args.design))
    result = solve(problem, args.backend)
    if not result.success:
        plant.stop()
        say(f"failed: {result.status}\n")
        return 1
    say(f"H-inf norm {result.hinf:.3f}, max|L| {result.max_abs_L:.2f}\n")
    out = out if out is not None else new_run_dir(defaults.RUNS_DIR, "simulate")
    say(f"workbench simulate: {settings.trials} trials on plant {args.plant} -> {out}\n")
    trial_run = run_to_folder(
        out,
        plant,
        loop,
        problem.qfilter,
        result.learning_filter,
        reference,
        disturbances,
        settings,
        config={"command": "simulate", "design": args.design, "backend": args.backend},
        designs={args.design: result.as_dict()},
        progress=_progress,
    )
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
