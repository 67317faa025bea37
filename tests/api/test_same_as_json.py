"""For every command of the command line, the API call gives the same dict as ``--json``.

Each command is run in this process through :func:`workbench.cli.main` (the parser, the
checks and the printing of the program) and the same work through the call of
:mod:`workbench.api`, at small sizes; the two JSON documents must be equal, but for wall
times (keys naming seconds) and the folders each wrote into (compared by name). A command
that is not a call of the API fails :func:`test_every_command_is_covered`.
"""

from __future__ import annotations

import io
import json
import math
import re
from pathlib import Path
from typing import Any

import pytest

import workbench as wb
from workbench.cli import build_parser, main
from workbench.cli._parser import commands
from workbench.model.rod import models_dir

#: Commands that print no JSON document of a result (none: the servers' calls return a
#: running session whose document is what the command prints first).
SERVERS: set[str] = set()
#: Covered by another command's call (the short name of ``design --inputs 1,2,3,4``,
#: ``simulate --inputs 1,2,3,4`` and their figures).
ALIASES = {"mimo design": "design", "mimo simulate": "simulate"}

#: command -> the test that compares its --json with its call
SHIPPED = models_dir() / "rig_modbus.toml"

COMPARED = {
    "model": "test_model",
    "loop": "test_loop",
    "design": "test_design_on_the_grid",
    "simulate": "test_simulate",
    "run": "test_run_on_a_simulated_plant",
    "salvage": "test_load_run_and_salvage",
    "mimo model": "test_mimo_model",
    "rig drivers": "test_rig_drivers",
    "rig check": "test_rig_check_against_an_emulator",
    "rig emulate": "test_rig_emulate_serves_what_the_command_says",
    "monitor": "test_monitor_serves_what_the_command_says",
    "sweep": "test_sweep",
    "fmu export": "test_fmu_export_and_validate",
    "fmu validate": "test_fmu_export_and_validate",
    "reproduce": "test_reproduce",
}


def _plain(doc: Any, tmp: Path) -> Any:
    """JSON types, wall times left out, this test's folders by their last names."""
    if isinstance(doc, dict):
        return {
            k: _plain(v, tmp)
            for k, v in doc.items()
            if "seconds" not in k and k not in ("round_trip_s", "built", "date", "elapsed")
        }
    if isinstance(doc, list):
        return [_plain(v, tmp) for v in doc]
    if isinstance(doc, str) and doc.startswith(str(tmp)):
        return "<tmp>/" + Path(doc).name
    if isinstance(doc, float) and math.isnan(doc):
        return "nan"
    return doc


def _cli(capsys: pytest.CaptureFixture[str], argv: list[str], code: int = 0) -> Any:
    capsys.readouterr()
    assert main([*argv, "--json", "--quiet"]) == code, capsys.readouterr().err
    return json.loads(capsys.readouterr().out)


def _same(capsys, argv: list[str], result: Any, tmp: Path, code: int = 0) -> None:
    cli = _plain(_cli(capsys, argv, code), tmp)
    api = _plain(json.loads(json.dumps(result.to_dict())), tmp)
    assert api == cli


def test_model(capsys, tmp_path: Path) -> None:
    argv = ["model", "--order", "2", "--freq", "0.01,0.1", "--param", "length=0.3"]
    result = wb.model(order=2, freq=[0.01, 0.1], params={"length": 0.3})
    _same(capsys, argv, result, tmp_path)
    assert result.design_model.model.order == 2


def test_loop(capsys, tmp_path: Path) -> None:
    _same(capsys, ["loop", "--rs", "2e-3"], wb.loop(rs=2e-3), tmp_path)


def test_design_on_the_grid(capsys, tmp_path: Path) -> None:
    argv = ["design", "--grid", "200", "--method", "hinf-bounded"]
    result = wb.design(grid=200, method="hinf-bounded")
    _same(capsys, argv, result, tmp_path)
    assert result.success and result["method"] == "hinf-bounded"


def test_design_certified_with_an_export(capsys, tmp_path: Path) -> None:
    cli_file, api_file = tmp_path / "cli.json", tmp_path / "api.json"
    argv = ["design", "--grid", "100", "--frequencies", "400", "--export", str(cli_file)]
    result = wb.design(grid=100, frequencies=400, export=api_file)
    _same(capsys, argv, result, tmp_path)
    cli_export, api_export = (json.loads(f.read_text()) for f in (cli_file, api_file))
    assert cli_export["L_taps"] == api_export["L_taps"]
    assert cli_export["Pwy_A"] == api_export["Pwy_A"]


