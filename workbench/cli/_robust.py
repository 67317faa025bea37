"""``workbench design --method robust``: L for every rod of an uncertainty box, certified.

The options (``--uncertainty SPEC.toml``, ``--weight``, ``--held-out``,
``--robust-seed``, ``--margin-bound``, and where the held-out rods run: ``--workers``,
``--scheduler``, as ``workbench sweep``), the run (:func:`workbench.sweep.robust.robust_design`,
then :func:`workbench.sweep.robust.held_out_check` on the sweep engine's executors, with a
progress line on stderr) and its output: the design JSON with the ``robust`` block; exit
code 1 when the design is not verified, the worst-case search did not settle, or the
held-out check fails.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from typing import Any

from ..core import defaults
from ._common import print_json

__all__ = ["add_robust_options", "run_robust", "given", "refuse_robust_options"]

#: The options only the robust design takes (``--weight`` is any design's).
_ROBUST_ONLY = ("uncertainty", "held_out", "robust_seed", "margin_bound", "workers", "scheduler")


class _Int(int):
    """An option's default, told apart from the same value given (``type(x) is _Int``)."""


class _Float(float):
    """As :class:`_Int`, for a float option."""


def given(value: object) -> bool:
    """Whether an option's value was given on the command line (not its default)."""
    return type(value) not in (_Int, _Float)


def add_robust_options(p: argparse.ArgumentParser) -> None:
    """The robust design's options; ``--taps``/``--gamma-max`` default to its own values."""
    for action in p._actions:  # the same defaults, marked as such (see `given`)
        if action.dest == "taps" or (action.dest == "frequencies" and action.default is not None):
            action.default = _Int(action.default)
        elif action.dest == "gamma_max":
            action.default = _Float(action.default)
    g = p.add_argument_group(
        "robust design (--method robust: L for every rod of an uncertainty box)"
    )
    g.add_argument(
        "--uncertainty",
        default=None,
        metavar="SPEC",
        help="uncertainty spec (TOML in the format of the sweep specs: [study] rod and "
        "[random] truth_NAME draws; their ranges are the box, their draws the held-out rods; "
        "default: alpha, lambda, c_p, rho uniform within +-20 %%, 1000 held-out rods). With "
        f"--method robust, --taps defaults to {defaults.ROBUST_TAPS} ({defaults.ROBUST_MIMO_TAPS} "
        f"for several channels) and --gamma-max (a bound on the worst rod's margin) to "
        f"{defaults.ROBUST_GAMMA_MAX:g}",
    )
    g.add_argument(
        "--weight",
        type=float,
        default=defaults.DESIGN_WEIGHT,
        metavar="W",
        help="weight of the convergence term at omega_r in the cost gamma + W abs(Q(1 - P L))"
        "(omega_r) of design (iii) and of the robust design, where it is traded against the "
        f"worst rod's margin (default {defaults.DESIGN_WEIGHT:g})",
    )
    g.add_argument(
        "--held-out",
        type=int,
        default=None,
        metavar="N",
        help="check the first N held-out rods of the spec (default: all its draws)",
    )
    g.add_argument(
        "--robust-seed",
        type=int,
        default=_Int(defaults.ROBUST_SEED),
        metavar="S",
        help="seed of the scenario set's space-filling sample and search sample, independent "
        f"of the held-out draws' (default {defaults.ROBUST_SEED})",
    )
    g.add_argument(
        "--margin-bound",
        type=float,
        default=_Float(defaults.ROBUST_MARGIN_BOUND),
        metavar="B",
        help="largest margin max_w abs(Q(1 - P L)) (all frequencies) a held-out rod may have "
        f"(default {defaults.ROBUST_MARGIN_BOUND:g})",
    )
    g.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="local worker processes for the held-out rods, as workbench sweep's "
        "(default: 1 = this process; one BLAS thread each)",
    )
    g.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="address of an existing Dask scheduler for the held-out rods, e.g. "
        "tcp://HOST:8786 (instead of --workers)",
    )


def refuse_robust_options(args: argparse.Namespace) -> None:
    """Refuse an option of the robust design given with another method (one line, exit 2)."""
    from ..core.errors import OptionError

    for name in _ROBUST_ONLY:
        value = getattr(args, name, None)
        if value is not None and given(value):
            raise OptionError(name, "given only with --method robust", value)


