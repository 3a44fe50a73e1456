"""Wheel-speed controllers: measurement record in, six wheel-speed commands (rad/s) out."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from smac.measurement import Measurement


class Controller(Protocol):
    """Called once per control period with the latest measurements only."""

    def command(self, meas: Measurement) -> np.ndarray:
        """Wheel angular speed commands (6,), rad/s, in the order of ``WHEELS``."""
        ...


class FixedSpeedController:
    """The baseline: every wheel turns at speed / r, whatever the terrain."""

    def __init__(self, speed: float, wheel_radius: float):
        self._cmd = np.full(6, speed / wheel_radius)

    def command(self, meas: Measurement) -> np.ndarray:
        return self._cmd.copy()
