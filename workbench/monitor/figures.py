"""The run page's figures, as Plotly figures (built here, drawn by plotly.js in the page).

Three figures, each with its units on both axes and one legend entry per
signal and trial:

``output``
    every measured output of the current trial (solid), its reference
    (dashed, same colour) and the previous trial (dotted, same colour);
``heat``
    the heat flows of the current trial (solid) and the previous one (dotted);
``rms``
    the RMS numbers per trial (log scale), with the run's threshold (dashed).

Traces the page extends as samples arrive carry ``meta = {"extend": true,
"series": NAME}``; the page appends the pushed samples of ``NAME`` to them
(``Plotly.extendTraces``). A trace longer than :data:`MAX_POINTS` samples is
drawn from every n-th sample.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .channels import Series
from .reader import RunReader, TrialData, config_value

__all__ = ["run_figures", "x_values", "jsonable", "PALETTE", "MAX_POINTS"]

#: Most samples drawn of one trace (longer ones are thinned evenly).
MAX_POINTS = 20_000
#: Colours by channel (Plotly's qualitative palette, repeated beyond ten channels).
PALETTE = (
    "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e",
    "#17becf", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22",
)  # fmt: skip


def jsonable(obj: Any) -> Any:
    """Plain JSON values of a figure or a payload: arrays as lists, NaN and inf as None."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind == "f":
            out = obj.astype(object)
            out[~np.isfinite(obj)] = None
            return out.tolist()
        return obj.tolist()
    if isinstance(obj, float | np.floating):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def x_values(trial: TrialData, start: int, ts: float) -> np.ndarray:
    """The time axis of samples ``start..`` of a trial, s: sample k at k T_s, its deadline.

    ILC compares trials sample by sample, so every trial is drawn on the same axis;
    how late a reading came (its ``time`` signal) is in the late-samples panel.
    """
    return (start + np.arange(max(0, trial.samples - start))) * ts


