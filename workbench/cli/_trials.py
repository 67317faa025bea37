"""What ``workbench simulate`` and ``workbench run`` share: options, run, resume, output.

Both commands design L, then run K trials of the ILC law into a run folder,
with the same options, run folder and ``--json`` contract. ``simulate`` takes
simulated plants only; ``run`` takes every plant, a rig (``--plant rig:NAME
--rig CONFIG.toml``) or a simulated one, optionally paced in scaled real time
(``--time-scale``: a dry run), and cools a rig down between trials.
"""

from __future__ import annotations

import argparse
from typing import Any

from ..api.engine import (
    FolderGuard,
    RigClosing,
    connection_overrides,
    disturbance_settings,
    refuse_run_options,
    stored_qfilter,
)
from ..api.trials import JSON_KEYS, RUN_OPTIONS, trials_result
from ..core import defaults
from ._common import SIMULATED, add_json_flag, add_plant_options, output_folder, print_json

__all__ = [
    "JSON_KEYS",
    "DESIGNS",
    "add_trial_options",
    "add_connection_options",
    "connection_overrides",
    "execute",
    "RigClosing",
    "FolderGuard",
    "disturbance_settings",
    "refuse_run_options",
    "stored_qfilter",
]

#: The designs a run can use: (ii) and (iii) of the paper.
DESIGNS = ("hinf-bounded", "proposed")

#: Options that define a run: with ``--resume`` they come from the run folder.
_RUN_OPTIONS = RUN_OPTIONS


def _float(text: str) -> float:
    """A number; ``inf`` allowed (an infinite limit has to be asked for by name)."""
    return float(text)


def add_channel_design_options(p: argparse.ArgumentParser) -> None:
    """``--inputs``/``--outputs`` (the channel set) and the size of the design of L."""
    from ._common import add_channel_options

    add_channel_options(p)
    p.add_argument(
        "--taps",
        type=int,
        default=None,
        metavar="S",
        help=f"taps of L (of every entry for several channels; default {defaults.LEARNING_TAPS})",
    )
    p.add_argument(
        "--grid",
        type=int,
        default=None,
        metavar="K",
        help=f"frequencies of the design grid (default {defaults.DESIGN_GRID})",
    )
    p.add_argument(
        "--q-padding",
        choices=defaults.QFILTER_PADDINGS,
        default=defaults.QFILTER_PADDING,
        help="end handling of the zero-phase Q-filter on a trial (default odd, as MATLAB's "
        "filtfilt: the learned input's first sample then has a mode that does not decay, "
        "rho 1 - 2e-7, and drifts under a lasting disturbance; gust: rho 0.956)",
    )


