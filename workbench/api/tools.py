"""The calls behind the tool commands: ``fmu export``/``validate``, ``rig drivers``/``check``,
``salvage`` and ``mimo model``.

``workbench.fmu`` and ``workbench.rig`` are the packages of the FMU export and the rig
drivers, so their calls are :func:`fmu_export`, :func:`fmu_validate`,
:func:`rig_check` and :func:`rig_drivers` (also as ``wb.api.fmu.export`` and so on).
"""

from __future__ import annotations

import inspect
import os
from pathlib import Path
from types import SimpleNamespace
from typing import Any

from ..core import defaults
from ..core.errors import OptionError
from .result import Result

__all__ = [
    "fmu_export",
    "fmu_validate",
    "rig_check",
    "rig_drivers",
    "rig_emulate",
    "EmulatorSession",
    "monitor",
    "monitor_settings",
    "MonitorSession",
    "salvage",
    "mimo_model",
    "mimo_orders",
    "fmu",
    "rig",
    "ToolResult",
]


class ToolResult(Result):
    """The outcome of a tool command; ``passed`` where the command's exit code says one.

    Attributes
    ----------
    passed : bool
        Whether the check passed (``fmu validate``; always True for the others).
    config, report, salvage, rows, run_dir : object
        The objects the call made, where it made them: the export recipe
        (``fmu_export``), the validation report (``fmu_validate``), the salvage
        (``salvage``) and its run folder, the rows of ``mimo_model``.
    """

    passed: bool = True
    config: Any
    report: Any
    salvage: Any
    rows: Any
    run_dir: Any


def fmu_export(
    out: str | os.PathLike[str],
    *,
    config: str | os.PathLike[str] | None = None,
    order: int | None = None,
    segments: int | None = None,
    kind: str | None = None,
    fmi: int | None = None,
) -> ToolResult:
    """Export the MIDR model of the rod as an FMU (FMI 2.0 or 3.0, ME or CS).

    Parameters
    ----------
    out : str or path-like
        The ``.fmu`` file to write (in a folder that exists).
    config : str or path-like, optional
        The export recipe (TOML; default ``fmu/export.toml`` of the checkout, if any).
    order : int, optional
        Bernstein order M of the exported model (1).
    segments : int, optional
        Number of segments of the rod.
    kind : str, optional
        ``me`` (model exchange) or ``cs`` (co-simulation with an exact zero-order hold).
    fmi : int, optional
        FMI version, 2 or 3.

    Returns
    -------
    ToolResult
        Its ``to_dict()`` is what ``workbench fmu export --json`` prints: the file, kind,
        FMI version, order, segments and model identifier.
    """
    from ..fmu.export import export_fmu
    from ..fmu.recipe import load_export_config
    from .paths import check_output_file

    check_output_file(os.fspath(out), (".fmu",), "out")
    made = load_export_config(config, order=order, segments=segments, kind=kind, fmi=fmi)
    path = export_fmu(made, out)
    doc = {
        "path": str(path),
        "kind": made.kind,
        "fmi_version": f"{made.fmi}.0",
        "order": made.order,
        "segments": made.segments,
        "model_identifier": made.model_identifier,
    }
    result = ToolResult(doc, config=made)
    result.command = "workbench fmu export"
    return result


def fmu_validate(
    path: str | os.PathLike[str],
    *,
    map: str | os.PathLike[str] | None = None,
    fmu_isolation: str = defaults.FMU_ISOLATION,
    order: int | None = None,
    kind: str = "auto",
) -> ToolResult:
    """Check an FMU with fmpy and against the internal model (a vendor's through its map).

    Parameters
    ----------
    path : str or path-like
        The FMU.
    map : str or path-like, optional
        Its map (TOML): names and units of a vendor's FMU, converted to SI.
    fmu_isolation : str
        ``auto``, ``process`` or ``in-process``: where the FMU runs.
    order : int, optional
        MIDR order of the internal model compared with (default: what the FMU records).
    kind : str
        Interface to run: ``auto``, ``cs`` or ``me``.

    Returns
    -------
    ToolResult
        Its ``to_dict()`` is what ``workbench fmu validate --json`` prints: the problems
        fmpy found, the largest error against the model (K) and its tolerance (K), the
        time per step (s); ``passed`` is the verdict.
    """
    from ..core.errors import check_int
    from ..fmu.validate import validate_fmu

    if order is not None:  # before the FMU is opened: the option's own refusal
        check_int("order", order, 1, defaults.MAX_ORDER)
    report = validate_fmu(path, map, order=order, kind=kind, isolation=fmu_isolation)
    result = ToolResult(report.as_dict(), report=report)
    result.command, result.passed = "workbench fmu validate", bool(report.passed)
    return result


