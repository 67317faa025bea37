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

One runner for any number of channels: with m heaters and m sensors (the loop's
channel set) ``y_ref``, ``v``, ``e`` are (P, m), L is the m x m matrix of FIR
filters and Q acts on every channel; the disturbing element may then be one of
the controlled heaters (its heat flow adds to the command there). The lifted
path is the fast path of one channel; m channels run sample by sample, with
the same interlocks on every heater and sensor, cool-down, streaming, resume
and confirmed safe exit. The records are in :mod:`workbench.runner.records`,
persistence in :mod:`workbench.runner.persist`, the way out in
:mod:`workbench.runner.safety`.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..control.lifted import LiftedLoop, markov
from ..core import defaults, interrupt
from ..core.clock import idle_work
from ..core.errors import OptionError, PlantFault, RunFailure
from ..core.protocols import Connectable, LinearModelSource, Plant, PlantInfo, RealTime
from ..signals.disturbances import Disturbances, DisturbanceSettings, TrialDisturbance
from .cooldown import cool_down
from .interlocks import Interlocks
from .keepalive import Feeder
from .persample import (
    Channels,
    HeatersOff,
    PerSampleLoop,
    SwitchOffFailed,
    locate,
    off_inputs,
    shielded,
)
from .persist import Sink, limit_work, reopen, run_bytes, take_over
from .records import (
    CHANNEL_SIGNALS,
    METRICS,
    SIGNALS,
    RunSettings,
    Trial,
    TrialRun,
    TrialSettings,
    metrics_of,
    signal_descriptions,
)
from .safety import (
    check_limits,
    freeze_heap,
    heaters_off,
    no_gc,
    safe_exit,
    switch_off_now,
    thaw_heap,
)

if TYPE_CHECKING:
    from ..control.innerloop import InnerLoop
    from ..control.learning import LearningFilter
    from ..control.qfilter import QFilter
    from ..laws import LearningLaw
    from ..runfolder import RunStore
    from ..signals.reference import MimoReference, Reference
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
    "signal_descriptions",
    "channel_noise",
]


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
    run = _engine(plant, loop, ch, settings, np.asarray(w).shape[0], guard)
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
    """The lifted path for one channel of a linear simulated plant, else sample by sample."""
    fast = settings.fast and ch.siso and not isinstance(plant, RealTime)
    if fast and isinstance(plant, LinearModelSource):
        if not np.any(plant.discrete_model().x0):  # superposition needs the zero start
            lifted = LiftedLoop(plant, loop, ch, settings.limits, p)
            return _Lifted(
                lifted, ch, guard, PerSampleLoop(plant, loop, ch, settings.limits, guard)
            )
    return PerSampleLoop(plant, loop, ch, settings.limits, guard)


def channel_noise(d: TrialDisturbance, settings: DisturbanceSettings, k: int, m: int) -> np.ndarray:
    """The noise of every sensor in trial ``k``: (P,) for one, (P, m) for m sensors.

    Sensor j of trial k from the generator of trial k (its draws j P .. (j+1) P - 1):
    sensor 1 takes exactly the noise of the single-channel trial.
    """
    if m == 1:
        return d.noise
    p = d.noise.size
    rng = np.random.default_rng(np.random.SeedSequence(settings.seed, spawn_key=(k,)))
    return settings.noise_std * rng.standard_normal((m, p)).T


def _run_config(
    plant: Plant,
    loop: InnerLoop,
    qfilter: QFilter,
    learning: LearningFilter | None,
    reference: Reference | MimoReference,
    disturbances: DisturbanceSettings,
    settings: TrialSettings,
    law: LearningLaw,
    config: Mapping[str, object] | None,
) -> dict[str, object]:
    """What ``config.json`` records of a run (the entries a resume must match among them)."""
    info = plant.describe()
    model = loop.model
    out: dict[str, object] = {
        **dict(config or {}),
        "plant": info.name,
        "plant_details": info.details,
        "plant_simulated": info.simulated,
        "plant_realtime": isinstance(plant, RealTime),
        "noise_added": info.simulated,
        "channels": {"inputs": list(model.input_names), "outputs": list(model.output_names)},
        "trials": settings.to_dict(),
        "disturbances": disturbances.to_dict(),
        "reference": {"source": reference.source, "samples": reference.samples},
        "sample_time": model.sample_time,
        "qfilter": {
            "order": qfilter.order,
            "cutoff_hz": qfilter.cutoff_hz,
            "padding": qfilter.padding,
        },
        "law": law.describe(),
    }
    if loop.siso:
        out["inner_loop"] = {"N": float(loop.N[0, 0]), "Ks": loop.Ks, "KL": loop.KL}
        out["learning_filter"] = None if learning is None else learning.coefficients
    else:
        out["kind"] = "mimo"
        out["model"] = {
            "order": model.model.order,
            "input_segments": list(model.input_segments),
            "output_segments": list(model.output_segments),
        }
        out["inner_loop"] = {"N": loop.N, "Ks": loop.Ks, "KL": loop.KL}
        out["learning_filter"] = (
            None if learning is None else {"powers": learning.powers, "taps": learning.coefficients}
        )
    return out


