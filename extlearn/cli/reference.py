"""The command-line reference in docs/cli.md, generated from the parsers themselves (a test
checks that the file matches them):

    python -m extlearn.cli.reference docs/cli.md    # rewrites what follows the marker line
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from extlearn.cli import build_parser

MARKER = "<!-- generated from the parsers by `python -m extlearn.cli.reference docs/cli.md`: edit above this line -->"
WIDTH = 100  # fixed, so the text does not depend on the terminal


def _leaves(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield path, parser
        return
    for name, sub in subs[0].choices.items():
        yield from _leaves(sub, (*path, name))


def reference() -> str:
    out = ["## Every command's options", ""]
    for path, parser in _leaves(build_parser()):
        parser.formatter_class = lambda prog: argparse.HelpFormatter(prog, width=WIDTH)
        out += [f"### `extlearn {' '.join(path)}`", "", "```text", parser.format_help().rstrip(), "```", ""]
    return "\n".join(out)


def main(argv: list[str]) -> int:
    if len(argv) != 1 or argv[0].startswith("-"):  # `--help` is a question, not a file to write
        print(__doc__, file=sys.stderr)
        return 0 if argv[:1] in (["-h"], ["--help"]) else 2
    path = Path(argv[0])
    head = path.read_text().split(MARKER)[0] if path.is_file() else "# Command line\n\n"
    path.write_text(head.rstrip("\n") + "\n\n" + MARKER + "\n\n" + reference())
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
