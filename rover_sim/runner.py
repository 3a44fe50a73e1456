"""The closed loop: sensors -> controller -> motors -> physics, logged at the control rate.

A run is a pure function of (scenario, seed): :func:`run` builds everything it needs, so
many runs can go in parallel worker processes. Ground truth is logged beside what the
controller saw and never reaches it.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from rover_sim import arena, metrics
from rover_sim.controllers import make_controller
from rover_sim.scenario import Scenario
from rover_sim.sensors import SensorModel
from rover_sim.simulation import Simulation, pitch_from_quat
from rover_sim.terrain import WheelCentrePath
from smac.measurement import Measurement


@dataclass
class RunResult:
    scenario: Scenario
    log: dict[str, np.ndarray]
    summary: dict


class Log:
    """One row per control step: the raw sensordata (rover and truth sensors), qpos, the
    command and the measurements the controller saw. :meth:`arrays` derives the SPEC
    section 7 arrays from it, vectorized, after the run."""

    def __init__(self, sim: Simulation, n: int):
        self.sim = sim
        m = sim.model
        self.t = np.zeros(n)
        self.sensordata = np.zeros((n, m.nsensordata))
        self.qpos = np.zeros((n, m.nq))
        self.cmd = np.zeros((n, 6))
        self.meas = np.zeros((n, 16))  # pitch, 3 bogies, 6 angles, 6 rates

    def record(self, k: int, sensordata: np.ndarray, meas: Measurement, cmd: np.ndarray) -> None:
        self.t[k] = meas.t
        self.sensordata[k] = sensordata
        self.qpos[k] = self.sim.data.qpos
        self.cmd[k] = cmd
        row = self.meas[k]
        row[0] = meas.pitch
        row[1:4] = meas.bogie
        row[4:10] = meas.wheel_angle
        row[10:] = meas.wheel_rate

    def arrays(self) -> dict[str, np.ndarray]:
        sim, sd = self.sim, self.sensordata
        n = len(self.t)
        pos = sd[:, sim.s_wheel_pos].reshape(n, 6, 3)
        vel = sd[:, sim.s_wheel_vel].reshape(n, 6, 3)
        chassis = sd[:, sim.s_chassis_pos]
        return {
            "t": self.t,
            "wheel_center_true": pos[..., ::2],
            "wheel_center_vel": vel[..., ::2],
            "chassis_pose": np.column_stack(
                [chassis[:, 0], chassis[:, 2], pitch_from_quat(sd[:, sim.s_chassis_quat])]
            ),
            "bogie_true": sd[:, sim.s_bogie],
            "wheel_speed_cmd": self.cmd,
            "wheel_speed": sd[:, sim.s_wheel_rate],
            "torque": sd[:, sim.s_torque],
            "meas_pitch": self.meas[:, 0],
            "meas_bogie": self.meas[:, 1:4],
            "meas_wheel_angle": self.meas[:, 4:10],
            "meas_wheel_rate": self.meas[:, 10:],
            "qpos": self.qpos,
        }


def with_seed(scenario: Scenario, seed: int | None) -> Scenario:
    return scenario if seed is None else dataclasses.replace(scenario, seed=seed)


def run(scenario: Scenario, seed: int | None = None, progress: bool = False) -> RunResult:
    """Simulate a scenario in closed loop and compute its ground-truth metrics.

    Raises ``SimulationError`` (naming the simulated time) if the physics goes unstable.
    """
    scenario = with_seed(scenario, seed)
    wall_start = time.perf_counter()
    rng = np.random.default_rng(scenario.seed)
    sim = Simulation(scenario)
    n = scenario.n_control_steps
    sensors = SensorModel(scenario.sensors, sim, n, rng)
    controller = make_controller(scenario, sim)
    substeps = scenario.substeps

    still = np.zeros(6)
    for _ in range(int(round(scenario.sim.settle_time / scenario.control_dt))):
        sim.step(still, substeps)
    sim.data.time = 0.0

    log = Log(sim, n)
    bar = tqdm(
        total=n, disable=not progress, delay=2.0, mininterval=0.5, unit="step",
        desc=f"{scenario.name} [{scenario.controller.type}]", leave=False,
    )
    with bar:
        for k in range(n):
            sensordata = sim.sense()
            meas = sensors.measure(k, sim.time, sensordata)
            cmd = controller.command(meas)
            log.record(k, sensordata, meas, cmd)
            sim.act(cmd, substeps)
            bar.update()

    logs = log.arrays()
    ground = arena.ground_polyline(scenario)
    path = WheelCentrePath(ground, sim.geometry.wheel_radius)
    logs["slip_velocity"], logs["slip_ratio"] = metrics.slip(logs, path)
    logs["ground"] = ground
    logs["path_true"] = path.points
    summary = {
        "scenario": scenario.name,
        "controller": scenario.controller.type,
        "seed": scenario.seed,
        "sim_time_s": float(n * scenario.control_dt),
        **metrics.summarize(logs, path, scenario.terrain.span(scenario.seed), scenario.control_dt),
    }
    wall = time.perf_counter() - wall_start
    summary["wall_time_s"] = wall
    summary["real_time_factor"] = summary["sim_time_s"] / wall
    return RunResult(scenario, logs, summary)
