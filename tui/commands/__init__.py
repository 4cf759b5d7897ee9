"""The commands of ``hfdlab``, one module each. A module's ``add(commands)`` registers its
parser (importing nothing heavy: the app's first frame waits for it) and sets ``run``
on it; ``run(args)`` imports what the command needs, does it and returns the exit
status. A mistake a user can make raises :class:`UsageError` (one line, exit 2).
Whatever a command prints from a user or a file goes through :mod:`..safe_text`."""

from __future__ import annotations

import argparse

from rich.console import Console

from hfdlab.core.limits import MAX_SEED

console = Console()
err_console = Console(stderr=True)


class UsageError(Exception):
    """A bad flag or value: printed as one line, exit status 2."""


def add_map(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--map", metavar="FILE", help="a TOML map file (default: the FEI lab)")


def _shown(text: str) -> str:
    return text if len(text) <= 40 else text[:37] + "..."


def whole(lo: int, hi: int, hi_text: str | None = None):
    """An argparse type: a whole number from `lo` to `hi`, or a one-line error."""

    def parse(text: str) -> int:
        out_of_range = argparse.ArgumentTypeError(
            f"{_shown(text)} is not between {lo:,} and {hi_text or f'{hi:,}'}")
        try:
            value = int(text)
        except ValueError:
            if text.strip().lstrip("+-").isdigit():  # thousands of digits
                raise out_of_range from None
            raise argparse.ArgumentTypeError(f"{_shown(text)!r} is not a whole number") from None
        if not lo <= value <= hi:
            raise out_of_range
        return value

    parse.__name__ = "whole number"
    return parse


# A seed, as Experiment.check takes it (and a session file keeps it).
seed = whole(0, MAX_SEED, "2**63 - 1")
