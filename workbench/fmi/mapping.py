"""The map of an FMU: which of its variables is which workbench signal, in which unit.

An FMU made by someone else names and scales its variables its own way: a
sensor ``T_sensor1`` in degC absolute, a Peltier element ``Peltier1_duty`` in
percent of 12 W. A map file (TOML) says so, once::

    [inputs]
    Qdot_1  = { variable = "Peltier1_duty", unit = "%", full_scale = 12.0 }  # W at 100 %
    theta_a = { variable = "T_ambient", unit = "degC", start = 21.5 }
    [outputs]
    theta_mid_1 = { variable = "T_sensor1", unit = "degC" }
    [parameters]
    length = { variable = "L_rod", unit = "mm", start = 320.0 }

Inputs are ``Qdot_1 .. Qdot_S`` and ``theta_a``, outputs ``theta_mid_1 ..
theta_mid_S``, parameters any of :data:`workbench.model.rod.PARAMETERS`; ``start`` is
in the variable's unit. The workbench's temperatures are relative to the initial
ambient temperature, which is the start value of the ``theta_a`` variable (from
the map, else from the FMU). Without a map, an FMU exported by the workbench is
read as it is: through the interface it records (``resources/workbench.json``), or
with the workbench's names and SI units.

:meth:`FmuMap.bind` checks the map against an FMU (each variable exists, has the
right causality, and the unit the map says) and returns the arrays that convert
at the FMU's edge.
"""

from __future__ import annotations

import math
import os
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from fmpy.model_description import ModelDescription

from ..core.units import PERCENT, UNITS, si_factor, si_offset
from ..model.rod import PARAMETERS
from .errors import FmuError

__all__ = ["MappedVariable", "FmuMap", "BoundMap", "load_map"]

_QDOT = re.compile(r"^Qdot_([1-9][0-9]*)$")
_MID = re.compile(r"^theta_mid_([1-9][0-9]*)$")


def si_unit(signal: str) -> str:
    """The SI unit of a workbench signal or parameter name (``W``, ``K``, ``m``, ...)."""
    if _QDOT.match(signal):
        return "W"
    if signal == "theta_a" or _MID.match(signal):
        return "K"
    if signal in PARAMETERS:
        return PARAMETERS[signal][1]
    raise ValueError(f"unknown workbench signal {signal!r}")


