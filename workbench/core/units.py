"""Units at the FMU edge: the spellings an FMU may use, their SI base and conversion.

Inside the workbench every quantity is SI; an FMU (ours in a vendor's
configuration, or a vendor's own) may spell its variables in other units.
Each unit here is an SI base-unit signature ``(kg, m, s, K)`` with a factor and
an offset, as FMI's ``<BaseUnit>`` writes it: ``value_SI = factor * value + offset``.
The same table writes the ``<UnitDefinitions>`` of an exported FMU and
converts the values of a mapped one.
"""

from __future__ import annotations

from dataclasses import dataclass
from xml.sax.saxutils import escape

__all__ = [
    "Unit",
    "UNITS",
    "PERCENT",
    "si_factor",
    "si_offset",
    "unit_definitions_xml",
    "xml_escape",
]


@dataclass(frozen=True)
class Unit:
    """One unit: SI base exponents and the affine map to SI.

    Parameters
    ----------
    name : str
        Spelling, as in a model description (``degC``, ``W``).
    dims : tuple of int
        Exponents of (kg, m, s, K).
    factor, offset : float
        ``value_SI = factor * value + offset`` (offset in the SI unit, K for temperatures).
    """

    name: str
    dims: tuple[int, int, int, int]
    factor: float = 1.0
    offset: float = 0.0

    def to_si(self, value):
        """The value in SI units (works on floats, arrays and CasADi expressions)."""
        return self.factor * value + self.offset

    def from_si(self, value):
        """The value of an SI quantity in this unit."""
        return (value - self.offset) / self.factor


_W = (1, 2, -3, 0)
#: The units an FMU variable may have, by spelling.
UNITS: dict[str, Unit] = {
    u.name: u
    for u in [
        Unit("K", (0, 0, 0, 1)),
        Unit("degC", (0, 0, 0, 1), 1.0, 273.15),
        Unit("W", _W),
        Unit("mW", _W, 1e-3),
        Unit("kW", _W, 1e3),
        Unit("m", (0, 1, 0, 0)),
        Unit("cm", (0, 1, 0, 0), 1e-2),
        Unit("mm", (0, 1, 0, 0), 1e-3),
        Unit("kg/m^3", (1, -3, 0, 0)),
        Unit("g/cm^3", (1, -3, 0, 0), 1e3),
        Unit("J/(kg K)", (0, 2, -2, -1)),
        Unit("kJ/(kg K)", (0, 2, -2, -1), 1e3),
        Unit("W/(m^2 K)", (1, 0, -3, -1)),
        Unit("W/(m K)", (1, 1, -3, -1)),
        Unit("%", (0, 0, 0, 0), 1e-2),
    ]
}

#: The unit of a duty cycle: a heat flow in percent of a full-scale value (W).
PERCENT = "%"


def si_factor(unit: str, full_scale: float | None = None) -> float:
    """SI value per value in ``unit``: W per % of ``full_scale`` (in SI) for ``%``, else
    the factor of :data:`UNITS` (K per degC, m per mm, ...)."""
    if unit == PERCENT:
        return float(full_scale) / 100.0  # type: ignore[arg-type]
    return UNITS[unit].factor


def si_offset(unit: str) -> float:
    """SI value at 0 in ``unit`` (273.15 K for degC; 0 for ``%``)."""
    return 0.0 if unit == PERCENT else UNITS[unit].offset


def unit_definitions_xml(names: list[str] | set[str], indent: str = "    ") -> str:
    """``<UnitDefinitions>`` for the units ``names`` (FMI 2 and 3 share the syntax)."""
    lines = [f"{indent}<UnitDefinitions>"]
    for name in sorted(set(names)):
        u = UNITS[name]
        attrs = " ".join(
            f'{sym}="{exp}"' for sym, exp in zip(("kg", "m", "s", "K"), u.dims, strict=True) if exp
        )
        if u.factor != 1.0:
            attrs += f' factor="{u.factor!r}"'
        if u.offset != 0.0:
            attrs += f' offset="{u.offset!r}"'
        lines.append(
            f'{indent}{indent}<Unit name="{xml_escape(name)}"><BaseUnit {attrs.strip()}/></Unit>'
        )
    lines.append(f"{indent}</UnitDefinitions>")
    return "\n".join(lines)


def xml_escape(text: object) -> str:
    """``text`` as an XML attribute value (without the quotes)."""
    return escape(str(text), {'"': "&quot;"})
