"""Trial-to-trial ILC against a plant: the control scheme of Fig. 2, trial after trial.

Trial k (numbered from 1) drives the plant from the same initial state with
the inner loop of :mod:`workbench.control.innerloop` and the ILC input (23)::

    w_k = y_ref + v_k,      v_1 = 0,
    v_{k+1} = Q(v_k + L e_k)                                            (25)

where ``e_k = y_ref - y_meas,k`` is the *measured* error of the whole
previous trial, ``L`` the non-causal learning filter and ``Q`` the zero-phase
Q-filter applied to the whole finite trial. Within a trial the inner loop runs
sample by sample: the control law (16) ``u = N w - K_s xhat - deltahat``,
clipped to the actuator limits if any, and the observer (20) fed with the
applied u and the measured y.

The runner talks to the plant only through the :class:`~workbench.plants.Plant`
protocol (``describe``, ``reset``, ``step``, ``stop``). A plant that also says
which discrete linear model it is (:class:`~workbench.plants.LinearModelSource`)
takes a faster path with the same result: the closed loop of plant, observer
and control law is linear apart from the saturation, so a trial is a
convolution of its impulse responses with the inputs, corrected exactly at the
samples where a limit is hit (:class:`~workbench.control.lifted.LiftedLoop`; see
``benchmarks/bench_trials.py``). Both paths compute the
same trial (tested).
"""

from __future__ import annotations

import contextlib
import gc
import json
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..control.lifted import LiftedLoop, markov
from ..core import defaults, interrupt
from ..core.clock import idle_work
from ..core.errors import OptionError, PlantFault, RunFailure, check_int, check_range
from ..core.protocols import Connectable, LinearModelSource, Plant, PlantInfo, RealTime
from ..signals.disturbances import Disturbances, DisturbanceSettings, TrialDisturbance
from ..signals.reference import Reference
from .cooldown import CooldownSettings, cool_down
from .interlocks import Interlocks, InterlockSettings
from .keepalive import Feeder
from .persample import (
    Channels,
    HeatersOff,
    PerSampleLoop,
    SwitchOffFailed,
    locate,
    off_inputs,
    shielded,
    switch_off,
)

if TYPE_CHECKING:
    from ..control.innerloop import InnerLoop
    from ..control.learning import LearningFilter
    from ..control.qfilter import QFilter
    from ..laws import LearningLaw
    from ..runfolder import RunStore, StoredRun
    from .progress import RunProgress

__all__ = [
    "RunSettings",
    "TrialSettings",
    "Trial",
    "TrialRun",
    "SIGNALS",
    "METRICS",
    "run_trials",
    "run_to_folder",
    "simulate_trial",
    "limit_work",
    "check_limits",
    "run_bytes",
    "markov",
    "take_over",
]

#: Signals of a trial: name -> (unit, meaning).
SIGNALS: dict[str, tuple[str, str]] = {
    "time": ("s", "time since the start of the trial"),
    "reference": ("K", "reference y_ref of the measured midpoint"),
    "w": ("K", "input w = y_ref + v of the inner loop (23)"),
    "v": ("K", "ILC signal v (25)"),
    "u": ("W", "applied heat flow of the controlled Peltier element"),
    "u_demand": ("W", "heat flow asked for by the control law (16), before the limits"),
    "y": ("K", "true temperature of the measured midpoint"),
    "y_measured": ("K", "measured temperature (true plus noise)"),
    "e": ("K", "true tracking error y_ref - y (24)"),
    "e_measured": ("K", "measured tracking error y_ref - y_measured, used by the ILC law"),
    "disturbance_heat_flow": ("W", "heat flow of the disturbing Peltier element"),
    "theta_a": ("K", "ambient temperature relative to its initial value"),
    "noise": ("K", "measurement noise"),
}

#: Per-trial numbers: name -> (unit, meaning).
METRICS: dict[str, tuple[str, str]] = {
    "rms": ("K", "RMS of the true tracking error"),
    "rms_measured": ("K", "RMS of the measured tracking error"),
    "max_abs_e": ("K", "largest |true tracking error|"),
    "max_abs_u": ("W", "largest |applied heat flow|"),
    "saturated": ("1", "samples at which the control law hit an actuator limit"),
}


@dataclass(frozen=True)
class RunSettings:
    """What every run of trials is given: how many, when it counts as converged, the limits.

    The base of :class:`TrialSettings` and of the MIMO runs'
    :class:`~workbench.mimo.trials.MimoTrialSettings` (the limits hold for
    every controlled heater there).

    Parameters
    ----------
    trials : int
        Number of trials K (1 to 1000).
    threshold : float
        RMS of the true error below which a trial counts as converged, K (> 0).
    u_min, u_max : float or None
        Actuator limits of the controlled heat flow, W (None: no limit);
        ``u_min < u_max`` when both are given.
    """

    trials: int = defaults.TRIALS
    threshold: float = defaults.RMS_THRESHOLD
    u_min: float | None = defaults.HEAT_FLOW_MIN
    u_max: float | None = defaults.HEAT_FLOW_MAX

    def __post_init__(self) -> None:
        object.__setattr__(self, "trials", check_int("trials", self.trials, 1, 1000))
        inf = float("inf")
        object.__setattr__(
            self,
            "threshold",
            check_range("threshold", self.threshold, 0, inf, low_open=True, high_open=True),
        )
        for name in ("u_min", "u_max"):
            val = getattr(self, name)
            if val is not None:
                object.__setattr__(self, name, check_range(name, val, -1e4, 1e4, unit="W"))
        if self.u_min is not None and self.u_max is not None and not self.u_min < self.u_max:
            raise OptionError("u_max", f"greater than u_min = {self.u_min:g} W", self.u_max)

    @property
    def limits(self) -> tuple[float, float]:
        """(lower, upper) limit of the heat flow, W (infinite where there is none)."""
        lo = -np.inf if self.u_min is None else self.u_min
        hi = np.inf if self.u_max is None else self.u_max
        return float(lo), float(hi)

    def to_dict(self) -> dict[str, object]:
        """The settings as plain values."""
        return asdict(self)


