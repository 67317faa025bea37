"""The ``workbench`` command line: one entry point, one module per subcommand.

Each subcommand lives in ``workbench/cli/<name>.py`` and provides
``register(subparsers)``, which adds its parser and sets ``func`` to a
function ``run(args) -> int``. Bad input is one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

from .. import interrupt
from ..errors import OptionError, RunFailure

__all__ = ["main", "build_parser"]

#: Subcommand modules, in the order ``workbench --help`` lists them.
SUBCOMMANDS = ["model", "loop", "design", "simulate", "reproduce", "fmu", "mimo"]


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


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``workbench``; return the exit code (0 ok, 1 failure, 2 bad input, 130 interrupted)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    # SIGTERM (``kill``, ``timeout``) is handled like Ctrl-C: plants stop, results are kept.
    interrupt.clear()
    previous = interrupt.install()
    try:
        return int(args.func(args) or 0)
    except OptionError as exc:
        sys.stderr.write(f"workbench {args.command}: error: {exc.as_flag()}\n")
        return 2
    except _failures() as exc:
        sys.stderr.write(f"workbench {args.command}: error: {exc}\n")
        return 1
    except BrokenPipeError:  # the reader went away (``workbench ... | head``)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:
        sys.stderr.write(f"workbench {args.command}: interrupted; results so far are kept\n")
        return 130
    finally:
        interrupt.restore(previous)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
