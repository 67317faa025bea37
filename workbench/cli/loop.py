"""``workbench loop``: design the inner loop of Fig. 2 on the paper's model."""

from __future__ import annotations

import argparse

from ..api.models import loop
from ..core import defaults
from ._common import add_channel_options, add_json_flag, print_json

__all__ = ["register", "run"]

#: Frequency at which |P_wy| is reported: the Q-filter cutoff, Hz.
CUTOFF_HZ = defaults.QFILTER_CUTOFF_HZ


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "loop",
        help="design the inner loop (LQR, observer, feedforward)",
        description="LQR state feedback, state and disturbance observer and static "
        "feedforward on the design model of a channel set (Sections III-IV; the paper's "
        "channel by default, --inputs 1,2,3,4 --outputs 1,2,3,4 for the 4x4 loop).",
    )
    add_channel_options(p)
    p.add_argument(
        "--rs", type=float, default=defaults.RS, help=f"LQR weight R_s (default {defaults.RS:g})"
    )
    p.add_argument(
        "--qs-output",
        "--qs",
        dest="qs",
        type=float,
        default=defaults.QS_OUTPUT,
        help=f"LQR weight: Q_s = QS_OUTPUT C^T C (default {defaults.QS_OUTPUT:g})",
    )
    p.add_argument(
        "--qo-state",
        type=float,
        default=defaults.QO_STATE,
        help=f"observer weight of the states in Q_o (default {defaults.QO_STATE:g})",
    )
    p.add_argument(
        "--qo-disturbance",
        type=float,
        default=defaults.QO_DISTURBANCE,
        help=f"observer weight of the disturbance in Q_o (default {defaults.QO_DISTURBANCE:g})",
    )
    p.add_argument(
        "--ro",
        type=float,
        default=defaults.RO,
        help=f"observer weight R_o (default {defaults.RO:g})",
    )
    add_json_flag(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    result = loop(
        inputs=args.inputs,
        outputs=args.outputs,
        rs=args.rs,
        qs=args.qs,
        qo_state=args.qo_state,
        qo_disturbance=args.qo_disturbance,
        ro=args.ro,
    )
    built, doc = result.inner_loop, dict(result)
    mag = doc["Pwy_at_cutoff"]["magnitude"]
    if args.json:
        print_json(result.to_dict())
        return 0
    if built.siso:
        print(f"static feedforward N = {built.N[0, 0]:.4f} W/K")
    else:
        print(f"static feedforward N ({built.m} x {built.m}, W/K):")
        for row in built.N:
            print("  " + "  ".join(f"{v:9.4f}" for v in row))
    print(
        f"closed loop: {doc['closed_loop_states']} states, spectral radius "
        f"{doc['spectral_radius']:.6f} (< 1: condition (28) holds)"
    )
    what = "|P_wy|" if built.siso else "largest singular value of P_wy"
    print(f"{what} at {CUTOFF_HZ} Hz = {mag:.4f}")
    print(f"K_s ({doc['coordinates']}): " + " ".join(f"{k:.4f}" for k in built.Ks.ravel()))
    print("K_L: " + " ".join(f"{k:.4f}" for k in built.KL.ravel()))
    return 0
