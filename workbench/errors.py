"""Errors of the workbench.

Every bad value a user can give is refused with an :class:`OptionError`, a
:class:`ValueError` whose message is one line that names the option, the
allowed range and the value that was given. The command line prints that line
(with the option spelled as a flag) and exits with code 2.
"""

from __future__ import annotations

import re
from collections.abc import Iterable

__all__ = [
    "Reconstructible",
    "OptionError",
    "ConfigError",
    "RunFailure",
    "PlantFault",
    "CommunicationError",
    "PlantTimeout",
    "ImplausibleValue",
    "InterlockTripped",
    "PlantCrashed",
    "check_int",
    "check_positive",
    "check_range",
    "closest",
]


def _rebuild(cls: type[BaseException], args: tuple, state: dict) -> BaseException:
    """An exception of ``cls`` with the message ``args`` and the attributes ``state``."""
    exc = cls.__new__(cls)
    BaseException.__init__(exc, *args)
    exc.__dict__.update(state)
    return exc


class Reconstructible:
    """Mixin: an exception whose ``__init__`` takes other arguments than its message is
    pickled by its message and attributes, not by calling ``__init__`` again. A process
    pool or a Dask worker sends a task's exception back to the parent that way; without
    this, unpickling it raised a TypeError that broke the pool."""

    def __reduce__(self) -> tuple:
        return (_rebuild, (type(self), self.args, dict(self.__dict__)))  # type: ignore[attr-defined]


def closest(value: object, names: Iterable[str]) -> str | None:
    """The name in ``names`` closest to ``value`` (difflib, case ignored), or None.

    What "did you mean ...?" suggests for a misspelt command, option or choice.
    """
    if not isinstance(value, str) or not value.strip():
        return None
    import difflib

    by_lower = {str(n).lower(): str(n) for n in names if str(n)}
    wanted = value.strip().lower()
    if wanted in by_lower:  # the right name in the wrong case (CLARABEL for Clarabel)
        return by_lower[wanted]
    match = difflib.get_close_matches(wanted, list(by_lower), n=1, cutoff=0.6)
    return by_lower[match[0]] if match else None


def _listed(allowed: str) -> list[str]:
    """The names of an ``allowed`` text of the form "one of a, b or c" (else none)."""
    rest = allowed.removeprefix("one of ")
    if rest == allowed:
        return []
    rest = rest.removeprefix("the installed ")
    names = [n.strip().strip("'\"") for n in re.split(r",\s*|\s+or\s+", rest)]
    return [n for n in names if n and " " not in n]


class OptionError(Reconstructible, ValueError):
    """A value outside its allowed range.

    Parameters
    ----------
    option : str
        The option's name as the Python API spells it (``order``,
        ``input_segment``). The command line shows it as ``--order``.
    allowed : str
        The allowed range, in words (``an integer >= 1``).
    value : object
        The value that was given.
    hint : str, optional
        What to try instead, in words. By default, for an ``allowed`` of the form
        "one of a, b or c" and a text value, the closest of those names
        (``did you mean proposed?``).
    """

    def __init__(self, option: str, allowed: str, value: object, hint: str | None = None) -> None:
        self.option = option
        self.allowed = allowed
        self.value = value
        if hint is None:
            near = closest(value, _listed(allowed))
            hint = f"did you mean {near}?" if near is not None and near != value else ""
        self.hint = hint
        super().__init__(f"{option} must be {allowed}, got {value!r}{self._hint()}")

    def _hint(self) -> str:
        hint = getattr(self, "hint", "")
        return f" ({hint})" if hint else ""

    def as_flag(self) -> str:
        """The message with the option spelled as a command-line flag (a positional
        argument, named by its upper-case metavar such as ``RUN_DIR``, as it is)."""
        head, _, rest = self.option.partition(" ")
        name = head if head.isupper() else "--" + head.replace("_", "-")
        flag = name + (f" {rest}" if rest else "")
        return f"{flag} must be {self.allowed}, got {self.value!r}{self._hint()}"


