"""Figures and summaries of a study, drawn from its dataset as the spec asks.

Kinds of ``[[figure]]`` (keys in brackets are optional):

``heatmap``  x, y, value, [log, select]
    The value over two dimensions (the g/omega_r map).
``histogram``  value, [by, threshold, bins, select]
    The distribution of a scalar over every other dimension, one histogram per
    value of ``by`` (the convergence margin over the Monte Carlo samples).
``envelope``  value, [by, threshold, select]
    A per-trial output (``rms``): median over every other dimension, the
    10-90 % band and the extremes, per value of ``by``.
``line``  x, value, [by, xscale, yscale, select]
    A scalar against one dimension, one line per value of ``by``.
``scatter``  x, values, [by, yscale, hline, select]
    Array outputs (``poles_real``, ``zeros_real``, ``rhp_zeros_real``) against a dimension.
``spectrum``  value, [by, threshold, select]
    An output over the model frequencies (``rel_error``), one curve per value of ``by``.

``select = { dim = value }`` picks one coordinate of a dimension; every
dimension a figure does not use and does not select is taken at its first
value (said in the title), except those a kind reduces over (histogram,
envelope).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..core import fsio
from .spec import Study

__all__ = ["draw", "summarise", "draw_histogram", "draw_envelope"]


def _select(study: Study, ds: Any, fig: dict[str, Any], keep: set[str]) -> tuple[Any, str]:
    sel = dict(fig.get("select", {}))
    notes = [f"{k} = {v}" for k, v in sel.items()]
    for d in study.dims:
        if d in keep or d in sel:
            continue
        if ds.sizes[d] > 1:
            sel[d] = ds[d].values[0]
            notes.append(f"{d} = {sel[d]}")
    view = ds.sel(sel) if sel else ds
    return view, ", ".join(notes)


def _groups(view: Any, by: str | None) -> list[tuple[str, Any]]:
    if by is None:
        return [("", view)]
    return [(f"{by} = {v}", view.sel({by: v})) for v in view[by].values]


def _tick(v: Any) -> str:
    return f"{v:.3g}" if isinstance(v, int | float | np.number) else str(v)


def _label(ds: Any, name: str) -> str:
    """``name (unit)``; a text axis (methods, plants) has no unit."""
    if name in ds.variables and ds[name].dtype.kind in "OSU":
        return name
    unit = ds[name].attrs.get("units", "1") if name in ds.variables else "1"
    return f"{name} ({unit})"


def _styles(groups: list[tuple[str, Any]], by: str | None) -> list[dict[str, Any]]:
    """Distinct styles for the groups (an ordered family when ``by`` is numeric)."""
    from ..core import figstyle

    numeric = by is not None and all(_is_number(label.partition(" = ")[2]) for label, _ in groups)
    return figstyle.palette(len(groups), ordered=numeric)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _per_trial(arr: np.ndarray) -> list[np.ndarray]:
    """Median, 10 %, 90 %, min and max over the rows of ``arr`` per column, NaN ignored
    (NaN where no row has a value)."""
    out = [np.full(arr.shape[1], np.nan) for _ in range(5)]
    some = np.isfinite(arr).any(axis=0)
    if some.any():
        part = arr[:, some]
        stats = [np.nanmedian(part, axis=0), *np.nanpercentile(part, [10, 90], axis=0)]
        stats += [np.nanmin(part, axis=0), np.nanmax(part, axis=0)]
        for o, v in zip(out, stats, strict=True):
            o[some] = v
    return out


def _heatmap(study: Study, ds: Any, fig: dict[str, Any], f: Any, ax: Any) -> str:
    """A value over two coordinates, as coloured cells.

    Returns the note of the selection made ("" if none).
    """
    x, y, value = fig["x"], fig["y"], fig["value"]
    view, note = _select(study, ds, fig, {x, y})
    data = view[value].transpose(y, x).values.astype(float)
    if fig.get("log"):
        data = np.log10(data)
    xs, ys = view[x].values, view[y].values
    mesh = ax.pcolormesh(
        np.arange(xs.size + 1), np.arange(ys.size + 1), data, cmap="viridis", shading="flat"
    )
    ax.set_xticks(np.arange(xs.size) + 0.5, [_tick(v) for v in xs], rotation=45, fontsize=7)
    ax.set_yticks(np.arange(ys.size) + 0.5, [_tick(v) for v in ys], fontsize=7)
    for (j, i), v in np.ndenumerate(data):
        if np.isfinite(v) and data.size <= 150:
            ax.text(i + 0.5, j + 0.5, f"{v:.3g}", ha="center", va="center", fontsize=6, color="w")
    f.colorbar(mesh, ax=ax, label=("log10 " if fig.get("log") else "") + _label(ds, value))
    ax.set_xlabel(_label(ds, x))
    ax.set_ylabel(_label(ds, y))
    return note


def draw_histogram(
    ax: Any,
    values: list[np.ndarray],
    labels: list[str],
    *,
    styles: list[dict[str, Any]] | None = None,
    bins: int = 40,
    threshold: float | None = None,
    threshold_label: str | None = None,
    xlabel: str,
    ylabel: str = "tasks (1)",
) -> None:
    """Step histograms of several groups of values on common bins, the legend outside.

    Parameters
    ----------
    ax : Axes
        Where.
    values : list of numpy.ndarray
        One array per group (its non-finite values are left out).
    labels : list of str
        Legend label of each group.
    styles : list of dict, optional
        Colour and line style per group (default :func:`~workbench.core.figstyle.palette`).
    bins : int
        Bins over the finite values of all groups.
    threshold : float, optional
        A vertical reference line (:func:`~workbench.core.figstyle.reference`).
    threshold_label : str, optional
        Its legend label (default: the value).
    xlabel, ylabel : str
        Axis labels, each with its unit in parentheses.
    """
    from ..core import figstyle

    finite = [np.asarray(v, float).ravel() for v in values]
    finite = [v[np.isfinite(v)] for v in finite]
    joined = np.concatenate(finite) if finite else np.zeros(0)
    edges = np.histogram_bin_edges(joined, bins=bins) if joined.size else 10
    styles = styles if styles is not None else figstyle.palette(len(finite))
    for v, label, style in zip(finite, labels, styles, strict=True):
        ax.hist(
            v, bins=edges, histtype="step", linewidth=1.6, color=style["color"],
            linestyle=style["linestyle"], label=label,
        )  # fmt: skip
    if threshold is not None:
        text = threshold_label if threshold_label is not None else f"{threshold:g}"
        ax.axvline(float(threshold), **figstyle.reference(linestyle="--", label=text))
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    figstyle.legend_outside(ax)


def _histogram(study: Study, ds: Any, fig: dict[str, Any], f: Any, ax: Any) -> str:
    """The distribution of a value over the tasks, per group.

    Returns the note of the selection made ("" if none).
    """
    by = fig.get("by")
    value = fig["value"]
    view, note = _select(study, ds, fig, set(study.dims))
    groups = _groups(view, by)
    values = [part[value].values.astype(float).ravel() for _, part in groups]
    labels = [f"{label} (n = {int(np.isfinite(v).sum())})".strip() for (label, _), v in
              zip(groups, values, strict=True)]  # fmt: skip
    draw_histogram(
        ax, values, labels,
        styles=_styles(groups, by), bins=int(fig.get("bins", 40)),
        threshold=fig.get("threshold"), xlabel=_label(ds, value),
    )  # fmt: skip
    return note


def draw_envelope(
    ax: Any,
    k: np.ndarray,
    arrays: list[np.ndarray],
    labels: list[str],
    *,
    styles: list[dict[str, Any]] | None = None,
    threshold: float | None = None,
    xlabel: str = "trial (1)",
    ylabel: str,
    rows: str = "tasks",
) -> str:
    """Per trial, over rows: the median, the 10-90 % band and the extremes of each group.

    Parameters
    ----------
    ax : Axes
        Where (the y axis is made logarithmic).
    k : numpy.ndarray
        The trial numbers.
    arrays : list of numpy.ndarray
        One ``(rows, trials)`` array per group; NaN where a row's trials stopped (the
        statistics of a trial are those of the rows that reached it).
    labels : list of str
        Group names (the legend adds ``median (n = rows, m stopped early)``).
    styles : list of dict, optional
        Colour and line style per group (default :func:`~workbench.core.figstyle.palette`).
    threshold : float, optional
        A horizontal reference line.
    xlabel, ylabel : str
        Axis labels, each with its unit in parentheses.
    rows : str
        What a row is, for the note.

    Returns
    -------
    str
        The note for under the figure (what the band and dotted lines are).
    """
    from ..core import figstyle

    styles = styles if styles is not None else figstyle.palette(len(arrays))
    for values, label, style in zip(arrays, labels, styles, strict=True):
        arr = np.asarray(values, float).reshape(-1, k.size)
        # every row with a trial, also those whose trials stopped early (the worst ones)
        arr = arr[np.isfinite(arr).any(axis=1)]
        if not arr.size:
            continue
        stopped = int((~np.isfinite(arr)).any(axis=1).sum())
        med, lo, hi, least, most = _per_trial(arr)
        c = style["color"]
        ax.semilogy(
            k,
            med,
            marker="o",
            linestyle=style["linestyle"],
            color=c,
            label=f"{label} median (n = {arr.shape[0]}".strip()
            + (f", {stopped} stopped early" if stopped else "")
            + ")",
        )
        ax.fill_between(k, lo, hi, color=c, alpha=0.2)
        ax.plot(k, least, ":", color=c, lw=0.8)
        ax.plot(k, most, ":", color=c, lw=0.8)
    if threshold is not None:  # in the y axis' unit, as its label gives it: "RMS error (K)"
        unit = ylabel.rpartition("(")[2].rstrip(")") if ylabel.endswith(")") else ""
        text = f"threshold {threshold:g}" + (f" {unit}" if unit not in ("", "1") else "")
        ax.axhline(float(threshold), **figstyle.reference(linestyle="--", label=text))
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    figstyle.legend_outside(ax)
    return f"Band: 10-90 % of the {rows}; dotted: the extremes."


def _envelope(study: Study, ds: Any, fig: dict[str, Any], f: Any, ax: Any) -> str:
    """A value per trial: the median, the 10-90 % band and the extremes, per group.

    Returns the note of the selection made ("" if none).
    """
    from ..core import figstyle

    by = fig.get("by")
    value = fig["value"]
    view, note = _select(study, ds, fig, set(study.dims))
    trial = view[value].dims[-1]
    k = view[trial].values
    groups = _groups(view, by)
    text = draw_envelope(
        ax, k, [part[value].values for _, part in groups], [label for label, _ in groups],
        styles=_styles(groups, by), threshold=fig.get("threshold"), xlabel=f"{trial} (1)",
        ylabel=_label(ds, value),
    )  # fmt: skip
    figstyle.note(f, text)
    return note


def _line(study: Study, ds: Any, fig: dict[str, Any], f: Any, ax: Any) -> str:
    """A value against one coordinate, one line per group.

    Returns the note of the selection made ("" if none).
    """
    from ..core import figstyle

    by = fig.get("by")
    x, value = fig["x"], fig["value"]
    view, note = _select(study, ds, fig, {x} | ({by} if by else set()))
    ax.set_xscale(fig.get("xscale", "linear"))
    ax.set_yscale(fig.get("yscale", "linear"))
    groups = _groups(view, by)
    text = figstyle.plot_family(
        ax,
        [part[x].values for _, part in groups],
        [part[value].values for _, part in groups],
        [label or value for label, _ in groups],
        styles=_styles(groups, by),
        marker="o",
        markersize=4,
    )
    ax.set_xlabel(_label(ds, x))
    ax.set_ylabel(_label(ds, value))
    if by:
        figstyle.legend_outside(ax)
    figstyle.note(f, text)
    return note


def _scatter(study: Study, ds: Any, fig: dict[str, Any], f: Any, ax: Any) -> str:
    """Values of every task against one coordinate, one marker per series.

    Returns the note of the selection made ("" if none).
    """
    from ..core import figstyle

    by = fig.get("by")
    x = fig["x"]
    view, note = _select(study, ds, fig, {x} | ({by} if by else set()))
    markers = ["x", "o", "s", "^", "d"]
    series = [(name, label, part) for name in fig["values"] for label, part in _groups(view, by)]
    colors = figstyle.palette(len(series))
    for n, (name, label, part) in enumerate(series):
        arr = part[name].transpose(x, ...).values
        xs = np.repeat(part[x].values[:, None], arr.shape[-1], axis=1)
        ok = np.isfinite(arr)
        marker = markers[n % len(markers)]
        filled = marker in ("x", "+")
        color = colors[n]["color"]
        face = {"color": color} if filled else {"facecolors": "none", "edgecolors": color}
        ax.scatter(xs[ok], arr[ok], marker=marker, label=f"{name} {label}".strip(), **face)
    if "hline" in fig:
        ax.axhline(
            float(fig["hline"]),
            **figstyle.reference(linestyle="--", label=f"{fig['hline']:g}"),
        )
    yscale = fig.get("yscale", "linear")
    if yscale == "symlog":
        ax.set_yscale("symlog", linthresh=1e-3)
    else:
        ax.set_yscale(yscale)
    ax.set_xlabel(_label(ds, x))
    units = {ds[v].attrs.get("units", "1") for v in fig["values"] if v in ds.variables}
    shown = units.pop() if len(units) == 1 else "1"
    ax.set_ylabel(", ".join(fig["values"]) + f" ({shown})")
    figstyle.legend_outside(ax)
    return note


def _spectrum(study: Study, ds: Any, fig: dict[str, Any], f: Any, ax: Any) -> str:
    """A value over frequency (log-log), one line per group.

    Returns the note of the selection made ("" if none).
    """
    from ..core import figstyle

    by = fig.get("by")
    value = fig["value"]
    view, note = _select(study, ds, fig, {by} if by else set())
    freq = view[value].dims[-1]
    w = view[freq].values
    pos = w > 0
    ax.set_xscale("log")
    ax.set_yscale("log")
    groups = _groups(view, by)
    text = figstyle.plot_family(
        ax,
        w[pos],
        [np.maximum(part[value].values[pos], 1e-16) for _, part in groups],
        [label or value for label, _ in groups],
        styles=_styles(groups, by),
    )
    if "threshold" in fig:
        ax.axvline(float(fig["threshold"]), **figstyle.reference(label=f"{fig['threshold']:g}"))
    ax.set_xlabel(_label(ds, freq))
    ax.set_ylabel(_label(ds, value))
    if by:
        figstyle.legend_outside(ax)
    figstyle.note(f, text)
    return note


#: The figure kinds of a spec and what draws each.
_KINDS = {
    "heatmap": _heatmap,
    "histogram": _histogram,
    "envelope": _envelope,
    "line": _line,
    "scatter": _scatter,
    "spectrum": _spectrum,
}


def _figure(study: Study, ds: Any, fig: dict[str, Any], plt: Any) -> Any:
    f, ax = plt.subplots(figsize=(6.4, 4.4))
    title = fig.get("title", "")
    note = _KINDS[fig["kind"]](study, ds, fig, f, ax)
    ax.grid(True, which="both", alpha=0.3)
    ax.set_title(
        (title or f"{study.name}: {fig.get('value', ', '.join(fig.get('values', [])))}")
        + (f"\n({note})" if note else ""),
        fontsize=9,
    )
    return f


def draw(study: Study, ds: Any, folder: Path) -> list[Path]:
    """Draw the spec's figures into ``folder`` (PNG); their paths."""
    if not study.figures:
        return []
    from ..core import figstyle

    folder.mkdir(parents=True, exist_ok=True)
    files = []
    for n, fig in enumerate(study.figures):
        name = fig.get("file") or f"{n + 1:02d}_{fig['kind']}_{fig.get('value', 'values')}.png"
        path = fsio.inside(folder, name)  # a plain name from the spec (checked there)
        f = _figure(study, ds, fig, figstyle.plt)
        files.append(figstyle.save(f, path, dpi=130))  # written through fsio: no link followed
    return files


