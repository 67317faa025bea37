"""Faulty input nobody listed: every numeric and text option of every subcommand, broken files.

Whatever the value, the command line ends in one of three ways: exit 0 (the value
was fine), exit 2 with exactly one line on stderr naming what to change (bad input,
refused before any work), or exit 1 whose last line says what failed. Never a
traceback.

Every case also shows that it reached the check of the option it names: at least
one of its values is refused by a line that names that option (a NUL byte, which
the entry point refuses for any option, does not count), no value is refused for
another option's sake (the rest of the command line is valid), and a number that
does not parse is refused with the option's range, by the option's own check.
Deleting a check therefore fails its case (``test_a_deleted_check_fails_its_case``).
"""

from __future__ import annotations

import argparse
import random
import re
from pathlib import Path

import pytest

from workbench.cli import build_parser, main
from workbench.cli._parser import commands
from workbench.model.rod import models_dir

#: Values no option should choke on (NaN, infinities, overflow, denormals, signs, junk).
NASTY = ["nan", "inf", "-inf", "1e308", "-1e308", "1e400", "1e-320", "-1", "0", "x", ""]

#: Arguments that make a subcommand cheap enough to run hundreds of times, and valid, so
#: that the option under test is what is refused.
CHEAP = {
    ("simulate",): ["--plant", "design", "--trials", "1", "--reference", "short.csv"],
    ("run",): ["--plant", "design", "--trials", "1", "--reference", "short.csv"],
    ("fmu", "validate"): ["no-such.fmu"],  # every option is checked before the FMU is opened
    # a server: a valid value makes it serve, briefly, on a free loopback port
    ("rig", "emulate"): ["--port", "0", "--duration", "0.2", "--plant", "midr:3"],
    ("rig", "check"): ["--rig", str(models_dir() / "rig_modbus.toml")],
    ("sweep",): ["tiny.toml"],
    # ("salvage",): the run folder of one short trial, made once (tiny_run)
    # the monitor of a finished run, stopping as soon as it has started
    ("monitor",): ["--linger", "0", "--root", ".", "done-run"],
}

#: A study of one cheap task (its folder and scheduler are what is fuzzed).
TINY_SPEC = '[study]\nname = "tiny"\ncompute = ["model"]\n\n[grid]\norder = [1]\n'


def _leaves() -> list[tuple[tuple[str, ...], argparse.ArgumentParser]]:
    """(subcommand path, parser) of every command (a parser without steps)."""
    return commands(build_parser())


def _is_numeric(action: argparse.Action) -> bool:
    """An option whose value is read as a number (``int``, ``float`` or the like)."""
    if action.type is None:
        return False
    try:
        return isinstance(action.type("1"), int | float)
    except Exception:
        return False


def _numeric_options() -> list[tuple[tuple[str, ...], str]]:
    """(subcommand path, option) for every option of every subcommand that takes a number."""
    return [
        (path, action.option_strings[0])
        for path, parser in _leaves()
        for action in parser._actions
        if action.option_strings and action.nargs != 0 and _is_numeric(action)
    ]


OPTIONS = _numeric_options()


def _run(capsys, argv: list[str]) -> tuple[int, str]:
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own refusals
        code = exc.code if isinstance(exc.code, int) else 1
    out = capsys.readouterr()
    if code == 1 and not out.err and argv[0] == "design":
        return code, "workbench design: " + out.out.strip().splitlines()[-1] + "\n"  # its status
    return code, out.err


def _check(argv: list[str], code: int, err: str) -> None:
    where = " ".join(argv)
    assert "Traceback" not in err, f"{where}: {err[-2000:]}"
    assert code in (0, 1, 2), f"{where}: exit {code}: {err[-500:]}"
    if code == 2:  # bad input: one line, before any work
        assert err.count("\n") == 1 and "error" in err, f"{where}: {err[-1000:]}"
    if code == 1:  # a failure of the work: its last line says what
        assert err.strip().splitlines()[-1].startswith("workbench "), f"{where}: {err[-1000:]}"
    assert "internal error" not in err, f"{where}: {err[-500:]}"


