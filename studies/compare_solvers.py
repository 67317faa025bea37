"""Study: the ILC designs (i), (ii), (iii) with every backend and solver.

Solves the design problem (38) for the paper's inner loop with each installed
solver of the cvxpy SOCP backend and of the CasADi NLP backend, prints a table
(the H-infinity norm on the grid and over all frequencies, the objective
measured from the taps, the certificate, the verification of the one success
rule: largest violation, objective minus certificate, tolerance, passed; time,
iterations, status) and plots Figs. 5 and 6 of the paper (|L| and |Q(1 - P_wy L)| against
frequency). Sweeps over g and over omega_r re-solve the problem built once
(cvxpy Parameters; a parametric CasADi NLP) and are timed against a rebuild.
Results land in a folder: ``table.csv``, ``results.json``, ``fig5.png``,
``fig6.png``, ``sweep_g.png``, ``sweep_omega_r.png``.

Run ``python studies/compare_solvers.py [--out DIR] [--quick]``.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from workbench.cli._common import to_jsonable  # noqa: E402
from workbench.design import (  # noqa: E402
    METHODS,
    DesignProblem,
    DesignResult,
    DesignSettings,
    build,
    installed_solvers,
)

#: Solvers left out of ``--quick`` because they take seconds each (first-order SCS).
SLOW = {("cvxpy", "SCS")}
COLUMNS = (
    "method",
    "backend",
    "solver",
    "status",
    "hinf",
    "hinf_exact",
    "max_abs_L",
    "convergence_at_omega_r",
    "objective",
    "solver_objective",
    "dual_bound",
    "gap",
    "violation",
    "tolerance",
    "verified",
    "iterations",
    "solve_seconds",
)


def row(result: DesignResult) -> dict[str, object]:
    """One line of the table (the ``verified`` columns: the one success rule)."""
    ver = result.verified
    derived = {
        "gap": ver.gap,
        "violation": ver.violation,
        "solver_objective": ver.solver_objective,
        "tolerance": ver.tolerance,
        "verified": ver.passed,
    }
    out = {key: derived[key] if key in derived else getattr(result, key) for key in COLUMNS}
    return out


def fmt(value: object, digits: int = 8) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}g}"
    return str(value)


def solve_all(base: DesignProblem, quick: bool) -> list[DesignResult]:
    """Every method with every installed solver of both backends."""
    results = []
    for method in METHODS:
        problem = base.with_settings(method=method)
        for backend in ("cvxpy", "casadi"):
            for solver in installed_solvers(backend):
                if quick and (backend, solver) in SLOW:
                    continue
                results.append(build(problem, backend, solver).solve())
                r = results[-1]
                verdict = "verified" if r.success else f"NOT verified: {r.verified.reason}"
                print(
                    f"  {method:<13} {backend:<6} {solver:<9} {r.status:<34} "
                    f"hinf {fmt(r.hinf)}  exact {fmt(r.hinf_exact)}  bound {fmt(r.dual_bound)}  "
                    f"{r.solve_seconds:.3f} s  {verdict}",
                    flush=True,
                )
    return results


#: Frequencies of the figures, rad/sample: log-spaced, finer than any design grid.
PLOT_OMEGA = np.logspace(-3.5, np.log10(np.pi), 1500)


def plot_design(ax_l, ax_c, problem: DesignProblem, result: DesignResult, **style) -> None:
    w = PLOT_OMEGA
    f = w / (2 * np.pi * problem.sample_time)
    L = result.learning_filter.response(w)
    conv = np.abs(problem.qfilter.response(w) * (1 - problem.pwy(w) * L))
    ax_l.semilogx(f, np.abs(L), **style)
    ax_c.semilogx(f, conv, **style)


def figures(base: DesignProblem, best: dict[str, DesignResult], out: Path) -> None:
    """Fig. 5 (design i) and Fig. 6 (designs ii gray, iii black dashed)."""
    fig, (ax_l, ax_c) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    plot_design(ax_l, ax_c, base.with_settings(method="hinf"), best["hinf"], color="k")
    ax_l.set_yscale("log")
    ax_l.set_ylabel("|L|")
    ax_c.set_ylabel("|Q(1 - P_wy L)|")
    ax_c.set_xlabel("frequency (Hz)")
    ax_l.set_title(f"Fig. 5: H-infinity design (i), norm {best['hinf'].hinf:.4f}")
    for ax in (ax_l, ax_c):
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "fig5.png", dpi=120)
    plt.close(fig)

    fig, (ax_l, ax_c) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    plot_design(
        ax_l,
        ax_c,
        base.with_settings(method="hinf-bounded"),
        best["hinf-bounded"],
        color="0.6",
        lw=2,
        label=f"(ii) H-inf, |L| <= g: {best['hinf-bounded'].hinf:.3f}",
    )
    plot_design(
        ax_l,
        ax_c,
        base.with_settings(method="proposed"),
        best["proposed"],
        color="k",
        ls="--",
        label=f"(iii) proposed, omega_r = 0: {best['proposed'].hinf:.3f}",
    )
    ax_l.set_ylabel("|L|")
    ax_c.set_ylabel("|Q(1 - P_wy L)|")
    ax_c.set_xlabel("frequency (Hz)")
    ax_l.legend()
    ax_l.set_title("Fig. 6: bounded H-infinity (ii) and proposed (iii) designs")
    for ax in (ax_l, ax_c):
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "fig6.png", dpi=120)
    plt.close(fig)


def sweep(
    base: DesignProblem, name: str, values: np.ndarray, method: str, backends: list[str]
) -> dict[str, object]:
    """Re-solve the built problem for each value; time a rebuild-and-solve for the first."""
    problem = base.with_settings(method=method)
    doc: dict[str, object] = {"parameter": name, "values": values, "method": method}
    for backend in backends:
        t0 = time.perf_counter()
        design = build(problem, backend)
        build_seconds = time.perf_counter() - t0
        results = [design.solve(**{name: float(v)}) for v in values]
        t0 = time.perf_counter()
        build(problem.with_settings(**{name: float(values[0])}), backend).solve()
        rebuild = time.perf_counter() - t0
        doc[backend] = {
            "build_seconds": build_seconds,
            "rebuild_and_solve_seconds": rebuild,
            "resolve_seconds": [r.solve_seconds for r in results],
            "status": [r.status for r in results],
            "hinf": [r.hinf for r in results],
            "verified": [r.success for r in results],
            "objective": [r.objective for r in results],
            "convergence_at_omega_r": [r.convergence_at_omega_r for r in results],
            "max_abs_L": [r.max_abs_L for r in results],
        }
        mean = float(np.mean(doc[backend]["resolve_seconds"]))
        print(
            f"  sweep {name} ({values.size} values, {backend}): re-solve {1e3 * mean:.1f} ms "
            f"each vs rebuild and solve {1e3 * rebuild:.1f} ms",
            flush=True,
        )
    return doc


def plot_sweeps(g_doc: dict, w_doc: dict, backends: list[str], out: Path) -> None:
    fig, ax = plt.subplots(figsize=(6, 4))
    for backend, style in zip(backends, ("-o", "--x"), strict=False):
        ax.plot(g_doc["values"], g_doc[backend]["hinf"], style, label=backend)
    ax.set_xlabel("g (bound on |L|)")
    ax.set_ylabel("H-infinity norm of Q(1 - P_wy L)")
    ax.set_title("Design (ii): the price of bounding |L|")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "sweep_g.png", dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 4))
    for backend, style in zip(backends, ("-o", "--x"), strict=False):
        ax.plot(w_doc["values"], w_doc[backend]["hinf"], style, label=f"H-inf ({backend})")
        conv = w_doc[backend]["convergence_at_omega_r"]
        ax.plot(w_doc["values"], conv, style, alpha=0.5, label=f"|Q(1-PL)| at omega_r ({backend})")
    ax.set_xlabel("omega_r (rad/sample)")
    ax.set_title("Design (iii) for other omega_r")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "sweep_omega_r.png", dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("studies/out/compare_solvers"))
    parser.add_argument(
        "--quick", action="store_true", help="200-point grid, short sweeps, no SCS (for tests)"
    )
    args = parser.parse_args(argv)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    grid = 200 if args.quick else 1000
    base = DesignProblem.paper(DesignSettings(grid=grid))
    print(
        f"designs on a {grid}-point grid; solvers: cvxpy {installed_solvers('cvxpy')}, "
        f"casadi {installed_solvers('casadi')}"
    )
    results = solve_all(base, args.quick)
    rows = [row(r) for r in results]
    with (out / "table.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    print()
    print(" ".join(f"{c[:12]:>12}" for c in COLUMNS))
    for r in rows:
        print(" ".join(f"{fmt(r[c], 7)[:12]:>12}" for c in COLUMNS))

    best = {}
    for method in METHODS:
        ok = [r for r in results if r.method == method and r.success]
        best[method] = min(ok, key=lambda r: r.objective)
    figures(base, best, out)

    n = 4 if args.quick else 20
    backends = ["cvxpy", "casadi"]
    g_doc = sweep(base, "g", np.linspace(5.0, 40.0, n), "hinf-bounded", backends)
    w_doc = sweep(base, "omega_r", np.linspace(0.0, 0.5, n), "proposed", backends)
    plot_sweeps(g_doc, w_doc, backends, out)

    spread = {}
    for method in METHODS:
        values = [r.hinf for r in results if r.method == method and r.success]
        spread[method] = max(values) - min(values)
    doc = {
        "grid": grid,
        "rows": rows,
        "best": {m: best[m].as_dict() for m in METHODS},
        "verified": {f"{r.method}/{r.backend}/{r.solver}": r.verified.as_dict() for r in results},
        "spread_of_hinf_across_solvers": spread,
        "sweep_g": g_doc,
        "sweep_omega_r": w_doc,
        "paper": {"hinf": 0.093, "hinf-bounded": 0.869, "proposed": 0.931},
    }
    (out / "results.json").write_text(json.dumps(to_jsonable(doc), indent=2) + "\n")
    print(
        "\nbest H-infinity norms: "
        + ", ".join(
            f"{m} {best[m].hinf:.6f}, over all frequencies {best[m].hinf_exact:.6f} "
            f"(paper {doc['paper'][m]})"
            for m in METHODS
        )
    )
    print(
        "spread across successful solvers: " + ", ".join(f"{m} {v:.1e}" for m, v in spread.items())
    )
    print(f"results in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
