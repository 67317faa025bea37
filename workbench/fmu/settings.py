"""What an FMU export makes: the model, kind and FMI version (:class:`ExportConfig`) and
the FMU's names and units of the workbench's signals (:class:`Interface`).

Both are frozen and checked when built: a bad value raises
:class:`~workbench.core.errors.OptionError` naming the field and its allowed
range. Read from an export recipe by :func:`workbench.fmu.recipe.load_export_config`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field

from ..core import defaults
from ..core.errors import OptionError, check_int, check_positive
from ..core.units import PERCENT, UNITS, Unit
from ..model.rod import PARAMETERS, Rod

__all__ = ["Interface", "ExportConfig", "KINDS"]

#: Kinds of FMU and the FMI versions each can be exported as.
KINDS: dict[str, tuple[int, ...]] = {"me": (3,), "cs": (2, 3)}

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")
_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def _check_unit(option: str, unit: str, si_unit: str, allow_percent: bool = False) -> Unit:
    u = UNITS.get(unit)
    want = UNITS[si_unit].dims
    if u is None or (u.dims != want and not (allow_percent and unit == PERCENT)):
        allowed = sorted(n for n, v in UNITS.items() if v.dims == want)
        if allow_percent:
            allowed.append(PERCENT)
        raise OptionError(option, "one of " + ", ".join(allowed), unit)
    return u


def _check_name(option: str, name: object) -> str:
    if not isinstance(name, str) or not _NAME.match(name):
        raise OptionError(option, "a name of letters, digits, _ and . (structured FMI name)", name)
    return name


@dataclass(frozen=True)
class Interface:
    """How an FMU names and scales the workbench's signals and parameters.

    Parameters
    ----------
    model_identifier : str
        C identifier of the FMU; ``{order}`` and ``{segments}`` are filled in.
    heat_flow, midpoint : str
        Name patterns of the heat-flow inputs and midpoint-temperature outputs;
        ``{i}`` is the segment number from 1.
    ambient : str
        Name of the ambient-temperature input.
    heat_flow_unit : str
        Unit of the heat-flow inputs (``W``, ``mW``, ``kW`` or ``%`` of ``full_scale``).
    full_scale : float, optional
        Heat flow at 100 %, W; required with ``heat_flow_unit = "%"``.
    temperature_unit : str
        Unit of all temperatures (``K`` or ``degC``).
    ambient_start : float
        Start value of the ambient temperature in ``temperature_unit``; the rod
        starts at this temperature, in equilibrium. 0 K is the workbench's
        convention (temperatures relative to the initial ambient).
    parameters : tuple of (str, str, str)
        (workbench name, FMU name, FMU unit) for each of the physical
        parameters of :data:`workbench.model.rod.PARAMETERS`; the workbench names in
        SI units by default.
    """

    model_identifier: str = defaults.FMU_MODEL_IDENTIFIER
    heat_flow: str = "Qdot_{i}"
    ambient: str = "theta_a"
    midpoint: str = "theta_mid_{i}"
    heat_flow_unit: str = "W"
    full_scale: float | None = None
    temperature_unit: str = "K"
    ambient_start: float = 0.0
    parameters: tuple[tuple[str, str, str], ...] = tuple(
        (p, p, unit) for p, (_, unit, _) in PARAMETERS.items()
    )

    def __post_init__(self) -> None:
        for opt in ("heat_flow", "midpoint"):
            pattern = getattr(self, opt)
            if not isinstance(pattern, str) or "{i}" not in pattern:
                raise OptionError(f"interface.{opt}", "a name pattern containing {i}", pattern)
            _check_name(f"interface.{opt}", pattern.replace("{i}", "1"))
        _check_name("interface.ambient", self.ambient)
        ident = str(self.model_identifier).replace("{order}", "3").replace("{segments}", "4")
        if not _IDENT.match(ident):
            raise OptionError("interface.model_identifier", "a C identifier", self.model_identifier)
        _check_unit("interface.heat_flow_unit", self.heat_flow_unit, "W", allow_percent=True)
        if self.heat_flow_unit == PERCENT:
            object.__setattr__(
                self, "full_scale", check_positive("interface.full_scale", self.full_scale, "W")
            )
        elif self.full_scale is not None:
            raise OptionError(
                "interface.full_scale", "given only with heat_flow_unit = '%'", self.full_scale
            )
        _check_unit("interface.temperature_unit", self.temperature_unit, "K")
        try:
            start = float(self.ambient_start)
        except (TypeError, ValueError):
            start = math.nan
        if not math.isfinite(start):
            raise OptionError("interface.ambient_start", "a finite number", self.ambient_start)
        object.__setattr__(self, "ambient_start", start)
        params = tuple(tuple(p) for p in self.parameters)
        if sorted(p[0] for p in params) != sorted(PARAMETERS) or any(len(p) != 3 for p in params):
            raise OptionError(
                "interface.parameters",
                "one (name, fmu name, unit) for each of " + ", ".join(PARAMETERS),
                self.parameters,
            )
        for wb, name, unit in params:
            _check_name(f"interface.parameters.{wb}", name)
            _check_unit(f"interface.parameters.{wb}.unit", unit, PARAMETERS[wb][1])
        object.__setattr__(self, "parameters", params)

    def heat_flow_to_si(self, value):
        """Heat flow in W of a value in the FMU's unit (floats or CasADi expressions)."""
        if self.heat_flow_unit == PERCENT:
            return value * (self.full_scale / 100.0)
        return UNITS[self.heat_flow_unit].to_si(value)

    @classmethod
    def from_table(cls, table: Mapping[str, object]) -> Interface:
        """An interface from the ``[interface]`` table of an export recipe."""
        table = dict(table)
        params_table = table.pop("parameters", {})
        known = {f for f in cls.__dataclass_fields__ if f != "parameters"}
        for key in table:
            if key not in known:
                raise OptionError("interface", "keys among " + ", ".join(sorted(known)), key)
        if not isinstance(params_table, Mapping):
            raise OptionError("interface.parameters", "a table", params_table)
        for key in params_table:
            if key not in PARAMETERS:
                raise OptionError(
                    "interface.parameters", "names among " + ", ".join(PARAMETERS), key
                )
        params = []
        for p, (_, unit, _) in PARAMETERS.items():
            entry = params_table.get(p, {})
            if not isinstance(entry, Mapping):
                raise OptionError(f"interface.parameters.{p}", "{ name = ..., unit = ... }", entry)
            params.append((p, entry.get("name", p), entry.get("unit", unit)))
        return cls(**table, parameters=tuple(params))  # type: ignore[arg-type]


