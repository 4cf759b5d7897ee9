"""The compiled engine held to the plain-Python reference (SPEC §4, §8).

`hfdlab.sim.reference` recomputes the action semantics by ray casting and an
event-driven search over critical times; here both engines run the same actions
from the same poses and must agree on the discrete outcome exactly and on the
pose to 1e-6 m. Hand-built cases pin the semantics to numbers worked out by hand.
"""

from __future__ import annotations

import math
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hfdlab.sim import engine, robot
from hfdlab.sim.engine import CONTACT_GAP, EPS, FORWARD, TURN_CCW, TURN_CW, TURN_SECONDS
from hfdlab.sim.lab import Lab
from hfdlab.sim.maps import MapError, parse_map
from hfdlab.sim.reference import ReferenceEngine, point_rect_distance
from hfdlab.sim.rng import SplitMix64, seed_state

POSE_TOL = 1e-6  # metres
SECONDS_TOL = 2 * POSE_TOL / robot.FORWARD_SPEED
HAND_TOL = 1e-9  # metres, for the hand-worked cases


# `lab` (the built-in FEI lab) comes from conftest.py.
@pytest.fixture(scope="module")
def ref(lab) -> ReferenceEngine:
    return ReferenceEngine(lab)


# -- helpers ----------------------------------------------------------------------------


def room(obstacles: list[tuple[float, float, float, float]], width=4.0, height=3.0,
         goal=(0.0, 1.0, 0.0, 1.0), cell=0.25) -> Lab:  # fmt: skip
    """A walled room with the given (x0, x1, y0, y1) obstacles."""
    lines = [
        f"width = {width!r}", f"height = {height!r}", f"cell = {cell!r}",
        "[goal]", f"x = [{goal[0]!r}, {goal[1]!r}]", f"y = [{goal[2]!r}, {goal[3]!r}]",
    ]  # fmt: skip
    for x0, x1, y0, y1 in obstacles:
        lines += ["[[obstacle]]", 'kind = "desk"', f"x = [{x0!r}, {x1!r}]", f"y = [{y0!r}, {y1!r}]"]
    return Lab.from_map(parse_map("\n".join(lines) + "\n", "<test room>"))


def both(lab: Lab, ref: ReferenceEngine, x, y, k, action):
    """(engine result as Python values, reference result)."""
    e = engine.step(lab.world, x, y, k, action)
    e = (float(e[0]), float(e[1]), int(e[2]), float(e[3]), bool(e[4]), float(e[5]), bool(e[6]))
    return e, ref.step(x, y, k, action)


def _on_boundary(lab: Lab, v: float) -> bool:
    q = v / lab.cell
    return abs(q - round(q)) * lab.cell < 1e-9


def disagreement(lab: Lab, start: str, action, e, r) -> str | None:
    """None when the two results agree, else a precise description; `start` says
    where the action started."""
    problems = []
    if lab.cell_of(e[0], e[1]) != lab.cell_of(r[0], r[1]):
        problems.append(f"cell {lab.cell_of(e[0], e[1])} vs {lab.cell_of(r[0], r[1])}")
    names = ("k", "reward", "backed_off", "terminal")
    for name, a, b in zip(names, (e[2], e[3], e[4], e[6]), (r[2], r[3], r[4], r[6]), strict=True):
        if a != b:
            problems.append(f"{name} {a!r} vs {b!r}")
    dist = max(abs(e[0] - r[0]), abs(e[1] - r[1]))
    if dist > POSE_TOL:
        problems.append(f"pose off by {dist:.3g} m")
    if abs(e[5] - r[5]) > SECONDS_TOL:
        problems.append(f"seconds {e[5]!r} vs {r[5]!r}")
    if not problems:
        return None
    note = ""
    if dist < 1e-9 and any(_on_boundary(lab, v) for v in (e[0], e[1], r[0], r[1])):
        note = " [rounding tie: the end pose lies on a cell boundary]"
    return (
        f"engines disagree ({'; '.join(problems)}){note}\n"
        f"  from {start}, action {action}\n  engine    {e!r}\n  reference {r!r}"
    )


