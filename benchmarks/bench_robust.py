"""Benchmark: the robust design with the default box, against design (iii) in the same run.

What users run: ``workbench design --method robust`` with the default uncertainty
(alpha, lambda, c_p, rho within +-20 %), from the nominal inner loop to the
certified taps of the scenario problem (vertices, Sobol sample, worst-rod
searches, rounds until none is above gamma + tol), cvxpy backend, without the
held-out check (timed apart, per rod). Baselines in the same run: design (iii)
from the same inner loop (the plain 1000-point design), and the import process
of benchlib (the machine's load).

Targets (issue 22):

* the robust design finishes within 60 s on the 2-core machine (scaled with the
  import baseline when the machine is loaded, :func:`benchlib.seconds_row`);
* its cost against design (iii) is printed (a row without a target of its own:
  the ratio, reported);
* the held-out check costs at most 0.5 s per rod (100 rods, all frequencies);
* the same check on 2 local workers of the sweep engine gives the same margins to the
  bit (its speed against this process is reported: the pool's start is in it).
* the 4x4 robust design (``--method robust --inputs 1,2,3,4 --outputs 1,2,3,4``:
  the same box, the nominal 4x4 inner loop, 10 taps of each entry, the SDP) against
  the nominal 4x4 design (iii) with the same options in the same run (the working
  set on the design grid, as ``simulate`` designs it): the ratio, reported, and
  the held-out check per rod of the 4x4 loop (its margin a 4 x 4 ``hinf_exact``).

Run ``python benchmarks/bench_robust.py [--quick]`` (``--quick``: the 4x4 case on a
grid of 200 frequencies, 5 held-out rods).
"""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np
from benchlib import BASELINE_IMPORT, Row, interleaved_processes, main_for, seconds_row

from workbench.control.innerloop import InnerLoop
from workbench.design import DesignProblem, DesignSettings, solve
from workbench.design.pipeline import solve_on_grid
from workbench.sweep.robust import (
    DEFAULT_UNCERTAINTY,
    RobustSettings,
    held_out_check,
    parse_uncertainty,
    robust_design,
    robust_settings,
)

#: Seconds asked for in ``run_all.py --quick``.
QUICK_SECONDS = 90
TARGET_SECONDS, TARGET_PER_ROD = 60.0, 0.5


def rows(quick: bool = False) -> Iterator[Row]:
    base = interleaved_processes({"import": BASELINE_IMPORT}, 3 if quick else 5)["import"]
    label = "import numpy, scipy.linalg (process)"
    loop = InnerLoop.paper()
    uncertainty = parse_uncertainty(DEFAULT_UNCERTAINTY, "default")
    t0 = time.perf_counter()
    nominal = solve(DesignProblem.from_loop(loop, DesignSettings()))
    t_iii = time.perf_counter() - t0
    t0 = time.perf_counter()
    made = robust_design(uncertainty, loop=loop, certify=False)
    t_robust = time.perf_counter() - t0
    ok = made.result.success and made.converged and nominal.success
    print(
        f"robust: {len(made.scenarios)} rods, {made.rounds} rounds, gamma {made.result.hinf:.6f}, "
        f"worst rod found {made.worst_margin:.6f}, nominal |Q(1 - P L)|(0) "
        f"{made.nominal.convergence_at_omega_r:.4f}; design (iii): {t_iii:.2f} s"
    )
    row = seconds_row(
        "robust design, default box (cvxpy, 40 taps, 1000 frequencies)",
        t_robust, TARGET_SECONDS, base, label,
    )  # fmt: skip
    yield Row(row.figure, row.target, row.measured, row.baseline, row.ok and ok)
    yield Row(
        "its cost against design (iii) from the same loop (reported)",
        "printed",
        f"{t_robust / t_iii:.1f}x ({t_robust:.1f} s against {t_iii:.2f} s)",
        f"design (iii): {t_iii:.2f} s",
        True,
    )
    rods = 20 if quick else 100
    t0 = time.perf_counter()
    held = held_out_check(
        uncertainty, loop, made.problem, made.result.l, RobustSettings(held_out=rods)
    )
    t_one = time.perf_counter() - t0
    per_rod = t_one / rods
    print(f"held-out: {held.converge} of {held.draws} converge, largest {held.max_margin:.6f}")
    yield seconds_row(
        f"held-out check per rod (all frequencies, {rods} rods)", per_rod, TARGET_PER_ROD, base,
        label,
    )  # fmt: skip
    t0 = time.perf_counter()
    two = held_out_check(
        uncertainty, loop, made.problem, made.result.l, RobustSettings(held_out=rods), workers=2
    )
    t_two = time.perf_counter() - t0
    same = bool(np.array_equal(two.margins, held.margins))
    yield Row(
        f"held-out check on 2 local workers ({rods} rods), against this process",
        "the same margins to the bit; speed reported",
        f"{t_one / t_two:.2f}x ({t_two:.1f} s against {t_one:.1f} s), same bits: {same}",
        f"this process: {t_one:.1f} s",
        same,
    )
    yield from _four_channels(uncertainty, quick)


def _four_channels(uncertainty, quick: bool) -> Iterator[Row]:  # noqa: ANN001
    """The 4x4 robust design against the nominal 4x4 design (iii) of the same options."""
    loop = InnerLoop.paper_mimo()
    grid = 200 if quick else 1000
    settings = robust_settings(4, grid=grid)
    t0 = time.perf_counter()
    nominal = solve_on_grid(
        DesignProblem.from_loop(loop, robust_settings(4, grid=grid, gamma_max=1.0))
    )
    t_iii = time.perf_counter() - t0
    t0 = time.perf_counter()
    made = robust_design(uncertainty, settings, loop=loop, certify=False)
    t_robust = time.perf_counter() - t0
    ok = made.result.success and made.converged and nominal.success
    print(
        f"4x4 robust: {len(made.scenarios)} rods, {made.rounds} rounds, gamma "
        f"{made.result.hinf:.6f}, worst rod found {made.worst_margin:.6f}; nominal 4x4 (iii): "
        f"{t_iii:.2f} s, H-infinity {nominal.hinf:.6f}"
    )
    yield Row(
        f"4x4 robust design, default box (cvxpy SDP, 10 taps, {grid} frequencies) against "
        "the nominal 4x4 design (iii) (reported)",
        "printed",
        f"{t_robust / t_iii:.1f}x ({t_robust:.1f} s against {t_iii:.2f} s)",
        f"nominal 4x4 design (iii): {t_iii:.2f} s",
        bool(ok),
    )
    rods = 5 if quick else 20
    t0 = time.perf_counter()
    held = held_out_check(
        uncertainty, loop, made.problem, made.result.l, RobustSettings(held_out=rods)
    )
    per_rod = (time.perf_counter() - t0) / rods
    print(f"4x4 held-out: {held.converge} of {held.draws} converge, largest {held.max_margin:.6f}")
    yield Row(
        f"4x4 held-out check per rod (all frequencies, {rods} rods) (reported)",
        "printed",
        f"{per_rod:.2f} s",
        "-",
        True,
    )


if __name__ == "__main__":
    raise SystemExit(main_for(rows))
