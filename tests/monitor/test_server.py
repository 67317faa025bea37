"""The monitor as a process: loopback by default, read-only, nothing outside its root.

Requests go out as raw bytes (``http.client``), so that no client tidies a
``..`` or an encoding away before the server sees it.
"""

from __future__ import annotations

import hashlib
import http.client
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
from pathlib import Path

import httpx
import numpy as np
import pytest
from httpx_sse import connect_sse

from workbench.core import defaults
from workbench.monitor.app import is_loopback
from workbench.runfolder import RunStore, load_run


def _raw(port: int, method: str, path: str, host: str | None = None) -> tuple[int, bytes]:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
    try:
        conn.putrequest(method, path, skip_host=True, skip_accept_encoding=True)
        conn.putheader("Host", host or f"127.0.0.1:{port}")
        conn.endheaders()
        r = conn.getresponse()
        return r.status, r.read()
    finally:
        conn.close()


def _tree(folder: Path) -> dict[str, tuple[int, int, str]]:
    """Every file under ``folder``: size, modification time, SHA-256."""
    out = {}
    for p in sorted(folder.rglob("*")):
        if p.is_file() and not p.is_symlink():
            st = p.stat()
            out[str(p.relative_to(folder))] = (
                st.st_size, st.st_mtime_ns, hashlib.sha256(p.read_bytes()).hexdigest()
            )  # fmt: skip
    return out


@pytest.fixture
def world(tmp_path, kit):
    """A root with a complete run, a link to it, a run outside the root and a link to that."""
    root = tmp_path / "root"
    s = RunStore(root / "alpha" / "run-1")
    s.write_config(kit.CONFIG)
    for k in (1, 2):
        samples = kit.trial_samples(k)
        s.write_trial(k, samples, kit.metrics_of(samples), kit.DESCRIPTIONS)
    s.close("complete")
    outside = tmp_path / "secret"
    shutil.copytree(root / "alpha" / "run-1", outside / "run-x")
    os.symlink(outside / "run-x", root / "escape")
    os.symlink(outside, root / "escape-dir")
    os.symlink(root / "alpha" / "run-1", root / "inside")
    return root, outside


REFUSED = [
    "/api/run/../../secret/run-x",
    "/api/run/alpha/../../secret/run-x",
    "/api/run/%2e%2e/secret/run-x",
    "/api/run/%2E%2E%2Fsecret%2Frun-x",
    "/api/run/%252e%252e/secret/run-x",
    "/api/run/alpha/run-1/..%2f..%2f..%2fsecret%2frun-x",
    "/api/run//etc",
    "/api/run/%2Fetc",
    "/api/run/alpha%5c..%5c..%5csecret",
    "/api/run/escape",
    "/api/run/escape-dir/run-x",
    "/run/escape",
    "/api/events/run/escape",
    "/api/study/escape-dir",
    "/api/figure/escape-dir?n=0",
    "/api/run/alpha/./run-1",
    "/api/run/alpha/run-1/%00",
]