class ConfigError(OptionError):
    """A bad value in a configuration file: named by its file and key, not by a flag.

    Parameters
    ----------
    file : str
        The file (as the user named it).
    key : str
        The key in the file (``parameters.length.value``).
    allowed : str
        The allowed range, in words.
    value : object
        The value found.
    """

    def __init__(self, file: str, key: str, allowed: str, value: object) -> None:
        self.file, self.key = file, key
        super().__init__(f"{file}: {key}" if key else file, allowed, value)

    def as_flag(self) -> str:
        """The message as it is (a file's key is no command-line flag)."""
        return str(self)


class RunFailure(Reconstructible, RuntimeError):
    """A run that failed on its way (a plant call, a solver, a file system).

    Its message is one line that says what failed; the command line prints it
    and exits with code 1. Whatever the run had completed is kept.
    """


class PlantFault(RunFailure):
    """A fault of the plant during a run: the family every plant raises.

    The command line prints its one line and exits with code 1; the trial
    runner has switched every heater off, kept the completed trials and
    recorded the reason as status ``failed`` before it propagates.

    Parameters
    ----------
    plant : str
        Name of the plant (``rig:modbus``, ``fmu:rod.fmu``).
    message : str
        What happened, naming the signal or call where there is one.
    sample : int, optional
        Sample of the trial at which it happened (from 0).
    """

    def __init__(self, plant: str, message: str, sample: int | None = None) -> None:
        self.plant = plant
        self.sample = sample
        where = f" at sample {sample}" if sample is not None else ""
        super().__init__(f"{plant}: {message}{where}")


class CommunicationError(PlantFault):
    """The connection to the plant was lost or a request failed after its retries."""


class PlantTimeout(PlantFault):
    """The plant did not answer in time (a reply, a step of native code)."""


class ImplausibleValue(PlantFault):
    """A reading or a command outside its plausible range, or not finite."""


class InterlockTripped(PlantFault):
    """A safety interlock ended the run (temperature, rate of rise, deadlines)."""


class PlantCrashed(PlantFault):
    """The plant's native code died (segfault, abort) in its own process."""


def check_int(option: str, value: object, low: int, high: int | None = None) -> int:
    """Return ``value`` as an int in ``[low, high]`` or raise :class:`OptionError`."""
    allowed = f"an integer >= {low}" if high is None else f"an integer from {low} to {high}"
    if isinstance(value, bool) or not isinstance(value, int | float) or value != int(value):
        raise OptionError(option, allowed, value)
    ivalue = int(value)
    if ivalue < low or (high is not None and ivalue > high):
        raise OptionError(option, allowed, value)
    return ivalue


def check_positive(option: str, value: object, unit: str = "") -> float:
    """Return ``value`` as a finite float > 0 or raise :class:`OptionError`."""
    allowed = "a finite number > 0" + (f" (in {unit})" if unit else "")
    try:
        fvalue = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise OptionError(option, allowed, value) from None
    if not (fvalue > 0 and fvalue < float("inf")):
        raise OptionError(option, allowed, value)
    return fvalue


def check_range(
    option: str,
    value: object,
    low: float,
    high: float,
    *,
    low_open: bool = False,
    high_open: bool = False,
    unit: str = "",
) -> float:
    """Return ``value`` as a float in the given interval or raise :class:`OptionError`."""
    lb = "(" if low_open else "["
    hb = ")" if high_open else "]"
    allowed = f"a number in {lb}{low:g}, {high:g}{hb}" + (f" {unit}" if unit else "")
    try:
        fvalue = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise OptionError(option, allowed, value) from None
    ok_low = fvalue > low if low_open else fvalue >= low
    ok_high = fvalue < high if high_open else fvalue <= high
    if not (ok_low and ok_high):
        raise OptionError(option, allowed, value)
    return fvalue
