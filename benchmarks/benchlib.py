"""What every benchmark shares: rows with a target, baselines in the same run, exit codes.

The convention (benchmarks/README.md): a benchmark module ``bench_<name>.py``
exposes ``rows(quick: bool = False) -> list[Row]``, each row one figure with
its target, the measured value, the baseline it was measured against in the
same run and the verdict; and ends with ``raise SystemExit(main_for(rows))``,
so that run on its own it prints its table and exits 1 when a row misses.
``benchmarks/run_all.py`` imports every ``bench_*.py``, calls ``rows`` and
prints one table.

Timing on a shared, loaded machine: every figure is a median over repeats,
interleaved with its baseline (a busy spell slows both alike), and a target is
a ratio to that baseline wherever the issue gives one.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

__all__ = [
    "Row",
    "ratio_row",
    "seconds_row",
    "interleaved",
    "interleaved_processes",
    "process_seconds",
    "BASELINE_IMPORT",
    "print_table",
    "row_text",
    "main_for",
    "ROOT",
    "USER_ENV",
    "workbench_cmd",
    "machine",
]

#: The repository (benchmarks/..).
ROOT = Path(__file__).resolve().parent.parent

#: The whole-process baseline of issue 10: the two imports every command pays anyway.
BASELINE_IMPORT = [sys.executable, "-c", "import numpy, scipy.linalg"]

#: Whole-process baseline (``BASELINE_IMPORT``) on the project's 2-core machine when it
#: is not loaded by other work, s (median of 15 runs, 0.24 to 0.30 s). An absolute
#: target (e.g. ``reproduce`` under 4 s) is meant for that machine; when the baseline
#: measured in the same run is slower, the machine is loaded and the target scales
#: with it (:func:`seconds_row`).
IDLE_BASELINE = 0.27

#: The environment as the user started the benchmark (before the BLAS policy touched it):
#: whole-process measurements run their commands in it, as a user would.
USER_ENV = dict(os.environ)

#: Marker of a machine-readable row on stdout (for benchmarks run as a process).
ROW_MARK = "BENCH-ROW "


@dataclass(frozen=True)
class Row:
    """One figure of a benchmark.

    Attributes
    ----------
    figure : str
        What is measured (one line).
    target : str
        The target as text, e.g. ``<= 2.0x baseline`` or ``< 1.5 s``.
    measured : str
        The measured value as text, e.g. ``1.31x`` or ``0.92 s``.
    baseline : str
        What the ratio is against and its value in this run, e.g.
        ``import numpy, scipy.linalg: 0.31 s``; ``-`` if the target is absolute.
    ok : bool
        Whether the target is met.
    bench : str
        The benchmark module (set by run_all).
    """

    figure: str
    target: str
    measured: str
    baseline: str
    ok: bool
    bench: str = ""

    def line(self) -> str:
        """The row as one machine-readable line (:data:`ROW_MARK` and JSON)."""
        return ROW_MARK + json.dumps(asdict(self))


def ratio_row(figure: str, value: float, base: float, limit: float, base_label: str) -> Row:
    """A row whose target is ``value / base <= limit``; ``value``, ``base`` in s."""
    r = value / base
    return Row(
        figure,
        f"<= {limit:g}x",
        f"{r:.2f}x ({value:.3f} s)",
        f"{base_label}: {base:.3f} s",
        bool(r <= limit),
    )


def seconds_row(figure: str, value: float, limit: float, base: float, base_label: str) -> Row:
    """A row whose target is absolute, ``value < limit`` s, with the baseline beside it.

    On a loaded machine (the baseline slower than :data:`IDLE_BASELINE` by more
    than 20 %) the target scales with the baseline: ``value / base <
    limit / IDLE_BASELINE``. The row says which of the two it judged by.
    """
    scaled = limit / IDLE_BASELINE
    loaded = base > 1.2 * IDLE_BASELINE
    ok = value < limit or (loaded and value / base < scaled)
    how = f", loaded: < {scaled:.1f}x baseline" if loaded else ""
    return Row(
        figure,
        f"< {limit:g} s{how}",
        f"{value:.3f} s = {value / base:.1f}x baseline",
        f"{base_label}: {base:.3f} s",
        bool(ok),
    )


def interleaved(fns: dict[str, Callable[[], object]], repeat: int) -> dict[str, float]:
    """Median wall time of each function, run in turn ``repeat`` times, s."""
    times: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(repeat):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    return {name: statistics.median(ts) for name, ts in times.items()}


def process_seconds(cmd: Sequence[str], env: dict[str, str] | None = None) -> float:
    """Wall time of one whole process (start to exit), s; a failed command raises."""
    t0 = time.perf_counter()
    subprocess.run(
        list(cmd),
        check=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env=USER_ENV if env is None else env,
        cwd=ROOT,
        timeout=600,
    )
    return time.perf_counter() - t0


def interleaved_processes(
    cmds: dict[str, Sequence[str]], repeat: int, env: dict[str, str] | None = None
) -> dict[str, float]:
    """Median whole-process wall time of each command, run in turn ``repeat`` times, s."""
    times: dict[str, list[float]] = {name: [] for name in cmds}
    for cmd in cmds.values():  # warm the file cache once, untimed
        process_seconds(cmd, env)
    for _ in range(repeat):
        for name, cmd in cmds.items():
            times[name].append(process_seconds(cmd, env))
    return {name: statistics.median(ts) for name, ts in times.items()}


def workbench_cmd(*args: str) -> list[str]:
    """``workbench ARGS`` as users run it (the installed entry point of this interpreter)."""
    return [sys.executable, "-m", "workbench.cli", *args]


def machine() -> str:
    """One line on the machine: cores, load, BLAS kernel, OPENBLAS_CORETYPE if set."""
    import numpy  # noqa: F401
    import scipy.linalg  # noqa: F401
    from threadpoolctl import threadpool_info

    kernels = sorted(
        {str(i.get("architecture")) for i in threadpool_info() if i.get("user_api") == "blas"}
    )
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    core = USER_ENV.get("OPENBLAS_CORETYPE")
    return f"{os.cpu_count()} cores, load {load:.1f}, BLAS kernel {', '.join(kernels)}" + (
        f" (OPENBLAS_CORETYPE={core} set)" if core else ""
    )


def print_table(rows: Sequence[Row], file=None) -> None:
    """The rows as one table: figure, target, measured, baseline, verdict."""
    file = file or sys.stdout
    head = ("benchmark", "figure", "target", "measured", "baseline (same run)", "verdict")
    cells = [
        (r.bench, r.figure, r.target, r.measured, r.baseline, "ok" if r.ok else "MISSED")
        for r in rows
    ]
    widths = [
        max(len(h), *(len(c[i]) for c in cells)) if cells else len(h) for i, h in enumerate(head)
    ]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    print(fmt.format(*head), file=file)
    print("  ".join("-" * w for w in widths), file=file)
    for c in cells:
        print(fmt.format(*c), file=file)
    missed = sum(not r.ok for r in rows)
    print(f"\n{len(rows)} rows, {len(rows) - missed} met, {missed} missed", file=file)


def row_text(row: Row) -> str:
    """One row on one line, as it is measured: verdict, figure, measured, target, baseline."""
    verdict = "ok    " if row.ok else "MISSED"
    base = "" if row.baseline in ("", "-") else f"; {row.baseline}"
    return f"{verdict} {row.bench + ': ' if row.bench else ''}{row.figure}: {row.measured} " + (
        f"(target {row.target}{base})"
    )


def main_for(rows_fn: Callable[..., Iterable[Row]], argv: Sequence[str] | None = None) -> int:
    """Run one benchmark on its own: each row as it is measured, the table, the exit code.

    ``rows_fn(quick=...)`` may return a list or be a generator (its rows are then
    printed as they come); with ``BENCH_ROWS`` set each row is also printed as a
    machine-readable line (:meth:`Row.line`) at once.
    """
    parser = argparse.ArgumentParser(description=(rows_fn.__module__ or "benchmark"))
    parser.add_argument("--quick", action="store_true", help="fewer repeats")
    args = parser.parse_args(argv)
    from workbench.core import threads

    threads.apply()  # the workbench's BLAS policy, as every command applies it
    name = Path(sys.argv[0]).stem
    machine_lines = bool(os.environ.get("BENCH_ROWS"))
    rows = []
    for r in rows_fn(quick=args.quick):
        r = Row(**{**asdict(r), "bench": r.bench or name})
        rows.append(r)
        print(r.line() if machine_lines else row_text(r), flush=True)
    print()
    print_table(rows)
    return 0 if rows and all(r.ok for r in rows) else 1
