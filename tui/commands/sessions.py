"""``hfdlab info FILE``, ``hfdlab rerun FILE`` and ``hfdlab replay FILE``: saved sessions
on the command line (replay opens the app, see :mod:`.app`)."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from rich.table import Table
from rich.text import Text

from ..numbers import number
from ..safe_text import safe_text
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
    """The session's facts; what comes from the file (the map's name, the sources of the
    demonstrations, the version that wrote it) is printed as plain, escaped text."""
    from hfdlab.core.params import ALGORITHMS

    lab, exp = session.lab, session.experiment
    p = exp.params
    table = Table.grid(padding=(0, 2))
    table.add_column(style="bold")
    table.add_column()
    table.add_row("map", safe_text(f"{lab.map.name}: {lab.map.width:g} × {lab.map.height:g} m, "
                                   f"{lab.nx} × {lab.ny} cells, {int(lab.free.sum())} free"))
    demos = session.demonstrations
    kinds = sorted({d.source for d in demos})
    table.add_row("demonstrations", safe_text(f"{len(demos)} ({', '.join(kinds) or 'none'}), "
                                              f"{sum(len(d) for d in demos)} actions"))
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
    table.add_row("written by", safe_text(f"hfdlab {session.app_version}"))
    return table


def run_info(args: argparse.Namespace) -> int:
    """The session's facts and, of its results, statistics of the episodes that ran."""
    from hfdlab.saves.session import load_session

    session = load_session(args.file)  # a bad file is refused before scipy loads

    from hfdlab.core import stats
    from hfdlab.core.experiment import finished_part
    from hfdlab.core.params import ALGORITHMS

    from ..train_view import summary_table

    console.print(describe(session))
    if session.results is None:
        console.print("no results yet: the session holds the lab and its demonstrations")
        return 0
    part, note = finished_part(session.results)
    if note:
        console.print(Text(f"statistics: {note}" if part is not None else note))
    if part is not None:
        console.print(summary_table(part))
        for test in stats.early_tests(part):
            console.print(f"first {test.episodes} episodes, {ALGORITHMS[test.algorithm]} vs "
                          f"HfDAQL: t = {number(test.t, '.2f')}, p = {test.p:.3g}")  # fmt: skip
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
        console.print(Text.assemble(("reproduced", "bold green"), ": the re-run equals the "
                                    "saved results bit for bit"))  # fmt: skip
        return 0
    console.print(Text.assemble(("not reproduced", "bold red"), ": ",
                                "; ".join(outcome.differences)))  # fmt: skip
    return 1
