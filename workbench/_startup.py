"""The first lines of the ``workbench`` program: Ctrl-C and SIGTERM recorded from here on.

``workbench/__init__.py`` imports this module before anything else. When this
process is the command line (the ``workbench`` script, or ``python -m
workbench.cli``), SIGINT and SIGTERM are recorded here, not acted on, until
:func:`workbench.cli.main` takes over a few milliseconds later and ends the
command with one line and exit code 130 or 143 for a signal that came while the
package loaded. Before this, only the interpreter's own start-up runs (``site``
and the ``.pth`` files of the environment), where Python handles a signal itself.
A library user's process (``import workbench``) is left alone.

Only modules built into the interpreter are imported here.
"""

import _signal  # type: ignore[import-not-found]  # built in; typeshed has no stub
import sys

__all__ = ["early", "is_program"]

#: Signals that came before the command line took over, in order.
early: list[int] = []


def is_program() -> bool:
    """Whether this process is the ``workbench`` command line (not a library user)."""
    argv0 = sys.argv[0] if sys.argv else ""
    name = argv0.replace("\\", "/").rsplit("/", 1)[-1].lower()
    if name.removesuffix(".exe").removesuffix("-script.py") == "workbench":
        return True
    words = iter(list(getattr(sys, "orig_argv", []))[1:])
    for word in words:  # the interpreter's options, up to what it runs
        if word in ("-X", "-W"):
            next(words, None)
        elif word.startswith("-m"):
            module = word[2:] or next(words, "")
            return module in ("workbench.cli", "workbench.cli.__main__")
        elif word == "-c" or word == "-" or not word.startswith("-"):
            return False
    return False


def _record(signum: int, frame: object) -> None:
    early.append(signum)


if is_program():
    for _s in (_signal.SIGINT, _signal.SIGTERM):
        _signal.signal(_s, _record)