@dataclass(frozen=True)
class ExportConfig:
    """What to export: model, kind, FMI version and interface.

    Parameters
    ----------
    order, segments : int
        MIDR order M (>= 1) and number of segments S (>= 1).
    kind : {"me", "cs"}
        Model exchange or co-simulation.
    fmi : {2, 3}
        FMI version; model exchange is FMI 3 only (CasADi 3.8).
    rod : Rod
        Start values of the physical parameters; its segment count is replaced by ``segments``.
    interface : Interface
        Variable names and units.
    sample_time : float
        Step size of the FMU's default experiment, s.
    """

    order: int = defaults.ORDER
    segments: int = defaults.SEGMENTS
    kind: str = defaults.FMU_KIND
    fmi: int = defaults.FMU_FMI_VERSION
    rod: Rod = field(default_factory=Rod.paper)
    interface: Interface = field(default_factory=Interface)
    sample_time: float = defaults.SAMPLE_TIME

    def __post_init__(self) -> None:
        object.__setattr__(self, "order", check_int("order", self.order, 1))
        object.__setattr__(self, "segments", check_int("segments", self.segments, 1))
        if self.kind not in KINDS:
            raise OptionError("kind", "one of " + ", ".join(KINDS), self.kind)
        fmi = self.fmi
        if isinstance(fmi, bool) or fmi not in (2, 3):
            raise OptionError("fmi", "2 or 3", fmi)
        if fmi not in KINDS[self.kind]:
            raise OptionError(
                "fmi",
                "3 with --kind me (CasADi 3.8 exports FMI 3.0 model exchange only; "
                "--kind cs offers FMI 2 and 3)",
                fmi,
            )
        if self.rod.segments != self.segments:
            object.__setattr__(self, "rod", self.rod.with_params(segments=self.segments))
        object.__setattr__(
            self, "sample_time", check_positive("sample_time", self.sample_time, "s")
        )

    @property
    def model_identifier(self) -> str:
        """The C identifier of the FMU."""
        return self.interface.model_identifier.format(order=self.order, segments=self.segments)
