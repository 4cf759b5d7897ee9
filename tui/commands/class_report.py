"""``hfdlab class report DIR`` and ``hfdlab class export DIR --minari ID``: a class's
table and study, and its sets as a Minari dataset, without a server. Both only read
the store."""

from __future__ import annotations

import argparse
import csv
import io
from pathlib import Path

from rich.text import Text

from . import UsageError, console


def add(commands) -> None:
    klass = commands.add_parser(
        "class", help="a class kept by `hfdlab serve --class DIR`: its report, its export",
        description="Read a class's store (DIR/class.sqlite) without serving it.",
    )  # fmt: skip
    actions = klass.add_subparsers(dest="class_command", required=True, metavar="ACTION")
    report = actions.add_parser("report", help="the class table and the class's study",
                                description="Print the class table (each student's latest "
                                "set and its training) and the study of quality against "
                                "quantity on the class's sets, beside the scripted "
                                "teacher's sets under the class's protocol (computed "
                                "once, then kept in the store).")  # fmt: skip
    report.add_argument("dir", metavar="DIR")
    report.add_argument("--csv", metavar="FILE", help="also write the table as CSV, and "
                        "the study as tidy CSV beside it (for c.csv: c.study.csv)")
    report.add_argument("--markdown", metavar="FILE", help="also write both as Markdown")
    report.set_defaults(run=run_report)
    export = actions.add_parser("export", help="every student's latest set as a Minari "
                                "dataset", description="Write each student's latest set as "
                                "one Minari dataset: one episode per demonstration, the "
                                "student's number (not the name) in its metadata.")  # fmt: skip
    export.add_argument("dir", metavar="DIR")
    export.add_argument("--minari", required=True, metavar="ID",
                        help="the dataset id, e.g. class/monday-v0")
    export.add_argument("--path", metavar="P", help="Minari's root folder (default: "
                        "MINARI_DATASETS_PATH, else ~/.minari/datasets)")  # fmt: skip
    export.set_defaults(run=run_export)


def _store(given: str):
    from hfdlab.saves.class_store import ClassStore, ClassStoreError

    try:
        return ClassStore(Path(given), create=False)
    except ClassStoreError as exc:
        raise UsageError(str(exc)) from None


def table_rows(store) -> list[list[str]]:
    from ..class_view import cells, ranks

    rows = store.table()
    rank = ranks(rows)
    return [cells(r, rank.get(r.student), store) for r in rows]


def _write(given: str, text: str, flag: str) -> None:
    try:
        Path(given).write_text(text, encoding="utf-8", newline="")
    except OSError as exc:
        raise UsageError(f"{flag} {given}: cannot write ({exc.strerror})") from None


def study_csv_path(given: str) -> Path:
    """Where --csv FILE puts the study: beside FILE, its suffix ".study.csv" (c.csv:
    c.study.csv)."""
    return Path(given).with_suffix(".study.csv")


def _scripted(store):
    """The class's scripted study, computed here (and kept in the store) when no server
    has yet; the store's record, or None when it cannot be had (the note says why)."""
    from hfdlab.saves.class_store import ClassStoreError
    from hfdlab.saves.class_training import ensure_scripted, scripted_key

    key = scripted_key(store)
    found = store.scripted(key)
    if found is None or found.status == "queued":
        try:
            with console.status("the scripted teacher's study, once for this class (the "
                                "class keeps it)..."):  # fmt: skip
                ensure_scripted(store)
        except ClassStoreError as exc:
            console.print(Text(f"the scripted teacher's study cannot be kept: {exc}"),
                          soft_wrap=True)  # fmt: skip
        found = store.scripted(key)
    return found


def study_rows(figures) -> list[list[str]]:
    """The study in tidy rows under STUDY_CSV: one per side and measure."""
    out = []
    for f in figures:
        for measure in ("quality", "quantity", "difference"):
            iv = getattr(f, measure)
            bounds = iv is not None and f.has_interval
            out.append([f.who, f.over, str(f.sets), measure,
                        "" if iv is None else f"{iv.estimate:.4f}",
                        f"{iv.low:.4f}" if bounds else "", f"{iv.high:.4f}" if bounds else "",
                        f.outcome or "", f.note])  # fmt: skip
    return out


