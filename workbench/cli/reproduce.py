"""``workbench reproduce``: the paper's case study, model to report, in one command."""

from __future__ import annotations

import argparse

from ..api.studies import check_reproduction, reproduce
from ..core import defaults
from ..core.errors import OptionError
from ._common import add_json_flag, add_plant_options, output_folder, print_json

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "reproduce",
        help="reproduce the paper's case study: model, inner loop, designs, trials, report",
        description="Model -> inner loop -> designs (i), (ii), (iii) with both backends -> "
        "ten trials of designs (ii) and (iii) -> DIR/report.html (Figs. 3 to 8 and a table "
        "of the paper's numbers beside this run's) and DIR/summary.json.",
    )
    p.add_argument(
        "--out",
        default=None,
        type=output_folder,
        help=f"output folder DIR (default: a new folder in ./{defaults.RUNS_DIR})",
    )
    again = p.add_mutually_exclusive_group()
    again.add_argument(
        "--resume",
        action="store_true",
        help="continue the interrupted reproduction in DIR with its options: complete run "
        "folders and finished files are kept, an interrupted run folder goes on from its last "
        "complete trial",
    )
    again.add_argument(
        "--force",
        action="store_true",
        help="replace the reproduction in DIR: its own files and folders (named first) are "
        "removed, nothing else",
    )
    add_plant_options(p)
    m = p.add_argument_group("the MIMO section (beyond the paper; with --mimo only)")
    m.add_argument(
        "--mimo",
        action="store_true",
        help="also the 4x4 MIMO section in DIR/mimo and report.html: the 4x4 models, design "
        "(iii) with both backends certified on a dense grid, the decentralised baseline, "
        "trials of all four channels (a run folder DIR/mimo/run)",
    )
    for flag, metavar, default, text in _MIMO_OPTIONS:
        m.add_argument(flag, default=None, metavar=metavar, help=f"{text} (default {default})")
    r = p.add_argument_group("the robust section (beyond the paper; with --robust only)")
    r.add_argument(
        "--robust",
        action="store_true",
        help="also the robust section in DIR/robust and report.html: the robust design over "
        "the default +-20 %% box, the held-out margins of (ii), (iii) and robust on the same "
        "rods, the report's trials on the pde plant of the first of them",
    )
    for flag, metavar, default, text in _ROBUST_OPTIONS:
        r.add_argument(flag, default=None, metavar=metavar, help=f"{text} (default {default})")
    add_json_flag(p)
    p.set_defaults(func=run)


#: The sizes of the MIMO section: (flag, metavar, default shown, meaning).
_MIMO_OPTIONS = (
    ("--mimo-taps", "N", defaults.MIMO_SECTION_TAPS, "forward taps of every entry of the 4x4 L"),
    ("--mimo-grid", "N", defaults.DESIGN_GRID, "design grid frequencies"),
    ("--mimo-frequencies", "N", defaults.MIMO_SECTION_FREQUENCIES, "dense certification grid"),
    ("--mimo-orders", "M1-M2", "1-12", "Bernstein orders M of the 4x4 model table"),
    ("--mimo-trials", "K", defaults.TRIALS, "number of MIMO trials"),
    ("--mimo-backends", "LIST", "cvxpy,casadi", "backends of the design; the first one's L runs"),
)


#: The sizes of the robust section: (flag, metavar, default shown, meaning).
_ROBUST_OPTIONS = (
    ("--robust-rods", "N", defaults.ROBUST_SECTION_RODS,
     "held-out rods (sweep engine's draws, seed independent of the design's) of the margins"),
    ("--robust-trial-rods", "K", defaults.ROBUST_SECTION_TRIAL_RODS,
     "of those, rods with the report's trials on pde (the RMS envelope)"),
    ("--robust-backends", "LIST", "cvxpy,casadi", "backends of the robust design; the first "
     "one's L is measured"),
)  # fmt: skip


def _robust_settings(args: argparse.Namespace):  # noqa: ANN202
    """The robust section's sizes from the ``--robust-*`` options (False without ``--robust``)."""
    given = {f[2:].replace("-", "_"): getattr(args, f[2:].replace("-", "_"))
             for f, *_ in _ROBUST_OPTIONS}  # fmt: skip
    if not args.robust:
        for name, value in given.items():
            if value is not None:
                raise OptionError(name, "given with --robust only", value)
        return False
    from ..report.robust import RobustSectionSettings

    kw: dict[str, object] = {}
    for name in ("rods", "trial_rods"):
        text = given[f"robust_{name}"]
        if text is not None:
            try:
                kw[name] = int(text)
            except ValueError:
                raise OptionError(f"robust_{name}", "an integer", text) from None
    if given["robust_backends"] is not None:
        kw["backends"] = tuple(b.strip() for b in given["robust_backends"].split(","))
    if "rods" in kw and "trial_rods" not in kw:  # fewer rods than the default trial rods
        kw["trial_rods"] = min(defaults.ROBUST_SECTION_TRIAL_RODS, int(kw["rods"]))  # type: ignore[call-overload]
    try:
        return RobustSectionSettings(**kw)  # type: ignore[arg-type]
    except OptionError as exc:  # named by its option of this command
        raise OptionError(f"robust_{exc.option}", exc.allowed, exc.value) from None