def assert_agree(lab, ref, x, y, k, action):
    e, r = both(lab, ref, x, y, k, action)
    message = disagreement(lab, f"(x, y, k) = {(x, y, k)!r}", action, e, r)
    assert message is None, message
    return e, r


def near_obstacle_poses(lab: Lab, ref: ReferenceEngine, rnd: random.Random, n: int,
                        margin=0.7, clear=True):  # fmt: skip
    """Random poses (x, y, k) within `margin` of a random rectangle, inside the room;
    with `clear`, only poses where the body disk touches nothing."""
    width, height = lab.map.width, lab.map.height
    out = []
    while len(out) < n:
        x0, x1, y0, y1 = rnd.choice(ref.rects)
        x = rnd.uniform(x0 - margin, x1 + margin)
        y = rnd.uniform(y0 - margin, y1 + margin)
        if not (0.0 < x < width and 0.0 < y < height):
            continue
        if clear and min(point_rect_distance(x, y, r) for r in ref.rects) <= robot.BODY_RADIUS:
            continue
        out.append((x, y, rnd.randrange(engine.HEADINGS)))
    return out


# -- (1) random action sequences ----------------------------------------------------------


def test_start_cells_and_random_start_match_the_engine(lab, ref):
    assert ref.start_cells == [int(c) for c in lab.world.start_cells]
    for seed in (0, 1, 7, 2**40 + 3, 2**64 - 1):
        state, rng = seed_state(seed), SplitMix64(seed)
        for _ in range(50):
            ex, ey, ek = engine.random_start(lab.world, state)
            assert (float(ex), float(ey), int(ek)) == ref.random_start(rng)
        assert int(state[0]) == rng.state


def test_random_action_sequences_agree(lab, ref):
    """200 sequences of 60 uniformly random actions from random starts; each engine
    carries its own pose, and every step must agree."""
    rng = SplitMix64(20240601)
    backoffs = goals = 0
    for _ in range(200):
        epose = rpose = ref.random_start(rng)
        for _ in range(60):
            action = rng.below(engine.N_ACTIONS)
            e = engine.step(lab.world, *epose, action)
            e = (float(e[0]), float(e[1]), int(e[2]), float(e[3]), bool(e[4]), float(e[5]),
                 bool(e[6]))  # fmt: skip
            r = ref.step(*rpose, action)
            start = f"engine pose {epose!r}, reference pose {rpose!r}"
            message = disagreement(lab, start, action, e, r)
            assert message is None, message
            backoffs += r[4]
            epose, rpose = e[:3], r[:3]
            if r[6]:
                goals += 1
                break
    # The sequences did exercise the back-off and the goal.
    assert backoffs > 200 and goals > 0


def test_steps_from_poses_near_obstacles_agree(lab, ref):
    """Every action from random clear poses near walls, desks and lockers."""
    rnd = random.Random(5)
    for x, y, k in near_obstacle_poses(lab, ref, rnd, 8000):
        for action in (FORWARD, TURN_CW, TURN_CCW):
            assert_agree(lab, ref, x, y, k, action)


