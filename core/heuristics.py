"""Heuristics H(s, a): HAQL's ad hoc one and HfDAQL's, spread from demonstrations.

H is a float64 array of shape (states, 3), indexed like Q.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from hfdlab.sim.engine import HEADINGS, N_ACTIONS
from hfdlab.sim.lab import Lab
from hfdlab.sim.robot import Action

# Headings of the ad hoc heuristic: east (bin 0) and south-east (bins 14, 15).
EAST_SOUTH_EAST = (14, 15, 0)


def zero(lab: Lab) -> np.ndarray:
    """No heuristic: HAQL with H = 0 is Q-learning."""
    return np.zeros((lab.n_states, N_ACTIONS))


def ad_hoc(lab: Lab, value: float = 5.0) -> np.ndarray:
    """The paper's baseline: H = value for FORWARD when heading east or south-east."""
    h = zero(lab).reshape(lab.ny, lab.nx, HEADINGS, N_ACTIONS)
    h[:, :, list(EAST_SOUTH_EAST), Action.FORWARD] = value
    return h.reshape(lab.n_states, N_ACTIONS)


def turns_between(k: int) -> np.ndarray:
    """n for every heading k′: the fewest turns from k to k′ (connectivity)."""
    diff = np.abs(np.arange(HEADINGS) - k)
    return np.minimum(diff, HEADINGS - diff)


def spread(
    lab: Lab,
    pairs: Iterable[tuple[int, int]],
    eta: float = 10.0,
    tau: float = 0.5,
    radius: int = 4,
) -> np.ndarray:
    """HfDAQL's heuristic (Algorithm 2, eq. (5)) from demonstrated (state, action) pairs.

    Every demonstrated pair gets η. It spreads to pairs with the same action:
    heading k′ of the same cell by connectivity (τⁿ, n turns away) and cells d
    steps away through free floor by neighbourhood (τᵈ), together η·τ^(n+d), for
    d up to `radius`; a pair keeps the largest value it ever receives."""
    h = np.zeros((lab.ny, lab.nx, HEADINGS, N_ACTIONS))
    by_cell: dict[tuple[int, int], set[tuple[int, int]]] = defaultdict(set)
    for s, a in pairs:
        i, j, k = lab.decode(s)
        by_cell[(i, j)].add((k, int(a)))
    powers = spreading_values(eta, tau, radius)
    for (i, j), taught in by_cell.items():
        dist = lab.free_distances([(i, j)], radius)
        dist[j, i] = 0  # the demonstrated cell itself, free or not
        near = dist >= 0
        d = dist[near]  # (cells,)
        for k, a in taught:
            value = powers[d[:, None] + turns_between(k)[None, :]]  # (cells, 16): η·τ^(n+d)
            h[near, :, a] = np.maximum(h[near, :, a], value)
    return h.reshape(lab.n_states, N_ACTIONS)


def spreading_values(eta: float, tau: float, radius: int) -> np.ndarray:
    """η·τ^m for m = 0 … radius + 8 (the most turns): the only values spreading gives.
    One table, computed once, so that every reader of H (the spreading and the
    provenance of a value) holds the same floats bit for bit."""
    return np.array([eta * tau**m for m in range(radius + HEADINGS // 2 + 1)])


@dataclass(frozen=True)
class Source:
    """Where a value of H came from: η·τ^(n+d) from one demonstrated pair."""

    value: float
    demonstration: int  # 1-based, in the order given
    step: int  # 1-based: the demonstration's action that was taught
    n: int  # turns from the taught heading (connectivity)
    d: int  # cells from the taught cell through free floor (neighbourhood)
    eta: float
    tau: float

    def short(self) -> str:
        """10·0.5^(1+2) = 1.25: demo 3, step 17 (n 1, d 2)"""
        return (f"{self.eta:g}·{self.tau:g}^({self.n}+{self.d}) = {self.value:.4g}: demo "
                f"{self.demonstration}, step {self.step} (n {self.n}, d {self.d})")  # fmt: skip

    def formula(self) -> str:
        """10·0.5^(1+2) = 1.25 from demonstration 3, step 17: n = 1 turn, d = 2 cells"""
        turns = "turn" if self.n == 1 else "turns"
        cells = "cell" if self.d == 1 else "cells"
        return (f"{self.eta:g}·{self.tau:g}^({self.n}+{self.d}) = {self.value:.4g} from "
                f"demonstration {self.demonstration}, step {self.step}: n = {self.n} {turns}, "
                f"d = {self.d} {cells}")  # fmt: skip


def provenance(
    lab: Lab,
    demonstrations: Sequence[Iterable[tuple[int, int]]],
    i: int,
    j: int,
    eta: float = 10.0,
    tau: float = 0.5,
    radius: int = 4,
) -> list[list[Source | None]]:
    """For cell (i, j), sources[k][a]: the demonstrated pair that gave H(s, a) its value
    in :func:`spread` of all the demonstrations' pairs (the same value, bit for bit), or
    None where H = 0. Of several pairs that give the same value, the first demonstrated
    keeps it: a later one only replaces a smaller value (Algorithm 2's test)."""
    powers = spreading_values(eta, tau, radius)
    # Free distances are symmetric, so the distance from every taught cell to (i, j)
    # is the distance from (i, j) to it. A taught cell that is not free reaches no
    # other cell, and itself at d = 0.
    dist = lab.free_distances([(i, j)], radius)
    dist[j, i] = 0
    best: list[list[Source | None]] = [[None] * N_ACTIONS for _ in range(HEADINGS)]
    for m, pairs in enumerate(demonstrations, start=1):
        for t, (s, a) in enumerate(pairs, start=1):
            ti, tj, tk = lab.decode(s)
            d = int(dist[tj, ti]) if (ti, tj) == (i, j) or lab.free[tj, ti] else -1
            if d < 0:
                continue
            for k, n in enumerate(turns_between(tk).tolist()):
                value = float(powers[d + n])
                held = best[k][int(a)]
                if value > 0 and (held is None or value > held.value):
                    best[k][int(a)] = Source(value, m, t, n, d, eta, tau)
    return best


def covered_cells(lab: Lab, h: np.ndarray) -> np.ndarray:
    """(ny, nx) bool: free cells where some heading and action has H > 0."""
    any_h = (h.reshape(lab.ny, lab.nx, HEADINGS * N_ACTIONS) > 0).any(axis=2)
    return any_h & lab.free


def coverage(lab: Lab, h: np.ndarray) -> float:
    """The share of free cells that the heuristic covers (the paper: 64% with 5 demos)."""
    return float(covered_cells(lab, h).sum()) / float(lab.free.sum())


def favoured(lab: Lab, h: np.ndarray, k: int) -> np.ndarray:
    """(ny, nx) the action H favours in each cell at heading k (the one with the largest
    H, which eq. (4) adds to Q), -1 where H is 0 or its largest value is tied."""
    at_k = h.reshape(lab.ny, lab.nx, HEADINGS, N_ACTIONS)[:, :, k, :]
    top = at_k.max(axis=2)
    ties = (at_k == top[:, :, None]).sum(axis=2) > 1
    return np.where((top > 0) & ~ties, at_k.argmax(axis=2), -1)
