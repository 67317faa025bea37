"""Errors of the FMU layer: bad files and maps, and failures in the middle of a trial."""

from __future__ import annotations

__all__ = ["FmuError", "FmuRuntimeError", "ExportError"]


class FmuError(ValueError):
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


class FmuRuntimeError(RuntimeError):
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


class ExportError(RuntimeError):
    """The FMU could not be built: no C compiler, or CasADi's output is not what we patch."""
