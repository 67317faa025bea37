"""``wb.simulate`` and ``wb.run``: trials of ILC into a run folder (Section V of the paper).

The calls behind ``workbench simulate`` and ``workbench run``: design L, then run K
trials of the ILC law (23)-(25) with the inner loop of Fig. 2 against a plant, every
trial saved in a run folder. Their options are those of the command line, by the
same names (``--u-max`` is ``u_max``); the engine is :mod:`workbench.api.engine`.
"""

from __future__ import annotations

import argparse
import inspect
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..core import defaults
from ..core.errors import RunFailure
from .common import RMS_FIGURE, Channels, Picture, plot_doc
from .result import Result
from .runs import Run, load_run

__all__ = ["simulate", "run", "TrialsResult", "trials_result", "JSON_KEYS"]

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

#: Options that define a run: with ``resume`` they come from the run folder.
RUN_OPTIONS = (
    "design", "inputs", "outputs", "taps", "grid", "backend", "trials", "plant", "seed",
    "map", "fmu_isolation", "noise", "reference", "u_min", "u_max", "disturbance_heat_flow",
    "disturbance_from_trial", "disturbance_start", "ambient_rise", "threshold", "out", "law",
    "law_param", "q_padding", "truth_rod", "truth_param",
)  # fmt: skip


class TrialsResult(Result):
    """The trials of a run (``workbench simulate`` / ``workbench run``).

    The document: per trial the RMS of the true and of the measured error (K), the
    largest ``|e|`` (K) and ``|u|`` (W), the saturated samples, the first trial below the
    threshold and the one from which the RMS stayed below it, and the run folder.

    Attributes
    ----------
    trial_run : TrialRun
        The trials as the runner returned them (:class:`workbench.runner.records.TrialRun`).
    """

    command = "workbench simulate"
    trial_run: Any

    @property
    def run_dir(self) -> Path:
        """The run folder."""
        return Path(self["run_dir"])

    def load(self) -> Run:
        """The run folder read back (:func:`workbench.api.load_run`)."""
        return load_run(self.run_dir)

    def to_xarray(self) -> Any:
        """The signals and numbers of every trial (:meth:`Run.to_xarray`).

        Returns
        -------
        xarray.Dataset
            Every signal over (``trial``, ``time``), every number over ``trial``.
        """
        return self.load().to_xarray()

    @plot_doc(RMS_FIGURE)
    def plot(self, path: str | Path | None = None) -> Picture:
        return self.load().plot(path)


def trials_result(trial_run: Any, command: str = "simulate") -> TrialsResult:
    """The :class:`TrialsResult` of a run: its ``--json`` document."""
    summary = trial_run.summary()
    doc = {key: summary[key] for key in JSON_KEYS if key in summary}
    doc["run_dir"] = str(trial_run.run_dir)
    result = TrialsResult({key: doc[key] for key in JSON_KEYS}, trial_run=trial_run)
    result.command = f"workbench {command}"
    return result


def _execute(command: str, options: dict[str, Any]) -> TrialsResult:
    """Run the engine with ``options`` (every option of the command, by name)."""
    from . import engine
    from .common import SIMULATED, plant_spec
    from .paths import check_output_folder

    plant_spec((*SIMULATED, "rig") if command == "run" else SIMULATED)(options["plant"])
    if options.get("out") is not None:
        options["out"] = str(check_output_folder(os.fspath(options["out"])))
    for name in ("reference", "map", "resume", "rig"):
        if options.get(name) is not None:
            options[name] = os.fspath(options[name])
    for name in ("law_param", "truth_param"):
        if isinstance(options.get(name), dict):
            options[name] = [f"{k}={v}" for k, v in options[name].items()]
    if options.get("truth_rod") is not None:
        options["truth_rod"] = os.fspath(options["truth_rod"])
    defaults_of = {
        name: p.default
        for name, p in inspect.signature(run).parameters.items()
        if name in RUN_OPTIONS
    }
    args = argparse.Namespace(**options, _run_defaults=defaults_of, _command=command, json=True)
    done = engine.execute(args, command)
    if done is None:
        raise RunFailure("the design of L failed (the run folder records the solver's status)")
    return trials_result(done, command)


