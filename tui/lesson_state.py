"""Where a lesson stands: the chapter open, the live values its text shows, and whether
the chapter's thing to try has happened yet.

Plain Python (no Textual): the app tells a :class:`LessonState` what happens (a key, a
parameter set, a demonstration recorded, a back-off, a training finished, an inspector
step, a cell selected) and shows what it says. The live values come from
:func:`live_values`, one string per placeholder of :data:`lessons.PLACEHOLDERS`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from hfdlab.core.params import Params
from hfdlab.core.stats import format_duration
from hfdlab.sim.vocabulary import BIN_DEGREES

from .lessons import (
    AFTER_TRAINING,
    HEURISTIC_PARAMS,
    PLACEHOLDERS,
    Chapter,
    Lesson,
    fill,
    placeholders,
)

if TYPE_CHECKING:
    from hfdlab.core.experiment import Results
    from hfdlab.sim.lab import Lab

DASH = "—"


def _g(v: float) -> str:
    return f"{v:g}"


def live_values(params: Params, lab: Lab | None = None, *, coverage: float | None = None,
                demonstrations: Sequence = (), pose: tuple[float, float, float] | None = None,
                h: np.ndarray | None = None, results: Results | None = None,
                episodes: int = 500, sessions: int = 10, seed: int = 0) -> dict[str, str]:
    """Every placeholder's value as text ("—" where there is none yet): the parameters,
    the lab, the heuristic, the robot at `pose` (x, y, θ in radians) and the results."""
    from hfdlab.core.policy import reward_reach

    p = params
    v = dict.fromkeys(PLACEHOLDERS, DASH)
    d = Params()
    v.update(default_alpha=_g(d.alpha), default_gamma=_g(d.gamma),
             default_epsilon=_g(d.epsilon), default_xi=_g(d.xi), default_eta=_g(d.eta),
             default_tau=f"{d.tau:.2f}", default_radius=str(d.radius))  # fmt: skip
    v.update(alpha=_g(p.alpha), gamma=_g(p.gamma), epsilon=_g(p.epsilon), xi=_g(p.xi),
             eta=_g(p.eta), tau=f"{p.tau:.2f}", radius=str(p.radius), adhoc=_g(p.adhoc),
             reach=str(reward_reach(p.gamma)), episodes=f"{episodes:,}",
             sessions=f"{sessions:,}", seed=str(seed),
             demos=str(len(demonstrations)),
             demo_actions=f"{sum(len(d) for d in demonstrations):,}")  # fmt: skip
    if coverage is not None:
        v["coverage"] = f"{coverage:.0%}"
    if lab is not None:
        m = lab.map
        v.update(nx=str(lab.nx), ny=str(lab.ny), cell=_g(lab.cell), width=f"{m.width:.2f}",
                 height=f"{m.height:.2f}", states=f"{lab.n_states:,}",
                 free_cells=f"{int(lab.free.sum()):,}")  # fmt: skip
        if pose is not None:
            x, y, theta = pose
            s = lab.pose_state(x, y, theta)
            i, j, k = lab.decode(s)
            v.update(i=str(i), j=str(j), k=str(k), theta=f"{k * BIN_DEGREES:g}", state=f"{s:,}")
            if h is not None:
                v.update(h_forward=f"{h[s, 0]:.3g}", h_cw=f"{h[s, 1]:.3g}",
                         h_ccw=f"{h[s, 2]:.3g}")  # fmt: skip
    if results is not None:
        _result_values(v, results)
    return v


def _result_values(v: dict[str, str], results: Results) -> None:
    """ep1_*, time1_*, last50_*: means over the sessions that ran them."""
    steps = results.field("steps")
    seconds = results.field("robot_seconds")
    for a, name in enumerate(results.experiment.algorithms):
        done = results.done[a]
        ran = done > 0
        if not ran.any():
            continue
        v[f"ep1_{name}"] = f"{steps[a, ran, 0].mean():,.0f}"
        v[f"time1_{name}"] = format_duration(float(seconds[a, ran, 0].mean()))
        reached = int(done[ran].min())
        tail = steps[a, ran, max(0, reached - 50):reached]
        if tail.size:
            v[f"last50_{name}"] = f"{tail.mean():,.0f}"


@dataclass
class LessonState:
    """The chapter open and its thing to try; `values` are the live values last given."""

    lesson: Lesson
    chapter_index: int = 0
    values: Mapping[str, str] = field(default_factory=dict)
    was: dict[str, str] = field(default_factory=dict)  # the values when the chapter opened
    count: int = 0  # towards the thing to try
    done: bool = False  # the thing to try has happened
    begun: bool = False  # something counted towards it: `was` stays as it was then

    @property
    def noticed(self) -> str:
        """What the lesson says now that the thing to try happened ("" until then), with
        the live values of now: a coverage that is still being spread follows."""
        tried = self.chapter.tried
        return self.fill(tried.noticed) if self.done and tried is not None else ""

    @property
    def chapter(self) -> Chapter:
        return self.lesson.chapters[self.chapter_index]

    @property
    def first(self) -> bool:
        return self.chapter_index == 0

    @property
    def last(self) -> bool:
        return self.chapter_index == len(self.lesson.chapters) - 1

    def open(self, index: int, values: Mapping[str, str]) -> Chapter:
        """Open chapter `index` (clamped): its thing to try starts from nothing."""
        self.chapter_index = min(max(index, 0), len(self.lesson.chapters) - 1)
        self.values = dict(values)
        self.was = dict(values)
        self.count, self.done, self.begun = 0, False, False
        return self.chapter

    def step(self, by: int, values: Mapping[str, str]) -> bool:
        """The next (+1) or previous (−1) chapter; False if there is none."""
        index = self.chapter_index + by
        if not 0 <= index < len(self.lesson.chapters):
            return False
        self.open(index, values)
        return True

    def fill(self, text: str) -> str:
        """A text of the chapter with its live values (and {was_…} those before the thing
        to try began)."""
        return fill(text, self._both())

    def _both(self) -> dict[str, str]:
        both = dict(self.values)
        both.update({f"was_{k}": v for k, v in self.was.items()})
        return both

    def unknown(self) -> str:
        """What a "—" in the chapter on view means, or "" when it shows none: the values
        that only a training gives, or others not known yet (H still being spread)."""
        chapter, both = self.chapter, self._both()
        texts = [chapter.text, *chapter.equations]
        if chapter.tried is not None:
            texts.append(chapter.tried.noticed if self.done else chapter.tried.say)
        missing = {n for t in texts for n in placeholders(t) if both.get(n, DASH) == DASH}
        if not missing:
            return ""
        if {n.removeprefix("was_") for n in missing} & AFTER_TRAINING:
            return f"{DASH}: known once trained (F5 on the training screen)"
        return f"{DASH}: not known yet"

    # -- what happens in the app --------------------------------------------------------

    def update(self, values: Mapping[str, str]) -> None:
        """New live values (a heuristic spread, the robot moved). Until the thing to try
        has begun they are also the values it starts from ({was_…}): a coverage that
        arrives after the chapter opened is the one a change is measured against."""
        self.values = dict(values)
        if not self.begun:
            self.was = dict(values)

    def waiting_for(self, values: Mapping[str, str] | None = None) -> str:
        """What the thing to try needs first, or "": a change to the heuristic's
        parameters means something only once there is a demonstration to spread."""
        tried = self.chapter.tried
        demos = (self.values if values is None else values).get("demos", "0")
        if (tried is not None and not self.done and tried.when == "param"
                and tried.name in HEURISTIC_PARAMS and demos == "0"):
            return "First: t for the teacher's demonstrations (or drive one)."
        return ""

    def happened(self, what: str, values: Mapping[str, str], *, key: str = "",
                 params: Params | None = None, count: int = 1) -> bool:
        """Something happened: a "key" (its name), "param" (the new parameters),
        "demonstration", "backoff", "steps", "h-decided" (`count` of them), "training"
        or "cell". True when it completes the chapter's thing to try, which is then
        noticed (once)."""
        tried = self.chapter.tried
        if (tried is None or self.done or tried.when != what or self.waiting_for(values)
                or (what == "key" and key != tried.key)):  # fmt: skip
            self.update(values)
            return False
        if what == "param" and not self.begun:
            # A step towards the value asked for begins it (a step away does not): its
            # {was_…} are the values of just before (self.values, not yet updated).
            value = getattr(params, tried.name) if params is not None else math.nan
            try:
                before = float(self.values.get(tried.name, "nan"))
            except ValueError:
                before = math.nan
            if not math.isnan(before) and (tried.param_distance(float(value))
                                           >= tried.param_distance(before)):
                self.update(values)
                return False
        # It counts: {was_…} stay the values of just before it (not yet updated).
        self.begun = True
        self.values = dict(values)
        if what == "key":
            self.count += 1
            done = self.count >= tried.times
        elif what == "param":
            value = getattr(params, tried.name) if params is not None else math.nan
            done = tried.param_reached(float(value))
        elif what in ("demonstration", "backoff", "steps", "h-decided"):
            self.count += count
            done = self.count >= tried.count
        else:  # training, cell
            done = True
        self.done = done
        return done

    def progress(self) -> str:
        """How far the thing to try has got, e.g. "1 of 2", or "" when there is nothing to
        count."""
        tried = self.chapter.tried
        if tried is None or self.done:
            return ""
        target = tried.times if tried.when == "key" else tried.count
        if tried.when in ("key", "demonstration", "backoff", "steps", "h-decided") and target > 1:
            return f"{min(self.count, target)} of {target}"
        return ""
