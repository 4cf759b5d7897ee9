"""``hfdlab reproduce``: the paper's protocol over many demonstration sets, every claim
of the paper beside our measurement, and a Markdown report."""

from __future__ import annotations

import argparse

from hfdlab.core.params import ALGORITHMS, PAPER_SETS, Experiment

from . import UsageError, add_map, console, options, seed, whole


def add(commands) -> None:
    exp = Experiment()
    command = commands.add_parser(
        "reproduce", help="the paper's protocol over many demonstration sets: every claim "
        "of the paper beside ours, with confidence intervals and a verdict",
        description="Run the paper's protocol (Q-learning, HAQL, HfDAQL; 500 episodes, 10 "
        "sessions, 5 teacher demonstrations at 64 % coverage) over 20 independent "
        "demonstration sets, the demonstration study and each open choice, and print a "
        "table of the paper's claims beside our measurements (95 % bootstrap intervals in "
        "brackets) with a verdict, the measured effect of each open choice, and where we "
        "differ from the paper and why.",
    )  # fmt: skip
    add_map(command)
    command.add_argument("--demo-sets", type=whole(2, 1000), default=PAPER_SETS, metavar="N",
                         help=f"demonstration sets (default {PAPER_SETS})")
    command.add_argument("--sessions", type=whole(2, 1000), default=exp.sessions,
                         help="sessions per set (default 10)")
    command.add_argument("--episodes", type=whole(1, 100_000), default=exp.episodes)
    command.add_argument("--seed", type=seed, default=exp.seed)
    command.add_argument("--choice-sets", type=whole(0, 1000), default=5, metavar="N",
                         help="sets on which each open choice is measured (default 5; 0: "
                         "skip)")
    command.add_argument("--study-sets", type=whole(0, 1000), default=20, metavar="N",
                         help="sets per number of demonstrations in the study (default 20; "
                         "0: skip; 1 is too few)")
    command.add_argument("--test", choices=options.TESTS, default="paired",
                         help="the per-episode test (default paired; Fig. 4's claim always "
                         "uses the paper's Student's t)")
    command.add_argument("--second-seed-sets", type=whole(0, 1000), default=10, metavar="N",
                         help="sets of the second seed's headline claims (default 10; 0: "
                         "skip)")
    command.add_argument("--markdown", metavar="FILE", help="write the report here too")
    command.add_argument("--quiet", action="store_true", help="no progress")
    command.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from rich.table import Table
    from rich.text import Text

    from hfdlab.core.demo_sets import NoSetError, describe_sets
    from hfdlab.core.reproduce import reproduce
    from hfdlab.core.results import TargetError, check_target
    from hfdlab.sim.lab import Lab

    from ..safe_text import safe_text

    if args.study_sets == 1:
        raise UsageError("hfdlab reproduce: --study-sets 1 is too few to correlate (0 skips "
                         "the study)")  # fmt: skip
    exp = Experiment(episodes=args.episodes, sessions=args.sessions, seed=args.seed,
                     demo_sets=args.demo_sets)  # fmt: skip
    try:
        exp.check()
    except ValueError as exc:
        raise UsageError(f"hfdlab reproduce: {exc}") from None
    if args.markdown is not None:
        try:
            check_target(args.markdown)
        except TargetError as exc:
            raise UsageError(f"hfdlab reproduce: --markdown {exc}") from None
    lab = Lab.load(args.map)
    given = {"second_seed_sets": args.second_seed_sets}
    try:
        if args.quiet:
            report = reproduce(lab, exp, args.choice_sets, args.study_sets, args.test, **given)
        else:
            with console.status("reproducing …") as spinner:
                report = reproduce(lab, exp, args.choice_sets, args.study_sets, args.test,
                                   status=lambda text: spinner.update(text), **given)
    except NoSetError as exc:
        raise UsageError(f"hfdlab reproduce: {exc}") from None

    console.print(Text(f"The paper's protocol over {describe_sets(report.sets, exp)}: "
                       f"{exp.runs} sessions of {', '.join(ALGORITHMS[a] for a in exp.algorithms)}"
                       f", in {report.seconds:.0f} s on this machine ("
                       + ", ".join(f"{k} {v:.0f} s" for k, v in report.timings.items()) + ")"))
    style = {"reproduced": "bold green", "partly": "bold yellow", "not reproduced": "bold red",
             "by construction": "bold blue"}  # fmt: skip
    for title, headers, rows, notes in sections(report):
        table = Table(title=title, title_justify="left", show_lines=True)
        for header in headers:
            table.add_column(header, ratio=3 if header.startswith("ours") else 1)
        for row in rows:
            table.add_row(*(Text(v.strip("*"), style=style.get(v.strip("*"), ""))
                            for v in row))  # fmt: skip
        if rows:
            console.print(table)
        elif title:
            console.print(Text(title, style="bold"))
        for note in notes:
            console.print(Text(note))
    if args.markdown:
        from hfdlab.core.results import atomic_write

        data = to_markdown(report).encode()
        try:
            atomic_write(Path(args.markdown), lambda f: f.write(data))
        except OSError as exc:
            raise UsageError(f"hfdlab reproduce: --markdown {args.markdown}: cannot write "
                             f"({exc.strerror or exc})") from None  # fmt: skip
        console.print(safe_text(f"wrote {args.markdown}"))
    return 0


