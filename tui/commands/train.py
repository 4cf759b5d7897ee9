"""``hfdlab train``: the paper's experiment, headless."""

from __future__ import annotations

import argparse

from hfdlab.core.params import ALGORITHMS, ENGINES, Experiment

from . import UsageError, add_map, console, options


def add(commands) -> None:
    exp = Experiment()
    train = commands.add_parser(
        "train", help="run the paper's experiment headless",
        description="Train Q-learning, HAQL and HfDAQL side by side (the paper's protocol by "
        "default) and print the summary with confidence intervals, the tests against HfDAQL "
        "(raw and with the false discovery rate controlled), the learning curves and the t "
        "statistics.",
    )  # fmt: skip
    add_map(train)
    train.add_argument("--algorithms", default=",".join(exp.algorithms),
                       help=f"comma-separated, from {', '.join(ALGORITHMS)} (default: all)")
    train.add_argument("--episodes", type=int, default=exp.episodes)
    train.add_argument("--sessions", type=int, default=exp.sessions,
                       help="training sessions (per demonstration set)")
    train.add_argument("--seed", type=int, default=exp.seed)  # checked by Experiment.check
    options.add_params(train)
    options.add_demonstrations(train)
    options.add_evaluation(train)
    options.add_statistics(train)
    train.add_argument("--csv", metavar="FILE", help="write the tidy per-episode results here")
    train.add_argument("--eval-csv", metavar="FILE",
                       help="write the greedy evaluation's episodes here (with --eval-every)")
    train.add_argument("--save", metavar="FILE", help="save the session (.hfd) here")
    train.add_argument("--engine", choices=ENGINES, default=exp.engine)
    train.add_argument("--no-plots", action="store_true", help="print the table only")
    train.add_argument("--quiet", action="store_true", help="no progress bars")
    train.set_defaults(run=run)


def check_outputs(args: argparse.Namespace) -> None:
    """Every output file, before any training: each one a file hfdlab can write (see
    :func:`hfdlab.core.results.check_target`), and no two the same file."""
    from hfdlab.core.results import TargetError, check_target, same_target

    outputs = [(flag, target) for flag, target in (("--csv", args.csv),
                                                   ("--eval-csv", args.eval_csv),
                                                   ("--save", args.save)) if target is not None]
    for flag, target in outputs:
        try:
            check_target(target)
        except TargetError as exc:
            raise UsageError(f"hfdlab train: {flag} {exc}") from None
    for n, (flag, target) in enumerate(outputs):
        for other, second in outputs[n + 1:]:
            if same_target(target, second):
                raise UsageError(f"hfdlab train: {flag} and {other} name the same file "
                                 f"({second}): one would replace the other")  # fmt: skip


def run(args: argparse.Namespace) -> int:
    from hfdlab.sim.lab import Lab

    from ..safe_text import safe_text
    from ..train_view import print_results, run_with_progress

    exp = options.experiment_from(args, "train")
    if args.eval_csv is not None and not exp.checkpoints:
        raise UsageError("hfdlab train: --eval-csv needs --eval-every N")
    check_outputs(args)
    lab = Lab.load(args.map)
    sets = options.demonstration_sets(args, lab, exp, "train")
    results = run_with_progress(console, lab, exp, quiet=args.quiet, sets=sets)
    print_results(console, lab, results, plots=not args.no_plots, test=args.test,
                  resample=args.resample)  # fmt: skip
    from hfdlab.core.results import write_csv

    for flag, target, evaluation in (("--csv", args.csv, False),
                                     ("--eval-csv", args.eval_csv, True)):  # fmt: skip
        if target is None:
            continue
        try:
            write_csv(results, target, evaluation)
        except OSError as exc:
            raise UsageError(f"hfdlab train: {flag} {target}: cannot write "
                             f"({exc.strerror or exc})") from None  # fmt: skip
        console.print(safe_text(f"wrote {target}"))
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
