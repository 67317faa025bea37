"""The model-exchange FMU (FMI 3.0): CasADi's own ``DaeBuilder`` export, compiled and packed
by CasADi, with the corrections of :mod:`workbench.fmu.casadi_patch`.

CasADi 3.8 writes FMI 3.0 model exchange only, so ``fmi=2`` with ``kind="me"``
is refused (:class:`~workbench.fmu.settings.ExportConfig`).
"""

from __future__ import annotations

import os
from pathlib import Path

import casadi as ca

from ..fmi.errors import ExportError
from . import casadi_patch
from .compiler import fmi_headers
from .model import FmuModel, build_model
from .settings import ExportConfig

__all__ = ["dae_builder", "build_me"]


def dae_builder(config: ExportConfig, model: FmuModel | None = None) -> ca.DaeBuilder:
    """The CasADi ``DaeBuilder`` of the model-exchange FMU (before export).

    States ``theta_<segment>_<m>`` (K, ``initial="exact"``), the FMU's inputs,
    tunable parameters and outputs, with their units.
    """
    model = model or build_model(config)
    dae = ca.DaeBuilder(config.model_identifier)
    xs = [
        dae.add(
            n, "local", "continuous", {"initial": "exact", "start": model.state_start, "unit": "K"}
        )
        for n in model.state_names
    ]
    us = [
        dae.add(n, "input", "continuous", {"start": s, "unit": unit})
        for n, s, unit in zip(model.input_names, model.input_start, model.input_units, strict=True)
    ]
    ps = [
        dae.add(n, "parameter", "tunable", {"start": float(s), "unit": unit})
        for n, s, unit in zip(
            model.parameter_names, model.parameter_start, model.parameter_units, strict=True
        )
    ]
    xdot, y = model.function(ca.vertcat(*xs), ca.vertcat(*us), ca.vertcat(*ps))
    for i, xi in enumerate(xs):
        dae.eq(dae.der(xi), xdot[i])
    for i, (name, unit) in enumerate(zip(model.output_names, model.output_units, strict=True)):
        dae.eq(dae.add(name, "output", "continuous", {"unit": unit}), y[i])
    return dae


def build_me(config: ExportConfig, model: FmuModel, work: Path) -> dict[str, str]:
    """Export, patch and compile the model-exchange FMU in ``work``.

    Returns
    -------
    dict of str to str
        Local path of every file of the FMU -> its path in the archive.
    """
    ident = config.model_identifier
    dae = dae_builder(config, model)
    n_equations = len(model.state_names) + len(model.output_names)
    cwd = os.getcwd()
    os.chdir(work)  # CasADi writes and compiles in the current directory
    try:
        files = dae.export_fmu({"no_warning": True})
        casadi_patch.patch_export(files, work, ident, n_equations)
        try:
            files = dae.compile_fmu(files, {"include_dirs": [fmi_headers()]})
        except RuntimeError as exc:
            raise ExportError(f"compiling the model-exchange FMU failed: {exc}") from None
    finally:
        os.chdir(cwd)
    return {str(work / local): arc for local, arc in files.items()}
