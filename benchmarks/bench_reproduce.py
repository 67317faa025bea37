"""Benchmark: ``workbench reproduce`` as users run it, a whole process (issue 10).

The command runs in a fresh process (imports included) into a new folder each
time; the figure is the median wall time. Target: under 4 s on the project's
2-core machine (about 7 s before issue 10). The baseline beside it, measured in
the same run and interleaved, is the whole process ``python -c "import numpy,
scipy.linalg"``. The steps of the last run (``summary.json``) are printed below
the table when run on its own.

Run ``python benchmarks/bench_reproduce.py [--quick]``.
"""

from __future__ import annotations

import json
import statistics
import tempfile
from pathlib import Path

from benchlib import BASELINE_IMPORT, Row, process_seconds, seconds_row, workbench_cmd

TARGET = 4.0  # s

LAST_STEPS: dict[str, float] = {}


def rows(quick: bool = False) -> list[Row]:
    walls, bases = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(2 if quick else 4):
            out = Path(tmp) / f"r{k}"
            bases.append(process_seconds(BASELINE_IMPORT))
            wall = process_seconds(workbench_cmd("reproduce", "--out", str(out)))
            if k:  # the first run warms the file cache and is not counted
                walls.append(wall)
            LAST_STEPS.update(json.loads((out / "summary.json").read_text())["seconds"])
    wall, base = statistics.median(walls), statistics.median(bases)
    return [
        seconds_row(
            "workbench reproduce, whole process",
            wall,
            TARGET,
            base,
            "python -c 'import numpy, scipy.linalg'",
        )
    ]


if __name__ == "__main__":
    from benchlib import main_for

    code = main_for(rows)
    print("steps of the last run: " + ", ".join(f"{k} {v:.2f} s" for k, v in LAST_STEPS.items()))
    raise SystemExit(code)
