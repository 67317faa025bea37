"""Benchmark: the ILC design (38) with each backend against the bare conic solver.

The baseline is Clarabel called directly on the very cone program the cvxpy
path hands it (``get_problem_data``), setup and solve, measured in the same
run. Targets (issue 3):

* cvxpy path (build the SOCP in cvxpy, compile, solve) within 2x of bare Clarabel;
* CasADi NLP (build and solve with IPOPT) within 3x of the cvxpy path;
* a sweep over 20 values of g re-solving the built problem (cvxpy Parameters,
  the parametric CasADi NLP): each re-solve at most 1.2x one bare solve;
* beyond the paper: the design certified on 100,000 frequencies by the
  working-set method in no more time than the plain 1000-point design, both
  from the inner loop (P_wy evaluated on their grids) to the taps; the row
  counts only a certificate that passes the success rule on the dense grid.

The design problem's grid data (P_wy on the grid, the SVD of the change of
variables) is built once and shared by every path, bare solver included.
The earlier ways are measured in the same run as references: the CasADi NLP
on the whole grid at once (``exchange=False``; in the sweep also without warm
starts) and the dense certification with every round built through cvxpy
(``direct=False``).

Each target is a row of the table (benchmarks/benchlib.py); the per-method
details are printed above it. Run ``python benchmarks/bench_design.py [--quick]``.
"""

from __future__ import annotations

import time

import clarabel
import cvxpy as cp
import numpy as np
from benchlib import Row, main_for, ratio_row

from workbench.control.innerloop import InnerLoop
from workbench.design import DesignProblem, DesignSettings, build, solve
from workbench.design.casadi_backend import CasadiDesign
from workbench.design.certify import certify_dense

#: Seconds asked for in ``run_all.py --quick`` (its quick run: 162 s at load 12, 2 cores).
QUICK_SECONDS = 60

METHODS = ("hinf", "hinf-bounded", "proposed")
TARGET_CVXPY, TARGET_CASADI, TARGET_SWEEP, TARGET_DENSE = 2.0, 3.0, 1.2, 1.0


def interleaved(fns: dict, repeat: int) -> dict[str, float]:
    """Median time of each function, run in turn ``repeat`` times (a shared, loaded machine
    then slows all of them alike instead of whichever ran during a busy spell)."""
    times: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(repeat):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    return {name: float(np.median(ts)) for name, ts in times.items()}


def bare_clarabel(data: dict) -> clarabel.DefaultSolution:
    """Clarabel on cvxpy's cone program ``min c^T x  s.t.  b - A x in K``."""
    dims = data["dims"]
    cones = []
    if dims.zero:
        cones.append(clarabel.ZeroConeT(dims.zero))
    if dims.nonneg:
        cones.append(clarabel.NonnegativeConeT(dims.nonneg))
    cones += [clarabel.SecondOrderConeT(q) for q in dims.soc]
    A = data["A"].tocsc()
    n = A.shape[1]
    P = data.get("P")
    P = P.tocsc() if P is not None else clarabel_zero(n)
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    return clarabel.DefaultSolver(P, data["c"], A, data["b"], cones, settings).solve()


def clarabel_zero(n: int):
    import scipy.sparse as sp

    return sp.csc_matrix((n, n))


class _Args:
    def __init__(self, repeat: int, grid: int) -> None:
        self.repeat, self.grid = repeat, grid


