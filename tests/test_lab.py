"""The grid and the fast engine's invariants: discretisation, starts, determinism."""

import math

import numpy as np
import pytest

from hfdlab.sim import engine, robot
from hfdlab.sim.geometry import disk_contact
from hfdlab.sim.lab import heading_bin
from hfdlab.sim.rng import SplitMix64, seed_state


def test_state_index_round_trips(lab):
    states = np.arange(lab.n_states)
    decoded = [lab.decode(s) for s in states]
    assert [lab.state(i, j, k) for i, j, k in decoded] == states.tolist()
    assert {k for _, _, k in decoded} == set(range(16))


@pytest.mark.parametrize("k", range(16))
def test_heading_bins_are_centred_on_multiples_of_22_5_degrees(k):
    centre = math.radians(22.5 * k)
    assert heading_bin(centre) == k
    assert heading_bin(centre + math.radians(11.0)) == k
    assert heading_bin(centre - math.radians(11.0)) == k
    assert heading_bin(centre + 2 * math.pi) == k


def test_pose_state_agrees_with_the_compiled_index(lab):
    gen = SplitMix64(3)
    for _ in range(500):
        x, y, k = gen.uniform() * 10.0, gen.uniform() * 7.25, gen.below(16)
        assert engine.state_index(lab.world, x, y, k) == lab.pose_state(x, y, k * math.pi / 8)


def test_cells_cover_the_room_exactly(lab):
    assert lab.cell_of(0.0, 0.0) == (0, 0)
    assert lab.cell_of(9.999, 7.249) == (39, 28)
    assert lab.cell_of(0.25, 0.2499) == (1, 0)


def test_start_poses_are_free_reachable_cell_centres(lab):
    rng = seed_state(11)
    seen = set()
    for _ in range(3000):
        x, y, k = engine.random_start(lab.world, rng)
        i, j = lab.cell_of(x, y)
        assert (x, y) == lab.centre(i, j)
        assert lab.free[j, i] and lab.reachable[j, i] and not lab.goal[j, i]
        assert 0 <= k < 16
        assert not engine.triggered(lab.world, x, y, k)
        seen.add((i, j))
    # Uniform over the start cells: 3000 draws over ~500 cells miss almost none.
    assert len(seen) > 0.95 * len(lab.world.start_cells)


def test_random_walk_is_deterministic_under_a_seed(lab):
    a = engine.random_walk(lab.world, 200_000, seed_state(5))
    b = engine.random_walk(lab.world, 200_000, seed_state(5))
    c = engine.random_walk(lab.world, 200_000, seed_state(6))
    assert a == b
    assert a != c


def test_the_robot_never_passes_through_walls_or_furniture(lab):
    """Along long random walks the body never overlaps a rectangle, a turn only
    turns, a forward keeps its heading, and every reward is one of the three."""
    world = lab.world
    rng = SplitMix64(21)
    x, y, k = engine.random_start(world, seed_state(21))
    backoffs = goals = 0
    for _ in range(20_000):
        action = rng.below(3)
        nx, ny, nk, reward, backed, seconds, terminal = engine.step(world, x, y, k, action)
        assert reward in (-1.0, -50.0, 1000.0)
        assert (reward == -50.0) == (backed and not terminal)
        if action == engine.FORWARD:
            assert nk == k
            assert seconds > 0 or backed
        else:
            assert nk == (k + (1 if action == engine.TURN_CCW else -1)) % 16
            if not backed:
                assert (nx, ny) == (x, y) and seconds == engine.TURN_SECONDS
        for r in world.rects:
            assert disk_contact(nx, ny, 1.0, 0.0, robot.BODY_RADIUS, *r) > 0.0
        backoffs += backed
        x, y, k = nx, ny, nk
        if terminal:
            goals += 1
            x, y, k = engine.random_start(world, seed_state(goals))
    assert backoffs > 100  # the walk did meet walls


def test_a_forward_in_open_floor_moves_into_the_next_cell(lab):
    x, y = lab.centre(10, 10)
    assert lab.free[10, 10] and lab.free[10, 11]
    nx, ny, nk, reward, backed, seconds, terminal = engine.step(lab.world, x, y, 0, engine.FORWARD)
    assert lab.cell_of(nx, ny) == (11, 10)
    assert ny == y and nx == pytest.approx(11 * 0.25 + engine.EPS)
    assert (reward, backed, terminal) == (-1.0, False, False)
    assert seconds == pytest.approx((0.125 + engine.EPS) / robot.FORWARD_SPEED)
