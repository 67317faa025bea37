"""The robust design against designs (ii) and (iii) on the robustness study's rods (issue 22).

The same 1000 rods as ``studies/robustness.toml`` (alpha, lambda, c_p, rho uniform within
+-20 %, seed 20261215, drawn by the sweep engine's sampler), held out from the robust
design (its scenario set has its own seed). For each of the three designs:

* the margin ``sup_w |Q (1 - P L)|`` over all frequencies on every rod
  (:func:`workbench.sweep.robust.held_out_check`); below 1 the ILC converges
  monotonically there (29);
* on the first ``--trials-rods`` rods (50 by default), 10 trials on the ``pde`` plant of
  the rod with the Section V protocol of the study (its disturbances, 0.1 K noise):
  the RMS error per trial and the first trial below 0.1 K.

::

    python studies/robustness_robust.py --out studies/out/robustness_robust [--rods 1000]
        [--trials-rods 50] [--workers 2]

The held-out rods are tasks of the sweep engine (``--workers`` local processes).
Writes ``summary.json``, ``margin_histogram.png`` and ``rms_envelope.png`` (in the
workbench's figure style, :mod:`workbench.core.figstyle`, the sweep's histogram and
envelope; through :mod:`workbench.core.fsio`) and prints the summary; progress on stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from workbench.control.innerloop import InnerLoop
from workbench.core import defaults, fsio
from workbench.design import DesignProblem, DesignSettings, solve
from workbench.sweep.robust import (
    DEFAULT_UNCERTAINTY,
    RobustSettings,
    held_out_check,
    parse_uncertainty,
    robust_design,
)
from workbench.sweep.robustcompare import NAMES, comparison_figures, rod_trials, trial_summary


def trials(loop, qfilter, learning, rod, k: int = 10) -> np.ndarray:
    """RMS error (K) of ``k`` trials on the pde plant of ``rod`` (the study's protocol)."""
    from workbench.runner.trials import TrialSettings
    from workbench.signals.disturbances import DisturbanceSettings
    from workbench.signals.reference import default_reference

    ts = defaults.SAMPLE_TIME
    return rod_trials(
        loop, qfilter, learning, rod, default_reference(defaults.TRIAL_SAMPLES, ts),
        DisturbanceSettings(noise_std=0.1, seed=1), TrialSettings(trials=k),
        say=lambda text: print(text, file=sys.stderr),
    )  # fmt: skip


DEFAULT_OUT = Path(__file__).resolve().parent / "out" / "robustness_robust"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output folder")
    ap.add_argument("--rods", type=int, default=1000, help="held-out rods (margins; 0: none)")
    ap.add_argument("--trials-rods", type=int, default=50, help="rods with 10 trials on pde")
    ap.add_argument("--workers", type=int, default=1, help="processes for the held-out rods")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()

    def say(text: str) -> None:
        print(f"[{time.perf_counter() - t_start:7.1f} s] {text}", file=sys.stderr, flush=True)

    u = parse_uncertainty(DEFAULT_UNCERTAINTY, "default")
    loop = InnerLoop.paper()
    t0 = time.perf_counter()
    made = robust_design(u, loop=loop, certify=False, progress=say)
    design_seconds = time.perf_counter() - t0
    say(f"robust design: {len(made.scenarios)} scenario rods, {made.rounds} rounds, "
        f"{design_seconds:.1f} s")  # fmt: skip
    designs = {"robust": (made.problem, made.result.l)}
    for method in ("hinf-bounded", "proposed"):
        problem = DesignProblem.from_loop(loop, DesignSettings(method=method))
        designs[method] = (problem, solve(problem).l)
    designs = {name: designs[name] for name in NAMES}  # (ii), (iii), robust
    settings = RobustSettings(held_out=max(args.rods, 1))
    summary: dict[str, dict[str, object]] = {name: {} for name in designs}
    margins = {}
    values = u.held_out()
    for name, (problem, taps) in designs.items() if args.rods else ():
        h = held_out_check(u, loop, problem, taps, settings, workers=args.workers)
        margins[name] = h.margins
        summary[name] = {
            "rods": h.draws, "converge": h.converge, "max_margin": h.max_margin,
            "median_margin": float(np.median(h.margins)), "check_seconds": h.seconds,
        }  # fmt: skip
        say(
            f"{name}: {h.converge} of {h.draws} converge monotonically, margin "
            f"{h.margins.min():.4f} .. {h.max_margin:.4f} (median {np.median(h.margins):.4f})"
        )
    rms = {}
    for name, (problem, taps) in designs.items():
        learning = problem.learning_filter(taps)
        rms[name] = np.array(
            [
                trials(loop, problem.qfilter, learning, u.rod_at(v))
                for v in values[: args.trials_rods]
            ]
        ).reshape(-1, 10)
        summary[name].update(trial_summary(rms[name], 0.1))
        say(f"{name}: trials on pde: {summary[name]}")
    summary["robust"]["design_seconds"] = design_seconds
    summary["robust"]["scenarios"] = len(made.scenarios)
    summary["robust"]["rounds"] = made.rounds
    summary["robust"]["worst_margin"] = made.worst_margin
    fsio.replace_file(out / "summary.json", json.dumps(summary, indent=2).encode())
    if margins and args.trials_rods:
        for path in comparison_figures(out, margins, rms, 0.1).values():
            say(f"wrote {path}")
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