def test_paths_outside_the_root_are_refused_and_nothing_is_ever_written(world, monitors):
    root, outside = world
    before, before_out = _tree(root), _tree(outside)
    m = monitors("--root", str(root))
    assert m.url == f"http://127.0.0.1:{m.port}/"
    status, body = _raw(m.port, "GET", "/api/run/alpha/run-1")
    assert status == 200
    doc = json.loads(body)
    stored = load_run(root / "alpha" / "run-1")
    assert [r["values"]["rms"] for r in doc["table"]["rows"]] == [
        stored.metrics[k]["rms"] for k in stored.trial_numbers
    ]
    assert _raw(m.port, "GET", "/api/run/inside")[0] == 200  # a link that stays inside
    for path in REFUSED:
        status, body = _raw(m.port, "GET", path)
        assert status in (403, 404), (path, status)
        assert b"rig:test" not in body and b"data:" not in body, path  # no run data
    for path in [p for p in REFUSED if "escape" in p or "%" in p]:
        assert _raw(m.port, "GET", path)[0] == 403, path  # the router passed it: refused
    # no endpoint writes or deletes: every other method refused, on every route
    routes = ["/", "/api/index", "/api/run/alpha/run-1", "/run/alpha/run-1", "/api/events/index",
              "/api/study/alpha", "/static/monitor.js", "/api/figure/alpha/run-1?n=0"]  # fmt: skip
    for path in routes:
        for method in ("POST", "PUT", "DELETE", "PATCH", "OPTIONS"):
            assert _raw(m.port, method, path)[0] == 405, (method, path)
    for path in (
        "/",
        "/api/index",
        "/run/alpha/run-1",
        "/static/monitor.js",
        "/static/plotly.min.js",
    ):
        assert _raw(m.port, "GET", path)[0] == 200, path
    assert _raw(m.port, "GET", "/static/../app.py")[0] == 404
    # a page on another site whose name resolves to 127.0.0.1 (DNS rebinding)
    assert _raw(m.port, "GET", "/api/index", host="evil.example:80")[0] == 403
    assert _tree(root) == before and _tree(outside) == before_out


def test_a_folder_whose_files_are_links_out_of_the_root_is_not_read(world, monitors):
    root, outside = world
    secret = outside / "run-y"
    shutil.copytree(outside / "run-x", secret)
    config = json.loads((secret / "config.json").read_text())
    (secret / "config.json").write_text(json.dumps({**config, "plant": "rig:SECRET"}))
    planted = root / "filelinks"
    planted.mkdir()
    for name in sorted(p.name for p in secret.iterdir()):  # the folder is real, its files links
        os.symlink(secret / name, planted / name)
    before_out = _tree(outside)
    m = monitors("--root", str(root))
    status, body = _raw(m.port, "GET", "/api/run/filelinks")
    assert b"SECRET" not in body and b"data:" not in body
    if status == 200:
        panels = json.loads(body)["panels"]
        assert panels["state"] == "refused" and "symbolic link" in panels["error"]
    status, body = _raw(m.port, "GET", "/api/index")
    assert status == 200 and b"SECRET" not in body
    lines = {line["path"]: line for line in json.loads(body)["folders"]}
    assert lines["filelinks"]["state"] == "refused"
    assert "symbolic link" in lines["filelinks"]["message"]
    assert lines["alpha/run-1"]["state"] == "complete"  # its neighbours read as before
    assert _tree(outside) == before_out


def _listening(port: int) -> list[str]:
    """Local addresses of listening TCP sockets on ``port`` (from /proc/net/tcp and tcp6)."""
    found = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            local, state = line.split()[1], line.split()[3]
            addr, p = local.split(":")
            if int(p, 16) == port and state == "0A":  # LISTEN
                found.append(addr)
    return found


def _outward_address() -> str | None:
    """An address of this machine that is not loopback, if it has one."""
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.connect(("192.0.2.1", 9))  # TEST-NET-1: no packet is sent for a UDP connect
            addr = s.getsockname()[0]
    except OSError:
        return None
    return None if is_loopback(addr) else addr


