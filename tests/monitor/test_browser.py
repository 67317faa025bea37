"""The monitor in a real browser: headless Chromium (Debian's chromium and chromium-driver)
driven through Selenium.

1. A live rig run: ``workbench rig emulate`` (port 0) and ``workbench run --plant
   rig:modbus --time-scale 20 --monitor`` against it; the page's plotted samples
   grow while a trial runs, its RMS table equals trials.h5 after each trial, its
   state goes from running to complete; a screenshot is saved.
2. Finished runs and a study: a four-channel run (``workbench mimo simulate``) and
   a study folder (``workbench sweep``), each opened from the index.

Set ``WORKBENCH_SCREENSHOTS=DIR`` to keep the screenshots.
"""

from __future__ import annotations

import os
import queue
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import tomllib
from collections.abc import Iterator
from pathlib import Path

import pytest

from workbench.runfolder import load_run

pytestmark = pytest.mark.slow

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
DRIVER = shutil.which("chromedriver") or "/usr/bin/chromedriver"
SHIPPED = Path(__file__).resolve().parents[2] / "models" / "rig_modbus.toml"
#: Samples of the rig run's trials (12 s each at time-scale 20).
SAMPLES = 240
#: How long any one thing may take on a loaded 2-core machine, s.
PATIENCE = 240.0


@pytest.fixture
def browser() -> Iterator[object]:
    """Headless Chromium through chromedriver, with a fresh profile; quit at teardown."""
    if not (Path(CHROMIUM).exists() and Path(DRIVER).exists()):
        pytest.skip("needs Debian's chromium and chromium-driver (.ci/run installs them)")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    profile = tempfile.mkdtemp(prefix="workbench-chromium-")
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in (
        "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run",
        f"--user-data-dir={profile}", "--window-size=1400,2100",
    ):  # fmt: skip
        options.add_argument(flag)
    driver = webdriver.Chrome(service=Service(DRIVER), options=options)
    driver.set_page_load_timeout(PATIENCE)
    driver.set_script_timeout(60)
    try:
        yield driver
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


class Proc:
    """A child process whose output lines are collected by a thread."""

    def __init__(self, cmd: list[str], cwd: Path) -> None:
        self.p = subprocess.Popen(
            cmd, cwd=cwd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, text=True,
        )  # fmt: skip
        self.lines: list[str] = []
        self._q: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.p.stdout is not None
        for line in self.p.stdout:
            self.lines.append(line.rstrip("\n"))
        self.p.stdout.close()

    def wait_line(self, pattern: str, timeout: float) -> re.Match[str]:
        end = time.monotonic() + timeout
        rx = re.compile(pattern)
        while time.monotonic() < end:
            for line in list(self.lines):
                m = rx.search(line)
                if m:
                    return m
            if self.p.poll() is not None and not any(rx.search(x) for x in self.lines):
                raise AssertionError(f"exited {self.p.returncode}: {self.lines[-20:]}")
            time.sleep(0.1)
        raise AssertionError(f"no line {pattern!r} within {timeout:g} s: {self.lines[-20:]}")

    def stop(self) -> None:
        if self.p.poll() is None:
            self.p.terminate()
            try:
                self.p.wait(15)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait(15)


@pytest.fixture
def procs() -> Iterator[list[Proc]]:
    started: list[Proc] = []
    yield started
    for p in reversed(started):
        p.stop()


def _wb(*args: str) -> list[str]:
    return [sys.executable, "-m", "workbench.cli", *args]


def _wait(fn, timeout: float, what: str, every: float = 0.25):  # noqa: ANN001, ANN202
    end = time.monotonic() + timeout
    while True:
        value = fn()
        if value:
            return value
        if time.monotonic() > end:
            raise AssertionError(f"not within {timeout:g} s: {what}")
        time.sleep(every)


def _save(driver, path: Path) -> Path:  # noqa: ANN001
    driver.save_screenshot(str(path))
    keep = os.environ.get("WORKBENCH_SCREENSHOTS")
    if keep:
        Path(keep).mkdir(parents=True, exist_ok=True)
        shutil.copy(path, Path(keep) / path.name)
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
    return path


