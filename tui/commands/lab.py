"""``hfdlab lab``: a map's grid, its free cells and its facts."""

from __future__ import annotations

import argparse

from . import add_map, console


def add(commands) -> None:
    lab = commands.add_parser("lab", help="draw the lab and its free cells")
    add_map(lab)
    lab.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from hfdlab.sim.lab import Lab

    from ..drawing import lab_facts, lab_text, legend_text

    lab = Lab.load(args.map)
    console.print(lab_text(lab))
    console.print(legend_text())
    console.print(lab_facts(lab))
    return 0
