"""``workbench salvage``: the good trials of a damaged run folder, copied into a new one.

A run folder whose ``trials.h5`` holds a damaged trial (one that does not check against
its CRC-32) is never changed by the workbench: ``--resume`` refuses it and names the
damage. ``workbench salvage RUN_DIR --out NEW_DIR`` copies its config, designs and the
intact trials 1, 2, ..., j before the first damaged one into ``NEW_DIR``, says what it
left out and why, and prints the command that continues ``NEW_DIR``.
"""

from __future__ import annotations

import argparse

from ._common import add_json_flag, output_folder, print_json

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "salvage",
        help="copy the good trials of a damaged run folder into a new one",
        description="Copy config.json, designs.json and the intact trials 1..j before the "
        "first damaged one of RUN_DIR into the new run folder NEW_DIR (RUN_DIR is only "
        "read); NEW_DIR can then be resumed (simulate/run --resume NEW_DIR). Says which "
        "trials it left out and why.",
    )
    p.add_argument("run_dir", metavar="RUN_DIR", help="the run folder to salvage")
    p.add_argument(
        "--out",
        required=True,
        metavar="NEW_DIR",
        type=output_folder,
        help="the new run folder (new or empty)",
    )
    add_json_flag(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..api.tools import salvage

    result = salvage(args.run_dir, args.out)
    if args.json:
        print_json(result.to_dict())
        return 0
    done = result.salvage
    kept = f"trials 1-{done.kept[-1]}" if done.kept else "no trial"
    print(f"salvaged {done.source} into {done.path}: {kept} kept")
    for trials, why in done.left_out_runs:
        print(f"left out: {trials}: {why}")
    for note in done.notes:
        print(f"not copied: {note}")
    if done.command:
        print(f"continue it with: {done.command}")
    return 0
