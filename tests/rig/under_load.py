"""Run rig tests with the machine loaded: CPU hogs in the background (issues 17 and 20).

``python tests/rig/under_load.py [--hogs N] [--timeout S] [TEST ...]`` starts N
busy processes (default three per core), runs ``pytest TEST ...`` (default
``tests/rig/test_run_faults.py tests/rig/test_keepalive.py``) in a child
process with the interpreter running this script, prints its summary and the
load average, stops every hog (also on Ctrl-C or a failure) and exits with
pytest's exit code. Not a test itself (its name does not start with
``test_``): the suite must not load the machine it runs on.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_TESTS = ["tests/rig/test_run_faults.py", "tests/rig/test_keepalive.py"]


def _burn() -> None:  # pragma: no cover - runs in the hogs
    while True:
        pass


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--hogs", type=int, default=3 * (os.cpu_count() or 1))
    p.add_argument("--timeout", type=float, default=1800.0, help="of the pytest run, s")
    p.add_argument("tests", nargs="*", default=DEFAULT_TESTS)
    args = p.parse_args()
    hogs = [mp.Process(target=_burn, daemon=True) for _ in range(max(args.hogs, 0))]
    for h in hogs:
        h.start()
    start = time.monotonic()
    try:
        time.sleep(2.0)  # let the load build up
        cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *args.tests]
        print(f"{len(hogs)} CPU hogs on {os.cpu_count()} cores; load {os.getloadavg()}")
        print("$", " ".join(cmd), flush=True)
        proc = subprocess.run(cmd, cwd=ROOT, timeout=args.timeout)
        code = proc.returncode
    finally:
        for h in hogs:
            h.terminate()
        for h in hogs:
            h.join(timeout=10.0)
    print(
        f"pytest exit code {code} after {time.monotonic() - start:.0f} s "
        f"with {len(hogs)} hogs; load average now {os.getloadavg()}"
    )
    return code


if __name__ == "__main__":
    sys.exit(main())
