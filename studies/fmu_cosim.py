"""Study: co-simulate the rod with its exported FMUs against the internal model.

Three FMUs of MIDR(3) on four segments are exported (co-simulation FMI 3.0 and
2.0, model exchange FMI 3.0) and driven through :class:`workbench.plants.fmu.FmuPlant`:

1. open loop, on the standard validation sequence (steps on every heat flow and
   on the ambient temperature, one hour), against the internal ``midr:3``
   plant (exact zero-order hold): the largest difference and the cost per step;
2. closed loop, through the trial runner: the ILC trials of the paper's inner
   loop and learning filter (the cvxpy design of the paper's problem) on each
   FMU and on ``midr:3`` with the same disturbances and noise seed: the RMS per
   trial and its largest difference.

Results land in a folder (default ``studies/out/fmu_cosim`` beside this file):
``results.json``, ``open_loop.png``, ``trials.png``. Progress: a line per export,
per open-loop run and per run of trials on stderr, with the time since the start.

Run ``python studies/fmu_cosim.py [--out DIR] [--quick]``: about 45 s on the
project's 2-core machine; ``--quick`` (10 minutes of open loop, 3 trials of 300
samples, every FMU) is what the test suite runs.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from workbench.steps import Steps

STEPS = Steps()  # before the heavy imports: the first line does not wait for them

import numpy as np  # noqa: E402

from workbench import figstyle  # noqa: E402
from workbench.fmu.export import ExportConfig, export_fmu  # noqa: E402
from workbench.fmu.validate import standard_inputs  # noqa: E402
from workbench.jsonio import to_jsonable  # noqa: E402
from workbench.plants import make_plant  # noqa: E402
from workbench.plants.fmu import FmuPlant  # noqa: E402
from workbench.rod import Rod  # noqa: E402

KINDS = {"CS FMI 3": ("cs", 3), "CS FMI 2": ("cs", 2), "ME FMI 3": ("me", 3)}
#: Where the study writes unless told (covered by the repository's .gitignore).
DEFAULT_OUT = Path(__file__).resolve().parent / "out" / "fmu_cosim"


def open_loop(plant, u: np.ndarray) -> tuple[np.ndarray, float]:
    """Outputs (N + 1, S) on the inputs ``u`` from reset, and seconds per step."""
    ys = [plant.reset()]
    t0 = time.perf_counter()
    for row in u:
        ys.append(plant.step(row))
    return np.array(ys), (time.perf_counter() - t0) / len(u)


def closed_loop(plant, trials: int, samples: int) -> tuple[list[float], float]:
    """RMS of the true error per ILC trial on ``plant``, and the wall-clock seconds."""
    from workbench.design import DesignProblem, DesignSettings, solve
    from workbench.innerloop import InnerLoop
    from workbench.qfilter import QFilter
    from workbench.reference import default_reference
    from workbench.trials import TrialSettings, run_trials

    loop = _cached("loop", InnerLoop.paper)
    learning = _cached(
        "learning", lambda: solve(DesignProblem.paper(DesignSettings())).learning_filter
    )
    t0 = time.perf_counter()
    run = run_trials(
        plant,
        loop,
        QFilter(),
        learning,
        default_reference(samples),
        settings=TrialSettings(trials=trials),
    )
    return [float(r) for r in run.metric("rms")], time.perf_counter() - t0


_CACHE: dict[str, object] = {}


def _cached(key: str, make):
    if key not in _CACHE:
        _CACHE[key] = make()
    return _CACHE[key]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output folder")
    parser.add_argument("--quick", action="store_true", help="10 minutes open loop, 3 trials")
    args = parser.parse_args(argv)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    duration = 600.0 if args.quick else 3600.0
    trials, samples = (3, 300) if args.quick else (10, 1200)
    rod = Rod.paper()

    fmus = {}
    for label, (kind, fmi) in KINDS.items():
        t0 = time.perf_counter()
        fmus[label] = export_fmu(ExportConfig(kind=kind, fmi=fmi), out / f"rod_{kind}{fmi}.fmu")
        STEPS(f"exported {label:<9} in {time.perf_counter() - t0:5.2f} s: {fmus[label]}")

    u = standard_inputs(4, 1.0, duration)
    internal = make_plant("midr:3", rod, 1.0)
    y_ref, cost_ref = open_loop(internal, u)
    results: dict[str, object] = {
        "open_loop": {"duration_s": duration, "internal_us_per_step": cost_ref * 1e6},
        "trials": {"trials": trials, "samples": samples},
    }
    print(f"\nopen loop, {duration:g} s: midr:3 {cost_ref * 1e6:7.2f} us/step")
    print(f"{'FMU':<10} {'max |diff| K':>13} {'us/step':>9} {'x midr:3':>9}")
    diffs = {}
    for label, path in fmus.items():
        with FmuPlant(path) as plant:
            y, cost = open_loop(plant, u)
        diff = np.abs(y - y_ref).max(axis=1)
        diffs[label] = np.maximum(diff, 1e-17)
        results["open_loop"][label] = {  # type: ignore[index]
            "max_abs_diff_K": float(diff.max()),
            "us_per_step": cost * 1e6,
            "ratio_to_internal": cost / cost_ref,
        }
        STEPS(f"open loop {label}: max |diff| {diff.max():.2e} K, {cost * 1e6:.2f} us/step")
        print(f"{label:<10} {diff.max():>13.2e} {cost * 1e6:>9.2f} {cost / cost_ref:>9.1f}")
    fig, ax = figstyle.plt.subplots(figsize=(7, 3.5))
    ax.set_yscale("log")
    text = figstyle.plot_family(
        ax, np.arange(len(u) + 1), list(diffs.values()), list(diffs), linewidth=1.0
    )
    ax.set_xlabel("time (s)")
    ax.set_ylabel("max |FMU - midr:3|, floor 1e-17 (K)")
    ax.set_title("Open loop: difference from the internal model", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    figstyle.legend_outside(ax)
    figstyle.note(fig, text)
    figstyle.save(fig, out / "open_loop.png")

    print(f"\nILC trials ({trials} trials of {samples} samples, same seed):")
    rms_ref, sec_ref = closed_loop(make_plant("midr:3", rod, 1.0), trials, samples)
    results["trials"]["midr:3"] = {"rms_K": rms_ref, "seconds": sec_ref}  # type: ignore[index]
    print(f"{'plant':<10} {'RMS trial 1':>12} {'RMS last':>10} {'max |dRMS| K':>13} {'s':>7}")
    print(f"{'midr:3':<10} {rms_ref[0]:>12.4f} {rms_ref[-1]:>10.4f} {'':>13} {sec_ref:>7.2f}")
    curves = {"midr:3": rms_ref}
    STEPS(f"trials on midr:3: {sec_ref:.2f} s")
    for label, path in fmus.items():
        rms, sec = closed_loop(FmuPlant(path), trials, samples)
        d = float(np.max(np.abs(np.array(rms) - np.array(rms_ref))))
        results["trials"][label] = {"rms_K": rms, "max_abs_rms_diff_K": d, "seconds": sec}  # type: ignore[index]
        curves[label] = rms
        STEPS(f"trials on {label}: {sec:.2f} s, max |dRMS| {d:.2e} K")
        print(f"{label:<10} {rms[0]:>12.4f} {rms[-1]:>10.4f} {d:>13.2e} {sec:>7.2f}")
    fig, ax = figstyle.plt.subplots(figsize=(7, 3.5))
    ax.set_yscale("log")
    text = figstyle.plot_family(
        ax, np.arange(1, trials + 1), list(curves.values()), list(curves), marker="o", markersize=4
    )
    ax.set_xlabel("trial k (1)")
    ax.set_ylabel("RMS of the tracking error (K)")
    ax.set_xticks(np.arange(1, trials + 1))
    ax.set_title("ILC trials: FMU plants against midr:3", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    figstyle.legend_outside(ax)
    figstyle.note(fig, text)
    figstyle.save(fig, out / "trials.png")

    worst_open = max(v["max_abs_diff_K"] for k, v in results["open_loop"].items() if k in KINDS)  # type: ignore[union-attr]
    worst_rms = max(v["max_abs_rms_diff_K"] for k, v in results["trials"].items() if k in KINDS)  # type: ignore[union-attr]
    results["conclusion"] = (
        f"every exported FMU follows midr:3 within {worst_open:.1e} K in open loop and gives "
        f"the same RMS per trial within {worst_rms:.1e} K"
    )
    (out / "results.json").write_text(json.dumps(to_jsonable(results), indent=2))
    print(f"\n{results['conclusion']}\nresults in {out}")
    return 0 if worst_open < 1e-6 and worst_rms < 1e-6 else 1


if __name__ == "__main__":
    sys.exit(main())
