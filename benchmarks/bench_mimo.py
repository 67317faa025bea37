"""Benchmark: the 4x4 MIMO design on 1000 frequencies, each backend, working set vs whole grid.

The design is the MIMO default (method ``proposed``, 10 taps of each of the 16
entries of L, g = 5) on the 1000-point grid; the grid maps (P_wy on the grid and
the SVD of the change of variables) are built once and shared by every path.
Measured in one run:

* the SDP on the whole grid (2001 matrix inequalities of 16 x 16), handed to
  Clarabel as one cone program (``workbench.design.conic``): reported, with no
  target of its own. It is the baseline the working set is judged against, and
  its time is Clarabel's: about 2 ms per 16 x 16 cone per interior-point
  iteration, about 20 iterations, whatever the assembly (measured 98 s of CPU
  on this machine; a 60 s target was tried and missed, so it is not claimed);
* the same SDP through cvxpy (one matrix inequality per frequency, compiled,
  then Clarabel) against the direct cone program on a 100-point grid: the
  direct path no slower (measured 0.7x of the CPU time there; cvxpy's
  compilation grows faster than the grid, 0.7 s on 50 points and 8.6 s on 200,
  and the cvxpy path did not finish in 25 min on 1000 points);
* the SDP by the working set (``certify_mimo`` with the 1000 points as its dense
  grid: the same optimum): at most 0.5x the whole grid;
* the CasADi NLP (IPOPT) by the working set: at most 5x the SDP's working set
  (benchmarks/README.md says why not the SISO design's 3x; measured 2.2x in two
  quick runs at load 3 to 19, 41 s against 19 s, and 2.8x of the CPU time, 45 s
  against 16 s, after the rounds started from the previous taps got a barrier
  starting at 1e-5 and MUMPS's workspace stopped being mapped anew at every
  iteration; it was 8.5x of the wall time);
* every path reaches the same optimum within 1e-4 relative, and each gives a
  certified lower bound (the NLP's from IPOPT's multipliers) below every
  optimum and within 1e-6 of its own (rows that are met or missed like the
  times).

Each expensive path runs once per repeat (``--quick``: once; else 3 repeats,
interleaved, medians). Run ``python benchmarks/bench_mimo.py [--quick]``.
"""

from __future__ import annotations

import time

import numpy as np
from benchlib import BASELINE_IMPORT, Row, main_for, process_seconds, ratio_row

from workbench.core import defaults
from workbench.design.conic import ClarabelSdpDesign as MimoClarabelDesign
from workbench.design.cvxpy_backend import CvxpySdpDesign as MimoCvxpyDesign
from workbench.mimo import MimoDesignProblem, MimoDesignSettings, MimoInnerLoop, certify_mimo

GRID, SMALL_GRID = 1000, 100
TARGET_DIRECT, TARGET_WORKING_SET, TARGET_CASADI = 1.0, 0.5, 5.0
AGREE, GAP = 1e-4, 1e-6


#: Seconds asked for in ``run_all.py --quick`` (its quick run: 527 s at load 12, 2 cores).
QUICK_SECONDS = 180


def _problem(loop: MimoInnerLoop, grid: int) -> MimoDesignProblem:
    settings = MimoDesignSettings(taps=defaults.LEARNING_TAPS, grid=grid)
    problem = MimoDesignProblem.from_loop(loop, settings)
    _ = problem.data  # the grid maps, shared by every path
    return problem


