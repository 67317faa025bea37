"""What ``workbench simulate`` and ``workbench run`` share: options, run, resume, output.

Both commands design L, then run K trials of the ILC law into a run folder,
with the same options, run folder and ``--json`` contract. ``simulate`` takes
simulated plants only; ``run`` takes every plant, a rig (``--plant rig:NAME
--rig CONFIG.toml``) or a simulated one, optionally paced in scaled real time
(``--time-scale``: a dry run), and cools a rig down between trials.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from pathlib import Path
from typing import Any

from ..core import defaults, interrupt
from ..core.errors import OptionError
from ._common import SIMULATED, add_json_flag, add_plant_options, output_folder, print_json
from ._truth import stored_truth_rod, truth_config, truth_rod

__all__ = [
    "JSON_KEYS",
    "DESIGNS",
    "add_trial_options",
    "add_connection_options",
    "connection_overrides",
    "execute",
    "RigClosing",
]

#: The keys of ``--json`` (scripts rely on them).
JSON_KEYS = (
    "rms",
    "rms_measured",
    "max_abs_e",
    "max_abs_u",
    "saturated",
    "trials_to_threshold",
    "run_dir",
    "threshold_held_from",
)

#: The designs a run can use: (ii) and (iii) of the paper.
DESIGNS = ("hinf-bounded", "proposed")

#: Options that define a run: with ``--resume`` they come from the run folder.
_RUN_OPTIONS = (
    "design",
    "inputs",
    "outputs",
    "taps",
    "grid",
    "backend",
    "trials",
    "plant",
    "seed",
    "map",
    "fmu_isolation",
    "noise",
    "reference",
    "u_min",
    "u_max",
    "disturbance_heat_flow",
    "disturbance_from_trial",
    "disturbance_start",
    "ambient_rise",
    "threshold",
    "out",
    "law",
    "law_param",
)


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


def connection_overrides(args: argparse.Namespace) -> dict[str, object]:
    """``--host`` and ``--port`` as entries of the rig's ``[connection]``, checked.

    Raises
    ------
    OptionError
        ``host`` (no IP address or host name: :func:`~workbench.rig.driver.is_host`)
        or ``port`` (not 1..65535); either one without ``--plant rig:NAME`` / ``--rig``.
    """
    from ..core.errors import check_int
    from ..plants.drivers import is_host

    out: dict[str, object] = {}
    host, port = getattr(args, "host", None), getattr(args, "port", None)
    if host is not None:
        if not is_host(host):
            raise OptionError("host", "a host name or IP address", host)
        out["host"] = host
    if port is not None:
        out["port"] = check_int("port", port, 1, 65535)
    return out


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


def disturbance_settings(args: argparse.Namespace) -> Any:
    """The :class:`~workbench.signals.disturbances.DisturbanceSettings` of the options of
    :func:`add_signal_options` and ``--seed``."""
    from ..signals.disturbances import DisturbanceSettings

    return DisturbanceSettings(
        heat_flow=args.disturbance_heat_flow,
        from_trial=args.disturbance_from_trial,
        start=args.disturbance_start,
        ambient_rise=args.ambient_rise,
        noise_std=args.noise,
        seed=args.seed,
    )


def refuse_run_options(args: argparse.Namespace) -> None:
    """With ``--resume``, refuse any option that defines a run (``args._run_defaults``).

    Raises
    ------
    OptionError
        ``resume``, naming the first such option given.
    """
    given = [
        name
        for name, default in args._run_defaults.items()
        if getattr(args, name) != default and name != "out"
    ]
    if args.out is not None:
        given.insert(0, "out")
    if given:
        flag = "--" + given[0].replace("_", "-")
        raise OptionError(
            "resume", f"given without {flag}: a resumed run keeps the settings of its folder", flag
        )


def _safety(args: argparse.Namespace) -> dict[str, Any]:
    """Interlock and cool-down settings from the command line."""
    from ..runner.cooldown import CooldownSettings
    from ..runner.interlocks import InterlockSettings

    interlocks = InterlockSettings(
        max_heat_flow=args.max_heat_flow,
        max_temperature=args.max_temperature,
        max_rate=args.max_rate,
        max_missed=args.max_missed,
    )
    if getattr(args, "cooldown", None) is None:
        return {"interlocks": interlocks}
    cooldown = CooldownSettings(
        mode=args.cooldown,
        tolerance=args.cooldown_tolerance,
        hold=args.cooldown_hold,
        timeout=args.cooldown_timeout,
        pause=args.cooldown_pause,
        average=args.cooldown_average,
    )
    return {"interlocks": interlocks, "cooldown": cooldown}


def _make_plant(
    args: argparse.Namespace, command: str, spec: str, map_path: str | None, rod: Any = None
):
    """The plant, unconnected: a rig through its driver, a simulated one (paced if asked),
    a simulated one on the truth rod ``rod`` (:mod:`._truth`) if given."""
    from ..core.errors import check_range
    from ..plants import make_plant
    from ._truth import refuse_truth_for

    refuse_truth_for(spec, rod)

    ts = defaults.SAMPLE_TIME
    scale = getattr(args, "time_scale", None)
    if scale is not None:
        scale = check_range("time_scale", scale, defaults.MIN_TIME_SCALE, 1e6)
    rig = getattr(args, "rig", None)
    connection = connection_overrides(args)
    if isinstance(spec, str) and spec.strip().lower().startswith("rig:"):
        if command == "simulate":
            raise OptionError(
                "plant",
                "a simulated plant (design, midr:M, pde or fmu:PATH); run trials on a rig "
                "with workbench run",
                spec,
            )
        from ..core.clock import ScaledClock
        from ..plants.drivers import build_rig_plant

        clock = ScaledClock(scale) if scale is not None else None
        name = spec.split(":", 1)[1].strip()
        return build_rig_plant(name, rig, sample_time=ts, clock=clock, connection=connection)
    if rig is not None:
        raise OptionError("rig", "given only with --plant rig:NAME", rig)
    if connection:
        flag = next(iter(connection))
        raise OptionError(flag, "given only with --plant rig:NAME", connection[flag])
    isolation = getattr(args, "fmu_isolation", defaults.FMU_ISOLATION)
    plant = make_plant(spec, rod, ts, map_path=map_path, fmu_isolation=isolation)
    if scale is not None:
        from ..core.clock import ScaledClock
        from ..plants.paced import PacedPlant

        return PacedPlant(plant, ScaledClock(scale))
    return plant


def _give_back(store: Any, made: bool, reason: str, status: str = "failed") -> None:
    """End a run that produced nothing: a folder this command made and that holds no
    trial is taken back; otherwise the status records the reason."""
    if made and not store.trials_completed:
        store.discard()
    else:
        store.close(status, reason)


class FolderGuard:
    """The run folder a command took before its design, until the trials start.

    ``store`` is set once the folder is taken, ``started`` once the runner
    records how the run ends; :meth:`failed` (in the command's ``except
    BaseException``) gives the folder back if the command failed before that.
    Used by ``simulate``, ``run`` and ``mimo simulate``.
    """

    def __init__(self, made: bool) -> None:
        self.made = made
        self.store: Any = None
        self.started = False

    def failed(self, exc: BaseException) -> None:
        """Record why the command failed; clear an interrupt in flight (it is raised on)."""
        if isinstance(exc, KeyboardInterrupt):
            interrupt.clear()  # in flight; the clean-up below must not raise it again
            reason, status = "interrupted before the first trial", "interrupted"
        else:
            reason, status = f"{type(exc).__name__}: {exc}", "failed"
        if self.store is not None and not self.started:
            _give_back(self.store, self.made, reason, status)


def execute(args: argparse.Namespace, command: str) -> int:
    """Run ``workbench simulate`` or ``workbench run``; return the exit code."""
    if args.resume is not None:
        return _resume(args, command)
    from ..control.innerloop import InnerLoop
    from ..design import DesignProblem, solve
    from ..model.analysis import design_model
    from ..runfolder import RunStore
    from ..runner.progress import RunProgress
    from ..runner.trials import TrialSettings, check_limits, limit_work, run_bytes, run_to_folder
    from ._common import channels_from_args

    settings = TrialSettings(
        trials=args.trials,
        threshold=args.threshold,
        u_min=args.u_min,
        u_max=args.u_max,
        **_safety(args),
    )
    disturbances = disturbance_settings(args)
    interval = _interval(args.progress_interval)
    ts = defaults.SAMPLE_TIME
    inputs, outputs = channels_from_args(args)
    m = len(inputs)
    design_settings = _design_settings(args, m)
    reference = _reference(args.reference, m, ts)
    # the plant (unconnected), then the run folder (owned, probed) before the design
    limit_work(settings.trials, reference.samples, m)
    check_limits(settings, disturbances)
    law_params = _law_params(args, settings)
    truth = truth_rod(args)
    plant = _make_plant(args, command, args.plant, args.map, truth)
    guard = FolderGuard(made=args.out is None or not Path(args.out).exists())
    closing = RigClosing(plant, command)
    try:
        reserve = run_bytes(settings.trials, reference.samples, m)
        if args.out is not None:  # a refused run takes back what it made, no more
            store = guard.store = RunStore(args.out, reserve=reserve)
        else:
            store = guard.store = RunStore.in_new_folder(defaults.RUNS_DIR, command, reserve)
        out = store.path
        _start_monitor(args, out)
        say = closing.say
        say(f"workbench {command}: design model and inner loop ... ")
        loop = InnerLoop.design(design_model(inputs=inputs, outputs=outputs))
        say(f"N = {_n_text(loop)}\n")
        problem = DesignProblem.from_loop(loop, design_settings)
        result = None  # L is designed only for a law that uses it
        if "learning" in _law_uses(args.law):
            say(f"workbench {command}: design {args.design} with {args.backend} ... ")
            result = solve(problem, args.backend)
            if not result.success:
                say(f"failed: {result.status}\n")
                _give_back(store, guard.made, f"the design failed: {result.status}")
                return 1
            say(f"H-inf norm {result.hinf:.3f}, max|L| {result.max_abs_L:.2f}\n")
        learning = None if result is None else result.learning_filter
        law = _make_law(
            command, args.law, law_params, loop, reference, settings, problem.qfilter, learning
        )
        info = plant.describe()
        kind = "simulated, noise added" if info.simulated else "measured, no noise added"
        say(
            f"workbench {command}: {settings.trials} trials on plant {info.name} ({kind}) "
            f"-> {out}\n"
        )
        guard.started = True  # from here run_trials records how the run ended
        trial_run = run_to_folder(
            store,
            plant,
            loop,
            problem.qfilter,
            learning,
            reference,
            disturbances,
            settings,
            config={
                "command": command,
                "design": None if result is None else args.design,
                "backend": args.backend,
                "seed": args.seed,
                "rig_config": getattr(args, "rig", None),
                "rig_connection": connection_overrides(args) or None,
                "time_scale": getattr(args, "time_scale", None),
                "truth_rod": truth_config(truth),
            },
            designs={} if result is None else {args.design: result.as_dict()},
            reporter=RunProgress(settings.trials, reference.samples, interval=interval),
            law=law,
            on_switch_off=closing.record,
        )
    except BaseException as exc:
        guard.failed(exc)
        closing.close(failed=True)
        raise
    closing.close(failed=False)
    return _report(args, trial_run, settings.threshold)


def _design_settings(args: argparse.Namespace, m: int) -> Any:
    """The design of L for ``m`` channels: ``--design``, ``--taps``, ``--grid`` (the bound g
    of several channels :data:`~workbench.core.defaults.MIMO_DESIGN_G`)."""
    from ..design import DesignSettings

    size = {k: getattr(args, k) for k in ("taps", "grid") if getattr(args, k, None) is not None}
    if m > 1:
        size["g"] = defaults.MIMO_DESIGN_G
    return DesignSettings(method=args.design, **size)


def _reference(path: str | None, m: int, ts: float) -> Any:
    """The reference of ``m`` channels: the default one, or the CSV file ``path``."""
    from ..signals.reference import (
        default_mimo_reference,
        default_reference,
        load_mimo_reference,
        load_reference,
    )

    if m == 1:
        return default_reference() if path is None else load_reference(path, ts)
    if path is None:
        return default_mimo_reference(sample_time=ts, channels=m)
    return load_mimo_reference(path, m, ts)


def _n_text(loop: Any) -> str:
    """N of the loop: a number for one channel, its diagonal for several."""
    import numpy as np

    if loop.siso:
        return f"{loop.N[0, 0]:.4f}"
    return "diag " + ", ".join(f"{x:.4f}" for x in np.diag(loop.N))


class RigClosing:
    """The last word of a command that drove a rig: how it left the heaters.

    :meth:`record` is given to the runner (``on_switch_off``); :meth:`close`
    stops the plant once more (idempotent; a switch-off that failed is tried
    again) and, for a measured real-time plant (a rig), writes the closing line
    on stderr on every way out: ``heaters off, confirmed at zero`` or the failure
    to confirm.
    """

    def __init__(self, plant: Any, command: str) -> None:
        from ..core.protocols import RealTime

        self.plant, self.command = plant, command
        self.rig = isinstance(plant, RealTime) and not plant.describe().simulated  # type: ignore[attr-defined]
        self.last: Any = None
        self._open = False  # a line on stderr waits for its end ("design ... ")

    def say(self, text: str) -> None:
        """Write ``text`` on stderr (the command's own lines), knowing whether a line is open."""
        sys.stderr.write(text)
        self._open = bool(text) and not text.endswith("\n")

    def record(self, off: Any) -> None:
        """Keep how the runner left the heaters (a
        :class:`~workbench.runner.persample.HeatersOff`)."""
        self.last = off

    def close(self, failed: bool) -> None:
        """Stop the plant again and say how the heaters are; a failure of this stop is
        raised only when the run itself did not fail (it names that failure already)."""
        from ..runner.persample import HeatersOff, shielded

        again: BaseException | None = None
        with shielded():
            try:
                self.plant.stop(success=not failed)
            except BaseException as exc:  # noqa: BLE001 - said below, raised if nothing else is
                again = exc
        if self.rig:
            off = self.last if self.last is not None else HeatersOff(True, connected=False)
            if not off.confirmed and again is None:
                off = HeatersOff(True, note="at a second attempt")  # stop confirmed them now
            elif again is not None and off.confirmed:
                off = HeatersOff.not_confirmed(again, self.plant.describe().name)
            with contextlib.suppress(OSError, ValueError):
                end = "\n" if self._open else ""  # cut short ("design ... "): a line of its own
                sys.stderr.write(f"{end}workbench {self.command}: {off.line()}\n")
                sys.stderr.flush()
                self._open = False
        if again is not None and not failed:
            raise again


def _start_monitor(args: argparse.Namespace, folder: Path) -> None:
    """``--monitor``: the monitor of the run folder, in its own process (the URL printed)."""
    if getattr(args, "monitor", False):
        from ..monitor.launch import start_for_run

        start_for_run(folder)


def _law_params(args: argparse.Namespace, settings: Any) -> dict[str, object]:
    """The law's parameters from ``--law-param``, checked before any work (exit 2)."""
    import math

    from ..laws import LAWS, check_params, parse_law_params

    if args.law not in LAWS:
        raise OptionError("law", "one of " + ", ".join(LAWS), args.law)
    given = parse_law_params(args.law_param)
    params = check_params(args.law, LAWS[args.law].PARAMS, given)
    if args.law == "constrained" and not any(math.isfinite(x) for x in settings.limits):
        raise OptionError(
            "law",
            "a law that needs no actuator limits (constrained needs --u-min or --u-max)",
            args.law,
        )
    return dict(params)


def _law_uses(name: str) -> tuple[str, ...]:
    """The parts of the design (``qfilter``, ``learning``) the law ``name`` uses."""
    from ..laws import LAWS

    return tuple(getattr(LAWS[name], "uses", ("qfilter", "learning")))


def _make_law(command, name, params, loop, reference, settings, qfilter, learning):  # type: ignore[no-untyped-def]
    """The learning law of the run (:mod:`workbench.laws`), its convergence check said
    in one line (and a forced failure of it as a one-line warning)."""
    import warnings

    from ..laws import ConvergenceWarning, LawContext, make_law

    context = LawContext(loop, max(reference.samples, 2), settings.limits, qfilter, learning)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ConvergenceWarning)
        law = make_law(name, context, params)
    for w in caught:
        if issubclass(w.category, ConvergenceWarning):
            sys.stderr.write(f"workbench {command}: warning: {w.message}\n")
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    check = getattr(law, "convergence", None)
    if check is not None:
        sys.stderr.write(f"workbench {command}: law {name}: {check.summary()}\n")
    return law


