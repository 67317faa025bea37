"""Benchmark: the whole ``workbench run`` on the emulated rig keeps the driver's pace (issue 20).

``workbench run --plant rig:modbus --time-scale 20`` (T_s = 1 s of rig time = 50 ms of
wall time) against ``workbench rig emulate --time-scale 20``, one trial of 2000 samples
(400 with ``--quick``) streamed into a run folder, and, at the same time in this
process, the bare driver loop of ``bench_modbus.py`` (``ModbusRigPlant.step_timed`` with
zero commands on absolute deadlines, nothing else) against an emulator of its own at the
same time scale: both see the same load of the shared machine.

Lateness is the time from a sample's deadline to the reading of its sensors (the run's
``time`` signal; the bare loop's ``Sample.time``), in wall time.

Targets:

* the run's p99 lateness below 5 ms and within 2 ms of the bare driver loop's;
* the runner's own time per sample beyond the driver (its ``runner_time`` record: from
  the reading of a sample to the next command, i.e. control law, observer, interlocks and
  the sample queued for the writer): median below 1 ms, p99 below 5 ms (10 % of T_s).

Also printed: how soon a sample is on disk after its reading (an SWMR reader polling the
streamed trial every 2 ms in another process; what a SIGKILL would lose), and a breakdown
of the runner's per-sample cost measured in this process on the same objects (interlocks,
control law and observer, the record and the queue put, the driver's pacing call, one
append of the writer).

``python benchmarks/bench_runloop.py [--quick]``
"""

from __future__ import annotations

import io
import json
import multiprocessing as mp
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

#: Seconds asked for in ``run_all.py --quick`` (start-up, the design, 400 samples of 50 ms).
QUICK_SECONDS = 60

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from bench_monitor import _observe, _Proc, _wb  # noqa: E402
from benchlib import ROOT, Row, machine, main_for  # noqa: E402

SCALE = 20.0
TS = 1.0  # s of rig time
LATE_P99 = 5e-3  # s of wall time
LATE_MARGIN = 2e-3  # s
OWN_MEDIAN, OWN_P99 = 1e-3, 5e-3  # s


def _emulator(tmp: Path) -> tuple[_Proc, Path]:
    emu = _Proc(_wb("rig", "emulate", "--port", "0", "--time-scale", str(SCALE),
                    "--plant", "midr:3"), tmp)  # fmt: skip
    port = int(emu.wait_line(r"listening on 127\.0\.0\.1:(\d+)", 120)[1])
    text = (ROOT / "models" / "rig_modbus.toml").read_text()
    path = tmp / f"rig_{port}.toml"
    path.write_text(text.replace("port = 5020", f"port = {port}"))
    return emu, path


def _bare_loop(cfg: Path, samples: int, start: threading.Event, out: list[float]) -> None:
    """bench_modbus.py's driver loop: step_timed with zero commands, nothing else."""
    from workbench.core.clock import ScaledClock
    from workbench.plants import make_plant

    plant: Any = make_plant("rig:modbus", sample_time=TS, clock=ScaledClock(SCALE),
                            rig_config=str(cfg))  # fmt: skip
    start.wait(600)  # connected then: nothing feeds its watchdog before
    plant.connect()
    try:
        plant.reset()
        for k in range(1, samples + 1):
            s = plant.step_timed(np.zeros(5))
            out.append((s.time - k * TS) / SCALE)
    finally:
        plant.stop()


