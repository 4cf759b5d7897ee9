"""`hfdlab train`'s output: rich progress bars while it runs, then the summary
table, the statistics and the paper's figures."""

from __future__ import annotations

import time
from collections.abc import Sequence

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table
from rich.text import Text

from hfdlab.core.demo_sets import DemoSet, describe_sets
from hfdlab.core.experiment import Experiment, LiveRecords, Results, run_experiment
from hfdlab.core.params import ALGORITHMS
from hfdlab.sim.lab import Lab

from .numbers import number
from .prefetch import prefetch


def run_with_progress(console: Console, lab: Lab, exp: Experiment, quiet: bool = False,
                      sets: Sequence[DemoSet] | None = None) -> Results:  # fmt: skip
    """`sets` for HfDAQL (None: the scripted teacher's, as run_experiment draws them).
    The statistics that the summary needs are imported while the sessions run."""
    prefetch("hfdlab.core.stats")
    if quiet:
        return run_experiment(lab, exp, sets=sets)
    columns = (TextColumn("{task.description:<14}"), BarColumn(), MofNCompleteColumn(),
               TextColumn("episodes"), TimeElapsedColumn())  # fmt: skip
    with Progress(*columns, console=console, transient=False) as bars:
        tasks = {a: bars.add_task(ALGORITHMS[a], total=exp.runs * exp.episodes)
                 for a in exp.algorithms}  # fmt: skip
        live = LiveRecords(exp)

        def on_chunk(a: int, g: int, first: int, records) -> None:
            live(a, g, first, records)
            algorithm = exp.algorithms[a]
            bars.update(tasks[algorithm], completed=live.episodes(algorithm))

        start = time.perf_counter()
        results = run_experiment(lab, exp, on_chunk=on_chunk, sets=sets)
    sets_text = f"{exp.demo_sets} demonstration sets × " if exp.demo_sets > 1 else ""
    console.print(f"[dim]{sets_text}{exp.sessions} sessions × {exp.episodes} episodes in "
                  f"{time.perf_counter() - start:.1f} s on the {exp.engine} engine[/]")
    return results


def _steps(x: float) -> str:
    return f"{x:,.0f}"


def summary_cells(results: Results, resample: str = "sets"
                  ) -> tuple[tuple[str, ...], list[tuple[str, ...]]]:  # fmt: skip
    """The summary's column headers and rows, as text: what `hfdlab train` prints and
    the app shows. One column per algorithm, one row per figure: episode 1's median
    [least, most] over the runs; the early and the late episodes' IQM and mean over
    the runs with 95 % bootstrap intervals."""
    from hfdlab.core import stats  # scipy.special: loaded when the statistics are printed

    exp = results.experiment
    early, late = min(stats.EARLY_EPISODES, exp.episodes), min(stats.LATE_EPISODES, exp.episodes)
    summary = stats.summary(results, resample)
    headers = ("steps per episode", *(row.label for row in summary))

    def spread(a: stats.Aggregate, fmt) -> str:
        return f"{fmt(a.median)} [{fmt(a.least)}, {fmt(a.most)}]"

    rows = [
        ("ep. 1: median [range]", *(spread(r.first, _steps) for r in summary)),
        (f"ep. 1-{early}: IQM [95% CI]", *(r.early.iqm.format() for r in summary)),
        (f"ep. 1-{early}: mean [95% CI]", *(r.early.mean.format() for r in summary)),
        (f"last {late}: IQM [95% CI]", *(r.late.iqm.format() for r in summary)),
        (f"last {late}: mean [95% CI]", *(r.late.mean.format() for r in summary)),
        ("ep. 1 robot time: median [range]",
         *(spread(r.seconds, stats.format_duration) for r in summary)),
        ("truncated episodes", *(str(r.truncated) for r in summary)),
    ]  # fmt: skip
    if any(r.coverage is not None for r in summary):
        rows.append(("coverage of the free area",
                     *("" if r.coverage is None else f"{r.coverage:.1%}" for r in summary)))
    return headers, rows


def summary_table(results: Results, resample: str = "sets",
                  cells: tuple[tuple[str, ...], list[tuple[str, ...]]] | None = None) -> Table:
    """The summary as a rich Table (from `cells`, summary_cells' result, if given)."""
    exp = results.experiment
    sets = f"{exp.demo_sets} demonstration sets × " if exp.demo_sets > 1 else ""
    table = Table(title=f"{sets}{exp.sessions} sessions × {exp.episodes} episodes, seed "
                  f"{exp.seed}", title_justify="left")  # fmt: skip
    headers, rows = cells or summary_cells(results, resample)
    for n, header in enumerate(headers):
        table.add_column(Text(header), justify="right" if n else "left")
    from hfdlab.core import stats

    table.caption = (f"over {exp.runs} sessions; IQM: the mean of the middle 50 %; 95 % "
                     f"percentile bootstrap intervals, {stats.resampling_note(results, resample)}")
    for row in rows:
        table.add_row(*map(Text, row))  # Text: "[range]" is not markup
    return table


