"""``workbench mimo``: the 4x4 problem: model, design (SDP or NLP) and trials of all segments."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ..core import defaults
from ..core.errors import OptionError
from ._common import add_json_flag, add_plant_options, output_folder, print_json
from ._trials import (
    add_backend_option,
    add_out_options,
    add_signal_options,
    add_trials_option,
    disturbance_settings,
    refuse_run_options,
)

__all__ = ["register", "run_model", "run_design", "run_simulate"]


def _add_model_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--order", type=int, default=defaults.ORDER, help="Bernstein order M")


def _add_design_options(p: argparse.ArgumentParser) -> None:
    from ..design import METHODS

    p.add_argument("--method", choices=METHODS, default="proposed", help="design (i), (ii), (iii)")
    add_backend_option(p, "cvxpy (SDP, Clarabel or SCS) or casadi (NLP, IPOPT)")
    p.add_argument("--solver", default=None, help="CLARABEL or SCS (cvxpy), ipopt (casadi)")
    for flag, kind, default, text in (
        ("--g", float, defaults.MIMO_DESIGN_G, "bound on the largest singular value of L"),
        ("--omega-r", float, defaults.DESIGN_OMEGA_R, "frequency of the convergence term, "
         "rad/sample in [0, pi]"),
        ("--taps", int, defaults.LEARNING_TAPS, "forward taps q^1..q^s of every entry of L"),
        ("--lag-taps", int, 0, "taps q^0, q^-1, ... of every entry of L (0: as (27))"),
        ("--grid", int, defaults.DESIGN_GRID, "design grid frequencies in [0, pi]"),
        ("--frequencies", int, defaults.CERTIFY_FREQUENCIES, "dense certification grid "
         "(working set)"),
        ("--q-order", int, defaults.QFILTER_ORDER, "order of the Butterworth Q-filter"),
        ("--cutoff-hz", float, defaults.QFILTER_CUTOFF_HZ, "cutoff of the Q-filter, Hz"),
        ("--gamma-max", float, defaults.DESIGN_GAMMA_MAX, "upper bound on gamma"),
    ):  # fmt: skip
        p.add_argument(flag, type=kind, default=default, help=f"{text} (default {default:g})")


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
        description="Model -> 4x4 inner loop -> L certified on a dense grid by a working set "
        "-> the decentralised baseline on the coupled plant. Exit 1 when the solver fails.",
    )
    _add_model_options(d)
    _add_design_options(d)
    d.add_argument("--no-baseline", action="store_true", help="skip the decentralised design")
    d.add_argument(
        "--figures",
        metavar="DIR",
        default=None,
        type=output_folder,
        help="write the coupled and per-channel figures into DIR",
    )
    add_json_flag(d)
    d.set_defaults(func=run_design)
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
    from ..core.errors import check_int
    from ..mimo import MimoDesignSettings

    check_int("order", args.order, 1, defaults.MAX_ORDER)  # before the design: its own refusal
    check_int("frequencies", args.frequencies, 2)
    _check_solver(args)

    return MimoDesignSettings(
        method=args.method,
        g=args.g,
        omega_r=args.omega_r,
        taps=args.taps,
        lag_taps=args.lag_taps,
        grid=args.grid,
        q_order=args.q_order,
        cutoff_hz=args.cutoff_hz,
        gamma_max=args.gamma_max,
    )


def _check_solver(args: argparse.Namespace) -> None:
    """``--solver``, refused before the design (seconds to minutes) if its backend has none
    of that name (an empty name included: the default is had by leaving it out)."""
    if args.solver is None:
        return
    from ..design.solvers import choose_solver
    from ..mimo.backends import SDP_SOLVERS

    available = list(SDP_SOLVERS) if args.backend == "cvxpy" else ["ipopt"]
    choose_solver(args.solver, "", available)  # no default: the name given must be one


def _orders(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    try:
        a, b = int(lo), int(hi or lo)
    except ValueError:
        raise OptionError("orders", "a range like 1-12", text) from None
    if not 1 <= a <= b <= defaults.MAX_ORDER:
        raise OptionError("orders", f"a range within 1-{defaults.MAX_ORDER}", text)
    return list(range(a, b + 1))


def run_model(args: argparse.Namespace) -> int:
    from ..mimo import mimo_model

    orders = [args.order] if args.orders is None else _orders(args.orders)
    rows = [mimo_model(order=M).summary() for M in orders]
    if args.json:
        print_json(rows if args.orders else rows[0])
        return 0
    print(" M  full  minimal  zeros  RHP zeros (1/s)")
    for r in rows:
        rhp = ", ".join(f"{z.real:.4g}" for z in r["rhp_zeros"]) or "none"
        print(
            f"{r['order']:2d}  {r['full_states']:4d}  {r['minimal_states']:7d}  "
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


def run_design(args: argparse.Namespace) -> int:
    design = _design(args, _settings(args), baseline=not args.no_baseline)
    out: dict[str, Any] = design.as_dict()
    if args.figures is not None:
        from ..mimo.report import design_figures

        out["figures"] = {k: str(v) for k, v in design_figures(design, Path(args.figures)).items()}
    ver = design.result.verification
    passed = ver is not None and ver.passed
    if args.json:
        print_json(out)
        return 0 if passed else 1
    r, c = design.result, design.certificate
    if not passed:
        reason = "not verified" if ver is None else ver.reason
        print(f"MIMO design {r.method} with {r.backend}/{r.solver}: {r.status}")
        print(f"not verified: the solver reports {r.status!r}; {reason}")
        return 1
    print(
        f"MIMO design {r.method} with {r.backend}/{r.solver}: {r.status}, "
        f"{design.problem.m} channels, powers {r.powers[0]}..{r.powers[-1]}"
    )
    print(
        f"  largest singular value of Q(I - P L): {r.hinf:.6f} on the grid of {r.grid}, "
        f"{c.hinf:.6f} on the dense grid of {c.frequencies} (working set {c.working_set})"
    )
    print(
        f"  largest singular value of L = {c.max_abs_L:.4f}; "
        f"spectral radius {c.spectral_radius:.6f}"
    )
    bound = "n/a" if c.lower_bound is None else f"{c.lower_bound:.8f}"
    print(f"  objective {r.objective:.8f}, dual bound {bound}, {c.seconds:.2f} s")
    if design.baseline is not None:
        b = design.baseline
        print(
            "  decentralised (one SISO design per channel): per channel "
            + ", ".join(f"{h:.4f}" for h in b.hinf_channels)
        )
        print(
            f"    on the coupled plant: largest singular value {b.hinf:.6f}, "
            f"spectral radius {b.spectral_radius:.6f}"
        )
    for name, path in out.get("figures", {}).items():
        print(f"  figure {name}: {path}")
    return 0


def run_simulate(args: argparse.Namespace) -> int:
    """``workbench mimo simulate``: take the run folder, design, run the trials, figures."""
    if args.resume is not None:
        return _resume(args)
    from ..mimo import MimoTrialSettings, default_mimo_reference, load_mimo_reference
    from ..mimo.report import design_figures
    from ..mimo.trials import check_plant_spec
    from ..plants import make_plant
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
        guard.started = True  # from here run_mimo_trials records how the run ended
        from ..mimo import run_mimo_trials

        run = run_mimo_trials(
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

    from ..control.qfilter import QFilter
    from ..mimo import (
        FirMatrix,
        MimoInnerLoop,
        MimoReference,
        MimoTrialSettings,
        default_mimo_reference,
        load_mimo_reference,
        mimo_model,
        run_mimo_trials,
    )
    from ..mimo.trials import check_plant_spec
    from ..plants import make_plant
    from ..runfolder import load_run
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
    check_plant_spec(spec)
    model = mimo_model(
        order=int(model_cfg["order"]),
        input_segments=tuple(model_cfg["input_segments"]),
        output_segments=tuple(model_cfg["output_segments"]),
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
        run = run_mimo_trials(
            plant,
            loop,
            QFilter(order=int(q_cfg["order"]), cutoff_hz=float(q_cfg["cutoff_hz"])),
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
    from ..mimo.report import trial_figures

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
