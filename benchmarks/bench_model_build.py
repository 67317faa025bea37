"""Benchmark: building the MIDR model (its exact matrices and numeric state space).

Targets (issues 2 and 10), in-process, medians of interleaved repeats:

* M = 3 on 4 segments: build and evaluate under 0.2 s;
* M = 12 on 16 segments: under 5 s, and at most 0.25x the earlier build measured
  in the same run (exact Fraction matrices, refinement with long-double
  products outside BLAS, whose cost grew with the cube of the states), with the
  same or better accuracy (tests/test_midr_build.py);
* the structural solve alone against a bare float64 ``numpy.linalg.solve`` of
  the same matrices: at most 10x (what the exact residuals cost on top).

The whole ``workbench model --order 12 --segments 16`` command is in bench_cli.py.
Run ``python benchmarks/bench_model_build.py [--quick]``.
"""

from __future__ import annotations

import numpy as np
from benchlib import Row, interleaved, main_for, ratio_row

from workbench.model.midr import (
    MIDR,
    _refined_solve,
    _refined_solve_longdouble,
    _structural_integers,
    _structural_matrices,
)
from workbench.model.rod import Rod


def rows(quick: bool = False) -> list[Row]:
    repeat = 3 if quick else 7
    rod4, rod16 = Rod.paper(), Rod.paper().with_params(segments=16)

    def build(M: int, rod: Rod) -> None:
        MIDR(M).build(rod.segments).matrices(rod)

    def earlier(M: int, S: int) -> None:
        G, D, F = _structural_matrices(M, S)
        _refined_solve_longdouble(G, D)
        _refined_solve_longdouble(G, F)

    G, D, F = _structural_integers(12, 16)
    t = interleaved(
        {
            "m3": lambda: build(3, rod4),
            "m12": lambda: build(12, rod16),
            "earlier12": lambda: earlier(12, 16),
            "solve": lambda: (_refined_solve(G, D), _refined_solve(G, F)),
            "bare": lambda: (np.linalg.solve(G, D), np.linalg.solve(G, F)),
        },
        repeat,
    )
    return [
        Row(
            "MIDR(3), 4 segments: build + evaluate",
            "< 0.2 s",
            f"{t['m3']:.4f} s",
            "-",
            t["m3"] < 0.2,
        ),
        Row(
            "MIDR(12), 16 segments: build + evaluate",
            "< 5 s",
            f"{t['m12']:.3f} s",
            "-",
            t["m12"] < 5,
        ),
        ratio_row(
            "MIDR(12), 16 segments: build + evaluate",
            t["m12"],
            t["earlier12"],
            0.25,
            "earlier build (Fractions, long double)",
        ),
        ratio_row(
            "MIDR(12), 16 segments: exact refined solve",
            t["solve"],
            t["bare"],
            10.0,
            "bare float64 solve",
        ),
    ]


if __name__ == "__main__":
    raise SystemExit(main_for(rows))