def _breakdown(cfg: Path, n: int = 2000) -> dict[str, float]:
    """Median wall s per sample of each part of the runner's loop, on the objects of a run."""
    from workbench.control.innerloop import InnerLoop
    from workbench.core.clock import MonotonicClock, Pacer
    from workbench.plants import make_plant
    from workbench.runfolder import RunStore
    from workbench.runner.interlocks import Interlocks, InterlockSettings
    from workbench.runner.persample import Channels
    from workbench.runner.persist import Sink
    from workbench.runner.progress import RunProgress
    from workbench.runner.records import signal_descriptions
    from workbench.runner.trials import _streamer
    from workbench.signals.disturbances import Disturbances, DisturbanceSettings

    plant: Any = make_plant("rig:modbus", sample_time=TS, rig_config=str(cfg))
    info = plant.describe()
    loop = InnerLoop.paper()
    settings = DisturbanceSettings()
    ch = Channels(plant, loop, settings.segment)
    guard = Interlocks(InterlockSettings(), info)
    r = np.full(n, 0.5)
    d = Disturbances(settings, 1, n, TS, len(ch.heat), ch.clear).trial(1)
    reporter = RunProgress(1, n, stream=io.StringIO())
    times: dict[str, list[float]] = {}
    clock = time.perf_counter

    def timed(name: str, fn: Any, pause: float = 0.0) -> None:
        got = times.setdefault(name, [])
        for i in range(n):
            t0 = clock()
            fn(i)
            got.append(clock() - t0)
            if pause:
                time.sleep(pause)  # the writer works meanwhile, as while the loop waits

    outputs = np.zeros(len(info.outputs))
    inputs = np.zeros(len(info.inputs))
    timed("interlocks", lambda i: (guard.reading(i, outputs), guard.timing(i, False),
                                   guard.command(i, inputs)))  # fmt: skip
    zhat = np.zeros(loop.n + loop.m)
    timed("control law, observer", lambda i: loop.observe(zhat, loop.control(zhat, 0.5), 0.0))
    with tempfile.TemporaryDirectory() as tmp:
        store = RunStore(Path(tmp) / "run")
        desc = signal_descriptions(info, True)
        sink = Sink(store, desc, stream=True, plant=info.name)
        sink.begin(1)
        on_sample = _streamer(1, sink, reporter, r, r, r * 0, d, ch, settings, info, True)
        core = {"time": 0.0, "y": float("nan"), "y_measured": 0.1, "u": 1.0, "u_demand": 1.0,
                "theta_a": 0.0, "late": 0.0, "runner_time": 1e-4}  # fmt: skip
        for name in ch.actuator_names:
            core[f"applied_{name}"] = 0.0
            core[f"command_{name}"] = 0.0

        timed("record, queue put, progress", lambda i: on_sample(i, core), pause=0.002)
        sink.end(_FakeTrial())  # type: ignore[arg-type]
        sink.close()
        # one append of one sample to the streamed trial: the writer's work per sample
        values = {name: 0.0 for name in desc if name not in ("late", "duration")}
        values = {n_: v for n_, v in values.items() if n_ in _streamed_names(desc)}
        store.begin_trial(2, desc)
        timed("writer: one append of one sample", lambda i: store.append_samples(2, values))
        store.close("complete")
    pacer = Pacer(MonotonicClock(), 1e-6)
    pacer.start()
    timed("pacing call (in the driver)", lambda i: pacer.wait(i))
    return {name: float(np.median(v)) for name, v in times.items()}


def _streamed_names(desc: dict[str, tuple[str, str]]) -> set[str]:
    from workbench.runner.records import METRICS, REALTIME_METRICS

    return {n for n in desc if n not in METRICS and n not in REALTIME_METRICS}


class _FakeTrial:
    k = 1

    def flat(self) -> tuple[dict, dict]:
        return {}, {"rms": 0.0}


