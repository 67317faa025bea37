"""Third-party native code runs in a child process: a segfault, abort, exit or hang of the
FMU is one error naming the FMU and what happened, and the workbench goes on.

The FMUs are built from tests/fmu/csrc/faulty_fmi2.c (see conftest.py); each fails at
its WB_FAULT_AT-th doStep.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from workbench.core.errors import PlantCrashed, PlantFault, PlantTimeout
from workbench.fmi.errors import FmuError, FmuRuntimeError
from workbench.fmi.plant import FmuPlant

U = np.array([1.0, 2.0, 3.0, 4.0, 0.0])


def _gone(pid: int) -> bool:
    """Whether process ``pid`` has ended (reaped or a zombie of someone else)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(") ")[-1].startswith("Z")
    except OSError:
        return True


def _run_until_fault(plant: FmuPlant, steps: int = 10) -> None:
    plant.reset()
    for _ in range(steps):
        plant.step(U)


@pytest.mark.parametrize(
    ("kind", "how"),
    [
        ("segv", r"was killed by SIGSEGV \(Segmentation fault\)"),
        ("abort", r"was killed by SIGABRT \(Aborted\)"),
        ("exit", r"exited with code 3"),
    ],
)
def test_a_crash_of_the_native_code_is_one_error_and_the_workbench_goes_on(
    faulty, monkeypatch, kind, how
):
    monkeypatch.setenv("WB_FAULT_AT", "3")
    plant = FmuPlant(faulty(kind))
    assert plant.isolated
    pid = plant._driver.proc.pid
    folder = Path(plant.folder)
    assert (folder / "fmu" / "modelDescription.xml").is_file()
    with pytest.raises(PlantCrashed, match=how) as err:
        _run_until_fault(plant)
    msg = str(err.value)
    assert msg.startswith(f"fmu:{kind}.fmu: its native code died during a step (t = 2 s)")
    assert msg.endswith("at sample 2") and "\n" not in msg
    assert err.value.sample == 2 and isinstance(err.value, PlantFault)
    # the child is gone, and with it nothing of the plant's files
    assert _gone(pid)
    plant.stop(success=False)
    assert not folder.exists() and plant.folder is None
    plant.stop()  # idempotent


def test_the_crash_message_carries_the_fmus_last_words(faulty, monkeypatch):
    monkeypatch.setenv("WB_FAULT_AT", "1")
    with FmuPlant(faulty("segv")) as plant, pytest.raises(PlantCrashed) as err:
        _run_until_fault(plant)
    assert "about to dereference NULL in fmi2DoStep" in str(err.value)


def test_a_crash_during_initialization(faulty, monkeypatch):
    monkeypatch.setenv("WB_FAULT_AT", "0")
    with FmuPlant(faulty("abort")) as plant, pytest.raises(PlantCrashed) as err:
        plant.reset()
    assert "died during initialization" in str(err.value) and "SIGABRT" in str(err.value)


def test_a_hang_is_a_timeout_and_the_child_is_killed(faulty, monkeypatch):
    monkeypatch.setenv("WB_FAULT_AT", "2")
    plant = FmuPlant(faulty("hang"), step_timeout=1.0)
    pid = plant._driver.proc.pid
    folder = Path(plant.folder)
    with pytest.raises(PlantTimeout) as err:
        _run_until_fault(plant)
    assert str(err.value) == (
        "fmu:hang.fmu: its native code did not return from a step within 1 s (t = 1 s); "
        "its process was killed at sample 1"
    )
    assert _gone(pid)
    plant.stop()
    assert not folder.exists()


def test_ctrl_c_interrupts_a_hung_step_at_once(faulty, monkeypatch, fmu_log):
    """The parent waits in slices; a signal handler that raises ends the wait."""
    monkeypatch.setenv("WB_FAULT_AT", "1")
    plant = FmuPlant(faulty("hang"), step_timeout=600.0)
    pid = plant._driver.proc.pid
    folder = Path(plant.folder)

    def interrupt_once_hung() -> None:
        for _ in range(200):  # bounded: 20 s
            if any(line.startswith("fault 3") for line in fmu_log()):
                break
            time.sleep(0.1)
        os.kill(os.getpid(), signal.SIGINT)

    plant.reset()
    killer = threading.Thread(target=interrupt_once_hung)
    killer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            plant.step(U)  # a PlantTimeout would come only after 600 s
    finally:
        killer.join()
        plant.stop(success=False)
    assert _gone(pid) and not folder.exists()


def test_isolated_and_in_process_give_the_same_outputs(faulty):
    path = faulty("ok")
    with FmuPlant(path) as child, FmuPlant(path, isolation="in-process") as local:
        assert child.isolated and not local.isolated
        assert np.array_equal(child.reset(), local.reset())
        for k in range(20):
            u = U * np.sin(0.3 * k)
            np.testing.assert_array_equal(child.step(u), local.step(u))