_COMMON_DOC = """
    Parameters
    ----------
    plant : str
        The plant: ``design`` (the design model), ``midr:M`` (MIDR of order M), ``pde``
        (the fine reference of the PDE), ``fmu:PATH`` (an FMU{rig}).
    trials : int
        Number K of trials, 1 to 100000.
    design : str
        ILC design of L: ``hinf-bounded`` (ii) or ``proposed`` (iii).
    backend : str
        ``cvxpy`` or ``casadi``: how (38) is solved.
    seed : int
        Seed of the sensor noise.
    inputs, outputs : int, sequence of int or str, optional
        Channel set: heated and measured segments (default the paper's channel).
    taps : int, optional
        Taps s of L (default 10).
    grid : int, optional
        Frequencies of the design grid (default 1000).
    truth_rod : str or path-like, optional
        Rod file (TOML, as ``models/paper_rod.toml``) of the simulated plant: the truth
        plant's rod, while the design and the inner loop stay on the nominal rod
        (recorded in ``config.json`` as ``truth_rod``).
    truth_param : mapping or sequence of str, optional
        Parameters of the truth rod: ``{{"convection": 180.0}}`` in SI units or
        ``{{"convection": "120%"}}`` of the rod's value (``NAME=VALUE`` texts as the command
        line takes them also do).
    q_padding : str
        End handling of the zero-phase Q-filter on a trial: ``odd`` (default, MATLAB's
        ``filtfilt``: the learned input's first sample has a mode that does not decay,
        rho(Q(I - L G)) = 1 - 2e-7, and drifts under a lasting disturbance), ``even``,
        ``constant``, ``none`` or ``gust`` (Gustafsson's ends: rho 0.956).
    map : str or path-like, optional
        Map file (TOML) of a vendor's ``fmu:PATH`` plant: names, units (converted to SI).
    fmu_isolation : str
        ``auto``, ``process`` or ``in-process``: where an FMU runs.
    noise : float
        Standard deviation of the sensor noise, K (a simulated plant only).
    reference : str or path-like, optional
        CSV file of the reference, K (default the paper's reference of Fig. 7).
    u_min, u_max : float, optional
        Limits of the heat flow of the heated segment, W (default none).
    disturbance_heat_flow : float
        Heat flow of the disturbing Peltier element once on, W.
    disturbance_from_trial : int
        First trial with the disturbance.
    disturbance_start : float
        Time in a trial at which the disturbance starts, s.
    ambient_rise : float
        Rise of the ambient temperature over the run, K.
    threshold : float
        RMS error (K) a trial must be below to count as converged.
    law : str
        The learning law (:mod:`workbench.laws`): ``paper``, ``gradient``, ...
    law_param : mapping of str to float, or sequence of str, optional
        The law's parameters (``{{"step": 0.5}}`` or ``["step=0.5"]``), in the law's units.
    out : str or path-like, optional
        The run folder (default a new one in ``runs/``).
    resume : str or path-like, optional
        Continue this run folder from its last complete trial with its own settings
        (then give none of the options that define a run).
    max_heat_flow : float
        Interlock: largest ``|heat flow|`` of any heater, W (``math.inf``: no limit).
    max_temperature : float
        Interlock: highest temperature of any sensor above the initial ambient, K.
    max_rate : float
        Interlock: highest rate of rise of any sensor, K/s.
    max_missed : int
        Interlock: most samples in a row without a reading.
    progress_interval : float
        Shortest time between progress lines on stderr, s.{more}

    Returns
    -------
    TrialsResult
        Its ``to_dict()`` is what ``workbench {command} --json`` prints; ``load()`` reads
        the run folder back, ``plot()`` draws Fig. 8, ``to_xarray()`` the signals.

    Raises
    ------
    OptionError
        A value outside its range, named as on the command line.
    RunFailure
        The design of L failed, or the plant failed (what the run produced is kept).
"""

_RIG_DOC = """
    rig : str or path-like, optional
        The rig's configuration (TOML) for ``plant="rig:NAME"``.
    host : str, optional
        Address of the rig, instead of the configuration's.
    port : int, optional
        TCP port of the rig, instead of the configuration's.
    time_scale : float, optional
        Pace a simulated plant in real time, sped up by this factor (1; a dry run).
    cooldown : str
        Between trials: ``settle`` (wait for the sensors), ``pause``, or ``none``.
    cooldown_tolerance : float
        Distance from the initial temperatures at which a sensor counts as settled, K.
    cooldown_hold : float
        Time every sensor must stay within it, s.
    cooldown_timeout : float
        Longest cool-down before the run stops, s.
    cooldown_average : float
        Length of the moving average of the readings while settling, s (0: raw).
    cooldown_pause : float
        Length of the ``pause`` cool-down, s.
    monitor : bool
        Also serve the live monitor of the run folder (its URL printed)."""


