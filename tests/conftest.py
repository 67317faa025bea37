"""Suite-wide setup: the BLAS threading policy, and a guard that no test leaves a file behind.

The commands apply the workbench's BLAS threading policy (workbench/threads.py)
before their work; the tests run the same computations in-process, so they run
under the same policy (through threadpoolctl, no environment variable): with
OpenBLAS's default of one thread per core, a loaded 2-core machine runs some of
them twenty times slower.

The guard (``_no_leftovers``, autouse, every test) fails a test that leaves a
file in the repository's working tree (untracked, ignored or modified, against a
snapshot taken when the session starts) or a new entry in the current
directory, the home directory, ``/`` or the machine's temporary folder. Tests
write into their ``tmp_path``; ``tempfile`` and everything a test starts write
into the session's own temporary folder (``TMPDIR``, made when the session
starts and removed when it ends), so that a new entry of the machine's
temporary folder is a path some test named itself. Where that folder is shared
with other jobs, ``WORKBENCH_TESTS_SHARED_TMP=1`` leaves it unwatched.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

from workbench.core import threads

# tool caches: their appearance or growth is not a test's leftover
CACHES = frozenset(
    {"__pycache__", ".pytest_cache", ".mypy_cache", ".ruff_cache", ".benchmarks", ".hypothesis"}
)
# what libraries create in a home directory (pip, matplotlib, dask: caches and configs)
HOME_CACHES = frozenset({".cache", ".config", ".local"})
#: Set by the session for its workers (xdist) and for the sessions its tests start: the
#: machine's temporary folder, from before TMPDIR pointed at the session's own.
SYSTEM_TMP_VAR = "WORKBENCH_TESTS_SYSTEM_TMP"
SYSTEM_TMP = Path(os.environ.get(SYSTEM_TMP_VAR) or tempfile.gettempdir()).resolve()
SESSION_TMP_PREFIX = "workbench-tests-"


def pytest_configure(config: pytest.Config) -> None:
    """The session's own temporary folder, the ``TMPDIR`` of every test and process."""
    if os.environ.get(SYSTEM_TMP_VAR):
        return  # a worker of this session, or a session a test started: theirs is set
    private = Path(tempfile.mkdtemp(prefix=SESSION_TMP_PREFIX, dir=SYSTEM_TMP))
    config.stash[_SESSION_TMP] = (private, os.environ.get("TMPDIR"))
    os.environ[SYSTEM_TMP_VAR] = str(SYSTEM_TMP)
    os.environ["TMPDIR"] = str(private)
    tempfile.tempdir = None  # gettempdir() looks again


def pytest_unconfigure(config: pytest.Config) -> None:
    made = config.stash.get(_SESSION_TMP, None)
    if made is None:
        return
    private, before = made
    shutil.rmtree(private, ignore_errors=True)
    os.environ.pop(SYSTEM_TMP_VAR, None)
    if before is None:
        os.environ.pop("TMPDIR", None)
    else:
        os.environ["TMPDIR"] = before
    tempfile.tempdir = None


_SESSION_TMP = pytest.StashKey[tuple[Path, "str | None"]]()


def _ignored_outside(folder: Path, name: str) -> bool:
    """An entry of a watched outside folder that is not a test's leftover."""
    if folder == Path.home().resolve():
        return name in HOME_CACHES
    if folder == SYSTEM_TMP:  # pytest's own base folders and this session's (or a worker's)
        return name.startswith(("pytest-of-", SESSION_TMP_PREFIX))
    return False


def _is_cache(name: str) -> bool:
    return name in CACHES or name.endswith(".egg-info")


def _stat(path: str) -> tuple[int, int]:
    try:
        st = os.lstat(path)
    except OSError:
        return (-1, -1)
    return (st.st_mtime_ns, st.st_size)