def _units(tested) -> str:
    """ "the 20 set means" or "10 sessions": what a test ran over."""
    return (f"the {tested.n} demonstration sets' means" if tested.unit == "sets"
            else f"{tested.n} sessions" if tested.n else "the sessions")  # fmt: skip


def statistics_lines(results: Results, test: str = "paired",
                     resample: str = "sets") -> list[str]:  # fmt: skip
    """The early-episode tests and the per-episode counts, as plain lines."""
    from hfdlab.core import stats

    name = stats.TESTS[test]
    lines = []
    for e in stats.early_tests(results, test=test, resample=resample):
        lines.append(
            f"episodes 1-{e.episodes}, {ALGORITHMS[e.algorithm]} against HfDAQL: "
            f"{e.ratio.format('.1f', '×')} HfDAQL's steps; {name} = {number(e.t, '.2f')} over "
            f"{_units(e)}, p = {e.p:.2g} "
            f"({'' if e.significant else 'not '}significant at 5%); "
            f"effect {e.effect_name} = {e.effect.format('.2f')}"
        )  # fmt: skip
    for a, c in stats.significant_counts(results, test, unit=resample).items():
        lines.append(
            f"episodes where HfDAQL needs significantly fewer steps than {ALGORITHMS[a]} "
            f"({name} over {_units(c)}, 5%): {c.better} of {c.episodes}, {c.better_fdr} after "
            f"Benjamini-Hochberg; significantly more: {c.worse}, {c.worse_fdr} after BH"
        )  # fmt: skip
    return lines


def greedy_table(results: Results, resample: str = "sets") -> Table | None:
    """The greedy evaluation at each checkpoint (ε = 0, no learning)."""
    from hfdlab.core import stats

    rows = stats.greedy_summary(results, resample)
    if not rows:
        return None
    exp = results.experiment
    table = Table(title=f"Greedy evaluation (ε = 0, no learning): {exp.eval_episodes} fixed "
                  f"starts per session, at most {exp.eval_max_steps:,} actions",
                  title_justify="left")  # fmt: skip
    table.add_column("after episode", justify="right")
    for a in exp.algorithms:
        table.add_column(f"{ALGORITHMS[a]}: reached goal", justify="right")
        table.add_column("steps IQM", justify="right")
    by = {(r.checkpoint, r.algorithm): r for r in rows}
    for checkpoint in exp.checkpoints:
        cells = [str(checkpoint)]
        for a in exp.algorithms:
            r = by.get((checkpoint, a))
            cells += ["", ""] if r is None else [r.success.format(".0%"), r.steps.format()]
        table.add_row(*map(Text, cells))
    table.caption = f"95 % bootstrap intervals: {stats.resampling_note(results, resample)}"
    return table


def set_rank_note(lab: Lab, results: Results) -> str:
    """For the default set: where it ranks among the sets `hfdlab reproduce` draws."""
    from hfdlab.core.demo_sets import default_set_rank
    from hfdlab.core.params import PAPER_SETS

    rank = default_set_rank(lab, results.experiment, results.sets)
    if rank is None:
        return ""
    early, late = rank
    from hfdlab.core import stats

    return (f"; of the {PAPER_SETS} sets `hfdlab reproduce` draws, this one ranks {early} for "
            f"HfDAQL against HAQL in episodes 1-{stats.EARLY_EPISODES} and {late} in the last "
            f"{stats.LATE_EPISODES} (1: the most favourable to HfDAQL): a typical set gives "
            f"HfDAQL less of a lead")  # fmt: skip


def print_results(console: Console, lab: Lab, results: Results, plots: bool = True,
                  test: str = "paired", resample: str = "sets") -> None:  # fmt: skip
    console.print(summary_table(results, resample))
    if "hfdaql" in results.experiment.algorithms:
        console.print(Text(f"HfDAQL's demonstrations: "
                           f"{describe_sets(results.sets, results.experiment)}"
                           f"{set_rank_note(lab, results)}"))
    for line in statistics_lines(results, test, resample):
        console.print(Text(line))
    greedy = greedy_table(results, resample)
    if greedy is not None:
        console.print(greedy)
    if plots:
        from .figures import learning_curves, t_statistics

        width = max(60, min(console.width, 120))
        console.print(learning_curves(results, width))
        figure = t_statistics(results, width, test=test)
        if figure:
            console.print(figure)
