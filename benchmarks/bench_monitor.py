"""Benchmark: the monitor under 50 browser-like clients on one live rig run (issue 21).

One ``workbench run --plant rig:modbus --time-scale 20`` against ``workbench rig
emulate`` (both on loopback), trials in the order baseline, monitored,
monitored, baseline (ABBA, so that a drift of the shared machine's load hits
both alike; BMMBMBBM without ``--quick``; trials of 300 samples, 15 s each).
Before each monitored trial, during the cool-down pause, ``workbench monitor``
is started for the run and 50 clients (one process, aiohttp's client) stream its live endpoint
``/api/events/run/<run>`` as a page does; after the trial they and the monitor
are stopped. A baseline trial runs with no monitor at all.

An observer process (present in every trial, so the same in both) polls the
streamed trial's file every 2 ms as an SWMR reader and records when each
sample is first on disk.

Targets:

* the delay from a sample on disk (the observer's first sight of it, plus its
  polling period: an upper bound) to a client receiving it: p99 < 1 s;
* the run's own lateness (its ``time`` signal: the reading of sample k after
  its deadline k T_s, in wall time) with the monitor and its clients against
  without: the median within 1 ms (the 95th percentile is printed beside it,
  with every trial's, and the CPU the monitor and the clients take).

The monitor looks at the run's files right after the run wrote them (inotify,
:mod:`workbench.monitor.watch`), in the run's spare time before its next
deadline. Looking on a timer of its own instead, it made the run's median
lateness 3 to 9 ms worse here under a load average of 20 (the work of a look
and of 50 pushes now and then falling on a deadline); aligned, within 0.1 ms.

``python benchmarks/bench_monitor.py [--quick]``
"""

from __future__ import annotations

import asyncio
import json
import multiprocessing as mp
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

#: Seconds asked for in ``run_all.py --quick`` (four 15 s trials in real time).
QUICK_SECONDS = 60

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from benchlib import ROOT, Row, main_for  # noqa: E402

CLIENTS = 50
SCALE = 20.0
DELAY_TARGET = 1.0  # s
LATENESS_TARGET = 1e-3  # s
OBSERVE_EVERY = 0.002  # s
#: Cool-down pause between trials, plant s (20 s of wall time at 20x: the monitor starts and
#: the clients connect then, before the monitored trial begins, also on a loaded machine).
PAUSE = 400.0


def _wb(*args: str) -> list[str]:
    return [sys.executable, "-m", "workbench.cli", *args]


class _Proc:
    """A child process whose output lines a thread collects."""

    def __init__(self, cmd: list[str], cwd: Path) -> None:
        self.p = subprocess.Popen(
            cmd, cwd=cwd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, text=True,
        )  # fmt: skip
        self.lines: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.p.stdout is not None
        for line in self.p.stdout:
            self.lines.append(line.rstrip("\n"))

    def wait_line(self, pattern: str, timeout: float) -> re.Match[str]:
        rx, end = re.compile(pattern), time.monotonic() + timeout
        while time.monotonic() < end:
            for line in list(self.lines):
                if m := rx.search(line):
                    return m
            if self.p.poll() is not None:
                break
            time.sleep(0.05)
        raise SystemExit(f"bench_monitor: no {pattern!r} from {self.p.args}: {self.lines[-5:]}")

    def stop(self, sig: int = signal.SIGINT) -> None:
        if self.p.poll() is None:
            self.p.send_signal(sig)
            try:
                self.p.wait(20)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait(20)


# -- the observer: when is each sample on disk ----------------------------------------------
def _observe(folder: str, stop: Any, out: Any) -> None:
    import h5py

    seen: dict[int, list[float]] = {}
    periods: list[float] = []
    current: tuple[int, Any] | None = None
    rx = re.compile(r"^trial_(\d+)\.partial\.h5$")
    last = time.time()
    while not stop.is_set():
        now = time.time()
        periods.append(now - last)
        last = now
        try:
            if current is None:
                names = [n for n in os.listdir(folder) if rx.match(n)]
                if names:
                    name = max(names)
                    k = int(rx.match(name)[1])  # type: ignore[index]
                    current = (k, h5py.File(Path(folder) / name, "r", libver="latest",
                                            swmr=True, locking=False))  # fmt: skip
            if current is not None:
                k, f = current
                ds = f["y_measured"]
                ds.refresh()
                have = seen.setdefault(k, [])
                n = int(ds.shape[0])
                have.extend([time.time()] * (n - len(have)))
                if not (Path(folder) / f"trial_{k:03d}.partial.h5").exists():
                    f.close()
                    current = None
        except Exception:  # noqa: BLE001 - a file caught while it is made: next time
            if current is not None:
                try:
                    current[1].close()
                except Exception:  # noqa: BLE001
                    pass
            current = None
        time.sleep(OBSERVE_EVERY)
    out.put({"seen": seen, "period_p99": float(np.percentile(periods[1:], 99))})