def _mimo_settings(args: argparse.Namespace):  # noqa: ANN202
    """The MIMO section's sizes from the ``--mimo-*`` options (False without ``--mimo``)."""
    given = {
        f[2:].replace("-", "_"): getattr(args, f[2:].replace("-", "_")) for f, *_ in _MIMO_OPTIONS
    }
    if not args.mimo:
        for name, value in given.items():
            if value is not None:
                raise OptionError(name, "given with --mimo only", value)
        return False
    from ..mimo import check_plant_spec
    from ..report.section import SectionSettings

    check_plant_spec(args.plant)

    kw: dict[str, object] = {}
    for name in ("taps", "grid", "frequencies", "trials"):
        text = given[f"mimo_{name}"]
        if text is not None:
            try:
                kw[name] = int(text)
            except ValueError:
                raise OptionError(f"mimo_{name}", "an integer", text) from None
    if given["mimo_orders"] is not None:
        lo, _, hi = given["mimo_orders"].partition("-")
        try:
            kw["orders"] = tuple(range(int(lo), int(hi or lo) + 1))
        except ValueError:
            raise OptionError("mimo_orders", "a range like 1-12", given["mimo_orders"]) from None
        if not kw["orders"]:
            raise OptionError("mimo_orders", "a range like 1-12", given["mimo_orders"])
    if given["mimo_backends"] is not None:
        kw["backends"] = tuple(b.strip() for b in given["mimo_backends"].split(","))
    try:
        return SectionSettings(**kw)  # type: ignore[arg-type]
    except OptionError as exc:  # named by its option of this command
        raise OptionError(f"mimo_{exc.option}", exc.allowed, exc.value) from None


def _command(args: argparse.Namespace) -> str:
    """The command line of this reproduction with every setting spelled out (for the
    report's header; ``--resume`` and ``--force`` are said there apart)."""
    import shlex

    words = ["workbench", "reproduce", "--out", str(args.out), "--plant", args.plant]
    words += ["--seed", str(args.seed)]
    if args.mimo:
        words.append("--mimo")
        for flag, *_ in _MIMO_OPTIONS:
            value = getattr(args, flag[2:].replace("-", "_"))
            if value is not None:
                words += [flag, str(value)]
    if args.robust:
        words.append("--robust")
        for flag, *_ in _ROBUST_OPTIONS:
            value = getattr(args, flag[2:].replace("-", "_"))
            if value is not None:
                words += [flag, str(value)]
    return shlex.join(words)


def run(args: argparse.Namespace) -> int:
    check_reproduction(args.plant, args.seed)  # a bad plant or seed before any work
    mimo = _mimo_settings(args)
    robust = _robust_settings(args)
    from ..runner.progress import elapsed  # the whole process: start-up and imports included

    if args.out is None and not args.resume:
        from ..runfolder import new_run_dir

        args.out = new_run_dir(defaults.RUNS_DIR, "reproduce")
    made = reproduce(
        out=args.out,
        plant=args.plant,
        seed=args.seed,
        mimo=mimo,
        robust=robust,
        resume=args.resume,
        force=args.force,
        command=_command(args),
    )
    result = made.reproduction
    if args.json:
        print_json(made.to_dict())
        return 0
    from ..report.verdicts import cell

    rows = [r.as_dict() for r in result.rows]
    width = max(len(r.quantity) for r in result.rows)
    print(f"{'quantity':{width}s}  {'unit':>5s}  {'paper':>8s}  {'verdict':<9s}  this run")
    for r, row in zip(result.rows, rows, strict=True):
        unit = "-" if r.unit in ("", "1") else r.unit
        word = r.verdict.split(":")[0] if r.paper is not None else "-"
        word = "improves" if word.startswith("improves") else word
        print(
            f"{r.quantity:{width}s}  {unit:>5s}  {cell(row, 'paper'):>8s}  {word:<9s}  "
            f"{cell(row, 'this_run')}"
        )
    print(f"report: {result.files['report']}  (in {elapsed():.1f} s)")
    return 0
