"""Interlocks: plausible ranges (issue 8); temperature, rate, frozen sensors, deadlines."""

from __future__ import annotations

import math

import numpy as np
import pytest

from workbench.core import defaults
from workbench.core.errors import ImplausibleValue, InterlockTripped, OptionError, PlantFault
from workbench.core.protocols import PlantInfo, heat_flow_inputs, midpoint_outputs
from workbench.plants import make_plant
from workbench.runfolder import load_run
from workbench.runner.interlocks import Interlocks, InterlockSettings
from workbench.runner.trials import TrialSettings, run_trials
from workbench.signals.disturbances import DisturbanceSettings
from workbench.signals.reference import Reference


def info(simulated=True, ts=1.0, act=(-math.inf, math.inf), sen=(-math.inf, math.inf)):
    return PlantInfo(
        "p", ts, heat_flow_inputs(4, *act), midpoint_outputs(4, *sen), simulated=simulated
    )


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"max_heat_flow": 0}, "max_heat_flow"),
        ({"max_heat_flow": math.nan}, "max_heat_flow"),
        ({"max_temperature": -1}, "max_temperature"),
        ({"max_rate": "fast"}, "max_rate"),
        ({"temperature_min": 10, "temperature_max": 5}, "temperature_max"),
        ({"rate_window": 0}, "rate_window"),
        ({"max_missed": 0}, "max_missed"),
        ({"frozen_samples": 1}, "frozen_samples"),
        ({"frozen_delta": -0.1}, "frozen_delta"),
    ],
)
def test_settings_are_validated_with_one_line(changes, match):
    with pytest.raises(OptionError, match=match) as exc:
        InterlockSettings(**changes)
    assert "\n" not in str(exc.value)


def test_defaults_match_a_peltier_element_and_infinity_only_when_asked():
    s = InterlockSettings()
    assert s.max_heat_flow == defaults.HEAT_FLOW_LIMIT == 60.0
    assert math.isfinite(s.max_temperature) and math.isfinite(s.max_rate)
    off = InterlockSettings.off()
    assert off.max_heat_flow == math.inf and off.max_temperature == math.inf
    assert InterlockSettings(max_heat_flow=math.inf).max_heat_flow == math.inf


def test_command_range_is_the_plant_range_within_the_limit():
    g = Interlocks(InterlockSettings(max_heat_flow=50.0), info(act=(-20.0, 80.0)))
    g.command(0, np.array([-20.0, 50.0, 0.0, 0.0, 1e9]))  # theta_a is no actuator
    with pytest.raises(ImplausibleValue, match=r"Qdot_1 = -20.5 W .*\[-20, 50\] W") as exc:
        g.command(3, np.array([-20.5, 0, 0, 0, 0]))
    assert "sample 3" in str(exc.value) and "nothing was sent" in str(exc.value)
    with pytest.raises(ImplausibleValue, match="Qdot_2 = 50.1 W.*--max-heat-flow"):
        Interlocks(InterlockSettings(max_heat_flow=50.0), info()).command(
            0, np.array([0, 50.1, 0, 0, 0])
        )
    with pytest.raises(ImplausibleValue, match="Qdot_4 = nan"):
        g.command(0, np.array([0, 0, 0, np.nan, 0]))


def test_reading_checks_in_order():
    g = Interlocks(InterlockSettings(max_temperature=30.0, max_rate=0.5, rate_window=4), info())
    with pytest.raises(ImplausibleValue, match="theta_mid_3 = inf"):
        g.reading(0, np.array([0, 0, np.inf, 0]))
    with pytest.raises(ImplausibleValue, match="theta_mid_1 = -70 K outside .*-60, 150"):
        g.reading(0, np.array([-70.0, 0, 0, 0]))
    with pytest.raises(InterlockTripped, match="theta_mid_2 = 30.500 K .*--max-temperature"):
        g.reading(0, np.array([0, 30.5, 0, 0]))
    # rate: 0.4 K/s for 4 s passes, 0.6 K/s trips once the window of 4 samples is full
    g.start()
    for i in range(10):
        g.reading(i, np.array([0.4 * i, 0, 0, 0]))
    g.start()
    with pytest.raises(InterlockTripped, match=r"theta_mid_1 rises at 0.6 K/s over 4 s") as exc:
        for i in range(10):
            g.reading(i, np.array([0.6 * i, 0, 0, 0]))
    assert exc.value.sample == 4


def test_missed_deadlines_in_a_row():
    g = Interlocks(InterlockSettings(max_missed=3), info())
    for i, late in enumerate([True, True, False, True, True, False]):
        g.timing(i, late)
    with pytest.raises(InterlockTripped, match="3 deadlines missed in a row") as exc:
        for i, late in enumerate([True, True, True]):
            g.timing(10 + i, late)
    assert exc.value.sample == 12


def test_frozen_sensor_on_a_measured_plant_only():
    s = InterlockSettings(frozen_samples=5, frozen_delta=0.5)
    readings = [np.array([0.2 * i, 0.1 * i, 0.05 * i, 1.0]) for i in range(10)]
    Interlocks(s, info(simulated=True)).start()
    g_sim = Interlocks(s, info(simulated=True))
    for i, y in enumerate(readings):
        g_sim.reading(i, y)  # a model's output may well be constant
    g = Interlocks(s, info(simulated=False))
    with pytest.raises(ImplausibleValue, match="theta_mid_4 frozen at 1 K for 5 samples"):
        for i, y in enumerate(readings):
            g.reading(i, y)
    # all sensors constant (a rod at rest): nothing is frozen
    g.start()
    for i in range(20):
        g.reading(i, np.ones(4))