@dataclass(frozen=True)
class MappedVariable:
    """One workbench signal or parameter and the FMU variable that carries it.

    Parameters
    ----------
    signal : str
        Workbench name: ``Qdot_<i>``, ``theta_a``, ``theta_mid_<i>`` or a parameter name.
    variable : str
        Name of the FMU variable.
    unit : str
        Unit of the FMU variable (see :data:`workbench.core.units.UNITS`); ``%``
        for a heat flow in percent of ``full_scale``.
    full_scale : float, optional
        Heat flow at 100 %, W (with ``unit = "%"`` only).
    start : float, optional
        Value set before initialization, in ``unit``; for ``theta_a`` the initial
        ambient temperature that workbench temperatures are relative to.
    source : str
        Where the entry comes from (map file name), for messages.

    Raises
    ------
    FmuError
        For an unknown signal, a unit of the wrong quantity, a missing or
        non-positive full scale, or a non-finite start value.
    """

    signal: str
    variable: str
    unit: str
    full_scale: float | None = None
    start: float | None = None
    source: str = "map"

    def __post_init__(self) -> None:
        where = f"{self.signal}"
        try:
            si = si_unit(self.signal)
        except ValueError:
            raise FmuError(self.source, f"{where}: not a workbench signal or parameter") from None
        if not isinstance(self.variable, str) or not self.variable:
            raise FmuError(
                self.source, f"{where}: variable must be a non-empty name, got {self.variable!r}"
            )
        if not isinstance(self.unit, str):
            raise FmuError(
                self.source, f"{where}: unit must be a string, got {self.unit!r}", self.variable
            )
        for key in ("full_scale", "start"):
            value = getattr(self, key)
            if value is not None and (
                isinstance(value, bool)
                or not isinstance(value, int | float)
                or not math.isfinite(value)
            ):
                raise FmuError(
                    self.source,
                    f"{where}: {key} must be a finite number, got {value!r}",
                    self.variable,
                )
        unit = UNITS.get(self.unit)
        if self.unit == PERCENT:
            if si != "W":
                raise FmuError(
                    self.source, f"{where}: unit '%' is for heat flows only", self.variable
                )
            fs = self.full_scale
            if not isinstance(fs, int | float) or not (0 < fs < math.inf):
                raise FmuError(
                    self.source,
                    f"{where}: unit '%' needs full_scale > 0 (W at 100 %)",
                    self.variable,
                )
        elif unit is None or unit.dims != UNITS[si].dims:
            allowed = [n for n, u in UNITS.items() if u.dims == UNITS[si].dims]
            allowed += [PERCENT] if si == "W" else []
            raise FmuError(
                self.source,
                f"{where}: unit {self.unit!r} does not measure what {self.signal} is "
                f"(one of {', '.join(allowed)})",
                self.variable,
            )
        elif self.full_scale is not None:
            raise FmuError(self.source, f"{where}: full_scale is only for unit '%'", self.variable)
        if self.start is not None:
            if not isinstance(self.start, int | float) or not math.isfinite(self.start):
                raise FmuError(
                    self.source, f"{where}: start must be a finite number", self.variable
                )
            object.__setattr__(self, "start", float(self.start))

    @property
    def factor(self) -> float:
        """SI value per FMU value (W per %, K per degC, m per mm, ...)."""
        return si_factor(self.unit, self.full_scale)

    @property
    def offset(self) -> float:
        """SI value at FMU value 0 (273.15 K for degC)."""
        return si_offset(self.unit)

    def to_si(self, value: float) -> float:
        """SI value of an FMU value."""
        return self.factor * value + self.offset

    def from_si(self, value: float) -> float:
        """FMU value of an SI value."""
        return (value - self.offset) / self.factor


@dataclass(frozen=True)
class BoundMap:
    """A map checked against one FMU, as conversion arrays for the hot loop.

    FMU inputs are ``in_scale * u + in_offset`` of the workbench inputs ``u``
    (W, K relative); workbench outputs are ``out_scale * y + out_offset`` of the
    FMU outputs ``y``.

    Attributes
    ----------
    fmu : str
        FMU file name.
    segments : int
    in_vrs, out_vrs : numpy.ndarray of uint32
        Value references of the mapped inputs and outputs.
    in_scale, in_offset, out_scale, out_offset : numpy.ndarray
    in_names, out_names : tuple of str
        FMU variable names, for messages.
    start_values : tuple of (int, str, float)
        (value reference, variable, value in the FMU's unit) to set before initialization.
    reference_temperature : float
        Initial ambient temperature, K absolute; workbench temperatures are relative to it.
    parameters : dict
        Parameter name -> value, SI, of every mapped parameter (from the map or the FMU).
    """

    fmu: str
    segments: int
    in_vrs: np.ndarray
    out_vrs: np.ndarray
    in_scale: np.ndarray
    in_offset: np.ndarray
    out_scale: np.ndarray
    out_offset: np.ndarray
    in_names: tuple[str, ...]
    out_names: tuple[str, ...]
    start_values: tuple[tuple[int, str, float], ...]
    reference_temperature: float
    parameters: dict[str, float]


