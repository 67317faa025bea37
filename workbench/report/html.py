"""The report of a reproduction: Figs. 3 to 8 of the paper and the comparison table.

Figures are drawn in the workbench's one style (:mod:`workbench.core.figstyle`) with
matplotlib's Agg backend (no display needed) and saved as PNG files in
``figures/``; ``report.html`` embeds them (base64), so the one file can be mailed
or archived. Every axis carries its quantity and unit; every line its own colour
and style, lines that coincide are drawn so that each shows and are named in the
caption; legends sit beside the data, not on it.
"""

from __future__ import annotations

import base64
import html
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..core import figstyle
from ..core.figstyle import plt
from .verdicts import cell

__all__ = [
    "STYLES",
    "figure_pwy",
    "figure_qfilter",
    "figure_design",
    "figure_reference",
    "figure_rms",
    "write_report",
    "table",
    "embed",
]

#: Styles of the designs (the paper draws (ii) grey and (iii) black dashed; here they
#: take colours of the one palette so that every figure reads alike).
STYLES = {
    "i": {"color": figstyle.COLORS[6], "linestyle": "-", "label": "(i) H-inf"},
    "ii": {"color": figstyle.COLORS[0], "linestyle": "-", "label": "(ii) H-inf, bounded |L|"},
    "iii": {"color": figstyle.COLORS[1], "linestyle": "--", "label": "(iii) proposed (38)"},
}

#: Fixed margins of the report's figures, in (what a fitted layout chose, rounded up;
#: fixing them spares its extra pass, a good part of the report's time).
_MARGINS = {"left": 0.86, "right": 0.16, "top": 0.37, "bottom": 0.62, "hspace": 0.15}


def _frequencies(sample_time: float, n: int = 2000) -> np.ndarray:
    """Log-spaced frequencies from 1e-4 Hz to the Nyquist frequency, Hz."""
    return np.logspace(-4, np.log10(0.5 / sample_time), n)


def _save(fig: plt.Figure, path: Path, **margins: float) -> Path:
    """Write ``fig`` into ``path`` in the one style, with the report's fixed margins."""
    return figstyle.save(fig, path, margins=_MARGINS | margins)


def _bode(axes, f_hz: np.ndarray, h: np.ndarray, style: Mapping[str, object]) -> None:
    mag, ph = axes
    mag.semilogx(f_hz, 20 * np.log10(np.abs(h)), **style)
    ph.semilogx(f_hz, np.degrees(np.unwrap(np.angle(h))), **style)
    mag.set_ylabel("magnitude (dB)")
    ph.set_ylabel("phase (deg)")
    ph.set_xlabel("frequency (Hz)")
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)


def _cutoff_line(ax, cutoff_hz: float, text: bool = False) -> None:
    ax.axvline(cutoff_hz, **figstyle.reference())
    if text:
        ax.annotate(
            f"Q cutoff {cutoff_hz:g} Hz",
            (cutoff_hz, 1.0),
            xycoords=("data", "axes fraction"),
            xytext=(3, -10),
            textcoords="offset points",
            fontsize=7,
            color="0.3",
        )


def figure_pwy(loop, path: Path, cutoff_hz: float) -> Path:
    """Fig. 3: Bode diagram of the inner loop P_wy (30), from w (K) to y (K)."""
    ts = loop.model.sample_time
    f = _frequencies(ts)
    h = loop.Pwy(2 * np.pi * f)
    fig, axes = plt.subplots(2, 1, figsize=(6.4, 5.2), sharex=True)
    _bode(axes, f, h, {"color": "black"})
    at_cut = float(np.abs(loop.Pwy(2 * np.pi * cutoff_hz))[0])
    for n, ax in enumerate(axes):
        _cutoff_line(ax, cutoff_hz, text=n == 1)
    axes[0].annotate(
        f"|P_wy| = {at_cut:.4f} at {cutoff_hz:g} Hz",
        (cutoff_hz, 20 * np.log10(at_cut)),
        xytext=(8, 12),
        textcoords="offset points",
        fontsize=8,
    )
    axes[0].set_title("Fig. 3: inner loop P_wy, from w to y; Q cutoff dotted", fontsize=9)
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
    for n, ax in enumerate(axes):
        _cutoff_line(ax, qfilter.cutoff_hz, text=n == 1)
    axes[0].set_title(
        f"Fig. 4: Q-filter, Butterworth order {qfilter.order} forward and backward, "
        f"cutoff {qfilter.cutoff_hz:g} Hz (dotted)",
        fontsize=9,
    )
    return _save(fig, path)


