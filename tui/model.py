"""The session the app holds, in one object that every screen reads: the room and
its lab, the recorded demonstrations, the learning parameters, the seed, the
heuristic spread from the demonstrations, the training's results and greedy run,
and the file the session was last saved to or opened from.

Screens read the fields; they change them only through the methods below, each
of which announces what changed (a `messages.ModelChanged` record) to every
subscribed callback, synchronously and on the main thread, after the change.
That is the one place where a lesson can notice a change, an autosave can be
triggered, or a save can be refused. The model holds no widget and runs no
worker: the app and the screens compute (the lab, the spreading, a training) and
hand the model what they found.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hfdlab.core.params import Params

from .messages import (
    DemonstrationsChanged,
    GreedyChanged,
    HeuristicChanged,
    LabChanged,
    ModelChanged,
    ParamsChanged,
    PathChanged,
    ResultsChanged,
    SessionAdopted,
)

if TYPE_CHECKING:
    from hfdlab.core.demonstrations import Demonstration
    from hfdlab.core.experiment import Experiment, Results
    from hfdlab.saves.session import Session
    from hfdlab.sim.lab import Lab
    from hfdlab.sim.maps import Map
    from hfdlab.sim.physics import PhysicsEngine

STREAM_STARTS = 7  # derive_seed(seed, STREAM_STARTS, n): the app's n-th random start

Listener = Callable[[ModelChanged], None]


@dataclass(frozen=True)
class Recorded:
    """A recorded demonstration and the number the user knows it by."""

    number: int
    demonstration: Demonstration


class SessionModel:
    """The app's session. Read the fields; change them with the methods."""

    def __init__(self, room: Map, *, seed: int = 0, path: str | Path | None = None):
        self.room = room  # the map; the lab's, once it is ready
        self.lab: Lab | None = None  # set once the lab is prepared (needs numba)
        self.physics: PhysicsEngine | None = None  # the lab's robot, driven by the lab screen
        self.seed = seed  # random starts and the teacher
        self.params = Params()  # α, γ, ε, ξ and the spreading's τ, η, radius
        self.demonstrations: tuple[Recorded, ...] = ()
        self.h: np.ndarray | None = None  # H spread from every recorded pair, with `params`
        self.coverage: float | None = None  # the share of free cells H reaches
        self.results: Results | None = None  # of the training that became the session's
        self.greedy: np.ndarray | None = None  # (n, 3) poses x, y, k of a greedy run
        self.path: Path | None = Path(path) if path else None  # saved to or opened from
        self.saved_experiment: Experiment | None = None  # the protocol an opened file held
        self.starts = 0  # random starts drawn so far
        self._listeners: list[Listener] = []

    # -- announcing ---------------------------------------------------------------------

    def subscribe(self, listener: Listener) -> None:
        """Call `listener(change)` after every change, in the order of subscription."""
        self._listeners.append(listener)

    def unsubscribe(self, listener: Listener) -> None:
        if listener in self._listeners:
            self._listeners.remove(listener)

    def _announce(self, change: ModelChanged) -> None:
        for listener in list(self._listeners):
            listener(change)

    # -- what the session holds -----------------------------------------------------------

    @property
    def ready(self) -> bool:
        """The lab is prepared: the robot can be driven and H spread."""
        return self.lab is not None

    def pairs(self) -> list[tuple[int, int]]:
        """Every recorded (state, action) pair, in recording order."""
        return [p for r in self.demonstrations for p in r.demonstration.pairs()]

    def next_number(self, floor: int = 0) -> int:
        """The number of the next demonstration: after every recorded one and `floor`
        (the one under way)."""
        return max([r.number for r in self.demonstrations] + [floor]) + 1

    def next_start(self) -> tuple[float, float, int]:
        """The next seeded random start pose (x, y, heading bin) of the lab."""
        from hfdlab.sim import engine
        from hfdlab.sim.rng import derive_seed, seed_state

        self.starts += 1
        rng = seed_state(derive_seed(self.seed, STREAM_STARTS, self.starts))
        x, y, k = engine.random_start(self.lab.world, rng)
        return float(x), float(y), int(k)

    def current_session(self) -> tuple[Session, str]:
        """The session as it stands, and a note on what the file will hold: the lab, the
        recorded demonstrations (with results: those the results were trained on, so that
        a re-run reproduces them), the results and the greedy run, if any."""
        from hfdlab.core.experiment import Experiment
        from hfdlab.saves.session import Session

        demos = [r.demonstration for r in self.demonstrations]
        if self.results is not None:
            trained = list(self.results.demonstrations)
            note = ""
            if not _same_demonstrations(trained, demos):
                note = (f"it holds the {len(trained)} demonstrations the results were trained "
                        f"on, not the {len(demos)} in the lab now")  # fmt: skip
            exp = self.results.experiment
            return Session(self.lab, exp, trained, self.results, self.greedy), note
        exp = replace(self.saved_experiment or Experiment(), seed=self.seed, params=self.params)
        return Session(self.lab, exp, demos, None, self.greedy), ""

    def autosave_session(self) -> Session:
        """The session as the lab holds it, for the autosave: the recorded demonstrations,
        the parameters and the seed; the results and the greedy run too while they
        belong to these demonstrations and to the lab's τ, η and radius (else they are
        left out: a training can be run again, a keyboard demonstration cannot)."""
        from hfdlab.core.experiment import Experiment
        from hfdlab.saves.session import Session

        demos = [r.demonstration for r in self.demonstrations]
        r = self.results
        if r is not None and _same_demonstrations(list(r.demonstrations), demos) and all(
            getattr(r.experiment.params, name) == getattr(self.params, name)
            for name in ("tau", "eta", "radius")
        ):  # fmt: skip
            return self.current_session()[0]
        exp = replace(self.saved_experiment or Experiment(), seed=self.seed, params=self.params)
        return Session(self.lab, exp, demos, None, None)

    # -- changing it: every change goes through here ------------------------------------------

    def set_lab(self, lab: Lab, physics: PhysicsEngine) -> None:
        """The lab is prepared (in a worker) and its physics engine made."""
        self.lab, self.physics, self.room = lab, physics, lab.map
        self._announce(LabChanged())

    def add_demonstrations(self, recorded: list[Recorded]) -> None:
        """Record demonstrations under the numbers given (see `next_number`)."""
        self.demonstrations = (*self.demonstrations, *recorded)
        self._announce(DemonstrationsChanged(added=tuple(recorded)))

    def delete_demonstration(self, number: int) -> None:
        removed = tuple(r for r in self.demonstrations if r.number == number)
        self.demonstrations = tuple(r for r in self.demonstrations if r.number != number)
        self._announce(DemonstrationsChanged(removed=removed))

    def set_params(self, params: Params) -> None:
        before, self.params = self.params, params
        if params != before:
            self._announce(ParamsChanged(before))

    def set_heuristic(self, h: np.ndarray, coverage: float, params: Params,
                      pairs_count: int) -> bool:  # fmt: skip
        """H spread from `pairs_count` pairs with `params`; refused (False) when the
        demonstrations or parameters have changed since, for a newer one is on its way."""
        if params != self.params or pairs_count != len(self.pairs()):
            return False
        self.h, self.coverage = h, coverage
        self._announce(HeuristicChanged())
        return True

    def set_results(self, results: Results) -> None:
        """A training's results become the session's; a greedy run belongs to the
        results it was run on, so it goes."""
        self.results, self.greedy = results, None
        self._announce(ResultsChanged(results))

    def set_greedy(self, poses: np.ndarray) -> None:
        self.greedy = poses
        self._announce(GreedyChanged())

    def saved_to(self, path: Path) -> None:
        self.path = path
        self._announce(PathChanged())

    def adopt(self, session: Session, path: Path | None = None) -> None:
        """Make a session the model's own: its lab (the same room keeps the model's),
        demonstrations (numbered from 1), parameters, seed, results and greedy run
        replace what the model held; H is spread again by whoever shows it."""
        from hfdlab.sim.physics import PhysicsEngine

        new_room = session.lab.map.to_toml() != self.lab.map.to_toml()
        if new_room:
            self.lab, self.room = session.lab, session.lab.map
            self.physics = PhysicsEngine(self.lab)
        exp = session.experiment
        self.params, self.seed, self.saved_experiment = exp.params, exp.seed, exp
        self.results, self.greedy = session.results, session.greedy
        self.demonstrations = tuple(Recorded(n, d) for n, d in enumerate(session.demonstrations, 1))
        self.starts = 0
        self.h, self.coverage = None, None
        self.path = path
        self._announce(SessionAdopted(new_room))


def _same_demonstrations(a: list[Demonstration], b: list[Demonstration]) -> bool:
    return len(a) == len(b) and all(
        np.array_equal(x.states, y.states) and np.array_equal(x.actions, y.actions)
        and np.array_equal(x.poses, y.poses) for x, y in zip(a, b, strict=True)
    )  # fmt: skip