@pytest.mark.parametrize("kind", ["command", "rate", "temperature", "plausible"])
def test_whole_trial_check_raises_what_the_per_sample_check_raises(kind):
    s = InterlockSettings(max_heat_flow=40.0, max_rate=0.5, rate_window=5, max_temperature=20.0)
    p = 200
    y = np.sin(np.arange(p) / 30.0)
    u = np.zeros((p, 5))
    u[:, 0] = 10 * np.cos(np.arange(p) / 20.0)
    if kind == "command":
        u[120:, 2] = 41.0
        u[150, 0] = np.nan
    elif kind == "rate":
        y[100:] += 0.7 * np.arange(p - 100)
    elif kind == "temperature":
        y[90] = 25.0
    else:
        y[130] = np.nan
    per_sample = Interlocks(s, info())
    with pytest.raises(PlantFault) as a:
        for i in range(p):
            per_sample.reading(i, y[i : i + 1], [1])
            per_sample.command(i, u[i])
    with pytest.raises(PlantFault) as b:
        Interlocks(s, info()).check_trial(y[:, None], [1], u)
    assert type(a.value) is type(b.value) and str(a.value) == str(b.value)
    Interlocks(s, info()).check_trial(np.sin(np.arange(p) / 30.0)[:, None], [1], np.zeros((p, 5)))


# -- issue 8: a run whose commands or temperatures leave the plausible range stops ------------
def _huge_reference(scale):
    from workbench.signals.reference import default_reference

    r = default_reference(300)
    return Reference(r.values * scale, r.sample_time, "huge")


@pytest.mark.parametrize("fast", [True, False])
def test_a_1e300_reference_stops_at_the_first_sample_with_the_reason(
    tmp_path, loop, qfilter, learning, fast
):
    out = tmp_path / f"run{fast}"
    with pytest.raises(ImplausibleValue) as exc:
        run_trials(
            make_plant("midr:3"),
            loop,
            qfilter,
            learning,
            _huge_reference(1e300),
            DisturbanceSettings(),
            TrialSettings(trials=3, fast=fast),
            out=out,
        )
    msg = str(exc.value)
    assert "Qdot_1" in msg and "--max-heat-flow" in msg and "\n" not in msg
    # the first sample whose command would exceed 60 W (the reference rises from 0)
    assert exc.value.sample is not None and 0 < exc.value.sample < 20
    stored = load_run(out)
    assert stored.status["status"] == "failed" and "Qdot_1" in stored.status["message"]
    assert f"at sample {exc.value.sample}" in stored.status["message"]
    assert stored.trial_numbers == []


def test_the_lifted_and_per_sample_paths_stop_at_the_same_sample(loop, qfilter, learning):
    # a 12-fold reference needs more than 60 W somewhere in trial 1
    errors = []
    for fast in (True, False):
        with pytest.raises(ImplausibleValue) as exc:
            run_trials(
                make_plant("midr:3"),
                loop,
                qfilter,
                learning,
                _huge_reference(12.0),
                DisturbanceSettings(noise_std=0.0),
                TrialSettings(trials=2, fast=fast),
            )
        errors.append(exc.value)
    assert errors[0].sample is not None and errors[0].sample > 0
    assert errors[0].sample == errors[1].sample
    assert str(errors[0]).split(" = ")[0] == str(errors[1]).split(" = ")[0]


def test_infinite_limits_only_when_asked_for(loop, qfilter, learning):
    run = run_trials(
        make_plant("midr:3"),
        loop,
        qfilter,
        learning,
        _huge_reference(12.0),
        DisturbanceSettings(noise_std=0.0),
        TrialSettings(trials=1, interlocks=InterlockSettings.off()),
    )
    assert run.metric("max_abs_u")[0] > 60.0


def test_limits_the_interlock_would_trip_on_are_refused_before_any_work(
    loop, qfilter, learning, reference
):
    with pytest.raises(OptionError, match="u_max must be within the plausible heat-flow range"):
        run_trials(
            make_plant("midr:3"), loop, qfilter, learning, reference, None,
            TrialSettings(u_max=100.0),
        )  # fmt: skip
    with pytest.raises(OptionError, match="disturbance_heat_flow"):
        run_trials(
            make_plant("midr:3"), loop, qfilter, learning, reference,
            DisturbanceSettings(heat_flow=61.0), TrialSettings(trials=1),
        )  # fmt: skip


def test_cli_a_1e300_reference_is_one_line_and_exit_1(tmp_path, capsys):
    from workbench.cli import main

    csv = tmp_path / "huge.csv"
    csv.write_text("\n".join(["0"] * 5 + ["1e300"] * 40) + "\n")
    code = main(["simulate", "--plant", "midr:3", "--trials", "2", "--reference", str(csv),
                 "--out", str(tmp_path / "run")])  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1
    assert err[-1].startswith("workbench simulate: error: midr:3: command Qdot_1 = ")
    assert "Traceback" not in "".join(err)
    assert load_run(tmp_path / "run").status["status"] == "failed"
