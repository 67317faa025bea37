"""The figure style and its check: every figure's lines can be told apart and read.

The check (:func:`workbench.figstyle.lint`) is tested here on figures made to break
each rule; the figures of the report, the studies and the sweeps are checked where
they are drawn (tests/trials/test_report.py, tests/test_studies.py, ...), inside
:func:`workbench.figstyle.linting`.
"""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.colors import to_rgba

from workbench import figstyle
from workbench.figstyle import plt

X = np.logspace(-3, 0, 200)


def _styles(fig):
    return [
        (to_rgba(ln.get_color()), ln.get_linestyle(), str(ln._unscaled_dash_pattern))
        for ax in fig.axes
        for ln in ax.get_lines()
    ]


@pytest.mark.parametrize("n", [1, 7, 8, 9, 12, 16, 32])
@pytest.mark.parametrize("ordered", [False, True])
def test_palette_styles_are_distinct(n, ordered):
    styles = figstyle.palette(n, ordered=ordered)
    keys = {(to_rgba(s["color"]), s["linestyle"]) for s in styles}
    assert len(styles) == n and len(keys) == n
    if not ordered and n <= len(figstyle.COLORS):  # few lines: colours alone tell them apart
        assert len({s["color"] for s in styles}) == n


def test_a_clean_figure_passes():
    fig, ax = plt.subplots()
    text = figstyle.plot_family(ax, X, [X**k for k in (0.5, 1.0, 2.0)], ["a", "b", "c"])
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("gain (1)")
    figstyle.legend_outside(ax)
    figstyle.style_log_axes(fig)
    assert text == ""
    assert figstyle.lint(fig) == []
    plt.close(fig)


def test_lines_of_one_style_are_found():
    fig, ax = plt.subplots()
    ax.plot(X, X, color="C0", label="M = 1")
    ax.plot(X, 2 * X, color="C0", label="M = 11")  # the 10-colour cycle came round
    ax.set(xlabel="x (1)", ylabel="y (1)")
    problems = figstyle.lint(fig)
    assert any("'M = 1' and 'M = 11' have one colour and style" in p for p in problems)
    plt.close(fig)


def test_a_hidden_line_is_found_and_plot_family_shows_it():
    y = np.sqrt(X)
    fig, ax = plt.subplots()
    ax.plot(X, y, "o-", color="C2", label="norm-optimal")
    ax.plot(X, y, "o-", color="C3", label="constrained")  # exactly on top
    ax.set(xlabel="x (1)", ylabel="y (1)")
    assert any("'norm-optimal' is hidden under 'constrained'" in p for p in figstyle.lint(fig))
    plt.close(fig)

    fig, ax = plt.subplots()
    text = figstyle.plot_family(ax, X, [y, y, 2 * y], ["norm-optimal", "constrained", "paper"])
    ax.set(xlabel="x (1)", ylabel="y (1)")
    figstyle.legend_outside(ax)
    assert text.startswith("Coincide on much of the axis: norm-optimal and constrained (")
    assert figstyle.lint(fig) == []
    assert len(set(_styles(fig))) == 3
    plt.close(fig)


def test_a_legend_over_the_data_and_an_empty_entry_are_found():
    fig, ax = plt.subplots()
    ax.plot([0, 1], [1, 1], color="C0", label="crosses the legend")
    ax.plot([0, 1], [np.nan, np.nan], color="C1", label="nothing")
    ax.set_ylim(0, 2)
    ax.set(xlabel="x (1)", ylabel="y (1)")
    ax.legend(loc="center left")
    problems = figstyle.lint(fig)
    assert any("the legend covers the line 'crosses the legend'" in p for p in problems)
    assert any("legend entry 'nothing' has no visible line" in p for p in problems)
    plt.close(fig)


