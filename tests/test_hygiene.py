"""The suite's guard (tests/conftest.py): a test that leaves a file behind fails, by name.

Everything happens in a scratch git repository under ``tmp_path``: the guard's
class on its own (files new, modified in place, removed; ignored outputs; empty
folders; an outside folder), and a pytest session run in that repository with the
suite's conftest, where a test that writes into the tree fails and one that
writes into its ``tmp_path`` passes.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

CONFTEST = Path(__file__).resolve().parent / "conftest.py"


def _suite_conftest():
    spec = importlib.util.spec_from_file_location("_suite_conftest_under_test", CONFTEST)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _git(repo: Path, *args: str) -> None:
    env = dict(os.environ, GIT_AUTHOR_NAME="t", GIT_AUTHOR_EMAIL="t@t", GIT_COMMITTER_NAME="t")
    env["GIT_COMMITTER_EMAIL"] = "t@t"
    subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True, env=env)


@pytest.fixture
def repo(tmp_path) -> Path:
    """A git repository with a tracked file, a tracked folder and an ignored output folder."""
    root = tmp_path / "repo"
    (root / "pkg").mkdir(parents=True)
    (root / "pkg" / "mod.py").write_text("x = 1\n")
    (root / "README.md").write_text("readme\n")
    (root / ".gitignore").write_text("out/\n__pycache__/\n")
    _git(root, "init", "-q")
    _git(root, "add", "-A")
    _git(root, "commit", "-q", "-m", "start")
    return root


def test_the_guard_names_what_a_test_leaves_behind(repo, tmp_path):
    outside = tmp_path / "home"
    outside.mkdir()
    guard = _suite_conftest().TreeGuard(repo, [outside])
    assert guard.check() == [] and guard.check(force=True) == []
    (repo / "pkg" / "new.mat").write_bytes(b"MAT")
    assert guard.check() == ["left behind: pkg/new.mat (in the repository)"]
    (repo / "pkg" / "new.mat").unlink()
    assert guard.check() == ["removed: pkg/new.mat (in the repository)"]
    # an ignored output is a leftover too, new or grown
    (repo / "out").mkdir()
    (repo / "out" / "table.csv").write_text("a\n")
    assert guard.check() == ["left behind: out/ (in the repository)"]
    (repo / "out" / "sub").mkdir()
    (repo / "out" / "sub" / "fig.png").write_text("png")
    assert guard.check(force=True) == ["modified: out/ (in the repository)"]
    # a tracked file overwritten in place changes no folder: found by the module's full check
    (repo / "README.md").write_text("changed\n")
    assert guard.check() == []
    assert guard.check(force=True) == ["modified: README.md (in the repository)"]
    (repo / "pkg" / "mod.py").unlink()
    assert guard.check() == ["deleted: pkg/mod.py (in the repository)"]
    (repo / "empty" / "deeper").mkdir(parents=True)
    assert guard.check() == ["left behind: empty/ (an empty folder, in the repository)"]
    # caches are no leftovers; a new entry of a watched outside folder is
    (repo / "pkg" / "__pycache__").mkdir()
    (repo / "pkg" / "__pycache__" / "mod.cpython-311.pyc").write_bytes(b"pyc")
    assert guard.check(force=True) == []
    (outside / ".mat").write_bytes(b"MAT")
    assert guard.check() == [f"left behind: {outside / '.mat'}"]


def test_a_test_writing_into_the_tree_fails_and_one_writing_into_tmp_path_passes(repo):
    (repo / "conftest.py").write_text(
        textwrap.dedent(
            f"""
            import importlib.util

            _spec = importlib.util.spec_from_file_location("_suite", {str(CONFTEST)!r})
            _suite = importlib.util.module_from_spec(_spec)
            _spec.loader.exec_module(_suite)
            _tree_guard = _suite._tree_guard
            _no_leftovers = _suite._no_leftovers
            _no_leftovers_in_module = _suite._no_leftovers_in_module
            """
        )
    )
    (repo / "pytest.ini").write_text("[pytest]\n")
    tests = repo / "tests"
    tests.mkdir()
    (tests / "test_writes.py").write_text(
        textwrap.dedent(
            """
            from pathlib import Path

            ROOT = Path(__file__).resolve().parents[1]

            def test_into_its_tmp_path(tmp_path):
                (tmp_path / "run.mat").write_bytes(b"MAT")

            def test_into_the_tree():
                (ROOT / "out").mkdir()
                (ROOT / "out" / "report.html").write_text("<html>")

            def test_after_it(tmp_path):
                pass

            def test_into_the_machines_temporary_folder():
                import os, tempfile
                assert tempfile.gettempdir() != os.environ["WORKBENCH_TESTS_SYSTEM_TMP"]
                with tempfile.NamedTemporaryFile(delete=False) as f:  # the session's: no leftover
                    f.write(b"kept in the session's folder")
                leak = Path(os.environ["WORKBENCH_TESTS_SYSTEM_TMP"]) / os.environ["LEAK_NAME"]
                leak.write_text("a path named by the test itself")
            """
        )
    )
    _git(repo, "add", "-A")
    _git(repo, "commit", "-q", "-m", "tests")
    # the inner session's "machine temporary folder" is one of this test's own: a file made
    # in the real /tmp would be seen by the guards of the other workers running meanwhile
    system_tmp = (repo.parent / "machine-tmp").resolve()
    system_tmp.mkdir()
    leak = system_tmp / "leak.txt"
    done = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "no:xdist"],
        cwd=repo,
        capture_output=True,
        text=True,
        timeout=300,
        env={
            **{k: v for k, v in os.environ.items() if k != "WORKBENCH_TESTS_SHARED_TMP"},
            "LEAK_NAME": leak.name,
            "WORKBENCH_TESTS_SYSTEM_TMP": str(system_tmp),  # watched: it is this test's own
        },
    )
    leaked = leak.exists()
    out = done.stdout + done.stderr
    assert done.returncode == 1, out
    assert leaked and "4 passed, 2 errors" in out, out
    assert "test_into_the_machines_temporary_folder left files outside its temporary" in out
    assert f"left behind: {leak}" in out, out
    assert "ERROR at teardown of test_into_the_tree" in out, out
    assert "tests/test_writes.py::test_into_the_tree left files outside its temporary" in out
    assert "left behind: out/ (in the repository)" in out, out
