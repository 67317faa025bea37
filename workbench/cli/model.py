"""``workbench model``: build the MIDR model of a rod and analyse it (Section III)."""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from ..api.models import MAX_FREQ, export_mat, model
from ..core import defaults
from ..model.rod import PARAMETERS
from ._common import (
    add_channel_options,
    add_json_flag,
    output_file,
    print_json,
)

__all__ = ["register", "run", "export_mat", "MAX_FREQ"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "model",
        help="build the MIDR model and analyse it",
        description="Build the MIDR(M) model of the rod, its minimal realisation and its "
        "ZOH discretization, as in Section III of the paper.",
    )
    p.add_argument(
        "--rod",
        default=defaults.ROD_FILE,
        metavar="FILE",
        help="rod definition (TOML with units), a path or a name in models/ "
        f"(default {defaults.ROD_FILE})",
    )
    p.add_argument(
        "--order",
        type=int,
        default=defaults.ORDER,
        metavar="M",
        help=f"Bernstein order M >= 1 (default {defaults.ORDER})",
    )
    p.add_argument(
        "--segments",
        type=int,
        default=None,
        metavar="S",
        help=f"number of segments >= 1 (default: the rod file's, {defaults.SEGMENTS} in the "
        "paper's)",
    )
    add_channel_options(p, aliases=True)
    p.add_argument(
        "--param",
        action="append",
        metavar="NAME=VALUE",
        help="physical parameter in SI units: " + ", ".join(PARAMETERS),
    )
    p.add_argument(
        "--ts",
        type=float,
        default=defaults.SAMPLE_TIME,
        metavar="SECONDS",
        help=f"sample time of the discrete model, s (default {defaults.SAMPLE_TIME:g})",
    )
    p.add_argument(
        "--freq",
        default=None,
        metavar="W1,W2,...",
        help="angular frequencies (rad/s) for the frequency response",
    )
    p.add_argument(
        "--mat",
        default=None,
        metavar="FILE.mat",
        type=output_file(".mat"),
        help="also write the full, minimal and discrete models to this MATLAB file (a new "
        "file, or one replaced whole; in a folder that exists)",
    )
    add_json_flag(p)
    p.set_defaults(func=run)


def format_value(values, limit: int = 12) -> str:
    """Complex values as ``a`` or ``a±bj`` (conjugates once), at most ``limit`` of them."""
    shown = [v for v in np.asarray(values, dtype=complex) if v.imag >= -1e-12 * max(1, abs(v))]
    text = [f"{v.real:.5g}" + (f"±{v.imag:.4g}j" if abs(v.imag) > 1e-12 else "") for v in shown]
    more = f", ... ({len(text) - limit} more; --json lists all)" if len(text) > limit else ""
    return (", ".join(text[:limit]) or "none") + more


def run(args: argparse.Namespace) -> int:
    result = model(
        rod=args.rod,
        order=args.order,
        segments=args.segments,
        inputs=args.inputs,
        outputs=args.outputs,
        params=args.param,
        ts=args.ts,
        freq=args.freq,
        mat=args.mat,
    )
    dm, rod, doc = result.design_model, result.rod, dict(result)
    if args.json:
        print_json(result.to_dict())
        return 0
    one = dm.channels == 1
    print(
        f"MIDR(M={dm.model.order}) of rod '{rod.name}', {rod.segments} segments: "
        f"{doc['states']} states, built in {dm.build_seconds * 1e3:.1f} ms"
    )
    channels = ", ".join(
        f"{u} -> {y}" for u, y in zip(dm.input_names, dm.output_names, strict=True)
    )
    print(f"minimal realisation for {channels}: {doc['minimal_states']} states")
    for c in dm.minimal.cancelled:
        print(
            f"  cancelled pole {c.pole.real:+.6g} 1/s with zero {c.zero.real:+.6g} 1/s ({c.reason})"
        )
    kind = "zeros" if one else "transmission zeros"
    print("poles (1/s): " + format_value(dm.poles))
    print(f"{kind} (1/s): " + format_value(dm.zeros))
    print("RHP zeros (1/s): " + format_value(dm.rhp_zeros))
    if one:
        print(f"DC gain: {dm.dc_gain:.6g} K/W")
    else:
        print("DC gain (K/W):")
        for row in np.atleast_2d(dm.dc_gain):
            print("  " + "  ".join(f"{v:10.6g}" for v in row))
    d: Any = doc["discrete"]
    print(
        f"ZOH, T_s = {d['ts']:g} s: {d['states']} states, relative degree "
        f"{d['relative_degree']}, {kind} outside the unit circle: "
        + format_value(dm.discrete_zeros[np.abs(dm.discrete_zeros) > 1])
    )
    for entry in doc.get("frequency_response", []):  # type: ignore[attr-defined]
        m, e = np.asarray(entry["model"]), np.asarray(entry["exact"])
        err = float(np.abs(m - e).max() / np.abs(e).max()) if np.abs(e).max() > 0 else float("nan")
        print(
            f"omega = {entry['omega']:g} rad/s: model {np.abs(m).max():.6g} K/W, exact "
            f"{np.abs(e).max():.6g} K/W{'' if one else ' (largest entry)'}, "
            f"relative error {err:.2e}"
        )
    if args.mat is not None:
        print(
            f"MATLAB file {doc['mat_file']}: full_*, min_* and disc_* (A, B, C, D and the "
            f"signal names), Ts = {dm.sample_time:g} s"
        )
    return 0