def test_the_default_bind_is_loopback_only_and_ctrl_c_stops_it(world, monitors):
    root, _ = world
    m = monitors("--root", str(root))
    assert _listening(m.port) == ["0100007F"]  # 127.0.0.1, nothing else
    # a viewer yields the CPU to the runs it watches: its niceness is this one's + MONITOR_NICE
    fields = Path(f"/proc/{m.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
    assert int(fields[16]) == min(19, os.nice(0) + defaults.MONITOR_NICE)
    outward = _outward_address()
    if outward is not None:
        with pytest.raises(OSError), socket.create_connection((outward, m.port), timeout=5):
            pass
    m.proc.send_signal(signal.SIGINT)
    assert m.proc.wait(20) == 0
    err = m.proc.stderr.read()
    assert "stopped" in err and "warning" not in err


def test_a_host_other_than_loopback_is_warned_about(world, monkeypatch):
    """The warning, without binding anywhere but 127.0.0.1: the check is made to say no."""
    import asyncio
    import io
    import threading

    from workbench.monitor import app, server

    root, _ = world
    monkeypatch.setattr(server, "is_loopback", lambda host: False)
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.5")
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    out, err = io.StringIO(), io.StringIO()
    settings = app.MonitorSettings(root=root, port=0)

    def interrupt_when_up() -> None:
        for _ in range(300):
            if "http://" in out.getvalue():
                break
            threading.Event().wait(0.05)
        os.kill(os.getpid(), signal.SIGINT)

    threading.Thread(target=interrupt_when_up, daemon=True).start()
    asyncio.run(server._serve(settings, out, err))
    assert "anyone who can reach it can read every run" in err.getvalue()


def test_bad_options_are_one_line_and_exit_2(world, tmp_path):
    root, outside = world
    cases = [
        (["--port", "70000", "--root", str(root)], "--port"),
        (["--root", str(tmp_path / "missing")], "--root"),
        ([str(outside / "run-x"), "--root", str(root)], "--run-dir"),
        ([str(root / "alpha"), "--root", str(root)], "--run-dir"),  # not a run folder
        (["--nice", "20", "--root", str(root)], "--nice"),
        (["--nice", "-1", "--root", str(root)], "--nice"),
    ]
    for argv, flag in cases:
        r = subprocess.run(
            [sys.executable, "-m", "workbench.cli", "monitor", *argv],
            capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL,
        )  # fmt: skip
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2 and len(lines) == 1 and flag in lines[0], (argv, r.stderr)


def _live_trace(snapshot: dict) -> list[float]:
    """The samples of the streamed trial's output trace in a snapshot."""
    for t in snapshot["figures"]["output"]["data"]:
        if t["meta"]["extend"] and t["meta"]["series"] == "y_measured":
            return list(t["y"])
    return []


def test_live_events_carry_every_sample_once_in_order(store, kit, monitors):
    """A run streams samples through RunStore; a client that follows the page's rules (the
    snapshot on ``reload``, then the ``samples`` after it by their start) gets every one."""
    m = monitors(str(store.path), "--root", str(store.path.parent))
    assert m.lines[1].strip().startswith("run-1: ") and m.lines[1].endswith("/run/run-1")
    samples = kit.trial_samples(1)
    got: list[float] = []
    reloads = 0
    with httpx.Client(timeout=30.0) as client:
        with connect_sse(client, "GET", m.url + "api/events/run/run-1") as source:
            events = source.iter_sse()
            assert next(events).event == "hello"
            store.begin_trial(1, kit.DESCRIPTIONS)
            for lo in range(0, 40, 8):
                store.append_samples(1, {n: v[lo : lo + 8] for n, v in samples.items()})
                while len(got) < lo + 8:
                    ev = next(events)
                    if ev.event == "reload":  # a new streamed trial: its samples so far
                        reloads += 1
                        snap = client.get(m.url + "api/run/run-1").json()
                        got = _live_trace(snap)
                        assert len(got) == snap["cursor"]["n"]
                    elif ev.event == "samples":
                        doc = json.loads(ev.data)
                        new = doc["series"]["y_measured"]
                        assert doc["trial"] == 1 and doc["start"] <= len(got)  # no gap
                        got += new[len(got) - doc["start"] :]
            assert np.array_equal(got, samples["y_measured"])
            assert reloads >= 1  # when the trial began (its file appeared)
            store.end_trial(1, kit.metrics_of(samples))
            for ev in events:  # the trial completes: the page is told to reload
                if ev.event == "reload":
                    break
    snap = m.get("/api/run/run-1").json()
    assert snap["table"]["rows"][0]["values"]["rms"] == kit.metrics_of(samples)["rms"]
    assert snap["panels"]["state"] == "running" and snap["cursor"]["trial"] is None
