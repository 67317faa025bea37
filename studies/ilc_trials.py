"""Study: how modelling error and measurement noise shape the ILC trials of Section V.

Designs (ii) and (iii) are run for ten trials against plants of growing
distance from the design model: ``design`` (no modelling error), ``midr:3``
(the full 13-state model the design model was reduced from), ``midr:6`` and
``pde`` (the finite-volume reference of the PDE), each with measurement noise
of 0, 0.1 and 0.2 K (same seed). The study writes

* ``table.csv`` and ``results.json``: RMS of the true error per trial, the
  trial at which it first falls below 0.1 K and the final RMS, per case; a case
  whose trials an interlock stopped (a command beyond 60 W, a reading out of
  range) keeps the trials before the stop and names the trial, the sample and
  the reason (``stopped``): it is a result, not a crash;
* ``rms_by_plant.png``: RMS per trial of design (iii) on each plant (0.1 K noise);
* ``rms_by_noise.png``: RMS per trial of both designs on ``pde`` for each noise level.

Progress: a line per case on stderr, with the time since the start.

Run ``python studies/ilc_trials.py [--quick] [--out DIR]``; ``--quick`` runs
every case (4 plants x 3 noise levels x 2 designs) for two trials of 400 samples
(what the test suite runs; the full size, ten trials of 1200 samples, about 40 s
on the project's 2-core machine, runs in a slow test).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

from workbench.steps import Steps

STEPS = Steps()  # before the heavy imports: the first line does not wait for them

import numpy as np  # noqa: E402

from workbench import figstyle  # noqa: E402
from workbench.design import DesignProblem, DesignSettings, solve  # noqa: E402
from workbench.disturbances import DisturbanceSettings  # noqa: E402
from workbench.errors import RunFailure  # noqa: E402
from workbench.innerloop import InnerLoop  # noqa: E402
from workbench.plants import make_plant  # noqa: E402
from workbench.reference import default_reference  # noqa: E402
from workbench.trials import TrialSettings, run_trials  # noqa: E402

DESIGNS = {"ii": "hinf-bounded", "iii": "proposed"}
#: RMS of the true error that counts as converged, K (the trials' default).
THRESHOLD = TrialSettings().threshold
PLANTS = ["design", "midr:3", "midr:6", "pde"]
#: Where the study writes unless told (covered by the repository's .gitignore).
DEFAULT_OUT = Path(__file__).resolve().parent / "out" / "ilc_trials"
NOISES = [0.0, 0.1, 0.2]


def run_case(plant, noise, qfilter, learning, loop, reference, settings, seed=1):
    """One case: the RMS per completed trial, and the stop if an interlock or a fault ended it."""
    done = []

    def keep(trial, _total):
        done.append(trial)

    stopped = None
    try:
        run_trials(
            make_plant(plant),
            loop,
            qfilter,
            learning,
            reference,
            DisturbanceSettings(noise_std=noise, seed=seed),
            settings,
            progress=keep,
        )
    except RunFailure as exc:  # an interlock or a plant fault: the trials before it stand
        stopped = {
            "trial": len(done) + 1,
            "sample": getattr(exc, "sample", None),
            "reason": f"{type(exc).__name__}: {exc}",
        }
    rms = np.array([t.metrics["rms"] for t in done])
    below = [t.k for t in done if t.metrics["rms"] < settings.threshold]
    return {
        "plant": plant,
        "noise": noise,
        "rms": rms.tolist(),
        "rms_measured": [float(t.metrics["rms_measured"]) for t in done],
        "trials_to_threshold": below[0] if below else None,
        "final_rms": float(rms[-1]) if rms.size else None,
        "stopped": stopped,
    }


def run_cases(plants, noises, trials, samples=1200, seed=1, settings=None, say=STEPS):
    """RMS per trial for every (design, plant, noise); a line of progress per case."""
    loop = InnerLoop.paper()
    filters = {}
    for tag, method in DESIGNS.items():
        problem = DesignProblem.from_loop(loop, DesignSettings(method=method))
        filters[tag] = (problem.qfilter, solve(problem).learning_filter)
        say(f"design ({tag}) {method}")
    reference = default_reference(samples)
    settings = settings or TrialSettings(trials=trials)
    rows = []
    total = len(DESIGNS) * len(plants) * len(noises)
    for tag in DESIGNS:
        for plant in plants:
            for noise in noises:
                qfilter, learning = filters[tag]
                row = {"design": tag} | run_case(
                    plant, noise, qfilter, learning, loop, reference, settings, seed
                )
                rows.append(row)
                final = "-" if row["final_rms"] is None else f"{row['final_rms']:.4f} K"
                stop = row["stopped"]
                said = (
                    f"; stopped in trial {stop['trial']} at sample {stop['sample']}: "
                    f"{stop['reason']}"
                    if stop
                    else ""
                )
                say(
                    f"case {len(rows)}/{total}: ({tag}) on {plant}, noise {noise:g} K: "
                    f"{len(row['rms'])} trials, final RMS {final}{said}"
                )
    return rows


def conclusion(rows, plants, noises):
    """A few sentences drawn from the numbers."""

    def pick(design, plant, noise):
        return next(
            r for r in rows if (r["design"], r["plant"], r["noise"]) == (design, plant, noise)
        )

    def final(r):
        if r["final_rms"] is None:
            return "no trial completed"
        if r["stopped"]:
            return f"{r['final_rms']:.3f} K in trial {len(r['rms'])}, the last before the stop"
        return f"{r['final_rms']:.3f} K"

    mid = noises[min(1, len(noises) - 1)]
    parts = []
    for plant in plants:
        r = pick("iii", plant, mid)
        k = r["trials_to_threshold"]
        parts.append(
            f"(iii) on {plant} at {mid:g} K noise: RMS < {THRESHOLD:g} K "
            + (f"first in trial {k}" if k else "not reached")
            + f", final {final(r)}"
        )
    hi, lo = max(noises), min(noises)
    r_hi, r_lo = pick("iii", plants[-1], hi), pick("iii", plants[-1], lo)
    parts.append(
        f"on {plants[-1]} the final RMS of (iii) is {final(r_lo)} at noise {lo:g} K and "
        f"{final(r_hi)} at noise {hi:g} K"
    )
    groups: dict[tuple, list] = {}
    for r in rows:
        if r["stopped"]:
            s = r["stopped"]
            groups.setdefault((s["trial"], s["sample"], s["reason"].split(":")[0]), []).append(r)
    for (trial, sample, kind), stopped in groups.items():
        cases = ", ".join(f"({r['design']}) {r['plant']} {r['noise']:g} K" for r in stopped)
        parts.append(
            f"{len(stopped)} case{'s' if len(stopped) > 1 else ''} stopped in trial {trial} at "
            f"sample {sample} by {kind} ({stopped[0]['stopped']['reason'].split(': ', 1)[1]}"
            f"{', and alike' if len(stopped) > 1 else ''}): {cases}; the trials before the stop "
            "are in the table"
        )
    return "; ".join(parts) + "."


def _label(r, text):
    s = r["stopped"]
    return text + (f" (stopped in trial {s['trial']})" if s else "")


def _rms_figure(rows, styles, labels, title, path):
    """RMS of the true error per trial, one line per row; a stopped case ends with an X."""
    fig, ax = figstyle.plt.subplots(figsize=(6.4, 4.0))
    ax.set_yscale("log")
    text = figstyle.plot_family(
        ax,
        [np.arange(1, len(r["rms"]) + 1) for r in rows],
        [r["rms"] for r in rows],
        labels,
        styles=styles,
        marker="o",
        markersize=3.5,
    )
    for r, style in zip(rows, styles, strict=True):
        if r["stopped"] and r["rms"]:
            ax.plot(len(r["rms"]), r["rms"][-1], "X", ms=9, color=style["color"])
    ax.axhline(THRESHOLD, **figstyle.reference(label=f"threshold {THRESHOLD:g} K"))
    ax.set_xlabel("trial k (1)")
    ax.set_ylabel("RMS of the true error (K)")
    ax.set_title(title, fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    figstyle.legend_outside(ax)
    if any(r["stopped"] for r in rows):
        text = (text + " " if text else "") + "X: the last trial before an interlock stop."
    figstyle.note(fig, text)
    figstyle.save(fig, path)


def plot(rows, plants, noises, out: Path) -> None:
    mid = noises[min(1, len(noises) - 1)]
    by_plant = [
        next(x for x in rows if (x["design"], x["plant"], x["noise"]) == ("iii", p, mid))
        for p in plants
    ]
    _rms_figure(
        by_plant,
        figstyle.palette(len(by_plant), ordered=True),
        [_label(r, r["plant"]) for r in by_plant],
        f"design (iii), noise {mid:g} K: plants from design model to PDE",
        out / "rms_by_plant.png",
    )
    by_noise = [r for r in rows if r["plant"] == plants[-1]]
    shades = figstyle.palette(len(noises), ordered=True)
    styles = [
        {
            "color": shades[noises.index(r["noise"])]["color"],
            "linestyle": "-" if r["design"] == "iii" else ":",
        }
        for r in by_noise
    ]
    _rms_figure(
        by_noise,
        styles,
        [_label(r, f"({r['design']}) noise {r['noise']:g} K") for r in by_noise],
        f"plant {plants[-1]}: designs (ii) dotted and (iii) solid under measurement noise",
        out / "rms_by_noise.png",
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="every case, 2 trials of 400 samples")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output folder")
    args = parser.parse_args(argv)
    trials, samples = (2, 400) if args.quick else (10, 1200)
    plants, noises = PLANTS, NOISES
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    STEPS(f"ilc_trials: {len(plants)} plants x {len(noises)} noises x 2 designs, {trials} trials")
    rows = run_cases(plants, noises, trials, samples)
    with (out / "table.csv").open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(
            ["design", "plant", "noise_K", f"trials_to_{THRESHOLD:g}K", "final_rms_K",
             "trials_completed", "stopped_in_trial", "stopped_at_sample", "stop_reason"]
        )  # fmt: skip
        for r in rows:
            s = r["stopped"] or {}
            writer.writerow(
                [r["design"], r["plant"], r["noise"], r["trials_to_threshold"], r["final_rms"],
                 len(r["rms"]), s.get("trial"), s.get("sample"), s.get("reason")]
            )  # fmt: skip
    text = conclusion(rows, plants, noises)
    (out / "results.json").write_text(json.dumps({"rows": rows, "conclusion": text}, indent=2))
    plot(rows, plants, noises, out)
    STEPS(f"figures and tables in {out}")
    sys.stdout.write(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
