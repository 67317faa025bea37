"""The type checker and the linter are part of the test command, at pinned versions, and clean.

The package ships ``py.typed``. mypy's verdict depends on mypy and on the stubs it
reads (numpy's own, scipy-stubs and what they build on), ruff's on ruff: those run at
the versions ``.ci/constraints.txt`` pins, the lock of every package of the test
environment that ``.ci/run`` and the README's test command install, so a check that
passes on Monday passes on Tuesday with the same code.
"""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONSTRAINTS = ROOT / ".ci" / "constraints.txt"
# what mypy's verdict on the package depends on
TYPING = ("mypy", "mypy_extensions", "scipy-stubs", "optype", "numpy-typing-compat", "numpy")
TYPING += ("typing_extensions",)


def _norm(name: str) -> str:
    return name.strip().lower().replace("_", "-").replace(".", "-")


def _pins() -> dict[str, str]:
    """``name -> version`` of every line ``name==version`` of the lock (names normalised)."""
    out = {}
    for line in CONSTRAINTS.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            assert re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._-]*==[A-Za-z0-9.+!-]+", line), line
            name, _, exact = line.partition("==")
            out[_norm(name)] = exact
    return out


def _not_pinned(names) -> list[str]:
    """One line per tool whose installed version is not the pinned one."""
    pinned, wrong = _pins(), []
    for name in names:
        try:
            have = version(name)
        except PackageNotFoundError:
            have = "not installed"
        if have != pinned.get(_norm(name)):
            wrong.append(f"{name} {have}, pinned {pinned.get(_norm(name))}")
    return wrong


@pytest.mark.slow
def test_mypy_reports_no_error():
    wrong = _not_pinned(TYPING)
    assert not wrong, f"install with -c .ci/constraints.txt (README): {wrong}"
    from mypy import api

    assert (ROOT / "workbench" / "py.typed").exists()
    out, err, status = api.run(
        # the cache a developer's own mypy run at the top uses (ignored by git and the guard)
        ["--config-file", str(ROOT / "pyproject.toml"), "--cache-dir", str(ROOT / ".mypy_cache")]
        + [str(ROOT / "workbench")]
    )
    assert status == 0, out + err
    assert out.startswith("Success: no issues found")


def test_ruff_reports_no_error():
    wrong = _not_pinned(["ruff"])
    assert not wrong, f"install with -c .ci/constraints.txt (README): {wrong}"
    done = subprocess.run(
        [sys.executable, "-m", "ruff", "check", "--no-cache", "--quiet", str(ROOT)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert done.returncode == 0, done.stdout + done.stderr


def test_ci_runs_exactly_the_readme_test_command():
    text = (ROOT / "README.md").read_text()
    block = text.split("# the tests (this is what .ci/run runs)", 1)[1].split("```", 1)[0]
    readme = [ln.strip() for ln in block.splitlines()[1:] if ln.strip()]
    assert len(readme) == 1 and "-c .ci/constraints.txt" in readme[0], readme
    run = (ROOT / ".ci" / "run").read_text().splitlines()
    steps = [ln.strip() for ln in run if ln.strip() and not ln.startswith("#")]
    assert steps[-1] == readme[0], steps


def test_the_lock_pins_every_requirement_of_the_test_environment():
    pinned = _pins()
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    for requirement in project["dependencies"] + project["optional-dependencies"]["test"]:
        match = re.match(r"[A-Za-z0-9._-]+", requirement)
        assert match is not None, requirement
        if _norm(match.group(0)) == _norm(project["name"]):
            continue  # an extra of the project itself (workbench[monitor])
        assert _norm(match.group(0)) in pinned, f"{requirement}: run bash .ci/refresh-pins"