def figure_design(
    pwy: Callable[[np.ndarray], np.ndarray],
    qfilter,
    learning: Mapping[str, object],
    path: Path,
    title: str,
    bound: float | None = None,
    labels: Mapping[str, str] | None = None,
) -> Path:
    """Figs. 5 and 6: |L| (top) and |Q (1 - P_wy L)| (bottom) of the given designs.

    Parameters
    ----------
    pwy : callable
        P_wy at frequencies in rad/sample.
    qfilter : QFilter
        The Q-filter (its sample time sets the frequency axis).
    learning : mapping of str to LearningFilter
        The designs by tag (``i``, ``ii``, ``iii``: the styles of :data:`STYLES`).
    path : Path
        The PNG file.
    title : str
        Title (naming the bound if ``bound`` is given).
    bound : float, optional
        The bound g on |L|, drawn as a reference line.
    labels : mapping of str to str, optional
        Legend labels by tag (default those of :data:`STYLES`).
    """
    ts = qfilter.sample_time
    f = _frequencies(ts)
    omega = 2 * np.pi * f * ts  # rad/sample
    p = pwy(omega)
    q = qfilter.response(omega)
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(6.4, 5.2), sharex=True)
    for tag, lf in learning.items():
        big_l = lf.response(omega)  # type: ignore[attr-defined]
        conv = q * np.abs(1 - p * big_l)
        style = dict(STYLES[tag], linewidth=2.2 if STYLES[tag]["linestyle"] == "-" else 1.4)
        label = (labels or {}).get(tag, str(STYLES[tag]["label"]))
        top.loglog(f, np.abs(big_l), **dict(style, label=label))
        bottom.semilogx(f, conv, **dict(style, label=f"{label}: max {float(np.max(conv)):.3f}"))
    if bound is not None:
        top.axhline(bound, **figstyle.reference(label=f"bound g = {bound:g}"))
    bottom.axhline(1.0, **figstyle.reference(label="1: limit of monotonic convergence"))
    top.set_ylabel("|L| (1)")
    bottom.set_ylabel("|Q (1 - P_wy L)| (1)")
    bottom.set_xlabel("frequency (Hz)")
    for ax in (top, bottom):
        ax.grid(True, which="both", alpha=0.3)
        figstyle.legend_outside(ax)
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
    ref_color, dist_color = figstyle.COLORS[6], figstyle.COLORS[1]
    top.plot(t, reference.values, color=ref_color, label="reference y_ref (left axis)")
    top.set_xlabel("time in a trial (s)")
    top.set_ylabel("reference temperature (K)", color=ref_color)
    right = top.twinx()
    label = f"Qdot_{segment} from trial {from_trial} (right axis)"
    right.plot(t, disturbance, color=dist_color, linestyle="--", label=label)
    right.set_ylabel(f"heat flow of Peltier {segment} (W)", color=dist_color)
    right.tick_params(axis="y", colors=dist_color)
    lines = top.get_lines() + right.get_lines()
    figstyle.legend_outside(
        top, where="above", handles=lines, labels=[ln.get_label() for ln in lines]
    )
    top.grid(True, alpha=0.3)
    fig.suptitle(
        "Fig. 7: reference and disturbance (top), reference spectrum (bottom)", fontsize=9, y=0.995
    )
    f, amp = reference.spectrum()
    keep = f > 0
    bottom.loglog(f[keep], amp[keep], color="black", marker=".", markersize=3, linewidth=0.8)
    _cutoff_line(bottom, cutoff_hz, text=True)
    bottom.set_xlabel("frequency (Hz)")
    bottom.set_ylabel("amplitude (K)")
    bottom.set_ylim(max(amp[keep].min(), 1e-8), amp.max() * 3)
    bottom.grid(True, which="both", alpha=0.3)
    return _save(fig, path, right=0.64, hspace=0.3, top=0.3)


