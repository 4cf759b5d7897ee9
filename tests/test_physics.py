"""The physics engine means what the fast engine means (SPEC §8): same next state,
same reward, poses within a centimetre, from many random poses; and its animation
ends where its step does."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hfdlab.sim import engine, robot
from hfdlab.sim.conformance import compare, follow, sample_poses
from hfdlab.sim.lab import Lab
from hfdlab.sim.physics import BIN, TURN_SECONDS, PhysicsEngine
from hfdlab.sim.robot import Action

from .conftest import make_lab

# A small room with another cell size, a desk, a thin pillar and a thin wall whose
# corners the sonars graze.
SMALL = """
name = "small test room"
width = 4.0
height = 3.0
cell = 0.2
[goal]
x = [3.2, 4.0]
y = [0.0, 0.8]
[[obstacle]]
kind = "desk"
x = [1.4, 2.2]
y = [1.0, 1.8]
[[obstacle]]
kind = "pillar"
x = [0.9, 1.0]
y = [2.3, 2.4]
[[obstacle]]
kind = "wall"
x = [2.9, 3.0]
y = [1.6, 3.0]
"""

# Two boxes half a metre apart: a robot between them sees one ahead and backs
# into the other.
GAP = """
name = "a gap between two boxes"
width = 4.0
height = 3.0
cell = 0.25
[goal]
x = [3.0, 4.0]
y = [0.0, 3.0]
[[obstacle]]
kind = "behind"
x = [0.9, 1.0]
y = [1.0, 2.0]
[[obstacle]]
kind = "ahead"
x = [1.5, 1.6]
y = [1.0, 2.0]
"""

SAMPLES = 4000


@pytest.fixture(scope="module")
def small() -> Lab:
    return make_lab(SMALL, "<small>")


@pytest.fixture(scope="module")
def gap() -> Lab:
    return make_lab(GAP, "<gap>")


@pytest.mark.parametrize("which", ["lab", "small"])
def test_engines_agree_from_random_poses(which, request):
    lab = request.getfixturevalue(which)
    report = compare(lab, SAMPLES, seed=11)
    assert report.agreement >= 0.99, report.summary()
    assert report.state_agreement >= 0.99, report.summary()
    assert report.reward_agreement >= 0.99, report.summary()
    # Enough of the samples exercise the back-off to mean something.
    assert report.backed_off > 0.1, report.summary()
    assert report.reading_error_max < 1e-9, report.summary()


@pytest.mark.parametrize("which", ["lab", "small"])
def test_a_replay_stays_with_training(which, request):
    """Both engines driven through the same random actions, each from its own
    poses, as a replay in the physics engine follows a run of the fast one."""
    lab = request.getfixturevalue(which)
    result = follow(lab, 1000, seed=5)
    # Poses agree to a micrometre; rarely, a pose lands on a cell edge to the last
    # bit and rounding alone puts the two engines in different cells.
    assert result.agreed + result.ties == result.actions, result.summary()
    assert result.ties <= 2, result.summary()
    assert result.pose_error_max < 1e-6


def test_animation_ends_where_step_does(small):
    physics = PhysicsEngine(small)
    for s in sample_poses(small, 150, seed=2):
        physics.reset(s.x, s.y, s.k)
        stepped = physics.step(s.action)
        physics.reset(s.x, s.y, s.k)
        frames = list(physics.run(s.action, 1 / 30))
        last = frames[-1]
        assert last.outcome == stepped
        assert (last.x, last.y, last.theta) == (stepped.x, stepped.y, stepped.k * BIN)
        assert all(f.outcome is None for f in frames[:-1])
        times = [f.seconds for f in frames]
        assert times == sorted(times)
        assert last.seconds == stepped.seconds
        for f in frames:
            assert f.phase in {"forward", "turn", "backoff"}
            assert f.readings.shape == (16,)
            # The control body holds the heading exactly while the robot drives.
            if f.phase == "forward":
                assert f.theta == s.k * BIN
            elif f.phase == "backoff":
                assert f.theta == stepped.k * BIN


def test_frames_come_at_the_frame_rate(lab):
    physics = PhysicsEngine(lab)
    assert lab.free[6, 34]
    physics.reset(*lab.centre(34, 6), 0)
    frames = list(physics.run(Action.TURN_CCW, 0.1))
    assert [round(f.seconds, 9) for f in frames] == [0.1, 0.2, 0.3, 0.4, 0.5]
    thetas = [f.theta for f in frames]
    assert thetas == sorted(thetas)
    assert thetas[-1] == BIN
    assert frames[-1].outcome.seconds == pytest.approx(TURN_SECONDS)
    assert (frames[-1].x, frames[-1].y) == lab.centre(34, 6)


def test_forward_into_a_wall_backs_off_in_both_engines(lab):
    # Facing the east wall, nearer than the next cell edge is to the threshold.
    x, y, k = 9.51, 6.5, 0
    physics = PhysicsEngine(lab)
    physics.reset(x, y, k)
    assert not physics.triggered()
    frames = list(physics.run(Action.FORWARD, 1 / 30))
    out = frames[-1].outcome
    fx, fy, fk, reward, backed_off, _, terminal = engine.step(
        lab.world, x, y, k, int(Action.FORWARD)
    )
    assert (reward, backed_off, terminal) == (-50.0, True, False)
    assert (out.reward, out.backed_off, out.terminal) == (-50.0, True, False)
    assert out.k == fk == k
    assert math.hypot(out.x - fx, out.y - fy) < 0.01
    assert lab.cell_of(out.x, out.y) == lab.cell_of(fx, fy) == (37, 26)
    # It stopped with sonar 3 (10° off the heading) at its 0.30 m threshold ...
    stop = [f for f in frames if f.phase == "forward"][-1]
    assert stop.readings[3] == pytest.approx(robot.FRONTAL_THRESHOLD, abs=1e-9)
    assert stop.x == pytest.approx(10.0 - 0.17 - 0.30 * math.cos(math.radians(10)), abs=1e-9)
    # ... and backed off just over the cell edge at x = 9.5.
    assert 9.5 - 1e-5 < out.x < 9.5
    assert {f.phase for f in frames} == {"forward", "backoff"}


def test_backoff_stops_short_of_what_is_behind(gap):
    x, y, k = 1.24, 1.5, 0  # 0.26 m from the box ahead, 0.24 m from the one behind
    physics = PhysicsEngine(gap)
    for action in Action:
        physics.reset(x, y, k)
        out = physics.step(action)
        fast = engine.step(gap.world, x, y, k, int(action))
        assert out.reward == fast[3] == -50.0
        assert math.hypot(out.x - fast[0], out.y - fast[1]) < 1e-6
        # The rear is blocked: the body stops about a millimetre off the box behind
        # (a millimetre along its path, which is 22.5° off the box's face after a turn).
        assert 0.9e-3 < out.x - 1.0 - robot.BODY_RADIUS < 1e-3 + 1e-9


def test_readings(lab):
    physics = PhysicsEngine(lab)
    physics.reset(8.5, 1.5, 0)  # facing east, south of the desks on the east wall
    readings = physics.readings()
    assert readings.shape == (16,)
    assert np.all((readings > 0) & (readings <= robot.SONAR_RANGE))
    # Sonar 0 looks north from (0.075, 0.130): nothing within 5 m; sonar 7 looks
    # south from (0.075, -0.130) at the south wall.
    assert readings[0] == robot.SONAR_RANGE
    assert readings[7] == pytest.approx(1.5 - 0.130, abs=1e-12)
    # Sonar 3 looks 10° left of east from (0.170, 0.025) at the east wall.
    assert readings[3] == pytest.approx((10.0 - 8.67) / math.cos(math.radians(10)), abs=1e-12)


def test_bad_arguments(lab):
    with pytest.raises(ValueError):
        PhysicsEngine(lab, tick=0.0)
    physics = PhysicsEngine(lab)
    with pytest.raises(ValueError):
        physics.step(3)
    with pytest.raises(ValueError):
        list(physics.run(Action.FORWARD, 0.0))
