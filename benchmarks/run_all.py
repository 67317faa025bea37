"""Run every benchmark, print each row as it is measured, then one table.

``python3 benchmarks/run_all.py [--quick] [--only NAME[,NAME...]] [--json FILE]``

Every ``benchmarks/bench_*.py`` is found by its name (the convention in
benchmarks/README.md) and run in a process of its own (its own session, so
that whatever it starts ends with it):

* a module with ``rows(quick=False)`` is imported there by this file
  (``--child``), which prints each row as a ``BENCH-ROW`` line as ``rows``
  gives it (a generator gives them as they are measured);
* any other is run as a script (``--quick`` passed if it accepts it) with
  ``BENCH_ROWS=1``; its rows are the ``BENCH-ROW`` lines it prints, and without
  such lines it is one row judged by its exit code.

Rows are printed here as they arrive. With ``--quick`` the run takes at most
:data:`QUICK_TOTAL`: the benchmarks run in the order of what they ask for
(``QUICK_SECONDS = N`` in the source, its quick run on a lightly loaded machine;
else :data:`QUICK_DEFAULT`), least first, and each gets a budget (see
:func:`budget_for`), passed to it as ``BENCH_BUDGET``: on a loaded machine the
quick ones finish and the longest are stopped. A benchmark still running at its
budget is stopped (SIGTERM, then SIGKILL), keeps the rows it gave and gets a
missed row saying so. The table lists them by name. A benchmark that raises or crashes is a
missed row. Exit code 0 only when every row of every benchmark meets its target.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import json
import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from benchlib import ROW_MARK, USER_ENV, Row, machine, print_table, row_text  # noqa: E402

#: Wall time of a whole ``--quick`` run, s (the project's 2-core machine); budgets share it.
QUICK_TOTAL = 270.0
#: What a benchmark asks for in ``--quick`` when it asks for nothing, s.
QUICK_DEFAULT = 20.0
#: A benchmark may take this many times what it asks for (a loaded machine), time allowing.
STRETCH = 4.0
#: Seconds kept for each benchmark still to run (it starts, and says how far it got).
FLOOR = 5.0
#: Longest run of one benchmark without ``--quick``, s.
FULL_SECONDS = 3600.0
#: Seconds between SIGTERM and SIGKILL when a benchmark is stopped.
STOP_GRACE = 5.0

_ASKED = re.compile(r"^QUICK_SECONDS\s*=\s*([0-9.]+)", re.MULTILINE)


def discover(only: set[str] | None = None) -> list[Path]:
    """The benchmark files, by name."""
    files = sorted(HERE.glob("bench_*.py"))
    if only:
        files = [f for f in files if f.stem in only or f.stem.removeprefix("bench_") in only]
    return files


def asked(path: Path) -> float:
    """Seconds a benchmark asks for in ``--quick`` (``QUICK_SECONDS = N``, else the default)."""
    m = _ASKED.search(path.read_text())
    return float(m.group(1)) if m else QUICK_DEFAULT


def order(files: list[Path], quick: bool) -> list[Path]:
    """The order to run them in: by name; with ``quick`` those that ask least first."""
    return sorted(files, key=asked) if quick else list(files)


def budget_for(path: Path, after: list[Path], left: float, quick: bool) -> float:
    """Seconds ``path`` may run, ``left`` of the total remaining and ``after`` still to run.

    Up to :data:`STRETCH` times what it asks for, or its share of ``left`` by what it
    and those after it ask for if that is more; never so much that those after it get
    less than :data:`FLOOR` each, never less than :data:`FLOOR` itself.
    """
    if not quick:
        return FULL_SECONDS
    mine = asked(path)
    share = left * mine / max(mine + sum(asked(p) for p in after), 1e-9)
    return max(FLOOR, min(left - FLOOR * len(after), max(STRETCH * mine, share)))


def _command(path: Path, quick: bool) -> list[str]:
    source = path.read_text()
    if "def rows(" in source:
        cmd = [sys.executable, str(HERE / "run_all.py"), "--child", str(path)]
        return cmd + (["--quick"] if quick else [])
    return [sys.executable, str(path)] + (["--quick"] if quick and "--quick" in source else [])


def _stop(proc: subprocess.Popen) -> None:
    """End the benchmark's whole session: SIGTERM, then SIGKILL after STOP_GRACE s."""
    for sig, wait in ((signal.SIGTERM, STOP_GRACE), (signal.SIGKILL, 10.0)):
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(proc.pid, sig)
        try:
            proc.wait(wait)
            return
        except subprocess.TimeoutExpired:
            continue


_EOF = object()


def _lines(stream, out: queue.Queue) -> None:  # noqa: ANN001 - a text stream
    for line in stream:
        out.put(line)
    out.put(_EOF)


