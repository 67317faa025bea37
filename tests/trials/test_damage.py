"""A damaged trial is reported, never deleted or skipped silently; salvage copies the good ones.

The damage is made as a failing disk or a stray write makes it: bytes of ``trials.h5``
flipped in place on disk (not through HDF5), after the run recorded the trial complete.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
import scipy.io

from workbench.core.errors import OptionError
from workbench.runfolder import RunStore, load_run, run_state


def salvage_run(source, out):
    """``runfolder.salvage_run`` (imported here: the other tests run without it)."""
    from workbench.runfolder import salvage_run as salvage

    return salvage(source, out)


SIGNALS = {"y": ("K", "output"), "u": ("W", "heat flow"), "rms": ("K", "RMS error")}
TIMEOUT = 240.0  # s: the longest any command of these tests may take


def _signals(k: int, p: int = 50) -> dict[str, np.ndarray]:
    return {"y": np.arange(p) * 0.01 * k, "u": np.ones(p) * k}


def flip(h5: Path, dataset: str, count: int = 1) -> None:
    """Flip one bit of each of ``count`` bytes of ``dataset``'s data, in the file itself."""
    with h5py.File(h5, "r", locking=False) as f:
        ds = f[dataset]
        offset, size = ds.id.get_offset(), ds.id.get_storage_size()
    assert offset is not None and size >= 8 * count
    with open(h5, "r+b") as fh:
        for i in range(count):
            fh.seek(offset + (8 * i * 7) % size + 5)
            byte = fh.read(1)[0]
            fh.seek(-1, os.SEEK_CUR)
            fh.write(bytes([byte ^ 0x04]))


def digest(folder: Path) -> dict[str, str]:
    """Every file of the folder by its SHA-256 (lock.json apart: an owner's record)."""
    return {
        p.name: hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.iterdir())
        if p.name != "lock.json"
    }


def _interrupted_run(folder: Path, trials: int = 5) -> None:
    store = RunStore(folder)
    store.write_config({"command": "simulate", "seed": 1})
    store.write_designs({"proposed": {"hinf": 0.93}})
    for k in range(1, trials + 1):
        store.write_trial(k, _signals(k), {"rms": 1.0 / k}, SIGNALS)
    store.close("interrupted", f"after {trials} complete trials")


@pytest.mark.parametrize("damaged", [[3], [5], [1, 2, 3, 4, 5]])
def test_a_damaged_trial_is_reported_and_resume_deletes_nothing(tmp_path, damaged):
    """A trial in the middle, the last one (reported complete: not a torn write) or all of
    them: load_run names each with why, the state is damaged, resume refuses with how to
    salvage, and not one byte of the folder changes."""
    run = tmp_path / "run"
    _interrupted_run(run)
    for k in damaged:
        flip(run / "trials.h5", f"trial_{k:03d}/u", count=3)
    before = digest(run)
    stored = load_run(run)
    assert stored.state == "damaged" and run_state(run) == "damaged"
    assert sorted(stored.damaged) == damaged and stored.torn is None
    assert all("checksum" in why for why in stored.damaged.values())
    assert stored.trial_numbers == [k for k in range(1, 6) if k not in damaged]
    assert all(f"trial {k} does not match its checksum" in stored.damage for k in damaged)
    with pytest.raises(OptionError) as refused:
        RunStore.resume(run)
    text = str(refused.value)
    assert "without damaged trials" in text and f"workbench salvage {run} --out" in text
    assert "nothing was deleted" in text and "\n" not in text
    assert digest(run) == before  # trials.h5, status, exports: as they were
    assert json.loads((run / "status.json").read_text())["status"] == "interrupted"
    # the folder says who owned it before: the refused take-over left no trace
    assert "ended" in json.loads((run / "lock.json").read_text())
    assert sorted(p.name for p in run.iterdir()) == sorted([*before, "lock.json"])


