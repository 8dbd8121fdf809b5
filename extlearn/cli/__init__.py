"""The ``extlearn`` command line: one module per command group, each with its commands and
an ``add_commands(sub)`` that declares their options."""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from extlearn import __version__
from extlearn.common.errors import ExtlearnError, first_line

GROUPS = ("tasks", "data", "align", "rl", "experiments", "demo")  # extlearn/cli/<group>.py


class Parser(argparse.ArgumentParser):
    """Usage mistakes are one line too (the full usage is one --help away)."""

    def error(self, message: str):
        self.exit(2, f"error: {self.prog}: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog="extlearn", description="Language-shaped rewards for RL on Montezuma's Revenge.")
    p.add_argument("--version", action="version", version=f"extlearn {__version__}")
    sub = p.add_subparsers(dest="group", required=True)
    for group in GROUPS:
        importlib.import_module(f"extlearn.cli.{group}").add_commands(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if getattr(args, "out", None) == "":  # "" is the working directory to pathlib: never meant
            raise ExtlearnError("--out: expected a path, not an empty string")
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