def _names(line: str, option: str, value: str) -> bool:
    """Whether a refusal names ``option`` (as a flag) or, for a file, the file it read."""
    if re.search(rf"(^|[\s(]){re.escape(option)}([\s:=,)]|$)", line):
        return True
    return len(value.strip()) > 1 and f"{value}:" in line  # "rod.toml: key must be ..."


def _unreadable(path: tuple[str, ...], option: str, value: str) -> bool:
    """Whether ``value`` is no number for a numeric ``option`` (``ten`` for ``--trials``)."""
    action = dict(_leaves())[path]._option_string_actions[option]
    if not _is_numeric(action):
        return False
    try:
        action.type(value)  # type: ignore[misc]
    except ValueError:
        return True
    return False


def _fuzz(capsys, path, option, values, argv_of) -> None:
    """Run every value; check each outcome and that the option's own check was reached."""
    refusals = []
    for n, value in enumerate(values):
        argv = argv_of(n, value)
        code, err = _run(capsys, argv)
        _check(argv, code, err)
        if code != 2 or "\0" in value:  # a NUL byte is refused for every option alike
            continue
        line = err.strip().splitlines()[-1]
        assert _names(line, option, value), f"{' '.join(argv)}: refused for another reason: {line}"
        if _unreadable(path, option, value):  # the option's check, with its range
            ranged = f"{option} must be " in line and not re.search(r"must be an? \w+, got", line)
            assert ranged, f"{' '.join(argv)}: refused without the range of {option}: {line}"
        refusals.append(line)
    assert refusals, f"{' '.join(path)} {option}: no value refused: its check was never reached"


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """A run folder of one short trial on the design plant: what ``salvage`` reads."""
    from workbench.cli import main

    here = tmp_path_factory.mktemp("tiny-run")
    (here / "short.csv").write_text("\n".join(["0.5"] * 120))
    run = here / "run"
    argv = ["simulate", "--plant", "design", "--trials", "1", "--reference"]
    assert main([*argv, str(here / "short.csv"), "--out", str(run), "--quiet"]) == 0
    return run


@pytest.fixture
def cheap_work(monkeypatch, tmp_path, write_guard, tiny_run):
    """The design of simulate once (the fuzzed options do not change it); no reproduction,
    no FMU build, no 4x4 design, no sweep's tasks; every file in tmp_path (the
    commands run two folders down, so that ``..`` stays inside it too)."""
    import workbench.design
    import workbench.fmu.export
    import workbench.report.reproduce
    import workbench.sweep.run

    real = workbench.design.solve
    cache: dict = {}

    def no_reproduction(*args, **kwargs):
        raise SystemExit(0)  # reached only with valid options: that is all this test asks

    def solve(problem, backend="cvxpy", *args, **kwargs):
        if not problem.siso:  # the 4x4 design takes seconds to minutes: options checked
            raise SystemExit(0)
        key = (repr(problem.settings), problem.sample_time, backend, args, repr(kwargs))
        if key not in cache:
            cache[key] = real(problem, backend, *args, **kwargs)
        return cache[key]

    monkeypatch.setattr(workbench.design, "solve", solve)
    # `design --inputs 1,2,3,4` and `mimo design`: the certified pipeline of several channels
    monkeypatch.setattr(workbench.design, "design", no_reproduction)

    def no_scheduler(address):
        from workbench.core.errors import RunFailure

        raise RunFailure(f"no Dask scheduler at {address} (none in this test)")

    monkeypatch.setattr(workbench.report.reproduce, "reproduce", no_reproduction)
    import workbench.mimo

    # the 4x4 design takes seconds to minutes: valid options stop where it would start
    # (`mimo design` and `design --inputs 1,2,3,4` solve through workbench.design.solve, above;
    # `mimo simulate` designs through design_mimo)
    monkeypatch.setattr(workbench.mimo, "design_mimo", no_reproduction)
    for name in ("export_fmu", "build_fmu", "export"):
        if hasattr(workbench.fmu.export, name):
            monkeypatch.setattr(workbench.fmu.export, name, no_reproduction)
    # a sweep stops once its options are checked and its folder taken, before its tasks
    monkeypatch.setattr(workbench.sweep.run, "_run", no_reproduction, raising=False)
    monkeypatch.setattr(workbench.sweep.run, "_connect", no_scheduler, raising=False)
    monkeypatch.setitem(CHEAP, ("salvage",), [str(tiny_run)])
    cwd = tmp_path / "cwd" / "here"
    cwd.mkdir(parents=True)
    monkeypatch.chdir(cwd)
    (cwd / "short.csv").write_text("\n".join(["0.5"] * 120))  # 2 minutes, not 20
    (cwd / "tiny.toml").write_text(TINY_SPEC)
    (cwd / "done-run").mkdir()
    (cwd / "done-run" / "status.json").write_text('{"status": "complete"}')
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "someone's.txt").write_text("not to be touched")
    yield cwd
    assert write_guard.attempts == [], f"wrote outside its folders: {write_guard.attempts}"


