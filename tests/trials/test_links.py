"""No file of a run folder is written through a symbolic link planted in it.

A run folder in a shared ``runs/`` folder may hold a link another user planted
(``lock.json -> ~/.bashrc``): its target must never be truncated or overwritten. A folder
that holds a link is refused in one line (exit 2) by a new run, a resume and a salvage;
a link planted while the run goes is replaced (a rename), never followed.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from workbench.core.errors import OptionError, RunFailure
from workbench.runfolder import RunStore, export_run, load_run


def salvage_run(source, out):
    """``runfolder.salvage_run`` (imported here: the other tests run without it)."""
    from workbench.runfolder import salvage_run as salvage

    return salvage(source, out)


SIGNALS = {"y": ("K", "output"), "u": ("W", "heat flow")}
PRECIOUS = b"the user's own file\n"
#: Every name a run folder holds or writes under, its temporary names included.
NAMES = [
    "lock.json",
    "status.json",
    "status.json.tmp",
    "metrics.json",
    "metrics.json.tmp",
    "trials.mat",
    "trials.mat.tmp",
    "trials.h5",
    "trial_003.partial.h5",
    "config.json",
    "config.json.tmp",
    "designs.json",
    ".reserve",
]


def _signals(k: int) -> dict[str, np.ndarray]:
    return {"y": np.arange(50) * 0.01 * k, "u": np.ones(50) * k}


@pytest.fixture
def victim(tmp_path) -> Path:
    """A file of the user's outside every run folder; an HDF5 file, so that HDF5 would
    open it too."""
    path = tmp_path / "outside" / "precious.h5"
    path.parent.mkdir()
    with h5py.File(path, "w") as f:
        f.attrs["mine"] = "yes"
    return path


def _unchanged(victim: Path, before: bytes) -> None:
    assert victim.read_bytes() == before
    with h5py.File(victim, "r") as f:
        assert list(f) == [] and f.attrs["mine"] == "yes"


def _interrupted_run(folder: Path, trials: int = 2) -> None:
    store = RunStore(folder)
    store.write_config({"command": "simulate", "seed": 1})
    store.write_designs({"proposed": {}})
    for k in range(1, trials + 1):
        store.write_trial(k, _signals(k), {"rms": 1.0 / k}, SIGNALS)
    store.close("interrupted", f"after {trials} complete trials")


def _plant(folder: Path, name: str, victim: Path) -> None:
    """Put a link to ``victim`` at ``name``; a live store's heartbeat may rename its own file
    back between the unlink and the link, so the planting is tried again (up to 100 times)."""
    path = folder / name
    for _ in range(100):
        # the heartbeat may also rename its temporary file away between the check and the
        # unlink: missing then is as good as removed
        path.unlink(missing_ok=True)
        try:
            path.symlink_to(victim)
            return
        except FileExistsError:
            continue
    raise AssertionError(f"could not plant a link at {path}")


@pytest.mark.parametrize("name", NAMES)
def test_a_link_in_a_folder_refuses_a_new_run_a_resume_and_a_salvage(tmp_path, victim, name):
    before = victim.read_bytes()
    fresh = tmp_path / "fresh"
    fresh.mkdir()
    _plant(fresh, name, victim)
    with pytest.raises(OptionError, match=f"without symbolic links.*{name}"):
        RunStore(fresh)
    assert [p.name for p in fresh.iterdir()] == [name]  # nothing written beside it
    run = tmp_path / "run"
    _interrupted_run(run)
    _plant(run, name, victim)
    with pytest.raises(
        OptionError, match=f"run must be a run folder without symbolic links.*{name}"
    ):
        RunStore.resume(run)
    if name != "lock.json":  # the source of a salvage is only read; its links refused anyway
        with pytest.raises(OptionError, match="without symbolic links"):
            salvage_run(run, tmp_path / "copy")
        assert not (tmp_path / "copy").exists()
        with pytest.raises(OptionError, match="without symbolic links"):
            export_run(run)
    good = tmp_path / "good"
    _interrupted_run(good)
    target = tmp_path / "target"
    target.mkdir()
    _plant(target, name, victim)
    with pytest.raises(OptionError, match="out must be a run folder without symbolic links"):
        salvage_run(good, target)
    _unchanged(victim, before)


def test_the_out_folder_itself_a_link_is_refused(tmp_path, victim):
    (tmp_path / "real").mkdir()
    (tmp_path / "link").symlink_to(tmp_path / "real")
    with pytest.raises(OptionError, match=r"link \(the folder is a symbolic link"):
        RunStore(tmp_path / "link")
    assert list((tmp_path / "real").iterdir()) == []


# which names a running store writes, and how a link planted there meanwhile ends up
_MID_RUN = {
    "status.json": "replaced",
    "status.json.tmp": "gone",
    "metrics.json": "replaced",
    "metrics.json.tmp": "gone",
    "trials.mat": "replaced",
    "trials.mat.tmp": "gone",
    "config.json": "replaced",
    "config.json.tmp": "gone",
    "trial_002.partial.h5": "gone",
}


@pytest.mark.parametrize("name", sorted(_MID_RUN))
def test_a_link_planted_while_the_run_goes_is_replaced_never_followed(tmp_path, victim, name):
    before = victim.read_bytes()
    store = RunStore(tmp_path / "run")
    store.write_config({"seed": 1})
    store.write_trial(1, _signals(1), {"rms": 1.0}, SIGNALS)
    _plant(store.path, name, victim)
    store.write_config({"seed": 2})
    store.begin_trial(2, {**SIGNALS, "rms": ("K", "RMS")})
    store.append_samples(2, {"y": np.zeros(50), "u": np.ones(50)})
    store.end_trial(2, {"rms": 0.5})
    store.close("complete")
    _unchanged(victim, before)
    path = store.path / name
    if _MID_RUN[name] == "replaced":
        assert path.is_file() and not path.is_symlink()
    else:
        assert not os.path.lexists(path)
    run = load_run(store.path)
    assert run.trial_numbers == [1, 2] and run.state == "complete" and run.config == {"seed": 2}


def test_a_trials_h5_link_planted_before_the_first_trial_fails_the_run(tmp_path, victim):
    """HDF5 would open the link's target (an HDF5 file here) and write the trials into it:
    trials.h5 is created exclusively (never through a link) and the run fails in one line."""
    before = victim.read_bytes()
    store = RunStore(tmp_path / "run")
    _plant(store.path, "trials.h5", victim)
    with pytest.raises(RunFailure, match=r"cannot write trial 1 to trials.h5: .*symbolic link"):
        store.write_trial(1, _signals(1), {"rms": 1.0}, SIGNALS)
    store.close("failed", "a link")
    _unchanged(victim, before)
    assert json.loads((store.path / "status.json").read_text())["status"] == "failed"


def test_the_command_line_refuses_a_planted_lock_json_in_one_line(tmp_path, victim):
    before = victim.read_bytes()
    out = tmp_path / "run"
    out.mkdir()
    _plant(out, "lock.json", victim)
    resumable = tmp_path / "old"
    _interrupted_run(resumable)
    (resumable / "config.json").write_text(json.dumps({"command": "simulate", "trials": {}}))
    _plant(resumable, "status.json", victim)
    commands = [
        ["simulate", "--plant", "design", "--out", str(out)],
        ["salvage", str(resumable), "--out", str(tmp_path / "copy")],
        ["salvage", str(tmp_path / "old"), "--out", str(out)],
    ]
    for args in commands:
        done = subprocess.run([sys.executable, "-m", "workbench.cli", *args],
                              capture_output=True, text=True, timeout=240)  # fmt: skip
        assert done.returncode == 2, (args, done.stderr[-2000:])
        assert done.stderr.count("\n") == 1 and "without symbolic links" in done.stderr, args
        assert "Traceback" not in done.stderr
    _unchanged(victim, before)
    assert sorted(p.name for p in out.iterdir()) == ["lock.json"]
    assert not (tmp_path / "copy").exists()
