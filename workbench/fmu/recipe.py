"""The export recipe: a TOML file with ``[model]`` and ``[interface]`` tables, read into an
:class:`~workbench.fmu.settings.ExportConfig`.

Every key is checked for its table, its TOML type and its range; a bad one is
refused with one :class:`~workbench.fmi.errors.ConfigFileError` line naming the
key and the file. The ``fmu/`` folder of the checkout holds the default recipe
(``export.toml``).
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
from pathlib import Path

from ..core import defaults
from ..core.errors import OptionError
from ..fmi.errors import ConfigFileError
from ..model.rod import PARAMETERS, Rod, load_rod
from .settings import ExportConfig, Interface

__all__ = ["load_export_config"]

_MODEL_KEYS = {
    "order": int,
    "segments": int,
    "kind": str,
    "fmi": int,
    "rod": str,
    "sample_time": float,
}
_INTERFACE_KEYS = {
    "model_identifier": str,
    "heat_flow": str,
    "ambient": str,
    "midpoint": str,
    "heat_flow_unit": str,
    "full_scale": float,
    "temperature_unit": str,
    "ambient_start": float,
}
_WORDS = {int: "an integer", str: "a string", float: "a finite number"}


def _check_type(source: str, key: str, value: object, kind: type) -> None:
    """Refuse a value of the wrong TOML type (a list for a unit, NaN for a number, ...)."""
    if kind is float:
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        ok = ok and math.isfinite(value)  # type: ignore[arg-type]
    elif kind is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    else:
        ok = isinstance(value, kind)
    if not ok:
        raise ConfigFileError(source, key, _WORDS[kind], value)


def _file_key(option: str) -> str:
    """The key of the recipe an option of :class:`ExportConfig`/:class:`Interface` comes from."""
    if option == "interface":
        return "[interface]"
    if option.startswith("interface.parameters."):
        return "[interface.parameters] " + option.removeprefix("interface.parameters.")
    if option.startswith("interface."):
        return "[interface] " + option.removeprefix("interface.")
    return f"[model] {option}"


def _read_recipe(p: Path, source: str) -> dict[str, object]:
    try:
        with p.open("rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigFileError(source, "", "", "", message=f"is not valid TOML ({exc})") from None
    except UnicodeDecodeError as exc:
        raise ConfigFileError(
            source, "", "", "", message=f"is not UTF-8 text (byte {exc.start})"
        ) from None
    except OSError as exc:
        raise ConfigFileError(
            source, "", "", "", message=f"cannot be read ({exc.strerror or exc})"
        ) from None
    for key, value in data.items():
        if key not in ("model", "interface"):
            raise ConfigFileError(source, f"[{key}]", "one of the tables [model], [interface]", key)
        if not isinstance(value, dict):
            raise ConfigFileError(source, key, "a table", value)
    for key, value in data.get("model", {}).items():
        if key not in _MODEL_KEYS:
            raise ConfigFileError(
                source, f"[model] {key}", "a key among " + ", ".join(sorted(_MODEL_KEYS)), key
            )
        _check_type(source, f"[model] {key}", value, _MODEL_KEYS[key])
    itf = data.get("interface", {})
    for key, value in itf.items():
        if key == "parameters":
            if not isinstance(value, dict):
                raise ConfigFileError(source, "[interface.parameters]", "a table", value)
            for name, entry in value.items():
                if name not in PARAMETERS:
                    raise ConfigFileError(
                        source,
                        f"[interface.parameters] {name}",
                        "a parameter among " + ", ".join(PARAMETERS),
                        name,
                    )
                if not isinstance(entry, dict) or set(entry) - {"name", "unit"}:
                    raise ConfigFileError(
                        source,
                        f"[interface.parameters] {name}",
                        "{ name = ..., unit = ... }",
                        entry,
                    )
                for sub, v in entry.items():
                    _check_type(source, f"[interface.parameters] {name}.{sub}", v, str)
            continue
        if key not in _INTERFACE_KEYS:
            raise ConfigFileError(
                source,
                f"[interface] {key}",
                "a key among " + ", ".join(sorted([*_INTERFACE_KEYS, "parameters"])),
                key,
            )
        _check_type(source, f"[interface] {key}", value, _INTERFACE_KEYS[key])
    return data


def load_export_config(
    path: str | os.PathLike[str] | None = None, **overrides: object
) -> ExportConfig:
    """Read an export recipe (TOML) and apply command-line overrides.

    Parameters
    ----------
    path : path-like, optional
        The recipe; :data:`workbench.core.defaults.FMU_CONFIG` of the checkout if
        None and it exists, else the defaults.
    **overrides
        ``order``, ``segments``, ``kind``, ``fmi`` or ``sample_time``; None values are ignored.

    Returns
    -------
    ExportConfig

    Raises
    ------
    ConfigFileError
        For a file that cannot be read or is not UTF-8 TOML, an unknown table or
        key, or a bad value (wrong type, NaN or infinite, out of range): one
        line naming the key and the file.
    OptionError
        For a missing file or a bad override (named as its option).
    """
    data: dict[str, object] = {}
    source = "defaults"
    if path is None:
        default = Path(__file__).resolve().parents[2] / defaults.FMU_CONFIG
        path = default if default.is_file() else None
    if path is not None:
        p = Path(path)
        if not p.is_file():
            raise OptionError("config", "an existing export recipe (TOML)", str(path))
        source = str(path)
        data = _read_recipe(p, source)
    allowed = set(_MODEL_KEYS) - {"rod"}
    for key in overrides:
        if key not in allowed:
            raise OptionError("override", "one of " + ", ".join(sorted(allowed)), key)
    model = dict(data.get("model", {}))  # type: ignore[call-overload]
    table = dict(data.get("interface", {}))  # type: ignore[call-overload]
    rod_file = model.pop("rod", None)
    try:
        rod = load_rod(rod_file) if rod_file is not None else Rod.paper()
    except OptionError as exc:
        if exc.option != "rod":  # a key inside the rod file: named by the rod reader
            raise
        raise ConfigFileError(source, "[model] rod", exc.allowed, exc.value) from None
    try:
        interface = Interface.from_table(table)
        config = ExportConfig(rod=rod, interface=interface, **model)
    except OptionError as exc:
        if source == "defaults":
            raise
        raise ConfigFileError(source, _file_key(exc.option), exc.allowed, exc.value) from None
    given = {k: v for k, v in overrides.items() if v is not None}
    return dataclasses.replace(config, **given) if given else config  # type: ignore[arg-type]
