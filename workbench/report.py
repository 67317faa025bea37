"""The report of a reproduction: Figs. 3 to 8 of the paper and the comparison table.

Figures are drawn with matplotlib's Agg backend (no display needed) and saved
as PNG files in ``figures/``; ``report.html`` embeds them (base64), so the one
file can be mailed or archived. Every axis carries its quantity and unit.
"""

from __future__ import annotations

import base64
import html
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after choosing the backend)
import numpy as np  # noqa: E402
from matplotlib.ticker import LogLocator  # noqa: E402

__all__ = [
    "figure_pwy",
    "figure_qfilter",
    "figure_design",
    "figure_reference",
    "figure_rms",
    "write_report",
]

#: Line styles of the designs, as in the paper (Fig. 6: (ii) gray, (iii) black dashed).
STYLES = {
    "i": {"color": "black", "linestyle": "-", "label": "(i) H-inf"},
    "ii": {"color": "0.55", "linestyle": "-", "label": "(ii) H-inf, bounded |L|"},
    "iii": {"color": "black", "linestyle": "--", "label": "(iii) proposed (38)"},
}

_DPI = 150


def _frequencies(sample_time: float, n: int = 2000) -> np.ndarray:
    """Log-spaced frequencies from 1e-4 Hz to the Nyquist frequency, Hz."""
    return np.logspace(-4, np.log10(0.5 / sample_time), n)


def _save(
    fig: plt.Figure,
    path: Path,
    *,
    left: float = 0.86,
    right: float = 0.16,
    top: float = 0.37,
    bottom: float = 0.62,
    hspace: float = 0.15,
) -> Path:
    """Lay the figure out with fixed margins (inches) and draw it once, into ``path``.

    The margins are what ``tight_layout`` chose for these figures, rounded up;
    fixing them spares its extra draw of the whole figure (half the report's time).
    Log axes get a 1-2-5 minor grid: a third of the minor ticks of the default
    (2 to 9 in every decade), each of which costs a tick object to draw.
    """
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            if axis.get_scale() == "log":
                axis.set_minor_locator(LogLocator(subs=(2.0, 5.0)))
    w, h = fig.get_size_inches()
    fig.subplots_adjust(
        left=left / w, right=1 - right / w, top=1 - top / h, bottom=bottom / h, hspace=hspace
    )
    fig.savefig(path, dpi=_DPI)
    plt.close(fig)
    return path


def _bode(axes, f_hz: np.ndarray, h: np.ndarray, style: Mapping[str, object]) -> None:
    mag, ph = axes
    mag.semilogx(f_hz, 20 * np.log10(np.abs(h)), **style)
    ph.semilogx(f_hz, np.degrees(np.unwrap(np.angle(h))), **style)
    mag.set_ylabel("magnitude (dB)")
    ph.set_ylabel("phase (deg)")
    ph.set_xlabel("frequency (Hz)")
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)


def figure_pwy(loop, path: Path, cutoff_hz: float) -> Path:
    """Fig. 3: Bode diagram of the inner loop P_wy (30), from w (K) to y (K)."""
    ts = loop.model.sample_time
    f = _frequencies(ts)
    h = loop.Pwy(2 * np.pi * f)
    fig, axes = plt.subplots(2, 1, figsize=(6.4, 5.2), sharex=True)
    _bode(axes, f, h, {"color": "black"})
    at_cut = float(np.abs(loop.Pwy(2 * np.pi * cutoff_hz))[0])
    for ax in axes:
        ax.axvline(cutoff_hz, color="0.5", linestyle=":", linewidth=1)
    axes[0].annotate(
        f"|P_wy| = {at_cut:.4f} at {cutoff_hz:g} Hz",
        (cutoff_hz, 20 * np.log10(at_cut)),
        xytext=(8, 12),
        textcoords="offset points",
        fontsize=8,
    )
    axes[0].set_title("Fig. 3: inner loop P_wy, from w to y")
    return _save(fig, path)


