"""Figures of a channel set's design and trials, for any number of channels (PNG files).

The largest singular value (and the others) and the spectral radius of ``Q (I - P L)``
over frequency, its diagonal entries, the RMS per trial and channel, and the profile
along the rod: with one channel the singular value, the spectral radius and the
diagonal entry are ``|Q (1 - P L)|`` of the paper's figures; with four, the coupled
4x4 plant's. Drawn in the one style (:mod:`workbench.core.figstyle`); every channel
keeps its own colour and line style, and curves that coincide are named under the figure.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..core import defaults, figstyle
from ..core.figstyle import plt

if TYPE_CHECKING:
    from ..design import Design
    from ..model.analysis import DesignModel
    from ..runner.records import Trial, TrialRun
    from ..signals.reference import MimoReference

__all__ = [
    "figure_sigma",
    "figure_channels",
    "figure_rms",
    "figure_profiles",
    "design_figures",
    "trial_figures",
    "rod_profiles",
    "PROFILE_INSTANTS",
]

#: The instants of the profile figure, as shares of the trial: two while segments 1 and 2
#: are heated (rising, plateau), two while 3 and 4 are (the default reference).
PROFILE_INSTANTS = (0.2, 0.35, 0.7, 0.85)

_DPI = 110


def _save(fig: plt.Figure, path: Path, text: str = "") -> Path:
    """Write the figure in the one style (:mod:`workbench.core.figstyle`), ``text`` under it."""
    figstyle.note(fig, text)
    return figstyle.save(fig, path, dpi=_DPI)


def _panels(count: int, omega: np.ndarray, ts: float) -> tuple[plt.Figure, Any, np.ndarray]:
    """One panel a design side by side on one y axis, and the frequencies but 0 in Hz."""
    fig, axes = plt.subplots(1, count, figsize=(5.2 * count, 3.8), sharey=True)
    return fig, np.atleast_1d(axes), np.asarray(omega[1:]) / (2 * np.pi * ts)


def _axes(axes: np.ndarray, ylabel: str) -> None:
    """Frequency axes, grids, the y label on the first panel and the legend beside the last."""
    for ax in axes:
        ax.set_xlabel("frequency (Hz)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel(ylabel)
    figstyle.legend_outside(axes[-1])


def figure_sigma(
    omega: np.ndarray,
    curves: Mapping[str, tuple[np.ndarray, np.ndarray]],
    path: Path,
    sample_time: float = 1.0,
) -> Path:
    """Singular values and spectral radius of ``Q (I - P L)`` over frequency, one panel a design.

    ``curves`` maps a design's name to (singular values, spectral radius) on
    ``omega`` (rad/sample): the singular values as (K, m), largest first, or
    the largest alone as (K,).
    """
    fig, axes, f = _panels(len(curves), omega, sample_time)
    largest, others, radius = figstyle.COLORS[0], "0.55", figstyle.COLORS[1]
    for ax, (name, (sv, rho)) in zip(axes, curves.items(), strict=True):
        sv = np.asarray(sv).reshape(len(omega), -1)
        ax.semilogx(f, sv[1:, 0], lw=2.4, color=largest, label="largest singular value")
        for j in range(1, sv.shape[1]):
            label = "other singular values" if j == 1 else None
            ax.semilogx(f, sv[1:, j], lw=0.9, color=others, label=label)
        ax.semilogx(f, rho[1:], "--", lw=1.3, color=radius, label="spectral radius")
        ax.axhline(1.0, **figstyle.reference(label="1: limit of monotonic convergence"))
        ax.set_title(f"{name}: max sigma = {sv[:, 0].max():.4f}", fontsize=9)
    _axes(axes, "sigma, rho of Q(I - P L) (1)")
    return _save(
        fig,
        path,
        "Where the spectral radius (dashed) meets the largest singular value, it lies on it.",
    )


def figure_channels(
    omega: np.ndarray, E: Mapping[str, np.ndarray], path: Path, sample_time: float = 1.0
) -> Path:
    """Per-channel ``|[Q (I - P L)]_jj|`` over frequency for each design (E: (K, m, m)).

    Channels whose curves coincide (1 and 4, 2 and 3 of the symmetric rod) are drawn
    dashed with markers over a wider line and named under the figure.
    """
    fig, axes, f = _panels(len(E), omega, sample_time)
    notes = []
    for ax, (name, e) in zip(axes, E.items(), strict=True):
        m = e.shape[1]
        ax.set_xscale("log")
        text = figstyle.plot_family(
            ax,
            f,
            [np.abs(e[1:, j, j]) for j in range(m)],
            [f"channel {j + 1}" for j in range(m)],
            logy=False,
        )
        if text:
            notes.append((name, text))
        ax.set_title(f"{name}: diagonal entries", fontsize=9)
    _axes(axes, "|Q(I - P L)|_jj (1)")
    if len({t for _, t in notes}) == 1 and len(notes) == len(E):
        said = f"Both panels: {notes[0][1]}"  # one sentence where the panels agree
    else:
        said = " ".join(f"{name}: {t}" for name, t in notes)
    return _save(fig, path, said)


def figure_rms(rms: np.ndarray, path: Path, threshold: float, title: str = "") -> Path:
    """RMS of the true tracking error per trial (rows) and channel (columns; one: (K,))."""
    rms = np.asarray(rms).reshape(len(rms), -1)
    fig, ax = plt.subplots(figsize=(6, 3.8))
    ax.set_yscale("log")
    k = np.arange(1, rms.shape[0] + 1)
    text = figstyle.plot_family(
        ax,
        k,
        [rms[:, j] for j in range(rms.shape[1])],
        [f"channel {j + 1}" for j in range(rms.shape[1])],
        marker="o",
        markersize=4,
    )
    ax.axhline(threshold, **figstyle.reference(label=f"threshold {threshold:g} K"))
    ax.set_xlabel("trial k (1)")
    ax.set_ylabel("RMS of the true error (K)")
    ax.set_xticks(k)
    ax.set_title(title or "ILC: RMS per trial and channel", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    figstyle.legend_outside(ax)
    return _save(fig, path, text)


def figure_profiles(
    z: np.ndarray,
    profiles: np.ndarray,
    instants: Sequence[float],
    sensors: np.ndarray,
    reference: np.ndarray,
    path: Path,
) -> Path:
    """Temperature along the rod at a few instants against the references at the sensors.

    ``reference`` is (len(instants), m) at the sensor positions ``sensors`` (m).
    """
    fig, ax = plt.subplots(figsize=(6.4, 4))
    for style, i, t in zip(
        figstyle.palette(len(instants)), range(len(instants)), instants, strict=True
    ):
        ax.plot(z * 100, profiles[i], label=f"t = {t:g} s", **style)
        ax.plot(sensors * 100, reference[i], "x", ms=9, mew=2, color=style["color"])
    ax.set_xlabel("position along the rod (cm)")
    ax.set_ylabel("temperature, relative (K)")
    ax.set_title("last trial: profile (lines) and references at the sensors (x)", fontsize=9)
    ax.grid(True, alpha=0.3)
    figstyle.legend_outside(ax)
    return _save(fig, path)


def design_figures(design: Design, folder: Path, points: int = 4000) -> dict[str, Path]:
    """The coupled (``sigma``) and per-channel (``channels``) figures of a design.

    Its L and, if it has one, the decentralised baseline, on ``points``
    frequencies in [0, pi].
    """
    omega = np.linspace(0, np.pi, points)
    ts = design.problem.sample_time
    errors = {name: design.problem.error_map(t, omega) for name, t in design.taps().items()}
    curves = {
        name: (np.linalg.svd(E, compute_uv=False), np.abs(np.linalg.eigvals(E)).max(axis=1))
        for name, E in errors.items()
    }
    folder = Path(folder)
    return {
        "sigma": figure_sigma(omega, curves, folder / "mimo_sigma.png", ts),
        "channels": figure_channels(omega, errors, folder / "mimo_channels.png", ts),
    }


def trial_figures(
    run: TrialRun,
    reference: MimoReference,
    model: DesignModel,
    folder: Path,
    disturbance_segment: int | None = None,
    instants: Sequence[float] = PROFILE_INSTANTS,
) -> dict[str, Path]:
    """RMS per trial and channel (``rms``) and the profile along the rod (``profile``).

    Parameters
    ----------
    run : TrialRun
        The trials; the profile is that of the last one.
    reference : MimoReference
        Its references (one column a channel).
    model : DesignModel
        The design model (rod, heated segments, sensors).
    folder : Path
        Where the PNG files go.
    disturbance_segment : int, optional
        The segment of the disturbing heat flow (replayed with the trial's inputs).
    instants : sequence of float
        Instants of the profile, as shares of the trial in [0, 1].
    """

    folder = Path(folder)
    files = {"rms": figure_rms(run.metric("rms"), folder / "mimo_rms.png", run.settings.threshold)}
    p, ts = reference.samples, reference.sample_time
    idx = sorted({min(int(round(p * f)), p - 1) for f in instants})
    times = [i * ts for i in idx]
    rod = model.rod
    z, profiles = rod_profiles(
        rod, run.trials[-1], times, model.input_segments, disturbance_segment
    )
    sensors = (np.array(model.output_segments) - 0.5) * rod.segment_length
    files["profile"] = figure_profiles(
        z, profiles, times, sensors, reference.values[idx], folder / "mimo_profile.png"
    )
    return files


def rod_profiles(
    rod: object,
    trial: Trial,
    instants: Sequence[float],
    input_segments: Sequence[int],
    disturbance_segment: int | None = None,
    cells_per_segment: int = defaults.PDE_CELLS_PER_SEGMENT,
) -> tuple[np.ndarray, np.ndarray]:
    """The temperature along the rod at ``instants`` (s) of a trial, from the applied inputs.

    The trial's applied heat flows and ambient temperature are replayed on the
    finite-volume model of the PDE (:class:`workbench.plants.pde.FiniteVolume`,
    with the ``pde`` plant's cells by default, so that on that plant the profile
    passes through the true sensor readings), which gives the temperature of
    every cell, not only at the sensors.

    Returns
    -------
    z : ndarray, shape (n,)
        Cell centres, m.
    theta : ndarray, shape (len(instants), n)
        Temperatures, K.
    """
    from ..plants.model import zoh
    from ..plants.pde import FiniteVolume

    fv = FiniteVolume(cells_per_segment)
    a, b, _ = fv.matrices(rod)  # type: ignore[arg-type]
    sig = trial.signals
    t = sig["time"]
    ts = float(t[1] - t[0]) if t.size > 1 else 1.0
    ad, bd = zoh(a, b, ts)
    segs = b.shape[1] - 1
    inputs = np.zeros((t.size, segs + 1))
    u = np.asarray(sig["u"]).reshape(t.size, -1)  # one channel: (P,)
    for j, seg in enumerate(input_segments):
        inputs[:, seg - 1] += u[:, j]
    if disturbance_segment is not None:
        inputs[:, disturbance_segment - 1] += sig["disturbance_heat_flow"]
    inputs[:, segs] = sig["theta_a"]
    want = sorted({int(round(s / ts)) for s in instants if 0 <= s / ts < t.size})
    x = np.zeros(a.shape[0])
    out = []
    for i in range(t.size):
        if i in want:
            out.append(x.copy())
        x = ad @ x + bd @ inputs[i]
    n = a.shape[0]
    z = (np.arange(n) + 0.5) * rod.length / n  # type: ignore[attr-defined]
    return z, np.array(out)
