"""Messages a new user meets, checked on every command by walking the parser (issue 18).

A misspelt command, option or choice is one line that lists only what this command
accepts and suggests the closest valid name; a number that does not parse gets the
option's range; ``workbench`` alone lists the commands; every command takes
``--quiet`` and (but for the ones the command-line page of the docs names) ``--json``.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from workbench.cli import build_parser, main
from workbench.cli._parser import commands

#: The command line's page of the documentation (it was the README's section).
COMMAND_LINE = Path(__file__).resolve().parents[2] / "docs" / "guide" / "command-line.md"


def _leaves() -> list[tuple[tuple[str, ...], argparse.ArgumentParser]]:
    """(subcommand path, parser) of every command (a parser without steps)."""
    return commands(build_parser())


def _steps() -> list[tuple[tuple[str, ...], argparse._SubParsersAction]]:
    """(path, subcommand action) of ``workbench`` and of every command with steps."""
    found = []

    def walk(parser: argparse.ArgumentParser, path: tuple[str, ...]) -> None:
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                found.append((path, action))
                for name, sub in action.choices.items():
                    walk(sub, (*path, name))

    walk(build_parser(), ())
    return found


#: What the commands that require an argument are given (the parser takes it as it is).
REQUIRED = {
    ("fmu", "export"): ["--out", "x.fmu"],
    ("fmu", "validate"): ["x.fmu"],
    ("rig", "check"): ["--rig", "x.toml"],
    ("sweep",): ["x.toml"],
    ("salvage",): ["x", "--out", "y"],
}

LEAVES = _leaves()
IDS = [" ".join(p) for p, _ in LEAVES]
STEPS = _steps()
STEP_IDS = [" ".join(p) or "workbench" for p, _ in STEPS]


def _run(capsys, argv: list[str]) -> tuple[int, str, str]:
    try:
        code = main(argv)
    except SystemExit as exc:  # not expected: main returns the parser's code
        code = exc.code if isinstance(exc.code, int) else 1
    out = capsys.readouterr()
    return code, out.out, out.err


def _one_line(code: int, err: str) -> str:
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    return err.strip()


def _misspelt(name: str) -> str:
    """``--trials`` -> ``--trails``: two letters of the name swapped (never a prefix)."""
    body = name[2:]
    i = max(1, len(body) // 2 - 1)
    while i + 1 < len(body) and body[i] == body[i + 1]:
        i += 1
    return "--" + body[:i] + body[i + 1] + body[i] + body[i + 2 :]


@pytest.mark.parametrize(("path", "parser"), LEAVES, ids=IDS)
def test_every_command_takes_quiet_and_json(path, parser):
    options = parser._option_string_actions
    assert "--quiet" in options, " ".join(path)
    if "--json" not in options:  # the docs' command-line page says which have no --json
        section = COMMAND_LINE.read_text()
        assert f"`{' '.join(path)}`" in section and "--json" in section, " ".join(path)


@pytest.mark.parametrize(("path", "parser"), LEAVES, ids=IDS)
def test_a_misspelt_option_gets_the_closest_of_this_command(capsys, path, parser):
    options = {s for s in parser._option_string_actions if s.startswith("--")}
    tried = 0
    for name in sorted(options):
        wrong = _misspelt(name) if len(name) >= 7 else name
        if wrong in options or any(o.startswith(wrong) for o in options):
            continue
        code, _, err = _run(capsys, [*path, *REQUIRED.get(path, []), wrong])
        line = _one_line(code, err)
        assert line.startswith(f"workbench {' '.join(path)}: error: no option {wrong} "), line
        suggested = re.search(r"did you mean (\S+)\?", line)
        assert suggested and suggested.group(1) in options, line  # only what it accepts
        tried += suggested.group(1) == name
    long_names = [n for n in options if len(n) >= 7 and n not in ("--quiet", "--help")]
    assert tried >= min(1, len(long_names)), f"{' '.join(path)}: no misspelling found its option"


@pytest.mark.parametrize(("path", "parser"), LEAVES, ids=IDS)
def test_a_misspelt_choice_lists_this_commands_choices(capsys, path, parser):
    for action in parser._actions:
        if not action.option_strings or not action.choices:
            continue
        choices = [str(c) for c in action.choices]
        right = max(choices, key=len)
        wrong = _misspelt("--" + right)[2:] if len(right) >= 4 else right.upper()
        flag = next(s for s in action.option_strings if s.startswith("--"))
        code, _, err = _run(capsys, [*path, *REQUIRED.get(path, []), flag, wrong])
        line = _one_line(code, err)
        listed = ", ".join(choices)
        assert f"{flag} must be one of {listed}, got {wrong!r} (did you mean {right}?)" in line


@pytest.mark.parametrize(("path", "action"), STEPS, ids=STEP_IDS)
def test_a_misspelt_command_or_step_gets_the_closest(capsys, path, action):
    for name in action.choices:
        if len(name) < 4:
            continue
        wrong = name[:-1]  # "simulat", "expor"
        if wrong in action.choices:
            continue
        code, _, err = _run(capsys, [*path, wrong])
        line = _one_line(code, err)
        assert f"{wrong!r} (did you mean {name}?)" in line, line
        assert line.endswith(", ".join(action.choices)), line  # what this level takes, only


@pytest.mark.parametrize(("path", "action"), STEPS, ids=STEP_IDS)
def test_a_command_alone_lists_what_it_takes(capsys, path, action):
    code, out, err = _run(capsys, list(path))
    assert code == 0 and err == "", err  # not an error
    for name in action.choices:
        assert re.search(rf"^  {re.escape(name)}\s", out, re.M), (name, out)


def test_trials_ten_gives_the_range(capsys, tmp_path):
    code, _, err = _run(capsys, ["simulate", "--trials", "ten", "--out", str(tmp_path / "o")])
    line = _one_line(code, err)
    assert re.search(r"--trials must be an integer from 1 to \d+, got 'ten'$", line), line
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("argv", "forms", "near"),
    [
        (["simulate", "--plant", "pdf"], "design, midr:M (M an integer from 1 to 30), pde or "
         "fmu:PATH", "pde"),
        (["run", "--plant", "pdf"], "design, midr:M (M an integer from 1 to 30), pde, fmu:PATH "
         "or rig:NAME", "pde"),
        (["mimo", "simulate", "--plant", "dezign"], "pde, midr:M (M an integer from 1 to 30) or "
         "fmu:PATH", None),
    ],
)  # fmt: skip
def test_a_plant_is_refused_with_the_forms_this_command_takes(capsys, argv, forms, near):
    code, _, err = _run(capsys, argv)
    line = _one_line(code, err)
    assert f"--plant must be {forms}, got {argv[-1]!r}" in line, line
    assert (f"(did you mean {near}?)" in line) == (near is not None), line


def test_simulate_refuses_a_rig_and_says_which_command_takes_one(capsys):
    code, _, err = _run(capsys, ["simulate", "--plant", "rig:modbus"])
    line = _one_line(code, err)
    assert "rig:NAME" not in line and "workbench run" in line, line


@pytest.mark.parametrize(
    ("argv", "shown", "hidden"),
    [
        (["simulate", "--help"], "design | midr:M | pde | fmu:PATH", "rig:NAME"),
        (["run", "--help"], "rig:NAME", None),
        (["mimo", "simulate", "--help"], "pde | midr:M | fmu:PATH", "design |"),
    ],
)
def test_help_lists_the_plants_this_command_takes(capsys, argv, shown, hidden):
    code, out, _ = _run(capsys, argv)
    text = " ".join(out.split())
    plant = text.split("--plant PLANT")[-1].split(" --", 1)[0]  # its help, not the usage
    assert code == 0 and shown in plant and (hidden is None or hidden not in plant), plant


def test_an_option_of_another_command_says_whose_it_is(capsys):
    code, _, err = _run(capsys, ["model", "--trials", "3"])
    line = _one_line(code, err)
    assert line.endswith("no option --trials here; it is an option of simulate, run, mimo simulate")


def test_a_choice_in_a_message_of_a_check_gets_the_closest(capsys, tmp_path):
    code, _, err = _run(capsys, ["simulate", "--law", "ptype", "--out", str(tmp_path / "o")])
    line = _one_line(code, err)
    assert "--law must be one of paper, p-type" in line and "(did you mean p-type?)" in line