def _writes_folder(path: tuple[str, ...], option: str) -> bool:
    parser = dict(_leaves())[path]
    action = parser._option_string_actions[option]
    return getattr(action.type, "writes", None) == "folder"


@pytest.mark.parametrize(("path", "option"), OPTIONS, ids=[" ".join(p) + o for p, o in OPTIONS])
def test_nasty_numbers_for_every_numeric_option(capsys, cheap_work, path, option):
    def argv_of(n: int, value: str) -> list[str]:
        argv = [*path, *CHEAP.get(path, []), f"{option}={value}"]
        if path in (("simulate",), ("run",), ("reproduce",)):
            argv += ["--out", str(cheap_work / f"{'-'.join(path)}{option}{n}")]
        if path == ("fmu", "export"):
            argv += ["--out", str(cheap_work / f"x{n}.fmu")]
        return argv

    _fuzz(capsys, path, option, NASTY, argv_of)


def _rod_mutations(rng: random.Random, n: int) -> list[bytes]:
    text = (models_dir() / "paper_rod.toml").read_text()
    lines = text.splitlines()
    values = ["nan", "inf", "-inf", "1e400", "-0.0", "0", "1e308", "1e-320", '"7800"', "[1, 2]",
              "{}", "true", "7_800", "0x1F", "1979-05-27", "'x'", ""]  # fmt: skip
    out: list[bytes] = []
    for _ in range(n):
        kind = rng.randrange(6)
        if kind == 0:  # random bytes
            out.append(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 400))))
        elif kind == 1:  # cut short
            out.append(text.encode()[: rng.randrange(len(text))])
        elif kind == 2:  # a value replaced
            i = rng.randrange(len(lines))
            new = list(lines)
            if "value =" in new[i]:
                head, _, rest = new[i].partition("value =")
                _, _, tail = rest.partition(",")
                new[i] = f"{head}value = {rng.choice(values)},{tail}"
            else:
                new[i] = new[i].replace("4", rng.choice(values))
            out.append("\n".join(new).encode())
        elif kind == 3:  # a unit replaced
            new = text.replace('"m"', rng.choice(['"furlong"', "1", "[]", '""', '"M"']), 1)
            out.append(new.encode())
        elif kind == 4:  # a line dropped or doubled
            i = rng.randrange(len(lines))
            new = lines[:i] + (lines[i : i + 1] * 2 if rng.random() < 0.5 else []) + lines[i + 1 :]
            out.append("\n".join(new).encode())
        else:  # bytes flipped
            raw = bytearray(text.encode())
            for _ in range(rng.randrange(1, 5)):
                raw[rng.randrange(len(raw))] = rng.randrange(256)
            out.append(bytes(raw))
    return out


def test_broken_rod_files(capsys, tmp_path, write_guard):
    rng = random.Random(8)
    for i, data in enumerate(_rod_mutations(rng, 120)):
        f = tmp_path / f"rod{i}.toml"
        f.write_bytes(data)
        code, err = _run(capsys, ["model", "--rod", str(f)])
        _check(["model", "--rod", f"<{data[:60]!r}>"], code, err)
        if code == 2:  # named by its file, not by an invented flag
            assert f.name in err and "--parameters" not in err and "--length" not in err, err