# -- the report in words: the same sections for the terminal and for Markdown -------------------

Section = tuple[str, tuple[str, ...], list[tuple[str, ...]], list[str]]


def _q0(q0: float) -> str:
    return f"Q₀ = {q0:g}".replace("-", "−")


def sections(report) -> list[Section]:
    """The report as (title, headers, rows, notes) sections: the claims under each
    reading of Q₀ with every verdict's rule, the time conversion, the late deficit, the
    greedy evaluation, the default set's rank, the second seed, the open choices and
    where we differ."""
    from hfdlab.core import stats
    from hfdlab.core.reproduce import PAPER_RATIOS

    out: list[Section] = []
    readings = list(report.claims[0].readings) if report.claims else []
    headers = ("claim of the paper", "the paper",
               *(h for q0 in readings for h in (f"ours, {_q0(q0)}", f"verdict, {_q0(q0)}")))
    rows = []
    for c in report.claims:
        cells = [c.claim, c.paper]
        for q0 in readings:
            cells += [c.readings[q0].ours, f"**{c.readings[q0].verdict}**"]
        rows.append(tuple(cells))
    k = min(stats.EARLY_EPISODES, report.experiment.episodes)
    depends = [c.claim for c in report.claims if c.depends]
    notes = [f"Intervals in brackets: 95 % percentile bootstrap, {report.resampling}. "
             f"\"The first episodes\" are episodes 1-{k} in every claim, figure and lesson "
             f"(stats.EARLY_EPISODES)."]  # fmt: skip
    if len(readings) > 1:
        notes.append("Verdicts that depend on the reading of \"initialise Q(s, a) "
                     "arbitrarily\": " + ("; ".join(depends) if depends else "none") + ".")
    notes.append("How each verdict is decided:")
    notes += [f"- {c.claim}: {c.rule}. Measured as {c.how}." for c in report.claims]
    out.append(("The paper's claims beside ours", headers, rows, notes))

    conv = report.conversion
    if conv is not None:
        implied = ", ".join(f"{ALGORITHMS[a]} {v:.2f} s" for a, v in conv.implied.items())
        out.append(("One time conversion", (), [], [
            f"Every time claim is judged under one conversion: {conv.seconds_per_action:.2f} s "
            f"an action, the geometric mean of the seconds per action that the paper's two "
            f"exact times imply (Q-learning's 3.5 h, HAQL's 33 min). The paper's times imply "
            f"{implied} (our ideal robot: {conv.ideal:.2f} s). Ratios of the median "
            f"first-episode steps: Q-learning ÷ HAQL {conv.ratios[('q', 'haql')].format('.1f')} "
            f"(paper {PAPER_RATIOS[('q', 'haql')]:.1f}), HAQL ÷ HfDAQL "
            f"{conv.ratios[('haql', 'hfdaql')].format('.1f')} (paper ≥ "
            f"{PAPER_RATIOS[('haql', 'hfdaql')]:.1f})."]))  # fmt: skip

    if report.deficits:
        rows = []
        for q0, d in report.deficits.items():
            rows.append((_q0(q0), f"{d.uncovered_share:.0%}",
                         f"{d.steps[('haql', True)]:,.0f} / {d.steps[('haql', False)]:,.0f}",
                         f"{d.steps[('hfdaql', True)]:,.0f} / {d.steps[('hfdaql', False)]:,.0f}",
                         d.ratio[True].format(".2f", "×"), d.ratio[False].format(".2f", "×"),
                         d.overall.format(".2f", "×")))  # fmt: skip
        d = next(iter(report.deficits.values()))
        out.append((
            f"The late episodes (last {d.late}) by start cell: covered by H or not",
            ("reading", "late starts H does not cover", "HAQL steps covered / not",
             "HfDAQL steps covered / not", "HfDAQL ÷ HAQL, covered", "HfDAQL ÷ HAQL, not",
             "HfDAQL ÷ HAQL, all"), rows,
            [f"The mechanism: where H = 0 (the start cells H does not cover, "
             f"{d.free_uncovered:.0%} of the free cells) HfDAQL is plain Q-learning; with "
             f"Q₀ = 0 every untried action looks better than a tried one (each step costs −1), "
             f"so the robot wanders there, and γ = {report.experiment.params.gamma:g} lets the "
             f"goal's reward reach only {d.reach} actions back (policy.reward_reach). HAQL's "
             f"east/south-east bias acts in every cell. A Q₀ of about −1/(1 − γ) removes the "
             f"optimism; compare the rows."],
        ))  # fmt: skip

    if report.greedy:
        algs = report.experiment.algorithms
        rows = []
        for q0, greedy in report.greedy.items():
            by = {(r.checkpoint, r.algorithm): r for r in greedy}
            for c in report.checkpoints:
                cells = [_q0(q0), str(c)]
                for a in algs:
                    r = by.get((c, a))
                    cells += ["", ""] if r is None else [r.success.format(".0%"),
                                                         r.steps.format()]  # fmt: skip
                rows.append(tuple(cells))
        exp = report.experiment
        out.append((
            f"Greedy evaluation (ε = 0, no learning): {exp.eval_episodes} fixed seeded starts "
            f"per session, cut at {exp.eval_max_steps:,} actions",
            ("reading", "after episode",
             *(h for a in algs for h in (f"{ALGORITHMS[a]}: reached goal", "steps IQM"))),
            rows, [f"Intervals: {report.resampling}. A policy that reaches the goal from few "
                   f"starts has not been learnt, whatever its training steps."],
        ))  # fmt: skip

    if report.rank is not None:
        r = report.rank
        out.append(("The default demonstration set", (), [], [
            f"The set `hfdlab train`, the app and the lesson use by default (the first at "
            f"64 %) ranks {r.early} of {r.sets} by HAQL ÷ HfDAQL in episodes 1-{k} "
            f"({r.early_ratio:.2f}×; the sets range {r.early_range[0]:.2f}-"
            f"{r.early_range[1]:.2f}×) and {r.late} of {r.sets} in the last "
            f"{stats.LATE_EPISODES} ({r.late_ratio:.2f}×; {r.late_range[0]:.2f}-"
            f"{r.late_range[1]:.2f}×); 1 is the most favourable to HfDAQL."]))  # fmt: skip

    if report.second_seed:
        e = report.second_experiment
        q0 = next(iter(report.second_seed[0].readings))
        out.append((
            f"The headline claims for a second seed (seed {e.seed}: {e.demo_sets} sets of its own "
            f"teacher stream × {e.sessions} sessions, {_q0(q0)})",
            ("claim of the paper", "ours", "verdict"),
            [(c.claim, c.readings[q0].ours, f"**{c.readings[q0].verdict}**")
             for c in report.second_seed], []))  # fmt: skip

    if report.choices:
        out.append(("The open choices", ("choice", "default", "the paper's words",
                                         "alternative", "effect measured"),
                    [(c.choice, c.default, c.paper, f"`{c.alternatives}`", c.effect)
                     for c in report.choices], []))  # fmt: skip
    out.append(("Where we differ from the paper, and why", (), [],
                [f"- **{title}**: {text}" for title, text in report.differences]))
    return out


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def to_markdown(report, command: str = "hfdlab reproduce") -> str:
    """The report as Markdown, section by section as the terminal shows it."""
    exp = report.experiment
    covs = [s.coverage for s in report.sets if s.coverage is not None]
    lines = [
        "# The paper's claims, reproduced", "",
        f"`{command}`: the paper's protocol ({', '.join(ALGORITHMS[a] for a in exp.algorithms)}; "
        f"{exp.episodes} episodes, {exp.sessions} sessions, {exp.demos} teacher demonstrations) "
        f"over {exp.demo_sets} demonstration sets (teacher stream of seed {exp.seed}, the first "
        f"{exp.demo_sets} sets within 64 ± 2 % coverage"
        + (f": {min(covs):.1%}-{max(covs):.1%}" if covs else "") + f"), "
        f"{exp.runs} sessions in all, in {report.seconds:.0f} s on this machine "
        f"({', '.join(f'{k} {v:.0f} s' for k, v in report.timings.items())}).",
    ]  # fmt: skip
    for title, headers, rows, notes in sections(report):
        lines += ["", f"## {title}", ""]
        if rows:
            lines.append("| " + " | ".join(headers) + " |")
            lines.append("|" + "---|" * len(headers))
            lines += ["| " + " | ".join(_cell(v) for v in row) + " |" for row in rows]
            lines.append("")
        for note in notes:
            lines += [note] if note.startswith("- ") else [note, ""]
    return "\n".join(lines) + "\n"
