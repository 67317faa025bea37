"""Benchmark: the 4x4 MIMO design on 1000 frequencies, each backend, working set vs whole grid.

Baseline (measured in the same run): the cvxpy SDP with one LMI per frequency of the
whole 1000-point grid, solved by Clarabel. Against it:

* cvxpy SDP by the working set (``certify_mimo`` with the grid as the dense grid):
  target at most 0.5x the baseline;
* CasADi NLP (IPOPT) by the working set: target at most 3x the cvxpy working set;
* optionally (``--whole-casadi``) the CasADi NLP on the whole grid, reported only.

Every path must reach the same optimum (within 1e-4 relative) and the working-set
designs must satisfy the constraints on the whole grid (largest singular value of
Q (I - P L) at most the optimum). Exit code 1 when a target or a check is missed.

Run ``python benchmarks/bench_mimo.py [--taps S] [--grid K] [--method M]``.
"""

from __future__ import annotations

import argparse
import sys
import time

from workbench.mimo import MimoDesignProblem, MimoDesignSettings, MimoInnerLoop, certify_mimo
from workbench.mimo.backends import MimoCasadiDesign, MimoCvxpyDesign

TARGET_WORKING_SET, TARGET_CASADI = 0.5, 3.0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--taps", type=int, default=10)
    parser.add_argument("--grid", type=int, default=1000)
    parser.add_argument("--method", default="hinf-bounded")
    parser.add_argument("--whole-casadi", action="store_true")
    args = parser.parse_args(argv)
    loop = MimoInnerLoop.paper_mimo()
    settings = MimoDesignSettings(method=args.method, taps=args.taps, grid=args.grid)
    problem = MimoDesignProblem.from_loop(loop, settings)
    t0 = time.perf_counter()
    _ = problem.data  # the grid maps (shared by every path)
    prep = time.perf_counter() - t0
    print(
        f"4x4 design {args.method}, {args.taps} taps, {args.grid} frequencies "
        f"(grid maps {prep:.2f} s, shared)"
    )
    rows: dict[str, tuple[float, float, float]] = {}

    def record(name: str, fn) -> None:  # noqa: ANN001
        t = time.perf_counter()
        obj, hinf = fn()
        rows[name] = (time.perf_counter() - t, obj, hinf)
        print(
            f"  {name:32s} {rows[name][0]:9.2f} s   objective {obj:.8f}   "
            f"sigma_max on the grid {hinf:.8f}",
            flush=True,
        )

    def whole(cls):  # noqa: ANN001, ANN202
        def run():  # noqa: ANN202
            r = cls(problem).solve()
            if not r.success:
                raise SystemExit(f"{cls.__name__} on the whole grid: {r.status}")
            return r.objective, r.hinf

        return run

    def working(backend: str):  # noqa: ANN202
        def run():  # noqa: ANN202
            c = certify_mimo(problem, backend, frequencies=args.grid)
            if not c.success:
                raise SystemExit(f"{backend} working set: {c.result.status}")
            ev = problem.evaluate(c.l)
            obj = ev.hinf + (ev.convergence_at_omega_r if settings.convergence_term else 0)
            return obj, ev.hinf

        return run

    record("cvxpy SDP, whole grid (baseline)", whole(MimoCvxpyDesign))
    record("cvxpy SDP, working set", working("cvxpy"))
    record("casadi NLP, working set", working("casadi"))
    if args.whole_casadi:
        record("casadi NLP, whole grid", whole(MimoCasadiDesign))
    base_t, base_obj, _ = rows["cvxpy SDP, whole grid (baseline)"]
    ok = True
    for name, (_, obj, _hinf) in rows.items():
        if abs(obj - base_obj) > 1e-4 * abs(base_obj):
            print(f"MISSED: {name} objective {obj:.8f} differs from the baseline {base_obj:.8f}")
            ok = False
    ws = rows["cvxpy SDP, working set"][0] / base_t
    cas = rows["casadi NLP, working set"][0] / rows["cvxpy SDP, working set"][0]
    print(f"ratio cvxpy working set / whole grid: {ws:.3f} (target <= {TARGET_WORKING_SET})")
    print(f"ratio casadi working set / cvxpy working set: {cas:.3f} (target <= {TARGET_CASADI})")
    if ws > TARGET_WORKING_SET:
        print("MISSED: working-set target")
        ok = False
    if cas > TARGET_CASADI:
        print("MISSED: casadi target")
        ok = False
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
