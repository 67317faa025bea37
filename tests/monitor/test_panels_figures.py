"""The panels (margins, late samples, cool-down, time left) and the figures of a run page.

Margins against numbers worked out by hand for made-up signals (a ramp of known
slope, a known peak, a known run of late samples); the time left against the
arithmetic of the run's settings; the figures validated by plotly itself
(``plotly.graph_objects.Figure`` refuses an unknown property) and read for
their units, dashes, colours and legend names.
"""

from __future__ import annotations

import copy

import numpy as np
import plotly.graph_objects as go
import pytest

from workbench.monitor.channels import layout
from workbench.monitor.figures import run_figures
from workbench.monitor.panels import cooldown, margins, rms_table, time_left
from workbench.monitor.reader import RunReader, TrialData


def _trial(signals: dict[str, np.ndarray], complete: bool = True) -> TrialData:
    units = {"y_measured_1": "K", "y_measured_2": "K", "u_1": "W", "u_2": "W", "late": "1"}
    return TrialData(3, signals, units, {}, complete)


def test_margins_against_hand_worked_numbers(kit):
    ts = 1.0
    t = np.arange(50.0)
    y1 = 0.25 * t  # rises 0.25 K/s: over 10 s the rate is 0.25 K/s, peak 12.25 K
    y2 = np.where(t < 30, 0.0, 20.0 - 0.5 * (t - 30))  # a step up of 20 K at t = 30: rate 2 K/s
    u1 = np.where(t == 17, -55.0, 3.0)
    late = np.zeros(50)
    late[[4, 20, 21, 22, 40, 41, 49]] = 1  # longest run 3 (samples 20-22), 1 at the end
    sig = {"y_measured_1": y1, "y_measured_2": y2, "u_1": u1, "u_2": np.zeros(50), "late": late}
    lay = layout({n: (50,) for n in sig}, {"u_1": "W", "u_2": "W"})
    config = copy.deepcopy(kit.CONFIG)
    config["trials"]["interlocks"]["max_missed"] = 5
    config["trials"]["interlocks"]["frozen_samples"] = 10
    rows = {
        r["check"].split(" (")[0].split(" over")[0]: r
        for r in margins(config, _trial(sig), lay, ts)
    }
    top = rows["maximum temperature"]
    assert top["worst"] == 20.0 and top["where"] == "y_measured_2" and top["margin"] == 20.0
    assert top["now"] == max(y1[-1], y2[-1]) and top["used"] == 0.5
    rate = rows["rate of rise"]
    # y2: (20 - 0) / 10 over the window that holds the step; y1: 0.25 everywhere
    assert rate["worst"] == pytest.approx(2.0 - 0.05 * 0) and rate["where"] == "y_measured_2"
    assert rate["margin"] == pytest.approx(1.0 - rate["worst"])
    heat = rows["|heat flow|"]
    assert heat["worst"] == 55.0 and heat["where"] == "u_1" and heat["margin"] == 5.0
    missed = rows["missed deadlines in a row"]
    assert (missed["worst"], missed["now"], missed["limit"], missed["margin"]) == (3, 1, 5, 2)
    frozen = rows["frozen sensor"]  # y2 holds 0.0 for samples 0..29: 30 equal readings
    assert frozen["worst"] == 30 and frozen["where"] == "y_measured_2"
    plausible = rows["plausible reading"]
    assert plausible["margin"] == pytest.approx(min(150 - 20.0, 0.0 + 60))


def _reader_with(tmp_path, kit, config, trials: int, live_samples: int | None) -> RunReader:
    from workbench.runfolder import RunStore

    s = RunStore(tmp_path / "r")
    s.write_config(config)
    for k in range(1, trials + 1):
        samples = kit.trial_samples(k)
        s.write_trial(k, samples, kit.metrics_of(samples), kit.DESCRIPTIONS)
    if live_samples is not None:
        s.begin_trial(trials + 1, kit.DESCRIPTIONS)
        samples = kit.trial_samples(trials + 1)
        s.append_samples(trials + 1, {n: v[:live_samples] for n, v in samples.items()})
    reader = RunReader(s.path)
    kit.wait_for(lambda: (reader.poll(), len(reader.trials) == trials)[1], 10, "trials")
    if live_samples is not None:
        kit.wait_for(lambda: (reader.poll(), reader.live is not None)[1], 10, "live")
    reader.store = s  # closed by the caller
    return reader


