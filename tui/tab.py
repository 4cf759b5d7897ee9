"""One browser tab's lab: the process that ``hfdlab serve`` starts for each tab (through
textual-serve, which runs it with Textual's web driver). Not a command for people:
``hfdlab serve`` checks the map, the session and the save folder before it starts, and
quotes them into this module's command line.

``python -m hfdlab.tui.tab --save-dir=DIR [--seed=N] [--map=FILE] [-- FILE.hfd]``
"""

from __future__ import annotations

import argparse
import os
import sys


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="hfdlab-tab", description=__doc__)
    parser.add_argument("--save-dir", required=True, metavar="DIR")
    parser.add_argument("--map", metavar="FILE")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("file", nargs="?", metavar="FILE.hfd")
    args = parser.parse_args(argv)

    from hfdlab.saves.container import SessionError
    from hfdlab.sim.maps import MapError, load_map

    from .app import HfdLabApp

    try:
        # The tab works in its save folder: "session.hfd" lands there.
        os.chdir(args.save_dir)
        if args.file is not None:
            from hfdlab.saves.session import load_session

            session = load_session(args.file)
            app = HfdLabApp(lab=session.lab, seed=session.experiment.seed,
                            session=session, session_path=args.file)  # fmt: skip
        else:
            app = HfdLabApp(load_map(args.map), seed=args.seed)
    except (MapError, SessionError, OSError) as exc:
        # The file changed since the server checked it: the server's log says why.
        print(f"hfdlab tab: {exc}", file=sys.stderr)
        return 2
    app.run()
    return app.return_code or 0


if __name__ == "__main__":
    sys.exit(main())