class TreeGuard:
    """Snapshots of a git working tree and of a few directories outside it, and their diff.

    Two tiers keep it cheap. ``quick()`` stats the tree's directories and the
    watched outside ones (well under a millisecond): a file created, removed or
    renamed changes its directory's mtime. Only then, and at the end of each module
    (a file overwritten in place changes no directory), ``full()`` asks git for the
    untracked, ignored and modified paths and stats them.

    Parameters
    ----------
    root : Path
        The top of the git working tree.
    outside : list of Path
        Directories outside the tree whose new top-level entries are leftovers.
    """

    def __init__(self, root: Path, outside: list[Path]) -> None:
        self.root = root
        self.outside = [p for p in dict.fromkeys(outside) if not p.is_relative_to(root)]
        self.ignored: set[str] = set()
        self.state = self.full()
        self.watch = self._walk()
        self.dirs = self.quick()

    def quick(self) -> dict[str, tuple[int, int]]:
        """mtime of every watched directory: a stat each, no listing."""
        return {path: _stat(path) for path in self.watch}

    def _walk(self) -> list[str]:
        """The directories to watch: the tree's and the outside ones.

        Caches and ``.git`` are pruned; an ignored folder is watched, not entered
        (what changes deeper in it is found by the module's full comparison).
        """
        out = [str(p) for p in self.outside]
        for top, dirs, _files in os.walk(self.root):
            out.append(top)
            keep = []
            for d in dirs:
                path = os.path.join(top, d)
                if d == ".git" or _is_cache(d):
                    continue
                if path in self.ignored:
                    out.append(path)
                else:
                    keep.append(d)
            dirs[:] = keep
        return out

    def full(self) -> dict[str, tuple]:
        """Every path git does not see as clean, with its status and stat; outside entries."""
        cmd = ["git", "--no-optional-locks", "-C", str(self.root), "status", "--porcelain=v1"]
        cmd += ["-z", "--untracked-files=all", "--ignored=matching"]
        fields = subprocess.run(cmd, capture_output=True, check=True, timeout=120).stdout
        state: dict[str, tuple] = {}
        self.ignored = set()
        items = iter(fields.split(b"\0"))
        for item in items:
            if not item:
                continue
            code, rel = item[:2].decode(), os.fsdecode(item[3:])
            if code[0] in "RC":
                next(items, None)  # the old name of a rename or copy
            if any(_is_cache(part) for part in rel.rstrip("/").split("/")):
                continue
            path = os.path.join(self.root, rel.rstrip("/"))
            if os.path.isdir(path) and not os.path.islink(path):
                if code == "!!":
                    self.ignored.add(path)
                state[rel] = (code, _tree(path))
            else:
                state[rel] = (code, _stat(path))
        for folder in self.outside:
            try:
                names = os.listdir(folder)
            except OSError:
                continue
            for name in names:
                if not _ignored_outside(folder, name):
                    state[os.path.join(folder, name)] = ("outside",)
        return state

    def check(self, force: bool = False) -> list[str]:
        """What changed since the last check, one line per path; the snapshot moves on."""
        dirs = self.quick()
        if not force and dirs == self.dirs:
            return []
        before, self.state = self.state, self.full()
        watched, self.watch = set(self.watch), self._walk()
        self.dirs = self.quick()
        lines = []
        # new folders git does not show (empty ones): the topmost of each
        fresh = {d for d in self.watch if d not in watched}
        for d in sorted(fresh):
            rel = os.path.relpath(d, self.root) + "/"
            if os.path.dirname(d) in fresh or rel.startswith("../"):
                continue
            if not any(k.startswith(rel) for k in self.state):
                lines.append(f"left behind: {rel} (an empty folder, in the repository)")
        for path in sorted(self.state.keys() | before.keys()):
            old, new = before.get(path), self.state.get(path)
            if old == new or (new is None and old is not None and old[0] == "outside"):
                continue  # an entry outside that something else removed is no leftover
            if new is None:
                what = "removed" if old and old[0] in ("??", "!!") else "restored to HEAD"
            elif old is None:
                what = {" D": "deleted", " M": "modified"}.get(new[0], "left behind")
            else:
                what = "modified"
            shown = path if path.isprintable() else repr(path)
            where = shown if os.path.isabs(path) else f"{shown} (in the repository)"
            lines.append(f"{what}: {where}")
        return lines