def figure_qfilter(qfilter, path: Path) -> Path:
    """Fig. 4: Bode diagram of the zero-phase Q-filter (26)."""
    ts = qfilter.sample_time
    f = _frequencies(ts)
    q = qfilter.response(2 * np.pi * f * ts)
    fig, axes = plt.subplots(2, 1, figsize=(6.4, 5.2), sharex=True)
    _bode(axes, f, q.astype(complex) + 1e-300, {"color": "black"})
    axes[0].set_ylim(max(-200.0, float(20 * np.log10(q.min() + 1e-300))), 10)
    axes[1].set_ylim(-10, 10)
    for ax in axes:
        ax.axvline(qfilter.cutoff_hz, color="0.5", linestyle=":", linewidth=1)
    axes[0].set_title(
        f"Fig. 4: Q-filter, Butterworth order {qfilter.order} forward and backward, "
        f"cutoff {qfilter.cutoff_hz:g} Hz",
        fontsize=9,
    )
    return _save(fig, path)


def figure_design(loop, qfilter, learning: Mapping[str, object], path: Path, title: str) -> Path:
    """Figs. 5 and 6: |L| (top) and |Q (1 - P_wy L)| (bottom) of the given designs."""
    ts = loop.model.sample_time
    f = _frequencies(ts)
    omega = 2 * np.pi * f * ts  # rad/sample
    p = loop.Pwy(2 * np.pi * f)
    q = qfilter.response(omega)
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(6.4, 5.2), sharex=True)
    for tag, lf in learning.items():
        big_l = lf.response(omega)  # type: ignore[attr-defined]
        conv = q * np.abs(1 - p * big_l)
        top.loglog(f, np.abs(big_l), **dict(STYLES[tag], label=f"{STYLES[tag]['label']}"))
        label = f"{STYLES[tag]['label']}: max {float(np.max(conv)):.3f}"
        bottom.semilogx(f, conv, **dict(STYLES[tag], label=label))
    top.set_ylabel("|L| (1)")
    bottom.set_ylabel("|Q (1 - P_wy L)| (1)")
    bottom.set_xlabel("frequency (Hz)")
    bottom.axhline(1.0, color="0.7", linewidth=0.8)
    for ax in (top, bottom):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    top.set_title(title, fontsize=10)
    return _save(fig, path)


def figure_reference(
    reference,
    disturbance: np.ndarray,
    path: Path,
    cutoff_hz: float,
    segment: int,
    from_trial: int,
) -> Path:
    """Fig. 7: reference and disturbance heat flow (top), spectrum of the reference (bottom).

    ``segment`` is the disturbing Peltier element and ``from_trial`` the first trial with it.
    """
    t = reference.time
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(6.4, 5.6))
    top.plot(t, reference.values, color="black", label="reference y_ref")
    top.set_xlabel("time in a trial (s)")
    top.set_ylabel("temperature (K)")
    right = top.twinx()
    label = f"Qdot_{segment} from trial {from_trial}"
    right.plot(t, disturbance, color="0.5", linestyle="--", label=label)
    right.set_ylabel(f"heat flow of Peltier {segment} (W)")
    lines = top.get_lines() + right.get_lines()
    top.legend(lines, [ln.get_label() for ln in lines], fontsize=8, loc="upper right")
    top.grid(True, alpha=0.3)
    top.set_title(
        "Fig. 7: reference and disturbance (top), reference spectrum (bottom)", fontsize=9
    )
    f, amp = reference.spectrum()
    keep = f > 0
    bottom.loglog(f[keep], amp[keep], color="black", marker=".", markersize=3, linewidth=0.8)
    bottom.axvline(cutoff_hz, color="0.5", linestyle=":", linewidth=1, label="Q cutoff")
    bottom.set_xlabel("frequency (Hz)")
    bottom.set_ylabel("amplitude (K)")
    bottom.set_ylim(max(amp[keep].min(), 1e-8), amp.max() * 3)
    bottom.grid(True, which="both", alpha=0.3)
    bottom.legend(fontsize=8)
    return _save(fig, path, right=0.64, hspace=0.3)


