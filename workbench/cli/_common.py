"""Helpers shared by the subcommands: JSON output, option parsing, the paths they write.

The paths: every option that names a file the command writes takes
``type=output_file(...)``, every option that names a folder it writes
``type=output_folder``, every option that names a file it reads
``type=input_file``. They are checked while the command line is parsed, so before
any work, and refused with one line under the flag the user typed (exit 2):

* a file to write: not empty, no control character in it, not a folder (nor a
  name ending in ``/``), in a folder that exists and may be written, with the
  suffix the format needs where it has one, a regular file if it exists already
  (no device, no pipe). Nothing is ever appended to the name: ``--mat model``
  is refused, ``--mat model.mat`` writes ``model.mat``.
* a folder to write: not empty, no control character, not an existing file;
  missing parents are made.
* a file to read: an existing, readable regular file.
"""

from __future__ import annotations

import argparse
import json
import os
import stat
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .. import defaults
from ..errors import OptionError, closest
from ..jsonio import to_jsonable  # re-exported: the subcommands and studies use it here

__all__ = [
    "to_jsonable",
    "print_json",
    "add_json_flag",
    "add_plant_options",
    "add_rig_option",
    "parse_float_list",
    "parse_assignments",
    "check_output_file",
    "check_output_folder",
    "output_file",
    "output_folder",
    "input_file",
    "plant_spec",
    "PLANT_KINDS",
]


def print_json(obj: Any) -> None:
    """Write ``obj`` as JSON to stdout."""
    json.dump(to_jsonable(obj), sys.stdout, indent=2)
    sys.stdout.write("\n")


def add_json_flag(parser: argparse.ArgumentParser) -> None:
    """Add ``--json`` (machine-readable output), once."""
    if "--json" not in parser._option_string_actions:
        parser.add_argument("--json", action="store_true", help="print machine-readable JSON")


#: The forms of a plant name (:func:`workbench.plants.make_plant`), by kind.
PLANT_KINDS = {
    "design": "design",
    "midr": "midr:M",
    "pde": "pde",
    "fmu": "fmu:PATH",
    "rig": "rig:NAME",
}

#: The plants of a run of SISO trials on a simulated plant.
SIMULATED = ("design", "midr", "pde", "fmu")


def _words(items: Sequence[str]) -> str:
    items = list(items)
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " or " + items[-1]


def plant_spec(kinds: Sequence[str]) -> Callable[[str], str]:
    """A ``type=`` for ``--plant`` that takes only the plant ``kinds`` of its command.

    The refusal lists those forms only (``simulate`` takes no ``rig:NAME``, ``mimo
    simulate`` no ``design``) and the closest one; a ``midr:M`` is checked for its
    order. Whatever needs the plant itself (an FMU's file) is checked where it is built.
    """
    kinds = tuple(kinds)
    forms = [PLANT_KINDS[k] for k in kinds]
    with_order = [
        f"{f} (M an integer from 1 to {defaults.MAX_ORDER})" if f == "midr:M" else f for f in forms
    ]
    allowed = _words(with_order)

    def check(text: str) -> str:
        kind, sep, arg = text.partition(":")
        kind = kind.strip().lower()
        takes_arg = PLANT_KINDS.get(kind, ":").count(":") == 1
        if kind not in kinds or bool(sep) != takes_arg or (takes_arg and not arg.strip()):
            if kind == "rig" and kind not in kinds:
                hint = "a rig runs trials with workbench run"
            else:
                near = closest(text, [f.partition(":")[0] + ":" * f.count(":") for f in forms])
                hint = f"did you mean {near}?" if near else ""
            raise OptionError("plant", allowed, text, hint)
        if kind == "midr":
            try:
                order = int(arg)
            except ValueError:
                order = 0
            if not 1 <= order <= defaults.MAX_ORDER:
                raise OptionError("plant", allowed, text)
        return text

    check.__name__ = "plant"
    return check


