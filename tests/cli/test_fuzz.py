"""Faulty input nobody listed: every numeric option of every subcommand, broken rod files.

Whatever the value, the command line ends in one of three ways: exit 0 (the value
was fine), exit 2 with exactly one line on stderr naming what to change (bad input,
refused before any work), or exit 1 whose last line says what failed. Never a
traceback.
"""

from __future__ import annotations

import argparse
import random
from pathlib import Path

import pytest

from workbench.cli import build_parser, main
from workbench.rod import models_dir

#: Values no option should choke on (NaN, infinities, overflow, denormals, signs, junk).
NASTY = ["nan", "inf", "-inf", "1e308", "-1e308", "1e400", "1e-320", "-1", "0", "x", ""]

#: Arguments that make a subcommand cheap enough to run hundreds of times.
CHEAP = {
    ("simulate",): ["--plant", "design", "--trials", "1", "--reference", "short.csv"],
    ("run",): ["--plant", "design", "--trials", "1", "--reference", "short.csv"],
    ("fmu", "validate"): ["no-such.fmu"],
    # a server: a valid value makes it serve, briefly, on a free loopback port
    ("rig", "emulate"): ["--port", "0", "--duration", "0.2", "--plant", "midr:3"],
    # the monitor of a finished run, stopping as soon as it has started
    ("monitor",): ["--linger", "0", "--root", ".", "done-run"],
}


def _numeric_options() -> list[tuple[tuple[str, ...], str]]:
    """(subcommand path, option) for every option of every subcommand that takes a number."""
    found = []

    def walk(parser: argparse.ArgumentParser, path: tuple[str, ...]) -> None:
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    walk(sub, (*path, name))
            elif action.option_strings and action.nargs != 0 and action.type in (int, float):
                found.append((path, action.option_strings[0]))

    walk(build_parser(), ())
    return found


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


@pytest.fixture
def cheap_work(monkeypatch, tmp_path):
    """The design of simulate once (the fuzzed options do not change it); no reproduction,
    no FMU build; run folders in tmp_path."""
    import workbench.design
    import workbench.fmu.export
    import workbench.reproduce

    real = workbench.design.solve
    cache: dict = {}

    def solve(problem, backend="cvxpy", *args, **kwargs):
        key = (repr(problem.settings), problem.sample_time, backend, args, repr(kwargs))
        if key not in cache:
            cache[key] = real(problem, backend, *args, **kwargs)
        return cache[key]

    monkeypatch.setattr(workbench.design, "solve", solve)

    def no_reproduction(*args, **kwargs):
        raise SystemExit(0)  # reached only with valid options: that is all this test asks

    monkeypatch.setattr(workbench.reproduce, "reproduce", no_reproduction)
    import workbench.mimo

    # the 4x4 design takes seconds to minutes: valid options stop where it would start
    monkeypatch.setattr(workbench.mimo, "design_mimo", no_reproduction)
    for name in ("export_fmu", "build_fmu", "export"):
        if hasattr(workbench.fmu.export, name):
            monkeypatch.setattr(workbench.fmu.export, name, no_reproduction)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "short.csv").write_text("\n".join(["0.5"] * 120))  # 2 minutes, not 20
    (tmp_path / "done-run").mkdir()
    (tmp_path / "done-run" / "status.json").write_text('{"status": "complete"}')
    return tmp_path


@pytest.mark.parametrize(("path", "option"), OPTIONS, ids=[" ".join(p) + o for p, o in OPTIONS])
def test_nasty_numbers_for_every_numeric_option(capsys, cheap_work, path, option):
    for n, value in enumerate(NASTY):
        argv = [*path, *CHEAP.get(path, []), f"{option}={value}"]
        if path in (("simulate",), ("run",), ("reproduce",)):
            argv += ["--out", str(cheap_work / f"{'-'.join(path)}{option}{n}")]
        if path == ("fmu", "export"):
            argv += ["--out", str(cheap_work / f"x{n}.fmu")]
        code, err = _run(capsys, argv)
        _check(argv, code, err)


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


def test_broken_rod_files(capsys, tmp_path):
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
    found = []

    def walk(parser: argparse.ArgumentParser, path: tuple[str, ...]) -> None:
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    walk(sub, (*path, name))
            elif (
                action.option_strings
                and action.nargs != 0
                and action.type is None
                and action.choices is None
            ):
                found.append((path, action.option_strings[0]))

    walk(build_parser(), ())
    return found


TEXTS = ["", " ", "\x00", "a\x00b", "/dev/null", "/dev/zero", "/proc/self/mem", "/", "..",
         "x" * 5000, "no/such/dir/file.csv", "-", "\u2603.mat", "fmu:", "midr:-0",
         "rig:"]  # fmt: skip
TEXT_OPTIONS = _text_options()


@pytest.mark.parametrize(
    ("path", "option"), TEXT_OPTIONS, ids=[" ".join(p) + o for p, o in TEXT_OPTIONS]
)
def test_nasty_texts_for_every_text_option(capsys, cheap_work, path, option):
    for n, value in enumerate(TEXTS):
        argv = [*path, *CHEAP.get(path, []), f"{option}={value}"]
        if option != "--out" and path in (("simulate",), ("reproduce",), ("fmu", "export")):
            argv += ["--out", str(cheap_work / f"{'-'.join(path)}{option}{n}")]
        code, err = _run(capsys, argv)
        _check(argv, code, err)
