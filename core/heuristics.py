"""Heuristics H(s, a): HAQL's ad hoc one and HfDAQL's, spread from demonstrations.

H is a float64 array of shape (states, 3), indexed like Q. :func:`spread` is compiled
(a few milliseconds for five demonstrations); :func:`spread_reference` is the same
spreading in plain numpy, and the tests hold the two to the same H.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hfdlab.sim.compiled import njit
from hfdlab.sim.lab import Lab
from hfdlab.sim.robot import Action
from hfdlab.sim.vocabulary import HEADINGS, N_ACTIONS

from .params import ADHOC_READINGS, COVERAGE_RULES, SPREAD_RULES

if TYPE_CHECKING:
    from .params import Params

# Headings of the ad hoc heuristic: east (bin 0) and south-east (bins 14, 15).
EAST_SOUTH_EAST = ADHOC_READINGS["arc"]


def zero(lab: Lab) -> np.ndarray:
    """No heuristic: HAQL with H = 0 is Q-learning."""
    return np.zeros((lab.n_states, N_ACTIONS))


def ad_hoc(lab: Lab, value: float = 5.0, headings: Sequence[int] = EAST_SOUTH_EAST) -> np.ndarray:
    """The paper's baseline: H = value for FORWARD when heading east or south-east
    (`headings`: which bins that phrase means, see ``Params.adhoc_reading``)."""
    h = zero(lab).reshape(lab.ny, lab.nx, HEADINGS, N_ACTIONS)
    h[:, :, list(headings), Action.FORWARD] = value
    return h.reshape(lab.n_states, N_ACTIONS)


def turns_between(k: int) -> np.ndarray:
    """n for every heading k′: the fewest turns from k to k′ (connectivity)."""
    diff = np.abs(np.arange(HEADINGS) - k)
    return np.minimum(diff, HEADINGS - diff)


def turn_back_actions(k: int) -> list[list[int]]:
    """For every heading k′, the actions of the "turn back" rule: the demonstrated
    heading's own action is decided by the caller; k′ ≠ k gets the turn that brings it
    nearer to k (both turns when k is opposite)."""
    out = []
    for kk in range(HEADINGS):
        ccw = (k - kk) % HEADINGS  # bins counter-clockwise from k′ to k
        if ccw == 0:
            out.append([])
        elif ccw < HEADINGS // 2:
            out.append([int(Action.TURN_CCW)])
        elif ccw > HEADINGS // 2:
            out.append([int(Action.TURN_CW)])
        else:
            out.append([int(Action.TURN_CW), int(Action.TURN_CCW)])
    return out


def _by_cell(lab: Lab, pairs: Iterable[tuple[int, int]]) -> dict[tuple[int, int], set]:
    by_cell: dict[tuple[int, int], set[tuple[int, int]]] = defaultdict(set)
    for s, a in pairs:
        i, j, k = lab.decode(s)
        by_cell[(i, j)].add((k, int(a)))
    return by_cell


def spread(
    lab: Lab,
    pairs: Iterable[tuple[int, int]],
    eta: float = 10.0,
    tau: float = 0.5,
    radius: int = 4,
    rule: str = "same_action",
    blocked: bool = False,
) -> np.ndarray:
    """HfDAQL's heuristic (Algorithm 2, eq. (5)) from demonstrated (state, action) pairs.

    Every demonstrated pair gets η. It spreads to heading k′ of the same cell by
    connectivity (τⁿ, n turns away) and to cells d steps away through free floor by
    neighbourhood (τᵈ), together η·τ^(n+d), for d up to `radius`; a pair keeps the
    largest value it ever receives. `rule` says which action the spread value goes
    to: "same_action" (the demonstrated one, at every heading) or "turn_back" (at the
    demonstrated heading the demonstrated action, at any other the turn back towards
    it). A demonstrated cell that is not free keeps its own pairs; with `blocked` it
    also spreads into the free cells next to it."""
    if rule not in SPREAD_RULES:
        raise ValueError(f"unknown spreading rule {rule!r} (choose from {', '.join(SPREAD_RULES)})")
    by_cell = _by_cell(lab, pairs)
    h = np.zeros((lab.ny, lab.nx, HEADINGS, N_ACTIONS))
    if not by_cell:
        return h.reshape(lab.n_states, N_ACTIONS)
    cells = sorted(by_cell)
    taught = [sorted(by_cell[c]) for c in cells]
    starts = np.cumsum([0] + [len(t) for t in taught]).astype(np.int64)
    ks = np.array([k for t in taught for k, _ in t], dtype=np.int64)
    acts = np.array([a for t in taught for _, a in t], dtype=np.int64)
    ci = np.array([c[0] for c in cells], dtype=np.int64)
    cj = np.array([c[1] for c in cells], dtype=np.int64)
    _spread_kernel(lab.free, ci, cj, starts, ks, acts, spreading_values(eta, tau, radius),
                   int(radius), rule == "turn_back", bool(blocked), h)  # fmt: skip
    return h.reshape(lab.n_states, N_ACTIONS)


@njit(cache=True, nogil=True)
def _spread_kernel(free, ci, cj, starts, ks, acts, values, radius, turn_back, blocked, h):
    # values[m] = η·τ^m for every m = d + n that can occur (spreading_values)
    ny, nx = free.shape
    dist = np.full((ny, nx), -1, dtype=np.int64)
    qi = np.empty(ny * nx, dtype=np.int64)
    qj = np.empty(ny * nx, dtype=np.int64)
    for c in range(len(ci)):
        # Breadth-first over free cells (8 neighbours, a diagonal only past two free
        # sides), as Lab.free_distances; the demonstrated cell itself, free or not.
        head, tail = 0, 0
        dist[cj[c], ci[c]] = 0
        qi[tail], qj[tail] = ci[c], cj[c]
        tail += 1
        expand = free[cj[c], ci[c]] or blocked
        while head < tail:
            i, j = qi[head], qj[head]
            head += 1
            d = dist[j, i]
            if d >= radius or not expand:
                continue
            for di in (-1, 0, 1):
                for dj in (-1, 0, 1):
                    ni, nj = i + di, j + dj
                    if (di == 0 and dj == 0) or not (0 <= ni < nx and 0 <= nj < ny):
                        continue
                    if not free[nj, ni] or dist[nj, ni] >= 0:
                        continue
                    if di != 0 and dj != 0 and not (free[j, ni] and free[nj, i]):
                        continue
                    dist[nj, ni] = d + 1
                    qi[tail], qj[tail] = ni, nj
                    tail += 1
        for q in range(tail):
            i, j = qi[q], qj[q]
            d = dist[j, i]
            for t in range(starts[c], starts[c + 1]):
                k, a = ks[t], acts[t]
                for kk in range(16):
                    diff = abs(kk - k)
                    n = min(diff, 16 - diff)
                    value = values[d + n]
                    if not turn_back or n == 0:
                        if value > h[j, i, kk, a]:
                            h[j, i, kk, a] = value
                        continue
                    ccw = (k - kk) % 16
                    if ccw <= 8 and value > h[j, i, kk, 2]:  # TURN_CCW brings k′ nearer
                        h[j, i, kk, 2] = value
                    if ccw >= 8 and value > h[j, i, kk, 1]:  # TURN_CW
                        h[j, i, kk, 1] = value
        for q in range(tail):
            dist[qj[q], qi[q]] = -1


def spread_reference(
    lab: Lab,
    pairs: Iterable[tuple[int, int]],
    eta: float = 10.0,
    tau: float = 0.5,
    radius: int = 4,
    rule: str = "same_action",
    blocked: bool = False,
) -> np.ndarray:
    """:func:`spread` in plain numpy, from :meth:`Lab.free_distances`."""
    h = np.zeros((lab.ny, lab.nx, HEADINGS, N_ACTIONS))
    powers = spreading_values(eta, tau, radius)
    for (i, j), taught in _by_cell(lab, pairs).items():
        if lab.free[j, i]:
            dist = lab.free_distances([(i, j)], radius)
        else:
            dist = np.full((lab.ny, lab.nx), -1, dtype=np.int64)
            if blocked and radius > 0:
                # The free neighbours are one step away; on from them through free floor.
                near = [(ni, nj) for ni in range(i - 1, i + 2) for nj in range(j - 1, j + 2)
                        if 0 <= ni < lab.nx and 0 <= nj < lab.ny and lab.free[nj, ni]
                        and (ni == i or nj == j or (lab.free[j, ni] and lab.free[nj, i]))]
                dist = lab.free_distances(near, radius - 1)
                dist[dist >= 0] += 1
        dist[j, i] = 0  # the demonstrated cell itself, free or not
        near = dist >= 0
        d = dist[near]  # (cells,)
        for k, a in taught:
            value = powers[d[:, None] + turns_between(k)[None, :]]  # (cells, 16): η·τ^(n+d)
            if rule == "same_action":
                h[near, :, a] = np.maximum(h[near, :, a], value)
                continue
            h[near, k, a] = np.maximum(h[near, k, a], value[:, k])
            for kk, turns in enumerate(turn_back_actions(k)):
                for turn in turns:
                    h[near, kk, turn] = np.maximum(h[near, kk, turn], value[:, kk])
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
    keeps it: a later one only replaces a smaller value (Algorithm 2's test). This is
    the default rule's provenance (same_action, blocked cells not spreading)."""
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


