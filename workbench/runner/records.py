"""The records of a run of trials: settings, trials, their signals and numbers.

A trial of one channel holds signals of shape (P,) and numbers; a trial of m
channels holds the signals of :data:`CHANNEL_SIGNALS` as (P, m) and numbers per
channel (m,), with ``rms_total`` and ``rms_max`` over all channels. A run folder
stores m channels one dataset per channel (``y_1``, ..., ``rms_1``, ...):
:meth:`Trial.flat` and :meth:`Trial.unflat`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..core import defaults
from ..core.errors import OptionError, check_int, check_range
from ..core.protocols import PlantInfo
from .cooldown import CooldownSettings
from .interlocks import InterlockSettings

__all__ = [
    "SIGNALS",
    "CHANNEL_SIGNALS",
    "METRICS",
    "REALTIME_METRICS",
    "RunSettings",
    "TrialSettings",
    "Trial",
    "TrialRun",
    "metrics_of",
    "signal_descriptions",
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

#: Signals that have one column per channel in a trial of m channels (the others are
#: common to all channels).
CHANNEL_SIGNALS: tuple[str, ...] = (
    "reference", "w", "v", "u", "u_demand", "y", "y_measured", "e", "e_measured", "noise",
)  # fmt: skip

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

    The base of :class:`TrialSettings` (the limits hold for every controlled
    heater of a run of several channels).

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
        (:mod:`workbench.runner.interlocks`); a mapping of its fields is taken too.
    cooldown : CooldownSettings
        How a measured real-time plant returns to ambient between trials
        (:mod:`workbench.runner.cooldown`); a mapping of its fields is taken too.
    """

    fast: bool = True
    interlocks: InterlockSettings = field(default_factory=InterlockSettings)
    cooldown: CooldownSettings = field(default_factory=CooldownSettings)

    def __post_init__(self) -> None:
        # the settings as config.json records them: plain mappings, built again here
        if isinstance(self.interlocks, Mapping):
            object.__setattr__(self, "interlocks", InterlockSettings(**self.interlocks))
        if isinstance(self.cooldown, Mapping):
            object.__setattr__(self, "cooldown", CooldownSettings(**self.cooldown))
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
        Each signal of :data:`SIGNALS`: shape (P,) for one channel; for m
        channels the signals of :data:`CHANNEL_SIGNALS` are (P, m), the others (P,).
    metrics : dict of str to float or ndarray
        Each number of :data:`METRICS`: a number for one channel, shape (m,) for
        m channels (with ``rms_total`` and ``rms_max`` over all channels).
    """

    k: int
    signals: dict[str, np.ndarray]
    metrics: dict[str, Any]

    def __getattr__(self, name: str) -> object:
        signals = self.__dict__.get("signals", {})
        metrics = self.__dict__.get("metrics", {})
        if name in signals:
            return signals[name]
        if name in metrics:
            return metrics[name]
        raise AttributeError(name)

    @property
    def channels(self) -> int:
        """Number m of channels."""
        rms = self.metrics.get("rms", 0.0)
        return 1 if np.ndim(rms) == 0 else int(np.size(rms))

    def flat(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Signals and numbers as a run folder stores them: one channel as they are, m
        channels one entry per channel (``y_1``, ``rms_1``, ...)."""
        if self.channels == 1:
            return self.signals, self.metrics
        sig: dict[str, np.ndarray] = {}
        for name, value in self.signals.items():
            if value.ndim == 2:
                for j in range(value.shape[1]):
                    sig[f"{name}_{j + 1}"] = value[:, j]
            else:
                sig[name] = value
        met: dict[str, Any] = {}
        for name, value in self.metrics.items():
            arr = np.atleast_1d(value)
            if name in METRICS:
                for j, x in enumerate(arr):
                    met[f"{name}_{j + 1}"] = float(x)
            else:
                met[name] = float(arr[0])
        return sig, met

    @classmethod
    def unflat(
        cls, k: int, sig: Mapping[str, np.ndarray], met: Mapping[str, float], m: int
    ) -> Trial:
        """The trial from what a run folder stores (the inverse of :meth:`flat`)."""
        if m == 1:
            one: dict[str, Any] = dict(met)
            one["saturated"] = int(one["saturated"])
            return cls(k, dict(sig), one)
        signals: dict[str, np.ndarray] = {}
        for name in CHANNEL_SIGNALS:
            if f"{name}_1" in sig:
                columns = [np.asarray(sig[f"{name}_{j}"], float) for j in range(1, m + 1)]
                signals[name] = np.column_stack(columns)
        own = {f"{name}_{j}" for name in CHANNEL_SIGNALS for j in range(1, m + 1)}
        signals.update({n: np.asarray(x, float) for n, x in sig.items() if n not in own})
        metrics: dict[str, Any] = {
            name: np.array([met[f"{name}_{j}"] for j in range(1, m + 1)])
            for name in METRICS
            if f"{name}_1" in met
        }
        own = {f"{name}_{j}" for name in METRICS for j in range(1, m + 1)}
        metrics.update({n: np.array(float(x)) for n, x in met.items() if n not in own})
        return cls(k, signals, metrics)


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
        The run folder, if the run was saved.
    """

    plant: str
    settings: RunSettings
    trials: list[Trial] = field(default_factory=list)
    run_dir: Path | None = None

    def metric(self, name: str) -> np.ndarray:
        """One number of :data:`METRICS` for every trial: (K,), or (K, m) for m channels."""
        return np.array([np.asarray(t.metrics[name]) for t in self.trials])

    @property
    def channels(self) -> int:
        """Number m of channels (1 before the first trial)."""
        return self.trials[0].channels if self.trials else 1

    @property
    def trials_to_threshold(self) -> Any:
        """The first trial whose true RMS error is below the threshold (None if none);
        for m channels a list, one per channel.

        Later trials may be above it again: see :attr:`threshold_held_from`.
        """
        if not self.trials:
            return None
        rms = self.metric("rms").reshape(len(self.trials), -1)
        out: list[int | None] = []
        for j in range(rms.shape[1]):
            below = np.flatnonzero(rms[:, j] < self.settings.threshold)
            out.append(int(self.trials[below[0]].k) if below.size else None)
        return out if self.channels > 1 else out[0]

    @property
    def threshold_held_from(self) -> Any:
        """The trial from which every trial to the last is below the threshold (None if
        the last one is not); for m channels a list, one per channel."""
        if not self.trials:
            return None
        rms = self.metric("rms").reshape(len(self.trials), -1)
        out: list[int | None] = []
        for j in range(rms.shape[1]):
            held = None
            for t, x in zip(reversed(self.trials), reversed(rms[:, j]), strict=True):
                if not x < self.settings.threshold:
                    break
                held = t.k
            out.append(held)
        return out if self.channels > 1 else out[0]

    def summary(self) -> dict[str, object]:
        """Per-trial lists of every metric (per channel for m channels), the first trial
        below the threshold and the one from which the RMS stayed below it."""
        out: dict[str, object] = {name: self.metric(name).tolist() for name in METRICS}
        if self.channels == 1:
            out["saturated"] = [int(s) for s in self.metric("saturated")]
        else:
            out["rms_total"] = self.metric("rms_total").tolist()
        out["trials_to_threshold"] = self.trials_to_threshold
        out["threshold_held_from"] = self.threshold_held_from
        return out


def metrics_of(e: np.ndarray, e_meas: np.ndarray, u: np.ndarray, saturated: Any) -> dict:
    """The numbers of :data:`METRICS`: of one channel, or per channel (and ``rms_total``,
    ``rms_max``) for signals of shape (P, m)."""
    if e.ndim == 1:
        return {
            "rms": float(np.sqrt(np.mean(e**2))),
            "rms_measured": float(np.sqrt(np.mean(e_meas**2))),
            "max_abs_e": float(np.max(np.abs(e))),
            "max_abs_u": float(np.max(np.abs(u))),
            "saturated": int(saturated),
        }
    rms = np.sqrt(np.mean(e**2, axis=0))
    return {
        "rms": rms,
        "rms_measured": np.sqrt(np.mean(e_meas**2, axis=0)),
        "max_abs_e": np.abs(e).max(axis=0),
        "max_abs_u": np.abs(u).max(axis=0),
        "saturated": np.asarray(saturated, float),
        "rms_total": np.array(float(np.sqrt(np.mean(e**2)))),
        "rms_max": np.array(float(rms.max())),
    }


def signal_descriptions(
    info: PlantInfo, realtime: bool, channels: int = 1
) -> dict[str, tuple[str, str]]:
    """Unit and meaning of every signal and number a trial on this plant records.

    A measured plant has no true output: ``y``, ``e`` and ``noise`` are left out
    and its ``rms`` is that of the measured error. A real-time plant adds its
    timestamps, late samples and the inputs read back. With m channels every
    signal of :data:`CHANNEL_SIGNALS` and every number of :data:`METRICS` is
    named per channel, as the run folder stores it (``y_1``, ``rms_1``, ...).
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
        out["runner_time"] = (
            "s",
            "wall time the runner spent from the reading before this sample to its command "
            "(control law, observer, interlocks, the previous sample queued for the writer)",
        )
        for sig in info.inputs:
            if sig.kind == "actuator":
                out[f"applied_{sig.name}"] = (
                    sig.unit,
                    f"{sig.name} as read back from the plant (NaN: not read back)",
                )
        out.update(REALTIME_METRICS)
    return out if channels == 1 else _per_channel(out, channels)


def _per_channel(out: dict[str, tuple[str, str]], m: int) -> dict[str, tuple[str, str]]:
    """The descriptions of one channel, named per channel for m."""
    res: dict[str, tuple[str, str]] = {}
    for name, (unit, text) in out.items():
        if name in CHANNEL_SIGNALS or name in METRICS:
            for j in range(1, m + 1):
                res[f"{name}_{j}"] = (unit, f"{text} (channel {j})")
        else:
            res[name] = (unit, text)
    res["rms_total"] = ("K", "RMS of the true tracking error over all channels")
    res["rms_max"] = ("K", "largest RMS of a channel's tracking error")
    return res


#: Per-trial numbers of a real-time plant: name -> (unit, meaning).
REALTIME_METRICS: dict[str, tuple[str, str]] = {
    "late": ("1", "samples that missed their deadline"),
    "duration": ("s", "length of the trial on the plant clock"),
}
