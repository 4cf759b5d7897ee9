"""One set of limits on what an experiment may hold, and so on what a session file may
hold: :meth:`Experiment.check` applies them before a run, and :mod:`hfdlab.saves`
derives its file limits from them (and from the map's, :mod:`hfdlab.sim.maps`), so
that whatever a run or the app can save, loading accepts.

Plain numbers, importable without numpy or numba.
"""

from __future__ import annotations

MAX_SEED = 2**63 - 1  # seeds are 0 … 2**63 - 1 (a session file stores them as JSON)
MAX_EPISODES = 1_000_000
MAX_SESSIONS = 10_000
MAX_STEPS = 100_000_000  # actions after which an episode is cut
MAX_DEMONSTRATIONS = 1_000  # in one experiment or session, scripted or recorded
# All the demonstrations of a session together (1,000 of the teacher's 5,000 at most).
MAX_DEMONSTRATION_ACTIONS = 5_000_000
MAX_SOURCE_CHARS = 64  # a demonstration's source ("teacher", "keyboard", ...)
# One array, in memory and in a file: the per-episode records, the heuristic, a path.
MAX_ARRAY_BYTES = 256 * 2**20
MAX_RECORD_BYTES = MAX_ARRAY_BYTES
# The poses of every first episode of a run together (x, y, k: 24 bytes a pose).
MAX_PATH_POSES = 8 * 2**20
MAX_GREEDY_POSES = 100_000  # a greedy run (the app cuts one at 400 actions)


def first_path_poses(algorithms: int, sessions: int, max_steps: int) -> int:
    """How many poses of each first episode a run keeps: all of it (at most
    ``max_steps + 1``), unless the run's first episodes together could pass
    MAX_PATH_POSES; then an equal share each, from its start. (The paper's protocol
    keeps every pose: 30 first episodes of at most 100,001.)"""
    return max(2, min(max_steps + 1, MAX_PATH_POSES // max(1, algorithms * sessions)))