def test_time_left_is_the_arithmetic_of_the_settings(tmp_path, kit):
    config = copy.deepcopy(kit.CONFIG)  # 3 trials of 40 samples, T_s 1 s, pause 100 s, x20
    reader = _reader_with(tmp_path, kit, config, trials=1, live_samples=15)
    try:
        left = time_left(reader, now=reader.clock())
        # trial 2: 25 samples left; trial 3: a pause of 100 s and 40 samples; at 20x
        assert left["seconds"] == pytest.approx((25 + 100 + 40) / 20.0)
        assert not left["at_least"]
        rows = rms_table(reader)["rows"]
        assert [r["trial"] for r in rows] == [1]
        assert rows[0]["values"]["rms"] == kit.metrics_of(kit.trial_samples(1))["rms"]
    finally:
        reader.close()
        reader.store.close("complete")


def test_cooldown_between_trials_counts_plant_seconds_since_the_trial_reached_disk(tmp_path, kit):
    config = copy.deepcopy(kit.CONFIG)
    config["trials"]["cooldown"].update(mode="settle", hold=60.0, average=30.0, timeout=3600.0)
    reader = _reader_with(tmp_path, kit, config, trials=1, live_samples=None)
    try:
        end = reader.completed_at[1]
        cd = cooldown(reader, now=end + 2.0)
        assert cd["active"] and cd["after_trial"] == 1
        assert cd["elapsed"] == pytest.approx(2.0 * 20)  # 2 s of wall time at 20x
        assert cd["shortest"] == 90.0 and cd["limit"] == 3600.0
        last = kit.trial_samples(1)
        assert cd["deviation_at_end"]["y_measured"] == pytest.approx(
            abs(last["y_measured"][-1] - last["theta_a"][-1])
        )
        left = time_left(reader, now=end + 2.0)
        # trials 2 and 3 (40 samples each), the rest of this settle (90 - 40) and one more
        assert left["at_least"]  # a settle not seen yet: at least its shortest
        assert left["seconds"] == pytest.approx((80 + (90 - 40) + 90) / 20.0)
    finally:
        reader.close()
        reader.store.close("complete")


def test_figures_are_valid_plotly_with_units_dashes_and_distinct_legends(tmp_path, kit):
    reader = _reader_with(tmp_path, kit, copy.deepcopy(kit.CONFIG), trials=2, live_samples=12)
    try:
        figs = run_figures(reader)
    finally:
        reader.close()
        reader.store.close("complete")
    for name, fig in figs.items():
        go.Figure(fig)  # raises on anything plotly does not know
        lay = fig["layout"]
        assert "(" in lay["xaxis"]["title"]["text"] and "(" in lay["yaxis"]["title"]["text"], name
        names = [t["name"] for t in fig["data"]]
        assert len(names) == len(set(names)), names
    out = figs["output"]
    assert "(K" in out["layout"]["yaxis"]["title"]["text"]
    assert out["layout"]["xaxis"]["title"]["text"] == "time in the trial (s), sample k at k T_s"
    traces = {t["name"]: t for t in out["data"]}
    cur, ref, prev = (
        traces["y_measured, trial 3"],
        traces["reference"],
        traces["y_measured, trial 2"],
    )
    assert cur["line"]["dash"] == "solid" and ref["line"]["dash"] == "dash"
    assert prev["line"]["dash"] == "dot"
    assert cur["line"]["color"] == ref["line"]["color"] == prev["line"]["color"]
    assert cur["meta"] == {"extend": True, "series": "y_measured"} and len(cur["y"]) == 12
    assert not ref["meta"]["extend"] and len(ref["y"]) == 40  # the whole reference, from trial 2
    heat = figs["heat"]
    assert heat["layout"]["yaxis"]["title"]["text"] == "heat flow (W)"
    colours = {t["line"]["color"] for t in heat["data"] if t["line"]["dash"] == "solid"}
    assert len(colours) == 2  # applied_Qdot_1 and applied_Qdot_2 told apart
    rms = figs["rms"]
    assert (
        rms["layout"]["yaxis"]["type"] == "log" and "(K)" in rms["layout"]["yaxis"]["title"]["text"]
    )
    assert [t["name"] for t in rms["data"]] == ["rms", "threshold 0.1 K"]
    assert rms["data"][0]["x"] == [1, 2]
