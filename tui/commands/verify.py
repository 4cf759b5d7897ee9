"""``hfdlab verify``: does the fast engine agree with the physics engine on a map?"""

from __future__ import annotations

import argparse

from rich.text import Text

from ..safe_text import safe_text
from . import add_map, console, seed, whole

THRESHOLD = 0.99
MAX_SAMPLES = 10_000_000


def add(commands) -> None:
    verify = commands.add_parser(
        "verify", help="check that the fast engine agrees with the physics engine on a map",
        description="Run the fast and the physics engine from seeded random poses and "
        "actions, print their agreement and the worst cases; exit 1 below 99%%.",
    )  # fmt: skip
    add_map(verify)
    verify.add_argument("--samples", type=whole(1, MAX_SAMPLES), default=2000)
    verify.add_argument("--seed", type=seed, default=0)
    verify.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from hfdlab.sim.conformance import compare
    from hfdlab.sim.lab import Lab

    lab = Lab.load(args.map)
    with console.status(f"comparing the engines on {args.samples:,} samples..."):
        report = compare(lab, args.samples, args.seed)
    console.print(safe_text(report.summary(), lines=True))  # it names the map and its kinds
    if report.agreement < THRESHOLD:
        console.print(Text(f"the fast engine agrees on only {report.agreement:.2%} (below "
                           f"{THRESHOLD:.0%}): do not trust it on this map", "bold red"))
        return 1
    console.print(Text(f"the fast engine agrees on {report.agreement:.2%}: it can be trusted "
                       "on this map", "bold green"))  # fmt: skip
    return 0