def _random_room(rnd: random.Random) -> Lab | None:
    """A small room with desks and thin pillars (which can slip between the sonar
    rays, so that the body, not a sonar, stops the robot)."""
    width, height = rnd.choice([3.0, 4.0, 5.0]), rnd.choice([2.5, 3.0, 4.0])
    cell = rnd.choice([0.125, 0.2, 0.25, 0.5])
    obstacles = []
    for _ in range(rnd.randrange(2, 10)):
        if rnd.random() < 0.4:
            w, h = rnd.choice([0.01, 0.02, 0.05]), rnd.choice([0.01, 0.02, 0.3])
        else:
            w, h = rnd.uniform(0.05, 1.2), rnd.uniform(0.05, 1.2)
        x0, y0 = rnd.uniform(0.0, width - w), rnd.uniform(0.0, height - h)
        if rnd.random() < 0.4:
            x0, y0 = round(x0 * 8) / 8, round(y0 * 8) / 8
        if x0 < width - 1.5 or y0 > 1.5:  # keep the goal corner open
            obstacles.append((x0, min(x0 + w, width), y0, min(y0 + h, height)))
    try:
        return room(obstacles, width, height, goal=(width - 1.0, width, 0.0, 1.0), cell=cell)
    except MapError:
        return None


def test_random_rooms_agree():
    """Random rooms (several cell sizes, thin pillars): random walks, each step from
    the engine's pose, and single steps from poses near the obstacles."""
    rnd = random.Random(99)
    rooms = 0
    body_stops = 0
    while rooms < 30:
        lab = _random_room(rnd)
        if lab is None:
            continue
        rooms += 1
        ref = ReferenceEngine(lab)
        rng = SplitMix64(rnd.getrandbits(64))
        x, y, k = ref.random_start(rng)
        for _ in range(500):
            e, _ = assert_agree(lab, ref, x, y, k, rng.below(engine.N_ACTIONS))
            x, y, k = e[:3]
            if e[6]:
                x, y, k = ref.random_start(rng)
        for x, y, k in near_obstacle_poses(lab, ref, rnd, 400):
            assert_agree(lab, ref, x, y, k, FORWARD)
            hx, hy = ref.dirs[k]
            t, stopped = ref._forward(x, y, k)
            body_stops += stopped and t == max(ref._contact_distance(x, y, hx, hy) - CONTACT_GAP, 0)
    assert body_stops > 0


# -- (2) the trigger -------------------------------------------------------------------


def test_triggered_agrees_at_random_poses(lab, ref):
    rnd = random.Random(11)
    poses = [
        (rnd.uniform(0.0, lab.map.width), rnd.uniform(0.0, lab.map.height), rnd.randrange(16))
        for _ in range(8000)
    ]
    # Near (and inside) walls, desks and lockers, body overlap allowed.
    poses += near_obstacle_poses(lab, ref, rnd, 16000, margin=0.6, clear=False)
    count = 0
    for x, y, k in poses:
        expected = ref.triggered(x, y, k)
        count += expected
        assert bool(engine.triggered(lab.world, x, y, k)) == expected, (x, y, k, expected)
    assert 0.2 * len(poses) < count < 0.8 * len(poses)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(
    which=st.integers(0, 10),
    u=st.floats(-0.1, 1.1),
    v=st.floats(-0.1, 1.1),
    pad=st.floats(0.0, 0.6),
    k=st.integers(0, 15),
)
def test_triggered_agrees_near_rectangles(lab, ref, which, u, v, pad, k):
    """Poses on a ring round one rectangle of the lab, at distance up to `pad`."""
    x0, x1, y0, y1 = ref.rects[which % len(ref.rects)]
    x = min(max(x0 - pad + u * (x1 - x0 + 2 * pad), 0.0), lab.map.width)
    y = min(max(y0 - pad + v * (y1 - y0 + 2 * pad), 0.0), lab.map.height)
    assert bool(engine.triggered(lab.world, x, y, k)) == ref.triggered(x, y, k)


def test_readings_match_triggered(lab, ref):
    rnd = random.Random(3)
    thresholds = {n: robot.FRONTAL_THRESHOLD for n in robot.FRONTAL}
    thresholds |= {n: robot.LATERAL_THRESHOLD for n in robot.LATERAL}
    for x, y, k in near_obstacle_poses(lab, ref, rnd, 2000, clear=False):
        readings = ref.readings(x, y, k)
        assert len(readings) == 16
        assert all(0.0 <= d <= robot.SONAR_RANGE for d in readings)
        assert ref.triggered(x, y, k) == any(readings[n] < t for n, t in thresholds.items())


