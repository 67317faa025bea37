"""``workbench fmu``: export the rod model as an FMU, and validate an FMU against it.

``workbench fmu export [--order M] [--segments S] [--kind me|cs] [--fmi 2|3]
[--config TOML] --out PATH`` builds the FMU (the recipe is ``fmu/export.toml``
of the checkout unless ``--config`` names another; flags override it).

``workbench fmu validate PATH [--map MAP] [--order M] [--json]`` runs fmpy's
validation of the model description and compares the FMU with the internal
model on the standard input sequence (one hour of steps). Exit code 0 when it
passes, 1 when it does not, 2 for a bad file, map or option.
"""

from __future__ import annotations

import argparse

from ..core import defaults
from ..fmi.errors import ExportError, FmuError
from ..runner.progress import notice
from ._common import add_json_flag, input_file, output_file, print_json

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "fmu",
        help="export the model as an FMU, validate an FMU",
        description="Export the MIDR model of the rod as an FMU (model exchange through "
        "CasADi, co-simulation with an exact zero-order hold) and validate FMUs with fmpy "
        "and against the internal model.",
    )
    actions = p.add_subparsers(dest="action", metavar="ACTION", parser_class=type(p))
    actions.required = True

    e = actions.add_parser("export", help="build an FMU of the rod model")
    e.add_argument("--order", type=int, default=None, metavar="M", help="MIDR order M >= 1")
    e.add_argument("--segments", type=int, default=None, metavar="S", help="segments S >= 1")
    e.add_argument(
        "--kind",
        choices=("me", "cs"),
        default=None,
        help=f"model exchange or co-simulation (default {defaults.FMU_KIND})",
    )
    e.add_argument(
        "--fmi",
        type=int,
        default=None,
        metavar="2|3",
        help=f"FMI version (default {defaults.FMU_FMI_VERSION}; me: 3 only)",
    )
    e.add_argument(
        "--config",
        default=None,
        metavar="TOML",
        help=f"export recipe (default {defaults.FMU_CONFIG} of the checkout)",
    )
    e.add_argument(
        "--out",
        required=True,
        metavar="PATH",
        type=output_file(".fmu"),
        help="the .fmu file to write (in a folder that exists)",
    )
    add_json_flag(e)
    e.set_defaults(func=run)

    v = actions.add_parser("validate", help="check an FMU with fmpy and against the model")
    v.add_argument("path", metavar="PATH", help="the .fmu file")
    v.add_argument(
        "--map", default=None, metavar="MAP", type=input_file, help="map file (TOML) of the FMU"
    )
    v.add_argument(
        "--fmu-isolation",
        choices=("auto", "process", "in-process"),
        default=defaults.FMU_ISOLATION,
        help="where the FMU's native code runs: auto (the workbench's own FMUs in process, "
        f"any other in a child process), process or in-process (default {defaults.FMU_ISOLATION})",
    )
    v.add_argument(
        "--order",
        type=int,
        default=None,
        metavar="M",
        help="MIDR order of the internal model (default: as exported, else 3)",
    )
    v.add_argument(
        "--kind",
        choices=("auto", "cs", "me"),
        default="auto",
        help="interface to run (default: co-simulation if offered)",
    )
    add_json_flag(v)
    v.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    try:
        if args.action == "export":
            return _export(args)
        return _validate(args)
    except FmuError as exc:  # a bad file or map: bad input (its own message, not a flag's)
        notice(f"workbench fmu {args.action}: error: {exc}")
        return 2
    except ExportError as exc:
        notice(f"workbench fmu {args.action}: error: {exc}")
        return 1


def _export(args: argparse.Namespace) -> int:
    from ..api.tools import fmu_export

    result = fmu_export(
        args.out,
        config=args.config,
        order=args.order,
        segments=args.segments,
        kind=args.kind,
        fmi=args.fmi,
    )
    config, path = result.config, result["path"]
    if args.json:
        print_json(result.to_dict())
    else:
        kind = "model exchange" if config.kind == "me" else "co-simulation"
        print(
            f"wrote {path}: FMI {config.fmi}.0 {kind}, MIDR(M={config.order}), "
            f"{config.segments} segments"
        )
    return 0


def _validate(args: argparse.Namespace) -> int:
    from ..api.tools import fmu_validate

    result = fmu_validate(
        args.path, map=args.map, fmu_isolation=args.fmu_isolation, order=args.order, kind=args.kind
    )
    report = result.report
    if args.json:
        print_json(result.to_dict())
    else:
        kind = "co-simulation" if report.kind == "cs" else "model exchange"
        print(f"{report.fmu}: FMI {report.fmi_version} {kind}, {report.segments} segments")
        if report.problems:
            print(f"fmpy and simulation: {len(report.problems)} problem(s)")
            for p in report.problems:
                print(f"  - {p.splitlines()[0]}")
        else:
            print("fmpy: no problems")
        if report.max_abs_error is not None:
            print(
                f"against internal midr:{report.order} over {report.steps} samples: "
                f"max |error| = {report.max_abs_error:.3g} K "
                f"(tolerance {report.tolerance:g} K), {report.seconds_per_step * 1e6:.1f} us/step"
            )
        print("PASSED" if report.passed else "FAILED")
    return 0 if report.passed else 1
