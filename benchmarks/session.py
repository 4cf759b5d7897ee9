"""Saving and loading a session of the paper's full protocol (3 × 10 × 500), and
re-animating its tracks on the physics engine, as `hfdlab train --save`, ctrl+o and
replay mode do.

    .venv/bin/python benchmarks/session.py [FILE]

With FILE (saved by `hfdlab train --save`) it times that file; without, it runs the
protocol first. Prints the file's size, the best of 5 saves and loads, and the
physics engine's rate over every saved track.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from hfdlab.core.experiment import Experiment, run_experiment
from hfdlab.saves.replay import Reanimation, tracks
from hfdlab.saves.session import Session, load_session, save_session
from hfdlab.sim.lab import Lab
from hfdlab.sim.physics import PhysicsEngine

REPEATS = 5


def best(action) -> float:
    times = []
    for _ in range(REPEATS):
        t = time.perf_counter()
        action()
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    if len(sys.argv) > 1:
        session = load_session(sys.argv[1])
    else:
        lab = Lab.load()
        session = Session.from_results(lab, run_experiment(lab, Experiment()))
    exp = session.experiment
    paths = session.results.paths if session.results is not None else {}
    print(f"session      {len(exp.algorithms)} algorithms × {exp.sessions} sessions × "
          f"{exp.episodes} episodes, {len(session.demonstrations)} demonstrations, "
          f"{sum(len(p) for p in paths.values()):,} first-episode poses")
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "paper.hfd"
        save = best(lambda: save_session(path, session))
        load = best(lambda: load_session(path))
        print(f"  file size  {path.stat().st_size / 1e6:8.3f} MB")
        print(f"  save       {save:8.3f} s (best of {REPEATS})")
        print(f"  load       {load:8.3f} s (best of {REPEATS}, with every check and the lab)")
    physics = PhysicsEngine(session.lab)
    found = tracks(session)
    t = time.perf_counter()
    actions = differ = 0
    for track in found:
        replay = Reanimation(physics, track)
        replay.seek(len(track))
        actions += len(track)
        differ += len(replay.disagreements)
    wall = time.perf_counter() - t
    print(f"  replay     {actions:,} actions of {len(found)} tracks re-animated in {wall:.2f} s "
          f"({actions / wall:,.0f} actions/s), {differ} differ from the recording")


if __name__ == "__main__":
    main()
