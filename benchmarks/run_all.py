"""Run every benchmark and print one table: figure, target, measured, baseline, verdict.

``python3 benchmarks/run_all.py [--quick] [--only NAME[,NAME...]]``

Every ``benchmarks/bench_*.py`` is found by its name (the convention in
benchmarks/README.md):

* a module with ``rows(quick=False) -> list[Row]`` is imported and called;
* any other is run as a process (``--quick`` passed if it accepts it); its rows
  are the lines it prints that start with ``BENCH-ROW `` (JSON of a Row), and
  without such lines it is one row judged by its exit code.

A benchmark that raises or crashes is a missed row. Exit code 0 only when every
row of every benchmark meets its target.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import subprocess
import sys
import time
import traceback
from dataclasses import asdict
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from benchlib import ROW_MARK, USER_ENV, Row, machine, print_table  # noqa: E402


def discover(only: set[str] | None = None) -> list[Path]:
    """The benchmark files, by name."""
    files = sorted(HERE.glob("bench_*.py"))
    if only:
        files = [f for f in files if f.stem in only or f.stem.removeprefix("bench_") in only]
    return files


def _rows_of_module(path: Path, quick: bool) -> list[Row] | None:
    """Import ``path`` and call its ``rows``; None if it has none."""
    spec = importlib.util.spec_from_file_location(f"_bench_{path.stem}", path)
    assert spec is not None and spec.loader is not None
    source = path.read_text()
    if "def rows(" not in source:
        return None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    rows_fn = getattr(module, "rows", None)
    if rows_fn is None:
        return None
    return list(rows_fn(quick=quick))


def _rows_of_process(path: Path, quick: bool) -> list[Row]:
    """Run ``path`` as a process and read its rows (or judge it by its exit code)."""
    cmd = [sys.executable, str(path)]
    if quick and "--quick" in path.read_text():
        cmd.append("--quick")
    t0 = time.perf_counter()
    proc = subprocess.run(
        cmd,
        capture_output=True,
        text=True,
        env={**USER_ENV, "BENCH_ROWS": "1"},
        cwd=HERE.parent,
        timeout=1800,
    )
    wall = time.perf_counter() - t0
    rows = [
        Row(**json.loads(line[len(ROW_MARK) :]))
        for line in proc.stdout.splitlines()
        if line.startswith(ROW_MARK)
    ]
    if rows:
        if proc.returncode != 0 and all(r.ok for r in rows):
            rows.append(Row("exit code", "0", str(proc.returncode), "-", False))
        return rows
    return [
        Row(
            f"{path.stem} as a process (its own targets; no rows)",
            "exit code 0",
            f"exit code {proc.returncode} ({wall:.1f} s)",
            "-",
            proc.returncode == 0,
        )
    ]


def run(path: Path, quick: bool) -> list[Row]:
    """The rows of one benchmark, each tagged with the benchmark's name."""
    try:
        rows = _rows_of_module(path, quick)
        if rows is None:
            rows = _rows_of_process(path, quick)
    except Exception as exc:  # a crashed benchmark is a missed row, not a crashed table
        traceback.print_exc(file=sys.stderr)
        rows = [Row("benchmark raised", "runs", f"{type(exc).__name__}: {exc}"[:100], "-", False)]
    if not rows:
        rows = [Row("benchmark gave no row", ">= 1 row", "0 rows", "-", False)]
    return [Row(**{**asdict(r), "bench": r.bench or path.stem}) for r in rows]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats in every benchmark")
    parser.add_argument("--only", default=None, help="comma-separated benchmark names")
    parser.add_argument("--json", default=None, metavar="FILE", help="also write the rows")
    args = parser.parse_args(argv)
    from workbench.core import threads

    threads.apply()  # the workbench's BLAS policy, as every command applies it
    only = set(args.only.split(",")) if args.only else None
    files = discover(only)
    if not files:
        print(f"no benchmark matches {args.only!r}", file=sys.stderr)
        return 2
    print(f"machine: {machine()}", flush=True)
    rows: list[Row] = []
    for path in files:
        t0 = time.perf_counter()
        got = run(path, args.quick)
        rows += got
        verdict = "ok" if all(r.ok for r in got) else "MISSED"
        print(
            f"  {path.stem}: {len(got)} rows, {verdict} ({time.perf_counter() - t0:.0f} s)",
            flush=True,
        )
    print()
    print_table(rows)
    if args.json:
        Path(args.json).write_text(json.dumps([asdict(r) for r in rows], indent=1))
    return 0 if all(r.ok for r in rows) else 1


if __name__ == "__main__":
    os.chdir(HERE.parent)
    raise SystemExit(main())
