"""One style for every figure of the workbench: the report, the studies, the sweep figures.

What a reader must be able to do with a figure, and how this module sees to it:

- **tell every line apart**: :func:`palette` gives ``n`` styles that differ in colour
  (Okabe-Ito's colour-blind-safe set, or a sequential colour map for ordered families
  such as the Bernstein order M) and, beyond eight, in line style; no two are alike;
- **see lines that coincide**: :func:`plot_family` finds curves that lie on top of each
  other (:func:`coincident`) and draws the later ones dashed and thinner over a wider
  first one, and returns a sentence that says so for the caption (:func:`note` puts it
  on a figure that has no caption);
- **read the legend without covering data**: :func:`legend_outside` puts it beside or
  above the axes, and :func:`save` makes room for it;
- **read log axes**: :func:`save` labels 1-2-5 ticks on log axes that span three decades
  or less (0.05, 0.1, 0.2, 0.5, 1) and decades on wider ones;
- **check it**: :func:`lint` lists what a reader could not tell apart or read (two
  labelled lines of one style, a legend entry whose line is hidden or empty, a legend
  over the data, an axis without a unit, a log axis with fewer than three labels);
  inside :func:`linting` every figure that is saved is checked.

Figures are written as PNG through :mod:`workbench.fsio` (a temporary name renamed over
the final one), so a figure on disk is always whole.
"""

from __future__ import annotations

import contextlib
import io
import math
import re
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after choosing the backend)
import numpy as np  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402
from matplotlib.colors import to_hex, to_rgba  # noqa: E402
from matplotlib.ticker import (  # noqa: E402
    FuncFormatter,
    LogFormatterSciNotation,
    LogLocator,
    NullFormatter,
)

__all__ = [
    "COLORS",
    "REFERENCE",
    "reference",
    "plt",
    "palette",
    "coincident",
    "plot_family",
    "legend_outside",
    "note",
    "style_log_axes",
    "save",
    "lint",
    "linting",
]

#: Okabe and Ito's colour-blind-safe colours (their yellow replaced by a dark ochre,
#: readable on white), in the order lines take them.
COLORS = (
    "#0072B2",  # blue
    "#D55E00",  # vermillion
    "#009E73",  # bluish green
    "#CC79A7",  # reddish purple
    "#E69F00",  # orange
    "#56B4E9",  # sky blue
    "#000000",  # black
    "#8C6D1F",  # ochre
)

#: Line styles beyond the colours: lines 1-8 solid, 9-16 dashed, ...
LINESTYLES = ("-", "--", "-.", ":")

#: Markers of the lines drawn over a coincident first one, at staggered points.
MARKERS = ("s", "^", "D", "v", "o", "P", "X", "*")

#: Dash patterns of the lines drawn over a coincident first one (none of LINESTYLES).
OVERLAYS = ((0, (6.0, 3.0)), (0, (1.5, 2.0)), (0, (8.0, 2.0, 2.0, 2.0)), (0, (3.0, 1.0)))

#: Style of reference lines (thresholds, cutoffs, bounds): grey, thin, dotted.
REFERENCE: dict[str, Any] = {"color": "0.35", "linewidth": 0.9, "linestyle": ":"}


def reference(label: str | None = None, **changes: Any) -> dict[str, Any]:
    """Keyword arguments of a reference line (:data:`REFERENCE`), with its label."""
    out: dict[str, Any] = dict(REFERENCE, **changes)
    if label is not None:
        out["label"] = label
    return out


#: Legend text size, pt.
LEGEND_SIZE = 7.5

_DPI = 150
_PAD = 0.12  # in, around a legend outside the axes