@dataclass(frozen=True)
class TrialSettings(RunSettings):
    """How a run of trials goes.

    Parameters
    ----------
    trials : int
        Number of trials K (>= 1).
    threshold : float
        RMS of the true error below which a trial counts as converged, K (> 0).
    u_min, u_max : float or None
        Actuator limits of the controlled heat flow, W (None: no limit);
        ``u_min < u_max`` when both are given.
    fast : bool
        Use the lifted whole-trial path when the plant offers its linear model.
    interlocks : InterlockSettings
        Plausible ranges and safety limits checked on every sample
        (:mod:`workbench.runner.interlocks`).
    cooldown : CooldownSettings
        How a measured real-time plant returns to ambient between trials
        (:mod:`workbench.runner.cooldown`).
    """

    fast: bool = True
    interlocks: InterlockSettings = field(default_factory=InterlockSettings)
    cooldown: CooldownSettings = field(default_factory=CooldownSettings)

    def __post_init__(self) -> None:
        if not isinstance(self.interlocks, InterlockSettings):
            raise OptionError("interlocks", "an InterlockSettings", self.interlocks)
        if not isinstance(self.cooldown, CooldownSettings):
            raise OptionError("cooldown", "a CooldownSettings", self.cooldown)
        super().__post_init__()


@dataclass(frozen=True)
class Trial:
    """One trial: its signals (see :data:`SIGNALS`) and numbers (see :data:`METRICS`).

    Attributes
    ----------
    k : int
        Trial number, from 1.
    signals : dict of str to ndarray
        Each signal of :data:`SIGNALS`, shape (P,).
    metrics : dict of str to float
        Each number of :data:`METRICS`.
    """

    k: int
    signals: dict[str, np.ndarray]
    metrics: dict[str, float]

    def __getattr__(self, name: str) -> object:
        signals = self.__dict__.get("signals", {})
        metrics = self.__dict__.get("metrics", {})
        if name in signals:
            return signals[name]
        if name in metrics:
            return metrics[name]
        raise AttributeError(name)


@dataclass
class TrialRun:
    """The trials of a run, in order.

    Attributes
    ----------
    plant : str
        Name of the plant.
    settings : TrialSettings
        How the run went.
    trials : list of Trial
        The completed trials.
    run_dir : Path or None
        The run folder, if the run was saved (:func:`run_to_folder`).
    """

    plant: str
    settings: TrialSettings
    trials: list[Trial] = field(default_factory=list)
    run_dir: Path | None = None

    def metric(self, name: str) -> np.ndarray:
        """One number of :data:`METRICS` for every trial."""
        return np.array([t.metrics[name] for t in self.trials])

    @property
    def trials_to_threshold(self) -> int | None:
        """The first trial whose true RMS error is below the threshold (None if none).

        Later trials may be above it again: see :attr:`threshold_held_from`.
        """
        for t in self.trials:
            if t.metrics["rms"] < self.settings.threshold:
                return t.k
        return None

    @property
    def threshold_held_from(self) -> int | None:
        """The trial from which every trial to the last is below the threshold (None if
        the last one is not)."""
        held = None
        for t in reversed(self.trials):
            if not t.metrics["rms"] < self.settings.threshold:
                break
            held = t.k
        return held

    def summary(self) -> dict[str, object]:
        """Per-trial lists of every metric, the first trial below the threshold and the one
        from which the RMS stayed below it."""
        out: dict[str, object] = {name: self.metric(name).tolist() for name in METRICS}
        out["saturated"] = [int(s) for s in self.metric("saturated")]
        out["trials_to_threshold"] = self.trials_to_threshold
        out["threshold_held_from"] = self.threshold_held_from
        return out


def simulate_trial(
    plant: Plant,
    loop: InnerLoop,
    w: np.ndarray,
    disturbance: TrialDisturbance,
    settings: TrialSettings | None = None,
    disturbance_segment: int = defaults.DISTURBANCE_SEGMENT,
) -> dict[str, np.ndarray]:
    """One trial of the inner loop with input ``w`` (K): true y (K), applied and asked u (W).

    The interlocks of ``settings`` are checked as in :func:`run_trials`.

    Parameters
    ----------
    plant : Plant
        The plant; the lifted path is used if ``settings.fast`` and it offers one.
    loop : InnerLoop
        Control law and observer.
    w : ndarray, shape (P,)
        Input of the inner loop, K.
    disturbance : TrialDisturbance
        Heat flows, ambient temperature and noise of the trial.
    settings : TrialSettings, optional
        Actuator limits, interlocks and the choice of path.
    disturbance_segment : int
        The disturbing Peltier element (must be an input of the plant).

    Returns
    -------
    dict
        ``y``, ``u``, ``u_demand``, each shape (P,).
    """
    settings = settings or TrialSettings()
    ch = Channels(plant, loop, disturbance_segment)
    guard = Interlocks(settings.interlocks, plant.describe())
    run = _engine(plant, loop, ch, settings, np.asarray(w).size, guard)
    res = run(np.asarray(w, float), ch.exogenous(disturbance), disturbance.noise)
    return {"y": res["y"], "u": res["u"], "u_demand": res["u_demand"]}


