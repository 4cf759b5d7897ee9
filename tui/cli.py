"""The command line: ``hfdlab [command] [flags]``. Thin: it parses, calls the rooms
below and prints with rich. A mistake a user can make is one line and exit 2."""

from __future__ import annotations

import argparse
import sys

from rich.console import Console

from hfdlab.sim.maps import MapError

console = Console()
err_console = Console(stderr=True)


class UsageError(Exception):
    """A bad flag or value: printed as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, not usage + traceback
        raise UsageError(f"{self.prog}: {message}")


def _add_map(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--map", metavar="FILE", help="a TOML map file (default: the FEI lab)")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="hfdlab", description=__doc__.split("\n")[0])
    commands = parser.add_subparsers(dest="command", parser_class=_Parser)
    lab = commands.add_parser("lab", help="draw the lab and its free cells")
    _add_map(lab)
    return parser


def cmd_lab(args: argparse.Namespace) -> int:
    from hfdlab.sim.lab import Lab

    from .drawing import lab_facts, lab_text, legend_text

    lab = Lab.load(args.map)
    console.print(lab_text(lab))
    console.print(legend_text())
    console.print(lab_facts(lab))
    return 0


COMMANDS = {"lab": cmd_lab}


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        command = args.command or "lab"
        if args.command is None:
            args.map = None
        return COMMANDS[command](args)
    except (UsageError, MapError) as exc:
        err_console.print(f"[bold red]error:[/] {exc}", highlight=False, soft_wrap=True)
        return 2
    except KeyboardInterrupt:
        err_console.print("interrupted")
        return 130


if __name__ == "__main__":
    sys.exit(main())
