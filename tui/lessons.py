"""Lessons are files: the walkthrough's chapters as TOML data that a teacher can copy and
change (the format is documented in the README, "Lessons are files").

Loading a lesson reads TOML and nothing else: no code, no markup (text is shown as
plain text), control characters stripped. Everything is checked once, at load: the
keys and their types, the screens, views and algorithms, the thing to try (from a small
fixed vocabulary) and every ``{placeholder}`` in the text. A problem is a
:class:`LessonError` of one line naming the file, the chapter and what is wrong.

This module imports no Textual: the command line checks a lesson before the app starts.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from hfdlab.sim.files import NotARegularFile, TomlProblem, parse_toml, read_regular, shown

FORMAT = 1
MAX_BYTES = 1 << 20  # a lesson is text; a bigger file is not one
MAX_CHAPTERS = 100
# What one lesson may hold, far above the built-in one (titles of 49 characters, texts
# of 638, 18 placeholders and 3 equations a chapter): the pane draws a chapter's text
# whole, and a 500,000-character text made every key in the lab wait seconds.
MAX_TITLE_CHARS = 200  # the lesson's title and each chapter's
MAX_TEXT_CHARS = 10_000  # a chapter's text
MAX_SAY_CHARS = 1_000  # the thing to try: what it says and what it notices
MAX_EQUATIONS = 20  # a chapter's equations, each a line
MAX_EQUATION_CHARS = 200
MAX_PLACEHOLDERS = 200  # {placeholders} in all the texts of one chapter
BUILT_IN = "paper.toml"

# The live values a text can show, {name}; {was_name} is the value when the chapter opened.
PLACEHOLDERS = {
    "alpha": "learning rate α of eq. (1)",
    "gamma": "discount factor γ of eq. (1)",
    "epsilon": "exploration rate ε of eqs. (2) and (4)",
    "xi": "weight ξ of H in eq. (4)",
    "eta": "η, the heuristic of a demonstrated pair",
    "tau": "similarity factor τ of eq. (3)",
    "radius": "spreading radius, cells",
    "adhoc": "HAQL's ad hoc heuristic value",
    "coverage": "share of the free cells that H covers, e.g. 64 %",
    "demos": "demonstrations recorded in the lab",
    "demo_actions": "actions in those demonstrations",
    "nx": "columns of the grid",
    "ny": "rows of the grid",
    "cell": "cell edge, m",
    "width": "room width, m",
    "height": "room height, m",
    "states": "number of states, nx·ny·16",
    "free_cells": "free cells",
    "i": "the robot's column",
    "j": "the robot's row",
    "k": "the robot's heading bin",
    "theta": "the robot's heading, degrees",
    "state": "the robot's state index (j·nx + i)·16 + k",
    "h_forward": "H(s, FORWARD) at the robot's state",
    "h_cw": "H(s, TURN_CW) at the robot's state",
    "h_ccw": "H(s, TURN_CCW) at the robot's state",
    "default_radius": "the default spreading radius, which hfdlab chose (the paper gives none)",
    "default_tau": "the default τ (hfdlab train's)",
    "default_eta": "the default η (hfdlab train's)",
    "default_xi": "the default ξ (hfdlab train's)",
    "default_alpha": "the default α (hfdlab train's)",
    "default_gamma": "the default γ (hfdlab train's)",
    "default_epsilon": "the default ε (hfdlab train's)",
    "reach": "steps from the goal within which V > 0 can be learnt, from γ and the rewards",
    "episodes": "episodes per session of the training",
    "sessions": "training sessions",
    "seed": "the seed",
    "ep1_q": "Q-learning's steps in episode 1, mean over sessions (— before training)",
    "ep1_haql": "HAQL's steps in episode 1",
    "ep1_hfdaql": "HfDAQL's steps in episode 1",
    "time1_q": "Q-learning's robot time in episode 1",
    "time1_haql": "HAQL's robot time in episode 1",
    "time1_hfdaql": "HfDAQL's robot time in episode 1",
    "last50_q": "Q-learning's mean steps over the last 50 episodes",
    "last50_haql": "HAQL's mean steps over the last 50 episodes",
    "last50_hfdaql": "HfDAQL's mean steps over the last 50 episodes",
}

# The keys a text can name, {key:name}: each is shown as the key in use, so that a
# served lesson names the letter a browser leaves to the page (F5 → r). Which binding
# each names, and so its key and what it does, is the app's key map's to say
# (hfdlab.tui.keys.LESSON_KEYS, which has Textual; this module has none).
KEY_PLACEHOLDERS = (
    "train", "stop", "training", "inspect", "help", "lesson", "next_chapter",
    "previous_chapter", "back", "step", "finish", "next_episode", "skip", "overlay",
    "heading", "play", "faster", "slower", "figure3", "figure4", "figure5", "decides",
    "moving_mean", "zoom", "band", "teacher", "cells",
)

SCREENS = {
    "lab": ("map", "heat", "sonar", "h-inspector"),
    "training": ("inspector", "curves", "t", "footprint", "summary", "policy", "decides"),
}
ALGORITHMS = ("q", "haql", "hfdaql")
PARAMS = ("alpha", "gamma", "epsilon", "xi", "eta", "tau", "radius")
# The thing to try: when = ..., with the fields each one takes (name: type).
TRIES: dict[str, dict[str, type]] = {
    "key": {"key": str, "times": int},  # a key pressed `times` times (Textual's key name)
    "param": {"name": str, "equals": float, "at_most": float, "at_least": float},
    "demonstration": {"count": int},  # `count` demonstrations recorded in the chapter
    "backoff": {"count": int},  # the robot backed off `count` times in the lab
    "training": {},  # a training finished
    "steps": {"count": int},  # `count` steps taken in the inspector
    "h-decided": {"count": int},  # the inspector showed `count` choices that H decided
    "cell": {},  # a cell selected in the H inspector
}
TRY_TEXT = {"say": str, "noticed": str, "when": str}
CHAPTER_KEYS = {"title": str, "screen": str, "show": str, "algorithm": str, "text": str,
                "equations": list, "try": dict, "minutes": int}  # fmt: skip
MAX_MINUTES = 600  # a chapter's suggested time in class (the handout prints it)

# The values that only a training gives (shown as "—" until then).
AFTER_TRAINING = frozenset(n for n in PLACEHOLDERS if n.split("_")[0] in ("ep1", "time1",
                                                                          "last50"))
# The parameters that shape H: changing them means something only once there is a
# demonstration to spread.
HEURISTIC_PARAMS = ("eta", "tau", "radius")

_PLACEHOLDER = re.compile(r"\{\{|\}\}|\{([^{}]*)\}|[{}]")
_CONTROL = re.compile(r"[\x00-\x08\x0b-\x1f\x7f-\x9f]")


class LessonError(Exception):
    """A lesson file that cannot be used: one line naming the file and the problem."""


@dataclass(frozen=True)
class Try:
    """The thing to try in a chapter, and what the lesson says when it happens."""

    when: str
    say: str
    noticed: str
    key: str = ""
    times: int = 1
    name: str = ""
    equals: float | None = None
    at_most: float | None = None
    at_least: float | None = None
    count: int = 1

    def param_distance(self, value: float) -> float:
        """For when = "param": how far `value` is from the chapter's condition (0: met)."""
        far = 0.0
        if self.equals is not None:
            far += abs(value - self.equals)
        if self.at_most is not None:
            far += max(0.0, value - self.at_most)
        if self.at_least is not None:
            far += max(0.0, self.at_least - value)
        return far

    def param_reached(self, value: float) -> bool:
        """For when = "param": whether `value` satisfies the chapter's condition."""
        if self.equals is not None and abs(value - self.equals) > 1e-9:
            return False
        if self.at_most is not None and value > self.at_most + 1e-9:
            return False
        return not (self.at_least is not None and value < self.at_least - 1e-9)


