"""The Pioneer 2-DX: body, sonars and speeds (SPEC §3).

Poses are (x, y, θ) in metres and radians, x east, y north, θ counter-clockwise
from east. Sonar poses are in the robot frame (+x forward, +y left).
"""

from __future__ import annotations

import math
from enum import IntEnum

import numpy as np

# A disk of this radius is the collision model of the 0.44 × 0.38 m body.
BODY_RADIUS = 0.22

# Speeds for robot time, under the Pioneer's limits of 0.5 m/s and 90°/s.
FORWARD_SPEED = 0.3  # m/s, also the back-off speed
TURN_SPEED = math.radians(45.0)  # rad/s

SONAR_RANGE = 5.0  # metres

# The 16 sonars of Stage's pioneer.inc: x, y (m, robot frame), heading (degrees).
SONARS = np.array(
    [
        (0.075, 0.130, 90.0),
        (0.115, 0.115, 50.0),
        (0.150, 0.080, 30.0),
        (0.170, 0.025, 10.0),
        (0.170, -0.025, -10.0),
        (0.150, -0.080, -30.0),
        (0.115, -0.115, -50.0),
        (0.075, -0.130, -90.0),
        (-0.155, -0.130, -90.0),
        (-0.195, -0.115, -130.0),
        (-0.230, -0.080, -150.0),
        (-0.250, -0.025, -170.0),
        (-0.250, 0.025, 170.0),
        (-0.230, 0.080, 150.0),
        (-0.195, 0.115, 130.0),
        (-0.155, 0.130, 90.0),
    ]
)

# The passive back-off (SPEC §4): a frontal sonar under 0.30 m or a lateral one
# under 0.25 m makes the robot drive backwards.
FRONTAL = (2, 3, 4, 5)
LATERAL = (0, 1, 6, 7)
FRONTAL_THRESHOLD = 0.30
LATERAL_THRESHOLD = 0.25
BACKOFF_MAX = 0.5  # metres


def trigger_sonars() -> np.ndarray:
    """The sonars that can trigger a back-off, as rows (x, y, heading rad, threshold)."""
    rows = [(*SONARS[i, :2], math.radians(SONARS[i, 2]), FRONTAL_THRESHOLD) for i in FRONTAL]
    rows += [(*SONARS[i, :2], math.radians(SONARS[i, 2]), LATERAL_THRESHOLD) for i in LATERAL]
    return np.array(rows, dtype=np.float64)


class Action(IntEnum):
    """The three actions of SPEC §4, each executed until the discrete state changes."""

    FORWARD = 0
    TURN_CW = 1  # clockwise: the heading bin goes down by one
    TURN_CCW = 2  # counter-clockwise: the heading bin goes up by one
