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

Writes ``summary.json``, ``margin_histogram.png`` and ``rms_envelope.png`` (through
:mod:`workbench.core.fsio`) and prints the summary.
"""

from __future__ import annotations

import argparse
import io
import json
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


def trials(loop, qfilter, learning, rod, k: int = 10) -> np.ndarray:
    """RMS error (K) of ``k`` trials on the pde plant of ``rod`` (the study's protocol)."""
    from workbench.core.errors import PlantFault
    from workbench.plants import make_plant
    from workbench.runner.trials import TrialSettings, run_trials
    from workbench.signals.disturbances import DisturbanceSettings
    from workbench.signals.reference import default_reference

    ts = defaults.SAMPLE_TIME
    done: list = []  # the completed trials, kept if a later one stops (as the sweep's task)
    try:
        run_trials(
            make_plant("pde", rod=rod, sample_time=ts),
            loop,
            qfilter,
            learning,
            default_reference(defaults.TRIAL_SAMPLES, ts),
            DisturbanceSettings(noise_std=0.1, seed=1),
            TrialSettings(trials=k),
            progress=lambda trial, total: done.append(trial),
        )
    except PlantFault as exc:  # an interlock (a command beyond 60 W): the trials stop there
        print(f"  trials stop in trial {len(done) + 1}: {' '.join(str(exc).split())[:120]}")
    rms = np.full(k, np.nan)
    rms[: len(done)] = [float(t.metrics["rms"]) for t in done]
    return rms


def first_below(rms: np.ndarray, threshold: float = 0.1) -> float:
    below = np.flatnonzero(np.nan_to_num(rms, nan=np.inf) < threshold)
    return float(below[0] + 1) if below.size else float("nan")


DEFAULT_OUT = Path(__file__).resolve().parent / "out" / "robustness_robust"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output folder")
    ap.add_argument("--rods", type=int, default=1000, help="held-out rods (margins; 0: none)")
    ap.add_argument("--trials-rods", type=int, default=50, help="rods with 10 trials on pde")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    u = parse_uncertainty(DEFAULT_UNCERTAINTY, "default")
    loop = InnerLoop.paper()
    t0 = time.perf_counter()
    made = robust_design(u, loop=loop, certify=False, progress=print)
    design_seconds = time.perf_counter() - t0
    designs = {"robust": (made.problem, made.result.l)}
    for method in ("hinf-bounded", "proposed"):
        problem = DesignProblem.from_loop(loop, DesignSettings(method=method))
        designs[method] = (problem, solve(problem).l)
    settings = RobustSettings(held_out=max(args.rods, 1))
    summary: dict[str, dict[str, object]] = {name: {} for name in designs}
    margins = {}
    values = u.held_out()
    for name, (problem, taps) in designs.items() if args.rods else ():
        h = held_out_check(u, loop, problem, taps, settings)
        margins[name] = h.margins
        summary[name] = {
            "rods": h.draws, "converge": h.converge, "max_margin": h.max_margin,
            "median_margin": float(np.median(h.margins)), "check_seconds": h.seconds,
        }  # fmt: skip
        print(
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
        )
        first = np.array([first_below(r) for r in rms[name]])
        reached = first[np.isfinite(first)]
        summary[name].update(
            trials_rods=len(first),
            below_by_trial_10=int(np.sum(np.nan_to_num(rms[name][:, -1], nan=np.inf) < 0.1)),
            median_trials_to_threshold=float(np.median(reached)) if reached.size else None,
            never_below=int(first.size - reached.size),
            final_rms_max=float(np.nanmax(rms[name][:, -1])),
            trials_stopped=int(np.sum(np.isnan(rms[name][:, -1]))),
        )
        print(f"{name}: trials on pde: {summary[name]}")
    summary["robust"]["design_seconds"] = design_seconds
    summary["robust"]["scenarios"] = len(made.scenarios)
    summary["robust"]["rounds"] = made.rounds
    summary["robust"]["worst_margin"] = made.worst_margin
    fsio.replace_file(out / "summary.json", json.dumps(summary, indent=2).encode())
    if margins:
        _figures(out, margins, rms)
    return 0


def _figures(out: Path, margins: dict, rms: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    bins = np.linspace(
        min(m.min() for m in margins.values()), max(m.max() for m in margins.values()), 60
    )
    for name, m in margins.items():
        ax.hist(m, bins=bins, alpha=0.5, label=f"{name} ({np.sum(m < 1)} < 1)")
    ax.axvline(1.0, color="k", lw=1)
    ax.set_xlabel("margin sup |Q (1 - P L)| over all frequencies")
    ax.set_ylabel("rods")
    ax.legend()
    _save(fig, out / "margin_histogram.png")
    fig, ax = plt.subplots(figsize=(7, 4))
    for name, r in rms.items():
        k = np.arange(1, r.shape[1] + 1)
        ax.fill_between(k, r.min(axis=0), r.max(axis=0), alpha=0.25)
        ax.semilogy(k, np.median(r, axis=0), label=name)
    ax.axhline(0.1, color="k", lw=1)
    ax.set_xlabel("trial")
    ax.set_ylabel("RMS error, K")
    ax.legend()
    _save(fig, out / "rms_envelope.png")


def _save(fig, path: Path) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120)
    fsio.replace_file(path, buf.getvalue())


if __name__ == "__main__":
    raise SystemExit(main())
