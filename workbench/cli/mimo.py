"""``workbench mimo``: the 4x4 problem: model, design (SDP or NLP) and trials of all segments."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from .. import defaults
from ..errors import OptionError
from ._common import add_json_flag, add_plant_options, print_json

__all__ = ["register", "run_model", "run_design", "run_simulate"]


def _add_model_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--order", type=int, default=defaults.ORDER, help="Bernstein order M")


def _add_design_options(p: argparse.ArgumentParser) -> None:
    from ..design import METHODS

    p.add_argument("--method", choices=METHODS, default="proposed", help="design (i), (ii), (iii)")
    p.add_argument(
        "--backend",
        choices=("cvxpy", "casadi"),
        default=defaults.DESIGN_BACKEND,
        help="cvxpy (SDP, Clarabel or SCS) or casadi (NLP, IPOPT)",
    )
    p.add_argument("--solver", default=None, help="CLARABEL or SCS (cvxpy), ipopt (casadi)")
    p.add_argument(
        "--g",
        type=float,
        default=defaults.MIMO_DESIGN_G,
        help=f"bound on the largest singular value of L (default {defaults.MIMO_DESIGN_G:g})",
    )
    p.add_argument(
        "--omega-r",
        type=float,
        default=defaults.DESIGN_OMEGA_R,
        help="frequency of the convergence term, rad/sample in [0, pi]",
    )
    p.add_argument(
        "--taps",
        type=int,
        default=defaults.LEARNING_TAPS,
        help="forward taps q^1..q^s of every entry of L (default 10)",
    )
    p.add_argument(
        "--lag-taps",
        type=int,
        default=0,
        help="taps q^0, q^-1, ... of every entry of L (default 0, as (27))",
    )
    p.add_argument(
        "--grid",
        type=int,
        default=defaults.DESIGN_GRID,
        help="design grid frequencies in [0, pi] (default 1000)",
    )
    p.add_argument(
        "--frequencies",
        type=int,
        default=defaults.CERTIFY_FREQUENCIES,
        help="dense certification grid (working set; default 100000)",
    )
    p.add_argument("--q-order", type=int, default=defaults.QFILTER_ORDER)
    p.add_argument("--cutoff-hz", type=float, default=defaults.QFILTER_CUTOFF_HZ)
    p.add_argument("--gamma-max", type=float, default=defaults.DESIGN_GAMMA_MAX)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "mimo",
        help="MIMO ILC of all four segments: model, design (SDP/NLP), trials",
        description="The 4-input 4-output problem: every heater in, every midpoint out.",
    )
    msub = p.add_subparsers(dest="mimo_command", metavar="STEP")
    msub.required = True
    m = msub.add_parser("model", help="4x4 MIDR(M) model: states, transmission zeros, ZOH")
    m.add_argument(
        "--orders", default=None, help="a range of M for a table (e.g. 1-12); default: --order only"
    )
    _add_model_options(m)
    add_json_flag(m)
    m.set_defaults(func=run_model)
    d = msub.add_parser(
        "design",
        help="design the 4x4 L by (38) with the largest singular value",
        description="Model -> 4x4 inner loop -> L certified on a dense grid by a working set "
        "-> the decentralised baseline on the coupled plant. Exit 1 when the solver fails.",
    )
    _add_model_options(d)
    _add_design_options(d)
    d.add_argument("--no-baseline", action="store_true", help="skip the decentralised design")
    d.add_argument(
        "--figures",
        metavar="DIR",
        default=None,
        help="write the coupled and per-channel figures into DIR",
    )
    add_json_flag(d)
    d.set_defaults(func=run_design)
    s = msub.add_parser(
        "simulate",
        help="MIMO ILC trials on pde or midr:M, saved in a run folder",
        description="Design as 'mimo design', then K trials of all four channels with noise "
        "on every sensor, ambient drift and limits on every heater.",
    )
    _add_model_options(s)
    _add_design_options(s)
    add_plant_options(s)
    s.add_argument("--trials", type=int, default=defaults.TRIALS)
    s.add_argument(
        "--reference",
        metavar="CSV",
        default=None,
        help="references: 4 columns (K), or time (s) and 4 columns",
    )
    s.add_argument(
        "--u-min",
        type=float,
        default=defaults.MIMO_HEAT_FLOW_MIN,
        help=f"lower heat-flow limit of every heater, W (default {defaults.MIMO_HEAT_FLOW_MIN:g})",
    )
    s.add_argument(
        "--u-max",
        type=float,
        default=defaults.MIMO_HEAT_FLOW_MAX,
        help=f"upper heat-flow limit of every heater, W (default {defaults.MIMO_HEAT_FLOW_MAX:g})",
    )
    s.add_argument("--noise", type=float, default=defaults.NOISE_STD, help="sensor noise, K")
    s.add_argument(
        "--ambient-rise",
        type=float,
        default=defaults.AMBIENT_RISE,
        help="ambient drift over the run, K",
    )
    s.add_argument(
        "--disturbance-heat-flow",
        type=float,
        default=0.0,
        help="extra heat flow at segment 3 from trial 5, W (default 0)",
    )
    s.add_argument("--out", default=None, help="run folder (default: new folder in ./runs)")
    add_json_flag(s)
    s.set_defaults(func=run_simulate)


def _settings(args: argparse.Namespace):  # noqa: ANN202
    from ..mimo import MimoDesignSettings

    return MimoDesignSettings(
        method=args.method,
        g=args.g,
        omega_r=args.omega_r,
        taps=args.taps,
        lag_taps=args.lag_taps,
        grid=args.grid,
        q_order=args.q_order,
        cutoff_hz=args.cutoff_hz,
        gamma_max=args.gamma_max,
    )


def _orders(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    try:
        a, b = int(lo), int(hi or lo)
    except ValueError:
        raise OptionError("orders", "a range like 1-12", text) from None
    if not 1 <= a <= b <= defaults.MAX_ORDER:
        raise OptionError("orders", f"a range within 1-{defaults.MAX_ORDER}", text)
    return list(range(a, b + 1))


def run_model(args: argparse.Namespace) -> int:
    from ..mimo import mimo_model

    orders = [args.order] if args.orders is None else _orders(args.orders)
    rows = [mimo_model(order=M).summary() for M in orders]
    if args.json:
        print_json(rows if args.orders else rows[0])
        return 0
    print(" M  full  minimal  zeros  RHP zeros (1/s)")
    for r in rows:
        rhp = ", ".join(f"{z.real:.4g}" for z in r["rhp_zeros"]) or "none"
        print(
            f"{r['order']:2d}  {r['full_states']:4d}  {r['minimal_states']:7d}  "
            f"{len(r['zeros']):5d}  {rhp}"
        )
    if args.orders is None:
        print("transmission zeros: " + ", ".join(f"{z.real:.4g}" for z in rows[0]["zeros"]))
    return 0


def _write_figures(design, folder: Path) -> dict[str, str]:  # noqa: ANN001
    import numpy as np

    from ..mimo import report

    omega = np.linspace(0, np.pi, 4000)
    ts = design.problem.sample_time
    curves = design.curves(omega)
    files = {"sigma": str(report.figure_sigma(omega, curves, folder / "mimo_sigma.png", ts))}
    E = {name: design.problem.error_map(t, omega) for name, t in design.taps().items()}
    files["channels"] = str(report.figure_channels(omega, E, folder / "mimo_channels.png", ts))
    return files


def run_design(args: argparse.Namespace) -> int:
    from ..mimo import design_mimo

    settings = _settings(args)
    if args.frequencies < 2:
        raise OptionError("frequencies", "an integer >= 2", args.frequencies)
    design = design_mimo(
        settings,
        order=args.order,
        backend=args.backend,
        solver=args.solver,
        frequencies=args.frequencies,
        baseline=not args.no_baseline,
    )
    out: dict[str, Any] = design.as_dict()
    if args.figures is not None:
        out["figures"] = _write_figures(design, Path(args.figures))
    ver = design.result.verification
    passed = ver is not None and ver.passed
    if args.json:
        print_json(out)
        return 0 if passed else 1
    r, c = design.result, design.certificate
    if not passed:
        reason = "not verified" if ver is None else ver.reason
        print(f"MIMO design {r.method} with {r.backend}/{r.solver}: {r.status}")
        print(f"not verified: the solver reports {r.status!r}; {reason}")
        return 1
    print(
        f"MIMO design {r.method} with {r.backend}/{r.solver}: {r.status}, "
        f"{design.problem.m} channels, powers {r.powers[0]}..{r.powers[-1]}"
    )
    print(
        f"  largest singular value of Q(I - P L): {r.hinf:.6f} on the grid of {r.grid}, "
        f"{c.hinf:.6f} on the dense grid of {c.frequencies} (working set {c.working_set})"
    )
    print(
        f"  largest singular value of L = {c.max_abs_L:.4f}; "
        f"spectral radius {c.spectral_radius:.6f}"
    )
    bound = "n/a" if c.lower_bound is None else f"{c.lower_bound:.8f}"
    print(f"  objective {r.objective:.8f}, dual bound {bound}, {c.seconds:.2f} s")
    if design.baseline is not None:
        b = design.baseline
        print(
            "  decentralised (one SISO design per channel): per channel "
            + ", ".join(f"{h:.4f}" for h in b.hinf_channels)
        )
        print(
            f"    on the coupled plant: largest singular value {b.hinf:.6f}, "
            f"spectral radius {b.spectral_radius:.6f}"
        )
    for name, path in out.get("figures", {}).items():
        print(f"  figure {name}: {path}")
    return 0


def run_simulate(args: argparse.Namespace) -> int:
    import numpy as np

    from ..disturbances import DisturbanceSettings
    from ..mimo import (
        MimoTrialSettings,
        default_mimo_reference,
        design_mimo,
        load_mimo_reference,
        report,
        run_mimo_trials,
    )
    from ..mimo.trials import rod_profiles
    from ..plants import make_plant

    kind = args.plant.partition(":")[0].strip().lower()
    if kind not in ("pde", "midr", "fmu"):
        raise OptionError(
            "plant",
            "pde, midr:M or fmu:PATH (a plant with all four inputs and outputs)",
            args.plant,
        )
    settings = _settings(args)
    trial_settings = MimoTrialSettings(trials=args.trials, u_min=args.u_min, u_max=args.u_max)
    dist = DisturbanceSettings(
        heat_flow=args.disturbance_heat_flow,
        noise_std=args.noise,
        ambient_rise=args.ambient_rise,
        seed=args.seed,
    )
    reference = (
        default_mimo_reference() if args.reference is None else load_mimo_reference(args.reference)
    )
    make_plant(args.plant).stop()  # a bad plant is refused before the design
    design = design_mimo(
        settings,
        order=args.order,
        backend=args.backend,
        solver=args.solver,
        frequencies=args.frequencies,
    )
    if args.out is None:
        from ..runstore import new_run_dir

        args.out = new_run_dir(defaults.RUNS_DIR, "mimo")

    def tick(trial, total) -> None:  # noqa: ANN001
        if not args.json:
            rms = ", ".join(f"{v:.4f}" for v in trial.metrics["rms"])
            sys.stderr.write(f"trial {trial.k}/{total}: RMS per channel {rms} K\n")

    run = run_mimo_trials(
        make_plant(args.plant),
        design.loop,
        design.problem.qfilter,
        design.learning_filter,
        reference,
        dist,
        trial_settings,
        out=args.out,
        config={"command": "mimo simulate", "design": settings.method, "backend": args.backend},
        designs={"mimo": design.as_dict()},
        progress=tick,
    )
    folder = Path(run.run_dir or args.out) / "figures"
    files = _write_figures(design, folder)
    rms = run.metric("rms")
    files["rms"] = str(report.figure_rms(rms, folder / "mimo_rms.png", trial_settings.threshold))
    last = run.trials[-1]
    p = reference.samples
    instants = [float(t) for t in (p * 0.2, p * 0.35, p * 0.7, p * 0.85)]
    z, prof = rod_profiles(
        design.loop.model.rod, last, instants, design.loop.model.input_segments, dist.segment
    )
    rod = design.loop.model.rod
    sensors = (np.array(design.loop.model.output_segments) - 0.5) * rod.segment_length
    idx = [int(round(t)) for t in instants]
    files["profile"] = str(
        report.figure_profiles(
            z, prof, instants, sensors, reference.values[idx], folder / "mimo_profile.png"
        )
    )
    summary = {
        "run_dir": str(run.run_dir),
        **run.summary(),
        "figures": files,
        "design": design.as_dict(),
    }
    if args.json:
        print_json(summary)
        return 0
    print(f"run folder: {run.run_dir}")
    print("trial  " + "  ".join(f"RMS_{j + 1} (K)" for j in range(rms.shape[1])))
    for k, row in enumerate(rms, start=1):
        print(f"{k:5d}  " + "  ".join(f"{v:10.4f}" for v in row))
    ratio = rms[-1] / rms[0]
    print("RMS(last)/RMS(first) per channel: " + ", ".join(f"{v:.3f}" for v in ratio))
    for name, path in files.items():
        print(f"  figure {name}: {path}")
    return 0