# -- the clients: 50 event streams in one process --------------------------------------------
async def _clients(url: str, n: int, stop: Any, ready: Any) -> list[tuple[int, int, int, float]]:
    """``n`` event streams of ``url`` (aiohttp): (trial, start, count, time) of every samples
    event received. The stream's lines are split as the event-stream format says (an
    ``event:`` and a ``data:`` line, a blank line ending the event)."""
    import aiohttp

    got: list[tuple[int, int, int, float]] = []
    connected = 0
    timeout = aiohttp.ClientTimeout(total=None, sock_read=60)
    async with aiohttp.ClientSession(timeout=timeout) as session:

        async def one() -> None:
            nonlocal connected
            async with session.get(url, headers={"Accept": "text/event-stream"}) as r:
                event, data = "message", ""
                async for raw in r.content:
                    line = raw.decode().rstrip("\r\n")
                    if line.startswith("event:"):
                        event = line[6:].strip()
                    elif line.startswith("data:"):
                        data = line[5:].strip()
                    elif not line:
                        if event == "hello":
                            connected += 1
                            if connected == n:
                                ready.set()
                        elif event == "samples":
                            t = time.time()
                            doc = json.loads(data)
                            got.append((doc["trial"], doc["start"], len(doc["x"]), t))
                        event, data = "message", ""

        tasks = [asyncio.create_task(one()) for _ in range(n)]
        while not stop.is_set():
            await asyncio.sleep(0.05)
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
    return got


def _client_process(url: str, n: int, stop: Any, ready: Any, out: Any) -> None:
    # the 50 clients stand for browsers on the lab's other machines: here they share the
    # run's two cores, so they take only what the run, the emulator and the monitor leave
    os.nice(19)
    out.put(asyncio.run(_clients(url, n, stop, ready)))