PAGE_STATE = """
const out = document.getElementById('fig-output');
const traces = (out && out.data) ? out.data : [];
const live = traces.filter(t => t.meta && t.meta.extend && !String(t.name).startsWith('reference'));
return {
  state: document.getElementById('run-state').textContent,
  trial: (typeof run === 'undefined') ? null : run.trial,
  plotted: live.map(t => t.y.length),
  names: traces.map(t => t.name),
  lengths: traces.map(t => t.y.length),
  dashes: traces.map(t => t.line.dash),
  colours: traces.map(t => t.line.color),
  rows: Array.from(document.querySelectorAll('#rms-table tbody tr')).map(tr => ({
    trial: Number(tr.dataset.trial),
    cells: Array.from(tr.querySelectorAll('td[data-name]')).map(td => [td.dataset.name,
      td.dataset.value, td.textContent]),
  })),
  heads: Array.from(document.querySelectorAll('#rms-table thead th')).map(th => th.textContent),
  axes: ['fig-output', 'fig-heat', 'fig-rms'].map(id => {
    const g = document.getElementById(id);
    return g && g.layout ? [g.layout.xaxis.title.text, g.layout.yaxis.title.text] : null;
  }),
};
"""


def _table_matches(page: dict, folder: Path) -> bool:
    """Whether the page's RMS table holds exactly the trials and numbers of trials.h5."""
    stored = load_run(folder)
    if [r["trial"] for r in page["rows"]] != stored.trial_numbers:
        return False
    for row in page["rows"]:
        numbers = stored.metrics[row["trial"]]
        for name, value, text in row["cells"]:
            if float(value) != numbers[name]:  # the number itself, to the last bit
                return False
            if abs(float(text) - numbers[name]) > 5e-5 * max(1.0, abs(numbers[name])):
                return False  # and what is shown, to its digits
    return True


def test_a_live_rig_run_in_the_browser(tmp_path, browser, procs):
    cfg = tomllib.loads(SHIPPED.read_text())
    emu = Proc(_wb("rig", "emulate", "--port", "0", "--time-scale", "20", "--plant", "midr:3"),
               tmp_path)  # fmt: skip
    procs.append(emu)
    port = int(emu.wait_line(r"listening on 127\.0\.0\.1:(\d+)", PATIENCE)[1])
    text = SHIPPED.read_text()
    assert cfg["connection"]["port"] == 5020
    rig = tmp_path / "rig.toml"  # the shipped map, pointed at the emulator's port
    rig.write_text(re.sub(r"(?m)^port = 5020", f"port = {port}", text))
    ref = tmp_path / "ref.csv"
    ref.write_text("\n".join(f"{0.5 * min(k, 30) / 30:.4f}" for k in range(SAMPLES)) + "\n")
    out = tmp_path / "runs" / "rig-run"
    run = Proc(
        _wb("run", "--plant", "rig:modbus", "--rig", str(rig), "--time-scale", "20",
            "--trials", "3", "--reference", str(ref), "--cooldown", "pause",
            "--cooldown-pause", "20", "--max-missed", "1000000", "--progress-interval", "60",
            "--out", str(out), "--monitor"),
        tmp_path,
    )  # fmt: skip
    procs.append(run)
    m = run.wait_line(r"watch it at (http://127\.0\.0\.1:\d+/run/rig-run) \(monitor PID (\d+)\)",
                      PATIENCE)  # fmt: skip
    url, monitor_pid = m[1], int(m[2])
    try:
        browser.get(url)
        _wait(lambda: browser.execute_script(PAGE_STATE)["state"] == "running", PATIENCE,
              "the page says running")  # fmt: skip
        growth: dict[int, list[int]] = {}
        checked: set[int] = set()
        end = time.monotonic() + 3 * PATIENCE
        page = browser.execute_script(PAGE_STATE)
        while page["state"] == "running" and time.monotonic() < end:
            if page["trial"] is not None and page["plotted"]:
                seen = growth.setdefault(page["trial"], [])
                if not seen or page["plotted"][0] != seen[-1]:
                    seen.append(page["plotted"][0])
            done = load_run(out).trial_numbers
            for k in done:
                if k not in checked:  # after each trial: the page's table is trials.h5's
                    _wait(lambda: _table_matches(browser.execute_script(PAGE_STATE), out),
                          PATIENCE, f"the RMS table after trial {k}")  # fmt: skip
                    checked.add(k)
            time.sleep(0.15)
            page = browser.execute_script(PAGE_STATE)
        page = _wait(lambda: (p := browser.execute_script(PAGE_STATE))["state"] == "complete" and p,
                     PATIENCE, "the page says complete")  # fmt: skip
        assert run.p.wait(PATIENCE) == 0, run.lines[-10:]
        _wait(lambda: _table_matches(browser.execute_script(PAGE_STATE), out), PATIENCE, "table")
        page = browser.execute_script(PAGE_STATE)
        assert {1, 2} <= checked  # trial 3 ends the run: the table after it is checked above
        # the plotted samples grew while a trial ran (and never shrank within one)
        assert all(v == sorted(set(v)) for v in growth.values()), growth
        assert any(len(v) >= 2 and v[0] < SAMPLES for v in growth.values()), growth
        # the finished page: the last trial whole, units on every axis, reference dashed
        assert page["plotted"] == [] and page["lengths"][:3] == [SAMPLES] * 3  # drawn, still
        assert page["names"][:3] == ["y_measured, trial 3", "reference", "y_measured, trial 2"]
        assert page["dashes"][:3] == ["solid", "dash", "dot"]
        assert all("(" in x and "(" in y for x, y in page["axes"]), page["axes"]
        assert page["heads"][:2] == ["trial", "rms (K)"]
        _save(browser, tmp_path / "monitor_run.png")
    finally:
        if run.p.poll() is None:
            run.stop()
        try:
            os.kill(monitor_pid, 15)  # the run's monitor would linger a minute by itself
        except ProcessLookupError:
            pass


