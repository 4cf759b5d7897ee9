"""Write docs/reference/cli.md from the command line's own parsers, so the reference
never says other than `--help` does: `python docs/make_cli_reference.py`
(tests/test_docs.py fails when the page is out of date)."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

PAGE = Path(__file__).resolve().parent / "reference" / "cli.md"


def _commands(parser: argparse.ArgumentParser, prefix: str):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                full = f"{prefix} {name}"
                yield full, sub
                yield from _commands(sub, full)


def page() -> str:
    os.environ["COLUMNS"] = "88"  # argparse wraps its help to the terminal's width
    from hfdlab.tui.cli import build_parser

    parser = build_parser()
    parser.prog = "hfdlab"
    out = ["# Command-line reference", "",
           "Generated from the parsers by `docs/make_cli_reference.py`; every command "
           "prints the same with `--help`. A bad flag or a bad file is one line on stderr "
           "and exit status 2.", "", "## hfdlab", "", "```text", parser.format_help().rstrip(),
           "```", ""]
    for name, sub in _commands(parser, "hfdlab"):
        sub.prog = name
        out += [f"## {name}", "", "```text", sub.format_help().rstrip(), "```", ""]
    return "\n".join(out)


if __name__ == "__main__":
    PAGE.parent.mkdir(parents=True, exist_ok=True)
    PAGE.write_text(page(), encoding="utf-8")
    print(f"wrote {PAGE}", file=sys.stderr)