def rig_drivers() -> ToolResult:
    """Every rig driver installed (entry-point group ``workbench.drivers``), each loaded
    to report its version.

    Returns
    -------
    ToolResult
        Its ``to_dict()`` is what ``workbench rig drivers --json`` prints.
    """
    from ..plants.drivers import installed_drivers

    rows = []
    for entry in installed_drivers():
        row: dict[str, object] = {
            "name": entry.name,
            "package": entry.package,
            "package_version": entry.package_version,
            "target": entry.target,
        }
        try:
            driver = entry.load()
            row["version"] = str(driver.version)
            row["ok"] = True
        except OptionError as exc:
            row["version"] = None
            row["ok"] = False
            row["error"] = exc.allowed
        rows.append(row)
    result = ToolResult({"drivers": rows})
    result.command = "workbench rig drivers"
    return result


class EmulatorSession(Result):
    """A running rig emulator (``workbench rig emulate``): stop it, or use it in ``with``.

    The document is what ``rig emulate --json`` prints as its ``listening`` and
    ``serving`` events, in one dict: ``host``, ``port``, ``config``, ``heaters``,
    ``watchdog_s`` (s), ``plant``, ``time_scale``, ``faults``, ``lock_step`` and
    ``substeps`` (the plant steps per sample in use).

    Attributes
    ----------
    emulator : workbench.rig.emulator.Emulator
        The emulator itself (its state, its registers).
    stopped : dict or None
        After ``stop()``: the ``stopped`` event's fields (``heater_commands``,
        ``watchdog_trips``, ``plant_time_s`` in s of plant time).
    """

    emulator: Any
    stopped: dict[str, Any] | None = None

    def stop(self) -> dict[str, Any]:
        """Stop serving (idempotent); the ``stopped`` event's fields."""
        if self.stopped is None:
            self.emulator.stop()
            st = self.emulator.state()
            self.stopped = {
                "heater_commands": st.commands,
                "watchdog_trips": st.watchdog_trips,
                "plant_time_s": st.time,
            }
        return self.stopped

    def __enter__(self) -> EmulatorSession:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def rig_emulate(
    *,
    rig: str | os.PathLike[str] | None = None,
    host: str = "127.0.0.1",
    port: int | None = None,
    plant: str = "pde",
    time_scale: float = 1.0,
    noise: float = defaults.NOISE_STD,
    seed: int = defaults.SEED,
    fault: list[str] | tuple[str, ...] = (),
    sample_time: float = defaults.SAMPLE_TIME,
    ambient: float = defaults.EMULATOR_AMBIENT,
    log: Any = None,
    lock_step: bool = False,
    substeps: int | None = None,
) -> EmulatorSession:
    """Serve a rig configuration's register map over Modbus TCP, on a simulated rod.

    Parameters
    ----------
    rig : str or path-like, optional
        The rig configuration (TOML; default the package's ``models/rig_modbus.toml``).
    host : str
        Address to bind to (127.0.0.1 by default).
    port : int, optional
        Port; the configuration's by default, 0 for any free one (the session's ``port``).
    plant : str
        The simulated rod behind the registers (``pde``, ``midr:M``, ``design``).
    time_scale : float
        Plant seconds per wall second (1 to 1e6).
    noise : float
        Measurement noise standard deviation, K.
    seed : int
        Seed of the noise.
    fault : sequence of str
        Faults to inject (``freeze:SENSOR@K``, ``nan:SENSOR@K``, ``overtemp@K`` and the
        others of ``rig emulate --fault``).
    sample_time : float
        The rig's T_s, s.
    ambient : float
        The lab's ambient temperature, degC.
    log : callable, optional
        Called with each line the emulator reports (default: none).
    lock_step : bool
        A rehearsal (``--lock-step``): the rod advances one sample per heater write
        instead of on the wall clock, so that a run compares exactly with its simulation
        on a loaded machine; the watchdog still counts wall seconds. Default False.
    substeps : int, optional
        Plant steps per sample, 1 to 1000 (``--substeps``; default: one in lock-step,
        else as many as the time scale allows, up to 20).

    Returns
    -------
    EmulatorSession
        Started and serving; ``to_dict()`` is the ``listening`` and ``serving`` events.
    """
    from ..core.errors import check_range
    from ..plants.drivers import read_config
    from ..rig.emulator import Emulator, parse_fault
    from ..rig.modbus.config import parse

    config = parse(*read_config(os.fspath(rig) if rig is not None else defaults.RIG_CONFIG))
    names = [config.ambient.name, *(s.name for s in config.sensors)]
    faults = [parse_fault(f, names) for f in fault]
    check_range("time_scale", time_scale, defaults.MIN_TIME_SCALE, 1e6)
    check_range("sample_time", sample_time, 1e-3, 3600.0, unit="s")
    emulator = Emulator(
        config, plant=plant, host=host, port=port, time_scale=time_scale, noise=noise,
        seed=seed, faults=faults, sample_time=sample_time, ambient=ambient,
        log=log or (lambda line: None), lock_step=lock_step, substeps=substeps,
    )  # fmt: skip
    bound = emulator.start()
    doc = {
        "host": host,
        "port": bound,
        "config": config.source,
        "heaters": config.segments,
        "watchdog_s": config.connection.watchdog,
        "plant": plant,
        "time_scale": time_scale,
        "faults": list(fault),
        "lock_step": emulator.lock_step,
        "substeps": emulator.substeps,
    }
    session = EmulatorSession(doc, emulator=emulator)
    session.command = "workbench rig emulate"
    return session


