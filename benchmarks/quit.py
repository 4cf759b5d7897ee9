"""How fast ctrl+q ends the app (issue 10: "ctrl+q then exits 0 within 2 s"), in a
pseudo-terminal of 120 × 40 as a user meets it: seconds from the key to the end of
the process, with its exit status,

- idle in the lab (the reference: what quitting costs at all),
- while the training screen runs the paper's protocol,
- behind a flood of 2,000 keys (1-6, o , . s p - +) written at once,
- after a hang-up (SIGHUP) instead of ctrl+q, with the teacher's demonstrations
  unsaved (the autosave is written on the way out),

each REPEAT times; it prints the median and the worst, and each beside the idle one.

    .venv/bin/python benchmarks/quit.py [--repeat N]
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tests.terminal import Terminal  # noqa: E402

HFDLAB = ROOT / ".venv" / "bin" / "hfdlab"
CTRL_Q = b"\x11"


def one(case: str) -> tuple[float, int | None]:
    folder = tempfile.mkdtemp(prefix="hfdlab-quit-")
    env = dict(os.environ, TERM="xterm-256color", HFDLAB_AUTOSAVE=folder)
    term = Terminal([str(HFDLAB)], env, size=(120, 40), cwd=folder)
    try:
        if not term.read_until(b"lab ready", 600):
            raise SystemExit("the lab never got ready")
        term.drain()
        if case == "training":
            term.send(b"T")
            term.read_until(b"Training settings", 60)
            term.send(b"r")
            term.read_until(b"F6 stops", 60)
            time.sleep(1.0)  # well into its sessions
        elif case in ("flood", "hang-up"):
            term.send(b"t")
            term.read_until(b"teacher: 5 demonstrations", 60)
            term.drain()
        if case == "flood":
            term.send(bytes(random.Random(5).choices(b"123456o,.sp-+", k=2000)))
        started = time.perf_counter()
        if case == "hang-up":
            term.kill_with(signal.SIGHUP)
        else:
            term.send(CTRL_Q)
        status = term.wait(60)
        return time.perf_counter() - started, status
    finally:
        term.kill()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    results = {}
    for case in ("idle", "training", "flood", "hang-up"):
        runs = [one(case) for _ in range(args.repeat)]
        seconds = [s for s, _ in runs]
        results[case] = statistics.median(seconds)
        statuses = sorted({status for _, status in runs}, key=str)
        ratio = f"{results[case] / results['idle']:5.2f}× idle" if case != "idle" else ""
        print(f"{case:<9} median {results[case]:6.3f} s  worst {max(seconds):6.3f} s  "
              f"exit {statuses}  {ratio}")  # fmt: skip


if __name__ == "__main__":
    main()
