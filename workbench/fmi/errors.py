"""Errors of the FMU layer: bad files and maps, and failures in the middle of a trial."""

from __future__ import annotations

from ..core.errors import OptionError, RunFailure, WorkbenchError

__all__ = ["FmuError", "FmuRuntimeError", "ExportError", "ConfigFileError"]


class FmuError(WorkbenchError, ValueError):
    """A bad FMU file or map: missing, corrupt, no binary, unknown variable, unit mismatch.

    Parameters
    ----------
    fmu : str
        The FMU (or map) file the problem is in.
    message : str
        What is wrong, naming the variable where there is one.
    variable : str, optional
        The variable concerned.
    """

    def __init__(self, fmu: str, message: str, variable: str | None = None) -> None:
        self.fmu = fmu
        self.variable = variable
        super().__init__(f"{fmu}: {message}")


class FmuRuntimeError(WorkbenchError, RuntimeError):
    """An FMU call failed or returned a non-finite value during a simulation.

    The trial runner catches it, keeps the trials completed so far and reports
    this one line.

    Parameters
    ----------
    fmu : str
        The FMU file.
    message : str
        The call or variable that failed and the simulated time.
    variable : str, optional
        The variable concerned.
    time : float, optional
        Simulated time of the failure, s.
    """

    def __init__(
        self, fmu: str, message: str, variable: str | None = None, time: float | None = None
    ) -> None:
        self.fmu = fmu
        self.variable = variable
        self.time = time
        super().__init__(f"{fmu}: {message}")


class ExportError(RunFailure):
    """The FMU could not be built: no C compiler, CasADi's output is not what we patch,
    or its folder could not be written (a full disk). One line, exit code 1."""


class ConfigFileError(OptionError):
    """A bad key of a configuration file (an export recipe): one line naming the key and file.

    The command line prints the message as it is (not as a ``--flag``) and exits with 2.

    Parameters
    ----------
    source : str
        The file.
    key : str
        The key as the file spells it (``[model] order``, ``[interface] full_scale``).
    allowed : str
        The allowed values, in words.
    value : object
        What the file gives.
    message : str, optional
        A message of its own for what is wrong with the file as a whole.
    """

    def __init__(
        self, source: str, key: str, allowed: str, value: object, *, message: str | None = None
    ) -> None:
        super().__init__(key, allowed, value)
        self.source = source
        text = message if message is not None else f"{key} must be {allowed}, got {value!r}"
        self.args = (f"{source}: {text}",)

    def __str__(self) -> str:
        return str(self.args[0])

    def as_flag(self) -> str:
        """The message as it is: the key is not a command-line flag."""
        return str(self)