def add_trial_options(p: argparse.ArgumentParser, *, rig: bool) -> None:
    """The options of a run of trials (``rig``: those of ``workbench run`` too)."""
    p.add_argument(
        "--design",
        choices=DESIGNS,
        default=defaults.TRIAL_DESIGN,
        help=f"ILC design (default {defaults.TRIAL_DESIGN})",
    )
    add_backend_option(p, "design backend")
    add_trials_option(p)
    add_plant_options(p, (*SIMULATED, "rig") if rig else SIMULATED)
    add_channel_design_options(p)
    p.add_argument(
        "--map", default=None, metavar="MAP", help="map file (TOML) of an fmu:PATH plant"
    )
    p.add_argument(
        "--fmu-isolation",
        choices=("auto", "process", "in-process"),
        default=defaults.FMU_ISOLATION,
        help="where an fmu:PATH plant's native code runs: auto (the workbench's own FMUs "
        "in process, any other in a child process that a crash or hang cannot take the "
        f"run down with), process or in-process (default {defaults.FMU_ISOLATION})",
    )
    add_signal_options(p)
    p.add_argument(
        "--law",
        default="paper",
        metavar="NAME",
        help="learning law: paper (Q(v + L e), L by (38)), p-type, inverse-model, norm-optimal, "
        "gradient, constrained, data-driven (see workbench.laws and the README; default paper)",
    )
    p.add_argument(
        "--law-param",
        action="append",
        default=None,
        metavar="KEY=VALUE",
        help="a parameter of the law (repeatable), e.g. weight_change=0.1; force=1 runs a law "
        "whose convergence check fails for the model (with a warning)",
    )
    add_out_options(
        p,
        "continue an interrupted run from its last complete trial (its settings come "
        "from the folder; interlock, cool-down and connection options from the command line)",
    )
    g = p.add_argument_group("interlocks (checked on every sample; see README)")
    g.add_argument(
        "--max-heat-flow",
        type=_float,
        default=defaults.HEAT_FLOW_LIMIT,
        metavar="W",
        help=f"plausible |heat flow| of every Peltier element; a command beyond it stops the "
        f"run (default {defaults.HEAT_FLOW_LIMIT:g} W; inf: no limit)",
    )
    g.add_argument(
        "--max-temperature",
        type=_float,
        default=defaults.INTERLOCK_MAX_TEMPERATURE,
        metavar="K",
        help=f"highest temperature of any sensor above the initial ambient "
        f"(default {defaults.INTERLOCK_MAX_TEMPERATURE:g} K)",
    )
    g.add_argument(
        "--max-rate",
        type=_float,
        default=defaults.INTERLOCK_MAX_RATE,
        metavar="K/S",
        help=f"highest rate of rise of any sensor over {defaults.INTERLOCK_RATE_WINDOW:g} s "
        f"(default {defaults.INTERLOCK_MAX_RATE:g} K/s)",
    )
    g.add_argument(
        "--max-missed",
        type=int,
        default=defaults.INTERLOCK_MAX_MISSED,
        metavar="N",
        help=f"missed deadlines in a row that stop a real-time run "
        f"(default {defaults.INTERLOCK_MAX_MISSED})",
    )
    p.add_argument(
        "--progress-interval",
        type=float,
        default=defaults.PROGRESS_INTERVAL,
        metavar="S",
        help=f"shortest time between progress lines, s (default {defaults.PROGRESS_INTERVAL:g})",
    )
    if rig:
        r = p.add_argument_group("real-time plants (a rig, an emulator, a dry run)")
        r.add_argument(
            "--rig",
            default=None,
            metavar="CONFIG",
            help="rig configuration (TOML) of rig:NAME: a file, or the name of one in models/ "
            "(rig_modbus)",
        )
        add_connection_options(r)
        r.add_argument(
            "--time-scale",
            type=float,
            default=None,
            metavar="X",
            help="plant seconds per wall second: for a rig emulator running X times faster; "
            "for a simulated plant, a dry run paced in real time",
        )
        r.add_argument(
            "--cooldown",
            choices=("settle", "pause", "none"),
            default=defaults.COOLDOWN,
            help=f"between trials on a rig: wait until every sensor is back at ambient, a "
            f"fixed pause, or nothing (default {defaults.COOLDOWN})",
        )
        r.add_argument(
            "--cooldown-tolerance",
            type=float,
            default=defaults.COOLDOWN_TOLERANCE,
            metavar="K",
            help=f"|sensor - ambient| that counts as back at ambient "
            f"(default {defaults.COOLDOWN_TOLERANCE:g})",
        )
        r.add_argument(
            "--cooldown-hold",
            type=float,
            default=defaults.COOLDOWN_HOLD,
            metavar="S",
            help=f"time every sensor must stay within it (default {defaults.COOLDOWN_HOLD:g})",
        )
        r.add_argument(
            "--cooldown-timeout",
            type=float,
            default=defaults.COOLDOWN_TIMEOUT,
            metavar="S",
            help=f"longest cool-down before the run stops (default {defaults.COOLDOWN_TIMEOUT:g})",
        )
        r.add_argument(
            "--cooldown-average",
            type=float,
            default=defaults.COOLDOWN_AVERAGE,
            metavar="S",
            help=f"window of the moving average of each sensor's deviation from the ambient "
            f"while settling; 0 for the raw readings (default {defaults.COOLDOWN_AVERAGE:g})",
        )
        r.add_argument(
            "--cooldown-pause",
            type=float,
            default=defaults.COOLDOWN_PAUSE,
            metavar="S",
            help=f"length of --cooldown pause (default {defaults.COOLDOWN_PAUSE:g})",
        )
        r.add_argument(
            "--monitor",
            action="store_true",
            help="watch the run in a browser: starts workbench monitor for its folder in a "
            "process of its own and prints the URL",
        )
    add_json_flag(p)
    p.set_defaults(_run_defaults={name: p.get_default(name) for name in _RUN_OPTIONS})


def add_connection_options(p: Any) -> None:
    """``--host`` and ``--port``: where the rig is, over its configuration's
    ``[connection]`` (``workbench run`` and ``workbench rig check``)."""
    p.add_argument(
        "--host",
        default=None,
        help="address of the rig's device, over the configuration's connection.host "
        "(e.g. 127.0.0.1 for workbench rig emulate)",
    )
    p.add_argument(
        "--port",
        type=int,
        default=None,
        help="its port, over the configuration's connection.port (1..65535; the one "
        "workbench rig emulate --port 0 printed)",
    )


def add_backend_option(p: argparse.ArgumentParser, text: str) -> None:
    """``--backend``: cvxpy or casadi (also ``workbench mimo``)."""
    p.add_argument(
        "--backend", choices=("cvxpy", "casadi"), default=defaults.DESIGN_BACKEND, help=text
    )


def add_trials_option(p: argparse.ArgumentParser) -> None:
    """``--trials`` (also ``workbench mimo simulate``)."""
    p.add_argument(
        "--trials",
        type=int,
        default=defaults.TRIALS,
        help=f"number of trials (default {defaults.TRIALS})",
    )


