"""The ``workbench`` command line: one entry point, one module per subcommand.

Each subcommand lives in ``workbench/cli/<name>.py`` and provides
``register(subparsers)``, which adds its parser and sets ``func`` to a
function ``run(args) -> int``. :func:`build_parser` then gives every command
the shared mechanisms of :mod:`._parser` (one-line refusals with the closest
valid name, ranges said by the option's own check, ``--quiet``). Bad input is
one line on stderr and exit code 2.

Ctrl-C and SIGTERM: recorded from the package's first line
(:mod:`workbench.core.startup`), acknowledged at once on stderr ("interrupted
(SIGINT), stopping ..."), and the command ends on the same line ("stopped;
results so far are kept") with exit code 130 or 143, never a traceback. A long
command says "starting ..." before it loads its libraries; ``--quiet`` leaves
only errors.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys
import warnings
from collections.abc import Iterator, Sequence

from ..core import interrupt, threads
from ..core import startup as _startup
from ..core.errors import OptionError, RunFailure
from ..runner import progress
from ._parser import Parser, commands, finish, listing, reached, unparsed

__all__ = ["main", "entry", "build_parser"]

#: Subcommand modules, in the order ``workbench --help`` lists them.
SUBCOMMANDS = [
    "model",
    "loop",
    "design",
    "simulate",
    "run",
    "reproduce",
    "salvage",
    "fmu",
    "rig",
    "sweep",
    "mimo",
    "monitor",
]

#: Commands done in about a second: no "starting ..." line before their result.
QUICK = ("model", "loop", "rig drivers")

#: Commands whose steps are a word of their own (``workbench fmu export``).
_STEPPED = ("fmu", "rig", "mimo")


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``workbench`` with every available subcommand."""
    parser = Parser(
        prog="workbench",
        description="Model the heated rod (MIDR), design its inner loop and ILC, and run "
        "trials against a model, the PDE, an FMU or a rig.",
    )
    from ..core.version import __version__

    parser.add_argument("--version", action="version", version=f"workbench {__version__}")
    parser.add_argument(
        "--quiet",
        "-q",
        action="store_true",
        default=argparse.SUPPRESS,
        help="no progress lines on stderr (errors are still said)",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    for name in SUBCOMMANDS:
        try:
            module = importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"{__name__}.{name}":
                continue  # not built yet
            raise
        module.register(sub)
    finish(parser)
    plain = [" ".join(p) for p, c in commands(parser) if "--json" not in c._option_string_actions]
    parser.description = (
        (parser.description or "")
        + " Every command takes --quiet and --json"
        + (f" (but {', '.join(plain)})." if plain else ".")
    )
    return parser


def _command_of(words: list[str]) -> str:
    """The command the words name (``simulate``, ``fmu export``), read before parsing."""
    options = words[: words.index("--")] if "--" in words else words
    for i, word in enumerate(options):
        if not word.startswith("-"):
            step = options[i + 1] if i + 1 < len(options) else "-"
            return f"{word} {step}" if word in _STEPPED and not step.startswith("-") else word
    return ""


def _flagged(words: list[str], *flags: str) -> bool:
    """Whether one of ``flags`` is among the options of ``words`` (before a ``--``)."""
    options = words[: words.index("--")] if "--" in words else words
    return any(w in flags for w in options)


def _failures() -> tuple[type[BaseException], ...]:
    """Exception classes whose message is one line for the user (exit code 1)."""
    classes: list[type[BaseException]] = [RunFailure]
    try:
        from ..fmi.errors import FmuRuntimeError
    except ImportError:  # pragma: no cover - the FMU layer is optional for the CLI
        pass
    else:
        classes.append(FmuRuntimeError)
    return tuple(classes)


def _say(command: str, message: str) -> None:
    """One line on stderr (newlines of a message folded, so it stays one line)."""
    line = " ".join(str(message).split()) or "(no message)"
    progress.notice(f"workbench {command}: error: {line}")


def _refuse_nul(words: list[str]) -> bool:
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
            progress.notice(
                f"workbench: error: {option} must be a text without NUL bytes, got {value!r}"
            )
            return True
    return False


@contextlib.contextmanager
def _warnings_as_lines(command: str) -> Iterator[None]:
    """A warning is one line that names the command (shown with ``--quiet`` too).

    For the program only: a caller of :func:`main` keeps its own warning machinery.
    """

    def show(message, category, filename, lineno, file=None, line=None):  # noqa: ANN001
        text = " ".join(str(message).split())
        progress.notice(f"workbench {command or '?'}: warning: {text}")

    previous = warnings.showwarning
    warnings.showwarning = show  # type: ignore[assignment]
    try:
        yield
    finally:
        warnings.showwarning = previous


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``workbench``; return the exit code.

    0 ok, 1 failure of the work, 2 bad input, 130 Ctrl-C, 143 SIGTERM. Ctrl-C
    and SIGTERM are honoured from the first moment (also while the subcommands
    and their libraries are being imported), acknowledged at once, and end in
    one line, never a traceback.
    """
    # first, before any heavy import: SIGTERM (``kill``, ``timeout``) is handled like
    # Ctrl-C (plants stop, results are kept) and both become the exit codes of the shell
    interrupt.reset()  # nothing of an earlier main() in this process carries over
    previous = interrupt.install()
    words = list(sys.argv[1:] if argv is None else argv)
    command = _command_of(words)
    unraisable = sys.unraisablehook
    sys.unraisablehook = interrupt.unraisable_hook(unraisable)
    try:
        with progress.console(quiet=_flagged(words, "--quiet", "-q")) as console:
            label = f"workbench {command}: " if command else "workbench: "

            def acknowledge(signum: object) -> None:
                name = getattr(signum, "name", signum)
                console.hold(f"{label}interrupted ({name}), stopping ...")

            lines = _warnings_as_lines(command) if argv is None else contextlib.nullcontext()
            with interrupt.announcing(acknowledge), lines:
                return _main(words, command, console, program=argv is None)
    finally:
        sys.unraisablehook = unraisable
        interrupt.restore(previous)
        interrupt.reset()  # a library user's next run starts clean (the code is returned)


def _main(words: list[str], command: str, console: progress.Console, program: bool) -> int:
    """:func:`main` inside its console: parse, run, end an interrupt on its line."""
    try:
        if _startup.early:  # a signal while the package loaded
            interrupt.request(_startup.early[-1])
            _startup.early.clear()
            interrupt.check()
        if _refuse_nul(words):
            return 2
        if program and _starts(command, words):  # the program: within its first second
            console.hold(f"workbench {command}: starting ...")
        with interrupt.deferred():  # no interrupt inside an extension's import: after it
            parser = build_parser()
        try:
            args = parser.parse_args(words)
        except SystemExit as exc:  # refused (2, said in one line) or --help, --version (0)
            return exc.code if isinstance(exc.code, int) else 2
        leaf, complete = reached(parser, args)
        if not complete:  # ``workbench`` or ``workbench fmu`` alone: what it takes
            sys.stdout.write(listing(leaf))
            return 0
        command = getattr(args, "_command", None) or args.command
        code = _run(args, leaf)
        console.complete("stopped" if interrupt.requested() else "")  # a line left open
        return code
    except KeyboardInterrupt:
        signame = interrupt.last_signal().name
        if not console.complete("stopped; results so far are kept"):
            label = f"workbench {command}" if command else "workbench"
            console.notice(f"{label}: interrupted ({signame}); results so far are kept")
        return interrupt.exit_code()
    except Exception as exc:  # building the parser itself failed: a bug, in one line
        if os.environ.get("WORKBENCH_DEBUG"):
            raise
        _say(command, f"internal error ({type(exc).__name__}: {exc}); please report it")
        return 1


def _starts(command: str, words: list[str]) -> bool:
    """Whether ``command`` says "starting ..." first: a command that takes its time."""
    if not command or _flagged(words, "-h", "--help", "--version", "--quiet", "-q"):
        return False
    name = command.partition(" ")[0]
    if name not in SUBCOMMANDS or (name in _STEPPED and " " not in command):
        return False
    return command not in QUICK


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

        with interrupt.deferred():  # a second Ctrl-C does not cut the clean-up short
            atexit._run_exitfuncs()  # what a normal exit runs (temporary folders, finalizers)
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        os._exit(code)
    raise SystemExit(code)


def _run(args: argparse.Namespace, leaf: argparse.ArgumentParser) -> int:
    command = getattr(args, "_command", None) or args.command
    try:
        threads.apply()  # the BLAS threading policy (workbench/threads.py), before any work
        return int(args.func(args) or 0)
    except OptionError as exc:
        _say(command, exc.as_flag())
        return 2
    except _failures() as exc:
        _say(command, str(exc))
        return 1
    except BrokenPipeError:  # the reader went away (``workbench ... | head``)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except MemoryError:
        _say(command, "out of memory: make the problem smaller (see --help for the bounds)")
        return 1
    except OSError as exc:  # a file system failure the command did not name itself
        where = f" ({exc.filename})" if getattr(exc, "filename", None) else ""
        _say(command, f"{exc.strerror or exc}{where}")
        return 1
    except Exception as exc:  # the one safety net: a bug, said in one line
        if interrupt.requested():  # the interrupt's own doing: a KeyboardInterrupt raised in
            # an extension's import surfaces as its ImportError ("initialization failed")
            raise KeyboardInterrupt from exc
        refusal = unparsed(leaf, args)  # a number no check read: the bad input, not a bug
        if refusal is not None:
            _say(command, refusal)
            return 2
        if os.environ.get("WORKBENCH_DEBUG"):
            raise
        _say(
            command,
            f"internal error ({type(exc).__name__}: {exc}); please report it with the "
            "command (WORKBENCH_DEBUG=1 shows the traceback)",
        )
        return 1


if __name__ == "__main__":  # pragma: no cover
    entry()