def from_params(lab: Lab, pairs: Iterable[tuple[int, int]], params: Params) -> np.ndarray:
    """HfDAQL's H from demonstrated pairs with the parameters' η, τ, radius and rules."""
    return spread(lab, pairs, params.eta, params.tau, params.radius, params.spread_rule,
                  params.spread_blocked)  # fmt: skip


def covered_cells(lab: Lab, h: np.ndarray, rule: str = "any", xi: float = 1.0,
                  pairs: Iterable[tuple[int, int]] = ()) -> np.ndarray:  # fmt: skip
    """(ny, nx) bool: the free cells that count as covered (see ``Params.coverage_rule``):
    "any" where some heading and action has H > 0, "strong" where ξ·H ≥ 1 (the
    heuristic outweighs one action's reward of −1), "visited" where a demonstrated
    pair lies (`pairs`)."""
    if rule not in COVERAGE_RULES:
        raise ValueError(f"unknown coverage rule {rule!r} (choose from "
                         f"{', '.join(COVERAGE_RULES)})")  # fmt: skip
    per_cell = h.reshape(lab.ny, lab.nx, HEADINGS * N_ACTIONS)
    if rule == "any":
        hit = (per_cell > 0).any(axis=2)
    elif rule == "strong":
        hit = (xi * per_cell >= 1.0).any(axis=2)
    else:
        hit = np.zeros((lab.ny, lab.nx), dtype=bool)
        for s, _ in pairs:
            i, j, _ = lab.decode(s)
            hit[j, i] = True
    return hit & lab.free


def coverage(lab: Lab, h: np.ndarray, rule: str = "any", xi: float = 1.0,
             pairs: Iterable[tuple[int, int]] = ()) -> float:  # fmt: skip
    """The share of free cells that the heuristic covers (the paper: 64% with 5 demos)."""
    return float(covered_cells(lab, h, rule, xi, pairs).sum()) / float(lab.free.sum())


def coverage_from_params(lab: Lab, h: np.ndarray, params: Params,
                         pairs: Iterable[tuple[int, int]] = ()) -> float:  # fmt: skip
    return coverage(lab, h, params.coverage_rule, params.xi, pairs)


def favoured(lab: Lab, h: np.ndarray, k: int) -> np.ndarray:
    """(ny, nx) the action H favours in each cell at heading k (the one with the largest
    H, which eq. (4) adds to Q), -1 where H is 0 or its largest value is tied."""
    at_k = h.reshape(lab.ny, lab.nx, HEADINGS, N_ACTIONS)[:, :, k, :]
    top = at_k.max(axis=2)
    ties = (at_k == top[:, :, None]).sum(axis=2) > 1
    return np.where((top > 0) & ~ties, at_k.argmax(axis=2), -1)