def _stats(v: np.ndarray, below: float | None) -> dict[str, Any]:
    v = v.astype(float).ravel()
    ok = v[np.isfinite(v)]
    out: dict[str, Any] = {"count": int(ok.size), "missing": int(v.size - ok.size)}
    if ok.size:
        q = np.percentile(ok, [5, 50, 95])
        out.update(
            mean=float(ok.mean()),
            std=float(ok.std()),
            min=float(ok.min()),
            p5=float(q[0]),
            median=float(q[1]),
            p95=float(q[2]),
            max=float(ok.max()),
        )
    if below is not None:
        out["below"] = below
        out["fraction_below"] = float((ok < below).mean()) if ok.size else None
        out["count_below"] = int((ok < below).sum())
    return out


def summarise(study: Study, ds: Any) -> dict[str, Any]:
    """The spec's ``[[summary]]`` entries: count, mean, quantiles, fraction below a threshold."""
    out: dict[str, Any] = {
        "tasks": int(ds.attrs["tasks"]),
        "done": int(ds.attrs["tasks_done"]),
        "failed": int(ds.attrs["tasks_failed"]),
        "entries": [],
    }
    for s in study.summaries:
        value, by, below = s["value"], s.get("by"), s.get("below")
        entry: dict[str, Any] = {"value": value, "by": by, "groups": {}}
        for label, part in _groups(ds, by):
            entry["groups"][label or "all"] = _stats(part[value].values, below)
        out["entries"].append(entry)
    return out