def test_broken_reference_files(capsys, cheap_work):
    rng = random.Random(9)
    rows = [f"{0.001 * k:.3f}" for k in range(200)]
    for i in range(40):
        kind = i % 4
        if kind == 0:
            data = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300)))
        elif kind == 1:
            new = list(rows)
            new[rng.randrange(len(new))] = rng.choice(["nan", "inf", "1e400", "x", "", "1,2,3"])
            data = "\n".join(new).encode()
        elif kind == 2:
            data = ("time,theta\n" + "\n".join(f"{k * rng.choice([1, 2])},{v}" for k, v in
                                               enumerate(rows))).encode()  # fmt: skip
        else:
            data = "\n".join(rows[: rng.randrange(0, 3)]).encode()
        f = Path(cheap_work) / f"ref{i}.csv"
        f.write_bytes(data)
        argv = ["simulate", *CHEAP[("simulate",)], "--reference", str(f), "--out", f"r{i}"]
        code, err = _run(capsys, argv)
        _check(argv, code, err)


def _text_options() -> list[tuple[tuple[str, ...], str]]:
    """(subcommand path, option) for every option that takes a text (a file, a name)."""
    return [
        (path, action.option_strings[0])
        for path, parser in _leaves()
        for action in parser._actions
        if action.option_strings
        and action.nargs != 0
        and action.choices is None
        and not _is_numeric(action)
    ]


TEXTS = ["", " ", "\x00", "a\x00b", "/dev/null", "/dev/zero", "/proc/self/mem", "/", "..",
         "x" * 5000, "no/such/dir/file.csv", "-", "\u2603.mat", "fmu:", "midr:-0",
         "rig:"]  # fmt: skip
TEXT_OPTIONS = _text_options()


@pytest.mark.parametrize(
    ("path", "option"), TEXT_OPTIONS, ids=[" ".join(p) + o for p, o in TEXT_OPTIONS]
)
def test_nasty_texts_for_every_text_option(capsys, cheap_work, path, option):
    writes_folder = _writes_folder(path, option)

    def argv_of(n: int, value: str) -> list[str]:
        if value == "/" and writes_folder:  # a full folder, but inside this test's own
            value = str(cheap_work.parent.parent / "full")
        argv = [*path, *CHEAP.get(path, []), f"{option}={value}"]
        if option != "--out" and path in (("simulate",), ("reproduce",)):
            argv += ["--out", str(cheap_work / f"{'-'.join(path)}{option}{n}")]
        if option != "--out" and path == ("fmu", "export"):
            argv += ["--out", str(cheap_work / f"x{n}.fmu")]
        return argv

    _fuzz(capsys, path, option, TEXTS, argv_of)
    full = cheap_work.parent.parent / "full"
    assert [p.name for p in full.iterdir()] == ["someone's.txt"], "wrote into a full folder"


def test_a_deleted_check_fails_its_case(capsys, cheap_work, monkeypatch):
    """The case of ``mimo simulate --disturbance-heat-flow`` (which once passed with its
    range check deleted) fails when the check is taken out: it tests the check."""
    import workbench.signals.disturbances

    real = workbench.signals.disturbances.check_range

    def without_the_heat_flow_check(option, value, *args, **kwargs):
        if option == "disturbance_heat_flow":
            return value  # deleted: whatever was given goes on
        return real(option, value, *args, **kwargs)

    monkeypatch.setattr(workbench.signals.disturbances, "check_range", without_the_heat_flow_check)
    path, option = ("mimo", "simulate"), "--disturbance-heat-flow"

    def argv_of(n: int, value: str) -> list[str]:
        return [*path, f"{option}={value}"]

    with pytest.raises(AssertionError, match="its check was never reached"):
        _fuzz(capsys, path, option, NASTY, argv_of)
    monkeypatch.setattr(workbench.signals.disturbances, "check_range", real)
    _fuzz(capsys, path, option, NASTY, argv_of)  # and passes with it