SPEC = """
[study]
name = "tiny"
description = "MIDR(M), M = 1..4: states of the minimal model"
compute = ["model"]

[grid]
order = [1, 2, 3, 4]

[[figure]]
kind = "line"
x = "order"
value = "minimal_states"
title = "States of the minimal model"
"""


def test_a_finished_four_channel_run_and_a_study_in_the_browser(tmp_path, browser, procs):
    root = tmp_path / "runs"
    root.mkdir()
    (tmp_path / "tiny.toml").write_text(SPEC)
    mimo = Proc(
        _wb("mimo", "simulate", "--taps", "1", "--grid", "24", "--frequencies", "600",
            "--trials", "2", "--plant", "midr:3", "--out", str(root / "mimo")),
        tmp_path,
    )  # fmt: skip
    sweep = Proc(_wb("sweep", str(tmp_path / "tiny.toml"), "--out", str(root / "tiny")), tmp_path)
    procs += [mimo, sweep]
    assert mimo.p.wait(3 * PATIENCE) == 0, mimo.lines[-10:]
    assert sweep.p.wait(3 * PATIENCE) == 0, sweep.lines[-10:]
    monitor = Proc(_wb("monitor", "--root", str(root), "--port", "0"), tmp_path)
    procs.append(monitor)
    base = monitor.wait_line(r"(http://127\.0\.0\.1:\d+/)", PATIENCE)[1]
    # the index lists both, complete
    browser.get(base)
    index_rows = (
        "return Array.from(document.querySelectorAll('#index-table tbody tr')).map("
        "tr => [tr.dataset.path, tr.dataset.state, tr.children[1].textContent, "
        "tr.children[5].textContent, tr.children[6].textContent])"
    )
    rows = _wait(lambda: browser.execute_script(index_rows), PATIENCE, "the index")
    assert sorted(rows) == [
        ["mimo", "complete", "run", "4", "2 of 2"],
        ["tiny", "complete", "study", "-", "4 of 4 tasks"],
    ]
    # the four-channel run: every channel against its reference, told apart
    browser.get(base + "run/mimo")
    page = _wait(lambda: (p := browser.execute_script(PAGE_STATE))["rows"] and p, PATIENCE, "run")
    assert page["state"] == "complete" and _table_matches(page, root / "mimo")
    names = page["names"]
    for j in range(1, 5):
        i = names.index(f"y_measured_{j}, trial 2")
        assert names[i + 1] == f"reference_{j}" and page["dashes"][i + 1] == "dash"
        assert names[i + 2] == f"y_measured_{j}, trial 1" and page["dashes"][i + 2] == "dot"
        assert page["colours"][i] == page["colours"][i + 1] == page["colours"][i + 2]
    assert len({page["colours"][names.index(f"y_measured_{j}, trial 2")] for j in range(1, 5)}) == 4
    assert all("(" in x and "(" in y for x, y in page["axes"])
    _save(browser, tmp_path / "monitor_mimo.png")
    # the study: tasks done of all and its figure
    browser.get(base + "study/tiny")
    drawn = (
        "const i = document.getElementById('study-fig-0');"
        "return i && i.complete && i.naturalWidth > 100;"
    )
    _wait(lambda: browser.execute_script(drawn), PATIENCE, "the study's figure")
    text = browser.execute_script("return document.getElementById('tasks').textContent")
    assert text.startswith("4 of 4 tasks")
    assert browser.execute_script("return document.getElementById('study-state').textContent") == (
        "complete"
    )
    _save(browser, tmp_path / "monitor_study.png")
