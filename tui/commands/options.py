"""Flags shared by the commands that run the experiment (``train``, ``reproduce``): the
parameters, every open choice, the demonstration sets, the greedy evaluation and the
statistics. Light to import: the defaults come from core.params alone."""

from __future__ import annotations

import argparse
import ipaddress
from dataclasses import fields

from hfdlab.core.params import OPEN_CHOICES, Experiment, Params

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


# Flags whose text is not read as a plain number.
_TYPES = {"target_coverage": coverage_target}


def _add_field(group, f) -> None:
    """The flag of a dataclass field: named after it, its help and argparse settings
    from its metadata, its type, choices and default from its default."""
    flag = f"--{f.name.replace('_', '-')}"
    settings = {k: v for k, v in f.metadata.items() if k != "help"}
    settings["help"] = f.metadata["help"].format(default=f.default)
    if isinstance(f.default, bool):
        group.add_argument(flag, action="store_true", **settings)
    elif isinstance(f.default, str):
        group.add_argument(flag, choices=OPEN_CHOICES[f.name], default=f.default, **settings)
    else:
        kind = _TYPES.get(f.name, type(f.default))
        group.add_argument(flag, type=kind, default=f.default, **settings)


def add_params(parser: argparse.ArgumentParser) -> None:
    """The learning parameters and the open choices: a flag for each field of Params
    that has a help text."""
    choices = parser.add_argument_group("the paper's open choices (README: decision table)")
    for f in fields(Params):
        if "help" in f.metadata:
            _add_field(choices if f.name in OPEN_CHOICES else parser, f)


def _experiment_flags(group, evaluation: bool) -> None:
    """A flag for each field of Experiment that has a help text: those of the greedy
    evaluation (eval_…), or the others."""
    for f in fields(Experiment):
        if "help" in f.metadata and f.name.startswith("eval_") == evaluation:
            _add_field(group, f)


def add_demonstrations(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("demonstration sets")
    _experiment_flags(group, evaluation=False)
    group.add_argument("--demos-from", metavar="SOURCE",
                       help="HfDAQL's demonstrations from a saved session FILE.hfd or a "
                       "Minari dataset minari:DATASET_ID (instead of the teacher's)")


def add_evaluation(parser: argparse.ArgumentParser) -> None:
    _experiment_flags(parser.add_argument_group("greedy evaluation apart from training"),
                      evaluation=True)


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
    """The Params of the flags add_params made (a field without a flag: its default)."""
    return Params(**{f.name: getattr(args, f.name) for f in fields(Params) if "help" in f.metadata})


def experiment_from(args: argparse.Namespace, command: str, **overrides) -> Experiment:
    """The experiment the flags ask for, checked (a bad value is a UsageError)."""
    settings = {f.name: getattr(args, f.name) for f in fields(Experiment)
                if f.name not in ("algorithms", "params")}  # fmt: skip
    settings.update(
        algorithms=tuple(a.strip() for a in args.algorithms.split(",") if a.strip()),
        params=params_from(args),
    )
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
