"""Study: the learning laws of :mod:`workbench.laws` side by side (issue 13).

Every law runs against the ``pde`` plant with the Section V protocol (0.1 K
noise, the Peltier disturbance from trial 5, the ambient drift) and actuator
limits, and against two perturbed rods (alpha and lambda both +20 %, both
-20 %) where the design model is wrong. The paper's law uses design (iii).
Per law and plant: RMS of the true error per trial, the peak heat flow, the
first trial below 0.1 K, the update's compute time per trial; on ``pde``, the
RMS after the last trial against the noise level. Output:

* ``table.csv`` and ``results.json``: those numbers, and what each law needs;
* ``rms_per_trial.png``: RMS per trial of every law on ``pde`` (log scale, as Fig. 8);
* ``final_input.png``: the final ILC input v of each law on ``pde``;
* ``datadriven_frf.png``: the data-driven law's estimate of P_wy (+- 2 std) against the
  PDE plant's own P_wy (its lifted closed-loop impulse response) and the design model's.

Run ``python studies/compare_laws.py [--quick] [--out DIR]``; ``--quick`` runs
four trials of 1200 samples on ``pde`` at one noise level (what the test runs).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from workbench.design import DesignProblem, DesignSettings, solve  # noqa: E402
from workbench.disturbances import DisturbanceSettings  # noqa: E402
from workbench.innerloop import InnerLoop  # noqa: E402
from workbench.laws import LAWS, LawContext, make_law  # noqa: E402
from workbench.plants import make_plant  # noqa: E402
from workbench.reference import default_reference  # noqa: E402
from workbench.rod import Rod  # noqa: E402
from workbench.trials import TrialSettings, run_trials  # noqa: E402

#: What each law asks of the user.
NEEDS = {
    "paper": "the model, the design (38) of L and Q",
    "p-type": "a gain and a shift (no model)",
    "inverse-model": "the model, a gain, preview and regularisation",
    "norm-optimal": "the model, weights on error and input change",
    "gradient": "the model, a step (relative to 1/||G||^2)",
    "constrained": "the model, weights, the actuator limits (a QP solver)",
    "data-driven": "no model: excitation trials (amplitude), a confidence level",
}
#: Actuator limits of the study, W.
LIMITS = (-20.0, 40.0)
THRESHOLD = TrialSettings().threshold


class _Timed:
    """A law whose updates are timed (the runner sees the same law)."""

    def __init__(self, law):
        self.law, self.name, self.needs, self.times = law, law.name, law.needs, []

    def next_input(self, signals):
        t0 = time.perf_counter()
        out = self.law.next_input(signals)
        self.times.append(time.perf_counter() - t0)
        return out

    def describe(self):
        return self.law.describe()


def plants():
    rod = Rod.paper()
    return {
        "pde": rod,
        "pde +20%": dataclasses.replace(
            rod, convection=1.2 * rod.convection, conductivity=1.2 * rod.conductivity
        ),
        "pde -20%": dataclasses.replace(
            rod, convection=0.8 * rod.convection, conductivity=0.8 * rod.conductivity
        ),
    }


def run_cases(trials, samples, plant_names, noises, seed=1):
    loop = InnerLoop.paper()
    problem = DesignProblem.from_loop(loop, DesignSettings(method="proposed"))
    learning = solve(problem).learning_filter
    reference = default_reference(samples)
    settings = TrialSettings(trials=trials, u_min=LIMITS[0], u_max=LIMITS[1])
    ctx = LawContext(loop, samples, settings.limits, problem.qfilter, learning)
    rods = plants()
    rows, finals, estimate = [], {}, None
    for name in LAWS:
        law = make_law(name, ctx)
        for plant in plant_names:
            for noise in noises if plant == "pde" else noises[:1]:
                timed = _Timed(law)
                run = run_trials(
                    make_plant("pde", rod=rods[plant]),
                    loop,
                    problem.qfilter,
                    learning,
                    reference,
                    DisturbanceSettings(noise_std=noise, seed=seed),
                    settings,
                    law=timed,
                )
                rms = run.metric("rms")
                rows.append(
                    {
                        "law": name,
                        "plant": plant,
                        "noise": noise,
                        "rms": rms.tolist(),
                        "final_rms": float(rms[-1]),
                        "peak_heat_flow": float(run.metric("max_abs_u").max()),
                        "trials_to_threshold": run.trials_to_threshold,
                        "update_time": float(np.mean(timed.times)) if timed.times else 0.0,
                        "needs": NEEDS[name],
                    }
                )
                if plant == "pde" and noise == noises[0]:
                    finals[name] = run.trials[-1].signals["v"]
                    if name == "data-driven":
                        estimate = law
                if name == "data-driven":
                    law = make_law(name, ctx)  # it keeps its trials: a fresh one per run
    return rows, finals, (loop, estimate, samples)


def figures(rows, finals, out, noise):
    fig, ax = plt.subplots(figsize=(7, 4))
    for r in rows:
        if r["plant"] == "pde" and r["noise"] == noise:
            ax.semilogy(np.arange(1, len(r["rms"]) + 1), r["rms"], marker="o", label=r["law"])
    ax.axhline(THRESHOLD, color="k", lw=0.8, ls="--")
    ax.set(xlabel="trial", ylabel="RMS of the true error (K)", title=f"pde, noise {noise} K")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "rms_per_trial.png", dpi=120)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 4))
    for name, v in finals.items():
        ax.plot(np.arange(v.size), v, label=name)
    ax.set(xlabel="time (s)", ylabel="final ILC input v (K)", title="pde")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "final_input.png", dpi=120)
    plt.close(fig)


def frf_figure(loop, law, samples, out):
    """The data-driven estimate of P_wy against the PDE plant's and the design model's."""
    from workbench.lifted import LiftedLoop
    from workbench.persample import Channels

    pde = make_plant("pde")
    ch = Channels(pde, loop, 2)
    lifted = LiftedLoop(pde, loop, ch, (-np.inf, np.inf), samples)
    impulse = np.zeros(samples)
    impulse[0] = 1.0
    h = lifted(impulse, np.zeros((samples, ch.n_inputs)), np.zeros(samples))[0]
    omega = np.logspace(-3.5, np.log10(np.pi), 300)
    exact = np.exp(-1j * np.outer(omega, np.arange(samples))) @ h
    est, std = law.response(omega)
    fig, ax = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    ax[0].loglog(omega, np.abs(exact), "k", label="pde (lifted impulse response)")
    ax[0].loglog(
        omega, np.abs(loop.Pwy(omega / loop.model.sample_time)), "b--", label="design model"
    )
    ax[0].loglog(omega, np.abs(est), "r", label="estimate from the trials")
    lo = np.maximum(np.abs(est) - 2 * std, 1e-6)
    ax[0].fill_between(omega, lo, np.abs(est) + 2 * std, color="r", alpha=0.2, label="+- 2 std")
    ax[0].set(ylabel="|P_wy|")
    ax[0].legend(fontsize=8)
    ax[1].semilogx(omega, np.unwrap(np.angle(exact)), "k")
    ax[1].semilogx(omega, np.unwrap(np.angle(est)), "r")
    ax[1].set(xlabel="omega (rad/sample)", ylabel="phase (rad)")
    fig.tight_layout()
    fig.savefig(out / "datadriven_frf.png", dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="reduced size (the test)")
    p.add_argument("--out", default="studies/out/compare_laws", help="output folder")
    args = p.parse_args(argv)
    if args.quick:
        trials, samples, plant_names, noises = 4, 1200, ["pde"], [0.1]
    else:
        trials, samples, plant_names, noises = 10, 1200, list(plants()), [0.1, 0.0, 0.2]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows, finals, (loop, estimate, samples) = run_cases(trials, samples, plant_names, noises)
    figures(rows, finals, out, noises[0])
    if estimate is not None and estimate.markov is not None:
        frf_figure(loop, estimate, samples, out)
    keys = ["law", "plant", "noise", "final_rms", "peak_heat_flow", "trials_to_threshold"]
    keys += ["update_time", "needs"]
    with open(out / "table.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    doc = {"limits": LIMITS, "trials": trials, "samples": samples, "rows": rows}
    (out / "results.json").write_text(json.dumps(doc, indent=1))
    print(
        f"{'law':14s} {'plant':9s} {'noise':>5s} {'final RMS':>10s} {'peak |u|':>9s} "
        f"{'to 0.1 K':>8s} {'update':>9s}"
    )
    for r in rows:
        k = r["trials_to_threshold"]
        print(
            f"{r['law']:14s} {r['plant']:9s} {r['noise']:5.2f} {r['final_rms']:8.4f} K "
            f"{r['peak_heat_flow']:7.1f} W {('-' if k is None else str(k)):>8s} "
            f"{r['update_time'] * 1e3:7.1f} ms"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
