"""Helpers shared by the subcommands: JSON output and option parsing."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

import numpy as np

from ..errors import OptionError
from ..jsonio import to_jsonable  # re-exported: the subcommands and studies use it here

__all__ = [
    "to_jsonable",
    "print_json",
    "add_json_flag",
    "add_plant_options",
    "add_rig_option",
    "parse_float_list",
    "parse_assignments",
]


def print_json(obj: Any) -> None:
    """Write ``obj`` as JSON to stdout."""
    json.dump(to_jsonable(obj), sys.stdout, indent=2)
    sys.stdout.write("\n")


def add_json_flag(parser: argparse.ArgumentParser) -> None:
    """Add ``--json`` (machine-readable output)."""
    parser.add_argument("--json", action="store_true", help="print machine-readable JSON")


def add_plant_options(parser: argparse.ArgumentParser) -> None:
    """Add ``--plant`` and ``--seed``, the options every trial-running command shares."""
    from .. import defaults

    parser.add_argument(
        "--plant",
        default=defaults.PLANT,
        help=f"plant of the trials: design | midr:M | pde | fmu:PATH "
        f"(default {defaults.PLANT}, not the design model)",
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=defaults.SEED,
        help=f"seed of the noise (default {defaults.SEED})",
    )


def add_rig_option(parser: argparse.ArgumentParser, *, required: bool = False) -> None:
    """Add ``--rig CONFIG.toml``, the configuration of a ``rig:NAME`` plant."""
    parser.add_argument(
        "--rig",
        default=None,
        required=required,
        metavar="CONFIG",
        help="rig configuration (TOML) of a rig:NAME plant: connection, register map, units, "
        "limits (example: models/rig_modbus.toml)",
    )


def parse_float_list(option: str, text: str) -> list[float]:
    """``"0,0.01,0.1"`` -> floats, or :class:`OptionError` naming ``option``."""
    try:
        values = [float(v) for v in text.split(",")]  # an empty item is malformed too
    except ValueError:
        values = []
    if not values or not all(np.isfinite(values)) or any(v < 0 for v in values):
        raise OptionError(option, "a comma-separated list of numbers >= 0", text)
    return values


def parse_assignments(option: str, items: list[str] | None) -> dict[str, float]:
    """``["length=0.3", ...]`` -> ``{"length": 0.3}``, or :class:`OptionError`."""
    out: dict[str, float] = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        try:
            if not sep:
                raise ValueError
            out[name.strip()] = float(value)
        except ValueError:
            raise OptionError(option, "NAME=VALUE with a number as VALUE", item) from None
    return out