class _Lifted:
    """The lifted whole trial, checked by the interlocks once it is computed.

    A trial that the check finds offending is run again sample by sample
    (exact, and the run stops anyway): the convolution's round-off grows with
    the largest input, so with absurd inputs (a 1e300 K reference) its early
    samples are not to be trusted, and the per-sample path then names the very
    sample and reason a rig would stop at.
    """

    def __init__(
        self, lifted: LiftedLoop, ch: Channels, guard: Interlocks, exact: PerSampleLoop
    ) -> None:
        self.lifted, self.ch, self.guard, self.exact = lifted, ch, guard, exact

    def __call__(
        self, w: np.ndarray, exo: np.ndarray, noise: np.ndarray, on_sample: object = None
    ) -> dict[str, np.ndarray]:
        with np.errstate(all="ignore"):
            y, u, demand = self.lifted(w, exo, noise)
            y_meas = y + noise
        commands = exo.copy()
        commands[:, self.ch.u] = u
        try:
            self.guard.check_trial(y_meas[:, None], [self.ch.y], commands)
        except PlantFault:
            return self.exact(w, exo, noise)  # raises at the first offending sample
        return {"y": y, "y_measured": y_meas, "u": u, "u_demand": demand}


def _engine(
    plant: Plant,
    loop: InnerLoop,
    ch: Channels,
    settings: TrialSettings,
    p: int,
    guard: Interlocks,
) -> _Lifted | PerSampleLoop:
    if settings.fast and isinstance(plant, LinearModelSource) and not isinstance(plant, RealTime):
        if not np.any(plant.discrete_model().x0):  # superposition needs the zero start
            lifted = LiftedLoop(plant, loop, ch, settings.limits, p)
            return _Lifted(
                lifted, ch, guard, PerSampleLoop(plant, loop, ch, settings.limits, guard)
            )
    return PerSampleLoop(plant, loop, ch, settings.limits, guard)


def _metrics(e: np.ndarray, e_meas: np.ndarray, u: np.ndarray, saturated: int) -> dict:
    return {
        "rms": float(np.sqrt(np.mean(e**2))),
        "rms_measured": float(np.sqrt(np.mean(e_meas**2))),
        "max_abs_e": float(np.max(np.abs(e))),
        "max_abs_u": float(np.max(np.abs(u))),
        "saturated": int(saturated),
    }


def signal_descriptions(info: PlantInfo, realtime: bool) -> dict[str, tuple[str, str]]:
    """Unit and meaning of every signal and number a trial on this plant records.

    A measured plant has no true output: ``y``, ``e`` and ``noise`` are left out
    and its ``rms`` is that of the measured error. A real-time plant adds its
    timestamps, late samples and the inputs read back.
    """
    out: dict[str, tuple[str, str]] = {**SIGNALS, **METRICS}
    if not info.simulated:
        for name in ("y", "e", "noise"):
            del out[name]
        out["rms"] = ("K", "RMS of the measured tracking error (a measured plant has no true one)")
        out["theta_a"] = ("K", "ambient sensor, relative to the ambient captured at the start")
        out["y_measured"] = ("K", "measured temperature (the sensor; no synthetic noise)")
    if realtime:
        out["time"] = ("s", "time of the reading on the plant clock since the start of the trial")
        out["late"] = ("1", "1 where the sample missed its deadline t0 + k T_s")
        for sig in info.inputs:
            if sig.kind == "actuator":
                out[f"applied_{sig.name}"] = (
                    sig.unit,
                    f"{sig.name} as read back from the plant (NaN: not read back)",
                )
        out.update(REALTIME_METRICS)
    return out


#: Per-trial numbers of a real-time plant: name -> (unit, meaning).
REALTIME_METRICS: dict[str, tuple[str, str]] = {
    "late": ("1", "samples that missed their deadline"),
    "duration": ("s", "length of the trial on the plant clock"),
}


#: A stream buffer older than this many STREAM_INTERVALs is flushed at once, spare time or not.
_STREAM_OVERDUE = 10


