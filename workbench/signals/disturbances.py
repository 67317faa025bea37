"""The disturbances of the case study (Section V of the paper), seeded and reproducible.

Three things the controller does not know act on the plant in a run:

* the heat flow of another Peltier element (the third in the paper), switched
  on from a given trial onwards: within each such trial it rises with a raised
  cosine from ``start`` over ``ramp`` seconds to ``heat_flow`` and, if
  ``stop`` is given, falls back the same way from ``stop``; it repeats from
  trial to trial, so ILC can learn it;
* a slow rise of the ambient temperature, linear over the whole run from 0 at
  the start of the first trial to ``ambient_rise`` at the end of the last
  (about 3 K in the lab); it does not repeat;
* measurement noise, white and Gaussian with standard deviation ``noise_std``.

The ambient temperature is discontinuous at the start of every trial but the
first: the plant is reset to the same initial state, the rod at the initial
ambient temperature (0, as every temperature is relative to it), while
``theta_a`` resumes at its ramp value ``ambient_rise * (k - 1) / K``, so trial
k begins with a step of that size between rod and surroundings. This is
deliberate: ILC assumes that every trial starts from the same state (the rig
is brought back to its start temperature between trials), and the ambient
rise is a slow drift over the whole run that the controller does not know and
that does not repeat from trial to trial; resetting it as well would make it a
repeating disturbance that ILC learns away. The disturbance observer (20) takes
up the step within the trial.

The noise of trial k comes from its own generator,
``numpy.random.default_rng(SeedSequence(seed, spawn_key=(k,)))``, so a trial's
noise depends only on the seed and k: the same seed gives the same run, and a
run of 5 trials is the start of a run of 10.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..core import defaults
from ..core.errors import OptionError, check_int, check_positive, check_range

__all__ = ["DisturbanceSettings", "TrialDisturbance", "Disturbances"]


@dataclass(frozen=True)
class DisturbanceSettings:
    """What disturbs a run.

    Parameters
    ----------
    segment : int
        Peltier element of the disturbing heat flow (numbered from 1).
    heat_flow : float
        Its heat flow once on, W (any sign; 0 switches it off).
    from_trial : int
        First trial with it (>= 1).
    start : float
        Time within a trial at which it starts to rise, s (>= 0).
    stop : float or None
        Time within a trial at which it starts to fall back, s (> start), or
        None to stay on to the end of the trial.
    ramp : float
        Duration of the raised-cosine rise and fall, s (>= 0; 0 is a step).
    ambient_rise : float
        Rise of the ambient temperature over the whole run, K.
    noise_std : float
        Standard deviation of the measurement noise, K (>= 0).
    seed : int
        Seed of the noise generators (>= 0).
    """

    segment: int = defaults.DISTURBANCE_SEGMENT
    heat_flow: float = defaults.DISTURBANCE_HEAT_FLOW
    from_trial: int = defaults.DISTURBANCE_FROM_TRIAL
    start: float = defaults.DISTURBANCE_START
    stop: float | None = None
    ramp: float = defaults.DISTURBANCE_RAMP
    ambient_rise: float = defaults.AMBIENT_RISE
    noise_std: float = defaults.NOISE_STD
    seed: int = defaults.SEED

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        inf = float("inf")
        set_(self, "segment", check_int("disturbance_segment", self.segment, 1))
        set_(self, "heat_flow", check_range("disturbance_heat_flow", self.heat_flow, -1e3, 1e3))
        set_(self, "from_trial", check_int("disturbance_from_trial", self.from_trial, 1))
        set_(self, "start", check_range("disturbance_start", self.start, 0, inf, high_open=True))
        if self.stop is not None:
            set_(
                self,
                "stop",
                check_range(
                    "disturbance_stop", self.stop, self.start, inf, low_open=True, high_open=True
                ),
            )
        set_(self, "ramp", check_range("disturbance_ramp", self.ramp, 0, inf, high_open=True))
        set_(self, "ambient_rise", check_range("ambient_rise", self.ambient_rise, -50, 50))
        set_(self, "noise_std", check_range("noise", self.noise_std, 0, 10, unit="K"))
        set_(self, "seed", check_int("seed", self.seed, 0))

    @classmethod
    def none(cls, seed: int = defaults.SEED) -> DisturbanceSettings:
        """No heat-flow disturbance, constant ambient temperature, no noise."""
        return cls(heat_flow=0.0, ambient_rise=0.0, noise_std=0.0, seed=seed)

    def to_dict(self) -> dict[str, object]:
        """The settings as plain values (for a run's configuration file)."""
        return asdict(self)


@dataclass(frozen=True)
class TrialDisturbance:
    """The disturbances of one trial, sample by sample.

    Attributes
    ----------
    heat_flows : ndarray, shape (P, S)
        Heat flows of the Peltier elements other than the controlled one, W
        (the controlled element's column is zero).
    theta_a : ndarray, shape (P,)
        Ambient temperature relative to its initial value, K.
    noise : ndarray, shape (P,)
        Measurement noise added to the measured output, K.
    """

    heat_flows: np.ndarray
    theta_a: np.ndarray
    noise: np.ndarray


class Disturbances:
    """The disturbances of a whole run.

    Parameters
    ----------
    settings : DisturbanceSettings
        What disturbs.
    trials : int
        Number of trials of the run (sets the slope of the ambient rise).
    samples : int
        Samples per trial.
    sample_time : float
        T_s, s.
    segments : int
        Number of Peltier elements S.
    input_segment : int
        The controlled element (from 1); it cannot also be the disturbing one.

    Raises
    ------
    OptionError
        If the disturbing element does not exist or is the controlled one.
    """

    def __init__(
        self,
        settings: DisturbanceSettings,
        trials: int,
        samples: int,
        sample_time: float,
        segments: int,
        input_segment: int = defaults.INPUT_SEGMENT,
    ) -> None:
        self.settings = settings
        self.trials = check_int("trials", trials, 1)
        self.samples = check_int("samples", samples, 2)
        self.sample_time = check_positive("sample_time", sample_time, "s")
        self.segments = check_int("segments", segments, 1)
        if settings.segment > segments or settings.segment == input_segment:
            raise OptionError(
                "disturbance_segment",
                f"a segment from 1 to {segments} other than the controlled {input_segment}",
                settings.segment,
            )

    def heat_flow_profile(self) -> np.ndarray:
        """The disturbing heat flow within a trial in which it is on, W, shape (P,)."""
        s = self.settings
        t = np.arange(self.samples) * self.sample_time
        shape = _rise(t - s.start, s.ramp)
        if s.stop is not None:
            shape = shape - _rise(t - s.stop, s.ramp)
        return s.heat_flow * shape

    def trial(self, k: int) -> TrialDisturbance:
        """The disturbances of trial ``k`` (numbered from 1)."""
        k = check_int("trial", k, 1)
        s = self.settings
        p = self.samples
        heat = np.zeros((p, self.segments))
        if k >= s.from_trial:
            heat[:, s.segment - 1] = self.heat_flow_profile()
        total = self.trials * p
        theta_a = s.ambient_rise * ((k - 1) * p + np.arange(p)) / total
        rng = np.random.default_rng(np.random.SeedSequence(s.seed, spawn_key=(k,)))
        noise = s.noise_std * rng.standard_normal(p)
        return TrialDisturbance(heat, theta_a, noise)


def _rise(t: np.ndarray, ramp: float) -> np.ndarray:
    """0 before ``t = 0``, 1 after ``t = ramp``, a raised cosine in between."""
    if ramp == 0:
        return (t >= 0).astype(float)
    x = np.clip(t / ramp, 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * x)
