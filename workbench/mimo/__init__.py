"""The 4x4 problem (every heater in, every midpoint out) under its short names.

The paper closes with MIMO design as future work; the workbench designs any
square channel set with one pipeline, the paper's single channel being its
1x1 case: the model (:func:`workbench.model.analysis.design_model`), the inner
loop (:class:`workbench.control.innerloop.InnerLoop`), the learning filter
(:class:`workbench.control.learning.LearningFilter`), problem (38), its
backends, certification and baseline (:mod:`workbench.design`). The names here
are that code under the names ``workbench mimo``, the report and the studies
have used (no logic of their own); its trials are those of the one runner
(:func:`workbench.runner.trials.run_trials`) under ``run_mimo_trials``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

from ..control.innerloop import InnerLoop as MimoInnerLoop
from ..control.learning import LearningFilter as FirMatrix
from ..core import defaults
from ..core.errors import OptionError
from ..design import (
    BACKENDS,
    Decentralised,
    DenseFigures,
    DesignSettings,
    decentralised,
    design,
    sigma_max,
)
from ..design import DenseCertificate as MimoCertificate
from ..design import Design as MimoDesign
from ..design import DesignProblem as MimoDesignProblem
from ..design import DesignResult as MimoDesignResult
from ..design import certify_dense as certify_mimo
from ..design import solve as solve_mimo
from ..model.analysis import ALL_SEGMENTS, design_model
from ..model.analysis import DesignModel as MimoModel
from ..runner.trials import TrialRun as MimoTrialRun
from ..runner.trials import TrialSettings, run_trials
from ..signals.reference import MimoReference, default_mimo_reference, load_mimo_reference

__all__ = [
    "BACKENDS",
    "MimoModel",
    "mimo_model",
    "MimoInnerLoop",
    "MimoDesignSettings",
    "MimoDesignProblem",
    "MimoDesignResult",
    "MimoCertificate",
    "Decentralised",
    "DenseFigures",
    "solve_mimo",
    "certify_mimo",
    "decentralised",
    "sigma_over",
    "FirMatrix",
    "MimoReference",
    "MimoTrialSettings",
    "MimoTrialRun",
    "default_mimo_reference",
    "load_mimo_reference",
    "run_mimo_trials",
    "check_plant_spec",
    "MimoDesign",
    "design_mimo",
]

#: The 4x4 design model of :func:`~workbench.model.analysis.design_model`.
mimo_model = partial(design_model, inputs=ALL_SEGMENTS, outputs=ALL_SEGMENTS)
#: The 4x4 pipeline, :func:`workbench.design.design` with every heater and midpoint.
design_mimo = partial(design, inputs=ALL_SEGMENTS, outputs=ALL_SEGMENTS)
#: :func:`workbench.design.sigma_max` under its earlier name.
sigma_over = sigma_max
#: The one trial runner, :func:`workbench.runner.trials.run_trials`, under its 4x4 name.
run_mimo_trials = run_trials


@dataclass(frozen=True)
class MimoTrialSettings(TrialSettings):
    """:class:`~workbench.runner.trials.TrialSettings` with the 4x4 runs' default of no
    actuator limits (``u_min = u_max = None``: give them, as ``workbench mimo`` does)."""

    u_min: float | None = None
    u_max: float | None = None


def check_plant_spec(spec: str) -> str:
    """Refuse, before any work, a plant that cannot have all four heaters and sensors.

    Raises
    ------
    OptionError
        ``plant``, unless ``spec`` is ``pde``, ``midr:M`` or ``fmu:PATH``.
    """
    kind = str(spec).partition(":")[0].strip().lower()
    if kind not in ("pde", "midr", "fmu"):
        raise OptionError(
            "plant",
            "pde, midr:M or fmu:PATH for MIMO trials (a plant with every heater and sensor)",
            spec,
        )
    return spec


@dataclass(frozen=True)
class MimoDesignSettings(DesignSettings):
    """:class:`~workbench.design.DesignSettings` with the 4x4 designs' default bound
    ``g`` (:data:`workbench.core.defaults.MIMO_DESIGN_G`)."""

    g: float = defaults.MIMO_DESIGN_G
