"""``hfdlab verify``: does the fast engine agree with the physics engine on a map?"""

from __future__ import annotations

import argparse

from . import UsageError, add_map, console

THRESHOLD = 0.99


def add(commands) -> None:
    verify = commands.add_parser(
        "verify", help="check that the fast engine agrees with the physics engine on a map",
        description="Run the fast and the physics engine from seeded random poses and "
        "actions, print their agreement and the worst cases; exit 1 below 99%%.",
    )  # fmt: skip
    add_map(verify)
    verify.add_argument("--samples", type=int, default=2000)
    verify.add_argument("--seed", type=int, default=0)
    verify.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from hfdlab.sim.conformance import compare
    from hfdlab.sim.lab import Lab

    if not 1 <= args.samples <= 10_000_000:
        raise UsageError(f"hfdlab verify: --samples {args.samples} must be at least 1")
    lab = Lab.load(args.map)
    with console.status(f"comparing the engines on {args.samples:,} samples..."):
        report = compare(lab, args.samples, args.seed)
    console.print(report.summary(), highlight=False)
    if report.agreement < THRESHOLD:
        console.print(f"[bold red]the fast engine agrees on only {report.agreement:.2%} "
                      f"(below {THRESHOLD:.0%}): do not trust it on this map[/]")
        return 1
    console.print(f"[bold green]the fast engine agrees on {report.agreement:.2%}: it can be "
                  "trusted on this map[/]")  # fmt: skip
    return 0
