"""Flags shared by the commands that run the experiment (``train``, ``reproduce``): the
parameters, every open choice, the demonstration sets, the greedy evaluation and the
statistics. Light to import: the defaults come from core.params alone."""

from __future__ import annotations

import argparse
import ipaddress

from hfdlab.core.params import (
    ADHOC_READINGS,
    COVERAGE_RULES,
    SPREAD_RULES,
    Experiment,
    Params,
)

from . import UsageError

TESTS = ("paired", "welch", "student")  # core.stats.TESTS, without importing scipy
RESAMPLING = ("sessions", "sets")


def coverage_target(text: str) -> float | None:
    if text.strip().lower() in ("any", "none"):
        return None
    try:
        value = float(text.rstrip("%")) / (100.0 if text.endswith("%") else 1.0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a share (0.64, 64%) or 'any'") from None
    return value


def host_name(text: str) -> str:
    """An argparse type: a host name or address the resolver can be asked about. The
    resolver's IDNA codec refuses some names outright (an empty label, as in ``a..b``,
    or one over 63 characters) with a UnicodeError: here that is a one-line error."""
    try:
        ipaddress.ip_address(text.strip("[]"))
        return text
    except ValueError:
        pass
    try:
        text.encode("idna")
    except UnicodeError as exc:
        reason = exc.__cause__ or exc
        shown = text if len(text) <= 40 else text[:37] + "..."
        raise argparse.ArgumentTypeError(f"{shown!r} is not a host name ({reason})") from None
    return text


def scheduler_address(text: str) -> str:
    """An argparse type for ``--scheduler tcp://HOST:PORT``: HOST a host_name. The rest
    of the address is checked where it is used (core.executors)."""
    host = text.removeprefix("tcp://").rpartition(":")[0].strip("[]")
    if host:
        host_name(host)
    return text


def add_params(parser: argparse.ArgumentParser) -> None:
    """The learning parameters and the open choices (Params)."""
    p = Params()
    for name, help_text in (("tau", "similarity factor τ of the spreading"),
                            ("eta", "heuristic η of a demonstrated pair"),
                            ("xi", "weight ξ of the heuristic"), ("alpha", "learning rate α"),
                            ("gamma", "discount factor γ"), ("epsilon", "exploration rate ε"),
                            ("q0", "initial Q(s, a), Q₀")):  # fmt: skip
        parser.add_argument(f"--{name}", type=float, default=getattr(p, name),
                            help=f"{help_text} (default {getattr(p, name)})")
    parser.add_argument("--radius", type=int, default=p.radius,
                        help=f"spreading radius in cells (default {p.radius})")
    parser.add_argument("--max-steps", type=int, default=p.max_steps,
                        help="actions after which an episode is truncated")
    choices = parser.add_argument_group("the paper's open choices (README: decision table)")
    choices.add_argument("--adhoc-reading", choices=tuple(ADHOC_READINGS), default=p.adhoc_reading,
                         help="which headings 'east or south-east' means for HAQL: arc = bins "
                         "14, 15, 0; points = 14, 0; wide = 13-1 (default arc)")
    choices.add_argument("--spread-rule", choices=SPREAD_RULES, default=p.spread_rule,
                         help="what the other headings of a demonstrated pair get: the same "
                         "action, or the turn back towards the demonstrated heading "
                         "(default same_action)")
    choices.add_argument("--spread-blocked", action="store_true",
                         help="let pairs demonstrated in cells that are not free spread into "
                         "the free cells beside them (default: they keep their own H)")
    choices.add_argument("--coverage-rule", choices=COVERAGE_RULES, default=p.coverage_rule,
                         help="what coverage counts: any H > 0, strong ξH ≥ 1, or the cells "
                         "visited by the demonstrations (default any)")


def add_demonstrations(parser: argparse.ArgumentParser) -> None:
    exp = Experiment()
    group = parser.add_argument_group("demonstration sets")
    group.add_argument("--demos", type=int, default=exp.demos,
                       help=f"scripted teacher demonstrations in a set (default {exp.demos})")
    group.add_argument("--demo-sets", type=int, default=exp.demo_sets, metavar="N",
                       help="run the protocol over N independent demonstration sets, each "
                       "with sessions of its own (default 1)")
    group.add_argument("--target-coverage", type=coverage_target, default=exp.target_coverage,
                       metavar="SHARE", help="take the teacher sets whose coverage lies "
                       "within SHARE ± the tolerance, or 'any' for every set in order "
                       "(default 0.64, the paper's)")
    group.add_argument("--coverage-tolerance", type=float, default=exp.coverage_tolerance,
                       metavar="SHARE", help="(default 0.02)")
    group.add_argument("--demos-from", metavar="SOURCE",
                       help="HfDAQL's demonstrations from a saved session FILE.hfd or a "
                       "Minari dataset minari:DATASET_ID (instead of the teacher's)")


def add_evaluation(parser: argparse.ArgumentParser) -> None:
    exp = Experiment()
    group = parser.add_argument_group("greedy evaluation apart from training")
    group.add_argument("--eval-every", type=int, default=exp.eval_every, metavar="N",
                       help="every N episodes, run the greedy policy (ε = 0, no learning) "
                       "from fixed seeded starts (default 0: never)")
    group.add_argument("--eval-episodes", type=int, default=exp.eval_episodes, metavar="N",
                       help=f"greedy episodes per checkpoint (default {exp.eval_episodes})")
    group.add_argument("--eval-max-steps", type=int, default=exp.eval_max_steps, metavar="N",
                       help=f"a greedy episode is cut here (default {exp.eval_max_steps:,})")


def add_statistics(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("statistics")
    group.add_argument("--test", choices=TESTS, default="paired",
                       help="the per-episode and early-episode test against HfDAQL: paired "
                       "t (the design: same starts), Welch's t, or the paper's Student's t "
                       "(default paired)")
    group.add_argument("--resample", choices=RESAMPLING, default="sets",
                       help="the unit of the intervals and tests: sets (default; with more "
                       "than one demonstration set, a two-stage bootstrap of sets then "
                       "sessions, tests on set means) or sessions (within fixed sets: "
                       "conditional on the sets drawn)")


def params_from(args: argparse.Namespace) -> Params:
    return Params(alpha=args.alpha, gamma=args.gamma, epsilon=args.epsilon, xi=args.xi,
                  eta=args.eta, tau=args.tau, radius=args.radius, max_steps=args.max_steps,
                  q0=args.q0, adhoc_reading=args.adhoc_reading, spread_rule=args.spread_rule,
                  spread_blocked=args.spread_blocked,
                  coverage_rule=args.coverage_rule)  # fmt: skip


def experiment_from(args: argparse.Namespace, command: str, **overrides) -> Experiment:
    """The experiment the flags ask for, checked (a bad value is a UsageError)."""
    settings = dict(
        algorithms=tuple(a.strip() for a in args.algorithms.split(",") if a.strip()),
        episodes=args.episodes, sessions=args.sessions, demos=args.demos, seed=args.seed,
        engine=args.engine, params=params_from(args), demo_sets=args.demo_sets,
        target_coverage=args.target_coverage, coverage_tolerance=args.coverage_tolerance,
        eval_every=args.eval_every, eval_episodes=args.eval_episodes,
        eval_max_steps=args.eval_max_steps,
    )  # fmt: skip
    settings.update(overrides)
    return checked(Experiment(**settings), command)


def checked(exp: Experiment, command: str) -> Experiment:
    """`exp`, if Experiment.check passes; else a UsageError naming `command`."""
    try:
        exp.check()
    except ValueError as exc:
        raise UsageError(f"hfdlab {command}: {exc}") from None
    return exp


def demonstration_sets(args: argparse.Namespace, lab, exp: Experiment, command: str):
    """The sets HfDAQL learns from: --demos-from, or the teacher's (a stream without
    enough sets at the target coverage is a UsageError)."""
    from hfdlab.core.demo_sets import NoSetError, make_set, teacher_sets

    if args.demos_from:
        from hfdlab.saves.container import SessionError
        from hfdlab.saves.minari import DatasetError
        from hfdlab.saves.sources import demonstrations_from

        if exp.demo_sets != 1:
            raise UsageError(f"hfdlab {command}: --demos-from gives one demonstration set; "
                             f"--demo-sets must be 1")  # fmt: skip
        try:
            demos = demonstrations_from(args.demos_from, lab)
        except (SessionError, DatasetError) as exc:
            raise UsageError(f"hfdlab {command}: --demos-from {exc}") from None
        origin = "".join(c for c in args.demos_from if c.isprintable())
        return [make_set(lab, exp.params, demos, None, origin, "hfdaql" in exp.algorithms)]
    if "hfdaql" not in exp.algorithms:
        return None
    try:
        return teacher_sets(lab, exp)
    except NoSetError as exc:
        raise UsageError(f"hfdlab {command}: {exc}") from None
