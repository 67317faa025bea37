"""The per-sample trial: the inner loop driving a plant one sample after another.

This is the engine of :mod:`workbench.runner.trials` for every plant that does not
offer its linear model (FMUs, rigs, the per-sample check of the lifted path)
and for every real-time plant. Each sample ``i`` of a trial:

1. the reading of sample ``i`` is checked by the interlocks
   (:class:`~workbench.runner.interlocks.Interlocks`), with the synthetic noise added
   to the measured output of a *simulated* plant only;
2. the control law (16) gives the demand, clipped to the actuator limits of
   the trial settings; the observer (20) takes the applied u and the measured y;
3. the command (every plant input) is checked by the interlocks *before* it is
   sent: a command outside its plausible range is never sent;
4. the plant takes it: ``step`` for a simulated plant, ``step_timed`` for a
   real-time one (:class:`~workbench.core.protocols.RealTime`: it writes the
   command, waits for the absolute deadline ``t0 + (i+1) T_s`` of its clock and
   reads the sensors; the sample records the plant's timestamps, the inputs
   read back and whether the deadline was missed, and the runner's own time
   from the reading before to this command, ``runner_time``);
5. the sample is handed to ``on_sample`` (queued for the writer thread that
   streams it into the run folder and writes its progress line,
   :mod:`workbench.runner.writer`) as soon as it is complete.

:func:`switch_off` and :func:`shielded` are the safe way out that the runner
takes on every exit; :class:`HeatersOff` says how it left the heaters (the
closing line of ``workbench run``), :class:`SwitchOffFailed` is the one error
of a run whose way out failed too (naming both), and :func:`locate` names the
trial (or cool-down) of a fault in its message.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core import defaults, interrupt
from ..core.errors import CommunicationError, OptionError, PlantFault
from ..core.protocols import Plant, PlantInfo, RealTime
from ..signals.disturbances import TrialDisturbance
from .interlocks import Interlocks

if TYPE_CHECKING:
    from ..control.innerloop import InnerLoop

__all__ = [
    "Channels",
    "PerSampleLoop",
    "switch_off",
    "shielded",
    "off_inputs",
    "HeatersOff",
    "SwitchOffFailed",
    "locate",
]


class Channels:
    """Where the controlled inputs, the ambient input, the disturbing input and y are.

    For one channel ``u`` and ``y`` are the column indices of the controlled
    heater and the measured sensor (int), for m channels arrays of m indices; a
    disturbing element that is one of m controlled heaters adds its heat flow to
    what the controller commands there (an unknown input disturbance).
    """

    def __init__(self, plant: Plant, loop: InnerLoop, disturbance_segment: int) -> None:
        info = plant.describe()
        names = [s.name for s in info.inputs]
        outs = [s.name for s in info.outputs]
        model = loop.model
        self.siso = bool(loop.siso)
        self.heat = {int(n.split("_")[1]): i for i, n in enumerate(names) if n.startswith("Qdot_")}
        # the disturbance first: a segment the plant does not have is a bad setting of it
        if self.siso:
            bad = disturbance_segment == model.input_segment
            allowed = f"a segment from 1 to {len(self.heat)} other than the controlled "
            allowed += f"{model.input_segment}"
        else:
            bad, allowed = False, f"a segment from 1 to {len(self.heat)}"
        if disturbance_segment not in self.heat or bad:
            raise OptionError("disturbance_segment", allowed, disturbance_segment)
        for name in (*model.input_names, "theta_a"):
            if name not in names:
                raise OptionError("plant", f"a plant with an input {name}", info.name)
        for name in model.output_names:
            if name not in outs:
                raise OptionError("plant", f"a plant with an output {name}", info.name)
        if abs(info.sample_time - model.sample_time) > 1e-9 * model.sample_time:
            raise OptionError(
                "plant", f"a plant with sample time {model.sample_time:g} s", info.sample_time
            )
        self.n_inputs = len(names)
        self.theta_a = names.index("theta_a")
        self.u: Any
        self.y: Any
        if self.siso:
            self.u = names.index(model.input_name)
            self.y = outs.index(model.output_name)
            #: the segment the disturbance model must keep clear of (the controlled one)
            self.clear = model.input_segment
        else:
            self.u = np.array([names.index(n) for n in model.input_names])
            self.y = np.array([outs.index(n) for n in model.output_names])
            self.clear = next(s for s in range(1, len(self.heat) + 2) if s != disturbance_segment)
        self.channels = 1 if self.siso else int(self.u.size)
        self.disturbance = self.heat[disturbance_segment]
        self.actuators = [i for i, s in enumerate(info.inputs) if s.kind == "actuator"]
        self.actuator_names = [info.inputs[i].name for i in self.actuators]
        self.name = info.name

    def exogenous(self, d: TrialDisturbance) -> np.ndarray:
        """Plant inputs of every sample without the control input, shape (P, inputs)."""
        out = np.zeros((d.theta_a.size, self.n_inputs))
        for seg, col in self.heat.items():
            if (not self.siso or col != self.u) and seg - 1 < d.heat_flows.shape[1]:
                out[:, col] = d.heat_flows[:, seg - 1]
        out[:, self.theta_a] = d.theta_a
        return out


def off_inputs(ch: Channels, theta_a: float = 0.0) -> np.ndarray:
    """The plant inputs with every heater at zero (W) and the ambient input ``theta_a`` (K)."""
    out = np.zeros(ch.n_inputs)
    out[ch.theta_a] = theta_a
    return out


#: Called with (sample index, the sample's values) when a sample is complete.
OnSample = Callable[[int, dict[str, float]], None]


class PerSampleLoop:
    """One trial, sample by sample, through the plant protocol.

    Parameters
    ----------
    plant : Plant
        The plant (a :class:`~workbench.core.protocols.RealTime` one is paced by itself).
    loop : InnerLoop
        Control law and observer.
    ch : Channels
        Where the signals are.
    limits : tuple of float
        Actuator limits of the controlled heat flow, W (the control law saturates there).
    guard : Interlocks, optional
        Checked on every reading, command and deadline.
    """

    def __init__(
        self,
        plant: Plant,
        loop: InnerLoop,
        ch: Channels,
        limits: tuple[float, float],
        guard: Interlocks | None = None,
    ) -> None:
        self.plant, self.loop, self.ch, self.limits, self.guard = plant, loop, ch, limits, guard
        info: PlantInfo = plant.describe()
        self.realtime = isinstance(plant, RealTime)
        self.measured = not info.simulated

    def _law(self, w: np.ndarray) -> tuple[Callable, Callable, Callable]:
        """The control law (16), the observer (20) and the limits for a trial with input w.

        One channel: the loop's own scalar law and ``min``/``max`` on floats; m
        channels: ``N w`` of the whole trial at once, the observer as
        ``(A - K_L C) zhat + B u + K_L y`` and the limits on every heater.
        """
        loop = self.loop
        lo, hi = self.limits
        if self.ch.siso:
            return (
                lambda zhat, i: loop.control(zhat, w[i]),
                loop.observe,
                lambda demand: min(max(demand, lo), hi),
            )
        nw = w @ loop.N.T
        gain, a_obs, ba, kl = loop.gain, loop.Aa - loop.KL @ loop.Ca, loop.Ba, loop.KL
        return (
            lambda zhat, i: nw[i] - gain @ zhat,
            lambda zhat, u, ym: a_obs @ zhat + ba @ u + kl @ ym,
            lambda demand: np.clip(demand, lo, hi),
        )

    def __call__(
        self,
        w: np.ndarray,
        exo: np.ndarray,
        noise: np.ndarray,
        on_sample: OnSample | None = None,
    ) -> dict[str, np.ndarray]:
        """Run the trial with input ``w`` (K), exogenous inputs ``exo`` and noise (K).

        Returns
        -------
        dict
            ``y`` (true output, NaN on a measured plant), ``y_measured``, ``u``,
            ``u_demand``; for a real-time plant also ``time`` (s), ``late``
            (0/1), ``applied`` (P, actuators; NaN where not read back),
            ``theta_a`` (the ambient: the sensor of a measured plant) and
            ``runner_time`` (s of wall time from the plant's reading before the
            sample, or its reset, to the sample's command: the control law, the
            observer, the interlocks and the previous sample's hand-over).
        """
        plant, loop, ch, guard = self.plant, self.loop, self.ch, self.guard
        rt, measured = self.realtime, self.measured
        p = w.shape[0]
        shape = (p,) if ch.siso else (p, ch.channels)
        noise = np.zeros(shape) if measured else np.asarray(noise, float)
        y_true = np.full(shape, np.nan)
        y_meas = np.empty(shape)
        u_app = np.empty(shape)
        u_dem = np.empty(shape)
        times = np.arange(p) * loop.model.sample_time
        late = np.zeros(p)
        own = np.zeros(p)
        applied = np.full((p, len(ch.actuators)), np.nan)
        theta_a = exo[:, ch.theta_a].copy()
        zhat = np.zeros(loop.n + loop.m)
        control, observe, clip = self._law(w)
        outputs = np.asarray(plant.reset(), float)
        if rt:
            times[0] = 0.0
            if measured:
                theta_a[0] = float(plant.ambient())  # type: ignore[attr-defined]
        if guard is not None:
            guard.start()
        clock = time.perf_counter
        read_at = clock()
        for i in range(p):
            interrupt.check()  # an interrupt a plant's library swallowed ends the trial here
            y = outputs[ch.y]
            ym = y + noise[i]
            if guard is not None:
                readings = outputs.copy()
                readings[ch.y] = ym
                guard.reading(i, readings)
                guard.timing(i, bool(late[i]))
            if not measured:
                y_true[i] = y
            y_meas[i] = ym
            demand = control(zhat, i)
            u = clip(demand)
            zhat = observe(zhat, u, ym)
            inputs = exo[i].copy()
            if ch.siso:
                inputs[ch.u] = u
            else:  # a disturbing heat flow on a controlled heater adds to the command
                inputs[ch.u] += u
            u_dem[i], u_app[i] = demand, u
            if guard is not None:
                guard.command(i, inputs)
            if rt:
                own[i] = clock() - read_at
                sample = plant.step_timed(inputs)  # type: ignore[attr-defined]
                read_at = clock()
                outputs = np.asarray(sample.outputs, float)
                if sample.applied is not None:
                    applied[i] = np.asarray(sample.applied, float)[ch.actuators]
                if i + 1 < p:
                    times[i + 1] = float(sample.time)
                    late[i + 1] = 1.0 if sample.late else 0.0
                    if measured:
                        amb = sample.ambient
                        theta_a[i + 1] = float(plant.ambient() if amb is None else amb)  # type: ignore[attr-defined]
            else:
                outputs = np.asarray(plant.step(inputs), float)
            if on_sample is not None:
                values = {
                    "time": float(times[i]),
                    "y": y_true[i] if not ch.siso else float(y_true[i]),
                    "y_measured": ym,
                    "u": u,
                    "u_demand": demand if not ch.siso else float(demand),
                    "theta_a": float(theta_a[i]),
                    "late": float(late[i]),
                    "runner_time": float(own[i]),
                }
                for j, name in enumerate(ch.actuator_names):
                    values[f"applied_{name}"] = float(applied[i, j])
                    values[f"command_{name}"] = float(inputs[ch.actuators[j]])
                on_sample(i, values)
        out: dict[str, np.ndarray] = {
            "y": y_true,
            "y_measured": y_meas,
            "u": u_app,
            "u_demand": u_dem,
        }
        if rt:
            out.update(time=times, late=late, applied=applied, theta_a=theta_a, runner_time=own)
        return out


@contextmanager
def shielded() -> Iterator[None]:
    """A block that Ctrl-C and SIGTERM do not interrupt (they are recorded, not raised).

    For switching the heaters off: a second Ctrl-C must not cut that short. The
    recorded interrupt is not raised afterwards (the way out is already taken).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    sigs = (signal.SIGINT, signal.SIGTERM)
    previous = {s: signal.signal(s, lambda signum, frame: interrupt.request()) for s in sigs}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def switch_off(
    plant: Plant, tolerance: float = defaults.HEATERS_OFF_TOLERANCE
) -> np.ndarray | None:
    """Command every heater of a real-time plant to zero and confirm it by reading back.

    Returns
    -------
    ndarray or None
        The values read back (W); None for a plant that is not real-time (a
        simulated plant has no heater left on once its trial has ended).

    Raises
    ------
    CommunicationError
        The plant could not confirm zero on every actuator.
    """
    if not isinstance(plant, RealTime):
        return None
    back = np.asarray(plant.all_off(), float).reshape(-1)
    if not np.all(np.abs(back) <= tolerance):  # NaN is not zero
        bad = int(np.flatnonzero(~(np.abs(back) <= tolerance))[0])
        raise CommunicationError(
            plant.describe().name,  # type: ignore[attr-defined]
            f"heaters not confirmed off: actuator {bad + 1} reads back {back[bad]:g} W",
        )
    return back


@dataclass(frozen=True)
class HeatersOff:
    """How a run on a real-time plant left its heaters: what its closing line says.

    Attributes
    ----------
    confirmed : bool
        Every heater commanded to zero and the zero read back (or, on a plant
        that cannot read back, its ``stop`` raised nothing).
    read_back : tuple of float
        The heat flows read back at the last switch-off, W (empty if none was made).
    failure : str or None
        Why the zero was not confirmed.
    connected : bool
        Whether the plant had been connected (no heater is commanded before).
    note : str
        Said after the confirmation (``at a second attempt``).
    """

    confirmed: bool
    read_back: tuple[float, ...] = ()
    failure: str | None = None
    connected: bool = True
    note: str = ""

    @classmethod
    def not_confirmed(cls, failure: BaseException, plant: str) -> HeatersOff:
        """The heaters left unconfirmed by ``failure`` of plant ``plant`` (its message
        without the plant's name and the ``heaters not confirmed off:`` in front)."""
        text = " ".join(str(failure).split()).removeprefix(f"{plant}: ")
        return cls(False, failure=text.removeprefix("heaters not confirmed off: "))

    def line(self) -> str:
        """The closing line (``heaters off, confirmed at zero``, or the failure to confirm)."""
        if self.confirmed and not self.connected:
            return "heaters off: the rig was never connected, no heater was commanded"
        if self.confirmed:
            n = len(self.read_back)
            said = [f"{n} heater{'s' if n != 1 else ''} read back 0 W"] if n else []
            said += [self.note] if self.note else []
            return "heaters off, confirmed at zero" + (f" ({'; '.join(said)})" if said else "")
        return (  # the reason is the run's error line (it names it)
            "heaters NOT confirmed off: check the rig now (a device watchdog, where it has "
            "one, switches them off once no command comes)"
        )


def _text(exc: BaseException, plant: str) -> str:
    """The message of ``exc`` without the plant's name in front; an interrupt by its signal."""
    if isinstance(exc, KeyboardInterrupt):
        return f"interrupted ({interrupt.last_signal().name})"
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text.removeprefix(f"{plant}: ")


class SwitchOffFailed(CommunicationError):
    """A run ended by a fault (or an interrupt) whose switch-off then failed too.

    One message names both: what ended the run, and why the heaters were not
    confirmed off (``cause`` and ``failure`` keep the two exceptions).

    Parameters
    ----------
    plant : str
        Name of the plant.
    cause : BaseException
        What ended the run.
    failure : BaseException
        What the switch-off raised.
    """

    def __init__(self, plant: str, cause: BaseException, failure: BaseException) -> None:
        self.cause = cause
        self.failure = failure
        off = _text(failure, plant)
        if not off.startswith("heaters not confirmed off"):
            off = f"heaters not confirmed off: {off}"
        super().__init__(plant, f"{_text(cause, plant)}; then switching off failed: {off}")
        self.sample = getattr(cause, "sample", None)


def locate(exc: BaseException, where: str) -> BaseException:
    """Name where a plant fault happened in its message (once): ``where`` is
    ``trial 6`` or ``the cool-down after trial 1``.

    ``... at sample 3`` becomes ``... in trial 6 at sample 3``; a message without
    a sample gets `` in trial 6`` at its end. Any other exception is returned as is.
    """
    if not isinstance(exc, PlantFault) or getattr(exc, "where", None) or not exc.args:
        return exc
    text = str(exc.args[0])
    tail = f" at sample {exc.sample}"
    if exc.sample is not None and text.endswith(tail):
        text = f"{text[: -len(tail)]} in {where}{tail}"
    else:
        text = f"{text} in {where}"
    exc.args = (text, *exc.args[1:])
    exc.where = where  # type: ignore[attr-defined]
    return exc