def add_plant_options(parser: argparse.ArgumentParser, kinds: Sequence[str] = SIMULATED) -> None:
    """Add ``--plant`` (of the plant ``kinds`` the command takes) and ``--seed``, the
    options every trial-running command shares."""
    parser.add_argument(
        "--plant",
        default=defaults.PLANT,
        type=plant_spec(kinds),
        help=f"plant of the trials: {' | '.join(PLANT_KINDS[k] for k in kinds)} "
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


def _name_max(folder: Path) -> int:
    try:
        return int(os.pathconf(folder, "PC_NAME_MAX"))
    except (OSError, ValueError, AttributeError):
        return 255


def _first_existing(path: Path) -> Path:
    """``path`` or its nearest ancestor that exists (``.`` for a relative path)."""
    for candidate in (path, *path.parents):
        if os.path.lexists(candidate):
            return candidate
    return Path(".")


def _refuse_controls(option: str, text: str) -> None:
    """A name to write holds no control character (a tab, an escape, ``\\x01``)."""
    if any(ord(c) < 32 or ord(c) == 127 for c in text):
        raise OptionError(option, "a name without control characters", text)


def check_output_file(text: str, suffixes: Sequence[str] = (), option: str = "out") -> Path:
    """The file ``text`` names, checked as one this command may write; else OptionError.

    Parameters
    ----------
    text : str
        The path as given.
    suffixes : sequence of str
        Endings the name must have (``.mat``), any case; none: any name.
    option : str
        The option, for the message (the command line names it by its flag).

    Returns
    -------
    Path
        The file, never with a suffix added.
    """
    ending = f" ending in {_words(list(suffixes))}" if suffixes else ""
    if not text.strip():
        raise OptionError(option, f"a file name{ending}", text)
    _refuse_controls(option, text)
    path = Path(text)
    limit = _name_max(Path("."))
    if any(len(os.fsencode(part)) > limit for part in path.parts if part != os.sep):
        raise OptionError(option, f"a path whose names are at most {limit} bytes", text)
    if text.endswith(("/", os.sep)) or path.name in ("", ".", "..") or path.is_dir():
        raise OptionError(option, f"a file name{ending}, not a folder", text)
    if suffixes and not path.name.lower().endswith(tuple(s.lower() for s in suffixes)):
        raise OptionError(option, f"a file name{ending}", text)
    folder = path.parent
    if not folder.is_dir():
        raise OptionError(
            option, f"a file in a folder that exists (there is no folder {str(folder)!r})", text
        )
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        mode = None
    except OSError as exc:
        raise OptionError(option, f"a file that can be written ({exc.strerror})", text) from None
    if mode is not None and not stat.S_ISREG(mode):
        raise OptionError(option, "a regular file (not a device, pipe or socket)", text)
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OptionError(option, "a file in a folder you may write to", text)
    return path


def check_output_folder(text: str, option: str = "out") -> Path:
    """The folder ``text`` names, checked as one this command may make or write into.

    A folder that does not exist is made with its missing parents, so only what
    can never work is refused: an empty name, a name too long, an existing file,
    or a path through a file. Whether an existing folder's contents may be used
    is the command's to say (a run folder, a study).
    """
    if not text.strip():
        raise OptionError(option, "a folder name (not empty)", text)
    _refuse_controls(option, text)
    path = Path(text)
    existing = _first_existing(path)
    limit = _name_max(existing if existing.is_dir() else Path("."))
    if any(len(os.fsencode(part)) > limit for part in path.parts if part != os.sep):
        raise OptionError(option, f"a folder path whose names are at most {limit} bytes", text)
    if not existing.is_dir():
        raise OptionError(option, f"a folder that can be made ({str(existing)!r} is a file)", text)
    if existing != path and not os.access(existing, os.W_OK | os.X_OK):
        raise OptionError(option, f"a folder that can be made (in {str(existing)!r})", text)
    return path


def output_file(*suffixes: str) -> Callable[[str], str]:
    """A ``type=`` for an option that names a file the command writes
    (:func:`check_output_file`; the text itself is returned)."""

    def check(text: str) -> str:
        check_output_file(text, suffixes)
        return text

    check.__name__ = "output_file"
    check.writes = "file"  # type: ignore[attr-defined]
    return check


def output_folder(text: str) -> str:
    """A ``type=`` for an option that names a folder the command writes
    (:func:`check_output_folder`; the text itself is returned)."""
    check_output_folder(text)
    return text


output_folder.writes = "folder"  # type: ignore[attr-defined]


def input_file(text: str) -> str:
    """A ``type=`` for an option that names a file the command reads: one that exists,
    is a regular file and may be read (the text itself is returned)."""
    if not text.strip():
        raise OptionError("file", "a file name (not empty)", text)
    try:
        mode = os.stat(text).st_mode
    except FileNotFoundError:
        raise OptionError("file", "an existing file (there is none)", text) from None
    except OSError as exc:
        raise OptionError("file", f"a file that can be read ({exc.strerror})", text) from None
    if not stat.S_ISREG(mode):
        raise OptionError("file", "a regular file (not a folder, device or pipe)", text)
    try:
        with open(text, "rb") as fh:  # a regular file: never blocks
            fh.read(1)
    except OSError as exc:
        raise OptionError("file", f"a file that can be read ({exc.strerror})", text) from None
    return text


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
