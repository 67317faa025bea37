"""The ``workbench`` command line: one entry point, one module per subcommand.

Each subcommand lives in ``workbench/cli/<name>.py`` and provides
``register(subparsers)``, which adds its parser and sets ``func`` to a
function ``run(args) -> int``. Bad input is one line on stderr and exit code 2.
"""

from __future__ import annotations

import signal
import sys

# Started as the program (``workbench ...`` or ``python -m workbench.cli``, whose argv[0]
# is "-m" while this package loads)? Then Ctrl-C and SIGTERM are recorded from here on,
# before anything else is imported, and main() acts on one that came before it started.
_early: list[int] = []
if sys.argv and (sys.argv[0] == "-m" or sys.argv[0].rsplit("/", 1)[-1] == "workbench"):
    for _s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(_s, lambda signum, frame: _early.append(signum))

import argparse  # noqa: E402
import contextlib  # noqa: E402
import importlib  # noqa: E402
import os  # noqa: E402
from collections.abc import Sequence  # noqa: E402

from .. import interrupt, threads  # noqa: E402
from ..errors import OptionError, RunFailure  # noqa: E402

__all__ = ["main", "entry", "build_parser"]

#: Subcommand modules, in the order ``workbench --help`` lists them.
SUBCOMMANDS = [
    "model",
    "loop",
    "design",
    "simulate",
    "run",
    "reproduce",
    "fmu",
    "rig",
    "sweep",
    "mimo",
    "monitor",
]


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``workbench`` with every available subcommand."""
    parser = _Parser(
        prog="workbench",
        description="Model the heated rod (MIDR), design its inner loop and ILC, and run "
        "trials against a model, the PDE or an FMU. Every command takes --json.",
    )
    from .. import __version__

    parser.add_argument("--version", action="version", version=f"workbench {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name in SUBCOMMANDS:
        try:
            module = importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"{__name__}.{name}":
                continue  # not built yet
            raise
        module.register(sub)
    return parser


def _failures() -> tuple[type[BaseException], ...]:
    """Exception classes whose message is one line for the user (exit code 1)."""
    classes: list[type[BaseException]] = [RunFailure]
    try:
        from ..fmu.errors import FmuRuntimeError
    except ImportError:  # pragma: no cover - the FMU layer is optional for the CLI
        pass
    else:
        classes.append(FmuRuntimeError)
    return tuple(classes)


def _say(command: str, message: str) -> None:
    """One line on stderr (newlines of a message folded, so it stays one line)."""
    line = " ".join(str(message).split()) or "(no message)"
    try:
        sys.stderr.write(f"workbench {command}: error: {line}\n")
        sys.stderr.flush()
    except (OSError, ValueError):  # no stderr (closed, full): the exit code says it
        pass


def _refuse_nul(words: list[str]) -> None:
    """No file name or value holds a NUL byte: refuse one, naming its option (exit 2)."""
    for i, word in enumerate(words):
        if "\0" in word:
            if word.startswith("--"):
                option = word.partition("=")[0]
            elif i and words[i - 1].startswith("-"):
                option = words[i - 1]
            else:
                option = f"argument {i + 1}"
            value = word.partition("=")[2] if word.startswith("--") else word
            sys.stderr.write(
                f"workbench: error: {option} must be a text without NUL bytes, got {value!r}\n"
            )
            raise SystemExit(2)


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``workbench``; return the exit code.

    0 ok, 1 failure of the work, 2 bad input, 130 Ctrl-C, 143 SIGTERM. Ctrl-C
    and SIGTERM are honoured from the first moment (also while the subcommands
    and their libraries are being imported) and end in one line, never a traceback.
    """
    # first, before any heavy import: SIGTERM (``kill``, ``timeout``) is handled like
    # Ctrl-C (plants stop, results are kept) and both become the exit codes of the shell
    interrupt.reset()  # nothing of an earlier main() in this process carries over
    previous = interrupt.install()
    words = list(sys.argv[1:] if argv is None else argv)
    command = next((w for w in words if not w.startswith("-")), "?")
    try:
        if _early:  # a signal while this package loaded
            interrupt.request(_early[-1])
            _early.clear()
            interrupt.check()
        _refuse_nul(words)
        parser = build_parser()
        args = parser.parse_args(argv)
        command = args.command
        return _run(args)
    except KeyboardInterrupt:
        signame = interrupt.last_signal().name
        with contextlib.suppress(OSError, ValueError):
            sys.stderr.write(
                f"workbench {command}: interrupted ({signame}); results so far are kept\n"
            )
        return interrupt.exit_code()
    except Exception as exc:  # building the parser itself failed: a bug, in one line
        if os.environ.get("WORKBENCH_DEBUG"):
            raise
        _say(command, f"internal error ({type(exc).__name__}: {exc}); please report it")
        return 1
    finally:
        interrupt.restore(previous)
        interrupt.reset()  # a library user's next run starts clean (the code is returned)


def entry() -> None:
    """The ``workbench`` program: :func:`main`, then exit with its code.

    After Ctrl-C or SIGTERM the process ends with ``os._exit`` once the exit
    handlers have run and the output is flushed: CPython kills itself with SIGINT
    at exit (exit status -2, not 130 or 143) when a KeyboardInterrupt went through
    code that a C extension ran while being imported, even one that was handled.
    """
    code = main()
    if code in (130, 143):
        import atexit

        atexit._run_exitfuncs()  # what a normal exit runs (temporary folders, finalizers)
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        os._exit(code)
    raise SystemExit(code)


def _run(args: argparse.Namespace) -> int:
    try:
        threads.apply()  # the BLAS threading policy (workbench/threads.py), before any work
        return int(args.func(args) or 0)
    except OptionError as exc:
        _say(args.command, exc.as_flag())
        return 2
    except _failures() as exc:
        _say(args.command, str(exc))
        return 1
    except BrokenPipeError:  # the reader went away (``workbench ... | head``)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except MemoryError:
        _say(args.command, "out of memory: make the problem smaller (see --help for the bounds)")
        return 1
    except OSError as exc:  # a file system failure the command did not name itself
        where = f" ({exc.filename})" if getattr(exc, "filename", None) else ""
        _say(args.command, f"{exc.strerror or exc}{where}")
        return 1
    except Exception as exc:  # the one safety net: a bug, said in one line
        if os.environ.get("WORKBENCH_DEBUG"):
            raise
        _say(
            args.command,
            f"internal error ({type(exc).__name__}: {exc}); please report it with the "
            "command (WORKBENCH_DEBUG=1 shows the traceback)",
        )
        return 1


if __name__ == "__main__":  # pragma: no cover
    entry()