def _interval(value: float) -> float:
    from ..core.errors import check_range

    return check_range("progress_interval", value, 0, 1e6, unit="s")


def _resume(args: argparse.Namespace, command: str) -> int:
    """Continue the run in ``args.resume`` with the settings of its folder."""
    import numpy as np

    from ..control.innerloop import InnerLoop
    from ..control.qfilter import QFilter
    from ..model.analysis import design_model
    from ..runfolder import load_run
    from ..runner.progress import RunProgress
    from ..runner.trials import TrialSettings, run_trials
    from ..signals.disturbances import DisturbanceSettings
    from ..signals.reference import MimoReference, Reference

    refuse_run_options(args)
    folder = Path(args.resume)
    try:
        cfg = json.loads((folder / "config.json").read_text())
        trials_cfg = dict(cfg["trials"])
        dist_cfg = dict(cfg["disturbances"])
        spec = cfg["plant"]
        ref_cfg = cfg["reference"]
        q_cfg = cfg["qfilter"]
        coefficients = cfg["learning_filter"]
    except (OSError, ValueError, KeyError, TypeError):
        raise OptionError(
            "resume", "a run folder with a readable config.json", str(folder)
        ) from None
    if cfg.get("command") not in ("simulate", "run"):
        raise OptionError("resume", "a run folder of workbench simulate or run", str(folder))
    ts = float(cfg.get("sample_time", defaults.SAMPLE_TIME))
    for key in ("interlocks", "cooldown"):
        trials_cfg.pop(key, None)
    settings = TrialSettings(**trials_cfg, **_safety(args))
    disturbances = DisturbanceSettings(**dist_cfg)
    inputs, outputs = _stored_channels(cfg.get("channels"), folder)
    m = len(inputs)
    stored = load_run(folder)
    stored.require_intact("resume")  # a damaged trial: refused before any work, nothing deleted
    reference: Any
    if stored.trials and m == 1:
        reference = Reference(np.asarray(stored.trials[0]["reference"]), ts, ref_cfg["source"])
    elif stored.trials:
        first = stored.trials[0]
        values = np.column_stack([first[f"reference_{j}"] for j in range(1, m + 1)])
        reference = MimoReference(values, ts, ref_cfg["source"])
    elif ref_cfg["source"] == "default":
        reference = _reference(None, m, ts)
        if reference.samples != int(ref_cfg["samples"]):
            raise OptionError("resume", "a run folder of the default reference", str(folder))
    else:
        reference = _reference(ref_cfg["source"], m, ts)
    # the connection as it was unless given again: the rig configuration, its host and
    # port, the time scale
    if command == "run":
        if args.rig is None and cfg.get("rig_config"):
            args.rig = cfg["rig_config"]
        given = dict(cfg.get("rig_connection") or {})
        for key in ("host", "port"):
            if getattr(args, key, None) is None and given.get(key) is not None:
                setattr(args, key, given[key])
        if args.time_scale is None and cfg.get("time_scale"):
            args.time_scale = float(cfg["time_scale"])
    truth = stored_truth_rod(cfg.get("truth_rod"))
    plant = _make_plant(args, command, spec, cfg.get("plant_details", {}).get("map"), truth)
    closing = RigClosing(plant, command)
    _start_monitor(args, folder)
    try:
        say = closing.say
        say(f"workbench {command}: design model and inner loop ... ")
        loop = InnerLoop.design(design_model(inputs=inputs, outputs=outputs))
        say(f"N = {_n_text(loop)}\n")
        qfilter = QFilter(order=int(q_cfg["order"]), cutoff_hz=float(q_cfg["cutoff_hz"]))
        learning = _stored_learning(coefficients)
        law_cfg = cfg.get("law") or {"name": "paper", "params": {}}
        law = _make_law(
            command,
            str(law_cfg.get("name", "paper")),
            dict(law_cfg.get("params") or {}),
            loop,
            reference,
            settings,
            qfilter,
            learning,
        )
        say(
            f"workbench {command}: resuming {folder} after {len(stored.trial_numbers)} "
            f"complete trials of {settings.trials}\n"
        )
        trial_run = run_trials(
            plant,
            loop,
            qfilter,
            learning,
            reference,
            disturbances,
            settings,
            config=cfg,
            resume=folder,
            law=law,
            reporter=RunProgress(
                settings.trials, reference.samples, interval=_interval(args.progress_interval)
            ),
            on_switch_off=closing.record,
        )
    except BaseException:
        closing.close(failed=True)
        raise
    closing.close(failed=False)
    return _report(args, trial_run, settings.threshold)


