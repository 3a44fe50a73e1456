"""The measurement record a controller or estimator receives at the control rate."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Wheel order in every array (SPEC section 2).
WHEELS = (
    "front_left",
    "middle_left",
    "back_left",
    "front_right",
    "middle_right",
    "back_right",
)
SIDES = ("left", "right")
# Wheel positions along one side; wheel i of a side is WHEELS[3 * side + i].
POSITIONS = ("front", "middle", "back")


@dataclass(frozen=True)
class Measurement:
    """Proprioceptive readings at one control instant (SPEC section 1 signs).

    Attributes:
      t: time, s.
      pitch: chassis pitch beta from the IMU, rad, positive nose-up.
      bogie: (3,) bogie angles (left, right, rear), rad. Side bogies positive when the
        front wheel rises relative to the chassis; rear bogie positive when the left
        back wheel rises.
      wheel_angle: (6,) cumulative encoder angles, rad, positive rolling forward.
      wheel_rate: (6,) encoder rates, rad/s, positive rolling forward.
    Any reading may be NaN (a failed sensor); consumers must cope.
    """

    t: float
    pitch: float
    bogie: np.ndarray
    wheel_angle: np.ndarray
    wheel_rate: np.ndarray
