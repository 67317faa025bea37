"""The parsers of ``workbench``: every refusal one line that names the argument and says
what is accepted, with the closest valid name for a misspelling.

Every parser of the command line is a :class:`Parser` (subcommands and their steps
inherit the class), and :func:`finish` walks the tree once every subcommand has
registered, so that each command gets the same mechanisms without doing anything:

* a misspelt command, option or choice is refused with what this command accepts
  and the closest valid name (``no option --trails (did you mean --trials?)``,
  ``--design must be one of hinf-bounded, proposed, got 'proposd' (did you mean
  proposed?)``);
* a number that does not parse (``--trials ten``) is handed, as :class:`Unparsed`,
  to the option's own check, which refuses it with its range (``--trials must be an
  integer from 1 to 100000, got 'ten'``): the range is said where it is checked;
* a ``type=`` check that raises :class:`~workbench.errors.OptionError` (the output
  paths of :mod:`._common`) is reported under the flag the user typed;
* every command takes ``--quiet`` and knows its own name (``fmu export``), and a
  command given without its step (``workbench``, ``workbench mimo``) lists its steps.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator, Sequence
from typing import Any

from ..errors import OptionError, closest
from ..progress import notice

__all__ = ["Parser", "Unparsed", "finish", "walk", "commands", "reached", "unparsed", "listing"]


class Unparsed(str):
    """A text a numeric option could not read (``ten`` for ``--trials``).

    It reaches the option's own check as it is, which refuses it with the allowed
    range; ``kind`` (``an integer``, ``a number``) is the fallback's words if no
    check says more (:func:`unparsed`).
    """

    kind: str = "a number"


def _flag(action: argparse.Action) -> str:
    """How the user names an argument: its long flag, or the metavar of a positional."""
    if action.option_strings:
        long = [s for s in action.option_strings if s.startswith("--")]
        return (long or list(action.option_strings))[0]
    return str(action.metavar or action.dest)


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose refusals are one line (exit 2) that help the user on."""

    def error(self, message: str) -> None:  # type: ignore[override]
        text = " ".join(str(message).split())
        if text.startswith("argument "):  # "argument --trials: expected one argument"
            text = text.removeprefix("argument ")
        notice(f"{self.prog}: error: {text}")
        raise SystemExit(2)

    def _get_value(self, action: argparse.Action, arg_string: str) -> Any:
        convert = self._registry_get("type", action.type, action.type)
        if not callable(convert):
            return super()._get_value(action, arg_string)
        try:
            return convert(arg_string)
        except OptionError as exc:  # a check of its own (an output path): under this flag
            raise argparse.ArgumentError(
                None, f"{_flag(action)} must be {exc.allowed}, got {exc.value!r}{exc._hint()}"
            ) from None
        except argparse.ArgumentTypeError as exc:
            raise argparse.ArgumentError(None, f"{_flag(action)}: {exc}") from None
        except OSError as exc:  # a path the system refuses to look at (a name too long)
            why = exc.strerror or type(exc).__name__
            raise argparse.ArgumentError(None, f"{_flag(action)} {arg_string!r}: {why}") from None
        except (TypeError, ValueError):  # not a number: the option's own check says the range
            text = Unparsed(arg_string)
            text.kind = "an integer" if convert is int else "a number"
            return text

    def _check_value(self, action: argparse.Action, value: Any) -> None:
        if action.choices is None or value in action.choices:
            return
        names = [str(c) for c in action.choices]
        near = closest(value, names)
        hint = f" (did you mean {near}?)" if near is not None else ""
        if isinstance(action, argparse._SubParsersAction):
            what = "command" if self.prog == "workbench" else "step"
            message = f"no {what} {value!r}{hint}; {self.prog} takes {', '.join(names)}"
        else:
            message = f"{_flag(action)} must be one of {', '.join(names)}, got {value!r}{hint}"
        raise argparse.ArgumentError(None, message)

    def parse_args(  # type: ignore[override]
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> argparse.Namespace:
        ns, extras = self.parse_known_args(args, namespace)
        if extras:
            leaf, _ = reached(self, ns)
            leaf.error(_unknown(self, leaf, extras))
        return ns


def _subparsers(parser: argparse.ArgumentParser) -> argparse._SubParsersAction | None:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action
    return None


def walk(
    parser: argparse.ArgumentParser, path: tuple[str, ...] = ()
) -> Iterator[tuple[tuple[str, ...], argparse.ArgumentParser]]:
    """Every parser under ``parser`` (itself first) with its path (``("fmu", "export")``)."""
    yield path, parser
    sub = _subparsers(parser)
    if sub is not None:
        for name, child in sub.choices.items():
            yield from walk(child, (*path, name))


def commands(
    parser: argparse.ArgumentParser,
) -> list[tuple[tuple[str, ...], argparse.ArgumentParser]]:
    """Every command under ``parser`` (a parser without steps) with its path."""
    return [(path, p) for path, p in walk(parser) if path and _subparsers(p) is None]


def reached(
    root: argparse.ArgumentParser, ns: argparse.Namespace
) -> tuple[argparse.ArgumentParser, bool]:
    """The deepest parser the parsed words reached, and whether it is a command (a leaf)."""
    parser = root
    while True:
        sub = _subparsers(parser)
        if sub is None:
            return parser, True
        name = getattr(ns, sub.dest, None)
        if name is None or name not in sub.choices:
            return parser, False
        parser = sub.choices[name]


def _unknown(
    root: argparse.ArgumentParser, leaf: argparse.ArgumentParser, extras: list[str]
) -> str:
    """The refusal of words no option of ``leaf`` takes, with the closest of its options."""
    word = extras[0]
    if not (word.startswith("-") and len(word) > 1):
        return f"unexpected argument {word!r}; {leaf.prog} --help says what it takes"
    flag = word.partition("=")[0]
    others = [" ".join(path) for path, p in commands(root) if flag in p._option_string_actions]
    if others and flag.startswith("--"):  # a real option, of other commands
        return f"no option {flag} here; it is an option of {', '.join(others)}"
    options = sorted(s for s in leaf._option_string_actions if s.startswith("--"))
    near = closest(flag, options)
    if near is not None:
        return f"no option {flag} (did you mean {near}?)"
    return f"no option {flag}; {leaf.prog} --help lists the options"


def finish(root: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Give every command of ``root`` the shared mechanisms; return ``root``.

    Each command (a parser without steps) gets ``--quiet`` (unless it has one) and its
    name as ``_command``; a step left out (``workbench fmu``) lists the steps instead
    of an error (:func:`listing`).
    """
    for path, parser in walk(root):
        sub = _subparsers(parser)
        if sub is not None:
            sub.required = False
            continue
        if "--quiet" not in parser._option_string_actions:
            flags = ["--quiet"] if "-q" in parser._option_string_actions else ["--quiet", "-q"]
            parser.add_argument(
                *flags,
                action="store_true",
                default=argparse.SUPPRESS,
                help="no progress lines on stderr (errors are still said)",
            )
        parser.set_defaults(_command=" ".join(path))
    return root


def listing(parser: argparse.ArgumentParser) -> str:
    """What ``workbench`` (or ``workbench fmu``) given alone prints: its commands."""
    sub = _subparsers(parser)
    if sub is None:
        return parser.format_help()
    rows = [(a.dest, a.help or "") for a in sub._choices_actions]
    width = max((len(name) for name, _ in rows), default=0)
    head = "commands" if parser.prog == "workbench" else "steps"
    lines = [parser.format_usage().rstrip(), "", f"{head}:"]
    lines += [f"  {name:<{width}}  {text}" for name, text in rows]
    lines += ["", f"'{parser.prog} {str(sub.metavar or 'COMMAND')} --help' for its options"]
    return "\n".join(lines) + "\n"


def unparsed(leaf: argparse.ArgumentParser, args: argparse.Namespace) -> str | None:
    """The refusal of the first text a numeric option of ``leaf`` could not read, if any.

    The fallback when no check of the command refused it with its range first.
    """
    for action in leaf._actions:
        value = getattr(args, action.dest, None)
        for v in value if isinstance(value, list) else [value]:
            if isinstance(v, Unparsed):
                return f"{_flag(action)} must be {v.kind}, got {str(v)!r}"
    return None
