"""Designs (ii), (iii) and the robust design side by side on the same held-out rods.

What the robustness study of the robust design (``studies/robustness_robust.py``) and
the robust section of ``workbench reproduce --robust`` (:mod:`workbench.report.robust`)
both measure, written once:

* :func:`rod_trials`: trials of a design on the ``pde`` plant of a rod other than the
  design's (the truth rod), with the design and the inner loop on the nominal rod; an
  interlock stops the rod's trials and the completed ones are kept;
* :func:`trial_summary`: per design, the rods below the RMS threshold by the last
  trial and the median trials to reach it;
* :func:`comparison_figures`: the histogram of the margins ``sup_w |Q (1 - P L)|``
  on the held-out rods and the envelope of the RMS error over the trials, in the
  workbench's figure style (the sweep's :func:`~workbench.sweep.figures.draw_histogram`
  and :func:`~workbench.sweep.figures.draw_envelope`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.ticker import MaxNLocator

from ..core import defaults, figstyle
from ..core.errors import PlantFault
from ..model.rod import Rod
from .figures import draw_envelope, draw_histogram

__all__ = ["NAMES", "rod_trials", "first_below", "trial_summary", "comparison_figures"]

#: How tables and figures name the designs, in their order.
NAMES = {"hinf-bounded": "(ii) hinf-bounded", "proposed": "(iii) proposed", "robust": "robust"}


def rod_trials(
    loop: Any,
    qfilter: Any,
    learning: Any,
    rod: Rod,
    reference: Any,
    disturbances: Any,
    settings: Any,
    *,
    say: Callable[[str], None] | None = None,
) -> np.ndarray:
    """RMS of the true error (K) per trial on the ``pde`` plant of ``rod``.

    Parameters
    ----------
    loop : InnerLoop
        The nominal inner loop (designed on the nominal rod, as on the rig).
    qfilter, learning : QFilter, LearningFilter
        The design's Q-filter and L.
    rod : Rod
        The truth rod of the plant.
    reference : Reference
        The reference of the trials (its sample time, s, is the plant's).
    disturbances : DisturbanceSettings
        Noise, disturbing heat flow and ambient drift of the trials.
    settings : TrialSettings
        Number of trials, limits, threshold.
    say : callable, optional
        Told (one line) when an interlock stops the rod's trials.

    Returns
    -------
    numpy.ndarray
        ``settings.trials`` values, K; NaN from the trial an interlock (a command
        beyond the plant's limit) stopped on.
    """
    from ..plants import make_plant
    from ..runner.trials import run_trials

    done: list = []  # the completed trials, kept if a later one stops (as the sweep's task)
    try:
        run_trials(
            make_plant("pde", rod=rod, sample_time=reference.sample_time),
            loop, qfilter, learning, reference, disturbances, settings,
            progress=lambda trial, total: done.append(trial),
        )  # fmt: skip
    except PlantFault as exc:  # an interlock: the rod's trials stop there
        if say is not None:
            say(f"  trials stop in trial {len(done) + 1}: {' '.join(str(exc).split())[:120]}")
    rms = np.full(settings.trials, np.nan)
    rms[: len(done)] = [float(t.metrics["rms"]) for t in done]
    return rms


def first_below(rms: np.ndarray, threshold: float = defaults.RMS_THRESHOLD) -> float:
    """The first trial (from 1) whose RMS is below ``threshold`` (K); NaN if none is."""
    below = np.flatnonzero(np.nan_to_num(rms, nan=np.inf) < threshold)
    return float(below[0] + 1) if below.size else float("nan")


def trial_summary(rms: np.ndarray, threshold: float = defaults.RMS_THRESHOLD) -> dict[str, object]:
    """What the trials of one design on several rods show.

    Parameters
    ----------
    rms : numpy.ndarray
        ``(rods, trials)`` RMS of the true error, K (NaN where a rod's trials stopped).
    threshold : float
        RMS threshold, K.

    Returns
    -------
    dict
        ``trials_rods``; ``below_by_last_trial`` (rods whose last trial is below the
        threshold); ``median_trials_to_threshold`` (over the rods that reach it; None
        if none does); ``never_below``; ``final_rms_max`` (K); ``trials_stopped``.
    """
    rms = np.atleast_2d(rms)
    first = np.array([first_below(r, threshold) for r in rms])
    reached = first[np.isfinite(first)]
    last = rms[:, -1]
    return {
        "trials_rods": len(first),
        "below_by_last_trial": int(np.sum(np.nan_to_num(last, nan=np.inf) < threshold)),
        "median_trials_to_threshold": float(np.median(reached)) if reached.size else None,
        "never_below": int(first.size - reached.size),
        "final_rms_max": float(np.nanmax(last)) if np.isfinite(last).any() else None,
        "trials_stopped": int(np.sum(np.isnan(last))),
    }


def comparison_figures(
    out: Path,
    margins: Mapping[str, np.ndarray],
    rms: Mapping[str, np.ndarray],
    threshold: float = defaults.RMS_THRESHOLD,
) -> dict[str, Path]:
    """The margin histogram and the RMS envelope, in the workbench's figure style.

    Parameters
    ----------
    out : Path
        Folder of ``margin_histogram.png`` and ``rms_envelope.png``.
    margins : mapping of str to numpy.ndarray
        Per design (keys of :data:`NAMES`), its margin on every held-out rod (1).
    rms : mapping of str to numpy.ndarray
        Per design, ``(rods, trials)`` RMS of the true error on ``pde``, K (empty: no
        envelope).
    threshold : float
        RMS threshold drawn in the envelope, K.

    Returns
    -------
    dict of str to Path
        ``histogram`` and (with trials) ``envelope``.
    """
    styles = dict(zip(NAMES, figstyle.palette(len(NAMES)), strict=True))  # one colour a design
    files: dict[str, Path] = {}
    names = list(margins)
    if names:
        rods = len(margins[names[0]])
        fig, ax = figstyle.plt.subplots(figsize=(6.4, 4.4))
        labels = []
        for name in names:
            m = margins[name]
            unstable = int(np.sum(~np.isfinite(m)))
            labels.append(f"{NAMES[name]}: {int(np.sum(m < 1))} of {m.size} below 1"
                          + (f", {unstable} unstable" if unstable else ""))  # fmt: skip
        draw_histogram(
            ax, [margins[n] for n in names], labels, styles=[styles[n] for n in names],
            bins=60 if rods >= 100 else 20, threshold=1.0,
            threshold_label="1 (monotonic convergence below)",
            xlabel="margin sup_w |Q (1 - P L)|, all frequencies (1)", ylabel="rods (1)",
        )  # fmt: skip
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))  # counts of rods
        ax.grid(True, which="both", alpha=0.3)
        ax.set_title(f"Convergence margin of each design on the same {rods} held-out rods",
                     fontsize=9)  # fmt: skip
        files["histogram"] = figstyle.save(fig, out / "margin_histogram.png")
    names = [n for n in rms if np.size(rms[n])]
    if names:
        first = np.atleast_2d(rms[names[0]])
        k = np.arange(1, first.shape[1] + 1)
        fig, ax = figstyle.plt.subplots(figsize=(6.4, 4.4))
        note = draw_envelope(
            ax, k, [np.atleast_2d(rms[n]) for n in names], [NAMES[n] for n in names],
            styles=[styles[n] for n in names], threshold=threshold, ylabel="RMS error (K)",
            rows="rods",
        )  # fmt: skip
        ax.grid(True, which="both", alpha=0.3)
        ax.set_title(f"RMS error per trial on the pde plant of the first {first.shape[0]} rods",
                     fontsize=9)  # fmt: skip
        figstyle.note(fig, note)
        files["envelope"] = figstyle.save(fig, out / "rms_envelope.png")
    return files
