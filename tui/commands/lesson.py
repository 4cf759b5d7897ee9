"""``hfdlab lesson [FILE]``: the app in lesson mode, on the built-in lesson or a lesson
file (checked before the screen changes: a bad one is one line and exit 2); with
``--handout DIR``, the lesson as a printable page instead (tui/handout.py)."""

from __future__ import annotations

import argparse

from . import UsageError, add_map, seed


def add(commands) -> None:
    lesson = commands.add_parser(
        "lesson", help="open the app in lesson mode: the paper, chapter by chapter",
        description="Open the lab with the lesson pane: the built-in lesson (the paper in "
        "eight chapters) or a lesson FILE in the format the README documents. PgDn / PgUp "
        "step through the chapters, L closes and opens the pane, ? lists every key.",
    )  # fmt: skip
    lesson.add_argument("file", metavar="FILE", nargs="?", help="a lesson file (TOML)")
    add_map(lesson)
    lesson.add_argument("--seed", type=seed, default=None,
                        help="the app's seed for start poses and the teacher (default 0)")
    lesson.add_argument("--handout", metavar="DIR", default=None,
                        help="write the lesson as a handout into DIR instead (HTML and "
                        "Markdown, the figures as SVG; made if its parent exists)")
    lesson.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from hfdlab.saves.autosave import default_folder
    from hfdlab.sim.maps import load_map

    from ..app import HfdLabApp
    from ..lessons import LessonError, load_lesson
    from .app import run_to_the_end

    try:
        lesson = load_lesson(args.file)
    except LessonError as exc:
        raise UsageError(f"hfdlab lesson: {exc}") from None
    seed = args.seed if args.seed is not None else getattr(args, "app_seed", 0)
    if args.handout is not None:
        return _handout(args, lesson, seed)
    # The lesson is where a teacher records in front of a class: autosaved as the lab is.
    app = HfdLabApp(load_map(args.map), seed=seed, launched=args.launched, lesson=lesson,
                    autosave=default_folder())  # fmt: skip
    run_to_the_end(app)


def _handout(args: argparse.Namespace, lesson, seed: int) -> int:
    from hfdlab.core.params import Experiment
    from hfdlab.saves.figures import FolderError, write_folder
    from hfdlab.sim.lab import Lab
    from hfdlab.sim.maps import load_map

    from .. import handout
    from ..safe_text import printable
    from . import console

    lab = Lab.from_map(load_map(args.map))
    exp = Experiment(seed=seed)
    try:
        with console.status("training the seeded session and drawing the figures …"):
            written = write_folder(args.handout,
                                   lambda: handout.handout_files(lesson, lab, exp))  # fmt: skip
    except FolderError as exc:
        raise UsageError(f"hfdlab lesson --handout: {printable(str(exc))}") from None
    for path in written:
        console.print(printable(str(path)))
    return 0
