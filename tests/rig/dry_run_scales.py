"""Which time scale the README's emulator dry run keeps on this machine (issue 18).

``python tests/rig/dry_run_scales.py [--scales 200,100,50,20] [--repeats 3]
[--trials 1] [--samples 1200] [--hogs N]`` runs, for each scale, ``workbench rig
emulate --port 0 --time-scale X`` (the shipped map over the pde rod, in its own
process), then ``workbench rig check`` against it (the round trip of one
sample's requests), then ``workbench run --plant rig:modbus --rig rig_modbus
--host 127.0.0.1 --port P --time-scale X`` with the README's settings (the
first ``--samples`` samples of the default reference; ``--trials`` trials, no
cool-down: the pacing is what is measured), and prints per run the round trip,
the exit code, the samples that missed their deadline and the stop's reason,
then per scale how many runs completed. ``--hogs N`` adds N CPU-bound processes
for the whole measurement. Every process is started and
stopped here; the run folders go to a temporary folder that is removed.
Not a test (its name does not start with ``test_``).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _burn() -> None:  # pragma: no cover - runs in the hogs
    while True:
        pass


def _emulator(scale: float) -> tuple[subprocess.Popen, int]:
    cmd = [sys.executable, "-m", "workbench.cli", "rig", "emulate", "--port", "0"]
    cmd += ["--time-scale", f"{scale:g}", "--json"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    end = time.monotonic() + 120.0
    while time.monotonic() < end:
        line = proc.stdout.readline()
        if not line:
            break
        doc = json.loads(line)
        if doc.get("event") == "listening":
            return proc, int(doc["port"])
    proc.kill()
    raise RuntimeError("the emulator did not listen within 120 s")


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=20)


def _round_trip(port: int) -> str:
    cmd = [sys.executable, "-m", "workbench.cli", "rig", "check", "--rig", "rig_modbus"]
    cmd += ["--host", "127.0.0.1", "--port", str(port), "--repeats", "50", "--json"]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    if proc.returncode != 0:
        return f"rig check failed: {proc.stderr.strip()[-200:]}"
    rtt = json.loads(proc.stdout)["round_trip_s"]
    return f"round trip median {1e3 * rtt['median']:.1f} ms, max {1e3 * rtt['max']:.1f} ms"


def _one(scale: float, trials: int, reference: Path, folder: Path) -> tuple[int, int, str]:
    em, port = _emulator(scale)
    try:
        print(f"x{scale:g}: {_round_trip(port)}", flush=True)
        out = folder / f"x{scale:g}-{time.monotonic_ns()}"
        cmd = [sys.executable, "-m", "workbench.cli", "run", "--plant", "rig:modbus"]
        cmd += ["--rig", "rig_modbus", "--host", "127.0.0.1", "--port", str(port)]
        cmd += ["--time-scale", f"{scale:g}", "--trials", str(trials), "--cooldown", "none"]
        cmd += ["--reference", str(reference), "--out", str(out), "--json"]
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=3600)
        late = 0
        for line in proc.stderr.splitlines():
            m = re.search(r"(\d+) late samples", line)
            late += int(m.group(1)) if m else 0
        errors = [ln for ln in proc.stderr.splitlines() if ": error: " in ln]
        reason = errors[-1].split(": error: ", 1)[1] if errors else ""
        return proc.returncode, late, reason
    finally:
        _stop(em)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scales", default="200,100,50,20")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--trials", type=int, default=1)
    p.add_argument("--samples", type=int, default=1200)
    p.add_argument("--hogs", type=int, default=0)
    args = p.parse_args()
    from workbench.signals.reference import default_reference

    scales = [float(s) for s in args.scales.split(",")]
    hogs = [mp.Process(target=_burn, daemon=True) for _ in range(max(args.hogs, 0))]
    for h in hogs:
        h.start()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            reference = Path(tmp) / "reference.csv"
            values = default_reference().values[: args.samples]
            reference.write_text("".join(f"{v:.17g}\n" for v in values))
            for scale in scales:
                ok = 0
                for i in range(args.repeats):
                    load = os.getloadavg()[0]
                    code, late, reason = _one(scale, args.trials, reference, Path(tmp))
                    ok += code == 0
                    print(
                        f"x{scale:g} run {i + 1}: exit {code}, {late} late samples, "
                        f"load {load:.1f}" + (f": {reason}" if reason else ""),
                        flush=True,
                    )
                print(f"x{scale:g}: {ok} of {args.repeats} runs complete", flush=True)
    finally:
        for h in hogs:
            h.terminate()
        for h in hogs:
            h.join(timeout=10)
    return 0


if __name__ == "__main__":
    sys.exit(main())
