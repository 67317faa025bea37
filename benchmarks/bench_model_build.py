"""Benchmark: build time of the symbolic MIDR model and its numeric state space.

Targets (issue 2): M = 3 on 4 segments under 0.2 s, M = 12 on 16 segments under
5 s on the project's 2-core machine. The baseline measured in the same run is
a bare numpy evaluation of the same rational structure (the exact Bernstein
matrices and one dense solve), so the ratio shows what CasADi and the
refinement add.

Run ``python benchmarks/bench_model_build.py [--repeat N]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from workbench.midr import MIDR, _structural_matrices
from workbench.rod import Rod

TARGETS = {(3, 4): 0.2, (12, 16): 5.0}


def best_of(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    rod = Rod.paper()
    print(f"{'case':<14} {'build+eval s':>12} {'target s':>9} {'baseline s':>11} {'ratio':>7}  ok")
    ok_all = True
    for (M, S), target in TARGETS.items():
        r = rod.with_params(segments=S)

        def build(M=M, S=S, r=r):
            MIDR(M).build(S).state_space(r)

        def baseline(M=M, S=S):
            G, D, F = _structural_matrices(M, S)
            np.linalg.solve(np.array(G, dtype=float), np.array(D, dtype=float))

        t = best_of(build, args.repeat)
        t0 = best_of(baseline, args.repeat)
        ok = t < target
        ok_all &= ok
        print(
            f"M={M:<2} S={S:<6} {t:>12.4f} {target:>9.2f} {t0:>11.4f} {t / t0:>7.2f}  "
            f"{'yes' if ok else 'NO'}"
        )
    return 0 if ok_all else 1


if __name__ == "__main__":
    raise SystemExit(main())
