"""`hfdlab train`'s output: rich progress bars while it runs, then the summary
table and the paper's figures."""

from __future__ import annotations

import time

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from hfdlab.core.demonstrations import Demonstration
from hfdlab.core.experiment import Experiment, Results, run_experiment
from hfdlab.core.params import ALGORITHMS
from hfdlab.sim.lab import Lab

from .numbers import number


def run_with_progress(console: Console, lab: Lab, exp: Experiment, quiet: bool = False,
                      demonstrations: list[Demonstration] | None = None) -> Results:  # fmt: skip
    """`demonstrations` for HfDAQL (None: the scripted teacher's, as run_experiment draws)."""
    if quiet:
        return run_experiment(lab, exp, demonstrations)
    columns = (TextColumn("{task.description:<14}"), BarColumn(), MofNCompleteColumn(),
               TextColumn("episodes"), TimeElapsedColumn())  # fmt: skip
    with Progress(*columns, console=console, transient=False) as bars:
        tasks = {a: bars.add_task(ALGORITHMS[a], total=exp.sessions * exp.episodes)
                 for a in exp.algorithms}  # fmt: skip
        done: dict[tuple[str, int], int] = {}

        def progress(algorithm: str, session: int, episodes: int) -> None:
            done[(algorithm, session)] = episodes
            total = sum(v for (a, _), v in done.items() if a == algorithm)
            bars.update(tasks[algorithm], completed=total)

        start = time.perf_counter()
        results = run_experiment(lab, exp, demonstrations, progress=progress)
    console.print(f"[dim]{exp.sessions} sessions × {exp.episodes} episodes in "
                  f"{time.perf_counter() - start:.1f} s on the {exp.engine} engine[/]")
    return results


def summary_cells(results: Results) -> tuple[tuple[str, ...], list[tuple[str, ...]]]:
    """The summary's column headers and rows, as text: what `hfdlab train` prints and
    the app shows."""
    from hfdlab.core import stats

    exp = results.experiment
    early, late = min(10, exp.episodes), min(50, exp.episodes)
    headers = ("algorithm", "ep. 1", f"1-{early}", f"last {late}", "ep. 1 time", "truncated",
               "coverage")  # fmt: skip
    rows = [
        (row.label, f"{row.first_steps:,.0f}", f"{row.early_steps:,.0f}",
         f"{row.late_steps:,.0f}", stats.format_duration(row.first_seconds),
         str(row.truncated), "" if row.coverage is None else f"{row.coverage:.0%}")
        for row in stats.summary(results)
    ]  # fmt: skip
    return headers, rows


def summary_table(results: Results) -> Table:
    exp = results.experiment
    table = Table(title=f"{exp.sessions} sessions × {exp.episodes} episodes, seed {exp.seed}",
                  title_justify="left")  # fmt: skip
    early, late = min(10, exp.episodes), min(50, exp.episodes)
    headers, rows = summary_cells(results)
    for header in headers:
        table.add_column(header, justify="left" if header == "algorithm" else "right",
                         no_wrap=True)  # fmt: skip
    table.caption = (f"steps per episode (ep. 1, mean of 1-{early}, mean of the last {late}) "
                     "and robot time of episode 1, means over sessions")  # fmt: skip
    for row in rows:
        table.add_row(*row)
    return table


def print_results(console: Console, lab: Lab, results: Results, plots: bool = True) -> None:
    from hfdlab.core import stats  # scipy: loaded while the sessions ran (see train)

    console.print(summary_table(results))
    if results.demonstrations:
        lengths = [len(d) for d in results.demonstrations]
        console.print(f"HfDAQL's heuristic: {len(lengths)} teacher demonstrations of "
                      f"{', '.join(map(str, lengths))} actions")  # fmt: skip
    for test in stats.early_tests(results):
        verdict = "significant" if test.significant else "not significant"
        console.print(
            f"first {test.episodes} episodes, {ALGORITHMS[test.algorithm]} vs HfDAQL: "
            f"t = {number(test.t, '.2f')}, p = {test.p:.3g} ({verdict} at 5%)"
        )
    if plots:
        from .figures import learning_curves, t_statistics

        width = max(60, min(console.width, 120))
        console.print(learning_curves(results, width))
        figure = t_statistics(results, width)
        if figure:
            console.print(figure)