def run_robust(
    args: argparse.Namespace, settings_from_args: Any, inputs: tuple[int, ...] = (1,),
    outputs: tuple[int, ...] = (2,),
) -> int:  # fmt: skip
    """Run the robust design for ``workbench design`` (and ``mimo design``) on the channel
    set ``inputs``, ``outputs``; return the exit code."""
    from ..core.errors import OptionError, check_int, check_range
    from ..sweep.robust import (
        DEFAULT_UNCERTAINTY,
        RobustSettings,
        held_out_check,
        load_uncertainty,
        parse_uncertainty,
        robust_design,
    )

    for flag in ("frequencies", "export", "figures", "lag_taps"):
        value = getattr(args, flag, None)
        # given: any value but a default (mimo design's dense grid) or lag taps of 0
        if value is not None and given(value) and (flag != "lag_taps" or value):
            raise OptionError(flag, "not given with --method robust", value)
    args.frequencies = None
    if not given(args.taps):
        args.taps = defaults.ROBUST_TAPS if len(inputs) == 1 else defaults.ROBUST_MIMO_TAPS
    if not given(args.gamma_max):
        args.gamma_max = defaults.ROBUST_GAMMA_MAX
    args.method = "proposed"
    try:
        settings = settings_from_args(args, len(inputs))
    finally:
        args.method = "robust"
    check_int("robust_seed", args.robust_seed, 0)  # named as the flags are
    check_range("margin_bound", args.margin_bound, 0.0, 1.0, low_open=True)
    if args.held_out is not None:
        check_int("held_out", args.held_out, 1)
    if args.scheduler is not None and args.workers is not None:
        raise OptionError("workers", "not given with --scheduler (the cluster has its own)",
                          args.workers)  # fmt: skip
    workers = 1 if args.workers is None else check_int("workers", args.workers, 1, 512)
    robust = RobustSettings(
        seed=args.robust_seed, margin_bound=args.margin_bound, held_out=args.held_out
    )
    if args.uncertainty is None:
        uncertainty = parse_uncertainty(DEFAULT_UNCERTAINTY, "default uncertainty")
    else:
        uncertainty = load_uncertainty(args.uncertainty)
    if uncertainty.seed == robust.seed:
        raise OptionError(
            "robust_seed", f"a seed other than the held-out draws' ({uncertainty.seed})",
            robust.seed,
        )  # fmt: skip
    say = None if args.json else (lambda line: print(f"  {line}", flush=True))
    if say is not None:
        channels = "" if len(inputs) == 1 else f" of {len(inputs)} channels"
        print(f"design robust{channels} with {args.backend}: {uncertainty.dim} uncertain "
              f"parameters ({', '.join(uncertainty.names)})", flush=True)  # fmt: skip
    made = robust_design(
        uncertainty, settings, robust, backend=args.backend, solver=args.solver,
        order=args.order, inputs=inputs, outputs=outputs, certify=False, progress=say,
    )  # fmt: skip
    if made.result.l is not None:  # the certificate, on the sweep engine's executors
        held = held_out_check(
            uncertainty, made.loop, made.problem, made.result.l, robust, workers=workers,
            scheduler=args.scheduler, progress=sys.stderr,
        )  # fmt: skip
        made = dataclasses.replace(made, held_out=held)
    doc = made.as_dict()
    if args.json:
        print_json(doc)
    else:
        _print(made)
    return 0 if made.success else 1


def _print(made: Any) -> None:
    import numpy as np

    r, b = made.result, made.robust_dict()
    print(f"  {r.status}: {b['scenarios']} scenario rods, {b['rounds']} rounds, "
          f"{'converged' if made.converged else 'NOT converged'}")  # fmt: skip
    print(
        f"  worst rod found: margin {made.worst_margin:.6f} on the grid at "
        + ", ".join(f"{k} = {v:g}" for k, v in b["worst_rod"].items())
    )
    nominal = b["nominal"]
    print(f"  nominal: H-infinity {nominal['hinf']:.6f}, |Q(1 - P L)| at omega_r "
          f"{nominal['convergence_at_omega_r']:.4f}; max |L| = {r.max_abs_L:.4f}")  # fmt: skip
    bound = "n/a" if r.dual_bound is None else f"{r.dual_bound:.8f}"
    print(f"  objective {r.objective:.8f}, certificate (lower bound) {bound}; "
          f"verified: {r.verified.passed} {r.verified.reason}")  # fmt: skip
    h = made.held_out
    if h is not None:
        verdict = "passed" if h.passed else "FAILED"
        print(f"  held-out rods (seed {h.seed}): {h.converge} of {h.draws} converge "
              f"monotonically, largest margin over all frequencies {h.max_margin:.6f} "
              f"(bound {h.bound:g}): {verdict}")  # fmt: skip
    print(f"  {made.seconds:.1f} s design" + ("" if h is None else f", {h.seconds:.1f} s check"))
    print("  l = " + " ".join(f"{v:.6g}" for v in np.ravel(r.l)))  # L_1 .. L_s row by row
