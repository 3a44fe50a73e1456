"""The SMAC estimator run offline on recorded measurements (``rover-sim replay``, SPEC
section 12): the profile, the localization of the middle wheels and their beliefs, as a
run computes them, from a :class:`rover_sim.analysis.recordings.Recording` instead of
the simulator. The scenario gives only the rover (its geometry, from its model) and the
estimator's configuration; no ground truth exists, so the log and summary hold none.

The estimator starts, as in a run, at the middle wheel x where the rover was put down and
the wheel-center height there: the recording's ``start_x_m`` and ``start_z_m`` when it
gives them (an export does), else the scenario's ``rover.start_x`` and the wheel radius
(flat ground at z = 0 under the rover at the start).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from rover_sim.analysis.recordings import Recording, RecordingError
from rover_sim.scene.config import Scenario
from rover_sim.scene.geometry import rover_geometry
from rover_sim.sim import provenance
from rover_sim.sim.runner import EstimateLog
from smac.estimator import SmacEstimator
from smac.measurement import GroundSpeed, GroundSpeedSensor, Measurement


@dataclass
class ReplayResult:
    """A replay: ``log`` (log.npz's arrays: the ``meas_*`` records the estimator got and
    its outputs under the names a run's log gives them, SPEC section 7), ``summary``
    (summary.json) and ``scenario`` (the rover and estimator it used)."""

    log: dict[str, np.ndarray]
    summary: dict
    scenario: Scenario


def _ground_sensor(scenario: Scenario, recording: Recording) -> GroundSpeedSensor | None:
    cfg = scenario.sensors
    if recording.ground is None or not cfg.ground_speed:
        return None  # a rover without the sensor ignores its readings
    if not cfg.ground_speed_height > 0:
        raise RecordingError(
            f"{scenario.name}: sensors.ground_speed_height = 0 (calibrated in place while "
            "driving) cannot be replayed; set the sensor's nominal height with --set"
        )
    return GroundSpeedSensor((cfg.ground_speed_x, cfg.ground_speed_z), cfg.ground_speed_height)


def replay(recording: Recording, scenario: Scenario, source: str) -> ReplayResult:
    """Run the estimator over every control instant of ``recording``."""
    wall = time.perf_counter()
    geometry = rover_geometry(scenario.rover)
    x0 = recording.meta.get("start_x_m", scenario.rover.start_x)
    z0 = recording.meta.get("start_z_m", geometry.wheel_radius)
    estimator = SmacEstimator(geometry, scenario.estimator, x0, z0)
    n = len(recording.t)
    est_log = EstimateLog(estimator, n, scenario.control_dt)
    sensor = _ground_sensor(scenario, recording)
    r = recording.readings
    for k in range(n):
        ground = None
        if sensor is not None:
            ground = GroundSpeed(
                float(recording.ground[k, 0]), float(recording.ground[k, 1]), sensor
            )
        meas = Measurement(
            float(recording.t[k]),
            float(r[k, 0]),
            r[k, 1:4],
            r[k, 4:10],
            r[k, 10:16],
            ground,
            float(r[k, 16]),
            float(r[k, 17]),
        )
        est_log.record(k, estimator.update(meas))
    no_ground = np.full((n, 2), np.nan)
    ground = recording.ground if sensor is not None else no_ground
    log = {
        "t": recording.t,
        "meas_pitch": r[:, 0],
        "meas_bogie": r[:, 1:4],
        "meas_wheel_angle": r[:, 4:10],
        "meas_wheel_rate": r[:, 10:16],
        "meas_roll": r[:, 16],
        "meas_yaw_rate": r[:, 17],
        "meas_ground_speed": ground[:, 0],
        "meas_ground_quality": ground[:, 1],
        "wheel_radius": np.array(geometry.wheel_radius),
        **est_log.arrays(),
    }
    wall = time.perf_counter() - wall
    recorded = float(recording.t[-1] - recording.t[0]) if n > 1 else 0.0
    summary = {
        "replay_of": source,
        "topics": recording.topics,
        "scenario": scenario.name,
        "estimator": "smac",
        "samples": n,
        "start_x_m": float(x0),
        "start_z_m": float(z0),
        "recorded_time_s": recorded,
        "missing_readings": int(np.isnan(r).sum()),
        "wall_time_s": wall,
        # recorded s per wall s of the estimator loop (reading the log is not counted)
        "replay_speed": recorded / wall if wall > 0 else None,
        "estimator_counters": {key: list(v) for key, v in estimator.counters.items()},
        "estimator_degraded": bool(estimator.degraded),
        "provenance": provenance.provenance(),
    }
    return ReplayResult(log, summary, scenario)