def test_units_and_log_labels_are_checked():
    fig, ax = plt.subplots()
    ax.semilogy(np.arange(1, 11), np.linspace(1.1, 0.05, 10), color="k")
    ax.set(xlabel="trial k", ylabel="RMS (K)")
    problems = figstyle.lint(fig)  # matplotlib's own ticks: only 1 and 0.1 labelled
    assert any("x axis 'trial k' has no unit" in p for p in problems)
    assert any("log y axis 'RMS (K)' has 2 labelled ticks" in p for p in problems)
    figstyle.style_log_axes(fig)  # 1-2-5: 0.05, 0.1, 0.2, 0.5, 1
    labels = [t.get_text() for t in ax.yaxis.get_ticklabels() if t.get_text()]
    assert not any("log y axis" in p for p in figstyle.lint(fig))
    assert {"0.1", "0.2", "0.5", "1"} <= set(labels)
    plt.close(fig)


def test_save_writes_whole_files_and_linting_collects(tmp_path):
    fig, ax = plt.subplots()
    ax.plot(X, X, color="C0", label="a")
    ax.plot(X, X + 1, color="C0", label="b")
    with figstyle.linting() as problems:
        path = figstyle.save(fig, tmp_path / "sub" / "f.png", margins={})
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p for p in problems if "'a' and 'b'" in p and p.startswith("f.png: ")]
    assert not list((tmp_path / "sub").glob("*.tmp"))


def test_every_kind_of_sweep_figure_can_be_read(tmp_path):
    """The figures of ``workbench sweep`` (workbench/sweep/figures.py), every kind, on a
    labelled dataset shaped like a sweep's: lines told apart, legends outside, units."""
    from types import SimpleNamespace

    import xarray as xr

    from workbench.sweep.figures import draw

    rng = np.random.default_rng(0)
    methods, orders, g = ["hinf-bounded", "proposed"], np.arange(1, 13), np.array([10.0, 20.0])
    w = np.logspace(-3, 0, 60)
    err = np.array([[[10.0 ** -(m // 2) * (1 + x) for x in w] for _ in g] for m in orders])
    ds = xr.Dataset(
        {
            "margin": (
                ("method", "g", "sample"),
                0.8 + 0.1 * rng.random((2, 2, 40)),
                {"units": "1"},
            ),
            "rms": (
                ("method", "g", "sample", "trial"),
                np.exp(-np.arange(10) / 3)[None, None, None] * (1 + rng.random((2, 2, 40, 1))),
                {"units": "K"},
            ),  # fmt: skip
            "hinf": (("method", "g"), [[0.87, 0.8], [0.93, 0.9]], {"units": "1"}),
            "rel_error": (("order", "g", "omega"), err, {"units": "1"}),
            "poles_real": (("order", "g", "root"), -rng.random((12, 2, 3)), {"units": "1/s"}),
            "build_seconds": (("order", "g"), 1e-3 * orders[:, None] ** 2 + 0 * g, {"units": "s"}),
        },
        coords={
            "method": methods,
            "g": g,
            "sample": np.arange(40),
            "trial": np.arange(1, 11),
            "order": orders,
            "omega": w,
            "root": np.arange(3),
        },  # fmt: skip
    )
    ds["g"].attrs["units"] = "1"
    ds["omega"].attrs["units"] = "rad/s"
    figures = [
        {"kind": "heatmap", "x": "g", "y": "method", "value": "hinf"},
        {"kind": "histogram", "value": "margin", "by": "method", "threshold": 1.0},
        {"kind": "envelope", "value": "rms", "by": "method", "threshold": 0.1},
        {"kind": "line", "x": "order", "value": "build_seconds", "by": "g", "yscale": "log"},
        {"kind": "scatter", "x": "order", "values": ["poles_real"], "by": "g"},
        {"kind": "spectrum", "value": "rel_error", "by": "order", "threshold": 0.1},
    ]
    study = SimpleNamespace(name="t", dims=["method", "g", "order"], figures=figures)
    with figstyle.linting() as problems:
        files = draw(study, ds, tmp_path)
    assert len(files) == len(figures) and all(f.stat().st_size > 0 for f in files)
    assert problems == []
