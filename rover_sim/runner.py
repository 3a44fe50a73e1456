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
from rover_sim.simulation import Simulation
from rover_sim.terrain import WheelCentrePath


@dataclass
class RunResult:
    scenario: Scenario
    log: dict[str, np.ndarray]
    summary: dict


class Log:
    """Preallocated arrays, one row per control step (SPEC section 7 names)."""

    def __init__(self, n: int, nq: int):
        shapes = {
            "t": (),
            "wheel_center_true": (6, 2),
            "wheel_center_vel": (6, 2),
            "chassis_pose": (3,),
            "bogie_true": (3,),
            "wheel_speed_cmd": (6,),
            "wheel_speed": (6,),
            "torque": (6,),
            "meas_pitch": (),
            "meas_bogie": (3,),
            "meas_wheel_angle": (6,),
            "meas_wheel_rate": (6,),
            "qpos": (nq,),
        }
        self.arrays = {k: np.full((n, *s), np.nan) for k, s in shapes.items()}

    def record(self, k: int, sim: Simulation, meas, cmd: np.ndarray) -> None:
        a, d = self.arrays, sim.data
        a["t"][k] = meas.t
        a["wheel_center_true"][k] = sim.wheel_centres()[:, ::2]
        a["wheel_center_vel"][k] = sim.wheel_centre_velocities()[:, ::2]
        a["chassis_pose"][k] = sim.chassis_pose()
        a["bogie_true"][k] = sim.sensor(sim.s_bogie)
        a["wheel_speed_cmd"][k] = cmd
        a["wheel_speed"][k] = d.qvel[sim.wheel_dof]
        a["torque"][k] = d.actuator_force[sim.actuator]
        a["meas_pitch"][k] = meas.pitch
        a["meas_bogie"][k] = meas.bogie
        a["meas_wheel_angle"][k] = meas.wheel_angle
        a["meas_wheel_rate"][k] = meas.wheel_rate
        a["qpos"][k] = d.qpos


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
    sensors = SensorModel(scenario.sensors, rng)
    controller = make_controller(scenario, sim)
    substeps = scenario.substeps

    still = np.zeros(6)
    for _ in range(int(round(scenario.sim.settle_time / scenario.control_dt))):
        sim.step(still, substeps)
    sim.data.time = 0.0

    n = scenario.n_control_steps
    log = Log(n, sim.model.nq)
    bar = tqdm(
        total=n, disable=not progress, delay=2.0, mininterval=0.5, unit="step",
        desc=f"{scenario.name} [{scenario.controller.type}]", leave=False,
    )
    with bar:
        for k in range(n):
            meas = sensors.measure(sim)
            cmd = controller.command(meas)
            log.record(k, sim, meas, cmd)
            sim.step(cmd, substeps)
            bar.update()

    logs = log.arrays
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