def rows(quick: bool = False):  # type: ignore[no-untyped-def]
    samples = 400 if quick else 2000
    print(f"  {machine()}; {samples} samples at T_s = {1e3 * TS / SCALE:g} ms of wall time")
    ctx = mp.get_context("spawn")
    with tempfile.TemporaryDirectory(prefix="bench-runloop-") as tmp_name:
        tmp = Path(tmp_name)
        procs: list[_Proc] = []
        try:
            emu_run, cfg_run = _emulator(tmp)
            procs.append(emu_run)
            emu_bare, cfg_bare = _emulator(tmp)
            procs.append(emu_bare)
            ref = tmp / "ref.csv"
            ref.write_text("\n".join(f"{0.5 * min(k, 40) / 40:.4f}" for k in range(samples)))
            folder = tmp / "run"
            late_bare: list[float] = []
            go = threading.Event()
            bare = threading.Thread(target=_bare_loop, args=(cfg_bare, samples, go, late_bare))
            bare.start()
            run = _Proc(
                _wb("run", "--plant", "rig:modbus", "--rig", str(cfg_run), "--time-scale",
                    str(SCALE), "--trials", "1", "--reference", str(ref), "--max-missed",
                    "1000000", "--out", str(folder)),
                tmp,
            )  # fmt: skip
            procs.append(run)
            stop_obs, obs_out = ctx.Event(), ctx.Queue()
            while not (folder / "status.json").exists() and run.p.poll() is None:
                time.sleep(0.02)
            observer = ctx.Process(target=_observe, args=(str(folder), stop_obs, obs_out))
            observer.start()
            while not (folder / "trial_001.partial.h5").exists() and run.p.poll() is None:
                time.sleep(0.01)
            go.set()  # the bare loop starts with the run's trial
            if run.p.wait(samples * TS / SCALE * 3 + 600) != 0:
                raise SystemExit(f"bench_runloop: the run failed: {run.lines[-5:]}")
            bare.join(samples * TS / SCALE * 3 + 60)
            stop_obs.set()
            observed = obs_out.get(timeout=60)
            observer.join(30)
            parts = _breakdown(cfg_run, 500 if quick else 2000)
            from workbench.runfolder import load_run

            trial = load_run(folder).trials[0]
        finally:
            go.set()
            for p in reversed(procs):
                p.stop(signal.SIGTERM)
    lateness = (trial["time"] - np.arange(samples) * TS) / SCALE
    own = trial["runner_time"]
    lb = np.asarray(late_bare)
    if lb.size < samples:
        raise SystemExit("bench_runloop: the bare driver loop did not finish")
    p99, p99_b = float(np.percentile(lateness, 99)), float(np.percentile(lb, 99))
    print(f"  run lateness median {1e3 * np.median(lateness):.2f} ms, p99 {1e3 * p99:.2f} ms, "
          f"max {1e3 * lateness.max():.1f} ms, {int(trial['late'].sum())} late samples; bare "
          f"driver loop median {1e3 * np.median(lb):.2f} ms, p99 {1e3 * p99_b:.2f} ms")  # fmt: skip
    seen = observed["seen"].get(1, [])
    if len(seen) == samples:
        d = np.asarray(seen) - trial["time"] / SCALE
        d -= d.min()  # relative to the fastest (which is one append after the reading)
        print(f"  on disk after the reading, beyond the fastest sample: median "
              f"{1e3 * np.median(d):.1f} ms, p99 {1e3 * np.percentile(d, 99):.1f} ms, max "
              f"{1e3 * d.max():.1f} ms (reader's period p99 "
              f"{1e3 * observed['period_p99']:.1f} ms)")  # fmt: skip
    print("  the runner's cost per sample, by part (median, this process):")
    for name, t in parts.items():
        print(f"    {name:36s} {1e6 * t:8.1f} us")
    print("  " + json.dumps({k: round(1e6 * v, 1) for k, v in parts.items()}))
    med_own, p99_own = float(np.median(own)), float(np.percentile(own, 99))
    return [
        Row(
            f"workbench run lateness p99 (rig:modbus, {samples} samples of 50 ms)",
            f"< {1e3 * LATE_P99:g} ms and within {1e3 * LATE_MARGIN:g} ms of the bare loop",
            f"{1e3 * p99:.2f} ms (median {1e3 * np.median(lateness):.2f} ms)",
            f"bare driver loop, same time: p99 {1e3 * p99_b:.2f} ms",
            bool(p99 < LATE_P99 and p99 <= p99_b + LATE_MARGIN),
        ),
        Row(
            "the runner's own time per sample beyond the driver (runner_time)",
            f"median < {1e3 * OWN_MEDIAN:g} ms, p99 < {1e3 * OWN_P99:g} ms",
            f"median {1e6 * med_own:.0f} us, p99 {1e6 * p99_own:.0f} us",
            "-",
            bool(med_own < OWN_MEDIAN and p99_own < OWN_P99),
        ),
    ]


if __name__ == "__main__":
    raise SystemExit(main_for(rows))
