"""The learning-law interface: what the trial runner asks of an ILC update.

A learning law maps the record of trial k (the signals it declares it needs:
its ILC input ``v`` (K), its measured error ``e_measured`` (K), the applied
heat flow ``u`` (W), ...) to the ILC input ``v_{k+1}`` of the next trial (K).
The runner (:func:`workbench.runner.trials.run_trials`), run folders, plants,
disturbances and the report work with any law; the run folder's
``config.json`` records :meth:`LearningLaw.describe`.

A law with a state beyond the last trial (one that learns the plant from all
its trials, :class:`~workbench.laws.DataDrivenLaw`) also has
``restore(trials) -> v``: on ``--resume`` the runner hands it the signals of
every complete trial of the folder, in order, and it rebuilds its state from
them (deterministically) and returns the next input. A law without it is
given the last trial only.

A law is built from a :class:`LawContext` (what the design knows: the inner
loop and its model, Q, L, the trial length and the actuator limits) and its
own validated parameters (:class:`Param`).

The built-in laws also declare ``uses`` (which parts of the design they use:
``"qfilter"``, ``"learning"``; the command line designs L only for a law that
uses it) and carry ``convergence``, the check of their condition of monotone
convergence on the model, made when they are built
(:mod:`workbench.laws._convergence`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from ..core.errors import OptionError

if TYPE_CHECKING:
    from ..control.innerloop import InnerLoop
    from ..control.learning import LearningFilter
    from ..control.qfilter import QFilter

__all__ = ["LearningLaw", "LawContext", "Param", "check_params"]


@runtime_checkable
class LearningLaw(Protocol):
    """One ILC update rule ``v_{k+1} = f(trial k)``.

    Attributes
    ----------
    name : str
        The law's registered name (``workbench simulate --law NAME``).
    needs : tuple of str
        The signals of a trial (:data:`workbench.runner.trials.SIGNALS`) the law reads.
    """

    name: str
    needs: tuple[str, ...]

    def next_input(self, signals: Mapping[str, np.ndarray]) -> np.ndarray:
        """The ILC input of the next trial, K, shape (P,), from the signals of this one."""
        ...

    def describe(self) -> dict[str, object]:
        """``{"name": ..., "params": {...}}`` for the run folder's config."""
        ...


@dataclass(frozen=True)
class LawContext:
    """What a law may know before the first trial.

    Parameters
    ----------
    loop : InnerLoop
        The inner loop; its model (``loop.closed_loop``) is the design model.
    samples : int
        Samples P of a trial (>= 2).
    limits : tuple of float
        Actuator limits (lower, upper) of the controlled heat flow, W
        (infinite where there is none).
    qfilter : QFilter, optional
        The designed Q-filter (the paper's law needs it).
    learning : LearningFilter, optional
        The designed learning filter L (the paper's law needs it).
    """

    loop: InnerLoop
    samples: int
    limits: tuple[float, float] = (-math.inf, math.inf)
    qfilter: QFilter | None = None
    learning: LearningFilter | None = None

    def __post_init__(self) -> None:
        if isinstance(self.samples, bool) or not isinstance(self.samples, int) or self.samples < 2:
            raise OptionError("samples", "an integer >= 2", self.samples)
        lo, hi = (float(x) for x in self.limits)
        if math.isnan(lo) or math.isnan(hi) or not lo < hi:
            raise OptionError("limits", "(lower, upper) with lower < upper, W", self.limits)
        object.__setattr__(self, "limits", (lo, hi))


@dataclass(frozen=True)
class Param:
    """One parameter of a law: its kind, range, default, unit and meaning.

    Parameters
    ----------
    default : float or int
        The value when not given.
    low, high : float
        The allowed range.
    unit : str
        Unit of the value ("1": dimensionless).
    doc : str
        What it sets.
    integer : bool
        An integer parameter.
    low_open, high_open : bool
        Whether the bounds themselves are excluded.
    several : float, optional
        The default of a loop of several channels, where it differs (the
        forward shift of the P-type law: the loop's apparent delay is that of
        the channels).
    """

    default: float
    low: float
    high: float
    unit: str
    doc: str
    integer: bool = False
    low_open: bool = False
    high_open: bool = False
    several: float | None = None

    def default_for(self, channels: int) -> float:
        """The default of a loop of ``channels`` channels."""
        return self.default if channels == 1 or self.several is None else self.several

    def allowed(self) -> str:
        """The range in words."""
        kind = "an integer" if self.integer else "a number"
        lb = "(" if self.low_open else "["
        hb = ")" if self.high_open else "]"
        unit = "" if self.unit == "1" else f" {self.unit}"
        return f"{kind} in {lb}{self.low:g}, {self.high:g}{hb}{unit}"

    def check(self, key: str, value: object) -> float | int:
        """``value`` (a number or its text) in range, or :class:`OptionError` naming ``key``."""
        option = f"law_param {key}"
        try:
            number = float(value) if isinstance(value, str | int | float) else math.nan
        except ValueError:
            number = math.nan
        if isinstance(value, bool):
            number = math.nan
        ok = math.isfinite(number)
        ok = ok and (number > self.low if self.low_open else number >= self.low)
        ok = ok and (number < self.high if self.high_open else number <= self.high)
        if ok and self.integer:
            ok = number == int(number)
        if not ok:
            raise OptionError(option, self.allowed(), value)
        return int(number) if self.integer else number


def check_params(
    law: str, spec: Mapping[str, Param], given: Mapping[str, object], channels: int = 1
) -> dict[str, float | int]:
    """The full, validated parameters of ``law``: the defaults updated with ``given``.

    ``channels`` is the number of channels of the loop (the defaults of some
    parameters depend on it: :attr:`Param.several`).

    Raises
    ------
    OptionError
        A key the law does not have (naming the ones it has) or a value out of range.
    """
    for key in given:
        if key not in spec:
            names = ", ".join(spec) or "none"
            raise OptionError("law_param", f"a parameter of law {law} ({names})", key)
    return {key: p.check(key, given.get(key, p.default_for(channels))) for key, p in spec.items()}
