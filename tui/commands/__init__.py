"""The commands of ``hfdlab``, one module each. A module's ``add(commands)`` registers its
parser (importing nothing heavy: the app's first frame waits for it) and sets ``run``
on it; ``run(args)`` imports what the command needs, does it and returns the exit
status. A mistake a user can make raises :class:`UsageError` (one line, exit 2)."""

from __future__ import annotations

import argparse

from rich.console import Console

console = Console()
err_console = Console(stderr=True)


class UsageError(Exception):
    """A bad flag or value: printed as one line, exit status 2."""


def add_map(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--map", metavar="FILE", help="a TOML map file (default: the FEI lab)")
