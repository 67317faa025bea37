"""``workbench rig``: the installed drivers, a dry check of a rig, and the rig emulator.

``workbench rig drivers``
    Every driver registered in the entry-point group ``workbench.drivers``, with
    its version and the package that registers it.
``workbench rig check --rig CONFIG.toml``
    Connects, reads every sensor, checks the register map, units and limits,
    writes zero to every heater and confirms it, reports the round-trip time;
    heats nothing.
``workbench rig emulate [--rig CONFIG.toml] [--port N] [--plant pde] [--lock-step] ...``
    Serves the configuration's register map over a simulated rod (Modbus/TCP, loopback),
    on the wall clock or, with ``--lock-step``, one sample per heater write.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from ..core import defaults
from ..core.errors import check_range
from ._common import add_json_flag, add_rig_option, plant_spec, print_json

__all__ = ["register", "run_drivers", "run_check", "run_emulate"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "rig",
        help="rig drivers, a dry check of a rig, the rig emulator",
        description="The real rig, reached through driver plugins (entry-point group "
        "workbench.drivers): list the drivers, check a rig without heating, or emulate one.",
    )
    rsub = p.add_subparsers(dest="rig_command", metavar="RIG_COMMAND", parser_class=type(p))
    rsub.required = True

    d = rsub.add_parser("drivers", help="list the installed rig drivers with their versions")
    add_json_flag(d)
    d.set_defaults(func=run_drivers)

    c = rsub.add_parser(
        "check",
        help="connect, read every sensor, write zero to every heater; heat nothing",
        description="Connect to the rig of CONFIG, read every sensor (each against its "
        "plausible range), check the register map, units and limits, command zero to every "
        "heater and confirm it by reading it back, and report the round-trip time of one "
        "sample's requests. Nothing is heated.",
    )
    _driver_option(c)
    add_rig_option(c, required=True)
    from ._trials import add_connection_options

    add_connection_options(c)
    c.add_argument(
        "--repeats", type=int, default=20, help="round trips to time (default 20, 1..10000)"
    )
    add_json_flag(c)
    c.set_defaults(func=run_check)

    e = rsub.add_parser(
        "emulate",
        help="serve a rig configuration's register map over a simulated rod (Modbus/TCP)",
        description="A Modbus/TCP server with the register map of CONFIG over a simulated "
        "plant advanced in scaled real time (or, with --lock-step, one sample per heater "
        "write) with the heat flows last written. Binds to loopback unless --host says "
        "otherwise. Its watchdog switches every heater off after connection.watchdog wall "
        "seconds without a heater command (with --lock-step too). Prints 'listening on "
        "HOST:PORT' once it listens (use --port 0 for a free port). Stops on Ctrl-C or "
        "SIGTERM.",
    )
    add_rig_option(e)
    e.add_argument("--host", default="127.0.0.1", help="address to bind to (default 127.0.0.1)")
    e.add_argument(
        "--port", type=int, default=None, help="port (default: the configuration's; 0: any free)"
    )
    e.add_argument(
        "--plant",
        default="pde",
        type=plant_spec(("pde", "midr", "fmu")),
        help="the simulated rod: pde | midr:M | fmu:PATH (default pde)",
    )
    e.add_argument(
        "--time-scale",
        type=float,
        default=1.0,
        help="plant seconds per wall second (default 1; 200 runs a 20-minute trial in 6 s)",
    )
    e.add_argument(
        "--noise",
        type=float,
        default=defaults.NOISE_STD,
        help=f"std of the sensor noise, K (default {defaults.NOISE_STD:g}, the rig's; 0: none)",
    )
    e.add_argument("--seed", type=int, default=defaults.SEED, help="seed of the noise")
    e.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="KIND[:SENSOR]@K[=VALUE]",
        help="inject a fault from the K-th heater command on (repeatable): drop@K, "
        "freeze:SENSOR@K, nan:SENSOR@K, range:SENSOR@K[=VALUE], overtemp@K[=K_PER_S], "
        "slow@K[=SAMPLES], refuse@K, refuse-all@K",
    )
    e.add_argument(
        "--sample-time",
        type=float,
        default=defaults.SAMPLE_TIME,
        help=f"the rig's T_s, s (for slow@K and the plant's resolution; default "
        f"{defaults.SAMPLE_TIME:g})",
    )
    e.add_argument(
        "--ambient",
        type=float,
        default=defaults.EMULATOR_AMBIENT,
        help=f"the lab's ambient temperature, degC (default {defaults.EMULATOR_AMBIENT:g})",
    )
    e.add_argument(
        "--lock-step",
        action="store_true",
        help="a rehearsal: the rod advances one sample per heater command, so that the rig-vs-"
        "simulation comparison is exact on a loaded machine (a real PLC latches at its own "
        "clock; the watchdog stays on wall time)",
    )
    e.add_argument(
        "--substeps",
        type=int,
        default=None,
        help="plant steps per sample, 1..1000 (default: 1 with --lock-step, else up to "
        f"{defaults.EMULATOR_SUBSTEPS} as the time scale allows)",
    )
    e.add_argument(
        "--duration",
        type=float,
        default=None,
        help="stop after this many wall seconds (default: run until Ctrl-C or SIGTERM)",
    )
    e.add_argument(
        "--json",
        action="store_true",
        help="machine-readable: one JSON object a line on stdout (event listening with host "
        "and port, serving, every emulator event, stopped with its counts)",
    )
    e.set_defaults(func=run_emulate)


def _driver_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--driver",
        default=defaults.RIG_DRIVER,
        help=f"the rig driver (default {defaults.RIG_DRIVER}; see workbench rig drivers)",
    )


def run_drivers(args: argparse.Namespace) -> int:
    """List every entry point of workbench.drivers; load each to report its version."""
    from ..api.tools import rig_drivers

    result = rig_drivers()
    rows = result["drivers"]
    if args.json:
        print_json(result.to_dict())
        return 0
    if not rows:
        print("no rig drivers installed (entry-point group workbench.drivers)")
        return 0
    width = max(len(str(r["name"])) for r in rows)
    for r in rows:
        version = r["version"] if r["ok"] else f"BROKEN: {r['error']}"
        print(
            f"{r['name']:<{width}}  {version}  "
            f"[{r['package']} {r['package_version']}, {r['target']}]"
        )
    return 0


def run_check(args: argparse.Namespace) -> int:
    """Connect to the rig, read, write zeros, time the round trip; heat nothing."""
    from ..api.tools import rig_check

    result = rig_check(
        driver=args.driver, rig=args.rig, host=args.host, port=args.port, repeats=args.repeats
    )
    report = dict(result)
    if args.json:
        print_json(result.to_dict())
        return 0
    print(f"rig {args.driver}: {report.get('device', '')} ({report.get('config', args.rig)})")
    for name, s in dict(report.get("sensors", {})).items():  # type: ignore[call-overload]
        lo, hi = s["range"]
        print(
            f"  sensor   {name:<12} {s['value']:9.3f} {s['unit']:<5} "
            f"plausible [{lo:g}, {hi:g}]  {s['register']}"
        )
    for name, a in dict(report.get("actuators", {})).items():  # type: ignore[call-overload]
        lo, hi = a["range_W"]
        print(
            f"  actuator {name:<12} {a['read_back_W']:9.3f} W     "
            f"range [{lo:g}, {hi:g}] W  {a['register']}"
        )
    if report.get("enable") is not None:
        print(f"  enable relay: {'closed' if report['enable'] else 'open'}")
    rtt = report.get("round_trip_s")
    if isinstance(rtt, dict):
        print(
            f"  round trip of one sample ({report.get('requests_per_sample')} requests): "
            f"median {1e3 * rtt['median']:.2f} ms, max {1e3 * rtt['max']:.2f} ms"
        )
    print("  every heater commanded to zero and confirmed; nothing was heated")
    return 0


def run_emulate(args: argparse.Namespace) -> int:
    """Serve the register map until Ctrl-C, SIGTERM or --duration."""
    from ..api.tools import rig_emulate

    duration = None
    if args.duration is not None:
        duration = check_range("duration", args.duration, 0.0, 1e6, low_open=True, unit="s")
    as_json = bool(getattr(args, "json", False))

    def event(kind: str, line: str, **fields: object) -> None:
        _say(json.dumps({"event": kind, **fields}) if as_json else line)

    session = rig_emulate(
        rig=args.rig, host=args.host, port=args.port, plant=args.plant,
        time_scale=args.time_scale, noise=args.noise, seed=args.seed, fault=args.fault,
        sample_time=args.sample_time, ambient=args.ambient, lock_step=args.lock_step,
        substeps=args.substeps,
        log=lambda line: event("emulator", f"emulator: {line}", message=line),
    )  # fmt: skip
    doc = session.to_dict()
    event("listening", f"listening on {doc['host']}:{doc['port']}", **_pick(doc, LISTENING))
    event(
        "serving",
        f"serving {doc['config']} ({doc['heaters']} heaters, watchdog "
        f"{doc['watchdog_s']:g} s) over plant {doc['plant']} at time-scale "
        f"{doc['time_scale']:g}, {doc['substeps']} steps a sample"
        + (", in lock-step (one sample per heater write)" if doc["lock_step"] else ""),
        **{k: v for k, v in doc.items() if k not in LISTENING},
    )
    t_end = None if duration is None else time.monotonic() + duration
    try:
        while t_end is None or time.monotonic() < t_end:
            time.sleep(0.1 if t_end is None else max(min(0.1, t_end - time.monotonic()), 0.0))
    except KeyboardInterrupt:
        pass
    finally:
        stopped = session.stop()
    event("stopped", "stopped", **stopped)
    return 0


#: The fields of the ``listening`` event (the rest of the session's document is ``serving``).
LISTENING = ("host", "port")


def _pick(doc: dict, keys: tuple[str, ...]) -> dict:
    return {k: doc[k] for k in keys}


def _say(line: str) -> None:
    sys.stdout.write(line + "\n")
    sys.stdout.flush()
