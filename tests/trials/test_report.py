"""The report draws the run's settings, not fixed numbers; its figures can be read."""

from __future__ import annotations

import numpy as np
import pytest

from workbench import figstyle, report
from workbench.disturbances import Disturbances, DisturbanceSettings


@pytest.fixture(scope="module")
def drawn(tmp_path_factory, loop, qfilter, learning, reference):
    """Write a report with settings other than the defaults; keep every figure's lines."""
    tmp_path = tmp_path_factory.mktemp("report")
    settings = DisturbanceSettings(segment=4, from_trial=3, noise_std=0.05)
    figures = {}
    save = figstyle.save

    def keep(fig, path, **kw):
        figures[path.name] = [
            {
                "title": ax.get_title(),
                "ylabel": ax.get_ylabel(),
                "lines": {ln.get_label(): ln.get_xydata() for ln in ax.get_lines()},
            }
            for ax in fig.axes
        ]
        figures[path.name + ":suptitle"] = fig._suptitle.get_text() if fig._suptitle else ""
        return save(fig, path, **kw)

    dist = Disturbances(settings, 6, reference.samples, reference.sample_time, 4)
    rms = {"ii": np.linspace(1.0, 0.3, 6), "iii": np.linspace(1.0, 0.1, 6)}
    measured = {tag: np.sqrt(v**2 + 0.05**2) for tag, v in rms.items()}
    with pytest.MonkeyPatch.context() as mp, figstyle.linting() as problems:
        mp.setattr(figstyle, "save", keep)
        files = report.write_report(
            tmp_path,
            loop=loop,
            qfilter=qfilter,
            learning={"i": learning, "ii": learning, "iii": learning},
            reference=reference,
            disturbance=dist.heat_flow_profile(),
            rms=rms,
            rms_measured=measured,
            rows=[{"key": "trials_iii", "quantity": "q", "paper": 3, "this_run": None}],
            plant="midr:3",
            disturbances=settings,
            threshold=0.25,
            bound=15.0,
            header={"workbench": "0.1.0", "noise": "0.05 K"},
            rules=[("counts", "agree if equal")],
        )
    return files, figures, problems


def test_figures_and_captions_follow_the_run_settings(drawn):
    files, figures, _ = drawn
    html = files["report"].read_text()
    assert "Peltier 4 (right axis, on from trial 3)" in html
    assert "plus the 0.05 K sensor noise" in html and "Threshold 0.25 K dotted" in html
    assert "<td>none</td>" in html  # a count of trials that never came is "none", not "-"
    assert "<table class='header'><tr><th>workbench</th><td>0.1.0</td>" in html
    assert "<b>counts</b>: agree if equal." in html
    fig8 = figures["fig8_rms.png"][0]
    assert "plant midr:3 (simulated), noise 0.05 K" in fig8["title"]
    lines = fig8["lines"]
    assert np.all(lines["disturbance on (trial 3)"][:, 0] == 3)
    assert np.all(lines["threshold 0.25 K"][:, 1] == 0.25)
    assert {"(iii) proposed (38): true error", "(iii) proposed (38): measured error"} <= set(lines)
    right = [ax for ax in figures["fig7_reference.png"] if ax["ylabel"].startswith("heat flow")]
    assert right[0]["ylabel"] == "heat flow of Peltier 4 (W)"
    assert "Qdot_4 from trial 3 (right axis)" in right[0]["lines"]
    fig6 = figures["fig6_designs_ii_iii.png"]
    assert fig6[0]["title"].startswith("Fig. 6: designs (ii) and (iii), |L| <= 15")
    # the bound the title names is drawn, at 15, on the |L| panel
    assert np.all(fig6[0]["lines"]["bound g = 15"][:, 1] == 15.0)


def test_every_figure_of_the_report_can_be_read(drawn):
    """No two lines of one style, no legend entry without a visible line, no legend over the
    data, units on every axis, at least three labels on every log axis (figstyle.lint)."""
    files, _, problems = drawn
    assert {k for k in files if k.startswith("fig")} == {f"fig{n}" for n in range(3, 9)}
    assert problems == []


def test_a_measured_plant_has_no_true_error_line(tmp_path, loop, qfilter, reference):
    rms = {"ii": np.linspace(1.0, 0.3, 4), "iii": np.linspace(1.0, 0.2, 4)}
    seen = {}
    save = figstyle.save

    def keep(fig, path, **kw):
        seen["labels"] = [ln.get_label() for ax in fig.axes for ln in ax.get_lines()]
        return save(fig, path, **kw)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(figstyle, "save", keep)
        report.figure_rms(rms, rms, tmp_path / "f.png", 0.1, "rig:modbus", 3, 0.0, simulated=False)
    assert not any("true error" in label for label in seen["labels"])
    assert "(ii) H-inf, bounded |L|: measured error" in seen["labels"]
