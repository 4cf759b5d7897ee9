"""Heuristics H(s, a): HAQL's ad hoc one and HfDAQL's, spread from demonstrations.

H is a float64 array of shape (states, 3), indexed like Q.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable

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
    for (i, j), taught in by_cell.items():
        dist = lab.free_distances([(i, j)], radius)
        dist[j, i] = 0  # the demonstrated cell itself, free or not
        near = dist >= 0
        d = dist[near].astype(np.float64)  # (cells,)
        for k, a in taught:
            n = turns_between(k).astype(np.float64)  # (16,)
            value = eta * tau ** (d[:, None] + n[None, :])  # (cells, 16)
            h[near, :, a] = np.maximum(h[near, :, a], value)
    return h.reshape(lab.n_states, N_ACTIONS)


def covered_cells(lab: Lab, h: np.ndarray) -> np.ndarray:
    """(ny, nx) bool: free cells where some heading and action has H > 0."""
    any_h = (h.reshape(lab.ny, lab.nx, HEADINGS * N_ACTIONS) > 0).any(axis=2)
    return any_h & lab.free


def coverage(lab: Lab, h: np.ndarray) -> float:
    """The share of free cells that the heuristic covers (the paper: 64% with 5 demos)."""
    return float(covered_cells(lab, h).sum()) / float(lab.free.sum())