def monitor_settings(
    run_dirs: Any = (),
    root: str | os.PathLike[str] | None = None,
    host: str = defaults.MONITOR_HOST,
    port: int = defaults.MONITOR_PORT,
    linger: float | None = None,
) -> Any:  # a MonitorSettings
    """The monitor's settings as ``workbench monitor`` makes them (its packages checked)."""
    from ..core.errors import RunFailure

    try:
        import aiohttp  # noqa: F401
        import aiohttp_sse  # noqa: F401
        import plotly  # noqa: F401
    except ImportError as exc:
        raise RunFailure(
            f"the monitor needs its packages (missing {exc.name}): pip install 'workbench[monitor]'"
        ) from None
    from ..monitor import MonitorSettings

    dirs = [Path(d) for d in ([run_dirs] if isinstance(run_dirs, (str, os.PathLike)) else run_dirs)]
    if root is None:
        if dirs:
            parents = [os.path.realpath(d.parent) for d in dirs]
            try:
                root = Path(os.path.commonpath(parents))
            except ValueError:
                root = Path.cwd()
        else:
            runs = Path(defaults.RUNS_DIR)
            root = runs if runs.is_dir() else Path.cwd()
    return MonitorSettings(root=Path(root), runs=tuple(dirs), host=host, port=port, linger=linger)


class MonitorSession(Result):
    """The monitor served from a thread of this process: stop it, or use it in ``with``.

    The document is what ``workbench monitor --json`` prints: ``url``, ``root`` and
    ``pages`` (the page of each folder given).

    Attributes
    ----------
    server : workbench.monitor.server.Background
        The server.
    """

    server: Any

    def stop(self) -> None:
        """Stop serving (idempotent)."""
        self.server.stop()

    def __enter__(self) -> MonitorSession:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def monitor(
    run_dirs: Any = (),
    *,
    root: str | os.PathLike[str] | None = None,
    host: str = defaults.MONITOR_HOST,
    port: int = defaults.MONITOR_PORT,
) -> MonitorSession:
    """Serve the read-only live page of run and study folders, from a thread of this process.

    Parameters
    ----------
    run_dirs : path-like or sequence of path-like
        Run or study folders to list (default: every one found under ``root``).
    root : str or path-like, optional
        The folder whose run and study folders may be shown, nothing outside it (default:
        the folder of the ``run_dirs``, else ``./runs`` if it exists, else the current one).
    host : str
        Address to bind to (127.0.0.1: this machine only).
    port : int
        TCP port (0: any free one, in the document's ``url``).

    Returns
    -------
    MonitorSession
        Serving; ``to_dict()`` is what ``workbench monitor --json`` prints.
    """
    from ..monitor.server import Background

    server = Background(monitor_settings(run_dirs, root, host, port))
    session = MonitorSession(dict(server.doc), server=server)
    session.command = "workbench monitor"
    return session


def _takes_repeats(plant: object) -> bool:
    try:
        return "repeats" in inspect.signature(plant.check).parameters  # type: ignore[attr-defined]
    except (TypeError, ValueError):
        return False