def test_salvage_copies_the_good_trials_into_a_folder_that_resumes(tmp_path):
    run, new = tmp_path / "run", tmp_path / "new"
    _interrupted_run(run, trials=6)
    flip(run / "trials.h5", "trial_004/y")
    before = digest(run)
    done = salvage_run(run, new)
    assert digest(run) == before  # the damaged folder is only read
    assert done.kept == [1, 2, 3] and done.status == "interrupted"
    assert set(done.left_out) == {4, 5, 6} and "checksum" in done.left_out[4]
    assert "after the damaged trial 4" in done.left_out[5]
    assert done.left_out_runs[1] == ("trials 5-6", done.left_out[5])
    copy = load_run(new)
    assert copy.state == "interrupted" and copy.damaged == {} and copy.trial_numbers == [1, 2, 3]
    assert copy.config == {"command": "simulate", "seed": 1}
    assert copy.designs == {"proposed": {"hinf": 0.93}}
    assert copy.units == {"y": "K", "u": "W", "rms": "K"}
    assert copy.descriptions["u"] == ("W", "heat flow")
    for k in (1, 2, 3):  # bit for bit, each checking against its CRC-32
        assert np.array_equal(copy.trials[k - 1]["u"], _signals(k)["u"])
        assert copy.metrics[k] == {"rms": 1.0 / k}
    with h5py.File(run / "trials.h5", "r") as a, h5py.File(new / "trials.h5", "r") as b:
        for k in (1, 2, 3):
            assert a[f"trial_{k:03d}"].attrs["crc32"] == b[f"trial_{k:03d}"].attrs["crc32"]
    assert scipy.io.loadmat(new / "trials.mat")["u"].shape == (3, 50)
    status = json.loads((new / "status.json").read_text())
    assert "salvaged from" in status["message"] and "trial 4: does not match" in status["message"]
    # the new folder resumes: trial 4 onwards
    store = RunStore.resume(new)
    assert store.completed.trial_numbers == [1, 2, 3]
    store.write_trial(4, _signals(4), {"rms": 0.25}, SIGNALS)
    store.close()
    assert load_run(new).trial_numbers == [1, 2, 3, 4]
    # refused: the source itself as the target, a folder that is not empty, a live run
    with pytest.raises(OptionError, match="out must be a new folder outside"):
        salvage_run(run, run / "inside")
    with pytest.raises(OptionError, match="out must be a new or empty folder|earlier run"):
        salvage_run(run, new)
    with pytest.raises(OptionError, match="run must be an existing run folder"):
        salvage_run(tmp_path / "nothing", tmp_path / "other")


def test_a_torn_last_trial_is_reported_and_still_droppable(tmp_path):
    """The last trial of a run killed while it wrote it (never listed complete): reported
    as torn, not as damage; resume drops it and runs it again, as before."""
    run = tmp_path / "run"
    _interrupted_run(run, trials=3)
    status = json.loads((run / "status.json").read_text())
    # killed before the list had trial 3 (a dead owner: lock.json says it ended)
    status.update(status="running", trials_completed=[1, 2], owner={})
    (run / "status.json").write_text(json.dumps(status))
    flip(run / "trials.h5", "trial_003/u")
    stored = load_run(run)
    assert stored.torn == 3 and list(stored.damaged) == [3] and stored.damage == ""
    assert stored.state == "dead" and stored.trial_numbers == [1, 2]
    store = RunStore.resume(run)
    assert store.completed.trial_numbers == [1, 2]
    store.close("interrupted", "after 2")
    assert load_run(run).damaged == {}
    # a damaged trial before the torn one is damage all the same
    store = RunStore.resume(run)
    store.write_trial(3, _signals(3), {"rms": 0.5}, SIGNALS)
    store.close("interrupted", "after 3")
    status = json.loads((run / "status.json").read_text())
    status["trials_completed"] = [1, 2]
    (run / "status.json").write_text(json.dumps(status))
    flip(run / "trials.h5", "trial_002/u")
    flip(run / "trials.h5", "trial_003/u")
    stored = load_run(run)
    assert stored.torn == 3 and stored.state == "damaged" and "trial 2" in stored.damage
    with pytest.raises(OptionError, match="without damaged trials"):
        RunStore.resume(run)