@dataclass(frozen=True)
class FmuMap:
    """Which FMU variable is which workbench input, output and parameter.

    Parameters
    ----------
    inputs : tuple of MappedVariable
        ``Qdot_1 .. Qdot_S`` then ``theta_a``.
    outputs : tuple of MappedVariable
        ``theta_mid_1 .. theta_mid_S``.
    parameters : tuple of MappedVariable
        Any of the physical parameters, each at most once.
    source : str
        The map file, or ``"default map"``.

    Raises
    ------
    FmuError
        If the signals are not complete and in order, or an FMU variable is mapped twice.
    """

    inputs: tuple[MappedVariable, ...]
    outputs: tuple[MappedVariable, ...]
    parameters: tuple[MappedVariable, ...] = ()
    source: str = "default map"

    def __post_init__(self) -> None:
        S = len(self.outputs)
        want_in = [f"Qdot_{i}" for i in range(1, S + 1)] + ["theta_a"]
        want_out = [f"theta_mid_{i}" for i in range(1, S + 1)]
        if S < 1 or [m.signal for m in self.outputs] != want_out:
            raise FmuError(
                self.source, "outputs must be theta_mid_1 .. theta_mid_S (S >= 1), one per segment"
            )
        heat = [m for m in self.inputs if _QDOT.match(m.signal)]
        if len(heat) != S:
            raise FmuError(
                self.source,
                f"{len(heat)} heat-flow inputs but {S} outputs: one of each per segment",
            )
        if [m.signal for m in self.inputs] != want_in:
            have = ", ".join(m.signal for m in self.inputs)
            raise FmuError(
                self.source, f"inputs must be {', '.join(want_in)} for {S} segments; got {have}"
            )
        names = [m.signal for m in self.parameters]
        if len(set(names)) != len(names):
            raise FmuError(self.source, "a parameter is mapped twice")
        variables = [m.variable for m in self.inputs + self.outputs + self.parameters]
        twice = sorted({v for v in variables if variables.count(v) > 1})
        if twice:
            raise FmuError(self.source, f"variable mapped twice: {', '.join(twice)}", twice[0])

    @property
    def segments(self) -> int:
        """Number of segments S."""
        return len(self.outputs)

    @classmethod
    def default(cls, segments: int, source: str = "default map") -> FmuMap:
        """The map of an FMU exported by the workbench with its own names and SI units."""
        inputs = tuple(
            MappedVariable(f"Qdot_{i}", f"Qdot_{i}", "W", source=source)
            for i in range(1, segments + 1)
        ) + (MappedVariable("theta_a", "theta_a", "K", source=source),)
        outputs = tuple(
            MappedVariable(f"theta_mid_{i}", f"theta_mid_{i}", "K", source=source)
            for i in range(1, segments + 1)
        )
        params = tuple(
            MappedVariable(p, p, u, source=source) for p, (_, u, _) in PARAMETERS.items()
        )
        return cls(inputs, outputs, params, source)

    @classmethod
    def for_fmu(
        cls, md: ModelDescription, fmu: str, metadata: Mapping[str, object] | None = None
    ) -> FmuMap:
        """The map of an FMU that comes without one.

        An FMU exported by the workbench records its interface (names, units,
        full scale, ambient start) in ``metadata``; its map follows from it, in
        whatever names and units it was exported. Any other FMU is read with the
        workbench's names and SI units, with as many segments as it has
        ``Qdot_<i>`` inputs; parameters it does not have are left out.

        Raises
        ------
        FmuError
            If the FMU has no interface record and no ``Qdot_1`` input (so it needs a map).
        """
        itf = (metadata or {}).get("interface")
        segments = (metadata or {}).get("segments")
        if isinstance(itf, Mapping) and isinstance(segments, int):
            return cls._from_interface(itf, segments, f"interface recorded in {fmu}")
        inputs = {v.name for v in md.modelVariables if v.causality == "input"}
        S = 0
        while f"Qdot_{S + 1}" in inputs:
            S += 1
        if S == 0:
            raise FmuError(
                fmu,
                "has no input 'Qdot_1': it is not a workbench FMU, give a map (--map)",
                "Qdot_1",
            )
        default = cls.default(S, source=f"default map of {fmu}")
        have = {v.name for v in md.modelVariables if v.causality == "parameter"}
        params = tuple(m for m in default.parameters if m.variable in have)
        return cls(default.inputs, default.outputs, params, default.source)

    @classmethod
    def _from_interface(cls, itf: Mapping[str, object], segments: int, source: str) -> FmuMap:
        """The map of the interface the exporter recorded (``resources/workbench.json``)."""
        try:
            temp = str(itf["temperature_unit"])
            heat = [
                MappedVariable(
                    f"Qdot_{i}",
                    str(itf["heat_flow"]).format(i=i),
                    str(itf["heat_flow_unit"]),
                    itf.get("full_scale"),  # type: ignore[arg-type]
                    source=source,
                )
                for i in range(1, segments + 1)
            ]
            amb = MappedVariable("theta_a", str(itf["ambient"]), temp, source=source)
            outputs = tuple(
                MappedVariable(
                    f"theta_mid_{i}", str(itf["midpoint"]).format(i=i), temp, source=source
                )
                for i in range(1, segments + 1)
            )
            params = tuple(
                MappedVariable(str(wb), str(name), str(unit), source=source)
                for wb, name, unit in itf["parameters"]  # type: ignore[attr-defined]
            )
        except (KeyError, TypeError, ValueError):
            raise FmuError(source, "the recorded interface is incomplete; give a map") from None
        return cls((*heat, amb), outputs, params, source)

    def bind(self, md: ModelDescription, fmu: str) -> BoundMap:
        """Check the map against an FMU's description and build the conversion arrays.

        Parameters
        ----------
        md : fmpy.model_description.ModelDescription
        fmu : str
            FMU file name, for messages.

        Raises
        ------
        FmuError
            If a mapped variable does not exist, has the wrong causality or type,
            or the FMU gives it another unit than the map.
        """
        variables = {v.name: v for v in md.modelVariables}
        want = {"input": self.inputs, "output": self.outputs, "parameter": self.parameters}
        for causality, entries in want.items():
            for m in entries:
                v = variables.get(m.variable)
                if v is None:
                    raise FmuError(
                        fmu, f"has no variable {m.variable!r} (mapped to {m.signal})", m.variable
                    )
                if v.causality != causality:
                    raise FmuError(
                        fmu,
                        f"variable {m.variable!r} (mapped to {m.signal}) is {v.causality}, "
                        f"not {causality}",
                        m.variable,
                    )
                if v.type not in ("Real", "Float64"):
                    raise FmuError(
                        fmu, f"variable {m.variable!r} is {v.type}, not Real", m.variable
                    )
                unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None)
                if unit and unit != m.unit:
                    raise FmuError(
                        fmu,
                        f"variable {m.variable!r} has unit {unit!r} but the map says {m.unit!r}",
                        m.variable,
                    )

        self._check_value_references(md, fmu)

        def fmu_start(m: MappedVariable) -> float | None:
            if m.start is not None:
                return m.start
            s = variables[m.variable].start
            return float(s) if s not in (None, "") else None

        amb = self.inputs[-1]
        amb_start = fmu_start(amb)
        ref = amb.to_si(amb_start if amb_start is not None else amb.from_si(0.0))
        in_scale = np.array([1.0 / m.factor for m in self.inputs])
        in_offset = np.array([-m.offset / m.factor for m in self.inputs])
        in_offset[-1] = (ref - amb.offset) / amb.factor
        out_scale = np.array([m.factor for m in self.outputs])
        out_offset = np.array([m.offset - ref for m in self.outputs])
        starts = [
            (variables[m.variable].valueReference, m.variable, m.start)
            for m in self.inputs + self.parameters
            if m.start is not None
        ]
        params: dict[str, float] = {}
        for m in self.parameters:
            s = fmu_start(m)
            if s is not None:
                params[m.signal] = m.to_si(s)
        return BoundMap(
            fmu=fmu,
            segments=self.segments,
            in_vrs=np.array([variables[m.variable].valueReference for m in self.inputs], np.uint32),
            out_vrs=np.array(
                [variables[m.variable].valueReference for m in self.outputs], np.uint32
            ),
            in_scale=in_scale,
            in_offset=in_offset,
            out_scale=out_scale,
            out_offset=out_offset,
            in_names=tuple(m.variable for m in self.inputs),
            out_names=tuple(m.variable for m in self.outputs),
            start_values=tuple(starts),  # type: ignore[arg-type]
            reference_temperature=float(ref),
            parameters=params,
        )

    def _check_value_references(self, md: ModelDescription, fmu: str) -> None:
        """Refuse mapped variables that share a value reference with another variable.

        Two mapped variables on one value reference (two heaters on one input, an
        input that is also an output) would be one FMU variable under two names:
        a miswired FMU or map. FMI 2 allows aliases (several names of one
        variable); a mapped variable may share its value reference only with
        unmapped aliases of the same causality.
        """
        by_vr: dict[tuple[str, int], list[Any]] = {}
        for v in md.modelVariables:
            by_vr.setdefault((v.type, v.valueReference), []).append(v)
        mapped = {m.variable: m for m in self.inputs + self.outputs + self.parameters}
        for m in mapped.values():
            v = next(x for x in md.modelVariables if x.name == m.variable)
            for other in by_vr[(v.type, v.valueReference)]:
                if other.name == v.name:
                    continue
                if other.name in mapped or other.causality != v.causality:
                    what = (
                        f"mapped to {mapped[other.name].signal}"
                        if other.name in mapped
                        else other.causality
                    )
                    raise FmuError(
                        fmu,
                        f"variables {v.name!r} (mapped to {m.signal}) and {other.name!r} "
                        f"({what}) share the value reference {v.valueReference}: one FMU "
                        "variable under two names; refused",
                        v.name,
                    )

    def parameter(self, name: str) -> MappedVariable | None:
        """The entry of parameter ``name``, or None if it is not mapped."""
        return next((m for m in self.parameters if m.signal == name), None)


