"""Study: how modelling error and measurement noise shape the ILC trials of Section V.

Designs (ii) and (iii) are run for ten trials against plants of growing
distance from the design model: ``design`` (no modelling error), ``midr:3``
(the full 13-state model the design model was reduced from), ``midr:6`` and
``pde`` (the finite-volume reference of the PDE), each with measurement noise
of 0, 0.1 and 0.2 K (same seed). The study writes

* ``table.csv`` and ``results.json``: RMS of the true error per trial, the
  trial at which it first falls below 0.1 K and the final RMS, per case;
* ``rms_by_plant.png``: RMS per trial of design (iii) on each plant (0.1 K noise);
* ``rms_by_noise.png``: RMS per trial of both designs on ``pde`` for each noise level.

Run ``python studies/ilc_trials.py [--quick] [--out DIR]``; ``--quick`` runs
five trials, two plants and two noise levels (what the test runs).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from workbench.design import DesignProblem, DesignSettings, solve  # noqa: E402
from workbench.disturbances import DisturbanceSettings  # noqa: E402
from workbench.innerloop import InnerLoop  # noqa: E402
from workbench.plants import make_plant  # noqa: E402
from workbench.reference import default_reference  # noqa: E402
from workbench.trials import TrialSettings, run_trials  # noqa: E402

DESIGNS = {"ii": "hinf-bounded", "iii": "proposed"}
#: RMS of the true error that counts as converged, K (the trials' default).
THRESHOLD = TrialSettings().threshold


def run_cases(plants, noises, trials, seed=1):
    """RMS per trial for every (design, plant, noise)."""
    loop = InnerLoop.paper()
    filters = {}
    for tag, method in DESIGNS.items():
        problem = DesignProblem.from_loop(loop, DesignSettings(method=method))
        filters[tag] = (problem.qfilter, solve(problem).learning_filter)
    reference = default_reference()
    rows = []
    for tag in DESIGNS:
        for plant in plants:
            for noise in noises:
                qfilter, learning = filters[tag]
                run = run_trials(
                    make_plant(plant),
                    loop,
                    qfilter,
                    learning,
                    reference,
                    DisturbanceSettings(noise_std=noise, seed=seed),
                    TrialSettings(trials=trials),
                )
                rms = run.metric("rms")
                rows.append(
                    {
                        "design": tag,
                        "plant": plant,
                        "noise": noise,
                        "rms": rms.tolist(),
                        "trials_to_threshold": run.trials_to_threshold,
                        "final_rms": float(rms[-1]),
                    }
                )
    return rows


def conclusion(rows, plants, noises):
    """A few sentences drawn from the numbers."""

    def pick(design, plant, noise):
        return next(
            r for r in rows if (r["design"], r["plant"], r["noise"]) == (design, plant, noise)
        )

    mid = noises[min(1, len(noises) - 1)]
    parts = []
    for plant in plants:
        r = pick("iii", plant, mid)
        k = r["trials_to_threshold"]
        parts.append(
            f"(iii) on {plant} at {mid:g} K noise: RMS < {THRESHOLD:g} K "
            + (f"from trial {k}" if k else "not reached")
            + f", final {r['final_rms']:.3f} K"
        )
    hi, lo = max(noises), min(noises)
    r_hi, r_lo = pick("iii", plants[-1], hi), pick("iii", plants[-1], lo)
    parts.append(
        f"on {plants[-1]} the final RMS of (iii) grows from {r_lo['final_rms']:.3f} K "
        f"(noise {lo:g} K) to {r_hi['final_rms']:.3f} K (noise {hi:g} K)"
    )
    return "; ".join(parts) + "."


def _rms_figure(curves, title: str, path: Path, legend_size: float) -> None:
    """RMS of the true error per trial, one line per ``(rms, fmt, style)`` of ``curves``."""
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for rms, fmt, style in curves:
        ax.semilogy(np.arange(1, len(rms) + 1), rms, fmt, marker="o", **style)
    ax.axhline(THRESHOLD, color="0.6", linestyle=":")
    ax.set_xlabel("trial k")
    ax.set_ylabel("RMS of the true error (K)")
    ax.set_title(title, fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=legend_size)
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)


def plot(rows, plants, noises, out: Path) -> None:
    mid = noises[min(1, len(noises) - 1)]
    by_plant = []
    for plant in plants:
        r = next(x for x in rows if (x["design"], x["plant"], x["noise"]) == ("iii", plant, mid))
        by_plant.append((r["rms"], "-", {"label": plant}))
    _rms_figure(
        by_plant,
        f"design (iii), noise {mid:g} K: plants from design model to PDE",
        out / "rms_by_plant.png",
        8,
    )
    by_noise = [
        (
            r["rms"],
            "-" if r["design"] == "iii" else ":",
            {"markersize": 3, "label": f"({r['design']}) noise {r['noise']:g} K"},
        )
        for r in rows
        if r["plant"] == plants[-1]
    ]
    _rms_figure(
        by_noise,
        f"plant {plants[-1]}: designs (ii) and (iii) under measurement noise",
        out / "rms_by_noise.png",
        7,
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="reduced size (for tests)")
    parser.add_argument("--out", default="studies/out/ilc_trials", help="output folder")
    args = parser.parse_args(argv)
    if args.quick:
        plants, noises, trials = ["design", "pde"], [0.0, 0.1], 5
    else:
        plants, noises, trials = ["design", "midr:3", "midr:6", "pde"], [0.0, 0.1, 0.2], 10
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = run_cases(plants, noises, trials)
    with (out / "table.csv").open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["design", "plant", "noise_K", f"trials_to_{THRESHOLD:g}K", "final_rms_K"])
        for r in rows:
            writer.writerow(
                [r["design"], r["plant"], r["noise"], r["trials_to_threshold"], r["final_rms"]]
            )
    text = conclusion(rows, plants, noises)
    (out / "results.json").write_text(json.dumps({"rows": rows, "conclusion": text}, indent=2))
    plot(rows, plants, noises, out)
    sys.stdout.write(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
