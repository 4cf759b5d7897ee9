"""The command line: ``hfdlab [command] [flags]``. Thin: it parses, calls the rooms
below and prints with rich. A mistake a user can make is one line and exit 2."""

from __future__ import annotations

import argparse
import sys

from rich.console import Console

from hfdlab.saves.container import SessionError
from hfdlab.sim.maps import MapError

from . import session_commands

console = Console()
err_console = Console(stderr=True)


class UsageError(Exception):
    """A bad flag or value: printed as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, not usage + traceback
        raise UsageError(f"{self.prog}: {message}")


def _add_map(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--map", metavar="FILE", help="a TOML map file (default: the FEI lab)")


def build_parser(train: bool = True) -> argparse.ArgumentParser:
    """The command line; without `train`, the parser leaves out that command's flags,
    whose defaults import the learning code (and numba): the app starts faster."""
    parser = _Parser(prog="hfdlab", description="With no command: open the lab in the "
                     "terminal (the Textual app). " + __doc__.split("\n")[0])  # fmt: skip
    parser.add_argument("--map", dest="app_map", metavar="FILE",
                        help="the app's TOML map file (default: the FEI lab)")
    parser.add_argument("--seed", dest="app_seed", type=int, default=0,
                        help="the app's seed for start poses and the teacher (default 0)")
    commands = parser.add_subparsers(dest="command", parser_class=_Parser)
    lab = commands.add_parser("lab", help="draw the lab and its free cells")
    _add_map(lab)
    if train:
        _add_train(commands)
    session_commands.add_commands(commands)
    study = commands.add_parser(
        "study", help="the demonstration study: quantity against quality (coverage)",
        description="For 1..N scripted demonstrations and several teacher seeds, train "
        "HfDAQL for a few episodes and set its early steps beside the number of "
        "demonstrations and their coverage.",
    )  # fmt: skip
    _add_map(study)
    study.add_argument("--max-demos", type=int, default=10)
    study.add_argument("--teacher-seeds", type=int, default=5)
    study.add_argument("--sessions", type=int, default=5)
    study.add_argument("--episodes", type=int, default=10)
    study.add_argument("--seed", type=int, default=0)
    verify = commands.add_parser(
        "verify", help="check that the fast engine agrees with the physics engine on a map",
        description="Run the fast and the physics engine from seeded random poses and "
        "actions, print their agreement and the worst cases; exit 1 below 99%%.",
    )  # fmt: skip
    _add_map(verify)
    verify.add_argument("--samples", type=int, default=2000)
    verify.add_argument("--seed", type=int, default=0)
    return parser


def _add_train(commands) -> None:
    from hfdlab.core.experiment import ALGORITHMS, ENGINES, Experiment
    from hfdlab.core.params import Params

    exp, p = Experiment(), Params()
    train = commands.add_parser(
        "train", help="run the paper's experiment headless",
        description="Train Q-learning, HAQL and HfDAQL side by side (the paper's protocol by "
        "default) and print the summary, the learning curves and the t statistics.",
    )  # fmt: skip
    _add_map(train)
    train.add_argument("--algorithms", default=",".join(exp.algorithms),
                       help=f"comma-separated, from {', '.join(ALGORITHMS)} (default: all)")
    train.add_argument("--episodes", type=int, default=exp.episodes)
    train.add_argument("--sessions", type=int, default=exp.sessions)
    train.add_argument("--demos", type=int, default=exp.demos,
                       help="scripted teacher demonstrations for HfDAQL")
    train.add_argument("--seed", type=int, default=exp.seed)
    for name, help_text in (("tau", "similarity factor τ of the spreading"),
                            ("eta", "heuristic η of a demonstrated pair"),
                            ("xi", "weight ξ of the heuristic"), ("alpha", "learning rate α"),
                            ("gamma", "discount factor γ"), ("epsilon", "exploration rate ε")):
        train.add_argument(f"--{name}", type=float, default=getattr(p, name),
                           help=f"{help_text} (default {getattr(p, name)})")
    train.add_argument("--radius", type=int, default=p.radius,
                       help=f"spreading radius in cells (default {p.radius})")
    train.add_argument("--max-steps", type=int, default=p.max_steps,
                       help="actions after which an episode is truncated")
    train.add_argument("--csv", metavar="FILE", help="write the tidy per-episode results here")
    train.add_argument("--save", metavar="FILE", help="save the session (.hfd) here")
    train.add_argument("--engine", choices=ENGINES, default=exp.engine)
    train.add_argument("--no-plots", action="store_true", help="print the table only")
    train.add_argument("--quiet", action="store_true", help="no progress bars")


def cmd_lab(args: argparse.Namespace) -> int:
    from hfdlab.sim.lab import Lab

    from .drawing import lab_facts, lab_text, legend_text

    lab = Lab.load(args.map)
    console.print(lab_text(lab))
    console.print(legend_text())
    console.print(lab_facts(lab))
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    from pathlib import Path

    from hfdlab.core.experiment import Experiment
    from hfdlab.core.params import Params
    from hfdlab.sim.lab import Lab

    from .train_view import print_results, run_with_progress

    params = Params(alpha=args.alpha, gamma=args.gamma, epsilon=args.epsilon, xi=args.xi,
                    eta=args.eta, tau=args.tau, radius=args.radius,
                    max_steps=args.max_steps)  # fmt: skip
    exp = Experiment(
        algorithms=tuple(a.strip() for a in args.algorithms.split(",") if a.strip()),
        episodes=args.episodes, sessions=args.sessions, demos=args.demos, seed=args.seed,
        engine=args.engine, params=params,
    )  # fmt: skip
    try:
        exp.check()
    except ValueError as exc:
        raise UsageError(f"hfdlab train: {exc}") from None
    for flag, target in (("--csv", args.csv), ("--save", args.save)):
        if target and not Path(target).parent.is_dir():
            raise UsageError(f"hfdlab train: {flag} {target}: no such folder "
                             f"{Path(target).parent}")  # fmt: skip
    lab = Lab.load(args.map)
    results = run_with_progress(console, lab, exp, quiet=args.quiet)
    print_results(console, lab, results, plots=not args.no_plots)
    if args.csv:
        from hfdlab.core.results import write_csv

        try:
            write_csv(results, args.csv)
        except OSError as exc:
            raise UsageError(f"hfdlab train: --csv {args.csv}: {exc.strerror}") from None
        console.print(f"wrote {args.csv}")
    if args.save:
        from hfdlab.saves.session import Session, save_session

        try:
            save_session(args.save, Session.from_results(lab, results))
        except OSError as exc:
            raise UsageError(f"hfdlab train: --save {args.save}: {exc.strerror}") from None
        console.print(f"saved the session to {args.save}")
    return 0


def cmd_app(args: argparse.Namespace, launched: float) -> int:
    """The Textual app. The map file is read and checked here, so that a bad file is
    one line before the screen changes; the rest of the lab is prepared in the app."""
    from hfdlab.sim.maps import load_map

    from .app import HfdLabApp

    app = HfdLabApp(load_map(args.app_map), seed=args.app_seed, launched=launched)
    app.run()
    if app.error:
        raise MapError(app.error)
    return app.return_code or 0


def cmd_replay(args: argparse.Namespace, launched: float) -> int:
    """The app in replay mode on a saved session. The file is read and checked here, so
    that a bad one is one line before the screen changes."""
    from hfdlab.saves.session import load_session

    from .app import HfdLabApp

    session = load_session(args.file)
    app = HfdLabApp(lab=session.lab, seed=session.experiment.seed, launched=launched,
                    session=session, session_path=args.file)  # fmt: skip
    app.run()
    return app.return_code or 0


def _session_file_as_command(argv: list[str]) -> list[str]:
    """`hfdlab [flags] FILE.hfd` means `hfdlab [flags] replay FILE.hfd`."""
    takes_value = {"--map", "--seed"}
    n = 0
    while n < len(argv):
        word = argv[n]
        if word in takes_value:
            n += 2
            continue
        if word.startswith("-"):
            n += 1
            continue
        if word.endswith(".hfd") and word not in COMMANDS:
            return [*argv[:n], "replay", *argv[n:]]
        return argv
    return argv


VERIFY_THRESHOLD = 0.99


def cmd_study(args: argparse.Namespace) -> int:
    from rich.table import Table

    from hfdlab.core.study import demonstration_study
    from hfdlab.sim.lab import Lab

    for flag, value, hi in (("--max-demos", args.max_demos, 100),
                            ("--teacher-seeds", args.teacher_seeds, 1000),
                            ("--sessions", args.sessions, 1000),
                            ("--episodes", args.episodes, 10_000)):  # fmt: skip
        if not 1 <= value <= hi:
            raise UsageError(f"hfdlab study: {flag} {value} must be between 1 and {hi:,}")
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


def cmd_verify(args: argparse.Namespace) -> int:
    from hfdlab.sim.conformance import compare
    from hfdlab.sim.lab import Lab

    if not 1 <= args.samples <= 10_000_000:
        raise UsageError(f"hfdlab verify: --samples {args.samples} must be at least 1")
    lab = Lab.load(args.map)
    with console.status(f"comparing the engines on {args.samples:,} samples..."):
        report = compare(lab, args.samples, args.seed)
    console.print(report.summary(), highlight=False)
    if report.agreement < VERIFY_THRESHOLD:
        console.print(f"[bold red]the fast engine agrees on only {report.agreement:.2%} "
                      f"(below {VERIFY_THRESHOLD:.0%}): do not trust it on this map[/]")
        return 1
    console.print(f"[bold green]the fast engine agrees on {report.agreement:.2%}: it can be "
                  "trusted on this map[/]")  # fmt: skip
    return 0


COMMANDS = {
    "lab": cmd_lab,
    "verify": cmd_verify,
    "study": cmd_study,
    "train": cmd_train,
    "info": lambda args: session_commands.cmd_info(args, console),
    "rerun": lambda args: session_commands.cmd_rerun(args, console),
}
# Commands that open the app, given when the program started (for its timings).
APP_COMMANDS = {"replay": cmd_replay}


def main(argv: list[str] | None = None) -> int:
    import time

    launched = time.perf_counter()
    try:
        argv = sys.argv[1:] if argv is None else list(argv)
        argv = _session_file_as_command(argv)
        full = "train" in argv or "-h" in argv or "--help" in argv
        args = build_parser(train=full).parse_args(argv)
        if args.command is None:
            return cmd_app(args, launched)
        if args.command in APP_COMMANDS:
            return APP_COMMANDS[args.command](args, launched)
        if getattr(args, "map", None) is None:
            args.map = args.app_map  # hfdlab --map FILE lab
        return COMMANDS[args.command](args)
    except (UsageError, MapError, SessionError) as exc:
        err_console.print(f"[bold red]error:[/] {exc}", highlight=False, soft_wrap=True)
        return 2
    except KeyboardInterrupt:
        err_console.print("interrupted")
        return 130


if __name__ == "__main__":
    sys.exit(main())
