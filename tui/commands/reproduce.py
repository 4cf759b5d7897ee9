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
    command.add_argument("--markdown", metavar="FILE", help="write the report here too")
    command.add_argument("--quiet", action="store_true", help="no progress")
    command.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from rich.table import Table
    from rich.text import Text

    from hfdlab.core.demo_sets import NoSetError, describe_sets
    from hfdlab.core.reproduce import reproduce, to_markdown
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
    try:
        if args.quiet:
            report = reproduce(lab, exp, args.choice_sets, args.study_sets, args.test)
        else:
            with console.status("reproducing …") as spinner:
                report = reproduce(lab, exp, args.choice_sets, args.study_sets, args.test,
                                   status=lambda text: spinner.update(text))  # fmt: skip
    except NoSetError as exc:
        raise UsageError(f"hfdlab reproduce: {exc}") from None

    console.print(Text(f"The paper's protocol over {describe_sets(report.sets, exp)}: "
                       f"{exp.runs} sessions of {', '.join(ALGORITHMS[a] for a in exp.algorithms)}"
                       f", in {report.seconds:.0f} s on this machine ("
                       + ", ".join(f"{k} {v:.0f} s" for k, v in report.timings.items()) + ")"))
    table = Table(title="The paper's claims beside ours (95 % bootstrap intervals in brackets)",
                  title_justify="left", show_lines=True)  # fmt: skip
    for header, ratio in (("claim of the paper", 3), ("the paper", 1), ("ours", 5),
                          ("verdict", 1)):  # fmt: skip
        table.add_column(header, ratio=ratio)
    style = {"reproduced": "bold green", "partly": "bold yellow", "not reproduced": "bold red"}
    for c in report.claims:
        table.add_row(Text(c.claim), Text(c.paper), Text(c.ours),
                      Text(c.verdict, style=style[c.verdict]))  # fmt: skip
    console.print(table)
    if report.choices:
        choices = Table(title="The open choices: the default, the paper's words, the effect",
                        title_justify="left", show_lines=True)  # fmt: skip
        for header, ratio in (("choice", 2), ("default", 1), ("the paper", 2), ("try", 1),
                              ("effect measured", 5)):  # fmt: skip
            choices.add_column(header, ratio=ratio)
        for c in report.choices:
            choices.add_row(*(Text(v) for v in (c.choice, c.default, c.paper, c.alternatives,
                                                c.effect)))  # fmt: skip
        console.print(choices)
    console.print(Text("Where we differ from the paper, and why", style="bold"))
    for title, text in report.differences:
        console.print(Text.assemble(("• " + title + ": ", "bold"), text))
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
