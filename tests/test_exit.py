"""Commands end through os._exit once their output is flushed (no interpreter teardown):
what they wrote must still be whole, on disk and down a pipe."""

import csv
import subprocess
import sys
from pathlib import Path

HFDLAB = [str(Path(sys.executable).with_name("hfdlab"))]


def _hfdlab(*argv, **kw):
    return subprocess.run([*HFDLAB, *argv], capture_output=True, text=True, timeout=600, **kw)


def test_files_a_command_writes_are_complete_when_it_has_ended(tmp_path):
    csv_path, session = tmp_path / "r.csv", tmp_path / "s.hfd"
    done = _hfdlab("train", "--episodes", "3", "--sessions", "2", "--algorithms", "q,hfdaql",
                   "--no-plots", "--csv", str(csv_path), "--save", str(session))
    assert done.returncode == 0, done.stderr
    with csv_path.open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 * 2 * 3
    assert {(r["algorithm"], r["session"], r["episode"]) for r in rows} == {
        (a, s, e) for a in ("q", "hfdaql") for s in ("1", "2") for e in ("1", "2", "3")}
    info = _hfdlab("info", str(session))
    assert info.returncode == 0, info.stderr
    assert "HfDAQL" in info.stdout


def test_a_pipe_receives_everything_a_command_prints(tmp_path):
    steps = 400  # tens of kilobytes: more than one pipe buffer
    done = _hfdlab("explain", "--steps", str(steps))
    assert done.returncode == 0, done.stderr
    assert done.stdout.count("── episode ") == steps
    assert len(done.stdout.encode()) > 65_536
    assert done.stdout.rstrip().splitlines()[-1].strip()  # the last block's last line


def test_a_reader_that_leaves_early_is_no_error():
    head = subprocess.run(f"{HFDLAB[0]} explain --steps 400 | head -c 100 > /dev/null; "
                          "echo \"${PIPESTATUS[0]}\"", shell=True, executable="/bin/bash",
                          capture_output=True, text=True, timeout=600)
    assert "Traceback" not in head.stderr
    assert "BrokenPipe" not in head.stderr