@dataclass(frozen=True)
class Chapter:
    title: str
    text: str
    screen: str = "lab"
    show: str = "map"
    algorithm: str = "hfdaql"
    equations: tuple[str, ...] = ()
    tried: Try | None = None
    minutes: int | None = None  # the suggested time in class, if the lesson gives one


@dataclass(frozen=True)
class Lesson:
    title: str
    chapters: tuple[Chapter, ...]
    source: str = field(default="")


def fill(text: str, values: Mapping[str, str]) -> str:
    """The text with each {name} replaced by its live value ("—" if it has none yet);
    {{ and }} are braces. The names were checked when the lesson was loaded."""

    def one(m: re.Match) -> str:
        if m.group(0) in ("{{", "}}"):
            return m.group(0)[0]
        return values.get(m.group(1), "—")

    return _PLACEHOLDER.sub(one, text)


def placeholders(text: str) -> list[str]:
    """The names of the {placeholders} of a text; a lone brace is a name of "{"."""
    names = []
    for m in _PLACEHOLDER.finditer(text):
        if m.group(0) in ("{{", "}}"):
            continue
        names.append(m.group(1) if m.group(1) is not None else m.group(0))
    return names


def _known(name: str) -> bool:
    if name.startswith("key:"):
        return name[4:] in KEY_PLACEHOLDERS
    return name in PLACEHOLDERS or (name.startswith("was_") and name[4:] in PLACEHOLDERS)


