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
    train.add_argument("--demos-from", metavar="SOURCE",
                       help="HfDAQL's demonstrations from a saved session FILE.hfd or a "
                       "Minari dataset minari:DATASET_ID (instead of the teacher's)")
    train.add_argument("--seed", type=int, default=exp.seed)  # checked by Experiment.check
    add_learning_flags(train)
    train.add_argument("--csv", metavar="FILE", help="write the tidy per-episode results here")
    train.add_argument("--save", metavar="FILE", help="save the session (.hfd) here")
    train.add_argument("--engine", choices=ENGINES, default=exp.engine)
    train.add_argument("--no-plots", action="store_true", help="print the table only")
    train.add_argument("--quiet", action="store_true", help="no progress bars")
    train.set_defaults(run=run)


def check_outputs(args: argparse.Namespace) -> None:
    """Every output file, before any training: each one a file hfdlab can write (see
    :func:`hfdlab.core.results.check_target`), and not both the same file."""
    from hfdlab.core.results import TargetError, check_target, same_target

    for flag, target in (("--csv", args.csv), ("--save", args.save)):
        if target is None:
            continue
        try:
            check_target(target)
        except TargetError as exc:
            raise UsageError(f"hfdlab train: {flag} {exc}") from None
    if args.csv is not None and args.save is not None and same_target(args.csv, args.save):
        raise UsageError(f"hfdlab train: --csv and --save name the same file ({args.save}): "
                         "the session would replace the table")  # fmt: skip


def run(args: argparse.Namespace) -> int:
    from hfdlab.sim.lab import Lab

    from ..safe_text import safe_text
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
    check_outputs(args)
    lab = Lab.load(args.map)
    demonstrations = None
    if args.demos_from:
        from hfdlab.saves.container import SessionError
        from hfdlab.saves.minari import DatasetError
        from hfdlab.saves.sources import demonstrations_from

        try:
            demonstrations = demonstrations_from(args.demos_from, lab)
        except (SessionError, DatasetError) as exc:
            raise UsageError(f"hfdlab train: --demos-from {exc}") from None
        if not args.quiet:
            kinds = ", ".join(sorted({d.source for d in demonstrations}))
            console.print(safe_text(f"HfDAQL's demonstrations: {len(demonstrations)} ({kinds}) "
                                    f"from {args.demos_from}"))  # fmt: skip
    results = run_with_progress(console, lab, exp, quiet=args.quiet,
                                demonstrations=demonstrations)  # fmt: skip
    print_results(console, lab, results, plots=not args.no_plots)
    if args.csv is not None:
        from hfdlab.core.results import write_csv

        try:
            write_csv(results, args.csv)
        except OSError as exc:
            raise UsageError(f"hfdlab train: --csv {args.csv}: cannot write "
                             f"({exc.strerror or exc})") from None  # fmt: skip
        console.print(safe_text(f"wrote {args.csv}"))
    if args.save is not None:
        from hfdlab.saves.session import Session, UnsavableSession, save_session

        try:
            save_session(args.save, Session.from_results(lab, results))
        except UnsavableSession as exc:
            raise UsageError(f"hfdlab train: --save {exc}") from None
        except OSError as exc:
            raise UsageError(f"hfdlab train: --save {args.save}: cannot write "
                             f"({exc.strerror or exc})") from None  # fmt: skip
        console.print(safe_text(f"saved the session to {args.save}"))
    return 0
