"""Demonstration sets (SPEC §6): the teacher stream, and the sets an experiment learns from.

One teacher stream serves everything (the lab's teacher key, the training screen,
``hfdlab train``, the study): demonstration t of set m of `size` demonstrations comes
from the seed ``derive_seed(seed, STREAM_TEACHER, size, m, t)``. Sets of one size are
therefore independent of one another, and sets of different sizes share nothing (n
demonstrations are not the first n of n + 1).

The paper's 5 demonstrations covered 64 % of the free area. By default an experiment
takes the first set of the stream whose coverage lies within 64 ± 2 % (and for N sets
the first N such sets), and says which it took.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hfdlab.sim.lab import Lab
from hfdlab.sim.rng import derive_seed

from . import heuristics
from .demonstrations import Demonstration, goal_distances, teacher_demonstration
from .params import Experiment, Params

STREAM_TEACHER = 3  # derive_seed(seed, STREAM_TEACHER, size, set, demonstration)
# Sets of the stream looked at before the search for sets at the target coverage gives
# up (each costs about a millisecond).
MAX_SEARCH = 2_000


@dataclass(frozen=True, eq=False)
class DemoSet:
    """The demonstrations HfDAQL learns from in one block of sessions, with their
    heuristic and its coverage (None when HfDAQL does not run)."""

    demonstrations: list[Demonstration]
    index: int | None  # its number in the teacher stream; None when given
    heuristic: np.ndarray | None = None
    coverage: float | None = None
    origin: str = "teacher"  # "teacher", or where given demonstrations came from

    def describe(self) -> str:
        """E.g. "teacher set 7: 5 demonstrations of 40, 52, 31, 66, 48 actions, coverage 63.1 %"."""
        n = len(self.demonstrations)
        lengths = ", ".join(str(len(d)) for d in self.demonstrations)
        what = f"teacher set {self.index}" if self.index is not None else self.origin
        text = f"{what}: {n} demonstration{'s' * (n != 1)}"
        if n:
            text += f" of {lengths} action{'s' * (lengths != '1')}"
        if self.coverage is not None:
            text += f", coverage {self.coverage:.1%}"
        return text


class NoSetError(ValueError):
    """The teacher stream holds too few sets at the target coverage."""


def teacher_seed(seed: int, size: int, index: int, t: int) -> int:
    """The seed of demonstration t of set `index` of `size` in the stream of `seed`."""
    return derive_seed(seed, STREAM_TEACHER, size, index, t)


def teacher_set(lab: Lab, seed: int, size: int, index: int,
                dist: np.ndarray | None = None) -> list[Demonstration]:  # fmt: skip
    """Set `index` of `size` demonstrations in the teacher stream of `seed`."""
    dist = goal_distances(lab) if dist is None else dist
    return [teacher_demonstration(lab, teacher_seed(seed, size, index, t), dist)
            for t in range(size)]  # fmt: skip


def make_set(lab: Lab, params: Params, demonstrations: Sequence[Demonstration],
             index: int | None = None, origin: str = "teacher",
             heuristic: bool = True) -> DemoSet:  # fmt: skip
    """A set with its heuristic and coverage (with `heuristic` False: neither)."""
    demos = list(demonstrations)
    if not heuristic:
        return DemoSet(demos, index, None, None, origin)
    pairs = [p for d in demos for p in d.pairs()]
    h = heuristics.from_params(lab, pairs, params)
    return DemoSet(demos, index, h, heuristics.coverage_from_params(lab, h, params, pairs), origin)


def within(coverage: float, target: float | None, tolerance: float) -> bool:
    # A hair of slack, so that 62 % is within 64 ± 2 % whatever the rounding.
    return target is None or abs(coverage - target) <= tolerance + 1e-12


def teacher_sets(lab: Lab, exp: Experiment, count: int | None = None) -> list[DemoSet]:
    """The first `count` (default ``exp.demo_sets``) sets of ``exp.demos`` teacher
    demonstrations in the stream of ``exp.seed`` whose coverage lies within
    ``exp.target_coverage`` ± ``exp.coverage_tolerance`` (all of them, in order, when
    the target is None, or when no set can cover anything: no demonstration, η = 0)."""
    count = exp.demo_sets if count is None else count
    target = exp.target_coverage if exp.demos > 0 and exp.params.eta > 0 else None
    dist = goal_distances(lab)
    sets: list[DemoSet] = []
    seen: list[float] = []
    for index in range(MAX_SEARCH if target is not None else count):
        if len(sets) == count:
            break
        candidate = make_set(lab, exp.params, teacher_set(lab, exp.seed, exp.demos, index, dist),
                             index)  # fmt: skip
        seen.append(float(candidate.coverage))
        if within(candidate.coverage, target, exp.coverage_tolerance):
            sets.append(candidate)
    if len(sets) < count:
        p = exp.params
        raise NoSetError(
            f"only {len(sets)} of the first {MAX_SEARCH:,} teacher sets of {exp.demos} "
            f"demonstrations cover {exp.target_coverage:.0%} ± {exp.coverage_tolerance:.0%} "
            f"of the free area (radius {p.radius}, coverage rule {p.coverage_rule!r}: they "
            f"cover {min(seen):.0%}-{max(seen):.0%}); change the target or the tolerance, "
            f"or take the sets as they come (target coverage 'any')"
        )
    return sets


def stream_coverages(lab: Lab, params: Params, seed: int, size: int, count: int) -> np.ndarray:
    """The coverage of the first `count` sets of the stream, none skipped: how much a
    set of `size` teacher demonstrations covers, before any selection."""
    dist = goal_distances(lab)
    return np.array([make_set(lab, params, teacher_set(lab, seed, size, m, dist), m).coverage
                     for m in range(count)])  # fmt: skip


def default_set(lab: Lab, params: Params, seed: int, size: int = 5) -> DemoSet:
    """The set the lab's teacher key, the training screen and ``hfdlab train`` use by
    default: the first of the stream at the paper's coverage."""
    return teacher_sets(lab, Experiment(demos=size, seed=seed, params=params), 1)[0]