def test_readings_by_hand():
    lab = room([], width=10.0, height=3.0)
    ref = ReferenceEngine(lab)
    x, y = 1.625, 1.375
    d = ref.readings(x, y, 0)
    assert d[0] == pytest.approx(3.0 - (y + 0.130))  # left, straight north
    assert d[7] == pytest.approx(y - 0.130)  # right, straight south
    assert d[8] == pytest.approx(y - 0.130)
    assert d[11] == pytest.approx((x - 0.250) / math.cos(math.radians(10)))  # west wall
    assert d[3] == robot.SONAR_RANGE  # 8.3 m to the east wall: out of range
    d = ref.readings(x, y, 4)  # facing north: sonar 3 points 10° west of north
    assert d[3] == pytest.approx((3.0 - (y + 0.170)) / math.cos(math.radians(10)))


# -- (3) hand-worked cases -----------------------------------------------------------------


def check_both(lab, x, y, k, action, expect_pose, expect_k, reward, backed_off, seconds,
               terminal=False):  # fmt: skip
    """Both engines give the hand-worked result."""
    ref = ReferenceEngine(lab)
    e, r = both(lab, ref, x, y, k, action)
    for name, out in (("engine", e), ("reference", r)):
        assert out[0] == pytest.approx(expect_pose[0], abs=HAND_TOL), (name, out)
        assert out[1] == pytest.approx(expect_pose[1], abs=HAND_TOL), (name, out)
        assert out[2:5] == (expect_k, reward, backed_off), (name, out)
        assert out[5] == pytest.approx(seconds, abs=HAND_TOL), (name, out)
        assert out[6] == terminal, (name, out)
    return r


def test_turns_rotate_one_bin_in_place():
    lab = room([])
    ref = ReferenceEngine(lab)
    x, y = 1.625, 1.375
    for k in (0, 5, 15):
        check_both(lab, x, y, k, TURN_CCW, (x, y), (k + 1) % 16, -1.0, False, 0.5)
        check_both(lab, x, y, k, TURN_CW, (x, y), (k - 1) % 16, -1.0, False, 0.5)
    assert TURN_SECONDS == 0.5
    out = ref.step(x, y, 3, TURN_CCW)
    assert [type(v) for v in out] == [float, float, int, float, bool, float, bool]


def test_forward_in_open_floor_crosses_one_boundary():
    lab = room([])
    x, y = 1.625, 1.375  # centre of cell (6, 5)
    check_both(lab, x, y, 0, FORWARD, (1.75 + EPS, y), 0, -1.0, False, (0.125 + EPS) / 0.3)
    check_both(lab, x, y, 4, FORWARD, (x, 1.5 + EPS), 4, -1.0, False, (0.125 + EPS) / 0.3)
    check_both(lab, x, y, 8, FORWARD, (1.5 - EPS, y), 8, -1.0, False, (0.125 + EPS) / 0.3)
    # At 22.5° the east edge comes first; the row does not change.
    t = 0.125 / math.cos(math.radians(22.5)) + EPS
    c, s = math.cos(math.radians(22.5)), math.sin(math.radians(22.5))
    r = check_both(lab, x, y, 1, FORWARD, (x + t * c, y + t * s), 1, -1.0, False, t / 0.3)
    assert lab.cell_of(r[0], r[1]) == (7, 5)


