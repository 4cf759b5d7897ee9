"""``hfdlab info FILE``, ``hfdlab rerun FILE`` and ``hfdlab replay FILE``: saved sessions
on the command line (replay opens the app, see :mod:`.app`)."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from rich.table import Table

from . import app, console

if TYPE_CHECKING:
    from hfdlab.saves.session import Session


def add(commands) -> None:
    info = commands.add_parser("info", help="describe a saved session (.hfd)")
    info.add_argument("file", metavar="FILE")
    info.set_defaults(run=run_info)
    again = commands.add_parser(
        "rerun", help="repeat a saved session's experiment and check it reproduces bit for bit"
    )
    again.add_argument("file", metavar="FILE")
    again.set_defaults(run=run_rerun)
    replay = commands.add_parser(
        "replay", help="open a saved session (.hfd) in the app, in replay mode",
        description="Step through the session's demonstrations and first episodes, "
        "re-animated by the physics engine, with its results; `hfdlab FILE.hfd` does the same.",
    )  # fmt: skip
    replay.add_argument("file", metavar="FILE")
    replay.set_defaults(run=app.run_replay)


def describe(session: Session) -> Table:
    from rich.text import Text

    from hfdlab.core.demo_sets import describe_sets
    from hfdlab.core.params import ALGORITHMS

    lab, exp = session.lab, session.experiment
    p = exp.params
    table = Table.grid(padding=(0, 2))
    table.add_column(style="bold")
    table.add_column()
    table.add_row("map", f"{lab.map.name}: {lab.map.width:g} × {lab.map.height:g} m, "
                  f"{lab.nx} × {lab.ny} cells, {int(lab.free.sum())} free")  # fmt: skip
    demos = session.demonstrations
    kinds = sorted({d.source for d in demos})
    table.add_row("demonstrations", f"{len(demos)} ({', '.join(kinds) or 'none'}), "
                  f"{sum(len(d) for d in demos)} actions")  # fmt: skip
    table.add_row("demonstration sets", Text(describe_sets(session.sets, exp)))
    table.add_row("algorithms", ", ".join(ALGORITHMS[a] for a in exp.algorithms))
    sets = f"{exp.demo_sets} demonstration sets × " if exp.demo_sets > 1 else ""
    evaluation = (f"; greedy evaluation every {exp.eval_every} episodes"
                  if exp.eval_every else "")  # fmt: skip
    table.add_row("protocol", f"{sets}{exp.sessions} sessions × {exp.episodes} episodes, seed "
                  f"{exp.seed}, {exp.engine} engine{evaluation}")  # fmt: skip
    table.add_row("parameters", f"α {p.alpha:g}  γ {p.gamma:g}  ε {p.epsilon:g}  ξ {p.xi:g}  "
                  f"η {p.eta:g}  τ {p.tau:g}  radius {p.radius}  max steps {p.max_steps:,}")
    table.add_row("open choices", f"Q₀ {p.q0:g}  ad hoc reading {p.adhoc_reading}  spreading "
                  f"{p.spread_rule}{' (and from cells not free)' * p.spread_blocked}  "
                  f"coverage rule {p.coverage_rule}")  # fmt: skip
    r = session.results
    if r is not None and r.coverage is not None:
        table.add_row("coverage", f"{r.coverage:.0%} of the free area")
    if r is not None and not r.complete:
        table.add_row("stopped", f"{int(r.done.sum()):,} of {r.done.size * exp.episodes:,} "
                      "episodes ran")  # fmt: skip
    table.add_row("written by", f"hfdlab {session.app_version}")
    return table


def run_info(args: argparse.Namespace) -> int:
    from rich.text import Text

    from hfdlab.saves.session import load_session

    from ..train_view import statistics_lines, summary_table

    session = load_session(args.file)
    console.print(describe(session))
    if session.results is not None:
        console.print(summary_table(session.results))
        for line in statistics_lines(session.results):
            console.print(Text(line))
    else:
        console.print("no results yet: the session holds the lab and its demonstrations")
    return 0


def run_rerun(args: argparse.Namespace) -> int:
    from hfdlab.saves.rerun import rerun
    from hfdlab.saves.session import load_session

    session = load_session(args.file)
    if session.results is None:
        console.print("this session holds no results to reproduce")
        return 1
    console.print(describe(session))
    outcome = rerun(session)
    if outcome.identical:
        console.print("[bold green]reproduced[/]: the re-run equals the saved results bit for bit")
        return 0
    console.print("[bold red]not reproduced[/]: " + "; ".join(outcome.differences))
    return 1
