"""Interlocks: the checks that end a run before a plant or a rig comes to harm.

Every sample of every trial, for every plant (simulated ones too, so that a
diverging simulation stops as a rig would), the runner asks an
:class:`Interlocks` monitor, in this order:

1. the **reading** of the sample (:meth:`Interlocks.reading`):

   * *plausibility*: every sensor finite and inside its plausible range (the
     sensor's :class:`~workbench.core.protocols.Signal` range intersected with
     ``[temperature_min, temperature_max]``), else
     :class:`~workbench.core.errors.ImplausibleValue`;
   * *maximum temperature*: no sensor above ``max_temperature`` (K relative to
     the initial ambient), else :class:`~workbench.core.errors.InterlockTripped`;
   * *maximum rate of rise*: no sensor rising faster than ``max_rate`` (K/s)
     over the last ``rate_window`` seconds, else ``InterlockTripped``;
   * *frozen sensor* (measured plants only, off by default): no sensor returning
     the very same value ``frozen_samples`` samples in a row while another
     sensor moves by more than ``frozen_delta``, else ``ImplausibleValue``;

2. the **command** of the sample (:meth:`Interlocks.command`), before it is
   sent: every actuator (the controlled Peltier element and the disturbing one)
   finite and inside its range (the actuator's ``Signal`` range intersected
   with ``[-max_heat_flow, max_heat_flow]``), else ``ImplausibleValue``: a
   command is never clipped silently;

3. the **timing** (:meth:`Interlocks.timing`, real-time plants): no more than
   ``max_missed - 1`` missed deadlines in a row, else ``InterlockTripped``.

The lifted whole-trial path of a simulated linear plant computes a trial at
once; :meth:`Interlocks.check_trial` checks it afterwards with the same rules
and raises the same error at the same first offending sample as the
per-sample path would (it sees the measured output only, the one the lifted
path computes). The runner then switches every heater off (confirmed where the
plant can read back), records the reason in ``status.json`` and re-raises: one
line on the console, exit code 1.

Defaults (:mod:`workbench.core.defaults`): 60 W per Peltier element, readings in
[-60, 150] K, 40 K maximum temperature, 1 K/s over 10 s, 3 missed deadlines,
no frozen-sensor check (a rig driver's per-sensor stale check knows the resolution);
see there for where they come from. Infinite limits only when asked for
(:meth:`InterlockSettings.off`, ``--max-heat-flow inf`` and the like).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import asdict, dataclass

import numpy as np

from ..core import defaults
from ..core.errors import ImplausibleValue, InterlockTripped, OptionError, check_int, check_range
from ..core.protocols import PlantInfo

__all__ = ["InterlockSettings", "Interlocks"]

_INF = math.inf


@dataclass(frozen=True)
class InterlockSettings:
    """Limits of the interlocks (see the module notes).

    Parameters
    ----------
    max_heat_flow : float
        Largest |command| of any heat-flow actuator, W (> 0; ``inf``: none).
    temperature_min, temperature_max : float
        Plausible range of every temperature reading, K relative to the initial
        ambient (``temperature_min < temperature_max``; infinite ends allowed).
    max_temperature : float
        Highest temperature of any sensor before the interlock trips, K above
        the initial ambient (> 0; ``inf``: none).
    max_rate : float
        Highest rate of rise of any sensor, K/s (> 0; ``inf``: none).
    rate_window : float
        Window of the rate of rise, s (> 0, finite).
    max_missed : int
        Consecutive missed deadlines that trip the interlock (>= 1).
    frozen_samples : int
        Identical readings in a row that make a sensor of a measured plant
        frozen (>= 2; 0: no check).
    frozen_delta : float
        How far another sensor must move meanwhile, K (> 0).
    """

    max_heat_flow: float = defaults.HEAT_FLOW_LIMIT
    temperature_min: float = defaults.TEMPERATURE_PLAUSIBLE_MIN
    temperature_max: float = defaults.TEMPERATURE_PLAUSIBLE_MAX
    max_temperature: float = defaults.INTERLOCK_MAX_TEMPERATURE
    max_rate: float = defaults.INTERLOCK_MAX_RATE
    rate_window: float = defaults.INTERLOCK_RATE_WINDOW
    max_missed: int = defaults.INTERLOCK_MAX_MISSED
    frozen_samples: int = defaults.INTERLOCK_FROZEN_SAMPLES
    frozen_delta: float = defaults.INTERLOCK_FROZEN_DELTA

    def __post_init__(self) -> None:
        def set_(name: str, value: object) -> None:
            object.__setattr__(self, name, value)

        for name in ("max_heat_flow", "max_temperature", "max_rate"):
            unit = {"max_heat_flow": "W", "max_temperature": "K", "max_rate": "K/s"}[name]
            set_(name, check_range(name, getattr(self, name), 0, _INF, low_open=True, unit=unit))
        lo = check_range("temperature_min", self.temperature_min, -_INF, _INF, unit="K")
        hi = check_range("temperature_max", self.temperature_max, -_INF, _INF, unit="K")
        if not lo < hi:
            raise OptionError("temperature_max", f"greater than temperature_min = {lo:g} K", hi)
        set_("temperature_min", lo)
        set_("temperature_max", hi)
        set_(
            "rate_window",
            check_range("rate_window", self.rate_window, 0, 1e6, low_open=True, unit="s"),
        )
        set_("max_missed", check_int("max_missed", self.max_missed, 1, 1_000_000))
        frozen = check_int("frozen_samples", self.frozen_samples, 0, 1_000_000)
        if frozen == 1:
            raise OptionError("frozen_samples", "0 (off) or an integer >= 2", frozen)
        set_("frozen_samples", frozen)
        set_(
            "frozen_delta",
            check_range("frozen_delta", self.frozen_delta, 0, 1e6, low_open=True, unit="K"),
        )

    @classmethod
    def off(cls) -> InterlockSettings:
        """No limit at all (only finiteness is still checked): for studies that ask for it."""
        return cls(
            max_heat_flow=_INF,
            temperature_min=-_INF,
            temperature_max=_INF,
            max_temperature=_INF,
            max_rate=_INF,
            max_missed=1_000_000,
            frozen_samples=0,
        )

    def to_dict(self) -> dict[str, object]:
        """The settings as plain values (infinite ones as ``inf``)."""
        return asdict(self)


class Interlocks:
    """The interlocks of one plant, checked sample by sample.

    Parameters
    ----------
    settings : InterlockSettings
        The limits.
    info : PlantInfo
        The plant: its actuators' and sensors' ranges, its sample time, whether
        it is measured (the frozen-sensor check is for measured plants only).
    """

    def __init__(self, settings: InterlockSettings, info: PlantInfo) -> None:
        self.settings = settings
        self.plant = info.name
        self.sample_time = float(info.sample_time)
        s = settings
        self.actuators = [i for i, sig in enumerate(info.inputs) if sig.kind == "actuator"]
        self.actuator_names = [info.inputs[i].name for i in self.actuators]
        self.act_units = [info.inputs[i].unit for i in self.actuators]
        heat = [info.inputs[i].unit == "W" for i in self.actuators]
        self.act_low = np.array(
            [
                max(info.inputs[i].low, -s.max_heat_flow if h else -_INF)
                for i, h in zip(self.actuators, heat, strict=True)
            ]
        )
        self.act_high = np.array(
            [
                min(info.inputs[i].high, s.max_heat_flow if h else _INF)
                for i, h in zip(self.actuators, heat, strict=True)
            ]
        )
        self.act_by_limit = [
            h and s.max_heat_flow <= min(-info.inputs[i].low, info.inputs[i].high)
            for i, h in zip(self.actuators, heat, strict=True)
        ]
        self.sensor_names = [sig.name for sig in info.outputs]
        temp = [sig.unit == "K" for sig in info.outputs]
        self.sen_low = np.array(
            [
                max(sig.low, s.temperature_min if t else -_INF)
                for sig, t in zip(info.outputs, temp, strict=True)
            ]
        )
        self.sen_high = np.array(
            [
                min(sig.high, s.temperature_max if t else _INF)
                for sig, t in zip(info.outputs, temp, strict=True)
            ]
        )
        self.sen_temp = np.array(temp)
        self.window = max(1, int(round(s.rate_window / self.sample_time)))
        self.frozen = 0 if info.simulated else s.frozen_samples
        self.start()

    # -- per trial ------------------------------------------------------------------
    def start(self) -> None:
        """Forget the history: a new trial (or cool-down) starts."""
        self._history: deque[tuple[int, np.ndarray]] = deque(maxlen=self.window + 1)
        self._missed = 0
        self._same = np.zeros(len(self.sensor_names), dtype=int)
        self._last: np.ndarray | None = None
        self._moved: deque[np.ndarray] = deque(maxlen=max(self.frozen, 1))

    # -- checks ------------------------------------------------------------------------
    def command(self, i: int, inputs: np.ndarray, columns: list[int] | None = None) -> None:
        """Check the command of sample ``i`` (all plant inputs, W and K) before it is sent.

        Raises
        ------
        ImplausibleValue
            For the first actuator that is not finite or outside its range.
        """
        u = np.asarray(inputs, float)[self.actuators if columns is None else columns]
        bad = ~((u >= self.act_low) & (u <= self.act_high))  # NaN is bad
        if bad.any():
            j = int(np.flatnonzero(bad)[0])
            lo, hi = self.act_low[j], self.act_high[j]
            why = " (--max-heat-flow)" if self.act_by_limit[j] else ""
            raise ImplausibleValue(
                self.plant,
                f"command {self.actuator_names[j]} = {u[j]:.6g} {self.act_units[j]} outside its "
                f"plausible range [{lo:g}, {hi:g}] {self.act_units[j]}{why}; nothing was sent",
                i,
            )

    def reading(self, i: int, outputs: np.ndarray, columns: list[int] | None = None) -> None:
        """Check the reading of sample ``i`` (K relative to the initial ambient).

        ``columns`` names the sensors ``outputs`` holds (all of them by default).

        Raises
        ------
        ImplausibleValue
            A reading not finite or outside its plausible range; a frozen sensor.
        InterlockTripped
            Above the maximum temperature, or rising faster than the maximum rate.
        """
        cols = list(range(len(self.sensor_names))) if columns is None else columns
        y = np.asarray(outputs, float).reshape(-1)
        lo, hi = self.sen_low[cols], self.sen_high[cols]
        bad = ~((y >= lo) & (y <= hi))
        s = self.settings
        if bad.any():
            j = int(np.flatnonzero(bad)[0])
            raise ImplausibleValue(
                self.plant,
                f"reading {self.sensor_names[cols[j]]} = {y[j]:.6g} K outside its plausible "
                f"range [{lo[j]:g}, {hi[j]:g}] K",
                i,
            )
        temp = self.sen_temp[cols]
        hot = temp & (y > s.max_temperature)
        if hot.any():
            j = int(np.flatnonzero(hot)[0])
            raise InterlockTripped(
                self.plant,
                f"{self.sensor_names[cols[j]]} = {y[j]:.3f} K above the initial ambient, over "
                f"the maximum temperature {s.max_temperature:g} K (--max-temperature)",
                i,
            )
        hist = self._history
        if hist and hist[-1][0] != i - 1:
            hist.clear()  # not consecutive: no rate over a gap
        hist.append((i, y.copy()))
        if math.isfinite(s.max_rate) and len(hist) == self.window + 1:
            k0, y0 = hist[0]
            rate = (y - y0) / ((i - k0) * self.sample_time)
            fast = temp & (rate > s.max_rate)
            if fast.any():
                j = int(np.flatnonzero(fast)[0])
                raise InterlockTripped(
                    self.plant,
                    f"{self.sensor_names[cols[j]]} rises at {rate[j]:.3g} K/s over "
                    f"{(i - k0) * self.sample_time:g} s, over the maximum rate "
                    f"{s.max_rate:g} K/s (--max-rate)",
                    i,
                )
        if self.frozen and columns is None:
            self._check_frozen(i, y)

    def _check_frozen(self, i: int, y: np.ndarray) -> None:
        if self._last is not None and y.shape == self._last.shape:
            same = y == self._last
            self._same = np.where(same, self._same + 1, 0)
        self._last = y.copy()
        self._moved.append(y.copy())
        n = self.frozen
        stuck = self._same >= n - 1
        if stuck.any() and len(self._moved) >= n:
            window = np.array(self._moved)
            span = window.max(axis=0) - window.min(axis=0)
            for j in np.flatnonzero(stuck):
                others = np.delete(span, j)
                if others.size and others.max() > self.settings.frozen_delta:
                    raise ImplausibleValue(
                        self.plant,
                        f"sensor {self.sensor_names[j]} frozen at {y[j]:.6g} K for {n} samples "
                        f"while another sensor moved {others.max():.3g} K",
                        i,
                    )

    def timing(self, i: int, late: bool) -> None:
        """Count a missed deadline of sample ``i``.

        Raises
        ------
        InterlockTripped
            At ``max_missed`` missed deadlines in a row.
        """
        self._missed = self._missed + 1 if late else 0
        if self._missed >= self.settings.max_missed:
            raise InterlockTripped(
                self.plant,
                f"{self._missed} deadlines missed in a row (T_s = {self.sample_time:g} s; "
                f"--max-missed {self.settings.max_missed})",
                i,
            )

    def check_trial(
        self,
        outputs: np.ndarray,
        output_columns: list[int],
        inputs: np.ndarray,
    ) -> None:
        """Check a whole computed trial; raise at its first offending sample.

        Parameters
        ----------
        outputs : ndarray, shape (P, len(output_columns))
            The readings of every sample (K), of the sensors ``output_columns``.
        output_columns : list of int
            Which outputs of the plant ``outputs`` holds.
        inputs : ndarray, shape (P, m)
            The commands of every sample (all plant inputs).

        Raises
        ------
        ImplausibleValue, InterlockTripped
            The same error at the same sample as the per-sample checks.
        """
        y = np.asarray(outputs, float).reshape(np.shape(outputs)[0], -1)
        u = np.asarray(inputs, float)[:, self.actuators]
        cols = output_columns
        s = self.settings
        lo, hi = self.sen_low[cols], self.sen_high[cols]
        first: list[int] = []
        bad = ~((y >= lo) & (y <= hi))
        with np.errstate(invalid="ignore", over="ignore"):
            bad |= self.sen_temp[cols] & (y > s.max_temperature)
            n = self.window
            if math.isfinite(s.max_rate) and y.shape[0] > n:
                rate = (y[n:] - y[:-n]) / (n * self.sample_time)
                fast = np.zeros_like(bad)
                fast[n:] = self.sen_temp[cols] & (rate > s.max_rate)
                bad |= fast
        bad_u = ~((u >= self.act_low) & (u <= self.act_high))
        for arr in (bad.any(axis=1), bad_u.any(axis=1)):
            idx = np.flatnonzero(arr)
            if idx.size:
                first.append(int(idx[0]))
        if not first:
            return
        stop = min(first)
        # replay the samples up to it through the per-sample checks: the same error
        self.start()
        for i in range(max(0, stop - self.window), stop + 1):
            self.reading(i, y[i], cols)
            self.command(i, inputs[i])
        raise AssertionError(
            "check_trial found a sample the per-sample checks pass"
        )  # pragma: no cover
