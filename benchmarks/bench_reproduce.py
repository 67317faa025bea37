"""Benchmark: ``workbench reproduce`` end to end, against its budget of 60 s.

Runs the command in a fresh process (imports included), as a user would, and
prints the wall time of each step and the ratio to the budget.
Run: ``python benchmarks/bench_reproduce.py``.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BUDGET = 60.0  # s


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "reproduce"
        t0 = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "workbench.cli", "reproduce", "--out", str(out)],
            check=True,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        wall = time.perf_counter() - t0
        steps = json.loads((out / "summary.json").read_text())["seconds"]
    for step, seconds in steps.items():
        print(f"  {step:12s} {seconds:6.2f} s")
    print(
        f"workbench reproduce: {wall:.1f} s wall, budget {BUDGET:.0f} s: {wall / BUDGET:.2f} of it"
    )


if __name__ == "__main__":
    main()
