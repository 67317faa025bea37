"""The report draws the run's settings, not fixed numbers."""

from __future__ import annotations

import numpy as np

from workbench import report
from workbench.disturbances import Disturbances, DisturbanceSettings


def test_figures_and_captions_follow_the_run_settings(
    tmp_path, monkeypatch, loop, qfilter, learning, reference
):
    settings = DisturbanceSettings(segment=4, from_trial=3, noise_std=0.05)
    drawn = {}
    save = report._save

    def keep(fig, path, **layout):
        drawn[path.name] = [
            (ax.get_title(), ax.get_ylabel(), [ln.get_label() for ln in ax.get_lines()])
            for ax in fig.axes
        ]
        drawn[path.name + ":lines"] = [ln.get_xydata() for ax in fig.axes for ln in ax.get_lines()]
        return save(fig, path, **layout)

    monkeypatch.setattr(report, "_save", keep)
    dist = Disturbances(settings, 6, reference.samples, reference.sample_time, 4)
    rms = {"ii": np.linspace(1.0, 0.3, 6), "iii": np.linspace(1.0, 0.1, 6)}
    files = report.write_report(
        tmp_path,
        loop=loop,
        qfilter=qfilter,
        learning={"i": learning, "ii": learning, "iii": learning},
        reference=reference,
        disturbance=dist.heat_flow_profile(),
        rms=rms,
        rms_measured=rms,
        rows=[],
        plant="midr:3",
        disturbances=settings,
        threshold=0.25,
        bound=15.0,
    )
    html = files["report"].read_text()
    assert "Peltier 4 (on from trial 3)" in html
    assert "0.05 K noise (x); threshold 0.25 K" in html
    fig8 = drawn["fig8_rms.png"][0]
    assert fig8[0].endswith("(plant midr:3, noise 0.05 K)")
    assert "disturbance on (trial 3)" in fig8[2] and "0.25 K" in fig8[2]
    lines = dict(zip(fig8[2], drawn["fig8_rms.png:lines"], strict=True))
    assert np.all(lines["disturbance on (trial 3)"][:, 0] == 3)
    assert np.all(lines["0.25 K"][:, 1] == 0.25)
    assert ("", "heat flow of Peltier 4 (W)", ["Qdot_4 from trial 3"]) in drawn[
        "fig7_reference.png"
    ]
    assert drawn["fig6_designs_ii_iii.png"][0][0] == "Fig. 6: designs (ii) and (iii), |L| <= 15"
