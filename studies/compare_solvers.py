"""Study: the ILC designs (i), (ii), (iii) with every backend and solver.

Solves the design problem (38) for the paper's inner loop with each installed
solver of the cvxpy SOCP backend and of the CasADi NLP backend, prints a table
(the H-infinity norm on the grid and over all frequencies, the objective
measured from the taps, the certificate, the verification of the one success
rule: largest violation, objective minus certificate, tolerance, passed; time,
iterations, status) and plots Figs. 5 and 6 of the paper (|L| and |Q(1 - P_wy L)| against
frequency). Sweeps over g and over omega_r re-solve the problem built once
(cvxpy Parameters; a parametric CasADi NLP) and are timed against a rebuild.
Results land in a folder (default ``studies/out/compare_solvers`` beside this
file): ``table.csv``, ``results.json``, ``fig5.png``, ``fig6.png``, ``sweep_g.png``,
``sweep_omega_r.png``. Progress: a line per solve and per re-solve of a sweep on
stderr, with the time since the start.

Run ``python studies/compare_solvers.py [--out DIR] [--quick]``: about 3 minutes
on the project's 2-core machine (SCS on the 1000-point grid and the 20-value
sweeps take most of it); ``--quick`` (a 200-point grid, 4-value sweeps, every
solver) about 40 s.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

from workbench.steps import Steps

STEPS = Steps()  # before the heavy imports: the first line does not wait for them

import numpy as np  # noqa: E402

from workbench import figstyle  # noqa: E402
from workbench.cli._common import to_jsonable  # noqa: E402
from workbench.design import (  # noqa: E402
    METHODS,
    DesignProblem,
    DesignResult,
    DesignSettings,
    build,
    installed_solvers,
)

#: Solvers that take seconds each (first-order SCS); ``--quick`` runs them on its grid too.
SLOW = {("cvxpy", "SCS")}
#: Where the study writes unless told (covered by the repository's .gitignore).
DEFAULT_OUT = Path(__file__).resolve().parent / "out" / "compare_solvers"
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


def solve_all(base: DesignProblem, skip: set[tuple[str, str]] = frozenset()) -> list[DesignResult]:
    """Every method with every installed solver of both backends (but those in ``skip``)."""
    results = []
    pairs = [
        (b, s) for b in ("cvxpy", "casadi") for s in installed_solvers(b) if (b, s) not in skip
    ]
    total = len(METHODS) * len(pairs)
    for method in METHODS:
        problem = base.with_settings(method=method)
        for backend, solver in pairs:
            STEPS(f"solve {len(results) + 1}/{total}: {method} with {backend} {solver} ...")
            results.append(build(problem, backend, solver).solve())
            r = results[-1]
            verdict = "verified" if r.success else f"NOT verified: {r.verified.reason}"
            STEPS(
                f"  {method:<13} {backend:<6} {solver:<9} {r.status:<34} "
                f"hinf {fmt(r.hinf)}  exact {fmt(r.hinf_exact)}  bound {fmt(r.dual_bound)}  "
                f"{r.solve_seconds:.3f} s  {verdict}"
            )
    return results


def figures(base: DesignProblem, best: dict[str, DesignResult], out: Path) -> None:
    """Fig. 5 (design i) and Fig. 6 (designs ii and iii), as the report draws them."""
    from workbench.report import figure_design

    labels = {"ii": "(ii) H-inf, |L| <= g", "iii": "(iii) proposed, omega_r = 0"}
    figure_design(
        base.pwy,
        base.qfilter,
        {"i": best["hinf"].learning_filter},
        out / "fig5.png",
        f"Fig. 5: H-infinity design (i), norm {best['hinf'].hinf:.4f} on the grid",
    )
    figure_design(
        base.pwy,
        base.qfilter,
        {"ii": best["hinf-bounded"].learning_filter, "iii": best["proposed"].learning_filter},
        out / "fig6.png",
        f"Fig. 6: bounded H-infinity (ii) and proposed (iii), |L| <= {base.settings.g:g} (dotted)",
        bound=base.settings.g,
        labels=labels,
    )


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
        results = []
        for v in values:
            results.append(design.solve(**{name: float(v)}))
            STEPS(
                f"  sweep {name} = {float(v):.4g} ({len(results)}/{values.size}, {backend}): "
                f"hinf {results[-1].hinf:.6f}, {results[-1].solve_seconds:.3f} s"
            )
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
        STEPS(
            f"sweep {name} ({values.size} values, {backend}): re-solve {1e3 * mean:.1f} ms "
            f"each vs rebuild and solve {1e3 * rebuild:.1f} ms"
        )
    return doc


def _sweep_figure(
    doc: dict,
    backends: list[str],
    series: list[tuple[str, str]],
    path: Path,
    xlabel: str,
    ylabel: str,
    title: str,
) -> None:
    """Values of a sweep against its parameter, one line per (series, backend)."""
    fig, ax = figstyle.plt.subplots(figsize=(6.4, 4.0))
    ys, labels = [], []
    for key, name in series:
        for backend in backends:
            ys.append(doc[backend][key])
            labels.append(f"{name} ({backend})")
    text = figstyle.plot_family(ax, np.asarray(doc["values"]), ys, labels, marker="o", markersize=3)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    ax.grid(True, alpha=0.3)
    figstyle.legend_outside(ax)
    figstyle.note(fig, text)
    figstyle.save(fig, path)


def plot_sweeps(g_doc: dict, w_doc: dict, backends: list[str], out: Path) -> None:
    _sweep_figure(
        g_doc,
        backends,
        [("hinf", "H-inf norm")],
        out / "sweep_g.png",
        "g, the bound on |L| (1)",
        "H-infinity norm of Q(1 - P_wy L) (1)",
        "Design (ii): the price of bounding |L|",
    )
    _sweep_figure(
        w_doc,
        backends,
        [("hinf", "H-inf norm"), ("convergence_at_omega_r", "|Q(1-PL)| at omega_r")],
        out / "sweep_omega_r.png",
        "omega_r (rad/sample)",
        "|Q(1 - P_wy L)|: maximum and at omega_r (1)",
        "Design (iii) for other omega_r",
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output folder")
    parser.add_argument(
        "--quick", action="store_true", help="200-point grid, 4-value sweeps (every solver)"
    )
    parser.add_argument(
        "--skip-slow", action="store_true", help=f"leave out the slow solvers {sorted(SLOW)}"
    )
    args = parser.parse_args(argv)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    grid = 200 if args.quick else 1000
    base = DesignProblem.paper(DesignSettings(grid=grid))
    STEPS(
        f"designs on a {grid}-point grid; solvers: cvxpy {installed_solvers('cvxpy')}, "
        f"casadi {installed_solvers('casadi')}"
    )
    results = solve_all(base, SLOW if args.skip_slow else set())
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
    STEPS("figures 5 and 6")

    n = 4 if args.quick else 20
    backends = ["cvxpy", "casadi"]
    g_doc = sweep(base, "g", np.linspace(5.0, 40.0, n), "hinf-bounded", backends)
    w_doc = sweep(base, "omega_r", np.linspace(0.0, 0.5, n), "proposed", backends)
    plot_sweeps(g_doc, w_doc, backends, out)
    STEPS("sweep figures")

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
