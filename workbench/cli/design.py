"""``workbench design``: design the learning filter L by (38) for the loop of a channel set."""

from __future__ import annotations

import argparse
from typing import Any

from ..api.designs import certified, check_solver, design
from ..core import defaults
from ._common import (
    add_channel_options,
    add_json_flag,
    channels_from_args,
    output_file,
    print_json,
)
from ._robust import add_robust_options, refuse_robust_options, run_robust

__all__ = ["register", "run", "add_design_options", "settings_from_args"]


def add_design_options(
    p: argparse.ArgumentParser, mimo: bool = False, baseline: bool = True, robust: bool = False
) -> None:
    """The options of problem (38) and its solve, shared by ``design`` and ``mimo``.

    ``mimo``: the 4x4 short name's defaults (g, a dense certification by default);
    ``baseline``: offer ``--no-baseline``; ``robust``: offer ``--method robust``.
    """
    from ..design import BACKENDS, METHODS

    g_default = defaults.MIMO_DESIGN_G if mimo else defaults.DESIGN_G
    p.add_argument(
        "--method",
        choices=METHODS + (("robust",) if robust else ()),
        default="proposed",
        help="design (i), (ii), (iii)"
        + (", or robust (see below)" if robust else "")
        + " (default proposed)",
    )
    p.add_argument(
        "--backend",
        choices=BACKENDS,
        default=defaults.DESIGN_BACKEND,
        help=f"cvxpy (SOCP; SDP for several channels) or casadi (NLP) "
        f"(default {defaults.DESIGN_BACKEND})",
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
        default=None,
        help=f"bound on |L| (the largest singular value of L for several channels) "
        f"(default {g_default:g}"
        + ("" if mimo else f" for one channel, {defaults.MIMO_DESIGN_G:g} for several")
        + ")",
    )
    for flag, kind, default, text in (
        ("--omega-r", float, defaults.DESIGN_OMEGA_R,
         "frequency of the convergence term, rad/sample in [0, pi]"),
        ("--taps", int, defaults.LEARNING_TAPS, "taps s of L (of each entry of L)"),
        ("--lag-taps", int, 0, "taps q^0, q^-1, ... of each entry of L (0: as (27))"),
        ("--grid", int, defaults.DESIGN_GRID, "grid frequencies in [0, pi]"),
        ("--q-order", int, defaults.QFILTER_ORDER, "order n of the one-way Butterworth Q-filter"),
        ("--cutoff-hz", float, defaults.QFILTER_CUTOFF_HZ, "Q-filter cutoff in Hz, below Nyquist"),
        ("--gamma-max", float, defaults.DESIGN_GAMMA_MAX,
         "upper bound on gamma for 'gamma < 1' of (38), in (0, 1]"),
    ):  # fmt: skip
        p.add_argument(flag, type=kind, default=default, help=f"{text} (default {default:g})")
    dense = defaults.CERTIFY_FREQUENCIES if mimo else None
    p.add_argument(
        "--frequencies",
        type=int,
        default=dense,
        metavar="F",
        help="certify the design on a dense grid of F frequencies by the working set "
        + (
            f"(default {dense})"
            if mimo
            else "(default: one channel solves on the grid; several by the working set on it)"
        ),
    )
    if baseline:
        p.add_argument(
            "--no-baseline", action="store_true", help="skip the decentralised design (m > 1)"
        )


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "design",
        help="design the learning filter L (H-infinity, bounded, proposed)",
        description="Solve the ILC design problem (38) on a frequency grid (a cvxpy SOCP, an "
        "SDP for several channels, or a CasADi NLP) and print the learning filter and its "
        "measures. Every result is verified from its taps (constraints of (38) and the "
        "distance of the objective from its certificate, within "
        f"{defaults.DESIGN_VERIFY_TOL:g}, whatever the solver's status). Exit code 1 when the "
        "result does not pass (the solver's status and the reason are printed).",
    )
    add_channel_options(p)
    p.add_argument("--order", type=int, default=defaults.ORDER, help="Bernstein order M")
    add_design_options(p, robust=True)
    _add_output_options(p)
    add_robust_options(p)
    p.set_defaults(func=run)


def _add_output_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--export",
        metavar="FILE",
        default=None,
        type=output_file(".json", ".mat"),
        help="write L, Q, the model and P_wy to FILE (.json or .mat, in a folder that exists): "
        "for a real-time target, and to check the design without the workbench",
    )
    add_json_flag(p)