def test_forward_toward_a_wall_stops_at_threshold_and_backs_off():
    lab = room([])  # the east wall at x = 4
    ref = ReferenceEngine(lab)
    x, y = 3.51, 1.375
    # Sonars 3 and 4 (±10°, 0.30 m from (0.170, ±0.025)) reach the wall first.
    x_stop = 4.0 - 0.170 - 0.30 * math.cos(math.radians(10))
    assert 3.5 < x < x_stop < 3.75
    t = x_stop - x
    s = x_stop - 3.5 + EPS  # back into the cell to the west, EPS past its edge
    r = check_both(lab, x, y, 0, FORWARD, (3.5 - EPS, y), 0, -50.0, True, (t + s) / 0.3)
    assert lab.cell_of(r[0], r[1]) == (13, 5)
    assert not ref.triggered(r[0], r[1], 0)
    assert not engine.triggered(lab.world, r[0], r[1], 0)
    # Just short of the stop the robot is trigger-free; just past it, triggered.
    assert not ref.triggered(x_stop - 1e-9, y, 0) and ref.triggered(x_stop + 1e-9, y, 0)


def test_forward_into_a_thin_pillar_stops_short_of_contact():
    # 2 cm pillar dead ahead: it slips between the sonar rays, so the body stops it.
    lab = room([(2.0, 2.02, 1.365, 1.385)])
    x, y = 1.76, 1.375
    t = 2.0 - robot.BODY_RADIUS - CONTACT_GAP - x
    s = (x + t) - 1.75 + EPS
    check_both(lab, x, y, 0, FORWARD, (1.75 - EPS, y), 0, -50.0, True, (t + s) / 0.3)


DESK = (1.475, 1.975, 1.25, 2.0)  # west edge 0.35 m east of the robot at x = 1.125


def test_backoff_beside_a_desk_drives_until_the_reading_clears():
    # Turning to face north puts the desk on the right: sonar 7, at (0.130, 0.075)
    # from the centre and pointing east, reads 0.22 m < 0.25 m.
    lab = room([DESK])
    ref = ReferenceEngine(lab)
    x, y = 1.125, 1.375
    assert ref.readings(x, y, 4)[7] == pytest.approx(0.22)
    # The cell edge is 0.125 m behind, but sonar 7 still sees the desk there; it
    # clears when y + 0.075 drops below the desk's south edge, 0.2 m back.
    s = y + 0.075 - DESK[2]
    r = check_both(lab, x, y, 5, TURN_CW, (x, y - s - EPS), 4, -50.0, True, 0.5 + (s + EPS) / 0.3)
    assert lab.cell_of(r[0], r[1]) == (4, 4)
    assert not ref.triggered(r[0], r[1], 4)


def test_backoff_stops_at_half_a_metre():
    lab = room([(1.475, 1.975, 0.5, 2.0)])  # a long desk: would need 0.95 m
    ref = ReferenceEngine(lab)
    x, y = 1.125, 1.375
    r = check_both(lab, x, y, 5, TURN_CW, (x, y - 0.5), 4, -50.0, True, 0.5 + 0.5 / 0.3)
    assert ref.triggered(r[0], r[1], 4)  # still beside the desk


def test_backoff_stops_short_of_contact_behind():
    behind = (0.9, 1.35, 0.8, 1.005)  # its north edge 0.15 m behind the body
    lab = room([DESK, behind], goal=(3.0, 4.0, 0.0, 1.0))
    ref = ReferenceEngine(lab)
    x, y = 1.125, 1.375
    s = y - robot.BODY_RADIUS - behind[3] - CONTACT_GAP
    r = check_both(lab, x, y, 5, TURN_CW, (x, y - s), 4, -50.0, True, 0.5 + s / 0.3)
    assert ref.triggered(r[0], r[1], 4)  # the rear is blocked before the reading clears


def test_forward_into_the_goal_is_terminal():
    lab = room([])  # goal x, y in [0, 1]
    x, y = 1.125, 0.625
    r = check_both(lab, x, y, 8, FORWARD, (1.0 - EPS, y), 8, 1000.0, False, (0.125 + EPS) / 0.3,
                   terminal=True)  # fmt: skip
    assert lab.goal[lab.cell_of(r[0], r[1])[::-1]]
