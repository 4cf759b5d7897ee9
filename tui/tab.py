"""One browser tab's lab: the process that ``hfdlab serve`` starts for each tab (through
textual-serve, which runs it with Textual's web driver). Not a command for people:
``hfdlab serve`` checks the map, the session and the save folder before it starts, and
quotes them into this module's command line.

``python -m hfdlab.tui.tab --server-pid=N --save-dir=DIR [--seed=N] [--map=FILE]
[--lesson[=FILE]] [-- FILE.hfd]``
"""

from __future__ import annotations

import argparse
import os
import signal
import sys

from hfdlab.core import lifeline
from hfdlab.saves.folder import SaveFolder

QUIT_GRACE = 5.0  # seconds the app has to quit once its server is gone


_pool: tuple[int, int] | None = None  # (the fork server's pid, its server's) if forked


def forked_by(pool_pid: int, server_pid: int) -> None:
    """Say that this process was forked by the tab pool (tui/forkserver.py) of the
    server `server_pid`: its parent is the pool's process, not the server."""
    global _pool
    _pool = (pool_pid, server_pid)


def follow_the_server(server_pid: int) -> None:
    """End this tab's app with its server, even one killed without a word (SIGKILL)
    that closed nothing, and even before the app was ready: the app gets SIGTERM
    (Textual's web driver quits on it), and after QUIT_GRACE it is gone. The server
    starts its tabs from its event loop, on its main thread (asyncio's signal handlers
    need it there), so that thread lasts as long as the server. A tab forked by the
    server's pool follows the pool's process, its parent, which follows the server."""
    parent = _pool[0] if _pool is not None and _pool[1] == server_pid else server_pid
    lifeline.hold(lifeline.Parent(parent, lasting_thread=True), signal.SIGTERM, QUIT_GRACE)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hfdlab-tab", description=__doc__)
    parser.add_argument("--server-pid", type=int, required=True, metavar="PID")
    parser.add_argument("--save-dir", required=True, metavar="DIR")
    parser.add_argument("--map", metavar="FILE")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--lesson", nargs="?", const="", metavar="FILE")
    parser.add_argument("file", nargs="?", metavar="FILE.hfd")
    args = parser.parse_args(argv)
    follow_the_server(args.server_pid)

    from hfdlab.saves.container import SessionError
    from hfdlab.sim.maps import MapError, load_map

    from .app import HfdLabApp
    from .lessons import LessonError, load_lesson

    # A tab autosaves as the terminal's lab does, in its save folder (the server's is
    # the only folder it writes): a closed page or a lost connection keeps the work,
    # and the next tab offers it.
    served = {"save_dir": args.save_dir, "browser": True,
              "autosave": SaveFolder.of(args.save_dir).autosaves}
    try:
        # The tab works in its save folder, and saves and opens nothing outside it.
        os.chdir(args.save_dir)
        if args.file is not None:
            from hfdlab.saves.session import load_session

            session = load_session(args.file)
            app = HfdLabApp(lab=session.lab, seed=session.experiment.seed, session=session,
                            session_path=args.file, **served)  # fmt: skip
        else:
            lesson = None if args.lesson is None else load_lesson(args.lesson or None)
            app = HfdLabApp(load_map(args.map), seed=args.seed, lesson=lesson, **served)
    except (MapError, SessionError, LessonError, OSError) as exc:
        # A file changed since the server checked it: the server's log says why.
        from .safe_text import printable

        print(f"hfdlab tab: {printable(exc)}", file=sys.stderr)
        return 2
    app.run()
    app.end_autosave()
    return app.return_code or 0


if __name__ == "__main__":
    sys.exit(main())
