"""``workbench monitor``: watch runs and studies in a browser (a read-only local web app)."""

from __future__ import annotations

import argparse

from ..core import defaults
from ._common import add_json_flag

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "monitor",
        help="watch run and study folders live in a browser (read-only local web app)",
        description="Serve a read-only web page of the run folders and study folders under "
        "--root: each run's measured output against the reference on every channel, the "
        "heat flows, the previous trial, RMS per trial, late samples, interlock margins, "
        "cool-down and time left, updated within a second of a sample reaching the disk; "
        "a study's tasks and figures as they fill. Binds to 127.0.0.1 unless --host says "
        "otherwise. Ctrl-C stops it.",
    )
    p.add_argument(
        "run_dir",
        nargs="*",
        metavar="RUN_DIR",
        help="run or study folders to list (default: every one found under --root)",
    )
    p.add_argument(
        "--root",
        default=None,
        metavar="DIR",
        help="the folder whose run and study folders may be shown, nothing outside it "
        f"(default: the folder of the RUN_DIRs, else ./{defaults.RUNS_DIR} if it exists, "
        "else the current folder)",
    )
    p.add_argument(
        "--host",
        default=defaults.MONITOR_HOST,
        help=f"address to bind to (default {defaults.MONITOR_HOST}: this machine only; "
        "another address lets anyone who can reach it read the runs)",
    )
    p.add_argument(
        "--port",
        type=int,
        default=defaults.MONITOR_PORT,
        help=f"TCP port (default {defaults.MONITOR_PORT}; 0: a free one, printed)",
    )
    p.add_argument(
        "--linger",
        type=float,
        default=None,
        metavar="S",
        help="stop S seconds after every RUN_DIR has stopped running (default: serve until "
        "Ctrl-C; workbench run --monitor uses it)",
    )
    p.add_argument(
        "--nice",
        type=int,
        default=defaults.MONITOR_NICE,
        metavar="N",
        help=f"lower the monitor's CPU priority by N, 0 to 19 (default {defaults.MONITOR_NICE}: "
        "a run or an emulator on the same machine is served first)",
    )
    add_json_flag(p)  # the URLs as one JSON line (url, root, pages)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import os
    import sys

    from ..api.tools import monitor_settings
    from ..core.errors import check_int
    from ..monitor import serve

    nice = check_int("nice", args.nice, 0, 19)
    settings = monitor_settings(args.run_dir, args.root, args.host, args.port, args.linger)
    if nice:
        os.nice(nice)  # only this process: the command is a process of its own
    serve(settings, as_json=args.json)
    sys.stderr.write("workbench monitor: stopped\n")
    return 0