def describe_sets(sets: Sequence[DemoSet], exp: Experiment) -> str:
    """One line about where HfDAQL's demonstrations came from, for every output."""
    if not sets:
        return "no demonstrations"
    rule = ""
    selected = exp.target_coverage is not None and exp.demos > 0 and exp.params.eta > 0
    if sets[0].index is not None and selected:
        rule = (f" (the first in the teacher stream of seed {exp.seed} whose coverage lies "
                f"within {exp.target_coverage:.0%} ± {exp.coverage_tolerance:.0%})")
    elif sets[0].index is not None:
        rule = f" (the teacher stream of seed {exp.seed}, in order)"
    if len(sets) == 1:
        return sets[0].describe() + rule
    covs = [s.coverage for s in sets if s.coverage is not None]
    indices = [s.index for s in sets if s.index is not None]
    text = f"{len(sets)} demonstration sets"
    if indices:
        shown = ", ".join(map(str, indices[:8])) + (", …" if len(indices) > 8 else "")
        text = f"{len(sets)} teacher sets ({shown})"
    if covs:
        text += f", coverage {min(covs):.1%}-{max(covs):.1%}"
    return text + rule.replace("the first in", "the first ones in").replace("lies", "lie")


# Where the default set (the first at 64 %, what `hfdlab train`, the app and the lesson
# use) ranks among the reproduction's 20 by HAQL ÷ HfDAQL, early and late (1: the most
# favourable to HfDAQL), with the default map, parameters and seed, as `hfdlab reproduce`
# measured it (its report prints the rank it finds: re-measure when a default changes).
# `hfdlab train` quotes it for that set only.
DEFAULT_SET_RANK = (2, 1)


def default_set_rank(lab: Lab, exp: Experiment, sets: list[DemoSet]) -> tuple[int, int] | None:
    """DEFAULT_SET_RANK when `sets` is the default set of the built-in lab with the
    default parameters, seed and selection (the case it was measured for), else None."""
    from hfdlab.sim.maps import load_map

    default = Experiment()
    if (len(sets) != 1 or sets[0].origin != "teacher" or sets[0].index is None
            or lab.map != load_map(None)
            or (exp.seed, exp.demos, exp.params, exp.target_coverage, exp.coverage_tolerance)
            != (default.seed, default.demos, default.params, default.target_coverage,
                default.coverage_tolerance)):  # fmt: skip
        return None
    first = teacher_sets(lab, default, 1)[0]
    return DEFAULT_SET_RANK if sets[0].index == first.index else None
