"""Figures of the MIMO design and trials (matplotlib, Agg backend, PNG files)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["figure_sigma", "figure_channels", "figure_rms", "figure_profiles"]

_DPI = 110


def _save(fig: plt.Figure, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=_DPI)
    plt.close(fig)
    return path


def _freq_hz(omega: np.ndarray, ts: float) -> np.ndarray:
    return np.asarray(omega) / (2 * np.pi * ts)


def figure_sigma(
    omega: np.ndarray,
    curves: Mapping[str, tuple[np.ndarray, np.ndarray]],
    path: Path,
    sample_time: float = 1.0,
) -> Path:
    """Largest singular value and spectral radius of ``Q (I - P L)`` over frequency.

    ``curves`` maps a design's name to (sigma_max, spectral radius) on ``omega`` (rad/sample).
    """
    fig, axes = plt.subplots(1, len(curves), figsize=(5.2 * len(curves), 3.8), sharey=True)
    axes = np.atleast_1d(axes)
    f = _freq_hz(omega[1:], sample_time)
    for ax, (name, (sv, rho)) in zip(axes, curves.items(), strict=True):
        ax.semilogx(f, sv[1:], label="largest singular value")
        ax.semilogx(f, rho[1:], "--", label="spectral radius")
        ax.axhline(1.0, color="k", lw=0.8)
        ax.set_title(f"{name}: max sigma = {sv.max():.4f}")
        ax.set_xlabel("frequency (Hz)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("Q(I - P L), coupled plant")
    axes[0].legend()
    return _save(fig, path)


def figure_channels(
    omega: np.ndarray, E: Mapping[str, np.ndarray], path: Path, sample_time: float = 1.0
) -> Path:
    """Per-channel ``|[Q (I - P L)]_jj|`` over frequency for each design (E: (K, m, m))."""
    fig, axes = plt.subplots(1, len(E), figsize=(5.2 * len(E), 3.8), sharey=True)
    axes = np.atleast_1d(axes)
    f = _freq_hz(omega[1:], sample_time)
    for ax, (name, e) in zip(axes, E.items(), strict=True):
        for j in range(e.shape[1]):
            ax.semilogx(f, np.abs(e[1:, j, j]), label=f"channel {j + 1}")
        ax.set_title(f"{name}: diagonal entries")
        ax.set_xlabel("frequency (Hz)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("|Q(I - P L)|_jj")
    axes[0].legend()
    return _save(fig, path)


def figure_rms(rms: np.ndarray, path: Path, threshold: float, title: str = "") -> Path:
    """RMS of the true tracking error per trial (rows) and channel (columns)."""
    fig, ax = plt.subplots(figsize=(6, 3.8))
    k = np.arange(1, rms.shape[0] + 1)
    for j in range(rms.shape[1]):
        ax.semilogy(k, rms[:, j], "o-", label=f"channel {j + 1}")
    ax.axhline(threshold, color="k", lw=0.8, ls=":", label=f"{threshold:g} K")
    ax.set_xlabel("trial")
    ax.set_ylabel("RMS error (K)")
    ax.set_title(title or "MIMO ILC: RMS per trial and channel")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    return _save(fig, path)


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
    for i, t in enumerate(instants):
        (line,) = ax.plot(z * 100, profiles[i], label=f"t = {t:g} s")
        ax.plot(sensors * 100, reference[i], "x", ms=9, mew=2, color=line.get_color())
    ax.set_xlabel("position along the rod (cm)")
    ax.set_ylabel("temperature (K, relative)")
    ax.set_title("last trial: profile (lines) and references at the sensors (x)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)