def load_map(path: str | os.PathLike[str]) -> FmuMap:
    """Read a map file (TOML, see the module docstring).

    Raises
    ------
    FmuError
        If the file is missing or not TOML, a table or key is unknown, or an entry is invalid.
    """
    p = Path(path)
    if not p.is_file():
        raise FmuError(str(path), "no such map file")
    try:
        with p.open("rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise FmuError(p.name, f"is not valid TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise FmuError(p.name, f"is not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise FmuError(p.name, f"cannot be read: {exc.strerror or exc}") from None
    for key in data:
        if key not in ("inputs", "outputs", "parameters"):
            raise FmuError(p.name, f"unknown table [{key}] (tables: inputs, outputs, parameters)")

    def entries(table: str) -> list[MappedVariable]:
        section = data.get(table, {})
        if not isinstance(section, Mapping):
            raise FmuError(p.name, f"[{table}] must be a table")
        out = []
        for signal, entry in section.items():
            if not isinstance(entry, Mapping) or "variable" not in entry or "unit" not in entry:
                raise FmuError(
                    p.name, f"{table}.{signal} must be {{ variable = ..., unit = ... }}", signal
                )
            extra = set(entry) - {"variable", "unit", "full_scale", "start"}
            if extra:
                raise FmuError(
                    p.name,
                    f"{table}.{signal}: unknown key {sorted(extra)[0]!r} "
                    "(keys: variable, unit, full_scale, start)",
                    signal,
                )
            try:
                out.append(
                    MappedVariable(
                        signal,
                        entry["variable"],
                        entry["unit"],
                        entry.get("full_scale"),
                        entry.get("start"),
                        source=p.name,
                    )
                )
            except FmuError as exc:  # name the key as the file spells it: table.signal
                text = str(exc).removeprefix(f"{p.name}: ")
                raise FmuError(p.name, f"{table}.{text}", exc.variable) from None
        return out

    def order(m: MappedVariable) -> tuple[int, int]:
        hit = _QDOT.match(m.signal) or _MID.match(m.signal)
        return (0, int(hit.group(1))) if hit else (1, 0)

    inputs = sorted(entries("inputs"), key=order)
    outputs = sorted(entries("outputs"), key=order)
    params = entries("parameters")
    for m in outputs:
        if not _MID.match(m.signal):
            raise FmuError(p.name, f"outputs.{m.signal}: outputs are theta_mid_<i>", m.signal)
    for m in inputs:
        if not (_QDOT.match(m.signal) or m.signal == "theta_a"):
            raise FmuError(p.name, f"inputs.{m.signal}: inputs are Qdot_<i> and theta_a", m.signal)
    for m in params:
        if m.signal not in PARAMETERS:
            raise FmuError(
                p.name, f"parameters.{m.signal}: one of {', '.join(PARAMETERS)}", m.signal
            )
    return FmuMap(tuple(inputs), tuple(outputs), tuple(params), source=p.name)