def palette(n: int, *, ordered: bool = False) -> list[dict[str, Any]]:
    """``n`` line styles no two of which are alike (colour, line style).

    Parameters
    ----------
    n : int
        Number of lines.
    ordered : bool
        The lines are an ordered family (an order M, a noise level): colours from
        the sequential colour map viridis, alternately solid and dashed, so that
        neighbours differ twice. Otherwise the colours of :data:`COLORS`, then the
        same colours dashed, dash-dotted, dotted (up to 32 lines).

    Returns
    -------
    list of dict
        Keyword arguments of :meth:`matplotlib.axes.Axes.plot` (``color``, ``linestyle``).

    Raises
    ------
    ValueError
        For more lines than there are distinct styles (unordered, more than 32).
    """
    if n <= 0:
        return []
    if ordered:
        cmap = matplotlib.colormaps["viridis"]
        shades = np.linspace(0.0, 0.88, n) if n > 1 else [0.0]
        return [
            {"color": to_hex(cmap(s)), "linestyle": LINESTYLES[i % 2]} for i, s in enumerate(shades)
        ]
    if n > len(COLORS) * len(LINESTYLES):
        raise ValueError(f"at most {len(COLORS) * len(LINESTYLES)} distinct line styles, not {n}")
    return [
        {"color": COLORS[i % len(COLORS)], "linestyle": LINESTYLES[i // len(COLORS)]}
        for i in range(n)
    ]


def coincident(
    ys: Sequence[np.ndarray],
    *,
    log: bool = False,
    tol: float = 0.006,
    share: float = 0.4,
    x: np.ndarray | None = None,
    logx: bool = False,
) -> list[list[int]]:
    """Groups of curves (sampled on one x) that lie on top of each other.

    Two curves coincide where they differ by less than ``tol`` of the joint range
    of all of them (in log10 for a log axis: one or two pixels on a figure 250 pixels
    high); they are a group if they do on at least ``share`` of the x axis as drawn
    (each point weighted by its share of the axis, so that the dense end of a
    linear grid on a log axis does not outweigh the rest).

    Parameters
    ----------
    ys : sequence of ndarray
        The curves, all of one length.
    log : bool
        The y axis is logarithmic.
    tol : float
        Tolerance, a share of the joint range.
    share : float
        Share of the x axis on which two curves must coincide.
    x : ndarray, optional
        The abscissa (default: evenly spaced).
    logx : bool
        The x axis is logarithmic.

    Returns
    -------
    list of list of int
        Groups of at least two indices into ``ys``, in order.
    """
    data = [np.asarray(y, float) for y in ys]
    if len(data) < 2:
        return []
    if log:
        data = [np.log10(np.where(y > 0, y, np.nan)) for y in data]
    stacked = np.vstack(data)
    finite = stacked[np.isfinite(stacked)]
    span = float(finite.max() - finite.min()) if finite.size else 0.0
    atol = tol * span if span > 0 else 1e-12
    n = stacked.shape[1]
    xs = np.arange(n, dtype=float) if x is None else np.asarray(x, float)
    if logx:
        xs = np.log10(np.where(xs > 0, xs, np.nan))
    weight = np.abs(np.gradient(xs)) if n > 1 else np.ones(n)
    weight = np.where(np.isfinite(weight), weight, 0.0)
    groups: list[list[int]] = []
    taken: set[int] = set()
    for i in range(len(data)):
        if i in taken:
            continue
        group = [i]
        for j in range(i + 1, len(data)):
            if j in taken:
                continue
            with np.errstate(invalid="ignore"):
                close = np.abs(data[i] - data[j]) <= atol
            ok = np.isfinite(data[i]) & np.isfinite(data[j])
            total = float(weight[ok].sum())
            if total > 0 and float(weight[close & ok].sum()) >= share * total:
                group.append(j)
        if len(group) > 1:
            groups.append(group)
            taken.update(group)
    return groups


def plot_family(
    ax: Any,
    x: np.ndarray | Sequence[np.ndarray],
    ys: Sequence[np.ndarray],
    labels: Sequence[str],
    *,
    ordered: bool = False,
    styles: Sequence[Mapping[str, Any]] | None = None,
    logy: bool | None = None,
    linewidth: float = 1.4,
    **common: Any,
) -> str:
    """Plot a family of curves in distinct styles; coincident ones drawn so that each shows.

    Parameters
    ----------
    ax : Axes
        Where.
    x : ndarray or sequence of ndarray
        Abscissa of every curve, or one per curve.
    ys : sequence of ndarray
        The curves.
    labels : sequence of str
        Their legend labels.
    ordered : bool
        An ordered family (see :func:`palette`).
    styles : sequence of mapping, optional
        Styles instead of :func:`palette`'s (colour, line style, marker, ...).
    logy : bool, optional
        The y axis is logarithmic (default: as ``ax`` is now).
    linewidth : float
        Line width of a curve that coincides with none, pt.
    **common
        Further keyword arguments of every curve (``marker``, ``markersize``).

    Returns
    -------
    str
        A sentence naming the curves that coincide ("Coincide on much of the axis:
        M = 4 and M = 5 (drawn dashed ...)"), or ``""``.
    """
    n = len(ys)
    xs = list(x) if isinstance(x, list | tuple) else [np.asarray(x)] * n
    chosen = [dict(s) for s in (styles if styles is not None else palette(n, ordered=ordered))]
    log = ax.get_yscale() == "log" if logy is None else logy
    same_x = all(np.shape(a) == np.shape(xs[0]) and np.array_equal(a, xs[0]) for a in xs)
    logx = ax.get_xscale() == "log"
    groups = coincident(ys, log=log, x=xs[0], logx=logx) if same_x else []
    widths = [linewidth] * n
    for group in groups:
        widths[group[0]] = linewidth + 1.2
        first = chosen[group[0]]
        taken = {(str(c.get("color")), c.get("linestyle")) for c in chosen}
        if first.get("linestyle") != "-" and (str(first.get("color")), "-") not in taken:
            first["linestyle"] = "-"  # the wide line under the others: solid
        for rank, i in enumerate(group[1:]):
            chosen[i]["linestyle"] = OVERLAYS[rank % len(OVERLAYS)]
            chosen[i]["marker"] = MARKERS[rank % len(MARKERS)]
            chosen[i]["markersize"] = 5.0
            chosen[i]["markerfacecolor"] = "none"
            # each overlay's markers between the others': on a few points, every k-th point
            # in turn; on a dense line, evenly along it as drawn (a share of the diagonal)
            k = len(group) - 1
            if len(np.atleast_1d(xs[i])) <= 30:
                chosen[i]["markevery"] = (rank, k)
            else:
                chosen[i]["markevery"] = (0.02 + 0.08 * rank / k, 0.08)
            widths[i] = max(0.9, linewidth - 0.2)
    for i in range(n):
        style = {"linewidth": widths[i], **common, **chosen[i]}
        ax.plot(xs[i], ys[i], label=labels[i], **style)
    if not groups:
        return ""
    parts = []
    for group in groups:
        names = [labels[i] for i in group]
        parts.append(", ".join(names[:-1]) + f" and {names[-1]}")
    return (
        "Coincide on much of the axis: "
        + "; ".join(parts)
        + " (drawn dashed with markers over a wider first line)."
    )


def legend_outside(ax: Any, *, where: str = "right", **kwargs: Any) -> Any:
    """A legend beside (``right``) or above (``above``) the axes, never over the data.

    :func:`save` widens (or heightens) the figure by the legend's size, so the axes
    keep theirs. Further keyword arguments go to :meth:`~matplotlib.axes.Axes.legend`
    (``handles``, ``labels``, ``ncol``, ``title``).
    """
    kwargs.setdefault("fontsize", LEGEND_SIZE)
    kwargs.setdefault("frameon", False)
    if where == "right":
        legend = ax.legend(
            loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, **kwargs
        )
    elif where == "above":
        kwargs.setdefault("ncol", 2)
        legend = ax.legend(
            loc="lower left", bbox_to_anchor=(0.0, 1.01), borderaxespad=0.0, **kwargs
        )
    else:
        raise ValueError(f"where must be 'right' or 'above', not {where!r}")
    legend._workbench_where = where  # read by save()
    return legend


def note(fig: Any, text: str, width: int = 110) -> None:
    """Small text under the figure (what a caption would say), wrapped at ``width`` characters.

    It is placed below the figure's lower edge, under the axis labels; :func:`save`
    without fixed margins (a fitted bounding box) takes it in.
    """
    if text:
        import textwrap

        fig.text(0.01, -0.01, textwrap.fill(text, width), fontsize=7, ha="left", va="top")


def _plain(value: float, _pos: object = None) -> str:
    if value <= 0:
        return ""
    if 1e-3 <= value < 1e5:
        return f"{value:g}"
    exp = math.floor(math.log10(value) + 1e-9)
    mant = value / 10**exp
    if abs(mant - 1) < 1e-9:
        return f"$10^{{{exp}}}$"
    return f"${mant:g}\\times10^{{{exp}}}$"


def style_log_axes(fig: Any) -> None:
    """Readable ticks on every log axis of ``fig`` for its current limits.

    Up to 0.6 decades: 1-9 labelled; up to 1.5: 1, 2, 3, 5; up to three: 1, 2, 5
    (plain numbers: 0.05 0.1 0.2 ...); wider: decades labelled, 2 and 5 as unlabelled
    minor ticks.
    """
    for ax in fig.axes:
        for axis, limits in ((ax.xaxis, ax.get_xlim), (ax.yaxis, ax.get_ylim)):
            if axis.get_scale() != "log":
                continue
            lo, hi = sorted(limits())
            if not (lo > 0 and hi > lo):
                continue
            span = math.log10(hi / lo)
            if span <= 3.0:
                if span <= 0.6:
                    subs: tuple[float, ...] = tuple(float(k) for k in range(1, 10))
                elif span <= 1.5:
                    subs = (1.0, 2.0, 3.0, 5.0)
                else:
                    subs = (1.0, 2.0, 5.0)
                axis.set_major_locator(LogLocator(base=10.0, subs=subs))
                axis.set_major_formatter(FuncFormatter(_plain))
                axis.set_minor_locator(LogLocator(base=10.0, subs=tuple(range(2, 10))))
            else:
                axis.set_major_locator(LogLocator(base=10.0, numticks=12))
                axis.set_major_formatter(LogFormatterSciNotation())
                axis.set_minor_locator(LogLocator(base=10.0, subs=(2.0, 5.0), numticks=12))
            axis.set_minor_formatter(NullFormatter())


def _legend_room(fig: Any) -> tuple[float, float]:
    """Inches the outside legends need to the right of and above their axes."""
    legends = [ax.get_legend() for ax in fig.axes]
    outside = [lg for lg in legends if lg is not None and hasattr(lg, "_workbench_where")]
    if not outside:
        return 0.0, 0.0
    renderer = fig.canvas.get_renderer()
    right = above = 0.0
    for lg in outside:
        box = lg.get_window_extent(renderer)
        if lg._workbench_where == "right":
            right = max(right, box.width / fig.dpi + _PAD)
        else:
            above = max(above, box.height / fig.dpi + _PAD)
    return right, above


def save(
    fig: Any,
    path: str | Path,
    *,
    dpi: int = _DPI,
    margins: Mapping[str, float] | None = None,
) -> Path:
    """Style the log axes, lay ``fig`` out, write it to ``path`` and close it.

    Parameters
    ----------
    fig : Figure
        The figure.
    path : path-like
        The file, PNG (or the format its suffix names); replaced atomically, its folder made.
    dpi : int
        Resolution, dots per inch.
    margins : mapping, optional
        Fixed margins in inches (``left``, ``right``, ``top``, ``bottom``, and
        ``hspace``/``wspace`` as shares), the room for outside legends added:
        one draw of the figure. Without them the bounding box is fitted to what
        is drawn (``bbox_inches="tight"``), which costs a second pass.

    Returns
    -------
    Path
    """
    from .fsio import replace_file

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    style_log_axes(fig)
    fig._workbench_name = path.name  # what linting() calls it
    buf = io.BytesIO()
    fmt = path.suffix[1:].lower() or "png"
    if margins is None:
        fig.savefig(buf, format=fmt, dpi=dpi, bbox_inches="tight", pad_inches=0.08)
    else:
        right_room, top_room = _legend_room(fig)
        w, h = fig.get_size_inches()
        w2, h2 = w + right_room, h + top_room
        fig.set_size_inches(w2, h2)
        kw = {
            "left": margins.get("left", 0.86) / w2,
            "right": 1 - (margins.get("right", 0.16) + right_room) / w2,
            "top": 1 - (margins.get("top", 0.37) + top_room) / h2,
            "bottom": margins.get("bottom", 0.62) / h2,
        }
        for key in ("hspace", "wspace"):
            if key in margins:
                kw[key] = margins[key]
        fig.subplots_adjust(**kw)
        fig.savefig(buf, format=fmt, dpi=dpi)
    plt.close(fig)
    replace_file(path, buf.getvalue())
    return path


# -- the check ---------------------------------------------------------------------------


@contextlib.contextmanager
def linting() -> Iterator[list[str]]:
    """While active, every matplotlib figure that is saved is checked by :func:`lint` first.

    Whatever saves it (:func:`save`, or ``Figure.savefig`` called directly), so that
    a test sees every figure a piece of code makes.

    Yields
    ------
    list of str
        Grows by one line per problem, ``"<file>: <problem>"``.
    """
    from matplotlib.figure import Figure

    found: list[str] = []
    original = Figure.savefig

    def checked(self: Any, fname: Any, *args: Any, **kwargs: Any) -> Any:
        name = getattr(self, "_workbench_name", None) or Path(str(fname)).name
        found.extend(f"{name}: {p}" for p in lint(self))
        return original(self, fname, *args, **kwargs)

    Figure.savefig = checked  # type: ignore[method-assign]
    try:
        yield found
    finally:
        Figure.savefig = original  # type: ignore[method-assign]


_UNIT = re.compile(r"\([^()]*\)\s*$")
_NUMERIC = re.compile(r"[\s$+\-.0-9eE^{}\\]*(times)?[\s$+\-.0-9eE^{}\\]*")


def _tick_text(t: Any) -> str:
    return t.get_text().replace("\\mathdefault", "").replace("\u2212", "-")


def _drawn(line: Any) -> bool:
    if not line.get_visible() or line.get_alpha() == 0:
        return False
    if line.get_linestyle() in ("None", " ", "") and line.get_marker() in ("None", None, "", " "):
        return False
    xy = np.asarray(line.get_xydata(), float)
    return bool(xy.size and np.isfinite(xy).all(axis=1).any())


def _style_key(line: Any) -> tuple:
    dashes = getattr(line, "_unscaled_dash_pattern", None)
    rgba = tuple(round(c, 3) for c in to_rgba(line.get_color()))
    marker = line.get_marker()
    marker = None if marker in ("None", None, "", " ") else str(marker)
    ls = line.get_linestyle()
    return (rgba, ls if ls in ("None", " ", "") else (ls, str(dashes)), marker)


def _label(artist: Any) -> str | None:
    text = artist.get_label()
    return None if not text or text.startswith("_") else str(text)


def _display(line: Any) -> np.ndarray:
    xy = np.asarray(line.get_xydata(), float)
    return line.get_transform().transform(xy)


def _covers(top: Any, low: Any, ax: Any) -> bool:
    """Whether ``top`` hides ``low``: on one x, within about a pixel along half of the drawn
    x axis or more, solid and at least as wide, and ``low`` has no marker of its own showing
    (:func:`plot_family` treats as coincident a little more than this, so that what it
    draws passes)."""
    a, b = np.asarray(low.get_xydata(), float), np.asarray(top.get_xydata(), float)
    if a.shape != b.shape or not np.allclose(a[:, 0], b[:, 0], equal_nan=True):
        return False
    if top.get_linestyle() != "-" or top.get_linewidth() < low.get_linewidth():
        return False
    low_marker = low.get_marker() not in ("None", None, "", " ")
    if low_marker and (
        top.get_marker() != low.get_marker() or top.get_markersize() < low.get_markersize()
    ):
        return False
    da, db = _display(low), _display(top)
    ok = np.isfinite(da).all(axis=1) & np.isfinite(db).all(axis=1)
    if not ok.any():
        return False
    dist = np.hypot(*(da[ok] - db[ok]).T)
    weight = np.abs(np.gradient(da[ok][:, 0])) if ok.sum() > 1 else np.ones(1)
    total = float(weight.sum())
    return bool(total > 0 and float(weight[dist <= 1.5].sum()) >= 0.5 * total)


def _in_view(artist: Any, ax: Any) -> bool:
    box = ax.bbox
    paths: list[Any] = list(artist.get_paths()) if isinstance(artist, PolyCollection) else []
    if hasattr(artist, "get_xydata"):
        pts = _display(artist)
    elif any(np.shape(p.vertices)[0] > 1 for p in paths):
        verts = np.vstack([p.vertices for p in paths])  # fills, filled areas
        with np.errstate(all="ignore"):
            pts = artist.get_transform().transform(verts)
    elif hasattr(artist, "get_offsets") and len(np.asarray(artist.get_offsets())):
        pts = artist.get_offset_transform().transform(np.asarray(artist.get_offsets(), float))
    else:
        return True  # patches: drawn where they are
    ok = np.isfinite(pts).all(axis=1)
    pts = pts[ok]
    inside = (
        (pts[:, 0] >= box.x0 - 1)
        & (pts[:, 0] <= box.x1 + 1)
        & (pts[:, 1] >= box.y0 - 1)
        & (pts[:, 1] <= box.y1 + 1)
    )
    return bool(inside.any())


def _dense(line: Any, per: int = 24) -> np.ndarray:
    pts = _display(line)
    pts = pts[np.isfinite(pts).all(axis=1)]
    if len(pts) < 2:
        return pts
    t = np.linspace(0.0, 1.0, per)[:, None, None]
    segs = pts[:-1][None] * (1 - t) + pts[1:][None] * t
    return segs.reshape(-1, 2)


def _artists(ax: Any) -> list[Any]:
    return [*ax.lines, *ax.collections, *ax.patches]


def _legend_problems(ax: Any, legend: Any, renderer: Any) -> list[str]:
    out = []
    texts = [t.get_text() for t in legend.get_texts()]
    artists = [a for a in _artists(ax) if _label(a) is not None]
    for twin in ax.get_shared_x_axes().get_siblings(ax):
        if twin is not ax and twin.bbox.bounds == ax.bbox.bounds:
            artists += [a for a in _artists(twin) if _label(a) is not None]
    for text in texts:
        named = [a for a in artists if a.get_label() == text]
        if not named:
            continue  # a legend made of proxies: nothing to look at
        shown = [
            a
            for a in named
            if a.get_visible() and (not hasattr(a, "get_xydata") or _drawn(a)) and _in_view(a, ax)
        ]
        if not shown:
            out.append(f"legend entry {text!r} has no visible line in the axes")
    if getattr(legend, "_workbench_where", None) is None:
        box = legend.get_window_extent(renderer)
        for line in ax.get_lines():
            if not _drawn(line):
                continue
            pts = _dense(line)
            inside = (
                (pts[:, 0] > box.x0)
                & (pts[:, 0] < box.x1)
                & (pts[:, 1] > box.y0)
                & (pts[:, 1] < box.y1)
            )
            if inside.any():
                out.append(f"the legend covers the line {line.get_label()!r}")
                break
    return out


def _axis_problems(ax: Any) -> list[str]:
    out = []
    for name, axis in (("x", ax.xaxis), ("y", ax.yaxis)):
        if not axis.get_visible():
            continue
        labels = [t for t in axis.get_ticklabels() if t.get_visible() and t.get_text().strip()]
        if not labels:
            continue
        lo, hi = sorted(ax.get_xlim() if name == "x" else ax.get_ylim())
        numeric = all(_NUMERIC.fullmatch(_tick_text(t)) for t in labels)
        if not numeric:
            continue  # a categorical axis (methods, plants): its ticks say what it is
        text = axis.get_label().get_text()
        if not _UNIT.search(text):
            out.append(f"{name} axis {text!r} has no unit in parentheses")
        if axis.get_scale() == "log":
            shown = [
                t
                for t, loc in zip(axis.get_ticklabels(), axis.get_ticklocs(), strict=False)
                if t.get_text().strip() and lo * (1 - 1e-9) <= loc <= hi * (1 + 1e-9)
            ]
            if len(shown) < 3:
                out.append(f"log {name} axis {text!r} has {len(shown)} labelled ticks (< 3)")
    return out


def lint(fig: Any) -> list[str]:
    """What a reader could not tell apart or read in ``fig``, one line each.

    Checked per axes: two labelled lines of one colour, line style and marker;
    a legend entry without a visible line in view, or whose line another one
    hides (on top of it, solid, at least as wide, within about a pixel on half of
    its points); a legend inside the axes over a line; an axis with numeric tick
    labels whose label ends without a unit in parentheses; a log axis with fewer
    than three labelled ticks in view. The figure is drawn once (Agg).

    Parameters
    ----------
    fig : Figure
        A figure, drawn or not.

    Returns
    -------
    list of str
        Empty for a figure without such problems.
    """
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    problems: list[str] = []
    for n, ax in enumerate(fig.axes):
        where = f"axes {n + 1}" + (f" ({ax.get_title()!r})" if ax.get_title() else "")
        lines = [ln for ln in ax.get_lines() if _drawn(ln)]
        seen: dict[tuple, str] = {}
        for line in lines:
            label = _label(line)
            if label is None:
                continue
            key = _style_key(line)
            if key in seen and seen[key] != label:
                problems.append(f"{where}: {seen[key]!r} and {label!r} have one colour and style")
            seen.setdefault(key, label)
        order = sorted(range(len(lines)), key=lambda i: (lines[i].get_zorder(), i))
        for a_pos, i in enumerate(order):
            low = lines[i]
            if _label(low) is None:
                continue
            for j in order[a_pos + 1 :]:
                if _style_key(lines[j]) == _style_key(low):
                    continue  # one family in one style (the other singular values): it shows
                if _covers(lines[j], low, ax):
                    problems.append(
                        f"{where}: {_label(low)!r} is hidden under {lines[j].get_label()!r}"
                    )
                    break
        legend = ax.get_legend()
        if legend is not None and legend.get_visible():
            problems += [f"{where}: {p}" for p in _legend_problems(ax, legend, renderer)]
        problems += [f"{where}: {p}" for p in _axis_problems(ax)]
    return problems