def rig_check(
    *,
    driver: str = "modbus",
    rig: str | os.PathLike[str] | None = None,
    host: str | None = None,
    port: int | None = None,
    repeats: int = 20,
) -> ToolResult:
    """Connect to a rig, read every sensor, write zeros, time the round trip; heat nothing.

    Parameters
    ----------
    driver : str
        The rig driver (an entry point of ``workbench.drivers``).
    rig : str or path-like, optional
        The rig's configuration (TOML: registers, units, limits).
    host : str, optional
        Address of the rig, instead of the configuration's.
    port : int, optional
        TCP port of the rig, instead of the configuration's.
    repeats : int
        Round trips timed, 1 to 10000.

    Returns
    -------
    ToolResult
        Its ``to_dict()`` is what ``workbench rig check --json`` prints: every sensor
        (its value in its unit, K or degC), every actuator read back (W), the enable
        relay and the round trip of one sample (s).
    """
    from ..core.errors import check_int
    from ..core.protocols import Checkable
    from ..plants.drivers import build_rig_plant, installed_drivers
    from .engine import connection_overrides

    count = check_int("repeats", repeats, 1, 10_000)
    names = [entry.name for entry in installed_drivers()]
    if driver not in names:  # named as --driver (rig check has no --plant)
        raise OptionError("driver", "one of " + ", ".join(names), driver)
    given = SimpleNamespace(host=host, port=port)
    config = None if rig is None else os.fspath(rig)
    # the check paces nothing: any sample time inside the watchdog will do
    connection = connection_overrides(given)
    plant = build_rig_plant(driver, config, sample_time=1e-3, connection=connection)
    if not isinstance(plant, Checkable):
        raise OptionError("driver", "a driver whose plant can check itself (Checkable)", driver)
    checker: Any = plant
    try:
        report = checker.check(repeats=count) if _takes_repeats(plant) else checker.check()
    finally:
        checker.stop(success=True)
    result = ToolResult(report)
    result.command = "workbench rig check"
    return result


def salvage(run_dir: str | os.PathLike[str], out: str | os.PathLike[str]) -> ToolResult:
    """Copy the good trials of a damaged run folder into a new run folder to resume.

    Parameters
    ----------
    run_dir : str or path-like
        The damaged run folder (only read).
    out : str or path-like
        A new or empty folder.

    Returns
    -------
    ToolResult
        Its ``to_dict()`` is what ``workbench salvage --json`` prints: the trials kept,
        those left out and why, and the command that resumes it.
    """
    from ..runfolder import salvage_run
    from .paths import check_output_folder

    check_output_folder(os.fspath(out))
    try:
        done = salvage_run(run_dir, out)
    except OptionError as exc:
        if exc.option != "run":
            raise
        raise OptionError("RUN_DIR", exc.allowed, exc.value) from None
    doc = {
        "source": str(done.source),
        "run_dir": str(done.path),
        "kept": done.kept,
        "left_out": {str(k): why for k, why in done.left_out.items()},
        "notes": list(done.notes),
        "status": done.status,
        "resume": done.command,
    }
    result = ToolResult(doc, salvage=done, run_dir=Path(done.path))
    result.command = "workbench salvage"
    return result


def mimo_orders(text: str) -> list[int]:
    """The orders of a range ``"M1-M2"`` (or one ``"M"``), each from 1 to the largest."""
    lo, _, hi = text.partition("-")
    try:
        a, b = int(lo), int(hi or lo)
    except ValueError:
        raise OptionError("orders", "a range like 1-12", text) from None
    if not 1 <= a <= b <= defaults.MAX_ORDER:
        raise OptionError("orders", f"a range within 1-{defaults.MAX_ORDER}", text)
    return list(range(a, b + 1))


def mimo_model(*, order: int = defaults.ORDER, orders: str | None = None) -> ToolResult:
    """The 4x4 model (every heater, every midpoint): states, zeros and RHP zeros (1/s).

    Parameters
    ----------
    order : int
        Bernstein order M (1).
    orders : str, optional
        A range of orders ``"1-12"``: one row each (then the document is ``{"rows": [...]}``
        and ``workbench mimo model --orders`` prints the list of rows).

    Returns
    -------
    ToolResult
        ``to_dict()``: what ``workbench mimo model --json`` prints (one order), or its rows.
    """
    from ..mimo import mimo_model as build

    chosen = [order] if orders is None else mimo_orders(orders)
    rows = [build(order=m).summary() for m in chosen]
    result = ToolResult(rows[0] if orders is None else {"rows": rows}, rows=rows)
    result.command = "workbench mimo model"
    return result


#: ``wb.api.fmu.export(...)``, ``wb.api.fmu.validate(...)``
fmu = SimpleNamespace(export=fmu_export, validate=fmu_validate)
#: ``wb.api.rig.check(...)``, ``wb.api.rig.drivers()``
rig = SimpleNamespace(check=rig_check, drivers=rig_drivers, emulate=rig_emulate)
