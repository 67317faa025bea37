"""``workbench design``: design the learning filter L by (38) for the paper's inner loop."""

from __future__ import annotations

import argparse
from pathlib import Path

from .. import defaults
from ..errors import OptionError
from ._common import add_json_flag, output_file, print_json

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:
    from ..design import BACKENDS, METHODS

    p = sub.add_parser(
        "design",
        help="design the learning filter L (H-infinity, bounded, proposed)",
        description="Solve the ILC design problem (38) on a frequency grid with a cvxpy SOCP "
        "or a CasADi NLP and print the learning filter and its measures. Every result is "
        "verified from its taps (constraints of (38) and the distance of the objective from "
        f"its certificate, within {defaults.DESIGN_VERIFY_TOL:g}, whatever the solver's status). "
        "Exit code 1 when the "
        "result does not pass (the solver's status and the reason are printed).",
    )
    p.add_argument(
        "--method",
        choices=METHODS,
        default="proposed",
        help="design (i), (ii), (iii) (default proposed)",
    )
    p.add_argument(
        "--backend",
        choices=BACKENDS,
        default=defaults.DESIGN_BACKEND,
        help=f"cvxpy (SOCP) or casadi (NLP) (default {defaults.DESIGN_BACKEND})",
    )
    p.add_argument(
        "--solver",
        default=None,
        help=f"solver of the backend (default {defaults.DESIGN_CVXPY_SOLVER} for cvxpy, "
        f"{defaults.DESIGN_CASADI_SOLVER} for casadi)",
    )
    p.add_argument(
        "--g",
        type=float,
        default=defaults.DESIGN_G,
        help=f"bound on |L| (default {defaults.DESIGN_G:g})",
    )
    p.add_argument(
        "--omega-r",
        type=float,
        default=defaults.DESIGN_OMEGA_R,
        help="frequency of the convergence term, rad/sample in [0, pi] "
        f"(default {defaults.DESIGN_OMEGA_R:g})",
    )
    p.add_argument(
        "--taps",
        type=int,
        default=defaults.LEARNING_TAPS,
        help=f"taps s of L (default {defaults.LEARNING_TAPS})",
    )
    p.add_argument(
        "--grid",
        type=int,
        default=defaults.DESIGN_GRID,
        help=f"grid frequencies in [0, pi] (default {defaults.DESIGN_GRID})",
    )
    p.add_argument(
        "--q-order",
        type=int,
        default=defaults.QFILTER_ORDER,
        help=f"order n of the one-way Butterworth Q-filter (default {defaults.QFILTER_ORDER})",
    )
    p.add_argument(
        "--cutoff-hz",
        type=float,
        default=defaults.QFILTER_CUTOFF_HZ,
        help=f"Q-filter cutoff in Hz, below Nyquist (default {defaults.QFILTER_CUTOFF_HZ:g})",
    )
    p.add_argument(
        "--gamma-max",
        type=float,
        default=defaults.DESIGN_GAMMA_MAX,
        help="upper bound on gamma for 'gamma < 1' of (38), in (0, 1] "
        f"(default {defaults.DESIGN_GAMMA_MAX:g})",
    )
    p.add_argument(
        "--export",
        metavar="FILE",
        default=None,
        type=output_file(".json", ".mat"),
        help="write L and Q for a real-time target to FILE (.json or .mat, in a folder that "
        "exists)",
    )
    add_json_flag(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..design import DesignProblem, DesignSettings, solve
    from ..design.export import save_json, save_mat

    settings = DesignSettings(
        method=args.method,
        g=args.g,
        omega_r=args.omega_r,
        taps=args.taps,
        grid=args.grid,
        q_order=args.q_order,
        cutoff_hz=args.cutoff_hz,
        gamma_max=args.gamma_max,
    )
    path = None if args.export is None else Path(args.export)  # checked by its type
    problem = DesignProblem.paper(settings)
    result = solve(problem, backend=args.backend, solver=args.solver)
    if path is not None and result.success:
        try:
            if path.suffix.lower() == ".json":
                save_json(path, result.learning_filter, problem.qfilter, result.as_dict())
            else:
                save_mat(path, result.learning_filter, problem.qfilter)
        except OSError as exc:
            raise OptionError("export", "a writable .json or .mat file", str(path)) from exc
    if args.json:
        print_json(result.as_dict())
        return 0 if result.success else 1
    print(f"design {result.method} with {result.backend}/{result.solver}: {result.status}")
    if not result.success:
        what = "infeasible" if result.infeasible else "not verified"
        print(f"{what}: the solver reports {result.status!r}; {result.verified.reason}")
        return 1
    print(f"  H-infinity max |Q(1 - P_wy L)| on the grid = {result.hinf:.6f}")
    if result.hinf_exact is not None:
        print(f"  H-infinity over all frequencies (exact) = {result.hinf_exact:.9f}")
    print(f"  max |L| = {result.max_abs_L:.4f}")
    print(f"  |Q(1 - P_wy L)| at omega_r = {result.omega_r:g}: {result.convergence_at_omega_r:.3e}")
    bound = "n/a" if result.dual_bound is None else f"{result.dual_bound:.8f}"
    print(f"  objective = {result.objective:.8f}, certificate (lower bound) = {bound}")
    ver = result.verified
    print(
        f"  verified from the taps: largest violation {ver.violation:.2e}, objective - "
        f"certificate {ver.gap:.2e} (tolerance {ver.tolerance:g})"
    )
    print(f"  {result.iterations} iterations, {result.solve_seconds:.3f} s")
    print("  l = " + " ".join(f"{v:.6g}" for v in result.l))  # type: ignore[union-attr]
    if args.export is not None:
        print(f"  L and Q written to {args.export}")
    return 0
