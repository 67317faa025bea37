"""The Modbus rig plant against the emulator on loopback: physics, limits, stop, faults, watchdog.

Each test starts its own emulator on 127.0.0.1 port 0 (stopped at teardown)
and drives it through ``make_plant("rig:modbus", ...)`` exactly as the runner
does. The emulator's rod is MIDR(3); the same model simulated directly, with
no Modbus in between, is the reference the readings are checked against.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import pytest

from workbench.core.clock import ScaledClock
from workbench.core.errors import CommunicationError, ImplausibleValue, PlantFault, PlantTimeout
from workbench.core.protocols import Checkable, Connectable, RealTime
from workbench.plants import make_plant
from workbench.rig.emulator import Emulator, parse_fault

#: Plant seconds per wall second of these tests: a 1 s sample lasts 50 ms.
SCALE = 20.0


def _rig(
    make_config, emulators, faults=(), edit=None, scale=SCALE, lock_step=False, **conn: Any
) -> Any:
    """(emulator, unconnected plant) on a fresh loopback port."""
    _, served = make_config(edit=edit, **conn)
    names = [served.ambient.name, *(s.name for s in served.sensors)]
    em: Emulator = emulators(
        served,
        faults=tuple(parse_fault(f, names) for f in faults),
        time_scale=scale,
        lock_step=lock_step,
    )
    path, _ = make_config(port=em.port, edit=edit, **conn)
    plant = make_plant(
        "rig:modbus", sample_time=1.0, rig_config=str(path), clock=ScaledClock(scale)
    )
    return em, plant


def _inputs(q1: float) -> np.ndarray:
    return np.array([q1, 0.0, 0.0, 0.0, 0.0])


def test_capabilities_and_nothing_connected_before_connect(make_config, emulators) -> None:
    em, plant = _rig(make_config, emulators)
    plant_any: Any = plant
    assert isinstance(plant_any, Connectable) and isinstance(plant_any, RealTime)
    assert isinstance(plant_any, Checkable)
    info = plant.describe()
    assert info.simulated is False and info.name == "rig:modbus"
    assert [s.name for s in info.inputs] == ["Qdot_1", "Qdot_2", "Qdot_3", "Qdot_4", "theta_a"]
    assert [(s.low, s.high) for s in info.inputs[:4]] == [(-40.0, 40.0)] * 4
    assert em.state().commands == 0  # building the plant wrote nothing
    plant.stop()  # never connected: nothing to do, no error


def test_step_response_through_modbus_matches_the_model(make_config, emulators) -> None:
    # in lock-step the emulator's rod advances one sample per heater write (an I/O module
    # whose cyclic task latches at each command): a reading does not depend on when it comes
    em, plant = _rig(make_config, emulators, lock_step=True)
    assert em.substeps == 1  # stepped as the model is
    model: Any = make_plant("midr:3", sample_time=1.0)
    n, q1 = 30, 10.0
    expected = model.simulate(np.tile(_inputs(q1), (n, 1)))[1:]
    plant.connect()
    try:
        y0 = plant.reset()
        assert np.allclose(y0, 0.0, atol=0.006)  # at ambient, relative to it
        samples = [plant.step_timed(_inputs(q1)) for _ in range(n)]
    finally:
        plant.stop()
    y = np.array([s.outputs for s in samples])
    # the same model, through registers of 0.01 K: half a count (0.005 K)
    assert np.all(np.abs(y - expected) <= 0.006), y - expected
    assert y[-1, 0] > 0.3  # it heated: a wrong unit or channel cannot pass
    applied = np.array([s.applied for s in samples])
    assert np.allclose(applied[:, 0], q1) and np.allclose(applied[:, 1:4], 0.0)
    times = np.array([s.time for s in samples])
    assert np.all(np.diff(times) > 0) and times[-1] >= n * 1.0
    assert all(s.ambient == pytest.approx(0.0, abs=0.006) for s in samples)
    st = em.state()
    assert np.all(st.heaters == 0.0) and not st.enabled  # stop switched off and opened the relay


def test_lock_step_advances_one_sample_per_heater_write_and_not_with_wall_time(
    make_config, emulators
) -> None:
    em, plant = _rig(make_config, emulators, lock_step=True, scale=1000.0)
    plant.connect()  # zeros written over zeros (counted: every write is a sample)
    try:
        st = em.state()
        assert st.time == st.writes * 1.0 and st.writes >= 1
        time.sleep(0.3)  # 300 plant seconds on the wall clock at x1000: here none
        assert em.state().time == st.time
        plant.all_off()  # a refresh (zero over zero) is a sample too
        assert em.state().time == st.time + 1.0 and em.state().commands == st.commands
        plant.reset()
        for k in range(1, 4):
            plant.step_timed(_inputs(5.0))
            assert em.state().time == st.time + 1.0 + k
            assert em.state().commands == st.commands + k
        outputs = em.state().outputs
    finally:
        plant.stop()
    # the model after the zero samples (from rest: still at rest) and three of 5 W
    model: Any = make_plant("midr:3", sample_time=1.0)
    expected = model.simulate(np.array([_inputs(0.0), *[_inputs(5.0)] * 3]))[-1]
    assert np.allclose(outputs, expected, rtol=1e-12, atol=1e-12) and outputs[0] > 0.01


@pytest.mark.parametrize("bad", ["yes", 1, None])
def test_lock_step_must_be_true_or_false(make_config, bad) -> None:
    _, served = make_config()
    with pytest.raises(ValueError, match=r"^lock_step must be true or false"):
        Emulator(served, port=0, lock_step=bad)


def test_commands_outside_their_range_are_never_sent(make_config, emulators) -> None:
    em, plant = _rig(make_config, emulators)
    plant.connect()
    try:
        plant.reset()
        before = em.state().commands
        for bad in (40.5, -41.0, math.nan, math.inf):
            with pytest.raises(ImplausibleValue, match="Qdot_1"):
                plant.step_timed(_inputs(bad))
        assert em.state().commands == before
    finally:
        plant.stop()


def test_stop_zeroes_confirms_and_is_idempotent(make_config, emulators) -> None:
    em, plant = _rig(make_config, emulators)
    plant.connect()
    plant.reset()
    plant.step_timed(np.array([12.0, -8.0, 4.0, 20.0, 0.0]))
    assert np.allclose(em.state().heaters, [12.0, -8.0, 4.0, 20.0])
    back = plant.all_off()
    assert np.all(back == 0.0) and np.all(em.state().heaters == 0.0)
    plant.step_timed(_inputs(5.0))
    plant.stop(success=False)
    plant.stop()
    st = em.state()
    assert np.all(st.heaters == 0.0) and not st.enabled


def test_check_heats_nothing_and_reports_round_trip(make_config, emulators) -> None:
    em, plant = _rig(make_config, emulators)
    report = plant.check(repeats=5)
    assert report["heated"] is False
    assert set(report["sensors"]) == {
        "theta_a",
        "theta_mid_1",
        "theta_mid_2",
        "theta_mid_3",
        "theta_mid_4",
    }
    assert report["sensors"]["theta_a"]["value"] == pytest.approx(22.0)
    assert all(a["read_back_W"] == 0.0 for a in report["actuators"].values())
    assert report["round_trip_s"]["median"] > 0
    st = em.state()
    assert np.all(st.heaters == 0.0) and st.writes >= 5  # zeros written (over zeros)


def _float32_mid2(cfg: dict) -> None:
    cfg["sensors"]["theta_mid_2"].update(type="float32", scale=1.0, address=10)


def _stale_mid2(cfg: dict) -> None:
    cfg["sensors"]["theta_mid_2"]["stale_samples"] = 4


FAULTS = [
    ("drop@3", None, CommunicationError, "connect"),
    ("freeze:theta_mid_2@3", _stale_mid2, ImplausibleValue, "theta_mid_2 frozen"),
    ("nan:theta_mid_2@3", None, ImplausibleValue, "theta_mid_2"),
    ("nan:theta_mid_2@3", _float32_mid2, ImplausibleValue, "theta_mid_2 reads nan"),
    ("range:theta_mid_1@3", None, ImplausibleValue, "theta_mid_1"),
    ("range:theta_a@3=-40", None, ImplausibleValue, "theta_a"),
    ("overtemp@3=200", None, ImplausibleValue, "plausible range"),
    ("slow@3=10", None, PlantTimeout, "no reply"),  # 10 samples: beyond the 0.2 s timeout
    ("refuse@3", None, CommunicationError, "refused"),
    ("refuse-all@3", None, CommunicationError, "refused"),
]


@pytest.mark.parametrize("fault, edit, error, text", FAULTS, ids=[f[0] for f in FAULTS])
def test_each_fault_ends_the_trial_with_its_error(
    make_config, emulators, rigkit, fault, edit, error, text
) -> None:
    em, plant = _rig(make_config, emulators, faults=(fault,), edit=edit, watchdog=1.0)
    plant.connect()
    raised: PlantFault | None = None
    try:
        plant.reset()
        for _ in range(40):
            plant.step_timed(_inputs(5.0))
    except PlantFault as exc:
        raised = exc
    assert isinstance(raised, error), raised
    assert text in str(raised) and "\n" not in str(raised) and str(raised).startswith("rig:modbus")
    if fault.startswith(("drop", "refuse-all", "slow")):
        # the heaters cannot be confirmed off over a dead link, by a device refusing zero
        # or one answering after the timeout:
        # stop says so (never silent), and the device's watchdog switches them off
        with pytest.raises(CommunicationError, match="not confirmed off"):
            plant.stop(success=False)
        rigkit.wait_for(lambda: not np.any(em.state().heaters), 10.0, "the watchdog")
        st = em.state()
        # a slow device takes the zeros in the end; the others need their watchdog
        assert st.watchdog_trips >= (0 if fault.startswith("slow") else 1)
    else:
        plant.stop(success=False)  # zero commanded and read back as zero
        st = em.state()
        assert np.all(st.heaters == 0.0) and st.watchdog_trips == 0


def test_replies_slower_than_a_sample_make_the_samples_late(make_config, emulators) -> None:
    # 2 samples (100 ms of wall time) per reply: inside the 0.2 s timeout, so no error
    # here, but every sample is late (the runner's missed-deadline interlock counts them)
    em, plant = _rig(make_config, emulators, faults=("slow@0",))
    plant.connect()
    try:
        plant.reset()
        samples = [plant.step_timed(_inputs(1.0)) for _ in range(3)]
    finally:
        plant.stop()
    assert all(s.late for s in samples)


def test_a_reply_a_stall_delayed_past_its_timeout_is_retried_and_the_sample_late(
    make_config, emulators
) -> None:
    # at x20 a sample is 50 ms, a quarter of the 0.2 s timeout: one reply that a stall of
    # the machine keeps past its timeout ends past the sample's deadline. It is retried
    # (the sample late, for the runner's missed-deadline interlock), not the run's end
    from pymodbus.client import ModbusTcpClient
    from pymodbus.exceptions import ModbusIOException

    from workbench.rig.modbus.plant import ModbusRigPlant

    _, served = make_config()
    em = emulators(served, time_scale=SCALE)
    _, config = make_config(port=em.port)
    reads: list[bool] = []

    class Stalled(ModbusTcpClient):  # the 6th read of the sensors waits out its timeout
        def read_input_registers(self, *args: Any, **kwargs: Any) -> Any:
            reads.append(len(reads) == 5)
            if reads[-1]:
                time.sleep(config.connection.timeout)
                raise ModbusIOException("no response received (a stalled machine)")
            return super().read_input_registers(*args, **kwargs)

    plant = ModbusRigPlant(
        config, sample_time=1.0, clock=ScaledClock(SCALE), client_factory=Stalled
    )
    plant.connect()
    try:
        plant.reset()
        samples = [plant.step_timed(_inputs(1.0)) for _ in range(6)]
    finally:
        plant.stop()
    assert reads.count(True) == 1 and len(reads) > 7  # the stalled read, then its retry
    assert any(s.late for s in samples)  # the stall made a sample late, and was counted
    assert all(np.isfinite(s.outputs).all() for s in samples)
    assert np.all(em.state().heaters == 0.0)


@pytest.mark.parametrize("lock_step", [False, True], ids=["wall", "lock-step"])
def test_watchdog_switches_off_without_commands(make_config, emulators, rigkit, lock_step) -> None:
    # in lock-step too: its rod stands still without writes, its watchdog counts wall seconds
    # a 2 s watchdog: nothing a loaded machine does between connect and the first
    # command comes near it
    em, plant = _rig(make_config, emulators, watchdog=2.0, lock_step=lock_step)
    plant.connect()
    try:
        plant.reset()
        plant.step_timed(np.array([8.0, 8.0, 8.0, 8.0, 0.0]))
        assert np.all(em.state().heaters == 8.0)
        held = em.state().time
        # the driver goes silent (no stop): the heaters go off by themselves
        rigkit.wait_for(lambda: em.state().watchdog_trips > 0, 10.0, "the watchdog")
        st = em.state()
    finally:
        plant.stop()
    assert np.all(st.heaters == 0.0) and not st.enabled
    waited = st.watchdog_trip_wall - st.last_write_wall
    assert waited >= 2.0
    assert (st.time == held) if lock_step else (st.time > held)  # the rod ran on, or not


def test_reconnects_within_the_sample_after_a_lost_connection(make_config, emulators) -> None:
    em, plant = _rig(make_config, emulators)
    plant.connect()
    try:
        plant.reset()
        plant.step_timed(_inputs(3.0))
        plant._client.socket.close()  # the link breaks under the driver  # noqa: SLF001
        plant._client.socket = None  # noqa: SLF001
        s = plant.step_timed(_inputs(4.0))  # retried on a new connection, same sample
        assert s.applied[0] == pytest.approx(4.0)
    finally:
        plant.stop()
    assert np.all(em.state().heaters == 0.0)
    time.sleep(0)  # nothing left running: the fixture stops the emulator


def test_a_relay_opened_by_the_watchdog_ends_the_trial(make_config, emulators, rigkit) -> None:
    em, plant = _rig(make_config, emulators, watchdog=2.0)
    plant.connect()
    try:
        plant.reset()
        plant.step_timed(_inputs(5.0))
        rigkit.wait_for(lambda: em.state().watchdog_trips > 0, 10.0, "the watchdog")
        # the registers would take new commands, but the heaters are unpowered: say so
        with pytest.raises(CommunicationError, match="enable relay"):
            plant.step_timed(_inputs(5.0))
    finally:
        plant.stop(success=False)
    assert np.all(em.state().heaters == 0.0)
