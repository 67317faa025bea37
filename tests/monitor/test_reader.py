"""RunReader: a run folder read as it grows, through RunStore's own streaming API.

The samples a reader takes in are checked against the ones written (exactly), the
trials against load_run; streamed files that appear, grow, are replaced and are
removed, and damaged files, are taken without an exception.
"""

from __future__ import annotations

import os

import numpy as np

from workbench.monitor.channels import layout
from workbench.monitor.reader import RunReader
from workbench.runfolder import load_run


def _poll_until(reader, predicate, kit, what):
    return kit.wait_for(lambda: (reader.poll(), predicate())[1], 10.0, what, every=0.02)


def test_samples_are_taken_in_as_they_land_and_the_trial_when_it_is_complete(store, kit):
    reader = RunReader(store.path)
    first = reader.poll()
    assert reader.state == "running" and reader.live is None and first.status
    samples = kit.trial_samples(1)
    store.begin_trial(1, kit.DESCRIPTIONS)
    got: dict[str, list[float]] = {}
    starts = []
    for lo, hi in ((0, 1), (1, 7), (7, 8), (8, 40)):
        store.append_samples(1, {n: v[lo:hi] for n, v in samples.items()})
        up = reader.poll()
        if up.samples is None:  # the file was opened by this poll: its samples come now
            up = reader.poll()
        k, start, new = up.samples
        assert k == 1 and start == lo
        starts.append(start)
        for name, values in new.items():
            got.setdefault(name, []).extend(values)
    assert starts == [0, 1, 7, 8]
    for name in ("time", "reference", "y_measured", "applied_Qdot_1", "late", "theta_a"):
        assert np.array_equal(got[name], samples[name]), name
    assert reader.live is not None and reader.live.samples == 40
    assert reader.poll().samples is None  # nothing new, nothing sent
    store.end_trial(1, kit.metrics_of(samples))
    _poll_until(reader, lambda: 1 in reader.trials, kit, "trial 1 from trials.h5")
    assert reader.live is None and reader.stream is None
    stored = load_run(store.path)
    assert reader.trials[1].metrics == stored.metrics[1]
    assert np.array_equal(reader.current.signals["y_measured"], stored.trials[0]["y_measured"])
    # the next trial: a new streamed file; the previous trial is the complete one
    store.begin_trial(2, kit.DESCRIPTIONS)
    s2 = kit.trial_samples(2)
    store.append_samples(2, {n: v[:5] for n, v in s2.items()})
    version = reader.version
    _poll_until(reader, lambda: reader.live is not None and reader.live.samples == 5, kit, "t2")
    assert reader.version > version  # a new trial: the page reloads
    assert reader.current.k == 2 and reader.previous.k == 1
    assert np.array_equal(reader.live.signals["y_measured"], s2["y_measured"][:5])


def test_a_replaced_streamed_file_is_read_anew(store, kit):
    """A resumed run begins the cut trial again: same name, a new file."""
    reader = RunReader(store.path)
    store.begin_trial(1, kit.DESCRIPTIONS)
    s = kit.trial_samples(1)
    store.append_samples(1, {n: v[:10] for n, v in s.items()})
    _poll_until(reader, lambda: reader.live is not None and reader.live.samples == 10, kit, "10")
    inode = reader.stream.inode
    store.begin_trial(1, kit.DESCRIPTIONS)  # discards the stream and makes a new file
    store.append_samples(1, {n: v[:3] * 2 for n, v in s.items()})
    _poll_until(
        reader, lambda: reader.stream is not None and reader.stream.inode != inode, kit, "new"
    )
    _poll_until(reader, lambda: reader.live.samples == 3, kit, "3 samples of the new file")
    assert np.array_equal(reader.live.signals["y_measured"], s["y_measured"][:3] * 2)


def test_damaged_and_torn_files_are_said_not_raised(store, kit, tmp_path):
    reader = RunReader(store.path)
    s = kit.trial_samples(1)
    store.write_trial(1, s, kit.metrics_of(s), kit.DESCRIPTIONS)
    _poll_until(reader, lambda: 1 in reader.trials, kit, "trial 1")
    # a copy of the folder with a damaged trials.h5 and a torn streamed file
    other = tmp_path / "damaged"
    other.mkdir()
    for name in ("config.json", "status.json"):
        (other / name).write_bytes((store.path / name).read_bytes())
    data = bytearray((store.path / "trials.h5").read_bytes())
    data[len(data) // 2 :] = b"\xff" * (len(data) - len(data) // 2)
    (other / "trials.h5").write_bytes(bytes(data))
    (other / "trial_002.partial.h5").write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 100)
    bad = RunReader(other)
    for _ in range(4):
        bad.poll()  # never raises
    assert "streamed trial" in bad.error
    assert bad.state in ("dead", "running", "none")  # the copied status names another owner
    (other / "trials.h5").write_bytes(b"not hdf5 at all")
    for _ in range(3):
        bad.poll()
    assert "trials.h5" in bad.error
    # the real folder is untouched by all this reading
    before = sorted(os.listdir(store.path))
    for _ in range(3):
        reader.poll()
    assert sorted(os.listdir(store.path)) == before


def test_layout_finds_channels_by_names_and_units_for_any_count():
    units = {"y_measured_1": "K", "y_measured_2": "K", "reference_1": "K", "reference_2": "K"}
    units |= {"u_1": "W", "u_2": "W", "time": "s", "y_1": "K", "y_2": "K"}
    lay = layout({n: (100,) for n in units}, units)
    assert [(y.name, r.name) for y, r in lay.outputs] == [
        ("y_measured_1", "reference_1"),
        ("y_measured_2", "reference_2"),
    ]
    assert [s.name for s in lay.heat] == ["u_1", "u_2"] and lay.time.name == "time"
    # the same run stored as 2-D datasets (P, m): columns are channels 1..m
    lay2 = layout({"y_measured": (100, 4), "reference": (100, 4), "u": (100, 4)}, {"u": "W"})
    assert [(y.name, y.column, r.column) for y, r in lay2.outputs] == [
        (f"y_measured_{j}", j - 1, j - 1) for j in range(1, 5)
    ]
    assert [s.name for s in lay2.heat] == [f"u_{j}" for j in range(1, 5)]
    # a rig run: one output, its reference, the heat flows read back win over u
    rig = {"y_measured": (9,), "reference": (9,), "u": (9,), "applied_Qdot_1": (9,)}
    rig |= {"applied_Qdot_10": (9,), "applied_Qdot_2": (9,), "disturbance_heat_flow": (9,)}
    lay3 = layout(rig, {})
    assert [(y.name, r.name) for y, r in lay3.outputs] == [("y_measured", "reference")]
    assert [s.name for s in lay3.heat] == ["applied_Qdot_1", "applied_Qdot_2", "applied_Qdot_10"]