@pytest.mark.parametrize("fixture", ["cs3_fmu", "me3_fmu"])
def test_fmi3_and_model_exchange_run_the_same_in_a_child(request, fixture):
    path = request.getfixturevalue(fixture)
    with FmuPlant(path, isolation="process") as child, FmuPlant(path) as local:
        assert child.isolated and not local.isolated
        np.testing.assert_array_equal(child.reset(), local.reset())
        for k in range(5):
            u = U * np.cos(0.5 * k)
            np.testing.assert_array_equal(child.step(u), local.step(u))


def test_the_workbenchs_own_fmus_stay_in_process_unless_asked(cs3_fmu, tmp_path):
    with FmuPlant(cs3_fmu) as own:
        assert not own.isolated
        assert own.describe().details["isolation"] == "in process"
    # the same FMU with its binary changed is no longer the workbench's
    changed = tmp_path / "changed.fmu"
    with zipfile.ZipFile(cs3_fmu) as zin, zipfile.ZipFile(changed, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename.startswith("binaries/"):
                data += b"\0"  # still loads; no longer what the exporter wrote
            zout.writestr(item, data)
    with FmuPlant(changed) as other:
        assert other.isolated
    with pytest.raises(ValueError, match="fmu_isolation must be one of auto, process"):
        FmuPlant(cs3_fmu, isolation="sandbox")


def test_a_binary_that_cannot_be_loaded_in_the_child_is_a_bad_file(faulty, tmp_path):
    bad = tmp_path / "junk.fmu"
    with zipfile.ZipFile(faulty("ok")) as zin, zipfile.ZipFile(bad, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            zout.writestr(item, b"junk" if item.filename.startswith("binaries/") else data)
    with pytest.raises(FmuError, match=r"^junk\.fmu: its binary cannot be loaded"):
        FmuPlant(bad)


def test_the_child_dies_with_its_parent(faulty, tmp_path):
    """A SIGKILLed workbench leaves no FMU process behind (PR_SET_PDEATHSIG)."""
    code = (
        "import os, sys\n"
        "from workbench.fmi.plant import FmuPlant\n"
        f"p = FmuPlant({str(faulty('ok'))!r})\n"
        "print(p._driver.proc.pid, flush=True)\n"
        "os.kill(os.getpid(), 9)\n"
    )
    (tmp_path / "tmp").mkdir()
    env = {**os.environ, "TMPDIR": str(tmp_path / "tmp")}  # SIGKILL leaves its folder
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert done.returncode == -9
    pid = int(done.stdout.split()[0])
    for _ in range(100):  # bounded: 10 s
        if _gone(pid):
            break
        time.sleep(0.1)
    assert _gone(pid)


# -- what stop() may call, and that it switches the heaters off ----------------------------


@pytest.mark.parametrize("isolation", ["process", "in-process"])
def test_stop_sets_every_heat_flow_to_zero_before_it_terminates(faulty, fmu_log, isolation):
    plant = FmuPlant(faulty("ok"), isolation=isolation)
    plant.reset()
    plant.step(U)
    np.testing.assert_array_equal(plant.last_inputs, U)
    plant.stop()
    calls = fmu_log()
    i = calls.index("Terminate")
    assert calls[i - 1] == "SetReal 1=0 2=0 3=0 4=0 5=0"
    assert calls[i + 1 :] == ["FreeInstance"]
    np.testing.assert_array_equal(plant.last_inputs, np.zeros(5))


@pytest.mark.parametrize("isolation", ["process", "in-process"])
def test_after_an_error_status_stop_only_frees_the_instance(
    faulty, fmu_log, monkeypatch, isolation
):
    """FMI 2.0 / 3.0: after Error only fmi2FreeInstance (or fmi2Reset) may be called."""
    monkeypatch.setenv("WB_FAULT_AT", "2")
    plant = FmuPlant(faulty("strict"), isolation=isolation)
    with pytest.raises(FmuRuntimeError, match=r"fmi2DoStep returned Error at t = 1 s"):
        _run_until_fault(plant)
    plant.stop(success=False)
    calls = fmu_log()
    after = calls[calls.index("fault 8 in fmi2DoStep") + 1 :]
    assert after == ["FreeInstance"]
    assert not [c for c in calls if c.startswith("forbidden")]


@pytest.mark.parametrize(
    ("kind", "word"), [("fatal", "Fatal"), ("badstatus", "the status 7, which FMI does not")]
)
def test_after_a_fatal_status_stop_calls_no_fmi_function(faulty, fmu_log, monkeypatch, kind, word):
    """FMI: after Fatal no function may be called for any instance (a status FMI does not
    define is taken as Fatal)."""
    monkeypatch.setenv("WB_FAULT_AT", "2")
    plant = FmuPlant(faulty(kind), isolation="in-process")
    with pytest.raises(FmuRuntimeError, match=f"fmi2DoStep returned {word}"):
        _run_until_fault(plant)
    plant.stop(success=False)
    calls = fmu_log()
    assert calls[-1].startswith(f"fault {6 if kind == 'fatal' else 7} in fmi2DoStep")
    with pytest.raises(RuntimeError, match="has been stopped"):
        plant.reset()


def test_a_plant_that_is_collected_without_stop_leaves_no_files(faulty):
    import gc

    plant = FmuPlant(faulty("ok"))
    folder = Path(plant.folder)
    pid = plant._driver.proc.pid
    del plant
    gc.collect()
    assert not folder.exists() and _gone(pid)


def test_no_fmu_folder_is_left_in_the_temporary_folder(faulty, monkeypatch, tmp_path):
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    monkeypatch.setenv("WB_FAULT_AT", "2")
    for kind in ("segv", "ok"):
        try:
            with FmuPlant(faulty(kind)) as plant:
                _run_until_fault(plant, 3)
        except (PlantFault, FmuRuntimeError):
            pass
    assert list((tmp_path / "tmp").iterdir()) == []
    shutil.rmtree(tmp_path / "tmp")


def test_folders_left_by_a_killed_workbench_are_swept_by_the_next(faulty, tmp_path, monkeypatch):
    import tempfile

    from workbench.fmi import archive

    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    code = (
        "import os\n"
        "from workbench.fmi.plant import FmuPlant\n"
        f"p = FmuPlant({str(faulty('ok'))!r}, isolation='in-process')\n"
        "os.kill(os.getpid(), 9)\n"
    )
    env = {**os.environ, "TMPDIR": str(scratch)}
    assert subprocess.run([sys.executable, "-c", code], env=env).returncode == -9
    (left,) = scratch.iterdir()  # SIGKILL runs no clean-up
    old = time.time() - 3600
    os.utime(left, (old, old))
    mine = scratch / f"wb_fmu_{archive._HOST}_{os.getpid()}_keep"  # a live owner's
    mine.mkdir()
    os.utime(mine, (old, old))
    with FmuPlant(faulty("ok"), isolation="in-process"):
        pass
    assert list(scratch.iterdir()) == [mine]


def test_native_code_that_writes_into_the_pipes_is_a_crash_not_a_result(faulty, monkeypatch):
    monkeypatch.setenv("WB_FAULT_AT", "2")
    plant = FmuPlant(faulty("junk"))
    pid = plant._driver.proc.pid
    with pytest.raises(PlantCrashed, match=r"its process sent (a frame of \d+ bytes|a garbled)"):
        _run_until_fault(plant)
    plant.stop()
    assert _gone(pid)


def _recorded_stop(plant: FmuPlant) -> list[str]:
    """The FMI calls stop() makes (set inputs, terminate, freeInstance), in order."""
    drv = plant._driver
    calls: list[str] = []

    def recorder(name, real):
        def call(*args, **kwargs):
            calls.append(name)
            return real(*args, **kwargs)

        return call

    for name in ("terminate", "freeInstance"):
        setattr(drv.fmu, name, recorder(name, getattr(drv.fmu, name)))
    drv.set_inputs = recorder("set inputs", drv.set_inputs)
    plant.stop(success=False)
    return calls


def test_fmi3_after_an_error_status_stop_does_not_terminate(cs3_fmu):
    """The same rule for FMI 3 (the workbench's own FMU refuses a NaN heat flow)."""
    healthy = FmuPlant(cs3_fmu)
    healthy.reset()
    healthy.step(U)
    assert _recorded_stop(healthy) == ["set inputs", "terminate", "freeInstance"]
    plant = FmuPlant(cs3_fmu)
    plant.reset()
    with pytest.raises(FmuRuntimeError, match="fmi3DoStep returned Error"):
        plant.step(np.array([np.nan, 0, 0, 0, 0]))
    assert _recorded_stop(plant) == ["freeInstance"]


def test_a_full_disk_while_extracting_is_one_line(faulty, monkeypatch, tmp_path):
    import errno
    import tempfile

    from workbench.core.errors import RunFailure
    from workbench.fmi import archive

    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(archive, "open", full, raising=False)
    with pytest.raises(RunFailure, match=r"^ok\.fmu: cannot extract into .*No space left"):
        FmuPlant(faulty("ok"))
    assert list(scratch.iterdir()) == []


def test_a_relative_path_works_in_the_child(faulty, monkeypatch):
    monkeypatch.chdir(faulty("ok").parent)
    with FmuPlant("ok.fmu") as plant:
        assert plant.isolated
        plant.reset()
        plant.step(U)
