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
    table.add_row("algorithms", ", ".join(ALGORITHMS[a] for a in exp.algorithms))
    table.add_row("protocol", f"{exp.sessions} sessions × {exp.episodes} episodes, seed "
                  f"{exp.seed}, {exp.engine} engine")  # fmt: skip
    table.add_row("parameters", f"α {p.alpha:g}  γ {p.gamma:g}  ε {p.epsilon:g}  ξ {p.xi:g}  "
                  f"η {p.eta:g}  τ {p.tau:g}  radius {p.radius}  max steps {p.max_steps:,}")
    r = session.results
    if r is not None and r.coverage is not None:
        table.add_row("coverage", f"{r.coverage:.0%} of the free area")
    if r is not None and not r.complete:
        table.add_row("stopped", f"{int(r.done.sum()):,} of {r.done.size * exp.episodes:,} "
                      "episodes ran")  # fmt: skip
    table.add_row("written by", f"hfdlab {session.app_version}")
    return table


def run_info(args: argparse.Namespace) -> int:
    from hfdlab.core import stats
    from hfdlab.core.params import ALGORITHMS
    from hfdlab.saves.session import load_session

    from ..train_view import summary_table

    session = load_session(args.file)
    console.print(describe(session))
    if session.results is not None:
        console.print(summary_table(session.results))
        for test in stats.early_tests(session.results):
            console.print(f"first {test.episodes} episodes, {ALGORITHMS[test.algorithm]} vs "
                          f"HfDAQL: t = {test.t:.2f}, p = {test.p:.3g}")  # fmt: skip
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
