"""The rover's proprioceptive sensors: simulator readings plus seeded noise.

IMU pitch and bogie angles get white Gaussian noise, encoders are quantised to whole
ticks, and any reading may drop out (NaN) with probability ``dropout``, so that
estimators can be tested against failing sensors.
"""

from __future__ import annotations

import numpy as np

from rover_sim.scenario import SensorConfig
from rover_sim.simulation import Simulation
from smac.measurement import Measurement


class SensorModel:
    def __init__(self, config: SensorConfig, rng: np.random.Generator):
        self.config = config
        self.rng = rng
        self.tick = 2 * np.pi / config.encoder_ticks if config.encoder_ticks else 0.0

    def _drop(self, values: np.ndarray) -> np.ndarray:
        if self.config.dropout > 0:
            values = np.where(self.rng.random(values.shape) < self.config.dropout, np.nan, values)
        return values

    def measure(self, sim: Simulation) -> Measurement:
        c, rng = self.config, self.rng
        pitch = sim.pitch() + c.pitch_noise * rng.standard_normal()
        bogie = sim.sensor(sim.s_bogie) + c.bogie_noise * rng.standard_normal(3)
        angle = sim.sensor(sim.s_wheel_angle)
        if self.tick:
            angle = np.floor(angle / self.tick) * self.tick
        rate = sim.sensor(sim.s_wheel_rate) + c.rate_noise * rng.standard_normal(6)
        return Measurement(
            t=sim.time,
            pitch=float(self._drop(np.array(pitch))),
            bogie=self._drop(bogie),
            wheel_angle=self._drop(angle),
            wheel_rate=self._drop(rate),
        )