def figure_rms(
    rms: Mapping[str, np.ndarray],
    rms_measured: Mapping[str, np.ndarray],
    path: Path,
    threshold: float,
    plant: str,
    from_trial: int,
    noise_std: float,
) -> Path:
    """Fig. 8: RMS of the tracking error per trial for designs (ii) and (iii).

    ``threshold`` (K) is drawn as a line, the first trial with the disturbance
    (``from_trial``) as a band; ``noise_std`` (K) goes into the title.
    """
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for tag, values in rms.items():
        k = np.arange(1, len(values) + 1)
        style = dict(STYLES[tag])
        style["label"] = f"{style['label']}: true error"
        ax.plot(k, values, marker="o", markersize=4, **style)  # type: ignore[arg-type]
        meas = dict(STYLES[tag], linewidth=0.8, alpha=0.7)
        meas["label"] = f"{STYLES[tag]['label']}: measured error"
        ax.plot(k, rms_measured[tag], marker="x", markersize=4, **meas)  # type: ignore[arg-type]
    ax.axhline(threshold, color="0.6", linestyle=":", label=f"{threshold:g} K")
    ax.axvline(
        from_trial,
        color="0.85",
        linewidth=6,
        zorder=0,
        label=f"disturbance on (trial {from_trial})",
    )
    ax.set_xlabel("trial k")
    ax.set_ylabel("RMS(e_k) (K)")
    ax.set_xticks(np.arange(1, max(len(v) for v in rms.values()) + 1))
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(
        f"Fig. 8: RMS tracking error per trial (plant {plant}, noise {noise_std:g} K)",
        fontsize=9,
    )
    return _save(fig, path)


def _fmt(value: object) -> str:
    if value is None:
        return "-"
    if isinstance(value, Mapping):
        if "count" in value:
            zs = ", ".join(_fmt_complex(z) for z in value["values"])  # type: ignore[union-attr]
            return f"{value['count']}: {zs}"
        return "; ".join(f"{k}: {_fmt(v)}" for k, v in value.items())
    if isinstance(value, list | tuple):
        return ", ".join(_fmt(v) for v in value)
    if isinstance(value, complex):
        return _fmt_complex(value)
    if isinstance(value, float):
        return f"{value:.5g}"
    return str(value)


def _fmt_complex(z: object) -> str:
    if isinstance(z, list | tuple):  # [re, im] as JSON keeps it
        z = complex(z[0], z[1])
    c = complex(z)  # type: ignore[call-overload]
    if abs(c.imag) < 1e-12:
        return f"{c.real:.4g}"
    return f"{c.real:.4g}{c.imag:+.4g}j"


