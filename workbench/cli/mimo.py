"""``workbench mimo``: the 4x4 problem: model, design (SDP or NLP) and trials of all segments."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..api.tools import mimo_model
from ..core import defaults
from ..core.errors import OptionError
from ._common import add_json_flag, add_plant_options, output_folder, print_json
from ._robust import add_robust_options
from ._trials import (
    add_out_options,
    add_signal_options,
    add_trials_option,
    disturbance_settings,
    refuse_run_options,
    stored_qfilter,
)

__all__ = ["register", "run_model", "run_simulate"]


def _add_model_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--order", type=int, default=defaults.ORDER, help="Bernstein order M")


def _add_design_options(p: argparse.ArgumentParser) -> None:
    from .design import add_design_options

    add_design_options(p, mimo=True, baseline=False)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "mimo",
        help="MIMO ILC of all four segments: model, design (SDP/NLP), trials",
        description="The 4-input 4-output problem: every heater in, every midpoint out.",
    )
    msub = p.add_subparsers(dest="mimo_command", metavar="STEP")
    msub.required = True
    m = msub.add_parser("model", help="4x4 MIDR(M) model: states, transmission zeros, ZOH")
    m.add_argument(
        "--orders", default=None, help="a range of M for a table (e.g. 1-12); default: --order only"
    )
    _add_model_options(m)
    add_json_flag(m)
    m.set_defaults(func=run_model)
    d = msub.add_parser(
        "design",
        help="design the 4x4 L by (38) with the largest singular value",
        description="workbench design --inputs 1,2,3,4 --outputs 1,2,3,4 with a dense "
        "certification by default: model -> 4x4 inner loop -> L certified on a dense grid by "
        "a working set -> the decentralised baseline on the coupled plant. Exit 1 when the "
        "result does not pass the success rule.",
    )
    from .design import _add_output_options, add_design_options
    from .design import run as run_design

    _add_model_options(d)
    add_design_options(d, mimo=True, robust=True)
    d.add_argument(
        "--figures",
        metavar="DIR",
        default=None,
        type=output_folder,
        help="write the coupled and per-channel figures into DIR",
    )
    _add_output_options(d)
    add_robust_options(d)
    every = ",".join(str(j) for j in range(1, defaults.SEGMENTS + 1))  # all four
    d.set_defaults(func=run_design, inputs=every, outputs=every)
    s = msub.add_parser(
        "simulate",
        help="MIMO ILC trials on pde or midr:M, saved in a run folder",
        description="Takes the run folder, designs as 'mimo design', then runs K trials of "
        "all four channels with noise on every sensor, ambient drift and limits on every "
        "heater; the figures go into RUN_DIR/figures. --resume continues an interrupted run.",
    )
    _add_model_options(s)
    _add_design_options(s)
    add_plant_options(s, ("pde", "midr", "fmu"))  # every heater and sensor
    add_trials_option(s)
    add_signal_options(
        s,
        reference="CSV file of the references: 4 columns (K), or time (s) and 4 columns "
        "(default: segments 1 and 2 heated and 3 and 4 at ambient, then the reverse)",
        u_min=defaults.MIMO_HEAT_FLOW_MIN,
        u_max=defaults.MIMO_HEAT_FLOW_MAX,
        heaters="every heater",
        heat_flow=0.0,
    )
    add_out_options(
        s,
        "continue an interrupted MIMO run from its last complete trial (its settings and "
        "L come from the folder; no design)",
    )
    add_json_flag(s)
    s.set_defaults(
        func=run_simulate,
        _run_defaults={
            a.dest: a.default for a in s._actions if a.dest not in ("help", "json", "resume", "out")
        },
    )


def _settings(args: argparse.Namespace):  # noqa: ANN202
    """The design options, checked (with ``--frequencies``) before any work."""
    from .design import settings_from_args

    return settings_from_args(args, defaults.SEGMENTS)


def run_model(args: argparse.Namespace) -> int:
    result = mimo_model(order=args.order, orders=args.orders)
    rows = result.rows
    if args.json:
        doc = result.to_dict()
        print_json(doc["rows"] if args.orders else doc)
        return 0
    print(" M  full  minimal  zeros  RHP zeros (1/s)")
    for r in rows:
        rhp = ", ".join(f"{z.real:.4g}" for z in r["rhp_zeros"]) or "none"
        print(
            f"{r['order']:2d}  {r['states']:4d}  {r['minimal_states']:7d}  "
            f"{len(r['zeros']):5d}  {rhp}"
        )
    if args.orders is None:
        print("transmission zeros: " + ", ".join(f"{z.real:.4g}" for z in rows[0]["zeros"]))
    return 0


def _design(args: argparse.Namespace, settings, baseline: bool):  # noqa: ANN001, ANN202
    """The design of ``mimo design`` and ``mimo simulate``; an interrupt stays one."""
    from ..core import interrupt
    from ..core.errors import RunFailure
    from ..mimo import design_mimo

    try:
        return design_mimo(
            settings,
            order=args.order,
            backend=args.backend,
            solver=args.solver,
            frequencies=args.frequencies,
            baseline=baseline,
        )
    except RunFailure:
        interrupt.check()  # a solver that swallowed Ctrl-C or SIGTERM: exit 130 or 143
        raise


def run_simulate(args: argparse.Namespace) -> int:
    """``workbench mimo simulate``: take the run folder, design, run the trials, figures."""
    if args.resume is not None:
        return _resume(args)
    from ..mimo import (
        MimoTrialSettings,
        check_plant_spec,
        default_mimo_reference,
        load_mimo_reference,
    )
    from ..plants import make_plant
    from ..report.channels import design_figures
    from ..runfolder import RunStore, new_run_dir
    from ._trials import FolderGuard

    check_plant_spec(args.plant)
    settings = _settings(args)
    trial_settings = MimoTrialSettings(
        trials=args.trials, threshold=args.threshold, u_min=args.u_min, u_max=args.u_max
    )
    dist = disturbance_settings(args)
    reference = (
        default_mimo_reference() if args.reference is None else load_mimo_reference(args.reference)
    )
    plant = make_plant(args.plant)  # a bad plant is refused before the design
    made = args.out is None or not Path(args.out).exists()
    guard = FolderGuard(made)
    try:  # the run folder is this run's before the design (one owner, as for simulate)
        out = new_run_dir(defaults.RUNS_DIR, "mimo") if args.out is None else args.out
        store = guard.store = RunStore(out)
        if not args.json:
            sys.stderr.write(f"workbench mimo simulate: design with {args.backend} ...\n")
        design = _design(args, settings, baseline=True)
        files = design_figures(design, store.path / "figures")  # kept if the run is cut short
        guard.started = True  # from here run_trials records how the run ended
        from ..runner.trials import run_trials

        run = run_trials(
            plant,
            design.loop,
            design.problem.qfilter,
            design.learning_filter,
            reference,
            dist,
            trial_settings,
            out=store,
            config={
                "command": "mimo simulate",
                "design": settings.method,
                "backend": args.backend,
                "seed": args.seed,
            },
            designs={"mimo": design.as_dict()},
            progress=_tick(args),
        )
    except BaseException as exc:
        guard.failed(exc)
        raise
    finally:
        plant.stop()
    return _report(args, run, reference, dist, files, design.loop.model, design.as_dict())


def _tick(args: argparse.Namespace):  # noqa: ANN202
    def tick(trial, total) -> None:  # noqa: ANN001
        if not args.json:
            rms = ", ".join(f"{v:.4f}" for v in trial.metrics["rms"])
            sys.stderr.write(f"trial {trial.k}/{total}: RMS per channel {rms} K\n")

    return tick


def _resume(args: argparse.Namespace) -> int:
    """Continue the MIMO run in ``args.resume`` with the settings and L of its folder."""
    import json

    import numpy as np

    from ..mimo import (
        FirMatrix,
        MimoInnerLoop,
        MimoReference,
        MimoTrialSettings,
        check_plant_spec,
        default_mimo_reference,
        load_mimo_reference,
        mimo_model,
    )
    from ..plants import make_plant
    from ..runfolder import load_run
    from ..runner.trials import run_trials
    from ..signals.disturbances import DisturbanceSettings

    refuse_run_options(args)
    folder = Path(args.resume)
    try:
        cfg = json.loads((folder / "config.json").read_text())
        kind, spec, model_cfg = cfg["kind"], cfg["plant"], cfg["model"]
        trials_cfg, dist_cfg = dict(cfg["trials"]), dict(cfg["disturbances"])
        ref_cfg, q_cfg, l_cfg = cfg["reference"], cfg["qfilter"], cfg["learning_filter"]
        ts = float(cfg["sample_time"])
    except (OSError, ValueError, KeyError, TypeError):
        raise OptionError(
            "resume", "a MIMO run folder with a readable config.json", str(folder)
        ) from None
    if kind != "mimo":
        raise OptionError("resume", "a run folder of workbench mimo simulate", str(folder))
    for key in ("interlocks", "cooldown"):  # the safety settings of today (not defining a run)
        trials_cfg.pop(key, None)
    check_plant_spec(spec)
    model = mimo_model(
        order=int(model_cfg["order"]),
        inputs=tuple(model_cfg["input_segments"]),
        outputs=tuple(model_cfg["output_segments"]),
        sample_time=ts,
    )
    loop = MimoInnerLoop.design(model)
    m = loop.m
    stored = load_run(folder)
    if stored.trials:
        first = stored.trials[0]
        values = np.column_stack([first[f"reference_{j}"] for j in range(1, m + 1)])
        reference = MimoReference(values, ts, ref_cfg["source"])
    elif ref_cfg["source"] == "default":
        reference = default_mimo_reference(int(ref_cfg["samples"]), ts, m)
    else:
        reference = load_mimo_reference(ref_cfg["source"], m, ts)
    dist = DisturbanceSettings(**dist_cfg)
    plant = make_plant(spec)
    if not args.json:
        sys.stderr.write(
            f"workbench mimo simulate: resuming {folder} after "
            f"{len(stored.trial_numbers)} complete trials\n"
        )
    try:
        run = run_trials(
            plant,
            loop,
            stored_qfilter(q_cfg),
            FirMatrix(np.asarray(l_cfg["taps"], float), tuple(l_cfg["powers"])),
            reference,
            dist,
            MimoTrialSettings(**trials_cfg),
            config=cfg,
            resume=folder,
            progress=_tick(args),
        )
    finally:
        plant.stop()
    figures = {p.stem.removeprefix("mimo_"): p for p in (folder / "figures").glob("mimo_*.png")}
    return _report(args, run, reference, dist, figures, model, stored.designs.get("mimo"))


def _report(args, run, reference, dist, files, model, design) -> int:  # noqa: ANN001
    """Figures of the trials, then the table of RMS per trial and channel (or ``--json``)."""
    from ..report.channels import trial_figures

    folder = Path(run.run_dir) / "figures"
    files = {**files, **trial_figures(run, reference, model, folder, dist.segment)}
    rms = run.metric("rms")
    summary = {
        "run_dir": str(run.run_dir),
        **run.summary(),
        "figures": {k: str(v) for k, v in files.items()},
        "design": design,
    }
    if args.json:
        print_json(summary)
        return 0
    print(f"run folder: {run.run_dir}")
    print("trial  " + "  ".join(f"RMS_{j + 1} (K)" for j in range(rms.shape[1])))
    for k, row in enumerate(rms, start=1):
        print(f"{k:5d}  " + "  ".join(f"{v:10.4f}" for v in row))
    ratio = rms[-1] / rms[0]
    print("RMS(last)/RMS(first) per channel: " + ", ".join(f"{v:.3f}" for v in ratio))
    for name, path in files.items():
        print(f"  figure {name}: {path}")
    return 0
