"""``hfdlab study``: the demonstration study, quantity against quality."""

from __future__ import annotations

import argparse

from . import add_map, console, seed, whole


def add(commands) -> None:
    study = commands.add_parser(
        "study", help="the demonstration study: quantity against quality (coverage)",
        description="For 1..N scripted demonstrations and several teacher seeds, train "
        "HfDAQL for a few episodes and set its early steps beside the number of "
        "demonstrations and their coverage.",
    )  # fmt: skip
    add_map(study)
    study.add_argument("--max-demos", type=whole(1, 100), default=10)
    study.add_argument("--teacher-seeds", type=whole(1, 1000), default=5)
    study.add_argument("--sessions", type=whole(1, 1000), default=5)
    study.add_argument("--episodes", type=whole(1, 10_000), default=10)
    study.add_argument("--seed", type=seed, default=0)
    study.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from rich.table import Table

    from hfdlab.core.study import demonstration_study
    from hfdlab.sim.lab import Lab

    lab = Lab.load(args.map)
    with console.status("demonstrating and training..."):
        study = demonstration_study(lab, range(1, args.max_demos + 1), args.teacher_seeds,
                                    args.sessions, args.episodes, args.seed)  # fmt: skip
    table = Table(title=f"HfDAQL's first {args.episodes} episodes, {args.sessions} sessions, "
                  f"{args.teacher_seeds} teacher seeds per row", title_justify="left")
    for header in ("demonstrations", "mean coverage", "mean steps per episode"):
        table.add_column(header, justify="right")
    for n, cov, steps in study.by_count():
        table.add_row(str(n), f"{cov:.0%}", f"{steps:,.0f}")
    console.print(table)
    for against, label in (("coverage", "quality (coverage)"), ("demos", "quantity")):
        rho, p = study.correlation(against)
        console.print(f"early steps against {label}: Spearman ρ = {rho:+.2f} (p = {p:.2g})")
    return 0