def rows(quick: bool = False) -> list[Row]:
    """The benchmark's rows (module notes)."""
    repeat = 1 if quick else 3
    loop = MimoInnerLoop.paper_mimo()
    problem, small = _problem(loop, GRID), _problem(loop, SMALL_GRID)
    print(
        f"4x4 design {problem.settings.method}, {problem.settings.taps} taps, g = "
        f"{problem.settings.g:g}, {GRID} frequencies ({problem.data.n} coordinates)",
        flush=True,
    )
    found: dict[str, tuple[float, float | None, float | None]] = {}  # objective, bound, hinf

    def whole() -> None:
        r = MimoClarabelDesign(problem).solve()
        if not r.success:
            raise RuntimeError(f"the whole-grid SDP: {r.status}")
        found["SDP, whole grid"] = (float(r.objective), r.dual_bound, r.hinf)

    def working(backend: str):  # noqa: ANN202
        def run() -> None:
            c = certify_mimo(problem, backend, frequencies=GRID)
            if not c.success:
                raise RuntimeError(f"{backend} working set: {c.result.status}")
            ev = problem.evaluate(c.l)
            found[f"{backend} working set"] = (
                float(ev.hinf + ev.convergence_at_omega_r),
                c.lower_bound,
                ev.hinf,
            )
            print(
                f"  {backend}: {c.rounds} rounds, working set {c.working_set}, "
                f"bound {c.lower_bound}",
                flush=True,
            )

        return run

    def direct_small() -> None:
        r = MimoClarabelDesign(small).solve()
        found["SDP direct, 100 points"] = (float(r.objective), r.dual_bound, None)

    def cvxpy_small() -> None:
        r = MimoCvxpyDesign(small).solve()
        found["SDP cvxpy, 100 points"] = (float(r.objective), r.dual_bound, None)

    fns = {
        "whole": whole,
        "sdp_ws": working("cvxpy"),
        "nlp_ws": working("casadi"),
        "direct_small": direct_small,
        "cvxpy_small": cvxpy_small,
    }
    times: dict[str, list[float]] = {name: [] for name in fns}
    base: list[float] = []
    for _ in range(repeat):
        base.append(process_seconds(BASELINE_IMPORT))
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
            print(f"  {name}: {times[name][-1]:.2f} s", flush=True)
    t = {name: float(np.median(ts)) for name, ts in times.items()}
    b = float(np.median(base))
    out = [
        Row(
            f"SDP on the whole {GRID}-point grid, cone program to Clarabel",
            "none: the working set's baseline",
            f"{t['whole']:.1f} s ({t['whole'] / b:.0f}x the import process)",
            f"import numpy, scipy.linalg: {b:.3f} s",
            True,
        ),
        ratio_row(
            f"SDP direct cone program on {SMALL_GRID} points",
            t["direct_small"],
            t["cvxpy_small"],
            TARGET_DIRECT,
            "the SDP through cvxpy",
        ),
        ratio_row(
            f"SDP by the working set on {GRID} points",
            t["sdp_ws"],
            t["whole"],
            TARGET_WORKING_SET,
            "the SDP on the whole grid",
        ),
        ratio_row(
            f"CasADi NLP (IPOPT) by the working set on {GRID} points",
            t["nlp_ws"],
            t["sdp_ws"],
            TARGET_CASADI,
            "the SDP by the working set",
        ),
    ]
    big = {k: v for k, v in found.items() if "100 points" not in k}
    ref = big["SDP, whole grid"][0]
    spread = max(abs(v[0] - ref) for v in big.values()) / ref
    small_ref = found["SDP cvxpy, 100 points"][0]
    small_spread = abs(found["SDP direct, 100 points"][0] - small_ref) / small_ref
    out.append(
        Row(
            f"same optimum on {GRID} points (whole SDP, both working sets) and on {SMALL_GRID}",
            f"<= {AGREE:g} relative",
            f"{spread:.1e}, {small_spread:.1e}",
            f"whole-grid SDP {ref:.8f}",
            bool(spread <= AGREE and small_spread <= AGREE),
        )
    )
    lowest = min(v[0] for v in big.values())
    bounds = {k: v[1] for k, v in big.items()}
    ok = all(v is not None and v <= lowest + 1e-12 for v in bounds.values())
    gaps = {k: (big[k][0] - v) / big[k][0] for k, v in bounds.items() if v is not None}
    out.append(
        Row(
            "certified lower bound of each path below every optimum, gap to its own",
            f"<= {GAP:g} relative",
            ", ".join(f"{k}: {g:.1e}" for k, g in gaps.items()),
            f"lowest optimum {lowest:.8f}",
            bool(ok and all(g <= GAP for g in gaps.values())),
        )
    )
    return out


if __name__ == "__main__":
    raise SystemExit(main_for(rows))