def run(
    path: Path,
    quick: bool,
    budget: float | None = None,
    show: Callable[[Row], None] | None = None,
) -> list[Row]:
    """The rows of one benchmark, each tagged with its name and shown as it arrives."""
    if budget is None:
        budget = budget_for(path, [], QUICK_TOTAL, quick)
    env = {**USER_ENV, "BENCH_ROWS": "1", "BENCH_BUDGET": f"{budget:.0f}"}
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        _command(path, quick),
        stdout=subprocess.PIPE,
        text=True,
        env=env,
        cwd=HERE.parent,
        start_new_session=True,  # what it starts is stopped with it
    )
    lines: queue.Queue = queue.Queue()
    reader = threading.Thread(target=_lines, args=(proc.stdout, lines), daemon=True)
    reader.start()
    rows: list[Row] = []
    stopped = False
    try:
        while True:
            left = t0 + budget - time.perf_counter()
            try:
                if left <= 0:
                    raise queue.Empty
                line = lines.get(timeout=left)
            except queue.Empty:  # the budget is over, the benchmark is not
                stopped = True
                break
            if line is _EOF:
                break
            if line.startswith(ROW_MARK):
                row = Row(**{**json.loads(line[len(ROW_MARK) :]), "bench": path.stem})
                rows.append(row)
                if show is not None:
                    show(row)
        if not stopped:  # its output ended: it ends too, within the budget
            try:
                proc.wait(max(t0 + budget - time.perf_counter(), 0.1))
            except subprocess.TimeoutExpired:
                stopped = True
    finally:
        if proc.poll() is None:
            _stop(proc)
        reader.join(10.0)
        proc.stdout.close()
    wall = time.perf_counter() - t0
    extra: Row | None = None
    if stopped:
        extra = Row(
            f"stopped at its {'quick ' if quick else ''}budget",
            f"finishes within {budget:.0f} s",
            f"still running after {wall:.0f} s ({len(rows)} rows by then)",
            "-",
            False,
        )
    elif not rows:
        extra = Row(
            f"{path.stem} as a process (its own targets; no rows)",
            "exit code 0",
            f"exit code {proc.returncode} ({wall:.1f} s)",
            "-",
            proc.returncode == 0,
        )
    elif proc.returncode != 0 and all(r.ok for r in rows):
        extra = Row("exit code", "0", str(proc.returncode), "-", False)
    if extra is not None:
        extra = Row(**{**asdict(extra), "bench": path.stem})
        rows.append(extra)
        if show is not None:
            show(extra)
    return rows


def child(path: Path, quick: bool) -> int:
    """Import ``path``, print each row of its ``rows(quick)`` as a line as it comes."""
    from workbench.core import threads

    threads.apply()  # the workbench's BLAS policy, as every command applies it
    # under its own name, which its worker processes import to find what it sends them
    spec = importlib.util.spec_from_file_location(path.stem, path)
    assert spec is not None and spec.loader is not None
    count, ok = 0, True
    try:
        module = importlib.util.module_from_spec(spec)
        sys.modules[path.stem] = module
        spec.loader.exec_module(module)
        for r in module.rows(quick=quick):
            print(r.line(), flush=True)
            count, ok = count + 1, ok and r.ok
    except Exception as exc:  # a crashed benchmark is a missed row, not a crashed table
        traceback.print_exc(file=sys.stderr)
        text = f"{type(exc).__name__}: {exc}"[:100]
        print(Row("benchmark raised", "runs", text, "-", False).line(), flush=True)
        return 1
    if not count:
        print(Row("benchmark gave no row", ">= 1 row", "0 rows", "-", False).line(), flush=True)
    return 0 if count and ok else 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats, a time budget each")
    parser.add_argument("--only", default=None, help="comma-separated benchmark names")
    parser.add_argument("--json", default=None, metavar="FILE", help="also write the rows")
    parser.add_argument("--child", default=None, metavar="BENCH", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        return child(Path(args.child), args.quick)
    only = set(args.only.split(",")) if args.only else None
    files = discover(only)
    if not files:
        print(f"no benchmark matches {args.only!r}", file=sys.stderr)
        return 2
    print(f"machine: {machine()}", flush=True)
    start = time.perf_counter()

    def show(row: Row) -> None:
        print("  " + row_text(row), flush=True)

    got_by: dict[Path, list[Row]] = {}
    todo = order(files, args.quick)
    for k, path in enumerate(todo):
        t0 = time.perf_counter()
        limit = budget_for(path, todo[k + 1 :], QUICK_TOTAL - (t0 - start), args.quick)
        print(f"{path.stem}: running (budget {limit:.0f} s)", flush=True)
        got = got_by[path] = run(path, args.quick, limit, show)
        verdict = "ok" if all(r.ok for r in got) else "MISSED"
        print(
            f"{path.stem}: {len(got)} rows, {verdict} ({time.perf_counter() - t0:.0f} s)",
            flush=True,
        )
    rows = [r for path in files for r in got_by[path]]  # the table by name
    print()
    print_table(rows)
    if args.json:
        Path(args.json).write_text(json.dumps([asdict(r) for r in rows], indent=1))
    return 0 if all(r.ok for r in rows) else 1


if __name__ == "__main__":
    os.chdir(HERE.parent)
    raise SystemExit(main())
