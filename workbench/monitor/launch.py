"""``workbench run --monitor``: the monitor for the run being started, in its own process.

:func:`start_for_run` starts ``workbench monitor RUN_DIR --root PARENT --port 0
--linger S`` as a child process (the same interpreter, so the same workbench)
and returns at once: a thread reads the URL the monitor prints and writes it
on the run's console. The run never waits for the monitor and is not slowed
by it (another process; it only reads the run folder). The monitor stops by
itself ``S`` seconds (:data:`~workbench.defaults.MONITOR_LINGER`) after the run
stopped running, however it ended, or with the run on Ctrl-C (the terminal
sends it to both).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import threading
from collections.abc import Callable
from pathlib import Path

from .. import defaults

__all__ = ["start_for_run", "MonitorProcess"]

_URL = re.compile(r"(http://\S+)")


class MonitorProcess:
    """The monitor's process and, once it printed it, the run page's URL.

    Attributes
    ----------
    process : subprocess.Popen
        The monitor's process.
    url : str or None
        The run page's URL (None until printed, or if the monitor did not start).
    """

    def __init__(self, process: subprocess.Popen[str]) -> None:
        self.process = process
        self.url: str | None = None
        self.ready = threading.Event()

    def wait_url(self, timeout: float) -> str | None:
        """The URL, waiting at most ``timeout`` s for it."""
        self.ready.wait(timeout)
        return self.url

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the monitor (SIGTERM, then SIGKILL after ``timeout`` s)."""
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout)


def start_for_run(
    run_dir: str | os.PathLike[str],
    *,
    host: str = defaults.MONITOR_HOST,
    linger: float = defaults.MONITOR_LINGER,
    say: Callable[[str], object] | None = None,
) -> MonitorProcess:
    """Start the monitor of ``run_dir`` in its own process; the URL goes to ``say``.

    Parameters
    ----------
    run_dir : path-like
        The run folder (it exists: the run has taken it).
    host : str
        Address the monitor binds to.
    linger : float
        Seconds it stays up after the run stopped running.
    say : callable, optional
        Takes the line with the URL (default: written to stderr).

    Returns
    -------
    MonitorProcess
        The process, and the URL once the monitor printed it.
    """
    folder = Path(os.path.realpath(run_dir))
    cmd = [sys.executable, "-m", "workbench.cli", "monitor", str(folder)]
    cmd += ["--root", str(folder.parent), "--host", host, "--port", "0", "--linger", f"{linger:g}"]
    proc = subprocess.Popen(
        cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, text=True, close_fds=True
    )
    handle = MonitorProcess(proc)
    write = say if say is not None else _stderr

    def read() -> None:
        assert proc.stdout is not None
        try:
            for line in proc.stdout:
                m = _URL.search(line)
                if m and line.lstrip().startswith(f"{folder.name}:"):
                    handle.url = m[1]
                    write(f"workbench run: watch it at {handle.url} (monitor PID {proc.pid})")
                    break
        except (OSError, ValueError):
            pass
        finally:
            handle.ready.set()
            try:
                proc.stdout.close()  # the monitor prints nothing more
            except OSError:
                pass

    threading.Thread(target=read, name="monitor-url", daemon=True).start()
    return handle


def _stderr(line: str) -> None:
    try:
        sys.stderr.write(line + "\n")
        sys.stderr.flush()
    except (OSError, ValueError):
        pass
