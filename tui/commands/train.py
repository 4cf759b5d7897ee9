"""``hfdlab train``: the paper's experiment, headless."""

from __future__ import annotations

import argparse

from hfdlab.core.params import ALGORITHMS, ENGINES, Experiment

from . import UsageError, add_learning_flags, add_map, console, learning_params


def add(commands) -> None:
    exp = Experiment()
    train = commands.add_parser(
        "train", help="run the paper's experiment headless",
        description="Train Q-learning, HAQL and HfDAQL side by side (the paper's protocol by "
        "default) and print the summary, the learning curves and the t statistics.",
    )  # fmt: skip
    add_map(train)
    train.add_argument("--algorithms", default=",".join(exp.algorithms),
                       help=f"comma-separated, from {', '.join(ALGORITHMS)} (default: all)")
    train.add_argument("--episodes", type=int, default=exp.episodes)
    train.add_argument("--sessions", type=int, default=exp.sessions)
    train.add_argument("--demos", type=int, default=exp.demos,
                       help="scripted teacher demonstrations for HfDAQL")
    train.add_argument("--seed", type=int, default=exp.seed)
    add_learning_flags(train)
    train.add_argument("--csv", metavar="FILE", help="write the tidy per-episode results here")
    train.add_argument("--save", metavar="FILE", help="save the session (.hfd) here")
    train.add_argument("--engine", choices=ENGINES, default=exp.engine)
    train.add_argument("--no-plots", action="store_true", help="print the table only")
    train.add_argument("--quiet", action="store_true", help="no progress bars")
    train.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from hfdlab.sim.lab import Lab

    from ..train_view import print_results, run_with_progress

    params = learning_params(args)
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