def test_simulate(capsys, tmp_path: Path) -> None:
    options = {"plant": "design", "trials": 2, "grid": 100}
    argv = ["simulate", "--plant", "design", "--trials", "2", "--grid", "100"]
    result = wb.simulate(**options, out=tmp_path / "api" / "out")
    _same(capsys, [*argv, "--out", str(tmp_path / "cli" / "out")], result, tmp_path)
    assert result.run_dir == tmp_path / "api" / "out" and result.load()["trials"] == [1, 2]


def test_run_on_a_simulated_plant(capsys, tmp_path: Path) -> None:
    argv = ["run", "--plant", "design", "--trials", "1", "--grid", "100", "--cooldown", "none"]
    result = wb.run(
        plant="design", trials=1, grid=100, cooldown="none", out=tmp_path / "api" / "out"
    )
    _same(capsys, [*argv, "--out", str(tmp_path / "cli" / "out")], result, tmp_path)


def test_load_run_and_salvage(capsys, tmp_path: Path) -> None:
    made = wb.simulate(plant="design", trials=2, grid=100, out=tmp_path / "run")
    stored = wb.load_run(made.run_dir)
    assert stored["trials"] == [1, 2] and stored["state"] == "complete"
    assert stored["metrics"]["2"]["rms"] == made["rms"][1]
    ds = stored.to_xarray()
    assert list(ds["trial"].values) == [1, 2] and ds["time"].attrs["units"] == "s"
    argv = ["salvage", str(made.run_dir), "--out", str(tmp_path / "cli" / "out")]
    result = wb.salvage(made.run_dir, tmp_path / "api" / "out")
    _same(capsys, argv, result, tmp_path)


def test_mimo_model(capsys, tmp_path: Path) -> None:
    _same(capsys, ["mimo", "model", "--order", "1"], wb.mimo_model(order=1),
          tmp_path)  # fmt: skip


def test_rig_drivers(capsys, tmp_path: Path) -> None:
    _same(capsys, ["rig", "drivers"], wb.rig.drivers(), tmp_path)


@pytest.fixture
def emulator() -> Any:
    """The shipped register map served on 127.0.0.1, a free port; stopped at teardown."""
    from workbench.plants.drivers import read_config
    from workbench.rig.emulator import Emulator
    from workbench.rig.modbus.config import parse

    em = Emulator(parse(*read_config(SHIPPED)), host="127.0.0.1", port=0, plant="midr:3")
    em.start(timeout=30.0)
    try:
        yield em
    finally:
        em.stop(timeout=10.0)


def test_rig_check_against_an_emulator(capsys, tmp_path: Path, emulator) -> None:
    where = ["--rig", str(SHIPPED), "--host", "127.0.0.1", "--port", str(emulator.port)]
    result = wb.rig.check(rig=SHIPPED, host="127.0.0.1", port=emulator.port, repeats=2)
    _same(capsys, ["rig", "check", *where, "--repeats", "2"], result, tmp_path)
    assert result["heated"] is False


