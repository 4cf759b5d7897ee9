"""The demonstration study (SPEC §7): quantity (how many demonstrations) against
quality (the share of the free area their heuristic covers), and what each does
to HfDAQL's early episodes.

For each number of demonstrations and each of several teacher seeds, the
scripted teacher demonstrates, HfDAQL trains for a few episodes in a few
sessions, and the mean steps over those episodes is set beside the count and
the coverage. The paper found the early episodes to depend more on coverage
than on count.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy import stats

from hfdlab.sim.lab import Lab
from hfdlab.sim.rng import derive_seed

from .demonstrations import teacher_demonstrations
from .experiment import STREAM_TEACHER, Experiment, run_experiment
from .params import Params


@dataclass(frozen=True)
class StudyRow:
    demos: int
    teacher_seed: int
    coverage: float
    early_steps: float  # mean steps per episode over the first episodes and the sessions


@dataclass(frozen=True)
class Study:
    rows: list[StudyRow]
    episodes: int
    sessions: int

    def correlation(self, against: str) -> tuple[float, float]:
        """Spearman's ρ (and p) of early steps against "coverage" or "demos"."""
        x = [getattr(r, against) for r in self.rows]
        y = [r.early_steps for r in self.rows]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            rho, p = stats.spearmanr(x, y)
        return float(rho), float(p)

    def by_count(self) -> list[tuple[int, float, float]]:
        """(demonstrations, mean coverage, mean early steps) for each count."""
        counts = sorted({r.demos for r in self.rows})
        out = []
        for n in counts:
            rows = [r for r in self.rows if r.demos == n]
            out.append((n, float(np.mean([r.coverage for r in rows])),
                        float(np.mean([r.early_steps for r in rows]))))  # fmt: skip
        return out


def demonstration_study(
    lab: Lab,
    counts: range = range(1, 11),
    teacher_seeds: int = 5,
    sessions: int = 5,
    episodes: int = 10,
    seed: int = 0,
    params: Params | None = None,
) -> Study:
    params = params or Params()
    rows = []
    for n in counts:
        for t in range(teacher_seeds):
            demos = teacher_demonstrations(lab, n, derive_seed(seed, STREAM_TEACHER, t))
            exp = Experiment(("hfdaql",), episodes, sessions, n, seed, "fast", params)
            results = run_experiment(lab, exp, demos)
            early = float(results.field("steps")[0].mean())
            rows.append(StudyRow(n, t, float(results.coverage), early))
    return Study(rows, episodes, sessions)
