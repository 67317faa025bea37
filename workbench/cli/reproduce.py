"""``workbench reproduce``: the paper's case study, model to report, in one command."""

from __future__ import annotations

import argparse
import sys
import time

from .. import defaults
from ._common import add_json_flag, add_plant_options, print_json

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "reproduce",
        help="reproduce the paper's case study: model, inner loop, designs, trials, report",
        description="Model -> inner loop -> designs (i), (ii), (iii) with both backends -> "
        "ten trials of designs (ii) and (iii) -> DIR/report.html (Figs. 3 to 8 and a table "
        "of the paper's numbers beside this run's) and DIR/summary.json.",
    )
    p.add_argument(
        "--out",
        default=None,
        help=f"output folder DIR (default: a new folder in ./{defaults.RUNS_DIR})",
    )
    add_plant_options(p)
    p.add_argument(
        "--mimo",
        action="store_true",
        help="also the 4x4 MIMO section (designs with both backends, trials) in DIR/mimo",
    )
    add_json_flag(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..disturbances import DisturbanceSettings
    from ..plants import make_plant
    from ..reproduce import reproduce

    make_plant(args.plant).stop()  # refuse a bad plant or seed before any work
    DisturbanceSettings(seed=args.seed)
    start = time.perf_counter()

    def progress(msg: str) -> None:
        sys.stderr.write(f"[{time.perf_counter() - start:5.1f} s] {msg}\n")
        sys.stderr.flush()

    if args.out is None:
        from ..runstore import new_run_dir

        args.out = new_run_dir(defaults.RUNS_DIR, "reproduce")
    result = reproduce(
        args.out, plant=args.plant, seed=args.seed, progress=progress, mimo=args.mimo
    )
    if args.json:
        print_json(result.summary())
        return 0
    from ..report import _fmt

    width = max(len(r.quantity) for r in result.rows)
    print(f"{'quantity':{width}s}  {'unit':>5s}  {'paper':>8s}  this run")
    for r in result.rows:
        unit = "-" if r.unit in ("", "1") else r.unit
        print(f"{r.quantity:{width}s}  {unit:>5s}  {_fmt(r.paper):>8s}  {_fmt(r.run)}")
    print(f"report: {result.files['report']}  (in {result.seconds['total']:.1f} s)")
    return 0