def _stored_channels(channels: Any, folder: Path) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """The channel set a run folder recorded (a folder of before: the paper's)."""
    from ..model.analysis import check_channels

    if channels is None:
        return (defaults.INPUT_SEGMENT,), (defaults.OUTPUT_SEGMENT,)
    try:
        ins = tuple(int(str(n).rpartition("_")[2]) for n in channels["inputs"])
        outs = tuple(int(str(n).rpartition("_")[2]) for n in channels["outputs"])
    except (KeyError, TypeError, ValueError):
        raise OptionError("resume", "a run folder with readable channels", str(folder)) from None
    return check_channels(ins, outs, defaults.SEGMENTS)


def _stored_learning(recorded: Any) -> Any:
    """The learning filter a run folder recorded: taps of one channel, or powers and taps."""
    import numpy as np

    from ..control.learning import LearningFilter

    if recorded is None:
        return None
    if isinstance(recorded, dict):
        return LearningFilter(np.asarray(recorded["taps"], float), tuple(recorded["powers"]))
    return LearningFilter(np.asarray(recorded, float))


def _report(args: argparse.Namespace, trial_run: Any, threshold: float) -> int:
    summary = trial_run.summary()
    doc = {key: summary[key] for key in JSON_KEYS if key in summary}
    doc["run_dir"] = str(trial_run.run_dir)
    if args.json:
        print_json({key: doc[key] for key in JSON_KEYS})
        return 0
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
