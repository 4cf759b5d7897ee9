"""``hfdlab serve``: the lab in a browser, each tab its own app (textual-serve).

Everything a user can get wrong (the map, the session, the save folder, the port) is
checked, and the socket is listening, before the server starts: one line and exit 2
otherwise."""

from __future__ import annotations

import argparse
import errno
import os
import socket
from pathlib import Path

from rich.text import Text

from . import UsageError, add_map, class_serve, console, err_console, seed, whole
from .options import host_name

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8000


def add(commands) -> None:
    serve = commands.add_parser(
        "serve", help="serve the lab to web browsers: each tab gets its own app",
        description="Serve the lab (in lesson mode with --lesson, or a saved session in "
        "replay mode) over HTTP: every "
        "browser tab that opens the printed URL gets its own app process. Binds to "
        "127.0.0.1 unless --host says otherwise. Sessions saved in the browser go into "
        "--save-dir and nowhere else.",
    )  # fmt: skip
    serve.add_argument("--host", type=host_name,
                       help=f"address to listen on (default {DEFAULT_HOST}: this machine "
                       "only); any other lets whoever reaches it use the app")
    serve.add_argument("--port", type=whole(0, 65535), default=DEFAULT_PORT,
                       help=f"TCP port (default {DEFAULT_PORT}; 0 picks a free one)")
    serve.add_argument("--max-tabs", type=whole(1, 10_000), metavar="N",
                       help="the most browser tabs (app processes) that run at once; more "
                       "are told the lab is full (default: min(4 × cores, (memory − 1 GiB) "
                       "/ 256 MiB), at least 1; with --class, from the memory alone, at most 100). "
                       "One address opens at most 4 tabs at once, then one per 5 s (with "
                       "--class, up to the cap: a class shares a school's address)")  # fmt: skip
    add_map(serve)
    serve.add_argument("--seed", type=seed, default=0,
                       help="the tabs' seed for start poses and the teacher (default 0)")
    serve.add_argument("--save-dir", default=".", metavar="DIR",
                       help="the folder that saves from the browser go to, and the only one "
                       "they may open (default: the current folder)")  # fmt: skip
    serve.add_argument("--lesson", nargs="?", const="", metavar="FILE",
                       help="every tab opens in lesson mode: on the built-in lesson, or on "
                       "a lesson FILE (see hfdlab lesson)")  # fmt: skip
    serve.add_argument("file", nargs="?", metavar="FILE.hfd",
                       help="a saved session that every tab opens in replay mode")
    class_serve.add_options(serve)
    serve.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from hfdlab.sim.maps import load_map

    from ..safe_text import printable
    from ..web import LabServer, Tab, is_loopback, url_host

    if args.class_dir is not None:
        return class_serve.run(args)
    host = DEFAULT_HOST if args.host is None else args.host
    save_dir = _save_dir(args.save_dir)
    if args.file is not None:
        if args.map is not None:
            raise UsageError("--map and a session file exclude each other: the session "
                             "holds its map")  # fmt: skip
        from hfdlab.saves.session import load_session

        if args.lesson is not None:
            raise UsageError("--lesson and a session file exclude each other: a lesson "
                             "opens on a map, a session in replay mode")  # fmt: skip
        session_path = Path(args.file).resolve()
        session = load_session(session_path)
        name, map_path = session.lab.map.name, None
    else:
        from hfdlab.sim.lab import Lab

        session_path = None
        map_path = None if args.map is None else Path(args.map).resolve()
        # The whole lab, as a tab builds it: a map whose goal no robot reaches is refused
        # here, and numba's cache is warm for the first tab.
        name = Lab.from_map(load_map(map_path)).map.name
    lesson_path = None
    if args.lesson is not None:
        from ..lessons import LessonError, load_lesson

        lesson_path = Path(args.lesson).resolve() if args.lesson else None
        try:
            lesson = load_lesson(lesson_path)
        except LessonError as exc:
            raise UsageError(f"--lesson {exc}") from None
        name = f"{name} · {lesson.title}"
    sock = listen(host, args.port)
    loopback = is_loopback(host)
    tab = Tab(save_dir=save_dir, map_path=map_path, session_path=session_path,
              seed=args.seed, lesson=args.lesson is not None,
              lesson_path=lesson_path)  # fmt: skip
    port = sock.getsockname()[1]
    shown = socket.gethostname() if _wildcard(host) else url_host(host)
    url = f"http://{shown}:{port}/"
    server = LabServer(tab, sock, loopback=loopback, title=f"hfdlab · {name}", console=console,
                       max_tabs=args.max_tabs)  # fmt: skip
    if not loopback:
        err_console.print(exposure_warning(printable(host), printable(url),
                                           printable(save_dir)), soft_wrap=True)  # fmt: skip
    console.print(Text.assemble("hfdlab serves ", (printable(name), "bold"), " at ",
                                (printable(url), "bold cyan"),
                                f"  (at most {server.max_tabs} tabs at once; saves go to "
                                f"{printable(save_dir)}; Ctrl+C stops)"),
                  soft_wrap=True)  # fmt: skip
    server.serve()
    console.print(Text("server stopped"))
    return 0


def exposure_warning(host: str, url: str, save_dir: str) -> Text:
    """The one warning for a server that is not on loopback."""
    return Text.assemble(
        ("warning: ", "bold red"),
        f"listening on {host}, not on this machine alone: anyone who can reach {url} "
        f"gets the app, and the sessions they save are written into {save_dir} on this "
        "machine.",
    )  # fmt: skip


def listen(host: str, port: int) -> socket.socket:
    """A TCP socket listening on (host, port), or a UsageError that says why not."""
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM,
                                   flags=socket.AI_PASSIVE)  # fmt: skip
    except (socket.gaierror, UnicodeError) as exc:  # UnicodeError: IDNA refuses the name
        reason = getattr(exc, "strerror", None) or exc.__cause__ or exc
        raise UsageError(f"--host {host}: not an address of this machine ({reason})") from None
    family, kind, proto, _, address = infos[0]
    sock = socket.socket(family, kind, proto)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # a restart at once
        sock.bind(address)
        sock.listen(128)
    except OSError as exc:
        sock.close()
        if exc.errno == errno.EADDRINUSE:
            raise UsageError(f"port {port} on {host} is in use (another server?): try "
                             "--port with another number") from None  # fmt: skip
        raise UsageError(f"cannot listen on {host} port {port}: {exc.strerror}") from None
    sock.set_inheritable(False)
    return sock


def _save_dir(given: str) -> Path:
    path = Path(given).expanduser()
    if not path.exists():
        raise UsageError(f"--save-dir {given}: no such folder")
    if not path.is_dir():
        raise UsageError(f"--save-dir {given}: not a folder")
    if not os.access(path, os.W_OK | os.X_OK):
        raise UsageError(f"--save-dir {given}: not writable")
    return path.resolve()


def _wildcard(host: str) -> bool:
    return host in ("", "0.0.0.0", "::")
