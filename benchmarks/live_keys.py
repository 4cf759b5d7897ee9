"""How fast keys answer while the training screen trains (issue 10: its live figures
were built on the event loop, about 0.6 s a build, and every key waited behind one),
in a pseudo-terminal of 120 × 40 as a user meets it. Seconds from the key to the
screen's answer:

- `e` on the training screen (the settings' column comes back: its title is drawn),
- Esc to the lab (its log is drawn),
- ← or → on the lab (a driving key: the first frame of the turn),
- T back to the training screen (its settings' title is drawn),

ROUNDS times each while the paper's protocol trains with SESSIONS sessions (50 by
default, so that it trains long enough; started again whenever it ends), then as many
times with the run's figures on screen and nothing training (the reference). It
prints the median and the worst of each, and each beside its reference; a key not
answered within 10 s is counted as missed.

    .venv/bin/python benchmarks/live_keys.py [--rounds N] [--sessions N]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tests.terminal import Terminal  # noqa: E402

HFDLAB = ROOT / ".venv" / "bin" / "hfdlab"
KEYS = {"e": b"e", "Esc": b"\x1b", "left": b"\x1b[D", "right": b"\x1b[C", "T": b"T"}
SETTINGS = b"choose -+ change"  # the title of the settings' box on the training screen
LAB = b"cut off"  # in the legend under the lab's map
TIMEOUT = 10.0  # seconds: a key not answered by then is counted as missed


def flush(term: Terminal) -> None:
    """Read what the app has written so far, so that only what follows a key counts."""
    while True:
        before = len(term.output)
        term.read_until(b"\0never\0", 0, len(term.output))
        if len(term.output) == before:
            return


def answer(term: Terminal, key: str, needle: bytes | None) -> float | None:
    """Seconds from `key` to `needle` on screen (None: to the first byte of output), or
    None if it did not come within TIMEOUT."""
    if needle is None:  # nothing else is being drawn
        term.drain(quiet=0.15, timeout=2.0)
    flush(term)
    since = len(term.output)
    started = time.perf_counter()
    term.send(KEYS[key])
    if needle is None:
        end = started + TIMEOUT
        while len(term.output) == since and time.perf_counter() < end:
            term.read_until(b"\0never\0", 0.01, since)
        answered = len(term.output) > since
    else:
        answered = term.read_until(needle, TIMEOUT, since)
    return time.perf_counter() - started if answered else None


def one_round(term: Terminal, times: dict[str, list[float | None]]) -> None:
    """On the training screen: e twice (hide, show), Esc, ← → on the lab, T."""
    term.send(KEYS["e"])  # the settings' column hides: the figure is drawn wider
    time.sleep(0.3)
    times["e"].append(answer(term, "e", SETTINGS))
    time.sleep(0.3)
    times["Esc"].append(answer(term, "Esc", LAB))
    for key in ("left", "right"):
        time.sleep(0.3)
        times["← →"].append(answer(term, key, None))
    time.sleep(0.3)
    times["T"].append(answer(term, "T", SETTINGS))
    if times["T"][-1] is None:  # where is it? back to the training screen
        term.send(KEYS["T"])
        term.read_until(SETTINGS, 60, len(term.output))
    time.sleep(0.3)


def training(term: Terminal, since: int) -> bool:
    """The run started at byte `since` is still going (the screen said it trained)."""
    return term.output.find(b"trained 3", since) < 0


def summary(times: list[float | None]) -> str:
    got = [t for t in times if t is not None]
    missed = len(times) - len(got)
    text = (f"median {statistics.median(got):6.3f} s  worst {max(got):6.3f} s" if got
            else "no answer")  # fmt: skip
    return text + (f" ({missed} of {len(times)} missed)" if missed else "")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=10)
    parser.add_argument("--sessions", type=int, default=50)
    args = parser.parse_args()
    folder = tempfile.mkdtemp(prefix="hfdlab-keys-")
    env = dict(os.environ, TERM="xterm-256color", HFDLAB_AUTOSAVE=folder)
    term = Terminal([str(HFDLAB)], env, size=(120, 40), cwd=folder)
    live: dict[str, list[float | None]] = {k: [] for k in ("e", "Esc", "← →", "T")}
    still: dict[str, list[float | None]] = {k: [] for k in live}
    try:
        if not term.read_until(b"lab ready", 600):
            raise SystemExit("the lab never got ready")
        term.send(b"T")
        term.read_until(b"Training settings", 60)
        # The settings' cursor to the sessions (the fifth row), Enter, the number, Enter;
        # the status line says it once training starts.
        for key in [b"\x1b[B"] * 4 + [b"\r", str(args.sessions).encode(), b"\r"]:
            term.send(key)
            time.sleep(0.5)  # the typing field takes the keys once it has the focus
        runs = 0
        while len(live["e"]) < args.rounds:
            started = len(term.output)
            term.send(b"r")
            if not term.read_until(b"F6 stops", 60, started):
                raise SystemExit("the training never started")
            if term.output.find(f"{args.sessions} sessions".encode(), started) < 0:
                raise SystemExit(f"the training does not run {args.sessions} sessions")
            runs += 1
            time.sleep(1.0)  # into its sessions
            while len(live["e"]) < args.rounds and training(term, started):
                one_round(term, live)
            if len(live["e"]) < args.rounds or training(term, started):
                term.read_until(b"trained 3", 600, started)
        time.sleep(1.0)
        for _ in range(args.rounds):
            one_round(term, still)
    finally:
        term.kill()
    print(f"{args.rounds} rounds while {runs} training run(s) of the paper's protocol with "
          f"{args.sessions} sessions ran, "
          f"then {args.rounds} with the figures on screen and nothing training; "
          f"load average {os.getloadavg()[0]:.2f}")  # fmt: skip
    for key in live:
        a = [t for t in live[key] if t is not None]
        b = [t for t in still[key] if t is not None]
        ratio = (f"{statistics.median(a) / statistics.median(b):5.2f}× the reference"
                 if a and b else "")  # fmt: skip
        print(f"{key:<4} training: {summary(live[key])}   reference: {summary(still[key])}"
              f"   {ratio}")  # fmt: skip


if __name__ == "__main__":
    main()