def load_lesson(path: str | Path | None = None) -> Lesson:
    """Read and check a lesson file; None is the built-in lesson."""
    if path is None:
        data = resources.files("hfdlab.tui").joinpath("data", BUILT_IN).read_bytes()
        return parse_lesson(data, f"built-in lesson {BUILT_IN}")
    source = str(path)
    try:
        data = read_regular(path, MAX_BYTES)
    except NotARegularFile as exc:
        raise LessonError(f"{source}: {exc}") from None
    except FileNotFoundError:
        raise LessonError(f"{source}: no such lesson file") from None
    except OSError as exc:
        raise LessonError(f"{source}: cannot be read ({exc.strerror})") from None
    return parse_lesson(data, source)


def parse_lesson(data: bytes, source: str) -> Lesson:
    """Check the bytes of a lesson file; `source` names it in every message."""
    if len(data) > MAX_BYTES:
        raise LessonError(f"{source}: too big for a lesson (at most {MAX_BYTES:,} bytes)")
    try:
        doc = parse_toml(data.decode("utf-8"), "a lesson")
    except UnicodeDecodeError:
        raise LessonError(f"{source}: not UTF-8 text") from None
    except TomlProblem as exc:
        raise LessonError(f"{source}: {_clean(str(exc))}") from None
    return _Checker(source).lesson(doc)


def _finite(value: float) -> bool:
    try:
        return math.isfinite(float(value))
    except OverflowError:
        return False


def _clean(text: str) -> str:
    """One line, no control characters (file text is printed as it is, never as markup)."""
    return _CONTROL.sub("", text.replace("\r\n", "\n").replace("\t", "    "))