# -- the run ----------------------------------------------------------------------------------
def _cpu(pid: int) -> float:
    """CPU seconds (user + system) a process has used so far."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _status(folder: Path) -> dict[str, Any]:
    try:
        return json.loads((folder / "status.json").read_text())
    except (OSError, ValueError):
        return {}


def _done(folder: Path) -> int:
    return len(_status(folder).get("trials_completed") or [])


def _lateness(folder: Path, ts: float) -> dict[int, np.ndarray]:
    from workbench.runfolder import load_run

    run = load_run(folder)
    out = {}
    for k, t in zip(run.trial_numbers, run.trials, strict=True):
        out[k] = (t["time"] - np.arange(len(t["time"])) * ts) / SCALE  # wall s
    return out


def rows(quick: bool = False) -> list[Row]:
    order = "BMMB" if quick else "BMMBMBBM"
    samples = 300
    ctx = mp.get_context("spawn")
    with tempfile.TemporaryDirectory(prefix="bench-monitor-") as tmp_name:
        tmp = Path(tmp_name)
        emu = _Proc(_wb("rig", "emulate", "--port", "0", "--time-scale", str(SCALE),
                        "--plant", "midr:3"), tmp)  # fmt: skip
        procs = [emu]
        try:
            port = int(emu.wait_line(r"listening on 127\.0\.0\.1:(\d+)", 120)[1])
            text = (ROOT / "models" / "rig_modbus.toml").read_text()
            (tmp / "rig.toml").write_text(text.replace("port = 5020", f"port = {port}"))
            ref = tmp / "ref.csv"
            ref.write_text("\n".join(f"{0.5 * min(k, 40) / 40:.4f}" for k in range(samples)))
            folder = tmp / "runs" / "live"
            run = _Proc(
                _wb("run", "--plant", "rig:modbus", "--rig", str(tmp / "rig.toml"),
                    "--time-scale", str(SCALE), "--trials", str(len(order)), "--reference",
                    str(ref), "--cooldown", "pause", "--cooldown-pause", str(PAUSE),
                    "--max-missed", "1000000", "--progress-interval", "600", "--out",
                    str(folder)),
                tmp,
            )  # fmt: skip
            procs.append(run)
            while not (folder / "status.json").exists():
                if run.p.poll() is not None:
                    raise SystemExit(f"bench_monitor: the run ended: {run.lines[-5:]}")
                time.sleep(0.05)
            stop_obs, obs_out = ctx.Event(), ctx.Queue()
            observer = ctx.Process(target=_observe, args=(str(folder), stop_obs, obs_out))
            observer.start()
            received: dict[int, list[tuple[int, int, int, float]]] = {}
            for k, kind in enumerate(order, start=1):
                if kind == "B":
                    while _done(folder) < k and run.p.poll() is None:
                        time.sleep(0.05)
                    continue
                mon = _Proc(_wb("monitor", str(folder), "--root", str(folder.parent),
                                "--port", "0"), tmp)  # fmt: skip
                url = mon.wait_line(r"live: (http://\S+)", 120)[1].replace(
                    "/run/", "/api/events/run/"
                )
                stop, ready, out = ctx.Event(), ctx.Event(), ctx.Queue()
                clients = ctx.Process(target=_client_process, args=(url, CLIENTS, stop, ready, out))
                clients.start()
                ready.wait(60)
                cpu0 = (_cpu(mon.p.pid), _cpu(clients.pid), _cpu(run.p.pid), time.monotonic())
                if (folder / f"trial_{k:03d}.partial.h5").exists() or _done(folder) >= k:
                    print(f"  (trial {k} began before the {CLIENTS} clients were connected)")
                while _done(folder) < k and run.p.poll() is None:
                    time.sleep(0.05)
                time.sleep(0.5)  # the last samples' events
                wall = time.monotonic() - cpu0[3]
                used = [
                    _cpu(p) - c
                    for p, c in zip((mon.p.pid, clients.pid, run.p.pid), cpu0[:3], strict=True)
                ]
                print(f"  trial {k}: CPU of the monitor {100 * used[0] / wall:.1f} %, of the "
                      f"{CLIENTS} clients {100 * used[1] / wall:.1f} %, of the run "
                      f"{100 * used[2] / wall:.1f} % (of one core, over {wall:.1f} s)")  # fmt: skip
                stop.set()
                received[k] = out.get(timeout=60)
                clients.join(30)
                mon.stop()
            if run.p.wait(600) != 0:
                raise SystemExit(f"bench_monitor: the run failed: {run.lines[-5:]}")
            stop_obs.set()
            observed = obs_out.get(timeout=60)
            observer.join(30)
            late = _lateness(folder, 1.0)
        finally:
            for p in reversed(procs):
                p.stop(signal.SIGTERM)
    seen = observed["seen"]
    bound = observed["period_p99"]
    delays = []
    for k, events in received.items():
        on_disk = seen.get(k, [])
        for _, start, count, t in events:
            for i in range(start, min(start + count, len(on_disk))):
                delays.append(t - on_disk[i] + bound)
    base = np.concatenate([late[k] for k, kind in enumerate(order, 1) if kind == "B"])
    mon_l = np.concatenate([late[k] for k, kind in enumerate(order, 1) if kind == "M"])
    d = np.asarray(delays)
    p99 = float(np.percentile(d, 99))
    print(f"  {d.size} deliveries to {CLIENTS} clients; delay from disk median "
          f"{1e3 * np.median(d):.1f} ms, p99 {1e3 * p99:.1f} ms (observer's period "
          f"p99 {1e3 * bound:.1f} ms added)")  # fmt: skip
    per = [f"{k} {kind} {1e3 * np.median(late[k]):.2f}/{1e3 * np.percentile(late[k], 95):.1f}"
           for k, kind in enumerate(order, 1)]  # fmt: skip
    print("  lateness per trial (B: no monitor, M: monitor), median/p95 ms: " + ", ".join(per))
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    print(f"  load average at the end (1, 5, 15 min): {load}")
    med_b, med_m = float(np.median(base)), float(np.median(mon_l))
    p95_b, p95_m = float(np.percentile(base, 95)), float(np.percentile(mon_l, 95))
    print(f"  run lateness (wall): without the monitor median {1e3 * med_b:.2f} ms, "
          f"p95 {1e3 * p95_b:.2f} ms; with it median {1e3 * med_m:.2f} ms, "
          f"p95 {1e3 * p95_m:.2f} ms")  # fmt: skip
    return [
        Row(
            f"delay sample on disk -> {CLIENTS} clients, p99 (time-scale {SCALE:g})",
            f"< {DELAY_TARGET:g} s",
            f"{p99:.3f} s (median {np.median(d):.3f} s, {d.size} deliveries)",
            "-",
            bool(d.size > 0 and p99 < DELAY_TARGET),
        ),
        Row(
            f"run lateness with the monitor and {CLIENTS} clients, median",
            f"within {1e3 * LATENESS_TARGET:g} ms of no monitor",
            f"{1e3 * med_m:.2f} ms ({1e3 * (med_m - med_b):+.2f} ms; p95 {1e3 * p95_m:.2f} ms)",
            f"no monitor, same run: {1e3 * med_b:.2f} ms (p95 {1e3 * p95_b:.2f} ms)",
            bool(abs(med_m - med_b) <= LATENESS_TARGET),
        ),
    ]


if __name__ == "__main__":
    raise SystemExit(main_for(rows))