def write_report(
    out: str | os.PathLike[str],
    *,
    loop,
    qfilter,
    learning: Mapping[str, object],
    reference,
    disturbance: np.ndarray,
    rms: Mapping[str, np.ndarray],
    rms_measured: Mapping[str, np.ndarray],
    rows: Sequence[Mapping[str, object]],
    plant: str,
    disturbances,
    threshold: float,
    bound: float,
    sections: Sequence[str] = (),
) -> dict[str, Path]:
    """Draw Figs. 3 to 8 into ``out/figures`` and write ``out/report.html``.

    Parameters
    ----------
    out : path-like
        The reproduction folder.
    loop : InnerLoop
        The inner loop (for P_wy).
    qfilter : QFilter
        The Q-filter.
    learning : mapping of str to LearningFilter
        The designs ``i``, ``ii``, ``iii``.
    reference : Reference
        The reference of the trials.
    disturbance : ndarray
        The disturbing heat flow within a trial in which it is on, W.
    rms, rms_measured : mapping of str to ndarray
        RMS of the true and measured error per trial for ``ii`` and ``iii``, K.
    rows : sequence of mapping
        The comparison table (``quantity``, ``paper``, ``this_run``, ``unit``, ``source``,
        ``verdict``).
    plant : str
        Plant of the trials.
    disturbances : DisturbanceSettings
        The disturbances of the trials (disturbing element, first trial with it, noise).
    threshold : float
        RMS threshold of the trials, K.
    bound : float
        The bound g on |L| of designs (ii) and (iii).
    sections : sequence of str
        HTML fragments appended after the figures (the MIMO section of ``reproduce --mimo``).

    Returns
    -------
    dict of str to Path
        ``report`` and one entry per figure.
    """
    out = Path(out)
    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    cutoff = qfilter.cutoff_hz
    files = {
        "fig3": figure_pwy(loop, fig_dir / "fig3_pwy_bode.png", cutoff),
        "fig4": figure_qfilter(qfilter, fig_dir / "fig4_qfilter_bode.png"),
        "fig5": figure_design(
            loop,
            qfilter,
            {"i": learning["i"]},
            fig_dir / "fig5_design_i.png",
            "Fig. 5: design (i), minimum H-inf norm",
        ),
        "fig6": figure_design(
            loop,
            qfilter,
            {"ii": learning["ii"], "iii": learning["iii"]},
            fig_dir / "fig6_designs_ii_iii.png",
            f"Fig. 6: designs (ii) and (iii), |L| <= {bound:g}",
        ),
        "fig7": figure_reference(
            reference,
            disturbance,
            fig_dir / "fig7_reference.png",
            cutoff,
            disturbances.segment,
            disturbances.from_trial,
        ),
        "fig8": figure_rms(
            rms,
            rms_measured,
            fig_dir / "fig8_rms.png",
            threshold,
            plant,
            disturbances.from_trial,
            disturbances.noise_std,
        ),
    }
    captions = {
        "fig3": "Bode diagram of the inner loop P_wy (30) from w to y.",
        "fig4": "Bode diagram of the zero-phase Q-filter (26).",
        "fig5": "|L| and |Q(1 - P_wy L)| for design (i), minimum H-inf norm.",
        "fig6": "|L| and |Q(1 - P_wy L)| for designs (ii) (gray) and (iii) (black dashed).",
        "fig7": f"Reference and disturbance heat flow of Peltier {disturbances.segment} "
        f"(on from trial {disturbances.from_trial}); amplitude spectrum of the reference.",
        "fig8": f"RMS of the tracking error per trial, plant {plant}: true error (o) and "
        f"measured error with {disturbances.noise_std:g} K noise (x); threshold "
        f"{threshold:g} K.",
    }
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'>",
        "<title>workbench reproduce</title>",
        "<style>body{font-family:sans-serif;max-width:60em;margin:auto}"
        "table{border-collapse:collapse}td,th{border:1px solid #999;padding:3px 6px;"
        "font-size:90%;vertical-align:top}img{max-width:100%}</style></head><body>",
        "<h1>Iterative learning control of a distributed heating system: reproduction</h1>",
        "<p>Mandra, Galkowski, Rogers, Aschemann and Rauh, Section V, computed by "
        f"<code>workbench reproduce</code>. Trials on plant <code>{html.escape(plant)}</code>; "
        "designs solved with cvxpy and CasADi (the figures show the cvxpy designs).</p>",
        "<h2>Numbers stated in the paper and this run</h2>",
        "<table><tr><th>quantity</th><th>paper</th><th>this run</th><th>unit</th>"
        "<th>where</th><th>verdict</th></tr>",
    ]
    for row in rows:
        parts.append(
            "<tr>"
            + "".join(
                f"<td>{html.escape(_fmt(row.get(key)))}</td>"
                for key in ("quantity", "paper", "this_run", "unit", "source", "verdict")
            )
            + "</tr>"
        )
    parts.append("</table>")
    for key, path in files.items():
        data = base64.b64encode(path.read_bytes()).decode("ascii")
        parts.append(
            f"<h2>{key.replace('fig', 'Fig. ')}</h2><p>{html.escape(captions[key])}</p>"
            f"<img alt='{key}' src='data:image/png;base64,{data}'>"
        )
    parts.extend(sections)
    parts.append("</body></html>")
    report = out / "report.html"
    report.write_text("\n".join(parts))
    return {"report": report, **files}
