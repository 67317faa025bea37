"""Options that name a file to write (issue 17): one check for all, before any work.

A folder, a name ending in ``/`` and a file in a folder that does not exist are
refused with one line and exit 2, and nothing is written anywhere: not the folder's
``.mat`` (scipy's ``savemat`` appends ``.mat`` to a name it cannot open, so
``--mat=/`` wrote ``/.mat``), not a sibling. No suffix is ever added. The options
are found by walking the parser, so a new one cannot skip the check unnoticed.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from workbench.cli import build_parser, main
from workbench.cli._parser import commands


def _leaves() -> list[tuple[tuple[str, ...], argparse.ArgumentParser]]:
    """(subcommand path, parser) of every command (a parser without steps)."""
    return commands(build_parser())


def _writes(action: argparse.Action) -> str | None:
    return getattr(action.type, "writes", None)


def _output_options(kind: str) -> list[tuple[tuple[str, ...], str]]:
    return [
        (path, next(s for s in a.option_strings if s.startswith("--")))
        for path, parser in _leaves()
        for a in parser._actions
        if a.option_strings and _writes(a) == kind
    ]


FILES = _output_options("file")
FOLDERS = _output_options("folder")


def _code(capsys, argv: list[str]) -> tuple[int, str]:
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    return code, capsys.readouterr().err


def _tree(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


@pytest.fixture
def no_write_outside(strict_write_guard):
    """The attempts to write outside the test's folder (each refused, none made)."""
    return strict_write_guard.attempts


def test_every_output_file_option_is_found():
    """The options of issue 17 are among those the walk finds (and so are checked)."""
    found = {(" ".join(p), o) for p, o in FILES}
    assert {("model", "--mat"), ("design", "--export"), ("fmu export", "--out")} <= found
    folders = {(" ".join(p), o) for p, o in FOLDERS}
    assert {("simulate", "--out"), ("reproduce", "--out"), ("mimo design", "--figures")} <= folders


def test_every_option_that_writes_says_so():
    """An option whose name or help says it writes has an output type (so the check)."""
    for path, parser in _leaves():
        for a in parser._actions:
            text = (a.help or "").lower()
            writes = a.dest in ("out", "export", "mat", "figures") or " write" in f" {text}"
            if a.option_strings and writes and a.dest != "resume":
                assert _writes(a) in ("file", "folder"), (" ".join(path), a.option_strings)


def test_mat_slash_is_refused_and_nothing_is_written(
    capsys, monkeypatch, tmp_path, no_write_outside
):
    monkeypatch.chdir(tmp_path)
    code, err = _code(capsys, ["model", "--mat=/"])
    assert code == 2 and err.count("\n") == 1 and "--mat must be" in err and "folder" in err, err
    assert no_write_outside == []  # on main before issue 17: "/.mat"
    assert _tree(tmp_path) == []


@pytest.mark.parametrize("form", ["{d}/", "{d}", "{d}/."])
def test_mat_folder_is_refused_and_nothing_is_written(capsys, tmp_path, no_write_outside, form):
    folder = tmp_path / "models"
    folder.mkdir()
    code, err = _code(capsys, ["model", "--mat", form.format(d=folder)])
    assert code == 2 and err.count("\n") == 1 and "--mat must be" in err, err
    assert _tree(tmp_path) == ["models"]  # no models/.mat, no models.mat beside it
    assert no_write_outside == []


@pytest.mark.parametrize(("path", "option"), FILES, ids=[" ".join(p) + o for p, o in FILES])
@pytest.mark.parametrize("form", ["{d}/", "{d}", "{d}/none/out{s}", "{f}/out{s}"])
def test_every_output_file_refuses_a_folder_and_a_missing_parent(
    capsys, tmp_path, no_write_outside, path, option, form
):
    parser = dict(_leaves())[path]
    suffix = [".mat", ".json", ".fmu"]
    action = parser._option_string_actions[option]
    ok = next(s for s in suffix if _accepts(action, str(tmp_path / f"probe{s}")))
    folder, file = tmp_path / "d", tmp_path / "f"
    folder.mkdir()
    file.write_text("a file, not a folder")
    value = form.format(d=folder, f=file, s=ok)
    code, err = _code(capsys, [*path, option, value])
    assert code == 2 and err.count("\n") == 1 and f"{option} must be" in err, err
    assert _tree(tmp_path) == ["d", "f"] and file.read_text() == "a file, not a folder"
    assert no_write_outside == []


def _accepts(action: argparse.Action, text: str) -> bool:
    try:
        action.type(text)  # type: ignore[misc]
    except ValueError:
        return False
    return True


def test_model_mat_writes_exactly_the_file_named_and_says_so(capsys, tmp_path):
    target = tmp_path / "rod model.mat"
    assert main(["model", "--mat", str(target)]) == 0
    out = capsys.readouterr().out
    assert _tree(tmp_path) == ["rod model.mat"]  # no temporary file left, no suffix added
    assert out.strip().splitlines()[-1].startswith(f"MATLAB file {target}: full_*, min_*")
    from scipy.io import loadmat

    m = loadmat(target)
    assert m["full_A"].shape == (13, 13) and float(m["Ts"].item()) == 1.0
    # a second run replaces it whole, through a link's name without following the link
    other = tmp_path / "elsewhere.mat"
    other.write_bytes(b"untouched")
    target.unlink()
    target.symlink_to(other)
    assert main(["model", "--json", "--mat", str(target)]) == 0
    assert capsys.readouterr().out.count('"mat_file"') == 1
    assert other.read_bytes() == b"untouched" and not target.is_symlink()


def test_a_name_without_the_suffix_is_refused_not_extended(capsys, tmp_path):
    code, err = _code(capsys, ["model", "--mat", str(tmp_path / "model")])
    assert code == 2 and "--mat must be a file name ending in .mat" in err, err
    assert _tree(tmp_path) == []


def test_a_name_with_a_control_character_is_refused(capsys, tmp_path, no_write_outside):
    """A fuzz case once left a MAT-file named ``a\\x01b`` in the repository."""
    for name in ("a\x01b", "a\x01b.mat", "model\t.mat"):
        code, err = _code(capsys, ["model", "--mat", str(tmp_path / name)])
        assert code == 2 and "--mat must be a name without control characters" in err, err
    assert _tree(tmp_path) == [] and no_write_outside == []