def rows(quick: bool = False) -> list[Row]:
    args = _Args(3 if quick else 7, 1000)
    out: list[Row] = []
    base = DesignProblem.paper(DesignSettings(grid=args.grid))
    print(f"grid {args.grid} frequencies; median of {args.repeat}; times in ms")
    print(
        f"{'method':<13} {'bare':>7} {'cvxpy':>7} {'ratio':>6} {'cvx re':>7} "
        f"{'casadi':>7} {'ratio':>6} {'cas re':>7} {'whole':>7} {'ratio':>6}"
        "  objective bare / cvxpy / casadi / whole"
    )
    bare_times = {}
    for method in METHODS:
        problem = base.with_settings(method=method)
        _ = problem.data  # shared by every path
        design = build(problem, "cvxpy")
        design.solve()  # sets the Parameters (g, the row at omega_r) that the data holds
        data, _, _ = design.cvx.get_problem_data(cp.CLARABEL)
        sol = bare_clarabel(data)
        nlp = build(problem, "casadi")
        t = interleaved(
            {
                "bare": lambda data=data: bare_clarabel(data),
                "cvx": lambda p=problem: build(p, "cvxpy").solve(),
                "cvx_re": design.solve,
                "cas": lambda p=problem: build(p, "casadi").solve(),
                "cas_re": nlp.solve,
                "whole": lambda p=problem: CasadiDesign(p, exchange=False).solve(),
            },
            args.repeat,
        )
        t_bare, t_cvx, t_cvx_re, t_cas, t_cas_re, t_whole = (
            t[k] for k in ("bare", "cvx", "cvx_re", "cas", "cas_re", "whole")
        )
        bare_times[method] = t_bare
        r_cvx = design.solve()
        r_cas = nlp.solve()
        r_whole = CasadiDesign(problem, exchange=False).solve()
        ratio_cvx, ratio_cas = t_cvx / t_bare, t_cas / t_cvx
        ok = ratio_cvx <= TARGET_CVXPY and ratio_cas <= TARGET_CASADI
        out.append(
            ratio_row(
                f"{method}: cvxpy build + solve", t_cvx, t_bare, TARGET_CVXPY, "bare Clarabel"
            )
        )
        out.append(
            ratio_row(
                f"{method}: CasADi NLP build + solve", t_cas, t_cvx, TARGET_CASADI, "cvxpy path"
            )
        )
        print(
            f"{method:<13} {1e3 * t_bare:>7.1f} {1e3 * t_cvx:>7.1f} {ratio_cvx:>6.2f} "
            f"{1e3 * t_cvx_re:>7.1f} {1e3 * t_cas:>7.1f} {ratio_cas:>6.2f} {1e3 * t_cas_re:>7.1f}"
            f" {1e3 * t_whole:>7.1f} {t_whole / t_cvx:>6.2f}"
            f"  {sol.obj_val:.8f} / {r_cvx.objective:.8f} / {r_cas.objective:.8f}"
            f" / {r_whole.objective:.8f}"
            f"  {'ok' if ok else 'MISSED'}"
        )
    print(
        f"targets: cvxpy/bare <= {TARGET_CVXPY}, casadi/cvxpy <= {TARGET_CASADI} "
        "(cold: build + solve; 're' = re-solve of the built problem; 'whole' = the CasADi NLP "
        "on the whole grid at once, the earlier way)"
    )

    problem = base.with_settings(method="hinf-bounded")
    values = np.linspace(5.0, 40.0, 20)
    print(
        f"\ng-sweep, {values.size} values of g in [5, 40], design (ii): each re-solve of the "
        "built problem against a bare Clarabel solve of the same g; each pass builds the "
        "designs afresh and sweeps g once in order (best per g over the passes)"
    )
    probe = build(problem, "cvxpy")
    bare_data = []
    for g in values:
        probe.g.value = float(g)
        bare_data.append(probe.cvx.get_problem_data(cp.CLARABEL)[0])
    names = ("bare", "cvxpy", "casadi", "whole")
    best = {name: np.full(values.size, np.inf) for name in names}
    # best per g over at least 5 passes: one busy spell on this shared machine must not
    # decide the worst of 20 ratios (bare and re-solve are timed back to back per g)
    for npass in range(max(5, args.repeat)):
        design = build(problem, "cvxpy")
        nlp = build(problem, "casadi")
        whole = CasadiDesign(problem, exchange=False, warm_start=False)
        for d in (design, nlp) + ((whole,) if npass == 0 else ()):
            d.solve()  # the build and first solve are not part of the sweep
        for k, g in enumerate(values):
            steps = {
                "bare": (bare_clarabel, (bare_data[k],), {}),
                "cvxpy": (design.solve, (), {"g": float(g)}),
                "casadi": (nlp.solve, (), {"g": float(g)}),
            }
            if npass == 0:  # the earlier way, a reference only: one pass
                steps["whole"] = (whole.solve, (), {"g": float(g)})
            for name, (fn, pos, kw) in steps.items():
                t0 = time.perf_counter()
                fn(*pos, **kw)
                best[name][k] = min(best[name][k], time.perf_counter() - t0)
    labels = {"cvxpy": "cvxpy", "casadi": "casadi", "whole": "casadi, whole grid, cold (earlier)"}
    for backend, label in labels.items():
        rs = best[backend] / best["bare"]
        worst, mean = float(rs.max()), float(rs.mean())
        ok = worst <= TARGET_SWEEP
        if backend != "whole":  # the earlier way, printed as a reference only
            out.append(
                Row(
                    f"g-sweep (ii), 20 values: worst {backend} re-solve",
                    f"<= {TARGET_SWEEP:g}x",
                    f"{worst:.2f}x (mean {mean:.2f}x)",
                    "a bare Clarabel solve of the same g",
                    bool(ok),
                )
            )
        print(
            f"  {label:<36} re-solve / bare solve: mean {mean:.2f}, worst {worst:.2f} "
            + (
                f"(target {TARGET_SWEEP}) {'ok' if ok else 'MISSED'}"
                if backend != "whole"
                else "(reference only: the earlier way, no target)"
            )
        )
    # the warm-started sweep reaches what fresh solves reach
    nlp = build(problem, "casadi")
    nlp.solve()
    diff = max(
        abs(
            nlp.solve(g=float(g)).objective
            - solve(problem.with_settings(g=float(g)), "casadi").objective
        )
        for g in values[::4]
    )
    print(f"  casadi sweep vs fresh solves: largest objective difference {diff:.1e}")

    loop = InnerLoop.paper()
    print("\ndense certification, 100,000 frequencies, vs plain 1000-point design (cvxpy)")
    for method in METHODS:
        settings = DesignSettings(method=method, grid=args.grid)
        t = interleaved(
            {
                "plain": lambda s=settings: solve(DesignProblem.from_loop(loop, s)),
                "dense": lambda s=settings: certify_dense(DesignProblem.from_loop(loop, s)),
                "via_cvxpy": lambda s=settings: certify_dense(
                    DesignProblem.from_loop(loop, s), direct=False
                ),
            },
            args.repeat,
        )
        t_plain, t_dense, t_via = t["plain"], t["dense"], t["via_cvxpy"]
        cert = certify_dense(DesignProblem.from_loop(loop, settings))
        plain = solve(DesignProblem.from_loop(loop, settings))
        ratio = t_dense / t_plain
        # a fast certificate counts only if it is one: the success rule passed on the dense
        # grid (its cost there within the tolerance of its dual bound, nothing violated)
        ver = cert.verified
        ok = ratio <= TARGET_DENSE and cert.success
        row = ratio_row(
            f"{method}: certified on 100,000 frequencies",
            t_dense,
            t_plain,
            TARGET_DENSE,
            "plain 1000-point design",
        )
        if not cert.success:
            row = Row(row.figure, row.target, f"{row.measured}, NOT verified", row.baseline, False)
        out.append(row)
        print(
            f"  {method:<13} plain {1e3 * t_plain:6.1f} ms ({plain.objective:.8f}), dense "
            f"{1e3 * t_dense:6.1f} ms, ratio {ratio:.2f} (rounds through cvxpy {1e3 * t_via:6.1f} "
            f"ms, ratio {t_via / t_plain:.2f}): optimum in [{cert.lower_bound:.8f}, "
            f"{cert.upper_bound:.8f}] (width {ver.gap:.1e}, verified {ver.passed}), "
            f"{cert.rounds} rounds, working set {cert.working_set} {'ok' if ok else 'MISSED'}"
        )
    return out


if __name__ == "__main__":
    raise SystemExit(main_for(rows))
