"""The command line: ``hfdlab [command] [flags]``, thin: it parses, calls the rooms
below and prints with rich. A mistake a user can make is one line and exit 2.

Each command is a module of :mod:`.commands`; to add one, write its module and list
it in COMMANDS. Text from a user or a file is printed through :mod:`.safe_text`."""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import threading
import time

from rich.text import Text

from hfdlab.saves.container import SessionError
from hfdlab.sim.maps import MapError

from .commands import (
    UsageError,
    app,
    class_report,
    err_console,
    explain,
    export,
    figures,
    lab,
    lesson,
    reproduce,
    serve,
    sessions,
    study,
    sweep,
    train,
    verify,
)
from .safe_text import printable

COMMANDS = (lab, train, explain, lesson, sessions, figures, export, study, reproduce, sweep,
            verify, serve, class_report)
DESCRIPTION = ("hfdlab: a terminal teaching lab for reinforcement learning accelerated by "
               "heuristics from demonstrations (HfDAQL). With no command: open the lab in "
               "the terminal (the Textual app).")  # fmt: skip
SIGNAL_NAMES = {signal.SIGINT: "Ctrl-C", signal.SIGTERM: "SIGTERM"}


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, not usage + traceback
        raise UsageError(f"{self.prog}: {message}")

    def parse_args(self, args=None, namespace=None):
        # argparse leaves a subcommand's unknown flags to the top parser, which would name
        # itself ("hfdlab: unrecognized arguments"): the command they were given to says it.
        namespace, extra = self.parse_known_args(args, namespace)
        if extra:
            self._command_parser(namespace).error(f"unrecognized arguments: {' '.join(extra)}")
        return namespace

    def _command_parser(self, namespace: argparse.Namespace) -> argparse.ArgumentParser:
        """The innermost command chosen (`hfdlab class report`'s parser, not `class`'s)."""
        parser = self
        while True:
            for action in parser._actions:
                if isinstance(action, argparse._SubParsersAction):
                    chosen = action.choices.get(getattr(namespace, action.dest, None) or "")
                    if chosen is not None:
                        parser = chosen
                        break
            else:
                return parser


class _Version(argparse.Action):
    """``--version``: the installed version, looked up only when asked for (reading the
    package metadata costs every other command about 50 ms)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS,
                 help="show the program's version number and exit"):  # fmt: skip
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        from hfdlab.saves.session import app_version

        parser._print_message(f"hfdlab {app_version()}\n", sys.stdout)
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="hfdlab", description=DESCRIPTION)
    parser.add_argument("--version", action=_Version)
    app.add_flags(parser)
    commands = parser.add_subparsers(dest="command", parser_class=_Parser)
    for command in COMMANDS:
        command.add(commands)
    return parser


def _session_file_as_command(argv: list[str]) -> list[str]:
    """`hfdlab [flags] FILE.hfd` means `hfdlab [flags] replay FILE.hfd`."""
    takes_value = {"--map", "--seed"}
    n = 0
    while n < len(argv):
        word = argv[n]
        if word in takes_value:
            n += 2
            continue
        if word.startswith("-"):
            n += 1
            continue
        if word.endswith(".hfd"):
            return [*argv[:n], "replay", *argv[n:]]
        return argv
    return argv


class Interrupts:
    """Ctrl-C (SIGINT) and SIGTERM during a headless command. The first raises
    KeyboardInterrupt in the main thread: a run stops its jobs at their next chunk of
    episodes (run_experiment sets its cancel event and does not wait for them), an
    atomic write removes its temporary file, and the command ends with one line and
    exit status 128 + the signal (130, 143). A second one, while the first is being
    honoured (the last chunk still running), ends the process at once."""

    def __init__(self):
        self.signum: int | None = None
        self._previous: dict[int, object] = {}

    def __enter__(self) -> Interrupts:
        if threading.current_thread() is threading.main_thread():
            for signum in SIGNAL_NAMES:
                self._previous[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        # After an interrupt the handler stays: a second signal while the interpreter
        # waits for the last chunk ends the process instead of printing a traceback.
        if self.signum is None:
            for signum, handler in self._previous.items():
                signal.signal(signum, handler)

    def _handle(self, signum: int, frame) -> None:
        if self.signum is not None:
            os._exit(128 + self.signum)
        self.signum = signum
        raise KeyboardInterrupt

    @property
    def status(self) -> int:
        return 128 + (self.signum or signal.SIGINT)


def _print_error(message: str) -> None:
    err_console.print(Text.assemble(("error:", "bold red"), " ", printable(message)),
                      highlight=False, soft_wrap=True)  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    """Run `hfdlab ARGV` and return its exit status."""
    global interrupted
    launched = time.perf_counter()
    interrupts = Interrupts()
    try:
        argv = sys.argv[1:] if argv is None else list(argv)
        try:
            args = build_parser().parse_args(_session_file_as_command(argv))
        except SystemExit as exc:  # --help, --version
            return exc.code if isinstance(exc.code, int) else 0
        args.launched = launched
        if getattr(args, "map", None) is None:
            args.map = args.app_map  # hfdlab --map FILE lab
        if args.run in (app.run_app, app.run_replay, lesson.run):
            return args.run(args)  # the app reads its keys itself
        with interrupts:
            return args.run(args)
    except (UsageError, MapError, SessionError) as exc:
        _print_error(str(exc))
        return 2
    except MemoryError:
        _print_error("not enough memory for this run: try fewer sessions, episodes or a "
                     "smaller --max-steps")  # fmt: skip
        return 2
    except KeyboardInterrupt:
        interrupted = True
        what = SIGNAL_NAMES.get(interrupts.signum or signal.SIGINT, "a signal")
        err_console.print(Text(f"interrupted ({what}): stopped; no file was left half-written"),
                          highlight=False, soft_wrap=True)  # fmt: skip
        return interrupts.status


interrupted = False  # main() was interrupted (Ctrl-C, SIGTERM)


def run() -> None:
    """The ``hfdlab`` program. It ends through ``os._exit`` once its output is flushed:
    every command has closed (and an atomic save has synced) each file it wrote before
    :func:`main` returns, so the interpreter's teardown (about half a second of freeing
    numba's, scipy's and Textual's modules) would only cost time; after an interrupt, the
    jobs of a stopped run need not finish their chunk of episodes either."""
    status = main()
    _flush_output()
    os._exit(status)


def _flush_output() -> None:
    """Flush what is buffered for stdout and stderr; a reader that has gone (a closed
    pipe: ``hfdlab train | head``) gets nothing more, and that is not an error."""
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(BrokenPipeError, ValueError):
            stream.flush()


if __name__ == "__main__":
    run()