class _Sink:
    """Where a trial goes: streamed sample by sample, or written whole.

    A real-time plant's samples are streamed into the run folder through the
    RunStore streaming API (``begin_trial``, ``append_samples``, ``end_trial``):
    each sample is flushed to disk in the spare time before the next deadline
    (never between a reading and the next command), or, when samples come faster
    than every ``interval`` seconds of wall time (an emulator at a large time
    scale), together with those of the last ``interval``. On the rig (T_s = 1 s)
    every sample is flushed on its own, so a SIGKILL loses at most the last one.
    A simulated plant's trial is written whole once complete (``write_trial``).
    """

    def __init__(
        self,
        store: RunStore | None,
        descriptions: dict[str, tuple[str, str]],
        stream: bool,
        interval: float = defaults.STREAM_INTERVAL,
    ) -> None:
        self.store = store
        self.descriptions = descriptions
        self.stream = bool(stream and store is not None)
        self.interval = interval
        self._k = 0
        self._buffer: dict[str, list[float]] = {}
        self._last = -float("inf")

    def begin(self, k: int) -> None:
        if self.stream:
            self.store.begin_trial(k, self.descriptions)  # type: ignore[union-attr]
            self._k, self._buffer, self._last = k, {}, time.monotonic()

    def sample(self, k: int, values: Mapping[str, float]) -> None:
        if not self.stream:
            return
        for name, value in values.items():
            self._buffer.setdefault(name, []).append(value)
        if time.monotonic() - self._last >= _STREAM_OVERDUE * self.interval:
            self.flush()  # no spare time came (a plant without a Pacer, or always late)

    def idle(self) -> None:
        """Flush in the plant's spare time (:func:`workbench.core.clock.idle_work`), when due."""
        if self.stream and self._buffer and time.monotonic() - self._last >= self.interval:
            self.flush()

    def flush(self) -> None:
        """Write the buffered samples (if any) to the streamed trial."""
        if self.stream and self._buffer:
            buffered, self._buffer = self._buffer, {}
            self.store.append_samples(self._k, buffered)  # type: ignore[union-attr]
        self._last = time.monotonic()

    def end(self, trial: Trial) -> None:
        if self.store is None:
            return
        if self.stream:
            self.flush()
            self.store.end_trial(trial.k, trial.metrics)
        else:
            self.store.write_trial(trial.k, trial.signals, trial.metrics, self.descriptions)