def test_an_unreadable_trials_h5_is_damage_too(tmp_path):
    run = tmp_path / "run"
    _interrupted_run(run, trials=2)
    with open(run / "trials.h5", "r+b") as fh:
        fh.write(b"\0" * 64)  # the superblock
    stored = load_run(run)
    assert stored.state == "damaged" and stored.trial_numbers == []
    assert stored.problems and "trials.h5 cannot be read" in stored.problems[0]
    with pytest.raises(OptionError, match="trials.h5 cannot be read"):
        RunStore.resume(run)
    done = salvage_run(run, tmp_path / "new")
    assert done.kept == [] and any("trials.h5 cannot be read" in n for n in done.notes)
    assert load_run(tmp_path / "new").config == {"command": "simulate", "seed": 1}


# -- the command line: the case --------------------------------------------------------
def _workbench(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "workbench.cli", *args],
        capture_output=True, text=True, timeout=TIMEOUT, cwd=cwd,
    )  # fmt: skip


@pytest.mark.slow
def test_resume_of_a_sigtermed_run_with_a_flipped_byte_refuses_and_salvage_recovers(tmp_path):
    """SIGTERM ``simulate --plant midr:3 --trials 200`` after 8 trials, flip one byte of
    ``trial_008/u``: ``--resume`` refuses in one line (exit 2) and deletes nothing (it
    deleted the trial and ran it again, silently); ``salvage`` keeps trials 1-7, and the
    salvaged folder resumed computes trial 8 again exactly as the run had it."""
    run, new = tmp_path / "R", tmp_path / "S"
    cmd = [sys.executable, "-m", "workbench.cli", "simulate", "--plant", "midr:3",
           "--trials", "200", "--max-heat-flow", "inf", "--out", str(run)]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + TIMEOUT
    done = 0
    while done < 8 and time.monotonic() < deadline and proc.poll() is None:
        try:
            done = len(json.loads((run / "status.json").read_text())["trials_completed"])
        except (OSError, ValueError, KeyError):
            pass
        time.sleep(0.01)
    proc.send_signal(signal.SIGTERM)
    err = proc.communicate(timeout=TIMEOUT)[1]
    assert proc.returncode == 143, err[-2000:]
    stored = load_run(run)
    n = len(stored.trial_numbers)
    assert stored.state == "interrupted" and 8 <= n < 200
    original = stored.trials[n - 1]["u"].copy()  # the last trial, before the damage
    flip(run / "trials.h5", f"trial_{n:03d}/u")
    before = digest(run)
    resumed = _workbench("simulate", "--resume", str(run), "--max-heat-flow", "inf", cwd=tmp_path)
    assert resumed.returncode == 2, resumed.stderr[-2000:]
    line = resumed.stderr.strip().splitlines()[-1]
    assert resumed.stderr.count("\n") == 1 and "Traceback" not in resumed.stderr
    assert f"trial {n} does not match its checksum" in line
    assert f"workbench salvage {run} --out NEW_DIR" in line
    assert digest(run) == before and load_run(run).trial_numbers == list(range(1, n))
    salvaged = _workbench("salvage", str(run), "--out", str(new), "--json", cwd=tmp_path)
    assert salvaged.returncode == 0, salvaged.stderr[-2000:]
    report = json.loads(salvaged.stdout)
    assert report["kept"] == list(range(1, n)) and list(report["left_out"]) == [str(n)]
    assert report["resume"] == f"workbench simulate --resume {new}"
    human = _workbench("salvage", str(run), "--out", str(tmp_path / "S2"), cwd=tmp_path)
    assert f"left out: trial {n}: does not match its checksum" in human.stdout
    again = _workbench("simulate", "--resume", str(new), "--max-heat-flow", "inf", cwd=tmp_path)
    assert again.returncode == 0, again.stderr[-2000:]
    whole = load_run(new)
    assert whole.state == "complete" and whole.trial_numbers == list(range(1, 201))
    # the same run: trial n computed again is the trial the run had before the damage
    assert np.array_equal(whole.trials[n - 1]["u"], original)
    assert digest(run) == before


def test_salvage_on_the_command_line_refuses_in_one_line(tmp_path):
    (tmp_path / "plain").mkdir()
    for args in (["salvage", str(tmp_path / "plain"), "--out", str(tmp_path / "x")],
                 ["salvage", str(tmp_path / "missing"), "--out", str(tmp_path / "y")]):  # fmt: skip
        done = _workbench(*args, cwd=tmp_path)
        assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
        assert "RUN_DIR must be an existing run folder" in done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plain"]  # nothing made
