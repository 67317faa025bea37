"""``workbench model``: build the MIDR model of a rod and analyse it (Section III)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import defaults
from ..errors import OptionError
from ..rod import PARAMETERS, Rod, load_rod
from ._common import (
    add_json_flag,
    check_output_file,
    output_file,
    parse_assignments,
    parse_float_list,
    print_json,
)

if TYPE_CHECKING:  # pragma: no cover
    from ..analysis import DesignModel

__all__ = ["register", "run", "report"]

#: Highest angular frequency of --freq, rad/s: beyond it the exact response underflows to 0.
MAX_FREQ = 1e4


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
    p.add_argument(
        "--input-segment",
        type=int,
        default=defaults.INPUT_SEGMENT,
        metavar="I",
        help=f"heated segment of the control input, from 1 (default {defaults.INPUT_SEGMENT})",
    )
    p.add_argument(
        "--output-segment",
        type=int,
        default=None,
        metavar="J",
        help=f"segment whose midpoint is measured, from 1 (default {defaults.OUTPUT_SEGMENT}, "
        "or the last one on a shorter rod)",
    )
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


def export_mat(dm: DesignModel, path: str) -> Path:
    """Write the full (13), minimal and discrete (14) models to a MATLAB ``.mat`` file.

    Variables ``full_A, full_B, full_C`` (all inputs and outputs), ``min_A, min_B,
    min_C`` and ``disc_A, disc_B, disc_C`` (all inputs, the measured output),
    the signal names, ``Ts`` (s) and a ``units`` note. Temperatures in K relative
    to the initial ambient temperature, heat flows in W, time in s.

    The file is written whole under a temporary name in its folder and renamed over
    ``path`` (:mod:`workbench.fsio`: a reader never sees half of it, a link at
    ``path`` is replaced, not followed); the name is used as given, never with a
    suffix added. Returns the file written.
    """
    import io

    from scipy.io import savemat

    from ..fsio import replace_file

    target = check_output_file(path, (".mat",), "mat")  # also for a caller of the API

    doc: dict[str, object] = {"Ts": dm.sample_time}
    stages = (("full", dm.full_lti), ("min", dm.continuous_lti), ("disc", dm.discrete_lti))
    for tag, sys in stages:
        doc[f"{tag}_A"], doc[f"{tag}_B"] = np.asarray(sys.A), np.asarray(sys.B)
        doc[f"{tag}_C"], doc[f"{tag}_D"] = np.asarray(sys.C), np.asarray(sys.D)
        doc[f"{tag}_inputs"] = np.array(sys.input_labels, dtype=object)
        doc[f"{tag}_outputs"] = np.array(sys.output_labels, dtype=object)
        doc[f"{tag}_states"] = np.array(sys.state_labels, dtype=object)
    doc["units"] = "states and outputs K (relative to initial ambient), Qdot W, theta_a K, t s"
    buffer = io.BytesIO()
    savemat(buffer, doc, do_compression=True, appendmat=False)  # type: ignore[arg-type]  # file-like: documented
    try:
        replace_file(target, buffer.getvalue(), sync=True)
    except OSError as exc:
        raise OptionError(
            "mat", f"a file that can be written ({exc.strerror or exc})", path
        ) from None
    return target


def report(dm: DesignModel, omegas: list[float] | None = None) -> dict[str, object]:
    """The analysis of a design model as the JSON document of ``workbench model``."""
    from .. import exact

    disc = dm.siso_discrete_lti
    out: dict[str, object] = {
        "order": dm.model.order,
        "segments": dm.model.segments,
        "states": dm.full_lti.nstates,
        "minimal_states": dm.continuous_lti.nstates,
        "poles": dm.poles,
        "zeros": dm.zeros,
        "rhp_zeros": dm.rhp_zeros,
        "cancelled": [c.pole for c in dm.minimal.cancelled],
        "cancelled_pairs": [
            {"pole": c.pole, "zero": c.zero, "reason": c.reason} for c in dm.minimal.cancelled
        ],
        "dc_gain": dm.dc_gain,
        "discrete": {
            "ts": dm.sample_time,
            "states": disc.nstates,
            "zeros": dm.discrete_zeros,
            "relative_degree": dm.discrete_relative_degree,
        },
        "units": {
            "poles": "1/s",
            "zeros": "1/s",
            "dc_gain": "K/W",
            "ts": "s",
            "frequency_response": "K/W at omega in rad/s",
        },
    }
    if omegas is not None:
        w = np.asarray(omegas, dtype=float)
        model = dm.full_response(w)
        z_out = dm.rod.midpoints[dm.output_segment - 1]
        ref = exact.transfer(dm.rod, 1j * w, dm.input_segment, z_out)
        out["frequency_response"] = [
            {"omega": float(wi), "model": complex(mi), "exact": complex(ei)}
            for wi, mi, ei in zip(w, model, ref, strict=True)
        ]
    return out


def _rod_from_args(args: argparse.Namespace) -> Rod:
    rod = load_rod(args.rod)
    params = parse_assignments("param", args.param)
    for name in params:
        if name not in PARAMETERS:
            raise OptionError(
                "param", "a NAME=VALUE with NAME one of " + ", ".join(PARAMETERS), name
            )
    changes: dict[str, object] = {}
    if args.segments is not None:
        changes["segments"] = args.segments
    try:
        return rod.with_params(params, **changes)
    except OptionError as exc:
        if exc.option in PARAMETERS:
            raise OptionError(f"param {exc.option}", exc.allowed, exc.value) from None
        raise


def _fmt(values, limit: int = 12) -> str:
    """Complex values as ``a`` or ``a±bj`` (conjugates once), at most ``limit`` of them."""
    shown = [v for v in np.asarray(values, dtype=complex) if v.imag >= -1e-12 * max(1, abs(v))]
    text = [f"{v.real:.5g}" + (f"±{v.imag:.4g}j" if abs(v.imag) > 1e-12 else "") for v in shown]
    more = f", ... ({len(text) - limit} more; --json lists all)" if len(text) > limit else ""
    return (", ".join(text[:limit]) or "none") + more


def run(args: argparse.Namespace) -> int:
    omegas = parse_float_list("freq", args.freq) if args.freq is not None else None
    if omegas is not None and max(omegas) > MAX_FREQ:  # the exact solution overflows beyond
        raise OptionError("freq", f"angular frequencies from 0 to {MAX_FREQ:g} rad/s", args.freq)
    rod = _rod_from_args(args)
    output_segment = args.output_segment
    if output_segment is None:
        output_segment = min(defaults.OUTPUT_SEGMENT, rod.segments)
    from ..analysis import design_model

    dm = design_model(rod, args.order, args.input_segment, output_segment, args.ts)
    doc = report(dm, omegas)
    if args.mat is not None:
        doc["mat_file"] = str(export_mat(dm, args.mat))
    if args.json:
        print_json(doc)
        return 0
    print(
        f"MIDR(M={dm.model.order}) of rod '{rod.name}', {rod.segments} segments: "
        f"{doc['states']} states, built in {dm.build_seconds * 1e3:.1f} ms"
    )
    print(
        f"minimal realisation for Qdot_{dm.input_segment} -> theta_mid_{dm.output_segment}: "
        f"{doc['minimal_states']} states"
    )
    for c in dm.minimal.cancelled:
        print(
            f"  cancelled pole {c.pole.real:+.6g} 1/s with zero {c.zero.real:+.6g} 1/s ({c.reason})"
        )
    print("poles (1/s): " + _fmt(dm.poles))
    print("zeros (1/s): " + _fmt(dm.zeros))
    print("RHP zeros (1/s): " + _fmt(dm.rhp_zeros))
    print(f"DC gain: {dm.dc_gain:.6g} K/W")
    d: Any = doc["discrete"]
    print(
        f"ZOH, T_s = {d['ts']:g} s: {d['states']} states, relative degree "
        f"{d['relative_degree']}, zeros outside the unit circle: "
        + _fmt(dm.discrete_zeros[np.abs(dm.discrete_zeros) > 1])
    )
    for entry in doc.get("frequency_response", []):  # type: ignore[attr-defined]
        m, e = entry["model"], entry["exact"]
        err = abs(m - e) / abs(e) if abs(e) > 0 else float("nan")
        print(
            f"omega = {entry['omega']:g} rad/s: model {abs(m):.6g} K/W, exact {abs(e):.6g} "
            f"K/W, relative error {err:.2e}"
        )
    if args.mat is not None:
        print(
            f"MATLAB file {doc['mat_file']}: full_*, min_* and disc_* (A, B, C, D and the "
            f"signal names), Ts = {dm.sample_time:g} s"
        )
    return 0