def add_signal_options(
    p: argparse.ArgumentParser,
    *,
    reference: str = "CSV file of the reference (K per sample)",
    u_min: float | None = None,
    u_max: float | None = None,
    heaters: str = "the heat flow",
    heat_flow: float | None = None,
) -> None:
    """The reference, noise, limits, disturbances and threshold of a run (SISO and MIMO).

    ``u_min``, ``u_max``, ``heat_flow`` are the defaults (MIMO: the limits of
    every heater, no disturbing heat flow; ``heat_flow`` None: that of
    :mod:`workbench.core.defaults`); ``heaters`` names what the limits hold.
    """
    if heat_flow is None:
        heat_flow = defaults.DISTURBANCE_HEAT_FLOW

    def given(x: float | None) -> str:
        return "" if x is None else f" (default {x:g})"

    p.add_argument(
        "--noise",
        type=float,
        default=defaults.NOISE_STD,
        help=f"std of the measurement noise added to simulated plants only, K "
        f"(default {defaults.NOISE_STD:g})",
    )
    p.add_argument("--reference", default=None, help=reference)
    p.add_argument(
        "--u-min", type=float, default=u_min, help=f"lower limit of {heaters}, W{given(u_min)}"
    )
    p.add_argument(
        "--u-max", type=float, default=u_max, help=f"upper limit of {heaters}, W{given(u_max)}"
    )
    p.add_argument(
        "--disturbance-heat-flow",
        type=float,
        default=heat_flow,
        help=f"heat flow of Peltier {defaults.DISTURBANCE_SEGMENT} once on, W "
        f"(default {heat_flow:g})",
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
        help=f"rise of the ambient temperature of a simulated plant over the run, K "
        f"(default {defaults.AMBIENT_RISE:g})",
    )
    p.add_argument(
        "--threshold",
        type=float,
        default=defaults.RMS_THRESHOLD,
        help=f"RMS error that counts as converged, K (default {defaults.RMS_THRESHOLD:g})",
    )


def add_out_options(p: argparse.ArgumentParser, resume: str) -> None:
    """``--out`` and ``--resume RUN_DIR`` (``resume``: its help)."""
    p.add_argument(
        "--out",
        default=None,
        type=output_folder,
        help=f"run folder (default: a new folder in ./{defaults.RUNS_DIR})",
    )
    p.add_argument("--resume", default=None, metavar="RUN_DIR", help=resume)


def execute(args: argparse.Namespace, command: str) -> int:
    """Run ``workbench simulate`` or ``workbench run`` (:func:`workbench.api.engine.execute`);
    print its result; return the exit code (1: the design of L failed)."""
    from ..api.engine import execute as run_trials

    trial_run = run_trials(args, command)
    if trial_run is None:
        return 1
    return _report(args, trial_run, trial_run.settings.threshold)


def _report(args: argparse.Namespace, trial_run: Any, threshold: float) -> int:
    result = trials_result(trial_run, getattr(args, "_command", "simulate"))
    if args.json:
        print_json(result.to_dict())
        return 0
    doc = dict(result)
    if trial_run.channels > 1:
        return _report_channels(doc, threshold)
    print(
        f"{'trial':>5s} {'RMS e':>9s} {'RMS e_meas':>11s} {'max|e|':>8s} {'max|u|':>8s} {'sat':>5s}"
    )
    for k, row in enumerate(zip(*(doc[key] for key in JSON_KEYS[:5]), strict=True), start=1):
        rms, rms_m, max_e, max_u, sat = row
        print(f"{k:5d} {rms:7.4f} K {rms_m:9.4f} K {max_e:6.3f} K {max_u:6.1f} W {sat:5d}")
    print(f"{_threshold_text(doc, threshold)}; run folder {doc['run_dir']}")
    return 0


def _report_channels(doc: dict[str, Any], threshold: float) -> int:
    """The table of a run of several channels: RMS of every channel per trial."""
    import numpy as np

    rms = np.asarray(doc["rms"])
    print("trial  " + "  ".join(f"RMS_{j + 1} (K)" for j in range(rms.shape[1])))
    for k, row in enumerate(rms, start=1):
        print(f"{k:5d}  " + "  ".join(f"{v:10.4f}" for v in row))
    first = ", ".join("-" if t is None else str(t) for t in doc["trials_to_threshold"])
    print(f"first trial with RMS < {threshold:g} K per channel: {first}; run folder "
          f"{doc['run_dir']}")  # fmt: skip
    return 0


def _threshold_text(doc: dict[str, Any], threshold: float) -> str:
    """When the RMS first fell below the threshold, and from which trial it stayed below."""
    first, held, last = doc["trials_to_threshold"], doc["threshold_held_from"], len(doc["rms"])
    head = f"RMS < {threshold:g} K"
    if first is None:
        return f"{head} not reached"
    if held == first:
        return f"{head} from trial {first} on"
    above = sum(1 for r in doc["rms"][first:] if not r < threshold)
    again = f"above it again in {above} later trial{'s' if above != 1 else ''}"
    if held is None:
        return f"{head} first at trial {first}, {again} (the last, {last}, too)"
    return f"{head} first at trial {first}, {again}, below from trial {held} to the last ({last})"
