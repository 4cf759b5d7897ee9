"""``hfdlab figures FILE --out DIR``: Figures 3, 4 and 5 and the summary table of a saved
session, as the screen shows them (SVG) and, with the ``figures`` extra (matplotlib),
as publication figures (PNG and PDF)."""

from __future__ import annotations

import argparse
import re

from . import UsageError, console


def add(commands) -> None:
    figures = commands.add_parser(
        "figures", help="write a saved session's figures: SVG as on screen, PNG and PDF",
        description="Write Figures 3, 4 and 5 and the summary table of a saved session "
        "(.hfd) into a folder: as the screen shows them (SVG, a terminal of --size) and, "
        "with matplotlib installed (pip install 'hfdlab[figures]'), as publication "
        "figures (PNG and PDF). Nothing is written unless everything could be drawn.",
    )  # fmt: skip
    figures.add_argument("file", metavar="FILE")
    figures.add_argument("--out", metavar="DIR", required=True,
                         help="the folder to write into (made if its parent exists)")
    figures.add_argument("--session", type=int, default=1,
                         help="whose first episodes Figure 5 shows (from 1; default 1)")
    figures.add_argument("--size", default="120x40",
                         help="the terminal the SVGs show, COLUMNSxROWS (default 120x40)")
    figures.set_defaults(run=run)


def _size(text: str) -> tuple[int, int]:
    match = re.fullmatch(r"\s*(\d{1,4})\s*[x×]\s*(\d{1,4})\s*", text)
    if not match:
        raise UsageError(f"hfdlab figures: --size {text!r} is not COLUMNSxROWS, e.g. 120x40")
    width, height = int(match[1]), int(match[2])
    if not (40 <= width <= 400 and 12 <= height <= 200):
        raise UsageError(f"hfdlab figures: --size {width}x{height} must lie between 40x12 "
                         "and 400x200")  # fmt: skip
    return width, height


def _shown_path(path: str) -> str:
    """A path as a message shows it: printable, and cut short if longer than a line."""
    from ..safe_text import printable

    shown = printable(path)
    return shown if len(shown) <= 120 else f"{shown[:60]}…{shown[-40:]}"


def run(args: argparse.Namespace) -> int:
    from rich.text import Text

    from hfdlab.core.figures import finished_part
    from hfdlab.saves import figures
    from hfdlab.saves.session import load_session

    from ..safe_text import printable
    from ..screen_figures import screen_figures

    size = _size(args.size)
    session = load_session(args.file)
    results = session.results
    if results is None:
        raise UsageError(f"{printable(args.file)}: the session holds no results to draw "
                         "(train first)")  # fmt: skip
    if finished_part(results)[0] is None:
        raise UsageError(f"{printable(args.file)}: {finished_part(results)[1]}")
    sessions = results.experiment.sessions
    if not 1 <= args.session <= sessions:
        raise UsageError(f"hfdlab figures: --session {args.session} must be between 1 and "
                         f"{sessions}")  # fmt: skip
    publish = figures.available()
    notes: list[str] = []

    def made() -> dict[str, bytes]:
        files = {name: svg.encode() for name, svg in
                 screen_figures(session.lab, results, size, args.session - 1).items()}
        files["summary.csv"] = figures.summary_csv(results).encode()
        if publish:
            drawn, skipped = figures.publication_figures(session, args.session - 1)
            files.update(drawn)
            notes.extend(skipped)
        return files

    try:
        with console.status("drawing the figures …"):
            written = figures.write_folder(args.out, made)
    except figures.FolderError as exc:
        raise UsageError(str(exc)) from None
    except OSError as exc:  # a name the system refuses (too long) before any file is made
        raise UsageError(f"hfdlab figures: --out {_shown_path(args.out)}: cannot write there "
                         f"({exc.strerror or exc})") from None
    console.print(Text(f"wrote {len(written)} files to {printable(args.out)}: "
                       f"{', '.join(p.name for p in written)}"), soft_wrap=True)  # fmt: skip
    for note in notes:
        console.print(Text(note), soft_wrap=True)
    if not publish:
        console.print(Text(f"PNG and PDF figures need matplotlib: {figures.INSTALL}"),
                      soft_wrap=True)  # fmt: skip
    return 0
