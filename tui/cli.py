"""The command line: ``hfdlab [command] [flags]``, thin: it parses, calls the rooms
below and prints with rich. A mistake a user can make is one line and exit 2.

Each command is a module of :mod:`.commands`; to add one, write its module and list
it in COMMANDS."""

from __future__ import annotations

import argparse
import sys
import time

from rich.text import Text

from hfdlab.saves.container import SessionError
from hfdlab.sim.maps import MapError

from .commands import (
    UsageError,
    app,
    err_console,
    explain,
    lab,
    lesson,
    sessions,
    study,
    train,
    verify,
)

COMMANDS = (lab, train, explain, lesson, sessions, study, verify)
DESCRIPTION = ("hfdlab: a terminal teaching lab for reinforcement learning accelerated by "
               "heuristics from demonstrations (HfDAQL). With no command: open the lab in "
               "the terminal (the Textual app).")  # fmt: skip


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, not usage + traceback
        raise UsageError(f"{self.prog}: {message}")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="hfdlab", description=DESCRIPTION)
    app.add_flags(parser)
    commands = parser.add_subparsers(dest="command", parser_class=_Parser)
    for command in COMMANDS:
        command.add(commands)
    return parser


def _session_file_as_command(argv: list[str]) -> list[str]:
    """`hfdlab [flags] FILE.hfd` means `hfdlab [flags] replay FILE.hfd`."""
    takes_value = {"--map", "--seed"}
    n = 0
    while n < len(argv):
        word = argv[n]
        if word in takes_value:
            n += 2
            continue
        if word.startswith("-"):
            n += 1
            continue
        if word.endswith(".hfd"):
            return [*argv[:n], "replay", *argv[n:]]
        return argv
    return argv


def main(argv: list[str] | None = None) -> int:
    launched = time.perf_counter()
    try:
        argv = sys.argv[1:] if argv is None else list(argv)
        args = build_parser().parse_args(_session_file_as_command(argv))
        args.launched = launched
        if getattr(args, "map", None) is None:
            args.map = args.app_map  # hfdlab --map FILE lab
        return args.run(args)
    except (UsageError, MapError, SessionError) as exc:
        # The message may hold a file's name or text: never read it as markup.
        err_console.print(Text.assemble(("error: ", "bold red"), str(exc)), highlight=False,
                          soft_wrap=True)  # fmt: skip
        return 2
    except KeyboardInterrupt:
        err_console.print("interrupted")
        return 130


if __name__ == "__main__":
    sys.exit(main())