def _check_reference(reference: Reference | MimoReference, loop: InnerLoop) -> np.ndarray:
    """The reference values, (P,) for one channel or (P, m); refused if they do not fit."""
    ts = loop.model.sample_time
    if abs(reference.sample_time - ts) > 1e-9 * ts:
        raise OptionError("reference", f"a reference sampled at {ts:g} s", reference.sample_time)
    r = np.asarray(reference.values, float)
    m = loop.m
    if m == 1 and r.ndim == 2 and r.shape[1] == 1:
        r = r[:, 0]  # one channel: (P,), as stored
    if (m == 1 and r.ndim != 1) or (m > 1 and (r.ndim != 2 or r.shape[1] != m)):
        got = 1 if r.ndim == 1 else r.shape[1]
        raise OptionError("reference", f"{m} channels, as the loop has", got)
    return r


def run_trials(
    plant: Plant,
    loop: InnerLoop,
    qfilter: QFilter,
    learning: LearningFilter | None,
    reference: Reference | MimoReference,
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
    reference : Reference or MimoReference
        The reference of every trial, K: (P,) for one channel, (P, m) for the
        m channels of ``loop``.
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
    m = loop.m
    descriptions = signal_descriptions(info, realtime, m)
    result: TrialRun | None = None
    sink: Sink | None = None
    feeder: Feeder | None = None
    froze = False
    connected = False
    phase: str | None = None  # where a fault is named: "trial 3", "the cool-down after trial 2"
    back: np.ndarray | None = None  # the heat flows read back at the last switch-off
    off_failure: BaseException | None = None  # the switch-off after a trial failed
    try:  # from the start: the plant is stopped whatever goes wrong
        ch = Channels(plant, loop, disturbances.segment)
        ts = loop.model.sample_time
        r = _check_reference(reference, loop)
        if learning is not None and learning.m != m:
            raise OptionError("learning", f"a learning filter of {m} channels", learning.m)
        if learning is not None and m == 1 and learning.coefficients.ndim == 3:
            learning = type(learning)(learning.coefficients[:, 0, 0], learning.powers)  # 1x1
        check_limits(settings, disturbances)
        p = r.shape[0]
        limit_work(settings.trials, p, m)
        law = law if law is not None else _paper_law(loop, qfilter, learning, p, settings)
        run_config = _run_config(
            plant, loop, qfilter, learning, reference, disturbances, settings, law, config
        )
        done: list[Trial] = []
        if resume is not None:
            store, done = reopen(resume, run_config, r)
        elif out is not None:
            from ..runfolder import RunStore

            # a RunStore the caller opened (and so owns) before its design, or a folder
            store = out if isinstance(out, RunStore) else RunStore(out)
            store.write_config(run_config)
            store.write_designs(dict(designs or {}))
        dist = Disturbances(disturbances, settings.trials, p, ts, len(ch.heat), ch.clear)
        result = TrialRun(ch.name, settings, list(done))
        guard = Interlocks(settings.interlocks, info)
        lo, hi = settings.limits
        run = _engine(plant, loop, ch, settings, p, guard)
        sink = Sink(store, descriptions, stream=realtime)
        v = _restore_input(law, done) if done else np.zeros(r.shape)
        feeder = Feeder(plant)
        froze = freeze_heap(realtime)  # before the watchdog is armed: the design's heap
        if isinstance(plant, Connectable):
            plant.connect()  # after the design and the checks: only now is there a run
        connected = True
        feeder.start()  # the device's watchdog fed from here until the plant is stopped
        for k in range(len(done) + 1, settings.trials + 1):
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
            d = TrialDisturbance(d.heat_flows, d.theta_a, channel_noise(d, disturbances, k, m))
            w = r + v
            sink.begin(k)
            on_sample = _streamer(k, sink, reporter, r, w, v, d, ch, disturbances, info, realtime)
            phase = f"trial {k}"
            # the samples go to disk in the plant's spare time; no collector pause mid-trial;
            # the trial's commands feed the watchdog every sample: no keep-alive among them
            with no_gc(realtime), feeder.paused(), idle_work(sink.idle):
                res = run(w, ch.exogenous(d), d.noise, on_sample)
                if realtime:  # at once: nothing stays on while the trial is recorded
                    phase = f"the switch-off after trial {k}"
                    back, off_failure = switch_off_now(plant)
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
        last, off_error = safe_exit(plant, feeder, realtime and connected, success=False)
        thaw_heap(froze)
        back = last if last is not None else back
        if phase is not None:
            locate(exc, phase)
        if realtime and on_switch_off is not None:
            on_switch_off(heaters_off(back, off_error, connected, info.name))
        if sink is not None:
            with shielded(), contextlib.suppress(BaseException):  # the interrupt, raised again
                sink.flush()  # by its deferred write, is this one: the status is written below
        _record_failure(store, exc, result, off_error)
        if off_error is not None and exc is not off_failure:
            raise SwitchOffFailed(info.name, exc, off_error) from exc
        raise  # (a failed switch-off that failed again is said once)
    _, off_error = safe_exit(plant, feeder, False, success=True)
    thaw_heap(froze)
    if realtime and on_switch_off is not None:
        on_switch_off(heaters_off(back, off_error, connected, info.name))
    if off_error is not None:
        if store is not None:
            store.close("failed", f"{type(off_error).__name__}: {off_error}")
        raise off_error
    if store is not None:
        store.close("complete")
        result.run_dir = Path(store.path)
    return result


def _record_failure(
    store: RunStore | None,
    exc: BaseException,
    result: TrialRun | None,
    off_error: BaseException | None,
) -> None:
    """Say in ``status.json`` how the run ended (interrupted or failed, and why)."""
    interrupted = isinstance(exc, KeyboardInterrupt)
    if interrupted:
        interrupt.clear()  # acted on here: the next run of a library user starts clean
    if store is None:
        return
    ndone = len(result.trials) if result is not None else 0
    message = f"after {ndone} complete trials" if interrupted else f"{type(exc).__name__}: {exc}"
    if off_error is not None:
        message += f"; switching off failed: {off_error}"
    store.close("interrupted" if interrupted and off_error is None else "failed", message)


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


def _streamer(
    k: int,
    sink: Sink,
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

    def on_sample(i: int, core: dict[str, Any]) -> None:
        nonlocal late
        late += int(core["late"])
        values: dict[str, Any] = {
            "time": core["time"],
            "reference": _value(r[i]),
            "w": _value(w[i]),
            "v": _value(v[i]),
            "u": core["u"],
            "u_demand": core["u_demand"],
            "y_measured": core["y_measured"],
            "e_measured": _value(r[i] - core["y_measured"]),
            "disturbance_heat_flow": float(heat[i]),
            "theta_a": core["theta_a"],
        }
        if not measured:
            values["y"] = core["y"]
            values["e"] = _value(r[i] - core["y"])
            values["noise"] = _value(d.noise[i])
        if realtime:
            values["late"] = core["late"]
            values.update({n: val for n, val in core.items() if n.startswith("applied_")})
        if not ch.siso:  # one value per channel, as the run folder stores them
            for name in CHANNEL_SIGNALS:
                if name in values:
                    column = values.pop(name)
                    values.update({f"{name}_{j + 1}": float(x) for j, x in enumerate(column)})
        sink.sample(k, values)
        if reporter is not None:
            powers = {
                name: core[f"applied_{name}"]
                if np.isfinite(core[f"applied_{name}"])
                else core[f"command_{name}"]
                for name in ch.actuator_names
            }
            reporter.sample(k, i, core["y_measured"], _value(r[i]), powers, late)

    return on_sample


def _value(x: Any) -> Any:
    """One sample of a signal: a float for one channel, the array of m channels."""
    return float(x) if np.ndim(x) == 0 else x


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
    """The record of trial ``k`` from what the engine returned (signals (P,) or (P, m))."""
    p = r.shape[0]
    y, u, demand, y_meas = res["y"], res["u"], res["u_demand"], res["y_measured"]
    measured = not info.simulated
    e_meas = r - y_meas
    hit = (demand < lo) | (demand > hi)
    saturated = int(np.count_nonzero(hit)) if r.ndim == 1 else np.count_nonzero(hit, axis=0)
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
        metrics = metrics_of(e_meas, e_meas, u, saturated)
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
        metrics = metrics_of(e, e_meas, u, saturated)
    if realtime:
        signals["late"] = res["late"]
        names = [s.name for s in info.inputs if s.kind == "actuator"]
        for j, name in enumerate(names):
            signals[f"applied_{name}"] = res["applied"][:, j]
        metrics["late"] = int(np.count_nonzero(res["late"]))
        metrics["duration"] = float(res["time"][-1] + ts) if p else 0.0
    return Trial(k, signals, metrics)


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
