"""The rod model in an FMU's variables: the CasADi function the FMU evaluates, and its names.

Conversions between the FMU's units and SI happen here, at the FMU's edge; the
MIDR model inside is :class:`workbench.model.midr.MidrModel` unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from ..core.errors import OptionError
from ..core.units import UNITS
from ..model.midr import MIDR
from ..model.rod import PARAMETERS
from .settings import ExportConfig

__all__ = ["FmuModel", "build_model"]


@dataclass(frozen=True)
class FmuModel:
    """The rod model in the FMU's variables: CasADi function and names.

    Attributes
    ----------
    function : casadi.Function
        ``wb_model(x, u, p) -> (xdot, y)``: states in K (SI), inputs and
        parameters and outputs in the FMU's units.
    state_names, input_names, output_names, parameter_names : list of str
        FMU variable names, in the order of ``x``, ``u``, ``y``, ``p``.
    input_units, output_units, parameter_units : list of str
    parameter_start : list of float
        Start values in the FMU's units.
    input_start : list of float
    state_start : float
        Initial value of every state, K.
    """

    function: ca.Function
    state_names: list[str]
    input_names: list[str]
    output_names: list[str]
    parameter_names: list[str]
    input_units: list[str]
    output_units: list[str]
    parameter_units: list[str]
    parameter_start: list[float]
    input_start: list[float]
    state_start: float

    @property
    def units(self) -> set[str]:
        """Every unit the FMU's variables use."""
        return {"K"} | set(self.input_units) | set(self.output_units) | set(self.parameter_units)


def build_model(config: ExportConfig) -> FmuModel:
    """The rod model of ``config`` in the FMU's names and units.

    Conversions to SI happen here, at the FMU's edge; the MIDR model inside is
    :class:`workbench.model.midr.MidrModel` unchanged.
    """
    itf = config.interface
    S = config.segments
    midr = MIDR(config.order).build(S)
    temp = UNITS[itf.temperature_unit]
    heat_names = [itf.heat_flow.format(i=i) for i in range(1, S + 1)]
    out_names = [itf.midpoint.format(i=i) for i in range(1, S + 1)]
    in_names = heat_names + [itf.ambient]
    p_names = [name for _, name, _ in itf.parameters]
    all_names = midr.state_names + in_names + out_names + p_names
    dup = sorted({n for n in all_names if all_names.count(n) > 1})
    if dup:
        raise OptionError("interface", "distinct variable names", ", ".join(dup))
    x = ca.SX.sym("theta", midr.n_states)
    u = ca.vertcat(*[ca.SX.sym(n) for n in in_names])
    p = ca.vertcat(*[ca.SX.sym(n) for n in p_names])
    qdot_si = itf.heat_flow_to_si(u[:S])
    theta_a_si = temp.to_si(u[S])
    order = {wb: k for k, (wb, _, _) in enumerate(itf.parameters)}
    p_si = ca.vertcat(
        *[UNITS[itf.parameters[order[wb]][2]].to_si(p[order[wb]]) for wb in PARAMETERS]
    )
    xdot = midr.rhs(x, qdot_si, theta_a_si, p_si)
    y = temp.from_si(midr.output(x))
    function = ca.Function("wb_model", [x, u, p], [xdot, y], ["x", "u", "p"], ["xdot", "y"])
    rod = config.rod
    p_start = [UNITS[unit].from_si(getattr(rod, wb)) for wb, _, unit in itf.parameters]
    return FmuModel(
        function=function,
        state_names=midr.state_names,
        input_names=in_names,
        output_names=out_names,
        parameter_names=p_names,
        input_units=[itf.heat_flow_unit] * S + [itf.temperature_unit],
        output_units=[itf.temperature_unit] * S,
        parameter_units=[unit for _, _, unit in itf.parameters],
        parameter_start=p_start,
        input_start=[0.0] * S + [itf.ambient_start],
        state_start=float(temp.to_si(itf.ambient_start)),
    )
