"""``hfdlab study``: the demonstration study, quantity against quality."""

from __future__ import annotations

import argparse

from rich.text import Text

from . import add_map, console, seed, whole


def add(commands) -> None:
    study = commands.add_parser(
        "study", help="the demonstration study: quantity against quality (coverage)",
        description="For 1..N teacher demonstrations, many independent sets of each size "
        "(sets of different sizes share nothing), HfDAQL trains for a few episodes in "
        "sessions of each set's own; partial rank correlations separate the coverage "
        "from the count, with cluster-bootstrap intervals over the sets, and a verdict "
        "on the paper's 'quality matters more than quantity'.",
    )  # fmt: skip
    add_map(study)
    study.add_argument("--max-demos", type=whole(2, 100), default=10)
    study.add_argument("--sets", "--teacher-seeds", dest="sets", type=whole(2, 1000), default=20,
                       help="independent demonstration sets per number of demonstrations "
                       "(default 20)")
    study.add_argument("--sessions", type=whole(1, 1000), default=5,
                       help="sessions per set (default 5)")
    study.add_argument("--episodes", type=whole(1, 10_000), default=10,
                       help="the early episodes measured (default 10)")
    study.add_argument("--seed", type=seed, default=0)
    study.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import time

    from rich.table import Table

    from hfdlab.core.study import demonstration_study
    from hfdlab.sim.lab import Lab

    lab = Lab.load(args.map)
    start = time.perf_counter()
    with console.status("demonstrating and training..."):
        study = demonstration_study(lab, range(1, args.max_demos + 1), args.sets,
                                    args.sessions, args.episodes, args.seed)  # fmt: skip
        verdict = study.verdict()
    table = Table(title=f"HfDAQL's first {args.episodes} episodes: {args.sets} independent "
                  f"teacher sets per row (stream of seed {args.seed}), {args.sessions} "
                  f"sessions each", title_justify="left")  # fmt: skip
    for header in ("demonstrations", "mean coverage", "mean steps per episode"):
        table.add_column(header, justify="right")
    for n, cov, steps in study.by_count():
        table.add_row(str(n), f"{cov:.0%}", f"{steps:,.0f}")
    console.print(table)
    for against, label in (("coverage", "quality (coverage)"), ("demos", "quantity (count)")):
        rho, p = study.correlation(against)
        console.print(f"early steps against {label}, marginal over the sets: Spearman ρ = "
                      f"{rho:+.2f} (p = {p:.2g})")  # fmt: skip
    console.print(Text(verdict.words))
    console.print(f"[dim]{len(study.rows):,} sessions of {len(study.by_set()):,} sets in "
                  f"{time.perf_counter() - start:.1f} s; intervals: 95 % cluster bootstrap over "
                  f"the sets[/]")  # fmt: skip
    return 0
