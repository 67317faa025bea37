"""Benchmark: the Modbus rig driver against a bare pymodbus client, on loopback.

The rig emulator (``workbench rig emulate``, the shipped configuration
``models/rig_modbus.toml``) runs in its own process on 127.0.0.1 and a free
port; this process talks to it twice over, in the same run:

* the driver: :class:`workbench.rig.modbus.plant.ModbusRigPlant` (make_plant
  ``rig:modbus``), which per sample writes the four heat flows (checked against
  their limits, encoded), reads the five sensors and reads the heat flows back
  (decoded, converted, checked for plausibility) and checks the enable relay;
* the baseline: a bare ``pymodbus.client.ModbusTcpClient`` doing the same four
  requests (write 4 holding registers, read 5 input registers, read 4 holding
  registers, read the enable coil) with no conversion or checks.

Measured:

1. the round trip of one sample (those four requests), median and p99 over
   ``--samples`` samples, the two clients interleaved sample by sample so that
   a busy spell of the shared machine slows both alike;
2. the pacing's lateness at T_s = 50 ms (``--ts``) over ``--samples`` samples:
   the driver through ``step_timed`` (absolute deadlines of
   :class:`workbench.core.clock.Pacer` on the wall clock), the baseline sleeping to
   the same kind of absolute deadlines by hand, both at once in two threads.
   Lateness is the time from a sample's deadline to the moment its sensors are
   read.

Targets (issue 9): the driver's round trip within 1.3x the bare client's
(median) and 2x (p99); the pacing's p99 lateness below 10 % of T_s and within
2 ms of the bare loop's. Exit code 1 if one is missed.

Run ``python benchmarks/bench_modbus.py [--samples 2000] [--ts 0.05]``.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

TARGET_MEDIAN, TARGET_P99, TARGET_LATE_FRACTION, TARGET_LATE_MARGIN = 1.3, 2.0, 0.10, 0.002
#: Seconds asked for by run_all.py in its quick mode (its quick run: 117 s at load 12, 2 cores).
QUICK_SECONDS = 40

ROOT = Path(__file__).resolve().parents[1]


def start_emulator() -> tuple[subprocess.Popen, int]:
    """``workbench rig emulate --port 0`` in its own process; its port (bounded wait)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "workbench.cli", "rig", "emulate", "--port", "0"]
        + ["--plant", "midr:3", "--duration", "3600"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    found: list[int] = []

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            m = re.search(r"listening on 127\.0\.0\.1:(\d+)", line)
            if m:
                found.append(int(m.group(1)))
                break

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    reader.join(timeout=120.0)
    if not found:
        proc.kill()
        raise SystemExit("bench_modbus: the emulator did not start within 120 s")
    return proc, found[0]


def config_for(port: int, folder: Path) -> Path:
    text = (ROOT / "models" / "rig_modbus.toml").read_text()
    path = folder / "rig_bench.toml"
    path.write_text(text.replace("port = 5020", f"port = {port}"))
    return path


def percentile(x: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(x), q))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=2000, help="samples of each measurement")
    ap.add_argument("--ts", type=float, default=0.05, help="sample time of the pacing test, s")
    args = ap.parse_args()
    if args.samples < 10 or not 0.001 <= args.ts <= 10:
        ap.error("--samples must be >= 10 and --ts in [0.001, 10] s")

    from pymodbus.client import ModbusTcpClient

    from workbench.core.clock import MonotonicClock
    from workbench.plants import make_plant

    proc, port = start_emulator()
    ok = True
    try:
        with tempfile.TemporaryDirectory() as tmp:
            cfg = config_for(port, Path(tmp))
            plant: Any = make_plant("rig:modbus", sample_time=args.ts, rig_config=str(cfg))
            bare = ModbusTcpClient("127.0.0.1", port=port, timeout=1.0, retries=0)
            if not bare.connect():
                raise SystemExit("bench_modbus: the bare client cannot connect")
            plant.connect()
            try:
                q = np.zeros(4)
                words = [0, 0, 0, 0]

                def bare_sample() -> None:
                    bare.write_registers(0, words, device_id=1)
                    bare.read_input_registers(0, count=5, device_id=1)
                    bare.read_holding_registers(0, count=4, device_id=1)
                    bare.read_coils(0, count=1, device_id=1)

                def driver_sample() -> None:
                    plant._write_heaters(q, None)  # noqa: SLF001 - one sample's requests
                    plant._read_all(None)  # noqa: SLF001
                    plant._check_enabled(None)  # noqa: SLF001

                for _ in range(50):  # warm up both connections
                    bare_sample()
                    driver_sample()
                t_bare: list[float] = []
                t_drv: list[float] = []
                for _ in range(args.samples):
                    t0 = time.perf_counter()
                    bare_sample()
                    t1 = time.perf_counter()
                    driver_sample()
                    t2 = time.perf_counter()
                    t_bare.append(t1 - t0)
                    t_drv.append(t2 - t1)
                med_b, med_d = np.median(t_bare), np.median(t_drv)
                p99_b, p99_d = percentile(t_bare, 99), percentile(t_drv, 99)
                print(
                    "round trip of one sample (write 4, read 5 + 4 registers and 1 coil), "
                    f"{args.samples} samples:"
                )
                print(f"  bare pymodbus  median {1e3 * med_b:7.3f} ms   p99 {1e3 * p99_b:7.3f} ms")
                print(
                    f"  rig driver     median {1e3 * med_d:7.3f} ms   p99 {1e3 * p99_d:7.3f} ms"
                    f"   ratio {med_d / med_b:.2f} (target {TARGET_MEDIAN}) / "
                    f"{p99_d / p99_b:.2f} (target {TARGET_P99})"
                )
                ok &= bool(med_d / med_b <= TARGET_MEDIAN and p99_d / p99_b <= TARGET_P99)

                # pacing at T_s on absolute deadlines, both at once
                late_drv: list[float] = []
                late_bare: list[float] = []

                def run_driver() -> None:
                    plant.reset()
                    for k in range(1, args.samples + 1):
                        s = plant.step_timed(np.zeros(5))
                        late_drv.append(s.time - k * args.ts)

                def run_bare() -> None:
                    clock = MonotonicClock()
                    t0 = clock.now()
                    for k in range(1, args.samples + 1):
                        bare.write_registers(0, words, device_id=1)
                        deadline = t0 + k * args.ts
                        while (left := deadline - time.monotonic()) > 0:
                            time.sleep(left)
                        late_bare.append(time.monotonic() - deadline)
                        bare.read_input_registers(0, count=5, device_id=1)
                        bare.read_holding_registers(0, count=4, device_id=1)
                        bare.read_coils(0, count=1, device_id=1)

                print(
                    f"pacing at T_s = {1e3 * args.ts:g} ms over {args.samples} samples "
                    f"({args.samples * args.ts:.0f} s), driver and bare loop at once ..."
                )
                threads = [threading.Thread(target=run_driver), threading.Thread(target=run_bare)]
                for t in threads:
                    t.start()
                for t in threads:
                    t.join(timeout=args.samples * args.ts * 3 + 60)
                if any(t.is_alive() for t in threads) or len(late_drv) < args.samples:
                    print("  the pacing runs did not finish")
                    return 1
                lb99, ld99 = percentile(late_bare, 99), percentile(late_drv, 99)
                print(
                    f"  bare loop      lateness median {1e3 * np.median(late_bare):6.3f} ms"
                    f"   p99 {1e3 * lb99:6.3f} ms"
                )
                print(
                    f"  rig driver     lateness median {1e3 * np.median(late_drv):6.3f} ms"
                    f"   p99 {1e3 * ld99:6.3f} ms   (target p99 < "
                    f"{1e3 * TARGET_LATE_FRACTION * args.ts:g} ms and within "
                    f"{1e3 * TARGET_LATE_MARGIN:g} ms of the bare loop)"
                )
                ok &= bool(
                    ld99 < TARGET_LATE_FRACTION * args.ts and ld99 <= lb99 + TARGET_LATE_MARGIN
                )
            finally:
                plant.stop()
                bare.close()
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=30)
    print("all targets met" if ok else "TARGET MISSED")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
