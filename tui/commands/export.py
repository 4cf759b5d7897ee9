"""``hfdlab export FILE.hfd --minari DATASET_ID``: a session's demonstrations as a Minari
dataset of ``hfdlab/FEILab-v0`` episodes, in a local folder (no hub)."""

from __future__ import annotations

import argparse

from . import UsageError, console

SOURCES = ("all", "keyboard", "teacher")


def add(commands) -> None:
    export = commands.add_parser(
        "export", help="write a session's demonstrations as a Minari dataset",
        description="Write the demonstrations of a saved session (recorded at the keyboard "
        "and/or the scripted teacher's) as a Minari dataset of hfdlab/FEILab-v0 episodes, "
        "in Minari's local root ($MINARI_DATASETS_PATH or ~/.minari/datasets) or --path DIR. "
        "Nothing is uploaded.",
    )  # fmt: skip
    export.add_argument("file", metavar="FILE.hfd")
    export.add_argument("--minari", metavar="DATASET_ID", required=True,
                        help="the dataset's id, NAMESPACE/NAME-vN (e.g. hfdlab/teacher-v0)")
    export.add_argument("--path", metavar="DIR",
                        help="Minari's root folder for this dataset (sets MINARI_DATASETS_PATH)")
    export.add_argument("--source", choices=SOURCES, default="all",
                        help="which demonstrations: all (default), the keyboard's or the "
                        "teacher's")  # fmt: skip
    export.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from hfdlab.saves.minari import DatasetError, check_id, export_dataset, resolved_root
    from hfdlab.saves.session import app_version, load_session

    from ..safe_text import safe_text

    try:
        check_id(args.minari)
    except DatasetError as exc:
        raise UsageError(f"hfdlab export: --minari {exc}") from None
    flag = "" if args.path is None else "--path "
    try:
        # Once, here: the folder checked is the folder Minari is given to write in.
        root = resolved_root(args.path)
    except DatasetError as exc:
        raise UsageError(f"hfdlab export: {flag}{exc}") from None
    if args.path is not None:
        shown = args.path if len(args.path) <= 200 else args.path[:200] + "…"
        if root.exists() and not root.is_dir():
            raise UsageError(f"hfdlab export: --path {shown}: not a folder")
        if not root.exists() and not root.parent.is_dir():
            raise UsageError(f"hfdlab export: --path {shown}: no such folder {root.parent}")
    session = load_session(args.file)
    demos = [d for d in session.demonstrations
             if args.source == "all" or d.source == args.source]  # fmt: skip
    if not demos:
        which = "" if args.source == "all" else f"{args.source} "
        raise UsageError(f"hfdlab export: {args.file} holds no {which}demonstrations")
    try:
        path = export_dataset(session.lab, demos, args.minari, root=root,
                              seed=session.experiment.seed, origin=Path(args.file).name,
                              app_version=app_version(), sets=session.sets)  # fmt: skip
    except DatasetError as exc:
        raise UsageError(f"hfdlab export: {exc}") from None
    except OSError as exc:
        raise UsageError(f"hfdlab export: {args.minari}: cannot write ({exc.strerror or exc})"
                         ) from None  # fmt: skip
    steps = sum(len(d) for d in demos)
    console.print(safe_text(f"wrote {len(demos)} demonstrations ({steps:,} steps) as the "
                            f"Minari dataset {args.minari} in {path}"))  # fmt: skip
    return 0
