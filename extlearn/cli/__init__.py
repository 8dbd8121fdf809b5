"""The ``extlearn`` command line: one module per command group, each with its commands and
an ``add_commands(sub)`` that declares their options."""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from extlearn import __version__
from extlearn.cli.common import GIVEN
from extlearn.common.errors import ExtlearnError, first_line

GROUPS = ("tasks", "data", "align", "rl", "experiments", "demo", "recipes")  # extlearn/cli/<group>.py




def _said(values) -> str:
    return " ".join(map(str, values)) if isinstance(values, list) else str(values)


class _StoreOnce(argparse._StoreAction):
    """Every option that takes a value (or a list of them), given twice with different values,
    is a usage mistake, not the last one silently winning (``rl train --task 4 --task 6`` would
    train task 6; ``--instruction-task 6 --instruction-task 7`` read task 7's words). The same
    value twice is taken; options meant to repeat (``--reuse``, ``--share``) append instead."""

    def __call__(self, parser, namespace, values, option_string=None):
        given = namespace.__dict__.setdefault(GIVEN, {})
        if option_string is not None and self.dest in given and given[self.dest] != values:
            parser.error(f"{option_string} given twice ({_said(given[self.dest])}, then {_said(values)}): "
                         "give it once")
        given[self.dest] = values
        super().__call__(parser, namespace, values, option_string)


class Parser(argparse.ArgumentParser):
    """Usage mistakes are one line too (the full usage is one --help away); an option given
    twice with different values is one (:class:`_StoreOnce`, every parser's default action)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.register("action", None, _StoreOnce)
        self.register("action", "store", _StoreOnce)

    def error(self, message: str):
        self.exit(2, f"error: {self.prog}: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog="extlearn", description="Language-shaped rewards for RL on Montezuma's Revenge.")
    p.add_argument("--version", action="version", version=f"extlearn {__version__}")
    sub = p.add_subparsers(dest="group", required=True)
    for group in GROUPS:
        importlib.import_module(f"extlearn.cli.{group}").add_commands(sub)
    return p


def _leaf(parser: argparse.ArgumentParser, args) -> argparse.ArgumentParser:
    """The (sub)parser of the command ``args`` was parsed for."""
    for name in ("group", "command"):
        subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        if not subs or getattr(args, name, None) not in subs[0].choices:
            break
        parser = subs[0].choices[getattr(args, name)]
    return parser


def _check_utf8(parser: argparse.ArgumentParser, args) -> None:
    """A value that is not UTF-8 text (a byte such as 0xff from the shell, which Python keeps as a
    lone surrogate) is one line naming its option, before any command writes it into a record or
    prints it (it would fail there, on the last-resort net)."""
    for action in _leaf(parser, args)._actions:
        value = getattr(args, action.dest, None)
        for v in value if isinstance(value, list) else [value]:
            if isinstance(v, str):
                try:
                    v.encode("utf-8")
                except UnicodeEncodeError as e:
                    name = next((o for o in action.option_strings if o.startswith("--")),
                                (action.option_strings or [action.metavar or action.dest.upper()])[0])
                    raise ExtlearnError(f"{name} {ascii(v)[:80]}: not UTF-8 text (a byte the terminal's encoding "
                                        f"does not map, at character {e.start}); give it in UTF-8") from None


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if getattr(args, "out", None) == "":  # "" is the working directory to pathlib: never meant
            raise ExtlearnError("--out: expected a path, not an empty string")
        _check_utf8(parser, args)
        return args.func(args)
    except ExtlearnError as e:
        print(f"error: {e.for_command_line()}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `extlearn … --json | head`: the reader has what it wanted

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as e:  # an unwritable, missing or odd path reached the edge: one line, not a traceback
        where = e.filename or "file"
        print(f"error: {where}: {e.strerror or e}", file=sys.stderr)
        return 2
    except Exception as e:  # the last net: an input no check above knew, still one line and exit 2

        if os.environ.get("EXTLEARN_TRACEBACK"):
            raise

        first = first_line(e) if str(e).strip() else ""
        print(f"error: unexpected {type(e).__name__}{': ' + first if first else ''} "
              "(an input extlearn does not check, or a bug: EXTLEARN_TRACEBACK=1 shows where)", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