def _thin(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    step = max(1, math.ceil(len(y) / MAX_POINTS))
    return x[::step], y[::step]


def _line(
    trial: TrialData,
    s: Series,
    x: np.ndarray,
    *,
    name: str,
    color: str,
    dash: str,
    width: float,
    extend: bool,
    group: str,
) -> dict[str, Any] | None:
    y = trial.signals.get(s.name)
    if y is None:
        return None
    n = min(len(x), len(y))
    xs, ys = _thin(x[:n], np.asarray(y[:n], float))
    return {
        "type": "scatter",
        "mode": "lines",
        "x": xs,
        "y": ys,
        "name": name,
        "legendgroup": group,
        "line": {"color": color, "dash": dash, "width": width},
        "meta": {"extend": extend, "series": s.name},
        "hovertemplate": f"{name}: %{{y:.4g}} {s.unit}<br>t = %{{x:.1f}} s<extra></extra>",
    }


def _axis(title: str, **more: Any) -> dict[str, Any]:
    return {"title": {"text": title}, "showline": True, "mirror": True, "zeroline": False, **more}


def _layout(title: str, xtitle: str, ytitle: str, **yaxis: Any) -> dict[str, Any]:
    return {
        "title": {"text": title, "x": 0.01, "font": {"size": 15}},
        "xaxis": _axis(xtitle),
        "yaxis": _axis(ytitle, **yaxis),
        "legend": {"orientation": "v", "x": 1.01, "y": 1, "font": {"size": 11}},
        "margin": {"l": 70, "r": 10, "t": 40, "b": 50},
        "height": 360,
        "template": "plotly_white",
        "uirevision": "keep",  # zoom and hidden traces survive updates
    }


def _unit(series: list[Series], default: str) -> str:
    units = sorted({s.unit for s in series if s.unit})
    return ", ".join(units) if units else default


def _signal_figure(
    reader: RunReader, kind: str, pairs: Sequence[tuple[Series, Series | None]], title: str
) -> dict[str, Any]:
    cur, prev = reader.current, reader.previous
    ts = reader.sample_time
    traces: list[dict[str, Any] | None] = []
    live = cur is not None and not cur.complete
    if cur is not None:
        x_cur = x_values(cur, 0, ts)
        x_prev = x_values(prev, 0, ts) if prev is not None else None
        for j, (s, ref) in enumerate(pairs):
            color = PALETTE[j % len(PALETTE)]
            traces.append(
                _line(
                    cur,
                    s,
                    x_cur,
                    name=f"{s.name}, trial {cur.k}",
                    color=color,
                    dash="solid",
                    width=2.0,
                    extend=live,
                    group=s.name,
                )  # fmt: skip
            )
            if ref is not None:  # the whole reference (from the previous trial) if there is one
                src, x_ref = (prev, x_prev) if live and prev is not None else (cur, x_cur)
                if src is not None and x_ref is not None and ref.name in src.signals:
                    traces.append(
                        _line(
                            src,
                            ref,
                            x_ref,
                            name=ref.name,
                            color=color,
                            dash="dash",
                            width=1.5,
                            extend=live and src is cur,
                            group=s.name,
                        )  # fmt: skip
                    )
            if prev is not None and x_prev is not None:
                traces.append(
                    _line(
                        prev,
                        s,
                        x_prev,
                        name=f"{s.name}, trial {prev.k}",
                        color=color,
                        dash="dot",
                        width=1.2,
                        extend=False,
                        group=s.name,
                    )  # fmt: skip
                )
    signals = [s for s, _ in pairs]
    if kind == "output":
        ytitle = f"temperature ({_unit(signals, 'K')}, relative to the initial ambient)"
    else:
        ytitle = f"heat flow ({_unit(signals, 'W')})"
    return {
        "data": [t for t in traces if t is not None],
        "layout": _layout(title, "time in the trial (s), sample k at k T_s", ytitle),
    }


def _rms_figure(reader: RunReader) -> dict[str, Any]:
    from .panels import rms_table

    table = rms_table(reader)
    ks = [row["trial"] for row in table["rows"]]
    shown = [c for c in table["columns"] if c["name"].startswith("rms")]
    measured = [c for c in shown if c["name"].startswith("rms_measured")]
    if len(measured) < len(shown):  # the true RMS where there is one; measured otherwise
        shown = [c for c in shown if c not in measured]
    traces: list[dict[str, Any]] = []
    for j, c in enumerate(shown):
        values = [row["values"][c["name"]] for row in table["rows"]]
        traces.append(
            {
                "type": "scatter",
                "mode": "lines+markers",
                "x": ks,
                "y": values,
                "name": c["name"],
                "line": {"color": PALETTE[j % len(PALETTE)], "width": 2},
                "marker": {"size": 7},
                "hovertemplate": f"{c['name']} trial %{{x}}: %{{y:.4g}} {c['unit']}<extra></extra>",
            }
        )
    threshold = config_value(reader.config, "trials", "threshold")
    if isinstance(threshold, int | float) and threshold > 0 and ks:
        traces.append(
            {
                "type": "scatter",
                "mode": "lines",
                "x": [min(ks) - 0.2, max(ks) + 0.2],
                "y": [threshold, threshold],
                "name": f"threshold {threshold:g} K",
                "line": {"color": "#444", "dash": "dash", "width": 1.2},
                "hoverinfo": "skip",
            }
        )
    unit = _unit([Series(c["name"], c["name"], None, c["unit"], "") for c in shown], "K")
    layout = _layout(
        "RMS error per trial", "trial (1)", f"RMS ({unit})", type="log", tickformat=".2g"
    )
    layout["xaxis"].update(dtick=1, rangemode="tozero")
    if not ks:
        layout["annotations"] = [
            {"text": "no complete trial yet", "showarrow": False, "xref": "paper",
             "yref": "paper", "x": 0.5, "y": 0.5, "font": {"size": 14, "color": "#59636e"}}
        ]  # fmt: skip
        layout["yaxis"]["type"] = "linear"
    return {"data": traces, "layout": layout}


def run_figures(reader: RunReader) -> dict[str, dict[str, Any]]:
    """The figures of the run page (Plotly figure dicts, not yet :func:`jsonable`)."""
    lay = reader.current_layout
    cur = reader.current
    what = "" if cur is None else f" (trial {cur.k}{'' if cur.complete else ', running'})"
    heat = [(s, None) for s in lay.heat]
    return {
        "output": _signal_figure(
            reader, "output", lay.outputs, "Measured output and reference" + what
        ),
        "heat": _signal_figure(reader, "heat", heat, "Heat flows" + what),
        "rms": _rms_figure(reader),
    }
