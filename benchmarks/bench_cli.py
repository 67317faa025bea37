"""Benchmark: the commands as users run them, whole processes, imports included (issue 10).

Baseline, measured in the same run and interleaved: the whole process
``python -c "import numpy, scipy.linalg"``, the two imports every command pays.
Targets:

* ``workbench --help`` at most 2x the baseline;
* ``workbench model --json`` (M = 3) at most 4x the baseline;
* ``workbench model --order 12 --segments 16`` under 1.5 s as a whole command
  (5.2 s median before issue 10).

Run ``python benchmarks/bench_cli.py [--quick]``.
"""

from __future__ import annotations

from benchlib import (
    BASELINE_IMPORT,
    Row,
    interleaved_processes,
    main_for,
    ratio_row,
    seconds_row,
    workbench_cmd,
)

BASE = "python -c 'import numpy, scipy.linalg'"


def rows(quick: bool = False) -> list[Row]:
    t = interleaved_processes(
        {
            "base": BASELINE_IMPORT,
            "help": workbench_cmd("--help"),
            "model": workbench_cmd("model", "--json"),
            "model12": workbench_cmd("model", "--order", "12", "--segments", "16"),
        },
        repeat=3 if quick else 7,
    )
    return [
        ratio_row("workbench --help, whole process", t["help"], t["base"], 2.0, BASE),
        ratio_row(
            "workbench model --json (M = 3), whole process", t["model"], t["base"], 4.0, BASE
        ),
        seconds_row(
            "workbench model --order 12 --segments 16, whole process",
            t["model12"],
            1.5,
            t["base"],
            BASE,
        ),
    ]


if __name__ == "__main__":
    raise SystemExit(main_for(rows))