def simulate(
    *,
    plant: str = defaults.PLANT,
    trials: int = defaults.TRIALS,
    design: str = defaults.TRIAL_DESIGN,
    backend: str = defaults.DESIGN_BACKEND,
    seed: int = defaults.SEED,
    inputs: Channels = None,
    outputs: Channels = None,
    taps: int | None = None,
    grid: int | None = None,
    truth_rod: str | os.PathLike[str] | None = None,
    truth_param: dict[str, float | str] | Sequence[str] | None = None,
    q_padding: str = defaults.QFILTER_PADDING,
    map: str | os.PathLike[str] | None = None,
    fmu_isolation: str = defaults.FMU_ISOLATION,
    noise: float = defaults.NOISE_STD,
    reference: str | os.PathLike[str] | None = None,
    u_min: float | None = None,
    u_max: float | None = None,
    disturbance_heat_flow: float = defaults.DISTURBANCE_HEAT_FLOW,
    disturbance_from_trial: int = defaults.DISTURBANCE_FROM_TRIAL,
    disturbance_start: float = defaults.DISTURBANCE_START,
    ambient_rise: float = defaults.AMBIENT_RISE,
    threshold: float = defaults.RMS_THRESHOLD,
    law: str = "paper",
    law_param: dict[str, float] | Sequence[str] | None = None,
    out: str | os.PathLike[str] | None = None,
    resume: str | os.PathLike[str] | None = None,
    max_heat_flow: float = defaults.HEAT_FLOW_LIMIT,
    max_temperature: float = defaults.INTERLOCK_MAX_TEMPERATURE,
    max_rate: float = defaults.INTERLOCK_MAX_RATE,
    max_missed: int = defaults.INTERLOCK_MAX_MISSED,
    progress_interval: float = defaults.PROGRESS_INTERVAL,
) -> TrialsResult:
    return _execute("simulate", dict(locals()))


def run(
    *,
    plant: str = defaults.PLANT,
    trials: int = defaults.TRIALS,
    design: str = defaults.TRIAL_DESIGN,
    backend: str = defaults.DESIGN_BACKEND,
    seed: int = defaults.SEED,
    inputs: Channels = None,
    outputs: Channels = None,
    taps: int | None = None,
    grid: int | None = None,
    truth_rod: str | os.PathLike[str] | None = None,
    truth_param: dict[str, float | str] | Sequence[str] | None = None,
    q_padding: str = defaults.QFILTER_PADDING,
    map: str | os.PathLike[str] | None = None,
    fmu_isolation: str = defaults.FMU_ISOLATION,
    noise: float = defaults.NOISE_STD,
    reference: str | os.PathLike[str] | None = None,
    u_min: float | None = None,
    u_max: float | None = None,
    disturbance_heat_flow: float = defaults.DISTURBANCE_HEAT_FLOW,
    disturbance_from_trial: int = defaults.DISTURBANCE_FROM_TRIAL,
    disturbance_start: float = defaults.DISTURBANCE_START,
    ambient_rise: float = defaults.AMBIENT_RISE,
    threshold: float = defaults.RMS_THRESHOLD,
    law: str = "paper",
    law_param: dict[str, float] | Sequence[str] | None = None,
    out: str | os.PathLike[str] | None = None,
    resume: str | os.PathLike[str] | None = None,
    max_heat_flow: float = defaults.HEAT_FLOW_LIMIT,
    max_temperature: float = defaults.INTERLOCK_MAX_TEMPERATURE,
    max_rate: float = defaults.INTERLOCK_MAX_RATE,
    max_missed: int = defaults.INTERLOCK_MAX_MISSED,
    progress_interval: float = defaults.PROGRESS_INTERVAL,
    rig: str | os.PathLike[str] | None = None,
    host: str | None = None,
    port: int | None = None,
    time_scale: float | None = None,
    cooldown: str = defaults.COOLDOWN,
    cooldown_tolerance: float = defaults.COOLDOWN_TOLERANCE,
    cooldown_hold: float = defaults.COOLDOWN_HOLD,
    cooldown_timeout: float = defaults.COOLDOWN_TIMEOUT,
    cooldown_average: float = defaults.COOLDOWN_AVERAGE,
    cooldown_pause: float = defaults.COOLDOWN_PAUSE,
    monitor: bool = False,
) -> TrialsResult:
    return _execute("run", dict(locals()))


simulate.__doc__ = (
    "Design L, then run K trials of ILC against a simulated plant, saved in a run folder.\n"
    + _COMMON_DOC.format(rig="; a rig: :func:`run`", more="", command="simulate")
)
run.__doc__ = (
    "Design L, then run K trials of ILC on any plant, a rig included, in real time.\n\n"
    "    A rig is connected only once the design is done, paced by its own clock, with the\n"
    "    interlocks checked on every sample and every heater switched off and confirmed on\n"
    "    every way out; a simulated plant can be paced in real time (``time_scale``).\n"
    + _COMMON_DOC.format(rig=", ``rig:NAME`` a rig", more=_RIG_DOC, command="run")
)