def limit_work(trials: int, samples: int) -> None:
    """Refuse a run too large for memory before it starts.

    Raises
    ------
    OptionError
        ``trials``, if ``trials * samples`` exceeds
        :data:`~workbench.core.defaults.MAX_RUN_SAMPLES`.
    """
    if trials * samples > defaults.MAX_RUN_SAMPLES:
        most = max(1, defaults.MAX_RUN_SAMPLES // max(samples, 1))
        raise OptionError(
            "trials",
            f"at most {most} for a reference of {samples} samples (trials x samples "
            f"<= {defaults.MAX_RUN_SAMPLES}, the signals a run keeps in memory)",
            trials,
        )


def run_bytes(trials: int, samples: int) -> int:
    """About the bytes a run folder takes: every signal in trials.h5 and trials.mat."""
    return int(2 * 8 * len(SIGNALS) * trials * samples + (1 << 20))


def check_limits(settings: TrialSettings, disturbances: DisturbanceSettings) -> None:
    """Refuse, before any work, limits the interlocks would trip on at once."""
    cap = settings.interlocks.max_heat_flow
    for name in ("u_min", "u_max"):
        val = getattr(settings, name)
        if val is not None and abs(val) > cap:
            raise OptionError(
                name, f"within the plausible heat-flow range +-{cap:g} W (--max-heat-flow)", val
            )
    if abs(disturbances.heat_flow) > cap:
        raise OptionError(
            "disturbance_heat_flow",
            f"within the plausible heat-flow range +-{cap:g} W (--max-heat-flow)",
            disturbances.heat_flow,
        )


def run_trials(
    plant: Plant,
    loop: InnerLoop,
    qfilter: QFilter,
    learning: LearningFilter | None,
    reference: Reference,
    disturbances: DisturbanceSettings | None = None,
    settings: TrialSettings | None = None,
    *,
    out: str | os.PathLike[str] | RunStore | None = None,
    config: Mapping[str, object] | None = None,
    designs: Mapping[str, object] | None = None,
    store: RunStore | None = None,
    progress: Callable[[Trial, int], None] | None = None,
    reporter: RunProgress | None = None,
    resume: str | os.PathLike[str] | None = None,
    law: LearningLaw | None = None,
    on_switch_off: Callable[[HeatersOff], None] | None = None,
) -> TrialRun:
    """Run K trials of the ILC law (23)-(25) against ``plant``.

    Parameters
    ----------
    plant : Plant
        The plant, unconnected: a :class:`~workbench.core.protocols.Connectable`
        one is connected here, when the run starts. Whatever happens, every
        heater ends at zero (confirmed by reading back on a real-time plant)
        and ``stop(success)`` is called.
    loop : InnerLoop
        The inner loop (control law (16), observer (20), N).
    qfilter : QFilter
        The zero-phase Q-filter.
    learning : LearningFilter or None
        The learning filter L (None: a ``law`` that uses none; recorded as null).
    reference : Reference
        The reference of every trial, K.
    disturbances : DisturbanceSettings, optional
        The disturbances of Section V (defaults: as in the paper).
    settings : TrialSettings, optional
        Number of trials, threshold, actuator limits, interlocks, cool-down.
    out : path-like or RunStore, optional
        A run folder (made; must not hold a run already), or a store already
        opened on one, in which everything is
        saved as it goes: ``config.json``, ``designs.json`` and every trial
        (:class:`~workbench.runfolder.RunStore`); a real-time plant's samples
        are streamed as they arrive. Not with ``store`` or ``resume``.
    config : mapping, optional
        Extra entries for ``config.json`` (plant, design, backend, ...).
    designs : mapping, optional
        The designs, for ``designs.json``.
    store : RunStore, optional
        Each trial is written to it as soon as it is complete.
    progress : callable, optional
        Called as ``progress(trial, K)`` after each trial.
    reporter : RunProgress, optional
        Progress lines per sample (throttled), per trial and during cool-downs.
    resume : path-like, optional
        A run folder of an interrupted run with the same settings: its complete
        trials are kept, a partial one is dropped, and the run continues from
        the trial after the last complete one with the learning state ``v``
        restored from it. The noise of trial k depends on the seed and k only,
        so the result is that of an uninterrupted run.
    law : LearningLaw, optional
        The learning law that gives each trial's v from the one before
        (:mod:`workbench.laws`); default the paper's ``Q(v + L e)`` with
        ``qfilter`` and ``learning``. Recorded in ``config.json`` as ``law``.
    on_switch_off : callable, optional
        Called once, on every way the run ends, with how a real-time plant's
        heaters were left (:class:`~workbench.runner.persample.HeatersOff`: the closing
        line of ``workbench run``); never for a plant that is not real-time.

    Returns
    -------
    TrialRun
        The trials and their numbers (with those of a resumed folder), with
        ``run_dir`` set if the run was saved. If a trial raises (an interlock,
        a plant fault, Ctrl-C), the exception propagates, its message naming
        the trial (or cool-down) and the sample, and the store keeps every
        completed trial, with the reason in ``status.json``. If the switch-off
        fails too, a :class:`~workbench.runner.persample.SwitchOffFailed` names both.

    Notes
    -----
    A plant with the :class:`~workbench.plants.protocol.KeepAlive` capability
    has its device's watchdog fed from a thread of the runner
    (:class:`~workbench.runner.keepalive.Feeder`) from ``connect`` until ``stop``,
    whenever no trial is writing: before the first sample, while a trial is
    recorded and the next input computed, and in the cool-downs. The heaters of
    a real-time plant are switched off (confirmed) as soon as each trial ends.
    """
    disturbances = disturbances or DisturbanceSettings()
    settings = settings or TrialSettings()
    if sum(x is not None for x in (out, store, resume)) > 1:
        raise ValueError("give one of out, store and resume")
    info = plant.describe()
    realtime = isinstance(plant, RealTime)
    descriptions = signal_descriptions(info, realtime)
    result: TrialRun | None = None
    sink: _Sink | None = None
    feeder: Feeder | None = None
    froze = False
    connected = False
    phase: str | None = None  # where a fault is named: "trial 3", "the cool-down after trial 2"
    back: np.ndarray | None = None  # the heat flows read back at the last switch-off
    off_failure: BaseException | None = None  # the switch-off after a trial failed
    try:  # from the start: the plant is stopped whatever goes wrong
        ch = Channels(plant, loop, disturbances.segment)
        ts = loop.model.sample_time
        if abs(reference.sample_time - ts) > 1e-9 * ts:
            raise OptionError(
                "reference", f"a reference sampled at {ts:g} s", reference.sample_time
            )
        check_limits(settings, disturbances)
        r = np.asarray(reference.values, float)
        p = r.size
        limit_work(settings.trials, p)
        law = law if law is not None else _paper_law(loop, qfilter, learning, p, settings)
        run_config = {
            **dict(config or {}),
            "plant": info.name,
            "plant_details": info.details,
            "plant_simulated": info.simulated,
            "plant_realtime": realtime,
            "noise_added": info.simulated,
            "trials": settings.to_dict(),
            "disturbances": disturbances.to_dict(),
            "reference": {"source": reference.source, "samples": reference.samples},
            "sample_time": loop.model.sample_time,
            "inner_loop": {"N": float(loop.N[0, 0]), "Ks": loop.Ks, "KL": loop.KL},
            "qfilter": {"order": qfilter.order, "cutoff_hz": qfilter.cutoff_hz},
            "learning_filter": None if learning is None else learning.coefficients,
            "law": law.describe(),
        }
        done: list[Trial] = []
        if resume is not None:
            store, done = _reopen(resume, run_config, r)
        elif out is not None:
            from ..runfolder import RunStore

            # a RunStore the caller opened (and so owns) before its design, or a folder
            store = out if isinstance(out, RunStore) else RunStore(out)
            store.write_config(run_config)
            store.write_designs(dict(designs or {}))
        dist = Disturbances(
            disturbances, settings.trials, p, ts, len(ch.heat), loop.model.input_segment
        )
        result = TrialRun(ch.name, settings, list(done))
        guard = Interlocks(settings.interlocks, info)
        lo, hi = settings.limits
        run = _engine(plant, loop, ch, settings, p, guard)
        sink = _Sink(store, descriptions, stream=realtime)
        v = np.zeros(p)
        if done:
            v = _restore_input(law, done)
        feeder = Feeder(plant)
        froze = _freeze_heap(realtime)  # before the watchdog is armed: the design's heap
        if isinstance(plant, Connectable):
            plant.connect()  # after the design and the checks: only now is there a run
        connected = True
        feeder.start()  # the device's watchdog fed from here until the plant is stopped
        first = len(done) + 1
        for k in range(first, settings.trials + 1):
            phase = f"the wait before trial {k}"
            interrupt.check()
            feeder.check()
            if realtime and k > 1 and not info.simulated:
                phase = f"the cool-down after trial {k - 1}"
                report = reporter.cooldown if reporter is not None else None
                rt: Any = plant  # RealTime
                off = off_inputs(ch)
                cool_down(rt, info, settings.cooldown, guard, off, k - 1, report, tick=feeder.check)
            d = dist.trial(k)
            w = r + v
            sink.begin(k)
            on_sample = _streamer(k, sink, reporter, r, w, v, d, ch, disturbances, info, realtime)
            phase = f"trial {k}"
            # the samples go to disk in the plant's spare time; no collector pause mid-trial;
            # the trial's commands feed the watchdog every sample: no keep-alive among them
            with _no_gc(realtime), feeder.paused(), idle_work(sink.idle):
                res = run(w, ch.exogenous(d), d.noise, on_sample)
                if realtime:  # at once: nothing stays on while the trial is recorded
                    phase = f"the switch-off after trial {k}"
                    back, off_failure = _switch_off_now(plant)
            trial = _trial(k, res, r, w, v, d, ts, lo, hi, disturbances, info, realtime)
            result.trials.append(trial)
            sink.end(trial)  # the trial is kept, whether the switch-off failed or not
            if off_failure is not None:
                raise off_failure
            phase = None
            if reporter is not None:
                reporter.trial(trial, settings.trials)
            if progress is not None:
                progress(trial, settings.trials)
            v = _next_input(law, trial)  # a redesign may take seconds: the feeder feeds
    except BaseException as exc:
        last, off_error = _safe_exit(plant, feeder, realtime and connected, success=False)
        _thaw_heap(froze)
        back = last if last is not None else back
        if phase is not None:
            locate(exc, phase)
        if realtime and on_switch_off is not None:
            on_switch_off(_heaters_off(back, off_error, connected, info.name))
        if sink is not None:
            with shielded(), contextlib.suppress(BaseException):  # the interrupt, raised again
                sink.flush()  # by its deferred write, is this one: the status is written below
        interrupted = isinstance(exc, KeyboardInterrupt)
        if interrupted:
            interrupt.clear()  # acted on here: the next run of a library user starts clean
        if store is not None:
            ndone = len(result.trials) if result is not None else 0
            message = (
                f"after {ndone} complete trials" if interrupted else f"{type(exc).__name__}: {exc}"
            )
            if off_error is not None:
                message += f"; switching off failed: {off_error}"
            store.close("interrupted" if interrupted and off_error is None else "failed", message)
        if off_error is not None and exc is not off_failure:
            raise SwitchOffFailed(info.name, exc, off_error) from exc
        raise  # (a failed switch-off that failed again is said once)
    _, off_error = _safe_exit(plant, feeder, False, success=True)
    _thaw_heap(froze)
    if realtime and on_switch_off is not None:
        on_switch_off(_heaters_off(back, off_error, connected, info.name))
    if off_error is not None:
        if store is not None:
            store.close("failed", f"{type(off_error).__name__}: {off_error}")
        raise off_error
    if store is not None:
        store.close("complete")
        result.run_dir = Path(store.path)
    return result


def _paper_law(loop, qfilter, learning, p, settings):  # type: ignore[no-untyped-def]
    """The paper's law (25) ``Q(v + L e)``: the default of :func:`run_trials`."""
    from ..laws import LawContext, PaperLaw

    return PaperLaw(LawContext(loop, max(p, 2), settings.limits, qfilter, learning))


def _next_input(law: LearningLaw, trial: Trial) -> np.ndarray:
    """The next trial's v from the signals ``law`` declares it needs (:mod:`workbench.laws`)."""
    missing = [name for name in law.needs if name not in trial.signals]
    if missing:
        raise OptionError("law", f"a law that needs no {missing[0]} on this plant", law.name)
    v = np.asarray(law.next_input({n: trial.signals[n] for n in law.needs}), float)
    if v.shape != trial.signals["v"].shape or not np.all(np.isfinite(v)):
        raise RunFailure(f"learning law {law.name}: no finite input for trial {trial.k + 1}")
    return v


def _restore_input(law: LearningLaw, done: Sequence[Trial]) -> np.ndarray:
    """The input after the trials of a resumed folder: a law with state (one that has
    ``restore``) rebuilds it from all of them, any other needs only the last."""
    restore = getattr(law, "restore", None)
    if restore is None:
        return _next_input(law, done[-1])
    for trial in done:
        missing = [name for name in law.needs if name not in trial.signals]
        if missing:
            raise OptionError("law", f"a law that needs no {missing[0]} on this plant", law.name)
    v = np.asarray(restore([{n: t.signals[n] for n in law.needs} for t in done]), float)
    if v.shape != done[-1].signals["v"].shape or not np.all(np.isfinite(v)):
        raise RunFailure(f"learning law {law.name}: no finite input for trial {done[-1].k + 1}")
    return v


def _freeze_heap(realtime: bool) -> bool:
    """Before a real-time run: move every object into the collector's permanent
    generation (:func:`gc.freeze`), so that the collections of the run scan only what
    the run makes.

    A full collection of the heap a design leaves (cvxpy, CasADi) takes seconds on a
    loaded machine (2.7 s measured) and holds the GIL all along: the keep-alive thread
    could not feed the device's watchdog meanwhile. Not collected first, for the same
    reason (the design's garbage waits until the run ends: :func:`_thaw_heap`). Returns
    whether it froze (a heap frozen by the caller is left as it is).
    """
    if not realtime or gc.get_freeze_count():
        return False
    gc.freeze()
    return True


def _thaw_heap(froze: bool) -> None:
    """Undo :func:`_freeze_heap`: the objects go back to the oldest generation (and the
    design's garbage is collected with it, once the plant is stopped)."""
    if froze:
        gc.unfreeze()


@contextlib.contextmanager
def _no_gc(realtime: bool):
    """No cyclic garbage collection within a real-time trial (its pauses take tens of ms);
    what piled up is collected after the trial, in the cool-down's time (quick: the heap
    of before the run is frozen, :func:`_freeze_heap`)."""
    was = gc.isenabled()
    if realtime:
        gc.disable()
    try:
        yield
    finally:
        if realtime and was:
            gc.enable()
            gc.collect()


def _safe_exit(
    plant: Plant, feeder: Feeder | None, realtime: bool, success: bool
) -> tuple[np.ndarray | None, BaseException | None]:
    """No more keep-alives, every heater to zero (confirmed on a real-time plant),
    then ``stop(success)``.

    Nothing here is cut short by Ctrl-C or SIGTERM. Returns the heat flows read
    back (None if no switch-off was made) and the first failure (to be raised by
    the caller once the reason is recorded), None if all went well.
    """
    failure: BaseException | None = None
    back = None
    with shielded():
        if feeder is not None:
            feeder.stop()  # nothing keeps the device alive once the run lets go of it
        if realtime:
            try:
                back = switch_off(plant)
            except BaseException as exc:  # noqa: BLE001 - recorded and raised by the caller
                failure = exc
        try:
            plant.stop(success=success and failure is None)
        except BaseException as exc:  # noqa: BLE001
            failure = failure or exc
    return back, failure


def _switch_off_now(plant: Plant) -> tuple[np.ndarray | None, BaseException | None]:
    """:func:`switch_off`, not cut short by a signal; its failure returned, not raised."""
    with shielded():
        try:
            return switch_off(plant), None
        except Exception as exc:  # noqa: BLE001 - raised by the caller once the trial is kept
            return None, exc


def _heaters_off(
    back: np.ndarray | None, failure: BaseException | None, connected: bool, plant: str
) -> HeatersOff:
    """How the run left the heaters, for :class:`HeatersOff`'s closing line."""
    if failure is not None:
        return HeatersOff.not_confirmed(failure, plant)
    read_back = tuple(float(x) for x in back) if back is not None else ()
    return HeatersOff(True, read_back=read_back, connected=connected)


def _streamer(
    k: int,
    sink: _Sink,
    reporter: RunProgress | None,
    r: np.ndarray,
    w: np.ndarray,
    v: np.ndarray,
    d: TrialDisturbance,
    ch: Channels,
    disturbances: DisturbanceSettings,
    info: PlantInfo,
    realtime: bool,
):
    """The per-sample callback: one complete sample into the run folder and the progress."""
    if not (sink.stream or (reporter is not None and realtime)):
        return None
    measured = not info.simulated
    heat = d.heat_flows[:, disturbances.segment - 1]
    late = 0

    def on_sample(i: int, core: dict[str, float]) -> None:
        nonlocal late
        late += int(core["late"])
        values = {
            "time": core["time"],
            "reference": float(r[i]),
            "w": float(w[i]),
            "v": float(v[i]),
            "u": core["u"],
            "u_demand": core["u_demand"],
            "y_measured": core["y_measured"],
            "e_measured": float(r[i] - core["y_measured"]),
            "disturbance_heat_flow": float(heat[i]),
            "theta_a": core["theta_a"],
        }
        if not measured:
            values["y"] = core["y"]
            values["e"] = float(r[i] - core["y"])
            values["noise"] = float(d.noise[i])
        if realtime:
            values["late"] = core["late"]
            values.update({n: val for n, val in core.items() if n.startswith("applied_")})
        sink.sample(k, values)
        if reporter is not None:
            powers = {
                name: core[f"applied_{name}"]
                if np.isfinite(core[f"applied_{name}"])
                else core[f"command_{name}"]
                for name in ch.actuator_names
            }
            reporter.sample(k, i, core["y_measured"], float(r[i]), powers, late)

    return on_sample


def _trial(
    k: int,
    res: dict[str, np.ndarray],
    r: np.ndarray,
    w: np.ndarray,
    v: np.ndarray,
    d: TrialDisturbance,
    ts: float,
    lo: float,
    hi: float,
    disturbances: DisturbanceSettings,
    info: PlantInfo,
    realtime: bool,
) -> Trial:
    """The record of trial ``k`` from what the engine returned."""
    p = r.size
    y, u, demand, y_meas = res["y"], res["u"], res["u_demand"], res["y_measured"]
    measured = not info.simulated
    e_meas = r - y_meas
    saturated = int(np.count_nonzero((demand < lo) | (demand > hi)))
    if measured:
        signals = {
            "time": res["time"] if realtime else np.arange(p) * ts,
            "reference": r,
            "w": w,
            "v": v,
            "u": u,
            "u_demand": demand,
            "y_measured": y_meas,
            "e_measured": e_meas,
            "disturbance_heat_flow": d.heat_flows[:, disturbances.segment - 1],
            "theta_a": res["theta_a"] if realtime else d.theta_a,
        }
        metrics = _metrics(e_meas, e_meas, u, saturated)
    else:
        e = r - y
        signals = {
            "time": res["time"] if realtime else np.arange(p) * ts,
            "reference": r,
            "w": w,
            "v": v,
            "u": u,
            "u_demand": demand,
            "y": y,
            "y_measured": y_meas,
            "e": e,
            "e_measured": e_meas,
            "disturbance_heat_flow": d.heat_flows[:, disturbances.segment - 1],
            "theta_a": res["theta_a"] if realtime else d.theta_a,
            "noise": d.noise,
        }
        metrics = _metrics(e, e_meas, u, saturated)
    if realtime:
        signals["late"] = res["late"]
        names = [s.name for s in info.inputs if s.kind == "actuator"]
        for j, name in enumerate(names):
            signals[f"applied_{name}"] = res["applied"][:, j]
        metrics["late"] = int(np.count_nonzero(res["late"]))
        metrics["duration"] = float(res["time"][-1] + ts) if p else 0.0
    return Trial(k, signals, metrics)


def _reopen(
    path: str | os.PathLike[str], run_config: Mapping[str, object], r: np.ndarray
) -> tuple[RunStore, list[Trial]]:
    """Take an interrupted run folder over; return its store and its complete trials.

    Raises
    ------
    OptionError
        ``resume``: not a run folder, a complete run, trials not 1..j, or
        settings that differ from this run's.
    """
    store, stored = take_over(path, run_config, lambda first: np.array_equal(first["reference"], r))
    trials = [
        Trial(k, dict(sig), dict(stored.metrics[k]))
        for k, sig in zip(stored.trial_numbers, stored.trials, strict=True)
    ]
    for t in trials:
        t.metrics["saturated"] = int(t.metrics["saturated"])
    return store, trials


def take_over(
    path: str | os.PathLike[str],
    run_config: Mapping[str, object],
    same_reference: Callable[[Mapping[str, np.ndarray]], bool],
) -> tuple[RunStore, StoredRun]:
    """Check that the run folder ``path`` can be resumed as this run; take it over.

    ``same_reference`` says whether the signals of the folder's first trial have
    this run's reference. Used by the SISO and the MIMO runs.

    Returns
    -------
    RunStore, StoredRun
        The store (now this process's) and what the folder had completed.

    Raises
    ------
    OptionError
        ``resume``: not a run folder, a damaged trial in it (a torn last one apart), a
        complete run, trials not 1..j, another reference, settings that differ from
        ``run_config``, a symbolic link in it, or a live owner.
    """
    from ..runfolder import RunStore, load_run

    folder = Path(path)
    if not (folder / "config.json").is_file():
        raise OptionError("resume", "a run folder (with config.json)", str(path))
    stored = load_run(folder)
    stored.require_intact("resume")  # a damaged trial: refused, nothing deleted
    if stored.status.get("status") == "complete":
        raise OptionError("resume", "a run folder of a run that did not complete", str(path))
    _same_run(stored.config, run_config, str(path))
    if stored.trial_numbers != list(range(1, len(stored.trial_numbers) + 1)):
        raise OptionError("resume", "a run folder whose complete trials are 1, 2, ...", str(path))
    if stored.trial_numbers and not same_reference(stored.trials[0]):
        raise OptionError("resume", "a run folder with the same reference", str(path))
    try:  # take the folder over: its owner must be dead; a partial trial is dropped
        store = RunStore.resume(folder)
    except OptionError as exc:
        raise OptionError("resume", exc.allowed, exc.value) from None
    completed = store.completed
    return store, (completed if completed is not None else stored)


#: Entries of config.json that must match for a run to be resumed.
_RESUME_KEYS = (
    "plant",
    "trials",
    "disturbances",
    "reference",
    "sample_time",
    "qfilter",
    "learning_filter",
    "inner_loop",
)


def _same_run(old: Mapping[str, object], new: Mapping[str, object], path: str) -> None:
    from ..core.jsonio import to_jsonable

    def norm(x: object) -> object:
        return json.loads(json.dumps(to_jsonable(x), default=str))

    for key in _RESUME_KEYS:
        a, b = norm(old.get(key)), norm(new.get(key))
        if key == "trials" and isinstance(a, dict) and isinstance(b, dict):
            # safety settings and the choice of path may change when a run is resumed
            for free in ("interlocks", "cooldown", "fast"):
                a.pop(free, None)
                b.pop(free, None)
        if not _close(a, b):
            raise OptionError(
                "resume", f"a run folder with the same settings ({key} differs)", path
            )


def _close(a: object, b: object) -> bool:
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_close(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_close(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float | int) and isinstance(b, float | int) and not isinstance(a, bool):
        return a == b or abs(a - b) <= 1e-9 * max(abs(a), abs(b))
    return a == b


def run_to_folder(out: str | os.PathLike[str] | RunStore, *args: Any, **kwargs: Any) -> TrialRun:
    """:func:`run_trials` with everything saved as it goes in the run folder ``out``.

    ``run_to_folder(out, plant, loop, ...)`` is ``run_trials(plant, loop, ..., out=out)``:
    the other arguments (and ``config``, ``designs``, ``progress``) are those of
    :func:`run_trials`.

    Returns
    -------
    TrialRun
        With ``run_dir`` set to the folder.
    """
    return run_trials(*args, out=out, **kwargs)
