"""How fast hfdlab answers a hostile class: Ctrl-C and SIGTERM in the middle of
`hfdlab train` (the paper's protocol), and the time to refuse hostile files, each
beside the time the same process takes to refuse a missing file (the start-up that
every answer pays).

    .venv/bin/python benchmarks/hostile.py

Prints, for each signal, seconds from the signal to the exit; for each file, seconds
to the one-line refusal, and that reference.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CLI = [sys.executable, "-m", "hfdlab.tui.cli"]


def worker_seconds(pid: int) -> float:
    total = 0
    for task in Path(f"/proc/{pid}/task").iterdir():
        if task.name != str(pid):
            try:
                fields = (task / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            total += int(fields[11]) + int(fields[12])
    return total / os.sysconf("SC_CLK_TCK")


def stop_after(signum: int, folder: Path) -> tuple[float, int]:
    child = subprocess.Popen([*CLI, "train", "--quiet", "--no-plots", "--csv",
                              str(folder / "r.csv"), "--save", str(folder / "s.hfd")],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    while worker_seconds(child.pid) < 1.0:
        time.sleep(0.05)
    time.sleep(1.0)
    started = time.perf_counter()
    child.send_signal(signum)
    child.wait()
    return time.perf_counter() - started, child.returncode


def refusal(argv: list[str]) -> float:
    started = time.perf_counter()
    done = subprocess.run([*CLI, *argv], capture_output=True)
    assert done.returncode == 2, done.stderr
    return time.perf_counter() - started


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for signum in (signal.SIGINT, signal.SIGTERM):
            seconds, status = stop_after(signum, folder)
            left = sorted(p.name for p in folder.iterdir())
            print(f"{signal.Signals(signum).name} during train: exit {status} "
                  f"{seconds:.3f} s after the signal, files left: {left or 'none'}")
        reference = refusal(["info", str(folder / "missing.hfd")])
        print(f"reference: refusing a missing file takes {reference:.2f} s (start-up)")
        os.mkfifo(folder / "fifo.hfd")
        deep = folder / "deep.toml"
        deep.write_text("width = " + "[" * 1000 + "]" * 1000)
        million = folder / "million.toml"
        million.write_text("width = 250.0\nheight = 250.0\ncell = 0.25\n[goal]\nx = [4.0, 5.0]"
                           "\ny = [0.0, 1.0]\n")  # fmt: skip
        cases = {"a FIFO as a session": ["info", str(folder / "fifo.hfd")],
                 "/dev/zero as a session": ["info", "/dev/zero"],
                 "/dev/urandom as a map": ["lab", "--map", "/dev/urandom"],
                 "TOML nested 1,000 deep": ["lab", "--map", str(deep)],
                 "a 1,000,000-cell map": ["lab", "--map", str(million)]}  # fmt: skip
        for label, argv in cases.items():
            seconds = refusal(argv)
            print(f"{label}: refused in {seconds:.2f} s ({seconds / reference:.2f} × reference)")


if __name__ == "__main__":
    main()
