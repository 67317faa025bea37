"""Study: the learning laws of :mod:`workbench.laws` side by side (issue 13).

Every law runs against the ``pde`` plant with the Section V protocol (0.1 K
noise, the Peltier disturbance from trial 5, the ambient drift, actuator
limits [-20, 40] W), and against two perturbed rods (alpha and lambda both
+20 %, both -20 %) where the design model is wrong. The paper's law uses design
(iii) on the nominal model; the data-driven law starts with no model.

Output (``--out``, default ``studies/out/compare_laws``):

* ``table.csv``: per law and plant, the final RMS, the peak heat flow, the
  first trial below 0.1 K, the update's compute time per trial, what the law
  needs from the user;
* ``noise.csv`` and ``noise_sensitivity.png``: on ``pde``, the RMS after the
  last trial (10) against the noise level (0 to 0.4 K), every law;
* ``constrained.csv``: the constrained law's must-show, on ``pde`` with the
  protocol and limits [-20, 9] W that the unconstrained norm-optimal law wants
  to exceed: the constrained law (margin 2 W) against norm-optimal clipped by
  the same limits, the largest demand beyond a limit and the saturated samples
  in the trials the laws command (2 to 10), and the final RMS;
* ``rms_per_trial.png``: RMS per trial of every law on ``pde`` (log scale, as Fig. 8);
* ``final_input.png``: the final ILC input v of each law on ``pde`` against time;
* ``datadriven_frf.png``: the data-driven law's estimate of P_wy with its
  uncertainty bound W, against the exact sampled PDE response of the inner
  loop (:mod:`workbench.sweep.truth`: the rod's modal series, ZOH mode by
  mode) and the design model's, on the three rods;
* ``results.json``: all of it.

Progress: a line per run of trials on stderr, with the time since the start.

Run ``python studies/compare_laws.py [--quick] [--out DIR]``. The full study
runs 7 laws x (3 rods + 4 further noise levels) x 10 trials of 1200 samples
plus the constrained case: about 90 s on the project's 2-core machine (82 s
measured, loaded by other work). ``--quick`` runs every case at a reduced size: 4
trials on each rod, one trial at each noise level, and the constrained case in
full (what the test suite runs).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import sys
import time
from pathlib import Path

from workbench.steps import Steps

STEPS = Steps()  # before the heavy imports: the first line does not wait for them

import numpy as np  # noqa: E402

from workbench import figstyle  # noqa: E402
from workbench.design import DesignProblem, DesignSettings, solve  # noqa: E402
from workbench.disturbances import DisturbanceSettings  # noqa: E402
from workbench.innerloop import InnerLoop  # noqa: E402
from workbench.laws import LAWS, LawContext, make_law  # noqa: E402
from workbench.plants import make_plant  # noqa: E402
from workbench.reference import default_reference  # noqa: E402
from workbench.rod import Rod  # noqa: E402
from workbench.sweep.truth import exact_plant, loop_response  # noqa: E402
from workbench.trials import TrialSettings, run_trials  # noqa: E402

#: What each law asks of the user.
NEEDS = {
    "paper": "the model, the design (38) of L and Q",
    "p-type": "a gain and a shift (no model)",
    "inverse-model": "the model, a gain, preview and regularisation",
    "norm-optimal": "the model, weights on error and input change",
    "gradient": "the model, a step (relative to 1/||g||_1^2 >= 1/||G||^2)",
    "constrained": "the model, weights, the actuator limits, a margin (a QP solver)",
    "data-driven": "no model: excitation trials (amplitude), a confidence level, g",
}
#: Actuator limits of the study, W.
LIMITS = (-20.0, 40.0)
#: Limits of the constrained must-show (the unconstrained law wants more), W.
TIGHT = (-20.0, 9.0)
#: The constrained law's margin in the study, W (noise and model error move the demand).
MARGIN = 2.0
#: Noise levels of the sensitivity study, K.
NOISES: tuple[float, ...] = (0.0, 0.05, 0.1, 0.2, 0.4)
THRESHOLD = TrialSettings().threshold
SAMPLES = 1200
#: Where the study writes unless told (covered by the repository's .gitignore).
DEFAULT_OUT = Path(__file__).resolve().parent / "out" / "compare_laws"


class _Timed:
    """A law whose updates are timed (the runner sees the same law)."""

    def __init__(self, law):
        self.law, self.name, self.needs, self.times = law, law.name, law.needs, []
        if hasattr(law, "restore"):
            self.restore = law.restore

    def next_input(self, signals):
        t0 = time.perf_counter()
        out = self.law.next_input(signals)
        self.times.append(time.perf_counter() - t0)
        return out

    def describe(self):
        return self.law.describe()


def plants():
    rod = Rod.paper()

    def scaled(f):
        return dataclasses.replace(
            rod, convection=f * rod.convection, conductivity=f * rod.conductivity
        )

    return {"pde": rod, "pde +20%": scaled(1.2), "pde -20%": scaled(0.8)}


def _params(name):
    return {"margin": MARGIN} if name == "constrained" else {}


class Study:
    """The design, the reference and the runs of the study."""

    def __init__(self, trials, samples=SAMPLES, seed=1):
        self.loop = InnerLoop.paper()
        self.problem = DesignProblem.from_loop(self.loop, DesignSettings(method="proposed"))
        self.learning = solve(self.problem).learning_filter
        self.reference = default_reference(samples)
        self.trials, self.samples, self.seed = trials, samples, seed
        self.rods = plants()

    def run(self, name, plant, noise, limits=LIMITS, trials=None):
        settings = TrialSettings(trials=trials or self.trials, u_min=limits[0], u_max=limits[1])
        ctx = LawContext(
            self.loop, self.samples, settings.limits, self.problem.qfilter, self.learning
        )
        law = make_law(name, ctx, _params(name))
        timed = _Timed(law)
        run = run_trials(
            make_plant("pde", rod=self.rods[plant]),
            self.loop,
            self.problem.qfilter,
            self.learning,
            self.reference,
            DisturbanceSettings(noise_std=noise, seed=self.seed),
            settings,
            law=timed,
        )
        STEPS(
            f"{name} on {plant}, noise {noise:g} K, limits {list(limits)} W: "
            f"{len(run.trials)} trials, final RMS {run.metric('rms')[-1]:.4f} K"
        )
        return law, run, timed.times


def _row(name, plant, noise, run, times):
    rms = run.metric("rms")
    return {
        "law": name,
        "plant": plant,
        "noise": noise,
        "rms": rms.tolist(),
        "final_rms": float(rms[-1]),
        "peak_heat_flow": float(run.metric("max_abs_u").max()),
        "trials_to_threshold": run.trials_to_threshold,
        "update_time": float(np.mean(times)) if times else 0.0,
        "update_time_max": float(np.max(times)) if times else 0.0,
        "needs": NEEDS[name],
    }


def run_cases(study, plant_names, noises, noise_trials=None):
    """Every law on every rod at 0.1 K, and on pde at every noise level (``noise_trials``
    trials each; by default the study's, the 0.1 K run on pde then serving both)."""
    rows, noise_rows, finals, estimates = [], [], {}, {}
    for name in LAWS:
        for plant in plant_names:
            law, run, times = study.run(name, plant, 0.1)
            rows.append(_row(name, plant, 0.1, run, times))
            if plant == "pde":
                finals[name] = run.trials[-1].signals["v"]
                if noise_trials is None:
                    noise_rows.append(rows[-1])
            if name == "data-driven":
                estimates[plant] = law
        for noise in noises:
            if noise != 0.1 or noise_trials is not None:
                _, run, times = study.run(name, "pde", noise, trials=noise_trials)
                noise_rows.append(_row(name, "pde", noise, run, times))
    noise_rows.sort(key=lambda r: (list(LAWS).index(r["law"]), r["noise"]))
    return rows, noise_rows, finals, estimates


def constrained_case(study, trials=10):
    """The constrained law and norm-optimal clipped by the same tight limits, on pde."""
    lo, hi = TIGHT
    out = []
    for name in ("constrained", "norm-optimal"):
        _, run, _ = study.run(name, "pde", 0.1, limits=TIGHT, trials=trials)
        commanded = run.trials[1:]  # trial 1 is v = 0: the feedback alone, not the law
        beyond = max(
            max(float(t.signals["u_demand"].max()) - hi, lo - float(t.signals["u_demand"].min()))
            for t in commanded
        )
        out.append(
            {
                "law": name if name == "constrained" else "norm-optimal, clipped",
                "limits": list(TIGHT),
                "margin": MARGIN if name == "constrained" else 0.0,
                "max_beyond_limits": max(beyond, 0.0),
                "saturated_samples": int(sum(t.metrics["saturated"] for t in commanded)),
                "rms": run.metric("rms").tolist(),
                "final_rms": float(run.metric("rms")[-1]),
            }
        )
    con, clip = out
    verdict = {
        "never_beyond_limits": con["max_beyond_limits"] == 0.0,
        "lower_final_rms_than_clipped": con["final_rms"] < clip["final_rms"],
    }
    return out, verdict


def _lines(ax, x, ys, labels, **common):
    """The laws in distinct styles (coincident ones shown and returned as a sentence)."""
    return figstyle.plot_family(ax, x, ys, labels, **common)


def figures(rows, noise_rows, finals, out, ts):
    plt = figstyle.plt
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.set_yscale("log")
    pde = [r for r in rows if r["plant"] == "pde"]
    text = _lines(
        ax,
        [np.arange(1, len(r["rms"]) + 1) for r in pde],
        [r["rms"] for r in pde],
        [r["law"] for r in pde],
        marker="o",
        markersize=4,
    )
    ax.axhline(THRESHOLD, **figstyle.reference(label=f"threshold {THRESHOLD:g} K"))
    ax.set(
        xlabel="trial k (1)",
        ylabel="RMS of the true error (K)",
        title="pde, Section V protocol (noise 0.1 K, disturbance from trial 5, drift, limits)",
    )
    ax.title.set_fontsize(9)
    ax.grid(True, which="both", alpha=0.3)
    figstyle.legend_outside(ax)
    figstyle.note(fig, text)
    figstyle.save(fig, out / "rms_per_trial.png")

    fig, ax = plt.subplots(figsize=(7, 4))
    text = _lines(
        ax, [np.arange(v.size) * ts for v in finals.values()], list(finals.values()), list(finals)
    )
    ax.set(xlabel="time (s)", ylabel="final ILC input v (K)", title="pde, last trial")
    ax.title.set_fontsize(9)
    ax.grid(True, alpha=0.3)
    figstyle.legend_outside(ax)
    figstyle.note(fig, text)
    figstyle.save(fig, out / "final_input.png")

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.set_yscale("log")
    series = [
        sorted((r["noise"], r["final_rms"]) for r in noise_rows if r["law"] == n) for n in LAWS
    ]
    text = _lines(
        ax,
        [np.array([p[0] for p in pts]) for pts in series],
        [np.array([p[1] for p in pts]) for pts in series],
        list(LAWS),
        marker="o",
        markersize=4,
    )
    ax.axhline(THRESHOLD, **figstyle.reference(label=f"threshold {THRESHOLD:g} K"))
    trials = len(noise_rows[0]["rms"])
    ax.set(
        xlabel="measurement noise std (K)",
        ylabel=f"RMS after trial {trials} (K)",
        title="pde, Section V protocol: sensitivity to noise",
    )
    ax.title.set_fontsize(9)
    ax.grid(True, which="both", alpha=0.3)
    figstyle.legend_outside(ax)
    figstyle.note(fig, text)
    figstyle.save(fig, out / "noise_sensitivity.png")


def exact_pwy(loop, rod, omega):
    """The inner loop's w -> y response around the exact sampled PDE of ``rod``."""
    plant = exact_plant(rod, loop.model.input_segment, loop.model.output_segment)
    return loop_response(loop, plant.response(omega), omega)


def frf_figure(study, estimates, out):
    """The data-driven estimates of P_wy (+- W) against the exact PDE response; the
    numbers: max relative error in Q's pass band and the fraction of it inside W."""
    omega = np.logspace(-3.5, np.log10(np.pi), 400)
    loop = study.loop
    model = loop.Pwy(omega / loop.model.sample_time)
    fig, axes = figstyle.plt.subplots(
        2,
        len(estimates),
        figsize=(4.2 * len(estimates), 6),
        squeeze=False,
        sharex=True,
        sharey="row",
    )
    c = figstyle.COLORS
    summary = {}
    for col, (plant, law) in enumerate(estimates.items()):
        exact = exact_pwy(loop, study.rods[plant], omega)
        est = law.response(omega)[0]
        w = law.uncertainty(omega)
        ax = axes[0, col]
        ax.loglog(omega, np.abs(exact), color=c[6], lw=2.2, label="exact PDE (modal, ZOH)")
        ax.loglog(omega, np.abs(model), "--", color=c[0], lw=1.2, label="design model")
        ax.loglog(omega, np.abs(est), color=c[1], lw=1.0, label="estimate from the trials")
        ax.fill_between(
            omega,
            np.maximum(np.abs(est) - w, 1e-6),
            np.abs(est) + w,
            color=c[1],
            alpha=0.2,
            label="estimate +- W",
        )
        ax.set(title=plant, ylim=(1e-5, 2))
        ax.title.set_fontsize(9)
        ax.grid(True, which="both", alpha=0.3)
        if col == 0:
            ax.set_ylabel("|P_wy| (1)")
        ax = axes[1, col]
        ax.semilogx(omega, np.unwrap(np.angle(exact)), color=c[6], lw=2.2, label="exact PDE")
        ax.semilogx(omega, np.unwrap(np.angle(est)), color=c[1], lw=1.0, label="estimate")
        ax.set(xlabel="omega (rad/sample)")
        ax.grid(True, which="both", alpha=0.3)
        if col == 0:
            ax.set_ylabel("phase (rad)")
        q = law.qfilter.response(omega)
        band = q >= 0.5
        err = np.abs(est - exact)[band]
        summary[plant] = {
            "max_rel_error_passband": float(np.max(err / np.abs(exact[band]))),
            "inside_W_passband": float(np.mean(err <= w[band])),
            "gamma": law.gamma,
            "true_factor": float(np.max(np.abs(q * (1 - exact * law.learning.response(omega))))),
            "left_out_pairs": list(law.left_out),
            "redesigns": int(sum(bool(e["redesigned"]) for e in law.log)),
        }
    figstyle.legend_outside(axes[0, -1])
    figstyle.note(fig, "The estimate (thin) is drawn over the exact response (wide, black).")
    figstyle.save(fig, out / "datadriven_frf.png")
    return summary


def _write_csv(path, rows, keys):
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="reduced size (the test)")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output folder")
    args = p.parse_args(argv)
    noises: tuple[float, ...]
    noise_trials = None
    if args.quick:  # every case (law, rod, noise level): 4 trials on the rods, 1 per noise level
        trials, plant_names, noises, noise_trials = 4, list(plants()), NOISES, 1
    else:
        trials, plant_names, noises = 10, list(plants()), NOISES
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    study = Study(trials)
    rows, noise_rows, finals, estimates = run_cases(study, plant_names, noises, noise_trials)
    con_rows, verdict = constrained_case(study)
    figures(rows, noise_rows, finals, out, study.loop.model.sample_time)
    frf = frf_figure(study, estimates, out)
    keys = ["law", "plant", "noise", "final_rms", "peak_heat_flow", "trials_to_threshold"]
    keys += ["update_time", "update_time_max", "needs"]
    _write_csv(out / "table.csv", rows, keys)
    _write_csv(out / "noise.csv", noise_rows, ["law", "noise", "final_rms", "trials_to_threshold"])
    ckeys = ["law", "limits", "margin", "max_beyond_limits", "saturated_samples", "final_rms"]
    _write_csv(out / "constrained.csv", con_rows, ckeys)
    seconds = time.perf_counter() - start
    doc = {
        "limits": LIMITS,
        "trials": trials,
        "samples": study.samples,
        "rows": rows,
        "noise": noise_rows,
        "constrained": {"rows": con_rows, "verdict": verdict},
        "datadriven_frf": frf,
        "seconds": seconds,
    }
    (out / "results.json").write_text(json.dumps(doc, indent=1))

    print(f"limits {LIMITS} W, {trials} trials of {study.samples} samples, seed {study.seed}")
    print(
        f"{'law':14s} {'plant':9s} {'final RMS':>10s} {'peak |u|':>9s} "
        f"{'to 0.1 K':>8s} {'update':>9s}  needs"
    )
    for r in rows:
        k = r["trials_to_threshold"]
        print(
            f"{r['law']:14s} {r['plant']:9s} {r['final_rms']:8.4f} K "
            f"{r['peak_heat_flow']:7.1f} W {('-' if k is None else str(k)):>8s} "
            f"{r['update_time'] * 1e3:7.1f} ms  {r['needs']}"
        )
    levels = sorted({r["noise"] for r in noise_rows})
    print(f"\nRMS after trial {trials} on pde against the noise level (K):")
    print(f"{'law':14s} " + " ".join(f"{n:7.2f}" for n in levels))
    for name in LAWS:
        vals = {r["noise"]: r["final_rms"] for r in noise_rows if r["law"] == name}
        print(f"{name:14s} " + " ".join(f"{vals[n]:7.3f}" for n in levels))
    print(f"\nconstrained must-show on pde, limits {list(TIGHT)} W (trials 2-10):")
    print(f"{'law':22s} {'beyond limits':>13s} {'saturated':>9s} {'final RMS':>10s}")
    for r in con_rows:
        print(
            f"{r['law']:22s} {r['max_beyond_limits']:11.3f} W {r['saturated_samples']:9d} "
            f"{r['final_rms']:8.4f} K"
        )
    print(
        "never commands beyond the limits: "
        + ("yes" if verdict["never_beyond_limits"] else "NO")
        + "; lower final RMS than the clipped unconstrained law: "
        + ("yes" if verdict["lower_final_rms_than_clipped"] else "NO")
    )
    print("\ndata-driven estimate against the exact PDE response (Q >= 0.5):")
    for plant, s in frf.items():
        print(
            f"{plant:9s} max rel. error {s['max_rel_error_passband']:.3f}, inside W "
            f"{s['inside_W_passband']:.0%}, robust bound gamma {s['gamma']:.3f}, "
            f"true max|Q(1-PL)| {s['true_factor']:.3f}, pairs left out {s['left_out_pairs']}"
        )
    print(f"\n{seconds:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
