"""``hfdlab [--map FILE] [--seed N]`` and ``hfdlab replay FILE``: the Textual app.

The file is read and checked before the app starts, so that a bad one is one line
before the screen changes."""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from typing import NoReturn

from ..safe_text import printable
from . import seed

# Seconds that a worker still running after the app has ended gets to finish; then the
# process ends without it (a numba compile or a slow file read cannot be stopped, and
# ctrl+q must end the app within two seconds whatever runs).
GRACE = 0.3


def add_flags(parser: argparse.ArgumentParser) -> None:
    """The app's own flags, on the top-level parser (no command opens the app)."""
    parser.add_argument("--map", dest="app_map", metavar="FILE",
                        help="the app's TOML map file (default: the FEI lab)")
    parser.add_argument("--seed", dest="app_seed", type=seed, default=0,
                        help="the app's seed for start poses and the teacher (default 0)")
    parser.set_defaults(run=run_app)


def run_app(args: argparse.Namespace) -> int:
    """The lab; the rest of it is prepared in the app."""
    from hfdlab.saves.autosave import default_folder
    from hfdlab.sim.maps import load_map

    from ..app import HfdLabApp

    app = HfdLabApp(load_map(args.app_map), seed=args.app_seed, launched=args.launched,
                    autosave=default_folder())  # fmt: skip
    run_to_the_end(app)


def run_replay(args: argparse.Namespace) -> int:
    """The app in replay mode on a saved session."""
    from hfdlab.saves.autosave import default_folder
    from hfdlab.saves.session import load_session

    from ..app import HfdLabApp

    session = load_session(args.file)
    app = HfdLabApp(lab=session.lab, seed=session.experiment.seed, launched=args.launched,
                    session=session, session_path=args.file,
                    autosave=default_folder())  # fmt: skip
    run_to_the_end(app)


def run_to_the_end(app) -> NoReturn:
    """Run `app` in this terminal, then keep what is unsaved, and end the process: a
    map the app found broken once it ran is one line (MapError), else its return code."""
    from hfdlab.sim.maps import MapError

    app.run()
    _end_autosave(app)
    if app.error:
        raise MapError(app.error)
    _exit(app, app.return_code or 0)


def _end_autosave(app) -> None:
    """Write the last changes to the autosave; if work is unsaved, say where it is kept."""
    kept = app.end_autosave()
    if kept is not None:
        with contextlib.suppress(OSError):  # the terminal is gone (SIGHUP)
            print(f"hfdlab: the work not saved with ctrl+s is kept in {printable(kept)}; the "
                  f"next hfdlab offers to restore it", file=sys.stderr)  # fmt: skip


def _exit(app, code: int) -> NoReturn:
    """End the process with `code` once the app has ended: the workers get GRACE seconds
    to finish, then ``os._exit`` ends the process without Python's shutdown, which
    takes 1-2 s more (numba's and llvmlite's teardown) and would run beside any daemon
    thread still at work. Called only after the app ran, never from a test in process."""
    app.executor.join(GRACE)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
