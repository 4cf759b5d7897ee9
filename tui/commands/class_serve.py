"""``hfdlab serve --class DIR``: the class server (tui/class_server.py) on a class store.

The first start makes the class: its map, seed and protocol are written into the store
and stay the class's (a later start that asks for others is refused, so that every set
of a class is trained alike). Every start issues a new class code and teacher token."""

from __future__ import annotations

import argparse
import os
import secrets
import socket
from pathlib import Path

from rich.text import Text

from . import UsageError, console, err_console


def add_options(serve) -> None:
    serve.add_argument("--class", dest="class_dir", metavar="DIR",
                       help="serve a class kept in DIR (created if new): students hand in "
                       "demonstrations, the server trains each set, the teacher sees the "
                       "class table (see README, Teaching a class)")  # fmt: skip
    serve.add_argument("--class-workers", type=_workers, metavar="N",
                       help="training processes of a class (default: one per core)")
    serve.add_argument("--class-protocol", metavar="SxE",
                       help="a class's training of each set: S sessions × E episodes "
                       "(default 10x100; fixed when the class is made)")  # fmt: skip


def _workers(text: str) -> int:
    from . import whole

    return whole(1, 256)(text)


def _class_dir(given: str) -> Path:
    path = Path(given).expanduser()
    if path.exists() and not path.is_dir():
        raise UsageError(f"--class {given}: not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"--class {given}: cannot make the folder ({exc.strerror})") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise UsageError(f"--class {given}: not writable")
    return path.resolve()


def open_class(folder: Path, map_text: str, seed: int, protocol: str | None):
    """The store of the class in `folder`, made with these settings if new; a
    UsageError when a given setting differs from the class's."""
    from hfdlab.saves.class_store import ClassStore, ClassStoreError
    from hfdlab.saves.class_training import DEFAULT_PROTOCOL, parse_protocol

    try:
        sessions, episodes = parse_protocol(protocol) if protocol else DEFAULT_PROTOCOL
    except ValueError as exc:
        raise UsageError(f"--class-protocol {exc}") from None
    try:
        store = ClassStore(folder)
    except ClassStoreError as exc:
        raise UsageError(f"--class {exc}") from None
    made = store.get("map")
    if made is None:
        store.put(class_id=secrets.token_hex(6), map=map_text, seed=str(seed),
                  sessions=str(sessions), episodes=str(episodes))  # fmt: skip
        return store
    kept = store.settings()
    if protocol and (int(kept["sessions"]), int(kept["episodes"])) != (sessions, episodes):
        store.close()
        raise UsageError(f"--class-protocol {protocol}: the class in {folder} trains "
                         f"{kept['sessions']}x{kept['episodes']} (fixed when it was made)")
    return store


def run(args: argparse.Namespace) -> int:
    from hfdlab.sim.lab import Lab
    from hfdlab.sim.maps import load_map, parse_map, same_room

    from ..class_server import ClassServer
    from ..safe_text import printable
    from ..web import Tab, is_loopback, url_host
    from .serve import DEFAULT_HOST, _save_dir, _wildcard, exposure_warning, listen

    if args.file is not None or args.lesson is not None:
        raise UsageError("--class serves the lab to students: it takes no session file or "
                         "--lesson")  # fmt: skip
    host = DEFAULT_HOST if args.host is None else args.host
    folder = _class_dir(args.class_dir)
    save_dir = _save_dir(args.save_dir)
    room = load_map(None if args.map is None else Path(args.map).resolve())
    store = open_class(folder, room.to_toml(), args.seed, args.class_protocol)
    try:
        kept = parse_map(store.get("map"), f"{folder} (the class's map)")
        if args.map is not None and not same_room(kept, room):
            raise UsageError(f"--map {args.map}: the class in {folder} is on "
                             f"{kept.name} (fixed when it was made)")  # fmt: skip
        if int(store.get("seed")) != args.seed and args.seed != 0:
            raise UsageError(f"--seed {args.seed}: the class in {folder} has seed "
                             f"{store.get('seed')} (fixed when it was made)")  # fmt: skip
        name = Lab.from_map(kept).map.name  # the whole lab, as a tab builds it
        code, token = store.issue_secrets()
        requeued = store.requeue_orphans()
        # The scripted teacher's study under the class's protocol, once: the pool
        # computes it first, and the store keeps it for every later start.
        from hfdlab.saves.class_training import scripted_key

        store.want_scripted(scripted_key(store))
        students = len(store.students())
    finally:
        store.close()
    sock = listen(host, args.port)
    loopback = is_loopback(host)
    tab = Tab(save_dir=save_dir, seed=int(args.seed))
    port = sock.getsockname()[1]
    shown = socket.gethostname() if _wildcard(host) else url_host(host)
    base = f"http://{shown}:{port}"
    workers = args.class_workers or os.cpu_count() or 1
    server = ClassServer(tab, sock, loopback=loopback, title=f"hfdlab · {name} · class",
                         console=console, folder=folder, code=code, token=token,
                         workers=workers, max_tabs=args.max_tabs)  # fmt: skip
    if not loopback:
        err_console.print(exposure_warning(printable(host), printable(base + "/"),
                                           printable(save_dir)), soft_wrap=True)  # fmt: skip
    console.print(Text.assemble("hfdlab serves the class in ", (printable(folder), "bold"),
                                f" ({students} students so far; {workers} training "
                                f"worker{'s' * (workers != 1)}"
                                + (f"; {requeued} interrupted sets queued again" if requeued
                                   else "") + "; Ctrl+C stops)"), soft_wrap=True)  # fmt: skip
    console.print(Text.assemble("students: ", (f"{base}/c/{code}/", "bold cyan")), soft_wrap=True)
    console.print(Text.assemble("teacher:  ", (f"{base}/t/{token}/", "bold magenta"),
                                "  (keep this one to yourself)"), soft_wrap=True)  # fmt: skip
    server.serve()
    console.print(Text("server stopped"))
    return 0