def settings_from_args(args: argparse.Namespace, channels: int = 1) -> Any:
    """The design options (with ``--frequencies``), checked before any work."""
    from ..core.errors import check_int
    from ..design import DesignSettings

    check_int("order", args.order, 1, defaults.MAX_ORDER)  # before the design: its own refusal
    if args.frequencies is not None:
        check_int("frequencies", args.frequencies, 2)
    _check_solver(args, channels)
    g = args.g
    if g is None:
        g = defaults.DESIGN_G if channels == 1 else defaults.MIMO_DESIGN_G
    return DesignSettings(
        method=args.method,
        g=g,
        omega_r=args.omega_r,
        taps=args.taps,
        lag_taps=args.lag_taps,
        grid=args.grid,
        q_order=args.q_order,
        cutoff_hz=args.cutoff_hz,
        gamma_max=args.gamma_max,
        weight=getattr(args, "weight", defaults.DESIGN_WEIGHT),
    )


def _check_solver(args: argparse.Namespace, channels: int) -> None:
    """``--solver``, refused before the design (:func:`workbench.api.designs.check_solver`)."""
    check_solver(args.solver, args.backend, channels)


def pipeline(args: argparse.Namespace, settings: Any, loop: Any, baseline: bool) -> Any:
    """The certified design of ``design`` and ``mimo design``; an interrupt stays one."""
    return certified(settings, loop, args.backend, args.solver, args.frequencies, baseline)


def run(args: argparse.Namespace) -> int:
    inputs, outputs = channels_from_args(args)
    if args.method == "robust":
        return run_robust(args, settings_from_args, inputs, outputs)
    refuse_robust_options(args)
    outcome = design(
        inputs=inputs,
        outputs=outputs,
        order=args.order,
        backend=args.backend,
        solver=args.solver,
        frequencies=args.frequencies,
        baseline=not args.no_baseline,
        export=args.export,
        figures=getattr(args, "figures", None),
        settings=settings_from_args(args, len(inputs)),
    )
    result, made, doc = outcome.result, outcome.made, dict(outcome)
    if args.json:
        print_json(outcome.to_dict())
        return 0 if result.success else 1
    if made is not None:
        _print_certified(made, doc)
    else:
        _print_result(result)
    if args.export is not None and (made.certificate.l if made else result.l) is not None:
        print(f"  L, Q, the model and P_wy written to {args.export}")
    return 0 if result.success else 1


def _print_result(result: Any) -> None:
    print(f"design {result.method} with {result.backend}/{result.solver}: {result.status}")
    if not result.success:
        what = "infeasible" if result.infeasible else "not verified"
        print(f"{what}: the solver reports {result.status!r}; {result.verified.reason}")
        return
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
    print("  l = " + " ".join(f"{v:.6g}" for v in result.l))


def _print_certified(made: Any, doc: dict[str, Any]) -> None:
    r, c = made.result, made.certificate
    print(
        f"design {r.method} with {r.backend}/{r.solver}: {r.status}, {made.problem.m} "
        f"channel(s) ({', '.join(made.loop.inputs)} -> {', '.join(made.loop.outputs)}), "
        f"powers {r.powers[0]}..{r.powers[-1]}"
    )
    if not r.success:
        print(f"not verified: the solver reports {r.status!r}; {r.verified.reason}")
        return
    print(
        f"  largest singular value of Q(I - P L): {r.hinf:.6f} on the grid of {r.grid}, "
        f"{c.hinf:.6f} on the dense grid of {c.frequencies} (working set {c.working_set})"
    )
    exact = c.hinf_exact
    if exact is not None:
        print(f"  over all frequencies (exact) = {exact:.9f}")
    print(f"  largest singular value of L = {c.max_abs_L:.4f}; spectral radius ", end="")
    print(f"{c.spectral_radius:.6f}")
    bound = "n/a" if c.lower_bound is None else f"{c.lower_bound:.8f}"
    print(f"  objective {r.objective:.8f}, dual bound {bound}, {c.seconds:.2f} s")
    b = made.baseline
    if b is not None:
        print(
            "  decentralised (one design per channel): per channel "
            + ", ".join(f"{h:.4f}" for h in b.hinf_channels)
        )
        print(
            f"    on the coupled plant: largest singular value {b.hinf:.6f}, "
            f"spectral radius {b.spectral_radius:.6f}"
        )
    for name, file in doc.get("figures", {}).items():
        print(f"  figure {name}: {file}")
