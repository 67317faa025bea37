"""Registers to numbers and back, through pymodbus's own converters.

A value of ``n`` 16-bit registers is packed big-endian within each register;
``word_order`` says whether the high word comes first (``big``) or last
(``little``), as the configuration of the signal says.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from pymodbus.client.mixin import ModbusClientMixin

from .config import DTYPES, Register

__all__ = ["decode", "encode", "saturate"]

_DT = ModbusClientMixin.DATATYPE
_TYPES = {
    "int16": _DT.INT16,
    "uint16": _DT.UINT16,
    "int32": _DT.INT32,
    "uint32": _DT.UINT32,
    "float32": _DT.FLOAT32,
    "float64": _DT.FLOAT64,
}


def decode(reg: Register, words: Sequence[int]) -> float:
    """The number that ``words`` (``reg.count`` registers) encode."""
    value = ModbusClientMixin.convert_from_registers(
        list(words),
        _TYPES[reg.dtype],
        word_order=reg.word_order,  # type: ignore[arg-type]
    )
    return float(value)  # type: ignore[arg-type]


def saturate(reg: Register, raw: float) -> float | int:
    """``raw`` as the register type can hold it: integers rounded and clipped.

    A non-finite value in an integer type becomes the type's largest value (the
    code most transmitters send for a broken sensor).
    """
    ints = DTYPES[reg.dtype][2]
    if ints is None:
        return float(raw)
    if not math.isfinite(raw):
        return ints[1]
    return int(min(max(round(raw), ints[0]), ints[1]))


def encode(reg: Register, raw: float) -> list[int]:
    """The registers of the number ``raw`` (saturated to the type, see :func:`saturate`)."""
    return ModbusClientMixin.convert_to_registers(
        saturate(reg, raw),
        _TYPES[reg.dtype],
        word_order=reg.word_order,  # type: ignore[arg-type]
    )
