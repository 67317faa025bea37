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
from typing import Any

from ..api.common import PLANT_KINDS, SIMULATED, parse_assignments, parse_float_list, plant_spec
from ..api.paths import check_output_file, check_output_folder
from ..core import defaults
from ..core.errors import OptionError
from ..core.jsonio import to_jsonable  # re-exported: the subcommands and studies use it here

__all__ = [
    "to_jsonable",
    "print_json",
    "add_json_flag",
    "add_plant_options",
    "add_rig_option",
    "add_channel_options",
    "channels_from_args",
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


def add_channel_options(parser: argparse.ArgumentParser, aliases: bool = False) -> None:
    """Add ``--inputs`` and ``--outputs``: the channel set of the problem.

    The values are checked in one place, :func:`workbench.model.analysis.check_channels`
    (:func:`channels_from_args`). ``aliases`` adds the older single-channel spellings
    ``--input-segment`` and ``--output-segment``.
    """
    from ..core import defaults

    parser.add_argument(
        "--inputs",
        *(["--input-segment"] if aliases else []),
        dest="inputs",
        default=None,
        metavar="I,...",
        help="heated segments of the control inputs, from 1 (default "
        f"{defaults.INPUT_SEGMENT}, the paper's; 1,2,3,4 for the 4x4 problem)",
    )
    parser.add_argument(
        "--outputs",
        *(["--output-segment"] if aliases else []),
        dest="outputs",
        default=None,
        metavar="J,...",
        help="segments whose midpoints are measured, as many as the inputs (default "
        f"{defaults.OUTPUT_SEGMENT}, the paper's; 1,2,3,4 for the 4x4 problem)",
    )


def channels_from_args(
    args: argparse.Namespace, segments: int | None = None
) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """The channel set of ``--inputs``/``--outputs``, checked (OptionError: exit 2).

    Without ``--outputs`` the paper's output segment, or the last one of a shorter rod.
    """
    from ..core import defaults
    from ..model.analysis import check_channels

    segments = defaults.SEGMENTS if segments is None else segments
    ins = defaults.INPUT_SEGMENT if args.inputs is None else args.inputs
    outs = min(defaults.OUTPUT_SEGMENT, segments) if args.outputs is None else args.outputs
    return check_channels(ins, outs, segments)
