"""The lesson as a handout (``hfdlab lesson --handout DIR``): one printable HTML page and
the same as Markdown, with each chapter's text and equations filled in from a seeded
session (the paper's protocol trained on the teacher's demonstrations), the suggested
time of each chapter, the inspector's step blocks of one real episode (as ``hfdlab
explain`` prints them) and Figures 3, 4 and 5 as SVG (as the screen shows them).
"""

from __future__ import annotations

import html
import math
from dataclasses import dataclass

from hfdlab.core import explain, heuristics
from hfdlab.core.experiment import default_demonstrations, run_experiment
from hfdlab.core.inspector import Inspector
from hfdlab.core.params import ALGORITHMS, Experiment
from hfdlab.sim.lab import Lab

from .keys import lesson_key_values
from .lesson_state import live_values
from .lessons import Lesson, fill

FIGURES = (("fig3-learning-curves.svg", "Figure 3: steps per episode"),
           ("fig4-t-statistics.svg", "Figure 4: Student's t against HfDAQL"),
           ("fig5-first-episodes.svg", "Figure 5: the first episodes"))  # fmt: skip
EPISODE_ALGORITHM = "hfdaql"  # whose first episode the handout steps through


@dataclass(frozen=True)
class Filled:
    """A chapter as the handout prints it."""

    title: str
    minutes: int | None
    text: str
    equations: tuple[str, ...]
    tried: str


def fill_chapters(lesson: Lesson, values: dict[str, str]) -> list[Filled]:
    out = []
    for c in lesson.chapters:
        tried = fill(c.tried.say, values) if c.tried is not None else ""
        out.append(Filled(c.title, c.minutes, fill(c.text, values),
                          tuple(fill(e, values) for e in c.equations), tried))  # fmt: skip
    return out


def session_values(lab: Lab, exp: Experiment):
    """The live values of a seeded session: the teacher's demonstrations, their H, the
    results of `exp`, the robot at the first demonstration's start; and the results."""
    demos = default_demonstrations(lab, exp)
    p = exp.params
    h = heuristics.spread(lab, [pair for d in demos for pair in d.pairs()], p.eta, p.tau,
                          p.radius)  # fmt: skip
    results = run_experiment(lab, exp, demos)
    # The robot where the first demonstration starts (theta in radians).
    x, y, k = (float(v) for v in demos[0].poses[0])
    values = live_values(p, lab, coverage=heuristics.coverage_from_params(lab, h, p),
                         demonstrations=demos, pose=(x, y, k * math.pi / 8), h=h,
                         results=results, episodes=exp.episodes, sessions=exp.sessions,
                         seed=exp.seed)  # fmt: skip
    values.update(lesson_key_values(False))
    return values, demos, results


def episode_blocks(lab: Lab, exp: Experiment, demos) -> tuple[str, list[str]]:
    """The heading and the step blocks of HfDAQL's first episode in session 1."""
    ins = Inspector.for_session(lab, exp, EPISODE_ALGORITHM, 1, demos)
    lines: list[str] = []
    while True:
        record = ins.step()
        lines += [*explain.step_block(record), ""]  # blank between blocks, as explain
        if not ins.under_way:
            break
    head = (f"{ALGORITHMS[EPISODE_ALGORITHM]}, session 1, seed {exp.seed}: "
            f"{explain.episode_line(ins.finished[-1])}")  # fmt: skip
    return head, lines


def markdown(lesson: Lesson, chapters: list[Filled], episode: tuple[str, list[str]],
             exp: Experiment) -> str:  # fmt: skip
    total = sum(c.minutes or 0 for c in chapters)
    out = [f"# {lesson.title}", "",
           f"A handout of hfdlab's lesson, its numbers from a seeded session (seed "
           f"{exp.seed}, {exp.sessions} sessions × {exp.episodes} episodes)."
           + (f" Suggested time: {total} minutes." if total else ""), ""]  # fmt: skip
    for n, c in enumerate(chapters, start=1):
        minutes = f" (about {c.minutes} min)" if c.minutes else ""
        out += [f"## {n}. {c.title}{minutes}", "", c.text, ""]
        if c.equations:
            out += ["```", *c.equations, "```", ""]
        if c.tried:
            out += [f"**Try:** {c.tried}", ""]
    out += ["## Figures", ""]
    out += [f"![{title}]({name})" + "\n" for name, title in FIGURES]
    head, lines = episode
    out += ["## One real episode, step by step", "", head, "", "```", *lines, "```", ""]
    return "\n".join(out)


CSS = """
body { font-family: Georgia, serif; max-width: 46em; margin: 2em auto; line-height: 1.45; }
h1 { font-size: 1.7em; } h2 { font-size: 1.25em; margin-top: 1.6em; }
.minutes { color: #555; font-weight: normal; font-size: 0.85em; }
pre { font-family: "DejaVu Sans Mono", monospace; font-size: 0.8em; background: #f4f4f4;
      padding: 0.5em; white-space: pre-wrap; }
.try { border-left: 3px solid #c80; padding-left: 0.6em; }
figure { margin: 1em 0; page-break-inside: avoid; } figure img { width: 100%; }
@media print { body { margin: 0; max-width: none; } h2 { page-break-after: avoid; }
               .episode pre { font-size: 0.7em; } }
"""


def page(lesson: Lesson, chapters: list[Filled], episode: tuple[str, list[str]],
         exp: Experiment) -> str:  # fmt: skip
    e = html.escape
    total = sum(c.minutes or 0 for c in chapters)
    out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
           f"<title>{e(lesson.title)}</title><style>{CSS}</style></head><body>",
           f"<h1>{e(lesson.title)}</h1>",
           f"<p>A handout of hfdlab's lesson, its numbers from a seeded session (seed "
           f"{exp.seed}, {exp.sessions} sessions × {exp.episodes} episodes)."
           + (f" Suggested time: {total} minutes." if total else "") + "</p>"]  # fmt: skip
    for n, c in enumerate(chapters, start=1):
        minutes = f' <span class="minutes">about {c.minutes} min</span>' if c.minutes else ""
        out.append(f"<h2>{n}. {e(c.title)}{minutes}</h2><p>{e(c.text)}</p>")
        if c.equations:
            out.append("<pre>" + e("\n".join(c.equations)) + "</pre>")
        if c.tried:
            out.append(f'<p class="try"><b>Try:</b> {e(c.tried)}</p>')
    out.append("<h2>Figures</h2>")
    for name, title in FIGURES:
        out.append(f'<figure><img src="{name}" alt="{e(title)}">'
                   f"<figcaption>{e(title)}</figcaption></figure>")  # fmt: skip
    head, lines = episode
    out.append(f'<section class="episode"><h2>One real episode, step by step</h2>'
               f"<p>{e(head)}</p><pre>{e(chr(10).join(lines))}</pre></section>")  # fmt: skip
    out.append("</body></html>")
    return "\n".join(out)


def handout_files(lesson: Lesson, lab: Lab, exp: Experiment) -> dict[str, bytes]:
    """{file name: bytes}: handout.html, handout.md and the three figures' SVGs."""
    from .screen_figures import screen_figures

    values, demos, results = session_values(lab, exp)
    chapters = fill_chapters(lesson, values)
    episode = episode_blocks(lab, exp, demos)
    svgs = screen_figures(lab, results)
    files = {name: svgs[name].encode() for name, _ in FIGURES}
    files["handout.html"] = page(lesson, chapters, episode, exp).encode()
    files["handout.md"] = markdown(lesson, chapters, episode, exp).encode()
    return files