def figure_rms(
    rms: Mapping[str, np.ndarray],
    rms_measured: Mapping[str, np.ndarray],
    path: Path,
    threshold: float,
    plant: str,
    from_trial: int,
    noise_std: float,
    simulated: bool = True,
) -> Path:
    """Fig. 8: RMS of the tracking error per trial for designs (ii) and (iii).

    The measured error (what a rig sees: true error plus sensor noise) dashed
    with crosses, the true error solid with dots (a simulated plant only);
    ``threshold`` (K) drawn as a line, the first trial with the disturbance
    (``from_trial``) as a band; ``noise_std`` (K) goes into the title.
    """
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for tag, values in rms.items():
        k = np.arange(1, len(values) + 1)
        base: dict[str, Any] = {"color": STYLES[tag]["color"]}
        if simulated:
            ax.plot(
                k, values, marker="o", markersize=4, linestyle="-", linewidth=1.6,
                label=f"{STYLES[tag]['label']}: true error", **base,
            )  # fmt: skip
        ax.plot(
            k, rms_measured[tag], marker="x", markersize=5, linestyle="--", linewidth=1.0,
            label=f"{STYLES[tag]['label']}: measured error", **base,
        )  # fmt: skip
    ax.axhline(threshold, **figstyle.reference(label=f"threshold {threshold:g} K"))
    ax.axvline(
        from_trial,
        color="0.85",
        linewidth=6,
        zorder=0,
        label=f"disturbance on (trial {from_trial})",
    )
    ax.set_xlabel("trial k (1)")
    ax.set_ylabel("RMS(e_k) (K)")
    ax.set_xticks(np.arange(1, max(len(v) for v in rms.values()) + 1))
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    figstyle.legend_outside(ax)
    kind = "simulated" if simulated else "measured"
    ax.set_title(
        f"Fig. 8: RMS tracking error per trial, plant {plant} ({kind}), noise {noise_std:g} K;\n"
        f"threshold {threshold:g} K dotted",
        fontsize=9,
    )
    return _save(fig, path)


def _figures(out: Path, keep: bool, a: Mapping[str, Any]) -> dict[str, Path]:
    """Draw the figures (those already in ``out/figures`` kept if ``keep``); ``a`` holds the
    arguments of :func:`write_report` by name."""
    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    loop, qfilter, learning, dist = a["loop"], a["qfilter"], a["learning"], a["disturbances"]
    cutoff = qfilter.cutoff_hz
    ts = loop.model.sample_time

    def pwy(omega: np.ndarray) -> np.ndarray:
        return loop.Pwy(np.asarray(omega) / ts)

    makers: dict[str, tuple[str, Callable[[Path], Path]]] = {
        "fig3": ("fig3_pwy_bode.png", lambda p: figure_pwy(loop, p, cutoff)),
        "fig4": ("fig4_qfilter_bode.png", lambda p: figure_qfilter(qfilter, p)),
        "fig5": (
            "fig5_design_i.png",
            lambda p: figure_design(
                pwy, qfilter, {"i": learning["i"]}, p, "Fig. 5: design (i), minimum H-inf norm"
            ),
        ),
        "fig6": (
            "fig6_designs_ii_iii.png",
            lambda p: figure_design(
                pwy,
                qfilter,
                {"ii": learning["ii"], "iii": learning["iii"]},
                p,
                f"Fig. 6: designs (ii) and (iii), |L| <= {a['bound']:g} (dotted)",
                bound=a["bound"],
            ),
        ),
        "fig7": (
            "fig7_reference.png",
            lambda p: figure_reference(
                a["reference"], a["disturbance"], p, cutoff, dist.segment, dist.from_trial
            ),
        ),
        "fig8": (
            "fig8_rms.png",
            lambda p: figure_rms(
                a["rms"],
                a["rms_measured"],
                p,
                a["threshold"],
                a["plant"],
                dist.from_trial,
                dist.noise_std,
                a["simulated"],
            ),
        ),
    }
    files = {}
    for key, (name, make) in makers.items():
        path = fig_dir / name
        files[key] = path if keep and path.is_file() else make(path)
    return files


def _captions(
    plant: str,
    disturbances,
    threshold: float,
    simulated: bool,
    rms_measured: Mapping[str, np.ndarray],
) -> dict[str, str]:
    noise = disturbances.noise_std
    lowest = min(float(np.min(v)) for v in rms_measured.values())
    fig8 = (
        f"RMS of the tracking error per trial, plant {plant} "
        + ("(simulated): the measured error (x, dashed: the true error plus the "
           f"{noise:g} K sensor noise, what a rig sees and what the paper's Fig. 8 shows for "
           "its experiment) and the true error (o, solid: the simulation's own, which no rig "
           "can measure). "
           if simulated else "(measured): the measured error. ")
        + f"Threshold {threshold:g} K dotted; the lowest measured RMS is {lowest:.3f} K"
        + (f": with {noise:g} K of white sensor noise the measured RMS cannot fall much below "
           f"{noise:g} K, whatever the true error." if simulated and noise > 0 else ".")
    )  # fmt: skip
    return {
        "fig3": "Bode diagram of the inner loop P_wy (30) from w to y; the Q cutoff dotted.",
        "fig4": "Bode diagram of the zero-phase Q-filter (26); its cutoff dotted.",
        "fig5": "|L| and |Q(1 - P_wy L)| for design (i), minimum H-inf norm; the limit 1 dotted.",
        "fig6": "|L| and |Q(1 - P_wy L)| for designs (ii) (blue, solid) and (iii) (vermillion, "
        "dashed; the paper: grey and black dashed); the bound g on |L| and the limit 1 dotted. "
        "Where the two designs coincide, the dashed (iii) lies on the wider solid (ii).",
        "fig7": "Reference (left axis) and disturbance heat flow of Peltier "
        f"{disturbances.segment} (right axis, on from trial {disturbances.from_trial}); "
        "amplitude spectrum of the reference with the Q cutoff dotted.",
        "fig8": fig8,
    }


