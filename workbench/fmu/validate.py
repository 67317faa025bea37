"""Validation of an FMU: fmpy's check of its description, then a run against the internal model.

The numerical comparison drives the FMU through :class:`~workbench.fmi.plant.FmuPlant`
(with its map, if any) on the standard input sequence of
:func:`standard_inputs` and compares every midpoint temperature with the
internal ``midr:M`` plant of :func:`workbench.plants.make_plant` (the exact
zero-order-hold discretisation of MIDR(M), the plant the trial runner uses)
for a rod with the FMU's parameter values.

It checks any FMU (the workbench's or a vendor's) and uses nothing of the export
side; it lives in this package, not with the FMU runner of :mod:`workbench.fmi`,
because its reference is a plant of :func:`workbench.plants.make_plant`, a layer
above :mod:`workbench.fmi`.
"""

from __future__ import annotations

import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from fmpy.validation import validate_fmu as fmpy_validate

from ..core import defaults
from ..core.errors import PlantFault, check_int, check_positive
from ..fmi.archive import open_fmu
from ..fmi.errors import FmuRuntimeError
from ..model.rod import PARAMETERS, Rod

__all__ = ["ValidationReport", "standard_inputs", "validate_fmu"]


@dataclass(frozen=True)
class ValidationReport:
    """The outcome of :func:`validate_fmu`.

    Attributes
    ----------
    fmu : str
        The file.
    problems : list of str
        fmpy's findings on the model description, and a failed run; empty when clean.
    max_abs_error : float or None
        Largest difference from the internal model over all outputs and samples, K
        (None if the run failed).
    max_abs_error_per_output : list of float or None
        The same per midpoint, K (None if the run failed).
    fmi_version : str
    kind : str
        ``"cs"`` or ``"me"``.
    order, segments : int
        MIDR order of the internal model and number of segments.
    steps : int
        Samples simulated.
    sample_time : float
        s.
    seconds_per_step : float
        Wall-clock cost of one FMU step (set inputs, step, get outputs), s.
    tolerance : float
        Pass threshold on ``max_abs_error``, K.
    parameters : dict
        Physical parameters of the comparison, SI.
    """

    fmu: str
    problems: list[str]
    max_abs_error: float | None
    max_abs_error_per_output: list[float] | None
    fmi_version: str
    kind: str
    order: int
    segments: int
    steps: int
    sample_time: float
    seconds_per_step: float
    tolerance: float
    parameters: dict[str, float]

    @property
    def passed(self) -> bool:
        """No problems and within the tolerance."""
        return (
            not self.problems
            and self.max_abs_error is not None
            and self.max_abs_error <= self.tolerance
        )

    def as_dict(self) -> dict[str, object]:
        """All fields and ``passed``, for JSON."""
        out = asdict(self)
        out["passed"] = self.passed
        return out


def standard_inputs(
    segments: int,
    sample_time: float = defaults.SAMPLE_TIME,
    duration: float = defaults.FMU_VALIDATION_DURATION,
    heat_step: float = defaults.FMU_VALIDATION_HEAT_STEP,
    ambient_step: float = defaults.FMU_VALIDATION_AMBIENT_STEP,
) -> np.ndarray:
    """The standard validation sequence: a step on every heat flow, then on the ambient.

    The duration is cut into ``segments + 2`` equal windows; the heat flow of
    segment i steps to ``heat_step`` at the start of window i (i = 1 .. S), the
    ambient temperature by ``ambient_step`` at the start of window S + 1, and
    every heat flow back to 0 at the start of the last window but its second
    half, so that both step directions are seen.

    Parameters
    ----------
    segments : int
        S (>= 1).
    sample_time : float
        T_s, s.
    duration : float
        s; one hour by default.
    heat_step : float
        W.
    ambient_step : float
        K.

    Returns
    -------
    numpy.ndarray, shape (N, S + 1)
        Inputs of each sample: heat flows (W), then ambient temperature (K, relative).
    """
    S = check_int("segments", segments, 1)
    ts = check_positive("sample_time", sample_time, "s")
    n = int(round(check_positive("duration", duration, "s") / ts))
    t = np.arange(n) * ts
    window = duration / (S + 2)
    u = np.zeros((n, S + 1))
    for i in range(1, S + 1):
        u[:, i - 1] = np.where(t >= i * window, heat_step, 0.0)
    u[t >= (S + 1.5) * window, :S] = 0.0
    u[:, S] = np.where(t >= (S + 1) * window, ambient_step, 0.0)
    return u


def validate_fmu(
    path: str | os.PathLike[str],
    map_path: str | os.PathLike[str] | None = None,
    *,
    order: int | None = None,
    sample_time: float = defaults.SAMPLE_TIME,
    duration: float = defaults.FMU_VALIDATION_DURATION,
    kind: str = "auto",
    tolerance: float = defaults.FMU_VALIDATION_TOLERANCE,
    isolation: str = defaults.FMU_ISOLATION,
) -> ValidationReport:
    """Check an FMU with fmpy and compare it with the internal model.

    Parameters
    ----------
    path : path-like
        The FMU.
    map_path : path-like, optional
        Its map (:mod:`workbench.fmi.mapping`).
    order : int, optional
        MIDR order of the internal model; what the workbench recorded in the
        FMU if it exported it, else :data:`workbench.core.defaults.ORDER`.
    sample_time, duration : float
        s.
    kind : {"auto", "cs", "me"}
        Interface to run.
    tolerance : float
        K.
    isolation : {"auto", "process", "in-process"}
        Where the FMU's native code runs (:class:`~workbench.fmi.plant.FmuPlant`).

    Returns
    -------
    ValidationReport

    Raises
    ------
    FmuError
        If the file or the map is bad (missing, corrupt, no binary, unknown variable, unit).
    """
    from ..fmi.plant import FmuPlant
    from ..plants import make_plant

    archive = open_fmu(path)
    problems = [str(p).strip() for p in fmpy_validate(str(archive.path))]
    m = order if order is not None else archive.metadata.get("order", defaults.ORDER)
    m = check_int("order", m, 1)
    plant = FmuPlant(archive.path, map_path, sample_time, kind=kind, isolation=isolation)
    try:
        S = plant.bound_map.segments
        rod = Rod.paper().with_params(plant.parameters, segments=S)
        reference = make_plant(f"midr:{m}", rod, sample_time)
        u = standard_inputs(S, sample_time, duration)
        err = np.zeros(S)
        cost = 0.0
        max_err: float | None = None
        try:
            y_fmu = plant.reset()
            y_ref = reference.reset()
            err = np.maximum(err, np.abs(y_fmu - y_ref))
            for k in range(len(u)):
                t0 = time.perf_counter()
                y_fmu = plant.step(u[k])
                cost += time.perf_counter() - t0
                err = np.maximum(err, np.abs(y_fmu - reference.step(u[k])))
            max_err = float(err.max())
        except (FmuRuntimeError, PlantFault) as exc:
            problems.append(f"simulation failed: {exc}")
        finally:
            reference.stop()
        return ValidationReport(
            fmu=str(Path(path)),
            problems=problems,
            max_abs_error=max_err,
            max_abs_error_per_output=None if max_err is None else [float(e) for e in err],
            fmi_version=archive.fmi_version,
            kind=plant.kind,
            order=m,
            segments=S,
            steps=len(u),
            sample_time=float(sample_time),
            seconds_per_step=cost / max(len(u), 1),
            tolerance=float(tolerance),
            parameters={p: float(getattr(rod, p)) for p in PARAMETERS},
        )
    finally:
        plant.stop()
