"""The rover's proprioceptive sensors: simulator readings plus seeded noise.

IMU pitch and bogie angles get white Gaussian noise, encoders are quantised to whole
ticks (and may get rate noise), and any reading may drop out (NaN) with probability
``dropout``, so that estimators can be tested against failing sensors. With
``ground_speed``, the optical ground-speed sensor (:mod:`rover_sim.sim.ground_speed`) adds its
reading to the record. The noise of a whole run is drawn up front, each source from its
own stream of the run's seed (:mod:`rover_sim.sim.noise`): same seed, same noise, and turning a
sensor on, or adding a new source, leaves every other source's noise as it was.

The yaw rate is the gyro's mean over the control interval that ends at the reading (the
physics steps of the last ``Simulation.act`` and this instant, trapezoid), as an IMU's
decimation filter gives it at its output rate: an instantaneous sample at the control
rate aliases the chassis' vibration at contacts, and its integral, the heading, drifts
by milliradians over a step.
"""

from __future__ import annotations

import math

import numpy as np

from rover_sim.scene.config import SensorConfig
from rover_sim.sim.ground_speed import GroundSpeedModel
from rover_sim.sim.noise import noise_stream
from rover_sim.sim.simulation import Simulation, body_yaw_rate, quat_rpy
from smac.jit import compiled, pairwise_sum
from smac.measurement import Measurement


class NoisySensors:
    def __init__(self, config: SensorConfig, sim: Simulation, n: int, seed: np.random.SeedSequence):
        self.sim = sim
        self.tick = 2 * np.pi / config.encoder_ticks if config.encoder_ticks else 0.0
        self.pitch_noise = config.pitch_noise * noise_stream(seed, "pitch").standard_normal(n)
        self.bogie_noise = config.bogie_noise * noise_stream(seed, "bogie").standard_normal((n, 3))
        self.rate_noise = config.rate_noise * noise_stream(seed, "rate").standard_normal((n, 6))
        self.imu_noise = np.column_stack(
            [
                config.roll_noise * noise_stream(seed, "roll").standard_normal(n),
                config.yaw_rate_noise * noise_stream(seed, "yaw_rate").standard_normal(n),
            ]
        )
        self.ground = GroundSpeedModel(config, sim, n, seed) if config.ground_speed else None
        # Per control step, in the order of _readings' output: which readings dropped out.
        self._dropped = (
            noise_stream(seed, "dropout").random((n, 18)) < config.dropout
            if config.dropout > 0
            else np.zeros((0, 18), dtype=bool)
        )
        self._index = tuple(sim._index[key] for key in ("quat", "gyro", "bogie", "angle", "rate"))

    def measure(self, k: int, t: float, sensordata: np.ndarray) -> Measurement:
        """The measurement record of control step ``k`` from this instant's sensordata."""
        v = _readings(
            sensordata,
            self.sim.interval,
            self._index,
            (self.pitch_noise, self.bogie_noise, self.rate_noise, self.imu_noise),
            self._dropped,
            k,
            self.tick,
        )
        ground = None if self.ground is None else self.ground.read(k, t, sensordata)
        return Measurement(t, v[0], v[1:4], v[4:10], v[10:16], ground, v[16], v[17])


@compiled
def _readings(sensordata, interval, index, noise, dropped, k, tick):
    """(18,) pitch, 3 bogie angles, 6 wheel angles, 6 wheel rates, roll and the yaw rate
    of control step ``k`` (the order of ``Measurement``), with their noise and dropouts.
    Compiled: in numpy, these few numbers cost a tenth of a run."""
    quat, gyro, bogie, angle, rate = index
    pitch_noise, bogie_noise, rate_noise, imu_noise = noise
    out = np.empty(18)
    roll, pitch = _roll_pitch(sensordata, quat)
    out[0] = pitch + pitch_noise[k]
    for i in range(3):
        out[1 + i] = sensordata[bogie[i]] + bogie_noise[k, i]
    for i in range(6):
        a = sensordata[angle[i]]
        out[4 + i] = math.floor(a / tick) * tick if tick else a
        out[10 + i] = sensordata[rate[i]] + rate_noise[k, i]
    out[16] = roll + imu_noise[k, 0]
    out[17] = _mean_yaw_rate(interval, sensordata, quat, gyro) + imu_noise[k, 1]
    if dropped.shape[0]:
        for i in range(18):
            if dropped[k, i]:
                out[i] = np.nan
    return out


@compiled
def _roll_pitch(row, quat):
    roll, pitch, _ = quat_rpy(row[quat[0]], row[quat[1]], row[quat[2]], row[quat[3]])
    return roll, pitch


@compiled
def _yaw_rate(row, quat, gyro):
    roll, pitch = _roll_pitch(row, quat)
    return body_yaw_rate(roll, pitch, row[gyro[1]], row[gyro[2]])


@compiled
def _mean_yaw_rate(interval, sensordata, quat, gyro):
    # The yaw rate over the last interval and this instant (module docstring), rad/s: the
    # trapezoid means summed as numpy's mean sums them (pairwise), so that the reading is
    # the same to the last bit as the vectorized formula's.
    n = interval.shape[0]
    if n == 0:
        return _yaw_rate(sensordata, quat, gyro)
    rate = np.empty(n + 1)
    for j in range(n):
        rate[j] = _yaw_rate(interval[j], quat, gyro)
    rate[n] = _yaw_rate(sensordata, quat, gyro)
    mid = 0.5 * (rate[1:] + rate[:-1])
    return pairwise_sum(mid) / n
