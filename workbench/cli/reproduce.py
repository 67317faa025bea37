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
    _add_section(
        p,
        "mimo",
        "also the 4x4 MIMO section in DIR/mimo and report.html: the 4x4 models, design "
        "(iii) with both backends certified on a dense grid, the decentralised baseline, "
        "trials of all four channels (a run folder DIR/mimo/run)",
        _MIMO_OPTIONS,
    )
    _add_section(
        p,
        "robust",
        "also the robust section in DIR/robust and report.html: the robust design over "
        "the default +-20 %% box, the held-out margins of (ii), (iii) and robust on the same "
        "rods, the report's trials on the pde plant of the first of them",
        _ROBUST_OPTIONS,
    )
    add_json_flag(p)
    p.set_defaults(func=run)


def _add_section(p: argparse.ArgumentParser, name: str, text: str, options: tuple) -> None:
    """The opt-in ``--NAME`` of a section and its ``--NAME-*`` sizes, in a group of their own."""
    g = p.add_argument_group(f"the {name} section (beyond the paper; with --{name} only)")
    g.add_argument(f"--{name}", action="store_true", help=text)
    for flag, metavar, default, meaning in options:
        g.add_argument(flag, default=None, metavar=metavar, help=f"{meaning} (default {default})")


def _given(args: argparse.Namespace, name: str, options: tuple) -> dict[str, object] | None:
    """The ``--NAME-*`` options given (None without ``--NAME``, refusing any given then)."""
    given = {f[2:].replace("-", "_"): getattr(args, f[2:].replace("-", "_")) for f, *_ in options}
    if not getattr(args, name):
        for option, value in given.items():
            if value is not None:
                raise OptionError(option, f"given with --{name} only", value)
        return None
    return given


def _sizes(name: str, given: dict[str, object], ints: tuple[str, ...]) -> dict[str, object]:
    """The integer sizes and the backends among the given ``--NAME-*`` options."""
    kw: dict[str, object] = {}
    for size in ints:
        text = given[f"{name}_{size}"]
        if text is not None:
            try:
                kw[size] = int(str(text))
            except ValueError:
                raise OptionError(f"{name}_{size}", "an integer", text) from None
    backends = given[f"{name}_backends"]
    if backends is not None:
        kw["backends"] = tuple(b.strip() for b in str(backends).split(","))
    return kw


def _settings(name: str, make: type, kw: dict[str, object]):  # noqa: ANN202
    """``make(**kw)``, an error named by its option of this command (``--NAME-*``)."""
    try:
        return make(**kw)
    except OptionError as exc:
        raise OptionError(f"{name}_{exc.option}", exc.allowed, exc.value) from None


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
    given = _given(args, "robust", _ROBUST_OPTIONS)
    if given is None:
        return False
    from ..report.robust import RobustSectionSettings

    kw = _sizes("robust", given, ("rods", "trial_rods"))
    if "rods" in kw and "trial_rods" not in kw:  # fewer rods than the default trial rods
        kw["trial_rods"] = min(defaults.ROBUST_SECTION_TRIAL_RODS, int(str(kw["rods"])))
    return _settings("robust", RobustSectionSettings, kw)


def _mimo_settings(args: argparse.Namespace):  # noqa: ANN202
    """The MIMO section's sizes from the ``--mimo-*`` options (False without ``--mimo``)."""
    given = _given(args, "mimo", _MIMO_OPTIONS)
    if given is None:
        return False
    from ..mimo import check_plant_spec
    from ..report.section import SectionSettings

    check_plant_spec(args.plant)

    kw = _sizes("mimo", given, ("taps", "grid", "frequencies", "trials"))
    orders = given["mimo_orders"]
    if orders is not None:
        lo, _, hi = str(orders).partition("-")
        try:
            kw["orders"] = tuple(range(int(lo), int(hi or lo) + 1))
        except ValueError:
            raise OptionError("mimo_orders", "a range like 1-12", orders) from None
        if not kw["orders"]:
            raise OptionError("mimo_orders", "a range like 1-12", orders)
    return _settings("mimo", SectionSettings, kw)


def _command(args: argparse.Namespace) -> str:
    """The command line of this reproduction with every setting spelled out (for the
    report's header; ``--resume`` and ``--force`` are said there apart)."""
    import shlex

    words = ["workbench", "reproduce", "--out", str(args.out), "--plant", args.plant]
    words += ["--seed", str(args.seed)]
    for name, options in (("mimo", _MIMO_OPTIONS), ("robust", _ROBUST_OPTIONS)):
        if getattr(args, name):
            words.append(f"--{name}")
            for flag, *_ in options:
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
