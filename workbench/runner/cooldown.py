"""Cool-down between trials on a real-time plant: the rod back at ambient.

ILC assumes that every trial starts from the same state. A simulated plant is
reset to it exactly; a rig has to get there by itself: after a trial the
runner switches every heater off (and confirms it), then waits

``settle`` (the default)
    until every sensor is within ``tolerance`` of the ambient sensor and has
    stayed there for ``hold`` seconds, each sensor's deviation from the ambient
    taken as its mean over the last ``average`` seconds (the rig's sensors carry
    about 0.1 K of noise: the raw difference of two of them leaves a 0.2 K band
    within seconds, so unfiltered readings would never settle), sampling at T_s with every heater
    commanded to zero (a write every sample keeps a watchdog fed). If that
    takes longer than ``timeout``, the run stops (:class:`~workbench.core.errors.RunFailure`,
    one line naming the sensor and how far it still is; the completed trials
    are kept and ``--resume`` continues later).
``pause``
    a fixed ``pause``, sampling the same way.
``none``
    not at all.

The interlocks are checked on every sample of the cool-down as in a trial, and
progress is reported through a callback. The runner's keep-alive thread
(:mod:`workbench.runner.keepalive`) also feeds the device's watchdog meanwhile, so a
cool-down whose samples come late on a loaded machine does not trip it; its
failure is raised here (``tick``), at the next sample.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from ..core import defaults
from ..core.errors import OptionError, RunFailure, check_range
from ..core.protocols import PlantInfo, RealTime
from .interlocks import Interlocks

__all__ = ["CooldownSettings", "CooldownStatus", "cool_down", "COOLDOWN_MODES"]

#: The ways to cool down.
COOLDOWN_MODES = ("settle", "pause", "none")


@dataclass(frozen=True)
class CooldownSettings:
    """How a real-time plant returns to ambient between trials.

    Parameters
    ----------
    mode : {"settle", "pause", "none"}
        See the module notes.
    tolerance : float
        Largest |sensor - ambient| that counts as back at ambient, K (> 0).
    hold : float
        How long every sensor must stay within it, s (>= 0).
    timeout : float
        Longest ``settle`` before the run stops, s (> 0).
    pause : float
        Length of a ``pause``, s (>= 0).
    average : float
        Window of the moving average of each sensor's deviation from the
        ambient, s (>= 0; 0: the raw readings). The hold counts only once a
        full window has been seen.
    """

    mode: str = defaults.COOLDOWN
    tolerance: float = defaults.COOLDOWN_TOLERANCE
    hold: float = defaults.COOLDOWN_HOLD
    timeout: float = defaults.COOLDOWN_TIMEOUT
    pause: float = defaults.COOLDOWN_PAUSE
    average: float = defaults.COOLDOWN_AVERAGE

    def __post_init__(self) -> None:
        if self.mode not in COOLDOWN_MODES:
            raise OptionError("cooldown", "one of " + ", ".join(COOLDOWN_MODES), self.mode)
        set_ = object.__setattr__
        set_(
            self,
            "tolerance",
            check_range("cooldown_tolerance", self.tolerance, 0, 100, low_open=True, unit="K"),
        )
        set_(self, "hold", check_range("cooldown_hold", self.hold, 0, 1e6, unit="s"))
        set_(
            self,
            "timeout",
            check_range("cooldown_timeout", self.timeout, 0, 1e7, low_open=True, unit="s"),
        )
        set_(self, "pause", check_range("cooldown_pause", self.pause, 0, 1e7, unit="s"))
        set_(self, "average", check_range("cooldown_average", self.average, 0, 1e6, unit="s"))
        if self.mode == "settle" and self.average + self.hold >= self.timeout:
            raise OptionError(
                "cooldown_timeout",
                f"longer than the averaging window plus the hold time "
                f"{self.average + self.hold:g} s",
                self.timeout,
            )
        if self.mode == "settle" and self.hold >= self.timeout:
            raise OptionError(
                "cooldown_timeout", f"longer than the hold time {self.hold:g} s", self.timeout
            )

    def to_dict(self) -> dict[str, object]:
        """The settings as plain values."""
        return asdict(self)


@dataclass(frozen=True)
class CooldownStatus:
    """Where a cool-down is (for progress lines).

    Attributes
    ----------
    after_trial : int
        The trial it follows.
    elapsed : float
        Time since it started, s on the plant clock.
    deviation : float
        Largest |sensor - ambient| now (averaged over the window), K.
    sensor : str
        The sensor farthest from ambient.
    within : float
        How long every sensor has been within the tolerance, s.
    settings : CooldownSettings
        The settings.
    """

    after_trial: int
    elapsed: float
    deviation: float
    sensor: str
    within: float
    settings: CooldownSettings

    def line(self) -> str:
        """One progress line."""
        s = self.settings
        if s.mode == "pause":
            return (
                f"cool-down after trial {self.after_trial}: pause "
                f"{self.elapsed:.0f}/{s.pause:g} s, max |theta - theta_a| "
                f"{self.deviation:.3f} K ({self.sensor})"
            )
        return (
            f"cool-down after trial {self.after_trial}: max |theta - theta_a| "
            f"{self.deviation:.3f} K ({self.sensor}, tolerance {s.tolerance:g} K), within for "
            f"{self.within:.0f}/{s.hold:g} s, {self.elapsed:.0f} s of at most {s.timeout:g} s"
        )


def cool_down(
    plant: RealTime,
    info: PlantInfo,
    settings: CooldownSettings,
    guard: Interlocks,
    off: np.ndarray,
    after_trial: int,
    report: Callable[[CooldownStatus], None] | None = None,
    *,
    tick: Callable[[], None] | None = None,
) -> CooldownStatus | None:
    """Wait, sampling with every heater at zero, until the plant is back at ambient.

    Parameters
    ----------
    plant : RealTime
        The plant; its heaters have been switched off.
    info : PlantInfo
        Its description (sensor names).
    settings : CooldownSettings
        How to cool down.
    guard : Interlocks
        Checked on every sample.
    off : ndarray
        The inputs that hold every heater at zero (W, K).
    after_trial : int
        The trial just completed (for messages).
    report : callable, optional
        Called with a :class:`CooldownStatus` after every sample.
    tick : callable, optional
        Called before every sample; raises to end the cool-down (the runner's
        :meth:`~workbench.runner.keepalive.Feeder.check`).

    Returns
    -------
    CooldownStatus or None
        The last status (None if ``mode`` is ``none``).

    Raises
    ------
    RunFailure
        The sensors did not settle within ``timeout``.
    """
    if settings.mode == "none":
        return None
    names = [s.name for s in info.outputs]
    guard.start()
    plant.reset()
    within_since: float | None = None
    window: deque[tuple[float, np.ndarray]] = deque()  # (time, sensor - ambient) in the window
    total = np.zeros(len(names))
    t_first: float | None = None
    i = 0
    status = None
    while True:
        i += 1
        if tick is not None:
            tick()
        sample = plant.step_timed(off)
        amb = sample.ambient if sample.ambient is not None else plant.ambient()
        y = np.asarray(sample.outputs, float)
        guard.reading(i, y)
        guard.timing(i, sample.late)
        t = float(sample.time)
        t_first = t if t_first is None else t_first
        diff = y - float(amb)
        window.append((t, diff))
        total += diff
        while window and window[0][0] <= t - settings.average:  # keep the last `average` s
            total -= window.popleft()[1]
        full = t - t_first >= settings.average - 1e-9
        dev = np.abs(total / len(window)) if settings.average > 0 else np.abs(diff)
        j = int(np.argmax(dev))
        if full and dev[j] <= settings.tolerance:
            within_since = t if within_since is None else within_since
        else:
            within_since = None
        within = 0.0 if within_since is None else t - within_since
        status = CooldownStatus(after_trial, t, float(dev[j]), names[j], within, settings)
        if report is not None:
            report(status)
        if settings.mode == "pause":
            if t >= settings.pause - 1e-9:
                return status
            continue
        if within_since is not None and within >= settings.hold - 1e-9:
            return status
        if t >= settings.timeout:
            raise RunFailure(
                f"{info.name}: cool-down after trial {after_trial} did not settle: {names[j]} "
                f"still {dev[j]:.3f} K from the ambient after {t:g} s "
                f"(--cooldown-tolerance {settings.tolerance:g} K, --cooldown-timeout "
                f"{settings.timeout:g} s)"
            )
        if not math.isfinite(t):  # pragma: no cover - a plant clock that broke
            raise RunFailure(f"{info.name}: the plant clock returned {t}")
