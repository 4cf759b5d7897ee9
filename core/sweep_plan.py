"""What a sweep has left to run, in which order, and running it into its store.

A :class:`Plan` is plain data made from what a store holds: the cells stored whole,
the cells left, the largest first, and of a cell that was under way when its sweep
ended, the sessions that had not finished (those that had are in the store and are
not run again). :func:`plan` makes one from the store's contents as plain data;
:func:`plan_store` reads them from a store; :func:`run_plan` runs a plan on an
executor (:mod:`.executors`), storing every session and every cell as it finishes.
A run's records do not depend on which others ran, so a resumed sweep fills its
store exactly as one run straight through would.

This module imports nothing compiled nor pyarrow: the executors order their cells
with :func:`largest_first` too.
"""

from __future__ import annotations

from collections.abc import Collection, Iterable, Iterator, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

from .sweep import Cell, CellResult, Sweep

if TYPE_CHECKING:
    from .sweep_store import Store

# The relative time of an episode of each algorithm (a protocol's cells, benchmarks/
# sweep.py): Q-learning, guided by nothing, wanders longest in its first episodes.
COST = {"q": 4.0, "haql": 1.0, "hfdaql": 1.0}


def largest_first(cells: Iterable[Cell], sessions: Mapping[str, tuple[int, ...]]) -> list[Cell]:
    """The cells by their expected time, longest first (equal ones in their order), so
    that the last to finish are short ones and no worker waits long for another: the
    sessions to run × episodes × the algorithm's cost per episode."""

    def cost(cell: Cell) -> float:
        todo = sessions.get(cell.id)
        n = cell.experiment.sessions if todo is None else len(todo)
        return n * cell.experiment.episodes * COST.get(cell.algorithm, 1.0)

    return sorted(cells, key=cost, reverse=True)


@dataclass(frozen=True)
class Plan:
    """What is left of a sweep: `todo` the cells to run, the largest first; of those
    partly stored, `sessions[cell id]` the sessions still to run (counted from 0)."""

    cells: int  # of the whole sweep
    stored: frozenset[str]  # the ids of the cells stored whole
    todo: tuple[Cell, ...]
    sessions: Mapping[str, tuple[int, ...]]

    @property
    def partly(self) -> int:
        """How many of the cells to run are partly stored."""
        return len(self.sessions)


def plan(sweep: Sweep, stored: Collection[str], kept: Mapping[str, Collection[int]]) -> Plan:
    """The plan of `sweep` when the cells `stored` are stored whole and, of a cell under
    way, the sessions `kept[cell id]`: every other cell, and of those with sessions
    kept, every other session."""
    left = [c for c in sweep.cells() if c.id not in stored]
    every = range(sweep.experiment.sessions)
    sessions = {c.id: tuple(s for s in every if s not in kept[c.id])
                for c in left if kept.get(c.id)}  # fmt: skip
    done = frozenset(c.id for c in sweep.cells() if c.id in stored)
    return Plan(len(sweep.cells()), done, tuple(largest_first(left, sessions)), sessions)


def plan_store(store: Store) -> Plan:
    """The plan of a store's sweep from what the store holds (each partial session
    read and checked: StoreError names a damaged one). The store is prepared first
    (:meth:`~hfdlab.core.sweep_store.Store.prepare`), so that nothing changes it."""
    stored = store.done()
    kept = {c.id: set(store.sessions_of(c.id)) for c in store.sweep.cells() if c.id not in stored}
    return plan(store.sweep, stored, kept)


def run_plan(store: Store, executor, left: Plan) -> Iterator[CellResult]:
    """Run the plan's cells on `executor` (a LocalPool or a DaskCluster), storing each
    session as it finishes and each cell, whole, as its last does; each cell's result
    once it is stored, in the order they finish. Stopped at any moment (ctrl-c, a
    killed process), the store keeps what was stored, and a new plan the rest."""
    by_id = {c.id: c for c in left.todo}
    for result in executor.run(left.todo, store.sweep.map, dict(left.sessions),
                               store.write_session):  # fmt: skip
        store.write(by_id[result.cell_id], result, left.sessions.get(result.cell_id))
        yield result
