"""What the command-line tests share: no test of bad paths may write outside its folders."""

from __future__ import annotations

import builtins
import os
import tempfile
from pathlib import Path

import pytest


class WriteGuard:
    """Opens for writing outside ``roots`` are refused (PermissionError) and recorded.

    A command that would write where it must not (``/.mat`` for ``--mat=/``) shows as a
    recorded attempt, and the file is never made.
    """

    def __init__(self, roots: list[Path]) -> None:
        self.roots = [os.path.realpath(r) for r in roots]
        self.attempts: list[str] = []

    def allows(self, path: object) -> bool:
        if isinstance(path, int):
            return True  # a descriptor: opened through a checked path already
        full = os.path.realpath(os.fsdecode(path))  # type: ignore[arg-type]
        return any(full == r or full.startswith(r.rstrip(os.sep) + os.sep) for r in self.roots)

    def refuse(self, path: object) -> None:
        self.attempts.append(os.fsdecode(path))  # type: ignore[arg-type]
        raise PermissionError(13, "refused by the test's write guard", os.fsdecode(path))  # type: ignore[arg-type]


def _install(monkeypatch, roots: list[Path]) -> WriteGuard:
    guard = WriteGuard(roots)
    real_open, real_os_open = builtins.open, os.open

    def guarded_open(file, mode="r", *args, **kwargs):  # noqa: ANN001
        if any(c in mode for c in "wax+") and not guard.allows(file):
            guard.refuse(file)
        return real_open(file, mode, *args, **kwargs)

    def guarded_os_open(path, flags, *args, **kwargs):  # noqa: ANN001
        writing = flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_TRUNC)
        if writing and not guard.allows(path):
            guard.refuse(path)
        return real_os_open(path, flags, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", guarded_open)
    monkeypatch.setattr(os, "open", guarded_os_open)
    return guard


@pytest.fixture
def write_guard(monkeypatch, tmp_path) -> WriteGuard:
    """Writes allowed in the test's own folder, the temporary folder of libraries (an FMU
    unpacked), their caches and ``/dev``; anything else refused and recorded."""
    home = Path.home()
    roots = [tmp_path, Path(tempfile.gettempdir()), home / ".cache", home / ".config"]
    return _install(monkeypatch, [*roots, Path("/dev")])


@pytest.fixture
def strict_write_guard(monkeypatch, tmp_path) -> WriteGuard:
    """Writes allowed in the test's own folder only."""
    return _install(monkeypatch, [tmp_path])