def test_rig_emulate_serves_what_the_command_says() -> None:
    """The session's document is the command's ``listening`` and ``serving`` events."""
    import json
    import subprocess
    import sys

    argv = ["rig", "emulate", "--rig", str(SHIPPED), "--port", "0", "--time-scale", "20"]
    argv += ["--fault", "nan:theta_mid_2@5", "--duration", "1", "--json"]
    proc = subprocess.run([sys.executable, "-m", "workbench.cli", *argv], capture_output=True,
                          text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    events = {e.pop("event"): e for e in map(json.loads, proc.stdout.splitlines())}
    with wb.rig.emulate(rig=SHIPPED, port=0, time_scale=20, fault=["nan:theta_mid_2@5"]) as s:
        doc = s.to_dict()
        assert doc["host"] == "127.0.0.1" and doc["port"] > 0
        result = wb.rig.check(rig=SHIPPED, host="127.0.0.1", port=doc["port"], repeats=2)
        assert result["heated"] is False  # a client is served on the port the session says
    stopped = s.stop()  # idempotent: the counts of the session that was stopped
    command = {**events["listening"], **events["serving"]}
    assert {k: v for k, v in doc.items() if k != "port"} == {
        k: v for k, v in command.items() if k != "port"
    }
    assert set(stopped) == set(events["stopped"]) and stopped["plant_time_s"] > 0
    with pytest.raises(ValueError, match="time_scale"):
        wb.rig.emulate(rig=SHIPPED, port=0, time_scale=0)


def test_monitor_serves_what_the_command_says(tmp_path: Path) -> None:
    """The session's document is the command's ``--json`` line; the page it names is served."""
    import signal
    import subprocess
    import sys

    import httpx

    run = wb.simulate(plant="design", trials=1, grid=100, out=tmp_path / "runs" / "r1")
    argv = [sys.executable, "-m", "workbench.cli", "monitor", str(run.run_dir), "--port", "0"]
    proc = subprocess.Popen([*argv, "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)  # fmt: skip
    try:
        line = proc.stdout.readline()  # printed once bound; the process then serves
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=60)
    command = json.loads(line)
    with wb.monitor(run.run_dir, port=0) as session:
        doc = session.to_dict()
        assert doc["url"].startswith("http://127.0.0.1:")
        page = httpx.get(doc["pages"]["r1"], timeout=30)
        assert page.status_code == 200 and page.text.startswith("<!doctype html>")
    with pytest.raises(httpx.HTTPError):  # stopped: nothing listens there any more
        httpx.get(doc["url"], timeout=5)

    def without_port(d: dict) -> dict:
        return json.loads(re.sub(r"127\.0\.0\.1:\d+", "127.0.0.1:PORT", json.dumps(d)))

    assert without_port(doc) == without_port(command)


SPEC = """
[study]
name = "api_json"
compute = ["model"]

[grid]
order = [1, 2]
"""


def test_sweep(capsys, tmp_path: Path) -> None:
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    argv = ["sweep", str(spec), "--out", str(tmp_path / "cli" / "out")]
    result = wb.sweep(spec, out=tmp_path / "api" / "out", progress=io.StringIO())
    _same(capsys, argv, result, tmp_path)
    assert list(result.to_xarray()["order"].values) == [1, 2]


@pytest.mark.slow
def test_fmu_export_and_validate(capsys, tmp_path: Path) -> None:
    argv = ["fmu", "export", "--order", "1", "--kind", "cs", "--out", str(tmp_path / "c" / "r.fmu")]
    (tmp_path / "a").mkdir()
    (tmp_path / "c").mkdir()
    made = wb.fmu.export(tmp_path / "a" / "r.fmu", order=1, kind="cs")
    _same(capsys, argv, made, tmp_path)
    result = wb.fmu.validate(made["path"])
    _same(capsys, ["fmu", "validate", made["path"]], result, tmp_path)
    assert result.passed


@pytest.mark.slow
def test_reproduce(capsys, tmp_path: Path) -> None:
    argv = ["reproduce", "--plant", "design", "--out", str(tmp_path / "cli" / "out")]
    result = wb.reproduce(plant="design", out=tmp_path / "api" / "out", progress=lambda line: None)
    cli = _plain(_cli(capsys, argv), tmp_path)
    api = _plain(json.loads(json.dumps(result.to_dict())), tmp_path)
    for doc in (cli, api):  # the header names the command line or the Python call
        doc["header"].pop("command", None)
        doc["header"].pop("started", None)
    assert api == cli
    assert result.plot("fig8").path.is_file()


def test_bad_arguments_raise_value_errors_with_the_command_lines_words(capsys) -> None:
    with pytest.raises(ValueError, match=r"^taps must be an integer from 1"):
        wb.design(taps=0)
    assert main(["design", "--taps", "0"]) == 2
    assert "--taps must be an integer from 1" in capsys.readouterr().err
    with pytest.raises(ValueError, match=r"^order must be an integer from 1 to"):
        wb.model(order=0)
    with pytest.raises(ValueError, match=r"^option must be one of method, g"):
        wb.design(methd="proposed")
    with pytest.raises(ValueError, match=r"^plant must be design, midr:M .* \(a rig runs trial"):
        wb.simulate(plant="rig:modbus")
    assert main(["simulate", "--plant", "rig:modbus"]) == 2
    assert "--plant must be design, midr:M" in capsys.readouterr().err


def test_every_command_is_compared() -> None:
    names = {" ".join(path) for path, _ in commands(build_parser())}
    assert names == set(COMPARED) | SERVERS | set(ALIASES)
    assert all(callable(globals()[test]) for test in COMPARED.values())


def test_results_draw_the_reports_figures_and_show_as_tables(tmp_path: Path) -> None:
    loop = wb.loop()
    picture = loop.plot(tmp_path / "fig3.png")
    assert picture.path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and picture._repr_png_()
    table = loop._repr_html_()
    assert table.startswith("<table>") and "spectral_radius" in table and "LoopResult" in table
    assert wb.model(order=2).plot(tmp_path / "pz.png").path.stat().st_size > 1000
    assert wb.design(grid=100).plot(tmp_path / "fig6.png").path.stat().st_size > 1000
    run = wb.simulate(plant="design", trials=2, grid=100, out=tmp_path / "run")
    assert run.plot(tmp_path / "fig8.png").path.stat().st_size > 1000
    ds = run.to_xarray()
    assert ds["y"].dims == ("trial", "time") and ds["rms"].values.tolist() == run["rms"]
    assert ds["time"].values[1] - ds["time"].values[0] == 1.0  # the sample time, s
