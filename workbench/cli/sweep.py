"""``workbench sweep``: a parameter sweep or Monte Carlo study from a spec, locally or on Dask."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..api.studies import SWEEP_KEYS, sweep
from ._common import add_json_flag, output_folder, print_json

__all__ = ["register", "run", "JSON_KEYS"]

#: Keys of ``--json`` (scripts rely on them).
JSON_KEYS = SWEEP_KEYS


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sweep",
        help="run a study spec (grids, Monte Carlo) on a local pool or a Dask cluster",
        description="Run every task of a study spec (TOML: what to vary, what to compute) and "
        "write one labelled dataset (results.nc), a table (table.csv), figures and a summary "
        "into --out. Results are stored as tasks finish; --resume skips completed tasks.",
    )
    p.add_argument("spec", metavar="SPEC", help="the study spec (a TOML file)")
    p.add_argument(
        "--out",
        default=None,
        type=output_folder,
        help="study folder: new, empty, or a study to go on with (--resume); "
        "default studies/out/<name of the study>",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="local worker processes (default: 1 = this process; one BLAS thread each)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="address of an existing Dask scheduler, e.g. tcp://HOST:8786 (instead of --workers)",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="go on with the study in --out: only the tasks not completed are computed",
    )
    add_json_flag(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    result = sweep(
        args.spec,
        out=args.out,
        workers=args.workers,
        scheduler=args.scheduler,
        resume=args.resume,
        progress=sys.stderr,
    )
    outcome, out, written = result.outcome, Path(result["out"]), dict(result)
    study = argparse.Namespace(name=result["study"])
    if args.json:
        print_json(result.to_dict())
        return 0
    print(
        f"{study.name}: {outcome.computed} tasks computed, {outcome.skipped} from before, "
        f"{outcome.failed} failed"
        + (f", {outcome.retried} tried again after their worker died" if outcome.retried else "")
        + f", in {outcome.seconds:.1f} s ({outcome.executor})"
    )
    for entry in written["summary"]["entries"]:
        for label, s in entry["groups"].items():
            line = f"  {entry['value']} [{label}]: n = {s['count']}"
            if s["count"]:
                line += (
                    f", median {s['median']:.4g}, 5-95 % {s['p5']:.4g} .. {s['p95']:.4g}, "
                    f"range {s['min']:.4g} .. {s['max']:.4g}"
                )
            if "fraction_below" in s and s["fraction_below"] is not None:
                line += f", fraction below {s['below']:g}: {s['fraction_below']:.4f}"
            print(line)
    print(
        f"results in {out}: {Path(written['dataset']).name}, {Path(written['table']).name}"
        + (f", {len(written['figures'])} figures in figures/" if written["figures"] else "")
    )
    return 0