def table(head: Sequence[object], rows: Iterable[Sequence[object]]) -> str:
    """An HTML table: the column names ``head``, then one line of ``rows`` each (escaped)."""

    def line(cells: Sequence[object], tag: str) -> str:
        return "<tr>" + "".join(f"<{tag}>{html.escape(str(c))}</{tag}>" for c in cells) + "</tr>"

    return "<table>" + line(head, "th") + "\n".join(line(r, "td") for r in rows) + "</table>"


def embed(title: str, caption: str, path: Path) -> str:
    """A figure of the report: its heading, its caption and the PNG file embedded (base64)."""
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    return (
        f"<h2>{html.escape(title)}</h2><p>{html.escape(caption)}</p>"
        f"<img alt='{html.escape(title)}' src='data:image/png;base64,{data}'>"
    )


def _header_html(header: Mapping[str, str]) -> str:
    rows = "".join(
        f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in header.items()
    )
    return f"<table class='header'>{rows}</table>"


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
    header: Mapping[str, str] | None = None,
    rules: Sequence[tuple[str, str]] = (),
    simulated: bool = True,
    keep: bool = False,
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
    header : mapping of str to str, optional
        What made the report (version, date, command, plant, noise, seeds): a table at the top.
    rules : sequence of (str, str)
        The rules of the verdicts, stated under the table.
    simulated : bool
        The plant was simulated (it has a true error beside the measured one).
    keep : bool
        Keep the figures already in ``out/figures`` (a resumed reproduction).

    Returns
    -------
    dict of str to Path
        ``report`` and one entry per figure.
    """
    from ..core.fsio import replace_file

    out = Path(out)
    drawn = {
        "loop": loop,
        "qfilter": qfilter,
        "learning": learning,
        "reference": reference,
        "disturbance": disturbance,
        "rms": rms,
        "rms_measured": rms_measured,
        "plant": plant,
        "disturbances": disturbances,
        "threshold": threshold,
        "bound": bound,
        "simulated": simulated,
    }
    files = _figures(out, keep, drawn)
    captions = _captions(plant, disturbances, threshold, simulated, rms_measured)
    kind = "simulated" if simulated else "measured (a rig)"
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'>",
        "<title>workbench reproduce</title>",
        "<style>body{font-family:sans-serif;max-width:1300px;margin:auto}"
        "table{border-collapse:collapse}td,th{border:1px solid #999;padding:3px 6px;"
        "font-size:90%;vertical-align:top;text-align:left}img{max-width:100%}"
        "table.header th{background:#eee}</style></head><body>",
        "<h1>Iterative learning control of a distributed heating system: reproduction</h1>",
        _header_html(header or {}),
        "<p>Mandra, Galkowski, Rogers, Aschemann and Rauh, Section V, computed by "
        f"<code>workbench reproduce</code>. Trials on plant <code>{html.escape(plant)}</code>, "
        f"{kind}; designs solved with cvxpy and CasADi (the figures show the cvxpy "
        "designs).</p>",
        "<h2>Numbers stated in the paper and this run</h2>",
        table(
            ("quantity", "paper", "this run", "unit", "where", "verdict"),
            (
                [
                    cell(row, k)
                    for k in ("quantity", "paper", "this_run", "unit", "source", "verdict")
                ]
                for row in rows
            ),
        ),  # fmt: skip
    ]
    if rules:
        parts.append("<h3>How the verdicts are made</h3><ul>")
        parts += [f"<li><b>{html.escape(a)}</b>: {html.escape(b)}.</li>" for a, b in rules]
        parts.append("</ul>")
    parts += [embed(k.replace("fig", "Fig. "), captions[k], path) for k, path in files.items()]
    parts.extend(sections)
    parts.append("</body></html>")
    report = out / "report.html"
    replace_file(report, "\n".join(parts).encode())
    return {"report": report, **files}