class _Checker:
    def __init__(self, source: str):
        self.source = source
        self.where = ""

    def fail(self, problem: str) -> LessonError:
        where = f" {self.where}:" if self.where else ""
        return LessonError(_clean(f"{self.source}:{where} {problem}").replace("\n", " "))

    def lesson(self, doc: dict) -> Lesson:
        unknown = sorted(set(doc) - {"lesson", "chapter"})
        if unknown:
            raise self.fail(f"unknown key {shown(unknown[0])} (a lesson has [lesson] and "
                            f"[[chapter]])")  # fmt: skip
        head = doc.get("lesson")
        if not isinstance(head, dict):
            raise self.fail("no [lesson] table (with title and format)")
        self.where = "[lesson]"
        extra = sorted(set(head) - {"title", "format"})
        if extra:
            raise self.fail(f"unknown key {shown(extra[0])} (it takes title and format)")
        title = self.text(head, "title", required=True)
        fmt = head.get("format")
        if fmt != FORMAT:
            raise self.fail(f"format = {shown(fmt)}: this hfdlab reads lesson format {FORMAT}")
        self.where = ""
        chapters = doc.get("chapter")
        if not isinstance(chapters, list) or not chapters:
            raise self.fail("no chapters: add [[chapter]] tables")
        if len(chapters) > MAX_CHAPTERS:
            raise self.fail(f"{len(chapters)} chapters: at most {MAX_CHAPTERS}")
        out = []
        for n, chapter in enumerate(chapters, start=1):
            self.where = f"chapter {n}"
            if not isinstance(chapter, dict):
                raise self.fail("is not a table")
            out.append(self.chapter(chapter))
        return Lesson(title, tuple(out), self.source)

    def text(self, table: dict, key: str, required: bool = False, limit: int = MAX_TITLE_CHARS
             ) -> str:  # fmt: skip
        if key not in table:
            if required:
                raise self.fail(f"{key} is missing")
            return ""
        value = table[key]
        if not isinstance(value, str):
            raise self.fail(f"{key} must be text, not {type(value).__name__}")
        if required and not value.strip():
            raise self.fail(f"{key} is empty")
        if len(value) > limit:
            raise self.fail(f"{key} is {len(value):,} characters long, more than the "
                            f"{limit:,} a lesson may have")  # fmt: skip
        return self.checked(value, key)

    def checked(self, value: str, label: str) -> str:
        """The text, cleaned, once each of its placeholders is known."""
        value = _clean(value).strip("\n")
        for name in placeholders(value):
            if name in ("{", "}"):
                raise self.fail(f"{label}: a lone {name!r} (write {{{{ or }}}} for a brace)")
            if name.startswith("key:") and not _known(name):
                raise self.fail(f"{label}: unknown key name {{{name}}} (choose from "
                                f"{', '.join(KEY_PLACEHOLDERS)})")  # fmt: skip
            if not _known(name):
                raise self.fail(f"{label}: unknown placeholder {{{name}}}")
        return value

    def chapter(self, chapter: dict) -> Chapter:
        for key, value in chapter.items():
            kind = CHAPTER_KEYS.get(key)
            if kind is None:
                raise self.fail(f"unknown key {shown(key)} (a chapter takes "
                                f"{', '.join(CHAPTER_KEYS)})")  # fmt: skip
            if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
                raise self.fail(f"{key} must be a whole number of minutes" if kind is int
                                else f"{key} must be {'a table' if kind is dict else 'a list'}"
                                if kind is not str else f"{key} must be text")  # fmt: skip
        title = self.text(chapter, "title", required=True)
        self.where += f' ("{title if len(title) <= 50 else title[:49] + "…"}")'
        text = self.text(chapter, "text", required=True, limit=MAX_TEXT_CHARS)
        screen = chapter.get("screen", "lab")
        if screen not in SCREENS:
            raise self.fail(f"screen = {shown(screen)}: choose from {', '.join(SCREENS)}")
        show = chapter.get("show", SCREENS[screen][0])
        if show not in SCREENS[screen]:
            raise self.fail(f"show = {shown(show)} is not a view of the {screen} screen "
                            f"(choose from {', '.join(SCREENS[screen])})")  # fmt: skip
        algorithm = chapter.get("algorithm", "hfdaql")
        if algorithm not in ALGORITHMS:
            raise self.fail(f"algorithm = {shown(algorithm)}: choose from {', '.join(ALGORITHMS)}")
        equations = []
        if len(chapter.get("equations", [])) > MAX_EQUATIONS:
            raise self.fail(f"{len(chapter['equations']):,} equations, more than the "
                            f"{MAX_EQUATIONS} a chapter may have")  # fmt: skip
        for n, line in enumerate(chapter.get("equations", []), start=1):
            if not isinstance(line, str):
                raise self.fail(f"equation {n} must be text")
            if len(line) > MAX_EQUATION_CHARS:
                raise self.fail(f"equation {n} is {len(line):,} characters long, more than "
                                f"the {MAX_EQUATION_CHARS} a lesson may have")  # fmt: skip
            equations.append(self.checked(line, f"equation {n}").replace("\n", " "))
        tried = self.tried(chapter["try"]) if "try" in chapter else None
        texts = [text, *equations, *((tried.say, tried.noticed) if tried else ())]
        count = sum(len(placeholders(t)) for t in texts)
        if count > MAX_PLACEHOLDERS:
            raise self.fail(f"{count:,} placeholders, more than the {MAX_PLACEHOLDERS} a "
                            f"chapter may have")  # fmt: skip
        minutes = chapter.get("minutes")
        if minutes is not None and not 1 <= minutes <= MAX_MINUTES:
            raise self.fail(f"minutes = {minutes} must be between 1 and {MAX_MINUTES}")
        return Chapter(title, text, screen, show, algorithm, tuple(equations), tried, minutes)

    def tried(self, table: dict) -> Try:
        when = table.get("when")
        if not isinstance(when, str) or when not in TRIES:  # a list is no key of TRIES
            raise self.fail(f"try: when = {shown(when)}: choose from {', '.join(TRIES)}")
        fields = TRIES[when]
        for key, value in table.items():
            if key in TRY_TEXT:
                continue
            if key not in fields:
                allowed = ", ".join([*TRY_TEXT, *fields])
                raise self.fail(f"try: {shown(key)} does not go with when = {shown(when)} "
                                f"(it takes {allowed})")  # fmt: skip
            kind = fields[key]
            ok = isinstance(value, kind) or (kind is float and isinstance(value, int))
            if not ok or isinstance(value, bool):
                what = "a number" if kind is float else "a whole number" if kind is int else "text"
                raise self.fail(f"try: {key} must be {what}")
            if kind is float and not _finite(value):  # 10**400: a TOML integer, no float
                raise self.fail(f"try: {key} must be a finite number, not {shown(value)}")
        say = self.text(table, "say", required=True, limit=MAX_SAY_CHARS)
        noticed = self.text(table, "noticed", required=True, limit=MAX_SAY_CHARS)
        args: dict = {k: fields[k](v) for k, v in table.items() if k in fields}
        if when == "key" and not args.get("key"):
            raise self.fail("try: when = 'key' needs key = the key's name, e.g. \"up\"")
        if when == "param":
            if args.get("name") not in PARAMS:
                raise self.fail(f"try: name = {shown(args.get('name'))}: choose from "
                                f"{', '.join(PARAMS)}")  # fmt: skip
            if not {"equals", "at_most", "at_least"} & set(args):
                raise self.fail("try: when = 'param' needs equals, at_most or at_least")
        for key in ("times", "count"):
            if key in args and not 1 <= args[key] <= 10_000:
                raise self.fail(f"try: {key} = {shown(args[key])} must be between 1 and "
                                f"10,000")  # fmt: skip
        return Try(when, say, noticed, **args)
