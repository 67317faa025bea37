"""The engine of ``workbench simulate`` and ``workbench run``: design, plant, run folder.

:func:`execute` takes the command's options as one namespace (what the command
line parsed, or what :func:`workbench.api.simulate` and :func:`workbench.api.run`
were given), designs L, builds the plant (a rig connected only once the design is
done), takes the run folder and runs the trials into it; :func:`_resume` continues
a run folder with its own settings. Every way out stops the plant and, for a rig,
says how the heaters were left (:class:`RigClosing`).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

from ..core import defaults, interrupt
from ..core.errors import OptionError
from .common import channels
from .truth import stored_truth_rod, truth_config, truth_rod

__all__ = [
    "execute",
    "stored_qfilter",
    "connection_overrides",
    "disturbance_settings",
    "refuse_run_options",
    "FolderGuard",
    "RigClosing",
]


def connection_overrides(args: Any) -> dict[str, object]:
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
    a simulated one on the truth rod ``rod`` (:mod:`.truth`) if given."""
    from ..core.errors import check_range
    from ..plants import make_plant
    from .truth import refuse_truth_for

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


def execute(args: argparse.Namespace, command: str) -> Any:
    """Run ``workbench simulate`` or ``workbench run`` with the options ``args``.

    Returns the :class:`~workbench.runner.trials.TrialRun`, or ``None`` when the design
    of L failed (said on stderr; the run folder records it).
    """
    if args.resume is not None:
        return _resume(args, command)
    from ..laws import check_channels

    inputs, outputs = channels(args.inputs, args.outputs)
    m = len(inputs)
    check_channels(args.law, m)  # a law of one channel only: refused before the imports below
    from ..control.innerloop import InnerLoop
    from ..design import DesignProblem
    from ..design.pipeline import solve_on_grid
    from ..model.analysis import design_model
    from ..runfolder import RunStore
    from ..runner.progress import RunProgress
    from ..runner.trials import TrialSettings, check_limits, limit_work, run_bytes, run_to_folder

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
    design_settings = _design_settings(args, m)
    reference = _reference(args.reference, m, ts)
    # the plant (unconnected), then the run folder (owned, probed) before the design
    limit_work(settings.trials, reference.samples, m)
    check_limits(settings, disturbances)
    law_params = _law_params(args, settings, m)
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
            result = solve_on_grid(problem, args.backend)
            if not result.success:
                say(f"failed: {result.status}\n")
                _give_back(store, guard.made, f"the design failed: {result.status}")
                return None
            say(f"H-inf norm {result.hinf:.3f}, max|L| {result.max_abs_L:.2f}\n")
        learning = None if result is None else result.learning_filter
        qfilter = dataclasses.replace(problem.qfilter, padding=args.q_padding)
        law = _make_law(command, args.law, law_params, loop, reference, settings, qfilter, learning)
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
            qfilter,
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
    return trial_run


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


def _law_params(args: argparse.Namespace, settings: Any, m: int) -> dict[str, object]:
    """The law's parameters from ``--law-param`` for ``m`` channels (the defaults of some
    depend on it), checked before any work (exit 2)."""
    import math

    from ..laws import LAWS, check_params, parse_law_params

    if args.law not in LAWS:
        raise OptionError("law", "one of " + ", ".join(LAWS), args.law)
    given = parse_law_params(args.law_param)
    params = check_params(args.law, LAWS[args.law].PARAMS, given, m)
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


def stored_qfilter(q_cfg: dict) -> Any:  # a QFilter
    """The Q-filter of a run's config.json (no ``padding`` recorded: the default, odd)."""
    from ..control.qfilter import QFilter

    padding = str(q_cfg.get("padding", defaults.QFILTER_PADDING))
    return QFilter(int(q_cfg["order"]), float(q_cfg["cutoff_hz"]), padding=padding)


def _make_law(command, name, params, loop, reference, settings, qfilter, learning):  # type: ignore[no-untyped-def]
    """The learning law of the run (:mod:`workbench.laws`), its convergence check said
    in one line (and a forced failure of it as a one-line warning)."""
    import warnings

    from ..laws import ConvergenceWarning, LawContext, make_law
    from ..runner.progress import notice

    context = LawContext(loop, max(reference.samples, 2), settings.limits, qfilter, learning)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ConvergenceWarning)
        law = make_law(name, context, params)
    for w in caught:
        if issubclass(w.category, ConvergenceWarning):  # shown with --quiet too
            notice(f"workbench {command}: warning: {w.message}")
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    check = getattr(law, "convergence", None)
    if check is not None:
        sys.stderr.write(f"workbench {command}: law {name}: {check.summary()}\n")
    return law


def _interval(value: float) -> float:
    from ..core.errors import check_range

    return check_range("progress_interval", value, 0, 1e6, unit="s")


def _resume(args: argparse.Namespace, command: str) -> Any:
    """Continue the run in ``args.resume`` with the settings of its folder."""
    import numpy as np

    from ..control.innerloop import InnerLoop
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
        qfilter = stored_qfilter(q_cfg)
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
    return trial_run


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
