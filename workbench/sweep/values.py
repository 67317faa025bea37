"""Values of a spec, exactly as it writes them: numbers with units, percentages and ranges.

A study's coordinates are looked up by the values the spec gives
(``ds.sel(cutoff_hz=0.026)`` for ``cutoff_hz = "26 mHz"``), so a value must be the
double nearest to the decimal number the spec means, not the product of two doubles
(``26 * 1e-3`` is 0.026000000000000002). Every number is therefore taken as a decimal
(a TOML float by its shortest ``repr``, which reads back to the same double), converted
to SI units and spread over a range in decimal arithmetic, and rounded to a double once
at the end. Only a logarithmic range, whose points are not decimal numbers, is computed
in floating point (its end points are exact).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from decimal import Decimal, InvalidOperation
from typing import Any

import numpy as np

from ..errors import OptionError
from ..rod import Rod
from .params import PARAMS, ROD_NAMES, UNITS, did_you_mean

__all__ = ["decimal_of", "spec_value", "grid_values", "check_keys", "MAX_AXIS"]

#: Most values of one axis of a grid.
MAX_AXIS = 100_000

_NUMBER = re.compile(r"\s*([-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")


def check_keys(table: object, allowed: tuple[str, ...] | list[str], where: str) -> Mapping:
    """``table`` if it is a table whose keys are all in ``allowed``, else OptionError
    naming the first unknown key (with the closest allowed one)."""
    if not isinstance(table, Mapping):
        raise OptionError(where or "the file", "a table", table)
    for key in table:
        if key not in allowed:
            raise OptionError(
                f"{where}.{key}" if where else key,
                "a known key" + did_you_mean(str(key), allowed) + ": " + ", ".join(allowed),
                key,
            )
    return table


def decimal_of(x: int | float) -> Decimal:
    """The decimal number a TOML number stands for (a float by its shortest repr)."""
    return Decimal(x) if isinstance(x, int) else Decimal(repr(float(x)))


def _decimal(name: str, raw: object, where: str, rod: Rod) -> Decimal:
    """A numeric spec value of parameter ``name`` in SI units, as an exact decimal."""
    param = PARAMS[name]
    if isinstance(raw, bool) or not isinstance(raw, int | float | str):
        raise OptionError(where, param.allowed(), raw)
    if not isinstance(raw, str):
        if not math.isfinite(raw):
            raise OptionError(where, param.allowed(), raw)
        return decimal_of(raw)
    m = _NUMBER.fullmatch(raw)
    factors = UNITS.get(param.unit, {})
    if m is None:
        base = name[6:] if name.startswith("truth_") else name
        spellings = [u for u in factors if u != "1"] + (["%"] if base in ROD_NAMES else [])
        allowed = f"a finite number in {param.unit}" if param.unit != "1" else "a finite number"
        if spellings:
            allowed += " or 'VALUE UNIT' with a unit of " + ", ".join(spellings)
        raise OptionError(where, allowed, raw)
    try:
        x = Decimal(m.group(1))
    except InvalidOperation:  # pragma: no cover - the pattern admits only decimals
        raise OptionError(where, "a decimal number", raw) from None
    unit = " ".join(m.group(2).split())
    if unit == "%":
        base = name[6:] if name.startswith("truth_") else name
        if base not in ROD_NAMES:
            raise OptionError(where, "a percentage only for rod parameters", raw)
        return x / 100 * decimal_of(float(getattr(rod, base)))
    if not unit and param.unit == "1":
        return x
    if unit not in factors:
        raise OptionError(
            where,
            f"'VALUE UNIT' with a unit of {param.unit}"
            + did_you_mean(unit, list(factors))
            + ": "
            + ", ".join(factors),
            raw,
        )
    return x * factors[unit]


def _number(name: str, x: Decimal) -> int | float:
    if PARAMS[name].kind == "int" and x == x.to_integral_value():
        return int(x)
    return float(x)


def spec_value(name: str, raw: object, where: str, rod: Rod) -> Any:
    """A spec value of parameter ``name`` in SI units (not yet range-checked).

    Parameters
    ----------
    name : str
        A parameter of :data:`workbench.sweep.params.PARAMS`.
    raw : object
        The value as TOML gives it: a number in the parameter's SI unit, a text
        ``"VALUE UNIT"`` or ``"VALUE %"`` (of the nominal rod's value), or a text
        for a text parameter.
    where : str
        The key, for errors.
    rod : Rod
        The nominal rod (for percentages).

    Returns
    -------
    int, float or str
        The double nearest to the exact value (an int for an integral integer parameter).
    """
    if PARAMS[name].kind == "str":
        return raw
    return _number(name, _decimal(name, raw, where, rod))


def _range(name: str, raw: Mapping[str, Any], where: str, rod: Rod) -> list[Any]:
    check_keys(raw, ("start", "stop", "num", "step", "scale"), where)
    if not {"start", "stop"} <= set(raw):
        raise OptionError(where, "a range with start and stop", dict(raw))
    start = _decimal(name, raw["start"], f"{where}.start", rod)
    stop = _decimal(name, raw["stop"], f"{where}.stop", rod)
    scale = raw.get("scale", "linear")
    if scale not in ("linear", "log"):
        raise OptionError(f"{where}.scale", "linear or log", scale)
    if stop < start:
        raise OptionError(where, "a range with start <= stop", f"{start} .. {stop}")
    if "num" in raw and "step" in raw:
        raise OptionError(where, "num or step, not both", dict(raw))
    if "num" in raw:
        num = raw["num"]
        if isinstance(num, bool) or not isinstance(num, int) or not 1 <= num <= MAX_AXIS:
            raise OptionError(f"{where}.num", f"an integer in [1, {MAX_AXIS}]", num)
        if scale == "log":
            if start <= 0:
                raise OptionError(f"{where}.start", "> 0 on a log scale", float(start))
            points = np.geomspace(float(start), float(stop), num).tolist()
            return [float(start), *points[1:-1], float(stop)][:num]
        if num == 1:
            return [_number(name, start)]
        return [_number(name, start + (stop - start) * i / (num - 1)) for i in range(num)]
    if scale == "log":
        raise OptionError(f"{where}.scale", "log only with num", scale)
    raw_step = raw.get("step", 1)
    if isinstance(raw_step, bool) or not isinstance(raw_step, int | float) or not raw_step > 0:
        raise OptionError(f"{where}.step", "a number > 0", raw_step)
    step = decimal_of(raw_step)
    count = int((stop - start) // step) + 1
    if count > MAX_AXIS:
        raise OptionError(where, f"a range of at most {MAX_AXIS} values", count)
    return [_number(name, start + step * i) for i in range(count)]


def grid_values(name: str, raw: object, where: str, rod: Rod) -> tuple[Any, ...]:
    """The checked, distinct values of a ``[grid]`` axis: a list or a range table.

    A range ``{ start, stop, num }`` is spread evenly (``scale = "log"``: geometrically),
    ``{ start, stop, step }`` steps from start up to stop (step 1 unless given); points
    are exact decimals rounded once, so ``0.02 * 3`` is 0.06.
    """
    param = PARAMS[name]
    if isinstance(raw, list):
        if not raw:
            raise OptionError(where, "a non-empty list or a range table", raw)
        values = [spec_value(name, v, f"{where}[{i}]", rod) for i, v in enumerate(raw)]
    elif isinstance(raw, Mapping):
        if param.kind == "str":
            raise OptionError(where, "a list of values", dict(raw))
        values = _range(name, raw, where, rod)
        if param.kind == "int" and not all(isinstance(v, int) for v in values):
            raise OptionError(where, "a range of integers", dict(raw))
    else:
        raise OptionError(where, "a list of values or a range { start, stop, num | step }", raw)
    checked = tuple(param.check(v, where) for v in values)
    if len(set(checked)) != len(checked):
        raise OptionError(where, "distinct values (a dimension's coordinates)", list(checked))
    return checked
