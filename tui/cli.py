"""The command line: ``hfdlab [command] [flags]``. Thin: it parses, calls the rooms
below and prints with rich. A mistake a user can make is one line and exit 2."""

from __future__ import annotations

import argparse
import sys

from rich.console import Console

from hfdlab.sim.maps import MapError

console = Console()
err_console = Console(stderr=True)


class UsageError(Exception):
    """A bad flag or value: printed as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, not usage + traceback
        raise UsageError(f"{self.prog}: {message}")


def _add_map(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--map", metavar="FILE", help="a TOML map file (default: the FEI lab)")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="hfdlab", description=__doc__.split("\n")[0])
    commands = parser.add_subparsers(dest="command", parser_class=_Parser)
    lab = commands.add_parser("lab", help="draw the lab and its free cells")
    _add_map(lab)
    _add_train(commands)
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
    if args.csv:
        folder = Path(args.csv).parent
        if not folder.is_dir():
            raise UsageError(f"hfdlab train: --csv {args.csv}: no such folder {folder}")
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
    return 0


COMMANDS = {"lab": cmd_lab, "train": cmd_train}


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        command = args.command or "lab"
        if args.command is None:
            args.map = None
        return COMMANDS[command](args)
    except (UsageError, MapError) as exc:
        err_console.print(f"[bold red]error:[/] {exc}", highlight=False, soft_wrap=True)
        return 2
    except KeyboardInterrupt:
        err_console.print("interrupted")
        return 130


if __name__ == "__main__":
    sys.exit(main())