STUDY_CSV = ("figure", "over", "sets", "measure", "estimate", "low", "high", "verdict", "note")


def _markdown(headers, rows) -> list[str]:
    from ..safe_text import printable

    cell = lambda c: printable(c).replace("|", "\\|")  # noqa: E731
    lines = ["| " + " | ".join(cell(h) for h in headers) + " |", "|" + "---|" * len(headers)]
    return lines + ["| " + " | ".join(cell(c) for c in row) + " |" for row in rows]


def _csv(headers, rows) -> str:
    out = io.StringIO()
    writer = csv.writer(out)
    writer.writerow(headers)
    writer.writerows(rows)
    return out.getvalue()


def run_report(args: argparse.Namespace) -> int:
    from rich.table import Table

    from ..class_view import (
        HEADERS,
        STUDY_HEADERS,
        STUDY_TITLE,
        class_figures,
        figure_cells,
        figure_line,
        scripted_figures,
    )
    from ..safe_text import printable

    # Where the report goes is checked before the studies run.
    wanted = [("--csv", args.csv), ("--markdown", args.markdown)]
    if args.csv is not None:
        wanted.append(("--csv", str(study_csv_path(args.csv))))
    for flag, given in wanted:
        if given is not None and Path(given).is_dir():
            raise UsageError(f"{flag} {given}: is a folder")
    store = _store(args.dir)
    try:
        s = store.settings()
        rows = table_rows(store)
        figures = (class_figures(store.table()), scripted_figures(_scripted(store)))
    finally:
        store.close()
    table = Table(title=f"the class in {printable(args.dir)}: {s['sessions']} sessions × "
                  f"{s['episodes']} episodes per set, seed {s['seed']}")  # fmt: skip
    for header in HEADERS:
        table.add_column(header, overflow="fold")
    for row in rows:
        table.add_row(*(Text(printable(c)) for c in row))
    console.print(table)
    # The study in words (two sides of a few figures and a note read better as lines
    # than as a table folded into a terminal's width); the files get the table.
    console.print(Text(STUDY_TITLE + ":"), soft_wrap=True)
    for f in figures:
        console.print(Text("  " + printable(figure_line(f))), soft_wrap=True)
    cells = [figure_cells(f) for f in figures]
    if args.csv is not None:
        _write(args.csv, _csv(HEADERS, rows), "--csv")
        _write(str(study_csv_path(args.csv)), _csv(STUDY_CSV, study_rows(figures)), "--csv")
    if args.markdown is not None:
        lines = [*_markdown(HEADERS, rows), "", STUDY_TITLE + ":", "",
                 *_markdown(STUDY_HEADERS, cells)]  # fmt: skip
        _write(args.markdown, "\n".join(lines) + "\n", "--markdown")
    return 0


def run_export(args: argparse.Namespace) -> int:
    from hfdlab.saves.minari import DatasetError, check_id, export_dataset
    from hfdlab.saves.session import app_version

    from ..safe_text import printable

    try:
        check_id(args.minari)
    except DatasetError as exc:
        raise UsageError(f"--minari {exc}") from None
    store = _store(args.dir)
    try:
        from hfdlab.saves.class_training import class_lab

        lab = class_lab(store)
        demos, meta = [], []
        for row in store.table():
            if row.submission is None or row.pooled:
                continue
            for d in store.demonstrations(row.submission):
                if len(d):
                    demos.append(d)
                    meta.append({"student": row.student, "submission": row.submission})
    finally:
        store.close()
    if not demos:
        raise UsageError(f"{args.dir}: no student has handed in a set yet")
    try:
        path = export_dataset(lab, demos, args.minari, root=args.path,
                              origin=f"the class in {Path(args.dir).resolve()}",
                              app_version=app_version(), episode_metadata=meta)  # fmt: skip
    except DatasetError as exc:
        raise UsageError(str(exc)) from None
    console.print(Text(f"wrote {len(demos)} demonstrations of {len({m['student'] for m in meta})}"
                       f" students to {printable(path)}"), soft_wrap=True)  # fmt: skip
    return 0