def _tree(path: str) -> tuple:
    """Stat of every file and folder below a folder (caches and virtual environments pruned)."""
    if os.path.exists(os.path.join(path, "pyvenv.cfg")):
        return (_stat(path),)
    out = []
    for top, dirs, files in os.walk(path):
        dirs[:] = sorted(d for d in dirs if not _is_cache(d))
        out.append((top, _stat(top)))
        out += [(f, _stat(os.path.join(top, f))) for f in sorted(files)]
    return tuple(out)


def _top(config: pytest.Config) -> Path | None:
    try:
        out = subprocess.run(
            ["git", "-C", str(config.rootpath), "rev-parse", "--show-toplevel"],
            capture_output=True,
            check=True,
            text=True,
            timeout=60,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None  # not a git checkout (an unpacked sdist): nothing to compare with
    return Path(out).resolve()


@pytest.fixture(scope="session")
def _tree_guard(pytestconfig: pytest.Config) -> TreeGuard | None:
    """The session's snapshot, taken before the first test runs."""
    top = _top(pytestconfig)
    if top is None:
        return None
    outside = [Path.cwd().resolve(), Path.home().resolve(), Path("/")]
    if os.environ.get("WORKBENCH_TESTS_SHARED_TMP") != "1":
        outside.append(SYSTEM_TMP)
    return TreeGuard(top, outside)


def _fail(lines: list[str], who: str) -> None:
    note = ""
    if os.environ.get("PYTEST_XDIST_WORKER"):
        note = (
            "\n(tests run in parallel: if the test named here did not write it, one running at"
            " the same time on another worker did; that one fails too)"
        )
    pytest.fail(
        f"{who} left files outside its temporary folders (use tmp_path):\n  "
        + "\n  ".join(lines)
        + note,
        pytrace=False,
    )


@pytest.fixture(scope="module", autouse=True)
def _no_leftovers_in_module(_tree_guard: TreeGuard | None, request) -> Iterator[None]:
    """At the end of a module, the full comparison (files overwritten in place)."""
    yield
    if _tree_guard is not None:
        lines = _tree_guard.check(force=True)
        if lines:
            _fail(lines, f"a test of {request.node.nodeid}")


@pytest.fixture(autouse=True)
def _no_leftovers(
    _tree_guard: TreeGuard | None, _no_leftovers_in_module, request
) -> Iterator[None]:
    """After each test, the cheap comparison, and the full one if a directory changed."""
    yield
    if _tree_guard is not None:
        lines = _tree_guard.check()
        if lines:
            _fail(lines, request.node.nodeid)


# the per-test limit of pyproject's ``timeout`` for a test marked slow (pytest-timeout)
SLOW_TIMEOUT = 1500
GUARDS = ("_tree_guard", "_no_leftovers_in_module")


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Slow tests get SLOW_TIMEOUT; tests that share a module's fixture share a worker.

    A module- or class-scoped fixture is built once per worker that runs a test
    using it: under ``--dist loadgroup`` the ``xdist_group`` of the module keeps
    those tests on one worker, so an expensive one (a whole ``reproduce``) is built
    once, not once per core.
    """
    for item in items:
        if item.get_closest_marker("slow") and not item.get_closest_marker("timeout"):
            item.add_marker(pytest.mark.timeout(SLOW_TIMEOUT))
        info = getattr(item, "_fixtureinfo", None)
        if info is None or item.get_closest_marker("xdist_group"):
            continue
        shared = [
            name
            for name, defs in info.name2fixturedefs.items()
            if defs and defs[-1].scope in ("class", "module", "package") and name not in GUARDS
        ]
        if shared:
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::", 1)[0]))


@pytest.fixture(scope="session", autouse=True)
def _blas_policy():
    threads.apply()
    yield
